"""Validation of a session sidecar's content (format, version, units, column names) and reading a
sidecar from disk."""

from __future__ import annotations

from collections.abc import Sequence

import pydantic

from hipkin_core.conventions import KNOWN_UNITS, default_unit
from hipkin_core.errors import ValidationError
from hipkin_core.sessions.fileio import PathLike, _pydantic_message, _read_json_object, session_paths
from hipkin_core.sessions.schema import (
    ANNOTATION_PREFIX,
    LABEL_PREFIX,
    SESSION_FORMAT,
    SESSION_VERSION,
    TIME_COLUMN,
    SessionSidecar,
)


def _check_column_names(names: Sequence[str], what: str) -> None:
    for name in names:
        if not name or "\n" in name or "\r" in name:
            raise ValidationError(f"{what} name {name!r}: expected a non-empty name without line breaks")


def _validate_sidecar_content(sidecar: SessionSidecar, where: str) -> None:
    """Checks shared by reading and writing: format, version, units, names."""
    if sidecar.format != SESSION_FORMAT:
        raise ValidationError(f"{where}: format is {sidecar.format!r}, expected {SESSION_FORMAT!r}")
    if sidecar.version > SESSION_VERSION or sidecar.version < 1:
        raise ValidationError(
            f"{where}: session format version {sidecar.version} is not supported; this hipkin reads versions "
            f"1 to {SESSION_VERSION}"
        )
    names = [c.name for c in sidecar.channels]
    if not names:
        raise ValidationError(f"{where}: channels: expected at least one IMU channel, found none")
    for channel in sidecar.channels:
        if channel.unit not in KNOWN_UNITS:
            raise ValidationError(
                f"{where}: channel {channel.name!r} has unknown unit {channel.unit!r}; expected one of "
                f"{sorted(KNOWN_UNITS)}"
            )
        implied = default_unit(channel.name)
        if implied is not None and channel.unit != implied:
            raise ValidationError(
                f"{where}: channel {channel.name!r} has unit {channel.unit!r}, expected {implied!r} (SI units only)"
            )
        if channel.name == TIME_COLUMN or channel.name.startswith((LABEL_PREFIX, ANNOTATION_PREFIX)):
            raise ValidationError(
                f"{where}: channel name {channel.name!r} is reserved (it must not be {TIME_COLUMN!r} or start "
                f"with {LABEL_PREFIX!r} / {ANNOTATION_PREFIX!r})"
            )
    _check_column_names(names, f"{where}: channel")
    header = sidecar.header()
    duplicated = sorted({c for c in header if header.count(c) > 1})
    if duplicated:
        raise ValidationError(f"{where}: duplicated column names {duplicated}")
    if sidecar.labels is not None and sidecar.labels.source != sidecar.metadata.label_source:
        raise ValidationError(
            f"{where}: labels.source is {sidecar.labels.source!r} but metadata.label_source is "
            f"{sidecar.metadata.label_source!r}; expected them to agree"
        )


def read_sidecar(path: PathLike) -> SessionSidecar:
    """Read and validate a session sidecar (given the sidecar, the CSV or the stem)."""
    _, json_path = session_paths(path)
    if not json_path.is_file():
        raise ValidationError(f"{json_path}: session sidecar not found (a session is <stem>.csv + <stem>.json)")
    raw = _read_json_object(json_path)
    if not isinstance(raw, dict):
        raise ValidationError(f"{json_path}: expected a JSON object, found {type(raw).__name__}")
    if raw.get("format") != SESSION_FORMAT:
        raise ValidationError(f"{json_path}: format is {raw.get('format')!r}, expected {SESSION_FORMAT!r}")
    try:
        sidecar = SessionSidecar.model_validate(raw)
    except pydantic.ValidationError as error:
        raise ValidationError(_pydantic_message(str(json_path), error)) from None
    _validate_sidecar_content(sidecar, str(json_path))
    return sidecar
