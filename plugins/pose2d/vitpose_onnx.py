"""Pose2D ``vitpose-small|base|large|huge-onnx``: ViTPose on ONNX Runtime — onnxruntime + numpy + cv2 at
inference, no torch.

The crops, flip test and decoding are the torch stages' (:mod:`.vitpose_stage`); only the network runs
elsewhere. ``weights``: an ``.onnx`` file (run as given; no torch needed), or what the torch stage takes
— a registered name, a checkpoint path, ``"random"`` — exported once with torch
(:func:`export_vitpose_onnx`, verified against torch) into ``<weights cache>/onnx/`` and reused while the
checkpoint is unchanged (the file name carries its sha256). ``precision="int8"`` runs ONNX Runtime's
dynamic int8 quantisation of the fp32 export (quantised once, cached beside it; needs the ``onnx``
package). Its keypoints differ from fp32: how much is only meaningful with trained weights (random
weights give flat, noise-like heatmaps whose argmax the quantisation noise moves freely).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from hipkin_core.errors import ValidationError
from hipkin_core.weights import Weights, sha256_file, weights_dir
from hipkin_plugins.pose2d.vitpose_arch import VitPoseArchitecture
from hipkin_plugins.pose2d.vitpose_export import ARCH_KEY
from hipkin_plugins.pose2d.vitpose_stage import (
    MAX_STEP,
    RANDOM,
    VitPoseStage,
    _integer,
    default_weights,
    resolve_weights,
    sized_stages,
)

PRECISIONS = ("fp32", "int8")


def _cache(name: str) -> Path:
    return weights_dir() / "onnx" / name


def export_vitpose_onnx(
    size: str,
    weights: str | Path | Weights | None = None,
    *,
    precision: str = "fp32",
    seed: int = 0,
    out_path: str | Path | None = None,
    overwrite: bool = False,
) -> Path:
    """The ONNX file of ViTPose-``size`` with ``weights`` (a registered name — default
    ``vitpose-<size>-mmpose`` —, a checkpoint, an fp32 ``.onnx`` to quantise, or ``"random"`` with
    ``seed``) in ``precision``; exported (needs torch) or quantised only when not cached already."""
    owner = "export_vitpose_onnx"
    if precision not in PRECISIONS:
        raise ValidationError(f"{owner}.precision: expected one of {', '.join(PRECISIONS)}, found {precision!r}")
    VitPoseArchitecture.of_size(size)
    if isinstance(weights, str) and weights == RANDOM:
        source, stem = None, f"vitpose-{size}-random-seed{seed}"
    else:
        source = resolve_weights(default_weights(size) if weights is None else weights, size, owner)
        stem = f"{source.stem.removesuffix('.fp32')}-{sha256_file(source)[:12]}"
    if source is not None and source.suffix == ".onnx":
        fp32 = source
    else:
        fp32 = _cache(f"{stem}.fp32.onnx") if precision == "int8" or out_path is None else Path(out_path)
        if overwrite or not fp32.is_file():
            _export(size, source, seed, fp32)
    if precision == "fp32":
        return fp32
    target = Path(out_path) if out_path is not None else _cache(f"{stem}.int8.onnx")
    if overwrite or not target.is_file():
        from hipkin_plugins.pose2d.vitpose_export import quantize_int8

        quantize_int8(fp32, target)
    return target


def _export(size: str, source: Path | None, seed: int, target: Path) -> None:
    try:
        from hipkin_plugins.pose2d.vitpose import build_stage_model
        from hipkin_plugins.pose2d.vitpose_export import export_onnx
    except ImportError as error:  # torch is missing
        raise ImportError(
            f"exporting ViTPose to ONNX needs torch and onnx: pip install 'hipkin[vision]' ({error}); or pass an "
            ".onnx file exported elsewhere"
        ) from error
    model = build_stage_model(size, source, seed, "export_vitpose_onnx")
    label = str(source) if source is not None else f"random weights (seed {seed})"
    export_onnx(model, target, source=label, seed=seed)


def open_session(path: Path, threads: int) -> Any:
    """An onnxruntime CPU session (``threads`` 0: onnxruntime's default, every core)."""
    try:
        import onnxruntime
    except ImportError as error:
        raise ImportError(
            f"the ViTPose ONNX stages need onnxruntime: pip install 'hipkin[runtime]' ({error})"
        ) from error
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = threads
    options.graph_optimization_level = onnxruntime.GraphOptimizationLevel.ORT_ENABLE_ALL
    return onnxruntime.InferenceSession(str(path), sess_options=options, providers=["CPUExecutionProvider"])


def check_session(session: Any, size: str, path: Path, owner: str) -> None:
    """The file must be ViTPose-``size`` (its hipkin metadata) or at least take 256x192 crops and give
    17 heatmaps of 64x48."""
    stamped = session.get_modelmeta().custom_metadata_map.get(ARCH_KEY)
    if stamped is not None:
        arch = VitPoseArchitecture.parse(json.loads(stamped))
        if arch.size_name() != size:
            raise ValidationError(
                f"{owner}: {path} is a ViTPose of width {arch.embed_dim} and depth {arch.depth} "
                f"({arch.size_name() or 'no published size'}); expected ViTPose-{size}"
            )
    arch = VitPoseArchitecture.of_size(size)
    (given,), (made,) = session.get_inputs(), session.get_outputs()
    expected_in = [3, *arch.input_size_hw]
    expected_out = [arch.num_keypoints, *arch.heatmap_size_hw]
    if list(given.shape[1:]) != expected_in or list(made.shape[1:]) != expected_out:
        raise ValidationError(
            f"{owner}: {path} maps {given.shape} to {made.shape}; expected (batch, {', '.join(map(str, expected_in))}) "
            f"to (batch, {', '.join(map(str, expected_out))})"
        )


class VitPoseOnnx(VitPoseStage):
    """COCO-17 keypoints of the person in each box, from ViTPose on ONNX Runtime (CPU).

    Parameters as the torch stage, with ``precision`` (``fp32`` or ``int8``) and ``threads`` (CPU threads;
    0 = onnxruntime's default) instead of ``device``; ``weights`` may also be an ``.onnx`` file.
    """

    size = "base"

    def __init__(
        self,
        *,
        weights: str | Path | Weights | None = None,
        precision: str = "fp32",
        flip_test: bool = True,
        batch: int = 16,
        padding: float = 1.25,
        max_dark_step: float | None = MAX_STEP,
        threads: int = 0,
        seed: int = 0,
    ) -> None:
        self.weights = weights
        self.precision = precision
        self.flip_test = flip_test
        self.batch = batch
        self.padding = padding
        self.max_dark_step = max_dark_step
        self.threads = threads
        self.seed = seed
        self._check_common()
        name = type(self).__name__
        if precision not in PRECISIONS:
            raise ValidationError(f"{name}.precision: expected one of {', '.join(PRECISIONS)}, found {precision!r}")
        self.threads = _integer(name, "threads", threads, 0)
        self._path = self._weights_file()
        self._model: Any = None

    @property
    def onnx_file(self) -> Path:
        """The ONNX model this stage runs (exported or quantised on first use when needed)."""
        given = self._path
        if given is not None and given.suffix == ".onnx" and self.precision == "fp32":
            return given
        spec: str | Path = RANDOM if given is None else given
        return export_vitpose_onnx(self.size, spec, precision=self.precision, seed=self.seed)

    def _session(self) -> Any:
        if self._model is None:
            path = self.onnx_file
            session = open_session(path, self.threads)
            check_session(session, self.size, path, type(self).__name__)
            self._model = session
        return self._model

    def _forward(self, inputs: np.ndarray) -> np.ndarray:
        session = self._session()
        return session.run(None, {session.get_inputs()[0].name: np.ascontiguousarray(inputs, dtype=np.float32)})[0]


VitPoseSmallOnnx, VitPoseBaseOnnx, VitPoseLargeOnnx, VitPoseHugeOnnx = sized_stages(VitPoseOnnx, __name__, "Onnx")


__all__ = [
    "PRECISIONS",
    "VitPoseBaseOnnx",
    "VitPoseHugeOnnx",
    "VitPoseLargeOnnx",
    "VitPoseOnnx",
    "VitPoseSmallOnnx",
    "check_session",
    "export_vitpose_onnx",
    "open_session",
]
