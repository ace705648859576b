"""Time is data: gaps in the time stamps and rates that do not match them.

With a declared rate ``r`` (period ``P = 1/r``):

* a step between two time stamps of more than ``GAP_FACTOR × P`` (1.5 periods: at least one sample
  missing) is a **gap**;
* a stretch of at least ``RATE_MIN_SAMPLES`` contiguous samples whose time stamps advance at a rate
  more than ``rate_tolerance`` (default 2 %) away from ``r`` does **not match** the declared rate.

:func:`check_timebase` refuses either, naming where (``where(row)``: a file and line, or a sample),
the times and the size of the gap; :func:`split_at_gaps` cuts a session into its contiguous segments
instead (explicitly: the caller asks for it), each named ``<session id>#seg<k>`` with the rows it came
from in ``metadata.extra["segment"]``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hipkin_core.containers import Session
from hipkin_core.errors import ValidationError

GAP_FACTOR = 1.5
RATE_TOLERANCE = 0.02
RATE_MIN_SAMPLES = 20


@dataclass(frozen=True)
class TimeGap:
    """A gap before row ``row``: ``before`` and ``after`` are the time stamps around it."""

    row: int
    before: float
    after: float
    missing: int  # samples that the declared rate puts into the gap

    @property
    def seconds(self) -> float:
        return self.after - self.before


def find_gaps(times: np.ndarray, rate_hz: float) -> list[TimeGap]:
    """Every gap (a step of more than GAP_FACTOR periods) in ``times``."""
    times = np.asarray(times, dtype=np.float64)
    if len(times) < 2:
        return []
    steps = np.diff(times)
    rows = np.flatnonzero(steps > GAP_FACTOR / rate_hz) + 1
    return [
        TimeGap(int(r), float(times[r - 1]), float(times[r]), max(1, round(steps[r - 1] * rate_hz) - 1)) for r in rows
    ]


def _segments(length: int, gaps: list[TimeGap]) -> list[tuple[int, int]]:
    edges = [0, *(g.row for g in gaps), length]
    return [(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def check_timebase(
    times: np.ndarray,
    rate_hz: float,
    where: Callable[[int], str],
    *,
    rate_tolerance: float = RATE_TOLERANCE,
    allow_gaps: bool = False,
) -> list[TimeGap]:
    """Refuse gaps (unless ``allow_gaps``; then they are returned) and stretches whose time stamps do
    not advance at ``rate_hz``. ``where(row)`` names row ``row`` in messages."""
    times = np.asarray(times, dtype=np.float64)
    gaps = find_gaps(times, rate_hz)
    if gaps and not allow_gaps:
        gap = gaps[0]
        more = f" (and {len(gaps) - 1} more gaps)" if len(gaps) > 1 else ""
        raise ValidationError(
            f"{where(gap.row)}: time {gap.after!r} s follows {gap.before!r} s, a gap of {gap.seconds:.4g} s "
            f"(about {gap.missing} samples missing at {rate_hz:g} Hz){more}; expected contiguous samples — split the "
            f"session at its gaps (split_at_gaps, --split-gaps) or record without drops"
        )
    for start, stop in _segments(len(times), gaps):
        if stop - start < RATE_MIN_SAMPLES:
            continue
        actual = (stop - start - 1) / (times[stop - 1] - times[start])
        if abs(actual / rate_hz - 1.0) > rate_tolerance:
            raise ValidationError(
                f"{where(start)}: the time stamps of rows {start + 1}-{stop} advance at {actual:.4g} Hz, the declared "
                f"rate is {rate_hz:g} Hz (off by {abs(actual / rate_hz - 1):.1%}, more than {rate_tolerance:.0%}); "
                f"expected time stamps at the declared rate — fix rate_hz or resample"
            )
    return gaps


def split_at_gaps(session: Session, *, min_samples: int = 1) -> list[Session]:
    """The contiguous segments of ``session`` (cut at every gap), each at least ``min_samples`` long.

    A session without gaps comes back as ``[session]`` unchanged."""
    from hipkin_core.splits import slice_session

    gaps = find_gaps(session.imu.times, session.imu.rate_hz)
    if not gaps:
        return [session]
    out = []
    for k, (start, stop) in enumerate(_segments(len(session.imu), gaps), start=1):
        if stop - start < min_samples:
            continue
        part = slice_session(session, start, stop)
        meta = part.metadata
        extra = {**meta.extra, "segment": {"index": k, "start_row": start, "stop_row": stop, "of": len(gaps) + 1}}
        out.append(
            part.replace(metadata=meta.model_copy(update={"session_id": f"{meta.session_id}#seg{k}", "extra": extra}))
        )
    return out


__all__ = [
    "GAP_FACTOR",
    "RATE_MIN_SAMPLES",
    "RATE_TOLERANCE",
    "TimeGap",
    "check_timebase",
    "find_gaps",
    "split_at_gaps",
]
