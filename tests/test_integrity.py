"""Integrity of session files: block checksums in cut files, 0-row CSVs, the writer's start-up order
under kills, temporary files, and lock files against a second writer."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

from hipkin_core.containers import SessionMetadata
from hipkin_core.errors import ValidationError
from hipkin_core.locks import WriteLock, lock_path, process_alive
from hipkin_core.sessions import SessionWriter, read_dataset, read_session, write_dataset, write_session
from hipkin_core.sessions import fileio as fileio_module
from hipkin_core.sessions import writer as writer_module
from hipkin_core.testing.data import example_sessions

CHANNELS = ("pelvis_accel_x", "pelvis_gyro_z")


@pytest.fixture
def long_session(tmp_path):
    session = example_sessions(1, length=1100)[0]
    csv_path, json_path = write_session(session, tmp_path / "long")
    return session, csv_path, json_path


def _cut_last_line(path: Path, keep: int = 5) -> None:
    data = path.read_bytes()
    start = data.rstrip(b"\n").rfind(b"\n") + 1
    path.write_bytes(data[: start + keep])


def _edit_line(path: Path, line: int) -> None:
    lines = path.read_bytes().split(b"\n")
    cells = lines[line - 1].split(b",")
    cells[1] = cells[1] + b"1" if b"e" not in cells[1] else b"0.5"
    lines[line - 1] = b",".join(cells)
    path.write_bytes(b"\n".join(lines))


def test_sidecar_records_block_checksums(long_session):
    _, _, json_path = long_session
    raw = json.loads(json_path.read_text())
    assert raw["version"] == 2 and raw["block_rows"] == 500 and len(raw["block_sha256"]) == 3


@pytest.mark.parametrize("line", [5, 400, 700, 1050])
def test_edit_before_a_truncated_last_line_is_still_detected(long_session, line):
    _, csv_path, _ = long_session
    _edit_line(csv_path, line)
    _cut_last_line(csv_path)
    with pytest.raises(ValidationError, match=r"lines \d+-\d+ \((block \d|the last block).*sha256 .* does not match"):
        read_session(csv_path)


def test_every_row_before_a_cut_last_line_is_verified(long_session):
    session, csv_path, _ = long_session
    _cut_last_line(csv_path)
    with pytest.warns(UserWarning, match=r"1099 rows read, all 1099 rows match their block checksums"):
        back = read_session(csv_path)
    np.testing.assert_array_equal(back.imu.values, session.imu.values[:1099])


def test_rows_beyond_the_checksums_of_a_file_cut_deeper_are_reported_unverified(long_session):
    _, csv_path, _ = long_session
    data = csv_path.read_bytes()
    csv_path.write_bytes(data[: len(data) - 3000])  # some 20 rows and part of one gone (an interrupted copy)
    with pytest.warns(UserWarning, match=r"rows 1001-10\d\d .*have no checksum yet; rows 1-1000 match"):
        read_session(csv_path)


def test_whole_file_edit_names_the_block(long_session):
    _, csv_path, _ = long_session
    _edit_line(csv_path, 900)
    with pytest.raises(ValidationError, match=r"lines 502-1001 \(block 2"):
        read_session(csv_path)


def test_old_version_1_files_read_as_before(long_session):
    session, csv_path, json_path = long_session
    raw = json.loads(json_path.read_text())
    raw.update(version=1)
    del raw["block_rows"], raw["block_sha256"]
    json_path.write_text(json.dumps(raw))
    assert len(read_session(csv_path).imu) == 1100
    _cut_last_line(csv_path)
    with pytest.warns(UserWarning, match="not checked because the CSV is truncated; 1099 rows read"):
        assert len(read_session(csv_path).imu) == 1099


@pytest.mark.parametrize("content", [b"", b"time,pel", "header"])
def test_no_rows_under_a_sidecar_that_promises_rows_is_an_error(long_session, content):
    _, csv_path, _ = long_session
    if content == "header":
        content = csv_path.read_bytes().split(b"\n")[0] + b"\n"
    csv_path.write_bytes(content)
    with pytest.raises(ValidationError, match=r"found no data rows, expected 1100 \(recorded in"):
        read_session(csv_path)


def test_killed_recording_keeps_its_finished_blocks_verifiable(tmp_path):
    meta = SessionMetadata(session_id="live", subject="P1")
    writer = SessionWriter(tmp_path / "live", metadata=meta, channels=CHANNELS, rate_hz=50.0, block_rows=20)
    for i in range(75):
        writer.append(i / 50, [0.1 * i, 0.01 * i])
    # Not closed: what a kill leaves. Three blocks are recorded in the sidecar.
    assert len(json.loads((tmp_path / "live.json").read_text())["block_sha256"]) == 3
    with pytest.warns(UserWarning, match=r"75 rows read, rows 61-75 .*have no checksum yet; rows 1-60 match"):
        read_session(tmp_path / "live")
    _edit_line(tmp_path / "live.csv", 30)
    with pytest.raises(ValidationError, match=r"lines 22-41 \(block 2"):
        read_session(tmp_path / "live")
    writer._lock.release()


def test_closed_writer_round_trips_with_blocks(tmp_path):
    meta = SessionMetadata(session_id="live", subject="P1")
    with SessionWriter(tmp_path / "w", metadata=meta, channels=CHANNELS, rate_hz=50.0, block_rows=20) as writer:
        for i in range(45):
            writer.append(i / 50, [0.1 * i, 0.01 * i])
    raw = json.loads((tmp_path / "w.json").read_text())
    assert raw["complete"] and raw["rows"] == 45 and len(raw["block_sha256"]) == 3
    assert len(read_session(tmp_path / "w").imu) == 45
    assert not lock_path(tmp_path / "w.csv").exists()


# ------------------------------------------------------------------------ overwrite during start-up


class _Killed(BaseException):
    """Stands for a SIGKILL at one file operation: nothing after it runs (no cleanup is relied on)."""


def _old_session(tmp_path: Path) -> Path:
    stem = tmp_path / "s"
    meta = SessionMetadata(session_id="s", subject="OLD")
    with SessionWriter(stem, metadata=meta, channels=CHANNELS, rate_hz=50.0) as writer:
        for i in range(30):
            writer.append(i / 50, [1.0, 2.0])
    return stem


OPERATIONS = [("os", "unlink"), ("os", "replace"), ("os", "fsync"), ("writer", "open")]


@pytest.mark.parametrize("point", range(11))
def test_overwrite_killed_at_any_start_up_step_never_pairs_new_metadata_with_old_rows(tmp_path, monkeypatch, point):
    stem = _old_session(tmp_path)
    calls = []

    def killer(real):
        def wrapped(*args, **kwargs):
            calls.append(real)
            if len(calls) > point:
                raise _Killed
            return real(*args, **kwargs)

        return wrapped

    monkeypatch.setattr(os, "unlink", killer(os.unlink))
    monkeypatch.setattr(os, "replace", killer(os.replace))
    monkeypatch.setattr(os, "fsync", killer(os.fsync))
    monkeypatch.setattr(writer_module, "open", killer(open), raising=False)
    meta = SessionMetadata(session_id="s", subject="NEW")
    killed = False
    try:
        SessionWriter(stem, metadata=meta, channels=CHANNELS, rate_hz=50.0, overwrite=True)
    except _Killed:
        killed = True
    monkeypatch.undo()
    lock = lock_path(tmp_path / "s.csv")
    if lock.exists():
        lock.unlink()  # a real kill leaves it; a later writer takes it over (tested below)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            back = read_session(stem)
        except ValidationError as error:
            assert "sidecar not found" in str(error)
            return
    if back.metadata.subject == "NEW":
        assert len(back.imu) == 0
    else:
        assert killed and back.metadata.subject == "OLD" and len(back.imu) == 30


def test_no_temporary_file_is_left_after_a_failed_write(tmp_path, monkeypatch):
    def failing_replace(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(fileio_module.os, "replace", failing_replace)
    session = example_sessions(1, length=50)[0]
    with pytest.raises(ValidationError, match=r"cannot write the session \(No space left on device\)"):
        write_session(session, tmp_path / "x")
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def _dead_pid() -> int:
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    assert not process_alive(process.pid)
    return process.pid


def test_temporary_files_of_dead_processes_are_swept(tmp_path):
    session = example_sessions(1, length=50)[0]
    pid = _dead_pid()
    leftover = tmp_path / f".x.json.{pid}.tmp"
    leftover.write_text("{half")
    mine = tmp_path / f".x.json.{os.getpid()}.tmp"  # a live process's file is left alone
    write_session(session, tmp_path / "x")
    assert not leftover.exists()
    assert not mine.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.csv", "x.json"]


# ------------------------------------------------------------------------------------------- locks


def test_second_writer_of_a_session_is_refused(tmp_path):
    meta = SessionMetadata(session_id="s", subject="P1")
    with SessionWriter(tmp_path / "s", metadata=meta, channels=CHANNELS, rate_hz=50.0):
        with pytest.raises(ValidationError, match=rf"another writer \(pid {os.getpid()} .*is writing this session"):
            SessionWriter(tmp_path / "s", metadata=meta, channels=CHANNELS, rate_hz=50.0, overwrite=True)
        with pytest.raises(ValidationError, match="is writing this session"):
            write_session(example_sessions(1, length=20)[0], tmp_path / "s", overwrite=True)


LOCK_HOLDER = textwrap.dedent("""
    import os, signal, sys, time
    from hipkin_core.locks import WriteLock
    lock = WriteLock(sys.argv[1], what="dataset").acquire()
    print("locked", flush=True)
    if sys.argv[2] == "die":
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(30)
""")


def _holder(target: Path, mode: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    process = subprocess.Popen(
        [sys.executable, "-c", LOCK_HOLDER, str(target), mode], env=env, stdout=subprocess.PIPE, text=True
    )
    if mode == "hold":
        assert process.stdout.readline().strip() == "locked"
    return process


def test_lock_of_a_live_process_blocks_and_a_killed_ones_is_taken_over(tmp_path):
    target = tmp_path / "ds" / "manifest.json"
    target.parent.mkdir()
    holder = _holder(target, "hold")
    try:
        with pytest.raises(ValidationError, match=rf"pid {holder.pid} .*is writing this dataset"):
            WriteLock(target, what="dataset").acquire()
        sessions = example_sessions(2, length=60)
        with pytest.raises(ValidationError, match="is writing this dataset"):
            write_dataset(sessions, tmp_path / "ds")
    finally:
        holder.kill()
        holder.wait()
    write_dataset(example_sessions(2, length=60), tmp_path / "ds")  # the dead holder's lock is taken over
    assert len(read_dataset(tmp_path / "ds")) == 2
    assert not lock_path(target).exists()


def test_lock_left_by_sigkill_is_stale(tmp_path):
    target = tmp_path / "model.pt"
    process = _holder(target, "die")
    process.wait()
    assert process.returncode == -signal.SIGKILL
    assert lock_path(target).exists()
    with WriteLock(target, what="model file"):
        record = json.loads(lock_path(target).read_text())
        assert record["pid"] == os.getpid()


def test_unreadable_fresh_lock_counts_as_busy(tmp_path):
    lock_path(tmp_path / "x").write_text("")
    with pytest.raises(ValidationError, match="is writing this file"):
        WriteLock(tmp_path / "x").acquire()
    old = os.stat(lock_path(tmp_path / "x")).st_mtime - 60
    os.utime(lock_path(tmp_path / "x"), (old, old))
    with WriteLock(tmp_path / "x"):
        pass


def test_dataset_folder_refused_before_the_work(tmp_path):
    from hipkin_core.sessions import dataset_target

    write_dataset(example_sessions(1, length=60), tmp_path / "ds")
    with pytest.raises(ValidationError, match=r"already holds dataset files .*; pass --overwrite to replace"):
        with dataset_target(tmp_path / "ds", option="--overwrite"):
            pytest.fail("the block must not run")
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValidationError, match="not a folder"):
        with dataset_target(tmp_path / "file"):
            pass
