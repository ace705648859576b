"""What every VideoPose3D stage does around its network (torch or ONNX): :class:`TemporalLifter`.

``lift(keypoints)``:

1. refuses keypoints not in the checkpoint's ``input_layout`` (the host remaps by joint name first,
   :func:`hipkin_core.remap.to_layout`);
2. fills missing keypoints (NaN) by linear interpolation over time, held at the ends, as upstream's
   custom-data preparation does; a joint never seen in the sequence takes its mirror joint's track (with
   a :class:`LiftingWarning`), and a sequence with no keypoint at all comes back NaN;
3. normalises pixels with the image size the keypoints carry (``x / w · 2 − [1, h / w]``);
4. pads the ends by repeating the first and last frames (``receptive_field // 2`` each side; all of it
   before the sequence for a causal model), so output length = input length, a sequence shorter than
   the receptive field included;
5. with ``flip`` (default, upstream's test-time augmentation) also lifts the mirrored keypoints
   (x → −x, left/right swapped), mirrors that result back and averages the two;
6. returns ``h36m17`` poses, camera frame, metres, root-relative (the pelvis exactly 0: the network's
   own root output, ≈ 0 by training, is subtracted).

A checkpoint that records the frame rates it was trained at (``trained_fps``: in the file hipkin wrote,
or in the catalogue) warns (:class:`FrameRateWarning`) when the keypoints' rate — from their time
stamps — lies more than 2 % outside that range.

``scores`` of the output say how much of each frame was seen: the mean input score over the input
joints, counting filled-in joints as 0 — so frames that were missing altogether score 0. With
``missing="nan"`` those frames come back NaN instead of interpolated.
"""

from __future__ import annotations

import warnings
from abc import abstractmethod
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from hipkin_core.containers import Keypoints2D, Keypoints3D
from hipkin_core.errors import LayoutMismatchError, ValidationError
from hipkin_core.layouts import H36M17, KeypointLayout, get_layout
from hipkin_core.stages import Lifter
from hipkin_core.weights import Weights
from hipkin_plugins.lifters.resolve import default_weights, weights_label
from hipkin_plugins.lifters.sequence import (
    edge_pad,
    fill_missing,
    flip_keypoints,
    flip_poses,
    normalize_screen,
    windows,
)

MissingPolicy = Literal["interpolate", "nan"]
MISSING_POLICIES: tuple[str, ...] = ("interpolate", "nan")
#: Output frames per network call: bounds memory on long videos (1024 channels × 4096 frames ≈ 17 MB a layer).
DEFAULT_CHUNK_FRAMES = 4096


#: Relative slack around a checkpoint's trained frame rates (time stamps rounded to the millisecond).
FPS_TOLERANCE = 0.02


class LiftingWarning(UserWarning):
    """The lifter had to guess (a joint never seen in the whole sequence, or no keypoints at all)."""


class FrameRateWarning(UserWarning):
    """The keypoints' frame rate is outside the rates the checkpoint was trained at: a temporal model reads
    motion per frame, so its poses may be less accurate."""


def trained_rate_range(value: object, where: str) -> tuple[float, float] | None:
    """(lowest, highest) of a recorded ``trained_fps`` list of rates in Hz; None when nothing is recorded."""
    if value is None:
        return None
    try:
        rates = [float(rate) for rate in value]  # type: ignore[attr-defined]
    except (TypeError, ValueError):
        rates = []
    if not rates or not all(np.isfinite(rate) and rate > 0 for rate in rates):
        raise ValidationError(f"{where}: trained_fps: expected a list of positive rates in Hz, found {value!r}")
    return min(rates), max(rates)


def sampled_rate(keypoints: Keypoints2D) -> float:
    """The rate the frames were taken at: frames − 1 over the time they span (robust to time stamps rounded
    to the millisecond), or the nominal ``fps`` for fewer than two frames."""
    span = float(keypoints.times[-1] - keypoints.times[0]) if len(keypoints) > 1 else 0.0
    return (len(keypoints) - 1) / span if span > 0 else float(keypoints.fps)


def check_choice(owner: str, name: str, value: object, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValidationError(f"{owner}.{name}: expected one of {', '.join(map(repr, allowed))}, found {value!r}")


def check_positive_int(owner: str, name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValidationError(f"{owner}.{name}: expected a positive whole number, found {value!r}")
    return value


class TemporalLifter(Lifter):
    """A VideoPose3D-style lifter: subclasses set ``_input_layout``, ``_receptive_field``, ``_padding``,
    ``_features_in`` once their network is loaded, and implement :meth:`_network`."""

    output_layouts: ClassVar[tuple[KeypointLayout | str, ...]] = (H36M17,)
    flip: bool
    missing: MissingPolicy
    chunk_frames: int
    input_layout_name: str | None
    _input_layout: KeypointLayout
    _receptive_field: int
    _padding: tuple[int, int]
    _features_in: int
    _trained_fps: tuple[float, float] | None = None

    def get_params(self) -> dict[str, Any]:
        """The constructor's parameters as given (the ``input_layout`` parameter is kept apart, as
        ``input_layout_name``, from the Lifter's ``input_layout`` property)."""
        return {
            name: self.input_layout_name if name == "input_layout" else getattr(self, name)
            for name in self.param_names()
        }

    def _store_options(
        self,
        owner: str,
        weights: str | Path | Weights | None,
        input_layout: str | None,
        flip: bool,
        missing: MissingPolicy,
        chunk_frames: int,
    ) -> None:
        """Store and check the parameters every VideoPose3D stage takes (``weights=None``: the default
        checkpoint, recorded by name)."""
        self.weights = weights_label(default_weights() if weights is None else weights)
        self.input_layout_name = input_layout
        self.flip = flip
        self.missing = missing
        self.chunk_frames = chunk_frames
        if not isinstance(flip, bool):
            raise ValidationError(f"{owner}.flip: expected True or False, found {flip!r}")
        check_choice(owner, "missing", missing, MISSING_POLICIES)
        check_positive_int(owner, "chunk_frames", chunk_frames)

    @property
    def input_layout(self) -> KeypointLayout:
        return self._input_layout

    @property
    def output_layout(self) -> KeypointLayout:
        return H36M17

    @property
    def receptive_field(self) -> int:
        """Frames of 2D keypoints each pose depends on."""
        return self._receptive_field

    @property
    def trained_fps(self) -> tuple[float, float] | None:
        """The lowest and highest frame rate the checkpoint was trained at, where its file or the catalogue
        records them (None: unknown, no check)."""
        return self._trained_fps

    @abstractmethod
    def _network(self, batch: np.ndarray) -> np.ndarray:
        """(B, T, J_in, F) float32 normalised keypoints → (B, T − receptive_field + 1, 17, 3) metres."""

    # ------------------------------------------------------------------------------------------ lift

    def lift(self, keypoints: Keypoints2D) -> Keypoints3D:
        layout = self._input_layout
        owner = type(self).__name__
        if not isinstance(keypoints, Keypoints2D):
            raise ValidationError(f"{owner}.lift: expected Keypoints2D, found {type(keypoints).__name__}")
        if keypoints.layout.joints != layout.joints:
            lacking = [j for j in layout.joints if not keypoints.layout.has(j)]
            detail = f"it lacks {', '.join(lacking)}" if lacking else "its joints are in another order"
            raise LayoutMismatchError(
                f"{owner}.lift: expected keypoints in layout {layout.name!r} (the checkpoint's input layout), found "
                f"{keypoints.layout.name!r}: {detail}; remap them by joint name first (hipkin_core.remap.to_layout)"
            )
        frames = len(keypoints)
        out_joints = self.output_layout.num_joints
        if frames == 0:
            return self._result(keypoints, np.zeros((0, out_joints, 3)), np.zeros((0, out_joints)))
        self._warn_off_rate(keypoints, owner)
        filled, was_missing = fill_missing(keypoints.xy)
        seen_score = np.where(was_missing, 0.0, keypoints.scores)
        filled = self._stand_in_for_unseen(filled, layout, owner)
        if filled is None:
            return self._result(keypoints, np.full((frames, out_joints, 3), np.nan), np.zeros((frames, out_joints)))
        features = normalize_screen(filled, keypoints.image_size)
        if self._features_in == 3:
            features = np.concatenate([features, seen_score[..., None]], axis=-1)
        elif self._features_in != 2:
            raise ValidationError(f"{owner}: the network takes {self._features_in} features per joint; expected 2 or 3")
        poses = self._lift_normalised(features)
        poses = poses - poses[:, self.output_layout.index("pelvis")][:, None]
        frame_score = seen_score.mean(axis=1)
        if self.missing == "nan":
            poses[was_missing.all(axis=1)] = np.nan
        return self._result(keypoints, poses, np.repeat(frame_score[:, None], out_joints, axis=1))

    def _warn_off_rate(self, keypoints: Keypoints2D, owner: str) -> None:
        if self._trained_fps is None:
            return
        low, high = self._trained_fps
        rate = sampled_rate(keypoints)
        if low * (1 - FPS_TOLERANCE) <= rate <= high * (1 + FPS_TOLERANCE):
            return
        trained = f"{low:g} fps" if low == high else f"{low:g}–{high:g} fps"
        warnings.warn(
            f"{owner}.lift: the keypoints are at {rate:.3g} fps (their time stamps; nominal {keypoints.fps:g} fps), "
            f"outside the {trained} the checkpoint {self.weights} was trained at; it reads motion per frame, so "
            "its poses may be less accurate (resample the keypoints to a trained rate)",
            FrameRateWarning,
            stacklevel=3,
        )

    def _stand_in_for_unseen(self, filled: np.ndarray, layout: KeypointLayout, owner: str) -> np.ndarray | None:
        unseen = np.isnan(filled).any(axis=-1).all(axis=0)
        if not unseen.any():
            return filled
        if unseen.all():
            warnings.warn(f"{owner}.lift: no keypoint in any frame; every pose is NaN", LiftingWarning, stacklevel=3)
            return None
        mirror = layout.flip_permutation()
        names = []
        for k in np.flatnonzero(unseen):
            source = mirror[k] if not unseen[mirror[k]] else int(np.flatnonzero(~unseen)[0])
            filled[:, k] = filled[:, source]
            names.append(f"{layout.joints[k]} (from {layout.joints[source]})")
        warnings.warn(
            f"{owner}.lift: joints never seen in the sequence were stood in for: {', '.join(names)}",
            LiftingWarning,
            stacklevel=3,
        )
        return filled

    def _lift_normalised(self, features: np.ndarray) -> np.ndarray:
        """(T, J, F) normalised keypoints → (T, 17, 3), flip-averaged when asked."""
        batch = features[None]
        if self.flip:
            batch = np.concatenate([batch, flip_keypoints(features, self._input_layout)[None]])
        before, after = self._padding
        padded = edge_pad(batch.transpose(1, 0, 2, 3), before, after).transpose(1, 0, 2, 3).astype(np.float32)
        frames = features.shape[0]
        context = self._receptive_field - 1
        out = np.empty((batch.shape[0], frames, self.output_layout.num_joints, 3))
        for start, stop in windows(frames, self.chunk_frames):
            out[:, start:stop] = self._network(np.ascontiguousarray(padded[:, start : stop + context]))
        if not self.flip:
            return out[0]
        return 0.5 * (out[0] + flip_poses(out[1], self.output_layout))

    def _result(self, keypoints: Keypoints2D, poses: np.ndarray, scores: np.ndarray) -> Keypoints3D:
        return Keypoints3D(
            poses,
            self.output_layout,
            fps=keypoints.fps,
            units="m",
            frame="camera",
            root_relative=True,
            times=keypoints.times,
            scores=np.clip(scores, 0.0, 1.0),
        )


def declared_layout(value: str | KeypointLayout, owner: str) -> KeypointLayout:
    try:
        return get_layout(value)
    except Exception as error:  # noqa: BLE001 - re-raised with the parameter named
        raise ValidationError(f"{owner}.input_layout: {error}") from None


__all__ = [
    "DEFAULT_CHUNK_FRAMES",
    "FPS_TOLERANCE",
    "FrameRateWarning",
    "LiftingWarning",
    "MISSING_POLICIES",
    "TemporalLifter",
    "check_choice",
    "check_positive_int",
    "declared_layout",
    "sampled_rate",
    "trained_rate_range",
]
