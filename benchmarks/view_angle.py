"""How far from side-on a single camera may be for ``sagittal-2d``: angle error and the view cue by azimuth.

``sagittal-2d`` takes the image plane for the sagittal plane. On the simulator (AB and SK walkers, 1 m/s,
the chain model's body proportions) a camera at 3.5 m, 1 m high, aimed at the pelvis, is placed at
azimuths from the walking direction of 90° (side-on) down to 0° (in front). Per azimuth: the
``sagittal-2d`` RMSE (deg) against ``sagittal`` on the exact 3D keypoints — on the exact projections
(the view's own error) and with the right-side view's ViTPose-base error model — and the view cue the
extractor checks (:func:`hipkin_plugins.angles.view_check.view_cue`): the median over the trial of the
2D shoulder width over the 2D trunk length.

    python benchmarks/view_angle.py [--seeds 3] [--duration 10]
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_line  # noqa: E402

from hipkin_core.plugins import get_registry  # noqa: E402
from hipkin_plugins.angles.view_check import ViewAngleWarning, view_cue  # noqa: E402
from hipkin_plugins.sensors.simulator.cameras import (  # noqa: E402
    DEFAULT_CAMERA_HEIGHT_M,
    DEFAULT_DISTANCE_M,
    PELVIS_HEIGHT_FRACTION,
    Camera,
    error_model_for_view,
    simulate_keypoints2d,
    simulate_keypoints3d,
)
from hipkin_plugins.sensors.simulator.chain import forward_kinematics  # noqa: E402
from hipkin_plugins.sensors.simulator.gait import simulate_gait  # noqa: E402
from hipkin_plugins.sensors.simulator.protocols import SpeedProfile  # noqa: E402
from hipkin_plugins.sensors.simulator.subjects import random_subject  # noqa: E402

FPS = 30.0
AZIMUTHS_DEG = (90, 80, 70, 60, 50, 45, 30, 15, 0)


def camera_at(azimuth_deg: float, height_m: float) -> Camera:
    azimuth = np.radians(azimuth_deg)
    position = (DEFAULT_DISTANCE_M * np.cos(azimuth), DEFAULT_CAMERA_HEIGHT_M, DEFAULT_DISTANCE_M * np.sin(azimuth))
    target = (0.0, PELVIS_HEIGHT_FRACTION * height_m, 0.0)
    return Camera(name=f"azimuth {azimuth_deg:g}", position=tuple(float(v) for v in position), target=target)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="walkers per gait type")
    parser.add_argument("--duration", type=float, default=10.0, help="trial length in seconds")
    args = parser.parse_args(argv)
    print(machine_line())
    print(f"trials: {args.seeds} seeds × AB/SK, {args.duration:g} s at 1 m/s, {FPS:g} fps; camera 3.5 m, 1 m high")
    warnings.simplefilter("ignore", ViewAngleWarning)  # expected: the views turn away from side-on
    registry = get_registry()
    sagittal, sagittal_2d = registry.get("angles", "sagittal"), registry.get("angles", "sagittal-2d")
    rows: dict[float, dict[str, list[float]]] = {a: {"exact": [], "noisy": [], "cue": []} for a in AZIMUTHS_DEG}
    errors = error_model_for_view("right-side")
    for kind in ("AB", "SK"):
        for seed in range(args.seeds):
            rng = np.random.default_rng(seed)
            subject = random_subject(f"{kind}{seed}", kind, rng)  # type: ignore[arg-type]
            motion = forward_kinematics(
                simulate_gait(subject, SpeedProfile.from_spec(f"1.0:{args.duration}"), 1000.0, rng), subject
            )
            for azimuth in AZIMUTHS_DEG:
                camera = camera_at(azimuth, subject.height_m)
                truth = sagittal.extract(simulate_keypoints3d(motion, camera, None, FPS)).values
                exact = simulate_keypoints2d(motion, camera, None, FPS)
                noisy = simulate_keypoints2d(motion, camera, errors, FPS, 1000 * seed + azimuth)
                for name, keypoints in (("exact", exact), ("noisy", noisy)):
                    error = sagittal_2d.extract(keypoints).values - truth
                    rows[azimuth][name].append(float(np.sqrt(np.nanmean(error**2))))
                rows[azimuth]["cue"].append(view_cue(exact).shoulder_ratio)
    print("\n| azimuth (90° = side-on) | sagittal-2d RMSE, exact 2D | with ViTPose-B-like 2D errors | view cue |")
    print("|---|---|---|---|")
    for azimuth, found in rows.items():
        print(
            f"| {azimuth}° | {np.mean(found['exact']):.1f}° | {np.mean(found['noisy']):.1f}° | "
            f"{np.mean(found['cue']):.2f} ({min(found['cue']):.2f}–{max(found['cue']):.2f}) |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
