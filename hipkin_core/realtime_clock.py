"""The clocks of the real-time loop: an internal clock with absolute deadlines, or an external trigger.

Both hand the loop one :class:`Tick` per sample period, on the **monotonic** clock
(``time.monotonic_ns``: Linux ``CLOCK_MONOTONIC``, the clock the kernel also stamps GPIO edges with).

:class:`IntervalClock` — tick ``k`` is due at ``start + k · period``, computed from the start, never
from the previous wake-up, so a late wake-up does not push later ticks back (no drift). When an
iteration runs past — or the process, asleep, is not scheduled until after — the end of one or more
whole periods, those ticks are **skipped** (counted in :attr:`Tick.skipped`, never run late one after
another to "catch up"): the loop resumes at the tick whose period it is in.

:class:`TriggerClock` — a tick per edge of an external trigger (the motion-capture box's 50 Hz pulse
on a GPIO line, :class:`~hipkin_core.realtime_gpio.GpioTrigger`, or :class:`ManualTrigger` in tests).
Edges that queued up while an iteration ran are skipped in the same way: the newest one is run and
the older ones counted; edges the kernel lost are counted from the gaps in their sequence numbers.

A tick's **deadline** is the start of the next period (``time + period``): an iteration that ends
after it is a deadline miss (the loop counts those; see :mod:`hipkin_core.realtime`).
"""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

from hipkin_core.errors import ValidationError

NowNs = Callable[[], int]
SleepNs = Callable[[int], None]


def _sleep_ns(duration_ns: int) -> None:
    time.sleep(duration_ns / 1e9)


def period_ns(rate_hz: float, where: str = "rate_hz") -> int:
    """The period of ``rate_hz`` in whole nanoseconds (a positive, finite rate up to 10 kHz)."""
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) or not 0 < rate_hz <= 10_000:
        raise ValidationError(f"{where}: expected a rate in Hz in (0, 10000], found {rate_hz!r}")
    return round(1e9 / rate_hz)


@dataclass(frozen=True, slots=True)
class Tick:
    """One period of the loop.

    ``index`` counts periods since the first tick (skipped ones included), ``time_ns`` is when the
    period began (the scheduled time, or the trigger edge's kernel time stamp) and ``deadline_ns`` when
    it ends; ``skipped`` is how many periods just before this one got no iteration; ``woke_ns`` is when
    the clock returned the tick (its lateness is ``woke_ns - time_ns``). All in monotonic nanoseconds."""

    index: int
    time_ns: int
    deadline_ns: int
    skipped: int
    woke_ns: int


class Clock(ABC):
    """What the loop asks a clock: the next tick (or None once ``stop()`` is true), and the time now."""

    #: Nominal period in nanoseconds.
    period_ns: int

    @abstractmethod
    def now_ns(self) -> int:
        """The current time on the clock's monotonic time base."""

    @abstractmethod
    def next_tick(self, stop: Callable[[], bool]) -> Tick | None:
        """Block until the next tick and return it; None when ``stop()`` became true while waiting."""

    def describe(self) -> str:
        return f"{type(self).__name__} ({1e9 / self.period_ns:g} Hz)"

    def close(self) -> None:  # noqa: B027 - an optional hook
        """Release what the clock holds (a GPIO line); safe to call more than once."""


class IntervalClock(Clock):
    """Ticks at ``start + k · period`` (absolute deadlines, no drift); see the module docstring.

    ``now_ns`` and ``sleep_ns`` default to ``time.monotonic_ns`` and ``time.sleep``; tests give a
    fake time. The first tick is the moment of the first :meth:`next_tick` call."""

    def __init__(self, rate_hz: float, *, now_ns: NowNs | None = None, sleep_ns: SleepNs | None = None):
        self.rate_hz = float(rate_hz)
        self.period_ns = period_ns(rate_hz, "IntervalClock.rate_hz")
        self._now = now_ns or time.monotonic_ns
        self._sleep = sleep_ns or _sleep_ns
        self._start: int | None = None
        self._next = 0  # index of the next tick to run

    def now_ns(self) -> int:
        return self._now()

    @property
    def start_ns(self) -> int | None:
        """When tick 0 was due (None before the first tick)."""
        return self._start

    def due_ns(self, index: int) -> int:
        """When tick ``index`` is (was) due: ``start + index · period``."""
        if self._start is None:
            raise ValidationError("IntervalClock.due_ns: the clock has not started (no tick yet)")
        return self._start + index * self.period_ns

    def next_tick(self, stop: Callable[[], bool]) -> Tick | None:
        if stop():
            return None
        now = self._now()
        if self._start is None:
            self._start = now
        index = self._next
        due = self._start + index * self.period_ns
        while True:
            if now >= due + self.period_ns:  # whole periods have gone by (also while asleep): resume in the current one
                index = int((now - self._start) // self.period_ns)
                due = self._start + index * self.period_ns
            if now >= due:
                break
            self._sleep(due - now)
            now = self._now()
            if stop():
                return None
        skipped, self._next = index - self._next, index + 1
        return Tick(index, due, due + self.period_ns, skipped, now)


# ------------------------------------------------------------------------------------- triggers


class Edge(NamedTuple):
    """One trigger edge: its time stamp (monotonic ns) and sequence number (consecutive edges differ by 1)."""

    time_ns: int
    seqno: int


class Trigger(ABC):
    """An external trigger: a source of edges with monotonic time stamps."""

    @abstractmethod
    def wait(self, timeout_s: float) -> Sequence[Edge]:
        """Every edge that arrived since the last call, oldest first, waiting up to ``timeout_s`` for
        one; empty on timeout."""

    def describe(self) -> str:
        return type(self).__name__

    def close(self) -> None:  # noqa: B027 - an optional hook
        """Release the line; safe to call more than once."""


class ManualTrigger(Trigger):
    """A trigger fed by hand (tests, or a software trigger from another thread): :meth:`fire` adds an
    edge (default: now, on ``time.monotonic_ns``), :meth:`lose` makes the next edge's sequence number
    jump as if the kernel had dropped edges."""

    def __init__(self) -> None:
        self._edges: deque[Edge] = deque()
        self._ready = threading.Condition()
        self._seqno = 0

    def fire(self, time_ns: int | None = None) -> None:
        with self._ready:
            self._seqno += 1
            self._edges.append(Edge(time.monotonic_ns() if time_ns is None else int(time_ns), self._seqno))
            self._ready.notify_all()

    def lose(self, count: int = 1) -> None:
        with self._ready:
            self._seqno += int(count)

    def wait(self, timeout_s: float) -> Sequence[Edge]:
        with self._ready:
            if not self._edges:
                self._ready.wait(timeout_s)
            edges = list(self._edges)
            self._edges.clear()
        return edges


class TriggerClock(Clock):
    """A tick per trigger edge (see the module docstring). ``rate_hz`` is the trigger's nominal rate: it
    sets each tick's deadline (edge time + period). While no edge comes the clock keeps waiting, checking
    ``stop()`` every ``poll_s`` seconds and counting each silent period of the nominal rate in
    :attr:`silent_periods` (a trigger that stopped is visible in the stats, not a hang)."""

    def __init__(self, trigger: Trigger, rate_hz: float, *, poll_s: float = 0.1, now_ns: NowNs | None = None):
        if not isinstance(trigger, Trigger):
            raise ValidationError(f"TriggerClock.trigger: expected a Trigger, found {type(trigger).__name__}")
        self.trigger = trigger
        self.rate_hz = float(rate_hz)
        self.period_ns = period_ns(rate_hz, "TriggerClock.rate_hz")
        self.poll_s = float(poll_s)
        self._now = now_ns or time.monotonic_ns
        self._first: Edge | None = None
        self._last: Edge | None = None
        self.silent_periods = 0

    def now_ns(self) -> int:
        return self._now()

    def describe(self) -> str:
        return f"trigger {self.trigger.describe()} ({self.rate_hz:g} Hz nominal)"

    def next_tick(self, stop: Callable[[], bool]) -> Tick | None:
        waited_from = self._now()
        while not stop():
            edges = self.trigger.wait(self.poll_s)
            if not edges:
                silent = (self._now() - waited_from) // self.period_ns
                if silent:
                    self.silent_periods += int(silent)
                    waited_from += int(silent) * self.period_ns
                continue
            newest = edges[-1]
            previous = self._last
            if self._first is None:
                self._first = edges[0]
            skipped = len(edges) - 1
            if previous is not None:
                skipped = newest.seqno - previous.seqno - 1  # queued-up edges and lost ones alike
            self._last = newest
            index = newest.seqno - self._first.seqno
            return Tick(index, newest.time_ns, newest.time_ns + self.period_ns, max(skipped, 0), self._now())
        return None

    def close(self) -> None:
        self.trigger.close()


__all__ = [
    "Clock",
    "Edge",
    "IntervalClock",
    "ManualTrigger",
    "Tick",
    "Trigger",
    "TriggerClock",
    "period_ns",
]
