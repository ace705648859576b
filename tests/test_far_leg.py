"""The gait-prior fill of the knee hidden at each crossing of the legs (hipkin_core.far_leg, on in the
labelling driver): on the simulator's side views with the confusion measured on the sample clip added
(at each crossing the stance leg drawn towards the swinging one, and the far swinging leg drawn
towards the near stance leg, 60 % at the crossing tapering over ±6 frames = ±0.2 s) it lowers both
knees' error; on exact keypoints it changes nothing; a braced far knee stays braced; a walker who
does not walk is left alone; every fill is reported and lowers the label confidence."""

from __future__ import annotations

import numpy as np
import pytest

from hipkin_core.containers import JointAngles, Keypoints2D
from hipkin_core.errors import ValidationError
from hipkin_core.far_leg import LEFT, RIGHT, FarLegConfig, fill_hidden_leg, thigh_crossings
from hipkin_core.label_confidence import ConfidenceRule, label_confidence, near_side
from hipkin_core.leg_crossing import crossing_frames
from hipkin_core.leg_identity import correct_leg_identity
from hipkin_core.plugins import get_registry
from hipkin_plugins.sensors.simulator.cameras import camera_for_view, error_model_for_view, simulate_keypoints2d

REGISTRY = get_registry()
KNEES = ("left_knee_flexion", "right_knee_flexion")
FORCED = FarLegConfig(confused_deg=-180.0)  # every window re-estimated, whatever the model shows


@pytest.fixture(scope="module")
def walk():
    """Seed 3 (not the study's 100), 12 s at 1 m/s, left side view: left near, right far."""
    trial = REGISTRY.get("sensor", "simulated", protocol="1.0:12", seed=3).trial
    camera = camera_for_view("left-side", trial.subject.height_m)
    ideal = simulate_keypoints2d(trial.motion, camera, None, fps=30.0)
    noisy = simulate_keypoints2d(trial.motion, camera, error_model_for_view("left-side"), fps=30.0, rng=10)
    extractor = REGISTRY.get(
        "angles", "sagittal-2d", facing=REGISTRY.get("angles", "sagittal-2d").resolve_facing(ideal)
    )
    savgol = REGISTRY.get("filter", "savgol", window_s=0.3)
    return ideal, noisy, extractor, savgol


def _confused(keypoints: Keypoints2D, ideal: Keypoints2D, far: str, strength: float = 0.6, half: int = 6):
    """The sample clip's confusion at each true knee crossing: the stance leg's knee and ankle drawn towards
    the swinging leg's, and where the far leg swings, its knee and ankle drawn towards the near stance leg."""
    values, index, xy = keypoints.values.copy(), ideal.layout.index, ideal.xy
    hips = (xy[:, index("left_hip")] + xy[:, index("right_hip")]) / 2
    forward = np.sign(np.nanmedian(np.diff(xy[:, index("nose"), 0])) or 1.0)
    for crossing in crossing_frames(ideal, (index("left_knee"), index("right_knee"))):
        crossing = int(crossing)
        if not half <= crossing < len(ideal) - half - 1:
            continue
        back = {s: -forward * (xy[crossing + 2, index(f"{s}_ankle"), 0] - hips[crossing + 2, 0]
                               - xy[crossing - 2, index(f"{s}_ankle"), 0] + hips[crossing - 2, 0])
                for s in ("left", "right")}  # fmt: skip
        stance = max(back, key=lambda side: back[side])
        swing = "right" if stance == "left" else "left"
        drawn = [(stance, swing)] + ([(swing, stance)] if swing == far else [])
        for frame in range(crossing - half + 1, crossing + half + 1):
            weight = strength * (1 - abs(frame - crossing - 0.5) / (half + 0.5))
            for who, towards in drawn:
                for joint in ("knee", "ankle"):
                    pull = xy[frame, index(f"{towards}_{joint}")] - xy[frame, index(f"{who}_{joint}")]
                    values[frame, index(f"{who}_{joint}"), :2] += weight * pull
    return Keypoints2D(values, keypoints.layout, fps=keypoints.fps, image_size=keypoints.image_size,
                       times=keypoints.times)  # fmt: skip


def _rmse(angles: JointAngles, truth: JointAngles, column: str) -> float:
    return float(np.sqrt(np.nanmean((angles.column(column) - truth.column(column)) ** 2)))


def test_lowers_both_knees_error_under_the_clips_confusion(walk):
    ideal, noisy, extractor, savgol = walk
    truth = savgol.apply(extractor.extract(ideal))
    keypoints, _ = correct_leg_identity(_confused(noisy, ideal, far="right"))
    angles = extractor.extract(keypoints)
    near, _ = near_side(keypoints)
    assert (near == LEFT).mean() > 0.9, "the error model scores the far (right) side lower"
    filled, report = fill_hidden_leg(angles, near)
    assert report.far_side == "right" and 0.9 < report.stride_s < 1.3
    for column in KNEES:
        before, after = _rmse(savgol.apply(angles), truth, column), _rmse(savgol.apply(filled), truth, column)
        assert after < before - 0.5, f"{column}: {before:.2f} -> {after:.2f} deg"
    roles = {(span.column, span.role) for span in report.filled}
    assert {("left_knee_flexion", "stance-bridge"), ("right_knee_flexion", "far-swing")} <= roles
    assert ("left_knee_flexion", "far-swing") not in roles, "the near swing knee is in front: kept"


def test_changes_nothing_on_exact_keypoints_and_little_on_the_simulators_noise(walk):
    ideal, noisy, extractor, savgol = walk
    angles = extractor.extract(ideal)
    filled, report = fill_hidden_leg(angles, LEFT)
    assert report.crossings_s and report.filled == ()
    np.testing.assert_array_equal(filled.values, angles.values)
    truth = savgol.apply(angles)
    plain = extractor.extract(correct_leg_identity(noisy)[0])
    near, _ = near_side(noisy)
    for column in KNEES:
        assert (
            _rmse(savgol.apply(fill_hidden_leg(plain, near)[0]), truth, column)
            < _rmse(savgol.apply(plain), truth, column) + 1.0
        )


def _braced(angles: JointAngles, far: str, range_deg: float) -> JointAngles:
    """``angles`` with the ``far`` knee stiffened to ``range_deg`` (its own course, scaled about its minimum)."""
    values = np.array(angles.values)
    k = angles.columns.index(f"{far}_knee_flexion")
    knee = values[:, k]
    values[:, k] = 5.0 + (knee - np.nanmin(knee)) * range_deg / np.ptp(knee)
    return angles.replace(values=values)


def test_a_braced_far_knee_stays_braced(walk):
    ideal, _, extractor, _ = walk
    braced = _braced(extractor.extract(ideal), "right", 15.0)
    filled, report = fill_hidden_leg(braced, LEFT, FORCED)  # re-estimated even where the model agrees
    far_swings = [span for span in report.filled if span.role == "far-swing"]
    assert len(far_swings) >= 5 and all(span.gain < 0.5 for span in far_swings)
    knee = filled.column("right_knee_flexion")
    assert np.ptp(knee) < 18.0, f"the braced far knee now spans {np.ptp(knee):.1f} deg"
    assert np.nanmax(np.abs(knee - braced.column("right_knee_flexion"))) < 5.0
    assert np.ptp(filled.column("left_knee_flexion")) > 50.0  # the near knee keeps its swing


def test_fills_only_the_far_swing_with_a_near_side_and_none_without_one(walk):
    ideal, _, extractor, _ = walk
    angles = extractor.extract(ideal)
    _, left_near = fill_hidden_leg(angles, LEFT, FORCED)
    _, right_near = fill_hidden_leg(angles, np.full(len(angles), RIGHT), FORCED)
    _, unknown = fill_hidden_leg(angles, 0, FORCED)
    assert {s.column for s in left_near.filled if s.role == "far-swing"} == {"right_knee_flexion"}
    assert {s.column for s in right_near.filled if s.role == "far-swing"} == {"left_knee_flexion"}
    assert unknown.far_side is None and {s.role for s in unknown.filled} == {"stance-bridge"}


def test_thigh_crossings_alternate_and_jitter_counts_once(walk):
    ideal, _, extractor, _ = walk
    angles = extractor.extract(ideal)
    crossings = thigh_crossings(angles, margin_deg=10.0)
    sides = [side for _, side in crossings]
    assert all(a != b for a, b in zip(sides[:-1], sides[1:])), "walking: the swing leg alternates"
    times = np.array([t for t, _ in crossings])
    values = np.array(angles.values)
    rng = np.random.default_rng(0)
    values[:, :2] += rng.normal(0.0, 2.0, (len(angles), 2))  # hip jitter about each crossing
    jittered = thigh_crossings(angles.replace(values=values), margin_deg=10.0)
    assert len(jittered) == len(crossings)
    np.testing.assert_allclose([t for t, _ in jittered], times, atol=0.05)
    gap = (angles.times > 4.0) & (angles.times < 5.0)  # the walker lost for a second: no crossing across it
    values[gap] = np.nan
    across = [t for t, _ in thigh_crossings(angles.replace(values=values), margin_deg=10.0)]
    assert not any(3.9 < t < 5.1 for t in across)
    assert len(across) == len(crossings) - int(((times > 3.9) & (times < 5.1)).sum())


def test_standing_and_short_or_incomplete_input_are_left_alone(walk):
    ideal, _, extractor, _ = walk
    angles = extractor.extract(ideal)
    rng = np.random.default_rng(1)
    standing = angles.replace(values=10.0 + rng.normal(0.0, 1.0, angles.values.shape))
    same, report = fill_hidden_leg(standing, LEFT)
    assert same is standing and "not taken for walking" in report.skipped[0]
    assert fill_hidden_leg(angles, LEFT, FarLegConfig(enabled=False))[1].skipped == ("disabled",)
    knees_only = JointAngles(angles.values[:, 2:], times=angles.times, columns=KNEES)
    assert "needs columns" in fill_hidden_leg(knees_only, LEFT)[1].skipped[0]
    with pytest.raises(ValidationError, match=r"near_side: expected one value or \d+ .* found shape \(5,\)"):
        fill_hidden_leg(angles, np.ones(5))


def test_every_fill_is_reported_and_lowers_the_confidence(walk):
    ideal, noisy, extractor, _ = walk
    keypoints, _ = correct_leg_identity(_confused(noisy, ideal, far="right"))
    angles = extractor.extract(keypoints)
    filled, report = fill_hidden_leg(angles, near_side(keypoints)[0])
    masks = report.masks(filled)
    changed = ~((filled.values == angles.values) | (np.isnan(filled.values) & np.isnan(angles.values)))
    for k, column in enumerate(angles.columns):
        mask = masks.get(column, np.zeros(len(angles), dtype=bool))
        assert not (changed[:, k] & ~mask).any(), f"{column}: changed outside the reported spans"
    assert report.samples_filled == sum(int(m.sum()) for m in masks.values())
    record = report.record()
    assert record["far_side"] == "right" and record["samples_filled"] == report.samples_filled
    assert {"column", "role", "start_frame", "stop_frame", "start_s", "stop_s"} <= set(record["filled"][0])
    plain = label_confidence(keypoints, columns=angles.columns)
    lowered = label_confidence(keypoints, columns=angles.columns, filled=masks, rule=ConfidenceRule(filled_factor=0.5))
    column = report.filled[0].column
    frame = report.filled[0].start_frame
    k = angles.columns.index(column)
    assert lowered.values[frame, k] == pytest.approx(0.5 * plain.values[frame, k])
    untouched = ~masks[column]
    np.testing.assert_allclose(lowered.values[untouched, k], plain.values[untouched, k])
    with pytest.raises(ValidationError, match=r"filled\['left_knee_flexion'\]: expected \d+ frame flags .* \(5,\)"):
        label_confidence(keypoints, columns=angles.columns, filled={"left_knee_flexion": masks[column][:5]})
    with pytest.raises(ValidationError, match=r"filled\['left_ankle'\]: expected one of the columns .* found"):
        label_confidence(keypoints, columns=angles.columns, filled={"left_ankle": masks[column]})


def test_the_driver_fills_reports_and_can_be_switched_off():
    """``LabellingChain`` runs the fill after the angle extractor, before the filter; provenance
    ``far_leg``, ``VideoLabels.far_leg`` and a warning say what it did; ``far_leg.enabled=False`` skips it."""
    import warnings

    from hipkin_core.labelling import HiddenLegWarning, LabellingChain, LabellingConfig, LegSwapWarning
    from tests.fake_vision import BlobDetector, ColourDotPose, walking_video

    video, _, _ = walking_video()
    stages = {
        "detector": BlobDetector(),
        "tracker": REGISTRY.get("tracker", "iou"),
        "pose2d": ColourDotPose(),
        "angles": REGISTRY.get("angles", "sagittal-2d"),
    }
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        labels = LabellingChain(**stages, far_leg=FORCED).run(video)
    assert labels.far_leg is not None and labels.far_leg.filled
    assert labels.provenance["far_leg"]["samples_filled"] == labels.far_leg.samples_filled
    assert issubclass(HiddenLegWarning, LegSwapWarning)  # filters on leg warnings still catch it
    assert any(w.category is HiddenLegWarning and "gait prior" in str(w.message) for w in caught)
    mask = labels.far_leg.masks(labels.angles)[labels.far_leg.filled[0].column]
    assert not np.array_equal(labels.angles.column(labels.far_leg.filled[0].column)[mask],
                              labels.unfiltered.column(labels.far_leg.filled[0].column)[mask])  # fmt: skip
    off = LabellingChain(**stages, far_leg=FarLegConfig(enabled=False)).run(video)
    assert off.far_leg is None and "far_leg" not in off.provenance
    config = LabellingConfig.model_validate(
        {"detector": "yolov8", "pose2d": "yolo-pose", "far_leg": {"enabled": False}}
    )
    assert config.far_leg.enabled is False and LabellingConfig(detector="yolov8", pose2d="yolo-pose").far_leg.enabled
    with pytest.raises(ValidationError, match="LabellingChain.far_leg"):
        LabellingChain(**stages, far_leg={"enabled": False})


def test_works_on_3d_angles_with_the_near_side_from_depth():
    """Model-agnostic: the lifter's camera-frame 3D keypoints give the near side (depth), the ``sagittal``
    extractor the angles; the same confusion, added to the angles, is undone as on 2D."""
    from hipkin_plugins.sensors.simulator.cameras import simulate_keypoints3d

    trial = REGISTRY.get("sensor", "simulated", protocol="1.0:12", seed=4).trial
    camera = camera_for_view("right-side", trial.subject.height_m)
    lifted = simulate_keypoints3d(trial.motion, camera, None, fps=30.0)
    near, cue = near_side(keypoints3d=lifted)
    assert cue == "3d-depth" and (near == RIGHT).mean() > 0.9
    truth = REGISTRY.get("angles", "sagittal").extract(lifted)
    values = np.array(truth.values)
    knee = {LEFT: truth.columns.index("left_knee_flexion"), RIGHT: truth.columns.index("right_knee_flexion")}
    for crossing, swing in thigh_crossings(truth, margin_deg=10.0):
        weight = 0.6 * np.clip(1 - np.abs(truth.times - crossing) / 0.2, 0.0, None)  # ±0.2 s taper
        stance_knee, swing_knee = truth.values[:, knee[-swing]], truth.values[:, knee[swing]]
        values[:, knee[-swing]] += weight * (swing_knee - stance_knee)  # stance drawn to the swing leg
        if swing == LEFT:  # the far leg swings behind the near stance leg
            values[:, knee[swing]] += weight * (stance_knee - swing_knee)
    confused = truth.replace(values=values)
    filled, report = fill_hidden_leg(confused, near)
    assert report.far_side == "left" and any(span.role == "far-swing" for span in report.filled)
    for column in KNEES:
        assert _rmse(filled, truth, column) < 0.6 * _rmse(confused, truth, column), column


def _confuse_angles(truth: JointAngles, far_at) -> JointAngles:
    """``truth`` with the clip's confusion added to the angles at each thigh crossing (±0.2 s taper): the
    stance knee drawn 60 % to the swing knee, and where the far leg (``far_at(time)``) swings, its knee
    drawn 60 % to the near stance knee."""
    values = np.array(truth.values)
    knee = {LEFT: truth.columns.index("left_knee_flexion"), RIGHT: truth.columns.index("right_knee_flexion")}
    for crossing, swing in thigh_crossings(truth, margin_deg=10.0):
        weight = 0.6 * np.clip(1 - np.abs(truth.times - crossing) / 0.2, 0.0, None)
        stance_knee, swing_knee = truth.values[:, knee[-swing]], truth.values[:, knee[swing]]
        values[:, knee[-swing]] += weight * (swing_knee - stance_knee)
        if swing == far_at(crossing):
            values[:, knee[swing]] += weight * (stance_knee - swing_knee)
    return truth.replace(values=values)


def test_a_near_side_that_flips_mid_clip_fills_each_half_on_its_own_far_leg(walk):
    """A there-and-back walk: the near side flips at the turn. Each crossing's far side comes from its own
    window, so both halves are filled on their far leg; the crossing at the flip is mixed, and reported."""
    ideal, _, extractor, _ = walk
    truth = extractor.extract(ideal)
    flip = [c for c, _ in thigh_crossings(truth, margin_deg=10.0) if c > 6.0][0]  # the turn, at a crossing
    near = np.where(truth.times < flip, LEFT, RIGHT)
    confused = _confuse_angles(truth, lambda t: RIGHT if t < flip else LEFT)
    filled, report = fill_hidden_leg(confused, near)
    assert report.far_side == "mixed"
    far_swings = {(span.column, span.stop_s < flip) for span in report.filled if span.role == "far-swing"}
    assert far_swings == {("right_knee_flexion", True), ("left_knee_flexion", False)}
    assert any(f"crossing at {flip:.3f} s: near side mixed" in note for note in report.skipped)
    for half in (truth.times < flip - 0.5, truth.times > flip + 0.5):
        for column in KNEES:
            error = {name: np.sqrt(np.nanmean((a.column(column) - truth.column(column))[half] ** 2))
                     for name, a in (("before", confused), ("after", filled))}  # fmt: skip
            assert error["after"] < 0.6 * error["before"], f"{column}: {error}"


def _span_of(report, role: str, column: str):
    return next(span for span in report.filled if span.role == role and span.column == column)


def test_every_window_left_alone_is_reported(walk):
    """No near side, a near side unknown in a window, and a window where the model lost the knee
    (all NaN, e.g. frames a 3D model dropped) are each named in ``skipped``, never passed over silently."""
    ideal, _, extractor, _ = walk
    angles = extractor.extract(ideal)
    crossings = len(thigh_crossings(angles, margin_deg=10.0))
    assert "no near side" in fill_hidden_leg(angles, None, FORCED)[1].skipped[0]
    unknown = fill_hidden_leg(angles, np.zeros(len(angles), dtype=np.int8), FORCED)[1]
    assert sum("near side unknown" in note for note in unknown.skipped) >= crossings - 2  # all but the edges
    _, forced = fill_hidden_leg(angles, LEFT, FORCED)
    for role, column in (("far-swing", "right_knee_flexion"), ("stance-bridge", "left_knee_flexion")):
        span = _span_of(forced, role, column)
        values = np.array(angles.values)
        values[span.start_frame : span.stop_frame + 1, angles.columns.index(column)] = np.nan
        filled, report = fill_hidden_leg(angles.replace(values=values), LEFT, FORCED)
        assert not any(s.start_frame == span.start_frame and s.column == column for s in report.filled)
        assert [note for note in report.skipped if f"no model value in the window for the {column}" in note], (
            report.skipped
        )
        assert np.isnan(filled.column(column)[span.start_frame : span.stop_frame + 1]).all()


def test_a_slow_walk_with_small_hip_excursions_still_crosses():
    """The passage allowed from one margin to the other scales with the stride (``max_pass``): a 2.4 s
    stride whose thighs part by only ±12° takes 0.75 s between the ±10° margins, and is still walking."""
    times = np.arange(0.0, 24.0, 1 / 30)
    phase = 2 * np.pi * times / 2.4
    values = np.stack([6 * np.sin(phase), -6 * np.sin(phase), 30 + 25 * np.sin(phase), 30 - 25 * np.sin(phase)], 1)
    angles = JointAngles(values, times=times, columns=("left_hip_flexion", "right_hip_flexion", *KNEES))
    _, report = fill_hidden_leg(angles, LEFT)
    assert report.stride_s == pytest.approx(2.4, abs=0.05) and len(report.crossings_s) >= 18, report.skipped
    assert len(thigh_crossings(angles, margin_deg=10.0)) == 0, "a fixed 0.5 s passage would see none"


def test_the_config_refuses_reversed_stride_bounds_and_out_of_range_values():
    import pydantic

    with pytest.raises(pydantic.ValidationError, match=r"min_stride_s \(2.0\) must be below max_stride_s \(1.0\)"):
        FarLegConfig(min_stride_s=2.0, max_stride_s=1.0)
    for field, value in (("confused_deg", 400.0), ("confused_deg", -181.0), ("max_pass", 0.8), ("max_pass", 0.0)):
        with pytest.raises(pydantic.ValidationError, match=field):
            FarLegConfig(**{field: value})
