"""The unreliable-leg rule of ``blazepose-3d`` (:mod:`hipkin_blazepose.legs`) on a class of inputs: the
simulator's side-view keypoints, where the truth is known.

The rule flags the frames where a model's own leg labels are unreliable — exchanged by the core's
continuity step, or merged — and ``blazepose-3d`` drops its world legs there. Whether that is a good
rule does not depend on BlazePose: it needs (1) the flagged frames to be the ones whose leg labels are
wrong, and (2) few frames flagged where nothing is wrong. The simulator's 2D error model swaps the legs
now and then (``swap_rate_2d_hz``) on top of noise, bias, dropouts and a noisier far side, so both can
be measured: per walker (simulator seeds 1-5, 20 s at 1 m/s, 30 fps; not the study's seed 100) and side
view (left, right), error draws 1-3, on the model's labels as they come (before any correction):

* flagged: the share of frames the rule flags (exchanged / merged);
* swapped: the share of frames whose labels are truly swapped (left knee and ankle nearer the true
  right ones), and how many of those the rule flags;
* knee error: RMSE of ``sagittal-2d`` knee flexion against the exact keypoints' over the flagged
  frames and over the others (what dropping them removes), on the labels as they come and after the
  core's continuity exchange (what a 2D chain keeps there).

Run in any environment with hipkin's built-in plugins (the simulator), e.g.::

    .venv-blazepose/bin/python examples/hipkin-blazepose/benchmarks/unreliable_legs_simulated.py
"""

from __future__ import annotations

import numpy as np
from _clip import machine_line
from hipkin_core.containers import Keypoints2D
from hipkin_core.leg_identity import correct_leg_identity
from hipkin_core.plugins import get_registry
from hipkin_plugins.sensors.simulator.cameras import camera_for_view, error_model_for_view, simulate_keypoints2d

from hipkin_blazepose.legs import unreliable_legs

WALKERS = (1, 2, 3, 4, 5)
VIEWS = ("left-side", "right-side")
DRAWS = (1, 2, 3)


def truly_swapped(keypoints: Keypoints2D, exact: Keypoints2D) -> np.ndarray:
    index = exact.layout.index

    def distance(side: str) -> np.ndarray:
        return sum(
            np.linalg.norm(keypoints.xy[:, index(f"left_{joint}")] - exact.xy[:, index(f"{side}_{joint}")], axis=1)
            for joint in ("knee", "ankle")
        )

    return distance("right") < distance("left")


def main() -> None:
    print(machine_line())
    registry = get_registry()
    totals = {"frames": 0, "exchanged": 0, "merged": 0, "swapped": 0, "swapped_flagged": 0}
    errors: dict[str, list[np.ndarray]] = {name: [] for name in ("flagged", "kept", "flagged, exchanged back")}
    for walker in WALKERS:
        trial = registry.get("sensor", "simulated", protocol="1.0:20", seed=walker).trial
        for view in VIEWS:
            camera = camera_for_view(view, trial.subject.height_m)
            exact = simulate_keypoints2d(trial.motion, camera, None, fps=30.0)
            facing = registry.get("angles", "sagittal-2d").resolve_facing(exact)
            extractor = registry.get("angles", "sagittal-2d", facing=facing)
            truth = extractor.extract(exact).values[:, 2:]
            for draw in DRAWS:
                noisy = simulate_keypoints2d(trial.motion, camera, error_model_for_view(view), fps=30.0, rng=draw)
                legs, swapped = unreliable_legs(noisy), truly_swapped(noisy, exact)
                error = extractor.extract(noisy).values[:, 2:] - truth
                totals["frames"] += len(noisy)
                totals["exchanged"] += int(legs.exchanged.sum())
                totals["merged"] += int(legs.merged.sum())
                totals["swapped"] += int(swapped.sum())
                totals["swapped_flagged"] += int((swapped & legs.frames).sum())
                errors["flagged"].append(error[legs.frames])
                errors["kept"].append(error[~legs.frames])
                corrected = extractor.extract(correct_leg_identity(noisy)[0]).values[:, 2:] - truth
                errors["flagged, exchanged back"].append(corrected[legs.frames])
    frames = totals["frames"]
    flagged = totals["exchanged"] + totals["merged"]
    print(
        f"{len(WALKERS)} walkers x {len(VIEWS)} side views x {len(DRAWS)} error draws, {frames} frames: "
        f"flagged {100 * flagged / frames:.1f} % (exchanged {100 * totals['exchanged'] / frames:.1f} %, merged "
        f"{100 * totals['merged'] / frames:.2f} %); truly swapped {100 * totals['swapped'] / frames:.1f} %, "
        f"{totals['swapped_flagged']} of {totals['swapped']} of them flagged"
    )
    for name, parts in errors.items():
        values = np.concatenate(parts)
        rmse = np.sqrt(np.nanmean(values**2))
        print(f"knee error over the {name} frames: RMSE {rmse:.1f} deg ({len(values)} frames)")


if __name__ == "__main__":
    main()
