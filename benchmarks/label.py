"""End-to-end ``hipkin label`` frames/s on this CPU, with the split per stage.

Chains (built exactly as ``hipkin label`` builds them, :func:`hipkin_core.cli_label.build_chain`):

  default        the offline default preset: yolov8 (shipped YOLO11n-pose weights) → iou → blazepose-heavy
                 (LiteRT; its fallback yolo-pose where the BlazePose files are absent) → sagittal-2d → savgol
  blazepose-heavy / blazepose-full
                 the default preset with BlazePose GHUM heavy / full named explicitly (no fallback)
  yolo-flip / default-noflip
                 the default preset with yolo-pose (YOLO11n-pose, the fallback) with / without its flip test
  paper          ``--preset paper --allow-random-weights``: ViTPose-B with random weights (torch), and the
                 stand-ins the command runs where the paper's weights are absent here (yolov8n → the shipped
                 YOLO11n-pose, the official VideoPose3D → the shipped sim lifter; the lifter is 64 channels,
                 not the official 1024, so its share is smaller than the paper's would be)
  paper-onnx     the same with the ONNX stages: yolov8-onnx, vitpose-base-onnx (random weights, exported once
                 and cached before timing), videopose3d-onnx
  paper-fullsize / paper-onnx-fullsize
                 paper / paper-onnx with a lifter of the official size (1024 channels, receptive field 243,
                 COCO-17 in; random weights written in the official checkpoint layout, and its verified ONNX
                 export) instead of the 64-channel sim lifter: the lifter's real share of the paper chain

Each run labels the first ``--frames`` frames of the video (no cache, so every model runs), then writes
the outputs as the command does (CSV, .mot, provenance, plot; overlay unless ``--no-overlay``). The
split: time inside each stage's calls (detect_batch, track, estimate_batch, lift, extract, apply),
``decode + glue`` = the driver's run minus those (video decoding, crops handled outside the models,
checks), ``outputs`` = writing the files. Weights are random where named: speed does not depend on them.

    python benchmarks/label.py [VIDEO] [--frames 60] [--chains default,yolo-flip,...] [--no-overlay]
"""

from __future__ import annotations

import argparse
import atexit
import functools
import shutil
import tempfile
import time
import warnings
from collections import defaultdict
from pathlib import Path

from _machine import machine_line

from hipkin_core.cli_label import build_chain, build_config, write_outputs
from hipkin_core.video import VideoFile

SAMPLE = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "sports2d_demo.mp4"
METHODS = {
    "detector": "detect_batch",
    "tracker": "track",
    "pose2d": "estimate_batch",
    "lifter": "lift",
    "angles": "extract",
    "filter": "apply",
}
CHAINS = {
    "default": ("default", {}),
    "yolo-flip": ("default", {"pose2d": "yolo-pose"}),
    "default-noflip": ("default", {"pose2d": "yolo-pose"}),
    "blazepose-heavy": ("default", {"pose2d": "blazepose-heavy"}),
    "blazepose-full": ("default", {"pose2d": "blazepose-full"}),
    "paper": ("paper", {}),
    "paper-onnx": ("paper", {"detector": "yolov8-onnx", "pose2d": "vitpose-base-onnx", "lifter": "videopose3d-onnx"}),
    "paper-fullsize": ("paper", {}),
    "paper-onnx-fullsize": (
        "paper",
        {"detector": "yolov8-onnx", "pose2d": "vitpose-base-onnx", "lifter": "videopose3d-onnx"},
    ),
}
ONNX_STAND_INS = ["detector.weights=yolo11n-pose", "pose2d.weights=random"]
#: yolo-pose named on the command line gets the preset's settings except the fallback's: set them here.
EXTRA_SETS = {
    "yolo-flip": ["pose2d.weights=yolo11n-pose", "pose2d.flip_test=true"],
    "default-noflip": ["pose2d.weights=yolo11n-pose", "pose2d.flip_test=false"],
}


@functools.cache
def fullsize_lifter() -> tuple[Path, Path]:
    """A VideoPose3D of the official size with random weights, in the official checkpoint layout (the COCO
    checkpoint's name, so it takes COCO-17), and its verified ONNX export (written once per run)."""
    import torch

    from hipkin_plugins.lifters.architecture import TemporalConfig
    from hipkin_plugins.lifters.checkpoint import save_official
    from hipkin_plugins.lifters.model import TemporalModel
    from hipkin_plugins.lifters.onnx_export import export_lifter_onnx

    torch.manual_seed(0)
    model = TemporalModel(TemporalConfig(filter_widths=(3, 3, 3, 3, 3), channels=1024))
    folder = Path(tempfile.mkdtemp(prefix="hipkin-bench-lifter-"))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    checkpoint = save_official(folder / "pretrained_h36m_detectron_coco.bin", model.state_dict(), epoch=1)
    return checkpoint, export_lifter_onnx(checkpoint, folder / "fullsize.onnx")


def chain_sets(name: str) -> list[str]:
    """The ``--set`` assignments of a benchmark chain (stand-in weights, the lifter of the official size)."""
    sets = list(EXTRA_SETS.get(name, []))
    if name.startswith("paper-onnx"):
        sets += ONNX_STAND_INS
    if name == "paper-onnx":
        sets.append("lifter.weights=videopose3d-sim")
    if name.endswith("-fullsize"):
        checkpoint, onnx = fullsize_lifter()
        sets.append(f"lifter.weights={onnx if 'onnx' in name else checkpoint}")
    return sets


def timed_chain(name: str, frames: int, fps: float):
    preset, names = CHAINS[name]
    sets = chain_sets(name)
    config = build_config(preset, None, {role: names.get(role) for role in METHODS} | {"pose3d": None}, sets)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chain, notes = build_chain(config, allow_random_weights=True)
    spent: dict[str, float] = defaultdict(float)
    for role, method in METHODS.items():
        entry = chain.stages.get(role)
        if entry is None:
            continue
        original = getattr(entry.stage, method)

        @functools.wraps(original)
        def wrapper(*args, _original=original, _role=role, **kwargs):
            started = time.perf_counter()
            try:
                return _original(*args, **kwargs)
            finally:
                spent[_role] += time.perf_counter() - started

        setattr(entry.stage, method, wrapper)
    return chain, notes, spent


def warm(chain, video: Path) -> None:
    """One short run first: model loading, ONNX export/session start-up and first-call costs stay out."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chain.run(VideoFile(video, stop_s=0.3))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("video", nargs="?", type=Path, default=SAMPLE)
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--chains", default=",".join(CHAINS))
    parser.add_argument("--no-overlay", action="store_true")
    args = parser.parse_args()
    print(machine_line())
    probe = VideoFile(args.video)
    stop = args.frames / probe.fps
    print(
        f"video: {args.video.name}, {probe.image_size[0]}x{probe.image_size[1]} at {probe.fps:g} fps; "
        f"first {args.frames} frames"
    )
    for name in args.chains.split(","):
        chain, notes, spent = timed_chain(name, args.frames, probe.fps)
        warm(chain, args.video)
        spent.clear()
        clip = VideoFile(args.video, stop_s=stop)
        started = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            labels = chain.run(clip)
        ran = time.perf_counter() - started
        with tempfile.TemporaryDirectory() as folder:
            written = time.perf_counter()
            write_outputs(Path(folder), clip, labels, {"benchmark": name}, overlay=not args.no_overlay)
            outputs = time.perf_counter() - written
        total = ran + outputs
        count = len(labels.track)
        split = {role: seconds for role, seconds in spent.items()}
        split["decode + glue"] = ran - sum(spent.values())
        split["outputs" + (" (no overlay)" if args.no_overlay else " (incl. overlay)")] = outputs
        print(f"\n{name}: {chain!r}")
        for item in notes["substituted"]:
            print(f"  stand-in: {item['role']} {item['stage']} ran {item['ran']} (wanted {item['wanted']})")
        print(f"  {count} frames in {total:.2f} s = {count / total:.2f} frames/s end to end "
              f"({count / ran:.2f} frames/s without the outputs)")  # fmt: skip
        for role, seconds in split.items():
            print(
                f"  {role:<26} {seconds:7.2f} s  {1000 * seconds / count:8.1f} ms/frame  {100 * seconds / total:5.1f} %"
            )


if __name__ == "__main__":
    main()
