"""Which checkpoint a VideoPose3D stage loads, and where its file is (no torch here).

``weights=None`` picks the default: the official COCO-input checkpoint
(``videopose3d-h36m-detectron-coco``) when it is in the weights cache, otherwise the lifter trained on
simulated data that ships inside this plugin (``videopose3d-sim``). The stage stores the name it chose
as its ``weights`` parameter, so the labels' provenance says which one ran.

Shipped files: the core's :func:`~hipkin_core.weights.locate` finds a file a package ships through the
installed distribution's file list (``Weights.package``); in an editable (development) install that list
does not point into the source tree, so a catalogue entry shipped in ``data/`` beside this module is
also looked for there and verified against its sha256 the same way.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hipkin_core.errors import ValidationError
from hipkin_core.weights import MissingWeightsError, Weights, locate, where
from hipkin_plugins.lifters import catalog

DATA_DIR = Path(__file__).resolve().parent / "data"


def default_weights() -> Weights:
    """The official COCO-input checkpoint when cached, else the shipped simulated-data lifter."""
    official = catalog.VIDEOPOSE3D_DETECTRON_COCO
    return official if where(official)[0] == "cache" else catalog.VIDEOPOSE3D_SIM


def catalogue_entry(spec: str | Path | Weights) -> Weights | None:
    """The catalogue entry ``spec`` names (a Weights, a registered name, or a file with a catalogued name)."""
    if isinstance(spec, Weights):
        return spec
    by_name = {w.name: w for w in catalog.CATALOGUE}
    if str(spec) in by_name:
        return by_name[str(spec)]
    file_name = Path(str(spec)).name
    return next((w for w in catalog.CATALOGUE if w.file_name == file_name), None)


def locate_weights(spec: str | Path | Weights) -> Path:
    """The verified file of a catalogue entry (cache, or the package that ships it), or an existing file
    given by path (used as given: the user chose it)."""
    entry = catalogue_entry(spec)
    if entry is not None and (isinstance(spec, Weights) or str(spec) == entry.name):
        return locate(entry)
    path = Path(str(spec)).expanduser()
    if path.is_file():
        return path.resolve()
    names = ", ".join(w.name for w in catalog.CATALOGUE)
    raise MissingWeightsError(
        f"{str(spec)!r} is neither an existing checkpoint file nor a known lifter checkpoint ({names})"
    )


def declared_input_layout(spec: str | Path | Weights) -> str | None:
    """The 2D layout the catalogue says a checkpoint takes, or None for an uncatalogued file."""
    entry = catalogue_entry(spec)
    layout: Any = entry.metadata.get("input_layout") if entry is not None else None
    return str(layout) if layout else None


def declared_causal(spec: str | Path | Weights) -> bool | None:
    """Whether the catalogue says a checkpoint is causal, or None for an uncatalogued file."""
    entry = catalogue_entry(spec)
    causal: Any = entry.metadata.get("causal") if entry is not None else None
    return None if causal is None else bool(causal)


def declared_trained_fps(spec: str | Path | Weights) -> Any:
    """The frame rates the catalogue says a checkpoint was trained at, or None."""
    entry = catalogue_entry(spec)
    return entry.metadata.get("trained_fps") if entry is not None else None


def weights_label(spec: str | Path | Weights) -> str | Path:
    """What a stage records as its ``weights`` parameter: a catalogue name, or the path given."""
    if isinstance(spec, Weights):
        return spec.name
    if not isinstance(spec, (str, Path)):
        raise ValidationError(f"weights: expected a checkpoint name, a path or a Weights, found {type(spec).__name__}")
    return spec


__all__ = [
    "DATA_DIR",
    "catalogue_entry",
    "declared_causal",
    "declared_input_layout",
    "declared_trained_fps",
    "default_weights",
    "locate_weights",
    "weights_label",
]
