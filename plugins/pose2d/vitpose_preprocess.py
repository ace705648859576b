"""ViTPose's top-down input, exactly as mmpose 1.x makes it (numpy + cv2; no torch).

For a box (x1, y1, x2, y2) in an RGB uint8 frame:

1. ``GetBBoxCenterScale(padding=1.25)`` / ``bbox_xyxy2cs``: centre = the box's middle, scale = its
   (width, height) x 1.25;
2. ``TopdownAffine._fix_aspect_ratio``: the scale grows to the input's 192:256 shape (the wider of
   ``(w, w / 0.75)`` and ``(0.75 h, h)``);
3. ``get_udp_warp_matrix`` (UDP, no rotation): ``u = (W_in - 1) / s_w * (x - c_x + s_w / 2)`` (and alike
   for y), so the scale's edges land on the first and last pixel centres; the 2x3 matrix is float32, as
   mmpose stores it;
4. ``cv2.warpAffine(..., flags=INTER_LINEAR)``: uint8 crop 256x192, black (0) outside the frame;
5. ``PoseDataPreprocessor``: RGB channels, ``(x - [123.675, 116.28, 103.53]) / [58.395, 57.12, 57.375]``
   in float32, NCHW.

Keypoints come back through :func:`crop_to_image`: ``x = u / (W_in - 1) * s_w + c_x - s_w / 2``
(mmpose's codec then ``TopdownPoseEstimator``: heatmap → input → image). A frame given in BGR must be
turned to RGB first; hipkin's frames are RGB (``hipkin_core.video``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hipkin_core.errors import ValidationError

MEAN_RGB = np.array([123.675, 116.28, 103.53], dtype=np.float32)
STD_RGB = np.array([58.395, 57.12, 57.375], dtype=np.float32)
PADDING = 1.25
INPUT_SIZE_WH = (192, 256)


@dataclass(frozen=True)
class CropBox:
    """Where one network input came from: ``center`` (x, y) and ``scale`` (w, h) in frame pixels (the
    padded, aspect-fixed box), and the input's (width, height)."""

    center: tuple[float, float]
    scale: tuple[float, float]
    input_size: tuple[int, int] = INPUT_SIZE_WH

    def matrix(self) -> np.ndarray:
        """The UDP frame → input affine matrix (2x3, float32)."""
        return udp_warp_matrix(self.center, self.scale, self.input_size)


def center_scale(box: np.ndarray, padding: float = PADDING, input_size: tuple[int, int] = INPUT_SIZE_WH) -> CropBox:
    """The padded box's centre and its scale grown to the input's aspect ratio."""
    box = np.asarray(box, dtype=np.float64).reshape(4)
    center = (box[:2] + box[2:]) * 0.5
    w, h = (box[2:] - box[:2]) * padding
    aspect = input_size[0] / input_size[1]
    scale = (w, w / aspect) if w > h * aspect else (h * aspect, h)
    return CropBox((float(center[0]), float(center[1])), (float(scale[0]), float(scale[1])), tuple(input_size))  # type: ignore[arg-type]


def udp_warp_matrix(
    center: tuple[float, float], scale: tuple[float, float], output_size: tuple[int, int]
) -> np.ndarray:
    """mmpose's ``get_udp_warp_matrix`` without rotation, float32."""
    sx = (output_size[0] - 1) / scale[0]
    sy = (output_size[1] - 1) / scale[1]
    return np.array(
        [[sx, 0.0, sx * (-center[0] + 0.5 * scale[0])], [0.0, sy, sy * (-center[1] + 0.5 * scale[1])]], dtype=np.float32
    )


def warp(image: np.ndarray, crop: CropBox) -> np.ndarray:
    """The uint8 input crop (H_in, W_in, 3) of ``image`` (black outside the frame)."""
    import cv2

    return cv2.warpAffine(image, crop.matrix(), crop.input_size, flags=cv2.INTER_LINEAR)


def normalise(crops: np.ndarray) -> np.ndarray:
    """uint8 RGB crops (N, H, W, 3) → float32 (N, 3, H, W), ImageNet mean/std on 0–255."""
    crops = np.asarray(crops)
    if crops.ndim != 4 or crops.shape[-1] != 3:
        raise ValidationError(f"ViTPose normalise: expected crops of shape (N, H, W, 3), found {crops.shape}")
    out = (crops.astype(np.float32) - MEAN_RGB) / STD_RGB
    return np.ascontiguousarray(out.transpose(0, 3, 1, 2))


def preprocess(
    image: np.ndarray, box: np.ndarray, *, padding: float = PADDING, input_size: tuple[int, int] = INPUT_SIZE_WH
) -> tuple[np.ndarray, CropBox]:
    """One box of an RGB uint8 frame → the network input (3, H_in, W_in) float32 and its :class:`CropBox`."""
    crop = center_scale(box, padding, input_size)
    return normalise(warp(image, crop)[None])[0], crop


def crop_to_image(xy: np.ndarray, crop: CropBox, heatmap_size: tuple[int, int]) -> np.ndarray:
    """Heatmap-pixel (x, y) (..., 2) → frame pixels: ``x / (W_hm - 1) * s_w + c_x - s_w / 2`` (UDP)."""
    out = np.array(xy, dtype=np.float64, copy=True)
    for axis in (0, 1):
        out[..., axis] = (
            out[..., axis] / (heatmap_size[axis] - 1) * crop.scale[axis] + crop.center[axis] - 0.5 * crop.scale[axis]
        )
    return out


__all__ = [
    "CropBox",
    "INPUT_SIZE_WH",
    "MEAN_RGB",
    "PADDING",
    "STD_RGB",
    "center_scale",
    "crop_to_image",
    "normalise",
    "preprocess",
    "udp_warp_matrix",
    "warp",
]
