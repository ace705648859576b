"""A resumable per-frame keypoint cache for video labelling (detections and 2D keypoints, never frames).

A long video that is interrupted (a kill, a crash, a stage that raises) is not recomputed: the
labelling driver (:meth:`hipkin_core.labelling.LabellingChain.run` with ``cache=``) looks every frame
up before it calls the detector or the 2D pose model, and appends what it computes.

Layout: one folder (``hipkin label`` uses ``OUT/.cache``) holding one append-only record file per
*segment* — ``detections-<key>.bin`` and ``pose2d-<key>.bin``. A segment's key is a hash of

* the video's identity (:func:`video_identity`: path name, size, modification time, a SHA-256 of its
  first and last MiB, the frame count it declares, and the frames kept: stride, start, stop, rotation);
* the stage's record (plugin, version, class, parameters) and the chain's batch size;
* for ``pose2d``, also the tracker's record and a hash of the subject's track (boxes and found flags),
  since the crops depend on it.

So a changed video, stage or parameter never reads stale records: it opens another segment. Each file
starts with its key as JSON; each record is ``frame index, payload length, CRC-32, payload`` (float64
little-endian). Records are written in blocks and ``fsync``'d (every ``block`` records, and when the
run ends or fails), so a kill loses at most one block; a torn or corrupt tail is cut off when the file
is opened and computed again.
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from hipkin_core.errors import ValidationError

_MAGIC = b"HIPKINFC1\n"
_RECORD = struct.Struct("<qII")  # frame index, payload bytes, crc32 of the payload
_MIB = 1 << 20


def video_identity(path: str | Path, **kept: Any) -> dict[str, Any]:
    """What identifies a video file's frames: name, size, mtime, SHA-256 of its first and last MiB, plus
    ``kept`` (e.g. the frame count it declares, stride, start and stop)."""
    path = Path(path)
    stat = path.stat()
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        digest.update(handle.read(_MIB))
        if stat.st_size > _MIB:
            handle.seek(max(stat.st_size - _MIB, _MIB))
            digest.update(handle.read(_MIB))
    return {
        "name": path.name,
        "size": stat.st_size,
        "mtime_ns": stat.st_mtime_ns,
        "head_tail_sha256": digest.hexdigest(),
        **kept,
    }


def digest(value: Any) -> str:
    """A short stable hash of a JSON-able value (arrays by their bytes)."""
    if isinstance(value, np.ndarray):
        return hashlib.sha256(np.ascontiguousarray(value).tobytes() + str(value.shape).encode()).hexdigest()[:16]
    text = json.dumps(value, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class FrameRecords:
    """One segment: an append-only file of per-frame float64 arrays, loaded when opened."""

    def __init__(self, path: Path, key: dict[str, Any], *, block: int = 32) -> None:
        self.path = Path(path)
        self.key = key
        self.block = int(block)
        self._records: dict[int, np.ndarray] = {}
        self._pending: list[bytes] = []
        self.hits = 0
        self.written = 0
        self._load()

    def _header(self) -> bytes:
        text = json.dumps(self.key, sort_keys=True, default=repr).encode()
        return _MAGIC + struct.pack("<I", len(text)) + text

    def _load(self) -> None:
        header = self._header()
        if not self.path.is_file():
            self._start(header)
            return
        data = self.path.read_bytes()
        if not data.startswith(header):
            self._start(header)  # another key behind the same hash, or a damaged header: start over
            return
        position, good = len(header), len(header)
        while position + _RECORD.size <= len(data):
            index, size, crc = _RECORD.unpack_from(data, position)
            payload = data[position + _RECORD.size : position + _RECORD.size + size]
            if len(payload) != size or zlib.crc32(payload) != crc or size % 8:
                break
            self._records[int(index)] = np.frombuffer(payload, dtype="<f8").copy()
            position += _RECORD.size + size
            good = position
        if good < len(data):  # a torn or corrupt tail: cut it, the frames are computed again
            with open(self.path, "r+b") as handle:
                handle.truncate(good)
                os.fsync(handle.fileno())

    def _start(self, header: bytes) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "wb") as handle:
            handle.write(header)
            handle.flush()
            os.fsync(handle.fileno())

    def __len__(self) -> int:
        return len(self._records)

    def get(self, index: int) -> np.ndarray | None:
        found = self._records.get(int(index))
        if found is not None:
            self.hits += 1
        return found

    def put(self, index: int, values: np.ndarray) -> None:
        array = np.ascontiguousarray(np.asarray(values, dtype="<f8").ravel())
        self._records[int(index)] = array
        payload = array.tobytes()
        self._pending.append(_RECORD.pack(int(index), len(payload), zlib.crc32(payload)) + payload)
        self.written += 1
        if len(self._pending) >= self.block:
            self.flush()

    def flush(self) -> None:
        """Append the pending records and fsync them."""
        if not self._pending:
            return
        with open(self.path, "ab") as handle:
            handle.write(b"".join(self._pending))
            handle.flush()
            os.fsync(handle.fileno())
        self._pending.clear()


class LabelCache:
    """The per-frame cache of one video's labelling runs, in ``folder`` (see the module docstring)."""

    def __init__(self, folder: str | Path, video: dict[str, Any], *, block: int = 32) -> None:
        if not isinstance(video, dict) or not video:
            raise ValidationError(f"LabelCache.video: expected the video's identity (a dict), found {video!r}")
        self.folder = Path(folder)
        self.video = video
        self.block = int(block)
        self.segments: dict[str, FrameRecords] = {}

    def segment(self, name: str, config: dict[str, Any]) -> FrameRecords:
        """The records of ``name`` (``detections`` or ``pose2d``) for this video and ``config``."""
        key = {"segment": name, "video": self.video, "config": config}
        records = FrameRecords(self.folder / f"{name}-{digest(key)}.bin", key, block=self.block)
        self.segments[name] = records
        return records

    def flush(self) -> None:
        for records in self.segments.values():
            records.flush()

    def summary(self) -> dict[str, dict[str, int]]:
        """Per segment: frames read from the cache and frames computed and written in this run."""
        return {name: {"cached": r.hits, "computed": r.written} for name, r in self.segments.items()}


__all__ = ["FrameRecords", "LabelCache", "digest", "video_identity"]
