"""Plausible values and time at the boundaries: readers, fit/predict/step of the estimators, gaps,
rates that do not match the time stamps, and the streaming gap rule (reset)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from hipkin_core.containers import SensorPlacement, uniform_times
from hipkin_core.conventions import IMU_CHANNELS
from hipkin_core.errors import ValidationError
from hipkin_core.plausibility import STANDARD_GRAVITY, SaturationWarning, check_recording
from hipkin_core.sessions import read_session, write_session
from hipkin_core.testing.data import example_sessions
from hipkin_core.timebase import check_timebase, find_gaps, split_at_gaps
from hipkin_plugins.estimators.ridge import RidgeEstimator

PLACED = {
    segment: SensorPlacement(segment=segment, accel_range_g=8.0, gyro_range_dps=1000.0)
    for segment in ("pelvis", "left_thigh", "right_thigh")
}
ACCEL = IMU_CHANNELS.index("pelvis_accel_x")


def _placed_session(length=300, seed=0):
    session = example_sessions(1, length=length, seed=seed)[0]
    return session.replace(imu=session.imu.replace(placements=PLACED))


def _with_value(session, row, column, value):
    values = np.array(session.imu.values)
    values[row, column] = value
    return session.replace(imu=session.imu.replace(values=values))


@pytest.fixture(scope="module")
def ridge():
    return RidgeEstimator().fit(example_sessions(2, length=400))


# ------------------------------------------------------------------------------------------ reader


def test_reader_refuses_a_value_beyond_the_declared_full_scale(tmp_path):
    session = _with_value(_placed_session(), 40, ACCEL, 500.0)  # 8 g = 78.5 m/s^2
    csv_path, _ = write_session(session, tmp_path / "s")
    with pytest.raises(
        ValidationError,
        match=r"s\.csv: line 42, column 2 \('pelvis_accel_x'\): found 500\.0, expected -82\.3759 to 82\.3759 m/s\^2 "
        r"\(8 g full scale declared",
    ):
        read_session(csv_path)


def test_reader_refuses_physically_impossible_values_without_a_declared_range(tmp_path):
    session = _with_value(example_sessions(1, length=100)[0], 7, ACCEL + 3, 1e30)
    write_session(session, tmp_path / "s")
    with pytest.raises(ValidationError, match=r"line 9, column 5 \('pelvis_gyro_x'\): found 1e\+30, .*physical limit"):
        read_session(tmp_path / "s")


def test_reader_flags_saturated_samples_and_keeps_them(tmp_path):
    session = _placed_session()
    for row in (10, 11, 12):
        session = _with_value(session, row, ACCEL, -8.0 * STANDARD_GRAVITY)
    write_session(session, tmp_path / "s")
    with pytest.warns(
        SaturationWarning, match=r"3 samples at the sensor's full scale .*pelvis_accel_x 3 \(first at row 11"
    ):
        back = read_session(tmp_path / "s")
    assert back.imu.values[10, ACCEL] == -8.0 * STANDARD_GRAVITY


def test_reader_refuses_impossible_labels(tmp_path):
    session = example_sessions(1, length=100)[0]
    labels = np.array(session.labels.values)
    labels[30, 2] = 1e30
    session = session.replace(labels=session.labels.replace(values=labels))
    write_session(session, tmp_path / "s")
    with pytest.raises(ValidationError, match=r"line 32, column 22 \('label_left_knee_flexion'\): found 1e\+30 deg"):
        read_session(tmp_path / "s")


def _gapped(tmp_path, times):
    session = example_sessions(1, length=len(times))[0]
    session = session.replace(
        imu=session.imu.replace(times=times), labels=session.labels.replace(times=times), annotations={}
    )
    write_session(session, tmp_path / "g")
    return tmp_path / "g"


def test_reader_refuses_a_gap_naming_line_and_times(tmp_path):
    times = uniform_times(400, 50.0)
    times[250:] += 4.0  # a 4 s gap before row 250
    stem = _gapped(tmp_path, times)
    with pytest.raises(
        ValidationError,
        match=r"g\.csv: line 252: time 9\.0 s follows 4\.98 s, a gap of 4\.02 s \(about 200 samples missing",
    ):
        read_session(stem)
    session = read_session(stem, allow_gaps=True)
    parts = split_at_gaps(session)
    assert [len(p.imu) for p in parts] == [250, 150]
    assert [p.metadata.session_id for p in parts] == [f"{session.metadata.session_id}#seg{k}" for k in (1, 2)]
    assert parts[1].metadata.extra["segment"] == {"index": 2, "start_row": 250, "stop_row": 400, "of": 2}


def test_reader_refuses_time_stamps_at_another_rate(tmp_path):
    stem = _gapped(tmp_path, uniform_times(400, 46.0))  # declared 50 Hz (the container's 10 % median check passes)
    with pytest.raises(
        ValidationError, match=r"line 2: the time stamps of rows 1-400 advance at 46 Hz, the declared rate"
    ):
        read_session(stem)


def test_small_jitter_and_drift_pass():
    times = uniform_times(1000, 50.0 * 1.01) + np.random.default_rng(0).uniform(-0.004, 0.004, 1000)
    assert check_timebase(times, 50.0, str) == []
    assert len(find_gaps(np.array([0.0, 0.02, 0.04, 0.1]), 50.0)) == 1


# ------------------------------------------------------------------------------------ estimators


def test_fit_refuses_impossible_labels_and_values(ridge):
    session = example_sessions(1, length=300)[0]
    labels = np.array(session.labels.values)
    labels[100, 0] = 1e30
    with pytest.raises(
        ValidationError, match=r"RidgeEstimator\.fit: session '[^']+': label 'left_hip_flexion' at sample 100"
    ):
        RidgeEstimator().fit([session.replace(labels=session.labels.replace(values=labels))])
    with pytest.raises(ValidationError, match=r"fit: session '[^']+': sample 5 .*'pelvis_accel_x': found 500\.0"):
        RidgeEstimator().fit([_with_value(_placed_session(), 5, ACCEL, 500.0)])


def test_predict_refuses_impossible_values_and_gaps(ridge):
    recording = example_sessions(1, length=300, seed=4)[0].imu
    bad = _with_value(example_sessions(1, length=300, seed=4)[0], 9, ACCEL, 3.4e39).imu
    with pytest.raises(
        ValidationError, match=r"RidgeEstimator\.predict: sample 9 \(t = 0\.18 s\), channel 'pelvis_accel_x'"
    ):
        ridge.predict(bad)
    times = np.array(recording.times)
    times[100:] += 1.0
    with pytest.raises(ValidationError, match=r"RidgeEstimator\.predict: sample 100 .*a gap of 1\.02 s"):
        ridge.predict(recording.replace(times=times))


def test_saturation_is_a_warning_in_predict(ridge):
    session = _with_value(_placed_session(seed=4), 20, ACCEL, 8.0 * STANDARD_GRAVITY)
    with pytest.warns(SaturationWarning, match="1 samples at the sensor's full scale"):
        ridge.predict(session.imu)
    assert check_recording(session.imu, "x", warn=False).counts == {"pelvis_accel_x": 1}


def _stream_with_gap_rule(model, recording, gap_row):
    """Expected streaming output with a gap before ``gap_row``: predict on each segment."""
    first = model.predict(recording.slice(0, gap_row)).values
    second = model.predict(
        recording.slice(gap_row, len(recording)).replace(
            times=uniform_times(len(recording) - gap_row, recording.rate_hz)
        )
    ).values
    return np.concatenate([first, second])


def _streamed(model, recording, times):
    model.reset()
    out, warm = [], []
    for row, t in zip(recording.values, times):
        out.append(model.step(row, time=t))
        warm.append(model.stream_status().warmup)
    return np.array(out), np.array(warm)


def test_step_resets_at_a_time_gap_like_predict_on_the_segments(ridge):
    recording = example_sessions(1, length=200, seed=6)[0].imu
    times = np.array(recording.times)
    times[120:] += 0.5
    streamed, warm = _streamed(ridge, recording, times)
    np.testing.assert_allclose(streamed, _stream_with_gap_rule(ridge, recording, 120), atol=1e-9)
    status = ridge.stream_status()
    assert status.gaps == 1 and status.samples_since_reset == 80 and status.last_time == times[-1]
    rf = ridge.receptive_field
    assert warm[: rf - 1].all() and not warm[rf - 1 : 120].any() and warm[120 : 120 + rf - 1].all()


def test_gap_call_is_the_same_rule(ridge):
    recording = example_sessions(1, length=200, seed=6)[0].imu
    ridge.reset()
    out = []
    for i, row in enumerate(recording.values):
        if i == 120:
            ridge.gap()
        out.append(ridge.step(row))
    np.testing.assert_allclose(np.array(out), _stream_with_gap_rule(ridge, recording, 120), atol=1e-9)


def test_step_refuses_bad_times_and_values_and_keeps_its_state(ridge):
    recording = example_sessions(1, length=60, seed=6)[0].imu
    reference = [ridge.step(row) for row in (ridge.reset() or recording.values)]
    ridge.reset()
    out = []
    for i, row in enumerate(recording.values):
        if i == 30:
            with pytest.raises(ValidationError, match=r"RidgeEstimator\.step: time 0\.5 s does not come after"):
                ridge.step(row, time=0.5)
            bad = np.array(row)
            bad[ACCEL] = 1e30
            with pytest.raises(
                ValidationError, match=r"channel 'pelvis_accel_x': found 1e\+30.*the sample was not used"
            ):
                ridge.step(bad, time=recording.times[i])
        out.append(ridge.step(row, time=recording.times[i]))
    np.testing.assert_array_equal(np.array(out), np.array(reference))


def test_expected_placements_refuse_beyond_full_scale_and_count_saturation(ridge):
    ridge.reset()
    ridge.expect_placements(PLACED)
    row = np.array(example_sessions(1, length=5)[0].imu.values[0])
    row[ACCEL] = 8.0 * STANDARD_GRAVITY
    ridge.step(row)
    assert ridge.stream_status().saturated == {"pelvis_accel_x": 1}
    row[ACCEL] = 100.0
    with pytest.raises(ValidationError, match="8 g full scale declared"):
        ridge.step(row)
    ridge.expect_placements(None)
    ridge.step(row)  # 100 m/s^2 is within the physical limits


def test_tcn_streaming_gap_rule():
    pytest.importorskip("torch", reason="the tcn estimator needs torch")
    from hipkin_plugins.estimators.testing import random_weights_estimator

    model = random_weights_estimator(channels=4, levels=2, kernel_size=3)
    recording = example_sessions(1, length=80, seed=2)[0].imu
    times = np.array(recording.times)
    times[50:] += 0.2
    streamed, warm = _streamed(model, recording, times)
    np.testing.assert_allclose(streamed, _stream_with_gap_rule(model, recording, 50), atol=1e-6)
    assert warm[50 : 50 + model.receptive_field - 1].all() and model.stream_status().gaps == 1
    with pytest.raises(ValidationError, match=r"TcnEstimator\.predict: sample 50 .*a gap of"):
        model.predict(recording.replace(times=times))


def test_sidecar_placements_reach_the_reader(tmp_path):
    write_session(_placed_session(), tmp_path / "s")
    raw = json.loads((tmp_path / "s.json").read_text())
    assert raw["placements"]["pelvis"]["accel_range_g"] == 8.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_session(tmp_path / "s")  # plausible data: no warning
