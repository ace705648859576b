"""Review fixes in ``hipkin label`` (issue 13): warnings kept in the provenance (the ONNX lifter included),
the simulated-data lifter marked meaningless when it stands in for the official one, the weights on the
``chain:`` line, --imu/--offset and --start/--stop checked before any work, stage-parameter typos named
with where they were given, and labels.csv with plain newlines. Toy models on a rendered walk (fast)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from hipkin_core import plugins
from hipkin_core.plugins import Registry
from hipkin_core.weights import WEIGHTS_DIR_ENV
from tests.fake_vision import walking_video
from tests.test_cli_label import FAKES, TOYS, run, write_video

pytest.importorskip("cv2", reason="hipkin label reads video files with OpenCV (pip install 'hipkin[video]')")
TORCH = importlib.util.find_spec("torch") is not None
needs_torch = pytest.mark.skipif(not TORCH, reason="the videopose3d lifters and their ONNX export need torch")
FRAMES = 20  # fewer than the receptive field (27) of the small random-weight lifter below


@pytest.fixture(scope="module")
def walk(tmp_path_factory) -> Path:
    video, _, _ = walking_video(FRAMES)
    return write_video(tmp_path_factory.mktemp("video") / "walk.avi", np.stack([f.image for f in video]))


@pytest.fixture(autouse=True)
def toy_registry(fake_distribution, monkeypatch, tmp_path):
    fake_distribution({"tmp_label_toys": FAKES}, {"tmp-label-toys": "tmp_label_toys"})
    monkeypatch.setattr(plugins, "_registry", Registry.from_entry_points())
    monkeypatch.setenv(WEIGHTS_DIR_ENV, str(tmp_path / "no-weights"))  # the official checkpoints are absent
    import tmp_label_toys

    tmp_label_toys.SEEN.update(frames=0, fail_after=None)


@pytest.fixture(scope="module")
def small_lifter(tmp_path_factory) -> tuple[Path, Path]:
    """A random-weight VideoPose3D (receptive field 27) in the official layout, and its verified ONNX export."""
    torch = pytest.importorskip("torch", reason="the videopose3d lifters and their ONNX export need torch")
    from hipkin_plugins.lifters.architecture import TemporalConfig
    from hipkin_plugins.lifters.checkpoint import save_official
    from hipkin_plugins.lifters.model import TemporalModel
    from hipkin_plugins.lifters.onnx_export import export_lifter_onnx

    torch.manual_seed(0)
    model = TemporalModel(TemporalConfig(filter_widths=(3, 3, 3), channels=16))
    folder = tmp_path_factory.mktemp("lifter")
    checkpoint = save_official(folder / "pretrained_h36m_detectron_coco.bin", model.state_dict(), epoch=1, seed=0)
    return checkpoint, export_lifter_onnx(checkpoint, folder / "small.onnx")


def provenance(out: Path) -> dict:
    return json.loads((out / "provenance.json").read_text())


@needs_torch
@pytest.mark.parametrize("lifter", ["videopose3d", "videopose3d-onnx"])
def test_the_short_video_warning_reaches_the_provenance_for_either_lifter(walk, small_lifter, tmp_path, capsys, lifter):
    checkpoint, onnx = small_lifter
    weights = onnx if lifter.endswith("onnx") else checkpoint
    out = tmp_path / "labels"
    args = [walk, "--out", out, *TOYS, "--lifter", lifter, "--set", f"lifter.weights={weights}", "--angles", "sagittal"]
    code, text = run([*args, "--no-overlay", "--far-leg", "off"], capsys)
    assert code == 0, text
    assert f"{FRAMES} frames, fewer than the lifter's receptive field (27)" in text
    recorded = [w for w in provenance(out)["warnings"] if w.startswith("ShortVideoWarning:")]
    assert len(recorded) == 1 and "receptive field (27)" in recorded[0], provenance(out)["warnings"]
    assert f"lifter:{lifter} (weights {Path(weights).name})" in text, "the chain line names the weights"


@needs_torch
def test_the_sim_lifter_standing_in_for_the_official_one_is_warned_and_marked_meaningless(walk, tmp_path, capsys):
    out = tmp_path / "labels"
    args = [walk, "--out", out, *TOYS, "--lifter", "videopose3d", "--angles", "paper-3d", "--no-overlay"]
    code, text = run(args, capsys)
    assert code == 0, text
    assert "lifter:videopose3d (weights videopose3d-sim)" in text
    assert "ran with videopose3d-sim instead" in text and "flattens real knees" in text
    assert "these labels are meaningless" in text
    record = provenance(out)
    assert record["meaningful"] is False
    assert [(s["role"], s["ran"]) for s in record["substituted"]] == [("lifter", "videopose3d-sim")]
    assert any("flattens real knees" in reason for reason in record["meaningless_because"])


@needs_torch
def test_the_sim_lifter_asked_for_by_name_is_the_users_choice(walk, tmp_path, capsys):
    out = tmp_path / "labels"
    args = [walk, "--out", out, *TOYS, "--lifter", "videopose3d", "--set", "lifter.weights=videopose3d-sim"]
    code, text = run([*args, "--angles", "paper-3d", "--no-overlay"], capsys)
    assert code == 0, text
    assert provenance(out)["meaningful"] is True and provenance(out)["substituted"] == []


@pytest.fixture(scope="module")
def imu_session(tmp_path_factory) -> Path:
    from hipkin_core.plugins import get_registry
    from hipkin_core.sessions import write_session

    session = get_registry().get("sensor", "simulated", protocol="1.0:4").session
    return write_session(session, tmp_path_factory.mktemp("imu") / "walk-imu")[0]


def test_an_offset_that_puts_the_video_outside_the_imu_session_is_refused_before_labelling(
    walk, imu_session, tmp_path, capsys
):
    import tmp_label_toys

    out = tmp_path / "labels"
    args = [walk, "--out", out, "--detector", "toy-flaky", "--pose2d", "toy-dots", "--no-overlay"]
    code, text = run([*args, "--imu", imu_session, "--offset", "100"], capsys)
    assert code == 1 and "--offset +100: the video's 0.000–0.633 s fall at 100.000–100.633 s" in text, text
    assert "outside the session" in text and "Traceback" not in text
    assert tmp_label_toys.SEEN["frames"] == 0 and not out.exists()


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--start", "-5"], "--start -5: expected seconds from the video's beginning, 0 or more"),
        (["--start", "100"], "--start 100: "),
        (["--start", "2", "--stop", "1"], "--stop 1: expected a second after --start (2)"),
    ],
)
def test_start_and_stop_are_checked_against_each_other_and_the_video(walk, tmp_path, capsys, flags, message):
    import tmp_label_toys

    out = tmp_path / "labels"
    code, text = run([walk, "--out", out, "--detector", "toy-flaky", "--pose2d", "toy-dots", *flags], capsys)
    assert code == 1 and message in text, text
    assert "VideoFile" not in text and "Traceback" not in text
    assert tmp_label_toys.SEEN["frames"] == 0 and not out.exists()
    if "100" in flags:
        assert f"lasts {FRAMES / 30:.2f} s ({FRAMES} frames at 30 fps); expected a start before its end" in text


def test_a_start_inside_the_video_still_labels(walk, tmp_path, capsys):
    out = tmp_path / "labels"
    code, text = run([walk, "--out", out, *TOYS, "--start", "0.2", "--no-overlay", "--filter", "none"], capsys)
    assert code == 0, text
    assert provenance(out)["video"]["start_s"] == pytest.approx(0.2, abs=1 / 30)


def test_a_stage_parameter_typo_names_the_file_table_and_the_closest_name(walk, tmp_path, capsys):
    config = tmp_path / "chain.toml"
    config.write_text(
        'detector = "toy-blobs"\npose2d = "toy-dots"\nangles = "sagittal-2d"\n'
        '[tracker]\nname = "iou"\nparams = { selct = "moving" }\n'
    )
    code, text = run([walk, "--out", tmp_path / "labels", "--config", config], capsys)
    assert code == 1, text
    assert f"{config} [tracker].params: the tracker 'iou' takes no parameter 'selct' (did you mean 'select'?)" in text
    assert "it takes min_iou, max_missing_s" in text and "__init__()" not in text
    code, text = run([walk, "--out", tmp_path / "labels", *TOYS, "--set", "tracker.max_missing=1"], capsys)
    assert code == 1 and "--set tracker.max_missing=1: the tracker 'iou' takes no parameter 'max_missing'" in text
    assert "(did you mean 'max_missing_s'?)" in text
    code, text = run([walk, "--out", tmp_path / "labels", *TOYS, "--set", "pose2d.flip_tset=true"], capsys)
    assert code == 1 and "the pose2d 'toy-dots' takes no parameter 'flip_tset'; it takes no parameters" in text


def test_labels_csv_has_plain_newlines(walk, tmp_path, capsys):
    out = tmp_path / "labels"
    code, text = run([walk, "--out", out, *TOYS, "--no-overlay"], capsys)
    assert code == 0, text
    content = (out / "labels.csv").read_bytes()
    assert b"\r\n" not in content and content.count(b"\n") == FRAMES + 1
