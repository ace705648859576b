"""The stage interfaces. A plugin implements one of them; the host composes them.

Vision: Detector → SubjectTracker → Pose2D → Lifter, or MonocularPose3D (frames straight to 3D) →
AngleExtractor → Filter. IMU: SensorSource → Estimator (trained, and adapted by an Adapter).

Every stage declares what it consumes and produces as a :class:`Port` (data kinds and, for
keypoints, the layouts emitted or the *joints needed* by name), so a pipeline can refuse to join
mismatched stages before any data flows, naming what is missing.
"""

from __future__ import annotations

import functools
import inspect
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np

from hipkin_core.containers import (
    BoxTrack,
    Detections,
    ImuRecording,
    ImuSample,
    JointAngles,
    Keypoints2D,
    Keypoints3D,
    SensorPlacement,
    Session,
    uniform_times,
)
from hipkin_core.conventions import FRAME_CONVENTION, default_unit
from hipkin_core.errors import LayoutMismatchError, ModelMismatchError, ValidationError
from hipkin_core.layouts import JointNeed, KeypointLayout, describe_needs, get_layout
from hipkin_core.model_header import ModelHeader, header_differences
from hipkin_core.plausibility import check_recording
from hipkin_core.stream_guard import StreamGuard, StreamStatus
from hipkin_core.timebase import check_timebase
from hipkin_core.version import __version__
from hipkin_core.video import Video, check_image


class StageKind(StrEnum):
    DETECTOR = "detector"
    TRACKER = "tracker"
    POSE2D = "pose2d"
    LIFTER = "lifter"
    POSE3D = "pose3d"
    ANGLES = "angles"
    FILTER = "filter"
    SENSOR = "sensor"
    ESTIMATOR = "estimator"
    ADAPTER = "adapter"


def _layouts(layouts: Iterable[KeypointLayout | str] | None) -> tuple[KeypointLayout, ...] | None:
    if layouts is None:
        return None
    resolved = tuple(get_layout(layout) for layout in layouts)
    return resolved or None


@dataclass(frozen=True)
class Port:
    """What flows through a stage's input or output.

    ``kinds``: the data kinds (``video``, ``detections``, ``track``, ``keypoints2d``, ``keypoints3d``,
    ``angles``, ``imu``, ``session``, ``estimator``, ``hardware``); an input port may accept several.
    ``layouts``: for keypoints, the layouts emitted (an output) or required exactly (an input).
    ``joints``: for an input, the joints it needs by name (alternatives as tuples), whatever the layout.
    """

    kinds: frozenset[str]
    layouts: tuple[KeypointLayout, ...] | None = None
    joints: tuple[JointNeed, ...] = ()

    def __init__(
        self,
        kinds: str | Iterable[str],
        layouts: Iterable[KeypointLayout | str] | None = None,
        joints: Iterable[JointNeed] = (),
    ) -> None:
        names = kinds.split("|") if isinstance(kinds, str) else list(kinds)
        if not names or not all(isinstance(k, str) and k for k in names):
            raise ValidationError(f"Port.kinds: expected one or more data kind names, found {kinds!r}")
        object.__setattr__(self, "kinds", frozenset(names))
        object.__setattr__(self, "layouts", _layouts(layouts))
        object.__setattr__(self, "joints", tuple(j if isinstance(j, str) else tuple(j) for j in joints))

    @property
    def kind(self) -> str:
        """The kinds as one string (``angles``, or ``angles|keypoints2d|keypoints3d``)."""
        return "|".join(sorted(self.kinds))

    @property
    def layout_names(self) -> frozenset[str] | None:
        return None if self.layouts is None else frozenset(layout.name for layout in self.layouts)

    def __str__(self) -> str:
        text = self.kind
        if self.layouts:
            text += f"[{'|'.join(sorted(self.layout_names or ()))}]"
        if self.joints:
            text += f"{{needs {describe_needs(self.joints)}}}"
        return text

    def mismatch(self, incoming: Port) -> str | None:
        """Why data flowing out of ``incoming`` cannot enter this port, or None when it can."""
        if not self.kinds & incoming.kinds:
            return f"expected {self.kind}"
        if incoming.layouts is None:
            return None  # layout known only at run time; checked on the data then
        if self.layouts is not None:
            extra = sorted((incoming.layout_names or frozenset()) - (self.layout_names or frozenset()))
            if extra:
                wanted = "|".join(sorted(self.layout_names or ()))
                return f"expected keypoints in layout {wanted}, found {', '.join(extra)}"
        for layout in incoming.layouts:
            missing = layout.missing(self.joints)
            if missing:
                return f"needs joints {', '.join(missing)} that layout {layout.name!r} neither has nor can derive"
        return None

    def accepts(self, incoming: Port) -> bool:
        return self.mismatch(incoming) is None


def port(kind: str | Iterable[str], *layouts: KeypointLayout | str) -> Port:
    """An output (or exact-layout input) port: ``port("keypoints2d", "coco17")``."""
    return Port(kind, layouts or None)


def needs(kind: str | Iterable[str], *joints: JointNeed) -> Port:
    """An input port by joint names: ``needs("keypoints3d", "pelvis", ("spine", "thorax"), "left_hip")``."""
    return Port(kind, None, joints)


class Stage(ABC):
    """Common base of all stages.

    Parameters are what ``__init__`` takes: :meth:`get_params` returns them read back from the
    attributes of the same names (scikit-learn's convention), so ``type(s)(**s.get_params())`` rebuilds
    the same configuration. Store each parameter under its own name or override ``get_params``.
    """

    stage: ClassVar[StageKind]
    #: Groups of parameters that say one thing several ways (a filter window in seconds, in samples or by
    #: its cutoff), of which a stage takes one: where a preset gave one and the user sets another, the
    #: command line drops the preset's (``hipkin label --set``).
    exclusive_params: ClassVar[tuple[frozenset[str], ...]] = ()

    @property
    @abstractmethod
    def consumes(self) -> Port: ...

    @property
    @abstractmethod
    def produces(self) -> Port: ...

    @classmethod
    def param_names(cls) -> tuple[str, ...]:
        """The names of the constructor's parameters (``*args``/``**kwargs`` excluded)."""
        init = cls.__init__
        if init is object.__init__:
            return ()
        signature = inspect.signature(init)
        return tuple(
            name
            for name, p in signature.parameters.items()
            if name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
        )

    @classmethod
    def accepted_params(cls) -> tuple[str, ...]:
        """Every keyword the constructor accepts: :meth:`param_names` plus any a stage takes through
        ``**kwargs`` (e.g. the TCN's flat ``max_epochs=`` / ``dropout=``), which it overrides this to list.
        The command line checks ``--set`` / ``--epochs`` against it."""
        return cls.param_names()

    def get_params(self) -> dict[str, Any]:
        params = {}
        for name in self.param_names():
            if not hasattr(self, name):
                raise AttributeError(
                    f"{type(self).__name__}.__init__ takes {name!r} but the instance has no attribute {name!r}: "
                    f"store each parameter under its own name, or override get_params()"
                )
            params[name] = getattr(self, name)
        return params

    def __repr__(self) -> str:
        try:
            shown = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        except Exception:  # noqa: BLE001 - a repr must never raise
            shown = "..."
        return f"{type(self).__name__}({shown})"


# ---------------------------------------------------------------------------------------- vision path


class Detector(Stage):
    """Finds people in an image (H, W, 3 uint8 RGB). Override :meth:`detect_batch` for batched models."""

    stage = StageKind.DETECTOR
    consumes = port("video")
    produces = port("detections")

    @abstractmethod
    def detect(self, image: np.ndarray, time: float = 0.0) -> Detections: ...

    def detect_batch(self, images: Sequence[np.ndarray], times: Sequence[float]) -> list[Detections]:
        """Detections of several frames (default: one :meth:`detect` call each)."""
        return [self.detect(image, time) for image, time in zip(images, times)]


class SubjectTracker(Stage):
    """Follows people across frames and picks the subject: per-frame Detections → one BoxTrack."""

    stage = StageKind.TRACKER
    consumes = port("detections")
    produces = port("track")

    @abstractmethod
    def track(self, detections: Sequence[Detections]) -> BoxTrack:
        """The subject's box in every frame (NaN rows where the subject is not found)."""


def _resolved(layout: KeypointLayout | str) -> KeypointLayout:
    return get_layout(layout)


def missing_keypoints(count: int, joints: int) -> np.ndarray:
    """(count, joints, 3) keypoints that were not found: NaN x, y and score 0 (what a :class:`Pose2D`
    returns for a box it cannot estimate)."""
    out = np.full((count, joints, 3), np.nan)
    out[..., 2] = 0.0
    return out


class Pose2D(Stage):
    """Estimates 2D keypoints of the people in given boxes of an image.

    ``output_layout`` is the layout of this instance (a KeypointLayout, or a built-in name); a class
    whose instances differ (e.g. by checkpoint) lists every possibility in ``output_layouts``.
    Override :meth:`estimate_batch` to run several crops in one model call.
    """

    stage = StageKind.POSE2D
    consumes = port(("video", "track"))
    output_layouts: ClassVar[tuple[KeypointLayout | str, ...]] = ()

    @property
    @abstractmethod
    def output_layout(self) -> KeypointLayout | str: ...

    @property
    def layout(self) -> KeypointLayout:
        return _resolved(self.output_layout)

    @property
    def produces(self) -> Port:
        return port("keypoints2d", self.layout)

    @abstractmethod
    def estimate(self, image: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        """Keypoints (N, K, 3) as x, y, score for each of the N boxes (N, 4 xyxy), in image pixels."""

    def estimate_batch(self, images: Sequence[np.ndarray], boxes: Sequence[np.ndarray]) -> list[np.ndarray]:
        """Keypoints of several images, each with its own boxes (default: one :meth:`estimate` each)."""
        return [np.asarray(self.estimate(image, box)) for image, box in zip(images, boxes)]

    def checked_inputs(
        self, images: Sequence[np.ndarray], boxes: Sequence[np.ndarray], method: str
    ) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """The inputs of :meth:`estimate_batch` (or of :meth:`estimate`, as one-item lists) checked, for
        an implementation to use: as many box arrays as images, each image an RGB uint8 (H, W, 3) frame
        (:func:`~hipkin_core.video.check_image`), each box array (N, 4) float64 as x1, y1, x2, y2 (one
        box (4,) is taken as (1, 4); an empty array as (0, 4)). Errors name ``<class>.<method>``."""
        owner = f"{type(self).__name__}.{method}"
        images, boxes = list(images), list(boxes)
        if len(images) != len(boxes):
            raise ValidationError(f"{owner}: {len(images)} images but {len(boxes)} box arrays")
        checked = [check_image(image, owner) for image in images]
        requested = []
        for box in boxes:
            array = np.asarray(box, dtype=np.float64)
            if array.size == 0:
                array = np.zeros((0, 4))
            elif array.shape == (4,):
                array = array[None]
            if array.ndim != 2 or array.shape[1] != 4:
                raise ValidationError(f"{owner}: expected boxes of shape (N, 4) as x1, y1, x2, y2, found {array.shape}")
            requested.append(array)
        return checked, requested

    def estimate_video(self, video: Video, track: BoxTrack, *, batch_size: int = 16) -> Keypoints2D:
        """Keypoints of the tracked person in every frame, ``batch_size`` crops per model call.

        Frames where the track has no box come back missing (NaN, score 0)."""
        layout = self.layout
        out = missing_keypoints(len(track), layout.num_joints)
        pending: list[tuple[int, np.ndarray]] = []

        def flush() -> None:
            if not pending:
                return
            results = self.estimate_batch([image for _, image in pending], [track.boxes[i : i + 1] for i, _ in pending])
            for (index, _), keypoints in zip(pending, results):
                out[index] = np.asarray(keypoints)[0]
            pending.clear()

        for frame in video:
            if frame.index >= len(track):
                break
            if track.found[frame.index]:
                pending.append((frame.index, frame.image))
                if len(pending) >= batch_size:
                    flush()
        flush()
        return Keypoints2D(out, layout, fps=video.fps, image_size=track.image_size, times=track.times)


class Lifter(Stage):
    """Lifts a 2D keypoint sequence to 3D.

    ``input_layout`` is the layout the model was trained on. It consumes any 2D layout that has (or can
    derive) those joints: the host remaps by name (:func:`hipkin_core.remap.to_layout`) before
    :meth:`lift`, which therefore receives keypoints in ``input_layout`` and may refuse others.
    """

    stage = StageKind.LIFTER
    output_layouts: ClassVar[tuple[KeypointLayout | str, ...]] = ()

    @property
    @abstractmethod
    def input_layout(self) -> KeypointLayout | str: ...

    @property
    @abstractmethod
    def output_layout(self) -> KeypointLayout | str: ...

    @property
    def consumes(self) -> Port:
        return needs("keypoints2d", *_resolved(self.input_layout).joints)

    @property
    def produces(self) -> Port:
        return port("keypoints3d", self.output_layout)

    @abstractmethod
    def lift(self, keypoints: Keypoints2D) -> Keypoints3D: ...


class MonocularPose3D(Stage):
    """Goes from video frames of the tracked subject straight to 3D (WHAM, BlazePose world landmarks,
    end-to-end lifters). Set ``uses_keypoints2d`` when the model also wants the subject's 2D keypoints
    (then ``keypoints2d_joints`` names the joints it needs from them, by name)."""

    stage = StageKind.POSE3D
    uses_keypoints2d: ClassVar[bool] = False
    keypoints2d_joints: ClassVar[tuple[JointNeed, ...]] = ()
    output_layouts: ClassVar[tuple[KeypointLayout | str, ...]] = ()

    @property
    @abstractmethod
    def output_layout(self) -> KeypointLayout | str: ...

    @property
    def consumes(self) -> Port:
        return port(("video", "track"))

    @property
    def keypoints_port(self) -> Port | None:
        """What the model needs of the 2D keypoints, or None when it takes none."""
        return needs("keypoints2d", *self.keypoints2d_joints) if self.uses_keypoints2d else None

    @property
    def produces(self) -> Port:
        return port("keypoints3d", self.output_layout)

    @abstractmethod
    def estimate_video(self, video: Video, track: BoxTrack, keypoints2d: Keypoints2D | None = None) -> Keypoints3D:
        """3D keypoints of the tracked subject, one pose per track frame (NaN where not found)."""


HIP_KNEE_JOINTS: tuple[JointNeed, ...] = (
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
)


class AngleExtractor(Stage):
    """Turns keypoints into signed joint angles (flexion +).

    ``input_kind`` is ``keypoints3d`` or ``keypoints2d``; ``required_joints`` are the joints it needs, by
    name — any layout that has or can derive them will do.
    """

    stage = StageKind.ANGLES
    produces = port("angles")
    input_kind: ClassVar[str] = "keypoints3d"
    required_joints: ClassVar[tuple[JointNeed, ...]] = HIP_KNEE_JOINTS

    @property
    def consumes(self) -> Port:
        return needs(self.input_kind, *self.required_joints)

    @abstractmethod
    def extract(self, keypoints: Keypoints2D | Keypoints3D) -> JointAngles: ...

    def check_input(self, keypoints: Keypoints2D | Keypoints3D) -> None:
        if not isinstance(keypoints, (Keypoints2D, Keypoints3D)):
            raise ValidationError(
                f"{type(self).__name__}.extract: expected keypoints, found {type(keypoints).__name__}"
            )
        kind = "keypoints2d" if isinstance(keypoints, Keypoints2D) else "keypoints3d"
        if kind != self.input_kind:
            raise LayoutMismatchError(
                f"{type(self).__name__} consumes {self.consumes}, found {kind}[{keypoints.layout.name}]"
            )
        missing = keypoints.layout.missing(self.required_joints)
        if missing:
            raise LayoutMismatchError(
                f"{type(self).__name__} needs joints {', '.join(missing)} that layout "
                f"{keypoints.layout.name!r} neither has nor can derive"
            )


Series = TypeVar("Series", JointAngles, Keypoints2D, Keypoints3D)


class Filter(Stage):
    """Smooths a time series (angles, 2D or 3D keypoints) and returns one of the same type and length.

    Implement :meth:`filter_array`; NaN entries are gaps and must stay NaN. ``accepted_kinds`` narrows
    what it takes; it passes through whatever it is given.
    """

    stage = StageKind.FILTER
    accepted_kinds: ClassVar[tuple[str, ...]] = ("angles", "keypoints2d", "keypoints3d")

    @property
    def consumes(self) -> Port:
        return Port(self.accepted_kinds)

    @property
    def produces(self) -> Port:
        return self.consumes

    @abstractmethod
    def filter_array(self, values: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Filter ``values`` (T, D) column by column, sampled at ``times`` (T,); return a new (T, D) array."""

    def settings_at(self, rate_hz: float) -> dict[str, Any]:
        """What the filter does at ``rate_hz`` where its parameters alone do not say it (e.g. a window in
        samples chosen for a cutoff), for provenance; empty by default."""
        return {}

    def apply(self, series: Series) -> Series:
        if isinstance(series, JointAngles):
            return series.replace(values=self._run(series.values, series.times))
        if isinstance(series, Keypoints2D):
            values = np.array(series.values)
            flat = series.xy.reshape(len(series), -1)
            values[..., :2] = self._run(flat, series.times).reshape(series.xy.shape)
            return series.replace(values=values)
        if isinstance(series, Keypoints3D):
            flat = series.positions.reshape(len(series), -1)
            return series.replace(positions=self._run(flat, series.times).reshape(series.positions.shape))
        raise ValidationError(
            f"{type(self).__name__}.apply: expected JointAngles, Keypoints2D or Keypoints3D, "
            f"found {type(series).__name__}"
        )

    def _run(self, values: np.ndarray, times: np.ndarray) -> np.ndarray:
        out = np.asarray(self.filter_array(np.array(values), np.array(times)), dtype=np.float64)
        if out.shape != values.shape:
            raise ValidationError(
                f"{type(self).__name__}.filter_array: returned shape {out.shape}, expected {values.shape}"
            )
        return out


# ------------------------------------------------------------------------------------------ IMU path


class SensorSource(Stage):
    """A live or replayed source of IMU samples; use as a context manager."""

    stage = StageKind.SENSOR
    consumes = port("hardware")
    produces = port("imu")

    @property
    @abstractmethod
    def channels(self) -> tuple[str, ...]: ...

    @property
    @abstractmethod
    def rate_hz(self) -> float: ...

    @abstractmethod
    def samples(self) -> Iterator[ImuSample]:
        """Yield samples in time order until the source ends (or forever, for live hardware)."""

    def close(self) -> None:
        """Release the hardware or file; safe to call more than once."""

    def __enter__(self):
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def record(self, max_samples: int) -> ImuRecording:
        """Collect up to ``max_samples`` samples into a recording."""
        times, rows = [], []
        for sample in self.samples():
            times.append(sample.time)
            rows.append(np.asarray(sample.values, dtype=np.float64))
            if len(rows) >= max_samples:
                break
        values = np.array(rows).reshape(len(rows), len(self.channels))
        return ImuRecording(values, np.array(times), rate_hz=self.rate_hz, channels=self.channels)


def _guarded_step(raw: Callable[..., np.ndarray]) -> Callable[..., np.ndarray]:
    """``step`` of an :class:`Estimator` subclass behind the stream guard (see ``Estimator``)."""

    @functools.wraps(raw)
    def step(self: Estimator, values: np.ndarray, time: float | None = None) -> np.ndarray:
        if type(self).step is not step:  # reached through super() from a subclass's own (guarded) step
            return raw(self, values)
        guard = self._stream_guard_ or self._build_guard(quiet=True)
        if guard is not None:
            if type(values) is not np.ndarray or values.dtype != np.float64:
                values = np.asarray(values, dtype=np.float64)
            # only well-formed samples are checked; others go to the estimator's own step to refuse
            if values.shape == guard.shape and (math.isfinite(values.sum()) or np.isfinite(values).all()):
                if guard.admit(values, time):
                    self._reset_history()
        return raw(self, values)

    step._hipkin_guarded_ = True  # type: ignore[attr-defined]
    return step


def _guarded_reset(raw: Callable[[Estimator], None]) -> Callable[[Estimator], None]:
    """``reset`` of an :class:`Estimator` subclass that also restarts the stream guard."""

    @functools.wraps(raw)
    def reset(self: Estimator) -> None:
        raw(self)
        if type(self).reset is reset:  # not when reached through super() or from gap()
            self._stream_guard_ = None

    reset._hipkin_guarded_ = True  # type: ignore[attr-defined]
    reset._hipkin_raw_ = raw  # type: ignore[attr-defined]
    return reset


def _guarded_predict(raw: Callable[..., JointAngles]) -> Callable[..., JointAngles]:
    """``predict`` of an :class:`Estimator` subclass after the value check of :meth:`Estimator.check_input`."""

    @functools.wraps(raw)
    def predict(self: Estimator, recording: ImuRecording) -> JointAngles:
        if type(self).predict is predict and isinstance(recording, ImuRecording):
            check_recording(recording, f"{type(self).__name__}.predict")
        return raw(self, recording)

    predict._hipkin_guarded_ = True  # type: ignore[attr-defined]
    return predict


class Estimator(Stage):
    """Maps IMU channels to joint angles, in batch (:meth:`predict`) and sample by sample (:meth:`step`).

    Contract: after :meth:`reset`, feeding a recording's rows one by one through :meth:`step` gives the
    same numbers as :meth:`predict` on the whole recording. The first ``receptive_field - 1`` outputs of
    a sequence are flagged as warm-up.

    **The input guard**, offered to every subclass (third-party ones included) unless it sets
    ``guard_input = False``: the base class wraps the ``step``, ``reset`` and ``predict`` a subclass
    defines, so that

    * ``predict`` refuses IMU values beyond the recording's declared full scale (+5 %) or the physical
      limits (saturated samples are a :class:`~hipkin_core.plausibility.SaturationWarning`) before the
      subclass's own ``predict`` runs; whether a recording with gaps in its time stamps is refused is
      the subclass's choice (the built-in estimators call :meth:`check_timeline`);
    * ``step(values, time=None)`` runs a :class:`~hipkin_core.stream_guard.StreamGuard` on every
      well-formed (C,) finite sample before the subclass's ``step(values)`` sees it: an impossible value
      is refused (:class:`ValidationError`) and the history is left as it was; a ``time`` (s) more than
      1.5 periods after the previous one — or a :meth:`gap` call — resets the history (the subclass's
      ``reset``), and the next ``receptive_field - 1`` estimates are warm-up (:meth:`stream_status`);
      :meth:`expect_placements` declares the live sensors' full-scale ranges. Samples of another shape or
      with non-finite values go to the subclass's ``step`` unchecked, for it to refuse;
    * ``reset`` also restarts the guard (its time line and counts).

    A subclass writes ``step(self, values)`` and ``reset(self)`` as before (the wrapper adds ``time=``);
    one that calls ``super().step`` / ``super().reset`` is guarded once, by its own wrapper. Opting out
    (``guard_input = False``) leaves ``step``, ``reset`` and ``predict`` as written: the estimator then
    answers for refusing impossible values itself (the contract kit checks it does), and ``gap()``
    falls back to ``reset()``. The guard costs a few microseconds per ``step`` (see
    ``benchmarks/streaming.py``).
    """

    #: Whether the base class wraps this estimator's ``step``, ``reset`` and ``predict`` in the input
    #: guard (see the class docstring); set False to opt out.
    guard_input: ClassVar[bool] = True
    _stream_guard_: StreamGuard | None = None
    _expected_placements_: Mapping[str, SensorPlacement] | None = None

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if not cls.guard_input:
            return
        own = cls.__dict__
        if "step" in own and not getattr(own["step"], "_hipkin_guarded_", False):
            cls.step = _guarded_step(own["step"])  # type: ignore[method-assign]
        if "reset" in own and not getattr(own["reset"], "_hipkin_guarded_", False):
            cls.reset = _guarded_reset(own["reset"])  # type: ignore[method-assign, assignment]
        if "predict" in own and not getattr(own["predict"], "_hipkin_guarded_", False):
            cls.predict = _guarded_predict(own["predict"])  # type: ignore[method-assign]

    stage = StageKind.ESTIMATOR
    consumes = port("imu")
    produces = port("angles")
    #: True for estimators that run a model trained elsewhere (e.g. an ONNX export): ``fit`` raises,
    #: and the contract kit checks the instance as given instead of fitting a clone.
    inference_only: ClassVar[bool] = False
    #: The tag and version of the model-file format, written into :meth:`model_header`.
    model_format: ClassVar[str] = ""
    model_format_version: ClassVar[int] = 1

    @property
    @abstractmethod
    def input_channels(self) -> tuple[str, ...]: ...

    @property
    @abstractmethod
    def output_names(self) -> tuple[str, ...]: ...

    @property
    @abstractmethod
    def rate_hz(self) -> float: ...

    @property
    @abstractmethod
    def receptive_field(self) -> int:
        """Number of samples (current one included) that an output depends on."""

    @abstractmethod
    def fit(self, sessions: Sequence[Session]) -> Estimator: ...

    @abstractmethod
    def predict(self, recording: ImuRecording) -> JointAngles: ...

    @abstractmethod
    def reset(self) -> None:
        """Forget the streaming history."""

    @abstractmethod
    def step(self, values: np.ndarray) -> np.ndarray:
        """Consume one sample (C,) of ``input_channels``; return the newest estimate (len(output_names),).
        Unless the class opts out (``guard_input = False``), the base class wraps it: callers may pass
        ``time=`` (s) too, see the class docstring."""

    @abstractmethod
    def save(self, path: str | Path) -> None: ...

    @classmethod
    @abstractmethod
    def load(cls, path: str | Path) -> Estimator: ...

    @classmethod
    def can_load(cls, path: str | Path) -> bool:
        """Whether ``path`` is this estimator's model file or folder — decided cheaply, never raising
        (False for anything else); used to pick a loader. Declare ``reads=`` patterns at registration
        too, so a loader can be picked without importing candidates."""
        return False

    # ------------------------------------------------------------------ the model header
    @property
    def input_units(self) -> tuple[str, ...]:
        """Units of ``input_channels`` (default: each channel's SI unit)."""
        return tuple(default_unit(c) or "" for c in self.input_channels)

    @property
    def frame_convention(self) -> str:
        """The IMU frame convention the model was trained in (default: this hipkin's)."""
        return FRAME_CONVENTION

    @property
    def provenance(self) -> dict[str, Any]:
        """What the model was trained (and adapted) on; by default the ``provenance_`` attribute, if any."""
        return dict(getattr(self, "provenance_", None) or {})

    @property
    def full_scale(self) -> dict[str, Any]:
        """Sensor full-scale ranges the model was trained at, if recorded (``full_scale_``)."""
        return dict(getattr(self, "full_scale_", None) or {})

    def model_header(self) -> ModelHeader:
        """The header of this model, as its file should carry it (see :mod:`hipkin_core.model_header`)."""
        cls = type(self)
        return ModelHeader(
            format=self.model_format or f"{cls.__module__}:{cls.__qualname__}",
            format_version=self.model_format_version,
            estimator=f"{cls.__module__}:{cls.__qualname__}",
            input_channels=tuple(self.input_channels),
            input_units=tuple(self.input_units),
            outputs=tuple(self.output_names),
            rate_hz=float(self.rate_hz),
            frame_convention=self.frame_convention,
            receptive_field=int(self.receptive_field),
            full_scale=self.full_scale,
            provenance=self.provenance,
            hipkin_version=__version__,
        )

    def verify_header(self, header: ModelHeader, where: str | Path) -> None:
        """Raise :class:`ModelMismatchError` if this (loaded) model disagrees with the file's ``header``."""
        differences = header_differences(header, self.model_header())
        if differences:
            raise ModelMismatchError(f"{where}: the model does not match its header — " + "; ".join(differences))

    def check_compatible(self, recording: ImuRecording) -> None:
        """Raise :class:`ModelMismatchError` naming what differs between the model and ``recording``:
        missing channels, another rate, other units, another frame convention."""
        missing = [c for c in self.input_channels if c not in recording.channels]
        if missing:
            raise ModelMismatchError(
                f"{type(self).__name__}: recording lacks channels {missing} that the model needs; "
                f"it has {list(recording.channels)}"
            )
        if abs(recording.rate_hz - self.rate_hz) > 1e-6 * self.rate_hz:
            raise ModelMismatchError(
                f"{type(self).__name__}: model expects {self.rate_hz} Hz, recording is {recording.rate_hz} Hz"
                f"; resample it to the model's rate: `hipkin import ... --rate {self.rate_hz:g}` or, in Python,"
                f" `hipkin_core.imu_resample.resample_imu(recording, {self.rate_hz:g})`"
            )
        units = dict(zip(recording.channels, recording.units))
        wrong = [
            f"{c!r} is in {units[c]!r}, the model was trained on {u!r}"
            for c, u in zip(self.input_channels, self.input_units)
            if u and units[c] != u
        ]
        if wrong:
            raise ModelMismatchError(f"{type(self).__name__}: " + "; ".join(wrong))
        if recording.frame_convention != self.frame_convention:
            raise ModelMismatchError(
                f"{type(self).__name__}: model uses frame convention {self.frame_convention!r}, recording is in "
                f"{recording.frame_convention!r}"
            )

    # ------------------------------------------------------------------ the input guard
    def _build_guard(self, quiet: bool = False) -> StreamGuard | None:
        """The stream guard of this instance, made on first use from the model's channels, units, rate
        and receptive field (``quiet``: None while those are not known yet, e.g. before ``fit``)."""
        try:
            guard = StreamGuard(
                type(self).__name__,
                self.input_channels,
                self.input_units,
                self.rate_hz,
                self.receptive_field,
                self._expected_placements_,
            )
        except Exception:
            if quiet:
                return None
            raise
        self._stream_guard_ = guard
        return guard

    def _reset_history(self) -> None:
        """Forget the streaming history only (the guard keeps its time line and counts): the subclass's
        own ``reset``."""
        reset = type(self).reset
        getattr(reset, "_hipkin_raw_", reset)(self)

    def gap(self) -> None:
        """Samples were lost since the last ``step``: forget the history (the next ``receptive_field - 1``
        estimates are warm-up). ``step(values, time=t)`` does this by itself when ``t`` is more than 1.5
        periods after the previous time stamp. Without the guard (``guard_input = False``): ``reset()``."""
        if not self.guard_input:
            self.reset()
            return
        guard = self._stream_guard_ or self._build_guard()
        self._reset_history()
        assert guard is not None
        guard.gap()

    def stream_status(self) -> StreamStatus:
        """Samples since the last reset or gap, whether the newest estimate is warm-up, gaps seen,
        saturated samples per channel and the newest time stamp."""
        guard = self._stream_guard_ or self._build_guard()
        assert guard is not None
        return guard.status()

    def expect_placements(self, placements: Mapping[str, SensorPlacement] | None) -> None:
        """Declare the live sensors' placements: ``step`` then refuses values beyond their full-scale
        ranges (+5 %) and counts values at them as saturated."""
        self._expected_placements_ = dict(placements) if placements else None
        guard = self._stream_guard_ or self._build_guard()
        assert guard is not None
        guard.expect(self._expected_placements_)

    def check_input(self, recording: ImuRecording, what: str) -> None:
        """Plausible values and a contiguous time line at the declared rate (``what``: e.g. ``predict``)."""
        check_recording(recording, f"{type(self).__name__}.{what}")
        self.check_timeline(recording, what)

    def check_timeline(self, recording: ImuRecording, what: str) -> None:
        """Refuse gaps in ``recording``'s time stamps and time stamps off its declared rate."""
        owner = f"{type(self).__name__}.{what}"
        times = recording.times
        check_timebase(times, recording.rate_hz, lambda row: f"{owner}: sample {row} (t = {times[row]:.6g} s)")

    def warmup_mask(self, length: int) -> np.ndarray:
        mask = np.zeros(length, dtype=bool)
        mask[: max(self.receptive_field - 1, 0)] = True
        return mask

    def _angles(self, values: np.ndarray, recording: ImuRecording, definition: str) -> JointAngles:
        return JointAngles(
            values,
            recording.times,
            columns=self.output_names,
            definition=definition,
            warmup=self.warmup_mask(len(recording)),
        )


class Adapter(Stage):
    """Adapts a trained estimator to a new user from a few labelled sessions (transfer learning)."""

    stage = StageKind.ADAPTER
    consumes = port("estimator")
    produces = port("estimator")

    @abstractmethod
    def adapt(self, base: Estimator, sessions: Sequence[Session]) -> Estimator:
        """Return a new estimator; ``base`` must not change."""

    def check_base(self, base: Estimator) -> None:
        """Raise :class:`~hipkin_core.errors.ValidationError` (naming the model and what is expected) when
        :meth:`adapt` cannot adapt ``base``, so that callers refuse a base before any other work. Default:
        accept any estimator."""

    def example_base(self) -> Estimator:
        """A small fitted estimator this adapter accepts, for the contract kit (override it)."""
        raise NotImplementedError(
            f"{type(self).__name__}.example_base(): return a small fitted estimator "
            "that adapt() accepts, for the contract kit"
        )


STAGE_CLASSES: dict[StageKind, type[Stage]] = {
    StageKind.DETECTOR: Detector,
    StageKind.TRACKER: SubjectTracker,
    StageKind.POSE2D: Pose2D,
    StageKind.LIFTER: Lifter,
    StageKind.POSE3D: MonocularPose3D,
    StageKind.ANGLES: AngleExtractor,
    StageKind.FILTER: Filter,
    StageKind.SENSOR: SensorSource,
    StageKind.ESTIMATOR: Estimator,
    StageKind.ADAPTER: Adapter,
}

__all__ = [
    "missing_keypoints",
    "Adapter",
    "AngleExtractor",
    "Detector",
    "Estimator",
    "Filter",
    "HIP_KNEE_JOINTS",
    "Lifter",
    "MonocularPose3D",
    "Pose2D",
    "Port",
    "STAGE_CLASSES",
    "SensorSource",
    "Stage",
    "StageKind",
    "SubjectTracker",
    "needs",
    "port",
    "uniform_times",
]
