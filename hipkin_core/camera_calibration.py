"""Calibrated cameras from a TOML file: intrinsics, lens distortion and extrinsics (OpenCV conventions).

The file is **Pose2Sim's calibration TOML** (its ``Calib*.toml`` is read as it is), which hipkin also
writes and extends slightly. One table per camera (the table name is the camera's key; ``[metadata]``
is Pose2Sim's own and ignored)::

    [cam_01]
    name = "side"                         # optional; defaults to the table name
    size = [1920, 1080]                   # image width, height in pixels (the upright video's size)
    matrix = [[1500, 0, 960], [0, 1500, 540], [0, 0, 1]]   # K: fx, fy, cx, cy in pixels
    distortions = [k1, k2, p1, p2]        # or [k1, k2, p1, p2, k3] (OpenCV's order); default none
    rotation = [rx, ry, rz]               # world → camera, a Rodrigues vector (rad) or a 3×3 matrix
    translation = [tx, ty, tz]            # world → camera, metres: x_cam = R · X_world + t
    fisheye = false                       # true: OpenCV's fisheye model, distortions = [k1, k2, k3, k4]

Conventions (OpenCV's): the camera frame has x right, y down, z forward; a world point ``X`` is
``x_cam = R X + t`` in it; pixels are ``u = fx·x'' + cx``, ``v = fy·y'' + cy`` where ``(x'', y'')`` are
the normalised coordinates ``(x/z, y/z)`` distorted by the radial (k1, k2, k3) and tangential (p1, p2)
model — or, with ``fisheye = true``, OpenCV's fisheye (equidistant) model: ``θ = atan(r)``,
``θd = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸)``, the normalised point scaled by ``θd / r``. The world
frame is whatever the calibration used (any right-handed frame, metres); hipkin's 3D angle extractors
estimate the body's axes from the data, so it need not be aligned with the walker. Errors name the
file, the camera and the field.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from hipkin_core.errors import ValidationError
from hipkin_core.qca_calibration import is_qca, read_qca
from hipkin_core.tomlfile import parse_model, read_toml

#: Tables of a Pose2Sim calibration file that are not cameras.
NON_CAMERA_TABLES: frozenset[str] = frozenset({"metadata"})
_UNDISTORT_ITERATIONS = 20


def rodrigues(vector: Sequence[float] | np.ndarray) -> np.ndarray:
    """The 3×3 rotation matrix of a rotation vector (axis × angle in radians), as OpenCV's ``Rodrigues``."""
    r = np.asarray(vector, dtype=np.float64).reshape(3)
    angle = float(np.linalg.norm(r))
    if angle < 1e-15:
        return np.eye(3)
    k = r / angle
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * cross + (1.0 - np.cos(angle)) * (cross @ cross)


def rotation_vector(matrix: np.ndarray) -> np.ndarray:
    """The rotation vector of a 3×3 rotation matrix (the inverse of :func:`rodrigues`)."""
    from scipy.spatial.transform import Rotation

    return np.asarray(Rotation.from_matrix(np.asarray(matrix, dtype=np.float64)).as_rotvec())


class CameraEntry(BaseModel):
    """One camera table of the file, as written (validated; see the module docstring)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str | None = Field(default=None, min_length=1)
    size: tuple[float, float]
    matrix: tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]
    distortions: tuple[float, ...] = ()
    rotation: (
        tuple[float, float, float]
        | tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]
    )
    translation: tuple[float, float, float]
    fisheye: bool = False

    @field_validator("size")
    @classmethod
    def _whole_positive_size(cls, value: tuple[float, float]) -> tuple[float, float]:
        if any(not (v > 0 and float(v).is_integer()) for v in value):
            raise ValueError(f"expected the image width and height in whole pixels, found {list(value)}")
        return value

    @field_validator("distortions")
    @classmethod
    def _opencv_coefficients(cls, value: tuple[float, ...]) -> tuple[float, ...]:
        if len(value) not in (0, 4, 5):
            raise ValueError(f"expected 4 (k1, k2, p1, p2) or 5 (… k3) coefficients, found {len(value)}")
        return value

    @field_validator("matrix")
    @classmethod
    def _pinhole(cls, value: Any) -> Any:
        k = np.asarray(value, dtype=np.float64)
        if not np.isfinite(k).all() or k[0, 0] <= 0 or k[1, 1] <= 0:
            raise ValueError(f"expected finite positive focal lengths fx = K[0][0], fy = K[1][1], found {k.tolist()}")
        if k[1, 0] != 0 or k[2, 0] != 0 or k[2, 1] != 0 or k[2, 2] != 1:
            raise ValueError(f"expected an upper-triangular K with K[2] = [0, 0, 1], found {k.tolist()}")
        return value

    @model_validator(mode="after")
    def _checks(self) -> CameraEntry:
        if self.fisheye and len(self.distortions) not in (0, 4):
            raise ValueError(f"fisheye = true: expected 4 distortions (k1, k2, k3, k4), found {len(self.distortions)}")
        values = np.concatenate([np.ravel(self.rotation), self.translation, self.distortions])
        if not np.isfinite(values).all():
            raise ValueError("rotation, translation and distortions must be finite numbers")
        if np.shape(self.rotation) == (3, 3):
            r = np.asarray(self.rotation, dtype=np.float64)
            if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
                raise ValueError("rotation: a 3×3 matrix must be a rotation (orthonormal, determinant +1)")
        return self


@dataclass(frozen=True, eq=False)
class CameraCalibration:
    """One calibrated camera: ``intrinsics`` K (3×3), ``distortion`` (k1, k2, p1, p2, k3 — or with
    ``fisheye`` k1, k2, k3, k4), world → camera ``rotation`` R (3×3) and ``translation`` t (3,) in metres,
    ``image_size`` (width, height) px."""

    name: str
    image_size: tuple[int, int]
    intrinsics: np.ndarray
    distortion: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    fisheye: bool = False

    @classmethod
    def create(
        cls,
        name: str,
        image_size: tuple[int, int],
        intrinsics: np.ndarray,
        rotation: np.ndarray,
        translation: np.ndarray,
        distortion: Sequence[float] = (),
        fisheye: bool = False,
    ) -> CameraCalibration:
        """A camera from arrays (``rotation``: a 3×3 matrix or a rotation vector), checked like a file's."""
        entry = _entry(
            {
                "name": name,
                "size": list(image_size),
                "matrix": np.asarray(intrinsics, dtype=float).tolist(),
                "distortions": list(distortion),
                "rotation": np.asarray(rotation, dtype=float).tolist(),
                "translation": np.asarray(translation, dtype=float).tolist(),
                "fisheye": fisheye,
            },
            origin=f"camera {name!r}",
        )
        return cls.from_entry(name, entry)

    @classmethod
    def from_entry(cls, key: str, entry: CameraEntry) -> CameraCalibration:
        rotation = np.asarray(entry.rotation, dtype=np.float64)
        matrix = rotation if rotation.shape == (3, 3) else rodrigues(rotation)
        distortion = np.zeros(4 if entry.fisheye else 5)
        distortion[: len(entry.distortions)] = entry.distortions
        return cls(
            name=entry.name or key,
            image_size=(int(entry.size[0]), int(entry.size[1])),
            intrinsics=_frozen(np.asarray(entry.matrix, dtype=np.float64)),
            distortion=_frozen(distortion),
            rotation=_frozen(matrix),
            translation=_frozen(np.asarray(entry.translation, dtype=np.float64)),
            fisheye=entry.fisheye,
        )

    @property
    def centre(self) -> np.ndarray:
        """The camera's position in the world frame (metres): ``−Rᵀ t``."""
        return -self.rotation.T @ self.translation

    @property
    def extrinsics(self) -> np.ndarray:
        """3×4 ``[R | t]``: world points (homogeneous) → camera frame."""
        return np.concatenate([self.rotation, self.translation[:, None]], axis=1)

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 3) → camera frame (..., 3), metres."""
        return np.asarray(points, dtype=np.float64) @ self.rotation.T + self.translation

    def project(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 3) → pixels (..., 2) through the lens model; NaN at or behind the camera."""
        camera = self.to_camera(points)
        z = camera[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            normalised = np.where((z > 0)[..., None], camera[..., :2] / z[..., None], np.nan)
        return self.to_pixels(self.distort(normalised))

    def distort(self, normalised: np.ndarray) -> np.ndarray:
        """Ideal normalised coordinates (..., 2) → distorted ones (OpenCV's radial + tangential model, or
        its fisheye model)."""
        if self.fisheye:
            r = np.linalg.norm(normalised, axis=-1)
            theta = np.arctan(r)
            with np.errstate(invalid="ignore", divide="ignore"):
                scale = np.where(r > 1e-12, _fisheye_theta_d(theta, self.distortion) / r, 1.0)
            return normalised * scale[..., None]
        k1, k2, p1, p2, k3 = self.distortion
        x, y = normalised[..., 0], normalised[..., 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return np.stack([xd, yd], axis=-1)

    def to_pixels(self, normalised: np.ndarray) -> np.ndarray:
        k = self.intrinsics
        x, y = normalised[..., 0], normalised[..., 1]
        return np.stack([k[0, 0] * x + k[0, 1] * y + k[0, 2], k[1, 1] * y + k[1, 2]], axis=-1)

    def undistort(self, pixels: np.ndarray) -> np.ndarray:
        """Pixels (..., 2) → ideal normalised coordinates (..., 2): K inverted, then the lens model inverted
        by fixed-point iteration (as OpenCV's ``undistortPoints``; exact without distortion)."""
        k = self.intrinsics
        pixels = np.asarray(pixels, dtype=np.float64)
        yd = (pixels[..., 1] - k[1, 2]) / k[1, 1]
        xd = (pixels[..., 0] - k[0, 2] - k[0, 1] * yd) / k[0, 0]
        if not self.distortion.any():
            return np.stack([xd, yd], axis=-1)
        if self.fisheye:
            return _fisheye_undistort(np.stack([xd, yd], axis=-1), self.distortion)
        k1, k2, p1, p2, k3 = self.distortion
        x, y = xd.copy(), yd.copy()
        for _ in range(_UNDISTORT_ITERATIONS):
            r2 = x * x + y * y
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
            dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
            x, y = (xd - dx) / radial, (yd - dy) / radial
        return np.stack([x, y], axis=-1)

    def describe(self) -> dict[str, Any]:
        """JSON-ready (for provenance): name, size, K, distortion, rotation vector, translation."""
        return {
            "name": self.name,
            "image_size": list(self.image_size),
            "matrix": self.intrinsics.tolist(),
            "distortions": self.distortion.tolist(),
            "rotation": rotation_vector(self.rotation).tolist(),
            "translation": self.translation.tolist(),
            "fisheye": self.fisheye,
        }


@dataclass(frozen=True)
class CameraRig:
    """The calibrated cameras of one recording, in file order; ``source`` names the file."""

    cameras: tuple[CameraCalibration, ...]
    source: str = "cameras"

    def __post_init__(self) -> None:
        if not self.cameras:
            raise ValidationError(f"{self.source}: no camera tables found; expected one [table] per camera")
        names = [camera.name for camera in self.cameras]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValidationError(f"{self.source}: camera names must be unique, found {repeated} more than once")

    def __len__(self) -> int:
        return len(self.cameras)

    def __iter__(self) -> Iterator[CameraCalibration]:
        return iter(self.cameras)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(camera.name for camera in self.cameras)

    def camera(self, name: str) -> CameraCalibration:
        for camera in self.cameras:
            if camera.name == name:
                return camera
        raise ValidationError(f"{self.source}: no camera named {name!r}; the file has {', '.join(self.names)}")

    def select(self, names: Sequence[str] | None) -> tuple[CameraCalibration, ...]:
        """The cameras named (in that order), or all of them in file order."""
        return self.cameras if names is None else tuple(self.camera(name) for name in names)

    def write(self, path: str | os.PathLike[str]) -> None:
        """Write the rig as a calibration TOML (Pose2Sim's layout, rotation as a Rodrigues vector)."""
        lines = []
        for index, camera in enumerate(self.cameras, start=1):
            info = camera.describe()
            lines += [
                f"[cam_{index:02d}]",
                f'name = "{camera.name}"',
                f"size = {_toml(info['image_size'])}",
                f"matrix = {_toml(info['matrix'])}",
                f"distortions = {_toml(info['distortions'])}",
                f"rotation = {_toml(info['rotation'])}",
                f"translation = {_toml(info['translation'])}",
                f"fisheye = {'true' if camera.fisheye else 'false'}",
                "",
            ]
        with open(path, "w", encoding="utf-8") as handle:
            handle.write("\n".join(lines))


def _fisheye_theta_d(theta: np.ndarray, k: np.ndarray) -> np.ndarray:
    t2 = theta * theta
    return theta * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))


def _fisheye_undistort(distorted: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Distorted normalised fisheye coordinates (..., 2) → ideal ones: θ from θd by Newton's method."""
    theta_d = np.linalg.norm(distorted, axis=-1)
    theta = theta_d.copy()
    for _ in range(_UNDISTORT_ITERATIONS):
        t2 = theta * theta
        slope = 1.0 + t2 * (3 * k[0] + t2 * (5 * k[1] + t2 * (7 * k[2] + t2 * 9 * k[3])))
        theta = theta - (_fisheye_theta_d(theta, k) - theta_d) / slope
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(theta_d > 1e-12, np.tan(theta) / theta_d, 1.0)
    return distorted * scale[..., None]


def _toml(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(float(value)) if isinstance(value, float) else str(value)


def _frozen(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=np.float64)
    array.setflags(write=False)
    return array


def _entry(document: Mapping[str, Any], *, origin: str) -> CameraEntry:
    return parse_model(CameraEntry, document, origin=origin, root="camera")


def parse_cameras(document: Mapping[str, Any], *, origin: str = "cameras") -> CameraRig:
    """A :class:`CameraRig` from a parsed calibration document (tables other than ``metadata`` are cameras)."""
    cameras = []
    for key, table in document.items():
        if key in NON_CAMERA_TABLES:
            continue
        if not isinstance(table, Mapping):
            raise ValidationError(
                f"{origin}: {key}: expected a camera table ([{key}] with size, matrix, rotation, translation), "
                f"found {type(table).__name__} {table!r}"
            )
        cameras.append(CameraCalibration.from_entry(key, _entry(table, origin=f"{origin}: camera [{key}]")))
    return CameraRig(tuple(cameras), origin)


def load_cameras(
    path: str | os.PathLike[str], *, image_sizes: Mapping[str, tuple[int, int]] | None = None
) -> CameraRig:
    """Read a calibration TOML (Pose2Sim's format, see the module docstring), or a Qualisys
    ``.qca.txt`` (:mod:`hipkin_core.qca_calibration`; its cameras fitted to ``image_sizes[name]``, the
    decoded videos' width and height, where given); errors name the file, the camera and the field."""
    if is_qca(path):
        return parse_cameras(read_qca(path, image_sizes=image_sizes), origin=str(path))
    return parse_cameras(read_toml(path, what="camera calibration file"), origin=str(path))


__all__ = [
    "CameraCalibration",
    "CameraEntry",
    "CameraRig",
    "load_cameras",
    "parse_cameras",
    "rodrigues",
    "rotation_vector",
]
