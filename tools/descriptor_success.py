"""Success of the rearrangement benchmark against the descriptor level.

Reads ``rearrange_bench --descriptors LEVEL --out DIR`` runs: each DIR's
``rearrange_bench.json`` (the episodes) and the level from the
``Descriptors: `LEVEL` ...`` line above the table in its
``rearrange_bench.md`` (no line: ``exact``). Prints a Markdown table (task,
level, seeds, success, final error median, mean pushes) and, where
matplotlib is importable and ``--png`` is given, draws success against the
level, one curve per task.

    python3 tools/descriptor_success.py out/desc-exact out/desc-dinov2 out/desc-harsh [--png docs/descriptor_success.png]
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

# The levels `DescriptorRealism::named` knows, as numbers (for the x axis).
LEVELS = {"exact": 0.0, "dinov2-like": 1.0, "harsh": 1.16}

LINE = re.compile(r"^Descriptors: `([^`]+)`", re.MULTILINE)


def level_of(md: str) -> str:
    """The descriptor level a run's table says it ran (``exact`` without a line)."""
    m = LINE.search(md)
    return m.group(1) if m else "exact"


def level_value(name: str) -> float:
    """The level as a number: a named one's, else the name parsed."""
    return LEVELS[name] if name in LEVELS else float(name)


def read_run(folder: Path) -> Tuple[str, List[Dict[str, Any]]]:
    """(level, episodes) of one ``rearrange_bench --out`` folder."""
    md = (folder / "rearrange_bench.md").read_text()
    episodes = json.loads((folder / "rearrange_bench.json").read_text())
    return level_of(md), episodes


def rows(runs: Sequence[Tuple[str, List[Dict[str, Any]]]]) -> List[Dict[str, Any]]:
    """One row per (task, level), in the order first seen."""
    out: Dict[Tuple[str, str], List[Dict[str, Any]]] = {}
    for level, episodes in runs:
        for e in episodes:
            out.setdefault((e["task"], level), []).append(e)
    result = []
    for (task, level), eps in out.items():
        seeds = sorted(e["seed"] for e in eps)
        result.append({
            "task": task,
            "level": level,
            "seeds": seeds,
            "success": sum(1 for e in eps if e["success"]) / len(eps),
            "final_error_median_mm": statistics.median(1e3 * e["final_error_m"] for e in eps),
            "pushes_mean": statistics.fmean(e["pushes"] for e in eps),
        })
    return result


def seed_span(seeds: List[int]) -> str:
    """``5 (0–4)``, or the list where they are not consecutive."""
    if seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{len(seeds)} ({seeds[0]}–{seeds[-1]})"
    return f"{len(seeds)} ({', '.join(map(str, seeds))})"


def table(result: List[Dict[str, Any]]) -> str:
    """The Markdown table, sorted by task (first seen) then level."""
    order = list(dict.fromkeys(r["task"] for r in result))
    lines = ["| task | level | seeds | success | final error median (mm) | pushes (mean) |",
             "|---|---|---|---:|---:|---:|"]
    for r in sorted(result, key=lambda r: (order.index(r["task"]), level_value(r["level"]))):
        lines.append(f"| {r['task']} | `{r['level']}` | {seed_span(r['seeds'])} | {100 * r['success']:.0f} % | "
                     f"{r['final_error_median_mm']:.1f} | {r['pushes_mean']:.1f} |")
    return "\n".join(lines) + "\n"


def plot(result: List[Dict[str, Any]], path: Path) -> Optional[str]:
    """Draws success against the level; the reason where it cannot."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return "matplotlib is not installed: no PNG"
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=120)
    for task in dict.fromkeys(r["task"] for r in result):
        pts = sorted((level_value(r["level"]), 100 * r["success"]) for r in result if r["task"] == task)
        ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=task)
    ax.set_xlabel("descriptor level t (0 exact, 1 dinov2-like, 1.16 harsh)")
    ax.set_ylabel("success (%)")
    ax.set_ylim(-5, 105)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    return None


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path, help="rearrange_bench --out folders")
    p.add_argument("--png", type=Path, help="where to draw success against the level")
    args = p.parse_args(argv)
    result = rows([read_run(f) for f in args.runs])
    print(table(result), end="")
    if args.png is not None:
        why = plot(result, args.png)
        if why:
            print(why, file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
