"""The real-time loop with the estimator's input guard: the gap policy (held values for up to
``max_hold`` missing periods, ``gap()`` beyond), real time passed to ``step``, warm-up from the
estimator's ``stream_status()``, refused (impossible) samples held and marked instead of stopping the
run, the source's placements declared to the estimator, and estimators that opt out of the guard."""

from __future__ import annotations

import numpy as np
import pytest

from hipkin_core.containers import ImuSample, SensorPlacement
from hipkin_core.conventions import IMU_CHANNELS
from hipkin_core.errors import ValidationError
from hipkin_core.realtime import RealtimeLoop
from hipkin_core.realtime_log import SessionLogOutput
from hipkin_core.sessions import read_session
from tests.test_realtime import RATE, FakeTime, ListSource, ReadSampleSource, RecordingEstimator, run_loop, walk

P = 20_000_000
GYRO = IMU_CHANNELS.index("left_thigh_gyro_x")


class TimedEstimator(RecordingEstimator):
    """Also remembers the time stamps its guard saw (the guard resets it on a jump it sees itself)."""

    def __init__(self, receptive_field: int = 4):
        super().__init__(receptive_field)
        self.gaps_called = 0

    def gap(self) -> None:
        self.gaps_called += 1
        super().gap()


class SlowReads(ReadSampleSource):
    """A suit-like source whose ``read_sample`` number i takes ``work[i]`` ns of fake time."""

    def read_sample(self, deadline: float) -> ImuSample:
        if self.fake is not None:
            self.fake.now += self.work.get(self.index, 0)
        return super().read_sample(deadline)


class TimedSource(ListSource):
    """A free-running source with its own time stamps (a replay of a recording with drops)."""

    def __init__(self, rows: np.ndarray, times: np.ndarray, placements=None):
        super().__init__(rows)
        self.times = np.asarray(times, dtype=float)
        if placements is not None:
            self.placements = placements

    def samples(self):
        for t, row in zip(self.times, self.rows):
            yield ImuSample(float(t), row)


def _log(tmp_path, source, estimator, **kwargs):
    log = SessionLogOutput(tmp_path)
    loop, summary = run_loop(source, estimator, outputs=[log], **kwargs)
    return summary, read_session(log.stem, allow_gaps=True).annotations  # skipped periods: gaps in the log


def test_skipped_periods_of_a_read_now_source_are_held_when_short_and_a_gap_when_long(tmp_path):
    fake = FakeTime()
    # read 3 takes 2.5 periods: 1 period skipped (held); read 8 takes 7.5: 6 skipped (> max_hold 5: a gap)
    rows = walk(16)
    source = SlowReads(rows, fake, work={3: 5 * P // 2, 8: 15 * P // 2})
    estimator = TimedEstimator(receptive_field=4)
    summary, ann = _log(tmp_path, source, estimator, fake=fake, max_ticks=16)
    stats = summary.stats
    assert (stats.skipped, stats.held, stats.gaps) == (7, 1, 1) and estimator.gaps_called == 1
    assert summary.rows == 16  # one estimate per tick that ran, none for the missing periods
    # after the gap (at row 9) the estimator holds rows 9.. only; row 4's step was preceded by one held copy
    # of row 3 (its history kept the period), which the log does not show (no estimate for that period)
    given = np.array(estimator.inputs)
    np.testing.assert_array_equal(given, rows[9:16])
    # warm-up again for receptive_field - 1 = 3 estimates after the gap, from the estimator's guard
    assert ann["warmup"].tolist() == [True] * 3 + [False] * 6 + [True] * 3 + [False] * 4
    # the held period counts as invalid in the field of the estimates that still see it (4 samples)
    assert ann["invalid_in_field"][3:9].tolist() == [0, 1, 1, 1, 0, 0]
    assert ann["valid"].all()  # every sample that was read was read fresh
    assert "periods held 1, gaps 1" in "\n".join(summary.lines())
    assert estimator.stream_status().gaps == 1


def test_a_free_running_source_gap_is_measured_from_its_own_time_stamps(tmp_path):
    period = 1.0 / RATE
    index = np.r_[0:6, 9:14, 24:30]  # 3 samples lost after sample 5 (held), 10 after sample 13 (a gap)
    rows = walk(len(index))
    estimator = TimedEstimator(receptive_field=4)
    summary, ann = _log(tmp_path, TimedSource(rows, 50.0 + index * period), estimator)
    assert (summary.stats.held, summary.stats.gaps, summary.rows) == (3, 1, len(index))
    assert estimator.gaps_called == 1
    np.testing.assert_array_equal(np.array(estimator.inputs), rows[11:])  # what it holds since the gap
    # the guard saw the real time line: the held copies filled the three missing periods, so it did not
    # reset by itself (that would have cleared the inputs, and counted a second gap)
    status = estimator.stream_status()
    assert status.gaps == 1 and status.last_time == pytest.approx(50 + 29 * period)
    assert ann["warmup"].tolist() == [True] * 3 + [False] * 8 + [True] * 3 + [False] * 3
    assert ann["invalid_in_field"][6:10].tolist() == [3, 2, 1, 0]


def test_max_hold_zero_makes_every_missing_period_a_gap_and_bad_bounds_are_refused():
    index = np.r_[0:5, 6:10]
    estimator = TimedEstimator(receptive_field=2)
    loop, summary = run_loop(TimedSource(walk(9), 10.0 + index / RATE), estimator, max_hold=0)
    assert (summary.stats.held, summary.stats.gaps) == (0, 1)
    for bad in (-1, 2.5, True):
        with pytest.raises(ValidationError, match="max_hold"):
            RealtimeLoop(ListSource(walk(2)), RecordingEstimator(), max_hold=bad)


def test_an_impossible_sample_is_refused_by_the_estimator_held_and_marked_and_the_run_goes_on(tmp_path):
    rows = walk(10)
    rows[6, GYRO] = 1e4  # rad/s: beyond any physical limit
    estimator = RecordingEstimator(receptive_field=3)
    summary, ann = _log(tmp_path, ListSource(rows), estimator)
    assert summary.rows == 10 and summary.stop_reason == "source ended"
    assert (summary.stats.refused, summary.stats.invalid) == (1, 1)
    given = np.array(estimator.inputs)
    np.testing.assert_array_equal(given[6], rows[5])  # the held values went in instead
    np.testing.assert_array_equal(np.delete(given, 6, axis=0), np.delete(rows, 6, axis=0))
    assert ann["valid"].tolist() == [i != 6 for i in range(10)] and ann["invalid"][6] == "left_thigh"
    assert ann["invalid_in_field"][6:9].tolist() == [1, 1, 1]


def test_the_sources_placements_are_declared_so_values_beyond_full_scale_are_refused():
    placed = {s: SensorPlacement(segment=s, gyro_range_dps=500.0) for s in ("pelvis", "left_thigh", "right_thigh")}
    rows = walk(8)
    rows[4, GYRO] = 20.0  # rad/s: within the physical limit, beyond ±500 deg/s (8.7 rad/s) + 5 %
    estimator = RecordingEstimator(receptive_field=2)
    times = 5.0 + np.arange(8) / RATE
    loop, summary = run_loop(TimedSource(rows, times, placements=placed), estimator)
    assert summary.stats.refused == 1
    np.testing.assert_array_equal(np.array(estimator.inputs)[4], rows[3])
    # without placements the same value is plausible
    estimator = RecordingEstimator(receptive_field=2)
    loop, summary = run_loop(TimedSource(rows, times), estimator)
    assert summary.stats.refused == 0 and np.array(estimator.inputs)[4, GYRO] == 20.0


class UnguardedEstimator(RecordingEstimator):
    """Opts out of the base class's guard: ``step`` takes no ``time``, ``gap()`` is ``reset()``."""

    guard_input = False

    def step(self, values):  # no time= here: the loop must not pass one
        return super().step(values)


def test_an_estimator_without_the_guard_gets_the_same_policy_from_the_loop(tmp_path):
    index = np.r_[0:4, 5:8, 20:25]
    estimator = UnguardedEstimator(receptive_field=3)
    summary, ann = _log(tmp_path, TimedSource(walk(len(index)), 1.0 + index / RATE), estimator)
    assert (summary.stats.held, summary.stats.gaps) == (1, 1)
    assert estimator.resets == 2  # before the run, and the gap
    assert ann["warmup"].tolist() == [True] * 2 + [False] * 5 + [True] * 2 + [False] * 3
