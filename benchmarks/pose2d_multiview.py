"""Which 2D pose model places joints better on real video? Cross-view consistency on Pose2Sim's demo.

Pose2Sim's wheel (BSD-3-Clause) ships four synchronised, Qualisys-calibrated portrait videos of one
person (``Demo_SinglePerson``: 100 frames at 60 fps, alone; ``Demo_Batch/Trial_2``: another 100, with
a second person moving beside and behind the subject, inside its box in some views). For each 2D
model the library's own stages run on every view: detector ``yolov8`` (yolo11n-pose) → tracker ``iou``
(``select=moving``) → the 2D model, on the same boxes. Then, per view ``v``, frame and joint:

* **pooled reference**: the joint triangulated from the *other three* views with every compared model's
  keypoints pooled (9 observations, hipkin's :class:`~hipkin_core.triangulation.Triangulator`, its
  60 px outlier rejection) — model-neutral, but it shares the models' common biases;
* **own reference**: the same from the model's own keypoints in the other three views;
* the model's keypoint in ``v`` against the reference reprojected into ``v``, in % of the subject's
  box height in ``v`` (the tracker's box, the same for every model).

Reported per joint group: median and 90th percentile, the share of gross errors (> 10 % of the
height) and the same after a best-of-swap check of the legs (hip, knee and ankle exchanged left↔right
in ``v`` where that fits the reference better: a left/right confusion, not a misplaced joint), the
share of keypoints outside the subject's box (+10 %) and the share *on another person* (nearer that
person's same joint, from a full-frame YOLO11n-pose pass, than the subject's reference, and within
10 % of the height of it), and the keypoints evaluated (coverage). Keypoints are the models' raw output (no leg-identity
correction), whatever their score.

    .venv/bin/python benchmarks/pose2d_multiview.py [--wheel pose2sim-0.10.49-py3-none-any.whl]
        [--trials Demo_SinglePerson Demo_Batch/Trial_2] [--cache DIR]

Without ``--wheel`` the wheel is fetched once into the cache with ``pip download --no-deps
pose2sim==0.10.49`` (51 MB; pose2sim is not installed). Keypoints are cached per trial, view and model.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
import tomllib
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_line  # noqa: E402

from hipkin_core.camera_calibration import CameraCalibration, load_cameras  # noqa: E402
from hipkin_core.containers import BoxTrack, Keypoints2D  # noqa: E402
from hipkin_core.layouts import get_layout  # noqa: E402
from hipkin_core.plugins import get_registry  # noqa: E402
from hipkin_core.triangulation import Triangulator  # noqa: E402
from hipkin_core.video import VideoFile  # noqa: E402

WHEEL = "pose2sim-0.10.49-py3-none-any.whl"
CAMERAS = ("cam01", "cam02", "cam03", "cam04")
#: name shown → (pose2d stage, its parameters)
MODELS: dict[str, tuple[str, dict[str, object]]] = {
    "blazepose-heavy": ("blazepose-heavy", {"threads": 1}),
    "blazepose-full": ("blazepose-full", {"threads": 1}),
    "yolo-pose (flip)": ("yolo-pose", {"weights": "yolo11n-pose", "flip_test": True}),
}
GROUPS: dict[str, tuple[str, ...]] = {
    "hips": ("left_hip", "right_hip"),
    "knees": ("left_knee", "right_knee"),
    "ankles": ("left_ankle", "right_ankle"),
    "arms": ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist"),
}
LEGS = (("left_hip", "right_hip"), ("left_knee", "right_knee"), ("left_ankle", "right_ankle"))
GROSS_PERCENT = 10.0


def wheel_path(given: Path | None, cache: Path) -> Path:
    if given is not None:
        return given
    target = cache / WHEEL
    if not target.exists():
        cache.mkdir(parents=True, exist_ok=True)
        command = [sys.executable, "-m", "pip", "download", "--no-deps", "pose2sim==0.10.49", "-d", str(cache)]
        subprocess.run(command, check=True)
    return target


def extract_trial(wheel: Path, trial: str, cache: Path) -> tuple[Path, list[Path]]:
    """The trial's calibration and four videos, unpacked from the wheel into ``cache``."""
    calibration_dir = "Demo_Batch/calibration" if trial.startswith("Demo_Batch/") else f"{trial}/calibration"
    members = [f"Pose2Sim/{calibration_dir}/Calib.qca.txt"] + [f"Pose2Sim/{trial}/videos/{c}.mp4" for c in CAMERAS]
    with zipfile.ZipFile(wheel) as archive:
        for member in members:
            if not (cache / member).exists():
                archive.extract(member, cache)
    return cache / members[0], [cache / m for m in members[1:]]


def track_view(video: VideoFile, store: Path) -> BoxTrack:
    if store.exists():
        data = np.load(store)
        return BoxTrack(data["boxes"], data["scores"], data["times"], tuple(data["size"]))  # type: ignore[arg-type]
    registry = get_registry()
    detector = registry.get("detector", "yolov8", weights="yolo11n-pose")
    tracker = registry.get("tracker", "iou", select="moving")
    frames = list(video)
    detections = detector.detect_batch([f.image for f in frames], [f.time for f in frames])
    track = tracker.track(detections)
    np.savez(store, boxes=track.boxes, scores=track.scores, times=track.times, size=np.array(track.image_size))
    return track


def bystanders_view(video: VideoFile, track: BoxTrack, store: Path) -> np.ndarray:
    """(T, P, 17, 2): the full-frame YOLO11n-pose keypoints of everyone in the frame except the subject
    (the person whose box overlaps the subject's tracked box most); NaN where fewer people."""
    if store.exists():
        return np.load(store)["others"]
    from ultralytics import YOLO

    from hipkin_core.weights import resolve

    model = YOLO(str(resolve("yolo11n-pose", get_registry().weights)))
    rows = []
    for frame in video:
        result = model.predict(frame.image, imgsz=640, conf=0.25, verbose=False, device="cpu")[0]
        boxes = result.boxes.xyxy.cpu().numpy()
        keypoints = result.keypoints.xy.cpu().numpy() if result.keypoints is not None else np.zeros((0, 17, 2))
        subject = track.boxes[frame.index]
        if len(boxes) and np.isfinite(subject).all():
            keep = np.arange(len(boxes)) != int(np.argmax(_iou(boxes, subject)))
            keypoints = keypoints[keep]
        rows.append(np.where(keypoints == 0, np.nan, keypoints))
    width = max(1, max(len(r) for r in rows))
    others = np.full((len(rows), width, 17, 2), np.nan)
    for index, row in enumerate(rows):
        others[index, : len(row)] = row
    np.savez(store, others=others)
    return others


def _iou(boxes: np.ndarray, box: np.ndarray) -> np.ndarray:
    low, high = np.maximum(boxes[:, :2], box[:2]), np.minimum(boxes[:, 2:], box[2:])
    inter = np.prod(np.clip(high - low, 0, None), axis=1)
    area = np.prod(boxes[:, 2:] - boxes[:, :2], axis=1) + np.prod(box[2:] - box[:2])
    return inter / np.maximum(area - inter, 1e-9)


def model_key(model: str) -> str:
    """The cache name of a model with its parameters: stage name and a digest of the parameters."""
    name, params = MODELS[model]
    digest = hashlib.sha1(json.dumps(params, sort_keys=True, default=str).encode()).hexdigest()[:8]
    return f"{name}-{digest}"


def set_params(options: Sequence[str]) -> None:
    """``MODEL:KEY=VALUE`` (VALUE a TOML value, e.g. 1.2, true, "x", or ``none`` for None) added to that
    model's parameters."""
    for option in options:
        model, _, assignment = option.partition(":")
        key, _, value = assignment.partition("=")
        if model not in MODELS or not key or not value:
            raise SystemExit(f"--param {option!r}: expected MODEL:KEY=VALUE with MODEL one of {list(MODELS)}")
        MODELS[model][1][key] = None if value.lower() == "none" else tomllib.loads(f"v = {value}")["v"]


def code_version() -> str:
    """The checkout's commit, and whether the 2D model plugins differ from it (uncommitted edits)."""
    root = Path(__file__).resolve().parents[1]
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True)
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "plugins/pose2d"], cwd=root, capture_output=True, text=True
        )
    except OSError:
        return "code: not a git checkout"
    edits = "uncommitted edits in plugins/pose2d" if dirty.stdout.strip() else "plugins/pose2d as committed"
    return f"code: {commit.stdout.strip() or '?'} ({edits})"


#: model → the code versions its keypoints were computed with (the cache records them).
COMPUTED_WITH: dict[str, set[str]] = {}


def pose_view(
    model: str, video: VideoFile, track: BoxTrack, store: Path, refresh: bool = False
) -> tuple[Keypoints2D, float]:
    """The model's keypoints on the view and the seconds they took (cached: the first run's)."""
    if store.exists() and not refresh:
        data = np.load(store)
        keypoints = Keypoints2D(data["values"], "coco17", fps=video.fps, image_size=video.image_size, times=track.times)
        COMPUTED_WITH.setdefault(model, set()).add(str(data["code"]) if "code" in data else "code: not recorded")
        return keypoints, float(data["seconds"])
    name, params = MODELS[model]
    stage = get_registry().get("pose2d", name, **params)
    start = time.perf_counter()
    keypoints = stage.estimate_video(video, track, batch_size=16)
    seconds = time.perf_counter() - start
    version = code_version()
    COMPUTED_WITH.setdefault(model, set()).add(version)
    np.savez(store, values=keypoints.values, seconds=seconds, code=version)
    return keypoints, seconds


@dataclass
class TrialData:
    name: str
    cameras: tuple[CameraCalibration, ...]
    tracks: list[BoxTrack]
    keypoints: dict[str, list[Keypoints2D]]  # model → one per view
    others: list[np.ndarray]  # per view: (T, P, 17, 2) the other people's YOLO keypoints


def load_trial(wheel: Path, trial: str, cache: Path, timings: dict[str, float], refresh: bool = False) -> TrialData:
    calibration, videos = extract_trial(wheel, trial, cache)
    rig = load_cameras(calibration)
    store = cache / "keypoints" / trial.replace("/", "_")
    store.mkdir(parents=True, exist_ok=True)
    tracks, others, keypoints = [], [], {model: [] for model in MODELS}
    cameras = []
    for camera_name, path in zip(CAMERAS, videos):
        video = VideoFile(path)
        camera = rig.camera(camera_name)
        if tuple(video.image_size) != camera.image_size:  # e.g. 1080 decoded of the calibrated 1088 px
            from hipkin_core.camera_calibration import parse_cameras
            from hipkin_core.qca_calibration import read_qca

            fitted = parse_cameras(
                read_qca(calibration, image_sizes={camera_name: video.image_size}), origin=str(calibration)
            )
            camera = fitted.camera(camera_name)
        cameras.append(camera)
        track = track_view(video, store / f"{camera_name}_track.npz")
        tracks.append(track)
        others.append(bystanders_view(video, track, store / f"{camera_name}_others.npz"))
        for model in MODELS:
            found, seconds = pose_view(model, video, track, store / f"{camera_name}_{model_key(model)}.npz", refresh)
            keypoints[model].append(found)
            timings[model] = timings.get(model, 0.0) + seconds
    return TrialData(trial, tuple(cameras), tracks, keypoints, others)


def reference(
    trial: TrialData,
    view: int,
    models: Sequence[str],
    triangulator: Triangulator,
    rig: Sequence[CameraCalibration] | None = None,
) -> np.ndarray:
    """(T, K, 2): the joints triangulated from the other views' keypoints of ``models``, reprojected
    into ``view`` (cameras: ``rig``, default the trial's)."""
    rig = trial.cameras if rig is None else rig
    others = [v for v in range(len(rig)) if v != view]
    views = [trial.keypoints[m][v] for v in others for m in models]
    cameras = [rig[v] for v in others for _ in models]
    points = triangulator.triangulate(views, cameras).keypoints.positions
    return rig[view].project(points)


def _variant(camera: CameraCalibration, matrix: np.ndarray | None = None, divide: float = 1.0) -> CameraCalibration:
    return CameraCalibration.create(
        camera.name,
        camera.image_size,
        camera.intrinsics if matrix is None else matrix,
        camera.rotation,
        camera.translation,
        distortion=tuple(camera.distortion / divide),
    )


def calibration_check(trials: Sequence[TrialData], triangulator: Triangulator) -> list[str]:
    """Leave-one-view-out reprojection (px, all models pooled, body joints) under readings of the
    calibration: as read; distortion ÷ 64 (Pose2Sim's converter); the 1080-px-wide videos taken as a
    centred crop of the 1088-px window, or as squeezed into 1080 px."""
    layout = get_layout("coco17")
    body = [layout.index(n) for names in GROUPS.values() for n in names]

    def centred(camera: CameraCalibration, width: int) -> np.ndarray:
        k = camera.intrinsics.copy()
        k[0, 2] -= (1088 - width) / 2
        return k

    def squeezed(camera: CameraCalibration, width: int) -> np.ndarray:
        k = camera.intrinsics.copy()
        k[0, 0] *= width / 1088
        k[0, 2] = (k[0, 2] + 0.5) * width / 1088 - 0.5
        return k

    readings = {
        "as read (distortion as written; 1080-px videos cropped at the right)": lambda c: c,
        "distortion ÷ 64 (Pose2Sim's converter)": lambda c: _variant(c, divide=64.0),
        "1080-px videos a centred crop": lambda c: c if c.image_size[0] == 1088 else _variant(c, centred(c, 1080)),
        "1080-px videos squeezed": lambda c: c if c.image_size[0] == 1088 else _variant(c, squeezed(c, 1080)),
        "no distortion": lambda c: _variant(c, divide=np.inf),
    }
    lines = ["| calibration reading | " + " | ".join(f"{t.name} {c}" for t in trials for c in CAMERAS) + " |"]
    lines.append("|---|" + "---|" * (len(trials) * len(CAMERAS)))
    for label, change in readings.items():
        cells = []
        for trial in trials:
            rig = [change(camera) for camera in trial.cameras]
            for view in range(len(rig)):
                reprojected = reference(trial, view, list(MODELS), triangulator, rig)[:, body]
                errors = [np.linalg.norm(trial.keypoints[m][view].xy[:, body] - reprojected, axis=-1) for m in MODELS]
                cells.append(f"{np.nanmedian(np.stack(errors)):.1f}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def errors_percent(trial: TrialData, pooled: bool, triangulator: Triangulator) -> dict[str, np.ndarray]:
    """model → (views, T, K, 2): % of box height, [..., 0] as labelled, [..., 1] after the legs' best swap."""
    layout = get_layout("coco17")
    index = {name: layout.index(name) for pair in LEGS for name in pair}
    out = {}
    for model in MODELS:
        per_view = []
        for view in range(len(trial.cameras)):
            reprojected = reference(trial, view, list(MODELS) if pooled else [model], triangulator)
            xy = trial.keypoints[model][view].xy
            boxes = trial.tracks[view].boxes
            height = (boxes[:, 3] - boxes[:, 1])[:, None]
            direct = 100.0 * np.linalg.norm(xy - reprojected, axis=-1) / height
            swapped_xy = xy.copy()
            for left, right in LEGS:
                swapped_xy[:, [index[left], index[right]]] = xy[:, [index[right], index[left]]]
            swapped = 100.0 * np.linalg.norm(swapped_xy - reprojected, axis=-1) / height
            legs = [index[n] for pair in LEGS for n in pair]
            use_swap = np.nansum(swapped[:, legs], axis=1) < np.nansum(direct[:, legs], axis=1)
            best = np.where(use_swap[:, None], swapped, direct)
            per_view.append(np.stack([direct, best], axis=-1))
        out[model] = np.stack(per_view)
    return out


def checkerboard_check(wheel: Path, cache: Path) -> list[str]:
    """How straight the demo's intrinsic checkerboard images (4 × 7 inner corners) come out after
    undistortion with each reading of the QCA distortion: RMS px of the corners about the best plane
    homography (0 for a perfect lens model; corner detection noise sets the floor)."""
    import cv2

    from hipkin_core.camera_calibration import CameraCalibration as Camera

    calibration, _ = extract_trial(wheel, "Demo_SinglePerson", cache)
    rig = load_cameras(calibration)
    grid = np.array([[i, j] for j in range(7) for i in range(4)], dtype=np.float64)
    readings = {"as written": 1.0, "÷ 64 (Pose2Sim)": 64.0, "none": np.inf}
    lines = ["| distortion | " + " | ".join(CAMERAS) + " |", "|---|" + "---|" * len(CAMERAS)]
    with zipfile.ZipFile(wheel) as archive:
        images = {
            camera: [
                cv2.imdecode(np.frombuffer(archive.read(name), np.uint8), cv2.IMREAD_GRAYSCALE)
                for name in sorted(archive.namelist())
                if f"intrinsics/int_{camera}_img/" in name and name.endswith(".jpg")
            ]
            for camera in CAMERAS
        }
    corners = {camera: [] for camera in CAMERAS}
    for camera, found in images.items():
        for image in found:
            ok, points = cv2.findChessboardCorners(image, (4, 7))
            if ok:
                criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
                corners[camera].append(cv2.cornerSubPix(image, points, (5, 5), (-1, -1), criteria).reshape(-1, 2))
    for label, divide in readings.items():
        cells = []
        for name in CAMERAS:
            base = rig.camera(name)
            camera = Camera.create(
                name, base.image_size, base.intrinsics, base.rotation, base.translation, tuple(base.distortion / divide)
            )
            k = camera.intrinsics
            residuals = []
            for points in corners[name]:
                ideal = camera.undistort(points) * [k[0, 0], k[1, 1]] + [k[0, 2], k[1, 2]]
                homography, _ = cv2.findHomography(grid, ideal, 0)
                fitted = cv2.perspectiveTransform(grid[None], homography)[0]
                residuals.append(np.sqrt(((fitted - ideal) ** 2).sum(axis=1).mean()))
            cells.append(f"{np.mean(residuals):.3f} ({len(residuals)} images)")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def _stats(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(as labelled, after the legs' best swap) errors of the evaluated keypoints, flattened."""
    direct, best = values[..., 0], values[..., 1]
    valid = np.isfinite(direct)
    return direct[valid], best[valid]


def _on_someone_else(trials: Sequence[TrialData], model: str, columns: Sequence[int]) -> float:
    """% of the model's keypoints (of ``columns``) nearer another person's same joint (full-frame YOLO)
    than the pooled reference's joint of the subject, and within 10 % of the box height of it."""
    near, total = 0, 0
    for trial in trials:
        for view, track in enumerate(trial.tracks):
            xy = trial.keypoints[model][view].xy[:, columns]
            target = reference(trial, view, list(MODELS), Triangulator())[:, columns]
            others = trial.others[view][:, :, columns]  # (T, P, J, 2)
            height = (track.boxes[:, 3] - track.boxes[:, 1])[:, None]
            to_subject = np.linalg.norm(xy - target, axis=-1)
            with np.errstate(invalid="ignore"):
                to_other = np.nanmin(np.linalg.norm(xy[:, None] - others, axis=-1), axis=1, initial=np.inf)
            given = np.isfinite(xy).all(axis=-1) & np.isfinite(to_subject)
            near += int((given & (to_other < to_subject) & (to_other < 0.1 * height)).sum())
            total += int(given.sum())
    return 100.0 * near / max(total, 1)


def _outside_box(trials: Sequence[TrialData], model: str, columns: Sequence[int], margin: float = 0.1) -> float:
    """% of the model's keypoints (of ``columns``) outside the subject's box grown by ``margin`` of its
    height on each side: on something else (e.g. another person), whatever the reference says."""
    outside, total = 0, 0
    for trial in trials:
        for view, track in enumerate(trial.tracks):
            xy = trial.keypoints[model][view].xy[:, columns]
            box = track.boxes[:, None, :]
            pad = margin * (box[..., 3] - box[..., 1])
            given = np.isfinite(xy).all(axis=-1) & np.isfinite(box).all(axis=-1)
            x, y = xy[..., 0], xy[..., 1]
            with np.errstate(invalid="ignore"):
                out = (
                    (x < box[..., 0] - pad)
                    | (x > box[..., 2] + pad)
                    | (y < box[..., 1] - pad)
                    | (y > box[..., 3] + pad)
                )
            outside += int((out & given).sum())
            total += int(given.sum())
    return 100.0 * outside / max(total, 1)


def table(trials: Sequence[TrialData], triangulator: Triangulator) -> list[str]:
    """One row per model and joint group: the pooled reference's median, p90, gross share (as labelled
    and after the legs' best swap), the own reference's median, p90, gross share, and the share of
    (view, frame with a box, joint) evaluated (a keypoint given and a reference triangulated)."""
    layout = get_layout("coco17")
    pooled = [errors_percent(trial, True, triangulator) for trial in trials]
    own = [errors_percent(trial, False, triangulator) for trial in trials]
    boxes = sum(int(track.found.sum()) for trial in trials for track in trial.tracks)
    lines = [
        "| model | joints | pooled median % | p90 % | gross > 10 % | gross, legs best-swapped | "
        "own-ref median % | p90 % | gross | outside the box | on another person | evaluated |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for model in MODELS:
        both = np.concatenate([errors[model] for errors in pooled], axis=1)
        alone = np.concatenate([errors[model] for errors in own], axis=1)
        for group, names in GROUPS.items():
            columns = [layout.index(n) for n in names]
            d, b = _stats(both[:, :, columns])
            o, _ = _stats(alone[:, :, columns])
            outside = _outside_box(trials, model, columns)
            elsewhere = _on_someone_else(trials, model, columns)
            lines.append(
                f"| {model} | {group} | {np.median(d):.1f} | {np.percentile(d, 90):.1f} | "
                f"{100 * np.mean(d > GROSS_PERCENT):.1f} % | {100 * np.mean(b > GROSS_PERCENT):.1f} % | "
                f"{np.median(o):.1f} | {np.percentile(o, 90):.1f} | {100 * np.mean(o > GROSS_PERCENT):.1f} % | "
                f"{outside:.1f} % | {elsewhere:.1f} % | {100 * d.size / (boxes * len(columns)):.0f} % |"
            )
    return lines


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--wheel", type=Path, default=None)
    parser.add_argument("--trials", nargs="+", default=["Demo_SinglePerson", "Demo_Batch/Trial_2"])
    parser.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "hipkin" / "benchmarks" / "pose2sim")
    parser.add_argument(
        "--param", action="append", default=[], help="MODEL:KEY=VALUE, e.g. blazepose-heavy:refine=0 (none: None)"
    )
    parser.add_argument("--refresh", action="store_true", help="recompute the 2D keypoints (after a model change)")
    args = parser.parse_args(argv)
    set_params(args.param)

    import torch

    torch.set_num_threads(1)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    print(machine_line())
    print("models: " + "; ".join(f"{m} = {stage} {params}" for m, (stage, params) in MODELS.items()))
    print("data: Pose2Sim 0.10.49 demo (BSD-3-Clause), 4 synchronised portrait cameras, Qualisys calibration")
    print("stages: detector yolov8 (yolo11n-pose) → tracker iou (select=moving) → 2D model; 1 thread")
    print("Demo_SinglePerson: the subject alone; Demo_Batch/Trial_2: a second person beside/behind the subject\n")
    wheel = wheel_path(args.wheel, args.cache)
    triangulator = Triangulator()
    timings: dict[str, float] = {}
    trials = [load_trial(wheel, trial, args.cache, timings, args.refresh) for trial in args.trials]
    frames = sum(len(t.tracks[0]) * len(t.cameras) for t in trials)

    for trial in trials:
        found = sum(int(track.found.sum()) for track in trial.tracks)
        print(f"{trial.name}: {len(trial.tracks[0])} frames × {len(trial.cameras)} views, subject box in {found}")
    print("\n### Distortion check: the demo's checkerboard images undistorted, RMS px about a plane\n")
    print("\n".join(checkerboard_check(wheel, args.cache)))
    print("\n### Calibration check: leave-one-view-out reprojection, median px (body joints, all models)")
    print("(the floor every model shares: calibration, synchronisation and the models' common biases)\n")
    print("\n".join(calibration_check(trials, triangulator)))
    sets = [[trial] for trial in trials] + ([trials] if len(trials) > 1 else [])
    for chosen in sets:
        names = " + ".join(trial.name for trial in chosen)
        print(f"\n### {names}: a model's keypoint in one view against the joint triangulated from the other")
        print("three views (pooled: all models' keypoints; own-ref: the model's), % of the subject's box height\n")
        print("\n".join(table(chosen, triangulator)))

    for model, versions in COMPUTED_WITH.items():
        print(f"{model} keypoints computed with {'; '.join(sorted(versions))}")
    print("\n2D model time (all views, all trials, first run; 1 thread):")
    for model, seconds in timings.items():
        print(f"  {model:20s} {seconds:7.1f} s  {1000 * seconds / frames:6.1f} ms/frame")


if __name__ == "__main__":
    main()
