"""Validated, frozen data containers that flow between stages.

Each container checks shapes, dtypes, finiteness, units, layouts and time stamps when it is built
and raises :class:`~hipkin_core.errors.ValidationError` naming the container and field. Arrays are
stored as read-only float64 copies, so no stage can change another stage's data in place.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple, TypeVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from hipkin_core.conventions import ANGLE_NAMES, FRAME_CONVENTION, KNOWN_UNITS, default_unit
from hipkin_core.errors import ValidationError
from hipkin_core.layouts import KeypointLayout, get_layout


def _frozen_array(
    owner: str,
    name: str,
    value: Any,
    *,
    ndim: int,
    allow_nan: bool,
    dtype: type = np.float64,
) -> np.ndarray:
    try:
        array: np.ndarray = np.array(value, dtype=dtype, copy=True)
    except (TypeError, ValueError) as exc:
        raise ValidationError(
            f"{owner}.{name}: expected a numeric array, found {type(value).__name__} ({exc})"
        ) from None
    if array.ndim != ndim:
        raise ValidationError(f"{owner}.{name}: expected {ndim}-D array, found shape {array.shape}")
    if dtype is np.float64:
        if np.isinf(array).any():
            raise ValidationError(f"{owner}.{name}: contains infinite values")
        if not allow_nan and np.isnan(array).any():
            first = tuple(int(i) for i in np.argwhere(np.isnan(array))[0])
            raise ValidationError(f"{owner}.{name}: contains NaN (first at index {first}); NaN is not allowed here")
    array.setflags(write=False)
    return array


def _check_times(owner: str, times: np.ndarray, length: int) -> None:
    if times.shape != (length,):
        raise ValidationError(f"{owner}.times: expected shape ({length},) to match the data, found {times.shape}")
    if length > 1:
        steps = np.diff(times)
        if not (steps > 0).all():
            bad = int(np.argmax(steps <= 0))
            raise ValidationError(
                f"{owner}.times: must increase strictly; times[{bad + 1}]={times[bad + 1]!r} "
                f"follows times[{bad}]={times[bad]!r}"
            )


def _check_rate(owner: str, field_name: str, rate: float) -> None:
    if not np.isfinite(rate) or rate <= 0:
        raise ValidationError(f"{owner}.{field_name}: expected a positive rate in Hz, found {rate!r}")


def _check_names(owner: str, field_name: str, names: Sequence[str], width: int) -> tuple[str, ...]:
    names = tuple(names)
    if len(names) != width:
        raise ValidationError(f"{owner}.{field_name}: {len(names)} names for {width} data columns")
    if len(set(names)) != len(names):
        duplicated = sorted({n for n in names if names.count(n) > 1})
        raise ValidationError(f"{owner}.{field_name}: duplicated names {duplicated}")
    return names


def uniform_times(length: int, rate_hz: float, start: float = 0.0) -> np.ndarray:
    """Time stamps in seconds of ``length`` samples taken at ``rate_hz``."""
    return start + np.arange(length, dtype=np.float64) / float(rate_hz)


_C = TypeVar("_C", bound="_Container")


class _Container:
    """Shared helpers: ``replace`` re-validates, ``len`` is the number of samples/frames."""

    times: np.ndarray

    def replace(self: _C, **changes: Any) -> _C:
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]  # every subclass is a dataclass

    def __len__(self) -> int:
        return int(self.times.shape[0])

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0]) if len(self) else 0.0


# --------------------------------------------------------------------------------------------- vision


@dataclass(frozen=True, eq=False)
class Detections(_Container):
    """Person detections of one frame: ``boxes`` (N, 4) as x1, y1, x2, y2 in pixels, ``scores`` (N,)."""

    boxes: np.ndarray
    scores: np.ndarray
    image_size: tuple[int, int]
    time: float = 0.0

    def __post_init__(self) -> None:
        raw_boxes = np.zeros((0, 4)) if np.size(self.boxes) == 0 else self.boxes
        raw_scores = np.zeros(0) if np.size(self.scores) == 0 else self.scores
        boxes = _frozen_array("Detections", "boxes", raw_boxes, ndim=2, allow_nan=False)
        if boxes.shape[1] != 4:
            raise ValidationError(f"Detections.boxes: expected shape (N, 4) as xyxy, found {boxes.shape}")
        scores = _frozen_array("Detections", "scores", raw_scores, ndim=1, allow_nan=False)
        if scores.shape[0] != boxes.shape[0]:
            raise ValidationError(f"Detections.scores: {scores.shape[0]} scores for {boxes.shape[0]} boxes")
        if (boxes[:, 2] < boxes[:, 0]).any() or (boxes[:, 3] < boxes[:, 1]).any():
            raise ValidationError("Detections.boxes: expected x2 >= x1 and y2 >= y1 (xyxy order)")
        _check_image_size("Detections", self.image_size)
        object.__setattr__(self, "boxes", boxes)
        object.__setattr__(self, "scores", scores)
        object.__setattr__(self, "image_size", (int(self.image_size[0]), int(self.image_size[1])))
        object.__setattr__(self, "times", np.array([float(self.time)]))

    def __len__(self) -> int:
        return int(self.boxes.shape[0])


def _check_image_size(owner: str, size: tuple[int, int]) -> None:
    if len(size) != 2 or min(size) <= 0:
        raise ValidationError(f"{owner}.image_size: expected (width, height) in pixels, found {size!r}")


#: The kinds of :class:`TrackEvent` a tracker reports about the subject's track.
TRACK_EVENT_KINDS: tuple[str, ...] = (
    "gap_filled",
    "gap_left",
    "relinked",
    "switch_suspected",
    "subject_ambiguous",
)


class TrackEvent(NamedTuple):
    """Something a tracker noticed about the subject: when (s, video clock), what kind
    (one of :data:`TRACK_EVENT_KINDS`) and a sentence for a person."""

    time: float
    kind: str
    message: str


@dataclass(frozen=True)
class TrackReport:
    """How a tracker followed the subject: how it was chosen (``subject``) and the ``events`` — gaps
    filled by interpolation, gaps left missing, track fragments relinked, identity switches suspected —
    in time order. Empty for trackers that report nothing."""

    events: tuple[TrackEvent, ...] = ()
    subject: str = ""

    def __post_init__(self) -> None:
        events = []
        for index, event in enumerate(self.events):
            try:
                time, kind, message = event
            except (TypeError, ValueError):
                raise ValidationError(
                    f"TrackReport.events[{index}]: expected (time, kind, message), found {event!r}"
                ) from None
            if kind not in TRACK_EVENT_KINDS:
                raise ValidationError(
                    f"TrackReport.events[{index}].kind: expected one of {', '.join(TRACK_EVENT_KINDS)}, found {kind!r}"
                )
            if not isinstance(time, (int, float, np.number)) or not np.isfinite(time):
                raise ValidationError(f"TrackReport.events[{index}].time: expected finite seconds, found {time!r}")
            if not isinstance(message, str):
                raise ValidationError(
                    f"TrackReport.events[{index}].message: expected a string, found {type(message).__name__}"
                )
            events.append(TrackEvent(float(time), str(kind), message))
        if not isinstance(self.subject, str):
            raise ValidationError(f"TrackReport.subject: expected a string, found {type(self.subject).__name__}")
        object.__setattr__(self, "events", tuple(sorted(events, key=lambda e: e.time)))

    def of_kind(self, kind: str) -> tuple[TrackEvent, ...]:
        if kind not in TRACK_EVENT_KINDS:
            raise ValidationError(
                f"TrackReport.of_kind: expected one of {', '.join(TRACK_EVENT_KINDS)}, found {kind!r}"
            )
        return tuple(e for e in self.events if e.kind == kind)

    @property
    def switches(self) -> tuple[TrackEvent, ...]:
        """Suspected identity switches: check these moments before trusting the labels."""
        return self.of_kind("switch_suspected")

    @property
    def ambiguities(self) -> tuple[TrackEvent, ...]:
        """Another person ranked almost as high as the subject under the selection rule."""
        return self.of_kind("subject_ambiguous")

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: the subject rule, event counts by kind and the events themselves."""
        return {
            "subject": self.subject,
            "counts": {kind: len(self.of_kind(kind)) for kind in TRACK_EVENT_KINDS},
            "events": [{"time": e.time, "kind": e.kind, "message": e.message} for e in self.events],
        }


@dataclass(frozen=True, eq=False)
class BoxTrack(_Container):
    """One selected person over a video: ``boxes`` (T, 4) xyxy (NaN rows where not found), ``scores`` (T,).

    Optional, from trackers that know them: ``interpolated`` (T,) marks boxes filled in across a short gap
    (no detection there; their score is 0), ``track_ids`` (T,) the tracker's identity of the box in each
    frame (−1 exactly where there is no box; ``None``: the tracker keeps no identities) and ``report``, a
    :class:`TrackReport` of gaps and suspected identity switches.
    """

    boxes: np.ndarray
    scores: np.ndarray
    times: np.ndarray
    image_size: tuple[int, int]
    interpolated: np.ndarray = None  # type: ignore[assignment]  # None: nothing interpolated; always an array once built
    track_ids: np.ndarray | None = None
    report: TrackReport = None  # type: ignore[assignment]  # None: an empty report; always a TrackReport once built

    def __post_init__(self) -> None:
        boxes = _frozen_array("BoxTrack", "boxes", self.boxes, ndim=2, allow_nan=True)
        if boxes.shape[1:] != (4,):
            raise ValidationError(f"BoxTrack.boxes: expected shape (T, 4), found {boxes.shape}")
        scores = _frozen_array("BoxTrack", "scores", self.scores, ndim=1, allow_nan=False)
        times = _frozen_array("BoxTrack", "times", self.times, ndim=1, allow_nan=False)
        if scores.shape[0] != boxes.shape[0]:
            raise ValidationError(f"BoxTrack.scores: {scores.shape[0]} scores for {boxes.shape[0]} frames")
        _check_times("BoxTrack", times, boxes.shape[0])
        _check_image_size("BoxTrack", self.image_size)
        found = ~np.isnan(boxes).any(axis=1)
        interpolated = _flags("BoxTrack", "interpolated", self.interpolated, boxes.shape[0])
        if (interpolated & ~found).any():
            bad = int(np.argmax(interpolated & ~found))
            raise ValidationError(f"BoxTrack.interpolated: frame {bad} is marked interpolated but has no box")
        track_ids = self.track_ids
        if track_ids is not None:
            track_ids = _identities("BoxTrack", "track_ids", track_ids, boxes.shape[0])
            mismatch = (track_ids == -1) != ~found
            if mismatch.any():
                bad = int(np.argmax(mismatch))
                raise ValidationError(
                    f"BoxTrack.track_ids: frame {bad} has id {int(track_ids[bad])} and "
                    f"{'a box' if found[bad] else 'no box'}; expected -1 exactly where there is no box"
                )
        report = TrackReport() if self.report is None else self.report
        if not isinstance(report, TrackReport):
            raise ValidationError(f"BoxTrack.report: expected a TrackReport, found {type(report).__name__}")
        object.__setattr__(self, "boxes", boxes)
        object.__setattr__(self, "scores", scores)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "interpolated", interpolated)
        object.__setattr__(self, "track_ids", track_ids)
        object.__setattr__(self, "report", report)

    @property
    def found(self) -> np.ndarray:
        """(T,) frames with a box (detected or interpolated)."""
        return ~np.isnan(self.boxes).any(axis=1)

    @property
    def detected(self) -> np.ndarray:
        """(T,) frames whose box is a detection (found and not interpolated)."""
        return self.found & ~self.interpolated

    def summary(self) -> dict[str, Any]:
        """Frame counts and the report, JSON-ready (what the labelling provenance records)."""
        found = self.found
        return {
            "frames": len(self),
            "detected": int(self.detected.sum()),
            "interpolated": int(self.interpolated.sum()),
            "missing": int((~found).sum()),
            "identities": None if self.track_ids is None else sorted({int(i) for i in self.track_ids if i >= 0}),
            "switches_suspected": len(self.report.switches),
            **self.report.as_dict(),
        }


def _flags(owner: str, name: str, value: Any, length: int) -> np.ndarray:
    if value is None:
        flags = np.zeros(length, dtype=bool)
    else:
        raw = np.asarray(value)
        if raw.dtype != bool and not (np.issubdtype(raw.dtype, np.integer) and np.isin(raw, (0, 1)).all()):
            raise ValidationError(f"{owner}.{name}: expected booleans, found dtype {raw.dtype}")
        flags = np.array(raw, dtype=bool)
    if flags.shape != (length,):
        raise ValidationError(f"{owner}.{name}: expected shape ({length},), found {flags.shape}")
    flags.setflags(write=False)
    return flags


def _identities(owner: str, name: str, value: Any, length: int) -> np.ndarray:
    raw = np.asarray(value)
    if raw.dtype == bool or not (
        np.issubdtype(raw.dtype, np.integer)
        or (np.issubdtype(raw.dtype, np.floating) and np.isfinite(raw).all() and (raw == np.round(raw)).all())
    ):
        raise ValidationError(f"{owner}.{name}: expected integers (-1 where lost), found dtype {raw.dtype}")
    ids = np.array(raw, dtype=np.int64)
    if ids.shape != (length,):
        raise ValidationError(f"{owner}.{name}: expected shape ({length},), found {ids.shape}")
    if (ids < -1).any():
        raise ValidationError(f"{owner}.{name}: expected ids >= 0, or -1 where lost; found {int(ids.min())}")
    ids.setflags(write=False)
    return ids


@dataclass(frozen=True, eq=False)
class Keypoints2D(_Container):
    """2D keypoints over time: ``values`` (T, K, 3) holding x, y in pixels and a score in [0, 1].

    Missing keypoints have NaN x and y (their score is then 0). ``fps`` is the nominal video rate;
    ``times`` are the frame time stamps in seconds (default ``frame / fps``).
    """

    values: np.ndarray
    layout: KeypointLayout  # a built-in layout's name is accepted too and resolved on construction
    fps: float
    image_size: tuple[int, int]
    times: np.ndarray = None  # type: ignore[assignment]  # None: frame / fps; always an array once built

    def __post_init__(self) -> None:
        layout = get_layout(self.layout)
        values = _frozen_array("Keypoints2D", "values", self.values, ndim=3, allow_nan=True)
        if values.shape[1:] != (layout.num_joints, 3):
            raise ValidationError(
                f"Keypoints2D.values: expected shape (T, {layout.num_joints}, 3) for layout {layout.name!r}, "
                f"found {values.shape}"
            )
        scores = values[..., 2]
        if np.isnan(scores).any() or (scores < 0).any() or (scores > 1).any():
            raise ValidationError("Keypoints2D.values[..., 2]: scores must be finite and within [0, 1]")
        _check_rate("Keypoints2D", "fps", self.fps)
        _check_image_size("Keypoints2D", self.image_size)
        times = uniform_times(values.shape[0], self.fps) if self.times is None else self.times
        times = _frozen_array("Keypoints2D", "times", times, ndim=1, allow_nan=False)
        _check_times("Keypoints2D", times, values.shape[0])
        object.__setattr__(self, "layout", layout)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "image_size", (int(self.image_size[0]), int(self.image_size[1])))

    @property
    def xy(self) -> np.ndarray:
        return self.values[..., :2]

    @property
    def scores(self) -> np.ndarray:
        return self.values[..., 2]

    def joint(self, name: str) -> np.ndarray:
        """(T, 2) pixel track of one joint by name (or its derivation, see KeypointLayout.track)."""
        return self.layout.track(self.xy, name)


@dataclass(frozen=True, eq=False)
class Keypoints3D(_Container):
    """3D keypoints over time: ``positions`` (T, K, 3), in ``units`` and coordinate ``frame``.

    ``frame`` is ``"camera"`` (x right, y down, z forward, as a lifter outputs) or ``"world"``
    (any right-handed frame with ``up`` given). ``root_relative`` marks poses centred on the root joint.
    Missing keypoints are NaN. ``scores`` (T, K) are optional confidences in [0, 1].
    """

    positions: np.ndarray
    layout: KeypointLayout  # a built-in layout's name is accepted too and resolved on construction
    fps: float
    units: Literal["m", "mm"] = "m"
    frame: Literal["camera", "world"] = "camera"
    root_relative: bool = False
    times: np.ndarray = None  # type: ignore[assignment]  # None: frame / fps; always an array once built
    scores: np.ndarray | None = None

    def __post_init__(self) -> None:
        layout = get_layout(self.layout)
        positions = _frozen_array("Keypoints3D", "positions", self.positions, ndim=3, allow_nan=True)
        if positions.shape[1:] != (layout.num_joints, 3):
            raise ValidationError(
                f"Keypoints3D.positions: expected shape (T, {layout.num_joints}, 3) for layout {layout.name!r}, "
                f"found {positions.shape}"
            )
        if self.units not in ("m", "mm"):
            raise ValidationError(f"Keypoints3D.units: expected 'm' or 'mm', found {self.units!r}")
        if self.frame not in ("camera", "world"):
            raise ValidationError(f"Keypoints3D.frame: expected 'camera' or 'world', found {self.frame!r}")
        _check_rate("Keypoints3D", "fps", self.fps)
        times = uniform_times(positions.shape[0], self.fps) if self.times is None else self.times
        times = _frozen_array("Keypoints3D", "times", times, ndim=1, allow_nan=False)
        _check_times("Keypoints3D", times, positions.shape[0])
        if self.scores is not None:
            scores = _frozen_array("Keypoints3D", "scores", self.scores, ndim=2, allow_nan=False)
            if scores.shape != positions.shape[:2] or (scores < 0).any() or (scores > 1).any():
                raise ValidationError(
                    f"Keypoints3D.scores: expected shape {positions.shape[:2]} within [0, 1], found {scores.shape}"
                )
            object.__setattr__(self, "scores", scores)
        object.__setattr__(self, "layout", layout)
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "times", times)

    def joint(self, name: str) -> np.ndarray:
        """(T, 3) track of one joint by name (or its derivation, see KeypointLayout.track)."""
        return self.layout.track(self.positions, name)

    def in_metres(self) -> Keypoints3D:
        return self if self.units == "m" else self.replace(positions=self.positions / 1000.0, units="m")


# --------------------------------------------------------------------------------------------- angles


@dataclass(frozen=True, eq=False)
class JointAngles(_Container):
    """Joint angles over time: ``values`` (T, C) in degrees, signed (flexion +, extension −).

    NaN marks a gap (no estimate). ``warmup`` (T,) flags estimates made before the estimator had a
    full receptive field of history. ``definition`` names how they were obtained (e.g. ``"sagittal"``).
    """

    values: np.ndarray
    times: np.ndarray
    columns: tuple[str, ...] = ANGLE_NAMES
    units: Literal["deg"] = "deg"
    definition: str = "unspecified"
    warmup: np.ndarray = None  # type: ignore[assignment]  # None: no warm-up; always an array once built

    def __post_init__(self) -> None:
        values = _frozen_array("JointAngles", "values", self.values, ndim=2, allow_nan=True)
        columns = _check_names("JointAngles", "columns", self.columns, values.shape[1])
        if self.units != "deg":
            raise ValidationError(f"JointAngles.units: expected 'deg', found {self.units!r}")
        times = _frozen_array("JointAngles", "times", self.times, ndim=1, allow_nan=False)
        _check_times("JointAngles", times, values.shape[0])
        warmup = np.zeros(values.shape[0], dtype=bool) if self.warmup is None else np.array(self.warmup, dtype=bool)
        if warmup.shape != (values.shape[0],):
            raise ValidationError(f"JointAngles.warmup: expected shape ({values.shape[0]},), found {warmup.shape}")
        warmup.setflags(write=False)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "columns", columns)
        object.__setattr__(self, "warmup", warmup)

    def column(self, name: str) -> np.ndarray:
        try:
            return self.values[:, self.columns.index(name)]
        except ValueError:
            raise ValidationError(f"JointAngles has no column {name!r}; it has {', '.join(self.columns)}") from None

    @property
    def valid(self) -> np.ndarray:
        """(T, C) mask of samples that hold an estimate."""
        return ~np.isnan(self.values)


# ------------------------------------------------------------------------------------------------ IMU


class ImuSample(NamedTuple):
    """One sample of a live sensor source: a time stamp in seconds and the channel values (C,)."""

    time: float
    values: np.ndarray


class SensorPlacement(BaseModel):
    """Where a sensor sits and how its chip axes map onto the nominal segment frame.

    Either ``axis_map``, a signed permutation: entry i names which chip axis gives segment axis i,
    e.g. ``("x", "y", "-z")`` flips z (a sensor facing the other way); or ``rotation``, any proper
    rotation as a 3×3 matrix (rows: segment axes; ``segment_vector = R @ chip_vector``) or a unit
    quaternion ``(w, x, y, z)`` of that rotation (stored as its matrix), e.g. a sensor rolled 21° about
    the thigh or the result of :mod:`hipkin_core.calibration`. With ``rotation`` set, ``axis_map``
    must stay ``("x", "y", "z")``. ``rotation_source`` says where the rotation came from (e.g.
    ``"import"``, ``"calibration"``).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    segment: str
    location: str = ""
    device: str = "ICM-20948"
    axis_map: tuple[str, str, str] = ("x", "y", "z")
    rotation: tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]] | None = None
    rotation_source: str = ""
    accel_range_g: float | None = Field(default=None, gt=0)
    gyro_range_dps: float | None = Field(default=None, gt=0)

    @field_validator("axis_map")
    @classmethod
    def _signed_permutation(cls, axis_map: tuple[str, str, str]) -> tuple[str, str, str]:
        if sorted(a.lstrip("-") for a in axis_map) != ["x", "y", "z"]:
            raise ValueError(f"expected a signed permutation of x, y, z, found {axis_map}")
        return axis_map

    @field_validator("rotation", mode="before")
    @classmethod
    def _proper_rotation(cls, rotation: Any) -> Any:
        if rotation is None:
            return None
        try:
            array = np.array(rotation, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                f"expected a 3×3 rotation matrix or a quaternion (w, x, y, z), found {rotation!r}"
            ) from None
        if array.shape == (4,):
            array = quaternion_matrix(array)
        if array.shape != (3, 3) or not np.isfinite(array).all():
            raise ValueError(f"expected a 3×3 rotation matrix or a quaternion (w, x, y, z), found shape {array.shape}")
        error = float(np.abs(array @ array.T - np.eye(3)).max())
        if error > 1e-4 or np.linalg.det(array) < 0:
            raise ValueError(
                f"expected a proper rotation (orthonormal, det +1), found R·Rᵀ off identity by {error:.2g} "
                f"and det {np.linalg.det(array):.3g}"
            )
        u, _, vt = np.linalg.svd(array)  # the nearest exact rotation, so rounding in files does not accumulate
        return tuple(tuple(float(x) for x in row) for row in u @ vt)

    @model_validator(mode="after")
    def _one_description(self) -> SensorPlacement:
        if self.rotation is not None and self.axis_map != ("x", "y", "z"):
            raise ValueError(
                f"give either axis_map {self.axis_map} or rotation, not both (fold the permutation into the rotation)"
            )
        return self

    def matrix(self) -> np.ndarray:
        """3×3 matrix R with ``segment_vector = R @ chip_vector``."""
        if self.rotation is not None:
            return np.array(self.rotation, dtype=np.float64)
        rotation = np.zeros((3, 3))
        for row, axis in enumerate(self.axis_map):
            rotation[row, "xyz".index(axis.lstrip("-"))] = -1.0 if axis.startswith("-") else 1.0
        return rotation

    def with_rotation(self, rotation: Any, source: str = "") -> SensorPlacement:
        """This placement with ``rotation`` (matrix or quaternion) replacing its axis map / rotation."""
        return SensorPlacement(
            **{**self.model_dump(), "axis_map": ("x", "y", "z"), "rotation": rotation, "rotation_source": source}
        )


def quaternion_matrix(quaternion: Any) -> np.ndarray:
    """3×3 rotation matrix of a quaternion ``(w, x, y, z)`` (normalised first; raises if it is ~zero)."""
    q = np.asarray(quaternion, dtype=np.float64).reshape(4)
    norm = float(np.linalg.norm(q))
    if not np.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"expected a non-zero quaternion (w, x, y, z), found {tuple(q)}")
    w, x, y, z = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass(frozen=True, eq=False)
class ImuRecording(_Container):
    """IMU samples over time: ``values`` (T, C) in SI units with named ``channels``.

    Channels follow the frame convention named by ``frame_convention`` (see
    :mod:`hipkin_core.conventions`). NaN is not allowed: a sensor fault is a gap in ``times``.
    """

    values: np.ndarray
    times: np.ndarray
    rate_hz: float
    channels: tuple[str, ...]
    units: tuple[str, ...] = None  # type: ignore[assignment]  # None: each channel's SI unit; always set once built
    placements: Mapping[str, SensorPlacement] = field(default_factory=dict)
    frame_convention: str = FRAME_CONVENTION

    def __post_init__(self) -> None:
        values = _frozen_array("ImuRecording", "values", self.values, ndim=2, allow_nan=False)
        channels = _check_names("ImuRecording", "channels", self.channels, values.shape[1])
        units = tuple(default_unit(c) for c in channels) if self.units is None else tuple(self.units)
        if len(units) != len(channels):
            raise ValidationError(f"ImuRecording.units: {len(units)} units for {len(channels)} channels")
        for channel, unit in zip(channels, units):
            implied = default_unit(channel)
            if unit is None or unit not in KNOWN_UNITS:
                raise ValidationError(
                    f"ImuRecording.units[{channel!r}]: unknown unit {unit!r}; expected one of {sorted(KNOWN_UNITS)}"
                )
            if implied is not None and unit != implied:
                raise ValidationError(
                    f"ImuRecording.units[{channel!r}]: found {unit!r}, expected {implied!r} (SI units only)"
                )
        _check_rate("ImuRecording", "rate_hz", self.rate_hz)
        times = _frozen_array("ImuRecording", "times", self.times, ndim=1, allow_nan=False)
        _check_times("ImuRecording", times, values.shape[0])
        if values.shape[0] > 2:
            median_step = float(np.median(np.diff(times)))
            if abs(median_step * self.rate_hz - 1.0) > 0.1:
                raise ValidationError(
                    f"ImuRecording.rate_hz: declared {self.rate_hz} Hz but the median time step is "
                    f"{median_step * 1e3:.2f} ms ({1.0 / median_step:.2f} Hz)"
                )
        placements = dict(self.placements)
        for key, placement in placements.items():
            if not isinstance(placement, SensorPlacement):
                raise ValidationError(
                    f"ImuRecording.placements[{key!r}]: expected SensorPlacement, found {placement!r}"
                )
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "channels", channels)
        object.__setattr__(self, "units", units)
        object.__setattr__(self, "placements", placements)

    def channel(self, name: str) -> np.ndarray:
        try:
            return self.values[:, self.channels.index(name)]
        except ValueError:
            raise ValidationError(f"ImuRecording has no channel {name!r}; it has {', '.join(self.channels)}") from None

    def select(self, channels: Sequence[str]) -> ImuRecording:
        """A recording with only ``channels``, in that order (raises naming any missing channel)."""
        missing = [c for c in channels if c not in self.channels]
        if missing:
            raise ValidationError(f"ImuRecording lacks channels {missing}; it has {list(self.channels)}")
        index = [self.channels.index(c) for c in channels]
        return self.replace(
            values=self.values[:, index], channels=tuple(channels), units=tuple(self.units[i] for i in index)
        )

    def slice(self, start: int, stop: int) -> ImuRecording:
        return self.replace(values=self.values[start:stop], times=self.times[start:stop])


# -------------------------------------------------------------------------------------------- session


class SessionMetadata(BaseModel):
    """Who, what and how of a recording session (the JSON sidecar of a session file)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    session_id: str
    subject: str
    gait: str = Field(default="AB", description="gait type, e.g. AB (able-bodied) or SK (stiff knee)")
    protocol: str = ""
    label_source: Literal["mocap", "vision", "simulated", "none"] = "none"
    notes: str = ""
    extra: dict[str, Any] = Field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Session(_Container):
    """An IMU recording, optional angle labels on the same clock, per-sample annotations and metadata."""

    imu: ImuRecording
    metadata: SessionMetadata
    labels: JointAngles | None = None
    annotations: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.imu, ImuRecording):
            raise ValidationError(f"Session.imu: expected ImuRecording, found {type(self.imu).__name__}")
        if not isinstance(self.metadata, SessionMetadata):
            raise ValidationError(f"Session.metadata: expected SessionMetadata, found {type(self.metadata).__name__}")
        if self.labels is not None:
            if not isinstance(self.labels, JointAngles):
                raise ValidationError(f"Session.labels: expected JointAngles, found {type(self.labels).__name__}")
            if self.labels.times.shape != self.imu.times.shape or not np.allclose(
                self.labels.times, self.imu.times, rtol=0, atol=1e-9
            ):
                raise ValidationError(
                    "Session.labels.times: labels must be on the IMU clock (same time stamps); resample them first"
                )
        annotations = {}
        for key, column in dict(self.annotations).items():
            column = np.array(column, copy=True)
            if column.shape != (len(self.imu),):
                raise ValidationError(
                    f"Session.annotations[{key!r}]: expected shape ({len(self.imu)},), found {column.shape}"
                )
            column.setflags(write=False)
            annotations[key] = column
        object.__setattr__(self, "annotations", annotations)
        object.__setattr__(self, "times", self.imu.times)
