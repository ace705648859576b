"""The ``blazepose-*`` pose2d stages (BlazePose GHUM landmark models on LiteRT) and their weights.

Geometry and decoding are checked on their own (regions, heatmap refinement); the stages on the real
files, which ``make install`` takes from the npm package that ships them (``hipkin models download
blazepose-lite --from npm``): the pose2d contract kit on ``blazepose-lite``, people found in
ultralytics' bus.jpg, boxes outside the frame, refused parameters and files. Those tests skip, saying
so, where the files or the interpreter are absent.
"""

from __future__ import annotations

import copy
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from hipkin_core.errors import ValidationError
from hipkin_core.plugins import get_registry
from hipkin_core.weights import MissingWeightsError, locate
from hipkin_plugins.pose2d import blazepose_roi as roi

cv2 = pytest.importorskip("cv2", reason="the BlazePose stages warp their regions with OpenCV")


# ------------------------------------------------------------------------------------- geometry


@pytest.mark.parametrize("rotation", [0.0, 0.4, -2.0])
def test_the_two_region_matrices_are_inverse_and_the_centre_maps_to_the_centre(rotation):
    region = roi.Region(300.0, 200.0, 180.0, rotation)
    forward, back = region.crop_to_frame(), region.frame_to_crop()
    np.testing.assert_allclose(roi.to_frame(np.array([[128.0, 128.0]]), region), [[300.0, 200.0]], atol=1e-9)
    point = np.array([10.0, 250.0, 1.0])
    np.testing.assert_allclose(back @ np.append(forward @ point, 1.0), point[:2], atol=1e-9)
    corners = roi.to_frame(np.array([[0.0, 0.0], [256.0, 0.0]]), region)
    assert math.isclose(float(np.linalg.norm(corners[1] - corners[0])), 180.0, rel_tol=1e-9)


def test_the_alignment_region_is_upright_when_the_body_circle_point_is_above_the_hips():
    region = roi.region_of_alignment(np.array([400.0, 500.0]), np.array([400.0, 300.0]))
    assert region is not None and abs(region.rotation) < 1e-12
    assert (region.cx, region.cy) == (400.0, 500.0) and math.isclose(region.side, 2 * 200 * 1.25)
    leaning = roi.region_of_alignment(np.array([0.0, 0.0]), np.array([100.0, 0.0]))  # the body points right
    assert leaning is not None and math.isclose(leaning.rotation, math.pi / 2)
    # upright in the crop: the body circle point straight above the hips' centre
    top = roi.to_frame(np.array([[128.0, 128.0 - 256 / 2.5]]), leaning)
    np.testing.assert_allclose(top, [[100.0, 0.0]], atol=1e-9)
    assert roi.region_of_alignment(np.array([5.0, 5.0]), np.array([5.2, 5.0])) is None  # degenerate


def test_the_box_region_is_an_upright_square_on_the_box_centre():
    region = roi.region_of_box(np.array([100.0, 50.0, 140.0, 250.0]), 1.5)
    assert (region.cx, region.cy, region.side, region.rotation) == (120.0, 150.0, 300.0, 0.0)


def test_warp_takes_the_region_as_the_network_input():
    image = np.zeros((400, 600, 3), np.uint8)
    image[190:210, 290:310] = 255  # a white square on the region's centre
    crop = roi.warp(image, roi.Region(300.0, 200.0, 256.0))
    assert crop.shape == (256, 256, 3) and crop.dtype == np.float32 and crop.max() <= 1.0
    assert crop[128, 128].min() == 1.0 and crop[20, 20].max() == 0.0
    outside = roi.warp(image, roi.Region(-500.0, -500.0, 100.0))
    assert outside.max() == 0.0  # black beyond the frame


def test_heatmap_refinement_moves_a_landmark_to_its_confident_peak_and_leaves_unsure_ones():
    heatmaps = np.full((64, 64, 3), -10.0)
    heatmaps[20, 30, 0] = 10.0  # landmark 0: one confident cell at column 30, row 20
    heatmaps[40, 10, 1] = -1.0  # landmark 1: nothing reaches 0.5
    xy = np.array([[31.5 * 4, 21.0 * 4], [10.0 * 4, 40.0 * 4], [999.0, 5.0]])
    refined = roi.refine_from_heatmaps(xy, heatmaps)
    np.testing.assert_allclose(refined[0], [30 * 4, 20 * 4], atol=0.05)
    np.testing.assert_array_equal(refined[1:], xy[1:])  # unsure, and outside the heatmap


def test_a_region_agrees_with_the_box_while_its_centre_is_inside_and_its_side_within_half_to_twice():
    box = np.array([100.0, 100.0, 200.0, 400.0])
    first = roi.region_of_box(box, 1.5)  # side 450
    assert roi.agrees_with_box(roi.Region(150.0, 260.0, 450.0), first, box)
    assert roi.agrees_with_box(roi.Region(199.0, 101.0, 230.0), first, box)
    assert not roi.agrees_with_box(roi.Region(210.0, 260.0, 450.0), first, box)  # centre right of the box
    assert not roi.agrees_with_box(roi.Region(150.0, 90.0, 450.0), first, box)  # centre above it
    assert not roi.agrees_with_box(roi.Region(150.0, 260.0, 220.0), first, box)  # under half the side
    assert not roi.agrees_with_box(roi.Region(150.0, 260.0, 910.0), first, box)  # over twice


@pytest.mark.parametrize("rotation", [0.0, 0.4])
def test_masking_blacks_the_input_outside_the_grown_box_and_keeps_it_inside(rotation):
    image = np.full((400, 600, 3), 200, np.uint8)
    region = roi.Region(300.0, 200.0, 300.0, rotation)
    box = np.array([260.0, 100.0, 340.0, 300.0])
    crop = roi.warp(image, region)
    masked = roi.mask_outside(crop, region, box, 1.25)
    assert masked.shape == crop.shape and masked.dtype == crop.dtype
    to_frame = region.crop_to_frame()
    rows, cols = np.mgrid[0:256:4, 0:256:4]
    points = np.column_stack([cols.ravel() + 0.5, rows.ravel() + 0.5])
    frame = points @ to_frame[:, :2].T + to_frame[:, 2]
    inside = (np.abs(frame[:, 0] - 300) < 0.95 * 50) & (np.abs(frame[:, 1] - 200) < 0.95 * 125)
    outside = (np.abs(frame[:, 0] - 300) > 1.05 * 50) | (np.abs(frame[:, 1] - 200) > 1.05 * 125)
    values = masked[rows.ravel(), cols.ravel(), 0]
    assert inside.any() and outside.any()
    np.testing.assert_array_equal(values[inside], crop[rows.ravel(), cols.ravel(), 0][inside])
    assert (values[outside] == 0).all()


# ------------------------------------------------------------------------------------- the stages

LITERT = importlib.util.find_spec("ai_edge_litert") is not None
NO_LITERT = "the BlazePose stages run on LiteRT: pip install 'hipkin[blazepose]'"


def _located(name: str) -> Path | None:
    """The verified file of ``name`` in the user's cache, found at import: the suite then points the cache
    at an empty folder (tests/conftest.py), so the stages here get the file as a path."""
    try:
        return locate(get_registry().weights[name])
    except MissingWeightsError:
        return None


FILES = {name: _located(name) for name in ("blazepose-lite", "blazepose-heavy")}


def _stage(name: str, **params):
    if not LITERT:
        pytest.skip(NO_LITERT)
    if FILES[name] is None:
        pytest.skip(
            f"{name} is not on this machine (`hipkin models download {name} --from npm`; `make install` does it)"
        )
    return get_registry().get("pose2d", name, weights=str(FILES[name]), **params)


@pytest.fixture(scope="module")
def lite():
    return _stage("blazepose-lite")


from hipkin_core.testing import parametrize_with_checks  # noqa: E402

if LITERT and FILES["blazepose-lite"] is not None:

    @parametrize_with_checks(
        [
            get_registry().get("pose2d", "blazepose-lite", weights=str(FILES["blazepose-lite"]), **params)
            for params in ({}, {"mask_outside_box": 1.25, "refine": 0})
        ]
    )
    def test_blazepose_keeps_the_pose2d_contract(plugin, check):
        check(plugin)

else:

    def test_blazepose_keeps_the_pose2d_contract():
        pytest.skip(
            NO_LITERT if not LITERT else "blazepose-lite is not on this machine (`hipkin models download --from npm`)"
        )


def _bus_image() -> np.ndarray:
    try:
        import ultralytics
    except ImportError:
        pytest.skip("ultralytics' bus.jpg (its wheel ships it) is needed: pip install 'hipkin[vision]'")
    path = Path(ultralytics.__file__).parent / "assets" / "bus.jpg"
    if not path.is_file():
        pytest.skip(f"{path} is absent")
    return cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)


#: Boxes of the two pedestrians wholly inside bus.jpg (810x1080), from YOLO11n-pose, rounded (the other
#: two are cut by the image border).
BUS_PEOPLE = np.array([[48, 400, 244, 906], [223, 405, 344, 859]], dtype=float)


@pytest.mark.parametrize(
    ("name", "params"),
    [("blazepose-lite", {}), ("blazepose-heavy", {}), ("blazepose-lite", {"mask_outside_box": 1.1})],
)
def test_people_in_a_real_photo_get_their_joints_inside_their_boxes_in_a_body_order(name, params):
    stage = _stage(name, **params)
    keypoints = stage.estimate(_bus_image(), BUS_PEOPLE)
    assert keypoints.shape == (2, 17, 3)
    for box, person in zip(BUS_PEOPLE, keypoints):
        seen = person[:, 2] > 0.5
        assert seen.sum() >= 12, f"{name}: only {seen.sum()} confident joints in box {box}"
        x, y = person[seen, 0], person[seen, 1]
        margin = 0.15 * (box[3] - box[1])
        assert (x > box[0] - margin).all() and (x < box[2] + margin).all() and (y > box[1] - margin).all()
        nose, shoulders, hips, ankles = person[0, 1], person[5:7, 1].mean(), person[11:13, 1].mean(), person[15:17, 1]
        assert nose < shoulders < hips < ankles.min(), f"{name}: joints out of body order in box {box}"


def test_heavy_and_lite_agree_on_a_real_person_within_a_few_percent_of_the_body(lite):
    heavy = _stage("blazepose-heavy")
    image = _bus_image()
    a, b = lite.estimate(image, BUS_PEOPLE[:1])[0], heavy.estimate(image, BUS_PEOPLE[:1])[0]
    height = BUS_PEOPLE[0, 3] - BUS_PEOPLE[0, 1]
    trunk_and_legs = [5, 6, 11, 12, 13, 14, 15, 16]
    assert np.median(np.linalg.norm(a[trunk_and_legs, :2] - b[trunk_and_legs, :2], axis=1)) < 0.05 * height


def test_boxes_outside_the_frame_or_degenerate_give_missing_keypoints(lite):
    image = np.full((120, 160, 3), 90, np.uint8)
    out = lite.estimate(image, np.array([[500, 500, 600, 700], [10, 10, 10.5, 50], [np.nan, 0, 5, 5]]))
    assert np.isnan(out[..., :2]).all() and (out[..., 2] == 0).all()
    assert lite.estimate_batch([image, image], [np.zeros((0, 4)), np.zeros((0, 4))])[0].shape == (0, 17, 3)


def test_copies_reopen_the_interpreter_and_give_the_same_keypoints(lite):
    image = _bus_image()
    twin = copy.deepcopy(lite)
    np.testing.assert_array_equal(twin.estimate(image, BUS_PEOPLE[:1]), lite.estimate(image, BUS_PEOPLE[:1]))
    other = _stage("blazepose-lite", refine=2)
    assert len(lite.content_sha256) == 64 and lite.content_sha256 != other.content_sha256


class _ScriptedNetwork:
    """A landmark network whose alignment points put the person's hips at ``hips`` (input pixels)."""

    def __init__(self, hips: tuple[float, float]) -> None:
        self.hips, self.inputs = hips, 0

    def run(self, crop: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        self.inputs += 1
        raw = np.zeros((roi.NUM_OUTPUT_LANDMARKS, 5))
        raw[:, :2] = 128.0
        raw[roi.HIP_CENTRE, :2] = self.hips
        raw[roi.BODY_CIRCLE, :2] = (self.hips[0], self.hips[1] - 256 / 2 / roi.ROI_GROWTH)  # the same side
        return raw, 1.0, np.full((64, 64, roi.NUM_OUTPUT_LANDMARKS), -10.0)


@pytest.mark.parametrize(("hips", "passes"), [((128.0, 128.0), 3), ((250.0, 128.0), 1)])
def test_refinement_stops_when_the_networks_region_leaves_the_subjects_box(lite, hips, passes):
    stage = copy.deepcopy(lite)
    stage.refine = 2
    network = _ScriptedNetwork(hips)
    stage._network = network  # the real interpreter is checked elsewhere; here only the pass logic
    box = np.array([200.0, 100.0, 300.0, 400.0])  # first region: side 450 on (250, 250)
    assert stage.landmarks(np.zeros((500, 600, 3), np.uint8), box) is not None
    assert network.inputs == passes  # hips at 250 px of 256 put the centre ≈ 200 px right of the box


class _DistractedNetwork(_ScriptedNetwork):
    """Sees another person (all landmarks at the input's right edge) unless the input is masked."""

    def run(self, crop: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        raw, flag, heatmaps = super().run(crop)
        if crop[0, 0].max() > 0:  # not masked: the corner shows the (white) scene
            raw[: roi.NUM_BODY_LANDMARKS, 0] = 250.0
        return raw, flag, heatmaps


@pytest.mark.parametrize(("grow", "inputs", "inside"), [(None, 2, False), (1.1, 4, True)])
def test_a_pose_off_the_box_is_estimated_again_masked_and_the_better_kept(lite, grow, inputs, inside):
    stage = copy.deepcopy(lite)
    stage.mask_when_off_box = grow
    network = _DistractedNetwork((128.0, 128.0))
    stage._network = network
    box = np.array([200.0, 100.0, 300.0, 400.0])
    landmarks, _ = stage.landmarks(np.full((500, 600, 3), 255, np.uint8), box)
    assert network.inputs == inputs  # two passes (refine 1), then two masked ones
    share = roi.share_inside(landmarks[: roi.NUM_BODY_LANDMARKS, :2], box, 1.1)
    assert (share >= roi.MIN_SHARE_INSIDE) is inside


def test_share_inside_counts_finite_points_in_the_grown_box():
    box = np.array([0.0, 0.0, 10.0, 20.0])
    xy = np.array([[5.0, 10.0], [10.4, 10.0], [11.0, 10.0], [np.nan, 1.0]])
    assert roi.share_inside(xy, box, 1.0) == pytest.approx(1 / 3)
    assert roi.share_inside(xy, box, 1.1) == pytest.approx(2 / 3)
    assert roi.share_inside(np.full((3, 2), np.nan), box, 1.1) == 0.0
    on_border = np.array([0.0, 0.0, 10.0, 20.0])  # touches the frame's left and top edges
    beyond = np.array([[-30.0, -5.0], [5.0, 10.0], [5.0, 40.0]])
    assert roi.share_inside(beyond, on_border, 1.0, (100, 100)) == pytest.approx(2 / 3)  # left/top open
    assert roi.share_inside(beyond, on_border, 1.0) == pytest.approx(1 / 3)


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"box_scale": 0.5}, r"box_scale: expected a number within \[1.0, 4.0\]"),
        ({"refine": -1}, r"refine: expected an integer within \[0, 4\]"),
        ({"score": "likelihood"}, r"score: expected one of blend, visibility, presence"),
        ({"min_presence": True}, r"min_presence: expected a number"),
        ({"mask_outside_box": 0.9}, r"mask_outside_box: expected a number within \[1.0, 4.0\]"),
        ({"mask_when_off_box": "yes"}, r"mask_when_off_box: expected a number within \[1.0, 4.0\]"),
    ],
)
def test_bad_parameters_are_refused_by_name(lite, params, match):
    with pytest.raises(ValidationError, match=match):
        _stage("blazepose-lite", **params)


def test_a_file_that_is_not_a_landmark_model_is_refused_naming_it(tmp_path, lite):
    bogus = tmp_path / "not-a-model.tflite"
    bogus.write_bytes(b"\x00" * 64)
    with pytest.raises(ValidationError, match=r"not-a-model.tflite: not a TFLite model"):
        get_registry().get("pose2d", "blazepose-lite", weights=str(bogus))
    with pytest.raises(MissingWeightsError, match="neither an existing weights file nor a known weights name"):
        get_registry().get("pose2d", "blazepose-lite", weights=str(tmp_path / "absent.tflite"))
