"""The numpy side of VideoPose3D inference, shared by the torch and the ONNX stages.

* :func:`normalize_screen` — upstream's ``normalize_screen_coordinates``: ``x / w · 2 − [1, h / w]``, so
  x ∈ [0, w] maps to [−1, 1] and y is scaled by the *width* too (the aspect ratio is kept);
* :func:`fill_missing` — keypoints that are NaN are linearly interpolated over time, joint by joint and
  coordinate by coordinate, and held at the ends (``np.interp``, as upstream's
  ``prepare_data_2d_custom.py`` does for frames without a detection), with a mask of what was filled;
* :func:`edge_pad` — the first and last frames repeated so that every frame gets a pose
  (upstream's ``UnchunkedGenerator``: ``np.pad(..., 'edge')``);
* :func:`flip_keypoints` / :func:`flip_poses` — test-time flip augmentation: x → −x and left/right
  joints swapped (by each layout's joint names), undone on the output before averaging;
* :func:`windows` — long sequences cut into overlapping chunks so that memory stays bounded.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from hipkin_core.layouts import KeypointLayout


def normalize_screen(xy: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
    """Pixels (..., 2) of an image of ``image_size`` = (width, height) → VideoPose3D's screen coordinates."""
    width, height = image_size
    return np.asarray(xy, dtype=np.float64) / width * 2.0 - np.array([1.0, height / width])


def image_coordinates(normalised: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
    """The inverse of :func:`normalize_screen` (upstream's ``image_coordinates``)."""
    width, height = image_size
    return (np.asarray(normalised, dtype=np.float64) + np.array([1.0, height / width])) * width / 2.0


def fill_missing(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, K, 2) keypoints with NaN gaps → the gaps linearly interpolated (held at the ends), and the
    (T, K) mask of the entries that were filled. A joint never seen in the whole sequence stays NaN."""
    values = np.array(xy, dtype=np.float64, copy=True)
    missing = np.isnan(values).any(axis=-1)
    frames = np.arange(values.shape[0])
    for k in range(values.shape[1]):
        seen = ~missing[:, k]
        if seen.all() or not seen.any():
            continue
        for c in range(values.shape[2]):
            values[:, k, c] = np.interp(frames, frames[seen], values[seen, k, c])
    return values, missing


def edge_pad(sequence: np.ndarray, before: int, after: int) -> np.ndarray:
    """Repeat the first frame ``before`` times and the last ``after`` times (axis 0)."""
    pad = [(before, after)] + [(0, 0)] * (sequence.ndim - 1)
    return np.pad(sequence, pad, mode="edge")


def flip_keypoints(normalised: np.ndarray, layout: KeypointLayout) -> np.ndarray:
    """The horizontally mirrored image's keypoints (..., K, F): x → −x, left and right joints swapped."""
    flipped = np.array(normalised, copy=True)[..., list(layout.flip_permutation()), :]
    flipped[..., 0] *= -1.0
    return flipped


def flip_poses(positions: np.ndarray, layout: KeypointLayout) -> np.ndarray:
    """Poses (..., K, 3) lifted from a mirrored image, mirrored back: x → −x, left and right swapped."""
    return flip_keypoints(positions, layout)


def windows(length: int, chunk: int) -> Iterator[tuple[int, int]]:
    """``(start, stop)`` output frames of chunks of at most ``chunk`` outputs covering ``length`` frames
    (chunk ``[start, stop)`` of an edge-padded sequence needs its input frames ``[start, stop + RF − 1)``)."""
    step = max(1, chunk)
    for start in range(0, length, step):
        yield start, min(length, start + step)


__all__ = [
    "edge_pad",
    "fill_missing",
    "flip_keypoints",
    "flip_poses",
    "image_coordinates",
    "normalize_screen",
    "windows",
]
