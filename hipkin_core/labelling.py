"""The video labelling driver: frames with time stamps → joint-angle labels on an IMU clock.

One chain, whatever models fill it (built-in or third-party, chosen by registry name or given as
instances)::

    frames ─Detector─▶ Detections per frame ─SubjectTracker─▶ BoxTrack (the subject)
       ├─Pose2D (batched crops)─▶ Keypoints2D ─leg identity─┬─Lifter (remapped by joint name)─▶ Keypoints3D
       │                                        └──────────────┐
       └─MonocularPose3D (frames [+ 2D keypoints])─▶ Keypoints3D
    keypoints ─AngleExtractor─▶ JointAngles (video clock) ─hidden-leg fill─▶ ─Filter─▶ labels ─▶ onto the IMU clock

A chain without a lifter or monocular-3D model feeds the 2D keypoints to a 2D angle extractor.
The 2D keypoints' left/right leg labels are checked for temporal continuity and exchanged in the
frames where the model swapped the legs (:mod:`hipkin_core.leg_identity`; ``leg_identity="model"``
keeps the model's labels); every exchange is in the provenance (``leg_identity``) and raised as a
:class:`LegSwapWarning`. It runs on the model's keypoints as cached, not inside the cache.
At each crossing of the legs the knee a single view cannot see is re-estimated from a gait prior
where the model's angles show the confusion (:mod:`hipkin_core.far_leg`; ``far_leg``), reported in
the provenance (``far_leg``) and warned.
Frames where the tracker has no box for the subject get no 3D pose (NaN), whatever a temporal lifter
filled in there from the neighbouring frames, so they get no angles, as in the 2D chain.
Dropped frames and a variable frame rate do not stop the filter: it runs on the video's nominal uniform
grid (a skipped whole frame is a gap, an uneven step interpolated) and its output is read back at each
frame's own time stamp (:mod:`hipkin_core.frame_grid`), raised as a :class:`FrameTimingWarning` and
recorded in the provenance (``frame_timing``); the labels keep one row per frame, on the video's clock.
Every link is checked when the chain is built (kinds, layouts, the joints each stage needs, by name),
so a chain that cannot work is refused before a frame is decoded. The video is read twice — once for
detection and tracking, once for pose — so no more than one batch of frames is held in memory.
Labels carry their provenance: which stages (plugin, distribution, version, parameters) made them,
and how the subject was tracked (frames detected, interpolated and missing, suspected identity switches:
``VideoLabels.track_report``). A suspected identity switch is also raised as an
:class:`IdentitySwitchWarning`, so it is never silent.
"""

from __future__ import annotations

import datetime as _dt
import json
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PositiveInt, field_validator, model_validator
from pydantic import ValidationError as PydanticValidationError

from hipkin_core.containers import (
    BoxTrack,
    Detections,
    ImuRecording,
    JointAngles,
    Keypoints2D,
    Keypoints3D,
    Session,
    SessionMetadata,
    TrackReport,
)
from hipkin_core.errors import LayoutMismatchError, ValidationError
from hipkin_core.far_leg import FarLegConfig, FarLegReport, fill_hidden_leg
from hipkin_core.frame_grid import FrameTiming, filter_on_grid, frame_timing
from hipkin_core.label_cache import LabelCache, digest
from hipkin_core.label_confidence import near_side
from hipkin_core.leg_identity import LegIdentityConfig, LegIdentityMethod, LegIdentityReport, correct_leg_identity
from hipkin_core.remap import to_layout
from hipkin_core.resample import align_labels
from hipkin_core.stages import (
    AngleExtractor,
    Detector,
    Filter,
    Lifter,
    MonocularPose3D,
    Port,
    Pose2D,
    Stage,
    StageKind,
    SubjectTracker,
)
from hipkin_core.tomlfile import load_model
from hipkin_core.video import Video

Progress = Callable[[str, int, int | None], None]
"""``progress(step, frames_done, frames_total_or_None)``: called as the driver advances."""

ROLES: tuple[str, ...] = ("detector", "tracker", "pose2d", "lifter", "pose3d", "angles", "filter")
_ROLE_KINDS: dict[str, StageKind] = {
    "detector": StageKind.DETECTOR,
    "tracker": StageKind.TRACKER,
    "pose2d": StageKind.POSE2D,
    "lifter": StageKind.LIFTER,
    "pose3d": StageKind.POSE3D,
    "angles": StageKind.ANGLES,
    "filter": StageKind.FILTER,
}


class StageChoice(BaseModel):
    """A stage by registry name, with the keyword parameters to build it, and optionally a ``fallback``
    choice built instead where this one cannot be built here (its weights are not on the machine, or a
    module it needs is not installed) — ``hipkin label`` says so and records it in the provenance."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(min_length=1)
    params: dict[str, Any] = Field(default_factory=dict)
    fallback: StageChoice | None = None


def _choice(value: Any) -> Any:
    return {"name": value} if isinstance(value, str) else value


class LabellingConfig(BaseModel):
    """Which stages label a video. In TOML::

        detector = "yolov8"                 # a name, or a table with name and params
        [pose2d]
        name = "vitpose-base"
        params = { device = "cpu" }
        [lifter]
        name = "videopose3d"
        [angles]
        name = "sagittal"
        [filter]
        name = "savgol"
        params = { window_s = 0.2 }

    Give ``lifter`` (after ``pose2d``) or ``pose3d`` (frames straight to 3D), or neither for 2D angles.
    ``filter = false`` leaves the angles unfiltered. ``leg_identity = "continuity"`` (default) corrects
    the 2D model's left/right leg swaps by temporal continuity; ``"model"`` keeps its labels.
    ``far_leg`` (on by default; ``far_leg = { enabled = false }`` turns it off) re-estimates the knee
    hidden at each crossing of the legs from a gait prior (:mod:`hipkin_core.far_leg`).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    detector: StageChoice
    tracker: StageChoice = StageChoice(name="iou")
    pose2d: StageChoice | None = None
    lifter: StageChoice | None = None
    pose3d: StageChoice | None = None
    angles: StageChoice = StageChoice(name="sagittal")
    filter: StageChoice | None = StageChoice(name="savgol")
    batch_size: PositiveInt = 16
    leg_identity: LegIdentityMethod = "continuity"
    far_leg: FarLegConfig = FarLegConfig()

    @field_validator("detector", "tracker", "pose2d", "lifter", "pose3d", "angles", mode="before")
    @classmethod
    def _named(cls, value: Any) -> Any:
        return _choice(value)

    @field_validator("filter", mode="before")
    @classmethod
    def _optional_filter(cls, value: Any) -> Any:
        return None if value is False else _choice(value)

    @model_validator(mode="after")
    def _one_way_to_3d(self) -> LabellingConfig:
        if self.lifter is not None and self.pose3d is not None:
            raise ValueError("give either lifter (2D → 3D) or pose3d (frames → 3D), not both")
        if self.lifter is not None and self.pose2d is None:
            raise ValueError("a lifter needs 2D keypoints: add a pose2d stage")
        if self.pose2d is None and self.pose3d is None:
            raise ValueError("give a pose2d stage, a pose3d stage, or both")
        return self

    @classmethod
    def from_toml(cls, path: str | Path, *, table: str | None = None) -> LabellingConfig:
        """Read a config file (the whole file, or its ``[table]``), with errors naming file and field."""
        return load_model(cls, path, what="labelling config file", table=table)


def _pydantic_message(error: PydanticValidationError) -> str:
    parts = []
    for item in error.errors():
        where = ".".join(str(p) for p in item["loc"]) or "config"
        parts.append(f"{where}: {item['msg']} (found {item.get('input')!r})")
    return "; ".join(parts)


@dataclass(frozen=True)
class ChainStage:
    """One stage of a chain, with where it came from."""

    role: str
    stage: Stage
    name: str | None = None
    plugin: str | None = None
    distribution: str | None = None
    version: str | None = None

    def record(self) -> dict[str, Any]:
        """What the stage is (the provenance, and the key of the keypoint cache). A stage whose output depends
        on files its parameters only name (e.g. ``onnx-pose``'s model and TOML) may expose a ``content_sha256``
        of them: it is recorded, so editing such a file in place no longer reuses cached keypoints."""
        cls = type(self.stage)
        record = {
            "role": self.role,
            "stage": self.stage.stage.value,
            "name": self.name,
            "plugin": self.plugin,
            "distribution": self.distribution,
            "version": self.version,
            "class": f"{cls.__module__}:{cls.__qualname__}",
            "params": _jsonable(self.stage.get_params()),
        }
        content = getattr(self.stage, "content_sha256", None)
        if isinstance(content, str):
            record["content_sha256"] = content
        return record


def _jsonable(value: Any) -> Any:
    try:
        return json.loads(json.dumps(value))
    except (TypeError, ValueError):
        if isinstance(value, Mapping):
            return {str(k): _jsonable(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [_jsonable(v) for v in value]
        return repr(value)


def _connect(upstream: ChainStage, produced: Port, downstream: ChainStage, consumes: Port) -> None:
    reason = consumes.mismatch(produced)
    if reason is not None:
        raise LayoutMismatchError(
            f"cannot feed the {upstream.role} {upstream.stage!r} (produces {produced}) to the {downstream.role} "
            f"{downstream.stage!r} (consumes {consumes}): {reason}"
        )


class IdentitySwitchWarning(UserWarning):
    """The tracker suspects the subject's track jumps to another person somewhere in the video."""


class LegSwapWarning(UserWarning):
    """The 2D keypoints' left/right leg labels were exchanged in some frames (leg identity by continuity),
    or both labels lay on one leg (merged legs, reported, not corrected)."""


class HiddenLegWarning(LegSwapWarning):
    """The knee hidden at some crossings of the legs was re-estimated from a gait prior
    (:mod:`hipkin_core.far_leg`); a :class:`LegSwapWarning`, so filters on leg warnings still catch it."""


class FrameTimingWarning(UserWarning):
    """The video's frame steps are not uniform (dropped frames, a variable frame rate): the labels keep
    each frame's own time stamp and the filter runs on the nominal grid (:mod:`hipkin_core.frame_grid`)."""


class ShortVideoWarning(UserWarning):
    """The video has fewer frames than the temporal lifter's receptive field: edge padding fills the rest."""


class SubjectAmbiguityWarning(UserWarning):
    """Another person ranked almost as high as the chosen subject: the labels may be of the wrong person."""


@dataclass(frozen=True)
class VideoLabels:
    """What a labelling run produced, on the video clock, and how.

    ``detections``: every frame's person detections (what the tracker chose from), for overlays and
    re-tracking with other settings without running the detector again. ``keypoints2d`` are after
    the leg-identity correction, whose exchanges ``leg_identity`` lists. ``unfiltered``: the angle
    extractor's output as it came, before the hidden-leg fill (``far_leg``, which lists what it
    changed) and before the filter — the plot's dots; in a multi-view run (no hidden-leg fill)
    before the filter only."""

    angles: JointAngles
    unfiltered: JointAngles
    track: BoxTrack
    keypoints2d: Keypoints2D | None
    keypoints3d: Keypoints3D | None
    provenance: dict[str, Any] = field(default_factory=dict)
    detections: tuple[Detections, ...] = ()
    leg_identity: LegIdentityReport | None = None
    far_leg: FarLegReport | None = None

    @property
    def track_report(self) -> TrackReport:
        """How the subject was tracked: the selection rule, gaps filled or left, relinks, suspected switches."""
        return self.track.report

    def to_session(
        self,
        imu: Session | ImuRecording,
        *,
        metadata: SessionMetadata | None = None,
        offset_s: float = 0.0,
        max_gap_s: float | None = None,
    ) -> Session:
        """A session whose labels are these angles resampled onto ``imu``'s clock (``offset_s`` added to
        the video times first). Metadata says ``label_source="vision"`` and carries the provenance."""
        base = metadata or (imu.metadata if isinstance(imu, Session) else None)
        if base is None:
            raise ValidationError("VideoLabels.to_session: metadata is required when given an ImuRecording")
        provenance = {**self.provenance, "offset_s": float(offset_s)}
        labelled = base.model_copy(
            update={"label_source": "vision", "extra": {**base.extra, "vision_labels": provenance}}
        )
        return align_labels(imu, self.angles, metadata=labelled, offset_s=offset_s, max_gap_s=max_gap_s)


def build_stages(config: LabellingConfig, registry: Any, roles: Sequence[str]) -> dict[str, ChainStage]:
    """The stages ``config`` names for ``roles``, created from ``registry`` with their parameters."""
    stages: dict[str, ChainStage] = {}
    for role in roles:
        choice: StageChoice | None = getattr(config, role)
        if choice is None:
            continue
        spec = registry.spec(_ROLE_KINDS[role], choice.name)
        stages[role] = ChainStage(
            role, spec.create(**choice.params), spec.name, spec.plugin, spec.distribution, spec.version
        )
    return stages


class PerViewChain:
    """What every labelling chain does to each video: detector → tracker → pose2d → leg identity.

    Holds the chain's ``stages`` (role → :class:`ChainStage`), ``batch_size`` and ``leg_identity``; the
    single-video :class:`LabellingChain` and the multi-view chain
    (:class:`~hipkin_core.multiview.MultiViewLabellingChain`) build on it."""

    stages: dict[str, ChainStage]
    batch_size: int
    leg_identity: LegIdentityConfig

    def _setup(
        self,
        given: Mapping[str, Stage | ChainStage | None],
        batch_size: int,
        registry: Any,
        leg_identity: LegIdentityMethod | LegIdentityConfig,
        owner: str,
    ) -> None:
        """Each given stage checked against its role (``owner`` names the chain in errors), the batch
        size and the leg-identity method."""
        self.stages = {}
        for role, value in given.items():
            if value is None:
                continue
            entry = value if isinstance(value, ChainStage) else _identify(role, value, registry)
            expected = _ROLE_KINDS[role]
            if not isinstance(entry.stage, Stage) or entry.stage.stage is not expected:
                raise ValidationError(f"{owner}.{role}: expected a {expected.value} stage, found {entry.stage!r}")
            self.stages[role] = entry
        if batch_size < 1:
            raise ValidationError(f"{owner}.batch_size: expected a positive integer, found {batch_size!r}")
        self.batch_size = int(batch_size)
        try:
            self.leg_identity = (
                leg_identity if isinstance(leg_identity, LegIdentityConfig) else LegIdentityConfig(method=leg_identity)
            )
        except PydanticValidationError as error:
            raise ValidationError(f"{owner}.leg_identity: {_pydantic_message(error)}") from None

    def describe(self) -> list[dict[str, Any]]:
        """The chain's stages in order, as recorded in the labels' provenance."""
        return [self.stages[role].record() for role in ROLES if role in self.stages]

    def __repr__(self) -> str:
        return " → ".join(
            f"{role}:{self.stages[role].name or type(self.stages[role].stage).__name__}"
            for role in ROLES
            if role in self.stages
        )

    def _view(
        self, video: Video, report: Progress, cache: LabelCache | None
    ) -> tuple[list[Detections], BoxTrack, Keypoints2D | None, LegIdentityReport | None]:
        """One video's detections, subject track and (with a pose2d stage) 2D keypoints after the
        leg-identity correction, with its report; ``cache`` is flushed even when a stage fails."""
        total = len(video) if hasattr(video, "__len__") else None  # type: ignore[arg-type]
        if total is None and isinstance(getattr(video, "frame_count", None), int) and video.frame_count > 0:  # type: ignore[attr-defined]
            total = -(-video.frame_count // int(getattr(video, "stride", 1)))  # type: ignore[attr-defined]
        try:
            detections = self._detect(video, report, total, cache)
            if not detections:
                raise ValidationError(f"{video.source}: the video has no frames")
            track = self._track(detections)
            report("tracking", len(detections), len(detections))
            keypoints2d = None
            if "pose2d" in self.stages:
                keypoints2d = self._pose2d(video, track, cache, report)
                report("pose2d", len(track), len(track))
        finally:
            if cache is not None:
                cache.flush()
        legs = None
        if keypoints2d is not None:
            keypoints2d, legs = self._leg_identity(video, keypoints2d)
        return detections, track, keypoints2d, legs

    def _leg_identity(self, video: Video, keypoints: Keypoints2D) -> tuple[Keypoints2D, LegIdentityReport]:
        """The keypoints with the model's leg swaps undone (``self.leg_identity``), each exchange warned."""
        layout = keypoints.layout
        if self.leg_identity.method == "continuity" and not all(
            layout.has(f"{side}_{joint}") for side in ("left", "right") for joint in ("knee", "ankle")
        ):
            reason = f"layout {layout.name!r} has no left/right knees and ankles"
            return keypoints, LegIdentityReport("model", {"skipped": reason})
        corrected, report = correct_leg_identity(keypoints, self.leg_identity)
        if report.swapped:
            what = f"the 2D model's left/right legs were exchanged by continuity in {report.frames_swapped} frames"
            warnings.warn(f"{video.source}: {what} ({_spans(report.swapped)})", LegSwapWarning, stacklevel=3)
        if report.merged:
            what = f"the 2D model put both legs' labels on one leg in {report.frames_merged} frames"
            warnings.warn(
                f"{video.source}: {what} ({_spans(report.merged)}; not corrected): their knee angles are unreliable",
                LegSwapWarning,
                stacklevel=3,
            )
        if report.repaired:
            what = (
                f"the stance leg's knee and foot were re-estimated at {len(report.repaired)} leg crossings "
                f"({report.frames_repaired} frames)"
            )
            warnings.warn(f"{video.source}: {what} ({_spans(report.repaired)})", LegSwapWarning, stacklevel=3)
        return corrected, report

    def _detect(
        self, video: Video, report: Progress, total: int | None, cache: LabelCache | None = None
    ) -> list[Detections]:
        entry = self.stages["detector"]
        detector: Detector = entry.stage  # type: ignore[assignment]
        records = None if cache is None else cache.segment("detections", {**entry.record(), "batch": self.batch_size})
        out: list[Detections | None] = []
        pending: list[tuple[int, np.ndarray, float]] = []

        def flush() -> None:
            if not pending:
                return
            images = [image for _, image, _ in pending]
            found = detector.detect_batch(images, [time for _, _, time in pending])
            _expect(
                isinstance(found, list) and len(found) == len(images),
                entry,
                f"a list of {len(images)} Detections",
                found,
            )
            for (index, image, time), item in zip(pending, found):
                _expect(isinstance(item, Detections), entry, "Detections", item)
                _expect(
                    item.image_size == (image.shape[1], image.shape[0]),
                    entry,
                    f"image_size {(image.shape[1], image.shape[0])}",
                    item.image_size,
                )
                out[index] = item.replace(time=time) if item.time != time else item
                if records is not None:
                    records.put(index, np.concatenate([[time, len(item)], item.boxes.ravel(), item.scores]))
            pending.clear()
            report("detection", len(out), total)

        for frame in video:
            size = (frame.image.shape[1], frame.image.shape[0])
            cached = None if records is None else records.get(len(out))
            if cached is not None and cached[0] == frame.time:
                count = int(cached[1])
                out.append(
                    Detections(cached[2 : 2 + 4 * count].reshape(count, 4), cached[2 + 4 * count :], size, frame.time)
                )
                continue
            pending.append((len(out), frame.image, frame.time))
            out.append(None)
            if len(pending) >= self.batch_size:
                flush()
        flush()
        report("detection", len(out), len(out))
        return [item for item in out if item is not None]

    def _track(self, detections: list[Detections]) -> BoxTrack:
        entry = self.stages["tracker"]
        track = entry.stage.track(detections)  # type: ignore[attr-defined]
        times = np.array([d.time for d in detections])
        _expect(
            isinstance(track, BoxTrack) and len(track) == len(detections),
            entry,
            f"a BoxTrack with one row per frame ({len(detections)})",
            track,
        )
        _expect(np.allclose(track.times, times, rtol=0, atol=1e-9), entry, "the frames' time stamps", "other times")
        return track

    def _pose2d(
        self, video: Video, track: BoxTrack, cache: LabelCache | None = None, report: Progress | None = None
    ) -> Keypoints2D:
        entry = self.stages["pose2d"]
        pose: Pose2D = entry.stage  # type: ignore[assignment]
        if cache is not None and type(pose).estimate_video is Pose2D.estimate_video:
            keypoints = self._pose2d_cached(video, track, cache, report or (lambda step, done, total: None))
        else:  # a stage with its own video loop (e.g. temporal) is run whole
            keypoints = pose.estimate_video(video, track, batch_size=self.batch_size)
        _expect(
            isinstance(keypoints, Keypoints2D) and len(keypoints) == len(track),
            entry,
            f"Keypoints2D with one row per frame ({len(track)})",
            keypoints,
        )
        _expect(
            keypoints.layout == pose.layout,
            entry,
            f"keypoints in its layout {pose.layout.name!r}",
            keypoints.layout.name,
        )
        return keypoints

    def _pose2d_cached(self, video: Video, track: BoxTrack, cache: LabelCache, report: Progress) -> Keypoints2D:
        """:meth:`Pose2D.estimate_video`, frame by frame through ``cache``."""
        entry = self.stages["pose2d"]
        pose: Pose2D = entry.stage  # type: ignore[assignment]
        config = {
            **entry.record(),
            "batch": self.batch_size,
            "tracker": self.stages["tracker"].record(),
            "track": digest(np.concatenate([np.nan_to_num(track.boxes, nan=-1.0), track.found[:, None]], axis=1)),
        }
        records = cache.segment("pose2d", config)
        shape = (pose.layout.num_joints, 3)
        out = np.full((len(track), *shape), np.nan)
        out[..., 2] = 0.0
        pending: list[tuple[int, np.ndarray]] = []

        def flush() -> None:
            if not pending:
                return
            results = pose.estimate_batch([image for _, image in pending], [track.boxes[i : i + 1] for i, _ in pending])
            _expect(len(results) == len(pending), entry, f"a list of {len(pending)} keypoint arrays", results)
            for (index, _), keypoints in zip(pending, results):
                out[index] = np.asarray(keypoints, dtype=float)[0]
                records.put(index, out[index])
            pending.clear()
            report("pose2d", index + 1, len(track))

        for frame in video:
            if frame.index >= len(track):
                break
            if not track.found[frame.index]:
                continue
            cached = records.get(frame.index)
            if cached is not None and cached.size == out[frame.index].size:
                out[frame.index] = cached.reshape(shape)
                continue
            pending.append((frame.index, frame.image))
            if len(pending) >= self.batch_size:
                flush()
        flush()
        return Keypoints2D(out, pose.layout, fps=video.fps, image_size=track.image_size, times=track.times)


class LabellingChain(PerViewChain):
    """Detector → tracker → pose (→ lifter | monocular 3D) → angles → filter, checked when built.

    Stages are instances (or :class:`ChainStage` entries); ``registry`` (default: the process-wide one)
    is only used to name instances in the provenance. :meth:`from_config` builds them by name."""

    far_leg: FarLegConfig

    def __init__(
        self,
        *,
        detector: Detector | ChainStage,
        tracker: SubjectTracker | ChainStage,
        angles: AngleExtractor | ChainStage,
        pose2d: Pose2D | ChainStage | None = None,
        lifter: Lifter | ChainStage | None = None,
        pose3d: MonocularPose3D | ChainStage | None = None,
        filter: Filter | ChainStage | None = None,
        batch_size: int = 16,  # noqa: A002
        registry: Any = None,
        leg_identity: LegIdentityMethod | LegIdentityConfig = "continuity",
        far_leg: Any = None,  # FarLegConfig | None (Any: callers pass the stages as **dict)
    ) -> None:
        given = {
            "detector": detector,
            "tracker": tracker,
            "pose2d": pose2d,
            "lifter": lifter,
            "pose3d": pose3d,
            "angles": angles,
            "filter": filter,
        }
        self._setup(given, batch_size, registry, leg_identity, "LabellingChain")
        if far_leg is not None and not isinstance(far_leg, FarLegConfig):
            raise ValidationError(f"LabellingChain.far_leg: expected a FarLegConfig, found {far_leg!r}")
        self.far_leg = far_leg or FarLegConfig()
        self._check()

    # ------------------------------------------------------------------ building
    @classmethod
    def from_config(cls, config: LabellingConfig, registry: Any = None) -> LabellingChain:
        """Build every stage by name from ``registry`` (default: the process-wide registry)."""
        if registry is None:
            from hipkin_core.plugins import get_registry

            registry = get_registry()
        stages = build_stages(config, registry, ROLES)
        return cls(batch_size=config.batch_size, leg_identity=config.leg_identity, far_leg=config.far_leg, **stages)

    @classmethod
    def from_toml(cls, path: str | Path, registry: Any = None) -> LabellingChain:
        return cls.from_config(LabellingConfig.from_toml(path), registry)

    def _check(self) -> None:
        roles = self.stages
        for required in ("detector", "tracker", "angles"):
            if required not in roles:
                raise ValidationError(f"LabellingChain: a {required} stage is required")
        if "lifter" in roles and "pose3d" in roles:
            raise ValidationError("LabellingChain: give either a lifter or a pose3d stage, not both")
        if "lifter" in roles and "pose2d" not in roles:
            raise ValidationError("LabellingChain: a lifter needs a pose2d stage before it")
        if "pose2d" not in roles and "pose3d" not in roles:
            raise ValidationError("LabellingChain: give a pose2d stage, a pose3d stage, or both")
        _connect(roles["detector"], roles["detector"].stage.produces, roles["tracker"], roles["tracker"].stage.consumes)
        pose3d = roles.get("pose3d")
        if pose3d is not None:
            wanted = pose3d.stage.keypoints_port  # type: ignore[attr-defined]
            if wanted is not None:
                if "pose2d" not in roles:
                    raise ValidationError(
                        f"LabellingChain: the pose3d {pose3d.stage!r} uses 2D keypoints; add a pose2d stage"
                    )
                _connect(roles["pose2d"], roles["pose2d"].stage.produces, pose3d, wanted)
        if "lifter" in roles:
            _connect(roles["pose2d"], roles["pose2d"].stage.produces, roles["lifter"], roles["lifter"].stage.consumes)
        last = roles.get("lifter") or roles.get("pose3d") or roles["pose2d"]
        _connect(last, last.stage.produces, roles["angles"], roles["angles"].stage.consumes)
        if "filter" in roles:
            _connect(roles["angles"], roles["angles"].stage.produces, roles["filter"], roles["filter"].stage.consumes)

    # ------------------------------------------------------------------ running
    def run(self, video: Video, *, progress: Progress | None = None, cache: LabelCache | None = None) -> VideoLabels:
        """Label ``video``: detection and tracking, pose, 3D, angles, filter.

        ``cache``: a :class:`~hipkin_core.label_cache.LabelCache` of this video; frames whose detections or
        2D keypoints it holds are not computed again, and what is computed is appended to it (flushed
        even when a stage fails), so an interrupted run resumes."""
        report = progress or (lambda step, done, total: None)
        detections, track, keypoints2d, legs = self._view(video, report, cache)
        keypoints3d = None
        if "lifter" in self.stages:
            keypoints3d = _subject_only(self._lift(video, keypoints2d), track)
        elif "pose3d" in self.stages:
            keypoints3d = _subject_only(self._pose3d(video, track, keypoints2d), track)
        if keypoints3d is not None:
            report("3d", len(track), len(track))
        extractor = self.stages["angles"].stage
        unfiltered = extractor.extract(keypoints3d if keypoints3d is not None else keypoints2d)  # type: ignore[attr-defined]
        _expect(
            isinstance(unfiltered, JointAngles) and len(unfiltered) == len(track),
            self.stages["angles"],
            f"one JointAngles row per frame ({len(track)})",
            unfiltered,
        )
        angles, far_leg = self._far_leg(video, unfiltered, keypoints2d, keypoints3d)
        timing = frame_timing(angles.times, f"{video.source}: frame times")
        if timing is not None and not timing.uniform:
            warnings.warn(f"{video.source}: {timing.describe()}", FrameTimingWarning, stacklevel=2)
        if "filter" in self.stages:
            angles = self._filter(video, angles, timing)
        _warn_tracking(video, track, stacklevel=3)
        record = view_record(video, track, legs, cache)
        provenance = {
            "driver": "hipkin_core.labelling",
            "hipkin": _version(),
            "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            **{key: record.pop(key) for key in ("video", "subject_found_frames", "tracking")},
            "stages": self.describe(),
            **record,  # leg identity, cache
            **({"far_leg": far_leg.record()} if far_leg is not None else {}),
            **({"frame_timing": timing.record()} if timing is not None else {}),
        }
        return VideoLabels(
            angles, unfiltered, track, keypoints2d, keypoints3d, provenance, tuple(detections), legs, far_leg
        )

    def _far_leg(
        self, video: Video, angles: JointAngles, keypoints2d: Keypoints2D | None, keypoints3d: Keypoints3D | None
    ) -> tuple[JointAngles, FarLegReport | None]:
        """The angles with the knee hidden at each leg crossing re-estimated (``self.far_leg``), the fill warned."""
        if not self.far_leg.enabled:
            return angles, None
        near = near_side(keypoints2d, keypoints3d)[0] if keypoints2d is not None or keypoints3d is not None else None
        filled, report = fill_hidden_leg(angles, near if near is not None and len(near) else None, self.far_leg)
        if report.filled:
            what = (
                f"the knee hidden at {len({span.start_frame for span in report.filled})} of "
                f"{len(report.crossings_s)} leg crossings was re-estimated from a gait prior "
                f"({report.samples_filled} samples; far side {report.far_side or 'unknown'})"
            )
            warnings.warn(
                f"{video.source}: {what} ({_spans(report.filled, about='far_leg')})", HiddenLegWarning, stacklevel=3
            )
        return filled, report

    def _filter(self, video: Video, angles: JointAngles, timing: FrameTiming | None) -> JointAngles:
        """The filter on the nominal frame grid (:mod:`hipkin_core.frame_grid`), read back at the frames'
        times; a filter that still refuses the angles is named with the video."""
        entry = self.stages["filter"]
        try:
            return filter_on_grid(entry.stage.apply, angles, timing)  # type: ignore[attr-defined]
        except ValidationError as error:
            raise ValidationError(
                f"{video.source}: the filter {entry.name or type(entry.stage).__name__} refused the angles: {error}; "
                "label without it (--filter none, or filter = false in a labelling config)"
            ) from None

    def _lift(self, video: Video, keypoints2d: Keypoints2D | None) -> Keypoints3D:
        entry = self.stages["lifter"]
        lifter: Lifter = entry.stage  # type: ignore[assignment]
        assert keypoints2d is not None  # guaranteed by _check
        field = getattr(lifter, "receptive_field", None)  # temporal lifters (VideoPose3D, its ONNX export)
        if isinstance(field, int) and not isinstance(field, bool) and len(keypoints2d) < field:
            warnings.warn(
                f"{video.source}: {len(keypoints2d)} frames, fewer than the lifter's receptive field ({field}); its "
                "edge padding (the first/last 2D keypoints repeated) fills the rest, so 3D poses near the ends are "
                "less sure",
                ShortVideoWarning,
                stacklevel=3,
            )
        lifted = lifter.lift(to_layout(keypoints2d, lifter.input_layout))
        _expect(
            isinstance(lifted, Keypoints3D) and len(lifted) == len(keypoints2d),
            entry,
            f"Keypoints3D with one pose per frame ({len(keypoints2d)})",
            lifted,
        )
        return lifted

    def _pose3d(self, video: Video, track: BoxTrack, keypoints2d: Keypoints2D | None) -> Keypoints3D:
        entry = self.stages["pose3d"]
        model: MonocularPose3D = entry.stage  # type: ignore[assignment]
        given = keypoints2d if model.uses_keypoints2d else None
        poses = model.estimate_video(video, track, given)
        _expect(
            isinstance(poses, Keypoints3D) and len(poses) == len(track),
            entry,
            f"Keypoints3D with one pose per frame ({len(track)})",
            poses,
        )
        return poses


def _subject_only(poses: Keypoints3D, track: BoxTrack) -> Keypoints3D:
    """``poses`` with NaN (score 0) in the frames where the track has no box for the subject.

    A temporal lifter fills such frames from their neighbours (VideoPose3D interpolates missing 2D
    keypoints and holds them at the ends), which would give angles for frames where nobody was seen;
    frames whose box was interpolated across a short gap keep their poses, as the 2D chain keeps them."""
    absent = ~np.asarray(track.found, dtype=bool)
    if not absent.any():
        return poses
    positions = np.array(poses.positions, dtype=float)
    positions[absent] = np.nan
    scores = None if poses.scores is None else np.where(absent[:, None], 0.0, poses.scores)
    return poses.replace(positions=positions, scores=scores)


def _warn_tracking(video: Video, track: BoxTrack, stacklevel: int) -> None:
    """A suspected identity switch or an ambiguous subject, each raised as its warning."""
    for event in track.report.switches:
        warnings.warn(
            f"{video.source}: at {event.time:.3f} s {event.message} (see VideoLabels.track_report)",
            IdentitySwitchWarning,
            stacklevel=stacklevel,
        )
    for event in track.report.ambiguities:
        warnings.warn(f"{video.source}: {event.message}", SubjectAmbiguityWarning, stacklevel=stacklevel)


def view_record(
    video: Video, track: BoxTrack, legs: LegIdentityReport | None, cache: LabelCache | None
) -> dict[str, Any]:
    """One video's part of the provenance: the video, the subject found, tracking, leg identity, cache."""
    record: dict[str, Any] = {
        "video": {
            "source": video.source,
            "fps": float(video.fps),
            "frames": len(track),
            "image_size": list(video.image_size),
            "start_s": float(track.times[0]),
            "stop_s": float(track.times[-1]),
        },
        "subject_found_frames": int(track.found.sum()),
        "tracking": track.summary(),
    }
    if legs is not None:
        record["leg_identity"] = legs.record()
    if cache is not None:
        record["cache"] = {"folder": str(cache.folder), "segments": cache.summary()}
    rotation = getattr(video, "rotation", None)
    if isinstance(rotation, int):
        record["video"]["rotation_deg"] = rotation
    return record


def _spans(runs: Sequence[Any], shown: int = 5, about: str = "leg_identity") -> str:
    """``"1.000–1.167 s, … and 3 more; see provenance leg_identity"`` for runs with start_s/stop_s."""
    text = ", ".join(f"{run.start_s:.3f}–{run.stop_s:.3f} s" for run in runs[:shown])
    more = f" and {len(runs) - shown} more" if len(runs) > shown else ""
    return f"{text}{more}; see provenance {about}"


def _expect(condition: bool, entry: ChainStage, expected: str, found: Any) -> None:
    if not condition:
        shown = f"{type(found).__name__} of length {len(found)}" if hasattr(found, "__len__") else repr(found)
        raise ValidationError(
            f"the {entry.role} {entry.stage!r} ({entry.name or 'not registered'}) returned {shown}; expected {expected}"
        )


def _identify(role: str, stage: Stage, registry: Any = None) -> ChainStage:
    """A ChainStage for an instance, named after the spec of its class in ``registry`` (default: the
    process-wide one) when there is one."""
    if registry is None:
        from hipkin_core.plugins import get_registry

        registry = get_registry()
    path = f"{type(stage).__module__}:{type(stage).__qualname__}"
    try:
        specs = registry.list(stage.stage)
    except Exception:  # noqa: BLE001 - provenance is best effort for unregistered instances
        specs = []
    for spec in specs:
        if spec.factory_path == path:
            return ChainStage(role, stage, spec.name, spec.plugin, spec.distribution, spec.version)
    return ChainStage(role, stage)


def _version() -> str:
    from hipkin_core.version import __version__

    return __version__


__all__ = [
    "ChainStage",
    "PerViewChain",
    "build_stages",
    "view_record",
    "FrameTimingWarning",
    "IdentitySwitchWarning",
    "HiddenLegWarning",
    "LegSwapWarning",
    "ShortVideoWarning",
    "SubjectAmbiguityWarning",
    "LabellingChain",
    "LabellingConfig",
    "Progress",
    "StageChoice",
    "VideoLabels",
]
