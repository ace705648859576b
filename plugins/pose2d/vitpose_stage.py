"""What the torch and the ONNX ViTPose stages share (no torch here): parameters, weights resolution, the
crops of a batch, the flip test, decoding and the (N, 17, 3) answer in frame pixels.

Each box becomes one 256x192 input (:mod:`.vitpose_preprocess`); the inputs of all boxes of all images
of a call go through the network ``batch`` at a time (with the flip test, each call holds the crops and
their mirror images, so ``2 x batch`` inputs). Heatmaps are decoded as mmpose 1.x does
(:mod:`.vitpose_decode`) and mapped back to the frame. Three deliberate differences from mmpose's
output, all at the edges:

- a Newton (DARK) step longer than ``max_dark_step`` (default one heatmap pixel) is not taken — the
  argmax is then no smooth peak's top (a maximum on the border, a flat or noisy map), where the
  expansion means nothing — and a step across the heatmap's edge stops there, so a keypoint never lies
  outside its crop (``max_dark_step=None``: mmpose's decoding exactly, neither rule applied);
- scores (the heatmap maxima) are clipped to [0, 1];
- a box that is not finite, is under one pixel wide or high, or lies wholly outside the frame gives NaN
  keypoints with score 0 (mmpose would run the network on a black crop). A box partly outside the frame
  is used as is: the crop is black beyond the frame's edge, as mmpose's ``warpAffine`` leaves it.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import ClassVar, TypeVar

import numpy as np

from hipkin_core.errors import ValidationError
from hipkin_core.layouts import COCO17
from hipkin_core.stages import Pose2D, missing_keypoints
from hipkin_core.weights import MissingWeightsError, Weights, resolve
from hipkin_plugins.pose2d import vitpose_decode, vitpose_preprocess
from hipkin_plugins.pose2d.vitpose_arch import SIZES, VitPoseArchitecture

#: ``weights=RANDOM``: reproducible random weights (``seed``) — for benchmarks and tests; the keypoints
#: they give mean nothing.
RANDOM = "random"
#: Longest DARK step taken by default (heatmap pixels); see the module's notes.
MAX_STEP = 1.0


def default_weights(size: str) -> str:
    return f"vitpose-{size}-mmpose"


def resolve_weights(spec: str | Path | Weights, size: str, owner: str) -> Path:
    """The local file of a registered weights name, a :class:`Weights` or a path; a missing file is a
    :class:`MissingWeightsError` that says how to get ViTPose-``size`` weights."""
    from hipkin_core.plugins import get_registry

    if not isinstance(spec, (str, Path, Weights)):
        raise ValidationError(f"{owner}.weights: expected a weights name, a file path or {RANDOM!r}, found {spec!r}")
    try:
        return resolve(spec, get_registry().weights).resolve()
    except MissingWeightsError as error:
        raise MissingWeightsError(
            f"{owner}: {error}. ViTPose-{size} weights: `hipkin models download {default_weights(size)}` (mmpose "
            f"1.x), or `hipkin models import vitpose-{size}-original FILE` for the ViTPose repository's file "
            f"(`hipkin models list` shows both); weights={RANDOM!r} runs meaningless random weights"
        ) from None


def _flag(owner: str, name: str, value: object) -> bool:
    if not isinstance(value, bool):
        raise ValidationError(f"{owner}.{name}: expected True or False, found {value!r}")
    return value


def _integer(owner: str, name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValidationError(f"{owner}.{name}: expected an integer >= {minimum}, found {value!r}")
    return int(value)


def _seen(box: np.ndarray, width: int, height: int) -> bool:
    """A finite box at least a pixel wide and high that overlaps the frame."""
    if not np.isfinite(box).all() or box[2] - box[0] < 1.0 or box[3] - box[1] < 1.0:
        return False
    return bool(box[2] > 0 and box[3] > 0 and box[0] < width and box[1] < height)


class VitPoseStage(Pose2D):
    """COCO-17 keypoints (x, y in frame pixels, score in [0, 1]) of the person in each box, from
    ViTPose. Subclasses set ``size`` and implement :meth:`_forward` (normalised inputs → heatmaps)."""

    output_layout = COCO17
    #: ``small``, ``base``, ``large`` or ``huge``: fixed by each registered class.
    size: ClassVar[str]

    def __getstate__(self) -> dict[str, object]:
        """Copies and pickles leave the loaded model behind (it is loaded again on first use)."""
        return {**self.__dict__, "_model": None}

    @property
    def architecture(self) -> VitPoseArchitecture:
        return VitPoseArchitecture.of_size(self.size)

    @property
    def random_weights(self) -> bool:
        return isinstance(self.weights, str) and self.weights == RANDOM

    def _check_common(self) -> None:
        name = type(self).__name__
        self.flip_test = _flag(name, "flip_test", self.flip_test)
        self.batch = _integer(name, "batch", self.batch, 1)
        self.seed = _integer(name, "seed", self.seed, 0)
        step = self.max_dark_step
        if step is not None and (isinstance(step, bool) or not isinstance(step, (int, float)) or not step > 0):
            raise ValidationError(
                f"{name}.max_dark_step: expected a positive number of heatmap pixels or None (mmpose's decoding), "
                f"found {step!r}"
            )
        if isinstance(self.padding, bool) or not isinstance(self.padding, (int, float)) or not self.padding >= 1.0:
            raise ValidationError(f"{name}.padding: expected a factor >= 1 (mmpose: 1.25), found {self.padding!r}")
        self.padding = float(self.padding)

    def _weights_file(self) -> Path | None:
        """The checkpoint file (None for random weights)."""
        if self.random_weights:
            return None
        spec = default_weights(self.size) if self.weights is None else self.weights
        return resolve_weights(spec, self.size, type(self).__name__)

    @abstractmethod
    def _forward(self, inputs: np.ndarray) -> np.ndarray:
        """Heatmaps (N, 17, 64, 48) float32 of normalised inputs (N, 3, 256, 192) float32: one model call."""

    def heatmaps(self, inputs: np.ndarray) -> np.ndarray:
        """Heatmaps of normalised inputs, ``batch`` crops per model call, flip-tested when ``flip_test``."""
        inputs = np.asarray(inputs, dtype=np.float32)
        out = []
        for start in range(0, len(inputs), self.batch):
            chunk = inputs[start : start + self.batch]
            out.append(vitpose_decode.flip_test(self._forward, chunk) if self.flip_test else self._forward(chunk))
        rows, cols = self.architecture.heatmap_size_hw
        return np.concatenate(out) if out else np.zeros((0, COCO17.num_joints, rows, cols), dtype=np.float32)

    def estimate(self, image: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        return self._estimate([image], [boxes], "estimate")[0]

    def estimate_batch(self, images: Sequence[np.ndarray], boxes: Sequence[np.ndarray]) -> list[np.ndarray]:
        """The crops of every box of every image, ``batch`` per model call."""
        return self._estimate(list(images), list(boxes), "estimate_batch")

    def _estimate(self, images: list[np.ndarray], boxes: list[np.ndarray], method: str) -> list[np.ndarray]:
        checked, requested = self.checked_inputs(images, boxes, method)
        out = [missing_keypoints(len(found), COCO17.num_joints) for found in requested]
        arch = self.architecture
        jobs = [
            (i, n, vitpose_preprocess.center_scale(box, self.padding, arch.input_size_wh))
            for i, (image, found) in enumerate(zip(checked, requested))
            for n, box in enumerate(found)
            if _seen(box, image.shape[1], image.shape[0])
        ]
        if not jobs:
            return out
        crops = np.stack([vitpose_preprocess.warp(checked[i], crop) for i, _, crop in jobs])
        heatmaps = self.heatmaps(vitpose_preprocess.normalise(crops))
        xy, scores = vitpose_decode.decode(heatmaps, max_step=self.max_dark_step)
        rows, cols = heatmaps.shape[2:]
        if self.max_dark_step is not None:
            xy = np.clip(xy, 0.0, [cols - 1, rows - 1])
        for (i, n, crop), points, score in zip(jobs, xy, scores):
            keypoints = out[i][n]
            keypoints[:, :2] = vitpose_preprocess.crop_to_image(points, crop, (cols, rows))
            lost = ~np.isfinite(keypoints[:, :2]).all(axis=1) | ~np.isfinite(score)
            keypoints[:, 2] = np.where(lost, 0.0, np.clip(np.nan_to_num(score), 0.0, 1.0))
            keypoints[lost, :2] = np.nan
        return out


S = TypeVar("S", bound=VitPoseStage)


def class_name(size: str, suffix: str = "") -> str:
    """``VitPoseSmall``, ``VitPoseBaseOnnx``, …: the registered class of one size and backend."""
    return f"VitPose{size.capitalize()}{suffix}"


def sized_stages(base: type[S], module: str, suffix: str = "") -> tuple[type[S], ...]:
    """One subclass of ``base`` per published size (small, base, large, huge), named by
    :func:`class_name` and living in ``module`` (so they pickle and register as ``module:Name``)."""
    out = []
    for size in SIZES:
        arch = VitPoseArchitecture.of_size(size)
        name = class_name(size, suffix)
        doc = (
            f"{base.__doc__.splitlines()[0] if base.__doc__ else base.__name__} ViTPose-{size[0].upper()}: "
            f"{arch.embed_dim} wide, {arch.depth} layers, {arch.heads} heads."
        )
        out.append(type(name, (base,), {"size": size, "__module__": module, "__qualname__": name, "__doc__": doc}))
    return tuple(out)


__all__ = ["RANDOM", "VitPoseStage", "class_name", "default_weights", "resolve_weights", "sized_stages"]
