"""The VideoPose3D ONNX export's file contract, shared by the exporter (torch) and the runtime (numpy +
onnxruntime): where an export lives, its sidecar, and the check a runtime makes before trusting it.

An export is ``<name>.onnx`` plus ``<name>.onnx.json``: the source checkpoint's sha256, the ONNX file's
sha256, the input layout, the architecture (causal or not: the runtime pads by it), the frame rates the
checkpoint was trained at (``trained_fps``, or null), and the comparison with torch made when it was
written (``verification``: max |ONNX − torch| in metres over random sequences of several lengths, the
tolerance, ``passed``). :func:`read_export` refuses an export whose file changed since, whose
verification failed or is missing, or whose recorded padding is not its architecture's.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from hipkin_core.errors import ValidationError
from hipkin_core.weights import sha256_file, weights_dir
from hipkin_plugins.lifters.architecture import TemporalConfig

FORMAT = "hipkin-videopose3d-onnx"
FORMAT_VERSION = 1
OPSET = 17
INPUT_NAME = "keypoints"
OUTPUT_NAME = "poses"
#: Largest |ONNX − torch| (metres) an export may show on the verification sequences: 0.01 mm.
TOLERANCE_M = 1e-5


def sidecar(onnx_path: Path) -> Path:
    return onnx_path.with_name(onnx_path.name + ".json")


def default_export_path(source: Path, digest: str, *, causal: bool = False) -> Path:
    """Where the export of checkpoint ``source`` is cached: beside it when that folder is writable and
    not part of an installed package (or this plugin's shipped ``data/``), else in the weights cache. A
    causal export (of a file that does not declare its causality) gets its own name."""
    shipped = Path(__file__).resolve().parent
    inside_package = shipped in source.resolve().parents or any(
        part in ("site-packages", "dist-packages") for part in source.parts
    )
    kind = "-causal" if causal else ""
    if os.access(source.parent, os.W_OK) and not inside_package:
        return source.with_name(f"{source.stem}{kind}.hipkin.onnx")
    return weights_dir() / "onnx" / f"{source.stem}-{digest[:12]}{kind}.hipkin.onnx"


def write_json_atomically(path: Path, record: dict[str, Any]) -> None:
    handle, temp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:
        with os.fdopen(handle, "w") as out:
            out.write(json.dumps(record, indent=1) + "\n")
        os.replace(temp, path)
    except BaseException:
        Path(temp).unlink(missing_ok=True)
        raise


def read_record(onnx_path: Path) -> dict[str, Any] | None:
    try:
        record = json.loads(sidecar(onnx_path).read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


def read_export(onnx_path: Path, owner: str) -> dict[str, Any]:
    """The sidecar of a verified, unchanged export; otherwise a ValidationError saying what is wrong."""
    if not onnx_path.is_file():
        raise ValidationError(f"{owner}: {onnx_path}: no such ONNX file")
    record = read_record(onnx_path)
    if record is None or record.get("format") != FORMAT:
        raise ValidationError(
            f"{owner}: {sidecar(onnx_path)} is missing or not a {FORMAT} record; export the checkpoint with "
            "hipkin_plugins.lifters.onnx_export.export_lifter_onnx (it writes and verifies both files)"
        )
    if record.get("format_version") != FORMAT_VERSION:
        raise ValidationError(
            f"{owner}: {onnx_path} is export format {record.get('format_version')!r}, expected {FORMAT_VERSION}; "
            "re-export it"
        )
    digest = sha256_file(onnx_path)
    if record.get("onnx_sha256") != digest:
        raise ValidationError(
            f"{owner}: {onnx_path} has sha256 {digest}, but the export verified against torch had "
            f"{record.get('onnx_sha256')}; the file changed since: re-export it"
        )
    verification = record.get("verification")
    if not isinstance(verification, dict) or verification.get("passed") is not True:
        found = verification.get("max_abs_diff_m") if isinstance(verification, dict) else None
        raise ValidationError(
            f"{owner}: {onnx_path} was not verified against torch (max |diff| {found} m, tolerance {TOLERANCE_M} m); "
            "re-export it"
        )
    _check_geometry(onnx_path, record, owner)
    return record


def _check_geometry(onnx_path: Path, record: dict[str, Any], owner: str) -> None:
    """The receptive field and padding the runtime uses must be the recorded architecture's (causal or not)."""
    try:
        config = TemporalConfig(**record["architecture"])
    except (KeyError, TypeError, ValueError) as error:
        raise ValidationError(f"{owner}: {sidecar(onnx_path)}: no valid architecture ({error}); re-export it") from None
    expected = {"receptive_field": config.receptive_field, "padding": list(config.padding)}
    found = {"receptive_field": record.get("receptive_field"), "padding": record.get("padding")}
    if found != expected:
        raise ValidationError(
            f"{owner}: {sidecar(onnx_path)} records {found} but its architecture ({config.describe()}) needs "
            f"{expected}; re-export it"
        )


def is_current(onnx_path: Path, source_digest: str, architecture: dict[str, Any]) -> bool:
    """Whether a verified export of the checkpoint with ``source_digest``, as ``architecture`` (a
    :class:`TemporalConfig` dump: causal or not), is already at ``onnx_path``."""
    record = read_record(onnx_path)
    return (
        onnx_path.is_file()
        and record is not None
        and record.get("source_sha256") == source_digest
        and record.get("format_version") == FORMAT_VERSION
        and record.get("architecture") == architecture
        and "trained_fps" in record  # exports written before the sidecar carried it are refreshed
        and isinstance(record.get("verification"), dict)
        and record["verification"].get("passed") is True
    )


__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "INPUT_NAME",
    "OPSET",
    "OUTPUT_NAME",
    "TOLERANCE_M",
    "default_export_path",
    "is_current",
    "read_export",
    "read_record",
    "sidecar",
    "write_json_atomically",
]
