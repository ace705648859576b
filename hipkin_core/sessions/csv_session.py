"""Writing and reading a whole session: ``<stem>.csv`` + ``<stem>.json`` (:func:`write_session`,
:func:`read_session`); the CSV layout and the reading rules are in the package docstring."""

from __future__ import annotations

import hashlib
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hipkin_core.containers import ImuRecording, JointAngles, Session
from hipkin_core.errors import ValidationError
from hipkin_core.locks import WriteLock
from hipkin_core.plausibility import ChannelLimits, SaturationWarning, check_angles, check_values
from hipkin_core.sessions.blocks import BLOCK_ROWS, block_digests, last_block_cut_digest, line_ends, verify_blocks
from hipkin_core.sessions.cells import (
    _annotation_column,
    _annotation_dtype,
    _csv_line,
    _format_annotation,
    _format_float,
    _number,
    _parse_fields,
)
from hipkin_core.sessions.fileio import (
    PathLike,
    _atomic_write,
    _check_new,
    _fsync_dir,
    _json_bytes,
    os_error,
    session_paths,
)
from hipkin_core.sessions.schema import (
    LABEL_PREFIX,
    TIME_COLUMN,
    AnnotationSpec,
    ChannelSpec,
    LabelSpec,
    SessionSidecar,
)
from hipkin_core.sessions.sidecar import _check_column_names, _validate_sidecar_content, read_sidecar
from hipkin_core.timebase import check_timebase

# ---------------------------------------------------------------------------------------- writing


def _runs(mask: np.ndarray) -> tuple[tuple[int, int], ...]:
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return ()
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return tuple((int(a), int(b)) for a, b in zip(edges[::2], edges[1::2]))


def _sidecar_for(session: Session) -> SessionSidecar:
    imu = session.imu
    labels = None
    if session.labels is not None:
        _check_column_names(session.labels.columns, "label column")
        labels = LabelSpec(
            columns=session.labels.columns,
            definition=session.labels.definition,
            source=session.metadata.label_source,
            warmup_runs=_runs(session.labels.warmup),
        )
    annotations = []
    for name, column in session.annotations.items():
        annotations.append(AnnotationSpec(name=name, dtype=_annotation_dtype(name, np.asarray(column))))
    _check_column_names([a.name for a in annotations], "annotation")
    return SessionSidecar(
        metadata=session.metadata,
        rate_hz=imu.rate_hz,
        frame_convention=imu.frame_convention,
        channels=tuple(ChannelSpec(name=c, unit=u) for c, u in zip(imu.channels, imu.units)),
        placements=dict(imu.placements),
        labels=labels,
        annotations=tuple(annotations),
    )


def _session_lines(session: Session, sidecar: SessionSidecar) -> list[str]:
    lines = [_csv_line(sidecar.header())]
    imu = session.imu
    label_values = session.labels.values if session.labels is not None else np.zeros((len(imu), 0))
    ann = [(a.name, a.dtype, np.asarray(session.annotations[a.name])) for a in sidecar.annotations]
    simple = not any(dtype == "str" for _, dtype, _ in ann)
    for row in range(len(imu)):
        cells = [repr(float(imu.times[row]))]
        cells += [repr(float(v)) for v in imu.values[row]]
        cells += [_format_float(v) for v in label_values[row]]
        cells += [_format_annotation(column[row], dtype, name) for name, dtype, column in ann]
        lines.append(",".join(cells) + "\n" if simple else _csv_line(cells))
    return lines


def write_session(session: Session, path_stem: PathLike, *, overwrite: bool = False) -> tuple[Path, Path]:
    """Write ``session`` as ``<path_stem>.csv`` and ``<path_stem>.json``; returns both paths.

    ``path_stem`` may also be given with a ``.csv`` or ``.json`` suffix. Existing files are only
    replaced with ``overwrite=True``. Both files are written atomically (temporary file, fsync, rename),
    the CSV first.
    """
    if not isinstance(session, Session):
        raise ValidationError(f"write_session: expected a Session, found {type(session).__name__}")
    csv_path, json_path = session_paths(path_stem)
    _check_new((csv_path, json_path), overwrite)
    sidecar = _sidecar_for(session)
    _validate_sidecar_content(sidecar, f"write_session({json_path})")
    lines = [line.encode("utf-8") for line in _session_lines(session, sidecar)]
    data = b"".join(lines)
    sidecar = sidecar.model_copy(
        update={
            "rows": len(session.imu),
            "sha256": hashlib.sha256(data).hexdigest(),
            "complete": True,
            "block_rows": BLOCK_ROWS,
            "block_sha256": tuple(block_digests(lines[1:], BLOCK_ROWS)),
            "last_block_cut_sha256": last_block_cut_digest(lines[1:], BLOCK_ROWS),
        }
    )
    try:
        csv_path.parent.mkdir(parents=True, exist_ok=True)
        with WriteLock(csv_path, what="session"):
            _check_new((csv_path, json_path), overwrite)
            # The old sidecar goes first, so no moment pairs new metadata with old rows (or the reverse).
            if json_path.exists():
                json_path.unlink()
                _fsync_dir(json_path.parent)
            _atomic_write(csv_path, data)
            _atomic_write(json_path, _json_bytes(sidecar))
    except OSError as error:
        raise os_error(csv_path, "write the session", error) from None
    return csv_path, json_path


# ---------------------------------------------------------------------------------------- reading


@dataclass
class _CsvLines:
    lines: list[str]
    truncated: str | None  # the dropped partial line, or None
    data: bytes


def _split_lines(csv_path: Path) -> _CsvLines:
    try:
        data = csv_path.read_bytes()
    except OSError as error:
        raise os_error(csv_path, "read the session CSV", error) from None
    body = data.rstrip(b"\x00")  # a power cut can leave zero-filled blocks at the end of a file
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as error:
        line = body[: error.start].count(b"\n") + 1
        if b"\n" in body[error.start :]:
            raise ValidationError(f"{csv_path}: line {line}: not UTF-8 text ({error.reason})") from None
        # A multi-byte character cut in the (truncated) last line.
        cut = body.rfind(b"\n") + 1
        text = body[:cut].decode("utf-8") + body[cut:].decode("utf-8", "replace")
    lines = text.split("\n")
    truncated = None
    if lines and lines[-1] == "":
        lines.pop()
    elif lines:
        truncated = lines.pop()
    if len(body) != len(data) and truncated is None:
        truncated = ""
    return _CsvLines([line[:-1] if line.endswith("\r") else line for line in lines], truncated, data)


def read_session(path: PathLike, *, allow_gaps: bool = False) -> Session:
    """Read a session written by :func:`write_session` or :class:`SessionWriter`.

    ``path`` is the CSV, the sidecar or their common stem. Raises :class:`ValidationError` on anything
    malformed; a truncated last line is dropped with a :class:`UserWarning` (see the module docstring).
    Values are checked for plausibility (:mod:`hipkin_core.plausibility`: IMU values beyond the declared
    full scale or physical limits and angle labels beyond ±180° are refused naming the line and column;
    saturated samples are a :class:`~hipkin_core.plausibility.SaturationWarning`) and so is the time line
    (:mod:`hipkin_core.timebase`): time stamps that do not advance at ``rate_hz`` are refused, and so are
    gaps unless ``allow_gaps=True`` (then cut the session with
    :func:`~hipkin_core.timebase.split_at_gaps`).
    """
    csv_path, json_path = session_paths(path)
    sidecar = read_sidecar(json_path)
    if not csv_path.is_file():
        raise ValidationError(f"{csv_path}: session CSV not found (its sidecar {json_path} exists)")
    split = _split_lines(csv_path)
    lines = split.lines
    expected = sidecar.header()
    notes: list[str] = []

    # The header line itself may be the truncated one (a recording killed before its first row).
    if not lines:
        _refuse_lost_rows(sidecar, 0, csv_path, json_path)
        partial = split.truncated or ""
        if _csv_line(expected).rstrip("\n").startswith(partial):
            warnings.warn(
                f"{csv_path}: line 1 (the header) is truncated; read as a session with no rows",
                UserWarning,
                stacklevel=2,
            )
            return _build_session(
                sidecar,
                csv_path,
                json_path,
                np.zeros(0),
                np.zeros((0, len(sidecar.channels))),
                np.zeros((0, 0)),
                {a.name: np.array([], dtype=str if a.dtype == "str" else a.dtype) for a in sidecar.annotations},
                0,
            )
        raise ValidationError(f"{csv_path}: line 1: expected the header {','.join(expected)}, found {partial!r}")
    header = _parse_fields(lines[0].removeprefix("\ufeff"), csv_path, 1)  # tolerate a BOM (spreadsheets)
    _check_header(header, expected, csv_path, json_path, sidecar)

    columns = len(expected)
    rows = lines[1:]
    if split.truncated is not None:
        line_number = len(lines) + 1
        try:
            found = len(_parse_fields(split.truncated, csv_path, line_number)) if split.truncated else 0
        except ValidationError:  # e.g. a quoted string cut before its closing quote
            found = -1
        if found < 0:
            reason = "no end of line, cut inside a quoted field"
        elif found != columns:
            reason = f"no end of line, {found} of {columns} fields"
        else:
            reason = "no end of line, the last value may be cut short"
        notes.append(
            f"{csv_path}: line {line_number} is truncated ({reason}); dropped it (file cut short by a "
            f"crash or power loss?)"
        )

    n_channels = len(sidecar.channels)
    n_labels = len(sidecar.labels.columns) if sidecar.labels is not None else 0
    numeric = 1 + n_channels + n_labels
    table = np.empty((len(rows), numeric))
    ann_cells: list[list[str]] = [[] for _ in sidecar.annotations]
    simple = all(a.dtype != "str" for a in sidecar.annotations)
    nan = math.nan
    for index, line in enumerate(rows):
        line_number = index + 2
        fields = line.split(",") if simple and '"' not in line else _parse_fields(line, csv_path, line_number)
        if len(fields) != columns:
            raise ValidationError(
                f"{csv_path}: line {line_number}: found {len(fields)} fields, expected {columns} "
                f"({', '.join(expected[:4])}{', ...' if columns > 4 else ''})"
            )
        cells = fields[:numeric]
        try:
            # Fast path; float() also takes forms the format does not (" 1", "1_0", non-ASCII digits), so
            # only plain ASCII lines go this way and everything else is checked cell by cell.
            if not line.isascii() or "_" in line or " " in line or "\t" in line:
                raise ValueError
            table[index] = [float(c) if c else nan for c in cells]
        except ValueError:
            table[index, 0] = _number(cells[0], csv_path, line_number, 0, TIME_COLUMN, finite=True)
            for j in range(1, numeric):
                if j > n_channels and cells[j] == "":
                    table[index, j] = nan
                else:
                    table[index, j] = _number(cells[j], csv_path, line_number, j, expected[j], finite=j <= n_channels)
        for j in range(len(sidecar.annotations)):
            ann_cells[j].append(fields[numeric + j])
    # Finite time and IMU values, no infinite labels: locate the first offender for the message.
    required = table[:, : 1 + n_channels]
    bad = ~np.isfinite(required)
    bad_labels = np.isinf(table[:, 1 + n_channels :])
    for mask, offset in ((bad, 0), (bad_labels, 1 + n_channels)):
        if mask.any():
            row, col = (int(i) for i in np.argwhere(mask)[0])
            col += offset
            cell = _parse_fields(rows[row], csv_path, row + 2)[col]
            _number(cell, csv_path, row + 2, col, expected[col], finite=col <= n_channels)
    times = table[:, 0]
    values = table[:, 1 : 1 + n_channels]
    labels = table[:, 1 + n_channels :]
    steps = np.diff(times)
    if len(steps) and not (steps > 0).all():
        index = int(np.argmax(~(steps > 0))) + 1
        line_number = index + 2
        raise ValidationError(
            f"{csv_path}: line {line_number}, column 1 ({TIME_COLUMN!r}): time {times[index]!r} does not "
            f"increase (line {line_number - 1} has {times[index - 1]!r}); expected strictly increasing times"
        )
    annotations = {}
    for j, spec in enumerate(sidecar.annotations):
        annotations[spec.name] = _annotation_column(ann_cells[j], spec, csv_path, numeric + j, expected)

    # Row count and checksums, then plausible values and time.
    _check_counts(sidecar, split, len(rows), csv_path, json_path, notes)
    _check_plausible(sidecar, times, values, labels, csv_path, expected, allow_gaps)
    if notes:
        warnings.warn("; ".join(notes), UserWarning, stacklevel=2)
    return _build_session(sidecar, csv_path, json_path, times, values, labels, annotations, len(rows))


def _check_plausible(
    sidecar: SessionSidecar,
    times: np.ndarray,
    values: np.ndarray,
    labels: np.ndarray,
    csv_path: Path,
    header: list[str],
    allow_gaps: bool,
) -> None:
    limits = ChannelLimits.of(
        [c.name for c in sidecar.channels], [c.unit for c in sidecar.channels], sidecar.placements
    )
    n_channels = len(sidecar.channels)

    def cell(offset: int) -> Callable[[int, int], str]:
        return lambda row, col: f"{csv_path}: line {row + 2}, column {col + offset + 1} ({header[col + offset]!r})"

    report = check_values(values, limits, cell(1))
    if report:
        warnings.warn(report.message(str(csv_path)), SaturationWarning, stacklevel=3)
    if sidecar.labels is not None and labels.shape[1]:
        check_angles(labels, sidecar.labels.columns, cell(1 + n_channels))
    check_timebase(times, sidecar.rate_hz, lambda row: f"{csv_path}: line {row + 2}", allow_gaps=allow_gaps)


def _promised_rows(sidecar: SessionSidecar) -> int:
    """Rows that the sidecar says the CSV holds at least."""
    if sidecar.complete and sidecar.rows is not None:
        return sidecar.rows
    return len(sidecar.block_sha256) * (sidecar.block_rows or 0)


def _refuse_lost_rows(sidecar: SessionSidecar, found: int, csv_path: Path, json_path: Path) -> None:
    promised = _promised_rows(sidecar)
    if found == 0 and promised > 0:
        raise ValidationError(
            f"{csv_path}: found no data rows, expected {promised} (recorded in {json_path}); the CSV is empty or "
            f"was cut short (an interrupted copy?)"
        )


def _check_counts(
    sidecar: SessionSidecar, split: _CsvLines, found: int, csv_path: Path, json_path: Path, notes: list[str]
) -> None:
    """The row count, the block checksums and the sha256 of the whole file (what applies to the case)."""
    _refuse_lost_rows(sidecar, found, csv_path, json_path)
    whole = sidecar.complete and split.truncated is None
    if whole and sidecar.rows is not None and sidecar.rows != found:
        raise ValidationError(
            f"{csv_path}: found {found} data rows, expected {sidecar.rows} (row count in {json_path})"
        )
    if sidecar.complete and sidecar.rows is not None and found > sidecar.rows:
        raise ValidationError(
            f"{csv_path}: {found} complete rows, more than the {sidecar.rows} that {json_path} records"
        )
    check = None
    if sidecar.block_rows is not None and sidecar.block_sha256:
        check = verify_blocks(
            split.data,
            line_ends(split.data),
            found,
            sidecar.block_rows,
            sidecar.block_sha256,
            total_rows=sidecar.rows if sidecar.complete else None,
            csv_path=csv_path,
            json_path=json_path,
            last_block_cut=sidecar.last_block_cut_sha256 if sidecar.complete else None,
        )
    if whole:
        if sidecar.sha256 is not None:
            digest = hashlib.sha256(split.data).hexdigest()
            if digest != sidecar.sha256:
                raise ValidationError(
                    f"{csv_path}: sha256 {digest} does not match {sidecar.sha256} recorded in "
                    f"{json_path}; the CSV changed after it was written"
                )
        return
    verified = check.verified_rows if check is not None else 0
    if verified < found:
        unprotected = f"rows {verified + 1}-{found} (lines {verified + 2}-{found + 1}) have no checksum yet"
        covered = f"; rows 1-{verified} match their block checksums" if verified else ""
    else:
        unprotected, covered = f"all {found} rows match their block checksums", ""
    missing = f"; {check.missing_rows} checksummed rows are missing" if check is not None and check.missing_rows else ""
    if not sidecar.complete:
        notes.append(
            f"{json_path}: the recording was not closed (complete: false; crash or kill?); {found} rows read, "
            f"{unprotected}{covered}{missing}"
        )
    else:
        promised = f"row count ({sidecar.rows}) and " if sidecar.rows is not None else ""
        notes.append(
            f"{promised}sha256 of {json_path.name} not checked because the CSV is truncated; {found} rows read, "
            f"{unprotected}{covered}{missing}"
        )


def _check_header(
    header: list[str], expected: list[str], csv_path: Path, json_path: Path, sidecar: SessionSidecar
) -> None:
    if header == expected:
        return
    if not header or header[0] != TIME_COLUMN:
        found = header[0] if header else ""
        raise ValidationError(
            f"{csv_path}: line 1, column 1: found {found!r}, expected {TIME_COLUMN!r} "
            f"(the first column is the time in seconds)"
        )
    duplicated = sorted({c for c in header if header.count(c) > 1})
    if duplicated:
        raise ValidationError(f"{csv_path}: line 1: duplicated columns {duplicated}")
    missing = [c for c in expected if c not in header]
    extra = [c for c in header if c not in expected]
    channel_names = {c.name for c in sidecar.channels}
    if missing:
        kinds = [
            "channel" if c in channel_names else "label" if c.startswith(LABEL_PREFIX) else "annotation"
            for c in missing
        ]
        described = ", ".join(f"{c!r} ({k})" for c, k in zip(missing, kinds))
        also = f"; it has columns {extra} that the sidecar does not declare" if extra else ""
        raise ValidationError(
            f"{csv_path}: line 1: missing column(s) {described} that {json_path} declares{also} "
            f"(sidecar/CSV channel mismatch)"
        )
    if extra:
        raise ValidationError(
            f"{csv_path}: line 1: column(s) {extra} are not declared in {json_path} (sidecar/CSV channel mismatch)"
        )
    for j, (found, wanted) in enumerate(zip(header, expected)):
        if found != wanted:
            raise ValidationError(
                f"{csv_path}: line 1, column {j + 1}: found {found!r}, expected {wanted!r} "
                f"(columns must be in the sidecar's order)"
            )


def _build_session(
    sidecar: SessionSidecar,
    csv_path: Path,
    json_path: Path,
    times: np.ndarray,
    values: np.ndarray,
    labels: np.ndarray,
    annotations: dict[str, np.ndarray],
    length: int,
) -> Session:
    where = f"{csv_path} (with {json_path.name})"
    try:
        imu = ImuRecording(
            values,
            times,
            sidecar.rate_hz,
            tuple(c.name for c in sidecar.channels),
            units=tuple(c.unit for c in sidecar.channels),
            placements=dict(sidecar.placements),
            frame_convention=sidecar.frame_convention,
        )
        angles = None
        if sidecar.labels is not None:
            warmup = np.zeros(length, dtype=bool)
            for start, stop in sidecar.labels.warmup_runs:
                warmup[start:stop] = True
            if labels.shape[1] != len(sidecar.labels.columns):
                labels = np.full((length, len(sidecar.labels.columns)), np.nan)
            angles = JointAngles(
                labels, times, columns=sidecar.labels.columns, definition=sidecar.labels.definition, warmup=warmup
            )
        return Session(imu=imu, metadata=sidecar.metadata, labels=angles, annotations=annotations)
    except ValidationError as error:
        raise ValidationError(f"{where}: {error}") from None
