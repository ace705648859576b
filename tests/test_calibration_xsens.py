"""Integration: calibrate the real Xsens OpenSense trial (standing still, then walking and turning).

No ground truth: checked are the calibration's residuals and that the calibrated thigh angles are what
a walk looks like — ≈0° in the still, then mostly flexion (up to ~30–40°), with little sideways tilt.
The angles here are the sagittal inclination of each thigh from its low-passed specific force (so they
include some linear acceleration), in the calibrated segment frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hipkin_core.calibration import calibrate
from hipkin_core.importing import import_session, load_mapping
from hipkin_core.sessions import read_session
from tests.test_import import _hipkin

ROOT = Path(__file__).resolve().parents[1]
XSENS = ROOT / ".." / "shared" / "data" / "real" / "opensense_xsens"
MAPPING = ROOT / "examples" / "import" / "xsens_mtw.toml"

pytestmark = pytest.mark.skipif(not XSENS.is_dir(), reason=f"the real Xsens files {XSENS} are absent")


def _inclinations(accel: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    kernel = np.ones(int(0.25 * rate_hz)) / int(0.25 * rate_hz)
    smooth = np.stack([np.convolve(column, kernel, mode="same") for column in accel.T], axis=1)
    return np.degrees(np.arctan2(smooth[:, 0], smooth[:, 1])), np.degrees(np.arctan2(smooth[:, 2], smooth[:, 1]))


def test_the_real_trial_calibrates_with_small_residuals_and_plausible_thigh_angles() -> None:
    session = import_session(load_mapping(MAPPING), XSENS, mapping_path=MAPPING)
    result = calibrate(session)
    assert result.ok, result.as_dict()
    assert result.still[0] == 0.0 and result.still[1] > 2.0  # the trial starts standing
    for segment, sensor in result.sensors.items():
        assert abs(sensor.gravity_mps2 - 9.81) < 0.1, segment
        assert sensor.still_spread_deg < 1.5, segment
    recording = result.recording
    walking = recording.times > result.still[1] + 3.0
    for segment in ("left_thigh", "right_thigh"):
        sensor = result.sensors[segment]
        assert sensor.axis_share is not None and sensor.axis_share > 0.65  # flexion dominates ab/adduction
        assert recording.placements[segment].rotation_source == "calibration"
        accel = np.stack([recording.channel(f"{segment}_accel_{a}") for a in "xyz"], axis=1)
        flexion, sideways = _inclinations(accel, recording.rate_hz)
        still = recording.times < result.still[1]
        assert np.abs(flexion[still]).max() < 3.0 and np.abs(sideways[still]).max() < 3.0
        low, median, high = np.percentile(flexion[walking], [5, 50, 95])
        assert -15.0 < low < 5.0 and 3.0 < median < 15.0 and 20.0 < high < 45.0, (segment, low, median, high)
        assert np.percentile(np.abs(sideways[walking]), 90) < 20.0


def test_import_then_calibrate_from_the_command_line(tmp_path: Path, capsys) -> None:
    walk, calibrated = tmp_path / "walk", tmp_path / "walk_calibrated"
    assert _hipkin("import", str(MAPPING), "--data", str(XSENS), "--out", str(walk), "--rate", "50") == 0
    assert _hipkin("calibrate", str(walk), "--out", str(calibrated)) == 0
    err = capsys.readouterr().err
    assert "left_thigh: ok True" in err and "ok=True" in err
    session = read_session(calibrated.with_suffix(".csv"))
    assert session.imu.rate_hz == 50.0
    assert session.metadata.extra["calibration"]["ok"] is True
    assert session.metadata.extra["import"]["resampled_to_hz"] == 50.0
    for segment in ("pelvis", "left_thigh", "right_thigh"):
        placement = session.imu.placements[segment]
        assert placement.rotation_source == "calibration" and placement.device == "Xsens MTw"
    assert _hipkin("calibrate", str(walk), "--out", str(calibrated)) == 1
    assert "pass --force" in capsys.readouterr().err.replace("\n", "")
    assert _hipkin("calibrate", str(walk), "--out", str(tmp_path / "other"), "--still", "3,1") == 1
    assert "STOP must be after START" in capsys.readouterr().err.replace("\n", "")
