"""The external trigger on a Raspberry Pi GPIO line, through libgpiod's Python bindings (``gpiod`` ≥ 2).

The paper's suit samples on the motion-capture system's 50 Hz trigger pulse. Wire it (through a level
shifter: the Pi's GPIO is 3.3 V) to a GPIO pin and run ``hipkin run --trigger gpiochip0:17`` (chip,
line offset = the BCM GPIO number on a Pi 4B's ``gpiochip0``). Edges are detected and time-stamped by
the kernel on ``CLOCK_MONOTONIC`` — the clock ``time.monotonic_ns`` reads — so the time stamps do not
include the loop's wake-up latency. libgpiod works on a Pi 4B under current Raspberry Pi OS (the
character-device GPIO interface; the old sysfs one is gone), needs no daemon and no root beyond
membership of the ``gpio`` group. ``gpiod`` is imported only when a trigger is opened (optional extra).
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any

from hipkin_core.errors import HipkinError, ValidationError
from hipkin_core.realtime_clock import Edge, Trigger

INSTALL_HINT = "pip install 'gpiod>=2.1' (libgpiod's Python bindings)"


def parse_line(spec: str) -> tuple[str, int]:
    """``CHIP:LINE`` (e.g. ``gpiochip0:17`` or ``/dev/gpiochip0:17``) → (device path, line offset)."""
    chip, sep, line = str(spec).rpartition(":")
    if not sep or not chip or not line.isdigit():
        raise ValidationError(f"--trigger {spec!r}: expected CHIP:LINE, e.g. gpiochip0:17")
    return (chip if chip.startswith("/") else f"/dev/{chip}"), int(line)


def _gpiod() -> Any:
    try:
        return importlib.import_module("gpiod")
    except ImportError:
        raise HipkinError(f"the GPIO trigger needs libgpiod's Python bindings: {INSTALL_HINT}") from None


class GpioTrigger(Trigger):
    """Edges of one GPIO line (``edge``: ``rising`` or ``falling``; ``bias``: ``pull-down``, ``pull-up``
    or ``as-is``; ``debounce_us``: the kernel's debounce period, 0 = none)."""

    def __init__(self, chip: str, line: int, *, edge: str = "rising", bias: str = "pull-down", debounce_us: int = 0):
        if edge not in ("rising", "falling"):
            raise ValidationError(f"GpioTrigger.edge: expected 'rising' or 'falling', found {edge!r}")
        if bias not in ("pull-down", "pull-up", "as-is"):
            raise ValidationError(f"GpioTrigger.bias: expected 'pull-down', 'pull-up' or 'as-is', found {bias!r}")
        gpiod = _gpiod()
        from datetime import timedelta

        line_module = importlib.import_module("gpiod.line")
        settings = gpiod.LineSettings(
            direction=line_module.Direction.INPUT,
            edge_detection=line_module.Edge.RISING if edge == "rising" else line_module.Edge.FALLING,
            bias={
                "pull-down": line_module.Bias.PULL_DOWN,
                "pull-up": line_module.Bias.PULL_UP,
                "as-is": line_module.Bias.AS_IS,
            }[bias],
            debounce_period=timedelta(microseconds=int(debounce_us)),
            event_clock=line_module.Clock.MONOTONIC,
        )
        self.chip, self.line, self.edge = chip, int(line), edge
        try:
            self._request = gpiod.request_lines(chip, consumer="hipkin-trigger", config={self.line: settings})
        except OSError as exc:
            raise HipkinError(f"GPIO trigger {chip}:{line}: cannot request the line ({exc})") from None

    def describe(self) -> str:
        return f"gpio {self.chip}:{self.line} ({self.edge} edges)"

    def wait(self, timeout_s: float) -> Sequence[Edge]:
        if self._request is None:
            raise HipkinError(f"GPIO trigger {self.chip}:{self.line}: wait() after close()")
        if not self._request.wait_edge_events(timeout_s):
            return []
        return [Edge(int(e.timestamp_ns), int(e.line_seqno)) for e in self._request.read_edge_events()]

    def close(self) -> None:
        request, self._request = self._request, None
        if request is not None:
            request.release()


__all__ = ["GpioTrigger", "INSTALL_HINT", "parse_line"]
