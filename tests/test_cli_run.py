"""``hipkin run`` as a real process, torch blocked: a replayed walk through a small exported TCN (ONNX)
to UDP, CSV and the durable log, the estimates equal to the same model streamed offline; SIGKILL loses
no complete row; SIGTERM / SIGINT stop it gracefully (143 / 130, the log completed)."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from hipkin_core.cli import app
from hipkin_core.errors import ValidationError
from hipkin_core.realtime_log import estimates
from hipkin_core.realtime_outputs import decode_datagram
from hipkin_core.sessions import read_session, write_session
from hipkin_core.testing import data

#: ``import torch`` fails in the child: the runtime path must never need it.
NO_TORCH = "import sys; sys.modules['torch'] = None; from hipkin_core.cli import main; main(sys.argv[1:])"


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory) -> Path:
    """A small TCN (random weights, receptive field 13) exported to ONNX — exporting needs torch."""
    pytest.importorskip("torch", reason="exporting the test TCN to ONNX needs torch (pip install 'hipkin[train]')")
    pytest.importorskip("onnx", reason="exporting the test TCN to ONNX needs onnx (pip install 'hipkin[train]')")
    from hipkin_plugins.estimators.onnx_export import export_tcn
    from hipkin_plugins.estimators.testing import random_weights_estimator

    estimator = random_weights_estimator(seed=2, channels=8, levels=2, kernel_size=3)
    return export_tcn(estimator, tmp_path_factory.mktemp("model") / "export", verify=False).folder


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    session = data.example_sessions(1)[0]
    stem = tmp_path_factory.mktemp("walk") / "walk"
    write_session(session, stem)
    return session, stem.with_suffix(".csv")


def start(model_dir: Path, walk_csv: Path, log: Path, *args: str) -> subprocess.Popen:
    command = [sys.executable, "-c", NO_TORCH, "run", "--model", str(model_dir), "--source", "replay"]
    command += ["--set", f"path={walk_csv}", "--set", "loop=true", "--log", str(log), "--run-id", "r1"]
    return subprocess.Popen(command + list(args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def complete_rows(csv: Path) -> int:
    text = csv.read_bytes() if csv.exists() else b""
    return max(text.count(b"\n") - 1, 0)  # lines ended by a newline, less the header


def wait_for_rows(process: subprocess.Popen, csv: Path, rows: int, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while complete_rows(csv) < rows:
        if process.poll() is not None:
            raise AssertionError(f"hipkin run exited early ({process.returncode}): {process.communicate()[1]}")
        if time.monotonic() > end:
            process.kill()
            raise AssertionError(f"no {rows} rows in {csv} after {timeout} s")
        time.sleep(0.05)


def test_run_streams_a_replay_through_onnx_to_udp_csv_and_the_log(model_dir, walk, tmp_path):
    session, walk_csv = walk
    receiver = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    receiver.bind(("127.0.0.1", 0))
    receiver.settimeout(0.5)
    port = receiver.getsockname()[1]
    summary = tmp_path / "summary.json"
    process = start(
        model_dir, walk_csv, tmp_path / "log", "--duration", "1.5", "--udp", f"127.0.0.1:{port}", "--csv",
        str(tmp_path / "estimates.csv"), "--summary-json", str(summary), "--stats-every", "0.5",
    )  # fmt: skip
    datagrams = []
    try:
        while True:
            try:
                datagrams.append(decode_datagram(receiver.recv(4096)))
            except TimeoutError:
                if process.poll() is not None:
                    break
    finally:
        receiver.close()
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 0, stderr
    assert "stopped: duration after 75 rows" in stderr and "deadline misses" in stderr and "t=" in stderr

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        log = read_session(tmp_path / "log" / "r1")
    assert len(log.imu) == 75 == len(datagrams)
    np.testing.assert_array_equal(log.imu.values, session.imu.values[:75])  # raw samples, bit for bit
    assert log.metadata.extra["source"]["name"] == "replay"

    from hipkin_plugins.estimators.tcn_onnx import TcnOnnxEstimator

    offline = TcnOnnxEstimator(model_dir)
    offline.reset()
    expected = np.array([offline.step(row) for row in session.imu.select(offline.input_channels).values[:75]])
    np.testing.assert_allclose(estimates(log).values, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose([[d["angles"][n] for n in offline.output_names] for d in datagrams], expected, atol=1e-9)
    assert [d["seq"] for d in datagrams] == list(range(75))
    assert [d["warmup"] for d in datagrams].count(True) == offline.receptive_field - 1

    table = np.genfromtxt(tmp_path / "estimates.csv", delimiter=",", names=True, dtype=None, encoding="utf-8")
    np.testing.assert_allclose(table["left_hip_flexion"], expected[:, 0], atol=1e-9)
    stats = json.loads(summary.read_text())
    assert stats["rows"] == 75 and stats["stats"]["invalid_samples"] == 0 and stats["writer"]["dropped"] == 0
    assert 0 < stats["cpu_share"] < 1


def test_sigkill_loses_no_complete_row(model_dir, walk, tmp_path):
    session, walk_csv = walk
    process = start(model_dir, walk_csv, tmp_path / "log", "--duration", "60", "--stats-every", "0")
    csv = tmp_path / "log" / "r1.csv"
    wait_for_rows(process, csv, 30)
    process.send_signal(signal.SIGKILL)
    process.communicate(timeout=30)
    assert process.returncode == -signal.SIGKILL
    written = complete_rows(csv)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log = read_session(tmp_path / "log" / "r1")
    assert any("complete" in str(w.message) or "truncated" in str(w.message) for w in caught)
    assert len(log.imu) == written >= 30  # every complete row is there
    np.testing.assert_array_equal(log.imu.values, session.imu.values[:written])
    np.testing.assert_array_equal(log.annotations["seq"], np.arange(written))
    assert np.isfinite(estimates(log).values).all()


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_sigterm_and_sigint_stop_gracefully(model_dir, walk, tmp_path, signum, code):
    process = start(model_dir, walk[1], tmp_path / "log", "--stats-every", "0")
    wait_for_rows(process, tmp_path / "log" / "r1.csv", 10)
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == code, stderr
    assert f"stopped: {signal.Signals(signum).name}" in stderr and "Traceback" not in stderr
    sidecar = json.loads((tmp_path / "log" / "r1.json").read_text())
    assert sidecar["complete"] is True and sidecar["rows"] == complete_rows(tmp_path / "log" / "r1.csv") >= 10


def test_run_needs_a_suit_or_a_source(model_dir):
    result = CliRunner().invoke(app, ["run", "--model", str(model_dir)])
    assert isinstance(result.exception, ValidationError) and "give --suit suit.toml" in str(result.exception)
    result = CliRunner().invoke(app, ["run", "--model", str(model_dir), "--suit", "/nonexistent/suit.toml"])
    assert isinstance(result.exception, ValidationError) and "no such file" in str(result.exception)
