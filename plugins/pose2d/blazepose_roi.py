"""Regions of interest and landmark decoding for the BlazePose GHUM landmark models (numpy + cv2).

The landmark network sees a square, possibly rotated region around the person, scaled to 256x256. As
MediaPipe's pose graph does it:

- from the two *alignment* landmarks the network itself outputs (indices 33 and 34: the hips' centre and
  a point on the circle around the whole body), the region is centred on the first, ``2 · |p34 - p33|``
  wide, turned so that p33 → p34 points up, then grown 1.25× (MediaPipe's
  ``AlignmentPointsRectsCalculator`` + ``RectTransformationCalculator``); that is how MediaPipe follows
  a person from frame to frame, and here how a first estimate is refined in the same frame;
- the first region of a person comes from the tracker's box instead of MediaPipe's own detector: an
  upright square on the box centre, ``box_scale`` times the box's longer side.

The network's raw outputs: 39 landmarks × (x, y, z, visibility, presence) in input pixels (the last two
as logits), a 64x64 heatmap per landmark, and a pose presence score. Each landmark's x, y is refined from
its heatmap as ``RefineLandmarksFromHeatmapCalculator`` does (the confidence-weighted mean position in a
7x7 window, where its largest sigmoid confidence reaches 0.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

INPUT_SIZE = 256
NUM_OUTPUT_LANDMARKS = 39  # 33 body landmarks, 2 alignment points, 4 more auxiliary ones
HIP_CENTRE, BODY_CIRCLE = 33, 34
NUM_BODY_LANDMARKS = 33
#: Under this share of body landmarks inside the (grown) box, the pose may be another person's.
MIN_SHARE_INSIDE = 0.9
#: A box side this close to the frame's edge (pixels) is on the border.
BORDER_PX = 1.0
ROI_GROWTH = 1.25
HEATMAP_KERNEL = 7
MIN_CONFIDENCE_TO_REFINE = 0.5


@dataclass(frozen=True)
class Region:
    """A square region of the frame: centre (pixels), side (pixels), rotation (radians, counter-clockwise
    as the person leans; 0 = upright)."""

    cx: float
    cy: float
    side: float
    rotation: float = 0.0

    def crop_to_frame(self) -> np.ndarray:
        """The 2x3 affine matrix from input pixels (0..256) to frame pixels."""
        scale = self.side / INPUT_SIZE
        cos, sin = math.cos(self.rotation) * scale, math.sin(self.rotation) * scale
        half = INPUT_SIZE / 2.0
        return np.array(
            [
                [cos, -sin, self.cx - cos * half + sin * half],
                [sin, cos, self.cy - sin * half - cos * half],
            ]
        )

    def frame_to_crop(self) -> np.ndarray:
        """The 2x3 affine matrix from frame pixels to input pixels."""
        forward = np.vstack([self.crop_to_frame(), [0.0, 0.0, 1.0]])
        return np.linalg.inv(forward)[:2]


def region_of_box(box: np.ndarray, box_scale: float) -> Region:
    """The upright square on the centre of ``box`` (x1, y1, x2, y2), ``box_scale`` × its longer side."""
    x1, y1, x2, y2 = (float(v) for v in box)
    return Region((x1 + x2) / 2.0, (y1 + y2) / 2.0, box_scale * max(x2 - x1, y2 - y1))


def region_of_alignment(hip_centre: np.ndarray, body_circle: np.ndarray) -> Region | None:
    """MediaPipe's region from the two alignment points (frame pixels), or None when they coincide."""
    dx, dy = float(body_circle[0] - hip_centre[0]), float(body_circle[1] - hip_centre[1])
    radius = math.hypot(dx, dy)
    if not math.isfinite(radius) or radius < 1.0:
        return None
    rotation = math.pi / 2.0 - math.atan2(-dy, dx)
    rotation = (rotation + math.pi) % (2.0 * math.pi) - math.pi
    return Region(float(hip_centre[0]), float(hip_centre[1]), 2.0 * radius * ROI_GROWTH, rotation)


def warp(image: np.ndarray, region: Region) -> np.ndarray:
    """The float32 network input (256, 256, 3) in [0, 1] of an RGB uint8 frame (black outside it)."""
    import cv2

    crop = cv2.warpAffine(
        image,
        region.frame_to_crop(),
        (INPUT_SIZE, INPUT_SIZE),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=(0, 0, 0),
    )
    return crop.astype(np.float32) / np.float32(255.0)


def sigmoid(values: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(values, -60.0, 60.0)))


def refine_from_heatmaps(xy: np.ndarray, heatmaps: np.ndarray) -> np.ndarray:
    """Landmarks ``xy`` (L, 2) in input pixels refined by their heatmaps (H, W, L) of logits."""
    rows, cols, channels = heatmaps.shape
    out = np.array(xy, dtype=np.float64)
    offset = (HEATMAP_KERNEL - 1) // 2
    confidence = sigmoid(heatmaps.astype(np.float64))
    for index in range(min(len(out), channels)):
        col, row = out[index, 0] / INPUT_SIZE * cols, out[index, 1] / INPUT_SIZE * rows
        if not (math.isfinite(col) and math.isfinite(row)) or not (0 <= col < cols and 0 <= row < rows):
            continue
        c, r = int(col), int(row)
        window = confidence[max(0, r - offset) : r + offset + 1, max(0, c - offset) : c + offset + 1, index]
        total = window.sum()
        if window.max() < MIN_CONFIDENCE_TO_REFINE or total <= 0:
            continue
        grid_r, grid_c = np.mgrid[
            max(0, r - offset) : min(rows, r + offset + 1), max(0, c - offset) : min(cols, c + offset + 1)
        ]
        out[index, 0] = (grid_c * window).sum() / total / cols * INPUT_SIZE
        out[index, 1] = (grid_r * window).sum() / total / rows * INPUT_SIZE
    return out


def agrees_with_box(region: Region, first: Region, box: np.ndarray) -> bool:
    """Whether a region the network proposed still frames the tracker's subject: its centre (the hips)
    inside ``box`` and its side within half to twice the box region's ``first``."""
    x1, y1, x2, y2 = (float(v) for v in box)
    inside = x1 <= region.cx <= x2 and y1 <= region.cy <= y2
    return inside and 0.5 * first.side <= region.side <= 2.0 * first.side


def share_inside(xy: np.ndarray, box: np.ndarray, grow: float, frame_size: tuple[int, int] | None = None) -> float:
    """The share of the finite points ``xy`` (L, 2) inside ``box`` grown ``grow`` times about its centre
    (0 when none is finite). With ``frame_size`` (width, height), a side of the box on the frame's border
    is open: a person cut by the frame has joints beyond it."""
    x1, y1, x2, y2 = (float(v) for v in box)
    cx, cy, hw, hh = (x1 + x2) / 2, (y1 + y2) / 2, grow * (x2 - x1) / 2, grow * (y2 - y1) / 2
    low, high = np.array([cx - hw, cy - hh]), np.array([cx + hw, cy + hh])
    if frame_size is not None:
        width, height = frame_size
        low[[x1 <= BORDER_PX, y1 <= BORDER_PX]] = -np.inf
        high[[x2 >= width - BORDER_PX, y2 >= height - BORDER_PX]] = np.inf
    seen = np.isfinite(xy).all(axis=1)
    if not seen.any():
        return 0.0
    inside = ((xy[seen] >= low) & (xy[seen] <= high)).all(axis=1)
    return float(inside.mean())


def mask_outside(crop: np.ndarray, region: Region, box: np.ndarray, grow: float) -> np.ndarray:
    """``crop`` (the network input of ``region``) black outside ``box`` grown ``grow`` times about its centre."""
    import cv2

    x1, y1, x2, y2 = (float(v) for v in box)
    cx, cy, hw, hh = (x1 + x2) / 2, (y1 + y2) / 2, grow * (x2 - x1) / 2, grow * (y2 - y1) / 2
    corners = np.array([[cx - hw, cy - hh], [cx + hw, cy - hh], [cx + hw, cy + hh], [cx - hw, cy + hh]])
    matrix = region.frame_to_crop()
    inside = corners @ matrix[:, :2].T + matrix[:, 2]
    mask = np.zeros(crop.shape[:2], np.uint8)
    cv2.fillConvexPoly(mask, np.round(inside * 16).astype(np.int32), 1, lineType=cv2.LINE_8, shift=4)
    return crop * mask[..., None].astype(crop.dtype)


def to_frame(xy: np.ndarray, region: Region) -> np.ndarray:
    """Input pixels (L, 2) → frame pixels (L, 2)."""
    matrix = region.crop_to_frame()
    return np.asarray(xy, dtype=np.float64) @ matrix[:, :2].T + matrix[:, 2]


__all__ = [
    "BODY_CIRCLE",
    "agrees_with_box",
    "mask_outside",
    "share_inside",
    "MIN_SHARE_INSIDE",
    "NUM_BODY_LANDMARKS",
    "HIP_CENTRE",
    "INPUT_SIZE",
    "NUM_OUTPUT_LANDMARKS",
    "Region",
    "refine_from_heatmaps",
    "region_of_alignment",
    "region_of_box",
    "sigmoid",
    "to_frame",
    "warp",
]
