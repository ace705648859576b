"""``hipkin label`` on the real sample clip with the offline default preset (integration, ~50 s on 2 cores).

../shared/data/sports2d_demo.mp4 (or HIPKIN_SAMPLE_VIDEO): 230 frames at 30 fps, 1768x994, a woman
walking across a side view (and a man standing on a utility box). Kept out of tests/test_cli_label.py
so that file stays fast.

The walking criteria of issue 13 (knee peaks of 40–75 deg per stride, left/right alternation near
half a cycle apart, no frame-to-frame jump over 15 deg after filtering) are asserted as they are. The
offline default (yolov8 + yolo-pose with the shipped YOLO11n-pose weights → leg identity by
continuity → sagittal-2d → savgol over 0.3 s) does not meet them yet — measured on this clip (see
docs/label.md, "How good is the offline default?"): knee peaks 36.7–71.7 deg (36.7 at 1.7 s, as the
walker comes out from behind a tree; 39.5 at 5.3 s), both knees peaking at the same times every
~0.57 s (once per step, not per stride), and jumps of up to 16.5 deg. The cause of the shared peaks
is not left/right swaps (the continuity correction finds 4 swapped frames, 3 of them behind the tree,
and changes the numbers by < 0.5 deg): the keypoints show each label's ankle alternating stance and
swing correctly, but as the legs cross, every step, YOLO11n-pose draws the stance leg's knee and
ankle on or towards the swinging leg for a few frames, so both knee curves take the swing peak
(reported as ``merged`` runs in the provenance, not corrected). Those three tests are strict
expected failures with the measured numbers, so a chain that fixes them turns them into failures to
be un-marked. The alternative offline chain (the shipped sim lifter → paper-3d) is worse here: knee
peaks of ~15 deg.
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

pytest.importorskip(
    "ultralytics", reason="the default chain's YOLO stages need ultralytics (pip install 'hipkin[vision]')"
)
cv2 = pytest.importorskip("cv2", reason="hipkin label reads video files with OpenCV (pip install 'hipkin[video]')")
pytestmark = pytest.mark.integration
SAMPLE = Path(
    os.environ.get("HIPKIN_SAMPLE_VIDEO")
    or Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "sports2d_demo.mp4"
)
MEASURED = "measured on the sample clip with the offline default chain (tests/test_cli_label_real.py docstring)"


@pytest.fixture(scope="module")
def labelled(tmp_path_factory):
    if not SAMPLE.is_file():
        pytest.skip(f"the sample video {SAMPLE} is absent (set HIPKIN_SAMPLE_VIDEO to its path)")
    out = tmp_path_factory.mktemp("real") / "labels"
    try:
        cli.main(["label", str(SAMPLE), "--out", str(out)])
    except SystemExit as exit_:
        assert not exit_.code, f"hipkin label exited with {exit_.code}"
    with open(out / "labels.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    return out, rows


def knee(rows, side):
    times = np.array([float(r["time_s"]) for r in rows])
    values = np.array([float(r[f"{side}_knee_flexion"]) if r[f"{side}_knee_flexion"] else np.nan for r in rows])
    return times, values


def stride_peaks(times, values):
    """Knee swing peaks: prominence 15 deg, at least 0.4 s apart (gaps are never peaks)."""
    filled = np.where(np.isfinite(values), values, np.nanmin(values))
    peaks, _ = find_peaks(filled, prominence=15.0, distance=int(0.4 / np.median(np.diff(times))))
    return times[peaks], values[peaks]


def test_the_default_chain_runs_offline_and_writes_every_output(labelled):
    out, rows = labelled
    assert {p.name for p in out.iterdir()} >= {
        "labels.csv",
        "labels.mot",
        "provenance.json",
        "overlay.mp4",
        "angles.png",
    }
    provenance = json.loads((out / "provenance.json").read_text())
    stages = {s["role"]: s["name"] for s in provenance["stages"]}
    assert stages == {"detector": "yolov8", "tracker": "iou", "pose2d": "yolo-pose", "angles": "sagittal-2d",
                      "filter": "savgol"}  # fmt: skip
    assert provenance["meaningful"] is True and provenance["substituted"] == []
    assert provenance["leg_identity"]["method"] == "continuity"
    assert {s["role"]: s["params"] for s in provenance["stages"]}["filter"]["window_s"] == 0.3
    assert all(len(w["sha256"]) == 64 for w in provenance["weights"])
    assert len(rows) == 230 and sum(r["subject"] == "detected" for r in rows) >= 150
    assert cv2.VideoCapture(str(out / "overlay.mp4")).get(cv2.CAP_PROP_FRAME_COUNT) == 230
    for side in ("left", "right"):
        times, values = knee(rows, side)
        assert len(stride_peaks(times, values)[0]) >= 4, f"the {side} knee shows no strides"


@pytest.mark.xfail(strict=True, reason=f"knee peaks 36.7–71.7 deg, {MEASURED}")
def test_knee_peaks_are_40_to_75_degrees_per_stride(labelled):
    _, rows = labelled
    for side in ("left", "right"):
        _, peaks = stride_peaks(*knee(rows, side))
        assert ((peaks >= 40) & (peaks <= 75)).all(), f"{side} knee peaks {np.round(peaks, 1)}"


@pytest.mark.xfail(
    strict=True, reason=f"both knees peak at the same times every ~0.57 s (merged legs as they cross), {MEASURED}"
)
def test_left_and_right_knees_alternate_half_a_cycle_apart(labelled):
    _, rows = labelled
    left, _ = stride_peaks(*knee(rows, "left"))
    right, _ = stride_peaks(*knee(rows, "right"))
    period = np.median(np.concatenate([np.diff(left), np.diff(right)]))
    assert 0.8 <= period <= 1.6, f"stride period {period:.2f} s; a walking stride takes about 1.0-1.3 s"
    phases = np.array([((t - right[np.argmin(np.abs(right - t))]) / period) % 1.0 for t in left])
    assert (np.abs(phases - 0.5) <= 0.15).all(), f"left peaks at phases {np.round(phases, 2)} of the right's cycle"


@pytest.mark.xfail(strict=True, reason=f"jumps of up to 16.5 deg between frames, {MEASURED}")
def test_no_frame_to_frame_jump_over_15_degrees(labelled):
    _, rows = labelled
    for side in ("left", "right"):
        _, values = knee(rows, side)
        jump = np.nanmax(np.abs(np.diff(values)))
        assert jump <= 15.0, f"{side} knee jumps {jump:.1f} deg between frames"
