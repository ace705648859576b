"""SensorPlacement: signed permutations (as before) and full rotations (matrix or quaternion)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hipkin_core.containers import (
    ImuRecording,
    SensorPlacement,
    Session,
    SessionMetadata,
    quaternion_matrix,
    uniform_times,
)
from hipkin_core.conventions import IMU_CHANNELS
from hipkin_core.errors import ValidationError
from hipkin_core.rotations import rot_y
from hipkin_core.sessions import read_session, write_session


def test_axis_map_still_means_a_signed_permutation() -> None:
    placement = SensorPlacement(segment="left_thigh", axis_map=("x", "y", "-z"))
    assert placement.rotation is None
    np.testing.assert_array_equal(placement.matrix(), np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="signed permutation"):
        SensorPlacement(segment="pelvis", axis_map=("x", "x", "z"))


def test_a_rolled_sensor_as_matrix_or_quaternion() -> None:
    roll = rot_y(np.array([21.0]))[0]  # 21° about the thigh's long axis
    half = np.radians(21.0) / 2
    by_matrix = SensorPlacement(segment="left_thigh", rotation=roll.tolist())
    by_quaternion = SensorPlacement(segment="left_thigh", rotation=(np.cos(half), 0.0, np.sin(half), 0.0))
    np.testing.assert_allclose(by_matrix.matrix(), roll, atol=1e-12)
    np.testing.assert_allclose(by_quaternion.matrix(), roll, atol=1e-12)
    np.testing.assert_allclose(quaternion_matrix((2.0, 0, 0, 0)), np.eye(3))  # normalised first


@pytest.mark.parametrize(
    ("rotation", "message"),
    [
        (np.diag([1.0, 1.0, -1.0]).tolist(), "proper rotation"),  # a mirror
        ((np.eye(3) * 1.1).tolist(), "proper rotation"),
        ([[1.0, 0.0], [0.0, 1.0]], "3×3 rotation matrix or a quaternion"),
        ((0.0, 0.0, 0.0, 0.0), "non-zero quaternion"),
        ("eye", "3×3 rotation matrix or a quaternion"),
    ],
)
def test_bad_rotations_are_refused(rotation, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        SensorPlacement(segment="pelvis", rotation=rotation)


def test_axis_map_and_rotation_together_are_refused() -> None:
    with pytest.raises(ValueError, match="either axis_map"):
        SensorPlacement(segment="pelvis", axis_map=("x", "y", "-z"), rotation=np.eye(3).tolist())
    permuted = SensorPlacement(segment="pelvis", axis_map=("x", "y", "-z"), device="MTw")
    turned = permuted.with_rotation(np.eye(3).tolist(), source="calibration")
    assert turned.axis_map == ("x", "y", "z") and turned.device == "MTw" and turned.rotation_source == "calibration"


def _session(placements: dict[str, SensorPlacement]) -> Session:
    times = uniform_times(20, 50.0)
    imu = ImuRecording(
        values=np.zeros((20, 18)), times=times, rate_hz=50.0, channels=IMU_CHANNELS, placements=placements
    )
    return Session(imu=imu, metadata=SessionMetadata(session_id="p", subject="s"))


def test_rotations_survive_a_session_file_and_old_sidecars_still_read(tmp_path) -> None:
    roll = rot_y(np.array([21.0]))[0]
    placements = {
        "left_thigh": SensorPlacement(segment="left_thigh", rotation=roll.tolist(), rotation_source="calibration"),
        "right_thigh": SensorPlacement(segment="right_thigh", axis_map=("-x", "y", "-z")),
    }
    csv_path, json_path = write_session(_session(placements), tmp_path / "s")
    back = read_session(csv_path)
    np.testing.assert_allclose(back.imu.placements["left_thigh"].matrix(), roll, atol=1e-12)
    assert back.imu.placements["left_thigh"].rotation_source == "calibration"
    assert back.imu.placements["right_thigh"].axis_map == ("-x", "y", "-z")
    # A sidecar written before the rotation field existed (no "rotation" keys) reads as before.
    raw = json.loads(json_path.read_text())
    for placement in raw["placements"].values():
        placement.pop("rotation")
        placement.pop("rotation_source")
    del raw["placements"]["left_thigh"]
    json_path.write_text(json.dumps(raw))
    old = read_session(csv_path)
    assert set(old.imu.placements) == {"right_thigh"}
    assert old.imu.placements["right_thigh"].rotation is None


def test_a_bad_rotation_in_a_sidecar_names_the_field(tmp_path) -> None:
    csv_path, json_path = write_session(_session({"pelvis": SensorPlacement(segment="pelvis")}), tmp_path / "s")
    raw = json.loads(json_path.read_text())
    raw["placements"]["pelvis"]["rotation"] = [[1, 0, 0], [0, 1, 0], [0, 0, -1]]
    json_path.write_text(json.dumps(raw))
    with pytest.raises(ValidationError, match="rotation"):
        read_session(csv_path)
