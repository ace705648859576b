"""Session files (CSV + JSON sidecar), the streaming writer, datasets and OpenSim .mot export."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from hipkin_core.containers import JointAngles, SensorPlacement, Session, SessionMetadata, uniform_times
from hipkin_core.conventions import ANGLE_NAMES, IMU_CHANNELS
from hipkin_core.errors import ValidationError
from hipkin_core.sessions import (
    MANIFEST_NAME,
    OPENSIM_MODELS,
    Dataset,
    SessionWriter,
    read_dataset,
    read_mot,
    read_session,
    read_sidecar,
    write_dataset,
    write_mot,
    write_session,
)
from hipkin_core.testing.data import example_sessions

PLACEMENTS = {
    "pelvis": SensorPlacement(segment="pelvis", location="sacrum", accel_range_g=8.0, gyro_range_dps=1000.0),
    "left_thigh": SensorPlacement(
        segment="left_thigh", location="lateral", axis_map=("x", "y", "-z"), accel_range_g=16.0, gyro_range_dps=2000.0
    ),
}


def rich_session(length: int = 200) -> Session:
    """A session with label gaps, placements, metadata extras and annotations of every dtype."""
    base = example_sessions(1, length=length, label_gap=False)[0]
    labels = np.array(base.labels.values)
    labels[20:35, 1] = np.nan
    labels[-3:] = np.nan
    warmup = np.zeros(length, dtype=bool)
    warmup[:5] = True
    speed = np.linspace(0.8, 1.4, length)
    speed[50:60] = np.nan
    annotations = {
        "speed_mps": speed,
        "speed_interval": np.array([f"{i // 50}" if i % 3 else f'iv, "{i // 50}"' for i in range(length)]),
        "step": np.arange(length, dtype=np.int64) - 7,
        "turning": (np.arange(length) % 40) < 10,
        "gain": np.full(length, 0.1, dtype=np.float32),
    }
    meta = SessionMetadata(
        session_id="s1/trial:1",
        subject="P01",
        gait="SK",
        protocol="treadmill",
        label_source="vision",
        notes="knee brace, 1 m/s",
        extra={"camera": {"fps": 30}},
    )
    imu = base.imu.replace(placements=PLACEMENTS)
    return Session(
        imu=imu,
        metadata=meta,
        annotations=annotations,
        labels=JointAngles(labels, imu.times, definition="sagittal", warmup=warmup),
    )


def assert_same_session(a: Session, b: Session) -> None:
    assert a.imu.values.tobytes() == b.imu.values.tobytes()  # bit for bit
    assert a.imu.times.tobytes() == b.imu.times.tobytes()
    assert (a.imu.channels, a.imu.units, a.imu.rate_hz) == (b.imu.channels, b.imu.units, b.imu.rate_hz)
    assert a.imu.placements == b.imu.placements and a.imu.frame_convention == b.imu.frame_convention
    assert a.metadata == b.metadata
    assert (a.labels is None) == (b.labels is None)
    if a.labels is not None:
        assert a.labels.values.tobytes() == b.labels.values.tobytes()
        assert (a.labels.columns, a.labels.definition) == (b.labels.columns, b.labels.definition)
        np.testing.assert_array_equal(a.labels.warmup, b.labels.warmup)
    assert list(a.annotations) == list(b.annotations)
    for key in a.annotations:
        x, y = a.annotations[key], b.annotations[key]
        assert x.dtype.kind == y.dtype.kind and (x.dtype == y.dtype or x.dtype.kind == "U"), key
        if x.dtype.kind == "f":
            assert x.tobytes() == y.tobytes(), key
        else:
            np.testing.assert_array_equal(x, y, err_msg=key)


@pytest.fixture
def written(tmp_path: Path):
    session = rich_session()
    csv_path, json_path = write_session(session, tmp_path / "s1")
    return session, csv_path, json_path


# ----------------------------------------------------------------------------------------- round trip


def test_round_trip_is_bit_exact(written):
    session, csv_path, json_path = written
    for path in (csv_path, json_path, csv_path.with_suffix("")):
        assert_same_session(session, read_session(path))


def test_csv_layout(written):
    session, csv_path, _ = written
    lines = csv_path.read_text().splitlines()
    header = lines[0].split(",")
    assert header[0] == "time" and header[1 : 1 + 18] == list(IMU_CHANNELS)
    assert header[19:23] == [f"label_{n}" for n in ANGLE_NAMES]
    assert header[23:] == ["ann_speed_mps", "ann_speed_interval", "ann_step", "ann_turning", "ann_gain"]
    assert len(lines) == 1 + len(session.imu)
    row = lines[1 + 25].split(",")  # label gap in column 2 (right hip), row 25
    assert row[20] == "" and row[19] != ""
    assert row[0] == repr(float(session.imu.times[25]))
    assert lines[1 + 51].split(",")[23] == ""  # NaN annotation -> empty cell
    assert csv_path.read_bytes().endswith(b"\n")


def test_sidecar_content(written):
    session, csv_path, json_path = written
    raw = json.loads(json_path.read_text())
    assert raw["format"] == "hipkin-session" and raw["version"] == 2
    assert raw["rows"] == len(session.imu) and raw["complete"] is True
    assert len(raw["sha256"]) == 64
    assert raw["placements"]["left_thigh"]["accel_range_g"] == 16.0
    assert raw["placements"]["left_thigh"]["axis_map"] == ["x", "y", "-z"]
    assert raw["labels"]["columns"] == list(ANGLE_NAMES) and raw["labels"]["source"] == "vision"
    assert raw["labels"]["warmup_runs"] == [[0, 5]]
    assert {a["name"]: a["dtype"] for a in raw["annotations"]} == {
        "speed_mps": "float64",
        "speed_interval": "str",
        "step": "int64",
        "turning": "bool",
        "gain": "float32",
    }
    assert raw["channels"][0] == {"name": "pelvis_accel_x", "unit": "m/s^2"}
    assert read_sidecar(csv_path).metadata == session.metadata


def test_session_without_labels_or_annotations(tmp_path):
    base = example_sessions(1, length=60)[0]
    bare = Session(imu=base.imu, metadata=base.metadata)
    write_session(bare, tmp_path / "bare")
    assert_same_session(bare, read_session(tmp_path / "bare"))


def test_refuses_to_overwrite(written):
    session, csv_path, _ = written
    with pytest.raises(ValidationError, match="overwrite=True"):
        write_session(session, csv_path)
    write_session(session, csv_path, overwrite=True)


# -------------------------------------------------------------------------------------------- errors


def _rewrite_line(path: Path, line_number: int, edit) -> None:
    lines = path.read_text().split("\n")
    lines[line_number - 1] = edit(lines[line_number - 1])
    path.write_text("\n".join(lines))


def _replace_cell(line: str, column: int, value: str) -> str:
    cells = line.split(",")
    cells[column - 1] = value
    return ",".join(cells)


def test_non_numeric_cell_names_line_and_column(written):
    _, csv_path, _ = written
    _rewrite_line(csv_path, 5, lambda line: _replace_cell(line, 3, "3x"))
    with pytest.raises(ValidationError) as info:
        read_session(csv_path)
    message = str(info.value)
    assert str(csv_path) in message and "line 5, column 3 ('pelvis_accel_y')" in message
    assert "found '3x'" in message and "expected a number" in message


@pytest.mark.parametrize("bad", ["", "nan", "inf", "1_0", " 1.0", "١"])
def test_bad_imu_cells_are_errors(written, bad):
    _, csv_path, _ = written
    _rewrite_line(csv_path, 8, lambda line: _replace_cell(line, 4, bad))
    with pytest.raises(ValidationError, match=r"line 8, column 4 \('pelvis_accel_z'\)"):
        read_session(csv_path)


def test_bad_annotation_cells(written):
    _, csv_path, _ = written
    _rewrite_line(csv_path, 9, lambda line: line.replace("true", "yes").replace("false", "yes"))
    with pytest.raises(ValidationError, match=r"line 9, column 27 \('ann_turning'\): found 'yes', expected 'true'"):
        read_session(csv_path)


def test_missing_column(written):
    _, csv_path, json_path = written
    _rewrite_line(csv_path, 1, lambda line: line.replace(",label_right_knee_flexion", ",label_right_knee"))
    with pytest.raises(ValidationError) as info:
        read_session(csv_path)
    message = str(info.value)
    assert "missing column(s) 'label_right_knee_flexion' (label)" in message and str(json_path) in message
    assert "label_right_knee" in message


def test_sidecar_csv_channel_mismatch(written):
    _, csv_path, json_path = written
    raw = json.loads(json_path.read_text())
    raw["channels"][4]["name"] = "pelvis_gyro_w"
    json_path.write_text(json.dumps(raw))
    with pytest.raises(ValidationError, match="missing column.*'pelvis_gyro_w' \\(channel\\).*channel mismatch"):
        read_session(csv_path)


def test_column_order_must_match(written):
    _, csv_path, _ = written
    swapped = "pelvis_accel_y,pelvis_accel_x"
    _rewrite_line(csv_path, 1, lambda line: line.replace("pelvis_accel_x,pelvis_accel_y", swapped))
    with pytest.raises(ValidationError, match="line 1, column 2: found 'pelvis_accel_y', expected 'pelvis_accel_x'"):
        read_session(csv_path)


def test_unknown_unit(written):
    _, csv_path, json_path = written
    raw = json.loads(json_path.read_text())
    raw["channels"][0]["unit"] = "g"
    json_path.write_text(json.dumps(raw))
    with pytest.raises(ValidationError, match=r"channel 'pelvis_accel_x' has unknown unit 'g'; expected one of"):
        read_session(csv_path)


def test_wrong_row_count_and_checksum(written):
    _, csv_path, json_path = written
    lines = csv_path.read_text().split("\n")
    csv_path.write_text("\n".join(lines[:10] + lines[11:]))  # a middle row removed, file still ends with \n
    with pytest.raises(ValidationError, match=r"found 199 data rows, expected 200 \(row count in"):
        read_session(csv_path)
    csv_path.write_text("\n".join(lines).replace("\n0.1,", "\n0.10,", 1))  # same value, other bytes
    with pytest.raises(ValidationError, match="sha256 .* does not match"):
        read_session(csv_path)


def test_malformed_middle_line_is_an_error(written):
    _, csv_path, _ = written
    _rewrite_line(csv_path, 30, lambda line: line[: len(line) // 2])
    with pytest.raises(ValidationError, match=r"line 30: found \d+ fields, expected 28"):
        read_session(csv_path)


def test_time_must_increase(written):
    _, csv_path, _ = written
    lines = csv_path.read_text().split("\n")
    lines[12] = _replace_cell(lines[12], 1, lines[11].split(",")[0])
    csv_path.write_text("\n".join(lines))
    with pytest.raises(ValidationError, match=r"line 13, column 1 \('time'\): time .* does not increase"):
        read_session(csv_path)


def test_sidecar_problems(written, tmp_path):
    _, csv_path, json_path = written
    text = json_path.read_text()
    json_path.write_text(text[:-20])
    with pytest.raises(ValidationError, match=r"s1.json: line \d+, column \d+: invalid JSON"):
        read_session(csv_path)
    json_path.write_text(text.replace('"hipkin-session"', '"other"'))
    with pytest.raises(ValidationError, match="format is 'other', expected 'hipkin-session'"):
        read_session(csv_path)
    json_path.write_text(text.replace('"rate_hz": 50.0', '"rate_hz": -1'))
    with pytest.raises(ValidationError, match="rate_hz"):
        read_session(csv_path)
    json_path.unlink()
    with pytest.raises(ValidationError, match="sidecar not found"):
        read_session(csv_path)


# ---------------------------------------------------------------------------------------- truncation


@pytest.mark.parametrize("cut", [7, 200, -3])
def test_truncated_last_line_is_dropped_with_a_warning(written, cut):
    session, csv_path, _ = written
    data = csv_path.read_bytes()
    last_start = data.rstrip(b"\n").rfind(b"\n") + 1
    end = last_start + cut if cut > 0 else len(data) + cut
    csv_path.write_bytes(data[:end])
    with pytest.warns(UserWarning, match=rf"{csv_path.name}: line 201 is truncated") as caught:
        back = read_session(csv_path)
    assert any("row count (200) and sha256 of s1.json not checked" in str(w.message) for w in caught)
    assert len(back.imu) == 199
    np.testing.assert_array_equal(back.imu.values, session.imu.values[:199])


def test_zero_padded_tail_counts_as_truncation(written):
    _, csv_path, _ = written
    data = csv_path.read_bytes()
    csv_path.write_bytes(data[:-40] + b"\x00" * 4096)
    with pytest.warns(UserWarning, match="line 201 is truncated"):
        assert len(read_session(csv_path).imu) == 199


# ------------------------------------------------------------------------------------------- writer


def test_writer_round_trip_and_fsync(tmp_path, monkeypatch):
    session = rich_session(120)
    calls = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append(fd), real_fsync(fd)))
    ann_dtypes = {k: ("str" if v.dtype.kind == "U" else v.dtype.name) for k, v in session.annotations.items()}
    with SessionWriter(
        tmp_path / "live",
        metadata=session.metadata,
        channels=session.imu.channels,
        rate_hz=50.0,
        placements=PLACEMENTS,
        labels=ANGLE_NAMES,
        label_definition="sagittal",
        annotations=ann_dtypes,
        sync_every_s=0.5,
        sync_every_rows=1000,
    ) as writer:
        sidecar = json.loads((tmp_path / "live.json").read_text())
        assert sidecar["complete"] is False and sidecar["rows"] is None
        for i in range(len(session.imu)):
            writer.append(
                session.imu.times[i],
                session.imu.values[i],
                labels=session.labels.values[i],
                annotations={k: v[i] for k, v in session.annotations.items()},
            )
        with pytest.warns(UserWarning, match="not closed"):
            assert len(read_session(tmp_path / "live")) == 120
    assert writer.closed and writer.rows == 120
    # 120 rows at 50 Hz = 2.4 s of data: an fsync about every 0.5 s, plus header, close and atomic sidecars.
    assert 5 <= len(calls) <= 14
    back = read_session(tmp_path / "live")
    expected = session.replace(labels=session.labels.replace(warmup=np.zeros(120, dtype=bool)))
    assert_same_session(expected, back)
    assert json.loads((tmp_path / "live.json").read_text())["complete"] is True


def test_writer_validates_rows(tmp_path):
    meta = SessionMetadata(session_id="w", subject="P1")
    with SessionWriter(
        tmp_path / "w", metadata=meta, channels=IMU_CHANNELS[:3], rate_hz=50.0, annotations={"phase": "int64"}
    ) as writer:
        writer.append(0.0, [0.0, 9.8, 0.0], annotations={"phase": 1})
        with pytest.raises(ValidationError, match="does not increase"):
            writer.append(0.0, [0.0, 9.8, 0.0], annotations={"phase": 1})
        with pytest.raises(ValidationError, match="expected 3 IMU values"):
            writer.append(0.02, [0.0, 9.8])
        with pytest.raises(ValidationError, match="'phase' \\(int64\\) is required"):
            writer.append(0.02, [0.0, 9.8, 0.0])
        with pytest.raises(ValidationError, match="not finite"):
            writer.append(0.02, [0.0, np.nan, 0.0], annotations={"phase": 1})
    with pytest.raises(ValidationError, match="already exist"):
        SessionWriter(tmp_path / "w", metadata=meta, channels=IMU_CHANNELS[:3], rate_hz=50.0)
    with pytest.raises(ValidationError, match="unknown unit"):
        SessionWriter(tmp_path / "u", metadata=meta, channels=("temp",), units=("kelvin",), rate_hz=50.0)


WRITER_SCRIPT = textwrap.dedent("""
    import math, os, signal, sys, time
    from hipkin_core.containers import SessionMetadata
    from hipkin_core.sessions import SessionWriter

    stem, mode = sys.argv[1], sys.argv[2]
    meta = SessionMetadata(session_id="killed", subject="P9", label_source="vision")
    writer = SessionWriter(stem, metadata=meta, channels=("pelvis_accel_x", "pelvis_gyro_z"), rate_hz=100.0,
                           labels=("left_knee_flexion",), annotations={"note": "str"}, sync_every_rows=5)
    i = 0
    while True:
        t = i / 100.0
        writer.append(t, [math.sin(t), math.cos(t) / 3.0], labels=[t * 7.0], annotations={"note": f"n{i}"})
        i += 1
        if mode == "cut" and i == 20:
            # What a crash inside a write (or a power cut) leaves: part of the next row, no end of line.
            writer._file.write(b"0.2,0.19866933079506122,0.32")
            os.kill(os.getpid(), signal.SIGKILL)
        if i % 10 == 0:
            time.sleep(0.002)
""")


def _run_writer(tmp_path: Path, mode: str) -> Path:
    stem = tmp_path / "killed"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    process = subprocess.Popen([sys.executable, "-c", WRITER_SCRIPT, str(stem), mode], env=env, stderr=subprocess.PIPE)
    csv_path = tmp_path / "killed.csv"
    if mode == "loop":
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and process.poll() is None:
            if csv_path.exists() and csv_path.stat().st_size > 2000:
                break
            time.sleep(0.01)
        process.send_signal(signal.SIGKILL)
    process.wait(timeout=30)
    assert process.returncode == -signal.SIGKILL, process.stderr.read().decode()
    return csv_path


def _check_rows(session: Session) -> None:
    t = session.imu.times
    np.testing.assert_array_equal(t, np.arange(len(t)) / 100.0)
    np.testing.assert_array_equal(session.imu.values[:, 0], [math.sin(x) for x in t])
    np.testing.assert_array_equal(session.labels.values[:, 0], t * 7.0)
    np.testing.assert_array_equal(session.annotations["note"], [f"n{i}" for i in range(len(t))])


def test_sigkill_mid_recording_loses_nothing_appended(tmp_path):
    csv_path = _run_writer(tmp_path, "loop")
    complete_lines = csv_path.read_bytes().count(b"\n") - 1
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        session = read_session(csv_path)
    messages = " ".join(str(w.message) for w in caught)
    assert "not closed" in messages
    assert len(session.imu) == complete_lines > 20
    _check_rows(session)


def test_sigkill_with_partial_row_reads_back_with_truncation_warning(tmp_path):
    csv_path = _run_writer(tmp_path, "cut")
    with pytest.warns(UserWarning) as caught:
        session = read_session(csv_path)
    messages = [str(w.message) for w in caught]
    assert any(f"{csv_path}: line 22 is truncated" in m for m in messages), messages
    assert any("not closed" in m for m in messages)
    assert len(session.imu) == 20
    _check_rows(session)


# ------------------------------------------------------------------------------------------ datasets


def _dataset_sessions() -> list[Session]:
    sessions = example_sessions(3, length=100)
    gaits = ["AB", "SK", "AB"]
    out = []
    for session, gait in zip(sessions, gaits):
        out.append(session.replace(metadata=session.metadata.model_copy(update={"gait": gait})))
    extra = sessions[0].replace(metadata=sessions[0].metadata.model_copy(update={"session_id": "S0-second"}))
    return out + [extra]


def test_dataset_round_trip_and_filters(tmp_path):
    sessions = _dataset_sessions()
    manifest_path = write_dataset(sessions, tmp_path / "ds")
    manifest = json.loads(manifest_path.read_text())
    assert manifest["format"] == "hipkin-dataset" and manifest["version"] == 1
    entry = manifest["sessions"][0]
    assert set(entry) == {
        "session_id",
        "subject",
        "gait",
        "protocol",
        "label_source",
        "csv",
        "sidecar",
        "rows",
        "sha256",
    }
    assert entry["rows"] == 100 and entry["csv"].endswith(".csv")
    dataset = read_dataset(tmp_path / "ds")
    assert isinstance(dataset, Dataset) and len(dataset) == 4
    for a, b in zip(sessions, dataset):
        assert_same_session(a, b)
    assert dataset.subjects == ("S0", "S1", "S2") and dataset.gaits == ("AB", "SK")
    assert [s.metadata.session_id for s in dataset.filter(subject="S0")] == ["synthetic-0-0", "S0-second"]
    assert len(dataset.filter(gait="SK")) == 1 and len(dataset.filter(subject=["S1", "S2"], gait="AB")) == 1
    assert len(dataset.exclude(subject="S0")) == 2 and isinstance(dataset[1:], Dataset)
    assert len(read_dataset(manifest_path)) == 4


def test_dataset_manifest_is_checked(tmp_path):
    folder = tmp_path / "ds"
    manifest_path = write_dataset(_dataset_sessions()[:2], folder)
    original = manifest_path.read_text()

    raw = json.loads(original)
    raw["sessions"][1]["subject"] = "S7"
    manifest_path.write_text(json.dumps(raw))
    with pytest.raises(ValidationError, match=r"sessions\[1\] \('synthetic-0-1'\): subject is 'S7' in the manifest"):
        read_dataset(folder)

    raw = json.loads(original)
    raw["sessions"][0]["sha256"] = "0" * 64
    manifest_path.write_text(json.dumps(raw))
    with pytest.raises(ValidationError, match=r"sessions\[0\].*sha256"):
        read_dataset(folder)

    raw = json.loads(original)
    raw["sessions"][0]["csv"] = "absent.csv"
    manifest_path.write_text(json.dumps(raw))
    with pytest.raises(ValidationError, match=r"sessions\[0\].*absent.csv not found"):
        read_dataset(folder)

    manifest_path.write_text(json.dumps({"format": "hipkin-dataset", "version": 1, "sessions": [{"csv": 3}]}))
    with pytest.raises(ValidationError, match=r"manifest.json: sessions.0"):
        read_dataset(folder)

    manifest_path.unlink()
    with pytest.raises(ValidationError, match="manifest not found"):
        read_dataset(folder)
    assert MANIFEST_NAME == "manifest.json"


def test_dataset_rejects_duplicate_ids(tmp_path):
    session = example_sessions(1, length=50)[0]
    with pytest.raises(ValidationError, match="duplicated session ids"):
        write_dataset([session, session], tmp_path / "dup")


# ---------------------------------------------------------------------------------------- OpenSim .mot


def _angles_with_nan() -> JointAngles:
    times = uniform_times(50, 50.0)
    values = np.stack(
        [
            10 + 20 * np.sin(times * 6),
            15 + 20 * np.cos(times * 6),
            30 + 25 * np.sin(times * 6),
            35 + 25 * np.cos(times * 6),
        ],
        axis=1,
    )
    values[10:13, 2] = np.nan
    return JointAngles(values, times, definition="sagittal")


def test_write_mot_rajagopal(tmp_path):
    angles = _angles_with_nan()
    with pytest.warns(UserWarning, match="dropped 3 of 50 rows holding NaN"):
        path = write_mot(angles, tmp_path / "walk.mot")
    lines = path.read_text().splitlines()
    assert lines[:6] == ["walk", "version=1", "nRows=47", "nColumns=5", "inDegrees=yes", "endheader"]
    assert lines[6].split("\t") == ["time", "hip_flexion_l", "hip_flexion_r", "knee_angle_l", "knee_angle_r"]
    first = [float(x) for x in lines[7].split("\t")]
    assert first == [0.0, *angles.values[0]]  # Rajagopal 2015: flexion positive, unchanged
    assert len(lines) == 7 + 47
    back = read_mot(path)
    keep = ~np.isnan(angles.values).any(axis=1)
    np.testing.assert_array_equal(back.values, angles.values[keep])
    np.testing.assert_array_equal(back.times, angles.times[keep])


def test_write_mot_gait2392_flips_knee(tmp_path):
    angles = _angles_with_nan()
    with pytest.raises(ValidationError, match="OpenSim cannot read NaN"):
        write_mot(angles, tmp_path / "x.mot", nan="error")
    clean = angles.replace(values=np.nan_to_num(angles.values, nan=20.0))
    path = write_mot(clean, tmp_path / "g.mot", model="gait2392", name="trial")
    lines = path.read_text().splitlines()
    assert lines[0] == "trial"
    row = [float(x) for x in lines[7].split("\t")]
    np.testing.assert_array_equal(row[1:], clean.values[0] * [1, 1, -1, -1])
    np.testing.assert_array_equal(read_mot(path, model="gait2392").values, clean.values)
    assert OPENSIM_MODELS["gait2392"].ranges_deg["knee_angle_r"] == (-120.0, 10.0)


def test_write_mot_warns_outside_model_range_and_rejects_unknown_model(tmp_path):
    angles = _angles_with_nan()
    values = np.nan_to_num(angles.values, nan=0.0)
    values[5, 3] = -4.0  # knee hyperextension: below the Rajagopal knee range [0, 120]
    with pytest.warns(UserWarning, match=r"1 values of knee_angle_r lie outside the Rajagopal2015 range"):
        write_mot(angles.replace(values=values), tmp_path / "h.mot")
    with pytest.raises(ValidationError, match="unknown OpenSim model"):
        write_mot(angles, tmp_path / "y.mot", model="arm26")
