"""``hipkin label VIDEO``: joint-angle labels from a video, on the core labelling driver.

Stages by name (``--detector``, ``--tracker``, ``--pose2d``, ``--lifter``, ``--pose3d``, ``--angles``,
``--filter``; ``none`` drops an optional one), ``--set STAGE.KEY=VALUE`` (JSON values), a TOML
:class:`~hipkin_core.labelling.LabellingConfig` (``--config``) or a preset (``--preset default|paper``).
Everything is checked before a frame is decoded: the output folder (refused if it holds files, unless
``--force``), the video, the names and kinds of the stages, the weights they need. When the paper
chain's weights are absent the command says which and stops, unless ``--allow-random-weights``: then
ViTPose runs with random weights and stages without a random mode run the offline weights instead,
each substitution printed and recorded, and the provenance marks the labels as meaningless.

Outputs in ``--out DIR``: ``labels.csv``, ``labels.mot``, ``provenance.json``, ``overlay.mp4``
(``--no-overlay`` skips it), ``angles.png`` (skipped, with a note, without matplotlib), and
``.cache/`` — the per-frame detections and 2D keypoints (:mod:`hipkin_core.label_cache`). While a run
works, the cache lives beside the output (``.DIR.cache``), so a run that is interrupted resumes from
it when started again with the same video, stages and ``--out``. See docs/label.md.

The labels keep one row per video frame, at each frame's own time stamp. A video with dropped frames
or a variable frame rate is labelled all the same: the filter runs on the nominal uniform grid (a
skipped whole frame is a gap, an uneven step interpolated; :mod:`hipkin_core.frame_grid`), with a
warning. Every warning is printed and kept in ``provenance.json`` (``warnings``). ``--start``/``--stop``
and ``--imu``/``--offset`` are checked against the video's duration before any model is built.
"""

from __future__ import annotations

import csv
import difflib
import json
import math
import os
import shutil
import time
import warnings
from pathlib import Path
from typing import Annotated, Any, Optional

import numpy as np
import typer
from pydantic import ValidationError as PydanticValidationError
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from hipkin_core.errors import HipkinError, ValidationError, pydantic_message
from hipkin_core.executor import check_executor_options
from hipkin_core.executor_options import AddressOpt, ExecutorOpt
from hipkin_core.labelling import (
    ROLES,
    ChainStage,
    LabellingChain,
    LabellingConfig,
    StageChoice,
)
from hipkin_core.outputs import check_output_folder, output_folder, reporting_os_errors
from hipkin_core.stages import StageKind
from hipkin_core.weights import MissingWeightsError

console = Console()

#: Roles a chain can go without; ``--lifter none`` etc.
OPTIONAL_ROLES = ("pose2d", "lifter", "pose3d", "filter")

#: The library's offline default, chosen by measurement (docs/label.md): the shipped YOLO11n-pose
#: weights detect; BlazePose GHUM heavy estimates 2D keypoints (its fallback YOLO11n-pose); sagittal-2d
#: angles on a side view (the sim lifter + paper-3d gave knee peaks of about 15 deg there, not
#: walking-like); the 2D model's leg swaps undone by continuity; Savitzky-Golay of order 4 over the
#: longest window that keeps a -3 dB cutoff of 6 Hz at the video's rate (9 samples at 30 fps, 17 at
#: 60), the usual cutoff for gait kinematics (the butterworth stage's default too), where the filter's
#: own default 0.2 s (7 samples at 30 fps, -3 dB at about 8.4 Hz) hardly smooths.
DEFAULT_PRESET: dict[str, Any] = {
    "detector": {"name": "yolov8", "params": {"weights": "yolo11n-pose"}},
    "tracker": {"name": "iou", "params": {"select": "moving"}},
    #: BlazePose GHUM heavy (LiteRT; weights from the npm package @mediapipe/pose, `make install`); where
    #: it cannot run, yolo-pose with YOLO11n-pose, each crop also mirrored (flip_test) — said and recorded.
    "pose2d": {
        "name": "blazepose-heavy",
        "params": {},
        "fallback": {"name": "yolo-pose", "params": {"weights": "yolo11n-pose", "flip_test": True}},
    },
    "angles": "sagittal-2d",
    "filter": {"name": "savgol", "params": {"target_cutoff_hz": 6.0}},
    "batch_size": 8,
    "leg_identity": "continuity",
}
#: The paper's chain: YOLOv8 → ViTPose-B → VideoPose3D (COCO input) → paper-3d → Savitzky-Golay over
#: 50 frames, order 4. The savgol plugin rounds an even window up to the next odd one with a warning
#: (an even window would shift the output by half a sample), so 51 frames run.
PAPER_PRESET: dict[str, Any] = {
    "detector": {"name": "yolov8", "params": {"weights": "yolov8n"}},
    "tracker": {"name": "iou", "params": {"select": "moving"}},
    "pose2d": {"name": "vitpose-base", "params": {}},
    "lifter": {"name": "videopose3d", "params": {"weights": "videopose3d-h36m-detectron-coco"}},
    "angles": "paper-3d",
    "filter": {"name": "savgol", "params": {"window": 50, "polyorder": 4}},
    "batch_size": 8,
    "leg_identity": "model",  # the paper has no leg-identity step; --leg-identity continuity adds it
    "far_leg": {"enabled": False},  # nor a hidden-leg fill; --far-leg on adds it
}
PRESETS = {"default": DEFAULT_PRESET, "paper": PAPER_PRESET}

#: With --allow-random-weights, what runs in place of weights that are absent (by the weights option
#: of the stage): ViTPose has a random mode; YOLO and VideoPose3D do not, so the offline weights run.
_STAND_INS = {"detector": "yolo11n-pose", "pose2d": "random", "lifter": "videopose3d-sim"}
#: Weights that run, but whose labels of real video are not to be trusted: a run on them in place of the
#: weights asked for (a stand-in, or a stage's own fallback when its default is absent) is marked
#: meaningless, with this reason (docs/label.md).
WEAK_WEIGHTS = {
    "videopose3d-sim": "the lifter trained on simulated walkers only; it flattens real knees (knee peaks of "
    "3–16 deg on the sample clip, not walking-like)",
}


VideoArg = Annotated[
    list[Path],
    typer.Argument(
        metavar="VIDEO...",
        help="The video to label (MP4, MOV, AVI, ...), or a folder or a quoted glob of videos: each labelled into "
        "OUT/<name>/, finished ones skipped on a rerun (docs/cluster.md). Several videos with --calibration: "
        "synchronised views of one walk, triangulated (docs/triangulation.md).",
    ),
]
StageOpt = Annotated[Optional[str], typer.Option(help="Stage by registry name (replaces the preset's).")]


def register(app: typer.Typer) -> None:
    app.command("label")(label)


@reporting_os_errors
def label(
    videos: VideoArg,
    out: Annotated[Path, typer.Option(help="Folder for the labels (new, or empty; see --force).")],
    preset: Annotated[str, typer.Option(help="Chain to start from: default (offline) or paper.")] = "default",
    config: Annotated[Optional[Path], typer.Option(help="A TOML LabellingConfig (instead of --preset).")] = None,
    detector: StageOpt = None,
    tracker: StageOpt = None,
    pose2d: StageOpt = None,
    lifter: StageOpt = None,
    pose3d: StageOpt = None,
    angles: StageOpt = None,
    filter: StageOpt = None,  # noqa: A002 - the option is --filter
    set_: Annotated[
        Optional[list[str]], typer.Option("--set", help="Stage parameter STAGE.KEY=VALUE (JSON values).")
    ] = None,
    stride: Annotated[int, typer.Option(help="Label every n-th frame.")] = 1,
    start: Annotated[float, typer.Option(help="First second of the video to label.")] = 0.0,
    stop: Annotated[Optional[float], typer.Option(help="Second of the video to stop at (default: the end).")] = None,
    leg_identity: Annotated[
        Optional[str],
        typer.Option(
            "--leg-identity",
            help="continuity: undo the 2D model's left/right leg swaps by temporal continuity (the default "
            "preset's); model: keep its labels (the paper preset's).",
        ),
    ] = None,
    far_leg: Annotated[
        Optional[str],
        typer.Option(
            "--far-leg",
            help="on: re-estimate the knee a side view hides at each crossing of the legs from a gait prior (the "
            "default preset's; docs/label.md); off: keep the angles as extracted (the paper preset's).",
        ),
    ] = None,
    allow_random_weights: Annotated[
        bool,
        typer.Option(
            "--allow-random-weights",
            help="Run stages whose weights are absent with random (ViTPose) or offline stand-in weights; the "
            "labels are marked meaningless.",
        ),
    ] = False,
    overlay: Annotated[bool, typer.Option("--overlay/--no-overlay", help="Write overlay.mp4.")] = True,
    cache: Annotated[bool, typer.Option("--cache/--no-cache", help="Keep and reuse the per-frame cache.")] = True,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing --out folder.")] = False,
    imu: Annotated[
        Optional[Path],
        typer.Option(
            help="An IMU session (.csv, .json or stem) recorded with the video: also write OUT/training/, a "
            "dataset of that session with the vision labels on its clock, for hipkin adapt."
        ),
    ] = None,
    offset: Annotated[
        Optional[float],
        typer.Option(
            help="Seconds added to the video's times to reach the IMU session's clock (default, with --imu: "
            "estimated from the data as hipkin sync does, refused when not confident)."
        ),
    ] = None,
    executor: ExecutorOpt = "local",
    address: AddressOpt = None,
    calibration: Annotated[
        Optional[Path],
        typer.Option(
            help="A camera calibration TOML (Pose2Sim's format) with one camera per VIDEO: the videos are "
            "synchronised views, triangulated instead of lifted (docs/triangulation.md)."
        ),
    ] = None,
    cameras: Annotated[
        Optional[str],
        typer.Option(help="With --calibration: the camera of each VIDEO, comma-separated (default: file order)."),
    ] = None,
    video_offsets: Annotated[
        Optional[str],
        typer.Option(
            "--video-offsets",
            help="With --calibration: each VIDEO's clock on the first one's, comma-separated seconds (first 0).",
        ),
    ] = None,
) -> None:
    """Label VIDEO: detector → tracker → 2D pose (→ lifter | monocular 3D) → angles → filter."""
    from hipkin_core.label_batch import is_batch
    from hipkin_core.video import VideoFile

    check_executor_options(executor, address)
    if calibration is not None or len(videos) > 1 or cameras is not None or video_offsets is not None:
        if imu is not None or offset is not None:
            raise ValidationError("--imu/--offset: not yet with several videos; label, then hipkin sync")
        named = dict(zip(ROLES, (detector, tracker, pose2d, lifter, pose3d, angles, filter)))
        chosen = build_config(preset, config, named, set_ or [], leg_identity=leg_identity, far_leg=far_leg)
        label_views(
            videos, out, chosen, calibration, cameras, video_offsets, angles_given=angles is not None,
            preset=None if config else preset, config=config, stride=stride, start=start, stop=stop,
            allow_random_weights=allow_random_weights, force=force, far_leg_given=far_leg == "on",
        )  # fmt: skip
        return
    video = videos[0]
    if is_batch(video):
        if imu is not None or offset is not None:
            raise ValidationError("--imu/--offset: one IMU session goes with one video; label a folder without them")
        named = dict(zip(ROLES, (detector, tracker, pose2d, lifter, pose3d, angles, filter)))
        chosen = build_config(preset, config, named, set_ or [], leg_identity=leg_identity, far_leg=far_leg)
        if stride < 1:
            raise ValidationError(f"--stride: expected an integer >= 1, found {stride}")
        check_time_flags(start, stop)
        options = {"stride": stride, "start_s": start, "stop_s": stop, "overlay": overlay, "cache": cache}
        _label_many(video, out, chosen, None if config else preset, config, options, allow_random_weights, force,
                    executor, address)  # fmt: skip
        return
    check_output_folder(out, force=force)
    if offset is not None and imu is None:
        raise ValidationError("--offset: only meaningful with --imu SESSION (the clock the labels go onto)")
    imu_session = _read_imu(imu) if imu is not None else None  # a bad session is refused before any work
    named = dict(zip(ROLES, (detector, tracker, pose2d, lifter, pose3d, angles, filter)))
    chosen = build_config(preset, config, named, set_ or [], leg_identity=leg_identity, far_leg=far_leg)
    if stride < 1:
        raise ValidationError(f"--stride: expected an integer >= 1, found {stride}")
    check_time_flags(start, stop)
    clip = VideoFile(video, stride=stride, start_s=start, stop_s=stop)
    _check_start(clip, video)
    if imu is not None and imu_session is not None and offset is not None:
        _check_imu_overlap(clip, imu_session, imu, offset)
    with warnings.catch_warnings(record=True) as building:
        warnings.simplefilter("always")
        chain, notes = build_chain(chosen, allow_random_weights=allow_random_weights)
    notes["messages"] += [f"warning: {text}" for text in _unique(building)]
    console.print(f"chain: {chain_line(chain)}; leg identity: {chain.leg_identity.method}", highlight=False)
    _report_video(clip)
    for note in notes["messages"]:
        console.print(f"[yellow]{escape(note)}[/]", highlight=False)
    labels, seconds = label_into(
        out,
        video,
        clip,
        chain,
        notes,
        _unique(building),
        preset=None if config else preset,
        config=config,
        force=force,
        cache=cache,
        overlay=overlay,
        imu=imu,
        imu_session=imu_session,
        offset=offset,
    )
    fps = len(labels.track) / seconds if seconds > 0 else math.inf
    console.print(f"labelled {len(labels.track)} frames in {seconds:.1f} s ({fps:.1f} frames/s); wrote {out}")
    if notes["meaningless"]:
        console.print(
            "[bold yellow]these labels are meaningless (random or stand-in weights; see provenance.json "
            "meaningless_because)[/]"
        )


def label_into(
    out: Path,
    video: Path,
    clip: Any,
    chain: Any,
    notes: dict[str, Any],
    built: list[str],
    *,
    preset: str | None,
    config: Path | None,
    force: bool,
    cache: bool,
    overlay: bool,
    imu: Path | None = None,
    imu_session: Any = None,
    offset: float | None = None,
    bars: bool = True,
) -> tuple[Any, float]:
    """Run ``chain`` on ``clip`` and write every output into ``out`` atomically (a temporary sibling
    renamed when complete, :func:`~hipkin_core.outputs.output_folder`), resuming from the per-frame
    cache beside it; ``built``: the warnings of building the chain. Returns the labels and the seconds
    the chain ran. ``bars=False``: no progress bars (a worker of ``hipkin label DIR``)."""
    working = out.parent / f".{out.name}.cache"
    with output_folder(out, force=force, what="labels folder") as tmp:
        if cache and (out / ".cache").is_dir() and not working.exists():
            os.replace(out / ".cache", working)  # a --force rerun reuses the previous run's cache
        frame_cache = _open_cache(working, clip) if cache else None
        started = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            labels = _run(chain, clip, frame_cache, bars=bars)
        seconds = time.perf_counter() - started
        for warning in _unique(caught):
            console.print(f"[yellow]warning:[/] {escape(warning)}", highlight=False)
        _check_subject(labels, video)
        provenance = {
            **labels.provenance,
            "command": "hipkin label",
            "preset": preset,
            "config": str(config) if config else None,
            "weights": weights_records(chain),
            "meaningful": not notes["meaningless"],
            "substituted": notes["substituted"],
            "warnings": built + _unique(caught),
            "seconds": round(seconds, 3),
        }
        if "cache" in provenance:
            provenance["cache"] = {**provenance["cache"], "folder": ".cache (in the --out folder)"}
        provenance["filter_at_rate"] = _filter_at_rate(chain, labels)
        if notes["meaningless"]:
            provenance["meaningless_because"] = notes["meaningless"]
        if imu is not None:
            provenance["imu"] = write_training(
                tmp, labels, imu_session, imu, offset, extractor=chain.stages["angles"].stage
            )
        with _bars(visible=bars) as shown:
            task = shown.add_task("overlay", total=len(labels.track), visible=overlay)
            write_outputs(
                tmp,
                clip,
                labels,
                provenance,
                overlay=overlay,
                extractor=chain.stages["angles"].stage,
                progress=lambda done, total: shown.update(task, completed=done, total=total),
            )
        if frame_cache is not None:
            os.replace(working, tmp / ".cache")
    if not cache:
        shutil.rmtree(working, ignore_errors=True)
    return labels, seconds


def _label_many(
    target: Path,
    out: Path,
    chosen: LabellingConfig,
    preset: str | None,
    config: Path | None,
    options: dict[str, Any],
    allow_random_weights: bool,
    force: bool,
    executor: str,
    address: str | None,
) -> None:
    """``hipkin label DIR_OR_GLOB`` (:mod:`hipkin_core.label_batch`): the chain checked here once, each
    video a task; exit status 1 when any video failed."""
    from hipkin_core.executor import executor_from_options, resources_of
    from hipkin_core.label_batch import VideoJob, find_videos, run_batch

    find_videos(target)  # none found, or clashing names: refused before the chain is built
    with warnings.catch_warnings(record=True) as building:
        warnings.simplefilter("always")
        chain, notes = build_chain(chosen, allow_random_weights=allow_random_weights)
    console.print(f"chain: {chain_line(chain)}; leg identity: {chain.leg_identity.method}", highlight=False)
    for note in notes["messages"] + [f"warning: {text}" for text in _unique(building)]:
        console.print(f"[yellow]{escape(note)}[/]", highlight=False)
    resources = resources_of(*(entry.stage for entry in chain.stages.values()))
    del chain  # each task builds its own
    template = VideoJob(
        target, out, chosen, preset, config, allow_random_weights=allow_random_weights, force=force, **options
    )
    with executor_from_options(executor, address, console) as runner:
        outcomes = run_batch(target, out, template, label_one, executor=runner, console=console, resources=resources)
    if any(outcome.status == "failed" for outcome in outcomes):
        raise typer.Exit(1)


def label_one(job: Any) -> Any:
    """One video of ``hipkin label DIR`` (a :class:`~hipkin_core.label_batch.VideoJob`) into ``job.out``:
    runs in a worker, builds its own chain, returns a :class:`~hipkin_core.label_batch.VideoOutcome`."""
    from hipkin_core.label_batch import VideoOutcome, is_finished
    from hipkin_core.video import VideoFile

    if is_finished(job.out) and not job.force:  # finished by another run meanwhile
        return VideoOutcome(job.video, "skipped")
    clip = VideoFile(job.video, stride=job.stride, start_s=job.start_s, stop_s=job.stop_s)
    with warnings.catch_warnings(record=True) as building:
        warnings.simplefilter("always")
        chain, notes = build_chain(job.config, allow_random_weights=job.allow_random_weights)
    labels, seconds = label_into(
        job.out,
        job.video,
        clip,
        chain,
        notes,
        _unique(building),
        preset=job.preset,
        config=job.config_file,
        force=job.force,
        cache=job.cache,
        overlay=job.overlay,
        bars=False,
    )
    return VideoOutcome(job.video, "labelled", len(labels.track), seconds, not notes["meaningless"])


# ------------------------------------------------------------------------------------ training data
def _read_imu(path: Path) -> Any:
    from hipkin_core.sessions import read_session

    return read_session(path)


def write_training(
    folder: Path, labels: Any, imu_session: Any, imu_path: Path, offset_s: float | None, *, extractor: Any = None
) -> dict[str, Any]:
    """``folder/training/``: a dataset of ``imu_session`` whose labels are the vision angles on its clock
    (low-confidence samples masked; :func:`hipkin_core.label_sessions.labels_to_session`), the offset
    given or estimated (:func:`hipkin_core.sync.sync_labels`). Returns what the provenance records."""
    from hipkin_core.label_sessions import labels_to_session
    from hipkin_core.sessions import write_dataset

    record: dict[str, Any] = {"session": str(imu_path), "folder": "training"}
    if offset_s is None:
        from hipkin_core.sync import sync_labels

        try:
            result = sync_labels(labels, imu_session)
        except ValidationError as error:
            hint = "" if "--offset" in str(error) else "; give --offset SECONDS instead (docs/sync.md)"
            raise ValidationError(f"--imu {imu_path}: {error}{hint}") from None
        offset_s = result.offset_s
        record["offset_source"] = "estimated (hipkin sync)"
        record["sync"] = result.as_dict()
        console.print(f"offset video → IMU clock: {offset_s:+.3f} s (estimated; see docs/sync.md)", highlight=False)
    else:
        record["offset_source"] = "given (--offset)"
    record["offset_s"] = float(offset_s)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        session = labels_to_session(
            labels, imu_session, offset_s=offset_s, extractor=extractor, provenance={"labels": "hipkin label"}
        )
    record["warnings"] = _unique(caught)
    for warning in record["warnings"]:
        console.print(f"[yellow]warning:[/] {escape(warning)}", highlight=False)
    write_dataset([session], folder / "training")
    labelled = 0 if session.labels is None else int(np.isfinite(session.labels.values).any(axis=1).sum())
    record["labelled_samples"] = labelled
    console.print(f"training session: {labelled} of {len(session)} IMU samples labelled → training/", highlight=False)
    return record


# ---------------------------------------------------------------------------------------------- config
def build_config(
    preset: str,
    config: Path | None,
    named: dict[str, str | None],
    sets: list[str],
    *,
    leg_identity: str | None = None,
    far_leg: str | None = None,
) -> LabellingConfig:
    """The chain's config: a preset or a TOML file, then stage names, ``--set`` parameters,
    ``--leg-identity`` and ``--far-leg``."""
    origins: dict[tuple[str, str], str] = {}  # (role, parameter) → where the user gave it
    if config is not None:
        base = LabellingConfig.from_toml(config).model_dump()
        for role in ROLES:
            given = (base.get(role) or {}).get("params", {})
            origins.update({(role, key): f"{config} [{role}].params" for key in given})
    elif preset in PRESETS:
        base = LabellingConfig.model_validate(PRESETS[preset]).model_dump()
    else:
        raise ValidationError(f"--preset {preset!r}: unknown; expected one of {', '.join(PRESETS)}")
    for role, name in named.items():
        if name is None:
            continue
        origins = {where: origin for where, origin in origins.items() if where[0] != role}
        if name.lower() == "none":
            if role not in OPTIONAL_ROLES:
                raise ValidationError(f"--{role} none: a chain needs a {role} stage")
            base[role] = None
        else:
            base[role] = {"name": name, "params": {}}
    set_by_user: set[tuple[str, str]] = set()
    for item in sets:
        role, key, value = _parse_set(item)
        if base.get(role) is None:
            raise ValidationError(f"--set {item}: the chain has no {role} stage")
        replaced = _alternatives(role, base[role]["name"], key) - {k for r, k in set_by_user if r == role}
        params = {k: v for k, v in base[role]["params"].items() if k not in replaced}
        base[role] = {**base[role], "params": {**params, key: value}}
        origins = {where: origin for where, origin in origins.items() if where[0] != role or where[1] not in replaced}
        origins[(role, key)] = f"--set {item}"
        set_by_user.add((role, key))
    _check_param_names(base, origins)
    if base.get("filter") is None:
        base["filter"] = False
    if leg_identity is not None:
        if leg_identity not in ("continuity", "model"):
            raise ValidationError(f"--leg-identity {leg_identity!r}: expected continuity or model")
        base["leg_identity"] = leg_identity
    if far_leg is not None:
        if far_leg not in ("on", "off"):
            raise ValidationError(f"--far-leg {far_leg!r}: expected on or off")
        base["far_leg"] = {**base.get("far_leg", {}), "enabled": far_leg == "on"}
    try:
        return LabellingConfig.model_validate(base)
    except PydanticValidationError as error:
        raise ValidationError(pydantic_message("the labelling chain", error)) from None


def _alternatives(role: str, name: str, key: str) -> set[str]:
    """The parameters of the stage that say what ``key`` says another way
    (:attr:`~hipkin_core.stages.Stage.exclusive_params`): a ``--set`` of ``key`` replaces them."""
    from hipkin_core.errors import PluginLoadError
    from hipkin_core.plugins import get_registry

    try:
        factory = _spec(get_registry(), StageKind(role), role, name).load_factory()
    except (PluginLoadError, ValidationError):
        return set()  # an unknown stage or one that cannot load is reported when the chain is built
    groups = getattr(factory, "exclusive_params", ())
    return {other for group in groups if key in group for other in group if other != key}


def _check_param_names(base: dict[str, Any], origins: dict[tuple[str, str], str]) -> None:
    """Each parameter the user gave (a config file's ``[role].params``, ``--set``) is one its stage takes,
    or an error naming where it was given, what the stage takes and the closest name."""
    from hipkin_core.errors import PluginLoadError
    from hipkin_core.plugins import get_registry

    registry = get_registry()
    for (role, key), origin in origins.items():
        choice = base.get(role)
        if not choice:
            continue
        spec = _spec(registry, StageKind(role), role, choice["name"])
        try:
            taken = _accepted_params(spec.load_factory())
        except PluginLoadError:
            continue  # reported, with what to install, when the chain is built
        if taken is not None and key not in taken:
            raise ValidationError(_unknown_param(origin, role, choice["name"], key, taken))


def _accepted_params(factory: Any) -> tuple[str, ...] | None:
    """The keywords a stage's factory takes (:meth:`~hipkin_core.stages.Stage.accepted_params`); None if unknown."""
    names = getattr(factory, "accepted_params", None) or getattr(factory, "param_names", None)
    return tuple(names()) if callable(names) else None


def _unknown_param(origin: str, role: str, name: str, key: str, taken: tuple[str, ...]) -> str:
    close = difflib.get_close_matches(key, taken, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    takes = f"it takes {', '.join(taken)}" if taken else "it takes no parameters"
    return f"{origin}: the {role} {name!r} takes no parameter {key!r}{hint}; {takes}"


def _parse_set(item: str) -> tuple[str, str, Any]:
    target, sep, raw = item.partition("=")
    role, dot, key = target.partition(".")
    if not sep or not dot or not key:
        raise ValidationError(f"--set {item!r}: expected STAGE.KEY=VALUE, e.g. filter.window_s=0.3")
    if role not in ROLES:
        raise ValidationError(f"--set {item!r}: unknown stage {role!r}; expected one of {', '.join(ROLES)}")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return role, key, value


def build_chain(config: LabellingConfig, *, allow_random_weights: bool, registry: Any = None) -> tuple[Any, dict]:
    """The chain of ``config``, each stage by name; stages whose weights are absent are refused, or with
    ``allow_random_weights`` built with stand-in weights (recorded in the returned notes)."""
    stages, notes = build_stage_entries(config, ROLES, allow_random_weights=allow_random_weights, registry=registry)
    chain = LabellingChain(
        batch_size=config.batch_size, leg_identity=config.leg_identity, far_leg=config.far_leg, **stages
    )
    return chain, notes


def build_stage_entries(
    config: LabellingConfig, roles: tuple[str, ...], *, allow_random_weights: bool, registry: Any = None
) -> tuple[dict[str, ChainStage], dict[str, Any]]:
    """The stages of ``config`` for ``roles``, each by name (see :func:`build_chain`), and the notes."""
    from hipkin_core.plugins import get_registry

    registry = registry or get_registry()
    notes: dict[str, Any] = {"messages": [], "substituted": [], "meaningless": []}
    missing: list[str] = []
    stages: dict[str, ChainStage] = {}
    for role in roles:
        choice: StageChoice | None = getattr(config, role)
        if choice is None:
            continue
        spec = _spec(registry, StageKind(role), role, choice.name)
        try:
            if choice.fallback is not None:
                spec, choice, stage = _create_or_fall_back(registry, role, spec, choice, notes)
            else:
                stage = spec.create(**choice.params)
        except TypeError as error:  # a parameter the stage does not take
            taken = _accepted_params(spec.load_factory())
            unknown = sorted(set(choice.params) - set(taken)) if taken is not None else []
            if taken is not None and unknown:
                origin = f"--{role} {choice.name}"
                raise ValidationError(_unknown_param(origin, role, choice.name, unknown[0], taken)) from None
            raise ValidationError(f"--{role} {choice.name} (parameters {choice.params}): {error}") from None
        except MissingWeightsError as error:
            stand_in = _STAND_INS.get(role)
            if not allow_random_weights or stand_in is None:
                missing.append(f"{role} {choice.name}: {error}")
                continue
            stage = spec.create(**{**choice.params, "weights": stand_in})
            wanted = choice.params.get("weights", "its default weights")
            notes["substituted"].append({"role": role, "stage": choice.name, "wanted": wanted, "ran": stand_in})
            notes["messages"].append(f"{role} {choice.name}: {wanted} absent; ran with {stand_in} weights instead")
            if stand_in == "random":
                notes["meaningless"].append(f"{role} {choice.name} ran with random weights, not {wanted}")
            elif stand_in in WEAK_WEIGHTS:
                reason = WEAK_WEIGHTS[stand_in]
                notes["meaningless"].append(f"{role} {choice.name} ran with {stand_in}, not {wanted}: {reason}")
        else:
            _note_weak_default(role, choice, stage, notes)
        stages[role] = ChainStage(role, stage, spec.name, spec.plugin, spec.distribution, spec.version)
    if missing:
        raise HipkinError(  # not MissingWeightsError: an OSError would lose this message in reporting_os_errors
            "the chain's weights are not on this machine — "
            + " | ".join(missing)
            + " — get them, or pass --allow-random-weights to run stand-ins (labels marked meaningless), or use "
            "--preset default (offline)"
        )
    return stages, notes


def _create_or_fall_back(
    registry: Any, role: str, spec: Any, choice: StageChoice, notes: dict[str, Any]
) -> tuple[Any, StageChoice, Any]:
    """``choice``'s stage, or its ``fallback``'s where it cannot be built here (its weights are not on this
    machine, or a module it needs is not installed): printed, and recorded in ``substituted``."""
    from hipkin_core.errors import PluginLoadError

    assert choice.fallback is not None
    try:
        return spec, choice, spec.create(**choice.params)
    except (MissingWeightsError, PluginLoadError) as error:
        fallback = choice.fallback
        notes["substituted"].append(
            {"role": role, "stage": choice.name, "wanted": choice.name, "ran": fallback.name, "reason": str(error)}
        )
        notes["messages"].append(
            f"{role} {choice.name} is not available here ({error}); ran its fallback {fallback.name}"
        )
        fallback_spec = _spec(registry, StageKind(role), role, fallback.name)
        return fallback_spec, fallback, fallback_spec.create(**fallback.params)


def _note_weak_default(role: str, choice: StageChoice, stage: Any, notes: dict[str, Any]) -> None:
    """A stage that fell back by itself to weights in :data:`WEAK_WEIGHTS` (its default checkpoint absent,
    e.g. ``videopose3d`` without the official file picks ``videopose3d-sim``): noted, warned and the labels
    marked meaningless, as a stand-in would be. Weights asked for by name are the user's choice."""
    ran = stage.get_params().get("weights")
    if choice.params.get("weights") is not None or str(ran) not in WEAK_WEIGHTS:
        return
    wanted = "its default weights (the official checkpoint, not in the weights cache)"
    notes["substituted"].append({"role": role, "stage": choice.name, "wanted": wanted, "ran": str(ran)})
    notes["messages"].append(
        f"warning: {role} {choice.name}: {wanted} absent; ran with {ran} instead — {WEAK_WEIGHTS[str(ran)]}; "
        "the labels are marked meaningless"
    )
    notes["meaningless"].append(f"{role} {choice.name} ran with {ran}: {WEAK_WEIGHTS[str(ran)]}")


def chain_line(chain: Any) -> str:
    """The chain's stages in order, each with the weights it runs (``pose2d:yolo-pose (weights yolo11n-pose)``)."""
    parts = []
    for role in ROLES:
        entry = chain.stages.get(role)
        if entry is None:
            continue
        weights = entry.stage.get_params().get("weights")
        shown = ""
        if weights is not None:
            text = str(weights)
            shown = f" (weights {Path(text).name if ('/' in text or os.sep in text) else text})"
        parts.append(f"{role}:{entry.name or type(entry.stage).__name__}{shown}")
    return " → ".join(parts)


def label_views(
    videos: list[Path],
    out: Path,
    chosen: LabellingConfig,
    calibration: Path | None,
    cameras: str | None,
    video_offsets: str | None,
    *,
    angles_given: bool,
    preset: str | None,
    config: Path | None,
    stride: int,
    start: float,
    stop: float | None,
    allow_random_weights: bool,
    force: bool,
    far_leg_given: bool = False,
) -> None:
    """``hipkin label V1 V2 ... --calibration CAMS.toml``: the multi-view chain
    (:class:`~hipkin_core.multiview.MultiViewLabellingChain`) into ``out``: labels.csv, labels.mot,
    angles.png and provenance.json on the first video's clock (no overlay, no cache yet). It has no
    hidden-leg fill (that is for one side view): ``--far-leg on`` (``far_leg_given``) is refused, a
    fill enabled by the preset or config is noted as not run."""
    from hipkin_core.camera_calibration import load_cameras
    from hipkin_core.multiview import MULTIVIEW_ROLES, MultiViewLabellingChain
    from hipkin_core.qca_calibration import is_qca
    from hipkin_core.triangulation import Triangulator
    from hipkin_core.video import VideoFile

    if far_leg_given:
        raise ValidationError(
            "--far-leg on: the hidden-leg fill is for one side view and does not run on several VIDEOs "
            "(triangulated, both legs seen); label each video alone for it, or leave --far-leg out"
        )
    if calibration is None:
        raise ValidationError("several VIDEOs: give --calibration CAMS.toml (one camera per video), or label each")
    if len(videos) < 2:
        raise ValidationError(f"--calibration: give two or more VIDEOs, one per camera; found {len(videos)}")
    if stride < 1:
        raise ValidationError(f"--stride: expected an integer >= 1, found {stride}")
    check_time_flags(start, stop)
    names = None if cameras is None else [name.strip() for name in cameras.split(",")]
    try:
        offsets = None if video_offsets is None else [float(value) for value in video_offsets.split(",")]
    except ValueError:
        raise ValidationError(f"--video-offsets {video_offsets!r}: expected comma-separated seconds") from None
    rig = load_cameras(calibration)
    clips = [VideoFile(video, stride=stride, start_s=start, stop_s=stop) for video in videos]
    if is_qca(calibration):  # a Qualisys file's cameras are fitted to the decoded videos' sizes
        sizes = dict(zip(names or rig.names, (clip.image_size for clip in clips)))
        rig = load_cameras(calibration, image_sizes=sizes)
    check_output_folder(out, force=force)
    dropped = [f"{role} {getattr(chosen, role).name}" for role in ("lifter", "pose3d") if getattr(chosen, role)]
    update: dict[str, Any] = {"lifter": None, "pose3d": None}
    if not angles_given and chosen.angles.name == "sagittal-2d":
        update["angles"] = StageChoice(name="sagittal")
        dropped.append("angles sagittal-2d (sagittal on the triangulated 3D keypoints instead)")
    chosen = chosen.model_copy(update=update)
    stages, notes = build_stage_entries(chosen, MULTIVIEW_ROLES, allow_random_weights=allow_random_weights)
    chain = MultiViewLabellingChain(
        batch_size=chosen.batch_size, leg_identity=chosen.leg_identity, triangulator=Triangulator(), **stages
    )
    console.print(f"chain: {chain!r}; cameras: {', '.join(names or rig.names)}", highlight=False)
    skipped = ["far_leg (the hidden-leg fill is for one side view)"] if chosen.far_leg.enabled else []
    for note in [
        *(f"replaced for triangulation: {item}" for item in dropped),
        *(f"not run on several views: {item}" for item in skipped),
        *notes["messages"],
    ]:
        console.print(f"[yellow]{escape(note)}[/]", highlight=False)
    with output_folder(out, force=force, what="labels folder") as tmp:
        started = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught, _bars() as shown:
            warnings.simplefilter("always")
            tasks: dict[str, Any] = {}

            def progress(step: str, done: int, total: int | None) -> None:
                if step not in tasks:
                    tasks[step] = shown.add_task(step, total=total)
                shown.update(tasks[step], completed=done, total=total)

            labels = chain.run(clips, rig, camera_names=names, offsets_s=offsets, progress=progress)
        seconds = time.perf_counter() - started
        for warning in _unique(caught):
            console.print(f"[yellow]warning:[/] {escape(warning)}", highlight=False)
        _check_subject(labels, videos[0])
        provenance = {
            **labels.provenance,
            "command": "hipkin label (multi-view)",
            "preset": preset,
            "config": str(config) if config else None,
            "replaced": dropped,
            "weights": weights_records(chain),
            "meaningful": not notes["meaningless"],
            "substituted": notes["substituted"],
            "warnings": _unique(caught),
            "seconds": round(seconds, 3),
        }
        write_outputs(tmp, clips[0], labels, provenance, overlay=False, extractor=chain.stages["angles"].stage)
    summary = labels.provenance["triangulation"]
    console.print(
        f"labelled {len(labels.track)} frames of {len(videos)} views in {seconds:.1f} s; "
        f"{summary['triangulated']} of {summary['joint_frames']} joint-frames triangulated, median reprojection "
        f"error {summary['median_reprojection_error_px'] or float('nan'):.1f} px; wrote {out}"
    )


def _spec(registry: Any, kind: Any, role: str, name: str) -> Any:
    from hipkin_core.errors import PluginNotFoundError

    try:
        return registry.spec(kind, name)
    except PluginNotFoundError:
        others = [f"a {s.stage.value}" for s in registry.find(name)]
        if others:
            raise ValidationError(f"--{role} {name}: {name!r} is {' and '.join(others)} stage, not a {role}") from None
        known = ", ".join(sorted(s.name for s in registry.list(kind))) or "none installed"
        raise ValidationError(f"--{role} {name}: no {role} stage named {name!r}; installed: {known}") from None


def weights_records(chain: Any) -> list[dict[str, Any]]:
    """Per stage with weights: the name it was given, the file that ran and its SHA-256."""
    from hipkin_core.weights import sha256_file

    out = []
    for role in ROLES:
        entry = chain.stages.get(role)
        if entry is None:
            continue
        params = entry.stage.get_params()
        path = (
            getattr(entry.stage, "weights_file", None)
            or getattr(getattr(entry.stage, "checkpoint", None), "path", None)
            or getattr(entry.stage, "onnx_file", None)
        )
        if "weights" not in params and path is None:
            continue
        given = params.get("weights")
        record: dict[str, Any] = {"role": role, "stage": entry.name, "weights": None if given is None else str(given)}
        if getattr(entry.stage, "random_weights", False) or params.get("weights") == "random":
            record["random"] = True
        if isinstance(path, (str, Path)) and Path(path).is_file():
            record["file"] = str(path)
            record["sha256"] = sha256_file(Path(path))
        out.append(record)
    return out


# ---------------------------------------------------------------------------------------------- running
def _open_cache(folder: Path, clip: Any) -> Any:
    from hipkin_core.label_cache import LabelCache, video_identity

    identity = video_identity(
        clip.path,
        frame_count=clip.frame_count,
        stride=clip.stride,
        start_s=clip.start_s,
        stop_s=clip.stop_s,
        rotation=clip.rotation,
    )
    return LabelCache(folder, identity)


def _bars(*, visible: bool = True) -> Progress:
    columns = (TextColumn("{task.description:<10}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    return Progress(*columns, console=console, transient=not console.is_terminal, disable=not visible)


def _run(chain: Any, clip: Any, frame_cache: Any, *, bars: bool = True) -> Any:
    if not bars:
        return chain.run(clip, cache=frame_cache)
    with _bars() as bars_shown:
        tasks: dict[str, Any] = {}

        def progress(step: str, done: int, total: int | None) -> None:
            if step not in tasks:
                tasks[step] = bars_shown.add_task(step, total=total)
            bars_shown.update(tasks[step], completed=done, total=total)

        return chain.run(clip, progress=progress, cache=frame_cache)


def check_time_flags(start: float, stop: float | None) -> None:
    """``--start``/``--stop`` as seconds of the video: a start >= 0, a stop after it."""
    if not math.isfinite(start) or start < 0:
        raise ValidationError(f"--start {start:g}: expected seconds from the video's beginning, 0 or more")
    if stop is not None and (not math.isfinite(stop) or stop <= start):
        raise ValidationError(f"--stop {stop:g}: expected a second after --start ({start:g})")


def clip_span(clip: Any) -> tuple[float, float] | None:
    """(first, last) second of the video ``clip`` labels, from its container's frame count and rate (None
    when the container does not say how many frames it holds)."""
    rate = float(clip.fps) * int(getattr(clip, "stride", 1))
    count = int(getattr(clip, "frame_count", 0) or 0)
    if count <= 0 or rate <= 0:
        return None
    last = (count - 1) / rate
    if clip.stop_s is not None:
        last = min(last, float(clip.stop_s))
    return float(clip.start_s), last


def _check_start(clip: Any, video: Path) -> None:
    """Refuse a ``--start`` at or past the video's end before any model is built. The container's frame
    count and rate give the duration; a start past it is confirmed by decoding (a variable-rate video's
    rate may not match its clock) before it is refused."""
    rate = float(clip.fps) * int(getattr(clip, "stride", 1))
    count = int(getattr(clip, "frame_count", 0) or 0)
    if not clip.start_s or count <= 0 or clip.start_s < count / rate:
        return
    frames = iter(clip)
    try:
        first = next(frames, None)
    finally:
        close = getattr(frames, "close", None)
        if callable(close):
            close()
    if first is None:
        raise ValidationError(
            f"--start {clip.start_s:g}: {video} lasts {count / rate:.2f} s ({count} frames at {rate:g} fps); "
            "expected a start before its end"
        )


def _check_imu_overlap(clip: Any, session: Any, imu: Path, offset: float) -> None:
    """Refuse ``--offset`` that puts the video's time range wholly outside the IMU session, before labelling."""
    span = clip_span(clip)
    times = np.asarray(session.times, dtype=float)
    if span is None or times.size == 0:
        return
    first, last = span[0] + offset, span[1] + offset
    if last < times[0] or first > times[-1]:
        raise ValidationError(
            f"--offset {offset:+g}: the video's {span[0]:.3f}–{span[1]:.3f} s fall at {first:.3f}–{last:.3f} s on the "
            f"IMU clock, outside the session --imu {imu} ({times[0]:.3f}–{times[-1]:.3f} s); no label would land on "
            "it — check --offset (or leave it out to estimate it from the data)"
        )


def _report_video(clip: Any) -> None:
    if getattr(clip, "rotation", 0):
        console.print(
            f"[yellow]{clip.path}: a rotated phone video; frames turned {clip.rotation} degrees clockwise upright[/]"
        )


def _check_subject(labels: Any, video: Path) -> None:
    found = int(labels.track.found.sum())
    if found == 0:
        raise HipkinError(f"{video}: no person was detected in any of its {len(labels.track)} frames; no labels")
    if not np.isfinite(labels.angles.values).any():
        raise HipkinError(
            f"{video}: the subject was found in {found} frames but no angle could be computed in any frame (the "
            "keypoints the angle extractor needs were missing or below its score threshold); no labels"
        )


def _unique(caught: list[warnings.WarningMessage]) -> list[str]:
    seen: list[str] = []
    for item in caught:
        text = f"{item.category.__name__}: {item.message}"
        if text not in seen:
            seen.append(text)
    return seen


# ---------------------------------------------------------------------------------------------- outputs
def confidences(labels: Any, extractor: Any = None) -> tuple[dict[str, np.ndarray], dict[str, Any] | None]:
    """Per angle column its label confidence in [0, 1] (:mod:`hipkin_core.label_confidence`: keypoint
    scores of the joints it uses, track gaps, the far side of a single view, suspected leg swaps), and
    the confidence summary; none where the chain gave no keypoints to judge."""
    from hipkin_core.label_confidence import video_label_confidence

    if labels.keypoints2d is None and labels.keypoints3d is None:
        return {}, None
    confidence = video_label_confidence(labels, extractor=extractor)
    values = confidence.for_angles(labels.angles)
    columns = {f"{column}_confidence": values[:, i] for i, column in enumerate(labels.angles.columns)}
    return columns, confidence.summary()


def write_outputs(
    folder: Path,
    clip: Any,
    labels: Any,
    provenance: dict[str, Any],
    *,
    overlay: bool,
    extractor: Any = None,
    progress: Any = None,
) -> None:
    """labels.csv, labels.mot, provenance.json, overlay.mp4 and angles.png in ``folder``."""
    from hipkin_core.sessions.opensim import write_mot

    extra, summary = confidences(labels, extractor)
    provenance["confidence"] = summary
    _write_csv(folder / "labels.csv", labels, extra)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        write_mot(labels.angles, folder / "labels.mot", name=Path(clip.source).stem)
    provenance["mot_notes"] = _unique(caught)
    written = ["labels.csv", "labels.mot"]
    if overlay:
        from hipkin_core.overlay import write_overlay

        write_overlay(clip, labels, folder / "overlay.mp4", progress=progress)
        written.append("overlay.mp4")
    try:
        threshold = summary["rule"]["threshold"] if summary else None
        plot_angles(labels, folder / "angles.png", title=Path(clip.source).name, confidence=extra, threshold=threshold)
        written.append("angles.png")
    except HipkinError as error:  # matplotlib absent
        console.print(f"[yellow]angles.png skipped: {escape(str(error))}[/]")
        provenance["plot"] = f"skipped: {error}"
    provenance["files"] = [*written, "provenance.json"]
    (folder / "provenance.json").write_text(json.dumps(provenance, indent=2, default=repr), encoding="utf-8")


def _filter_at_rate(chain: Any, labels: Any) -> dict[str, Any] | None:
    """The chain filter's settings at the labels' rate (:meth:`~hipkin_core.stages.Filter.settings_at`), or
    None without a filter or a rate."""
    entry = chain.stages.get("filter")
    times = np.asarray(labels.angles.times, dtype=float)
    step = float(np.median(np.diff(times))) if times.size >= 2 else 0.0
    if entry is None or not step > 0:
        return None
    rate = 1.0 / step
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # said when the filter ran
        return {"rate_hz": round(rate, 4), **entry.stage.settings_at(rate)}


def _write_csv(path: Path, labels: Any, extra: dict[str, np.ndarray]) -> None:
    track = labels.track
    state = np.where(track.interpolated, "interpolated", np.where(track.found, "detected", "missing"))
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle, lineterminator="\n")  # csv's default is CRLF
        writer.writerow(["time_s", *labels.angles.columns, *extra, "subject"])
        for row, (t, values) in enumerate(zip(labels.angles.times, labels.angles.values)):
            shown = ["" if not np.isfinite(v) else f"{v:.3f}" for v in values]
            writer.writerow([f"{t:.4f}", *shown, *(f"{c[row]:.3f}" for c in extra.values()), state[row]])


def split_by_confidence(values: np.ndarray, scores: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """``values`` as two lines: the samples at or above ``threshold`` (NaN elsewhere), and those below it
    with one neighbour each side (so the two lines join)."""
    low = scores < threshold
    near_low = np.convolve(low, np.ones(3), mode="same") > 0
    return np.where(low, np.nan, values), np.where(near_low, values, np.nan)


def plot_angles(
    labels: Any,
    path: Path,
    *,
    title: str,
    confidence: dict[str, np.ndarray] | None = None,
    threshold: float | None = None,
) -> Path:
    """The filtered angles (lines) over the unfiltered ones (dots), hips above knees. With ``confidence``
    (``<angle>_confidence`` columns) and ``threshold``, the samples below it (those a training session
    masks) are drawn thin and dotted instead of solid, so a reader sees which stretches are not trusted."""
    from hipkin_core.plots import _pyplot

    plt = _pyplot()
    figure, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    marked = False
    for column_index, column in enumerate(labels.angles.columns):
        axis = axes[0] if "hip" in column else axes[1]
        colour = "tab:blue" if column.startswith("left") else "tab:red"
        axis.plot(
            labels.unfiltered.times, labels.unfiltered.values[:, column_index], ".", ms=2, color=colour, alpha=0.4
        )
        values = np.asarray(labels.angles.values[:, column_index], dtype=float)
        scores = (confidence or {}).get(f"{column}_confidence")
        if scores is None or threshold is None:
            axis.plot(labels.angles.times, values, color=colour, label=column)
            continue
        trusted, untrusted = split_by_confidence(values, np.asarray(scores), threshold)
        axis.plot(labels.angles.times, trusted, color=colour, label=column)
        axis.plot(labels.angles.times, untrusted, ":", lw=1, color=colour, alpha=0.7)
        marked = marked or bool(np.isfinite(untrusted).any())
    if marked:
        axes[1].plot([], [], ":", color="grey", label=f"label confidence < {threshold:g} (not trusted)")
    for axis, name in zip(axes, ("hip flexion (deg)", "knee flexion (deg)")):
        axis.set_ylabel(name)
        axis.grid(alpha=0.3)
        axis.legend(loc="upper right", fontsize=8)
    axes[1].set_xlabel("video time (s)")
    axes[0].set_title(title)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path


__all__ = ["PRESETS", "build_chain", "build_config", "confidences", "label", "register", "weights_records"]
