"""``hipkin export``: a trained TCN model file → an ONNX export folder for torch-free streaming.

Wire it with ``register(app)`` (like :func:`hipkin_core.cli_models.register`) or
``app.command("export")(export)``. Importing this module imports neither torch nor onnx; the command
needs both (``pip install 'hipkin[train]'``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from hipkin_core.errors import HipkinError
from hipkin_core.outputs import check_output_folder, output_folder, reporting_os_errors

console = Console()


@reporting_os_errors
def export(
    model: Annotated[Path, typer.Argument(metavar="MODEL", help="A TCN model file written by 'hipkin train'.")],
    out: Annotated[
        Path,
        typer.Option(help="Export folder to write (tcn_windowed.onnx, tcn_step.onnx, tcn_step_ring.onnx, model.json)."),
    ],
    force: Annotated[bool, typer.Option("--force", help="Replace an existing export folder.")] = False,
) -> None:
    """Export a trained TCN to ONNX (windowed + streaming step) and verify it against torch.

    The folder is written beside ``--out`` under a temporary name and moved into place only once the
    export is verified; an existing folder is refused unless ``--force``, and a second export into the
    same folder is refused while the first runs (lock file)."""
    check_output_folder(out, force=force)
    try:
        import onnx  # noqa: F401 - checked here so that a missing onnx gets the install hint

        from hipkin_plugins.estimators.tcn.estimator import TcnEstimator
    except ImportError as exc:
        raise HipkinError(
            f"hipkin export needs torch and onnx ({exc}); install them with pip install 'hipkin[train]'"
        ) from None

    loaded = TcnEstimator.load(model)
    with output_folder(out, force=force, what="ONNX export") as folder:
        result = loaded.export_onnx(folder)
    verification = result.verification or {}
    cases = verification.get("cases", {})
    console.print(
        f"exported {model} -> {out}/ ({result.windowed.name}, {result.step.name}, "
        f"{result.ring.name}, {result.metadata.name})"
    )
    for case, diffs in cases.items():
        console.print(f"  {case}: " + ", ".join(f"{name} {value:.2e}" for name, value in diffs.items()))
    if verification.get("simulated"):
        console.print(f"  simulated walk: {verification['simulated']}")
    console.print(
        f"verification: max |ONNX - torch| = {result.max_abs_diff_deg:.2e} deg over every sample "
        f"(tolerance {verification.get('tolerance_deg', 1e-4):g} deg)"
    )


def register(app: typer.Typer) -> None:
    app.command("export")(export)


__all__ = ["export", "register"]
