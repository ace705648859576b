"""Input checks shared by the built-in estimators (``ridge``, ``tcn``, ``tcn-onnx``): a mixin for
:class:`~hipkin_core.stages.Estimator` subclasses.

* ``fit`` (:meth:`GuardedInput.check_training_session`) and ``predict`` (:meth:`GuardedInput.check_input`)
  refuse IMU values beyond the recording's declared full scale or the physical limits, labels beyond
  ±180°, gaps in the time stamps and time stamps that do not advance at the declared rate
  (:mod:`hipkin_core.plausibility`, :mod:`hipkin_core.timebase`); saturated samples are a
  :class:`~hipkin_core.plausibility.SaturationWarning`.
* ``step(values, time=None)`` runs a :class:`~hipkin_core.stream_guard.StreamGuard`: impossible values
  are refused without touching the history, and a time stamp more than 1.5 periods after the previous
  one (or a :meth:`GuardedInput.gap` call) resets the history — the documented rule — so the next
  ``receptive_field - 1`` estimates are warm-up, as ``predict`` gives on the segment after the gap.
  :meth:`GuardedInput.stream_status` says where the stream stands; :meth:`GuardedInput.expect_placements`
  declares the live sensors' full-scale ranges.

A subclass implements ``_reset_history()`` (forget the streaming state only) and calls
``self._admit(sample, time)`` in ``step`` after its own shape check.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from hipkin_core.containers import ImuRecording, SensorPlacement, Session
from hipkin_core.plausibility import check_angles, check_recording
from hipkin_core.stream_guard import StreamGuard, StreamStatus
from hipkin_core.timebase import check_timebase


class GuardedInput:
    """Mixin: value and time checks for ``fit``, ``predict`` and ``step``."""

    _stream_guard_: StreamGuard | None = None
    _expected_placements_: Mapping[str, SensorPlacement] | None = None

    # implemented by the estimator
    def _reset_history(self) -> None:
        raise NotImplementedError

    def _guard(self) -> StreamGuard:
        guard = self._stream_guard_
        if guard is None:
            me: Any = self
            guard = StreamGuard(
                type(self).__name__,
                me.input_channels,
                me.input_units,
                me.rate_hz,
                me.receptive_field,
                self._expected_placements_,
            )
            self._stream_guard_ = guard
        return guard

    def _admit(self, sample: np.ndarray, time: float | None) -> None:
        if self._guard().admit(sample, time):
            self._reset_history()

    def _forget_stream(self) -> None:
        """What ``reset()`` adds to ``_reset_history()``: the time line and counts start again."""
        self._stream_guard_ = None

    def gap(self) -> None:
        """Samples were lost since the last ``step``: forget the history (the next
        ``receptive_field - 1`` estimates are warm-up). ``step(values, time=t)`` does this by itself
        when ``t`` is more than 1.5 periods after the previous time stamp."""
        self._reset_history()
        self._guard().gap()

    def stream_status(self) -> StreamStatus:
        """Samples since the last reset or gap, whether the newest estimate is warm-up, gaps seen,
        saturated samples per channel and the newest time stamp."""
        return self._guard().status()

    def expect_placements(self, placements: Mapping[str, SensorPlacement] | None) -> None:
        """Declare the live sensors' placements: ``step`` then refuses values beyond their full-scale
        ranges (+5 %) and counts values at them as saturated."""
        self._expected_placements_ = dict(placements) if placements else None
        self._guard().expect(self._expected_placements_)

    # ------------------------------------------------------------------ batch
    def check_input(self, recording: ImuRecording, what: str) -> None:
        """Plausible values and a contiguous time line at the declared rate (``what``: e.g. ``predict``)."""
        owner = f"{type(self).__name__}.{what}"
        check_recording(recording, owner)
        times = recording.times
        check_timebase(times, recording.rate_hz, lambda row: f"{owner}: sample {row} (t = {times[row]:.6g} s)")

    def check_training_session(self, session: Session, what: str = "fit") -> None:
        """:meth:`check_input` on the session's IMU, and labels within ±180°."""
        owner = f"{type(self).__name__}.{what}: session {session.metadata.session_id!r}"
        check_recording(session.imu, owner)
        times = session.imu.times
        check_timebase(times, session.imu.rate_hz, lambda row: f"{owner}: sample {row} (t = {times[row]:.6g} s)")
        if session.labels is not None:
            labels = session.labels
            check_angles(
                labels.values,
                labels.columns,
                lambda row, col: f"{owner}: label {labels.columns[col]!r} at sample {row}",
            )


__all__ = ["GuardedInput"]
