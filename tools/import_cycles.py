#!/usr/bin/env python3
"""File-level import graph of every crate in the workspace; fails on a circle.

An edge `a.rs -> b.rs` means a path in `a.rs` (a `use` or an inline
`crate::…`/`super::…`/`self::…` path) names an item defined in `b.rs`.
Paths into a module root (`lib.rs`, `mod.rs`) are followed through that
root's `pub use` re-exports to the file that defines the item, because module
roots only declare and re-export; a path that ends at a module root itself
(`use crate::field;`) is no edge. Code inside inline `mod name { … }` blocks
(e.g. `#[cfg(test)] mod tests`) resolves `super::` to the file's own module.

Usage: `python3 tools/import_cycles.py [--edges] [CRATE_SRC_DIR ...]`; with no
directories it checks `src/` and `crates/*/src/`. Exit status 1 and the
circles printed when there is one; `--edges` also prints every edge.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

IDENT = r"[A-Za-z_][A-Za-z0-9_]*"


def strip_comments_and_strings(text: str) -> str:
    """Blanks out comments, string and char literals (keeps newlines)."""
    out, i, n = [], 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif text.startswith("/*", i):
            depth, i = 1, i + 2
            while i < n and depth:
                if text.startswith("/*", i):
                    depth, i = depth + 1, i + 2
                elif text.startswith("*/", i):
                    depth, i = depth - 1, i + 2
                else:
                    out.append("\n" if text[i] == "\n" else "")
                    i += 1
        elif c == "r" and re.match(r'r#*"', text[i:]) and (i == 0 or not re.match(r"\w", text[i - 1])):
            hashes = re.match(r'r(#*)"', text[i:]).group(1)
            end = text.find('"' + hashes, i + 2 + len(hashes))
            i = n if end < 0 else end + 1 + len(hashes)
            out.append('""')
        elif c == '"':
            i += 1
            while i < n and text[i] != '"':
                i += 2 if text[i] == "\\" else 1
            i += 1
            out.append('""')
        elif c == "'" and re.match(r"'(\\.|[^\\'])'", text[i:]):
            i += len(re.match(r"'(\\.|[^\\'])'", text[i:]).group(0))
            out.append("' '")
        else:
            out.append(c)
            i += 1
    return "".join(out)


def expand_use_tree(tree: str) -> list[tuple[list[str], str]]:
    """`a::{b, c::{d as e}}` → [(['a','b'], 'b'), (['a','c','d'], 'e')]."""
    tree = re.sub(r"\s+", "", tree)

    def split_top(s: str) -> list[str]:
        parts, depth, cur = [], 0, ""
        for ch in s:
            if ch == "{":
                depth += 1
            elif ch == "}":
                depth -= 1
            if ch == "," and depth == 0:
                parts.append(cur)
                cur = ""
            else:
                cur += ch
        if cur:
            parts.append(cur)
        return parts

    def walk(prefix: list[str], s: str) -> list[tuple[list[str], str]]:
        if not s:
            return []
        brace = s.find("{")
        if brace >= 0 and s.endswith("}"):
            head = [p for p in s[:brace].split("::") if p]
            out = []
            for part in split_top(s[brace + 1 : -1]):
                out.extend(walk(prefix + head, part))
            return out
        alias = None
        if "as" in s and re.search(r"[^:]as" + IDENT + "$", s):
            m = re.match(r"(.*?)as(" + IDENT + ")$", s)
            if m and not m.group(1).endswith(":"):
                s, alias = m.group(1), m.group(2)
        segs = [p for p in s.split("::") if p]
        if segs and segs[-1] == "self":
            segs = segs[:-1]
        if not segs:
            return [(prefix, prefix[-1] if prefix else "")]
        return [(prefix + segs, alias or segs[-1])]

    return walk([], tree)


class Crate:
    def __init__(self, src: Path):
        self.src = src
        self.files: dict[tuple[str, ...], Path] = {}  # module path -> file
        root = src / "lib.rs"
        if not root.exists():
            root = src / "main.rs"
        self.root = root
        self._collect((), root)
        self.text = {f: strip_comments_and_strings(f.read_text()) for f in self.files.values()}
        self.reexports: dict[Path, dict[str, list[str]]] = {}
        for mod, f in self.files.items():
            if f.name in ("lib.rs", "mod.rs", "main.rs"):
                table: dict[str, list[str]] = {}
                for m in re.finditer(r"\bpub(?:\([^)]*\))?\s+use\s+([^;]+);", self.text[f]):
                    for path, name in expand_use_tree(m.group(1)):
                        table[name] = self._absolute(list(mod), path) or []
                self.reexports[f] = table

    def _collect(self, mod: tuple[str, ...], file: Path) -> None:
        self.files[mod] = file
        text = strip_comments_and_strings(file.read_text())
        base = file.parent if file.name in ("lib.rs", "mod.rs", "main.rs") else file.with_suffix("")
        for m in re.finditer(r"(?m)^\s*(?:#\[[^\]]*\]\s*)*(?:pub(?:\([^)]*\))?\s+)?mod\s+(" + IDENT + r")\s*;", text):
            name = m.group(1)
            for cand in (base / f"{name}.rs", base / name / "mod.rs"):
                if cand.exists():
                    self._collect(mod + (name,), cand)
                    break

    def _absolute(self, mod: list[str], path: list[str]) -> list[str] | None:
        """A path relative to module `mod` → crate-absolute segments (None: external)."""
        if not path:
            return None
        head, rest = path[0], path[1:]
        if head == "crate":
            return rest
        if head == "self":
            return mod + rest
        if head == "super":
            up = list(mod)
            while path and path[0] == "super":
                if not up:
                    return None
                up, path = up[:-1], path[1:]
            return up + path
        # A bare first segment naming a child module of `mod` (2018 uniform paths).
        if tuple(mod + [head]) in self.files:
            return mod + path
        return None

    def defining_file(self, segs: list[str], depth: int = 0) -> Path | None:
        """The file that defines the item at crate path `segs`."""
        if depth > 16:
            return None
        i = len(segs)
        while i > 0 and tuple(segs[:i]) not in self.files:
            i -= 1
        file = self.files[tuple(segs[:i])]
        rest = segs[i:]
        if not rest:
            return None if file.name in ("lib.rs", "mod.rs", "main.rs") else file
        if file.name in ("lib.rs", "mod.rs", "main.rs"):
            target = self.reexports.get(file, {}).get(rest[0])
            if target:
                return self.defining_file(target + rest[1:], depth + 1)
            return None
        return file

    def edges(self) -> set[tuple[Path, Path]]:
        out = set()
        for mod, f in self.files.items():
            text = self.text[f]
            if f.name in ("lib.rs", "mod.rs", "main.rs"):
                # Module roots declare and re-export; their `pub use` lines are not dependencies.
                text = re.sub(r"\bpub(?:\([^)]*\))?\s+use\s+[^;]+;", "", text)
            for rel_mod, path in self._paths(list(mod), text):
                segs = self._absolute(rel_mod, path)
                if segs is None:
                    continue
                target = self.defining_file(segs)
                if target is not None and target != f:
                    out.add((f, target))
        return out

    def _paths(self, mod: list[str], text: str):
        """(module the path is relative to, path segments) for every path in `text`."""
        # Inline module blocks: track which `mod x {` each offset is inside.
        spans = []
        for m in re.finditer(r"\bmod\s+(" + IDENT + r")\s*\{", text):
            depth, j = 1, m.end()
            while j < len(text) and depth:
                depth += {"{": 1, "}": -1}.get(text[j], 0)
                j += 1
            spans.append((m.start(), j, m.group(1)))

        def module_at(pos: int) -> list[str]:
            inner = [name for (a, b, name) in spans if a <= pos < b]
            return mod + inner

        for m in re.finditer(r"\buse\s+([^;]+);", text):
            for path, _ in expand_use_tree(m.group(1)):
                yield module_at(m.start()), path
        for m in re.finditer(r"(?<![\w:])((?:crate|super|self)(?:::" + IDENT + r")+)", text):
            yield module_at(m.start()), m.group(1).split("::")


def cycles(edges: set[tuple[Path, Path]]) -> list[list[Path]]:
    """Strongly connected components with more than one file (Tarjan)."""
    graph: dict[Path, list[Path]] = {}
    for a, b in edges:
        graph.setdefault(a, []).append(b)
        graph.setdefault(b, [])
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def strong(v: Path) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def main(argv: list[str]) -> int:
    show_edges = "--edges" in argv
    dirs = [Path(a) for a in argv if not a.startswith("--")]
    if not dirs:
        dirs = [Path("src")] + sorted(Path("crates").glob("*/src"))
    failed = False
    total = 0
    for src in dirs:
        crate = Crate(src)
        edges = crate.edges()
        total += len(edges)
        if show_edges:
            for a, b in sorted(edges):
                print(f"{a} -> {b}")
        for comp in cycles(edges):
            failed = True
            print(f"import circle in {src}: " + " <-> ".join(str(p.relative_to(src)) for p in comp))
    if not failed:
        print(f"no import circles: {len(dirs)} crates, {total} file-level edges")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
