"""The checks an estimator's streaming ``step`` runs on every sample: plausible values, and time.

Every :class:`~hipkin_core.stages.Estimator` keeps one :class:`StreamGuard` (the base class wraps
``step``, unless the estimator opts out with ``guard_input = False``) and calls
:meth:`StreamGuard.admit` with each sample before the estimator touches its history:

* values beyond the physical limits (or the declared full scale, see :meth:`StreamGuard.expect`) are
  refused with a :class:`~hipkin_core.errors.ValidationError`, and the history is left as it was;
  saturated values are counted (:attr:`StreamStatus.saturated`);
* given a time stamp, a sample that does not come after the previous one is refused; a sample more
  than ``GAP_FACTOR`` periods after it means samples were lost: **the rule is reset** — ``admit``
  returns True, the estimator forgets its history (as after ``reset()``), and the next
  ``receptive_field - 1`` estimates are warm-up (:attr:`StreamStatus.warmup`), exactly as ``predict``
  on the segment that starts there. :meth:`gap` says the same without a time stamp.

Its cost per sample is a few numpy comparisons on the (C,) sample (a microsecond or two).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from hipkin_core.containers import SensorPlacement
from hipkin_core.errors import ValidationError
from hipkin_core.plausibility import ChannelLimits
from hipkin_core.timebase import GAP_FACTOR


@dataclass(frozen=True)
class StreamStatus:
    """Where a stream stands: samples since the last reset or gap, whether the newest estimate is
    warm-up, gaps seen, saturated samples per channel, the newest time stamp (None without)."""

    samples_since_reset: int
    warmup: bool
    gaps: int
    saturated: dict[str, int]
    last_time: float | None


class StreamGuard:
    """Per-sample checks of one stream; see the module docstring for the rules."""

    def __init__(
        self,
        owner: str,
        channels: Sequence[str],
        units: Sequence[str],
        rate_hz: float,
        receptive_field: int,
        placements: Mapping[str, SensorPlacement] | None = None,
    ):
        self.owner = owner
        self.rate_hz = float(rate_hz)
        self.receptive_field = int(receptive_field)
        self._max_step = GAP_FACTOR / self.rate_hz
        self._channels = tuple(channels)
        self._units = tuple(units)
        #: The shape of one sample, (C,).
        self.shape = (len(self._channels),)
        self.expect(placements)
        self.gaps = 0
        self.reset()

    def expect(self, placements: Mapping[str, SensorPlacement] | None) -> None:
        """Declare the live sensors' placements (full-scale ranges): values beyond them are refused and
        values at them counted as saturated. Without placements only the physical limits apply."""
        self.limits = ChannelLimits.of(self._channels, self._units, placements)
        quiet = np.minimum(self.limits.saturation, np.maximum(np.abs(self.limits.low), np.abs(self.limits.high)))
        self._quiet_high = np.minimum(quiet, self.limits.high)
        self._quiet_low = np.maximum(-quiet, self.limits.low)
        self._saturated = np.zeros(len(self._channels), dtype=np.int64)

    def reset(self) -> None:
        """Forget the time line and the counts (the estimator's ``reset``)."""
        self.samples = 0
        self.last_time: float | None = None
        self.gaps = 0
        self._saturated = np.zeros(len(self._channels), dtype=np.int64)

    def gap(self) -> None:
        """Samples were lost (the estimator's ``gap()``): history restarts with the next sample."""
        self.samples = 0
        self.last_time = None
        self.gaps += 1

    def admit(self, sample: np.ndarray, time: float | None = None) -> bool:
        """Check one (C,) float64 sample (shape already checked); True if the history must be reset first."""
        if (sample > self._quiet_high).any() or (sample < self._quiet_low).any():
            self._loud(sample)
        restart = False
        if time is not None:
            time = float(time)
            if not np.isfinite(time):
                raise ValidationError(f"{self.owner}.step: time must be a finite number of seconds, found {time!r}")
            last = self.last_time
            if last is not None:
                if not time > last:
                    raise ValidationError(
                        f"{self.owner}.step: time {time!r} s does not come after the previous sample's {last!r} s; "
                        f"expected increasing time stamps"
                    )
                if time - last > self._max_step:
                    self.gaps += 1
                    self.samples = 0
                    restart = True
            self.last_time = time
        self.samples += 1
        return restart

    def _loud(self, sample: np.ndarray) -> None:
        limits = self.limits
        bad = (sample < limits.low) | (sample > limits.high)
        if bad.any():
            col = int(np.argmax(bad))
            raise ValidationError(
                f"{self.owner}.step: channel {self._channels[col]!r}: found {float(sample[col])!r}, expected "
                f"{limits.expected(col)}; the sample was not used"
            )
        self._saturated += np.abs(sample) >= limits.saturation

    def status(self) -> StreamStatus:
        return StreamStatus(
            samples_since_reset=self.samples,
            warmup=self.samples < self.receptive_field,
            gaps=self.gaps,
            saturated={c: int(n) for c, n in zip(self._channels, self._saturated) if n},
            last_time=self.last_time,
        )


__all__ = ["StreamGuard", "StreamStatus"]
