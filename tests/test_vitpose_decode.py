"""ViTPose's crops and heatmap decoding (numpy + cv2, no torch): mmpose 1.x's box → centre/scale, the
UDP warp and its inverse, normalisation, argmax + DARK/UDP refinement (sub-pixel peaks of synthetic
Gaussians within 0.05 px) and the flip test's mirror."""

from __future__ import annotations

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2", reason="ViTPose's crops and decoding need OpenCV")

from hipkin_plugins.pose2d import vitpose_decode as dec  # noqa: E402
from hipkin_plugins.pose2d import vitpose_preprocess as pre  # noqa: E402
from hipkin_plugins.pose2d.vitpose_arch import COCO_FLIP_INDICES  # noqa: E402

HEATMAP_WH = (48, 64)


def _gaussians(peaks: np.ndarray, sigma: float = 2.0) -> np.ndarray:
    """Heatmaps (N, K, 64, 48) with one unit Gaussian at each (x, y) of ``peaks`` (N, K, 2), as mmpose's
    UDP codec draws its targets."""
    ys, xs = np.mgrid[0 : HEATMAP_WH[1], 0 : HEATMAP_WH[0]].astype(np.float64)
    dx = xs - peaks[..., 0, None, None]
    dy = ys - peaks[..., 1, None, None]
    return np.exp(-(dx**2 + dy**2) / (2 * sigma**2)).astype(np.float32)


def test_sub_pixel_peaks_are_found_within_a_twentieth_of_a_pixel():
    rng = np.random.default_rng(0)
    peaks = np.stack([rng.uniform(6, 41, (4, 17)), rng.uniform(6, 57, (4, 17))], axis=-1)
    heatmaps = _gaussians(peaks)
    found, scores = dec.decode(heatmaps)
    error = np.abs(found - peaks).max()
    assert error < 0.05, f"largest error {error:.4f} px"
    argmax_only = np.abs(np.round(peaks) - peaks).max()
    assert argmax_only > 0.4  # the refinement did the work, not the argmax
    np.testing.assert_array_equal(scores, heatmaps.max(axis=(2, 3)))
    assert (scores > 0.75).all() and (scores <= 1).all()  # the Gaussian's value at the nearest pixel


def test_scores_are_the_heatmap_maxima_and_empty_maps_point_nowhere():
    heatmaps = _gaussians(np.array([[[10.3, 20.6], [30.0, 40.0]]])) * np.array([0.7, 0.0], np.float32)[:, None, None]
    locations, scores = dec.heatmap_maximum(heatmaps)
    assert scores[0, 0] == pytest.approx(heatmaps[0, 0].max()) and scores[0, 1] == 0.0
    assert locations[0, 0].tolist() == [10.0, 21.0] and locations[0, 1].tolist() == [-1.0, -1.0]


def test_blur_keeps_each_maximum():
    heatmaps = _gaussians(np.array([[[5.0, 5.0], [24.2, 31.7]]])) * np.float32(3.0)
    blurred = dec.blur(heatmaps)
    np.testing.assert_allclose(blurred.max(axis=(2, 3)), heatmaps.max(axis=(2, 3)), rtol=1e-6)
    assert blurred[0, 1, 31, 31] > 2 * heatmaps[0, 1, 31, 31]  # 7 px from the peak: spread wider
    with pytest.raises(ValueError, match="odd size"):
        dec.blur(heatmaps, 10)


def test_flip_back_mirrors_columns_and_swaps_sides():
    peaks = np.zeros((1, 17, 2))
    peaks[0, :, 1] = 30.0
    peaks[0, :, 0] = np.arange(17) + 5.0
    flipped = dec.flip_back(_gaussians(peaks))
    found, _ = dec.decode(flipped)
    for k, mirror in enumerate(COCO_FLIP_INDICES):
        assert found[0, k, 0] == pytest.approx(HEATMAP_WH[0] - 1 - peaks[0, mirror, 0], abs=0.05)
    np.testing.assert_array_equal(dec.flip_back(flipped), _gaussians(peaks))


def test_flip_test_is_one_call_on_the_crops_and_their_mirror_images():
    calls = []
    target = _gaussians(np.full((2, 17, 2), 20.0))

    def run(inputs):
        calls.append(inputs.copy())
        return np.concatenate([target, dec.flip_back(target)])  # a model that sees the mirror exactly

    inputs = np.random.default_rng(1).standard_normal((2, 3, 256, 192)).astype(np.float32)
    merged = dec.flip_test(run, inputs)
    assert len(calls) == 1 and calls[0].shape == (4, 3, 256, 192)
    np.testing.assert_array_equal(calls[0][2:], inputs[..., ::-1])
    np.testing.assert_allclose(merged, target, atol=1e-7)


def test_boxes_become_mmposes_centre_and_scale():
    tall = pre.center_scale(np.array([100.0, 50.0, 140.0, 250.0]))  # 40 x 200: width grows to 3:4
    assert tall.center == (120.0, 150.0) and tall.scale == pytest.approx((187.5, 250.0))
    wide = pre.center_scale(np.array([0.0, 0.0, 300.0, 90.0]))  # 300 x 90: height grows
    assert wide.center == (150.0, 45.0) and wide.scale == pytest.approx((375.0, 500.0))


def test_udp_warp_puts_the_scale_edges_on_the_first_and_last_pixel_centres():
    crop = pre.center_scale(np.array([100.0, 50.0, 140.0, 250.0]))
    matrix = crop.matrix()
    assert matrix.dtype == np.float32
    corners = np.array([[crop.center[0] - crop.scale[0] / 2, crop.center[1] - crop.scale[1] / 2, 1.0]])
    corners = np.vstack([corners, [crop.center[0] + crop.scale[0] / 2, crop.center[1] + crop.scale[1] / 2, 1.0]])
    np.testing.assert_allclose(corners @ matrix.T.astype(np.float64), [[0, 0], [191, 255]], atol=1e-3)


def test_a_point_in_the_frame_comes_back_where_it_was():
    image = np.zeros((300, 400, 3), np.uint8)
    image[118:123, 200:205] = 255  # a bright 5x5 square centred on (202, 120)
    box = np.array([150.0, 40.0, 260.0, 280.0])
    net_input, crop = pre.preprocess(image, box)
    assert net_input.shape == (3, 256, 192) and net_input.dtype == np.float32
    bright = net_input[0] > 0
    rows, cols = np.nonzero(bright)
    # crop pixels → heatmap pixels (UDP: 191 ↔ 47) → frame
    at_heatmap = np.array([cols.mean() * 47 / 191, rows.mean() * 63 / 255])
    np.testing.assert_allclose(pre.crop_to_image(at_heatmap, crop, HEATMAP_WH), [202, 120], atol=0.3)


def test_normalisation_and_the_black_outside_the_frame():
    image = np.full((100, 100, 3), (124, 116, 104), np.uint8)
    net_input, _ = pre.preprocess(image, np.array([-60.0, 10.0, 40.0, 90.0]))  # half outside, left
    expected = (np.array([124, 116, 104], np.float32) - pre.MEAN_RGB) / pre.STD_RGB
    np.testing.assert_allclose(net_input[:, 128, -5], expected, rtol=1e-6)
    np.testing.assert_allclose(net_input[:, 128, 2], -pre.MEAN_RGB / pre.STD_RGB, rtol=1e-6)  # zero padding
    with pytest.raises(Exception, match=r"expected crops of shape \(N, H, W, 3\)"):
        pre.normalise(np.zeros((4, 4, 3)))


def test_a_wild_newton_step_can_be_refused():
    heatmaps = _gaussians(np.array([[[20.3, 30.6], [24.0, 31.0]]]))
    heatmaps[0, 1] = 0.5 + 0.02 * np.arange(48, dtype=np.float32)[None, :]  # a gentle slope rising to the right
    heatmaps[0, 1, 31, 10] = 1.5  # and the argmax a lone spike on it
    exact, _ = dec.decode(heatmaps)
    guarded, _ = dec.decode(heatmaps, max_step=1.0)
    np.testing.assert_allclose(guarded[0, 0], [20.3, 30.6], atol=0.05)  # a real peak: refined either way
    np.testing.assert_array_equal(guarded[0, 0], exact[0, 0])
    assert np.abs(exact[0, 1] - [10, 31]).max() > 1.0  # mmpose's step leaves the argmax far behind
    assert guarded[0, 1].tolist() == [10.0, 31.0]
