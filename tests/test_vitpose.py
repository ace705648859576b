"""The native-torch ViTPose stages (``vitpose-small|base|large|huge``): the pose2d contract kit (random
weights, small), registration, weights by name/path/"random", missing weights, boxes at and beyond the
frame's edge, the flip test and batching. Keypoints of random weights mean nothing: these tests check
plumbing, shapes and coordinates, not accuracy (parity with mmpose is the golden-fixture test)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the native ViTPose stages need torch: pip install 'hipkin[vision]'")
pytest.importorskip("cv2", reason="ViTPose's crops need OpenCV")

from hipkin_core.errors import ValidationError  # noqa: E402
from hipkin_core.plugins import get_registry  # noqa: E402
from hipkin_core.testing import data, parametrize_with_checks  # noqa: E402
from hipkin_core.weights import MissingWeightsError  # noqa: E402
from hipkin_plugins.pose2d import vitpose_decode as dec  # noqa: E402
from hipkin_plugins.pose2d import vitpose_preprocess as pre  # noqa: E402
from hipkin_plugins.pose2d.vitpose import VitPoseBase, VitPoseHuge, VitPoseLarge, VitPoseSmall  # noqa: E402
from hipkin_plugins.pose2d.vitpose_checkpoint import ORIGINAL, save_checkpoint  # noqa: E402
from hipkin_plugins.pose2d.vitpose_stage import VitPoseStage  # noqa: E402

#: One shared instance: its model is built once (the kit's checks reuse it). The flip test is off here only
#: to halve the kit's time on two cores; it is tested on its own below.
SMALL = VitPoseSmall(weights="random", seed=1, flip_test=False)


@parametrize_with_checks([SMALL])
def test_vitpose_keeps_the_pose2d_contract(plugin, check):
    check(plugin)


@pytest.fixture(scope="module")
def frame() -> np.ndarray:
    video, _ = data.example_video()
    return next(iter(video)).image


@pytest.fixture(scope="module")
def small_checkpoint(tmp_path_factory):
    """SMALL's random weights written as a ViTPose-repository checkpoint."""
    return save_checkpoint(SMALL.model, tmp_path_factory.mktemp("vitpose") / "small-original.pth", ORIGINAL)


def test_registered_lazily_with_licence_requirements_and_weights():
    registry = get_registry()
    for size, cls in (("small", VitPoseSmall), ("base", VitPoseBase), ("large", VitPoseLarge), ("huge", VitPoseHuge)):
        spec = registry.spec("pose2d", f"vitpose-{size}")
        assert spec.factory_path == f"hipkin_plugins.pose2d.vitpose:{cls.__name__}"
        assert spec.licence == "Apache-2.0" and list(spec.requires) == ["torch", "cv2"]
        assert list(spec.weights) == [f"vitpose-{size}-mmpose", f"vitpose-{size}-original"]
        assert all(name in registry.weights for name in spec.weights)
        stage = registry.get("pose2d", f"vitpose-{size}", weights="random")
        assert isinstance(stage, cls) and stage.size == size and stage.architecture.size_name() == size
        assert stage._model is None  # nothing built until used


def test_a_checkpoint_path_of_either_layout_loads_through_the_stage(small_checkpoint, frame):
    boxes = np.array([[40.0, 30.0, 60.0, 104.0]])
    from_file = VitPoseSmall(weights=small_checkpoint, flip_test=False)
    assert from_file.weights_file == small_checkpoint.resolve()
    np.testing.assert_allclose(from_file.estimate(frame, boxes), SMALL.estimate(frame, boxes))
    with pytest.raises(ValidationError, match="width 384 and depth 12 \\(small\\); expected ViTPose-base"):
        VitPoseBase(weights=small_checkpoint).estimate(frame, boxes)


def test_missing_weights_say_how_to_get_them():
    with pytest.raises(MissingWeightsError) as error:
        VitPoseLarge()  # the default, vitpose-large-mmpose, is not in this run's empty cache
    message = str(error.value)
    assert "hipkin models download vitpose-large-mmpose" in message
    assert "hipkin models import vitpose-large-original FILE" in message and "weights='random'" in message
    with pytest.raises(MissingWeightsError, match="neither an existing weights file nor a known weights name"):
        VitPoseSmall(weights="/nowhere/vitpose.pth")


def test_bad_parameters_are_refused_by_name():
    for params, pattern in (
        ({"flip_test": "yes"}, "VitPoseSmall.flip_test: expected True or False"),
        ({"batch": 0}, "VitPoseSmall.batch: expected an integer >= 1"),
        ({"padding": 0.5}, "VitPoseSmall.padding: expected a factor >= 1"),
        ({"max_dark_step": 0}, "VitPoseSmall.max_dark_step: expected a positive number of heatmap pixels or None"),
        ({"device": ""}, "VitPoseSmall.device: expected a device name"),
        ({"weights": 3}, "VitPoseSmall.weights: expected a weights name, a file path or 'random'"),
    ):
        with pytest.raises(ValidationError, match=pattern):
            VitPoseSmall(**{"weights": "random", **params})


def test_boxes_beyond_the_frame(frame):
    height, width = frame.shape[:2]
    boxes = np.array(
        [
            [np.nan, np.nan, np.nan, np.nan],  # lost
            [width + 10.0, 10.0, width + 60.0, 80.0],  # wholly outside
            [5.0, 5.0, 5.5, 60.0],  # under a pixel wide
            [-30.0, 20.0, 30.0, 110.0],  # half outside: used, black beyond the edge
        ]
    )
    out = SMALL.estimate(frame, boxes)
    assert out.shape == (4, 17, 3)
    assert np.isnan(out[:3, :, :2]).all() and not out[:3, :, 2].any()
    crop = pre.center_scale(boxes[3])
    low = np.array(crop.center) - np.array(crop.scale) / 2
    assert np.isfinite(out[3]).all() and ((out[3, :, :2] >= low) & (out[3, :, :2] <= low + crop.scale)).all()
    assert SMALL.estimate(frame, np.zeros((0, 4))).shape == (0, 17, 3)
    with pytest.raises(ValidationError, match=r"expected boxes of shape \(N, 4\)"):
        SMALL.estimate(frame, np.zeros((2, 3)))


class _Recorder(VitPoseStage):
    """A ViTPose stage whose "network" draws a Gaussian at fixed heatmap positions and records calls."""

    size = "small"
    PEAKS = np.stack([np.linspace(8.3, 39.6, 17), np.linspace(6.2, 57.1, 17)], axis=-1)

    def __init__(self, *, flip_test: bool = False, batch: int = 16, max_dark_step: float | None = 1.0) -> None:
        self.weights, self.flip_test, self.batch, self.padding, self.seed = "random", flip_test, batch, 1.25, 0
        self.max_dark_step = max_dark_step
        self._check_common()
        self.calls: list[int] = []

    def _forward(self, inputs):
        self.calls.append(len(inputs))
        ys, xs = np.mgrid[0:64, 0:48]
        maps = np.exp(-((xs - self.PEAKS[:, 0, None, None]) ** 2 + (ys - self.PEAKS[:, 1, None, None]) ** 2) / 8)
        return np.repeat(maps[None].astype(np.float32), len(inputs), axis=0)


def test_heatmap_peaks_land_on_their_frame_pixels(frame):
    boxes = np.array([[40.0, 30.0, 60.0, 104.0], [100.0, 20.0, 180.0, 70.0]])
    out = _Recorder().estimate(frame, boxes)
    for n, box in enumerate(boxes):
        expected = pre.crop_to_image(_Recorder.PEAKS, pre.center_scale(box), (48, 64))
        np.testing.assert_allclose(out[n, :, :2], expected, atol=0.05 * pre.center_scale(box).scale[0] / 47)
    assert ((out[..., 2] > 0.9) & (out[..., 2] <= 1.0)).all()  # the Gaussians' values at their nearest pixels


def test_max_dark_step_none_is_mmposes_decoding(frame):
    box = np.array([[40.0, 30.0, 60.0, 104.0]])
    crop = pre.center_scale(box[0])
    heatmaps = _Recorder()._forward(np.zeros((1, 3, 256, 192), np.float32))
    heatmaps[0, 3] = 0.5 + 0.02 * np.arange(48, dtype=np.float32)[None, :]  # a slope ...
    heatmaps[0, 3, 31, 10] = 1.5  # ... whose argmax is a lone spike: mmpose's step flies off

    class Spiky(_Recorder):
        def _forward(self, inputs):
            return np.repeat(heatmaps, len(inputs), axis=0)

    exact, _ = dec.decode(heatmaps)
    unguarded = Spiky(max_dark_step=None).estimate(frame, box)[0]
    np.testing.assert_allclose(unguarded[:, :2], pre.crop_to_image(exact[0], crop, (48, 64)))
    guarded = Spiky().estimate(frame, box)[0]
    np.testing.assert_allclose(guarded[3, :2], pre.crop_to_image(np.array([10.0, 31.0]), crop, (48, 64)))
    np.testing.assert_allclose(guarded[np.arange(17) != 3], unguarded[np.arange(17) != 3])


def test_batches_and_the_flip_test_in_one_call_per_batch(frame):
    boxes = np.array([[40.0, 30.0, 60.0, 104.0]] * 5)
    plain = _Recorder(batch=2)
    plain.estimate_batch([frame, frame], [boxes[:3], boxes[3:]])
    assert plain.calls == [2, 2, 1]
    flipped = _Recorder(batch=2, flip_test=True)
    out = flipped.estimate(frame, boxes)
    assert flipped.calls == [4, 4, 2]  # each crop with its mirror image, in the same call
    # the recorder's heatmaps are not mirror-symmetric, so the flip test moves every keypoint
    assert not np.allclose(out, _Recorder().estimate(frame, boxes))


def test_flip_test_on_and_off_with_random_weights(frame):
    boxes = np.array([[40.0, 30.0, 60.0, 104.0]])
    inputs = pre.normalise(pre.warp(frame, pre.center_scale(boxes[0]))[None])
    model = SMALL.model
    from hipkin_plugins.pose2d.vitpose_model import forward_heatmaps, run_heatmaps

    np.testing.assert_allclose(SMALL.heatmaps(inputs), run_heatmaps(model, inputs), atol=1e-5)
    flipping = VitPoseSmall(weights="random", seed=1)
    assert flipping.flip_test  # the default, as mmpose's test_cfg
    flipping._model = model  # the same random weights (seed 1), built once
    flipped = flipping.heatmaps(inputs)
    np.testing.assert_allclose(flipped, dec.flip_test(lambda x: run_heatmaps(model, x), inputs), atol=1e-5)
    np.testing.assert_allclose(forward_heatmaps(model, inputs, flip_test=True), flipped, atol=1e-5)
    assert np.abs(flipped - SMALL.heatmaps(inputs)).max() > 1e-2
