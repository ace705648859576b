"""``hipkin simulate``: write a simulated dataset (registered by the sensors plugin's hook)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import numpy as np
import pydantic
import typer
from rich.console import Console
from rich.table import Table

from hipkin_core.errors import ValidationError, pydantic_message
from hipkin_core.progress import step, table_console

console = Console()


def _gaits(text: str) -> tuple[str, ...]:
    gaits = tuple(part.strip().upper() for part in text.split(",") if part.strip())
    unknown = [g for g in gaits if g not in ("AB", "SK")]
    if not gaits or unknown:
        raise ValidationError(f"--gait: expected a comma list of ab, sk; found {text!r}")
    return gaits


def simulate(
    out: Annotated[Path, typer.Option(help="Folder for the dataset (sessions + manifest.json).")],
    subjects: Annotated[int, typer.Option(min=1, help="Number of subjects.")] = 3,
    gait: Annotated[str, typer.Option(help="Comma list: ab, sk.")] = "ab",
    protocol: Annotated[
        str,
        typer.Option(
            help="Comma list of train, validation or 'speed:hold_s,...' profiles (separate profiles with ';')."
        ),
    ] = "train",
    seed: Annotated[int, typer.Option(help="Dataset seed: the same seed gives byte-identical files.")] = 0,
    rate: Annotated[float, typer.Option(help="IMU output rate (Hz); must divide 500.")] = 50.0,
    plot: Annotated[bool, typer.Option(help="Also write a PNG plot of every session.")] = False,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing dataset folder's files.")] = False,
) -> None:
    """Simulate subjects walking a protocol: IMU sessions with ground-truth angle labels."""
    from hipkin_core.sessions import dataset_target, write_dataset
    from hipkin_plugins.sensors.simulator.simulate import simulate_sessions

    protocols = [p.strip() for p in (protocol.split(";") if ":" in protocol else protocol.split(",")) if p.strip()]
    gaits = _gaits(gait)  # the options first: a typo is named before the folder is looked at
    started = time.perf_counter()
    # The folder is checked and locked before the simulation (a second run into it is refused).
    with dataset_target(out, overwrite=overwrite, option="--overwrite"):
        with step(console, f"simulating {subjects} subject(s) × {', '.join(gaits)} × {', '.join(protocols)}"):
            try:
                sessions = simulate_sessions(subjects, gaits, protocols, seed=seed, rate_hz=rate)
            except pydantic.ValidationError as error:
                raise ValidationError(pydantic_message(f"--protocol {protocol!r}", error)) from None
            write_dataset(sessions, out, overwrite=overwrite, option="--overwrite")
    elapsed = time.perf_counter() - started
    table = Table(title=f"{len(sessions)} sessions in {out} ({elapsed:.1f} s)")
    for column in ("session", "samples", "duration (s)", "right knee range (deg)", "left knee range (deg)"):
        table.add_column(column)
    for session in sessions:
        knee_range = [f"{np.ptp(session.labels.column(f'{side}_knee_flexion')):.1f}" for side in ("right", "left")]
        table.add_row(session.metadata.session_id, str(len(session)), f"{session.imu.duration:.1f}", *knee_range)
    table_console(console).print(table)
    if plot:
        from hipkin_core.plots import plot_session

        for session in sessions:
            plot_session(session, out / f"{session.metadata.session_id}.png", duration_s=20.0)
        console.print(f"plots written to {out}")
