"""Anti-aliased resampling of IMU recordings onto another rate (e.g. a 100 Hz export → a 50 Hz model).

Rules of :func:`resample_imu`:

* **Rational polyphase resampling** (:func:`scipy.signal.resample_poly`) by ``up / down``, the target
  over the source rate as a fraction (denominator at most :data:`MAX_DENOMINATOR`; a ratio that is not
  such a fraction is refused). The low-pass filter is a Kaiser-windowed FIR (β = :data:`KAISER_BETA`,
  ≈ 80 dB stop band) of ``2 · HALF_LENGTH_PERIODS · max(up, down) + 1`` taps with its cut-off at
  :data:`CUTOFF_FRACTION` of the lower of the two Nyquist frequencies: content up to ≈ 0.75 × the new
  Nyquist passes (18 Hz at 50 Hz: within 0.5 %), content above the new Nyquist is removed instead of
  folding back (aliasing) — to < 0.1 % from ≈ 1.1 × the new Nyquist (28 Hz at 50 Hz); a tone just above it
  (26 Hz at 50 Hz) is only reduced to ≈ 6 % (the filter's transition band).
* **Gaps stay gaps**: the recording is split where a time step exceeds :data:`GAP_PERIODS` source
  periods; each contiguous run is resampled on its own (nothing is interpolated across a gap) and its
  new time stamps start at the run's first time stamp, ``t0 + k / rate``, ending no later than the
  run's last sample (no extrapolation).
* Runs are padded by extending the line through their ends (``padtype="line"``), so a constant offset
  such as gravity does not ring at the run edges. The first and last ≈ ``HALF_LENGTH_PERIODS`` source
  samples of a run are still less accurate than its middle.

:func:`resample_session` resamples a session's IMU and puts its labels (linear, gap-aware,
:func:`~hipkin_core.resample.resample_angles`) and annotations (nearest source sample) on the new clock.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
from scipy import signal

from hipkin_core.containers import ImuRecording, Session
from hipkin_core.errors import ValidationError
from hipkin_core.resample import resample_angles

#: A time step longer than this many source periods splits the recording into separate runs.
GAP_PERIODS = 1.5
#: Largest denominator allowed in the ``up / down`` ratio.
MAX_DENOMINATOR = 1000
KAISER_BETA = 8.6
#: FIR half-length in periods of the slower of the two rates (taps = 2 · this · max(up, down) + 1).
HALF_LENGTH_PERIODS = 16
#: Cut-off of the anti-aliasing filter as a fraction of the lower Nyquist frequency.
CUTOFF_FRACTION = 0.95


def resample_ratio(source_hz: float, target_hz: float) -> tuple[int, int]:
    """``(up, down)`` with ``target_hz / source_hz == up / down``, or raise naming both rates."""
    for name, rate in (("source", source_hz), ("target", target_hz)):
        if not np.isfinite(rate) or rate <= 0:
            raise ValidationError(f"resample_imu: {name} rate must be a positive number of Hz, found {rate!r}")
    ratio = Fraction(float(target_hz) / float(source_hz)).limit_denominator(MAX_DENOMINATOR)
    if abs(float(ratio) * source_hz - target_hz) > 1e-9 * target_hz:
        raise ValidationError(
            f"resample_imu: {source_hz} Hz → {target_hz} Hz is not a ratio p/q with q ≤ {MAX_DENOMINATOR}; "
            "choose a target rate with a simpler ratio to the source"
        )
    return ratio.numerator, ratio.denominator


def anti_alias_filter(up: int, down: int) -> np.ndarray:
    """The FIR low-pass :func:`resample_imu` uses for ``up / down`` (unit gain; resample_poly scales it by ``up``)."""
    factor = max(up, down)
    taps = 2 * HALF_LENGTH_PERIODS * factor + 1
    return signal.firwin(taps, CUTOFF_FRACTION / factor, window=("kaiser", KAISER_BETA))


def contiguous_runs(times: np.ndarray, rate_hz: float) -> list[tuple[int, int]]:
    """``(start, stop)`` index pairs of the runs of ``times`` with no step longer than GAP_PERIODS periods."""
    times = np.asarray(times, dtype=np.float64)
    if times.size == 0:
        return []
    joined = np.diff(times) <= GAP_PERIODS / float(rate_hz)  # joined[i]: sample i + 1 continues i's run
    starts = [0, *(int(i) + 1 for i in np.flatnonzero(~joined))]
    stops = [*starts[1:], times.size]
    return list(zip(starts, stops))


def _resample_run(
    values: np.ndarray, times: np.ndarray, up: int, down: int, rate_hz: float
) -> tuple[np.ndarray, np.ndarray]:
    t0, t_last = float(times[0]), float(times[-1])
    count = int(np.floor((t_last - t0) * rate_hz + 1e-6)) + 1
    if values.shape[0] < 2:
        return values[:1].copy(), np.array([t0])
    out = signal.resample_poly(values, up, down, axis=0, window=anti_alias_filter(up, down), padtype="line")
    return out[:count], t0 + np.arange(min(count, out.shape[0])) / rate_hz


def resample_imu(recording: ImuRecording, rate_hz: float) -> ImuRecording:
    """``recording`` resampled to ``rate_hz`` (anti-aliased, gaps kept; see the module's rules).

    Channels, units, placements and frame convention are kept. A recording already at ``rate_hz``
    comes back unchanged.
    """
    if not isinstance(recording, ImuRecording):
        raise ValidationError(f"resample_imu: expected an ImuRecording, found {type(recording).__name__}")
    up, down = resample_ratio(recording.rate_hz, rate_hz)
    if up == down:
        return recording
    values, times = [], []
    for start, stop in contiguous_runs(recording.times, recording.rate_hz):
        run_values, run_times = _resample_run(
            recording.values[start:stop], recording.times[start:stop], up, down, float(rate_hz)
        )
        values.append(run_values)
        times.append(run_times)
    if not values:
        return recording.replace(rate_hz=float(rate_hz))
    return recording.replace(values=np.concatenate(values), times=np.concatenate(times), rate_hz=float(rate_hz))


def resample_session(session: Session, rate_hz: float) -> Session:
    """``session`` with its IMU resampled to ``rate_hz``, labels and annotations moved onto the new clock."""
    if not isinstance(session, Session):
        raise ValidationError(f"resample_session: expected a Session, found {type(session).__name__}")
    imu = resample_imu(session.imu, rate_hz)
    if imu is session.imu:
        return session
    labels = None
    if session.labels is not None:
        gap = GAP_PERIODS / session.imu.rate_hz
        labels = resample_angles(session.labels, imu.times, max_gap_s=gap)
    source = session.imu.times
    nearest = np.clip(np.searchsorted(source, imu.times), 1, max(source.size - 1, 1))
    if source.size > 1:
        nearest -= (imu.times - source[nearest - 1]) < (source[nearest] - imu.times)
    else:
        nearest[:] = 0
    annotations = {key: np.asarray(column)[nearest] for key, column in session.annotations.items()}
    return session.replace(imu=imu, labels=labels, annotations=annotations)


__all__ = [
    "CUTOFF_FRACTION",
    "GAP_PERIODS",
    "anti_alias_filter",
    "contiguous_runs",
    "resample_imu",
    "resample_ratio",
    "resample_session",
]
