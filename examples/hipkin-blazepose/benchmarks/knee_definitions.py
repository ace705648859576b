"""Which knee angle to take from BlazePose, and what dropping its unreliable legs does: the sample clip's
walking criteria per variant, all from one BlazePose run.

One chain run on 1.4-6.9 s of the sample clip (the window of tests/test_sample_clip.py): ``yolov8-onnx``
→ ``iou`` (``select="moving"``) → ``blazepose`` (image landmarks with BlazePose's own leg labels:
``leg_identity="model"``) + ``blazepose-3d`` (world landmarks, ``unreliable_legs="keep"``). Then, from
those landmarks:

  world sagittal     ``sagittal`` on the world landmarks (the package's chain)
  world paper-3d     the unsigned 3D angle between thigh and shank (``paper-3d``)
  world x-y          ``sagittal-2d`` on the world landmarks' x and y: their depth z left out
  image sagittal-2d  ``sagittal-2d`` on the image landmarks after the core's continuity leg identity
                     (the default chain's angle definition)

each with the legs as BlazePose gave them (``keep``) and with the frames of unreliable leg labels dropped
(``drop``: :mod:`hipkin_blazepose.legs`), and, where the core has it (:mod:`hipkin_core.far_leg`), the
far-leg step on the dropped world sagittal. All filtered with ``savgol`` 0.3 s. Printed per variant:
knee flexion percentiles (5, 50, 95) per side, the swing peaks (prominence 15 deg, 0.4 s apart, interior
gaps up to 0.1 s bridged), the peak period and the left peaks' phases in the right knee's cycle, and
whether the two criteria hold (peaks within 40-75 deg; period 0.8-1.6 s and every phase within 0.15 of
0.5). Sensitivity checks: ``--margin`` sets the crop's margin of both stages (default 1.25, the
stages' own), ``--mode video`` runs MediaPipe's video mode (``blazepose-video`` and
``blazepose-3d`` with ``mode="video"``). Run in the hipkin-blazepose environment::

    .venv-blazepose/bin/python examples/hipkin-blazepose/benchmarks/knee_definitions.py [--margin 1.5] [--mode video]
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np
from _clip import SAMPLE, alternation, detector_onnx, machine_line, stride_peaks
from hipkin_core.containers import JointAngles, Keypoints2D, Keypoints3D
from hipkin_core.labelling import LabellingChain, LabellingConfig
from hipkin_core.leg_identity import correct_leg_identity
from hipkin_core.plugins import get_registry
from hipkin_core.video import VideoFile

from hipkin_blazepose.legs import drop_lower_legs, unreliable_legs

START_S, STOP_S = 1.4, 6.9
SIDES = ("left", "right")


def label(video: VideoFile, margin: float, mode: str):
    config = LabellingConfig.model_validate(
        {
            "detector": {"name": "yolov8-onnx", "params": {"weights": str(detector_onnx()), "threads": 1}},
            "tracker": {"name": "iou", "params": {"select": "moving"}},
            "pose2d": {"name": "blazepose" if mode == "image" else "blazepose-video", "params": {"margin": margin}},
            "pose3d": {"name": "blazepose-3d", "params": {"unreliable_legs": "keep", "margin": margin, "mode": mode}},
            "angles": "sagittal",
            "filter": False,
            "leg_identity": "model",
        }
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return LabellingChain.from_config(config).run(video)


def world_xy(poses: Keypoints3D, image_size: tuple[int, int]) -> Keypoints2D:
    """The world landmarks' x and y (mm; x right, y down as image pixels) as 2D keypoints, depth left out."""
    values = np.concatenate([1000.0 * poses.positions[..., :2], poses.scores[..., None]], axis=-1)
    return Keypoints2D(values, poses.layout, fps=poses.fps, image_size=image_size, times=poses.times)


def dropped_3d(poses: Keypoints3D, frames: np.ndarray) -> Keypoints3D:
    positions, scores = drop_lower_legs(poses.positions, poses.scores, poses.layout, frames)
    return Keypoints3D(
        positions, poses.layout, fps=poses.fps, units=poses.units, frame=poses.frame,
        root_relative=poses.root_relative, times=poses.times, scores=scores,
    )  # fmt: skip


def dropped_2d(keypoints: Keypoints2D, frames: np.ndarray) -> Keypoints2D:
    xyz = np.concatenate([keypoints.xy, np.zeros(keypoints.xy.shape[:2] + (1,))], axis=-1)
    xyz, scores = drop_lower_legs(xyz, keypoints.scores, keypoints.layout, frames)
    values = np.concatenate([xyz[..., :2], scores[..., None]], axis=-1)
    return Keypoints2D(
        values, keypoints.layout, fps=keypoints.fps, image_size=keypoints.image_size, times=keypoints.times
    )


def variants(labels) -> dict[str, JointAngles]:
    registry = get_registry()
    extract = {name: registry.get("angles", name) for name in ("sagittal", "paper-3d", "sagittal-2d")}
    own_2d, poses = labels.keypoints2d, labels.keypoints3d
    frames = unreliable_legs(own_2d).frames
    corrected_2d = correct_leg_identity(own_2d)[0]
    size = labels.track.image_size
    out = {}
    for legs, poses_, image in (
        ("keep", poses, corrected_2d),
        ("drop", dropped_3d(poses, frames), dropped_2d(corrected_2d, frames)),
    ):
        out[f"world sagittal, {legs}"] = extract["sagittal"].extract(poses_)
        out[f"world paper-3d, {legs}"] = extract["paper-3d"].extract(poses_)
        out[f"world x-y, {legs}"] = extract["sagittal-2d"].extract(world_xy(poses_, size))
        out[f"image sagittal-2d, {legs}"] = extract["sagittal-2d"].extract(image)
    try:
        from hipkin_core.far_leg import fill_hidden_leg
        from hipkin_core.label_confidence import near_side
    except ImportError:
        pass
    else:
        near = near_side(None, dropped_3d(poses, frames))[0]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out["world sagittal, drop + core far-leg"] = fill_hidden_leg(out["world sagittal, drop"], near)[0]
    smooth = registry.get("filter", "savgol", window_s=0.3)
    return {name: smooth.apply(angles) for name, angles in out.items()}


def summary(angles: JointAngles) -> list[str]:
    knees = {side: angles.values[:, angles.columns.index(f"{side}_knee_flexion")] for side in SIDES}
    peaks = {side: stride_peaks(angles.times, knees[side]) for side in SIDES}
    lines = []
    for side in SIDES:
        p5, p50, p95 = np.nanpercentile(knees[side], [5, 50, 95])
        shown = ", ".join(f"{t:.2f} s {v:.1f}°" for t, v in zip(*peaks[side]))
        lines.append(f"{side} knee p5/p50/p95 {p5:.1f}/{p50:.1f}/{p95:.1f}°; peaks {shown}")
    heights = np.concatenate([peaks[side][1] for side in SIDES])
    in_range = bool(((heights >= 40) & (heights <= 75)).all())
    period, phases = alternation(peaks["left"][0], peaks["right"][0])
    alternating = bool(0.8 <= period <= 1.6 and (np.abs(phases - 0.5) <= 0.15).all())
    lines.append(
        f"peak period {period:.2f} s, left phases {' '.join(f'{p:.2f}' for p in phases)}; criteria: peaks 40-75° "
        f"{'PASS' if in_range else 'fail'}, alternate {'PASS' if alternating else 'fail'}"
    )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--video", type=Path, default=SAMPLE)
    parser.add_argument("--margin", type=float, default=1.25, help="the crop's margin (a sensitivity check)")
    parser.add_argument("--mode", choices=("image", "video"), default="image", help="MediaPipe's mode")
    args = parser.parse_args()
    print(machine_line())
    started = time.perf_counter()
    labels = label(VideoFile(args.video, start_s=START_S, stop_s=STOP_S), args.margin, args.mode)
    seconds, legs = time.perf_counter() - started, unreliable_legs(labels.keypoints2d)
    print(
        f"{args.video.name} {START_S}-{STOP_S} s, crop margin {args.margin}, {args.mode} mode: {len(labels.track)} "
        f"frames, chain "
        f"{seconds:.1f} s; unreliable leg "
        f"labels in {legs.describe(labels.track.times)}"
    )
    for name, angles in variants(labels).items():
        print(f"- {name}:\n    " + "\n    ".join(summary(angles)))


if __name__ == "__main__":
    main()
