"""Causal VideoPose3D models: where causality comes from (the file, the catalogue, else the caller), a
contradicting ``causal`` refused, a causal lifter that really looks only backwards, and the ONNX stage,
which has no ``causal`` parameter, running an export as its sidecar records it."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the videopose3d lifter needs torch: pip install 'hipkin[vision]'")
pytest.importorskip("onnxruntime", reason="the videopose3d-onnx lifter needs onnxruntime")

from hipkin_core.errors import ValidationError  # noqa: E402
from hipkin_core.layouts import COCO17  # noqa: E402
from hipkin_core.testing import data as kit_data  # noqa: E402
from hipkin_plugins.lifters.architecture import TemporalConfig  # noqa: E402
from hipkin_plugins.lifters.checkpoint import read_checkpoint, save_official  # noqa: E402
from hipkin_plugins.lifters.model import TemporalModel  # noqa: E402
from hipkin_plugins.lifters.onnx_export import export_lifter_onnx  # noqa: E402
from hipkin_plugins.lifters.onnx_format import sidecar  # noqa: E402
from hipkin_plugins.lifters.resolve import DATA_DIR  # noqa: E402
from hipkin_plugins.lifters.videopose3d import VideoPose3D  # noqa: E402
from hipkin_plugins.lifters.videopose3d_onnx import VideoPose3DOnnx  # noqa: E402

SMALL = TemporalConfig(filter_widths=(3, 3, 3), channels=8)  # receptive field 27


@pytest.fixture(autouse=True)
def _empty_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HIPKIN_WEIGHTS_DIR", str(tmp_path / "weights"))


def _state(seed: int = 0) -> dict:
    torch.manual_seed(seed)
    return TemporalModel(SMALL).state_dict()


def _declaring(tmp_path, causal: bool):
    """A file hipkin wrote: its metadata declares the architecture, causal or not."""
    config = SMALL.model_copy(update={"causal": causal})
    architecture = config.model_dump(mode="json")
    return save_official(
        tmp_path / f"declared-{causal}.bin", _state(), hipkin={"input_layout": "coco17", "architecture": architecture}
    )


def _keypoints(length: int = 50):
    kp, _ = kit_data.example_keypoints2d(COCO17, length=length)
    values = kp.values.copy()
    values[..., :2] += np.random.default_rng(0).normal(0.0, 3.0, values[..., :2].shape)
    return kp.replace(values=values, image_size=(1280, 720))


def test_the_shipped_lifter_refuses_a_contradicting_causal():
    with pytest.raises(ValidationError, match=r"causal=False, found causal=True") as error:
        VideoPose3D(weights="videopose3d-sim", causal=True)
    assert str(DATA_DIR / "videopose3d-sim-243f-64ch.pt") in str(error.value)
    assert VideoPose3D(weights="videopose3d-sim", causal=False).checkpoint.config.causal is False
    assert VideoPose3D(weights="videopose3d-sim").checkpoint.config.causal is False


@pytest.mark.parametrize("declared", [False, True])
def test_a_file_declaring_its_causality_is_run_so_and_refuses_the_other(tmp_path, declared):
    path = _declaring(tmp_path, declared)
    lifter = VideoPose3D(weights=path)
    assert lifter.checkpoint.config.causal is declared
    assert lifter.checkpoint.config.padding == ((26, 0) if declared else (13, 13))
    assert VideoPose3D(weights=path, causal=declared).checkpoint.config.causal is declared
    with pytest.raises(ValidationError, match=rf"{path}'s hipkin.architecture says causal={declared}"):
        VideoPose3D(weights=path, causal=not declared)
    with pytest.raises(ValidationError, match=f"found causal={not declared}"):
        read_checkpoint(path, causal=not declared)


def test_a_catalogued_official_file_is_not_causal(tmp_path):
    path = save_official(tmp_path / "pretrained_h36m_cpn.bin", _state(), seed=7)  # the catalogue's file name
    assert VideoPose3D(weights=path).checkpoint.config.causal is False
    with pytest.raises(ValidationError, match=rf"catalogue entry of {path} says causal=False, found causal=True"):
        VideoPose3D(weights=path, causal=True)


def test_an_undeclared_file_takes_the_callers_causal_and_then_looks_only_backwards(tmp_path):
    path = save_official(tmp_path / "mine.bin", _state())
    assert VideoPose3D(weights=path, input_layout="coco17").checkpoint.config.causal is False
    causal = VideoPose3D(weights=path, input_layout="coco17", causal=True, flip=False)
    symmetric = VideoPose3D(weights=path, input_layout="coco17", flip=False)
    kp = _keypoints()
    changed_values = kp.values.copy()
    changed_values[30:, :, :2] += 40.0  # a different future from frame 30 on
    changed = kp.replace(values=changed_values)
    before, after = causal.lift(kp).positions, causal.lift(changed).positions
    np.testing.assert_array_equal(before[:30], after[:30])
    assert np.abs(before[30:] - after[30:]).max() > 1e-4
    symmetric_before, symmetric_after = symmetric.lift(kp).positions, symmetric.lift(changed).positions
    assert np.abs(symmetric_before[17:30] - symmetric_after[17:30]).max() > 1e-4  # 13 frames of look-ahead


def test_the_onnx_stage_runs_an_export_as_its_sidecar_records_it(tmp_path):
    path = save_official(tmp_path / "mine.bin", _state(1))
    causal_onnx = export_lifter_onnx(path, input_layout="coco17", causal=True)
    symmetric_onnx = export_lifter_onnx(path, input_layout="coco17")
    assert causal_onnx != symmetric_onnx and causal_onnx.name == "mine-causal.hipkin.onnx"
    assert json.loads(sidecar(causal_onnx).read_text())["padding"] == [26, 0]
    kp = _keypoints()
    for onnx_file, is_causal in ((causal_onnx, True), (symmetric_onnx, False)):
        stage = VideoPose3DOnnx(weights=onnx_file)
        assert stage.causal is is_causal and stage.receptive_field == 27
        torch_stage = VideoPose3D(weights=path, input_layout="coco17", causal=is_causal)
        np.testing.assert_allclose(stage.lift(kp).positions, torch_stage.lift(kp).positions, atol=1e-5)
    # a checkpoint given to the ONNX stage is exported as it declares itself: here nothing, so non-causal
    assert VideoPose3DOnnx(weights=path, input_layout="coco17").causal is False
    assert VideoPose3DOnnx(weights=_declaring(tmp_path, True)).causal is True


def test_an_export_whose_recorded_padding_contradicts_its_architecture_is_refused(tmp_path):
    onnx_file = export_lifter_onnx(_declaring(tmp_path, True))
    record = json.loads(sidecar(onnx_file).read_text())
    record["padding"] = [13, 13]
    sidecar(onnx_file).write_text(json.dumps(record))
    with pytest.raises(ValidationError, match=r"records .*'padding': \[13, 13\].* needs .*'padding': \[26, 0\]"):
        VideoPose3DOnnx(weights=onnx_file)
