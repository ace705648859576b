"""ViTPose heatmaps → keypoints, as mmpose 1.x's ``UDPHeatmap.decode`` (numpy + cv2; no torch), and
the flip test.

Decoding (``get_heatmap_maximum`` then ``refine_keypoints_dark_udp(blur_kernel_size=11)``):

1. the argmax of every heatmap, its value the keypoint's score (a map whose maximum is <= 0 gets the
   location (-1, -1), as mmpose does);
2. DARK refinement in UDP form: each heatmap blurred with an 11x11 Gaussian inside a zero border of 5
   (``cv2.GaussianBlur``, sigma from the kernel size) and rescaled to its original maximum, clipped to
   [0.001, 50], logged, edge-padded by one; then one Newton step from the argmax,
   ``-H^-1 g`` with central differences for the gradient ``g`` and Hessian ``H`` (``+ eps I``, float32
   eps).

The result is in heatmap pixels; :func:`~hipkin_plugins.pose2d.vitpose_preprocess.crop_to_image` maps it
to the frame. Flip test (``flip_mode='heatmap'``, ``shift_heatmap=False``): the normalised crop is
mirrored, its heatmaps are mirrored back and the left/right channels swapped, and the two are
averaged. With UDP no shift is needed: pixel i of the 192-wide input ↔ 191 - i, and heatmap column j ↔
47 - j, is the same mirror in continuous coordinates.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from hipkin_plugins.pose2d.vitpose_arch import COCO_FLIP_INDICES

BLUR_KERNEL = 11


def heatmap_maximum(heatmaps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Argmax locations (N, K, 2) float32 as (x, y) and maxima (N, K) of heatmaps (N, K, H, W)."""
    n, k, h, w = heatmaps.shape
    flat = heatmaps.reshape(n * k, h * w)
    index = np.argmax(flat, axis=1)
    values = flat[np.arange(n * k), index]
    locations = np.stack([index % w, index // w], axis=-1).astype(np.float32)
    locations[values <= 0.0] = -1.0
    return locations.reshape(n, k, 2), values.reshape(n, k)


def blur(heatmaps: np.ndarray, kernel: int = BLUR_KERNEL) -> np.ndarray:
    """Each (H, W) map blurred inside a zero border of ``(kernel - 1) / 2`` and rescaled to its own
    maximum (float32, a new array)."""
    import cv2

    if kernel % 2 != 1:
        raise ValueError(f"blur kernel: expected an odd size, found {kernel}")
    border = (kernel - 1) // 2
    *lead, h, w = heatmaps.shape
    maps = np.array(heatmaps, dtype=np.float32).reshape(-1, h, w)
    padded = np.zeros((h + 2 * border, w + 2 * border), dtype=np.float32)
    for i, heatmap in enumerate(maps):
        peak = np.max(heatmap)
        padded[border:-border, border:-border] = heatmap
        blurred = cv2.GaussianBlur(padded, (kernel, kernel), 0)[border:-border, border:-border]
        maps[i] = blurred * (peak / np.max(blurred))
    return maps.reshape(*lead, h, w)


def refine_dark_udp(locations: np.ndarray, heatmaps: np.ndarray, kernel: int = BLUR_KERNEL) -> np.ndarray:
    """The DARK (UDP) Newton step from integer ``locations`` (N, K, 2) on ``heatmaps`` (N, K, H, W)."""
    n, k, h, w = heatmaps.shape
    logged = np.log(np.clip(blur(heatmaps, kernel), 1e-3, 50.0))
    stride = w + 2
    out = np.array(locations, dtype=np.float32, copy=True)
    for person in range(n):
        # mmpose indexes the flattened, edge-padded maps of one person (a location of -1 reads the border)
        padded = np.pad(logged[person], ((0, 0), (1, 1), (1, 1)), mode="edge").ravel()
        index = out[person, :, 0] + 1 + (out[person, :, 1] + 1) * stride
        index = (index + stride * (h + 2) * np.arange(k)).astype(int)
        centre = padded[index]
        right, left = padded[index + 1], padded[index - 1]
        down, up = padded[index + stride], padded[index - stride]
        down_right, up_left = padded[index + stride + 1], padded[index - stride - 1]
        gradient = np.stack([0.5 * (right - left), 0.5 * (down - up)], axis=-1)[..., None]
        dxx = right - 2 * centre + left
        dyy = down - 2 * centre + up
        dxy = 0.5 * (down_right - right - down + 2 * centre - left - up + up_left)
        hessian = np.stack([np.stack([dxx, dxy], -1), np.stack([dxy, dyy], -1)], -2)
        inverse = np.linalg.inv(hessian + np.finfo(np.float32).eps * np.eye(2))
        out[person] -= (inverse @ gradient)[..., 0]
    return out


def decode(
    heatmaps: np.ndarray, kernel: int = BLUR_KERNEL, *, max_step: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints (N, K, 2) in heatmap pixels and scores (N, K) = the heatmap maxima (not clipped).

    ``max_step=None`` is mmpose exactly. With a number, a Newton step longer than that (heatmap pixels,
    on either axis) is not taken and the keypoint stays at the argmax: such a step means the argmax is
    no smooth peak's top (a trained model's sigma-2 peaks move it under half a pixel), and its length
    then says nothing about where the keypoint is."""
    heatmaps = np.asarray(heatmaps, dtype=np.float32)
    if heatmaps.ndim != 4:
        raise ValueError(f"ViTPose decode: expected heatmaps (N, K, H, W), found shape {heatmaps.shape}")
    locations, scores = heatmap_maximum(heatmaps)
    refined = refine_dark_udp(locations, heatmaps, kernel)
    if max_step is not None:
        wild = ~(np.abs(refined - locations) <= max_step).all(axis=-1)
        refined[wild] = locations[wild]
    return refined, scores


def flip_back(heatmaps: np.ndarray, flip_indices: Sequence[int] = COCO_FLIP_INDICES) -> np.ndarray:
    """Heatmaps of mirrored crops → heatmaps of the crops: columns reversed, left/right channels swapped."""
    return np.ascontiguousarray(heatmaps[:, list(flip_indices), :, ::-1])


def flip_test(
    run: Callable[[np.ndarray], np.ndarray], inputs: np.ndarray, flip_indices: Sequence[int] = COCO_FLIP_INDICES
) -> np.ndarray:
    """mmpose's flip test in one model call: ``run`` (inputs → heatmaps) on the N crops and their mirror
    images together, the mirrored half flipped back, the two averaged."""
    n = len(inputs)
    both = run(np.concatenate([inputs, np.ascontiguousarray(inputs[..., ::-1])]))
    return (both[:n] + flip_back(both[n:], flip_indices)) * 0.5


__all__ = ["BLUR_KERNEL", "blur", "decode", "flip_back", "flip_test", "heatmap_maximum", "refine_dark_udp"]
