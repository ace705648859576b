"""Pose2D ``onnx-pose``: any top-down heatmap or SimCC pose model exported to ONNX, described by a small
TOML file (:mod:`.onnx_pose_config`) — numpy + onnxruntime + cv2 at run time, no torch.

For each box: the padded, aspect-fixed crop (:mod:`.onnx_pose_crop`, mmpose's ``standard`` or ``udp``
warp), normalised as the TOML says, through the network (:mod:`.onnx_pose_model`, which checked the
model's tensors against the TOML when the stage was built), optionally flip-tested, decoded
(:mod:`.onnx_pose_decode`: heatmap argmax with none / quarter / DARK-UDP refinement, or SimCC argmax)
and mapped back to frame pixels. Scores are clipped to [0, 1]; as in the ViTPose stages, a box that is
not finite, under a pixel wide or high, or wholly outside the frame gives NaN keypoints with score 0,
and so does a keypoint whose maximum is <= 0.

``registry.get("pose2d", "onnx-pose", config="rtmpose-m.toml")``; docs/onnx-pose.md.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hipkin_core.errors import ValidationError
from hipkin_core.layouts import BUILTIN_LAYOUTS, KeypointLayout
from hipkin_core.stages import Pose2D, missing_keypoints
from hipkin_core.weights import sha256_file
from hipkin_plugins.pose2d import onnx_pose_crop as crops
from hipkin_plugins.pose2d import onnx_pose_decode as decoding
from hipkin_plugins.pose2d.onnx_pose_config import (
    HeatmapOutput,
    flip_indices,
    model_path,
    read_config,
    resolve_layout,
)
from hipkin_plugins.pose2d.onnx_pose_model import PoseNetwork
from hipkin_plugins.pose2d.vitpose_stage import _integer, _seen


def _known_layouts(name: object) -> Mapping[str, KeypointLayout]:
    """The core's layouts, and the registry's when the name is none of them."""
    if isinstance(name, str) and name in BUILTIN_LAYOUTS:
        return BUILTIN_LAYOUTS
    from hipkin_core.plugins import get_registry

    return get_registry().layouts


class OnnxPose(Pose2D):
    """Keypoints (x, y in frame pixels, score in [0, 1]) of the person in each box, from a top-down ONNX
    pose model described by a TOML file.

    ``config``: the TOML file (or the same document as a mapping; its ``model`` is then relative to the
    working folder). ``model``: another ONNX file to run with that description (relative to the working
    folder). ``flip_test``: None follows the TOML's ``[flip]``; True or False overrides it. ``batch``:
    crops per model call for a model with a dynamic batch (a static one runs its own). ``threads``:
    onnxruntime's intra-op threads (0: its default, every core).
    """

    def __init__(
        self,
        *,
        config: str | os.PathLike[str] | Mapping[str, Any],
        model: str | os.PathLike[str] | None = None,
        flip_test: bool | None = None,
        batch: int = 16,
        threads: int = 0,
    ) -> None:
        self.config = config
        self.model = model
        self.flip_test = flip_test
        name = type(self).__name__
        self.batch = _integer(name, "batch", batch, 1)
        self.threads = _integer(name, "threads", threads, 0)
        if flip_test is not None and not isinstance(flip_test, bool):
            raise ValidationError(f"{name}.flip_test: expected True, False or None (the TOML's), found {flip_test!r}")
        spec, origin, folder = read_config(config)
        self._spec, self._origin = spec, origin
        self._layout = resolve_layout(spec, origin, _known_layouts(spec.layout))
        self._flip = spec.flip.enabled if flip_test is None else flip_test
        self._flip_indices = flip_indices(self._layout, origin) if self._flip else ()
        self._path = model_path(spec, origin, folder, model)
        self._network: PoseNetwork | None = self._open()  # the model's tensors checked now, not on first use

    def __getstate__(self) -> dict[str, object]:
        """Copies and pickles leave the ONNX Runtime session behind (opened again on first use)."""
        return {**self.__dict__, "_network": None}

    @property
    def output_layout(self) -> KeypointLayout:
        return self._layout

    @property
    def onnx_file(self) -> Path:
        """The ONNX model this stage runs."""
        return self._path

    @property
    def content_sha256(self) -> str:
        """A SHA-256 of what this stage computes with: the validated description, the flip test as run
        and the ONNX file's bytes — unlike ``get_params()`` (paths), it changes when either file does."""
        digest = hashlib.sha256(self._spec.model_dump_json(exclude={"model"}).encode())
        digest.update(f"flip={self._flip}".encode())
        digest.update(sha256_file(self._path).encode())
        return digest.hexdigest()

    def _open(self) -> PoseNetwork:
        return PoseNetwork(self._path, self._spec, self._layout.num_joints, self._origin, self.threads)

    def _net(self) -> PoseNetwork:
        if self._network is None:
            self._network = self._open()
        return self._network

    def keypoints(self, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Keypoints (N, K, 2) in input pixels and raw scores (N, K) of normalised inputs (N, 3, H, W)."""
        spec, count = self._spec, len(inputs)
        if not count:
            return np.zeros((0, self._layout.num_joints, 2)), np.zeros((0, self._layout.num_joints))
        feed = np.concatenate([inputs, crops.mirror(inputs)]) if self._flip else inputs
        outputs = self._net().run(feed, self.batch)
        output = spec.output
        if isinstance(output, HeatmapOutput):
            heatmaps = outputs[0]
            if self._flip:
                heatmaps = decoding.merge_heatmap_flip(
                    heatmaps[:count], heatmaps[count:], self._flip_indices, output.flip_shift
                )
            xy, scores = decoding.decode_heatmaps(heatmaps, output)
            size = (heatmaps.shape[3], heatmaps.shape[2])
            return crops.heatmap_to_input(xy, size, spec.input.size, spec.crop.transform), scores
        x, y = outputs
        if self._flip:
            x, y = decoding.merge_simcc_flip((x[:count], y[:count]), (x[count:], y[count:]), self._flip_indices)
        return decoding.decode_simcc((x, y), output)

    def estimate(self, image: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        return self._estimate([image], [boxes], "estimate")[0]

    def estimate_batch(self, images: Sequence[np.ndarray], boxes: Sequence[np.ndarray]) -> list[np.ndarray]:
        """The crops of every box of every image, ``batch`` per model call."""
        return self._estimate(list(images), list(boxes), "estimate_batch")

    def _estimate(self, images: list[np.ndarray], boxes: list[np.ndarray], method: str) -> list[np.ndarray]:
        checked, requested = self.checked_inputs(images, boxes, method)
        joints = self._layout.num_joints
        out = [missing_keypoints(len(found), joints) for found in requested]
        spec = self._spec
        transform = spec.crop.transform
        jobs = [
            (i, n, crops.crop_of(box, spec.crop, spec.input.size))
            for i, (image, found) in enumerate(zip(checked, requested))
            for n, box in enumerate(found)
            if _seen(box, image.shape[1], image.shape[0])
        ]
        if not jobs:
            return out
        inputs = crops.normalise(np.stack([crops.warp(checked[i], crop, transform) for i, _, crop in jobs]), spec.input)
        xy, scores = self.keypoints(inputs)
        for (i, n, crop), points, score in zip(jobs, xy, scores):
            keypoints = out[i][n]
            keypoints[:, :2] = crops.to_frame(points, crop, transform)
            lost = ~np.isfinite(keypoints[:, :2]).all(axis=1) | ~np.isfinite(score)
            keypoints[:, 2] = np.where(lost, 0.0, np.clip(np.nan_to_num(score), 0.0, 1.0))
            keypoints[lost, :2] = np.nan
        return out


__all__ = ["OnnxPose"]
