"""Review fixes in the labelling driver (issue 13): no 3D pose where nobody was seen, and dropped or uneven
frames filtered on the nominal grid instead of refused. Toy models on a rendered walk (fast)."""

from __future__ import annotations

import numpy as np
import pytest

from hipkin_core.containers import JointAngles, Keypoints2D
from hipkin_core.errors import ValidationError
from hipkin_core.far_leg import FarLegConfig
from hipkin_core.frame_grid import filter_on_grid, frame_timing, from_grid, to_grid
from hipkin_core.labelling import FrameTimingWarning, LabellingChain
from hipkin_core.plugins import get_registry
from hipkin_core.video import ArrayVideo
from tests.fake_vision import BlobDetector, ColourDotPose, DepthLifter, walking_video


class HoldingLifter(DepthLifter):
    """The toy lifter with VideoPose3D's ``missing="interpolate"``: 2D keypoints missing in a frame are
    interpolated over time and held at the ends before lifting, so every frame gets a pose."""

    def lift(self, keypoints: Keypoints2D) -> object:
        values = np.array(keypoints.values)
        frames = np.arange(len(values))
        for joint in range(values.shape[1]):
            for axis in range(2):
                column = values[:, joint, axis]
                seen = np.isfinite(column)
                if seen.any():
                    values[:, joint, axis] = np.interp(frames, frames[seen], column[seen])
        return super().lift(keypoints.replace(values=values))


def chain(**stages) -> LabellingChain:
    registry = get_registry()
    defaults = {
        "detector": BlobDetector(),
        "tracker": registry.get("tracker", "iou"),
        "pose2d": ColourDotPose(),
        "angles": registry.get("angles", "sagittal"),
        "filter": registry.get("filter", "savgol"),
    }
    return LabellingChain(**{**defaults, **stages})


def test_a_lifter_that_fills_frames_gives_no_angles_where_nobody_was_detected():
    video, _, _ = walking_video(lost=slice(40, 50))
    labels = chain(lifter=HoldingLifter()).run(video)
    assert not labels.track.found[40:50].any()
    assert np.isnan(labels.keypoints3d.positions[40:50]).all()
    assert np.isnan(labels.angles.values[40:50]).all() and np.isnan(labels.unfiltered.values[40:50]).all()
    assert (labels.keypoints3d.scores is None) or (labels.keypoints3d.scores[40:50] == 0).all()
    assert np.isfinite(labels.angles.values[:35]).mean() > 0.9, "the frames with the subject lost their poses"


def test_frames_with_an_interpolated_box_keep_the_lifters_poses():
    video, _, _ = walking_video(lost=slice(40, 50))
    tracker = get_registry().get("tracker", "iou", max_gap_s=0.5)
    labels = chain(tracker=tracker, lifter=HoldingLifter()).run(video)
    assert labels.track.interpolated[40:50].all()
    assert np.isfinite(labels.keypoints3d.positions[40:50]).all()


def dropped_frames_video(drop: list[int], length: int = 90) -> tuple[ArrayVideo, np.ndarray, np.ndarray]:
    """The walk with the frames ``drop`` left out (as a recorder that drops frames), and the true angles."""
    video, truth, _ = walking_video(length)
    keep = np.setdiff1d(np.arange(length), drop)
    return ArrayVideo(video.frames[keep], video.fps, times=video.times[keep], source="dropped"), truth[keep], keep


def test_a_dropped_frame_is_a_gap_for_the_filter_not_a_failure():
    video, truth, keep = dropped_frames_video([45])
    with pytest.warns(FrameTimingWarning, match=r"dropped: .*frames dropped: 1 \(1 gap\)"):
        labels = chain(lifter=DepthLifter(), far_leg=FarLegConfig(enabled=False)).run(video)
    assert len(labels.angles) == len(keep)
    np.testing.assert_array_equal(labels.angles.times, video.times)  # on the video's own times
    timing = labels.provenance["frame_timing"]
    assert (timing["uniform"], timing["dropped_steps"], timing["rows_inserted"], timing["uneven_steps"]) == (
        False, 1, 1, 0
    )  # fmt: skip
    assert timing["nominal_fps"] == pytest.approx(30.0)
    error = np.sqrt(np.nanmean((labels.angles.values - truth) ** 2, axis=0))
    assert error.max() < 2.0, error
    # each side of the gap is filtered on its own: the same as filtering the two runs apart
    savgol = get_registry().get("filter", "savgol")
    first = labels.unfiltered.replace(values=labels.unfiltered.values[:45], times=video.times[:45], warmup=None)
    before = savgol.apply(first)
    np.testing.assert_allclose(labels.angles.values[:45], before.values, equal_nan=True)


def test_uniform_frames_are_filtered_as_they_are_and_recorded_uniform():
    video, _, _ = walking_video(60)
    labels = chain(lifter=DepthLifter(), far_leg=FarLegConfig(enabled=False)).run(video)
    direct = get_registry().get("filter", "savgol").apply(labels.unfiltered)
    np.testing.assert_array_equal(labels.angles.values, direct.values)
    assert labels.provenance["frame_timing"]["uniform"] is True


def test_uneven_steps_are_interpolated_onto_the_grid_and_read_back_at_the_frames():
    times = np.arange(40) / 30.0
    times[20:] += 0.4 / 30.0  # one step of 1.4 nominal steps: no whole multiple
    timing = frame_timing(times)
    assert timing.uneven_steps == 1 and timing.dropped_steps == 0
    assert timing.nominal_step_s == pytest.approx(1 / 30.0)
    line = 3.0 * times[:, None]  # a straight line: every linear step is exact on it
    grid = to_grid(timing, line)
    np.testing.assert_allclose(grid[:, 0], 3.0 * timing.grid_times, atol=1e-9)
    np.testing.assert_allclose(from_grid(timing, grid, line), line, atol=1e-9)
    angles = JointAngles(np.repeat(line, 4, axis=1), times)
    filtered = filter_on_grid(get_registry().get("filter", "savgol").apply, angles, timing)
    assert np.isfinite(filtered.values).all()
    np.testing.assert_allclose(filtered.values, angles.values, atol=1e-6)  # savgol keeps a line


def test_a_long_uneven_step_is_a_gap_and_an_unreachable_frame_keeps_its_own_value():
    times = np.concatenate([np.arange(10), 13.5 + np.arange(10)]) / 30.0  # 4.5 nominal steps: a hole
    timing = frame_timing(times)
    values = np.arange(20.0)[:, None]
    grid = to_grid(timing, values)
    assert np.isnan(grid[10:13]).all()
    back = from_grid(timing, grid, values)
    assert back[10, 0] == values[10, 0], "the first frame after the hole has no grid row and keeps its value"
    np.testing.assert_allclose(back, values, atol=1e-9)


def test_a_filter_that_still_refuses_names_the_video_and_the_way_out():
    class Refusing:
        def apply(self, series):
            raise ValidationError("Refusing.filter_array: times: no")

    from hipkin_core.labelling import ChainStage

    video, _, _ = walking_video(20)
    built = chain(lifter=DepthLifter())
    built.stages["filter"] = ChainStage("filter", Refusing())  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match=r"walking video: the filter Refusing refused the angles.*--filter none"):
        built.run(video)
