"""Export a ViTPose network to ONNX (torch + onnx; the result runs on onnxruntime + numpy + cv2 only).

One graph, ``input`` (batch, 3, 256, 192) float32 normalised crops → ``heatmaps`` (batch, 17, 64, 48),
dynamic batch, opset 17, TorchScript-based exporter (``dynamo=False``: the dynamo exporter needs
onnxscript). The architecture and the source are stamped in the model's metadata
(``hipkin.vitpose.architecture``, ``hipkin.vitpose.source``), so the runtime needs nothing else. Every
export is checked against torch on random crops before it is kept (largest heatmap difference at most
:data:`TOLERANCE`, recorded in the metadata); the file is written atomically.

The int8 variant (:func:`quantize_int8`) is ONNX Runtime's dynamic quantisation of the MatMul/Gemm
nodes — the transformer: ~92 % of ViTPose-B's 18.5 G multiply-adds per crop; the patch embedding and the
head's (de)convolutions (~8 %) stay fp32 — with activations quantised per call; it needs onnxruntime and
onnx only.
"""

from __future__ import annotations

import logging
import os
import tempfile
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from hipkin_core.errors import ValidationError

OPSET = 17
#: Largest |heatmap difference| from torch an fp32 export may show on the verification crops.
TOLERANCE = 1e-3
ARCH_KEY = "hipkin.vitpose.architecture"
SOURCE_KEY = "hipkin.vitpose.source"
CHECK_KEY = "hipkin.vitpose.verified_max_abs_diff"
#: One protobuf message — an ONNX file without external data — holds at most 2 GiB.
_PROTOBUF_LIMIT = 2**31


@contextmanager
def _atomic(target: Path) -> Iterator[Path]:
    """A hidden temporary file beside ``target``, renamed onto it when the block succeeds (removed
    otherwise): nothing half-written ever carries the final name."""
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent)
    os.close(handle)
    temp = Path(name)
    try:
        yield temp
        os.chmod(temp, 0o644)
        os.replace(temp, target)
    finally:
        temp.unlink(missing_ok=True)


def _stamp(path: Path, metadata: dict[str, str]) -> None:
    import onnx

    model = onnx.load(str(path))
    for key, value in metadata.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.save(model, str(path))


def export_onnx(model: Any, target: str | Path, *, source: str = "", seed: int = 0) -> Path:
    """Export the torch ``model`` (a :class:`~hipkin_plugins.pose2d.vitpose_model.VitPose`) to ``target``,
    verified against torch on two random crops drawn from ``seed``; returns the path."""
    import onnxruntime
    import torch

    from hipkin_plugins.pose2d.vitpose_model import run_heatmaps

    target = Path(target)
    size = sum(p.numel() for p in model.parameters()) * 4
    if size >= _PROTOBUF_LIMIT:
        raise ValidationError(
            f"ViTPose ONNX export of {source or 'the model'}: its fp32 weights ({size / 1e9:.2f} GB) exceed the 2 GB "
            "that one ONNX file can hold (ViTPose-H); the ONNX path covers small, base and large"
        )
    model = model.float().cpu().eval()
    height, width = model.arch.input_size_hw
    with _atomic(target) as temp:
        with warnings.catch_warnings(), torch.inference_mode():
            warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
            torch.onnx.export(
                model,
                (torch.zeros(1, 3, height, width),),
                str(temp),
                input_names=["input"],
                output_names=["heatmaps"],
                dynamic_axes={"input": {0: "batch"}, "heatmaps": {0: "batch"}},
                opset_version=OPSET,
                dynamo=False,
            )
        crops = np.random.default_rng(seed).standard_normal((2, 3, height, width)).astype(np.float32)
        session = onnxruntime.InferenceSession(str(temp), providers=["CPUExecutionProvider"])
        difference = float(
            np.max(np.abs(session.run(None, {"input": crops})[0] - np.asarray(run_heatmaps(model, crops))))
        )
        if not difference <= TOLERANCE:
            raise ValidationError(
                f"ViTPose ONNX export of {source or 'the model'}: heatmaps differ from torch by {difference:.3g}, "
                f"expected at most {TOLERANCE}; the export is not kept"
            )
        _stamp(temp, {ARCH_KEY: model.arch.model_dump_json(), SOURCE_KEY: source, CHECK_KEY: f"{difference:.3g}"})
    return target


def quantize_int8(source: str | Path, target: str | Path) -> Path:
    """Dynamically quantised (int8 weights, per-call activation ranges) copy of an fp32 export."""
    from onnxruntime.quantization import QuantType, quantize_dynamic

    source, target = Path(source), Path(target)
    with _atomic(target) as temp, _quiet_root_logger():  # its advice to run its pre-processing first
        quantize_dynamic(str(source), str(temp), weight_type=QuantType.QInt8, op_types_to_quantize=["MatMul", "Gemm"])
    return target


@contextmanager
def _quiet_root_logger() -> Iterator[None]:
    """onnxruntime's quantiser warns through the root logger; keep that out of the user's log."""
    logging.disable(logging.WARNING)
    try:
        yield
    finally:
        logging.disable(logging.NOTSET)


__all__ = ["ARCH_KEY", "CHECK_KEY", "OPSET", "SOURCE_KEY", "TOLERANCE", "export_onnx", "quantize_int8"]
