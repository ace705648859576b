"""The hipkin stages: BlazePose's image landmarks as a Pose2D, its world landmarks as a monocular-3D model.

Both run on the crops chosen by the chain's detector and subject tracker: each frame's subject box is
made square (``margin`` × its longer side), cut out and resized to ``crop_size`` pixels
(:mod:`hipkin_blazepose.crops`), and BlazePose runs on that crop (:mod:`hipkin_blazepose.runner`).
Whole frames are never given to BlazePose: it is single-person and, on a frame with two people, picks
one by its own rule (on the Sports2D sample clip, the man on the box rather than the walker).

* ``blazepose`` (:class:`BlazePose2D`): image landmarks in image pixels, score = MediaPipe's
  visibility; every crop on its own (image mode), so the labelling driver's per-frame cache applies.
* ``blazepose-video`` (:class:`BlazePose2DVideo`): the same in MediaPipe's video mode over the track
  (landmarks of one crop give the region in the next, smoothed); ``estimate`` of a single image is
  image mode.
* ``blazepose-3d`` (:class:`BlazePose3D`): world landmarks — metres, origin between the hips
  (``root_relative``), axes of the camera (x right, y down, z away from the camera); ``mode`` image or
  video as above. ``unreliable_legs="drop"``: in frames where BlazePose's own leg labels are
  unreliable (its image legs exchanged by continuity, or merged; :mod:`hipkin_blazepose.legs`) the
  world landmarks below the hips are NaN with score 0, and an :class:`UnreliableLegsWarning` names the
  frames; ``"keep"`` leaves them as BlazePose gave them; ``"auto"`` (default): ``drop`` in image mode,
  ``keep`` in video mode, where MediaPipe's tracking spreads a confusion over more frames than the
  rule flags and dropping made the sample clip's knees worse (README).

A frame where the track is lost, or where BlazePose finds nobody in the crop, is NaN with score 0.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from hipkin_core.containers import BoxTrack, Keypoints2D, Keypoints3D
from hipkin_core.errors import ValidationError
from hipkin_core.stages import MonocularPose3D, Pose2D
from hipkin_core.video import Frame, Video, check_image

from hipkin_blazepose.crops import SquareCrop, cut, square_around
from hipkin_blazepose.layout import BLAZEPOSE33
from hipkin_blazepose.legs import drop_lower_legs, unreliable_legs
from hipkin_blazepose.runner import NUM_LANDMARKS, BlazePoseRunner, Landmarks, model_files

MODES = ("image", "video")
UNRELIABLE_LEGS = ("auto", "drop", "keep")


class UnreliableLegsWarning(UserWarning):
    """``blazepose-3d`` dropped the world legs below the hips in frames where BlazePose's leg labels were
    unreliable (exchanged or merged)."""


class _BlazePoseStage:
    """Parameters, checks and the crop → landmarks step shared by the stages."""

    def _set_params(
        self,
        *,
        margin: float,
        crop_size: int,
        min_detection_confidence: float,
        min_tracking_confidence: float,
        smooth: bool,
    ) -> None:
        owner = type(self).__name__
        if not (isinstance(margin, (int, float)) and np.isfinite(margin) and 1.0 <= margin <= 3.0):
            raise ValidationError(f"{owner}.margin: expected the box's longer side × 1 to 3, found {margin!r}")
        if not (isinstance(crop_size, int) and 64 <= crop_size <= 1024):
            raise ValidationError(f"{owner}.crop_size: expected whole pixels from 64 to 1024, found {crop_size!r}")
        for name, value in (
            ("min_detection_confidence", min_detection_confidence),
            ("min_tracking_confidence", min_tracking_confidence),
        ):
            if not (isinstance(value, (int, float)) and 0.0 <= value <= 1.0):
                raise ValidationError(f"{owner}.{name}: expected a confidence within [0, 1], found {value!r}")
        if not isinstance(smooth, bool):
            raise ValidationError(f"{owner}.smooth: expected true or false, found {smooth!r}")
        self.margin = float(margin)
        self.crop_size = crop_size
        self.min_detection_confidence = float(min_detection_confidence)
        self.min_tracking_confidence = float(min_tracking_confidence)
        self.smooth = smooth
        self._image_runner: BlazePoseRunner | None = None

    @property
    def weights_file(self) -> Path:
        """The landmark model that runs (inside the mediapipe wheel); recorded in labels' provenance."""
        return model_files()[1]

    def _runner(self, video: bool) -> BlazePoseRunner:
        runner = BlazePoseRunner(
            video=video,
            min_detection_confidence=self.min_detection_confidence,
            min_tracking_confidence=self.min_tracking_confidence,
            smooth=self.smooth,
        )
        if not video:
            if self._image_runner is None:
                self._image_runner = runner
            return self._image_runner
        return runner

    def _landmarks(
        self, runner: BlazePoseRunner, image: np.ndarray, box: np.ndarray
    ) -> tuple[SquareCrop, Landmarks] | None:
        crop = square_around(box, self.margin)
        if crop is None:
            return None
        found = runner.run(cut(image, crop, self.crop_size))
        return None if found is None else (crop, found)

    def _track_landmarks(
        self, video: Video, track: BoxTrack, mode: str
    ) -> Iterator[tuple[Frame, tuple[SquareCrop, Landmarks] | None]]:
        """Per found track frame, its landmarks (None: nobody in the crop). Video mode runs one graph
        per unbroken run of found frames (a lost frame restarts it: the crop may jump)."""
        runner = self._runner(mode == "video")
        try:
            for frame in video:
                if frame.index >= len(track):
                    break
                if not track.found[frame.index]:
                    if mode == "video":
                        runner.close()
                    continue
                image = check_image(frame.image, f"{type(self).__name__}.estimate_video")
                yield frame, self._landmarks(runner, image, track.boxes[frame.index])
        finally:
            if mode == "video":
                runner.close()

    def _params(self) -> dict[str, Any]:
        return {
            "margin": self.margin,
            "crop_size": self.crop_size,
            "min_detection_confidence": self.min_detection_confidence,
            "min_tracking_confidence": self.min_tracking_confidence,
            "smooth": self.smooth,
        }


def _no_image_keypoints(frames: int) -> np.ndarray:
    """(frames, 33, 3) image keypoints of nobody: NaN with score 0."""
    out = np.full((frames, NUM_LANDMARKS, 3), np.nan)
    out[..., 2] = 0.0
    return out


def _image_keypoints(found: tuple[SquareCrop, Landmarks] | None) -> np.ndarray:
    """(33, 3) x, y (image pixels), score; NaN with score 0 when nobody was found."""
    out = _no_image_keypoints(1)[0]
    if found is not None:
        crop, landmarks = found
        out[:, :2] = crop.to_image(landmarks.image[:, :2])
        out[:, 2] = landmarks.image[:, 3]
    return out


class BlazePose2D(_BlazePoseStage, Pose2D):
    """BlazePose image landmarks (``blazepose33``, image pixels, score = visibility) on square crops of
    the given boxes, each crop on its own (MediaPipe's image mode). See the module docstring."""

    output_layout = BLAZEPOSE33
    output_layouts = (BLAZEPOSE33,)
    mode: ClassVar[str] = "image"

    def __init__(
        self,
        *,
        margin: float = 1.25,
        crop_size: int = 256,
        min_detection_confidence: float = 0.5,
        min_tracking_confidence: float = 0.5,
        smooth: bool = True,
    ) -> None:
        self._set_params(
            margin=margin,
            crop_size=crop_size,
            min_detection_confidence=min_detection_confidence,
            min_tracking_confidence=min_tracking_confidence,
            smooth=smooth,
        )

    def get_params(self) -> dict[str, Any]:
        return self._params()

    def estimate(self, image: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        images, requested = self.checked_inputs([image], [boxes], "estimate")
        runner = self._runner(False)
        return np.stack([_image_keypoints(self._landmarks(runner, images[0], box)) for box in requested[0]]).reshape(
            -1, NUM_LANDMARKS, 3
        )


class BlazePose2DVideo(BlazePose2D):
    """:class:`BlazePose2D` in MediaPipe's video mode over the track in :meth:`estimate_video` (one graph
    per unbroken run of track frames; ``smooth`` and ``min_tracking_confidence`` apply); ``estimate`` of a
    single image is image mode."""

    mode: ClassVar[str] = "video"

    def estimate_video(self, video: Video, track: BoxTrack, *, batch_size: int = 16) -> Keypoints2D:
        out = _no_image_keypoints(len(track))
        for frame, found in self._track_landmarks(video, track, "video"):
            out[frame.index] = _image_keypoints(found)
        return Keypoints2D(out, BLAZEPOSE33, fps=video.fps, image_size=track.image_size, times=track.times)


class BlazePose3D(_BlazePoseStage, MonocularPose3D):
    """BlazePose world landmarks (``blazepose33``; metres, hip-centred, camera axes) of the tracked
    subject from square crops of its boxes; ``mode`` ``image`` (each crop on its own) or ``video``
    (MediaPipe's tracking over the track). Scores are the landmarks' visibility. ``unreliable_legs``:
    ``"drop"`` or ``"keep"`` the world legs where BlazePose's leg labels are unreliable, or ``"auto"``
    (default): drop in image mode, keep in video mode (module docstring)."""

    output_layout = BLAZEPOSE33
    output_layouts = (BLAZEPOSE33,)

    def __init__(
        self,
        *,
        mode: str = "image",
        unreliable_legs: str = "auto",
        margin: float = 1.25,
        crop_size: int = 256,
        min_detection_confidence: float = 0.5,
        min_tracking_confidence: float = 0.5,
        smooth: bool = True,
    ) -> None:
        if mode not in MODES:
            raise ValidationError(f"BlazePose3D.mode: expected one of {', '.join(MODES)}, found {mode!r}")
        if unreliable_legs not in UNRELIABLE_LEGS:
            raise ValidationError(
                f"BlazePose3D.unreliable_legs: expected one of {', '.join(UNRELIABLE_LEGS)}, found {unreliable_legs!r}"
            )
        self.mode = mode
        self.unreliable_legs = unreliable_legs
        self._set_params(
            margin=margin,
            crop_size=crop_size,
            min_detection_confidence=min_detection_confidence,
            min_tracking_confidence=min_tracking_confidence,
            smooth=smooth,
        )

    def get_params(self) -> dict[str, Any]:
        return {"mode": self.mode, "unreliable_legs": self.unreliable_legs, **self._params()}

    @property
    def drops_unreliable_legs(self) -> bool:
        """Whether :meth:`estimate_video` drops the world legs where the leg labels are unreliable:
        ``unreliable_legs`` with ``"auto"`` resolved by ``mode`` (image: drop, video: keep)."""
        if self.unreliable_legs == "auto":
            return self.mode == "image"
        return self.unreliable_legs == "drop"

    def estimate_video(self, video: Video, track: BoxTrack, keypoints2d: Keypoints2D | None = None) -> Keypoints3D:
        positions = np.full((len(track), NUM_LANDMARKS, 3), np.nan)
        scores = np.zeros((len(track), NUM_LANDMARKS))
        # the image landmarks are needed only to find the unreliable frames
        image = _no_image_keypoints(len(track)) if self.drops_unreliable_legs else None
        for frame, found in self._track_landmarks(video, track, self.mode):
            if found is not None:
                positions[frame.index] = found[1].world
                scores[frame.index] = found[1].image[:, 3]
                if image is not None:
                    image[frame.index] = _image_keypoints(found)
        if image is not None:
            legs = unreliable_legs(
                Keypoints2D(image, BLAZEPOSE33, fps=video.fps, image_size=track.image_size, times=track.times)
            )
            if legs.frames.any():
                positions, scores = drop_lower_legs(positions, scores, BLAZEPOSE33, legs.frames)
                warnings.warn(
                    f"{video.source}: blazepose-3d: BlazePose's leg labels were unreliable in "
                    f"{legs.describe(track.times)}; its world landmarks below the hips are dropped there (NaN, "
                    "score 0)",
                    UnreliableLegsWarning,
                    stacklevel=2,
                )
        return Keypoints3D(
            positions,
            BLAZEPOSE33,
            fps=video.fps,
            units="m",
            frame="camera",
            root_relative=True,
            times=track.times,
            scores=scores,
        )


__all__ = ["BlazePose2D", "BlazePose2DVideo", "BlazePose3D", "UnreliableLegsWarning"]
