"""Savitzky-Golay smoothing with the window given in seconds, in samples, or by the cutoff it keeps.

Conventions
-----------
* The window is set in seconds (``window_s``), in samples (``window``) or by the cutoff it must keep
  (``target_cutoff_hz``), one of the three. In samples it is ``round(window_s * rate)``, where the rate comes
  from the median time step (see :mod:`hipkin_core.gaps`: data must be uniformly sampled, NaN gaps are
  respected). With ``target_cutoff_hz`` it is the longest odd window whose -3 dB cutoff at the data's
  rate is at least ``target_cutoff_hz``: the same smoothing in Hz at any frame rate (6 Hz: 9 samples at 30 Hz, 13 at
  50, 17 at 60, 27 at 100), where a window in seconds gives a cutoff that moves with the rounding.
* An even window is rounded up to the next odd one: scipy's even-window filter is centred half a
  sample off, which would shift the output in time. An explicitly given even ``window`` warns.
* The window is never narrower than the smallest odd length above ``polyorder`` (a window of
  ``polyorder + 1`` samples fits every point exactly, i.e. passes the data through).
* A finite run shorter than the window is smoothed with the largest odd window that fits in it and
  still exceeds ``polyorder``; a run of ``polyorder + 1`` samples or fewer is returned unfiltered.
* Edges are handled by scipy's ``mode="interp"`` (a polynomial fitted to the first/last window).
* A long window flattens gait peaks. The filter's -3 dB cutoff is computed numerically from its
  coefficients at the data's rate (:meth:`SavitzkyGolayFilter.cutoff_hz`) and a :class:`UserWarning`
  is issued when it is below ``min_cutoff_hz`` (default 6 Hz; set 0 to disable).

The default ``window_s=0.2`` with ``polyorder=4`` has a -3 dB cutoff of about 8 Hz at 30, 50, 60 and
100 Hz (windows of 7, 11, 13 and 21 samples), which keeps a knee swing peak within 2 degrees.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.optimize import brentq
from scipy.signal import freqz, savgol_coeffs, savgol_filter

from hipkin_core.errors import ValidationError
from hipkin_core.gaps import apply_by_runs
from hipkin_core.stages import Filter
from hipkin_plugins.filters.params import check_int, check_number


class _DefaultWindowS(float):
    """The default ``window_s``: a float that lets ``window=...`` alone be told apart from both given."""


DEFAULT_WINDOW_S: float = _DefaultWindowS(0.2)

#: The paper's preset: a window of "50" frames, read as 1.0 s (50 samples at 50 Hz), polyorder 4.
PAPER_WINDOW_S = 1.0
PAPER_POLYORDER = 4

_HALF_POWER = 1.0 / math.sqrt(2.0)


def _odd_up(n: int) -> int:
    return n if n % 2 else n + 1


#: The longest window computed: past a few thousand samples scipy's coefficients lose their DC gain.
MAX_WINDOW = 2001


def _min_window(polyorder: int) -> int:
    """Smallest odd window longer than ``polyorder``."""
    return _odd_up(polyorder + 1)


@lru_cache(maxsize=256)
def savgol_cutoff_hz(window: int, polyorder: int, rate_hz: float) -> float:
    """-3 dB frequency (Hz) of the centred Savitzky-Golay smoother at ``rate_hz``.

    The first frequency at which the magnitude response falls to 1/sqrt(2), located on a dense
    :func:`scipy.signal.freqz` grid and refined by root finding. Returns the Nyquist frequency when the
    response never drops that far (e.g. ``window == polyorder + 1``, which passes data through).
    """
    coeffs = savgol_coeffs(window, polyorder)
    freqs, response = freqz(coeffs, worN=4096, fs=rate_hz)
    magnitude = np.abs(response)
    below = np.flatnonzero(magnitude < _HALF_POWER)
    if below.size == 0:
        return rate_hz / 2.0
    i = int(below[0])
    if i == 0:  # no gain even at 0 Hz: coefficients past what savgol_coeffs computes soundly
        raise ValidationError(f"savgol_cutoff_hz: a window of {window} samples has no DC gain (numerically broken)")
    taps = np.arange(coeffs.size)

    def excess(f: float) -> float:
        return float(np.abs(np.sum(coeffs * np.exp(-2j * np.pi * f * taps / rate_hz)))) - _HALF_POWER

    return float(brentq(excess, freqs[i - 1], freqs[i], xtol=1e-9))


def window_for_cutoff(cutoff_hz: float, polyorder: int, rate_hz: float) -> int:
    """The longest odd window whose -3 dB cutoff at ``rate_hz`` is at least ``cutoff_hz``, from the shortest
    window that smooths (``polyorder + 2`` or more samples; ``polyorder + 1`` passes data through) up to
    :data:`MAX_WINDOW`. When even the shortest cannot keep ``cutoff_hz`` (a high cutoff, or a low frame
    rate: 6 Hz needs 22 Hz or more at order 4), that one, with a warning saying what it keeps instead."""
    window = _odd_up(polyorder + 2)
    cutoff = savgol_cutoff_hz(window, polyorder, rate_hz)
    if cutoff < cutoff_hz:
        warnings.warn(
            f"SavitzkyGolayFilter: no window keeps target_cutoff_hz={cutoff_hz:g} Hz at {rate_hz:.4g} Hz with "
            f"polyorder {polyorder}; the shortest that smooths, {window} samples, keeps {cutoff:.2f} Hz (lower "
            "the target or the polyorder, or filter before subsampling)",
            UserWarning,
            stacklevel=6,
        )
        return window
    return _longest_keeping(cutoff_hz, polyorder, rate_hz, window)


@lru_cache(maxsize=64)
def _longest_keeping(cutoff_hz: float, polyorder: int, rate_hz: float, window: int) -> int:
    """The search of :func:`window_for_cutoff` from ``window`` (which keeps the cutoff), once per setting:
    a low cutoff at a high rate walks up to a thousand windows."""
    while window + 2 <= MAX_WINDOW and savgol_cutoff_hz(window + 2, polyorder, rate_hz) >= cutoff_hz:
        window += 2
    return window


class SavitzkyGolayFilter(Filter):
    """Zero-phase Savitzky-Golay smoother of angles or keypoint tracks.

    Parameters (keyword-only)
    -------------------------
    window_s:
        Window length in seconds (default 0.2 s). Mutually exclusive with ``window``.
    window:
        Window length in samples. An even value is rounded up to the next odd one, with a warning.
    target_cutoff_hz:
        The -3 dB cutoff the window must keep: the longest odd window whose cutoff at the data's rate
        is at least this. One of ``window_s``, ``window`` and ``target_cutoff_hz``.
    polyorder:
        Order of the local polynomial (default 4).
    min_cutoff_hz:
        Warn when the -3 dB cutoff at the data's rate is below this (default 6 Hz; 0 disables).
    """

    exclusive_params = (frozenset({"window_s", "window", "target_cutoff_hz"}),)

    def __init__(
        self,
        *,
        window_s: float | None = DEFAULT_WINDOW_S,
        window: int | None = None,
        polyorder: int = 4,
        min_cutoff_hz: float = 6.0,
        target_cutoff_hz: float | None = None,
    ) -> None:
        owner = type(self).__name__
        if (window is not None or target_cutoff_hz is not None) and isinstance(window_s, _DefaultWindowS):
            window_s = None
        given = {
            k: v
            for k, v in (("window_s", window_s), ("window", window), ("target_cutoff_hz", target_cutoff_hz))
            if v is not None
        }
        if len(given) != 1:
            found = ", ".join(f"{k}={v!r}" for k, v in given.items()) or "none of them"
            raise ValidationError(
                f"{owner}: give one of window_s (seconds), window (samples) or target_cutoff_hz (the -3 dB "
                f"cutoff to keep); found {found}"
            )
        self.polyorder = check_int(owner, "polyorder", polyorder, minimum=0)
        if window_s is None or isinstance(window_s, _DefaultWindowS):  # the default stays recognisable in get_params
            self.window_s = window_s
        else:
            self.window_s = check_number(owner, "window_s", window_s)
        self.window = None if window is None else check_int(owner, "window", window, minimum=1)
        if self.window is not None:
            if self.window <= self.polyorder:
                raise ValidationError(f"{owner}: window={self.window} samples must exceed polyorder={self.polyorder}")
            if self.window > MAX_WINDOW:
                raise ValidationError(f"{owner}: window={self.window} samples; expected at most {MAX_WINDOW}")
            if self.window % 2 == 0:
                warnings.warn(
                    f"{owner}: window={self.window} is even; using {self.window + 1} samples instead "
                    "(an even Savitzky-Golay window shifts the output by half a sample)",
                    UserWarning,
                    stacklevel=2,
                )
        self.min_cutoff_hz = check_number(owner, "min_cutoff_hz", min_cutoff_hz, inclusive=True)
        self.target_cutoff_hz = (
            None if target_cutoff_hz is None else check_number(owner, "target_cutoff_hz", target_cutoff_hz)
        )

    @classmethod
    def paper(cls, **overrides: Any) -> SavitzkyGolayFilter:
        """The paper's preset: window "50" frames, polyorder 4.

        The paper does not state the frame rate; we read it as 1.0 s (50 samples at 50 Hz). Such a long
        window flattens gait peaks (its -3 dB cutoff is about 1.7 Hz at any rate), so applying this preset
        warns unless ``min_cutoff_hz`` is lowered. It is kept to reproduce the paper, not as a default.
        """
        params: dict[str, Any] = {"window_s": PAPER_WINDOW_S, "polyorder": PAPER_POLYORDER}
        params.update(overrides)
        return cls(**params)

    def get_params(self) -> dict[str, Any]:
        return {
            "window_s": self.window_s,
            "window": self.window,
            "polyorder": self.polyorder,
            "min_cutoff_hz": self.min_cutoff_hz,
            "target_cutoff_hz": self.target_cutoff_hz,
        }

    def window_samples(self, rate_hz: float) -> int:
        """Odd window length in samples used at ``rate_hz``."""
        rate = check_number(type(self).__name__, "rate_hz", rate_hz)
        if self.target_cutoff_hz is not None:
            return window_for_cutoff(self.target_cutoff_hz, self.polyorder, float(rate))
        if self.window is not None:
            n = self.window
        else:
            assert self.window_s is not None
            n = int(math.floor(self.window_s * rate + 0.5))
            if n > MAX_WINDOW:
                raise ValidationError(
                    f"{type(self).__name__}: window_s={self.window_s:g} s is {n} samples at {rate:g} Hz; expected at "
                    f"most {MAX_WINDOW} (use target_cutoff_hz, or a shorter window)"
                )
        return max(_odd_up(n), _min_window(self.polyorder))

    def settings_at(self, rate_hz: float) -> dict[str, Any]:
        """The window in samples and its -3 dB cutoff at ``rate_hz`` (recorded in the labels' provenance)."""
        window = self.window_samples(rate_hz)
        return {
            "window_samples": window,
            "cutoff_hz": round(savgol_cutoff_hz(window, self.polyorder, float(rate_hz)), 3),
        }

    def cutoff_hz(self, rate_hz: float) -> float:
        """-3 dB cutoff (Hz) of this filter's full window at ``rate_hz``."""
        return savgol_cutoff_hz(self.window_samples(rate_hz), self.polyorder, float(rate_hz))

    def filter_array(self, values: np.ndarray, times: np.ndarray) -> np.ndarray:
        return apply_by_runs(values, times, type(self).__name__, self._run_filter)

    def _run_filter(self, rate_hz: float) -> Callable[[np.ndarray], np.ndarray]:
        window = self.window_samples(rate_hz)
        self._warn_if_flattening(window, rate_hz)
        polyorder = self.polyorder

        def run_filter(block: np.ndarray) -> np.ndarray:
            length = block.shape[0]
            if length <= polyorder + 1:
                return block
            fitted = min(window, length if length % 2 else length - 1)
            return savgol_filter(block, fitted, polyorder, axis=0, mode="interp")

        return run_filter

    def _warn_if_flattening(self, window: int, rate_hz: float) -> None:
        if self.min_cutoff_hz <= 0 or window <= self.polyorder + 1:  # that window passes the data through
            return
        cutoff = savgol_cutoff_hz(window, self.polyorder, float(rate_hz))
        if self.target_cutoff_hz is not None and cutoff < self.target_cutoff_hz:
            return  # the window search said it cannot keep the target
        if cutoff < self.min_cutoff_hz:
            given = "raise target_cutoff_hz" if self.target_cutoff_hz is not None else "use a shorter window"
            warnings.warn(
                f"{type(self).__name__}: a window of {window} samples ({window / rate_hz:.3g} s at "
                f"{rate_hz:.4g} Hz) with polyorder {self.polyorder} has a -3 dB cutoff of {cutoff:.2f} Hz, "
                f"below min_cutoff_hz={self.min_cutoff_hz:g} Hz: it will flatten gait peaks such as the knee "
                f"swing peak; {given}, or set min_cutoff_hz=0 to silence this warning",
                UserWarning,
                stacklevel=5,
            )
