"""The real-time clocks on fake time: absolute deadlines (no drift over 100k ticks of jittery sleeps and
work), skipped periods counted and never caught up in a burst, the external trigger (a manual one, and
the GPIO one over a stand-in for libgpiod's bindings), and the latency histogram's percentiles."""

from __future__ import annotations

import sys
import threading
import types

import numpy as np
import pytest

from hipkin_core.errors import HipkinError, ValidationError
from hipkin_core.realtime_clock import IntervalClock, ManualTrigger, TriggerClock, period_ns
from hipkin_core.realtime_stats import LatencyHistogram, LoopStats

P = 20_000_000  # 50 Hz


class FakeTime:
    """A monotonic clock that only moves when slept on (with an overshoot) or worked on."""

    def __init__(self, start: int = 10**12, overshoot=lambda: 0):
        self.now = start
        self.overshoot = overshoot
        self.sleeps: list[int] = []

    def now_ns(self) -> int:
        return self.now

    def sleep_ns(self, duration: int) -> None:
        self.sleeps.append(duration)
        self.now += duration + self.overshoot()

    def work(self, duration: int) -> None:
        self.now += duration


def _clock(fake: FakeTime) -> IntervalClock:
    return IntervalClock(50.0, now_ns=fake.now_ns, sleep_ns=fake.sleep_ns)


def never() -> bool:
    return False


def test_absolute_deadlines_do_not_drift_under_jitter():
    rng = np.random.default_rng(0)
    fake = FakeTime(overshoot=lambda: int(rng.integers(0, 3_000_000)))  # sleeps wake up to 3 ms late
    clock = _clock(fake)
    ticks = []
    for _ in range(100_000):
        tick = clock.next_tick(never)
        ticks.append(tick)
        fake.work(int(rng.integers(0, 5_000_000)))  # and the work takes up to 5 ms more
    start = clock.start_ns
    assert [t.index for t in ticks] == list(range(100_000))
    assert all(t.time_ns == start + t.index * P and t.deadline_ns == t.time_ns + P for t in ticks)
    assert sum(t.skipped for t in ticks) == 0
    lateness = np.array([t.woke_ns - t.time_ns for t in ticks])
    assert lateness.min() >= 0 and lateness.max() < 3_000_000  # never more than one wake-up's overshoot
    # A relative schedule (sleep one period after each wake-up) would be ~33 minutes behind by now.
    assert ticks[-1].woke_ns - (start + 99_999 * P) < 3_000_000


def test_overrun_within_a_period_runs_the_next_tick_late_without_skipping():
    fake = FakeTime()
    clock = _clock(fake)
    first = clock.next_tick(never)
    fake.work(P + P // 2)  # 30 ms: past tick 1's time, inside its period
    second = clock.next_tick(never)
    assert (second.index, second.skipped) == (1, 0)
    assert second.time_ns == first.time_ns + P and second.woke_ns == first.time_ns + P + P // 2
    third = clock.next_tick(never)  # back on the grid: waits for tick 2's time
    assert (third.index, third.skipped, third.woke_ns) == (2, 0, first.time_ns + 2 * P)


def test_whole_periods_missed_are_skipped_never_caught_up_in_a_burst():
    fake = FakeTime()
    clock = _clock(fake)
    first = clock.next_tick(never)
    fake.work(3 * P + P // 4)  # a 65 ms hiccup: ticks 1 and 2 never got their turn
    resumed = clock.next_tick(never)
    assert (resumed.index, resumed.skipped) == (3, 2)
    assert resumed.time_ns == first.time_ns + 3 * P
    following = clock.next_tick(never)
    assert (following.index, following.skipped) == (4, 0)
    assert following.woke_ns == first.time_ns + 4 * P  # slept to its time: no back-to-back catch-up


def test_a_sleep_that_overshoots_whole_periods_skips_them_too():
    fake = FakeTime()
    clock = _clock(fake)
    first = clock.next_tick(never)
    fake.overshoot = lambda: 2 * P + P // 2  # the process is not scheduled for 50 ms
    resumed = clock.next_tick(never)
    assert (resumed.index, resumed.skipped) == (3, 2)  # ticks 1 and 2 passed while asleep: not run late
    assert resumed.time_ns == first.time_ns + 3 * P and resumed.woke_ns - resumed.time_ns == P // 2


def test_stop_ends_the_wait():
    fake = FakeTime()
    clock = _clock(fake)
    assert clock.next_tick(lambda: True) is None
    clock.next_tick(never)
    calls = iter([False, True])  # stop becomes true while sleeping
    assert clock.next_tick(lambda: next(calls)) is None


def test_real_clock_sleeps_to_absolute_times():
    clock = IntervalClock(200.0)
    ticks = [clock.next_tick(never) for _ in range(20)]
    assert all(t.time_ns == clock.start_ns + t.index * 5_000_000 for t in ticks)
    assert all(t.woke_ns >= t.time_ns for t in ticks)


@pytest.mark.parametrize("rate", [0, -5, float("nan"), 1e6, True, "50"])
def test_bad_rates_are_refused(rate):
    with pytest.raises(ValidationError, match="rate"):
        period_ns(rate)


# ------------------------------------------------------------------------------------- trigger


def test_trigger_clock_ticks_on_edges_and_counts_queued_and_lost_ones():
    trigger = ManualTrigger()
    clock = TriggerClock(trigger, 50.0, poll_s=0.01)
    t0 = 5 * 10**12
    trigger.fire(t0)
    tick = clock.next_tick(never)
    assert (tick.index, tick.time_ns, tick.deadline_ns, tick.skipped) == (0, t0, t0 + P, 0)
    for k in (1, 2, 3):  # three edges queue up while an iteration runs: run the newest only
        trigger.fire(t0 + k * P)
    tick = clock.next_tick(never)
    assert (tick.index, tick.time_ns, tick.skipped) == (3, t0 + 3 * P, 2)
    trigger.lose(2)  # the kernel dropped two edges
    trigger.fire(t0 + 6 * P)
    tick = clock.next_tick(never)
    assert (tick.index, tick.skipped) == (6, 2)


def test_trigger_clock_waits_across_silence_and_stops():
    trigger = ManualTrigger()
    clock = TriggerClock(trigger, 50.0, poll_s=0.01)
    threading.Timer(0.08, trigger.fire).start()
    tick = clock.next_tick(never)
    assert tick is not None and tick.skipped == 0
    assert clock.silent_periods >= 2  # ~80 ms without an edge at a nominal 20 ms period
    stop = threading.Event()
    threading.Timer(0.05, stop.set).start()
    assert clock.next_tick(stop.is_set) is None


def test_trigger_clock_refuses_a_non_trigger():
    with pytest.raises(ValidationError, match="expected a Trigger"):
        TriggerClock(object(), 50.0)


# ------------------------------------------------------------------------------------ GPIO trigger


@pytest.fixture
def fake_gpiod(monkeypatch):
    """A stand-in for libgpiod's Python bindings (gpiod >= 2): records the request, serves events."""
    gpiod = types.ModuleType("gpiod")
    line = types.ModuleType("gpiod.line")
    for enum, names in {
        "Direction": ("INPUT",),
        "Edge": ("RISING", "FALLING"),
        "Bias": ("PULL_DOWN", "PULL_UP", "AS_IS"),
        "Clock": ("MONOTONIC",),
    }.items():
        setattr(line, enum, types.SimpleNamespace(**{n: f"{enum}.{n}" for n in names}))

    class Request:
        def __init__(self, chip, consumer, config):
            self.chip, self.consumer, self.config = chip, consumer, config
            self.pending: list = []
            self.released = False

        def wait_edge_events(self, timeout):
            return bool(self.pending)

        def read_edge_events(self):
            events, self.pending = self.pending, []
            return events

        def release(self):
            self.released = True

    gpiod.LineSettings = lambda **kw: kw
    gpiod.requests = []

    def request_lines(chip, consumer, config):
        gpiod.requests.append(Request(chip, consumer, config))
        return gpiod.requests[-1]

    gpiod.request_lines = request_lines
    gpiod.line = line
    monkeypatch.setitem(sys.modules, "gpiod", gpiod)
    monkeypatch.setitem(sys.modules, "gpiod.line", line)
    return gpiod


def test_gpio_trigger_requests_an_edge_line_on_the_monotonic_clock(fake_gpiod):
    from hipkin_core.realtime_gpio import GpioTrigger, parse_line

    chip, offset = parse_line("gpiochip0:17")
    trigger = GpioTrigger(chip, offset, edge="falling", bias="pull-up", debounce_us=50)
    request = fake_gpiod.requests[-1]
    settings = request.config[17]
    assert request.chip == "/dev/gpiochip0" and request.consumer == "hipkin-trigger"
    assert settings["edge_detection"] == "Edge.FALLING" and settings["bias"] == "Bias.PULL_UP"
    assert settings["event_clock"] == "Clock.MONOTONIC" and settings["debounce_period"].microseconds == 50
    assert trigger.wait(0.01) == []
    request.pending = [types.SimpleNamespace(timestamp_ns=100 + k, line_seqno=k + 1) for k in range(3)]
    assert [tuple(e) for e in trigger.wait(0.01)] == [(100, 1), (101, 2), (102, 3)]
    clock = TriggerClock(trigger, 50.0)
    clock.close()
    assert request.released
    clock.close()  # twice is fine
    with pytest.raises(HipkinError, match="after close"):
        trigger.wait(0.01)


def test_gpio_trigger_without_libgpiod_says_what_to_install(monkeypatch):
    from hipkin_core.realtime_gpio import GpioTrigger

    monkeypatch.setitem(sys.modules, "gpiod", None)  # import gpiod → ImportError
    with pytest.raises(HipkinError, match="pip install 'gpiod"):
        GpioTrigger("/dev/gpiochip0", 17)


@pytest.mark.parametrize("spec", ["17", "gpiochip0:", "gpiochip0:x", ":4"])
def test_gpio_line_specs_are_checked(spec):
    from hipkin_core.realtime_gpio import parse_line

    with pytest.raises(ValidationError, match="CHIP:LINE"):
        parse_line(spec)


# ----------------------------------------------------------------------------------- statistics


def test_histogram_percentiles_are_within_one_percent_and_never_optimistic():
    rng = np.random.default_rng(3)
    durations = rng.lognormal(np.log(200_000), 0.6, 50_000).astype(np.int64) + 1
    hist = LatencyHistogram()
    for d in durations.tolist():
        hist.add(d)
    for q in (50, 90, 99, 99.9):
        exact = np.percentile(durations, q, method="inverted_cdf")
        assert exact <= hist.percentile_ns(q) <= exact * 1.011
    assert hist.max_ns == durations.max() and hist.count == len(durations)
    assert hist.percentile_ns(100) == durations.max()
    assert np.isnan(LatencyHistogram().percentile_ns(50))


def test_stats_line_reports_misses_and_overflow():
    stats = LoopStats()
    stats.add(10_000, 50_000, 5_000, 65_000)
    stats.late, stats.skipped, stats.invalid, stats.log_dropped = 1, 2, 3, 4
    line = stats.line(1.0)
    assert "deadline misses 3 (late 1, skipped 2)" in line and "invalid samples 3" in line
    assert "LOG QUEUE OVERFLOW: 4 rows" in line
    assert stats.as_dict()["iteration"]["max_ms"] == pytest.approx(0.065)
