"""The two clocks a sensor source reads its time from and waits on.

:class:`MonotonicClock` is the real one (``time.monotonic`` / ``time.sleep``): hardware and a paced
emulator. :class:`VirtualClock` is simulated time: ``sleep`` moves it forward at once, so a source and
the register-level emulator sharing it run through seconds of samples — including slow transactions
and timeouts — in milliseconds, deterministically.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float: ...

    def sleep(self, seconds: float) -> None: ...


class MonotonicClock:
    """Real time: :func:`time.monotonic` seconds."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)

    def __repr__(self) -> str:
        return "MonotonicClock()"


class VirtualClock:
    """Simulated time starting at ``start`` seconds; :meth:`sleep` (and :meth:`advance`) move it."""

    def __init__(self, start: float = 0.0) -> None:
        self._now = float(start)

    def now(self) -> float:
        return self._now

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self._now += float(seconds)

    advance = sleep

    def __repr__(self) -> str:
        return f"VirtualClock(now={self._now:.6f})"


__all__ = ["Clock", "MonotonicClock", "VirtualClock"]
