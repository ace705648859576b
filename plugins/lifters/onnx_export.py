"""Export a VideoPose3D checkpoint to ONNX and verify it against torch (needs torch, onnx, onnxruntime).

The graph is the network alone — ``keypoints`` (B, T, J, F) normalised screen coordinates → ``poses``
(B, T − receptive_field + 1, 17, 3) metres — with dynamic batch and time axes, exported with the
TorchScript exporter (``torch.onnx.export(..., dynamo=False)``). Normalisation, interpolation, edge
padding and flip averaging stay in numpy (:mod:`.lifting`), shared with the torch stage, so the two
stages differ only in who runs the network. Before the export is renamed into place it is run with
onnxruntime on random sequences of several lengths (the receptive field, a longer one, batch 2) and
compared with the torch model; the result goes into the sidecar (:mod:`.onnx_format`), and an export
that misses the tolerance is refused and not kept.
"""

from __future__ import annotations

import os
import tempfile
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hipkin_core import __version__ as HIPKIN_VERSION
from hipkin_core.errors import ValidationError
from hipkin_core.weights import Weights, sha256_file
from hipkin_plugins.lifters.onnx_format import (
    FORMAT,
    FORMAT_VERSION,
    INPUT_NAME,
    OPSET,
    OUTPUT_NAME,
    TOLERANCE_M,
    default_export_path,
    is_current,
    sidecar,
    write_json_atomically,
)
from hipkin_plugins.lifters.videopose3d import VideoPose3D


class ExportVerificationError(ValidationError):
    """The ONNX export does not reproduce the torch model within the tolerance."""


def _verify(model: torch.nn.Module, onnx_file: Path, joints: int, features: int, seed: int = 0) -> dict[str, Any]:
    import onnxruntime

    session = onnxruntime.InferenceSession(str(onnx_file), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(seed)
    field = model.config.receptive_field
    cases = {}
    for batch, frames in ((1, field), (2, field + 37), (1, 2 * field + 5)):
        x = rng.uniform(-1.0, 1.0, size=(batch, frames, joints, features)).astype(np.float32)
        with torch.inference_mode():
            expected = model(torch.from_numpy(x)).numpy()
        found = session.run([OUTPUT_NAME], {INPUT_NAME: x})[0]
        if found.shape != expected.shape:
            raise ExportVerificationError(
                f"{onnx_file}: ONNX output shape {found.shape} for input {x.shape}, torch gives {expected.shape}"
            )
        cases[f"batch{batch}_frames{frames}"] = float(np.abs(found - expected).max())
    worst = max(cases.values())
    return {
        "max_abs_diff_m": worst,
        "tolerance_m": TOLERANCE_M,
        "passed": worst <= TOLERANCE_M,
        "cases": cases,
        "reference": "the torch TemporalModel (float32, eval mode) on uniform random normalised keypoints",
    }


def export_lifter_onnx(
    weights: str | Path | Weights | None = None,
    out_path: str | Path | None = None,
    *,
    input_layout: str | None = None,
    causal: bool | None = None,
    overwrite: bool = False,
) -> Path:
    """Export a checkpoint (as ``videopose3d`` resolves ``weights``: None = the default) to ONNX, verify it
    against torch and return the ``.onnx`` path. ``causal`` as :class:`.videopose3d.VideoPose3D` takes it
    (a file that declares its causality needs none); the sidecar records the architecture with it, and the
    ONNX stage pads by that. A verified export of the same checkpoint and architecture already at the
    target is returned as it is unless ``overwrite``. Default target: :func:`.onnx_format.default_export_path`."""
    lifter = VideoPose3D(weights=weights, input_layout=input_layout, causal=causal)
    source = lifter.checkpoint.path
    digest = sha256_file(source)
    config = lifter.checkpoint.config
    target = (
        Path(out_path).expanduser().resolve()
        if out_path is not None
        else default_export_path(source, digest, causal=config.causal)
    )
    if not overwrite and is_current(target, digest, config.model_dump(mode="json")):
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    model = lifter.network.cpu().float().eval()
    example = torch.zeros(1, config.receptive_field + 8, config.joints_in, config.features_in)
    handle, temp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent)
    os.close(handle)
    temp = Path(temp_name)
    try:
        with warnings.catch_warnings():  # the TorchScript exporter's deprecation notice
            warnings.simplefilter("ignore")
            torch.onnx.export(
                model,
                (example,),
                str(temp),
                input_names=[INPUT_NAME],
                output_names=[OUTPUT_NAME],
                dynamic_axes={INPUT_NAME: {0: "batch", 1: "frames"}, OUTPUT_NAME: {0: "batch", 1: "poses"}},
                opset_version=OPSET,
                dynamo=False,
            )
        verification = _verify(model, temp, config.joints_in, config.features_in)
        if not verification["passed"]:
            raise ExportVerificationError(
                f"{target}: the ONNX export differs from torch by {verification['max_abs_diff_m']:.3g} m, more than "
                f"the tolerance {TOLERANCE_M} m; not written"
            )
        os.chmod(temp, 0o644)
        os.replace(temp, target)
    finally:
        temp.unlink(missing_ok=True)
    record = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "source": str(source),
        "source_sha256": digest,
        "weights": str(lifter.weights),
        "checkpoint_layout": lifter.checkpoint.layout,
        "onnx_sha256": sha256_file(target),
        "opset": OPSET,
        "input_layout": lifter.input_layout.name,
        "output_layout": lifter.output_layout.name,
        "architecture": config.model_dump(mode="json"),
        "receptive_field": config.receptive_field,
        "padding": list(config.padding),
        "trained_fps": list(lifter.trained_fps) if lifter.trained_fps is not None else None,
        "verification": verification,
        "exported_by": {"hipkin": HIPKIN_VERSION, "torch": str(torch.__version__)},
    }
    write_json_atomically(sidecar(target), record)
    return target


__all__ = ["ExportVerificationError", "export_lifter_onnx"]
