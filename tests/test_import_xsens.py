"""Integration: the real Xsens MTw exports in ../shared/data/real/opensense_xsens through hipkin import.

The files carry no ground truth; what is checked is what a real file must satisfy: the example mapping
reads them, the sensors' clocks are aligned on the packet counter, a still sensor reads ≈1 g, and the
angular rate derived from orientation agrees with the gyroscope where a file has both.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hipkin_core.importing import (
    TableFormat,
    angular_rate_from_orientation,
    import_session,
    load_mapping,
    read_table,
    sample_indices,
    sha256_of,
)

ROOT = Path(__file__).resolve().parents[1]
XSENS = ROOT / ".." / "shared" / "data" / "real" / "opensense_xsens"
MAPPING = ROOT / "examples" / "import" / "xsens_mtw.toml"
MATRIX = [f"Mat[{i}][{j}]" for i in (1, 2, 3) for j in (1, 2, 3)]

pytestmark = pytest.mark.skipif(not XSENS.is_dir(), reason=f"the real Xsens files {XSENS} are absent")


def test_the_example_mapping_imports_the_opensense_trial() -> None:
    session = import_session(load_mapping(MAPPING), XSENS, mapping_path=MAPPING)
    imu = session.imu
    assert imu.rate_hz == 100.0 and 24.0 < imu.duration < 25.5
    provenance = session.metadata.extra["import"]
    assert provenance["gyro_derived_from_orientation"] == ["pelvis", "left_thigh", "right_thigh"]
    assert provenance["sources"][0]["sha256"] == sha256_of(XSENS / "IMUData/MT_012005D6_009-001_00B42279.txt")
    assert max(provenance["samples_dropped"].values()) < 60  # files end at different counters
    still = imu.times < 4.0  # the trial starts standing still
    for segment in ("pelvis", "left_thigh", "right_thigh"):
        accel = np.stack([imu.channel(f"{segment}_accel_{a}") for a in "xyz"], axis=1)
        gyro = np.stack([imu.channel(f"{segment}_gyro_{a}") for a in "xyz"], axis=1)
        np.testing.assert_allclose(np.linalg.norm(accel[still], axis=1).mean(), 9.81, atol=0.15)
        assert np.abs(gyro[still]).mean() < 0.1  # rad/s: still
        assert np.abs(gyro[~still]).max() > 1.0  # then the segments move


@pytest.mark.parametrize("sensor", ["00B421AF", "00B4227B"])
def test_rate_derived_from_orientation_matches_the_gyroscope(sensor: str) -> None:
    table = TableFormat(delimiter="\\t", comment="//", rate_hz=100.0, counter_column="PacketCounter")
    path = XSENS / "tests_xsens" / f"MT_012005D6_031-000_{sensor}.txt"
    source = read_table(path, table, ["PacketCounter", "Gyr_X", "Gyr_Y", "Gyr_Z", *MATRIX])
    ticks = sample_indices(source, table)
    measured = np.stack([source.column(f"Gyr_{a}") for a in "XYZ"], axis=1)
    orientation = np.stack([source.column(c) for c in MATRIX], axis=1).reshape(-1, 3, 3)
    derived = angular_rate_from_orientation(orientation, ticks, 100.0)
    for axis in range(3):
        assert np.corrcoef(derived[:, axis], measured[:, axis])[0, 1] > 0.99
    error = np.sqrt(np.mean((derived - measured) ** 2, axis=0))
    assert (error < 0.1 * np.sqrt(np.mean(measured**2, axis=0)) + 0.01).all()
