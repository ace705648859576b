"""hipkin import: a TOML mapping reads a CSV/TSV export (units, clock, mountings, labels) into a session."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

from hipkin_core.cli import main
from hipkin_core.containers import JointAngles, quaternion_matrix
from hipkin_core.conventions import ANGLE_NAMES, IMU_CHANNELS, SEGMENTS
from hipkin_core.errors import ValidationError
from hipkin_core.importing import angular_rate_from_orientation, import_session, load_mapping
from hipkin_core.rotations import rotation_from_rotvec
from hipkin_core.sessions import read_session, write_mot

RATE = 100.0
QUATERNION = (math.cos(0.2), math.sin(0.2) * 0.6, 0.0, math.sin(0.2) * 0.8)  # ≈23° about (0.6, 0, 0.8)


def _segment_signals(count: int) -> np.ndarray:
    """(count, 18) segment-frame channels: gravity on y plus distinct sines per channel."""
    t = np.arange(count) / RATE
    values = np.stack([np.sin(2 * np.pi * (0.5 + 0.1 * k) * t + k) for k in range(18)], axis=1)
    for s in range(3):
        values[:, 6 * s + 1] += 9.81
    return values


def _write_export(folder: Path, values: np.ndarray, *, bad_cell: tuple[int, int] | None = None) -> None:
    """One CSV with a ms clock, accel in g and gyro in deg/s in the *sensor* frame (mounting applied back)."""
    mount = quaternion_matrix(QUATERNION)
    header = ["time_ms"]
    columns = [np.arange(values.shape[0]) * 1000.0 / RATE]
    for s, segment in enumerate(SEGMENTS):
        accel = values[:, 6 * s : 6 * s + 3] @ mount / 9.80665  # sensor = Mᵀ · segment
        gyro = np.degrees(values[:, 6 * s + 3 : 6 * s + 6] @ mount)
        header += [f"{segment}_a{axis}" for axis in "xyz"] + [f"{segment}_g{axis}" for axis in "xyz"]
        columns += [*accel.T, *gyro.T]
    rows = np.stack(columns, axis=1)
    lines = ["# exported by some system", "# second header line", ",".join(header)]
    lines += [",".join(f"{x:.9f}" for x in row) for row in rows]
    if bad_cell is not None:
        line, column = bad_cell
        cells = lines[line - 1].split(",")
        cells[column] = "n/a"
        lines[line - 1] = ",".join(cells)
    (folder / "export.csv").write_text("\n".join(lines) + "\n")


def _write_mapping(folder: Path, labels: str = "") -> Path:
    sensors = "".join(
        f"""
[sensors.{segment}]
file = "export.csv"
accel = ["{segment}_ax", "{segment}_ay", "{segment}_az"]
accel_unit = "g"
gyro = ["{segment}_gx", "{segment}_gy", "{segment}_gz"]
gyro_unit = "deg/s"
mounting = {list(QUATERNION)}
device = "other system"
"""
        for segment in SEGMENTS
    )
    path = folder / "mapping.toml"
    path.write_text(
        f"""
[table]
delimiter = ","
skip_lines = 2
rate_hz = {RATE}
time_column = "time_ms"
time_unit = "ms"

[session]
subject = "P01"
{sensors}
{labels}
"""
    )
    return path


def test_a_rotated_export_in_g_and_deg_s_comes_back_in_the_segment_frame(tmp_path: Path) -> None:
    values = _segment_signals(400)
    _write_export(tmp_path, values)
    session = import_session(load_mapping(_write_mapping(tmp_path)), tmp_path, mapping_path=tmp_path / "mapping.toml")
    assert session.imu.channels == IMU_CHANNELS and session.imu.rate_hz == RATE
    np.testing.assert_allclose(session.imu.values, values, atol=1e-6)
    placement = session.imu.placements["left_thigh"]
    np.testing.assert_allclose(placement.matrix(), quaternion_matrix(QUATERNION), atol=1e-12)
    assert placement.rotation_source == "import" and placement.device == "other system"
    provenance = session.metadata.extra["import"]
    assert provenance["sources"][0]["sha256"] == hashlib.sha256((tmp_path / "export.csv").read_bytes()).hexdigest()
    assert provenance["gyro_derived_from_orientation"] == [] and "mapping_sha256" in provenance


def test_labels_from_a_table_with_signs_and_radians_and_from_a_mot_file(tmp_path: Path) -> None:
    values = _segment_signals(300)
    _write_export(tmp_path, values)
    t = np.arange(300) / RATE
    hip = 30 * np.sin(2 * np.pi * t)
    lines = ["t,hipL,kneeR"] + [f"{a:.6f},{-np.radians(b):.12f},{b / 2:.9f}" for a, b in zip(t, hip)]
    (tmp_path / "angles.csv").write_text("\n".join(lines) + "\n")
    table_labels = """
[labels]
file = "angles.csv"
format = "table"
time_column = "t"
columns.left_hip_flexion = { column = "hipL", sign = -1, unit = "rad" }
columns.right_knee_flexion = { column = "kneeR" }
"""
    session = import_session(load_mapping(_write_mapping(tmp_path, table_labels)), tmp_path)
    assert session.labels is not None and session.metadata.label_source == "mocap"
    np.testing.assert_allclose(session.labels.column("left_hip_flexion"), hip, atol=1e-6)
    np.testing.assert_allclose(session.labels.column("right_knee_flexion"), hip / 2, atol=1e-6)
    assert np.isnan(session.labels.column("right_hip_flexion")).all()

    angles = np.stack([hip, -hip / 3, hip + 40, hip / 2 + 20], axis=1)
    write_mot(JointAngles(values=angles, times=t), tmp_path / "ik.mot")
    session = import_session(load_mapping(_write_mapping(tmp_path, '[labels]\nfile = "ik.mot"\n')), tmp_path)
    assert session.labels is not None
    for k, name in enumerate(ANGLE_NAMES):
        np.testing.assert_allclose(session.labels.column(name), angles[:, k], atol=1e-4)


def _hipkin(*argv: str) -> int:
    try:
        main(list(argv))
    except SystemExit as exit_:
        return int(exit_.code or 0)
    return 0


def test_cli_import_with_rate_writes_a_50_hz_session_and_refuses_to_overwrite(tmp_path: Path, capsys) -> None:
    values = _segment_signals(500)
    _write_export(tmp_path, values)
    mapping = _write_mapping(tmp_path)
    out = tmp_path / "imported"
    assert _hipkin("import", str(mapping), "--out", str(out), "--rate", "50") == 0
    session = read_session(out.with_suffix(".csv"))
    assert session.imu.rate_hz == 50.0 and len(session.imu) == 250
    sidecar = json.loads(out.with_suffix(".json").read_text())
    assert sidecar["metadata"]["extra"]["import"]["resampled_to_hz"] == 50.0
    assert "250 samples at 50 Hz" in capsys.readouterr().err
    assert _hipkin("import", str(mapping), "--out", str(out)) == 1
    assert "--force" in capsys.readouterr().err
    assert _hipkin("import", str(mapping), "--out", str(out), "--force") == 0
    assert read_session(out.with_suffix(".csv")).imu.rate_hz == RATE


def test_a_bad_cell_is_named_by_file_line_and_column(tmp_path: Path) -> None:
    _write_export(tmp_path, _segment_signals(50), bad_cell=(10, 5))
    mapping = load_mapping(_write_mapping(tmp_path))
    with pytest.raises(ValidationError, match=r"export\.csv: line 10, column 'pelvis_gy': 'n/a' is not a number"):
        import_session(mapping, tmp_path)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda text: text.replace('"pelvis_az"', '"pelvis_aw"'), r"line 3: no column 'pelvis_aw'"),
        (lambda text: text.replace('accel_unit = "g"', 'accel_unit = "furlong"', 1), r"sensors\.pelvis\.accel_unit"),
        (lambda text: text.replace("[sensors.right_thigh]", "[sensors.right_shank]"), "one sensor for each of"),
        (lambda text: text.replace("mounting = [", "mounting = [2.0, ", 1), r"sensors\.pelvis\.mounting"),
        (lambda text: text.replace("rate_hz = 100.0", "rate_hz = 90.0"), r"off the 90\.0 Hz clock"),
    ],
)
def test_bad_mappings_are_one_line_errors(tmp_path: Path, edit, message: str) -> None:
    _write_export(tmp_path, _segment_signals(50))
    path = _write_mapping(tmp_path)
    path.write_text(edit(path.read_text()))
    with pytest.raises(ValidationError, match=message) as caught:
        import_session(load_mapping(path), tmp_path, mapping_path=path)
    assert "\n" not in str(caught.value)


def test_angular_rate_from_orientation_recovers_a_body_frame_rate() -> None:
    omega = np.array([0.3, -1.2, 2.0])  # rad/s in the body frame
    start = rotation_from_rotvec(np.array([0.4, 0.1, -0.7]))
    ticks = np.concatenate([np.arange(100), np.arange(110, 200)])  # a gap of 10 samples
    orientation = np.stack([start @ rotation_from_rotvec(omega * k / RATE) for k in ticks])
    rate = angular_rate_from_orientation(orientation, ticks, RATE)
    np.testing.assert_allclose(rate, np.broadcast_to(omega, rate.shape), atol=1e-9)


@pytest.mark.parametrize("form", ["matrix", "quaternion"])
def test_rate_is_derived_from_orientation_columns_of_either_form(tmp_path: Path, form: str) -> None:
    from scipy.spatial.transform import Rotation

    omega = np.array([0.5, -0.8, 1.5])  # rad/s, sensor frame
    count = 300
    orientation = np.stack([rotation_from_rotvec(omega * k / RATE) for k in range(count)])
    if form == "matrix":
        names = [f"m{i}{j}" for i in range(3) for j in range(3)]
        cells = orientation.reshape(count, 9)
    else:
        names = ["qw", "qx", "qy", "qz"]
        xyzw = Rotation.from_matrix(orientation).as_quat()
        cells = xyzw[:, [3, 0, 1, 2]]
    header = ["n", "ax", "ay", "az", *names]
    rows = [[k, 0.0, 9.81, 0.0, *cells[k]] for k in range(count)]
    (tmp_path / "imu.tsv").write_text(
        "\n".join(["\t".join(header)] + ["\t".join(f"{x:.12g}" for x in r) for r in rows])
    )
    sensors = "".join(
        f'[sensors.{s}]\nfile = "imu.tsv"\naccel = ["ax", "ay", "az"]\norientation = {names}\n\n' for s in SEGMENTS
    )
    mapping = tmp_path / "m.toml"
    mapping.write_text(f'[table]\ndelimiter = "\\t"\nrate_hz = {RATE}\ncounter_column = "n"\n\n{sensors}')
    session = import_session(load_mapping(mapping), tmp_path)
    gyro = np.stack([session.imu.channel(f"right_thigh_gyro_{a}") for a in "xyz"], axis=1)
    np.testing.assert_allclose(gyro, np.broadcast_to(omega, gyro.shape), atol=1e-6)
    assert session.metadata.extra["import"]["gyro_derived_from_orientation"] == list(SEGMENTS)


def test_a_quaternion_that_is_not_unit_is_named(tmp_path: Path) -> None:
    (tmp_path / "imu.csv").write_text("n,ax,ay,az,qw,qx,qy,qz\n0,0,9.81,0,1,0,0,0\n1,0,9.81,0,2,0,0,0\n")
    sensors = "".join(
        f'[sensors.{s}]\nfile = "imu.csv"\naccel = ["ax", "ay", "az"]\norientation = ["qw", "qx", "qy", "qz"]\n'
        for s in SEGMENTS
    )
    mapping = tmp_path / "m.toml"
    mapping.write_text(f"[table]\nrate_hz = {RATE}\n\n{sensors}")
    with pytest.raises(ValidationError, match=r"imu\.csv: line 3, columns 'qw'…'qz': the quaternion has norm 2"):
        import_session(load_mapping(mapping), tmp_path)
