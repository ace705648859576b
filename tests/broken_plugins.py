"""Deliberately broken plugins: each one breaks exactly one promise the contract kit checks.

Beside them, small deterministic *reference* plugins (GOOD) that keep every promise — a detector
that thresholds the kit video's bright figure, an overlap tracker, a box-template 2D pose model, a flat
lifter, frames-to-3D models — so that each broken one differs from a passing one by its defect only.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from hipkin_core.containers import BoxTrack, Detections, ImuSample, JointAngles, Keypoints2D, Keypoints3D
from hipkin_core.conventions import IMU_CHANNELS
from hipkin_core.errors import LayoutMismatchError, ValidationError
from hipkin_core.layouts import COCO17, H36M17, KeypointLayout, get_layout
from hipkin_core.remap import to_layout
from hipkin_core.stages import (
    HIP_KNEE_JOINTS,
    Adapter,
    Detector,
    Lifter,
    MonocularPose3D,
    Pose2D,
    SensorSource,
    SubjectTracker,
)
from hipkin_core.testing import data
from hipkin_core.video import check_image
from hipkin_plugins.angles.extractors import SagittalAngles
from hipkin_plugins.estimators.ridge import RidgeEstimator
from hipkin_plugins.filters.butterworth import ButterworthFilter

# --------------------------------------------------------------------------------------------- filters


class MutatingFilter(ButterworthFilter):
    def filter_array(self, values, times):
        out = super().filter_array(values, times)
        values[:] = out  # writes into the caller's array
        return out


class NondeterministicFilter(ButterworthFilter):
    def filter_array(self, values, times):
        return super().filter_array(values, times) + np.random.default_rng().normal(0, 1e-9, values.shape)


class GapFillingFilter(ButterworthFilter):
    def filter_array(self, values, times):
        out = super().filter_array(values, times)
        return np.where(np.isnan(out), 0.0, out)


class OffsetFilter(ButterworthFilter):
    def filter_array(self, values, times):
        return super().filter_array(values, times) + 0.5


class PassThroughFilter(ButterworthFilter):
    def filter_array(self, values, times):
        return np.array(values)


class MisnamedExclusiveFilter(ButterworthFilter):
    exclusive_params = (frozenset({"cutoff_hz", "window_s"}),)  # window_s: not a Butterworth parameter


# ---------------------------------------------------------------------------------------------- angles


class WrongColumnsAngles(SagittalAngles):
    def extract(self, keypoints):
        out = super().extract(keypoints)
        return JointAngles(out.values, out.times, columns=("a", "b", "c", "d"))


class WrongSignAngles(SagittalAngles):
    def extract(self, keypoints):
        out = super().extract(keypoints)
        return out.replace(values=-out.values)


class AnyInputAngles(SagittalAngles):
    def check_input(self, keypoints):
        pass

    def extract(self, keypoints):
        if isinstance(keypoints, Keypoints3D):
            return super().extract(keypoints)
        return JointAngles(np.zeros((len(keypoints), 4)), keypoints.times)


# ------------------------------------------------------------------------------------------ estimators

#: Small ridge features: fits in milliseconds, still learns the kit's synthetic data.
FAST = {"alpha": 1.0, "lags": (0, 3, 9), "windows": (5,)}
LEFT_THIGH = tuple(c for c in IMU_CHANNELS if c.startswith("left_thigh_"))
THIGHS = tuple(c for c in IMU_CHANNELS if "_thigh_" in c)


class StreamingDriftRidge(RidgeEstimator):
    def step(self, values):
        return super().step(values) + 0.01


class ForgetfulRidge(RidgeEstimator):
    @classmethod
    def load(cls, path):
        model = super().load(path)
        model.intercept_ = np.zeros_like(model.intercept_)
        return model


class UnseededRidge(RidgeEstimator):
    def fit(self, sessions):
        super().fit(sessions)
        self.coef_ = self.coef_ + np.random.default_rng().normal(0, 0.05, self.coef_.shape)
        return self


class PermissiveRidge(RidgeEstimator):
    def check_compatible(self, recording):
        pass

    def predict(self, recording):
        try:
            return super().predict(recording)
        except ValidationError:
            return JointAngles(np.zeros((len(recording), 4)), recording.times, warmup=self.warmup_mask(len(recording)))


class DroppedParamRidge(RidgeEstimator):
    """Leaves ``channels`` out of get_params: a 6-channel model would be cloned as an 18-channel one."""

    def get_params(self):
        params = super().get_params()
        del params["channels"]
        return params


class ShortSightedRidge(RidgeEstimator):
    """Claims that an output depends on the current sample only, while its lags reach 9 samples back."""

    @property
    def receptive_field(self) -> int:
        return 1


class UnrecognisingRidge(RidgeEstimator):
    """Never recognises a model file, not even its own."""

    @classmethod
    def can_load(cls, path) -> bool:
        return False


class LyingHeaderRidge(RidgeEstimator):
    """Its model header claims another sample rate than the model runs at."""

    def model_header(self):
        header = super().model_header()
        return header.model_copy(update={"rate_hz": header.rate_hz * 2})


class TrustingRidge(RidgeEstimator):
    """Opts out of the base class's input guard and checks nothing itself: an impossible value goes into
    its history and its predictions."""

    guard_input = False

    def step(self, values):
        return super().step(values)

    def predict(self, recording):
        return super().predict(recording)


class ThighRidge(RidgeEstimator):
    """Uses the 12 thigh channels of the kit's 18 (a subset: no kit tags needed)."""


class FastThighRidge(RidgeEstimator):
    """A 100 Hz model of the left thigh's 6 channels; its kit tags ask for exactly such sessions."""

    def kit_tags(self):
        return {"channels": self.channels, "rate_hz": self.rate_hz}


# -------------------------------------------------------------------------------------------- adapters


def _refit(base, sessions):
    if any(session.labels is None for session in sessions):
        raise ValidationError("RefitAdapter.adapt: every session needs labels; found one without")
    return type(base)(**base.get_params()).fit(list(sessions))


class RefitAdapter(Adapter):
    """Adapts by refitting the base's configuration on the new sessions (a reference adapter)."""

    def adapt(self, base, sessions):
        return _refit(base, sessions)

    def example_base(self):
        return RidgeEstimator(**FAST).fit(data.example_sessions(2, length=600))


class BaselessAdapter(Adapter):
    """Adapts like RefitAdapter but offers the kit no example_base()."""

    def adapt(self, base, sessions):
        return _refit(base, sessions)


# ---------------------------------------------------------------------------------------------- sensors


class BackwardsClockSensor(SensorSource):
    channels = ("pelvis_gyro_z",)
    rate_hz = 50.0

    def get_params(self):
        return {}

    def samples(self):
        for index in range(200):
            yield ImuSample(time=(index - 20 * (index >= 60)) / 50.0, values=np.zeros(1))


class SteadySensor(BackwardsClockSensor):
    kit_tags = {"channels": ("pelvis_gyro_z",), "rate_hz": 50.0}

    def samples(self):
        for index in range(200):
            yield ImuSample(time=index / 50.0, values=np.full(1, 0.1 * index))


class MislabelledSensor(SteadySensor):
    """Its kit tags say 100 Hz; it delivers 50 Hz."""

    kit_tags = {"channels": ("pelvis_gyro_z",), "rate_hz": 100.0}


# -------------------------------------------------------------------------------------------- detectors


class ThresholdDetector(Detector):
    """People are upright groups of bright pixels: one box per connected group taller than wide, scored by
    how much of its box it fills."""

    kit_tags = {"person_only": True}

    def __init__(self, *, threshold: int = 150, min_pixels: int = 30) -> None:
        self.threshold = threshold
        self.min_pixels = min_pixels

    def _regions(self, image):
        mask = check_image(image, type(self).__name__).min(axis=2) > self.threshold
        labels, _ = ndimage.label(mask)
        for region in ndimage.find_objects(labels):
            rows, cols = region
            pixels = int(mask[region].sum())
            if pixels >= self.min_pixels:
                yield (cols.start, rows.start, cols.stop, rows.stop), pixels / mask[region].size

    def _keep(self, box) -> bool:
        return box[3] - box[1] > box[2] - box[0]

    def detect(self, image, time=0.0):
        found = [(box, score) for box, score in self._regions(image) if self._keep(box)]
        return Detections(
            np.array([b for b, _ in found], dtype=np.float64).reshape(-1, 4),
            np.array([s for _, s in found]),
            (image.shape[1], image.shape[0]),
            time,
        )


class StampingDetector(ThresholdDetector):
    """Stamps a (dim) frame counter into the corner of every image it is given."""

    def detect(self, image, time=0.0):
        out = super().detect(image, time)
        image[0, 0] = 7
        return out


class AnyBlobDetector(ThresholdDetector):
    """Tagged person-only, but boxes every bright group — the bar too."""

    def _keep(self, box) -> bool:
        return True


# --------------------------------------------------------------------------------------------- trackers


def _iou(a, b) -> float:
    inter = max(min(a[2], b[2]) - max(a[0], b[0]), 0) * max(min(a[3], b[3]) - max(a[1], b[1]), 0)
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


class OverlapTracker(SubjectTracker):
    """Starts on the largest box, then follows the box that overlaps the last one most (NaN if none does)."""

    def __init__(self, *, min_iou: float = 0.2) -> None:
        self.min_iou = min_iou

    def _choose(self, item: Detections, last):
        if not len(item):
            return None
        if last is None:
            areas = (item.boxes[:, 2] - item.boxes[:, 0]) * (item.boxes[:, 3] - item.boxes[:, 1])
            return int(np.argmax(areas))
        overlaps = [_iou(box, last) for box in item.boxes]
        best = int(np.argmax(overlaps))
        return best if overlaps[best] >= self.min_iou else None

    def track(self, detections):
        boxes = np.full((len(detections), 4), np.nan)
        scores = np.zeros(len(detections))
        last = None
        for t, item in enumerate(detections):
            chosen = self._choose(item, last)
            if chosen is not None:
                boxes[t], scores[t] = item.boxes[chosen], item.scores[chosen]
                last = boxes[t]
        return BoxTrack(boxes, scores, np.array([d.time for d in detections]), detections[0].image_size)


class FirstBoxTracker(OverlapTracker):
    """Takes each frame's first box: jumps to the bystander whenever it is listed first."""

    def _choose(self, item, last):
        return 0 if len(item) else None


# ----------------------------------------------------------------------------------------------- pose2d


class BoxPose2D(Pose2D):
    """A standing figure's keypoints fitted into each box; scores = how bright the box is."""

    output_layouts = ("coco17", "h36m17")

    def __init__(self, *, skeleton: str = "coco17") -> None:
        self.skeleton = skeleton

    @property
    def output_layout(self):
        return self.skeleton

    def estimate(self, image, boxes):
        image = check_image(image, type(self).__name__)
        boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
        out = data.box_keypoints(boxes, self.skeleton)
        bright = image.min(axis=2) > 150
        for n, (x1, y1, x2, y2) in enumerate(boxes.round().astype(int)):
            crop = bright[max(y1, 0) : max(y2, 0), max(x1, 0) : max(x2, 0)]
            out[n, :, 2] = float(crop.mean()) if crop.size else 0.0
        return out


class CropFramePose2D(BoxPose2D):
    """Returns keypoints in the crop's coordinates instead of the image's."""

    def estimate(self, image, boxes):
        out = super().estimate(image, boxes)
        out[..., :2] -= np.asarray(boxes, dtype=np.float64).reshape(-1, 1, 4)[..., :2]
        return out


# ----------------------------------------------------------------------------------------------- lifter


class FlatLifter(Lifter):
    """COCO-17 pixels → H36M-17 metres on a flat plane (the figure's own scale, depth 0)."""

    input_layout = "coco17"
    output_layout = "h36m17"

    def __init__(self, *, pixels_per_metre: float = 400.0) -> None:
        self.pixels_per_metre = pixels_per_metre

    def _coco(self, keypoints: Keypoints2D) -> np.ndarray:
        missing = keypoints.layout.missing(COCO17.joints)
        if missing:
            raise LayoutMismatchError(
                f"FlatLifter lifts coco17 keypoints; found layout {keypoints.layout.name}, which lacks {missing}"
            )
        return to_layout(keypoints, COCO17).xy

    def lift(self, keypoints):
        xy = self._coco(keypoints) / self.pixels_per_metre
        flat = Keypoints3D(
            np.concatenate([xy, np.zeros(xy.shape[:2] + (1,))], axis=2),
            COCO17,
            fps=keypoints.fps,
            times=keypoints.times,
        )
        joints = {j: flat.joint(j) for j in H36M17.joints if COCO17.provides(j)}
        joints["spine"] = (joints["pelvis"] + joints["thorax"]) / 2
        joints["neck"] = (joints["thorax"] + joints["head"]) / 2
        return Keypoints3D(
            np.stack([joints[j] for j in H36M17.joints], axis=1), H36M17, fps=keypoints.fps, times=keypoints.times
        )


class IndexLifter(FlatLifter):
    """Reads the first 17 keypoints by position, whatever layout they come in."""

    def _coco(self, keypoints):
        xy = np.full((len(keypoints), COCO17.num_joints, 2), np.nan)
        count = min(COCO17.num_joints, keypoints.layout.num_joints)
        xy[:, :count] = keypoints.xy[:, :count]
        return xy


# ----------------------------------------------------------------------------------------------- pose3d


class BoxPose3D(MonocularPose3D):
    """Frames → 3D: the box-fitted figure of every tracked frame, 4 m in front of the camera."""

    output_layout = "h36m17"

    def __init__(self, *, pixels_per_metre: float = 100.0) -> None:
        self.pixels_per_metre = pixels_per_metre

    def _pose(self, image, box) -> np.ndarray:
        check_image(image, type(self).__name__)
        xy = data.box_keypoints(box[None], H36M17)[0, :, :2] / self.pixels_per_metre
        return np.concatenate([xy, np.full((len(xy), 1), 4.0)], axis=1)

    def estimate_video(self, video, track, keypoints2d=None):
        positions = np.full((len(track), H36M17.num_joints, 3), np.nan)
        for frame in video:
            if frame.index < len(track) and track.found[frame.index]:
                positions[frame.index] = self._pose(frame.image, track.boxes[frame.index])
        return Keypoints3D(positions, H36M17, fps=video.fps, times=track.times)


class HoldLastPose3D(BoxPose3D):
    """Fills the frames where the track is lost with the last pose it saw."""

    def estimate_video(self, video, track, keypoints2d=None):
        out = super().estimate_video(video, track, keypoints2d)
        positions = np.array(out.positions)
        for t in range(1, len(positions)):
            if np.isnan(positions[t]).all():
                positions[t] = positions[t - 1]
        return out.replace(positions=positions)


LEGS7 = KeypointLayout(
    name="fake-legs7",
    joints=("pelvis", *HIP_KNEE_JOINTS),
    description="a frames-to-3D fake's own layout: pelvis and legs",
)


class KeypointDepthPose3D(MonocularPose3D):
    """Frames + the subject's 2D keypoints → 3D legs: the 2D joints in metres at a fixed depth."""

    uses_keypoints2d = True
    keypoints2d_joints = ("pelvis", *HIP_KNEE_JOINTS)
    output_layout = LEGS7

    def __init__(self, *, depth_m: float = 3.0) -> None:
        self.depth_m = depth_m

    def estimate_video(self, video, track, keypoints2d=None):
        if keypoints2d is None:
            raise ValidationError("KeypointDepthPose3D needs the subject's 2D keypoints; found none")
        layout = get_layout(keypoints2d.layout)
        xy = np.stack([layout.track(keypoints2d.xy, j) for j in LEGS7.joints], axis=1) / 100.0
        positions = np.concatenate([xy, np.full(xy.shape[:2] + (1,), self.depth_m)], axis=2)
        positions[~track.found] = np.nan
        return Keypoints3D(positions, LEGS7, fps=video.fps, times=track.times)


# ---------------------------------------------------------------------------------------------- registry

#: Checks that fit a clone: every one of them fails when the kit cannot clone the estimator.
CLONING_ESTIMATOR_CHECKS = (
    "check_estimator_predict_output",
    "check_estimator_learns",
    "check_estimator_deterministic",
    "check_estimator_save_load_round_trip",
    "check_estimator_can_load",
    "check_estimator_streaming_matches_batch",
    "check_estimator_receptive_field",
    "check_estimator_rejects_mismatched_input",
    "check_estimator_label_gaps",
    "check_estimator_model_header",
    "check_estimator_refuses_impossible_values",
)

#: (plugin, the check that must catch it, other checks its defect also breaks)
BROKEN = [
    (MutatingFilter(), "check_filter_no_input_mutation", ()),
    (NondeterministicFilter(), "check_filter_deterministic", ()),
    (GapFillingFilter(), "check_filter_nan_gaps", ()),
    (OffsetFilter(), "check_filter_keeps_constants", ()),
    (PassThroughFilter(), "check_filter_reduces_noise", ()),
    (MisnamedExclusiveFilter(), "check_exclusive_params", ()),
    (WrongColumnsAngles(), "check_angles_output", ("check_angles_recover_sagittal_motion",)),
    (WrongSignAngles(), "check_angles_recover_sagittal_motion", ()),
    (AnyInputAngles(), "check_angles_rejects_other_inputs", ()),
    (StreamingDriftRidge(**FAST), "check_estimator_streaming_matches_batch", ()),
    (ForgetfulRidge(**FAST), "check_estimator_save_load_round_trip", ()),
    (UnseededRidge(**FAST), "check_estimator_deterministic", ()),
    (PermissiveRidge(**FAST), "check_estimator_rejects_mismatched_input", ()),
    (DroppedParamRidge(**FAST, channels=LEFT_THIGH), "check_params_round_trip", CLONING_ESTIMATOR_CHECKS),
    (ShortSightedRidge(**FAST), "check_estimator_receptive_field", ()),
    (UnrecognisingRidge(**FAST), "check_estimator_can_load", ()),
    (LyingHeaderRidge(**FAST), "check_estimator_model_header", ()),
    (TrustingRidge(**FAST), "check_estimator_refuses_impossible_values", ()),
    (
        BaselessAdapter(),
        "check_adapter_example_base",
        (
            "check_adapter_leaves_base_unchanged",
            "check_adapter_learns_the_new_data",
            "check_adapter_rejects_unlabelled_sessions",
        ),
    ),
    (BackwardsClockSensor(), "check_sensor_samples", ()),
    (MislabelledSensor(), "check_sensor_matches_tags", ()),
    (StampingDetector(), "check_detector_no_image_mutation", ()),
    (AnyBlobDetector(), "check_detector_person_only", ()),
    (FirstBoxTracker(), "check_tracker_follows_subject", ()),
    (CropFramePose2D(), "check_pose2d_keypoints_in_boxes", ()),
    (IndexLifter(), "check_lifter_rejects_missing_joints", ()),
    (HoldLastPose3D(), "check_pose3d_nan_where_lost", ()),
]

#: Reference plugins that keep every promise (they pass the whole kit).
GOOD = [
    SteadySensor(),
    RidgeEstimator(**FAST),
    ThighRidge(**FAST, channels=THIGHS),
    FastThighRidge(**FAST, channels=LEFT_THIGH, rate_hz=100.0),
    RefitAdapter(),
    ThresholdDetector(),
    OverlapTracker(),
    BoxPose2D(),
    BoxPose2D(skeleton="h36m17"),
    FlatLifter(),
    BoxPose3D(),
    KeypointDepthPose3D(),
]
