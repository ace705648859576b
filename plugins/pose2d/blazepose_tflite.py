"""Pose2D ``blazepose-lite`` / ``blazepose-full`` / ``blazepose-heavy``: Google's BlazePose GHUM landmark
models (the ``.tflite`` files MediaPipe runs) on the tracker's boxes, run by the LiteRT interpreter
(``ai-edge-litert``: numpy only, no MediaPipe, no TensorFlow, no torch), COCO-17 keypoints out.

Per box (:mod:`.blazepose_roi`): an upright square region on the box, the landmark network, then
``refine`` more passes on the region MediaPipe itself would take from the network's own alignment
landmarks (hips' centre and body circle, turned upright) — what MediaPipe's tracking does between
frames, done here within the frame so that every frame stands alone (order-free, cacheable). Landmarks
are refined from their heatmaps as MediaPipe does and mapped back to frame pixels.

Scores: BlazePose gives two per landmark (sigmoids): *presence*, how likely the landmark is inside the
region, and *visibility*, how likely it is also not hidden. It still places a hidden landmark (its
training labels include occluded joints), so ``score="blend"`` (default) keeps such a landmark at
about half the confidence of a visible one: ``presence × (1 + visibility) / 2`` — a leg hidden behind
the other then stays above the angle extractors' score thresholds and below the near leg (so the far
side of a single view is still told apart, :mod:`hipkin_core.label_confidence`). ``"visibility"`` or
``"presence"`` use one of the two alone (visibility drops a hidden leg under the usual 0.3 threshold).
A pose whose presence flag is under ``min_presence`` gives missing keypoints (NaN, score 0), as does a
box that is not finite, under a pixel, or wholly outside the frame.

The weights are files of the registry (``blazepose-heavy`` etc.; ``hipkin models list``; a missing one
says how to get it, e.g. ``hipkin models download blazepose-heavy --from npm``); the ``weights``
parameter takes a registered name or a path.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from hipkin_core.errors import PluginLoadError, ValidationError
from hipkin_core.layouts import COCO17
from hipkin_core.stages import Pose2D, missing_keypoints
from hipkin_core.weights import Weights, resolve, sha256_file
from hipkin_plugins.pose2d import blazepose_roi as roi
from hipkin_plugins.pose2d.vitpose_stage import _seen

#: BlazePose's 33 landmarks → COCO-17, by joint name (nose, eyes, ears, shoulders, elbows, wrists, hips,
#: knees, ankles; BlazePose's inner/outer eye corners, mouth, hands and feet have no COCO joint).
COCO_FROM_BLAZEPOSE = (0, 2, 5, 7, 8, 11, 12, 13, 14, 15, 16, 23, 24, 25, 26, 27, 28)
SCORES = ("blend", "visibility", "presence")
INSTALL = "pip install 'hipkin[blazepose]' (the LiteRT interpreter, ai-edge-litert)"


def _interpreter_class() -> Any:
    try:
        from ai_edge_litert.interpreter import Interpreter
    except ImportError as error:
        raise PluginLoadError(f"the BlazePose stages need the LiteRT interpreter ({error}); {INSTALL}") from None
    return Interpreter


class LandmarkNetwork:
    """One ``.tflite`` BlazePose GHUM landmark model, checked to have its published tensors."""

    def __init__(self, path: Path, threads: int) -> None:
        self.path = path
        try:
            interpreter = _interpreter_class()(model_path=str(path), num_threads=threads or None)
            interpreter.allocate_tensors()
        except (ValueError, RuntimeError) as error:
            raise ValidationError(f"{path}: not a TFLite model LiteRT can open ({error})") from None
        inputs, outputs = interpreter.get_input_details(), interpreter.get_output_details()
        shapes = sorted(tuple(int(n) for n in d["shape"]) for d in outputs)
        expected = sorted([(1, 195), (1, 1), (1, 256, 256, 1), (1, 64, 64, 39), (1, 117)])
        if len(inputs) != 1 or tuple(inputs[0]["shape"]) != (1, 256, 256, 3) or shapes != expected:
            raise ValidationError(
                f"{path}: expected a BlazePose GHUM landmark model (input 1x256x256x3; outputs {expected}), found "
                f"input {[tuple(d['shape']) for d in inputs]} and outputs {shapes}"
            )
        self._interpreter = interpreter
        self._input = inputs[0]["index"]
        by_shape = {tuple(int(n) for n in d["shape"]): d["index"] for d in outputs}
        self._landmarks, self._flag, self._heatmaps = by_shape[(1, 195)], by_shape[(1, 1)], by_shape[(1, 64, 64, 39)]

    def run(self, crop: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """(39, 5) raw landmarks in input pixels, the pose flag, (64, 64, 39) heatmap logits of one input."""
        interpreter = self._interpreter
        interpreter.set_tensor(self._input, crop[None])
        interpreter.invoke()
        landmarks = interpreter.get_tensor(self._landmarks).reshape(roi.NUM_OUTPUT_LANDMARKS, 5).astype(np.float64)
        flag = float(interpreter.get_tensor(self._flag).reshape(()))
        return landmarks, flag, interpreter.get_tensor(self._heatmaps)[0]


class BlazePoseLandmarks(Pose2D):
    """COCO-17 keypoints (x, y in frame pixels, score in [0, 1]) of the person in each box, from a BlazePose
    GHUM landmark model. Subclasses set ``variant`` (``lite``, ``full``, ``heavy``).

    ``weights``: a registered name or a ``.tflite`` path (default: ``blazepose-<variant>``). ``box_scale``:
    the first region's side over the box's longer side. ``refine``: passes on the network's own region
    after the first (0: the box's region only); a pass whose region leaves the box (its centre outside, or
    its side under half or over twice the first) is not taken. ``score``: ``blend``, ``visibility`` or
    ``presence``. ``min_presence``: the pose flag under which a box gives no keypoints.
    ``mask_outside_box``: None, or a factor: the network always sees black outside the box grown by it (so
    a person beside the subject is not seen). ``mask_when_off_box``: None, or a factor (default 1.1):
    where fewer than 90 % of the body landmarks fall inside the box grown by it (its sides on the frame's
    border open: a person cut by the frame has joints beyond it), another person may have taken the
    network over: the box is estimated again with the input black outside that grown box, and the answer
    with more landmarks inside is kept (measured on Pose2Sim's demo: benchmarks/RESULTS.md; not needed,
    so not done, when ``mask_outside_box`` masks every input). ``threads``:
    the interpreter's threads (0: its default)."""

    output_layout = COCO17
    variant: ClassVar[str] = ""

    def __init__(
        self,
        *,
        weights: str | Path | None = None,
        box_scale: float = 1.5,
        refine: int = 1,
        score: str = "blend",
        min_presence: float = 0.5,
        mask_outside_box: float | None = None,
        mask_when_off_box: float | None = 1.1,
        threads: int = 1,
    ) -> None:
        name = type(self).__name__
        self.weights = weights
        self.box_scale = _number(name, "box_scale", box_scale, 1.0, 4.0)
        self.refine = _count(name, "refine", refine, 0, 4)
        if score not in SCORES:
            raise ValidationError(f"{name}.score: expected one of {', '.join(SCORES)}, found {score!r}")
        self.score = score
        self.min_presence = _number(name, "min_presence", min_presence, 0.0, 1.0)
        self.mask_outside_box = (
            None if mask_outside_box is None else _number(name, "mask_outside_box", mask_outside_box, 1.0, 4.0)
        )
        self.mask_when_off_box = (
            None if mask_when_off_box is None else _number(name, "mask_when_off_box", mask_when_off_box, 1.0, 4.0)
        )
        self.threads = _count(name, "threads", threads, 0, 256)
        self._path = self._weights_file()
        self._network: LandmarkNetwork | None = self._open()  # the file's tensors checked now

    def __getstate__(self) -> dict[str, object]:
        """Copies and pickles leave the interpreter behind (opened again on first use)."""
        return {**self.__dict__, "_network": None}

    @property
    def default_weights(self) -> str:
        return f"blazepose-{self.variant}"

    @property
    def weights_file(self) -> Path:
        """The ``.tflite`` file this stage runs (recorded in the labels' provenance)."""
        return self._path

    @property
    def content_sha256(self) -> str:
        """A SHA-256 of the settings and the model file's bytes (the keypoint cache's key)."""
        digest = hashlib.sha256(repr(sorted(self.get_params().items())).encode())
        digest.update(sha256_file(self._path).encode())
        return digest.hexdigest()

    def _weights_file(self) -> Path:
        from hipkin_core.plugins import get_registry

        spec: str | Path | Weights = self.default_weights if self.weights is None else self.weights
        if not isinstance(spec, (str, Path, Weights)):
            raise ValidationError(
                f"{type(self).__name__}.weights: expected a weights name or a file path, found {spec!r}"
            )
        return resolve(spec, get_registry().weights).resolve()

    def _open(self) -> LandmarkNetwork:
        return LandmarkNetwork(self._path, self.threads)

    def _net(self) -> LandmarkNetwork:
        if self._network is None:
            self._network = self._open()
        return self._network

    def landmarks(self, image: np.ndarray, box: np.ndarray) -> tuple[np.ndarray, float] | None:
        """(39, 4) landmarks as frame x, y, visibility, presence and the pose flag of the person in one box,
        or None when the box is not in the frame."""
        height, width = image.shape[:2]
        if not _seen(box, width, height):
            return None
        result = self._passes(image, box, self.mask_outside_box)
        grow = self.mask_when_off_box
        if result is None or grow is None or self.mask_outside_box is not None:
            return result
        frame = (width, height)
        inside = roi.share_inside(result[0][: roi.NUM_BODY_LANDMARKS, :2], box, grow, frame)
        if inside >= roi.MIN_SHARE_INSIDE:
            return result
        masked = self._passes(image, box, grow)  # another person may have taken the network over
        if masked is not None:
            if roi.share_inside(masked[0][: roi.NUM_BODY_LANDMARKS, :2], box, grow, frame) > inside:
                return masked
        return result

    def _passes(self, image: np.ndarray, box: np.ndarray, mask: float | None) -> tuple[np.ndarray, float] | None:
        """The box's region, then up to ``refine`` passes on the network's own; ``mask``: None, or the input
        black outside the box grown by it."""
        first = roi.region_of_box(box, self.box_scale)
        region: roi.Region | None = first
        result = None
        for _ in range(self.refine + 1):
            if region is None:
                break
            crop = roi.warp(image, region)
            if mask is not None:
                crop = roi.mask_outside(crop, region, box, mask)
            raw, flag, heatmaps = self._net().run(crop)
            xy = roi.to_frame(roi.refine_from_heatmaps(raw[:, :2], heatmaps), region)
            result = (np.column_stack([xy, roi.sigmoid(raw[:, 3]), roi.sigmoid(raw[:, 4])]), flag)
            region = roi.region_of_alignment(xy[roi.HIP_CENTRE], xy[roi.BODY_CIRCLE])
            if region is not None and not roi.agrees_with_box(region, first, box):
                break  # the network's own region left the subject's box (another person?): keep this pass
        return result

    def estimate(self, image: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        return self._estimate([image], [boxes], "estimate")[0]

    def estimate_batch(self, images: Sequence[np.ndarray], boxes: Sequence[np.ndarray]) -> list[np.ndarray]:
        return self._estimate(list(images), list(boxes), "estimate_batch")

    def _estimate(self, images: list[np.ndarray], boxes: list[np.ndarray], method: str) -> list[np.ndarray]:
        checked, requested = self.checked_inputs(images, boxes, method)
        out = []
        for image, found in zip(checked, requested):
            keypoints = missing_keypoints(len(found), COCO17.num_joints)
            for n, box in enumerate(found):
                result = self.landmarks(image, box)
                if result is None or not result[1] >= self.min_presence:
                    continue
                points = result[0][list(COCO_FROM_BLAZEPOSE)]
                lost = ~np.isfinite(points[:, :2]).all(axis=1)
                keypoints[n, :, :2] = np.where(lost[:, None], np.nan, points[:, :2])
                keypoints[n, :, 2] = np.where(lost, 0.0, np.clip(np.nan_to_num(self._scores(points)), 0.0, 1.0))
            out.append(keypoints)
        return out

    def _scores(self, points: np.ndarray) -> np.ndarray:
        visibility, presence = points[:, 2], points[:, 3]
        if self.score == "visibility":
            return visibility
        if self.score == "presence":
            return presence
        return presence * (1.0 + visibility) / 2.0


def _number(owner: str, name: str, value: object, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value <= high:
        raise ValidationError(f"{owner}.{name}: expected a number within [{low}, {high}], found {value!r}")
    return float(value)


def _count(owner: str, name: str, value: object, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
        raise ValidationError(f"{owner}.{name}: expected an integer within [{low}, {high}], found {value!r}")
    return int(value)


class BlazePoseLite(BlazePoseLandmarks):
    """BlazePose GHUM lite (2.8 MB)."""

    variant = "lite"


class BlazePoseFull(BlazePoseLandmarks):
    """BlazePose GHUM full (6.4 MB)."""

    variant = "full"


class BlazePoseHeavy(BlazePoseLandmarks):
    """BlazePose GHUM heavy (27.7 MB), the most accurate of the three."""

    variant = "heavy"


__all__ = ["COCO_FROM_BLAZEPOSE", "BlazePoseFull", "BlazePoseHeavy", "BlazePoseLandmarks", "BlazePoseLite"]
