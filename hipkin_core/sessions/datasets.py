"""Datasets: a folder of sessions plus ``manifest.json`` (:class:`Dataset`, :func:`write_dataset`,
:func:`read_manifest`, :func:`read_dataset`)."""

from __future__ import annotations

import hashlib
import re
import warnings
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import overload

import pydantic

from hipkin_core.containers import Session
from hipkin_core.errors import ValidationError
from hipkin_core.locks import WriteLock
from hipkin_core.sessions.csv_session import read_session, write_session
from hipkin_core.sessions.fileio import (
    PathLike,
    _atomic_write,
    _check_new,
    _json_bytes,
    _pydantic_message,
    _read_json_object,
    os_error,
    session_paths,
)
from hipkin_core.sessions.schema import DATASET_FORMAT, DATASET_VERSION, MANIFEST_NAME, DatasetManifest, ManifestEntry
from hipkin_core.sessions.sidecar import read_sidecar


class Dataset(Sequence[Session]):
    """An ordered collection of sessions, with filters by subject, gait, protocol or label source."""

    def __init__(self, sessions: Iterable[Session], folder: PathLike | None = None):
        self._sessions = tuple(sessions)
        for index, session in enumerate(self._sessions):
            if not isinstance(session, Session):
                raise ValidationError(f"Dataset[{index}]: expected a Session, found {type(session).__name__}")
        self.folder = None if folder is None else Path(folder)

    @overload
    def __getitem__(self, index: int) -> Session: ...

    @overload
    def __getitem__(self, index: slice) -> Dataset: ...

    def __getitem__(self, index):
        if isinstance(index, slice):
            return Dataset(self._sessions[index], self.folder)
        return self._sessions[index]

    def __len__(self) -> int:
        return len(self._sessions)

    def __iter__(self) -> Iterator[Session]:
        return iter(self._sessions)

    def __repr__(self) -> str:
        return f"Dataset({len(self)} sessions, subjects={list(self.subjects)})"

    @property
    def subjects(self) -> tuple[str, ...]:
        """Subjects in order of first appearance."""
        return tuple(dict.fromkeys(s.metadata.subject for s in self._sessions))

    @property
    def gaits(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(s.metadata.gait for s in self._sessions))

    def filter(
        self,
        *,
        subject: str | Iterable[str] | None = None,
        gait: str | Iterable[str] | None = None,
        protocol: str | Iterable[str] | None = None,
        label_source: str | Iterable[str] | None = None,
    ) -> Dataset:
        """Sessions whose metadata match every given criterion (a value or a collection of values)."""

        def wanted(value: str | Iterable[str] | None) -> set[str] | None:
            if value is None:
                return None
            return {value} if isinstance(value, str) else set(value)

        criteria = {
            "subject": wanted(subject),
            "gait": wanted(gait),
            "protocol": wanted(protocol),
            "label_source": wanted(label_source),
        }
        kept = [
            s
            for s in self._sessions
            if all(allowed is None or getattr(s.metadata, key) in allowed for key, allowed in criteria.items())
        ]
        return Dataset(kept, self.folder)

    def exclude(self, *, subject: str | Iterable[str]) -> Dataset:
        """Sessions of every subject but the given one(s)."""
        dropped = {subject} if isinstance(subject, str) else set(subject)
        return Dataset([s for s in self._sessions if s.metadata.subject not in dropped], self.folder)


def _safe_stem(session_id: str) -> str:
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", session_id).strip("._") or "session"
    return stem


def _dataset_files(folder: Path) -> list[str]:
    try:
        return sorted(p.name for p in folder.iterdir() if p.name == MANIFEST_NAME or p.suffix in (".csv", ".json"))
    except OSError:
        return []


@contextmanager
def dataset_target(folder: PathLike, *, overwrite: bool = False, option: str = "overwrite=True") -> Iterator[Path]:
    """Check that ``folder`` may receive a dataset and hold its lock (``manifest.json.lock``) for the block.

    Call it before the work that produces the sessions (a simulation, a conversion), so that a folder
    that already holds a dataset (or session files) is refused before anything is computed, naming
    ``option`` (the caller's own flag, e.g. ``--overwrite``), and a second writer of the same folder is
    refused while the first runs. :func:`write_dataset` inside the block takes the same lock."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ValidationError(f"{folder}: exists and is not a folder; a dataset is a folder")
    existing = _dataset_files(folder) if folder.is_dir() else []
    if existing and not overwrite:
        shown = ", ".join(existing[:3]) + (", ..." if len(existing) > 3 else "")
        raise ValidationError(f"{folder}: already holds dataset files ({shown}); pass {option} to replace them")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise os_error(folder, "create the dataset folder", error) from None
    with WriteLock(folder / MANIFEST_NAME, what="dataset", reentrant=True):
        yield folder


def write_dataset(
    sessions: Iterable[Session], folder: PathLike, *, overwrite: bool = False, option: str = "overwrite=True"
) -> Path:
    """Write sessions into ``folder`` (one CSV + sidecar each, named after the session id) and a
    ``manifest.json``; returns the manifest path. Session ids must be unique.

    Runs under the dataset's lock (see :func:`dataset_target`). The manifest is written last; when
    replacing a dataset the old manifest is removed first, so a kill leaves either the old dataset, the
    new one, or a folder without a manifest (which :func:`read_dataset` refuses) — never a manifest
    over other files."""
    folder = Path(folder)
    sessions = list(sessions)
    ids = [s.metadata.session_id for s in sessions]
    duplicated = sorted({i for i in ids if ids.count(i) > 1})
    if duplicated:
        raise ValidationError(f"write_dataset: duplicated session ids {duplicated}; expected unique ids")
    manifest_path = folder / MANIFEST_NAME
    _check_new([manifest_path], overwrite, option)
    with dataset_target(folder, overwrite=True):
        _check_new([manifest_path], overwrite, option)
        try:
            if manifest_path.exists():
                manifest_path.unlink()
            entries = _write_sessions(sessions, folder, overwrite, option)
            _atomic_write(manifest_path, _json_bytes(DatasetManifest(sessions=tuple(entries))))
        except OSError as error:
            raise os_error(folder, "write the dataset", error) from None
    return manifest_path


def _write_sessions(sessions: list[Session], folder: Path, overwrite: bool, option: str) -> list[ManifestEntry]:
    stems, used = [], set()
    for session in sessions:
        stem = base = _safe_stem(session.metadata.session_id)
        counter = 2
        while stem.lower() in used:
            stem, counter = f"{base}-{counter}", counter + 1
        used.add(stem.lower())
        stems.append(stem)
    _check_new([p for stem in stems for p in session_paths(folder / stem)], overwrite, option)
    entries = []
    for session, stem in zip(sessions, stems):
        csv_path, json_path = write_session(session, folder / stem, overwrite=overwrite)
        sidecar = read_sidecar(json_path)
        meta = session.metadata
        entries.append(
            ManifestEntry(
                session_id=meta.session_id,
                subject=meta.subject,
                gait=meta.gait,
                protocol=meta.protocol,
                label_source=meta.label_source,
                csv=csv_path.name,
                sidecar=json_path.name,
                rows=sidecar.rows or 0,
                sha256=sidecar.sha256 or "",
            )
        )
    return entries


def read_manifest(folder: PathLike) -> DatasetManifest:
    folder = Path(folder)
    path = folder / MANIFEST_NAME if folder.is_dir() or folder.suffix != ".json" else folder
    if not path.is_file():
        raise ValidationError(f"{path}: dataset manifest not found")
    raw = _read_json_object(path)
    if not isinstance(raw, dict) or raw.get("format") != DATASET_FORMAT:
        found = raw.get("format") if isinstance(raw, dict) else type(raw).__name__
        raise ValidationError(f"{path}: format is {found!r}, expected {DATASET_FORMAT!r}")
    try:
        manifest = DatasetManifest.model_validate(raw)
    except pydantic.ValidationError as error:
        raise ValidationError(_pydantic_message(str(path), error)) from None
    if manifest.version > DATASET_VERSION or manifest.version < 1:
        raise ValidationError(
            f"{path}: dataset format version {manifest.version} is not supported; this hipkin "
            f"reads version {DATASET_VERSION}"
        )
    return manifest


def read_dataset(folder: PathLike, *, allow_gaps: bool = False) -> Dataset:
    """Read a dataset folder, checking every manifest entry against its files (existence, metadata,
    row count and sha256) and raising :class:`ValidationError` naming the entry on any mismatch.
    ``allow_gaps`` as for :func:`~hipkin_core.sessions.read_session`."""
    folder = Path(folder)
    if folder.name == MANIFEST_NAME:
        folder = folder.parent
    manifest_path = folder / MANIFEST_NAME
    manifest = read_manifest(folder)
    ids = [e.session_id for e in manifest.sessions]
    duplicated = sorted({i for i in ids if ids.count(i) > 1})
    if duplicated:
        raise ValidationError(f"{manifest_path}: duplicated session ids {duplicated}")
    sessions = []
    for index, entry in enumerate(manifest.sessions):
        where = f"{manifest_path}: sessions[{index}] ({entry.session_id!r})"
        csv_path, json_path = folder / entry.csv, folder / entry.sidecar
        for file_path in (csv_path, json_path):
            if not file_path.is_file():
                raise ValidationError(f"{where}: file {file_path} not found")
        if session_paths(csv_path) != (csv_path, json_path):
            raise ValidationError(f"{where}: csv {entry.csv!r} and sidecar {entry.sidecar!r} must share a stem")
        try:
            digest = hashlib.sha256(csv_path.read_bytes()).hexdigest()
        except OSError as error:
            raise os_error(csv_path, "read the session CSV", error) from None
        if digest != entry.sha256:
            raise ValidationError(
                f"{where}: sha256 of {csv_path.name} is {digest}, expected {entry.sha256} "
                f"(the file changed after the manifest was written)"
            )
        session = read_session(csv_path, allow_gaps=allow_gaps)
        meta = session.metadata
        for key in ("session_id", "subject", "gait", "protocol", "label_source"):
            if getattr(meta, key) != getattr(entry, key):
                raise ValidationError(
                    f"{where}: {key} is {getattr(entry, key)!r} in the manifest but "
                    f"{getattr(meta, key)!r} in {json_path.name}"
                )
        if len(session.imu) != entry.rows:
            raise ValidationError(f"{where}: {csv_path.name} has {len(session.imu)} rows, expected {entry.rows}")
        sessions.append(session)
    listed = {e.csv for e in manifest.sessions}
    unlisted = sorted(p.name for p in folder.glob("*.csv") if p.name not in listed)
    if unlisted:
        warnings.warn(
            f"{manifest_path}: session files {unlisted} in the folder are not in the manifest; ignored",
            UserWarning,
            stacklevel=2,
        )
    return Dataset(sessions, folder)
