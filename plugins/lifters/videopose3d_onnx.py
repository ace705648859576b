"""Lifter ``videopose3d-onnx``: the ``videopose3d`` lifter on an ONNX export, run with onnxruntime + numpy.

No torch at run time. ``weights`` is an ``.onnx`` file written by
:func:`~hipkin_plugins.lifters.onnx_export.export_lifter_onnx` (its ``.onnx.json`` sidecar gives the input
layout and the receptive field, and says the export was verified against torch; a changed file or a
failed verification is refused), or a checkpoint as ``videopose3d`` takes it (a catalogue name, a path,
or None for the default), exported once on first use — that step needs torch — and cached
(:func:`~hipkin_plugins.lifters.onnx_format.default_export_path`). Pre- and post-processing are the
torch stage's (:mod:`.lifting`), so both give the same poses. ``threads``: onnxruntime intra-op threads
(0 = its default).

Causality: there is no ``causal`` parameter. The sidecar records the exported architecture, causal or
not, and the stage pads as it says (:attr:`VideoPose3DOnnx.causal`). A checkpoint given here is exported
as its file or the catalogue declares it (non-causal where nothing is declared); for a causal model whose
file declares nothing, export it with ``export_lifter_onnx(path, causal=True)`` and pass the ``.onnx``.
The sidecar also carries the checkpoint's ``trained_fps``, so this stage warns about an untrained frame
rate as ``videopose3d`` does.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hipkin_core.errors import ValidationError
from hipkin_core.weights import Weights
from hipkin_plugins.lifters.lifting import (
    DEFAULT_CHUNK_FRAMES,
    MissingPolicy,
    TemporalLifter,
    check_positive_int,
    declared_layout,
    trained_rate_range,
)
from hipkin_plugins.lifters.onnx_format import INPUT_NAME, OUTPUT_NAME, read_export


class VideoPose3DOnnx(TemporalLifter):
    """2D keypoints (the export's input layout) → h36m17 poses, camera frame, metres, root-relative."""

    def __init__(
        self,
        *,
        weights: str | Path | Weights | None = None,
        input_layout: str | None = None,
        flip: bool = True,
        missing: MissingPolicy = "interpolate",
        chunk_frames: int = DEFAULT_CHUNK_FRAMES,
        threads: int = 0,
    ) -> None:
        self._store_options("VideoPose3DOnnx", weights, input_layout, flip, missing, chunk_frames)
        self.threads = threads
        if threads != 0:
            check_positive_int("VideoPose3DOnnx", "threads", threads)
        self.onnx_file = self._onnx_file()
        self.record = read_export(self.onnx_file, "VideoPose3DOnnx")
        layout = declared_layout(str(self.record["input_layout"]), "VideoPose3DOnnx")
        if input_layout is not None and declared_layout(input_layout, "VideoPose3DOnnx").name != layout.name:
            raise ValidationError(
                f"VideoPose3DOnnx.input_layout: {self.onnx_file} was exported for {layout.name!r}, found "
                f"{input_layout!r}"
            )
        self._input_layout = layout
        self._receptive_field = int(self.record["receptive_field"])
        self._padding = (int(self.record["padding"][0]), int(self.record["padding"][1]))
        self._features_in = int(self.record["architecture"]["features_in"])
        self._trained_fps = trained_rate_range(self.record.get("trained_fps"), str(self.onnx_file))
        self._session = self._open_session()

    @property
    def causal(self) -> bool:
        """Whether the exported model is causal (from the sidecar's architecture): all padding goes before."""
        return bool(self.record["architecture"].get("causal", False))

    def _onnx_file(self) -> Path:
        spec = self.weights
        if not isinstance(spec, Weights) and str(spec).endswith(".onnx"):
            return Path(str(spec)).expanduser().resolve()
        from hipkin_plugins.lifters.onnx_export import export_lifter_onnx  # torch: only to export a checkpoint

        return export_lifter_onnx(spec, input_layout=self.input_layout_name)

    def _open_session(self) -> Any:
        import onnxruntime

        options = onnxruntime.SessionOptions()
        if self.threads:
            options.intra_op_num_threads = self.threads
        return onnxruntime.InferenceSession(str(self.onnx_file), options, providers=["CPUExecutionProvider"])

    def _network(self, batch: np.ndarray) -> np.ndarray:
        return np.asarray(self._session.run([OUTPUT_NAME], {INPUT_NAME: batch})[0], dtype=np.float64)


__all__ = ["VideoPose3DOnnx"]
