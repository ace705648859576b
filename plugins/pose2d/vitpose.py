"""Pose2D ``vitpose-small|base|large|huge``: native-torch ViTPose (no mmcv, no timm), COCO-17 keypoints.

The network (:mod:`.vitpose_model`), the crops (:mod:`.vitpose_preprocess`) and the decoding
(:mod:`.vitpose_decode`) follow mmpose 1.x; :mod:`.vitpose_stage` says where the stage's answer differs
at the edges. Checkpoints of both published layouts load (:mod:`.vitpose_checkpoint`); see
``docs/vitpose.md``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hipkin_core.errors import ValidationError
from hipkin_core.weights import Weights
from hipkin_plugins.pose2d.vitpose_stage import MAX_STEP, VitPoseStage, sized_stages


def build_stage_model(size: str, weights_file: Path | None, seed: int, owner: str) -> Any:
    """The torch model of a stage: random weights (``weights_file`` None) or the checkpoint's, whose
    architecture must be ViTPose-``size``."""
    from hipkin_plugins.pose2d import vitpose_checkpoint as checkpoint
    from hipkin_plugins.pose2d.vitpose_model import build_model

    if weights_file is None:
        return build_model(size, seed=seed)
    state = checkpoint.read_checkpoint(weights_file)
    arch = checkpoint.infer_architecture(state, source=str(weights_file))
    if arch.size_name() != size:
        raise ValidationError(
            f"{owner}: {weights_file} holds a ViTPose of width {arch.embed_dim} and depth {arch.depth} "
            f"({arch.size_name() or 'no published size'}); expected ViTPose-{size}"
        )
    return checkpoint.load_weights(build_model(arch, seed=None), state, "auto", str(weights_file))


class VitPoseTorch(VitPoseStage):
    """COCO-17 keypoints of the person in each box, from native-torch ViTPose.

    ``weights``: a registered name (default ``vitpose-<size>-mmpose``; ``vitpose-<size>-original`` once
    imported), a checkpoint path of either layout, or ``"random"`` (reproducible random weights from
    ``seed``, for benchmarks and tests: the keypoints mean nothing). ``flip_test``: average with the
    mirrored crop (mmpose's default; twice the work). ``batch``: crops per model call. ``padding``: crop
    size over box size (mmpose: 1.25). ``max_dark_step``: longest DARK refinement step taken, in heatmap
    pixels (None: mmpose's decoding exactly; see :mod:`.vitpose_stage`). ``device``: ``cpu``, ``cuda:0``, …
    """

    size = "base"

    def __init__(
        self,
        *,
        weights: str | Path | Weights | None = None,
        flip_test: bool = True,
        batch: int = 16,
        padding: float = 1.25,
        max_dark_step: float | None = MAX_STEP,
        device: str = "cpu",
        seed: int = 0,
    ) -> None:
        self.weights = weights
        self.flip_test = flip_test
        self.batch = batch
        self.padding = padding
        self.max_dark_step = max_dark_step
        self.device = device
        self.seed = seed
        self._check_common()
        if not isinstance(device, str) or not device:
            raise ValidationError(
                f"{type(self).__name__}.device: expected a device name ('cpu', 'cuda:0'), found {device!r}"
            )
        self._path = self._weights_file()
        self._model: Any = None

    @property
    def weights_file(self) -> Path | None:
        """The checkpoint in use (None with random weights)."""
        return self._path

    @property
    def model(self) -> Any:
        """The torch network (loaded on first use)."""
        if self._model is None:
            self._model = build_stage_model(self.size, self._path, self.seed, type(self).__name__).to(self.device)
        return self._model

    def _forward(self, inputs: np.ndarray) -> np.ndarray:
        from hipkin_plugins.pose2d.vitpose_model import run_heatmaps

        return np.asarray(run_heatmaps(self.model, inputs))


VitPoseSmall, VitPoseBase, VitPoseLarge, VitPoseHuge = sized_stages(VitPoseTorch, __name__)


__all__ = ["VitPoseBase", "VitPoseHuge", "VitPoseLarge", "VitPoseSmall", "VitPoseTorch", "build_stage_model"]
