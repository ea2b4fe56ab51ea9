"""How far the goal the loop matched is from the true one, against how the
episode ended: a table over `rearrange --out DIR` runs (their metrics.json).

    for s in 0 1 2; do cargo run --release --example rearrange -- --task push_single --seed $s \\
        --descriptors dinov2-like --no-record --out out/belief/dinov2-like_$s; done
    python3 tools/goal_belief.py out/belief/*

Per run the level is the directory name's prefix before the last `_`
(`dinov2-like_3` -> `dinov2-like`). Prints one Markdown row per level: runs,
successes, and the medians of the keypoints' weighted goal error, the rigid
fit's goal error and the final error (mm), plus the correlation between the
fit's goal error and the final error over the runs.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Dict, List


def rows(dirs: List[Path]) -> List[str]:
    by_level: Dict[str, List[dict]] = {}
    for d in dirs:
        m = d / "metrics.json"
        if not m.is_file():
            continue
        level = d.name.rsplit("_", 1)[0]
        by_level.setdefault(level, []).append(json.loads(m.read_text()))
    out = ["| level | runs | success | goal error per keypoint (median) | goal error of the rigid fit (median) "
           "| final error (median) | corr(fit goal error, final error) |", "|---|---:|---:|---:|---:|---:|---:|"]
    for level, runs in by_level.items():
        runs = [r for r in runs if r.get("goal_belief_fit_mean_m") is not None]
        if not runs:
            continue
        kp = [r["goal_belief_keypoint_weighted_mean_m"] * 1e3 for r in runs]
        fit = [r["goal_belief_fit_mean_m"] * 1e3 for r in runs]
        final = [r["final_error_m"] * 1e3 for r in runs]
        corr = statistics.correlation(fit, final) if len(runs) > 2 and len(set(fit)) > 1 and len(set(final)) > 1 else float("nan")
        out.append(f"| {level} | {len(runs)} | {sum(r['success'] for r in runs)}/{len(runs)} | "
                   f"{statistics.median(kp):.1f} mm | {statistics.median(fit):.1f} mm | {statistics.median(final):.1f} mm | "
                   f"{corr:.2f} |")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dirs", nargs="+", type=Path)
    print("\n".join(rows(ap.parse_args().dirs)))


if __name__ == "__main__":
    main()
