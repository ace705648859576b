"""The durable streaming :class:`SessionWriter` of a live recording."""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pydantic

from hipkin_core.containers import ImuRecording, SensorPlacement, SessionMetadata
from hipkin_core.conventions import FRAME_CONVENTION
from hipkin_core.errors import ValidationError
from hipkin_core.locks import WriteLock
from hipkin_core.sessions.blocks import BLOCK_ROWS
from hipkin_core.sessions.cells import _csv_line, _format_annotation, _format_float
from hipkin_core.sessions.fileio import (
    PathLike,
    _atomic_write,
    _check_new,
    _fsync_dir,
    _json_bytes,
    _pydantic_message,
    os_error,
    session_paths,
)
from hipkin_core.sessions.schema import AnnotationSpec, ChannelSpec, LabelSpec, SessionSidecar
from hipkin_core.sessions.sidecar import _check_column_names, _validate_sidecar_content


class SessionWriter:
    """Durable streaming writer of a live recording, row by row.

    Use as a context manager::

        with SessionWriter("runs/s1", metadata=meta, channels=IMU_CHANNELS, rate_hz=50.0) as writer:
            for sample in source.samples():
                writer.append(sample.time, sample.values)

    Start-up runs under the session's lock file (``<stem>.csv.lock``, held until :meth:`close`; a second
    writer of the same session is refused naming the first one's pid, a lock left by a killed process
    is taken over). With ``overwrite=True`` an old sidecar is removed first; then the CSV header is
    written and synced, then the new sidecar (``complete: false``, no row count or sha256), so a kill at
    any moment never leaves new metadata over old rows.
    Each row goes to the operating system with its own ``write`` call (no user-space buffer), so a
    crash or ``kill -9`` of the process loses nothing that was appended; a power cut loses at most the
    rows since the last :meth:`flush`, which runs ``os.fsync`` every ``sync_every_s`` seconds of
    *data time* or every ``sync_every_rows`` rows, whichever comes first, and on :meth:`close`. What a
    power cut leaves is at worst a truncated last line, which :func:`read_session` drops with a warning.
    Every ``block_rows`` rows the CSV is synced and the sha256 of that block is added to the sidecar
    (``block_sha256``), so the rows of every finished block stay verifiable after a crash.
    :meth:`close` (also on leaving the ``with`` block, even by an exception) fills in the row count,
    sha256 and the last block's checksum and marks the sidecar complete.

    ``labels`` are the angle label column names (values given per row, NaN = none); ``annotations``
    maps annotation names to dtypes (``"float64"``, ``"int64"``, ``"bool"``, ``"str"``, ...).
    """

    def __init__(
        self,
        path_stem: PathLike,
        *,
        metadata: SessionMetadata,
        channels: Sequence[str],
        rate_hz: float,
        units: Sequence[str] | None = None,
        placements: Mapping[str, SensorPlacement] | None = None,
        frame_convention: str = FRAME_CONVENTION,
        labels: Sequence[str] = (),
        label_definition: str = "unspecified",
        annotations: Mapping[str, str] | None = None,
        sync_every_s: float = 0.5,
        sync_every_rows: int = 100,
        block_rows: int = BLOCK_ROWS,
        overwrite: bool = False,
    ):
        if not isinstance(metadata, SessionMetadata):
            raise ValidationError(f"SessionWriter.metadata: expected SessionMetadata, found {type(metadata).__name__}")
        if not sync_every_s > 0 or int(sync_every_rows) < 1 or int(block_rows) < 1:
            raise ValidationError(
                f"SessionWriter: sync_every_s must be > 0 and sync_every_rows, block_rows >= 1, found "
                f"{sync_every_s!r}, {sync_every_rows!r}, {block_rows!r}"
            )
        # An empty recording validates channel names, units, rate and placements the container's way.
        empty = ImuRecording(
            np.zeros((0, len(channels))),
            np.zeros(0),
            rate_hz,
            tuple(channels),
            units=None if units is None else tuple(units),  # type: ignore[arg-type]  # None: SI
            placements=dict(placements or {}),
            frame_convention=frame_convention,
        )
        label_spec = None
        if labels:
            _check_column_names(labels, "label column")
            label_spec = LabelSpec(columns=tuple(labels), definition=label_definition, source=metadata.label_source)
        try:
            annotation_specs = tuple(AnnotationSpec(name=n, dtype=d) for n, d in dict(annotations or {}).items())
        except pydantic.ValidationError as error:
            raise ValidationError(_pydantic_message("SessionWriter.annotations", error)) from None
        _check_column_names([a.name for a in annotation_specs], "annotation")
        self.csv_path, self.sidecar_path = session_paths(path_stem)
        self._sidecar = SessionSidecar(
            metadata=metadata,
            rate_hz=empty.rate_hz,
            frame_convention=frame_convention,
            channels=tuple(ChannelSpec(name=c, unit=u) for c, u in zip(empty.channels, empty.units)),
            placements=dict(empty.placements),
            labels=label_spec,
            annotations=annotation_specs,
            rows=None,
            sha256=None,
            complete=False,
        )
        _validate_sidecar_content(self._sidecar, f"SessionWriter({self.sidecar_path})")
        _check_new((self.csv_path, self.sidecar_path), overwrite)
        self.sync_every_s = float(sync_every_s)
        self.sync_every_rows = int(sync_every_rows)
        self.block_rows = int(block_rows)
        self._channels = empty.channels
        self._labels = tuple(labels)
        self._ann = annotation_specs
        self._hash = hashlib.sha256()
        self._block_hash = hashlib.sha256()
        self._block_before_last = hashlib.sha256()
        self._blocks: list[str] = []
        self._rows = 0
        self._rows_since_sync = 0
        self._last_time: float | None = None
        self._last_sync_time: float | None = None
        self._closed = False
        self._sidecar = self._sidecar.model_copy(update={"block_rows": self.block_rows})
        self._lock = WriteLock(self.csv_path, what="session")
        try:
            self.csv_path.parent.mkdir(parents=True, exist_ok=True)
            self._lock.acquire()
        except OSError as error:
            raise os_error(self.csv_path.parent, "create the session folder", error) from None
        try:
            self._start(overwrite)
        except BaseException:
            self._lock.release()
            raise

    def _start(self, overwrite: bool) -> None:
        _check_new((self.csv_path, self.sidecar_path), overwrite)  # again, now that the lock is held
        try:
            if self.sidecar_path.exists():  # the old metadata goes before any new row is written
                self.sidecar_path.unlink()
                _fsync_dir(self.sidecar_path.parent)
            self._file = open(self.csv_path, "wb", buffering=0)  # noqa: SIM115 - closed in close()
            self._write(_csv_line(self._sidecar.header()))
            self._file.flush()
            os.fsync(self._file.fileno())
            _fsync_dir(self.csv_path.parent)
            _atomic_write(self.sidecar_path, _json_bytes(self._sidecar))
        except OSError as error:
            raise os_error(self.csv_path, "start the recording", error) from None

    # ------------------------------------------------------------------ properties
    @property
    def rows(self) -> int:
        """Rows appended so far."""
        return self._rows

    @property
    def closed(self) -> bool:
        return self._closed

    # ------------------------------------------------------------------ writing
    def _write(self, line: str) -> None:
        self._write_bytes(line.encode("utf-8"))

    def _write_bytes(self, data: bytes) -> None:
        self._hash.update(data)
        view = memoryview(data)
        while view:
            written = self._file.write(view)
            view = view[written:]

    def append(
        self,
        time: float,
        imu_values: Sequence[float] | np.ndarray,
        labels: Sequence[float] | Mapping[str, float] | None = None,
        annotations: Mapping[str, Any] | None = None,
    ) -> None:
        """Append one sample: its time (s), the IMU values (one per channel), optional label values
        (a sequence in label-column order or a mapping; missing ones are NaN) and annotations (missing
        float ones are NaN and missing strings empty; int and bool ones are required)."""
        if self._closed:
            raise ValidationError(f"SessionWriter({self.csv_path}): append after close")
        time = float(time)
        if not math.isfinite(time):
            raise ValidationError(f"SessionWriter.append: time must be finite, found {time!r}")
        if self._last_time is not None and not time > self._last_time:
            raise ValidationError(
                f"SessionWriter.append: time {time!r} does not increase "
                f"(previous {self._last_time!r}, row {self._rows})"
            )
        values = np.asarray(imu_values, dtype=np.float64)
        if values.shape != (len(self._channels),):
            raise ValidationError(
                f"SessionWriter.append: expected {len(self._channels)} IMU values, found shape {values.shape}"
            )
        if not np.isfinite(values).all():
            bad = self._channels[int(np.argmax(~np.isfinite(values)))]
            raise ValidationError(f"SessionWriter.append: IMU value of {bad!r} is not finite at time {time!r}")
        label_values = self._label_row(labels)
        cells = [repr(time)] + [repr(float(v)) for v in values] + [_format_float(v) for v in label_values]
        given = dict(annotations or {})
        unknown = sorted(set(given) - {a.name for a in self._ann})
        if unknown:
            raise ValidationError(
                f"SessionWriter.append: unknown annotations {unknown}; declared {[a.name for a in self._ann]}"
            )
        for spec in self._ann:
            if spec.name in given:
                value = given[spec.name]
            elif spec.dtype == "str":
                value = ""
            elif spec.dtype.startswith("float"):
                value = math.nan
            else:
                raise ValidationError(f"SessionWriter.append: annotation {spec.name!r} ({spec.dtype}) is required")
            cells.append(_format_annotation(value, spec.dtype, spec.name))
        line = _csv_line(cells).encode("utf-8")
        self._write_bytes(line)
        self._block_before_last = self._block_hash.copy()
        self._block_hash.update(line)
        self._rows += 1
        self._rows_since_sync += 1
        self._last_time = time
        if self._last_sync_time is None:
            self._last_sync_time = time
        if self._rows % self.block_rows == 0:
            self._finish_block()
        elif self._rows_since_sync >= self.sync_every_rows or time - self._last_sync_time >= self.sync_every_s:
            self.flush()

    def _finish_block(self) -> None:
        """Sync the rows, then record the finished block's checksum in the sidecar (still incomplete)."""
        self.flush()
        self._blocks.append(self._block_hash.hexdigest())
        self._block_hash = hashlib.sha256()
        sidecar = self._sidecar.model_copy(update={"block_sha256": tuple(self._blocks)})
        _atomic_write(self.sidecar_path, _json_bytes(sidecar))

    def _label_row(self, labels: Sequence[float] | Mapping[str, float] | None) -> np.ndarray:
        count = len(self._labels)
        if labels is None:
            return np.full(count, np.nan)
        if isinstance(labels, Mapping):
            unknown = sorted(set(labels) - set(self._labels))
            if unknown:
                raise ValidationError(f"SessionWriter.append: unknown label columns {unknown}; declared {self._labels}")
            row = np.array([float(labels.get(name, math.nan)) for name in self._labels])
        else:
            row = np.asarray(labels, dtype=np.float64)
            if row.shape != (count,):
                raise ValidationError(f"SessionWriter.append: expected {count} label values, found shape {row.shape}")
        if np.isinf(row).any():
            raise ValidationError("SessionWriter.append: label values must be finite or NaN, found inf")
        return row

    def flush(self) -> None:
        """Push everything to stable storage (``os.fsync``)."""
        if self._closed:
            return
        self._file.flush()
        os.fsync(self._file.fileno())
        self._rows_since_sync = 0
        self._last_sync_time = self._last_time

    def close(self) -> None:
        """fsync the CSV, then rewrite the sidecar with the row count and sha256 (``complete: true``).
        Safe to call more than once."""
        if self._closed:
            return
        try:
            self.flush()
            self._file.close()
            self._closed = True
            if self._rows % self.block_rows:
                self._blocks.append(self._block_hash.hexdigest())
            sidecar = self._sidecar.model_copy(
                update={
                    "rows": self._rows,
                    "sha256": self._hash.hexdigest(),
                    "complete": True,
                    "block_sha256": tuple(self._blocks),
                    "last_block_cut_sha256": self._block_before_last.hexdigest() if self._rows else None,
                }
            )
            _atomic_write(self.sidecar_path, _json_bytes(sidecar))
        finally:
            self._closed = True
            self._lock.release()

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
