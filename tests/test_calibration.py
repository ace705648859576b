"""Sensor-to-segment calibration on the simulator: sensors strapped on at up to 30° are recovered."""

from __future__ import annotations

import numpy as np
import pytest

from hipkin_core.calibration import apply_calibration, calibrate, rotation_angle_deg
from hipkin_core.conventions import SEGMENTS
from hipkin_core.errors import ValidationError
from hipkin_core.rotations import rot_x, rot_y, rot_z, rotation_from_rotvec
from hipkin_plugins.sensors.simulator.chain import forward_kinematics
from hipkin_plugins.sensors.simulator.gait import simulate_gait
from hipkin_plugins.sensors.simulator.imu import Icm20948Model, Mounting, synthesize_imu
from hipkin_plugins.sensors.simulator.motion import SegmentMotion
from hipkin_plugins.sensors.simulator.protocols import SpeedProfile
from hipkin_plugins.sensors.simulator.simulate import make_subjects

FINE_HZ = 500.0
OFFSETS = {"pelvis": (-0.12, 0.0, 0.0), "left_thigh": (0.0, -0.2, -0.08), "right_thigh": (0.0, -0.2, 0.08)}
#: The suit's chip with its noise and bias walk; accel turn-on bias of a factory-calibrated part (10 mg:
#: the 50 mg worst case tilts a still's gravity by up to ~4°, which no calibration from a still can see).
DEVICE = Icm20948Model(accel_bias_mg=10.0, gyro_bias_dps=0.5)


def _ramp(t: np.ndarray, start: float) -> np.ndarray:
    x = np.clip(t - start, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _hip_flexion_motion(still_s: float = 5.0, moving_s: float = 10.0) -> SegmentMotion:
    """Standing still, then alternating hip-flexion swings (0–40°) with a little ab/adduction and
    long-axis rotation at other frequencies, the pelvis rocking slightly."""
    t = np.arange(int((still_s + moving_s) * FINE_HZ)) / FINE_HZ
    on = _ramp(t, still_s)
    phase = 2 * np.pi * 0.5 * (t - still_s)
    rotations, origins = {}, {}
    for segment, side, shift in (("left_thigh", -1, 0.0), ("right_thigh", 1, np.pi)):
        flexion = on * 20 * (1 - np.cos(phase + shift))
        abduction = on * 3 * np.sin(2 * np.pi * 0.8 * t + shift)
        twist = on * 4 * np.sin(2 * np.pi * 0.3 * t)
        rotations[segment] = rot_z(flexion) @ rot_x(abduction) @ rot_y(twist)
        origins[segment] = np.tile([0.0, 0.9, side * 0.09], (t.size, 1))
    rotations["pelvis"] = rot_z(on * 2 * np.sin(phase)) @ rot_x(on * 1.5 * np.sin(2 * np.pi * 0.7 * t))
    origins["pelvis"] = np.tile([0.0, 0.9, 0.0], (t.size, 1))
    return SegmentMotion(times=t, rate_hz=FINE_HZ, rotations=rotations, origins=origins)


def _mountings(seed: int, max_deg: float = 30.0, exact_deg: float | None = None) -> dict[str, Mounting]:
    """Random mountings (the simulator's draw: axis uniform, angle up to ``max_deg``), or all turned by
    exactly ``exact_deg`` about random axes."""
    rng = np.random.default_rng(seed)
    if exact_deg is None:
        return {s: Mounting.random(s, np.array(OFFSETS[s]), rng, max_deg=max_deg) for s in SEGMENTS}
    axes = rng.normal(size=(len(SEGMENTS), 3))
    turns = [rotation_from_rotvec(a / np.linalg.norm(a) * np.radians(exact_deg)) for a in axes]
    return {s: Mounting(segment=s, offset=np.array(OFFSETS[s]), misalignment=r) for s, r in zip(SEGMENTS, turns)}


def _up_error_deg(rotation: np.ndarray, misalignment: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(rotation[1] @ misalignment[1], -1.0, 1.0))))


@pytest.mark.parametrize(("seed", "exact_deg"), [(0, None), (1, None), (2, 30.0), (3, 30.0), (4, 30.0)])
def test_mountings_up_to_30_degrees_are_recovered_within_3_degrees(seed: int, exact_deg: float | None) -> None:
    mountings = _mountings(seed, exact_deg=exact_deg)
    recording = synthesize_imu(_hip_flexion_motion(), mountings, DEVICE, rate_hz=50.0, rng=seed)
    result = calibrate(recording)
    assert result.ok, result.as_dict()
    assert 4.0 <= result.still[1] <= 5.1
    for segment in ("left_thigh", "right_thigh"):
        found, truth = result.sensors[segment].rotation, mountings[segment].misalignment
        assert rotation_angle_deg(found, truth) < 3.0, (segment, result.sensors[segment].as_dict())
    # The pelvis gets gravity only: its up axis is recovered, its heading is not estimated.
    assert _up_error_deg(result.sensors["pelvis"].rotation, mountings["pelvis"].misalignment) < 3.0
    assert result.sensors["pelvis"].axis == "none"


def test_the_calibrated_recording_is_in_the_segment_frame_and_placements_compose() -> None:
    mountings = _mountings(7)
    recording = synthesize_imu(_hip_flexion_motion(), mountings, DEVICE, rate_hz=50.0, rng=7)
    result = calibrate(recording)
    calibrated = result.recording
    still = calibrated.times < 4.0
    for segment in ("left_thigh", "right_thigh"):
        accel = np.stack([calibrated.channel(f"{segment}_accel_{a}") for a in "xyz"], axis=1)[still].mean(axis=0)
        np.testing.assert_allclose(accel / np.linalg.norm(accel), [0, 1, 0], atol=0.01)
        placement = calibrated.placements[segment]
        assert placement.rotation_source == "calibration"
        np.testing.assert_allclose(
            placement.matrix(), result.sensors[segment].rotation @ recording.placements[segment].matrix(), atol=1e-9
        )
    again = apply_calibration(calibrated, {s: np.eye(3) for s in SEGMENTS})
    np.testing.assert_allclose(again.values, calibrated.values)


def test_in_gait_the_functional_axis_is_found_with_the_right_sign() -> None:
    """Walking alone: the thigh's functional axis carries the ab/adduction that moves with flexion, so
    it is looser than with hip-flexion swings (measured 2–9° on simulated subjects, 5–6° here); the sign
    is right."""
    subject = make_subjects(1, 0)[0]
    rng = np.random.default_rng(0)
    motion = forward_kinematics(simulate_gait(subject, SpeedProfile.from_spec("0:5,1.1:10"), FINE_HZ, rng), subject)
    mountings = _mountings(11)
    result = calibrate(synthesize_imu(motion, mountings, DEVICE, rate_hz=50.0, rng=rng))
    for segment in ("left_thigh", "right_thigh"):
        assert rotation_angle_deg(result.sensors[segment].rotation, mountings[segment].misalignment) < 10.0


def test_no_still_or_no_movement_is_a_clear_error() -> None:
    moving_only = synthesize_imu(_hip_flexion_motion(still_s=0.0), _mountings(1), DEVICE, rate_hz=50.0, rng=1)
    with pytest.raises(ValidationError, match="no standing still of 1 s"):
        calibrate(moving_only)
    still_only = synthesize_imu(_hip_flexion_motion(moving_s=0.002), _mountings(1), DEVICE, rate_hz=50.0, rng=1)
    with pytest.raises(ValidationError, match="moving samples after the still"):
        calibrate(still_only)
