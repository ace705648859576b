"""``hipkin sync VIDEO_LABELS IMU_SESSION``: the video → IMU clock offset and drift without a trigger
(:mod:`hipkin_core.sync`; see ``docs/sync.md``).

``VIDEO_LABELS`` is the ``labels.csv`` that ``hipkin label`` writes (``time_s``, the angles, per angle
an optional ``<angle>_confidence``), an OpenSim ``.mot``/``.sto`` or a session with angle labels; the
``IMU_SESSION`` is a session file. Prints the offset, drift and confidence; ``--json OUT`` writes the
whole result. Exit status 1 with the reasons when the estimate is not confident."""

from __future__ import annotations

import csv
import sys
from pathlib import Path
from typing import Annotated, Any, Optional

import numpy as np
import pydantic
import typer

from hipkin_core.containers import JointAngles
from hipkin_core.errors import ValidationError
from hipkin_core.outputs import check_output_file, output_file, reporting_os_errors

LABELS_TIME = "time_s"
CONFIDENCE_SUFFIX = "_confidence"


def register(app: typer.Typer) -> None:
    app.command("sync")(sync_command)


def _number(text: str, path: Path, line: int, column: str) -> float:
    if text.strip() == "":
        return float("nan")
    try:
        value = float(text)
    except ValueError:
        raise ValidationError(f"{path}: line {line}, column {column!r}: {text!r} is not a number") from None
    if not np.isfinite(value):
        raise ValidationError(f"{path}: line {line}, column {column!r}: {text!r}; expected a finite number or empty")
    return value


def read_labels_csv(path: Path) -> tuple[JointAngles, np.ndarray | None]:
    """The angles of a ``hipkin label`` ``labels.csv`` (video clock) and, when it has them, the per-angle
    confidences (T, C) in the angles' column order (None without ``…_confidence`` columns)."""
    from hipkin_core.conventions import ANGLE_NAMES

    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    if not rows or not rows[0] or rows[0][0] != LABELS_TIME:
        found = rows[0][0] if rows and rows[0] else "nothing"
        raise ValidationError(f"{path}: first column {found!r}; expected {LABELS_TIME!r} (a hipkin label labels.csv)")
    header = rows[0]
    columns = [c for c in header if c in ANGLE_NAMES]
    if not columns:
        raise ValidationError(f"{path}: no angle columns; expected some of {', '.join(ANGLE_NAMES)}")
    scored = all(c + CONFIDENCE_SUFFIX in header for c in columns)
    wanted = [LABELS_TIME, *columns, *([c + CONFIDENCE_SUFFIX for c in columns] if scored else [])]
    index = [header.index(c) for c in wanted]
    table = np.empty((len(rows) - 1, len(wanted)))
    for row_number, row in enumerate(rows[1:]):
        line = row_number + 2
        if len(row) != len(header):
            raise ValidationError(f"{path}: line {line} has {len(row)} cells; expected {len(header)} like the header")
        table[row_number] = [_number(row[i], path, line, name) for i, name in zip(index, wanted)]
    if len(table) < 2 or not np.isfinite(table[:, 0]).all():
        raise ValidationError(f"{path}: expected at least two rows with a time in {LABELS_TIME!r}")
    width = len(columns)
    angles = JointAngles(values=table[:, 1 : 1 + width], times=table[:, 0], columns=tuple(columns), definition="video")
    confidence = np.nan_to_num(table[:, 1 + width :], nan=0.0) if scored else None
    return angles, confidence


def read_video_labels(path: Path) -> tuple[JointAngles, np.ndarray | None]:
    """Angles (and confidences, where the file has them) from a labels.csv, a ``.mot``/``.sto`` or a session."""
    path = Path(path)
    if not path.exists() and not path.with_suffix(".csv").exists():
        raise ValidationError(
            f"VIDEO_LABELS {path}: not found; expected a labels.csv from hipkin label, a .mot or a labelled session"
        )
    suffix = path.suffix.lower()
    if suffix in (".mot", ".sto"):
        from hipkin_core.sessions.opensim import read_mot

        return read_mot(path), None
    if suffix == ".csv" and path.is_file():
        with open(path, encoding="utf-8") as handle:
            first = handle.readline()
        if first.split(",")[0].strip() == LABELS_TIME:
            return read_labels_csv(path)
    from hipkin_core.sessions import read_session

    session = read_session(path)
    if session.labels is None:
        raise ValidationError(f"{path}: the session has no angle labels; expected video labels to sync")
    return session.labels, None


def _say(text: str) -> None:
    print(f"hipkin sync: {text}", file=sys.stderr, flush=True)


@reporting_os_errors
def sync_command(
    video_labels: Annotated[
        Path, typer.Argument(help="labels.csv from hipkin label (or a .mot, or a session with angle labels).")
    ],
    imu_session: Annotated[Path, typer.Argument(help="IMU session (its .csv, .json or stem).")],
    max_offset: Annotated[float, typer.Option(help="Search offsets within --around ± this, seconds.")] = 10.0,
    around: Annotated[float, typer.Option(help="Centre of the offset search, seconds.")] = 0.0,
    imu_delay: Annotated[
        float, typer.Option(help="Known lag of the IMU's own filter, seconds (ICM-20948 DLPF 23.9 Hz: ~0.009).")
    ] = 0.0,
    json_out: Annotated[Optional[Path], typer.Option("--json", help="Write the whole result as JSON here.")] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing --json file.")] = False,
) -> None:
    """Estimate the video → IMU clock offset and drift by cross-correlating hip flexion rate and thigh gyroscopes."""
    from hipkin_core.sessions import read_session
    from hipkin_core.sync import SyncConfig, estimate_sync

    if json_out is not None:
        check_output_file(json_out, force=force, option="--json")
    try:
        config = SyncConfig(max_offset_s=max_offset, around_s=around, imu_delay_s=imu_delay)
    except pydantic.ValidationError as error:
        first = error.errors()[0]
        option = {"max_offset_s": "--max-offset", "around_s": "--around", "imu_delay_s": "--imu-delay"}
        name = option.get(str(first["loc"][0]), str(first["loc"][0]))
        raise ValidationError(f"{name} {first['input']!r}: {first['msg']}") from None
    angles, confidence = read_video_labels(video_labels)
    imu = read_session(imu_session)
    result = estimate_sync(angles, imu, config=config, label_confidence=confidence)
    _report(result)
    if json_out is not None:
        with output_file(json_out, force=force, option="--json", what="sync result") as tmp:
            tmp.write_text(result.to_json() + "\n", encoding="utf-8")
        _say(f"result → {json_out}")
    if not result.confident:
        raise ValidationError(f"sync: not confident: {'; '.join(result.reasons)}")


def _report(result: Any) -> None:
    drift = "not estimated (too few windows)"
    if result.drift_ppm is not None:
        se = "" if result.drift_se_ppm is None else f" ± {result.drift_se_ppm:.1f}"
        drift = f"{result.drift_ppm:+.1f}{se} ppm (standard error)"
    residual = "" if result.residual_s is None else f", window residual {result.residual_s * 1e3:.1f} ms RMS"
    print(f"offset      {result.offset_s:+.4f} s (add to video times; at video {result.reference_time_s:.2f} s)")
    print(f"drift       {drift}{residual}")
    sides = ", ".join(f"{side} {value:+.4f} s" for side, value in result.side_offsets_s.items())
    print(f"sides       {sides}")
    print(
        f"confidence  {result.confidence:.2f} (peak correlation {result.peak_correlation:.2f}, second peak "
        f"{result.second_peak_ratio:.2f} of it){'' if result.confident else ' — NOT confident'}"
    )


__all__ = ["read_labels_csv", "read_video_labels", "register", "sync_command"]
