"""``hipkin label`` on the real sample clip with the offline default preset (integration, ~50-90 s on 2 cores).

../shared/data/sports2d_demo.mp4 (or HIPKIN_SAMPLE_VIDEO): 230 frames at 30 fps, 1768x994, a woman
walking across a side view (and a man standing on a utility box). Kept out of tests/test_cli_label.py
so that file stays fast.

The chain: the default preset — yolov8 (YOLO11n-pose weights) → iou → BlazePose GHUM heavy
(``blazepose-heavy``, LiteRT) → leg identity by continuity → sagittal-2d → the hidden-leg fill at
crossings → savgol keeping 6 Hz (0.3 s at the clip's 30 fps). Where the BlazePose files are not on this
machine (``make install`` takes them from the npm package that ships them) the preset falls back to
yolo-pose with YOLO11n-pose and the flip test, and says so; the tests then check that chain against its
own measured numbers. The suite points the weights cache at an empty folder (tests/conftest.py), so the
run here is given the user's cache back (found when this module is imported).

The walking criteria of issue 13 (knee peaks of 40–75 deg per stride, left/right alternation near
half a cycle apart, no frame-to-frame jump over 15 deg after filtering) are asserted as they are, over
the whole clip, and again over the part where the walker is wholly in view (1.6–6.45 s, read off the
overlay: before it she comes out from behind a tree, after it the frame cuts her). Measured
(docs/label.md, "How good is the offline default?"):

* **blazepose-heavy** (the default): in view, the knees alternate (left peaks at phases 0.48–0.64 of
  a 1.28 s stride) and swing to 63.5–69.8 deg, but for one left peak of 81.0 deg at 6.07 s; the largest
  frame-to-frame steps are 17.5/18.4 deg (swing knee extension at 30 fps). Over the whole clip the
  edges add the failures: the walker behind the tree (right knee 33 → 8 → 47 → 14 deg in 0.23 s,
  1.27–1.5 s) and leaving the picture (the right knee "peaks" at 83 deg at 6.6 s; a 27 deg step).
* **yolo-pose** (the fallback): YOLO11n-pose draws the hidden far leg onto the near one at each
  crossing — false stance peaks, a far swing knee too straight (39.4–46.3 deg), the knees peaking every
  0.87 s; the steps stay under 15 deg (14.5/13.0).

Each failing criterion is a strict expected failure with these numbers, so a chain that fixes one
turns it into a failure to be un-marked.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import find_peaks

from hipkin_core import cli
from hipkin_core.weights import WEIGHTS_DIR_ENV, weights_dir

pytest.importorskip(
    "ultralytics", reason="the default chain's YOLO stages need ultralytics (pip install 'hipkin[vision]')"
)
cv2 = pytest.importorskip("cv2", reason="hipkin label reads video files with OpenCV (pip install 'hipkin[video]')")
pytestmark = pytest.mark.integration
SAMPLE = Path(
    os.environ.get("HIPKIN_SAMPLE_VIDEO")
    or Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "sports2d_demo.mp4"
)
#: The user's weights cache, found before tests/conftest.py points the suite at an empty one.
USER_WEIGHTS = weights_dir()
IN_VIEW = (1.6, 6.45)  # seconds: the walker wholly in view (module docstring)

#: Criteria each chain is measured to fail (the module docstring has the numbers): (criterion, span) → reason.
KNOWN_FAILURES = {
    "blazepose-heavy": {
        ("peaks", "clip"): "emerging walker (right 33.0 deg), leaving the picture (right 83.4 deg), 81.0 at 6.07 s",
        ("alternation", "clip"): "left phase 0.21 (the walker behind the tree)",
        ("jump", "clip"): "a right knee step of 27.4 deg as the walker leaves the picture",
        ("peaks", "in view"): "one left knee peak of 81.0 deg at 6.07 s (the others 63.5-69.8)",
        ("jump", "in view"): "steps of 17.5/18.4 deg (swing knee extension at 30 fps)",
    },
    "yolo-pose": {
        ("peaks", "clip"): "knee peaks 26.9-67.2 deg (false stance peaks, far swing 39.4-46.3)",
        ("alternation", "clip"): "period 0.87 s, left phases 0.38-0.96 (a false stance peak at 5.27 s, the edges)",
        ("peaks", "in view"): "false stance peak 26.9 deg at 4.03 s, far swing peaks 39.4-46.3 deg",
        ("alternation", "in view"): "left phases 0.52-0.96 of a 0.9 s period (false stance peaks)",
    },
}


@pytest.fixture(scope="module")
def labelled(tmp_path_factory):
    if not SAMPLE.is_file():
        pytest.skip(f"the sample video {SAMPLE} is absent (set HIPKIN_SAMPLE_VIDEO to its path)")
    out = tmp_path_factory.mktemp("real") / "labels"
    suite_cache = os.environ.get(WEIGHTS_DIR_ENV)
    os.environ[WEIGHTS_DIR_ENV] = str(USER_WEIGHTS)
    try:
        cli.main(["label", str(SAMPLE), "--out", str(out)])
    except SystemExit as exit_:
        assert not exit_.code, f"hipkin label exited with {exit_.code}"
    finally:
        if suite_cache is None:
            os.environ.pop(WEIGHTS_DIR_ENV, None)
        else:
            os.environ[WEIGHTS_DIR_ENV] = suite_cache
    with open(out / "labels.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    provenance = json.loads((out / "provenance.json").read_text())
    pose2d = {s["role"]: s["name"] for s in provenance["stages"]}["pose2d"]
    return out, rows, provenance, pose2d


def knee(rows, side, span=None):
    times = np.array([float(r["time_s"]) for r in rows])
    values = np.array([float(r[f"{side}_knee_flexion"]) if r[f"{side}_knee_flexion"] else np.nan for r in rows])
    if span is not None:
        keep = (times >= span[0]) & (times <= span[1])
        times, values = times[keep], values[keep]
    return times, values


def stride_peaks(times, values):
    """Knee swing peaks: prominence 15 deg, at least 0.4 s apart (gaps are never peaks)."""
    filled = np.where(np.isfinite(values), values, np.nanmin(values))
    peaks, _ = find_peaks(filled, prominence=15.0, distance=int(0.4 / np.median(np.diff(times))))
    return times[peaks], values[peaks]


def expect(request, pose2d: str, criterion: str, span_name: str) -> None:
    reason = KNOWN_FAILURES.get(pose2d, {}).get((criterion, span_name))
    if reason is not None:
        request.applymarker(pytest.mark.xfail(strict=True, reason=f"{pose2d}: {reason} (measured; module docstring)"))


SPANS = {"clip": None, "in view": IN_VIEW}


def test_the_default_chain_runs_offline_and_writes_every_output(labelled):
    out, rows, provenance, pose2d = labelled
    assert {p.name for p in out.iterdir()} >= {
        "labels.csv",
        "labels.mot",
        "provenance.json",
        "overlay.mp4",
        "angles.png",
    }
    stages = {s["role"]: s["name"] for s in provenance["stages"]}
    assert stages == {"detector": "yolov8", "tracker": "iou", "pose2d": pose2d, "angles": "sagittal-2d",
                      "filter": "savgol"}  # fmt: skip
    assert pose2d in ("blazepose-heavy", "yolo-pose")
    substituted = provenance["substituted"]
    if pose2d == "yolo-pose":  # the fallback: said and recorded
        assert [(s["stage"], s["ran"]) for s in substituted] == [("blazepose-heavy", "yolo-pose")]
    else:
        assert substituted == []
    assert provenance["meaningful"] is True
    assert not [w for w in provenance["warnings"] if "does not look side-on" in w]  # a side view: no ViewAngleWarning
    assert provenance["leg_identity"]["method"] == "continuity"
    far_leg = provenance["far_leg"]  # the hidden-leg fill: a side view of a walk, the right leg far
    assert far_leg["far_side"] == "right" and 1.0 < far_leg["stride_s"] < 1.4
    params = {s["role"]: s["params"] for s in provenance["stages"]}
    assert params["filter"]["target_cutoff_hz"] == 6.0
    assert all(len(w["sha256"]) == 64 for w in provenance["weights"])
    assert len(rows) == 230 and sum(r["subject"] == "detected" for r in rows) >= 150
    assert cv2.VideoCapture(str(out / "overlay.mp4")).get(cv2.CAP_PROP_FRAME_COUNT) == 230
    for side in ("left", "right"):
        times, values = knee(rows, side)
        assert len(stride_peaks(times, values)[0]) >= 4, f"the {side} knee shows no strides"


@pytest.mark.parametrize("span_name", SPANS)
def test_knee_peaks_are_40_to_75_degrees_per_stride(labelled, request, span_name):
    _, rows, _, pose2d = labelled
    expect(request, pose2d, "peaks", span_name)
    for side in ("left", "right"):
        _, peaks = stride_peaks(*knee(rows, side, SPANS[span_name]))
        assert ((peaks >= 40) & (peaks <= 75)).all(), f"{side} knee peaks {np.round(peaks, 1)}"


@pytest.mark.parametrize("span_name", SPANS)
def test_left_and_right_knees_alternate_half_a_cycle_apart(labelled, request, span_name):
    _, rows, _, pose2d = labelled
    expect(request, pose2d, "alternation", span_name)
    left, _ = stride_peaks(*knee(rows, "left", SPANS[span_name]))
    right, _ = stride_peaks(*knee(rows, "right", SPANS[span_name]))
    period = np.median(np.concatenate([np.diff(left), np.diff(right)]))
    assert 0.8 <= period <= 1.6, f"stride period {period:.2f} s; a walking stride takes about 1.0-1.3 s"
    phases = np.array([((t - right[np.argmin(np.abs(right - t))]) / period) % 1.0 for t in left])
    assert (np.abs(phases - 0.5) <= 0.15).all(), f"left peaks at phases {np.round(phases, 2)} of the right's cycle"


@pytest.mark.parametrize("span_name", SPANS)
def test_no_frame_to_frame_jump_over_15_degrees(labelled, request, span_name):
    _, rows, _, pose2d = labelled
    expect(request, pose2d, "jump", span_name)
    for side in ("left", "right"):
        _, values = knee(rows, side, SPANS[span_name])
        jump = np.nanmax(np.abs(np.diff(values)))
        assert jump <= 15.0, f"{side} knee jumps {jump:.1f} deg between frames"
