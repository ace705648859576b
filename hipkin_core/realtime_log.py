"""The durable run log and the thread that writes it, so that the loop never waits for a disk.

:class:`SessionLogOutput` writes every tick as a row of a session file through
:class:`~hipkin_core.sessions.SessionWriter` (``<log dir>/<run id>.csv`` + ``.json``), so a run log reads
back with :func:`~hipkin_core.sessions.read_session` like any recording:

* ``time`` — seconds since the run's first tick (monotonic clock); the IMU columns — the sample as the
  estimator was given it (every source channel; for an invalid sample the held values, see below);
* annotations ``seq``, ``tick`` (int64), ``valid`` (bool), ``invalid`` (str: the sensors whose channels
  failed, ``;``-separated, empty when valid), ``warmup`` (bool), ``invalid_in_field`` (int64),
  ``sample_time`` (the source's time stamp), ``read_ms`` / ``inference_ms`` (this tick's sensor read
  and estimator step), and one ``est_<output>`` float64 column per estimator output (degrees).

A row whose ``valid`` is false holds values that were **not** read at that tick: drop those rows
(``estimates(session, valid_only=True)``, or mask ``session.annotations["valid"]``) before using the
IMU data for anything but replaying the run.

:class:`ThreadedOutputs` runs blocking outputs (this log, the estimates CSV, standard output) in one
writer thread fed through a **bounded** queue: the loop's ``emit`` is a ``put_nowait``; when the queue
is full the row is not written, and it is counted (``dropped``) and reported — never dropped silently
(the log's ``seq`` column shows the gap too). Durability: each row is handed to the operating system
with its own ``write`` as soon as the thread takes it (a ``kill -9`` of the process loses no complete
row that reached the thread); every ``sync_every_s`` (default 0.5 s) the thread ``fsync``\\ s the files,
also when no new row comes. **Loss bound on a power cut**: the rows of the last ``sync_every_s`` seconds
(25 rows at 50 Hz) plus any rows still queued (normally none: the thread keeps up by orders of
magnitude), and at worst a truncated last line, which the session reader drops with a warning.
"""

from __future__ import annotations

import os
import queue
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hipkin_core.containers import JointAngles, Session, SessionMetadata
from hipkin_core.errors import HipkinError, ValidationError
from hipkin_core.realtime_outputs import Estimate, Output, RunInfo
from hipkin_core.sessions.writer import SessionWriter

ESTIMATE_PREFIX = "est_"
LOG_ANNOTATIONS: dict[str, str] = {
    "seq": "int64",
    "tick": "int64",
    "valid": "bool",
    "invalid": "str",
    "warmup": "bool",
    "invalid_in_field": "int64",
    "sample_time": "float64",
    "read_ms": "float64",
    "inference_ms": "float64",
}


class SessionLogOutput(Output):
    """Writes the run into ``folder`` as the session ``<run id>.csv`` + ``.json`` (see the module
    docstring); ``sync_every_s``: the fsync interval of the data (the thread also fsyncs on its own
    interval), ``subject``: the sidecar's subject."""

    def __init__(
        self, folder: str | os.PathLike, *, subject: str = "unknown", sync_every_s: float = 0.5, overwrite: bool = False
    ):
        self.folder = Path(folder)
        self.subject = str(subject)
        self.sync_every_s = float(sync_every_s)
        self.overwrite = bool(overwrite)
        self._writer: SessionWriter | None = None
        self._names: tuple[str, ...] = ()

    def describe(self) -> str:
        return f"log {self.folder}"

    @property
    def stem(self) -> Path:
        return self.folder / self.info.session_id

    def open(self, info: RunInfo) -> None:
        super().open(info)
        self._names = tuple(ESTIMATE_PREFIX + name for name in info.outputs)
        metadata = SessionMetadata(
            session_id=info.session_id,
            subject=self.subject,
            protocol="hipkin run",
            label_source="none",
            notes="live run log: IMU as given to the estimator, estimates in est_* annotations",
            extra=dict(info.extra),
        )
        self._writer = SessionWriter(
            self.stem,
            metadata=metadata,
            channels=info.channels,
            units=info.units,
            rate_hz=info.rate_hz,
            placements=info.placements,
            annotations={**LOG_ANNOTATIONS, **dict.fromkeys(self._names, "float64")},
            # The writer thread fsyncs every sync_every_s of wall time; the writer's own data-time rule
            # (twice as long) is only a backstop for use outside the thread.
            sync_every_s=2 * self.sync_every_s,
            sync_every_rows=max(1, round(2 * self.sync_every_s * info.rate_hz)),
            overwrite=self.overwrite,
        )

    def emit(self, estimate: Estimate) -> None:
        if self._writer is None:
            raise HipkinError("SessionLogOutput.emit before open()")
        annotations: dict[str, Any] = {
            "seq": estimate.seq,
            "tick": estimate.tick,
            "valid": estimate.valid,
            "invalid": ";".join(estimate.invalid),
            "warmup": estimate.warmup,
            "invalid_in_field": estimate.invalid_in_field,
            "sample_time": estimate.sample_time,
            "read_ms": estimate.read_ms,
            "inference_ms": estimate.inference_ms,
        }
        annotations.update(zip(self._names, estimate.angles.tolist()))
        self._writer.append(estimate.time, estimate.values, annotations=annotations)

    def sync(self) -> None:
        if self._writer is not None:
            self._writer.flush()

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()


def estimates(session: Session, *, valid_only: bool = False) -> JointAngles:
    """The estimates of a run log read with :func:`~hipkin_core.sessions.read_session`, as
    :class:`JointAngles` on the log's clock (warm-up flagged); ``valid_only`` keeps the rows whose
    sample was read fresh."""
    names = [key for key in session.annotations if key.startswith(ESTIMATE_PREFIX)]
    if not names or "valid" not in session.annotations:
        raise ValidationError(
            f"session {session.metadata.session_id!r}: not a hipkin run log (no est_* / valid annotations)"
        )
    keep = np.asarray(session.annotations["valid"], bool) if valid_only else np.ones(len(session.imu), bool)
    values = np.column_stack([np.asarray(session.annotations[n], np.float64) for n in names])
    return JointAngles(
        values[keep],
        session.imu.times[keep],
        columns=tuple(n[len(ESTIMATE_PREFIX) :] for n in names),
        definition=f"estimates of run {session.metadata.session_id}",
        warmup=np.asarray(session.annotations["warmup"], bool)[keep],
    )


_CLOSE = object()


def _lower_priority(nice: int) -> None:
    """Raise the calling thread's nice value by ``nice`` (Linux schedules threads as tasks), so that waking
    the writer never preempts the loop; elsewhere, or if refused, nothing happens."""
    if nice <= 0 or not hasattr(os, "setpriority") or not sys.platform.startswith("linux"):
        return
    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, min(os.getpriority(os.PRIO_PROCESS, tid) + nice, 19))
    except OSError:
        pass


class ThreadedOutputs:
    """Runs ``outputs`` in one writer thread fed through a bounded queue of ``queue_size`` rows (see
        the module docstring). ``emit`` never blocks: it returns False (and counts the row in
        :attr:`dropped`) when the queue is full. A failing output stops the thread; :attr:`error` holds the
        exception and the loop stops (the log is not optional). The thread runs ``nice`` steps below the loop
    (Linux), so that waking it for a row does not preempt the loop."""

    def __init__(self, outputs: Sequence[Output], *, queue_size: int = 1024, sync_every_s: float = 0.5, nice: int = 10):
        if int(queue_size) < 1 or not sync_every_s > 0:
            raise ValidationError(
                f"ThreadedOutputs: queue_size must be >= 1 and sync_every_s > 0, found {queue_size!r}, {sync_every_s!r}"
            )
        self.outputs = list(outputs)
        self.queue_size = int(queue_size)
        self.sync_every_s = float(sync_every_s)
        self.nice = int(nice)
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=self.queue_size)
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self.dropped = 0
        self.written = 0
        self.syncs = 0
        self.max_queued = 0
        #: CPU time the writer thread used (s), from ``time.thread_time``.
        self.cpu_s = 0.0

    def open(self, info: RunInfo) -> None:
        for output in self.outputs:
            output.open(info)
        self._thread = threading.Thread(target=self._run, name="hipkin-writer", daemon=True)
        self._thread.start()

    def emit(self, estimate: Estimate) -> bool:
        try:
            self._queue.put_nowait(estimate)
        except queue.Full:
            self.dropped += 1
            return False
        return True

    @property
    def queued(self) -> int:
        return self._queue.qsize()

    def _run(self) -> None:
        _lower_priority(self.nice)
        get = self._queue.get
        dirty = False
        last_sync = time.monotonic()
        try:
            while True:
                timeout = max(0.0, last_sync + self.sync_every_s - time.monotonic())
                try:
                    item = get(timeout=timeout) if dirty else get()
                except queue.Empty:
                    item = None
                if item is _CLOSE:
                    break
                if item is not None:
                    queued = self._queue.qsize() + 1
                    if queued > self.max_queued:
                        self.max_queued = queued
                    for output in self.outputs:
                        output.emit(item)
                    self.written += 1
                    if not dirty:
                        dirty, last_sync = True, time.monotonic()
                if dirty and time.monotonic() - last_sync >= self.sync_every_s:
                    for output in self.outputs:
                        output.sync()
                    self.syncs += 1
                    dirty, last_sync = False, time.monotonic()
        except BaseException as exc:  # noqa: BLE001 - reported to the loop, which stops the run
            self.error = exc
        finally:
            self.cpu_s = time.thread_time()

    def close(self, timeout_s: float = 30.0) -> None:
        """Write what is queued, stop the thread, close every output (fsync). Raises the thread's error."""
        thread, self._thread = self._thread, None
        if thread is not None and thread.is_alive():
            self._queue.put(_CLOSE)
            thread.join(timeout_s)
            if thread.is_alive():
                print(f"hipkin run: the writer thread did not finish within {timeout_s} s", file=sys.stderr)
        errors = [self.error] if self.error is not None else []
        for output in self.outputs:
            try:
                output.close()
            except Exception as exc:  # noqa: BLE001 - close every output, then report
                errors.append(exc)
        if errors:
            first = errors[0]
            raise HipkinError(f"run log: {type(first).__name__}: {first}") from first


__all__ = ["ESTIMATE_PREFIX", "LOG_ANNOTATIONS", "SessionLogOutput", "ThreadedOutputs", "estimates"]
