"""Lifter ``videopose3d``: VideoPose3D's temporal convolutional model in native torch.

``weights``: a catalogue name (``videopose3d-h36m-detectron-coco``, ``videopose3d-h36m-cpn``, the mmpose
files, ``videopose3d-sim``), a :class:`~hipkin_core.weights.Weights`, or a path to a checkpoint in either
layout (:mod:`.checkpoint`); ``None`` picks the default (:func:`.resolve.default_weights`: the official
COCO-input model when it is in the weights cache, else the shipped simulated-data lifter) and records
its name as ``weights``. The architecture is read from the state dict's shapes.

``input_layout``: the 2D layout the checkpoint was trained on. Catalogued checkpoints declare it
(COCO-17 for the Detectron/COCO model and the simulated-data lifter, Human3.6M-ordered for the CPN and
mmpose ones) and so do files this library writes; for any other file it must be given. ``flip``,
``missing``, ``chunk_frames``: see :mod:`.lifting`. ``causal``: whether the checkpoint was trained causal
(``-causal`` upstream). It cannot be read from the weights' shapes, so it comes from what the file's
metadata (files hipkin writes: ``hipkin.architecture.causal``) or the catalogue (the published files: all
non-causal) declares; a ``causal`` that contradicts the declaration is refused with both named. Only for
a file that declares nothing does ``causal`` decide (default False). ``trained_fps`` (the file's
record, else the catalogue's) is the frame-rate range it was trained at: lifting keypoints at another
rate warns (:class:`~.lifting.FrameRateWarning`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from hipkin_core.errors import ValidationError
from hipkin_core.layouts import KeypointLayout
from hipkin_core.weights import Weights
from hipkin_plugins.lifters.checkpoint import LifterCheckpoint, read_checkpoint, settle_causal
from hipkin_plugins.lifters.lifting import (
    DEFAULT_CHUNK_FRAMES,
    MissingPolicy,
    TemporalLifter,
    declared_layout,
    trained_rate_range,
)
from hipkin_plugins.lifters.model import TemporalModel
from hipkin_plugins.lifters.resolve import (
    declared_causal,
    declared_input_layout,
    declared_trained_fps,
    locate_weights,
)


def load_lifter_checkpoint(
    weights: str | Path | Weights, input_layout: str | KeypointLayout | None, causal: bool | None, owner: str
) -> tuple[LifterCheckpoint, KeypointLayout]:
    """The checkpoint behind ``weights`` and the 2D layout it takes (given, catalogued, or in the file)."""
    path = locate_weights(weights)
    given = input_layout if input_layout is not None else declared_input_layout(weights)
    layout = declared_layout(given, owner) if given is not None else None
    catalogued = declared_causal(weights)
    if catalogued is not None:
        causal = settle_causal(causal, catalogued, f"the catalogue entry of {path}")
    checkpoint = read_checkpoint(path, joints_in=layout.num_joints if layout else 17, causal=causal)
    if layout is None:
        stored = checkpoint.hipkin.get("input_layout")
        if not stored:
            raise ValidationError(
                f"{owner}: {path} does not say which 2D layout it takes and is not a catalogued checkpoint; pass "
                "input_layout ('coco17' for a COCO-trained model such as pretrained_h36m_detectron_coco.bin, "
                "'h36m17' for Human3.6M-ordered 2D such as pretrained_h36m_cpn.bin)"
            )
        layout = declared_layout(str(stored), owner)
        if layout.num_joints != checkpoint.config.joints_in:
            checkpoint = read_checkpoint(path, joints_in=layout.num_joints, causal=causal)
    if checkpoint.config.joints_out != 17:
        raise ValidationError(
            f"{owner}: {path} outputs {checkpoint.config.joints_out} joints; expected the 17 Human3.6M joints (h36m17)"
        )
    return checkpoint, layout


class VideoPose3D(TemporalLifter):
    """2D keypoints (the checkpoint's input layout) → h36m17 poses, camera frame, metres, root-relative."""

    def __init__(
        self,
        *,
        weights: str | Path | Weights | None = None,
        input_layout: str | None = None,
        flip: bool = True,
        missing: MissingPolicy = "interpolate",
        causal: bool | None = None,
        chunk_frames: int = DEFAULT_CHUNK_FRAMES,
        device: str = "cpu",
    ) -> None:
        self._store_options("VideoPose3D", weights, input_layout, flip, missing, chunk_frames)
        self.causal = causal
        self.device = device
        checkpoint, layout = load_lifter_checkpoint(self.weights, input_layout, causal, "VideoPose3D")
        self.checkpoint = checkpoint
        self._input_layout = layout
        self._receptive_field = checkpoint.config.receptive_field
        self._padding = checkpoint.config.padding
        self._features_in = checkpoint.config.features_in
        recorded = checkpoint.hipkin.get("trained_fps")
        self._trained_fps = trained_rate_range(
            recorded if recorded is not None else declared_trained_fps(self.weights), str(checkpoint.path)
        )
        try:
            self._torch_device = torch.device(device)
        except RuntimeError as error:
            raise ValidationError(f"VideoPose3D.device: {error}") from None
        self.network = checkpoint.model().to(self._torch_device)

    @property
    def model(self) -> TemporalModel:
        return self.network

    def describe(self) -> dict[str, Any]:
        """What was loaded: the file, its layout, the architecture and the training record it carries."""
        return {
            "weights": str(self.weights),
            "file": str(self.checkpoint.path),
            "checkpoint_layout": self.checkpoint.layout,
            "input_layout": self._input_layout.name,
            "architecture": self.checkpoint.config.model_dump(mode="json"),
            "receptive_field": self._receptive_field,
            "trained_fps": list(self._trained_fps) if self._trained_fps is not None else None,
            "skipped": list(self.checkpoint.skipped),
            "hipkin": self.checkpoint.hipkin,
        }

    @torch.inference_mode()
    def _network(self, batch: np.ndarray) -> np.ndarray:
        tensor = torch.from_numpy(batch).to(self._torch_device)
        return self.network(tensor).double().cpu().numpy()


__all__ = ["VideoPose3D", "load_lifter_checkpoint"]
