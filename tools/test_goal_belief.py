"""tools/goal_belief.py on metrics.json files written here."""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import goal_belief  # noqa: E402


def test_rows_group_by_level_and_take_medians(tmp_path: Path) -> None:
    cases = [("exact_0", 0.010, 0.004, 0.005, True), ("exact_1", 0.020, 0.006, 0.009, True),
             ("exact_2", 0.030, 0.008, 0.013, True), ("noisy_0", 0.050, 0.020, 0.030, False)]
    for name, kp, fit, final, ok in cases:
        (tmp_path / name).mkdir()
        (tmp_path / name / "metrics.json").write_text(json.dumps({
            "goal_belief_keypoint_weighted_mean_m": kp, "goal_belief_fit_mean_m": fit,
            "final_error_m": final, "success": ok}))
    (tmp_path / "empty_0").mkdir()
    table = goal_belief.rows(sorted(tmp_path.iterdir()))
    exact = next(r for r in table if r.startswith("| exact"))
    assert "| 3 | 3/3 | 20.0 mm | 6.0 mm | 9.0 mm | 1.00 |" in exact, exact
    noisy = next(r for r in table if r.startswith("| noisy"))
    assert "| 1 | 0/1 | 50.0 mm | 20.0 mm | 30.0 mm | nan |" in noisy, noisy
    assert not any(r.startswith("| empty") for r in table)
