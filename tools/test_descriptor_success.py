"""Tests of tools/descriptor_success.py on hand-written runs (no bench runs)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import descriptor_success as ds  # noqa: E402


def episode(task: str, seed: int, success: bool, final_error_m: float, pushes: int) -> dict:
    return {"task": task, "seed": seed, "success": success, "final_error_m": final_error_m, "pushes": pushes}


def save(folder: Path, line: str, episodes: list) -> Path:
    folder.mkdir()
    (folder / "rearrange_bench.md").write_text(f"{line}| task | dynamics |\n")
    (folder / "rearrange_bench.json").write_text(json.dumps(episodes))
    return folder


def test_levels_come_from_the_line_above_the_table_and_rows_count_per_task_and_level(tmp_path: Path) -> None:
    exact = save(tmp_path / "a", "", [episode("push_single", 0, True, 0.010, 4),
                                      episode("push_single", 1, True, 0.012, 6)])
    dino = save(tmp_path / "b", "Descriptors: `dinov2-like` (DescriptorRealism: ...)\n\n",
                [episode("push_single", 0, True, 0.014, 5), episode("push_single", 1, False, 0.040, 15),
                 episode("push_single", 2, False, 0.030, 15)])
    assert ds.level_of((dino / "rearrange_bench.md").read_text()) == "dinov2-like"
    result = ds.rows([ds.read_run(dino), ds.read_run(exact)])
    text = ds.table(result).splitlines()
    # Exact sorts first (level 0) whatever the order of the folders.
    assert text[2] == "| push_single | `exact` | 2 (0–1) | 100 % | 11.0 | 5.0 |"
    assert text[3] == "| push_single | `dinov2-like` | 3 (0–2) | 33 % | 30.0 | 11.7 |"
    assert ds.level_value("0.5") == 0.5
    assert ds.seed_span([0, 2]) == "2 (0, 2)"
