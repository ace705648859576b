"""The 50 Hz loop of ``hipkin run`` for N minutes with the paper's TCN (ONNX): iteration p50/p99/max,
deadline misses, the run's CPU share of one core and the split of an iteration's cost.

The paper's architecture (32 channels, kernel 7, 5 levels, receptive field 373; random weights: timing
does not depend on training, ``--model DIR`` times a real export) is exported to ONNX here (torch, once,
before anything is timed), then ``hipkin run`` runs as its own process — torch-free, exactly as on the
Pi — against the emulated suit (the register-level ICM-20948 emulator serving a simulated walk in real
time, ``examples/suit.toml``) when the sensors plugin registers ``icm20948-emulated``, else the
``simulated`` source; with the durable log and a UDP stream to a socket this script reads.

Figures: from the run's summary (histograms: percentiles to 1 %) and, exactly, from the log's
per-row ``read_ms`` / ``inference_ms`` columns. "read" is the sensor read (I2C transactions on the
emulator's fake buses), "inference" the estimator's ``step``, "output" the UDP send plus handing the
row to the writer thread; "logging" is the writer thread's CPU time per row (formatting, write, fsync).
CPU share = the run process's CPU time (all threads) over wall time, during the loop.

    python benchmarks/realtime.py [--minutes 10] [--source NAME] [--suit FILE] [--model DIR] [--fifo 50]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from _machine import machine_line

ROOT = Path(__file__).resolve().parents[1]


def _export(folder: Path) -> Path:
    import torch

    torch.set_num_threads(1)
    from hipkin_plugins.estimators.onnx_export import export_tcn
    from hipkin_plugins.estimators.testing import random_weights_estimator

    estimator = random_weights_estimator(seed=0)
    config = estimator.model_config
    print(
        f"model: the paper's TCN with random weights ({config.channels} channels, k={config.kernel_size}, "
        f"{config.levels} levels, receptive field {estimator.receptive_field}), exported to ONNX"
    )
    return export_tcn(estimator, folder / "export", verify=False).folder


def _default_source() -> str:
    from hipkin_core.plugins import get_registry

    names = {spec.name for spec in get_registry().list("sensor")}
    return "icm20948-emulated" if "icm20948-emulated" in names else "simulated"


def _receive(sock: socket.socket, counts: dict[str, int], done: threading.Event) -> None:
    sock.settimeout(0.2)
    while not done.is_set():
        try:
            sock.recv(4096)
            counts["datagrams"] += 1
        except TimeoutError:
            continue


def _exact(values: np.ndarray) -> str:
    return f"p50 {np.percentile(values, 50):.3f}, p99 {np.percentile(values, 99):.3f}, max {values.max():.3f} ms"


def _step_reference(model: Path, rows: np.ndarray) -> str:
    """The same model's ``step`` back to back (warm caches) and after a 20 ms sleep each (as in the loop)."""
    from hipkin_core.models import load_estimator

    estimator = load_estimator(model)
    estimator.reset()
    clock = time.perf_counter_ns
    warm, slept = [], []
    for row in rows[:3000]:
        start = clock()
        estimator.step(row)
        warm.append(clock() - start)
    for row in rows[:250]:
        time.sleep(0.02)
        start = clock()
        estimator.step(row)
        slept.append(clock() - start)
    return (
        f"reference, the same step in this process: back to back {_exact(np.array(warm[100:]) / 1e6)}; "
        f"after a 20 ms sleep each {_exact(np.array(slept) / 1e6)}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="length of the run (default 10)")
    parser.add_argument("--source", default=None, help="sensor source (default: icm20948-emulated, else simulated)")
    parser.add_argument("--suit", type=Path, default=ROOT / "examples" / "suit.toml", help="suit file (emulated)")
    parser.add_argument("--model", type=Path, default=None, help="an ONNX export folder (default: random weights)")
    parser.add_argument(
        "--fifo", type=int, default=None, metavar="PRIORITY", help="run hipkin run under chrt -f PRIORITY (SCHED_FIFO)"
    )
    args = parser.parse_args()

    from hipkin_core.realtime_log import estimates
    from hipkin_core.sessions import read_session

    print(machine_line())
    print(f"load average before: {', '.join(f'{x:.2f}' for x in os.getloadavg())} (other work on this machine)")
    source = args.source or _default_source()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        model = args.model or _export(folder)
        command = [sys.executable, "-m", "hipkin_core.cli", "run", "--model", str(model), "--source", source]
        if args.fifo is not None:  # real-time scheduling, as on a Pi set up for the suit (needs CAP_SYS_NICE)
            command = ["chrt", "-f", str(args.fifo), *command]
        if source.startswith("icm20948"):
            command += ["--suit", str(args.suit)]
        else:
            command += ["--set", "protocol=validation", "--set", "loop=true"]
        receiver = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        receiver.bind(("127.0.0.1", 0))
        counts = {"datagrams": 0}
        done = threading.Event()
        listener = threading.Thread(target=_receive, args=(receiver, counts, done), daemon=True)
        listener.start()
        summary_path = folder / "summary.json"
        command += ["--duration", str(args.minutes * 60), "--log", str(folder / "log"), "--run-id", "bench"]
        command += ["--udp", f"127.0.0.1:{receiver.getsockname()[1]}", "--summary-json", str(summary_path)]
        command += ["--stats-every", "60"]
        policy = f"SCHED_FIFO priority {args.fifo}" if args.fifo is not None else "default scheduling"
        print(f"source: {source}; outputs: durable log + UDP; {args.minutes:g} min at the model's rate; {policy}")
        started = time.perf_counter()
        result = subprocess.run(command, capture_output=True, text=True)
        wall = time.perf_counter() - started
        time.sleep(0.3)
        done.set()
        listener.join()
        receiver.close()
        if result.returncode:
            raise SystemExit(f"hipkin run failed ({result.returncode}):\n{result.stderr}")
        print("--- hipkin run said (stderr):")
        print(result.stderr.rstrip())
        print("---")
        summary = json.loads(summary_path.read_text())
        log = read_session(folder / "log" / "bench", allow_gaps=True)  # skipped periods leave gaps (docs/suit.md)
        angles = estimates(log)
        from hipkin_core.models import load_estimator

        channels = load_estimator(model).input_channels
        reference = _step_reference(model, log.imu.select(channels).values)

    stats, writer = summary["stats"], summary["writer"]
    rows = summary["rows"]
    it, read, infer, out = (stats[k] for k in ("iteration", "read", "inference", "output"))
    print(f"rows {rows} in {summary['wall_s']:.1f} s of loop ({wall:.1f} s with start-up); UDP datagrams received "
          f"{counts['datagrams']}; log rows read back {len(log.imu)}, estimates finite: "
          f"{bool(np.isfinite(angles.values).all())}")  # fmt: skip
    print(
        f"iteration (histogram, ≤1 % bins): p50 {it['p50_ms']:.3f} ms, p99 {it['p99_ms']:.3f} ms, "
        f"max {it['max_ms']:.3f} ms, mean {it['mean_ms']:.3f} ms"
    )
    print(
        f"deadline misses {stats['deadline_misses']} (late {stats['late']}, skipped {stats['skipped']}); "
        f"invalid samples {stats['invalid_samples']}; log rows not written {writer['dropped']}; "
        f"max wake-up delay {stats['max_wake_late_ms']:.3f} ms"
    )
    print(f"CPU share of one core (run process, all threads, during the loop): {100 * summary['cpu_share']:.2f} %")
    per_row_us = 1e6 * writer["cpu_s"] / max(writer["written"], 1)
    print("split of an iteration (mean; exact percentiles from the log's columns):")
    print(f"  read (I2C)     {read['mean_ms']:.3f} ms   [{_exact(np.asarray(log.annotations['read_ms']))}]")
    print(f"  inference      {infer['mean_ms']:.3f} ms   [{_exact(np.asarray(log.annotations['inference_ms']))}]")
    print(f"  output         {out['mean_ms']:.3f} ms   (UDP send + enqueue for the writer; p99 {out['p99_ms']:.3f})")
    print(f"  logging        {per_row_us / 1e3:.3f} ms CPU per row in the writer thread ({writer['syncs']} fsyncs)")
    print(reference)
    print(f"load average after: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
