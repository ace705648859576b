"""Multi-view labelling: several synchronised, calibrated videos → triangulated 3D keypoints → angle labels.

The chain, per video and then across them::

    each video ─Detector─▶ ─SubjectTracker─▶ ─Pose2D─▶ leg identity      (the single-video path, per view)
    2D keypoints of every view, onto the reference clock ─Triangulator─▶ Keypoints3D (world frame, metres)
    ─AngleExtractor─▶ JointAngles ─Filter─▶ labels (the reference video's clock)

Each video is labelled exactly as :class:`~hipkin_core.labelling.LabellingChain` labels one (same stages,
cache, leg identity, warnings). **Synchronisation**: all videos have the same frame rate; ``offsets_s[v]``
is the time of video ``v``'s clock on the reference (first) video's clock (``reference = t_v +
offset_v``; ``offsets_s[0]`` is 0). Each view's keypoints are interpolated linearly onto the reference
frame times (exactly its own frames where the offset is a whole number of frames; a joint missing in
either neighbouring frame, or a time outside the video or across a gap of more than 1.5 frames, is
missing there, score the lower of the two). Then :class:`~hipkin_core.triangulation.Triangulator`
replaces the lifter. The calibration (:mod:`hipkin_core.camera_calibration`) gives one camera per video,
in the videos' order (or by ``cameras=`` names); a video whose size differs from its camera's is
refused before a frame is decoded.

Why a core class and not a registered stage: triangulation has no model and no weights — it is
geometry, parameterised by the user's calibration file, like the rest of :mod:`hipkin_core.geometry` —
and the registry's stage kinds are the ten of :mod:`hipkin_core.stages`. A different multi-view method
(e.g. a learned one) would be a new stage kind there.
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hipkin_core.camera_calibration import CameraCalibration, CameraRig
from hipkin_core.containers import BoxTrack, Detections, JointAngles, Keypoints2D
from hipkin_core.errors import LayoutMismatchError, ValidationError
from hipkin_core.frame_grid import filter_on_grid, frame_timing
from hipkin_core.label_cache import LabelCache
from hipkin_core.labelling import (
    ChainStage,
    LabellingConfig,
    PerViewChain,
    Progress,
    VideoLabels,
    _connect,
    _expect,
    _version,
    _warn_tracking,
    build_stages,
    view_record,
)
from hipkin_core.leg_identity import LegIdentityConfig, LegIdentityMethod, LegIdentityReport
from hipkin_core.stages import AngleExtractor, Detector, Filter, Pose2D, SubjectTracker
from hipkin_core.triangulation import Triangulation, Triangulator
from hipkin_core.video import Video

MULTIVIEW_ROLES: tuple[str, ...] = ("detector", "tracker", "pose2d", "angles", "filter")
#: Fraction of a frame period within which a view's frame time counts as the reference frame's.
_SAME_FRAME = 1e-6
#: Largest spacing (in frame periods) between two frames that are interpolated across.
_MAX_STEP_FRAMES = 1.5


@dataclass(frozen=True)
class ViewLabels:
    """One view of a multi-view run: its ``camera``, ``source``, ``offset_s``, what the per-video path
    found on the video's own clock (``detections``, ``track``, ``keypoints2d``, ``leg_identity``) and
    the keypoints interpolated onto the reference clock (``on_reference``)."""

    camera: str
    source: str
    offset_s: float
    detections: tuple[Detections, ...]
    track: BoxTrack
    keypoints2d: Keypoints2D
    on_reference: Keypoints2D
    leg_identity: LegIdentityReport | None = None


@dataclass(frozen=True)
class MultiViewLabels(VideoLabels):
    """:class:`~hipkin_core.labelling.VideoLabels` of a multi-view run, on the reference video's clock.

    ``keypoints3d`` are the triangulated keypoints (world frame, metres; ``scores`` = the triangulation's
    confidence, so :func:`~hipkin_core.label_confidence.video_label_confidence` uses it); ``keypoints2d``
    is None (each view's are in ``views``); ``track`` and ``detections`` are the reference view's."""

    views: tuple[ViewLabels, ...] = ()
    triangulation: Triangulation | None = None


def synchronise(keypoints: Keypoints2D, offset_s: float, times: np.ndarray) -> Keypoints2D:
    """``keypoints`` (on their video's clock) interpolated onto the reference ``times``, where the
    reference time of a frame is its own time + ``offset_s`` (see the module docstring)."""
    own = keypoints.times + float(offset_s)
    period = 1.0 / keypoints.fps
    right = np.clip(np.searchsorted(own, times, side="left"), 0, len(own) - 1)
    exact = np.abs(own[right] - times) <= _SAME_FRAME * period
    left = np.clip(right - 1, 0, len(own) - 1)
    span = own[right] - own[left]
    inside = (own[left] <= times) & (times <= own[right]) & (span > 0) & (span <= _MAX_STEP_FRAMES * period)
    with np.errstate(invalid="ignore", divide="ignore"):
        weight = np.where(exact, 1.0, np.where(inside, (times - own[left]) / span, np.nan))
    left = np.where(exact, right, left)
    values = keypoints.values
    a, b = values[left], values[right]
    w = weight[:, None, None]
    xy = (1.0 - w) * a[..., :2] + w * b[..., :2]
    score = np.minimum(a[..., 2], b[..., 2])
    present = (exact | inside)[:, None] & np.isfinite(xy).all(axis=-1)
    out = np.concatenate([np.where(present[..., None], xy, np.nan), np.where(present, score, 0.0)[..., None]], -1)
    return Keypoints2D(out, keypoints.layout, fps=keypoints.fps, image_size=keypoints.image_size, times=times)


class MultiViewLabellingChain(PerViewChain):
    """Detector → tracker → pose2d per video, then triangulation → angles → filter; checked when built.

    Stages are instances or :class:`~hipkin_core.labelling.ChainStage` entries, as for
    :class:`~hipkin_core.labelling.LabellingChain`; the angle extractor must take 3D keypoints in the 2D
    model's layout (``sagittal``, ``paper-3d`` with ``coco17``). ``triangulator`` default:
    ``Triangulator()``."""

    def __init__(
        self,
        *,
        detector: Detector | ChainStage,
        tracker: SubjectTracker | ChainStage,
        pose2d: Pose2D | ChainStage,
        angles: AngleExtractor | ChainStage,
        filter: Filter | ChainStage | None = None,  # noqa: A002
        triangulator: Triangulator | None = None,
        batch_size: int = 16,
        registry: Any = None,
        leg_identity: LegIdentityMethod | LegIdentityConfig = "continuity",
    ) -> None:
        given = {"detector": detector, "tracker": tracker, "pose2d": pose2d, "angles": angles, "filter": filter}
        self._setup(given, batch_size, registry, leg_identity, "MultiViewLabellingChain")
        self.triangulator = triangulator if triangulator is not None else Triangulator()
        if not isinstance(self.triangulator, Triangulator):
            raise ValidationError(
                f"MultiViewLabellingChain.triangulator: expected a Triangulator, found {self.triangulator!r}"
            )
        self._check()

    @classmethod
    def from_config(
        cls, config: LabellingConfig, registry: Any = None, *, triangulator: Triangulator | None = None
    ) -> MultiViewLabellingChain:
        """Build the stages by name from ``registry`` (default: the process-wide one). A config with a
        lifter or a pose3d model is refused: the triangulation takes their place."""
        for role in ("lifter", "pose3d"):
            if getattr(config, role) is not None:
                raise ValidationError(
                    f"multi-view labelling triangulates the views' 2D keypoints instead of a {role}: "
                    f"remove the {role} {getattr(config, role).name!r} from the config"
                )
        if registry is None:
            from hipkin_core.plugins import get_registry

            registry = get_registry()
        stages = build_stages(config, registry, MULTIVIEW_ROLES)
        return cls(batch_size=config.batch_size, leg_identity=config.leg_identity, triangulator=triangulator, **stages)

    def _check(self) -> None:
        roles = self.stages
        for required in ("detector", "tracker", "pose2d", "angles"):
            if required not in roles:
                raise ValidationError(f"MultiViewLabellingChain: a {required} stage is required")
        _connect(roles["detector"], roles["detector"].stage.produces, roles["tracker"], roles["tracker"].stage.consumes)
        layout = roles["pose2d"].stage.layout  # type: ignore[attr-defined]
        produced = self.triangulator.produces_for(layout)
        consumes = roles["angles"].stage.consumes
        reason = consumes.mismatch(produced)
        if reason is not None:
            raise LayoutMismatchError(
                f"cannot feed the triangulation (produces {produced}) to the angles {roles['angles'].stage!r} "
                f"(consumes {consumes}): {reason}; multi-view labelling needs a 3D angle extractor"
            )
        if "filter" in roles:
            _connect(roles["angles"], roles["angles"].stage.produces, roles["filter"], roles["filter"].stage.consumes)

    def describe(self) -> list[dict[str, Any]]:
        """The per-view stages, the triangulation, then angles and filter, as in the provenance."""
        records = [self.stages[role].record() for role in ("detector", "tracker", "pose2d")]
        cls = type(self.triangulator)
        records.append(
            {
                "role": "triangulation",
                "stage": "triangulation",
                "class": f"{cls.__module__}:{cls.__qualname__}",
                "params": self.triangulator.get_params(),
            }
        )
        return records + [self.stages[role].record() for role in ("angles", "filter") if role in self.stages]

    def __repr__(self) -> str:
        names = [self.stages[r].name or type(self.stages[r].stage).__name__ for r in ("detector", "tracker", "pose2d")]
        after = [
            self.stages[r].name or type(self.stages[r].stage).__name__ for r in ("angles", "filter") if r in self.stages
        ]
        return " → ".join([*names, "triangulation", *after])

    # ------------------------------------------------------------------ running
    def run(
        self,
        videos: Sequence[Video],
        cameras: CameraRig | Sequence[CameraCalibration],
        *,
        camera_names: Sequence[str] | None = None,
        offsets_s: Sequence[float] | None = None,
        progress: Progress | None = None,
        caches: Sequence[LabelCache | None] | None = None,
    ) -> MultiViewLabels:
        """Label the synchronised ``videos`` seen by ``cameras`` (a rig: its cameras in file order, or
        those of ``camera_names``, one per video; or a sequence of cameras in the videos' order)."""
        chosen = self._cameras(videos, cameras, camera_names)
        offsets = self._offsets(videos, offsets_s)
        caches = list(caches) if caches is not None else [None] * len(videos)
        if len(caches) != len(videos):
            raise ValidationError(f"MultiViewLabellingChain.run: {len(caches)} caches for {len(videos)} videos")
        report = progress or (lambda step, done, total: None)
        found = []
        for video, camera, cache in zip(videos, chosen, caches):
            view_report = _prefixed(report, camera.name)
            found.append(self._view(video, view_report, cache))
        reference_track = found[0][1]
        times = reference_track.times
        views = []
        for video, camera, offset, (detections, track, keypoints2d, legs) in zip(videos, chosen, offsets, found):
            assert keypoints2d is not None  # a pose2d stage is required
            views.append(
                ViewLabels(
                    camera.name,
                    video.source,
                    offset,
                    tuple(detections),
                    track,
                    keypoints2d,
                    synchronise(keypoints2d, offset, times),
                    legs,
                )
            )
        triangulation = self.triangulator.triangulate([view.on_reference for view in views], chosen)
        report("triangulation", len(times), len(times))
        entry = self.stages["angles"]
        unfiltered = entry.stage.extract(triangulation.keypoints)  # type: ignore[attr-defined]
        _expect(
            isinstance(unfiltered, JointAngles) and len(unfiltered) == len(times),
            entry,
            f"one JointAngles row per frame ({len(times)})",
            unfiltered,
        )
        angles = unfiltered
        if "filter" in self.stages:
            timing = frame_timing(unfiltered.times, f"{views[0].source}: reference frame times")
            angles = filter_on_grid(self.stages["filter"].stage.apply, unfiltered, timing)  # type: ignore[attr-defined]
        for video, view in zip(videos, views):
            _warn_tracking(video, view.track, stacklevel=3)
        provenance = {
            "driver": "hipkin_core.multiview",
            "hipkin": _version(),
            "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "reference": {"camera": views[0].camera, "source": views[0].source, "frames": len(times)},
            "views": [
                {"camera": camera.name, "offset_s": offset, **view_record(video, track, legs, cache)}
                for video, camera, offset, cache, (_, track, _, legs) in zip(videos, chosen, offsets, caches, found)
            ],
            "stages": self.describe(),
            "calibration": {
                "source": cameras.source if isinstance(cameras, CameraRig) else "cameras given",
                "cameras": [camera.describe() for camera in chosen],
            },
            "triangulation": triangulation.summary(),
        }
        return MultiViewLabels(
            angles,
            unfiltered,
            reference_track,
            None,
            triangulation.keypoints,
            provenance,
            views[0].detections,
            None,
            views=tuple(views),
            triangulation=triangulation,
        )

    def _cameras(
        self,
        videos: Sequence[Video],
        cameras: CameraRig | Sequence[CameraCalibration],
        names: Sequence[str] | None,
    ) -> tuple[CameraCalibration, ...]:
        if len(videos) < 2:
            raise ValidationError(
                f"multi-view labelling needs two or more videos, found {len(videos)}; label one with LabellingChain"
            )
        if isinstance(cameras, CameraRig):
            chosen = cameras.select(names)
            where = cameras.source
        else:
            chosen = tuple(cameras)
            where = "cameras"
        if len(chosen) != len(videos):
            raise ValidationError(
                f"{where}: {len(chosen)} cameras ({', '.join(c.name for c in chosen)}) for {len(videos)} videos; "
                "expected one camera per video (name them in the videos' order)"
            )
        for video, camera in zip(videos, chosen):
            if tuple(video.image_size) != tuple(camera.image_size):
                raise ValidationError(
                    f"{video.source}: {video.image_size[0]}×{video.image_size[1]} px frames, but camera "
                    f"{camera.name!r} of {where} is calibrated for {camera.image_size[0]}×{camera.image_size[1]} px"
                )
        return chosen

    def _offsets(self, videos: Sequence[Video], offsets_s: Sequence[float] | None) -> list[float]:
        offsets = [0.0] * len(videos) if offsets_s is None else [float(o) for o in offsets_s]
        if len(offsets) != len(videos) or not np.isfinite(offsets).all() or offsets[0] != 0.0:
            raise ValidationError(
                f"offsets_s: expected {len(videos)} finite offsets (s) with the first (the reference video) 0, "
                f"found {list(offsets_s or [])}"
            )
        reference = float(videos[0].fps)
        for video in videos[1:]:
            if abs(float(video.fps) - reference) > 1e-3 * reference:
                raise ValidationError(
                    f"{video.source}: {float(video.fps):g} fps; expected the reference video's {reference:g} fps "
                    f"({videos[0].source}): multi-view labelling needs videos at the same frame rate"
                )
        return offsets


def _prefixed(report: Progress, name: str) -> Callable[[str, int, int | None], None]:
    return lambda step, done, total: report(f"{name}: {step}", done, total)


__all__ = ["MULTIVIEW_ROLES", "MultiViewLabellingChain", "MultiViewLabels", "ViewLabels", "synchronise"]
