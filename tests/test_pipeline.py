import numpy as np
import pytest

from hipkin_core import Keypoints2D, Keypoints3D, LayoutMismatchError, Lifter, ValidationError
from hipkin_core.pipeline import Pipeline
from hipkin_core.plugins import get_registry
from hipkin_core.stages import port
from hipkin_core.testing import data
from hipkin_plugins.angles.extractors import Sagittal2DAngles, SagittalAngles
from hipkin_plugins.filters.savgol import SavitzkyGolayFilter


class H36MInputLifter(Lifter):
    """A lifter consuming H36M-ordered 2D keypoints (like VideoPose3D's CPN checkpoint)."""

    input_layout = "h36m17"
    output_layout = "h36m17"

    def lift(self, keypoints: Keypoints2D) -> Keypoints3D:
        xy = keypoints.xy / 400.0
        positions = np.concatenate([xy, np.zeros(xy.shape[:2] + (1,))], axis=2)
        return Keypoints3D(positions, "h36m17", fps=keypoints.fps, times=keypoints.times)


def test_keypoints_to_filtered_angles():
    kp, truth = data.example_keypoints3d("h36m17", length=150)
    pipeline = Pipeline(SagittalAngles(), SavitzkyGolayFilter(), input=port("keypoints3d", "h36m17"))
    angles = pipeline.run(kp)
    assert np.abs(angles.values - truth).max() < 1.0
    assert pipeline.output.kind == "angles" and len(pipeline) == 2


def test_mismatched_layouts_name_both_sides():
    from hipkin_core.layouts import KeypointLayout

    legs = KeypointLayout(
        name="legs6", joints=("left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle")
    )
    with pytest.raises(
        LayoutMismatchError,
        match=r"keypoints2d\[legs6\].*H36MInputLifter.*needs joints pelvis, spine, thorax, neck, head.*'legs6'",
    ):
        Pipeline(H36MInputLifter(), input=port("keypoints2d", legs))


def test_coco17_feeds_an_h36m_input_lifter_by_derived_joints():
    """coco17 derives spine and neck (mmpose's COCO -> H36M rule), so an H36M-input lifter composes."""
    pipeline = Pipeline(H36MInputLifter(), input=port("keypoints2d", "coco17"))
    assert pipeline.output.kind == "keypoints3d"


def test_mismatched_kinds_are_refused():
    with pytest.raises(LayoutMismatchError, match=r"SagittalAngles.*produces angles.*Sagittal2DAngles"):
        Pipeline(SagittalAngles(), Sagittal2DAngles())


def test_filters_pass_their_input_port_through():
    pipeline = Pipeline(SavitzkyGolayFilter(), SagittalAngles(), input=port("keypoints3d", "coco17"))
    assert pipeline.output.kind == "angles"


def test_run_checks_the_data_against_the_first_stage():
    kp2d, _ = data.example_keypoints2d("coco17")
    with pytest.raises(LayoutMismatchError, match="the given data"):
        Pipeline(SagittalAngles()).run(kp2d)


def test_from_names_uses_the_registry():
    pipeline = Pipeline.from_names([("angles", "sagittal-2d"), ("filter", "butterworth", {"cutoff_hz": 5.0})])
    kp2d, truth = data.example_keypoints2d("coco17", length=200)
    assert np.abs(pipeline.run(kp2d).values - truth)[20:-20].max() < 2.0
    assert get_registry().spec("angles", "sagittal-2d").consumes == "keypoints2d"


def test_empty_and_non_stage_pipelines_are_refused():
    with pytest.raises(ValidationError, match="at least one stage"):
        Pipeline()
    with pytest.raises(ValidationError, match="not a hipkin stage"):
        Pipeline(object())


def test_a_filter_composes_in_front_of_anything():
    pipeline = Pipeline(SavitzkyGolayFilter(), SagittalAngles())
    kp, truth = data.example_keypoints3d("h36m17", length=150)
    assert np.abs(pipeline.run(kp).values - truth).max() < 1.0


def test_extractors_take_any_layout_that_names_their_joints():
    kp, truth = data.example_keypoints3d(data.KIT_SHUFFLED, length=120)
    angles = Pipeline(SagittalAngles(), input=port("keypoints3d", data.KIT_SHUFFLED)).run(kp)
    assert np.abs(angles.values - truth).max() < 1.0


def test_a_lifter_receives_its_own_layout_remapped_by_name():
    kp2d, _ = data.example_keypoints2d(data.KIT_SHUFFLED, length=30)
    seen = []

    class Recording(H36MInputLifter):
        def lift(self, keypoints):
            seen.append(keypoints.layout.name)
            return super().lift(keypoints)

    Pipeline(Recording()).run(kp2d)
    assert seen == ["h36m17"]


def test_joint_needs_are_named_when_a_layout_lacks_them():
    from hipkin_core.layouts import KeypointLayout

    legs = KeypointLayout(name="legs-only", joints=("left_hip", "right_hip", "left_knee", "right_knee"))
    with pytest.raises(LayoutMismatchError, match=r"needs joints pelvis, spine\|thorax, left_ankle, right_ankle"):
        Pipeline(SagittalAngles(), input=port("keypoints3d", legs))


def test_stages_that_are_not_data_steps_are_refused_with_the_way_to_use_them():
    from hipkin_core.plugins import get_registry

    with pytest.raises(ValidationError, match=r"sensor stage; record from it first"):
        Pipeline(get_registry().get("sensor", "simulated"), get_registry().get("estimator", "ridge"))
    with pytest.raises(ValidationError, match=r"tracker stage; video stages run in .*LabellingChain"):
        Pipeline(get_registry().get("tracker", "iou"))
