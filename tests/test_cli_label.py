"""``hipkin label VIDEO``: options, presets, refusals and outputs on a rendered walking video with toy
models (fast). The real sample clip: tests/test_cli_label_real.py.

The toy video is written losslessly (FFV1 in AVI) so the colour-dot models read it as rendered."""

from __future__ import annotations

import csv
import importlib.util
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from hipkin_core import cli, plugins
from hipkin_core.errors import ValidationError
from hipkin_core.plugins import Registry, get_registry
from hipkin_core.weights import WEIGHTS_DIR_ENV
from tests.fake_vision import walking_video

cv2 = pytest.importorskip("cv2", reason="hipkin label reads video files with OpenCV (pip install 'hipkin[video]')")

FAKES = """
from hipkin_core import hookimpl

@hookimpl
def register_stages(register):
    register("detector", "toy-blobs", "tests.fake_vision:BlobDetector", summary="toy detector")
    register("pose2d", "toy-dots", "tests.fake_vision:ColourDotPose", summary="toy 2D pose", produces="coco17")
    register("lifter", "toy-depth", "tests.fake_vision:DepthLifter", summary="toy lifter", produces="h36m17")
    register("detector", "toy-flaky", "tmp_label_toys:FlakyDetector", summary="counts frames, can fail")


from tests.fake_vision import BlobDetector

SEEN = {"frames": 0, "fail_after": None}


class FlakyDetector(BlobDetector):
    def detect_batch(self, images, times):
        if SEEN["fail_after"] is not None and SEEN["frames"] + len(images) > SEEN["fail_after"]:
            raise KeyboardInterrupt  # as Ctrl-C would
        SEEN["frames"] += len(images)
        return super().detect_batch(images, times)
"""
TOYS = ["--detector", "toy-blobs", "--pose2d", "toy-dots"]
FRAMES = 45


def write_video(path: Path, frames) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 30.0, (frames.shape[2], frames.shape[1]))
    for image in frames:
        writer.write(cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    writer.release()
    return path


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    video, truth, _ = walking_video(FRAMES)
    frames = np.stack([frame.image for frame in video])
    return write_video(tmp_path_factory.mktemp("video") / "walk.avi", frames), truth


@pytest.fixture(autouse=True)
def toy_registry(fake_distribution, monkeypatch, tmp_path):
    fake_distribution({"tmp_label_toys": FAKES}, {"tmp-label-toys": "tmp_label_toys"})
    monkeypatch.setattr(plugins, "_registry", Registry.from_entry_points())
    monkeypatch.setenv(WEIGHTS_DIR_ENV, str(tmp_path / "no-weights"))  # the paper's weights are absent


def run(args, capsys) -> tuple[int, str]:
    try:
        cli.main(["label", *map(str, args)])
        code = 0
    except SystemExit as exit_:
        code = int(exit_.code or 0)
    captured = capsys.readouterr()
    return code, " ".join((captured.out + captured.err).split())


def read_csv(path: Path) -> tuple[list[str], np.ndarray, list[str]]:
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    header, body = rows[0], rows[1:]
    values = np.array([[float(v) if v else np.nan for v in row[:-1]] for row in body])
    return header, values, [row[-1] for row in body]


def test_stages_by_name_label_the_walk_with_every_output(walk, tmp_path, capsys):
    video, truth = walk
    out = tmp_path / "labels"
    code, text = run([video, "--out", out, *TOYS, "--lifter", "toy-depth", "--angles", "sagittal"], capsys)
    assert code == 0, text
    assert "chain: detector:toy-blobs → tracker:iou → pose2d:toy-dots → lifter:toy-depth → angles:sagittal" in text
    assert sorted(p.name for p in out.iterdir()) == [
        ".cache", "angles.png", "labels.csv", "labels.mot", "overlay.mp4", "provenance.json"
    ]  # fmt: skip
    header, values, subject = read_csv(out / "labels.csv")
    angles = ["left_hip_flexion", "right_hip_flexion", "left_knee_flexion", "right_knee_flexion"]
    assert header == ["time_s", *angles, *(f"{a}_confidence" for a in angles), "subject"]
    assert len(values) == FRAMES and set(subject) <= {"detected", "interpolated", "missing"}
    np.testing.assert_allclose(values[:, 0], np.arange(FRAMES) / 30.0, atol=1e-3)
    error = np.sqrt(np.nanmean((values[:, 1:5] - truth) ** 2, axis=0))
    assert error.max() < 3.0, f"angle RMSE per column {error}"
    assert ((values[:, 5:] >= 0) & (values[:, 5:] <= 1)).all()
    mot = (out / "labels.mot").read_text()
    assert "endheader" in mot and "knee_angle_r" in mot
    provenance = json.loads((out / "provenance.json").read_text())
    stages = {s["role"]: s["name"] for s in provenance["stages"]}
    assert stages == {"detector": "toy-blobs", "tracker": "iou", "pose2d": "toy-dots", "lifter": "toy-depth",
                      "angles": "sagittal", "filter": "savgol"}  # fmt: skip
    assert provenance["meaningful"] is True and provenance["substituted"] == []
    assert provenance["preset"] == "default" and provenance["tracking"]
    assert cv2.VideoCapture(str(out / "overlay.mp4")).get(cv2.CAP_PROP_FRAME_COUNT) == FRAMES
    assert not list(tmp_path.glob(".labels*")), "a temporary sibling or the working cache was left behind"


def test_an_existing_out_is_refused_and_force_reuses_the_cache(walk, tmp_path, capsys):
    video, _ = walk
    out = tmp_path / "labels"
    args = [video, "--out", out, *TOYS, "--no-overlay"]
    assert run(args, capsys)[0] == 0
    before = (out / "labels.csv").read_text()
    code, text = run(args, capsys)
    assert code == 1 and "already holds files; pass --force" in text
    code, text = run([*args, "--force"], capsys)
    assert code == 0, text
    assert not (out / "overlay.mp4").exists()
    provenance = json.loads((out / "provenance.json").read_text())
    found = sum(1 for row in csv.reader(open(out / "labels.csv")) if row[-1] == "detected")
    assert provenance["cache"]["segments"] == {
        "detections": {"cached": FRAMES, "computed": 0},
        "pose2d": {"cached": found, "computed": 0},
    }
    assert (out / "labels.csv").read_text() == before
    code, text = run([*args, "--force", "--set", "detector.padding=5.0"], capsys)
    segments = json.loads((out / "provenance.json").read_text())["cache"]["segments"]
    assert code == 0 and segments["detections"] == {"cached": 0, "computed": FRAMES}


def test_an_interrupted_label_run_resumes_from_its_cache(walk, tmp_path, capsys):
    import tmp_label_toys

    video, _ = walk
    out = tmp_path / "labels"
    args = [video, "--out", out, "--detector", "toy-flaky", "--pose2d", "toy-dots", "--no-overlay"]
    tmp_label_toys.SEEN.update(frames=0, fail_after=20)
    code, text = run(args, capsys)
    assert code == 130, text  # interrupted, as by Ctrl-C
    assert tmp_label_toys.SEEN["frames"] == 16 and not out.exists()  # two batches of 8 done and kept
    assert (tmp_path / ".labels.cache").is_dir(), "the working cache beside --out was not kept"
    tmp_label_toys.SEEN.update(frames=0, fail_after=None)
    code, text = run(args, capsys)
    assert code == 0, text
    assert tmp_label_toys.SEEN["frames"] == FRAMES - 16, "the cached frames were detected again"
    segments = json.loads((out / "provenance.json").read_text())["cache"]["segments"]
    assert segments["detections"] == {"cached": 16, "computed": FRAMES - 16}
    assert (out / ".cache").is_dir() and not (tmp_path / ".labels.cache").exists()


def test_a_toml_config_and_set_parameters(walk, tmp_path, capsys):
    video, _ = walk
    config = tmp_path / "chain.toml"
    config.write_text(
        'detector = "toy-blobs"\npose2d = "toy-dots"\nangles = "sagittal-2d"\nfilter = false\n'
        '[tracker]\nname = "iou"\nparams = { select = "visible" }\n'
    )
    out = tmp_path / "labels"
    code, text = run(
        [video, "--out", out, "--config", config, "--set", "tracker.select=moving", "--no-overlay"], capsys
    )
    assert code == 0, text
    provenance = json.loads((out / "provenance.json").read_text())
    roles = {s["role"]: s for s in provenance["stages"]}
    assert set(roles) == {"detector", "tracker", "pose2d", "angles"} and provenance["config"] == str(config)
    assert roles["tracker"]["params"]["select"] == "moving"


def test_a_set_filter_window_replaces_the_presets_window_by_cutoff():
    from hipkin_core.cli_label import build_config

    assert build_config("default", None, {}, []).filter.params == {"target_cutoff_hz": 6.0}
    assert build_config("default", None, {}, ["filter.window_s=0.2"]).filter.params == {"window_s": 0.2}
    assert build_config("paper", None, {}, ["filter.target_cutoff_hz=8"]).filter.params == {
        "polyorder": 4,
        "target_cutoff_hz": 8,
    }
    both = build_config("default", None, {}, ["filter.window_s=0.2", "filter.window=9"]).filter.params
    assert both == {"window_s": 0.2, "window": 9}  # both the user's: the stage refuses them, naming both
    with pytest.raises(ValidationError, match=r"give one of window_s .* found window_s=0.2, window=9"):
        get_registry().get("filter", "savgol", **both)


@pytest.mark.parametrize("rate", [25.0, 30.0, 50.0, 60.0, 120.0])
def test_the_default_presets_filter_keeps_6_hz_without_warning_at_common_frame_rates(rate):
    from hipkin_core.cli_label import DEFAULT_PRESET

    choice = DEFAULT_PRESET["filter"]
    savgol = get_registry().get("filter", choice["name"], **choice["params"])
    assert savgol.cutoff_hz(rate) >= 6.0 and 0.24 <= savgol.window_samples(rate) / rate <= 0.3
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        savgol.filter_array(np.zeros((60, 1)), np.arange(60) / rate)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--detector", "no-such"], "--detector no-such: no detector stage named 'no-such'; installed:"),
        (["--pose2d", "savgol"], "--pose2d savgol: 'savgol' is a filter stage, not a pose2d"),
        (["--angles", "none"], "--angles none: a chain needs a angles stage"),
        (["--set", "filter.window_s"], "expected STAGE.KEY=VALUE"),
        (["--set", "camera.x=1"], "unknown stage 'camera'"),
        (["--preset", "fast"], "--preset 'fast': unknown; expected one of default, paper"),
        (["--lifter", "toy-depth", "--pose3d", "toy-depth"], "give either lifter"),
        (["--set", "detector.no_such_param=1"], "no_such_param"),
        (["--stride", "0"], "--stride: expected an integer >= 1"),
        (["--leg-identity", "nearest"], "--leg-identity 'nearest': expected continuity or model"),
    ],
)
def test_bad_stage_choices_are_one_line_errors(walk, tmp_path, capsys, extra, message):
    video, _ = walk
    code, text = run([video, "--out", tmp_path / "labels", *TOYS, *extra], capsys)
    assert code == 1 and message in text, text
    assert "Traceback" not in text and not (tmp_path / "labels").exists()


def test_leg_identity_comes_from_the_preset_or_the_flag_and_is_in_the_provenance(walk, tmp_path, capsys):
    from hipkin_core.cli_label import build_config

    assert build_config("default", None, {}, []).leg_identity == "continuity"
    assert build_config("paper", None, {}, []).leg_identity == "model"  # the paper has no such step
    assert build_config("paper", None, {}, [], leg_identity="continuity").leg_identity == "continuity"
    video, _ = walk
    out = tmp_path / "labels"
    code, text = run([video, "--out", out, *TOYS, "--leg-identity", "model", "--no-overlay"], capsys)
    assert code == 0, text
    assert "leg identity: model" in text
    assert json.loads((out / "provenance.json").read_text())["leg_identity"]["method"] == "model"


def test_a_missing_or_unreadable_video_is_refused(tmp_path, capsys):
    code, text = run([tmp_path / "none.mp4", "--out", tmp_path / "labels", *TOYS], capsys)
    assert code == 1 and "no such video file" in text
    bad = tmp_path / "notes.mp4"
    bad.write_text("not a video")
    code, text = run([bad, "--out", tmp_path / "labels", *TOYS], capsys)
    assert code == 1 and str(bad) in text and "Traceback" not in text


def test_a_video_without_a_person_is_an_error(tmp_path, capsys):
    video = write_video(tmp_path / "empty.avi", np.zeros((20, 120, 160, 3), dtype=np.uint8))
    code, text = run([video, "--out", tmp_path / "labels", *TOYS], capsys)
    assert code == 1 and "no person was detected in any of its 20 frames" in text, text
    assert not (tmp_path / "labels").exists()


def test_the_paper_chain_without_its_weights_is_refused_naming_them(walk, tmp_path, capsys):
    video, _ = walk
    code, text = run([video, "--out", tmp_path / "labels", "--preset", "paper"], capsys)
    assert code == 1, text
    if importlib.util.find_spec("torch") is None:  # the torch-free profile: its stages say what they need
        assert "needs torch" in text and "pip install 'hipkin[" in text, text
        return
    for needed in ("yolov8n", "vitpose-base-mmpose", "videopose3d-h36m-detectron-coco", "--allow-random-weights"):
        assert needed in text
    assert not (tmp_path / "labels").exists()


@pytest.mark.skipif(
    importlib.util.find_spec("torch") is None,
    reason="the paper chain's ViTPose and VideoPose3D need torch ('hipkin[vitpose]')",
)
def test_random_weights_run_only_when_allowed_and_are_marked_meaningless(walk, tmp_path, capsys):
    video, _ = walk
    out = tmp_path / "labels"
    args = [video, "--out", out, "--preset", "paper", "--detector", "toy-blobs", "--allow-random-weights"]
    code, text = run([*args, "--stop", "0.3", "--set", "pose2d.flip_test=false", "--no-overlay"], capsys)
    assert code == 0, text
    assert "pose2d vitpose-base: its default weights absent; ran with random weights instead" in text
    assert "fewer than the lifter's receptive field (243)" in text
    assert "window=50 is even; using 51 samples" in text
    provenance = json.loads((out / "provenance.json").read_text())
    assert provenance["meaningful"] is False and provenance["preset"] == "paper"
    assert {(s["role"], s["ran"]) for s in provenance["substituted"]} == {
        ("pose2d", "random"), ("lifter", "videopose3d-sim")
    }  # fmt: skip
    weights = {w["role"]: w for w in provenance["weights"]}
    assert weights["pose2d"]["random"] is True and len(weights["lifter"]["sha256"]) == 64
    assert "these labels are meaningless" in text


def test_a_rotated_phone_video_and_a_variable_frame_rate_are_reported(tmp_path, capsys):
    from tests.mp4_edit import set_frame_times, set_rotation

    video, _, _ = walking_video(20)
    frames = np.stack([frame.image for frame in video])
    phone = write_video(tmp_path / "phone.mp4", frames)  # FFV1 in MP4: lossless, and taggable
    set_rotation(phone, 90)
    code, text = run([phone, "--out", tmp_path / "rotated", *TOYS, "--no-overlay"], capsys)
    assert "a rotated phone video; frames turned 90 degrees clockwise upright" in text, text
    assert code == 0, text
    assert json.loads((tmp_path / "rotated" / "provenance.json").read_text())["video"]["rotation_deg"] == 90
    assert json.loads((tmp_path / "rotated" / "provenance.json").read_text())["video"]["image_size"] == [240, 320]
    vfr = write_video(tmp_path / "vfr.mp4", frames)
    stamps = np.concatenate([np.arange(10) / 30.0, 10 / 30.0 + np.arange(10) / 15.0])
    set_frame_times(vfr, stamps)
    for extra in ([], ["--filter", "none"]):  # the filter runs on the nominal grid (the 15 fps half: gaps)
        out = tmp_path / f"vfr{len(extra)}"
        code, text = run([vfr, "--out", out, *TOYS, "--no-overlay", *extra], capsys)
        assert code == 0 and "variable frame rate (frame steps 33.3–66.7 ms" in text, text
        _, values, _ = read_csv(out / "labels.csv")
        np.testing.assert_allclose(values[:, 0], stamps, atol=2e-3)  # the labels keep the frames' own times
        provenance = json.loads((out / "provenance.json").read_text())
        assert provenance["frame_timing"]["dropped_steps"] == 9, provenance["frame_timing"]
        assert any(w.startswith("FrameTimingWarning:") for w in provenance["warnings"]), provenance["warnings"]


@pytest.fixture(scope="module")
def imu_session(tmp_path_factory):
    """A simulated IMU session (4 s) written to a file, for --imu."""
    from hipkin_core.plugins import get_registry
    from hipkin_core.sessions import write_session

    session = get_registry().get("sensor", "simulated", protocol="1.0:4").session
    csv_path, _ = write_session(session, tmp_path_factory.mktemp("imu") / "walk-imu")
    return csv_path


def test_imu_and_offset_write_a_training_dataset_on_the_imu_clock(walk, imu_session, tmp_path, capsys):
    from hipkin_core.sessions import read_dataset

    video, _ = walk
    out = tmp_path / "labels"
    code, text = run([video, "--out", out, *TOYS, "--no-overlay", "--imu", imu_session, "--offset", "1.0"], capsys)
    assert code == 0, text
    assert "IMU samples labelled → training/" in text
    (session,) = read_dataset(out / "training")
    assert session.metadata.label_source == "vision"
    labelled = np.isfinite(session.labels.values).any(axis=1)
    times = session.imu.times[labelled]
    assert labelled.sum() > 0 and times.min() >= 1.0 - 1e-9 and times.max() <= 1.0 + FRAMES / 30.0 + 1e-9
    record = json.loads((out / "provenance.json").read_text())["imu"]
    assert record["offset_source"] == "given (--offset)" and record["offset_s"] == 1.0


def test_imu_without_an_offset_is_synced_or_refused_before_anything_is_written(walk, imu_session, tmp_path, capsys):
    video, _ = walk  # 1.5 s of labels: too short for a confident sync
    code, text = run([video, "--out", tmp_path / "labels", *TOYS, "--no-overlay", "--imu", imu_session], capsys)
    assert code == 1 and "--offset" in text and "Traceback" not in text, text
    assert not (tmp_path / "labels").exists()


def test_imu_options_are_checked_before_work(walk, tmp_path, capsys):
    video, _ = walk
    code, text = run([video, "--out", tmp_path / "labels", *TOYS, "--offset", "1.0"], capsys)
    assert code == 1 and "--offset: only meaningful with --imu" in text
    code, text = run([video, "--out", tmp_path / "labels", *TOYS, "--imu", tmp_path / "none.csv"], capsys)
    assert code == 1 and "none" in text and "Traceback" not in text, text
    assert not (tmp_path / "labels").exists()


def test_the_far_leg_fill_comes_from_the_preset_the_config_or_the_flag_and_reaches_the_chain(walk, tmp_path, capsys):
    from hipkin_core.cli_label import build_config
    from hipkin_core.errors import ValidationError

    assert build_config("default", None, {}, []).far_leg.enabled is True
    assert build_config("paper", None, {}, []).far_leg.enabled is False  # the paper has no such step
    assert build_config("paper", None, {}, [], far_leg="on").far_leg.enabled is True
    with pytest.raises(ValidationError, match="--far-leg 'maybe': expected on or off"):
        build_config("default", None, {}, [], far_leg="maybe")
    config = tmp_path / "chain.toml"
    config.write_text('detector = "toy-blobs"\npose2d = "toy-dots"\nangles = "sagittal-2d"\n[far_leg]\nwindow = 0.1\n')
    assert build_config("default", config, {}, []).far_leg.window == 0.1
    assert build_config("default", config, {}, [], far_leg="off").far_leg.model_dump() == {
        **build_config("default", config, {}, []).far_leg.model_dump(),
        "enabled": False,
    }
    video, _ = walk
    for flag, recorded in (("on", True), ("off", False)):
        out = tmp_path / f"labels-{flag}"
        code, text = run([video, "--out", out, *TOYS, "--far-leg", flag, "--no-overlay"], capsys)
        assert code == 0, text
        assert ("far_leg" in json.loads((out / "provenance.json").read_text())) is recorded
    # several videos are triangulated, with no hidden-leg fill: an explicit --far-leg on is refused before any work
    code, text = run([video, video, "--out", tmp_path / "views", *TOYS, "--far-leg", "on"], capsys)
    assert code == 1 and "--far-leg on: the hidden-leg fill is for one side view" in text, text
    assert not (tmp_path / "views").exists()


def test_the_plot_draws_untrusted_samples_apart_joined_to_the_trusted_line():
    from hipkin_core.cli_label import split_by_confidence

    values = np.arange(8.0)
    scores = np.array([0.9, 0.9, 0.1, 0.1, 0.9, 0.9, 0.9, 0.05])
    trusted, untrusted = split_by_confidence(values, scores, 0.2)
    np.testing.assert_array_equal(np.isnan(trusted), scores < 0.2)
    np.testing.assert_array_equal(np.flatnonzero(np.isfinite(untrusted)), [1, 2, 3, 4, 6, 7])
    assert np.isfinite(split_by_confidence(values, np.ones(8), 0.2)[1]).sum() == 0


def test_the_provenance_records_the_filter_window_the_video_rate_gave(walk, tmp_path, capsys):
    video, _ = walk
    out = tmp_path / "labels"
    code, text = run([video, "--out", out, *TOYS, "--no-overlay"], capsys)
    assert code == 0, text
    at_rate = json.loads((out / "provenance.json").read_text())["filter_at_rate"]
    assert at_rate["rate_hz"] == pytest.approx(30.0, abs=0.01) and at_rate["window_samples"] == 9
    assert at_rate["cutoff_hz"] == pytest.approx(6.1, abs=0.01)  # the default preset keeps 6 Hz
    out = tmp_path / "unfiltered"
    code, text = run([video, "--out", out, *TOYS, "--no-overlay", "--filter", "none"], capsys)
    assert code == 0, text
    assert json.loads((out / "provenance.json").read_text())["filter_at_rate"] is None
