"""What the benchmarks share: the sample clip, the detector's ONNX file, the subject's track, the gait
criteria of hipkin's real-clip tests, and the machine line."""

from __future__ import annotations

import datetime
import glob
import os
import platform
from pathlib import Path

import numpy as np
from hipkin_core.containers import BoxTrack
from hipkin_core.plugins import get_registry
from hipkin_core.video import VideoFile
from hipkin_core.weights import weights_dir
from scipy.signal import find_peaks

from hipkin_blazepose.legs import bridge_short_gaps

PACKAGE = Path(__file__).resolve().parents[1]
CHECKOUT = PACKAGE.parents[1]  # the hipkin checkout this example lives in
SAMPLE = Path(os.environ.get("HIPKIN_SAMPLE_VIDEO") or CHECKOUT / ".." / "shared" / "data" / "sports2d_demo.mp4")
WALKER_BOXES = CHECKOUT / "tests" / "fixtures" / "sports2d_walker_boxes.json"


def detector_onnx() -> Path:
    """YOLO11n-pose exported to ONNX: ``HIPKIN_BLAZEPOSE_DETECTOR`` or hipkin's export cache."""
    given = os.environ.get("HIPKIN_BLAZEPOSE_DETECTOR")
    if given:
        return Path(given)
    found = sorted(glob.glob(str(weights_dir() / "onnx" / "yolo11n-pose-*.hipkin.onnx")))
    if not found:
        raise SystemExit(
            "no YOLO11n-pose ONNX export: run `make test-blazepose` in the hipkin checkout once (it exports it "
            "from the main venv), or set HIPKIN_BLAZEPOSE_DETECTOR to an .onnx file"
        )
    return Path(found[-1])


def subject_track(video: VideoFile, batch: int = 16) -> BoxTrack:
    """The walker's boxes: ``yolov8-onnx`` detections, ``iou`` tracker with ``select="moving"``."""
    registry = get_registry()
    detector = registry.get("detector", "yolov8-onnx", weights=str(detector_onnx()), threads=1)
    tracker = registry.get("tracker", "iou", select="moving")
    detections, images, times = [], [], []
    for frame in video:
        images.append(frame.image)
        times.append(frame.time)
        if len(images) == batch:
            detections += detector.detect_batch(images, times)
            images, times = [], []
    if images:
        detections += detector.detect_batch(images, times)
    return tracker.track(detections)


def stride_peaks(times: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Knee swing peaks as hipkin's real-clip tests find them: prominence 15 deg, at least 0.4 s apart; short
    interior gaps up to 0.1 s bridged first (``bridge_short_gaps``), longer ones and the ends are troughs."""
    values = bridge_short_gaps(times, values)
    filled = np.where(np.isfinite(values), values, np.nanmin(values))
    peaks, _ = find_peaks(filled, prominence=15.0, distance=int(0.4 / np.median(np.diff(times))))
    return times[peaks], values[peaks]


def alternation(left: np.ndarray, right: np.ndarray) -> tuple[float, np.ndarray]:
    """The stride period (s) and each left peak's phase in the right knee's cycle (0.5 = alternating)."""
    period = float(np.median(np.concatenate([np.diff(left), np.diff(right)])))
    phases = np.array([((t - right[np.argmin(np.abs(right - t))]) / period) % 1.0 for t in left])
    return period, phases


def lagged_r(a: np.ndarray, b: np.ndarray, lag: int) -> float:
    """Pearson r of ``a[t]`` and ``b[t + lag]`` over the frames where both are finite."""
    x, y = (a[:-lag], b[lag:]) if lag > 0 else (a, b)
    both = np.isfinite(x) & np.isfinite(y)
    return float(np.corrcoef(x[both], y[both])[0, 1])


def stride_frames(values: np.ndarray, fps: float, low_s: float = 0.8, high_s: float = 1.6) -> int:
    """The stride period in frames: the lag of the largest autocorrelation between ``low_s`` and ``high_s``
    (a hip flexion curve gives it cleanly: one swing per stride)."""
    lags = range(int(low_s * fps), int(high_s * fps) + 1)
    return max(lags, key=lambda lag: lagged_r(values, values, lag))


def machine_line() -> str:
    cpu = platform.machine()
    try:
        with open("/proc/cpuinfo") as handle:
            names = [line.split(":", 1)[1].strip() for line in handle if line.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    return f"machine: {cpu}, {os.cpu_count()} logical CPUs, Python {platform.python_version()}; date: {stamp}"
