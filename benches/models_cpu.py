#!/usr/bin/env python3
"""CPU cost of the perception models (d3fields.models) at their real sizes.

    python3 benches/models_cpu.py                       # every case, 1 warm-up + 3 timed runs
    python3 benches/models_cpu.py --cases dinov2_vits14 --repeats 1 --warmup 0

The compute of a network does not depend on its weights, so each model is
built at its real architecture with random weights (nothing downloaded) and
timed through the same d3fields.models code a user runs:

* ``dinov2_vits14`` / ``dinov2_vitl14``: ``Dinov2Features.frame`` on
  ``--views`` (4) RGB views of ``--height`` × ``--width`` (480 × 640) at
  10 px per patch (a 48 × 64 patch grid, a 672 × 896 network input per
  view), all views in one batched pass; ViT-S/14 = 384 channels, 12 layers,
  6 heads; ViT-L/14 = 1024 channels, 24 layers, 16 heads;
* ``sam_vitb``: SAM ViT-B (768 channels, 12 layers, 1024-px input) masks for
  3 boxes on one view (image encoder + prompt encoder + mask decoder +
  upsampling, ``GroundedSam``'s box segmenter);
* ``gdino_swint``: Grounding DINO at the grounding-dino-tiny architecture
  (Swin-T, BERT-base, 6 + 6 layers, 900 queries; the processor's 800-px
  short side) on one view with two prompts.

Each case runs in its own subprocess, so its peak resident memory
(``resource.getrusage(RUSAGE_SELF).ru_maxrss``, which includes the Python,
torch and transformers baseline, also reported) is its own. Prints a
markdown table and writes ``--out`` (JSON). Seconds per frame are the median
of ``--repeats`` runs after ``--warmup`` runs; torch uses its default
number of threads (the cores) unless ``--threads`` is given.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Dict, List

CASES = ["dinov2_vits14", "dinov2_vitl14", "sam_vitb", "gdino_swint"]
DINOV2 = {
    "dinov2_vits14": dict(hidden_size=384, num_hidden_layers=12, num_attention_heads=6),
    "dinov2_vitl14": dict(hidden_size=1024, num_hidden_layers=24, num_attention_heads=16),
}


def rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def machine() -> str:
    model = platform.processor() or "?"
    try:
        for line in open("/proc/cpuinfo", encoding="utf-8"):
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} logical CPUs"


def build(case: str, args: argparse.Namespace) -> tuple:
    """(what, run) for one case: run() does one frame."""
    import numpy as np
    import torch

    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    from d3fields import models

    if case in DINOV2:
        from transformers import Dinov2Config, Dinov2Model

        model = Dinov2Model(Dinov2Config(patch_size=14, image_size=518, mlp_ratio=4, **DINOV2[case])).eval()
        features = models.Dinov2Features(model)
        images = [rng.integers(0, 256, (args.height, args.width, 3)).astype(np.uint8) for _ in range(args.views)]
        rows, cols = features.grid(args.height, args.width)

        def run() -> None:
            out = features.frame(images)
            assert out[0].shape == (rows, cols, model.config.hidden_size)

        return f"{args.views} views {args.height}×{args.width}, grid {rows}×{cols}", run
    if case == "sam_vitb":
        from transformers import SamConfig, SamImageProcessorPil, SamModel, SamProcessor

        model = SamModel(SamConfig()).eval()  # the default vision config is ViT-B
        assert model.config.vision_config.hidden_size == 768 and model.config.vision_config.num_hidden_layers == 12
        segment = models._sam(model, SamProcessor(image_processor=SamImageProcessorPil()), "cpu")
        image = rng.integers(0, 256, (args.height, args.width, 3)).astype(np.uint8)
        boxes = np.array([[100, 100, 200, 220], [300, 50, 420, 200], [50, 300, 250, 460]], np.float32)

        def run() -> None:
            assert segment(image, boxes).shape == (3, args.height, args.width)

        return f"1 view {args.height}×{args.width}, 3 boxes", run
    if case == "gdino_swint":
        import tempfile

        from transformers import (
            BertTokenizer,
            GroundingDinoConfig,
            GroundingDinoForObjectDetection,
            GroundingDinoImageProcessorPil,
            GroundingDinoProcessor,
        )

        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "crates" / "d3fields-py" / "tests"))
        import tiny_models

        vocab = Path(tempfile.mkdtemp()) / "vocab.txt"
        vocab.write_text("\n".join(tiny_models.bert_vocab()) + "\n", encoding="utf-8")
        config = GroundingDinoConfig(
            backbone_config=dict(model_type="swin", out_features=["stage2", "stage3", "stage4"]),
            text_config=dict(model_type="bert"),
        )
        model = GroundingDinoForObjectDetection(config).eval()
        processor = GroundingDinoProcessor(image_processor=GroundingDinoImageProcessorPil(), tokenizer=BertTokenizer(vocab=str(vocab)))
        detect = models._grounding_dino(model, processor, "cpu")
        image = rng.integers(0, 256, (args.height, args.width, 3)).astype(np.uint8)

        def run() -> None:
            detect(image, ["mug", "shoe"], models.BOX_THRESHOLD, models.TEXT_THRESHOLD)

        return f"1 view {args.height}×{args.width}, 2 prompts", run
    raise SystemExit(f"unknown case {case!r}; cases: {', '.join(CASES)}")


def one(case: str, args: argparse.Namespace) -> Dict[str, Any]:
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    import transformers

    baseline = rss_mib()
    t = time.perf_counter()
    what, run = build(case, args)
    built_s = time.perf_counter() - t
    for _ in range(args.warmup):
        run()
    times: List[float] = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        run()
        times.append(time.perf_counter() - t)
    return {
        "case": case,
        "what": what,
        "seconds_per_frame": statistics.median(times),
        "runs_s": times,
        "build_s": built_s,
        "peak_rss_mib": rss_mib(),
        "baseline_rss_mib": baseline,
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "transformers": transformers.__version__,
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", default=",".join(CASES), help=f"comma-separated, of {', '.join(CASES)}")
    p.add_argument("--views", type=int, default=4)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--warmup", type=int, default=1)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    p.add_argument("--out", type=Path, default=Path("out/models_cpu.json"))
    p.add_argument("--one", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.one:
        print(json.dumps(one(args.one, args)))
        return 0
    passthrough = [f"--views={args.views}", f"--height={args.height}", f"--width={args.width}",
                   f"--warmup={args.warmup}", f"--repeats={args.repeats}", f"--threads={args.threads}"]
    results = []
    for case in args.cases.split(","):
        r = subprocess.run([sys.executable, __file__, "--one", case, *passthrough], capture_output=True, text=True)
        if r.returncode != 0:
            print(r.stdout + r.stderr, file=sys.stderr)
            return r.returncode
        results.append(json.loads(r.stdout.strip().splitlines()[-1]))
        print(f"{case}: {results[-1]['seconds_per_frame']:.2f} s per frame", file=sys.stderr)
    load = os.getloadavg()
    print(f"\n{machine()}, torch {results[0]['torch']} ({results[0]['cpu_capability']}, {results[0]['threads']} threads), "
          f"transformers {results[0]['transformers']}; load average at the end {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}\n")
    print("| model (random weights, real size) | input | s per frame (median) | peak RSS (of which baseline) |")
    print("|---|---|---|---|")
    for r in results:
        runs = ", ".join(f"{t:.2f}" for t in r["runs_s"])
        print(f"| {r['case']} | {r['what']} | **{r['seconds_per_frame']:.2f}** ({runs}) | "
              f"{r['peak_rss_mib']:.0f} MiB ({r['baseline_rss_mib']:.0f}) |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"machine": machine(), "loadavg": load, "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
