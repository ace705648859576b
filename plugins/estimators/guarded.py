"""Input checks for training shared by the built-in estimators (``ridge``, ``tcn``): a mixin for
:class:`~hipkin_core.stages.Estimator` subclasses.

``fit`` (:meth:`GuardedInput.check_training_session`) refuses IMU values beyond the recording's declared
full scale or the physical limits, labels beyond ±180°, gaps in the time stamps and time stamps that
do not advance at the declared rate (:mod:`hipkin_core.plausibility`, :mod:`hipkin_core.timebase`);
saturated samples are a :class:`~hipkin_core.plausibility.SaturationWarning`.

The checks of ``predict`` and ``step`` (values, gaps, warm-up, live full-scale ranges: ``gap()``,
``stream_status()``, ``expect_placements()``) are the :class:`~hipkin_core.stages.Estimator` base
class's own input guard, which every estimator gets — see its docstring.
"""

from __future__ import annotations

from hipkin_core.containers import Session
from hipkin_core.plausibility import check_angles, check_recording
from hipkin_core.timebase import check_timebase


class GuardedInput:
    """Mixin: value, time and label checks for ``fit``."""

    def check_training_session(self, session: Session, what: str = "fit") -> None:
        """The base class's ``check_input`` on the session's IMU, and labels within ±180°."""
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
