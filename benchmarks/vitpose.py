"""ViTPose on this CPU: per-crop latency of each size, torch eager vs ONNX fp32 vs ONNX int8, flip test off
and on, side by side in one run.

  eager: Pose2D ``vitpose-<size>`` (native torch, float32, ``torch.inference_mode``)
  fp32:  ``vitpose-<size>-onnx`` (onnxruntime + numpy + cv2; exported once before timing, verified
         against torch, cached)
  int8:  ``vitpose-<size>-onnx`` with ``precision="int8"`` (dynamic quantisation of the linear layers)

Each figure is end to end per person: crop (UDP warp), normalisation, the network (both halves of the
flip test in one call when it is on), DARK decoding and the mapping back to the frame — one
``estimate(frame, boxes)`` call on a 1280x720 frame, divided by its number of boxes (1, and ``--crops``
boxes in one call). The best of ``--rounds`` rounds is printed (the machine is shared; the best round is
the least disturbed), the paths alternating within each round. Weights are random (no trained
checkpoint is available offline): speed does not depend on them, keypoints do — the agreement columns
(fp32 vs eager, int8 vs fp32, in pixels of a ~500 px tall person) are only a plumbing check for int8.

    python benchmarks/vitpose.py [--sizes small,base] [--crops 4] [--rounds 3] [--threads N]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from _machine import machine_line

from hipkin_core.plugins import get_registry

FRAME_WH = (1280, 720)
BOX = np.array([500.0, 100.0, 700.0, 620.0])  # a 200x520 person


def timed(action) -> float:
    started = time.perf_counter()
    action()
    return time.perf_counter() - started


def boxes(count: int) -> np.ndarray:
    return np.stack([BOX + [20.0 * i, 0.0, 20.0 * i, 0.0] for i in range(count)])


def run(args: argparse.Namespace) -> None:
    import onnxruntime
    import torch

    torch.set_num_threads(args.threads)
    registry = get_registry()
    frame = np.random.default_rng(0).integers(0, 255, (FRAME_WH[1], FRAME_WH[0], 3), dtype=np.uint8)
    print(machine_line())
    print(
        f"torch {torch.__version__} ({args.threads} threads), onnxruntime {onnxruntime.__version__} "
        f"({args.threads} threads); best of {args.rounds} rounds; ms per crop, end to end"
    )
    batched = f"{args.crops} crops/call"
    header = f"{'size':<6} {'path':<6} {'flip':<5} {'1 crop/call':>12} {batched:>14} {'vs eager (1 crop)':>18}"
    for size in args.sizes:
        stages = {}
        for flip in (False, True):
            common = {"weights": "random", "flip_test": flip, "batch": args.crops}
            stages[("eager", flip)] = registry.get("pose2d", f"vitpose-{size}", **common)
            for precision in ("fp32", "int8"):
                stages[(precision, flip)] = registry.get(
                    "pose2d", f"vitpose-{size}-onnx", precision=precision, threads=args.threads, **common
                )
        started = time.perf_counter()
        for stage in stages.values():
            stage.estimate(frame, boxes(1))  # build, export or quantise (cached), warm up
        print(f"\n{size}: models ready in {time.perf_counter() - started:.0f} s")
        best: dict[tuple[str, bool, int], float] = {}
        for _ in range(args.rounds):
            for key, stage in stages.items():
                for count in (1, args.crops):
                    seconds = timed(lambda stage=stage, count=count: stage.estimate(frame, boxes(count))) / count
                    slot = (*key, count)
                    best[slot] = min(best.get(slot, np.inf), seconds)
        print(header)
        for flip in (False, True):
            for path in ("eager", "fp32", "int8"):
                one, many = best[(path, flip, 1)] * 1e3, best[(path, flip, args.crops)] * 1e3
                ratio = best[("eager", flip, 1)] / best[(path, flip, 1)]
                print(f"{size:<6} {path:<6} {'on' if flip else 'off':<5} {one:>12.1f} {many:>14.1f} {ratio:>17.2f}x")
        group = boxes(args.crops)
        eager, fp32, int8 = (stages[(p, False)].estimate(frame, group) for p in ("eager", "fp32", "int8"))
        onnx_error = np.abs(fp32[..., :2] - eager[..., :2]).max()
        int8_error = np.linalg.norm(int8[..., :2] - fp32[..., :2], axis=-1)
        print(
            f"agreement (flip off, {args.crops} crops): fp32 vs eager max {onnx_error:.4f} px; int8 vs fp32 median "
            f"{np.median(int8_error):.2f} px, max {int8_error.max():.1f} px (random weights: not an accuracy figure)"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="small,base", help="comma-separated: small, base, large (huge: no ONNX)")
    parser.add_argument("--crops", type=int, default=4, help="boxes per estimate call in the batched column")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--cache", type=Path, help="weights cache for the exports (default: a temporary folder)")
    args = parser.parse_args()
    args.sizes = [s.strip() for s in args.sizes.split(",") if s.strip()]
    if args.cache is not None:
        os.environ["HIPKIN_WEIGHTS_DIR"] = str(args.cache)
        run(args)
        return
    with tempfile.TemporaryDirectory(prefix="hipkin-vitpose-bench-") as folder:
        os.environ["HIPKIN_WEIGHTS_DIR"] = folder
        run(args)


if __name__ == "__main__":
    main()
