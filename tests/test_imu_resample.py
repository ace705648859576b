"""IMU resampling: sines below the new Nyquist survive, content above it is removed, gaps stay gaps."""

from __future__ import annotations

import numpy as np
import pytest

from hipkin_core.containers import ImuRecording, JointAngles, Session, SessionMetadata, uniform_times
from hipkin_core.conventions import ANGLE_NAMES, IMU_CHANNELS
from hipkin_core.errors import ValidationError
from hipkin_core.imu_resample import contiguous_runs, resample_imu, resample_ratio, resample_session


def _recording(rate: float, seconds: float, columns: dict[int, np.ndarray] | None = None, times=None) -> ImuRecording:
    times = uniform_times(int(rate * seconds), rate) if times is None else times
    values = np.zeros((times.size, len(IMU_CHANNELS)))
    values[:, 4] = 9.81  # pelvis_accel_y: gravity, a constant offset must not ring
    for index, make in (columns or {}).items():
        values[:, index] = make(times)
    return ImuRecording(values=values, times=times, rate_hz=rate, channels=IMU_CHANNELS)


def _sine(freq: float):
    return lambda t: np.sin(2 * np.pi * freq * t)


@pytest.mark.parametrize(("source", "alias_hz"), [(100.0, 40.0), (60.0, 28.0)])
def test_sine_below_nyquist_survives_and_aliasing_content_is_removed(source: float, alias_hz: float) -> None:
    recording = _recording(source, 20.0, {0: _sine(5.0), 1: _sine(alias_hz), 2: _sine(18.0)})
    out = resample_imu(recording, 50.0)
    assert out.rate_hz == 50.0 and out.channels == recording.channels
    np.testing.assert_allclose(np.diff(out.times), 0.02, atol=1e-9)
    assert out.times[0] == recording.times[0] and out.times[-1] <= recording.times[-1]
    inner = slice(50, -50)  # away from the run edges (1 s at 50 Hz)
    assert np.abs(out.values[inner, 0] - np.sin(2 * np.pi * 5.0 * out.times[inner])).max() < 1e-3
    assert np.abs(out.values[inner, 2] - np.sin(2 * np.pi * 18.0 * out.times[inner])).max() < 5e-3
    # Plain decimation would fold alias_hz back to a full-amplitude tone; the filter removes it.
    assert np.abs(out.values[inner, 1]).max() < 1e-3
    np.testing.assert_allclose(out.values[:, 4], 9.81, atol=1e-3)  # a constant survives to the edges
    whole = np.abs(out.values[:, 0] - np.sin(2 * np.pi * 5.0 * out.times)).max()
    assert whole < 0.1  # the edges are worse than the middle, but not wild


def test_gaps_stay_gaps_and_runs_do_not_leak_into_each_other() -> None:
    times = np.concatenate([uniform_times(300, 100.0), uniform_times(200, 100.0, start=4.0)])
    recording = _recording(100.0, 0, {0: lambda t: np.where(t < 3.5, 1.0, 5.0)}, times=times)
    assert contiguous_runs(recording.times, 100.0) == [(0, 300), (300, 500)]
    out = resample_imu(recording, 50.0)
    inside_gap = (out.times > recording.times[299]) & (out.times < 4.0)
    assert not inside_gap.any()
    first, second = out.times < 3.5, out.times >= 4.0
    assert first.sum() == 150 and second.sum() == 100
    assert out.times[second][0] == 4.0
    np.testing.assert_allclose(out.values[first, 0], 1.0, atol=1e-9)
    np.testing.assert_allclose(out.values[second, 0], 5.0, atol=1e-9)


def test_same_rate_is_unchanged_and_bad_rates_are_refused() -> None:
    recording = _recording(50.0, 2.0)
    assert resample_imu(recording, 50.0) is recording
    assert resample_ratio(60.0, 50.0) == (5, 6)
    with pytest.raises(ValidationError, match="target rate must be a positive"):
        resample_imu(recording, 0.0)
    with pytest.raises(ValidationError, match="not a ratio"):
        resample_imu(recording, 50.0 * np.pi)


def test_session_labels_and_annotations_follow_the_new_clock() -> None:
    recording = _recording(100.0, 4.0, {0: _sine(2.0)})
    angles = np.stack([30 * np.sin(2 * np.pi * 1.0 * recording.times)] * len(ANGLE_NAMES), axis=1)
    angles[100:110, 0] = np.nan
    session = Session(
        imu=recording,
        metadata=SessionMetadata(session_id="s", subject="p"),
        labels=JointAngles(values=angles, times=recording.times),
        annotations={"phase": np.arange(len(recording)) // 100},
    )
    out = resample_session(session, 50.0)
    assert out.labels is not None and len(out) == 200
    np.testing.assert_allclose(out.labels.values[:, 1], 30 * np.sin(2 * np.pi * out.times), atol=1e-9)
    assert np.isnan(out.labels.values[50:55, 0]).all() and not np.isnan(out.labels.values[:50, 0]).any()
    np.testing.assert_array_equal(out.annotations["phase"], np.arange(200) // 50)


def test_rate_mismatch_error_points_to_the_resampler() -> None:
    from hipkin_core.errors import ModelMismatchError
    from hipkin_core.stages import Estimator

    class FiftyHzModel:  # only what check_compatible reads
        input_channels = IMU_CHANNELS
        input_units = tuple("m/s^2" if "accel" in c else "rad/s" for c in IMU_CHANNELS)
        rate_hz = 50.0
        frame_convention = "hipkin-segment-v1"

    recording = _recording(100.0, 1.0)
    with pytest.raises(ModelMismatchError, match=r"hipkin import .* --rate 50.*resample_imu\(recording, 50\)"):
        Estimator.check_compatible(FiftyHzModel(), recording)  # type: ignore[arg-type]
    Estimator.check_compatible(FiftyHzModel(), resample_imu(recording, 50.0))  # type: ignore[arg-type]
