"""The real-time loop of the suit: sensor → streaming estimator → outputs, one sample per tick.

Per tick of the :mod:`clock <hipkin_core.realtime_clock>` (internal 50 Hz with absolute deadlines, or
an external trigger), :class:`RealtimeLoop`:

1. **reads one sample** (a source with an ``open()`` method is opened before the first tick, so its
   start-up does not fall in a tick) — ``source.read_sample(deadline)`` when the source has it (the ICM-20948 suit:
   read every sensor once, now; ``deadline`` is a ``time.monotonic()`` time in seconds by which the read
   must be done, ``read_budget`` of the period after the tick), else the next of ``source.samples()``
   (free-running sources: replay, simulated; they must not pace themselves — the clock paces);
2. applies the **invalid-sample policy** (:class:`InputGuard`): a failed sensor read arrives as NaN in
   that sensor's channels; each non-finite channel is replaced, for the estimator only, by its last
   valid value (0.0 before it had one), and the tick is marked: ``valid`` false, ``invalid`` names the
   sensors, the ``invalid`` counter goes up and every later estimate says how many invalid samples its
   receptive field still holds (``invalid_in_field``). Nothing is hidden: the log row, the datagram and
   the CSV carry the marks. The estimator always gets finite input, so its history stays defined;
3. applies the **gap policy** for samples that never came (``max_hold`` periods, default 5): when
   the previous sample lies ``k >= 1`` whole periods before this one — periods the clock skipped for a
   source read *now* (``read_sample``: a skipped tick is a sample never read), or a jump in a
   free-running source's own time stamps — then for ``k <= max_hold`` the estimator is first fed
   ``k`` copies of the held values, time-stamped at the missing periods, so its history keeps the
   temporal structure it was trained on (they count as invalid samples in every later estimate's
   ``invalid_in_field``, and in ``held``); for ``k > max_hold`` it gets ``gap()`` instead: the
   history restarts and the next ``receptive_field - 1`` estimates say ``warmup`` (counted in
   ``gaps``). No estimate is emitted for a missing period (its time is past);
4. calls the estimator's streaming ``step(values, time=t)`` (reset once before the first tick, after
   ``expect_placements(source.placements)`` when the source declares placements, so values beyond
   the live full-scale ranges are refused). ``t`` is the tick's time for a ``read_sample`` source and
   the source's own time stamp otherwise, so the estimator's guard sees the real time line. A sample
   the estimator refuses (an impossible value: :class:`~hipkin_core.errors.ValidationError`, its
   history untouched) is treated like a failed read: the held values go in instead, ``valid`` is
   false, ``invalid`` names the refused channels' sensors and ``refused`` is counted. Each
   estimate's ``warmup`` is the estimator's ``stream_status().warmup`` (its own count of samples since
   the start or the last gap; estimators without the guard: the loop's count);
5. emits the :class:`~hipkin_core.realtime_outputs.Estimate`: non-blocking outputs (UDP) directly,
   the others (the durable log, the CSV, standard output) through the bounded queue of the writer
   thread (:class:`~hipkin_core.realtime_log.ThreadedOutputs`) — the loop never waits for a disk.

It keeps :class:`~hipkin_core.realtime_stats.LoopStats`: iteration p50/p99/max, deadline misses (late
iterations + skipped periods), invalid samples, held periods, gaps, refused samples and the split
read / inference / output, printed as a line every ``stats_every_s``. SIGINT and SIGTERM (while
:meth:`RealtimeLoop.run` runs in the main thread) stop it after the current tick: the writer drains
its queue, files are closed (fsync, the sidecar completed) and the :class:`RunSummary` tells the exit
status (130 / 143, 0 for ``duration`` or the end of the source).
"""

from __future__ import annotations

import dataclasses
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hipkin_core.containers import ImuSample
from hipkin_core.conventions import SENSOR_KINDS
from hipkin_core.errors import HipkinError, ModelMismatchError, ValidationError
from hipkin_core.plausibility import ChannelLimits
from hipkin_core.realtime_clock import Clock, IntervalClock, Tick
from hipkin_core.realtime_log import ThreadedOutputs
from hipkin_core.realtime_outputs import Estimate, Output, RunInfo
from hipkin_core.realtime_stats import LoopStats
from hipkin_core.stages import Estimator, SensorSource
from hipkin_core.timebase import GAP_FACTOR

EXIT_CODES = {"SIGINT": 130, "SIGTERM": 143}


def sensor_of(channel: str) -> str:
    """The sensor a channel belongs to: ``left_thigh`` for ``left_thigh_gyro_x``; the channel itself
    when its name does not follow ``<segment>_<kind>_<axis>``."""
    head, _, axis = channel.rpartition("_")
    segment, _, kind = head.rpartition("_")
    return segment if segment and kind in SENSOR_KINDS and axis else channel


class InputGuard:
    """The invalid-sample policy (see the module docstring): hold each non-finite channel at its last
    valid value (0.0 before any) and count the invalid samples — failed reads, refused samples and held
    periods — within the last ``receptive_field``."""

    def __init__(self, channels: Sequence[str], receptive_field: int = 1):
        self.channels = tuple(channels)
        self._sensors = np.array([sensor_of(c) for c in self.channels], dtype=object)
        self._last = np.zeros(len(self.channels))
        self._ring = np.zeros(max(int(receptive_field), 1), dtype=bool)
        self._pos = 0
        self.in_field = 0
        self.invalid = 0
        self.held = 0
        self.refused = 0

    def apply(self, values: np.ndarray) -> tuple[np.ndarray, tuple[str, ...]]:
        """(the values to use, the sensors that failed — empty when the sample is valid)."""
        values = np.asarray(values, dtype=np.float64)
        if values.shape != self._last.shape:
            raise ValidationError(
                f"sensor sample: expected {len(self.channels)} values ({', '.join(self.channels)}), "
                f"found shape {values.shape}"
            )
        ring, pos = self._ring, self._pos
        if ring[pos]:
            self.in_field -= 1
        if math.isfinite(values.sum()):
            self._last[:] = values
            ring[pos] = False
            failed: tuple[str, ...] = ()
        else:
            good = np.isfinite(values)
            self._last[good] = values[good]
            ring[pos] = True
            self.in_field += 1
            self.invalid += 1
            failed = tuple(dict.fromkeys(self._sensors[~good].tolist()))
        self._pos = (pos + 1) % len(ring)
        return self._last.copy(), failed

    def hold(self) -> np.ndarray:
        """The held values for a period with no sample at all (counted invalid within the field)."""
        self._mark_invalid()
        self.held += 1
        return self._last.copy()

    def refuse(self, before: np.ndarray, channels: np.ndarray) -> tuple[np.ndarray, tuple[str, ...]]:
        """The sample just applied was refused by the estimator: restore the held values ``before`` it
        (the estimator's input then) and mark it invalid, naming the refused ``channels``' sensors."""
        self._last[:] = before
        pos = (self._pos - 1) % len(self._ring)
        if not self._ring[pos]:
            self._ring[pos] = True
            self.in_field += 1
            self.invalid += 1
        self.refused += 1
        return self._last.copy(), tuple(dict.fromkeys(self._sensors[channels].tolist()))

    def _mark_invalid(self) -> None:
        ring, pos = self._ring, self._pos
        if not ring[pos]:
            ring[pos] = True
            self.in_field += 1
        self._pos = (pos + 1) % len(ring)

    @property
    def last(self) -> np.ndarray:
        """The held values (a view: copy it to keep it)."""
        return self._last


def source_health(source: SensorSource) -> dict[str, dict[str, Any]]:
    """What a source with a ``health()`` method (the suit: one record per sensor) reports, as plain
    dictionaries; empty for sources without one."""
    health = getattr(source, "health", None)
    if not callable(health):
        return {}
    try:
        report = health()
    except Exception as exc:  # noqa: BLE001 - a report, not a reason to lose the summary
        return {"health()": {"error": f"{type(exc).__name__}: {exc}"}}
    records = {}
    for name, record in dict(report).items():
        if dataclasses.is_dataclass(record) and not isinstance(record, type):
            records[str(name)] = dataclasses.asdict(record)
        elif isinstance(record, Mapping):
            records[str(name)] = dict(record)
        else:
            records[str(name)] = {"state": str(record)}
    return records


@dataclass
class RunSummary:
    """What a run did: why it stopped, rows, wall and CPU time (all threads), the loop's stats, the
    writer thread's counters and the source's own health report (per sensor, if it has one)."""

    stop_reason: str
    rows: int
    wall_s: float
    cpu_s: float
    stats: LoopStats
    writer: dict[str, Any] = field(default_factory=dict)
    health: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def cpu_share(self) -> float:
        """CPU time over wall time: the share of one core the run used."""
        return self.cpu_s / self.wall_s if self.wall_s > 0 else math.nan

    @property
    def exit_code(self) -> int:
        return EXIT_CODES.get(self.stop_reason, 0)

    def lines(self) -> list[str]:
        stats = self.stats
        it = stats.total["iteration"].summary_ms()
        split = ", ".join(f"{s} {stats.total[s].mean_ns / 1e6:.3f} ms" for s in ("read", "inference", "output"))
        lines = [
            f"stopped: {self.stop_reason} after {self.rows} rows in {self.wall_s:.1f} s "
            f"(CPU {self.cpu_s:.2f} s = {100 * self.cpu_share:.2f} % of one core)",
            f"iteration p50 {it['p50_ms']:.3f} ms, p99 {it['p99_ms']:.3f} ms, max {it['max_ms']:.3f} ms; "
            f"mean split {split}",
            f"deadline misses {stats.deadline_misses} (late {stats.late}, skipped {stats.skipped}); "
            f"invalid samples {stats.invalid} (refused {stats.refused}); periods held {stats.held}, gaps "
            f"{stats.gaps}; max wake-up delay {stats.max_wake_late_ns / 1e6:.3f} ms",
        ]
        if self.writer:
            w = self.writer
            lines.append(
                f"writer: {w['written']} rows written, {w['dropped']} not logged (queue full), {w['syncs']} fsyncs, "
                f"max {w['max_queued']} queued, CPU {w['cpu_s']:.2f} s"
            )
        if stats.udp_errors:
            lines.append(f"udp: {stats.udp_errors} datagrams refused by the operating system")
        for name, record in self.health.items():
            fields = ", ".join(f"{k} {v}" for k, v in record.items() if v is not None)
            lines.append(f"sensor {name}: {fields}")
        return lines


def _stderr_line(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


class RealtimeLoop:
    """Runs ``source`` → ``estimator`` → ``outputs`` on ``clock`` (default: an :class:`IntervalClock` at
    the estimator's rate). Stops after ``duration_s`` of ticks or ``max_ticks`` iterations, at the end
    of a free-running source, on :meth:`stop` or on SIGINT/SIGTERM. ``read_budget``: the share of the
    period a ``read_sample`` source may take (its deadline). ``max_hold``: the longest run of missing
    periods filled with held values; a longer one is a ``gap()`` (see the module docstring).
    ``on_stats`` gets the status line every ``stats_every_s`` (None: no lines) and messages such as a
    full log queue."""

    def __init__(
        self,
        source: SensorSource,
        estimator: Estimator,
        *,
        clock: Clock | None = None,
        outputs: Sequence[Output] = (),
        duration_s: float | None = None,
        max_ticks: int | None = None,
        session_id: str | None = None,
        extra: dict[str, Any] | None = None,
        queue_size: int = 1024,
        sync_every_s: float = 0.5,
        read_budget: float = 0.5,
        max_hold: int = 5,
        stats_every_s: float | None = 5.0,
        on_stats: Callable[[str], None] | None = _stderr_line,
        handle_signals: bool = True,
    ):
        if not isinstance(source, SensorSource):
            raise ValidationError(f"RealtimeLoop.source: expected a SensorSource, found {type(source).__name__}")
        if not isinstance(estimator, Estimator):
            raise ValidationError(f"RealtimeLoop.estimator: expected an Estimator, found {type(estimator).__name__}")
        if duration_s is not None and not duration_s > 0:
            raise ValidationError(f"RealtimeLoop.duration_s: expected seconds > 0, found {duration_s!r}")
        if not 0 < read_budget <= 1:
            raise ValidationError(
                f"RealtimeLoop.read_budget: expected a share of the period in (0, 1], found {read_budget!r}"
            )
        self.source, self.estimator = source, estimator
        self._columns = self._check_compatible(source, estimator)
        self.clock = clock or IntervalClock(estimator.rate_hz)
        self._check_rate(self.clock, estimator)
        self.direct = [o for o in outputs if not o.blocking]
        self.writer = ThreadedOutputs(
            [o for o in outputs if o.blocking], queue_size=queue_size, sync_every_s=sync_every_s
        )
        self.duration_ns = None if duration_s is None else round(duration_s * 1e9)
        self.max_ticks = max_ticks
        self.session_id = session_id or time.strftime("run-%Y%m%dT%H%M%S")
        self.extra = dict(extra or {})
        self.read_budget = float(read_budget)
        if isinstance(max_hold, bool) or not isinstance(max_hold, int) or max_hold < 0:
            raise ValidationError(f"RealtimeLoop.max_hold: expected a whole number of periods >= 0, found {max_hold!r}")
        self.max_hold = max_hold
        self.stats_every_ns = None if stats_every_s is None else round(stats_every_s * 1e9)
        self.on_stats = on_stats or (lambda _: None)
        self.handle_signals = handle_signals
        self.stats = LoopStats()
        self._stop_reason: str | None = None

    # ------------------------------------------------------------------ checks
    @staticmethod
    def _check_compatible(source: SensorSource, estimator: Estimator) -> np.ndarray:
        channels = tuple(source.channels)
        missing = [c for c in estimator.input_channels if c not in channels]
        if missing:
            raise ModelMismatchError(
                f"the model needs channels {missing} that the sensor source does not give; it gives {list(channels)}"
            )
        if abs(float(source.rate_hz) - estimator.rate_hz) > 1e-6 * estimator.rate_hz:
            raise ModelMismatchError(
                f"the model expects {estimator.rate_hz:g} Hz, the sensor source gives {float(source.rate_hz):g} Hz"
            )
        units = getattr(source, "units", None)
        if units is not None:
            by_channel = dict(zip(channels, units))
            wrong = [
                f"{c!r} is in {by_channel[c]!r}, the model was trained on {u!r}"
                for c, u in zip(estimator.input_channels, estimator.input_units)
                if u and by_channel.get(c) != u
            ]
            if wrong:
                raise ModelMismatchError("sensor source vs model: " + "; ".join(wrong))
        return np.array([channels.index(c) for c in estimator.input_channels], dtype=np.intp)

    @staticmethod
    def _check_rate(clock: Clock, estimator: Estimator) -> None:
        model_period = 1e9 / estimator.rate_hz
        if abs(clock.period_ns - model_period) > 1e-3 * model_period:
            raise ModelMismatchError(
                f"the clock ticks at {1e9 / clock.period_ns:g} Hz, the model expects {estimator.rate_hz:g} Hz"
            )

    # ------------------------------------------------------------------ control
    def stop(self, reason: str = "stopped") -> None:
        """Stop after the current tick (thread- and signal-safe: it only sets a flag)."""
        if self._stop_reason is None:
            self._stop_reason = reason

    def _stopping(self) -> bool:
        return self._stop_reason is not None

    @contextmanager
    def _signals(self) -> Iterator[None]:
        if not self.handle_signals or threading.current_thread() is not threading.main_thread():
            yield
            return

        def handler(signum: int, _frame: object) -> None:
            self.stop(signal.Signals(signum).name)

        previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield
        finally:
            for s, h in previous.items():
                signal.signal(s, h)

    def _reader(self) -> Callable[[Tick], ImuSample]:
        read_sample = getattr(self.source, "read_sample", None)
        if callable(read_sample):
            budget_ns = round(self.read_budget * self.clock.period_ns)
            offset_ns = time.monotonic_ns() - self.clock.now_ns()  # the clock's time base → time.monotonic

            def read(tick: Tick) -> ImuSample:
                return read_sample((tick.time_ns + budget_ns + offset_ns) / 1e9)

            return read
        samples = iter(self.source.samples())

        def next_sample(_tick: Tick) -> ImuSample:
            return next(samples)

        return next_sample

    def info(self) -> RunInfo:
        units = getattr(self.source, "units", None)
        return RunInfo(
            session_id=self.session_id,
            channels=tuple(self.source.channels),
            outputs=tuple(self.estimator.output_names),
            rate_hz=float(self.estimator.rate_hz),
            units=None if units is None else tuple(units),
            placements=dict(getattr(self.source, "placements", None) or {}),
            receptive_field=int(self.estimator.receptive_field),
            extra={"clock": self.clock.describe(), **self.extra},
        )

    # ------------------------------------------------------------------ the loop
    def run(self) -> RunSummary:
        """Run until a stop condition (see the class docstring); always closes the outputs (the log
        completed), re-raising any error after that."""
        info = self.info()
        guard = InputGuard(info.channels, info.receptive_field)
        warmup = max(info.receptive_field - 1, 0)
        columns = self._columns
        estimator = self.estimator
        guarded = bool(getattr(estimator, "guard_input", False))
        limits = ChannelLimits.of(estimator.input_channels, estimator.input_units, info.placements or None)
        reads_now = callable(getattr(self.source, "read_sample", None))
        period_s, max_step_s = 1.0 / info.rate_hz, GAP_FACTOR / info.rate_hz
        last_in: float | None = None  # the time stamp given to the estimator with the previous sample
        since_reset = 0  # samples stepped since the reset or the last gap (estimators without the guard)

        def step(values: np.ndarray, at: float) -> np.ndarray:
            if guarded:  # the Estimator base class's input guard adds time= to every subclass's step
                return estimator.step(values, time=at)  # type: ignore[call-arg]
            return estimator.step(values)

        stats, clock, writer, direct = self.stats, self.clock, self.writer, self.direct
        perf = time.perf_counter_ns
        opener = getattr(self.source, "open", None)
        if callable(opener):  # start the hardware now, not in the first tick's read
            opener()
        read = self._reader()
        estimator.reset()
        if guarded and info.placements:
            estimator.expect_placements(info.placements)
        for output in direct:
            output.open(info)
        writer.open(info)
        rows = 0
        first_ns: int | None = None
        next_stats_ns = self.stats_every_ns
        wall0, cpu0 = time.perf_counter(), time.process_time()
        error: BaseException | None = None
        with self._signals():
            try:
                while True:
                    tick = clock.next_tick(self._stopping)
                    if tick is None:
                        break
                    if first_ns is None:
                        first_ns = tick.time_ns
                    elapsed_ns = tick.time_ns - first_ns
                    if self.duration_ns is not None and elapsed_ns >= self.duration_ns:
                        self.stop("duration")
                        break
                    if writer.error is not None:
                        self.stop("error")
                        break
                    stats.skipped += tick.skipped
                    late_wake = tick.woke_ns - tick.time_ns
                    if late_wake > stats.max_wake_late_ns:
                        stats.max_wake_late_ns = late_wake
                    t0 = perf()
                    try:
                        sample = read(tick)
                    except StopIteration:
                        self.stop("source ended")
                        break
                    t1 = perf()
                    at = tick.time_ns / 1e9 if reads_now else float(sample.time)
                    if last_in is not None:
                        if reads_now:
                            missing = tick.skipped
                        else:
                            missing = max(round((at - last_in) / period_s) - 1, 1) if at - last_in > max_step_s else 0
                        if missing > self.max_hold:
                            estimator.gap()
                            stats.gaps += 1
                            since_reset = 0
                        elif missing:
                            for behind in range(missing, 0, -1):
                                step(guard.hold()[columns], at - behind * period_s)
                            since_reset += missing
                    last_in = at
                    before = guard.last.copy()
                    values, failed = guard.apply(sample.values)
                    try:
                        angles = step(values[columns], at)
                    except ValidationError:
                        used = values[columns]
                        refused = np.flatnonzero((used < limits.low) | (used > limits.high))
                        if not refused.size:  # not an impossible value: not for this policy
                            raise
                        values, failed = guard.refuse(before, columns[refused])
                        angles = step(values[columns], at)
                    angles = np.asarray(angles, dtype=np.float64)
                    since_reset += 1
                    warm = estimator.stream_status().warmup if guarded else since_reset <= warmup
                    t2 = perf()
                    estimate = Estimate(
                        rows,
                        tick.index,
                        elapsed_ns / 1e9,
                        float(sample.time),
                        values,
                        not failed,
                        failed,
                        warm,
                        guard.in_field,
                        angles,
                        (t1 - t0) / 1e6,
                        (t2 - t1) / 1e6,
                    )
                    for output in direct:
                        output.emit(estimate)
                    if not writer.emit(estimate) and writer.dropped == 1:
                        self.on_stats(
                            f"LOG QUEUE FULL at row {rows}: rows are not being logged (counted; see the summary)"
                        )
                    t3 = perf()
                    rows += 1
                    stats.invalid, stats.held, stats.refused = guard.invalid, guard.held, guard.refused
                    stats.add(t1 - t0, t2 - t1, t3 - t2, t3 - t0)
                    if clock.now_ns() > tick.deadline_ns:
                        stats.late += 1
                    if next_stats_ns is not None and elapsed_ns >= next_stats_ns:
                        self._report(stats, elapsed_ns)
                        next_stats_ns += self.stats_every_ns or 0
                    if self.max_ticks is not None and rows >= self.max_ticks:
                        self.stop("ticks")
                        break
            except BaseException as exc:
                error = exc
                self.stop("error")
            finally:
                wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
                close_error = self._close(direct, writer)
        if error is not None:
            raise error
        if close_error is not None:
            raise close_error
        stats.log_dropped = writer.dropped
        return RunSummary(
            stop_reason=self._stop_reason or "stopped",
            rows=rows,
            wall_s=wall,
            cpu_s=cpu,
            stats=stats,
            writer={
                "written": writer.written,
                "dropped": writer.dropped,
                "syncs": writer.syncs,
                "max_queued": writer.max_queued,
                "cpu_s": writer.cpu_s,
            },
            health=source_health(self.source),
        )

    def _report(self, stats: LoopStats, elapsed_ns: int) -> None:
        stats.log_dropped = self.writer.dropped
        stats.udp_errors = sum(getattr(o, "errors", 0) for o in self.direct)
        self.on_stats(stats.line(elapsed_ns / 1e9))
        stats.new_window()

    def _close(self, direct: Sequence[Output], writer: ThreadedOutputs) -> BaseException | None:
        self.stats.udp_errors = sum(getattr(o, "errors", 0) for o in direct)
        failure: BaseException | None = None
        for output in direct:
            try:
                output.close()
            except Exception as exc:  # noqa: BLE001 - close everything, report the first failure
                failure = failure or exc
        try:
            writer.close()
        except HipkinError as exc:
            failure = failure or exc
        return failure


__all__ = ["EXIT_CODES", "InputGuard", "RealtimeLoop", "RunSummary", "sensor_of", "source_health"]
