"""Tests of tools/figures.py: that a results file holds exactly what the
run saved (criterion's estimates, the benchmark's episodes), names its
machine, and that the README's and the index's generated blocks are
replaced and nothing else. The benches themselves are not run here (they
take minutes); `make figures` runs them."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Dict, List

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import figures  # noqa: E402


def save_estimate(home: Path, group: str, function: str | None, value: str | None, median_ns: float,
                  low_ns: float, high_ns: float, throughput: Dict[str, int] | None = None) -> None:
    """A benchmark as criterion 0.8 saves it under CRITERION_HOME."""
    d = home / group.replace(" ", "_") / (function or value or "x").replace(" ", "_") / "new"
    d.mkdir(parents=True)
    (d / "benchmark.json").write_text(json.dumps({
        "group_id": group, "function_id": function, "value_str": value, "throughput": throughput,
        "full_id": f"{group}/{function or value}", "directory_name": str(d.parent), "title": group}))
    ci = {"confidence_level": 0.95, "lower_bound": low_ns, "upper_bound": high_ns}
    est = {k: {"point_estimate": median_ns * f, "standard_error": 1.0, "confidence_interval": ci}
           for k, f in (("mean", 1.1), ("median", 1.0), ("std_dev", 0.01))}
    (d / "estimates.json").write_text(json.dumps(est))


def test_read_criterion_takes_the_saved_medians_and_their_intervals(tmp_path: Path) -> None:
    save_estimate(tmp_path, "W1 geometry pass (1.925 M points)", None, "Avx512", 12.5e6, 12.0e6, 13.1e6,
                  {"Elements": 1_925_000})
    save_estimate(tmp_path, "W1 geometry pass (1.925 M points)", None, "Scalar", 80e6, 79e6, 82e6)
    save_estimate(tmp_path, "mppi", "gnn_k128_push5", None, 0.2512e9, 0.25e9, 0.26e9)
    # An old run's "base" estimates are not this run's: never read.
    new = tmp_path / "mppi" / "gnn_k128_push5" / "new"
    old = new.parent / "base"
    old.mkdir()
    (old / "benchmark.json").write_text((new / "benchmark.json").read_text())
    (old / "estimates.json").write_text((new / "estimates.json").read_text().replace("251200000", "999"))
    rows = figures.read_criterion(tmp_path)
    assert len(rows) == 3
    got = {(r["group"], r["function"]): r["median_ns"] for r in rows}
    assert got == {("W1 geometry pass (1.925 M points)", "Avx512"): 12.5e6,
                   ("W1 geometry pass (1.925 M points)", "Scalar"): 80e6,
                   ("mppi", "gnn_k128_push5"): 0.2512e9}
    table = figures.criterion_tables(rows)
    assert "| Avx512 | 12.5 ms | 12 ms – 13.1 ms | 1.54e+08 elements/s |" in table
    assert "| gnn_k128_push5 | 251 ms | 250 ms – 260 ms |  |" in table
    assert table.count("**W1 geometry pass (1.925 M points)**") == 1


@pytest.mark.parametrize("ns,text", [(950.0, "950 ns"), (1500.0, "1.5 µs"), (2.5e6, "2.5 ms"), (3.21e9, "3.21 s")])
def test_fmt_time_picks_the_unit(ns: float, text: str) -> None:
    assert figures.fmt_time(ns) == text


def test_simd_level_follows_the_kernels_rule() -> None:
    assert figures.simd_of_flags("fma avx2 f16c avx512f avx512bw".split()) == "avx512"
    assert figures.simd_of_flags("fma avx2 f16c".split()) == "avx2"
    assert figures.simd_of_flags("avx2 f16c".split()) == "scalar"  # no FMA: the AVX2 kernels need it
    assert figures.simd_of_flags([]) == "scalar"


def test_machine_slug_names_model_family_and_level() -> None:
    m = {"model_name": "AMD EPYC", "family": "26", "model": "2", "simd_detected": "avx512", "simd": "avx512"}
    assert figures.machine_slug(m) == "amd-epyc-f26m2-avx512"
    m = {"model_name": "Intel(R) Xeon(R) CPU @ 2.00GHz", "family": "6", "model": "85",
         "simd_detected": "avx512", "simd": "avx2"}
    assert figures.machine_slug(m) == "intel-xeon-f6m85-avx512-at-avx2"


def test_replace_between_keeps_the_rest_and_needs_the_markers() -> None:
    text = f"intro\n{figures.HEADLINE_START}\nold\n{figures.HEADLINE_END}\noutro\n"
    new = figures.replace_between(text, figures.HEADLINE_START, figures.HEADLINE_END,
                                  f"{figures.HEADLINE_START}\nnew\n{figures.HEADLINE_END}")
    assert new == f"intro\n{figures.HEADLINE_START}\nnew\n{figures.HEADLINE_END}\noutro\n"
    with pytest.raises(SystemExit):
        figures.replace_between("no markers", figures.HEADLINE_START, figures.HEADLINE_END, "x")


def episode(task: str, seed: int, success: bool, dynamics: str = "gnn", ids: str = "sim") -> Dict[str, Any]:
    return {"task": task, "dynamics": dynamics, "ids": ids, "seed": seed, "success": success}


def test_headline_counts_this_runs_episodes_and_names_the_machine() -> None:
    m = {"model_name": "AMD EPYC", "family": "26", "model": "2", "cpus": "2", "simd": "avx512"}
    crit = [{"group": "tracking frame (4 instances x 100 keypoints, C = 1024, 100 iterations)",
             "function": "Tracker::step", "median_ns": 25e6}]
    eps = [episode("push_single", 0, True), episode("push_single", 1, False), episode("shoe_row", 0, True, "rigid"),
           episode("push_single", 0, True, "sim")]  # the oracle's row is not the headline's
    table = figures.headline(m, "2026-12-24, commit abc", crit, eps, {}, "docs/results/x.md")
    assert "| one tracking frame, 4 instances × 100 keypoints | 25 ms = 40.0 frames/s |" in table
    assert ("| rearrangement successes (pushes: learned dynamics; pick-and-place: rigid; the simulator's ids; seeds 0–1) | "
            "`push_single` 1/2, `shoe_row` 1/1 |") in table
    assert "AMD EPYC (family 26, model 2), 2 CPUs, SIMD level avx512; 2026-12-24, commit abc" in table
    # Rows the run did not measure are left out, not carried over.
    assert "MPPI" not in table and "Open3D" not in table


def test_main_writes_the_file_the_readme_and_the_index_from_the_run(tmp_path: Path,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    repo = tmp_path / "repo"
    (repo / "docs" / "results").mkdir(parents=True)
    (repo / "README.md").write_text(f"# x\n{figures.HEADLINE_START}\nstale\n{figures.HEADLINE_END}\nend\n")
    (repo / "docs" / "results.md").write_text(f"# R\n{figures.INDEX_START}\n{figures.INDEX_END}\ntail\n")
    (repo / "docs" / "results" / "earlier.md").write_text("# Earlier figures, copied by hand\n")
    monkeypatch.setattr(figures, "REPO", repo)
    monkeypatch.setattr(figures, "lscpu", lambda: {"Model name": "AMD EPYC", "CPU family": "26", "Model": "2",
                                                    "CPU(s)": "2", "Flags": "fma avx2 f16c avx512f"})
    calls: List[str] = []

    def fake_rearrange(args: argparse.Namespace, env: Dict[str, str], work: Path, log: Any) -> Any:
        calls.append(f"seeds={args.seeds} tasks={args.tasks}")
        return "## Rearrangement\n\n| task | success |\n", [episode("push_single", 0, True)]

    monkeypatch.setattr(figures, "part_rearrange", fake_rearrange)
    assert figures.main(["--parts", "rearrange", "--seeds", "1", "--tasks", "push_single", "--readme",
                         "--out", str(repo / "docs" / "results")]) == 0
    assert calls == ["seeds=1 tasks=push_single"]
    written = (repo / "docs" / "results" / "amd-epyc-f26m2-avx512.md").read_text()
    assert written.startswith("# Figures: AMD EPYC, family 26 model 2, avx512\n")
    assert "CPU family 26, model 2" in written and "## Rearrangement" in written
    readme = (repo / "README.md").read_text()
    assert "stale" not in readme and readme.endswith("\nend\n")
    assert "seeds 0–0) | `push_single` 1/1 |" in readme
    index = (repo / "docs" / "results.md").read_text()
    assert "- [amd-epyc-f26m2-avx512.md](results/amd-epyc-f26m2-avx512.md): AMD EPYC, family 26" in index
    assert "earlier.md" not in index and index.endswith("\ntail\n")


def test_unknown_parts_and_benches_are_refused() -> None:
    with pytest.raises(SystemExit):
        figures.parse(["--parts", "criterion,nope"])
    with pytest.raises(SystemExit):
        figures.parse(["--seeds", "0"])
    assert "field" in figures.bench_names() and "representation" in figures.bench_names()
