"""Plausibility of values at the boundaries: IMU samples against their declared full-scale ranges and
physical limits, joint angles against the limits of a joint.

Rules (one table for readers, estimators and the runtime):

* **declared full scale** — a sensor placement's ``accel_range_g`` / ``gyro_range_dps`` applies to the
  ``<segment>_accel_*`` / ``<segment>_gyro_*`` channels of its segment. A value with
  ``|v| >= SATURATION_FRACTION × full scale`` is **saturated**: kept, counted and reported (a
  :class:`SaturationWarning`, a :class:`SaturationReport`). A value beyond
  ``OVER_RANGE_FRACTION × full scale`` cannot come from that sensor and is **refused** (the margin
  leaves room for calibration offsets and scale factors).
* **physical limits** (any channel, declared range or not): ``PHYSICAL_LIMITS`` per unit — far above
  what a body-worn sensor in human movement reads, so only broken data (a unit error, 1e30, a value
  beyond float32) reaches them. Refused.
* **angles** (labels and estimates, degrees): finite values must lie within ±``ANGLE_LIMIT_DEG``; NaN
  means "no value" and is allowed where the container allows it.

Refusals are :class:`~hipkin_core.errors.ValidationError` naming where (file, line and column; or row
and channel), what was found and what was expected.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from hipkin_core.containers import ImuRecording, SensorPlacement
from hipkin_core.errors import ValidationError

STANDARD_GRAVITY = 9.80665
SATURATION_FRACTION = 0.99
OVER_RANGE_FRACTION = 1.05
ANGLE_LIMIT_DEG = 180.0

#: (low, high) of what any channel in that unit can physically hold.
PHYSICAL_LIMITS: dict[str, tuple[float, float]] = {
    "m/s^2": (-100 * STANDARD_GRAVITY, 100 * STANDARD_GRAVITY),  # 100 g
    "rad/s": (-70.0, 70.0),  # about 4000 deg/s
    "uT": (-5000.0, 5000.0),  # beyond any magnetometer's range (ICM-20948: ±4900 uT)
    "degC": (-80.0, 150.0),
    "deg": (-720.0, 720.0),
    "rad": (-4 * np.pi, 4 * np.pi),
}


class SaturationWarning(UserWarning):
    """Some IMU samples sit at their sensor's full scale (the true value may have been larger)."""


def _segment_and_kind(channel: str) -> tuple[str, str] | None:
    parts = channel.split("_")
    for kind in ("accel", "gyro"):
        if kind in parts[1:]:
            index = parts.index(kind)
            return "_".join(parts[:index]), kind
    return None


def full_scale_si(channel: str, placements: Mapping[str, SensorPlacement] | None) -> float | None:
    """The declared full scale of ``channel`` in SI units (m/s², rad/s), or None if none is declared."""
    parsed = _segment_and_kind(channel)
    if parsed is None or not placements:
        return None
    segment, kind = parsed
    for key, placement in placements.items():
        if (placement.segment or key) != segment and key != segment:
            continue
        if kind == "accel" and placement.accel_range_g is not None:
            return float(placement.accel_range_g) * STANDARD_GRAVITY
        if kind == "gyro" and placement.gyro_range_dps is not None:
            return float(np.deg2rad(placement.gyro_range_dps))
    return None


@dataclass(frozen=True)
class ChannelLimits:
    """Per channel: refused below ``low`` or above ``high``; saturated at ``|v| >= saturation``."""

    channels: tuple[str, ...]
    units: tuple[str, ...]
    low: np.ndarray
    high: np.ndarray
    saturation: np.ndarray
    reasons: tuple[str, ...]

    @classmethod
    def of(
        cls,
        channels: Sequence[str],
        units: Sequence[str],
        placements: Mapping[str, SensorPlacement] | None = None,
    ) -> ChannelLimits:
        lows, highs, saturation, reasons = [], [], [], []
        for channel, unit in zip(channels, units):
            low, high = PHYSICAL_LIMITS.get(unit, (-np.inf, np.inf))
            reason = f"the physical limit of {unit} channels"
            scale = full_scale_si(channel, placements)
            if scale is not None:
                limit = OVER_RANGE_FRACTION * scale
                if limit < high:
                    low, high = -limit, limit
                    declared = "g" if "_accel_" in f"_{channel}_" else "deg/s"
                    value = scale / STANDARD_GRAVITY if declared == "g" else np.rad2deg(scale)
                    reason = f"{value:g} {declared} full scale declared for the sensor, +{OVER_RANGE_FRACTION - 1:.0%}"
                saturation.append(SATURATION_FRACTION * scale)
            else:
                saturation.append(np.inf)
            lows.append(low)
            highs.append(high)
            reasons.append(reason)
        return cls(tuple(channels), tuple(units), np.array(lows), np.array(highs), np.array(saturation), tuple(reasons))

    @classmethod
    def of_recording(cls, recording: ImuRecording) -> ChannelLimits:
        return cls.of(recording.channels, recording.units, recording.placements)

    def expected(self, column: int) -> str:
        unit = self.units[column]
        return f"{self.low[column]:.6g} to {self.high[column]:.6g} {unit} ({self.reasons[column]})"


@dataclass
class SaturationReport:
    """Saturated samples per channel (count and first row); empty when none."""

    counts: dict[str, int] = field(default_factory=dict)
    first_row: dict[str, int] = field(default_factory=dict)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def __bool__(self) -> bool:
        return self.total > 0

    def message(self, where: str) -> str:
        parts = [f"{c} {n} (first at row {self.first_row[c] + 1})" for c, n in self.counts.items()]
        return f"{where}: {self.total} samples at the sensor's full scale (saturated): " + ", ".join(parts)


def check_values(values: np.ndarray, limits: ChannelLimits, where: Callable[[int, int], str]) -> SaturationReport:
    """Refuse the first impossible value (``where(row, column)`` names it); count saturated ones."""
    values = np.asarray(values, dtype=np.float64)
    report = SaturationReport()
    if values.size == 0:
        return report
    with np.errstate(invalid="ignore"):
        bad = (values < limits.low) | (values > limits.high)
    if bad.any():
        row, col = (int(i) for i in np.argwhere(bad)[0])
        raise ValidationError(f"{where(row, col)}: found {float(values[row, col])!r}, expected {limits.expected(col)}")
    saturated = np.abs(values) >= limits.saturation
    if saturated.any():
        for index in np.flatnonzero(saturated.any(axis=0)).tolist():
            name = limits.channels[index]
            report.counts[name] = int(saturated[:, index].sum())
            report.first_row[name] = int(np.argmax(saturated[:, index]))
    return report


def check_recording(recording: ImuRecording, owner: str, *, warn: bool = True) -> SaturationReport:
    """:func:`check_values` over a recording (``owner`` starts the messages, e.g. ``TcnEstimator.predict``);
    saturation is also a :class:`SaturationWarning` unless ``warn=False``."""
    limits = ChannelLimits.of_recording(recording)
    times = recording.times

    def where(row: int, col: int) -> str:
        return f"{owner}: sample {row} (t = {times[row]:.6g} s), channel {recording.channels[col]!r}"

    report = check_values(recording.values, limits, where)
    if report and warn:
        warnings.warn(report.message(owner), SaturationWarning, stacklevel=3)
    return report


def check_angles(values: np.ndarray, columns: Sequence[str], where: Callable[[int, int], str]) -> None:
    """Refuse finite angles beyond ±ANGLE_LIMIT_DEG (labels or estimates); NaN passes."""
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        return
    with np.errstate(invalid="ignore"):
        bad = np.abs(values) > ANGLE_LIMIT_DEG
    if bad.any():
        row, col = (int(i) for i in np.argwhere(bad)[0])
        raise ValidationError(
            f"{where(row, col)}: found {float(values[row, col])!r} deg, expected an angle within "
            f"±{ANGLE_LIMIT_DEG:g} deg (or no value) for {columns[col]!r}"
        )


__all__ = [
    "ANGLE_LIMIT_DEG",
    "OVER_RANGE_FRACTION",
    "PHYSICAL_LIMITS",
    "SATURATION_FRACTION",
    "ChannelLimits",
    "SaturationReport",
    "SaturationWarning",
    "check_angles",
    "check_recording",
    "check_values",
    "full_scale_si",
]
