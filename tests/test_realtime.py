"""The real-time loop on fake time and fake stages: the invalid-sample policy (held values for the
estimator, marked and counted, never hidden), deadline misses and skipped periods, read_sample sources
and their deadline, UDP datagrams received on localhost, the threaded log (reads back with the session
reader, overflow counted and said, a failing output stops the run), and SIGINT/SIGTERM handled
gracefully."""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
import warnings
from collections.abc import Iterator, Sequence

import numpy as np
import pytest

from hipkin_core.containers import ImuSample
from hipkin_core.conventions import ANGLE_NAMES, IMU_CHANNELS
from hipkin_core.errors import HipkinError, ModelMismatchError, ValidationError
from hipkin_core.realtime import InputGuard, RealtimeLoop, sensor_of
from hipkin_core.realtime_clock import IntervalClock
from hipkin_core.realtime_log import SessionLogOutput, ThreadedOutputs, estimates
from hipkin_core.realtime_outputs import CsvOutput, Estimate, Output, RunInfo, UdpOutput, decode_datagram
from hipkin_core.sessions import read_session
from hipkin_core.stages import Estimator, SensorSource

RATE = 50.0
P = 20_000_000
N_CH = len(IMU_CHANNELS)


class FakeTime:
    def __init__(self) -> None:
        self.now = 10**12

    def now_ns(self) -> int:
        return self.now

    def sleep_ns(self, duration: int) -> None:
        self.now += duration


def fake_clock(fake: FakeTime) -> IntervalClock:
    return IntervalClock(RATE, now_ns=fake.now_ns, sleep_ns=fake.sleep_ns)


def walk(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(0.0, 1.0, (n, N_CH))


class ListSource(SensorSource):
    """A free-running source over given rows (NaN allowed); ``work`` advances fake time per sample."""

    def __init__(self, rows: np.ndarray, fake: FakeTime | None = None, work: dict[int, int] | None = None):
        self.rows = np.asarray(rows, dtype=float)
        self.fake, self.work = fake, dict(work or {})

    @property
    def channels(self) -> tuple[str, ...]:
        return IMU_CHANNELS

    @property
    def rate_hz(self) -> float:
        return RATE

    def samples(self) -> Iterator[ImuSample]:
        for index, row in enumerate(self.rows):
            if self.fake is not None:
                self.fake.now += self.work.get(index, 0)
            yield ImuSample(100.0 + index / RATE, row)


class ReadSampleSource(ListSource):
    """A suit-like source: ``read_sample(deadline)`` reads now; it also has samples(), which must not be used."""

    def __init__(self, rows, fake=None, work=None):
        super().__init__(rows, fake, work)
        self.deadlines: list[float] = []
        self.index = 0

    def read_sample(self, deadline: float) -> ImuSample:
        self.deadlines.append(deadline)
        row = self.rows[self.index % len(self.rows)]
        self.index += 1
        return ImuSample(float(self.index), row)

    def samples(self) -> Iterator[ImuSample]:
        raise AssertionError("the loop must use read_sample when the source has it")


class RecordingEstimator(Estimator):
    """Remembers each input it is given; estimates are sums of fixed channel groups (deterministic)."""

    inference_only = True

    def __init__(self, receptive_field: int = 5, channels: Sequence[str] = IMU_CHANNELS, rate_hz: float = RATE):
        self._rf, self._channels, self._rate = receptive_field, tuple(channels), rate_hz
        self.inputs: list[np.ndarray] = []
        self.resets = 0

    input_channels = property(lambda self: self._channels)
    output_names = property(lambda self: ANGLE_NAMES)
    rate_hz = property(lambda self: self._rate)
    receptive_field = property(lambda self: self._rf)

    def fit(self, sessions):  # pragma: no cover - inference only
        raise NotImplementedError

    def predict(self, recording):  # pragma: no cover - not used by the loop
        raise NotImplementedError

    def reset(self) -> None:
        self.resets += 1
        self.inputs.clear()

    def step(self, values: np.ndarray) -> np.ndarray:
        values = np.asarray(values, dtype=float)
        assert np.isfinite(values).all(), "the loop must never give the estimator a non-finite value"
        self.inputs.append(values.copy())
        return np.array([values[k::4].sum() for k in range(4)])

    def save(self, path):  # pragma: no cover
        raise NotImplementedError

    @classmethod
    def load(cls, path):  # pragma: no cover
        raise NotImplementedError


def run_loop(source, estimator=None, *, fake=None, outputs=(), **kwargs):
    fake = fake or getattr(source, "fake", None) or FakeTime()
    loop = RealtimeLoop(
        source,
        estimator or RecordingEstimator(),
        clock=fake_clock(fake),
        outputs=outputs,
        stats_every_s=kwargs.pop("stats_every_s", None),
        **kwargs,
    )
    return loop, loop.run()


# ------------------------------------------------------------------------------ invalid samples


def test_sensor_names_group_channels():
    assert sensor_of("left_thigh_gyro_x") == "left_thigh" and sensor_of("pelvis_accel_z") == "pelvis"
    assert sensor_of("temperature") == "temperature" and sensor_of("foo_bar_x") == "foo_bar_x"


def test_invalid_sample_policy_holds_the_last_valid_values_and_marks_everything(tmp_path):
    rows = walk(12)
    left = [i for i, c in enumerate(IMU_CHANNELS) if c.startswith("left_thigh")]
    rows[4, left] = np.nan  # the left thigh's read failed at samples 4 and 5
    rows[5, left] = np.nan
    rows[9, :] = np.nan  # every sensor failed at sample 9
    estimator = RecordingEstimator(receptive_field=3)
    log = SessionLogOutput(tmp_path)
    loop, summary = run_loop(ListSource(rows), estimator, outputs=[log])
    given = np.array(estimator.inputs)
    expected = rows.copy()
    expected[4, left] = rows[3, left]
    expected[5, left] = rows[3, left]
    expected[9] = rows[8]
    np.testing.assert_array_equal(given, expected)  # held values for the estimator, fresh ones elsewhere
    assert summary.stats.invalid == 3 and summary.rows == 12 and summary.stop_reason == "source ended"

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a closed log reads without any warning
        session = read_session(log.stem)
    ann = session.annotations
    assert ann["valid"].tolist() == [i not in (4, 5, 9) for i in range(12)]
    assert ann["invalid"][4] == "left_thigh" and ann["invalid"][9] == "pelvis;left_thigh;right_thigh"
    assert ann["invalid"][0] == ""
    # invalid samples within each estimate's receptive field (3 samples)
    assert ann["invalid_in_field"].tolist() == [0, 0, 0, 0, 1, 2, 2, 1, 0, 1, 1, 1]
    assert ann["warmup"].tolist() == [True, True] + [False] * 10
    np.testing.assert_array_equal(session.imu.values, expected)  # the log holds what the estimator got
    np.testing.assert_array_equal(ann["seq"], np.arange(12))
    np.testing.assert_allclose(ann["sample_time"], 100.0 + np.arange(12) / RATE)
    angles = estimates(session)
    np.testing.assert_allclose(angles.values, [[row[k::4].sum() for k in range(4)] for row in expected])
    assert angles.columns == ANGLE_NAMES
    assert len(estimates(session, valid_only=True)) == 9
    np.testing.assert_allclose(session.imu.times, np.arange(12) / RATE)


def test_a_channel_never_seen_valid_is_given_zero():
    guard = InputGuard(("a_accel_x", "b_accel_x"), receptive_field=2)
    values, failed = guard.apply(np.array([np.nan, 2.0]))
    assert values.tolist() == [0.0, 2.0] and failed == ("a",)
    values, failed = guard.apply(np.array([1.0, np.inf]))
    assert values.tolist() == [1.0, 2.0] and failed == ("b",) and guard.in_field == 2 and guard.invalid == 2
    with pytest.raises(ValidationError, match="expected 2 values"):
        guard.apply(np.zeros(3))


# ----------------------------------------------------------------------------- deadlines, clock


def test_deadline_misses_are_counted_and_periods_skipped_not_caught_up():
    fake = FakeTime()
    # sample 3's read takes 1.5 periods (late, next tick runs at once); sample 6's takes 2.5 (one skipped)
    source = ListSource(walk(10), fake, work={3: 3 * P // 2, 6: 5 * P // 2})
    loop, summary = run_loop(source, fake=fake)
    stats = summary.stats
    assert (stats.late, stats.skipped, stats.deadline_misses) == (2, 1, 3)
    assert summary.rows == 10
    assert stats.max_wake_late_ns == P // 2


def test_duration_gives_exactly_its_ticks_and_read_sample_is_used_with_its_deadline():
    fake = FakeTime()
    source = ReadSampleSource(walk(7), fake)
    estimator = RecordingEstimator()
    started = time.monotonic()
    loop, summary = run_loop(source, estimator, fake=fake, duration_s=1.0, read_budget=0.25)
    assert summary.rows == 50 and summary.stop_reason == "duration" and summary.exit_code == 0
    assert len(source.deadlines) == 50 and estimator.resets == 1
    # deadlines are time.monotonic() seconds: the tick's time + a quarter period (the fake clock's
    # ticks mapped onto time.monotonic when the run started)
    np.testing.assert_allclose(np.diff(source.deadlines), 0.02, atol=1e-6)
    assert started + 0.005 <= source.deadlines[0] <= time.monotonic() + 0.005


def test_model_and_source_must_agree():
    with pytest.raises(ModelMismatchError, match="needs channels"):
        RealtimeLoop(ListSource(walk(3)), RecordingEstimator(channels=("pelvis_accel_x", "knee_angle")))
    with pytest.raises(ModelMismatchError, match="expects 100 Hz"):
        RealtimeLoop(ListSource(walk(3)), RecordingEstimator(rate_hz=100.0))
    with pytest.raises(ModelMismatchError, match="clock ticks at 25 Hz"):
        RealtimeLoop(ListSource(walk(3)), RecordingEstimator(), clock=IntervalClock(25.0))
    with pytest.raises(ValidationError, match="duration_s"):
        RealtimeLoop(ListSource(walk(3)), RecordingEstimator(), duration_s=0)


# ------------------------------------------------------------------------------------ outputs


def test_udp_datagrams_are_received_on_localhost():
    receiver = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    receiver.bind(("127.0.0.1", 0))
    receiver.settimeout(5.0)
    rows = walk(20)
    rows[7, :6] = np.nan  # the pelvis failed once
    try:
        udp = UdpOutput("127.0.0.1", receiver.getsockname()[1])
        _, summary = run_loop(ListSource(rows), RecordingEstimator(receptive_field=4), outputs=[udp])
        datagrams = [decode_datagram(receiver.recv(2048)) for _ in range(20)]
    finally:
        receiver.close()
    assert udp.sent == 20 and udp.errors == 0 and summary.stats.udp_errors == 0
    assert [d["seq"] for d in datagrams] == list(range(20)) == [d["tick"] for d in datagrams]
    assert [d["time"] for d in datagrams] == pytest.approx(np.arange(20) / RATE)
    assert [d["valid"] for d in datagrams] == [i != 7 for i in range(20)]
    assert datagrams[7]["invalid"] == ["pelvis"] and datagrams[8]["invalid_in_field"] == 1
    assert [d["warmup"] for d in datagrams[:4]] == [True, True, True, False]
    assert list(datagrams[0]["angles"]) == list(ANGLE_NAMES)
    assert datagrams[0]["angles"]["left_hip_flexion"] == pytest.approx(rows[0, 0::4].sum())
    with pytest.raises(ValidationError, match="schema"):
        decode_datagram(b'{"schema": "other"}')


def test_csv_output_and_refusal_to_overwrite(tmp_path):
    path = tmp_path / "estimates.csv"
    run_loop(ListSource(walk(5)), outputs=[CsvOutput(path)])
    lines = path.read_text().splitlines()
    assert lines[0] == "time,seq,valid,warmup," + ",".join(ANGLE_NAMES) and len(lines) == 6
    assert lines[2].startswith("0.02,1,true,true,")
    with pytest.raises(ValidationError, match="exists"):
        CsvOutput(path)


class GatedOutput(Output):
    """Blocks in emit until released: a disk that stalls."""

    def __init__(self) -> None:
        self.gate = threading.Event()
        self.seen: list[int] = []

    def emit(self, estimate: Estimate) -> None:
        self.gate.wait(10)
        self.seen.append(estimate.seq)


def _estimate(seq: int) -> Estimate:
    return Estimate(seq, seq, seq / RATE, 0.0, np.zeros(N_CH), True, (), False, 0, np.zeros(4), 0.0, 0.0)


def test_a_full_log_queue_drops_rows_counting_them_and_the_loop_never_blocks():
    gated = GatedOutput()
    writer = ThreadedOutputs([gated], queue_size=3)
    writer.open(RunInfo("q", IMU_CHANNELS, ANGLE_NAMES, RATE))
    accepted = [writer.emit(_estimate(i)) for i in range(10)]
    assert accepted.count(False) == writer.dropped >= 10 - 4  # 3 queued + at most 1 taken by the thread
    gated.gate.set()
    writer.close()
    assert writer.written == 10 - writer.dropped and gated.seen == sorted(gated.seen)


def test_the_loop_says_when_the_log_queue_overflows(tmp_path):
    gated = GatedOutput()
    messages: list[str] = []
    threading.Timer(2.0, gated.gate.set).start()  # in case of failure, never hang
    loop = RealtimeLoop(
        ListSource(walk(12)),
        RecordingEstimator(),
        clock=fake_clock(FakeTime()),
        outputs=[gated],
        queue_size=2,
        stats_every_s=0.1,
        on_stats=messages.append,
    )
    original = loop.writer.close

    def release_then_close(*args, **kwargs):
        gated.gate.set()
        original(*args, **kwargs)

    loop.writer.close = release_then_close
    summary = loop.run()
    assert summary.writer["dropped"] > 0 and summary.stats.log_dropped == summary.writer["dropped"]
    assert any("LOG QUEUE FULL" in m for m in messages)
    assert any("LOG QUEUE OVERFLOW" in m for m in messages)
    assert any("not logged" in line for line in summary.lines())
    assert summary.writer["written"] + summary.writer["dropped"] == 12


class FailingOutput(Output):
    def emit(self, estimate: Estimate) -> None:
        if estimate.seq == 2:
            raise OSError(28, "No space left on device")


def test_a_failing_log_stops_the_run_with_its_error(tmp_path):
    log = SessionLogOutput(tmp_path)
    loop = RealtimeLoop(
        ListSource(walk(50)),
        RecordingEstimator(),
        clock=IntervalClock(RATE),
        outputs=[log, FailingOutput()],
        stats_every_s=None,
    )
    with pytest.raises(HipkinError, match="No space left"):
        loop.run()
    # A loaded machine can make the real-time loop skip periods: gaps in the log, allowed only when counted.
    session = read_session(log.stem, allow_gaps=loop.stats.skipped > 0)  # the log was still closed properly
    assert 3 <= len(session.imu) < 50


# ------------------------------------------------------------------------------------ signals


@pytest.mark.parametrize(
    ("signum", "reason", "code"), [(signal.SIGTERM, "SIGTERM", 143), (signal.SIGINT, "SIGINT", 130)]
)
def test_signals_stop_the_loop_gracefully(tmp_path, signum, reason, code):
    before = signal.getsignal(signum)
    log = SessionLogOutput(tmp_path)
    source = ListSource(np.tile(walk(50), (100, 1)))  # 100 s of samples: only a signal ends this run
    loop = RealtimeLoop(source, RecordingEstimator(), clock=IntervalClock(RATE), outputs=[log], stats_every_s=None)
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signum))
    timer.start()
    summary = loop.run()
    timer.join()
    assert summary.stop_reason == reason and summary.exit_code == code
    assert signal.getsignal(signum) is before  # the previous handler is back
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # complete: sidecar closed with row count and sha256; gaps only where the loop counted skipped periods
        session = read_session(log.stem, allow_gaps=summary.stats.skipped > 0)
    assert len(session.imu) == summary.rows and 5 <= summary.rows <= 40


class SuitLikeSource(ReadSampleSource):
    """read_sample + health(), like the ICM-20948 suit."""

    def health(self):
        from dataclasses import dataclass

        @dataclass
        class Health:
            state: str
            fresh: int
            last_error: str | None = None

        return {"pelvis": Health("ok", self.index), "left_thigh": Health("lost", 0, "OSError: NACK")}


def test_the_summary_carries_the_sources_health_report():
    _, summary = run_loop(SuitLikeSource(walk(4)), max_ticks=6)
    assert summary.health == {
        "pelvis": {"state": "ok", "fresh": 6, "last_error": None},
        "left_thigh": {"state": "lost", "fresh": 0, "last_error": "OSError: NACK"},
    }
    assert "sensor left_thigh: state lost, fresh 0, last_error OSError: NACK" in summary.lines()
    assert summary.stop_reason == "ticks" and summary.rows == 6


def test_stdout_output_prints_lines_and_survives_a_closed_pipe(capsys):
    import io

    from hipkin_core.realtime_outputs import StdoutOutput

    stream = io.StringIO()
    out = StdoutOutput(stream)
    run_loop(ListSource(walk(3)), outputs=[out])
    lines = stream.getvalue().splitlines()
    assert lines[0].split() == ["time", "seq", "valid", "warmup", *ANGLE_NAMES] and len(lines) == 4
    assert lines[2].split()[:4] == ["0.02", "1", "true", "true"]

    class Closed(io.StringIO):
        def write(self, text):
            raise BrokenPipeError(32, "Broken pipe")

    _, summary = run_loop(ListSource(walk(3)), outputs=[StdoutOutput(Closed())])
    assert summary.rows == 3  # the run goes on without that output
    assert capsys.readouterr().err.count("standard output closed") == 1
