"""``hipkin import`` (another system's IMU export → a session) and ``hipkin calibrate`` (sensor-to-segment
rotations from a standing still and movement). See ``docs/real-data.md``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from hipkin_core.outputs import check_output_file, reporting_os_errors


def register(app: typer.Typer) -> None:
    app.command("import")(import_command)


def _say(command: str, text: str) -> None:
    print(f"hipkin {command}: {text}", file=sys.stderr, flush=True)


def _check_targets(out: Path, force: bool) -> None:
    from hipkin_core.sessions import session_paths

    for target in session_paths(out):
        check_output_file(target, force=force)


@reporting_os_errors
def import_command(
    mapping: Annotated[Path, typer.Argument(help="TOML mapping: files, columns, units, clock, mountings, labels.")],
    out: Annotated[Path, typer.Option(help="Session to write (<out>.csv and <out>.json).")],
    data: Annotated[
        Optional[Path], typer.Option(help="Folder the mapping's file names are relative to (default: its folder).")
    ] = None,
    rate: Annotated[
        Optional[float], typer.Option(help="Resample to this rate in Hz (anti-aliased; e.g. the model's 50).")
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing session at --out.")] = False,
) -> None:
    """Import another system's CSV/TSV IMU export (and angle labels) as a hipkin session."""
    from hipkin_core.importing import import_session, load_mapping
    from hipkin_core.sessions import write_session

    _check_targets(out, force)
    chosen = load_mapping(mapping)
    session = import_session(chosen, data if data is not None else mapping.parent, mapping_path=mapping, rate_hz=rate)
    csv_path, _ = write_session(session, out, overwrite=force)
    provenance = session.metadata.extra["import"]
    derived = provenance["gyro_derived_from_orientation"]
    _say(
        "import",
        f"{len(session.imu)} samples at {session.imu.rate_hz:g} Hz ({session.imu.duration:.1f} s)"
        + (f", angular rate derived from orientation for {', '.join(derived)}" if derived else "")
        + (", labels" if session.labels is not None else ", no labels")
        + f" → {csv_path}",
    )
