"""Qualisys .qca.txt calibrations: a synthetic file written from a known camera (projection round trip
and the physical meaning of each field), fitting to the video's size, refused files, and Pose2Sim's real
demo calibration when its wheel is at hand."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

from hipkin_core.camera_calibration import CameraCalibration, load_cameras, parse_cameras, rodrigues
from hipkin_core.errors import ValidationError
from hipkin_core.qca_calibration import is_qca, parse_qca, read_qca

FLIP = np.diag([1.0, -1.0, -1.0])
WHEEL_NAME = "pose2sim-0.10.49-py3-none-any.whl"
DEMO_MEMBER = "Pose2Sim/Demo_SinglePerson/calibration/Calib.qca.txt"


def _known_camera(name: str = "cam07") -> CameraCalibration:
    return CameraCalibration.create(
        name,
        (1088, 1920),
        np.array([[1650.0, 0.0, 530.0], [0.0, 1655.0, 950.0], [0.0, 0.0, 1.0]]),
        rotation=[1.6, 1.0, -0.4],
        translation=[0.3, 0.9, 2.9],
        distortion=(-0.05, 0.14, 0.0006, -0.0007, 0.01),
    )


def _camera_xml(camera: CameraCalibration, *, left: int = 0, top: int = 0, **overrides: str) -> str:
    """The <camera> element Qualisys would write for ``camera`` (OpenCV conventions), its video window
    at (``left``, ``top``) of the sensor; ``overrides`` replace attributes by name."""
    axes = FLIP @ camera.rotation  # rows: the camera's x, y (up), z (backwards) axes in the world
    centre = camera.centre * 1000.0
    k = camera.intrinsics
    k1, k2, p1, p2, k3 = camera.distortion
    width, height = camera.image_size
    attrs = {
        "serial": camera.name,
        "model": "Miqus Video",
        "viewrotation": "0",
        "left": str(left),
        "top": str(top),
        "right": str(left + width - 1),
        "bottom": str(top + height - 1),
        "x": repr(float(centre[0])),
        "y": repr(float(centre[1])),
        "z": repr(float(centre[2])),
        **{f"r{i + 1}{j + 1}": repr(float(axes[i, j])) for i in range(3) for j in range(3)},
        "focalLengthU": repr(float(k[0, 0] * 64)),
        "focalLengthV": repr(float(k[1, 1] * 64)),
        "centerPointU": repr(float((k[0, 2] + left) * 64)),
        "centerPointV": repr(float((k[1, 2] + top) * 64)),
        "radialDistortion1": repr(float(k1)),
        "radialDistortion2": repr(float(k2)),
        "radialDistortion3": repr(float(k3)),
        "tangentalDistortion1": repr(float(p1)),
        "tangentalDistortion2": repr(float(p2)),
        "skew": "0",
    }
    attrs.update(overrides)
    a = attrs
    window = f'left="{a["left"]}" top="{a["top"]}" right="{a["right"]}" bottom="{a["bottom"]}"'
    rotation = " ".join(f'{key}="{a[key]}"' for key in attrs if key.startswith("r") and len(key) == 3)
    intrinsic = " ".join(
        f'{key}="{a[key]}"'
        for key in (
            "focalLengthU",
            "focalLengthV",
            "centerPointU",
            "centerPointV",
            "radialDistortion1",
            "radialDistortion2",
            "radialDistortion3",
            "tangentalDistortion1",
            "tangentalDistortion2",
            "skew",
        )
    )
    return (
        f'<camera active="1" serial="{a["serial"]}" model="{a["model"]}" viewrotation="{a["viewrotation"]}">'
        f"<fov_marker {window}/><fov_video {window}/>"
        f'<transform x="{a["x"]}" y="{a["y"]}" z="{a["z"]}" {rotation}/>'
        f"<intrinsic {intrinsic}/></camera>"
    )


def _qca(*cameras: str) -> str:
    return "<?xml version='1.0'?><calibration><cameras>" + "".join(cameras) + "</cameras></calibration>"


def _write(tmp_path: Path, text: str, name: str = "Calib.qca.txt") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _world_points(camera: CameraCalibration, count: int = 50) -> np.ndarray:
    """Points 2–5 m in front of ``camera``, within its view."""
    rng = np.random.default_rng(3)
    local = np.column_stack([rng.uniform(-0.5, 0.5, count), rng.uniform(-0.8, 0.8, count), rng.uniform(2, 5, count)])
    return (local - camera.translation) @ camera.rotation  # camera frame → world


def test_a_written_camera_projects_as_the_original(tmp_path):
    camera = _known_camera()
    rig = load_cameras(_write(tmp_path, _qca(_camera_xml(camera, left=8, top=4))))
    got = rig.camera("cam07")
    assert got.image_size == (1088, 1920)
    points = _world_points(camera)
    np.testing.assert_allclose(got.project(points), camera.project(points), atol=1e-6)
    np.testing.assert_allclose(got.centre, camera.centre, atol=1e-9)
    np.testing.assert_allclose(got.distortion, camera.distortion)


def test_fields_mean_what_qualisys_means():
    """Independent of the round trip: the camera sits at x, y, z (mm), looks along its −z row and its
    y row is up in the image; the principal point is the sensor's, less the video window's corner."""
    axes = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # x→world y, y(up)→world z, z→world x
    attrs = {f"r{i + 1}{j + 1}": repr(float(axes[i, j])) for i in range(3) for j in range(3)}
    camera = _known_camera()
    xml = _camera_xml(camera, left=10, top=20, x="2000", y="-500", z="1500", **attrs)
    got = parse_cameras(parse_qca(_qca(xml))).camera("cam07")
    np.testing.assert_allclose(got.centre, [2.0, -0.5, 1.5], atol=1e-12)
    ahead = got.centre - 3.0 * axes[2]
    np.testing.assert_allclose(got.project(ahead), [530.0, 950.0], atol=1e-9)  # centerPoint/64 − (left, top)
    up = got.project(ahead + 0.2 * axes[1])
    right = got.project(ahead + 0.2 * axes[0])
    assert up[1] < 950.0 - 50 and abs(up[0] - 530.0) < 0.05
    assert right[0] > 530.0 + 50 and abs(right[1] - 950.0) < 0.05


def test_image_sizes_scale_or_keep_the_intrinsics(tmp_path):
    camera = _known_camera()
    path = _write(tmp_path, _qca(_camera_xml(camera)))
    half = parse_cameras(read_qca(path, image_sizes={"cam07": (544, 960)})).camera("cam07")
    points = _world_points(camera)
    np.testing.assert_allclose(half.project(points) + 0.5, 0.5 * (camera.project(points) + 0.5), atol=1e-6)
    cropped = parse_cameras(read_qca(path, image_sizes={"cam07": (1080, 1920)})).camera("cam07")
    assert cropped.image_size == (1080, 1920)
    np.testing.assert_allclose(cropped.intrinsics, camera.intrinsics)
    with pytest.raises(ValidationError, match=r"cam07.*1920×1088 px do not fit.*1088×1920.*rotated"):
        read_qca(path, image_sizes={"cam07": (1920, 1088)})
    with pytest.raises(ValidationError, match=r"cam07.*1000×1920 px do not fit"):
        read_qca(path, image_sizes={"cam07": (1000, 1920)})
    with pytest.raises(ValidationError, match=r"image_sizes names cameras \['cam99'\].*cam07"):
        read_qca(path, image_sizes={"cam99": (1088, 1920)})


def test_marker_cameras_are_left_out_and_file_order_kept(tmp_path):
    video_b = _camera_xml(_known_camera("b"), model="Miqus Hybrid")
    marker = _camera_xml(_known_camera("m"), model="Miqus M3")
    video_a = _camera_xml(_known_camera("a"), model="none")
    rig = load_cameras(_write(tmp_path, _qca(video_b, marker, video_a), name="lab.QCA"))
    assert rig.names == ("b", "a")
    assert is_qca("x.qca.txt") and is_qca("X.QCA") and not is_qca("cams.toml")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("not xml <", r"not valid XML"),
        ("<cameras/>", r"expected a <calibration> root element.*found <cameras>"),
        ("<calibration><cameras/></calibration>", r"no <cameras>/<camera> elements"),
        (_qca(_camera_xml(_known_camera(), model="Oqus 7+")), r"no video cameras \(models \['Oqus 7\+'\]\)"),
        (_qca(_camera_xml(_known_camera(), serial="")), r"camera #1: serial: expected a camera serial"),
        (_qca(_camera_xml(_known_camera(), focalLengthU="abc")), r"'cam07': <intrinsic>: focalLengthU: .*found 'abc'"),
        (_qca(_camera_xml(_known_camera(), focalLengthV="-5")), r"'cam07': <intrinsic>: focalLengthV: expected a pos"),
        (_qca(_camera_xml(_known_camera(), x="nan")), r"'cam07': <transform>: x: expected a finite number"),
        (_qca(_camera_xml(_known_camera(), r11="2")), r"'cam07': <transform>: r11…r33: expected a rotation"),
        (_qca(_camera_xml(_known_camera(), viewrotation="90")), r"'cam07': viewrotation: expected 0, found '90'"),
        (_qca(_camera_xml(_known_camera(), skew="3")), r"'cam07': <intrinsic>: skew: expected 0"),
        (_qca(_camera_xml(_known_camera(), right="-5")), r"'cam07': <fov_video>: expected whole pixels"),
        (_qca(_camera_xml(_known_camera()), _camera_xml(_known_camera())), r"serials must be unique.*cam07"),
    ],
)
def test_bad_files_are_refused_naming_file_camera_and_field(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(ValidationError, match=message) as caught:
        load_cameras(path)
    assert str(path) in str(caught.value)


def test_a_missing_field_and_a_missing_file(tmp_path):
    text = _qca(_camera_xml(_known_camera())).replace('focalLengthV="', 'focalLengthW="')
    with pytest.raises(ValidationError, match=r"'cam07': <intrinsic>: focalLengthV: missing; expected a number"):
        load_cameras(_write(tmp_path, text))
    text = _qca(_camera_xml(_known_camera())).replace("<transform", "<transformed")
    with pytest.raises(ValidationError, match=r"'cam07': <transform>: missing"):
        load_cameras(_write(tmp_path, text))
    with pytest.raises(ValidationError, match=r"no such Qualisys calibration file"):
        load_cameras(tmp_path / "absent.qca.txt")


def _demo_wheel() -> Path | None:
    """Pose2Sim's wheel: $HIPKIN_POSE2SIM_WHEEL, or where benchmarks/pose2d_multiview.py caches it."""
    candidates = [os.environ.get("HIPKIN_POSE2SIM_WHEEL", "")]
    candidates.append(str(Path.home() / ".cache" / "hipkin" / "benchmarks" / "pose2sim" / WHEEL_NAME))
    return next((Path(c) for c in candidates if c and Path(c).is_file()), None)


@pytest.fixture
def demo_calibration(tmp_path):
    wheel = _demo_wheel()
    if wheel is None:
        pytest.skip(f"needs Pose2Sim's {WHEEL_NAME} (set HIPKIN_POSE2SIM_WHEEL, or run benchmarks/pose2d_multiview.py)")
    with zipfile.ZipFile(wheel) as archive:
        return _write(tmp_path, archive.read(DEMO_MEMBER).decode("ascii"))


#: Pose2Sim's own conversion of this file (its Calib_qualisys.toml, 2024): Rodrigues vector, translation.
POSE2SIM_CONVERTED = {
    "cam01": ([1.68827548, 1.04832205, -0.41955852], [0.32110489, 0.95633206, 2.89071305]),
    "cam02": ([1.34975875, 1.59638091, -1.19832858], [-0.11152829, 0.77661848, 3.06755196]),
    "cam03": ([0.81096549, -2.19721293, 1.37602778], [-0.79348039, 0.32283594, 4.35351487]),
}
#: An independent OpenCV calibration of the same four cameras (checkerboard intrinsics, scene
#: extrinsics) that Pose2Sim shipped as the demo's Calib_scene.toml: camera centres (m), k1.
OPENCV_SCENE = {
    "cam01": ([1.475, -1.960, 1.892], -0.0531),
    "cam02": ([2.708, 0.722, 1.760], -0.0521),
    "cam03": ([-3.171, 2.285, 2.023], -0.0312),
    "cam04": ([-3.757, -1.368, 1.934], -0.0472),
}


def test_the_pose2sim_demo_calibration(demo_calibration):
    rig = load_cameras(demo_calibration)
    assert rig.names == ("cam01", "cam02", "cam03", "cam04")
    for camera in rig:
        assert camera.image_size == (1088, 1920)  # portrait: the sensor window as calibrated
        centre, k1 = OPENCV_SCENE[camera.name]
        assert np.linalg.norm(camera.centre - centre) < 0.2
        assert abs(camera.distortion[0] - k1) < 0.025  # as written, not divided by 64 (≈ −0.0007)
    for name, (rotation, translation) in POSE2SIM_CONVERTED.items():
        camera = rig.camera(name)
        np.testing.assert_allclose(camera.rotation, rodrigues(rotation), atol=1e-6)
        np.testing.assert_allclose(camera.translation, translation, atol=1e-6)
    assert rig.camera("cam01").intrinsics[0, 0] == pytest.approx(107599.671875 / 64)
    assert rig.camera("cam01").intrinsics[0, 2] == pytest.approx(34110.316406 / 64)
