"""Qualisys calibrations (QTM's ``.qca.txt`` XML export) → hipkin's calibration document.

:func:`read_qca` turns the file into the same document a calibration TOML parses to (one table per
camera: ``size``, ``matrix``, ``distortions``, ``rotation``, ``translation``; the Pose2Sim TOML it
corresponds to), so :func:`hipkin_core.camera_calibration.load_cameras` reads ``.qca.txt`` files as it
reads TOML ones, with the same checks::

    rig = load_cameras("Calib.qca.txt")                       # sizes as calibrated (fov_video)
    rig = parse_cameras(read_qca("Calib.qca.txt", image_sizes={"cam01": (1080, 1920)}), origin="Calib.qca.txt")

One ``<camera>`` per camera under ``<cameras>``; what is read and how it maps onto hipkin's (OpenCV's)
conventions (:mod:`hipkin_core.camera_calibration`)::

    <camera serial="cam01" model="Miqus Video" viewrotation="0">         name = serial
      <fov_video left="0" top="0" right="1087" bottom="1919"/>           size = right-left+1, bottom-top+1
      <transform x="1460.2" y="-1909.2" z="1896.5" r11=… r33=…/>         camera centre (mm) and axes
      <intrinsic focalLengthU=… focalLengthV=… centerPointU=… centerPointV=…   (sensor units × 64)
                 radialDistortion1..3=… tangentalDistortion1..2=… skew="0"/>

* **Extrinsics.** ``x, y, z`` is the camera's centre in the world (millimetres → metres). The rows
  ``(ri1, ri2, ri3)`` of ``r11…r33`` are the camera's x, y, z axes in world coordinates, in Qualisys'
  camera frame (x right, y *up*, looking along −z). hipkin's (OpenCV's) frame has y down and z forward,
  so the world → camera rotation is ``R = diag(1, −1, −1) · [rij]`` and ``t = −R · centre``.
* **Intrinsics.** Focal lengths and the principal point are in sensor sub-pixels (1/64 pixel) of the
  full sensor; the principal point is moved into the video window (``− left``, ``− top``).
* **Distortion.** ``radialDistortion1..3`` and ``tangentalDistortion1..2`` are taken as written as
  OpenCV's k1, k2, k3 and p1, p2 (dimensionless, on normalised coordinates). Pose2Sim's converter
  divides them by 64 as well; on its own demo (``Demo_SinglePerson/calibration/Calib.qca.txt``) the
  values as written agree with the OpenCV checkerboard calibration of the same cameras that Pose2Sim
  shipped earlier (k1 ≈ −0.05, k2 ≈ 0.15), and straighten its checkerboard images better in all four
  cameras; divided by 64 they are practically no distortion.
* **Which cameras.** Cameras whose ``model`` names a video or hybrid camera (or is ``none``/absent,
  as in files written by other tools) are kept, in file order; marker-only cameras (``Miqus M3``,
  ``Oqus 7+``, …) have no video and are left out.
* **Video size.** The intrinsics are for the ``fov_video`` window at sensor resolution. Give
  ``image_sizes`` (camera → the decoded video's width, height) when a video's frames differ: a uniform
  scale (e.g. 2× binning) scales the intrinsics; up to 16 pixels fewer or more on one axis (a codec
  cropping or padding to a multiple of 16, e.g. 1080 vs 1088) is taken as cropped/padded at the right or
  bottom edge, intrinsics unchanged; anything else is refused. :func:`fit_table` does the same for one
  camera's table.

Refused (each naming the file, the camera and the field, found vs expected): not XML, no cameras, a
missing or non-numeric attribute, a window or focal length that is not positive, a non-zero
``viewrotation`` (a camera mounted rotated in QTM; rotate the calibration first), a non-zero ``skew``,
a rotation that is not one.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ElementTree
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hipkin_core.errors import ValidationError

#: Qualisys' sensor coordinates are in 1/64 pixel.
SUBPIXELS = 64.0
#: The most pixels a codec crops or pads one image axis by (macroblocks of 16).
CODEC_PADDING_PX = 16
_VIDEO_MODELS = ("video", "hybrid", "none")
_AXIS_FLIP = np.diag([1.0, -1.0, -1.0])  # Qualisys camera (y up, looking along −z) → OpenCV (y down, z forward)


def is_qca(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is named as a Qualisys calibration (``.qca.txt`` or ``.qca``)."""
    name = Path(path).name.lower()
    return name.endswith(".qca.txt") or name.endswith(".qca")


def read_qca(
    path: str | os.PathLike[str], *, image_sizes: Mapping[str, tuple[int, int]] | None = None
) -> dict[str, dict[str, Any]]:
    """The calibration document of a Qualisys ``.qca.txt`` file's video cameras (see the module
    docstring), each fitted to ``image_sizes[name]`` (the decoded video's width, height) where given."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8", errors="strict")
    except FileNotFoundError:
        raise ValidationError(f"{source}: no such Qualisys calibration file") from None
    except UnicodeDecodeError as error:
        raise ValidationError(f"{source}: not a text file ({error})") from None
    except OSError as error:
        raise ValidationError(f"{source}: cannot read the calibration file ({error.strerror or error})") from None
    return parse_qca(text, origin=source, image_sizes=image_sizes)


def parse_qca(
    text: str, *, origin: str = "qca", image_sizes: Mapping[str, tuple[int, int]] | None = None
) -> dict[str, dict[str, Any]]:
    """:func:`read_qca` on the file's text (``origin`` names it in errors)."""
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as error:
        raise ValidationError(f"{origin}: not a Qualisys calibration: not valid XML ({error})") from None
    if root.tag != "calibration":
        raise ValidationError(
            f"{origin}: expected a <calibration> root element (Qualisys .qca.txt), found <{root.tag}>"
        )
    elements = root.findall("cameras/camera")
    if not elements:
        raise ValidationError(f"{origin}: no <cameras>/<camera> elements; expected one per camera")
    tables = [_table(element, origin, index) for index, element in enumerate(elements, start=1) if _is_video(element)]
    if not tables:
        models = sorted({element.get("model", "") for element in elements})
        raise ValidationError(f"{origin}: no video cameras (models {models}); expected a model naming video or hybrid")
    names = [table["name"] for table in tables]
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise ValidationError(f"{origin}: camera serials must be unique, found {repeated} more than once")
    sizes = dict(image_sizes or {})
    unknown = sorted(set(sizes) - set(names))
    if unknown:
        raise ValidationError(
            f"{origin}: image_sizes names cameras {unknown} not in the file; it has {', '.join(names)}"
        )
    return {
        table["name"]: fit_table(table, sizes[table["name"]], origin=origin) if table["name"] in sizes else table
        for table in tables
    }


def fit_table(table: Mapping[str, Any], image_size: tuple[int, int], *, origin: str = "qca") -> dict[str, Any]:
    """A camera table for frames of ``image_size`` (width, height): the same; uniformly scaled
    (intrinsics scaled about pixel centres); or cropped/padded by up to :data:`CODEC_PADDING_PX` on one
    axis at the right or bottom (intrinsics unchanged). Anything else is refused, naming ``origin`` and
    the camera."""
    name = table["name"]
    width, height = int(image_size[0]), int(image_size[1])
    old_w, old_h = int(table["size"][0]), int(table["size"][1])
    if width <= 0 or height <= 0:
        raise ValidationError(f"{origin}: camera {name!r}: image size must be positive, found {width}×{height}")
    matrix = np.array(table["matrix"], dtype=np.float64)
    scale_x, scale_y = width / old_w, height / old_h
    one_axis = width == old_w or height == old_h
    if one_axis and abs(width - old_w) <= CODEC_PADDING_PX and abs(height - old_h) <= CODEC_PADDING_PX:
        pass  # the same size, or a codec's crop/padding at the far edge: the pixels kept stay where they were
    elif abs(scale_x - scale_y) <= 1.0 / max(old_w, old_h):
        matrix[0, :] *= scale_x
        matrix[1, :] *= scale_y
        matrix[0, 2] += 0.5 * (scale_x - 1.0)  # pixel centres at integers: u' + ½ = s (u + ½)
        matrix[1, 2] += 0.5 * (scale_y - 1.0)
        matrix[2] = (0.0, 0.0, 1.0)
    else:
        rotated = (width, height) == (old_h, old_w)
        hint = " (the other orientation: a rotated video needs a rotated calibration)" if rotated else ""
        raise ValidationError(
            f"{origin}: camera {name!r}: video frames {width}×{height} px do not fit the calibrated "
            f"{old_w}×{old_h} px window{hint}; expected the same size, a uniform scale of it, or up to "
            f"{CODEC_PADDING_PX} px cropped or padded on one axis"
        )
    return {**table, "size": [width, height], "matrix": matrix.tolist()}


def _is_video(element: ElementTree.Element) -> bool:
    model = (element.get("model") or "none").lower()
    return any(word in model for word in _VIDEO_MODELS)


def _table(element: ElementTree.Element, origin: str, index: int) -> dict[str, Any]:
    name = (element.get("serial") or "").strip()
    if not name:
        raise ValidationError(f"{origin}: camera #{index}: serial: expected a camera serial or name, found none")
    where = f"{origin}: camera {name!r}"
    rotation = element.get("viewrotation", "0").strip()
    if rotation not in ("0", "0.0", ""):
        raise ValidationError(
            f"{where}: viewrotation: expected 0, found {rotation!r} (a camera rotated in QTM is not supported; "
            "export the calibration unrotated or rotate it first)"
        )
    fov = _numbers(element, "fov_video", ("left", "top", "right", "bottom"), where)
    width, height = fov["right"] - fov["left"] + 1, fov["bottom"] - fov["top"] + 1
    if width <= 0 or height <= 0 or not all(float(v).is_integer() for v in fov.values()):
        raise ValidationError(
            f"{where}: <fov_video>: expected whole pixels with right ≥ left and bottom ≥ top, found {fov}"
        )
    intrinsic_fields = ("focalLengthU", "focalLengthV", "centerPointU", "centerPointV")
    distortion_fields = ("radialDistortion1", "radialDistortion2", "tangentalDistortion1", "tangentalDistortion2")
    intrinsic = _numbers(element, "intrinsic", intrinsic_fields + distortion_fields, where)
    optional = _numbers(element, "intrinsic", ("radialDistortion3", "skew"), where, default=0.0)
    for field in ("focalLengthU", "focalLengthV"):
        if intrinsic[field] <= 0:
            raise ValidationError(
                f"{where}: <intrinsic>: {field}: expected a positive focal length, found {intrinsic[field]}"
            )
    if optional["skew"] != 0:
        raise ValidationError(
            f"{where}: <intrinsic>: skew: expected 0, found {optional['skew']} (skew is not supported)"
        )
    matrix = np.array(
        [
            [intrinsic["focalLengthU"] / SUBPIXELS, 0.0, intrinsic["centerPointU"] / SUBPIXELS - fov["left"]],
            [0.0, intrinsic["focalLengthV"] / SUBPIXELS, intrinsic["centerPointV"] / SUBPIXELS - fov["top"]],
            [0.0, 0.0, 1.0],
        ]
    )
    distortion = (
        intrinsic["radialDistortion1"],
        intrinsic["radialDistortion2"],
        intrinsic["tangentalDistortion1"],
        intrinsic["tangentalDistortion2"],
        optional["radialDistortion3"],
    )
    transform = _numbers(element, "transform", ("x", "y", "z") + _ROTATION_FIELDS, where)
    axes = np.array([transform[field] for field in _ROTATION_FIELDS]).reshape(3, 3)
    if not np.allclose(axes @ axes.T, np.eye(3), atol=1e-4) or np.linalg.det(axes) < 0:
        raise ValidationError(
            f"{where}: <transform>: r11…r33: expected a rotation (orthonormal, determinant +1), "
            f"found {axes.round(6).tolist()}"
        )
    axes = _orthonormal(axes)
    world_to_camera = _AXIS_FLIP @ axes
    centre = np.array([transform["x"], transform["y"], transform["z"]]) / 1000.0
    return {
        "name": name,
        "size": [int(width), int(height)],
        "matrix": matrix.tolist(),
        "distortions": list(distortion),
        "rotation": world_to_camera.tolist(),
        "translation": (-world_to_camera @ centre).tolist(),
    }


_ROTATION_FIELDS = tuple(f"r{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3))


def _orthonormal(matrix: np.ndarray) -> np.ndarray:
    """The nearest rotation to a nearly orthonormal matrix (files round to a few digits)."""
    u, _, vt = np.linalg.svd(matrix)
    return np.asarray(u @ vt)


def _numbers(
    element: ElementTree.Element,
    child: str,
    fields: tuple[str, ...],
    where: str,
    default: float | None = None,
) -> dict[str, float]:
    node = element.find(child)
    if node is None:
        if default is not None:
            return dict.fromkeys(fields, default)
        raise ValidationError(f"{where}: <{child}>: missing; expected an element with {', '.join(fields)}")
    out = {}
    for field in fields:
        raw = node.get(field)
        if raw is None:
            if default is not None:
                out[field] = default
                continue
            raise ValidationError(f"{where}: <{child}>: {field}: missing; expected a number")
        try:
            value = float(raw)
        except ValueError:
            raise ValidationError(f"{where}: <{child}>: {field}: expected a number, found {raw!r}") from None
        if not np.isfinite(value):
            raise ValidationError(f"{where}: <{child}>: {field}: expected a finite number, found {raw!r}")
        out[field] = value
    return out


__all__ = ["CODEC_PADDING_PX", "SUBPIXELS", "fit_table", "is_qca", "parse_qca", "read_qca"]
