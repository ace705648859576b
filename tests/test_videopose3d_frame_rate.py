"""The lifters warn (FrameRateWarning) when keypoints come at a rate the checkpoint was not trained at:
the shipped simulated-data lifter (25-60 fps, from its training record), the official files (Human3.6M's
50 Hz, from the catalogue), the ONNX stage (from its sidecar) and the labelling driver, which hands the
lifter the video's time stamps."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the videopose3d lifter needs torch: pip install 'hipkin[vision]'")
pytest.importorskip("onnxruntime", reason="the videopose3d-onnx lifter needs onnxruntime")

from hipkin_core.errors import ValidationError  # noqa: E402
from hipkin_core.labelling import LabellingChain  # noqa: E402
from hipkin_core.layouts import COCO17  # noqa: E402
from hipkin_core.plugins import get_registry  # noqa: E402
from hipkin_core.testing import data as kit_data  # noqa: E402
from hipkin_plugins.lifters.architecture import TemporalConfig  # noqa: E402
from hipkin_plugins.lifters.checkpoint import save_official  # noqa: E402
from hipkin_plugins.lifters.lifting import FrameRateWarning, sampled_rate  # noqa: E402
from hipkin_plugins.lifters.model import TemporalModel  # noqa: E402
from hipkin_plugins.lifters.onnx_format import sidecar  # noqa: E402
from hipkin_plugins.lifters.videopose3d import VideoPose3D  # noqa: E402
from hipkin_plugins.lifters.videopose3d_onnx import VideoPose3DOnnx  # noqa: E402

SMALL = TemporalConfig(filter_widths=(3, 3, 3), channels=8)


@pytest.fixture(autouse=True)
def _empty_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HIPKIN_WEIGHTS_DIR", str(tmp_path / "weights"))


@pytest.fixture(scope="module")
def sim() -> VideoPose3D:
    return VideoPose3D(weights="videopose3d-sim", flip=False)


def _keypoints(fps: float, length: int = 30, times=None):
    kp, _ = kit_data.example_keypoints2d(COCO17, length=length, fps=fps)
    return kp if times is None else kp.replace(times=np.asarray(times, dtype=float))


def _rate_warnings(lifter, kp) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        lifter.lift(kp)
    return [str(w.message) for w in caught if issubclass(w.category, FrameRateWarning)]


def _small_file(path):
    torch.manual_seed(0)
    return save_official(path, TemporalModel(SMALL).state_dict())


@pytest.mark.parametrize("fps", [25.0, 29.97, 30.0, 50.0, 60.0])
def test_the_shipped_lifter_is_quiet_at_the_rates_it_was_trained_at(sim, fps):
    assert sim.trained_fps == (25.0, 60.0) and sim.describe()["trained_fps"] == [25.0, 60.0]
    assert _rate_warnings(sim, _keypoints(fps)) == []


@pytest.mark.parametrize("fps", [10.0, 15.0, 24.0, 100.0, 120.0])
def test_the_shipped_lifter_warns_outside_them_naming_rate_range_and_checkpoint(sim, fps):
    [message] = _rate_warnings(sim, _keypoints(fps))
    assert f"at {fps:.3g} fps" in message and "25–60 fps" in message and "videopose3d-sim" in message


def test_the_rate_is_read_from_the_time_stamps():
    """Nominally 30 fps but stamped 10 ms apart: 100 fps is what the network sees; time stamps rounded to
    the millisecond at 60 fps (16 or 17 ms apart) are still 60 fps."""
    fast = _keypoints(30.0, times=np.arange(30) * 0.01)
    assert sampled_rate(fast) == pytest.approx(100.0)
    rounded = _keypoints(60.0, length=12, times=np.round(np.arange(12) / 60.0, 3))
    assert sampled_rate(rounded) == pytest.approx(60.0, rel=0.01)
    assert sampled_rate(_keypoints(17.0, length=1)) == 17.0  # one frame: the nominal rate
    lifter = VideoPose3D(weights="videopose3d-sim", flip=False)
    [message] = _rate_warnings(lifter, fast)
    assert "at 100 fps" in message and "nominal 30 fps" in message
    assert _rate_warnings(lifter, rounded) == []


def test_the_official_files_were_trained_at_human36m_50_hz(tmp_path):
    path = _small_file(tmp_path / "pretrained_h36m_cpn.bin")  # the catalogue's file name
    lifter = VideoPose3D(weights=path)
    assert lifter.trained_fps == (50.0, 50.0)
    assert _rate_warnings(lifter, _h36m(50.0)) == []
    [message] = _rate_warnings(lifter, _h36m(30.0))
    assert "outside the 50 fps" in message and str(path) in message


def _h36m(fps: float):
    kp, _ = kit_data.example_keypoints2d("h36m17", length=30, fps=fps)
    return kp


def test_a_file_that_records_no_rate_is_not_checked(tmp_path):
    lifter = VideoPose3D(weights=_small_file(tmp_path / "mine.bin"), input_layout="coco17")
    assert lifter.trained_fps is None and lifter.describe()["trained_fps"] is None
    assert _rate_warnings(lifter, _keypoints(5.0)) == []


def test_a_bad_rate_record_is_named(tmp_path):
    torch.manual_seed(0)
    path = save_official(
        tmp_path / "bad.bin", TemporalModel(SMALL).state_dict(), hipkin={"input_layout": "coco17", "trained_fps": []}
    )
    with pytest.raises(ValidationError, match=rf"{path}: trained_fps: expected a list of positive rates"):
        VideoPose3D(weights=path)


def test_the_onnx_stage_carries_the_rates_in_its_sidecar(tmp_path):
    stage = VideoPose3DOnnx(weights="videopose3d-sim", flip=False)
    assert stage.trained_fps == (25.0, 60.0)
    assert json.loads(sidecar(stage.onnx_file).read_text())["trained_fps"] == [25.0, 60.0]
    [message] = _rate_warnings(stage, _keypoints(120.0))
    assert "at 120 fps" in message and "25–60 fps" in message
    assert _rate_warnings(stage, _keypoints(30.0)) == []
    # an export cached before sidecars carried the rates is exported again, not trusted without them
    record = json.loads(sidecar(stage.onnx_file).read_text())
    del record["trained_fps"]
    sidecar(stage.onnx_file).write_text(json.dumps(record))
    assert VideoPose3DOnnx(weights="videopose3d-sim").trained_fps == (25.0, 60.0)
    assert "trained_fps" in json.loads(sidecar(stage.onnx_file).read_text())


@pytest.mark.parametrize(("fps", "warned"), [(10.0, True), (30.0, False)])
def test_the_labelling_driver_hands_the_lifter_the_videos_rate(sim, fps, warned):
    from tests.fake_vision import BlobDetector, ColourDotPose, walking_video

    video, _, _ = walking_video(length=24, fps=fps, bystander=False)
    registry = get_registry()
    chain = LabellingChain(
        detector=BlobDetector(),
        tracker=registry.get("tracker", "iou"),
        pose2d=ColourDotPose(),
        lifter=sim,
        angles=registry.get("angles", "sagittal"),
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        chain.run(video)
    messages = [str(w.message) for w in caught if issubclass(w.category, FrameRateWarning)]
    assert len(messages) == int(warned), messages
    if warned:
        assert f"at {fps:.3g} fps" in messages[0]
