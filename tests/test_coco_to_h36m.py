"""COCO-17 → H36M-17 by joint name: the coco17 layout derives spine and neck (mmpose's rule), so COCO
keypoints remap onto the H36M order and a COCO pose model can feed a lifter trained on H36M-ordered 2D
(VideoPose3D's CPN checkpoint, here a random-weight one saved in the official layout)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest

from hipkin_core.containers import Keypoints2D, Keypoints3D
from hipkin_core.errors import LayoutMismatchError
from hipkin_core.layouts import COCO17, H36M17, KeypointLayout
from hipkin_core.remap import to_layout
from hipkin_core.testing import data


def _coco(seed: int = 0, length: int = 12) -> Keypoints2D:
    rng = np.random.default_rng(seed)
    values = np.concatenate(
        [rng.uniform(100, 900, (length, COCO17.num_joints, 2)), rng.uniform(0.2, 1.0, (length, COCO17.num_joints, 1))],
        axis=-1,
    )
    return Keypoints2D(values, COCO17, fps=30.0, image_size=(1000, 1000))


def _at(kp: Keypoints2D, joint: str) -> np.ndarray:
    return kp.values[:, kp.layout.index(joint)]


def test_coco_provides_every_h36m_joint():
    assert COCO17.missing(H36M17.joints) == []


def test_derived_joints_follow_mmpose_convert_keypoint_definition():
    coco = _coco()
    h36m = to_layout(coco, H36M17)
    assert h36m.layout == H36M17 and h36m.values.shape == (len(coco), 17, 3)
    pelvis = (_at(coco, "left_hip")[:, :2] + _at(coco, "right_hip")[:, :2]) / 2
    thorax = (_at(coco, "left_shoulder")[:, :2] + _at(coco, "right_shoulder")[:, :2]) / 2
    np.testing.assert_allclose(_at(h36m, "pelvis")[:, :2], pelvis)
    np.testing.assert_allclose(_at(h36m, "thorax")[:, :2], thorax)
    np.testing.assert_allclose(_at(h36m, "spine")[:, :2], (pelvis + thorax) / 2)
    np.testing.assert_array_equal(_at(h36m, "neck"), _at(coco, "nose"))  # neck_base = nose, score too
    np.testing.assert_allclose(
        _at(h36m, "head")[:, :2], (_at(coco, "left_ear")[:, :2] + _at(coco, "right_ear")[:, :2]) / 2
    )
    for joint in ("left_hip", "right_knee", "left_ankle", "right_shoulder", "left_elbow", "right_wrist"):
        np.testing.assert_array_equal(_at(h36m, joint), _at(coco, joint))


def test_mmpose_index_table_is_reproduced():
    """upstream-facts §1: H36M [1,2,3,4,5,6,9,11,12,13,14,15,16] ← COCO [12,14,16,11,13,15,0,5,7,9,6,8,10]."""
    coco = _coco(1)
    h36m = to_layout(coco, H36M17)
    h36m_index = [1, 2, 3, 4, 5, 6, 9, 11, 12, 13, 14, 15, 16]
    coco_index = [12, 14, 16, 11, 13, 15, 0, 5, 7, 9, 6, 8, 10]
    np.testing.assert_array_equal(h36m.values[:, h36m_index], coco.values[:, coco_index])


def test_derived_scores_are_the_min_of_their_sources_and_missing_sources_propagate():
    coco = _coco(2)
    values = coco.values.copy()
    values[3, COCO17.index("left_shoulder"), :2] = np.nan
    values[3, COCO17.index("left_shoulder"), 2] = 0.0
    coco = coco.replace(values=values)
    h36m = to_layout(coco, H36M17)
    sources = [COCO17.index(j) for j in ("left_hip", "right_hip", "left_shoulder", "right_shoulder")]
    expected = coco.scores[:, sources].min(axis=1)
    np.testing.assert_allclose(_at(h36m, "spine")[:, 2], expected)
    assert np.isnan(_at(h36m, "spine")[3, :2]).all() and _at(h36m, "spine")[3, 2] == 0.0
    assert np.isnan(_at(h36m, "thorax")[3, :2]).all()
    assert np.isfinite(_at(h36m, "pelvis")[3, :2]).all()  # only the trunk top lost its source


def test_3d_coco_remaps_too():
    kp, _ = data.example_keypoints3d("coco17", length=20)
    h36m = to_layout(kp, H36M17)
    spine = h36m.positions[:, H36M17.index("spine")]
    np.testing.assert_allclose(spine, (kp.joint("pelvis") + kp.joint("thorax")) / 2)
    assert isinstance(h36m, Keypoints3D) and np.isfinite(h36m.positions).all()


def test_a_layout_without_those_sources_is_still_refused_by_name():
    legs = KeypointLayout("legs6", ("left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle"))
    kp = Keypoints2D(np.ones((4, 6, 3)), legs, fps=30.0, image_size=(100, 100))
    with pytest.raises(LayoutMismatchError, match=r"legs6 has no pelvis, spine, thorax, neck, head, left_shoulder"):
        to_layout(kp, H36M17)


def test_the_labelling_chain_accepts_yolo_pose_into_an_h36m_input_videopose3d():
    torch = pytest.importorskip("torch", reason="the videopose3d lifter needs torch: pip install 'hipkin[vision]'")
    from hipkin_core.labelling import LabellingChain
    from hipkin_core.plugins import get_registry
    from hipkin_plugins.lifters.architecture import TemporalConfig
    from hipkin_plugins.lifters.checkpoint import save_official
    from hipkin_plugins.lifters.model import TemporalModel

    registry = get_registry()
    try:
        pose = registry.spec("pose2d", "yolo-pose").create()
    except Exception as error:  # noqa: BLE001 - the reason is shown in the skip
        pytest.skip(f"yolo-pose is not usable here ({error})")
    torch.manual_seed(0)
    state = TemporalModel(TemporalConfig(filter_widths=(3, 3), channels=8)).state_dict()
    # The catalogued CPN file name makes the lifter read its input layout (h36m17) from the catalogue.
    weights = save_official(Path(tempfile.mkdtemp(prefix="hipkin-test-coco-h36m-")) / "pretrained_h36m_cpn.bin", state)
    lifter = registry.spec("lifter", "videopose3d").create(weights=str(weights), flip=False)
    assert lifter.input_layout == H36M17
    chain = LabellingChain(
        detector=registry.spec("detector", "yolov8").create(),
        tracker=registry.spec("tracker", "iou").create(),
        pose2d=pose,
        lifter=lifter,
        angles=registry.spec("angles", "sagittal").create(),
    )
    assert [entry["role"] for entry in chain.describe()] == ["detector", "tracker", "pose2d", "lifter", "angles"]
    # and the remapped COCO keypoints really run through it
    coco, _ = data.example_keypoints2d("coco17", length=30)
    lifted = lifter.lift(to_layout(coco, lifter.input_layout))
    assert lifted.layout == H36M17 and len(lifted) == 30 and np.isfinite(lifted.positions).all()
