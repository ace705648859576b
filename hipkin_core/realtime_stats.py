"""Live statistics of the real-time loop in constant memory: latency histograms and counters.

:class:`LatencyHistogram` keeps durations in logarithmic bins 1 % wide (``bin = floor(100 · ln ns)``),
so a run of any length costs a few kilobytes and a percentile is known to within 1 % (it is reported
as the upper edge of its bin: never optimistic); the maximum and the sum are exact.
:class:`LoopStats` holds one histogram per stage of an iteration — ``read`` (the sensor read: I2C on
the suit), ``inference`` (the estimator's ``step``), ``output`` (UDP send + handing the row to the
logger thread) and ``iteration`` (all of it) — for the whole run and for the current reporting window,
plus the counters the loop keeps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

_BINS_PER_E = 100  # bins per factor e: bin edges 1.005 % apart


class LatencyHistogram:
    """Durations (ns) in 1 %-wide logarithmic bins; exact count, sum and maximum."""

    __slots__ = ("_bins", "count", "total_ns", "max_ns")

    def __init__(self) -> None:
        self._bins: dict[int, int] = {}
        self.count = 0
        self.total_ns = 0
        self.max_ns = 0

    def add(self, duration_ns: int) -> None:
        key = int(math.log(duration_ns) * _BINS_PER_E) if duration_ns > 1 else 0
        bins = self._bins
        bins[key] = bins.get(key, 0) + 1
        self.count += 1
        self.total_ns += duration_ns
        if duration_ns > self.max_ns:
            self.max_ns = duration_ns

    def percentile_ns(self, q: float) -> float:
        """The ``q``-th percentile (0-100): the upper edge of the bin holding it, capped at the maximum;
        NaN when empty."""
        if not self.count:
            return math.nan
        rank = max(1, math.ceil(q / 100.0 * self.count))
        seen = 0
        for key in sorted(self._bins):
            seen += self._bins[key]
            if seen >= rank:
                return min(math.exp((key + 1) / _BINS_PER_E), float(self.max_ns))
        return float(self.max_ns)  # pragma: no cover - rank <= count always lands in a bin

    @property
    def mean_ns(self) -> float:
        return self.total_ns / self.count if self.count else math.nan

    def summary_ms(self) -> dict[str, float]:
        """p50, p99, max and mean in milliseconds."""
        return {
            "p50_ms": self.percentile_ns(50) / 1e6,
            "p99_ms": self.percentile_ns(99) / 1e6,
            "max_ms": self.max_ns / 1e6 if self.count else math.nan,
            "mean_ms": self.mean_ns / 1e6,
        }


STAGES = ("read", "inference", "output", "iteration")


def _histograms() -> dict[str, LatencyHistogram]:
    return {stage: LatencyHistogram() for stage in STAGES}


@dataclass
class LoopStats:
    """Counters and per-stage latency of a run (``total``) and of the current window (``window``)."""

    iterations: int = 0
    #: Iterations that ended after their tick's deadline (the start of the next period).
    late: int = 0
    #: Periods that got no iteration because an earlier one ran over (or trigger edges lost).
    skipped: int = 0
    #: Samples with at least one non-finite channel (a failed sensor read), held for the estimator.
    invalid: int = 0
    #: Of those, samples the estimator refused (an impossible value), held instead.
    refused: int = 0
    #: Periods with no sample at all that the estimator got held values for (short gaps).
    held: int = 0
    #: Runs of more than ``max_hold`` missing periods: the estimator's history was reset (``gap()``).
    gaps: int = 0
    #: Rows the logger's queue had no room for (never written; see the logger).
    log_dropped: int = 0
    #: UDP datagrams the operating system refused to send.
    udp_errors: int = 0
    #: Largest delay between a tick's time and the loop waking for it (ns).
    max_wake_late_ns: int = 0
    total: dict[str, LatencyHistogram] = field(default_factory=_histograms)
    window: dict[str, LatencyHistogram] = field(default_factory=_histograms)

    @property
    def deadline_misses(self) -> int:
        """Late iterations plus skipped periods: every period whose sample was not done in time."""
        return self.late + self.skipped

    def add(self, read_ns: int, inference_ns: int, output_ns: int, iteration_ns: int) -> None:
        for stage, value in zip(STAGES, (read_ns, inference_ns, output_ns, iteration_ns)):
            self.total[stage].add(value)
            self.window[stage].add(value)
        self.iterations += 1

    def new_window(self) -> None:
        self.window = _histograms()

    def line(self, elapsed_s: float, *, window: bool = True) -> str:
        """One status line: ``iteration p50/p99/max``, misses, invalid samples and the stage split."""
        hists = self.window if window else self.total
        it = hists["iteration"].summary_ms()
        split = " / ".join(f"{stage} {hists[stage].mean_ns / 1e6:.3f}" for stage in STAGES[:3])
        text = (
            f"t={elapsed_s:7.1f}s n={self.iterations} | iteration p50 {it['p50_ms']:.3f} p99 {it['p99_ms']:.3f} "
            f"max {it['max_ms']:.3f} ms | deadline misses {self.deadline_misses} (late {self.late}, skipped "
            f"{self.skipped}) | invalid samples {self.invalid} | held {self.held} gaps {self.gaps} | mean ms: {split}"
        )
        if self.log_dropped:
            text += f" | LOG QUEUE OVERFLOW: {self.log_dropped} rows not logged"
        if self.udp_errors:
            text += f" | udp send errors {self.udp_errors}"
        return text

    def as_dict(self) -> dict[str, object]:
        return {
            "iterations": self.iterations,
            "deadline_misses": self.deadline_misses,
            "late": self.late,
            "skipped": self.skipped,
            "invalid_samples": self.invalid,
            "refused_samples": self.refused,
            "held_periods": self.held,
            "gaps": self.gaps,
            "log_dropped": self.log_dropped,
            "udp_errors": self.udp_errors,
            "max_wake_late_ms": self.max_wake_late_ns / 1e6,
            **{stage: self.total[stage].summary_ms() for stage in STAGES},
        }


__all__ = ["LatencyHistogram", "LoopStats", "STAGES"]
