"""The VideoPose3D lifters ``videopose3d`` (torch) and ``videopose3d-onnx`` (onnxruntime + numpy): the
contract kit, checkpoints in both layouts (official ``model_pos`` with a pickled numpy RandomState, and
mmpose's names) with random weights, architecture read from the shapes, normalisation, edge padding,
flip averaging, missing keypoints, the ONNX export verified against torch, and bad input.

Small random-weight models (16 channels) keep the file fast; the full 1024-channel 243-frame model is
checked on torch's meta device (shapes only).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the videopose3d lifter needs torch: pip install 'hipkin[vision]'")
pytest.importorskip("onnxruntime", reason="the videopose3d-onnx lifter needs onnxruntime")

from hipkin_core.containers import Keypoints2D  # noqa: E402
from hipkin_core.errors import LayoutMismatchError, ValidationError  # noqa: E402
from hipkin_core.layouts import COCO17, H36M17  # noqa: E402
from hipkin_core.plugins import get_registry  # noqa: E402
from hipkin_core.testing import data as kit_data  # noqa: E402
from hipkin_core.testing import parametrize_with_checks  # noqa: E402
from hipkin_core.weights import MissingWeightsError  # noqa: E402
from hipkin_plugins.lifters import catalog  # noqa: E402
from hipkin_plugins.lifters.architecture import TemporalConfig  # noqa: E402
from hipkin_plugins.lifters.checkpoint import (  # noqa: E402
    OFFICIAL_KEYS,
    infer_config,
    read_checkpoint,
    save_mmpose,
    save_official,
    to_mmpose_state,
)
from hipkin_plugins.lifters.lifting import LiftingWarning  # noqa: E402
from hipkin_plugins.lifters.model import TemporalModel, count_parameters  # noqa: E402
from hipkin_plugins.lifters.onnx_export import export_lifter_onnx  # noqa: E402
from hipkin_plugins.lifters.onnx_format import sidecar  # noqa: E402
from hipkin_plugins.lifters.sequence import fill_missing, image_coordinates, normalize_screen  # noqa: E402
from hipkin_plugins.lifters.videopose3d import VideoPose3D  # noqa: E402
from hipkin_plugins.lifters.videopose3d_onnx import VideoPose3DOnnx  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
WORK = Path(tempfile.mkdtemp(prefix="hipkin-test-videopose3d-"))


def random_state(config: TemporalConfig, seed: int) -> dict:
    """A random-weight model's state, BN running statistics randomised too (so BN is really exercised)."""
    torch.manual_seed(seed)
    model = TemporalModel(config)
    with torch.no_grad():
        for module in model.modules():
            if isinstance(module, torch.nn.BatchNorm1d):
                module.running_mean.uniform_(-0.2, 0.2)
                module.running_var.uniform_(0.5, 1.5)
                module.weight.uniform_(0.5, 1.5)
                module.bias.uniform_(-0.1, 0.1)
        model.shrink.weight.mul_(0.2)
    return model.state_dict()


SMALL = TemporalConfig(filter_widths=(3, 3, 3), channels=16)  # receptive field 27
STATE = random_state(SMALL, 0)
# File names of catalogued checkpoints, so the catalogue declares their input layouts.
OFFICIAL_COCO = save_official(WORK / "pretrained_h36m_detectron_coco.bin", STATE, epoch=80, lr=1.6e-5, seed=1234)
OFFICIAL_CPN = save_official(WORK / "pretrained_h36m_cpn.bin", random_state(SMALL, 1), epoch=80, seed=7)
MMPOSE_1X = save_mmpose(WORK / "mmpose-1x.pth", STATE, head="head")
MMPOSE_0X = save_mmpose(WORK / "mmpose-0x.pth", STATE, head="keypoint_head")
ONNX = export_lifter_onnx(OFFICIAL_COCO, WORK / "coco.onnx")


def keypoints(layout=COCO17, length: int = 60, seed: int = 0, size=(1280, 720)) -> Keypoints2D:
    """At Human3.6M's 50 fps, the rate the catalogue says the official files (named as here) were trained at."""
    kp, _ = kit_data.example_keypoints2d(layout, length=length, fps=50.0)
    rng = np.random.default_rng(seed)
    values = kp.values.copy()
    values[..., :2] += rng.normal(0.0, 2.0, values[..., :2].shape)
    return kp.replace(values=values, image_size=size)


def mirrored(kp: Keypoints2D) -> Keypoints2D:
    """The keypoints of the horizontally mirrored image: x → w − x, left and right joints swapped."""
    values = kp.values[:, list(kp.layout.flip_permutation())].copy()
    values[..., 0] = kp.image_size[0] - values[..., 0]
    return kp.replace(values=values)


# ------------------------------------------------------------------------------------------ the kit


@parametrize_with_checks(
    [
        VideoPose3D(weights=OFFICIAL_COCO),
        VideoPose3D(weights=MMPOSE_1X, input_layout="h36m17", flip=False),
        VideoPose3DOnnx(weights=ONNX),
    ]
)
@pytest.mark.filterwarnings("ignore::hipkin_plugins.lifters.lifting.FrameRateWarning")  # kit data: 30 fps
def test_kit(plugin, check):
    check(plugin)


def test_registered_lazily_with_their_weights():
    registry = get_registry()
    for name, path in (
        ("videopose3d", "hipkin_plugins.lifters.videopose3d:VideoPose3D"),
        ("videopose3d-onnx", "hipkin_plugins.lifters.videopose3d_onnx:VideoPose3DOnnx"),
    ):
        spec = next(s for s in registry.list("lifter") if s.name == name)
        assert spec.factory_path == path and "videopose3d-sim" in spec.weights
    assert isinstance(registry.get("lifter", "videopose3d", weights=str(OFFICIAL_COCO)), VideoPose3D)


# ---------------------------------------------------------------------------------------- checkpoints


def test_official_file_pickles_a_random_state_that_only_the_allow_list_admits():
    content = torch.load(str(OFFICIAL_COCO), weights_only=False)
    assert set(content) == set(OFFICIAL_KEYS)
    assert isinstance(content["random_state"], np.random.RandomState)
    with pytest.raises(Exception, match="RandomState|Unsupported global"):
        torch.load(str(OFFICIAL_COCO), weights_only=True)
    checkpoint = read_checkpoint(OFFICIAL_COCO)
    assert checkpoint.layout == "videopose3d" and checkpoint.epoch == 80 and checkpoint.config == SMALL


@pytest.mark.parametrize("path", [MMPOSE_1X, MMPOSE_0X], ids=["head", "keypoint_head"])
def test_both_layouts_give_the_same_model(path):
    official, mmpose = read_checkpoint(OFFICIAL_COCO), read_checkpoint(path)
    assert mmpose.layout == "mmpose" and mmpose.config == official.config
    x = torch.from_numpy(np.random.default_rng(0).uniform(-1, 1, (2, 40, 17, 2)).astype(np.float32))
    with torch.inference_mode():
        assert torch.equal(official.model()(x), mmpose.model()(x))
    lifted = VideoPose3D(weights=path, input_layout="coco17").lift(keypoints())
    assert np.array_equal(lifted.positions, VideoPose3D(weights=OFFICIAL_COCO).lift(keypoints()).positions)


def test_the_loaded_model_is_the_saved_one():
    model = TemporalModel(SMALL)
    model.load_state_dict(STATE)
    x = torch.from_numpy(np.random.default_rng(1).uniform(-1, 1, (1, 30, 17, 2)).astype(np.float32))
    with torch.inference_mode():
        assert torch.equal(model.eval()(x), read_checkpoint(OFFICIAL_COCO).model()(x))


@pytest.mark.parametrize(
    ("widths", "field"), [((3, 3, 3), 27), ((3, 3, 3, 3), 81), ((3, 3, 3, 3, 3), 243), ((1, 1, 1), 1), ((5, 3), 15)]
)
def test_architecture_is_read_from_the_shapes(widths, field):
    config = TemporalConfig(filter_widths=widths, channels=8, joints_in=17, features_in=2)
    with torch.device("meta"):
        state = TemporalModel(config).state_dict()
    inferred = infer_config(state, "meta")
    assert inferred == config and inferred.receptive_field == field


def test_the_full_243_frame_model_has_16_95_million_parameters():
    with torch.device("meta"):
        model = TemporalModel(TemporalConfig())
    state = model.state_dict()
    assert count_parameters(model) == TemporalConfig().parameter_count() == 16_952_371
    assert tuple(state["expand_conv.weight"].shape) == (1024, 34, 3)
    assert tuple(state["layers_conv.6.weight"].shape) == (1024, 1024, 3)
    assert tuple(state["shrink.weight"].shape) == (51, 1024, 1)
    assert infer_config(state, "meta").receptive_field == 243
    mmpose = to_mmpose_state(state, head="keypoint_head")
    assert "backbone.tcn_blocks.3.conv1.0.conv.weight" in mmpose and "keypoint_head.conv.bias" in mmpose


def _save_changed(tmp_path, change) -> Path:
    state = dict(STATE)
    change(state)
    return save_official(tmp_path / "changed.bin", state)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda s: s.pop("layers_bn.1.running_var"), "missing keys 'layers_bn.1.running_var'"),
        (lambda s: s.update({"extra.weight": torch.zeros(2)}), "unexpected keys 'extra.weight'"),
        (
            lambda s: s.update({"layers_bn.2.weight": torch.zeros(9)}),
            r"wrong shapes layers_bn.2.weight \[9\] \(expected \[16\]\)",
        ),
        (lambda s: s.pop("shrink.weight"), "no 'shrink.weight'"),
        (lambda s: s.update({"layers_conv.2.weight": torch.zeros(16, 16, 4)}), "odd"),
    ],
    ids=["missing", "unexpected", "shape", "no-shrink", "even-width"],
)
def test_bad_state_dicts_are_reported_by_name(tmp_path, change, message):
    with pytest.raises(ValidationError, match=message):
        VideoPose3D(weights=_save_changed(tmp_path, change), input_layout="coco17")


def test_unknown_mmpose_keys_are_named(tmp_path):
    state = to_mmpose_state(STATE)
    state["neck.fc.weight"] = torch.zeros(1)
    torch.save({"state_dict": state}, str(tmp_path / "odd.pth"))
    with pytest.raises(ValidationError, match="'neck.fc.weight'"):
        read_checkpoint(tmp_path / "odd.pth")


def test_trajectory_models_are_skipped_and_said(tmp_path):
    state = to_mmpose_state(STATE)
    state["traj_backbone.expand_conv.conv.weight"] = torch.zeros(16, 34, 3)
    torch.save({"state_dict": state}, str(tmp_path / "semi.pth"))
    assert read_checkpoint(tmp_path / "semi.pth").skipped == ("traj_backbone.expand_conv.conv.weight",)


def test_a_file_that_is_no_checkpoint_is_refused(tmp_path):
    torch.save({"weights": torch.zeros(3)}, str(tmp_path / "x.pt"))
    with pytest.raises(ValidationError, match="neither a VideoPose3D checkpoint"):
        read_checkpoint(tmp_path / "x.pt")
    with pytest.raises(MissingWeightsError, match="neither an existing checkpoint file"):
        VideoPose3D(weights=str(tmp_path / "absent.bin"))


# ------------------------------------------------------------------------------------- input layouts


def test_each_checkpoint_declares_its_input_layout(tmp_path):
    assert VideoPose3D(weights=OFFICIAL_COCO).input_layout == COCO17  # catalogue: Detectron COCO model
    assert VideoPose3D(weights=OFFICIAL_CPN).input_layout == H36M17  # catalogue: CPN model, H36M order
    assert VideoPose3D(weights=OFFICIAL_CPN, input_layout="coco17").input_layout == COCO17  # given wins
    plain = save_official(tmp_path / "mine.bin", STATE)
    with pytest.raises(ValidationError, match="pass input_layout"):
        VideoPose3D(weights=plain)
    tagged = save_official(tmp_path / "tagged.bin", STATE, hipkin={"input_layout": "h36m17"})
    assert VideoPose3D(weights=tagged).input_layout == H36M17
    assert {w.name: w.metadata["input_layout"] for w in catalog.CATALOGUE}["videopose3d-sim"] == "coco17"


def test_keypoints_in_another_layout_are_refused():
    lifter = VideoPose3D(weights=OFFICIAL_COCO)
    with pytest.raises(LayoutMismatchError, match="remap them by joint name"):
        lifter.lift(keypoints(H36M17))


# ---------------------------------------------------------------------------------------- processing


def test_normalisation_is_upstreams():
    size = (1920, 1080)
    xy = np.array([[0.0, 0.0], [1920.0, 1080.0], [960.0, 540.0]])
    expected = np.array([[-1.0, -0.5625], [1.0, 0.5625], [0.0, 0.0]])  # y scaled by the width: ±h/w
    assert np.allclose(normalize_screen(xy, size), expected)
    assert np.allclose(image_coordinates(normalize_screen(xy, size), size), xy)


def test_the_lifter_runs_its_network_on_normalised_edge_padded_input():
    kp = keypoints(length=40)
    lifter = VideoPose3D(weights=OFFICIAL_COCO, flip=False)
    x = np.pad(normalize_screen(kp.xy, kp.image_size), ((13, 13), (0, 0), (0, 0)), mode="edge")
    with torch.inference_mode():
        raw = lifter.network(torch.from_numpy(x[None].astype(np.float32)))[0].double().numpy()
    expected = raw - raw[:, :1]
    assert np.allclose(lifter.lift(kp).positions, expected, atol=1e-6)


@pytest.mark.parametrize("length", [1, 5, 26, 27, 100])
def test_output_length_is_input_length(length):
    kp = keypoints(length=length)
    out = VideoPose3D(weights=OFFICIAL_COCO, chunk_frames=7).lift(kp)
    assert len(out) == length and np.isfinite(out.positions).all()
    assert out.layout == H36M17 and out.units == "m" and out.frame == "camera" and out.root_relative
    assert np.array_equal(out.positions[:, 0], np.zeros((length, 3)))
    assert np.array_equal(out.times, kp.times)


def test_chunked_and_whole_sequence_agree():
    kp = keypoints(length=90)
    whole = VideoPose3D(weights=OFFICIAL_COCO).lift(kp).positions
    assert np.allclose(VideoPose3D(weights=OFFICIAL_COCO, chunk_frames=11).lift(kp).positions, whole, atol=1e-6)


def test_flip_averaging_is_mirror_symmetric():
    kp = keypoints(length=50)
    lifter = VideoPose3D(weights=OFFICIAL_COCO)
    poses, poses_of_mirror = lifter.lift(kp).positions, lifter.lift(mirrored(kp)).positions
    unmirrored = poses_of_mirror[:, list(H36M17.flip_permutation())] * np.array([-1.0, 1.0, 1.0])
    assert np.allclose(unmirrored, poses, atol=1e-6)
    plain = VideoPose3D(weights=OFFICIAL_COCO, flip=False)
    assert not np.allclose(plain.lift(kp).positions, poses, atol=1e-4)  # the flip does change the output
    direct = plain.lift(kp).positions
    of_mirror = plain.lift(mirrored(kp)).positions[:, list(H36M17.flip_permutation())] * np.array([-1.0, 1.0, 1.0])
    assert np.allclose(0.5 * (direct + of_mirror), poses, atol=1e-6)


def test_missing_keypoints_are_interpolated_and_marked():
    kp = keypoints(length=60)
    values = kp.values.copy()
    values[20:25] = np.nan  # the whole person missing in frames 20-24
    values[20:25, :, 2] = 0.0
    values[40:43, COCO17.index("left_knee"), :2] = np.nan  # one joint missing
    values[40:43, COCO17.index("left_knee"), 2] = 0.0
    holey = kp.replace(values=values)
    filled, was_missing = fill_missing(holey.xy)
    assert was_missing[20:25].all() and was_missing[40:43, COCO17.index("left_knee")].all()
    assert np.allclose(filled[22], 0.5 * (filled[19] + filled[25]) + (filled[25] - filled[19]) * (3 / 6 - 0.5))
    lifter = VideoPose3D(weights=OFFICIAL_COCO)
    out = lifter.lift(holey)
    expected = lifter.lift(kp.replace(values=np.concatenate([filled, values[..., 2:]], axis=-1)))
    assert np.allclose(out.positions, expected.positions)
    assert np.isfinite(out.positions).all() and (out.scores[20:25] == 0).all() and (out.scores[:20] > 0).all()
    assert (out.scores[40:43] < out.scores[39]).all()
    dropped = VideoPose3D(weights=OFFICIAL_COCO, missing="nan").lift(holey)
    assert np.isnan(dropped.positions[20:25]).all() and np.isfinite(dropped.positions[40:43]).all()


def test_a_joint_never_seen_is_stood_in_for_by_its_mirror_and_said():
    kp = keypoints(length=30)
    values = kp.values.copy()
    values[:, COCO17.index("left_ear"), :2] = np.nan
    values[:, COCO17.index("left_ear"), 2] = 0.0
    with pytest.warns(LiftingWarning, match="left_ear \\(from right_ear\\)"):
        out = VideoPose3D(weights=OFFICIAL_COCO).lift(kp.replace(values=values))
    assert np.isfinite(out.positions).all()


def test_no_keypoints_at_all_gives_nan_poses():
    kp = keypoints(length=10)
    values = np.full_like(kp.values, np.nan)
    values[..., 2] = 0.0
    with pytest.warns(LiftingWarning, match="no keypoint in any frame"):
        out = VideoPose3D(weights=OFFICIAL_COCO).lift(kp.replace(values=values))
    assert np.isnan(out.positions).all() and (out.scores == 0).all()


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"flip": "yes"}, "flip"),
        ({"missing": "zero"}, "missing"),
        ({"chunk_frames": 0}, "chunk_frames"),
        ({"input_layout": "coco18"}, "input_layout"),
    ],
)
def test_bad_parameters_are_named(params, message):
    with pytest.raises(ValidationError, match=message):
        VideoPose3D(weights=OFFICIAL_COCO, **params)


# ---------------------------------------------------------------------------------------------- ONNX


def test_onnx_export_is_verified_and_matches_torch():
    record = json.loads(sidecar(ONNX).read_text())
    assert record["verification"]["passed"] and record["verification"]["max_abs_diff_m"] <= 1e-5
    assert record["input_layout"] == "coco17" and record["receptive_field"] == 27
    kp = keypoints(length=70)
    onnx, torch_lifter = VideoPose3DOnnx(weights=ONNX), VideoPose3D(weights=OFFICIAL_COCO)
    assert np.allclose(onnx.lift(kp).positions, torch_lifter.lift(kp).positions, atol=1e-5)
    short = keypoints(length=4)
    assert np.allclose(onnx.lift(short).positions, torch_lifter.lift(short).positions, atol=1e-5)
    assert export_lifter_onnx(OFFICIAL_COCO, ONNX) == ONNX  # a current export is reused


def test_onnx_stage_exports_a_checkpoint_on_first_use(tmp_path):
    source = save_official(tmp_path / "pretrained_h36m_cpn.bin", STATE)
    lifter = VideoPose3DOnnx(weights=source)
    assert lifter.onnx_file == tmp_path / "pretrained_h36m_cpn.hipkin.onnx" and lifter.input_layout == H36M17


def test_a_changed_or_unverified_export_is_refused(tmp_path):
    copy = tmp_path / "copy.onnx"
    copy.write_bytes(ONNX.read_bytes() + b"\0")
    record = json.loads(sidecar(ONNX).read_text())
    sidecar(copy).write_text(json.dumps(record))
    with pytest.raises(ValidationError, match="the file changed since"):
        VideoPose3DOnnx(weights=copy)
    copy.write_bytes(ONNX.read_bytes())
    record["verification"]["passed"] = False
    sidecar(copy).write_text(json.dumps(record))
    with pytest.raises(ValidationError, match="not verified against torch"):
        VideoPose3DOnnx(weights=copy)
    sidecar(copy).unlink()
    with pytest.raises(ValidationError, match="missing or not a"):
        VideoPose3DOnnx(weights=copy)


def test_onnx_stage_runs_without_torch():
    script = textwrap.dedent(
        f"""
        import sys, numpy as np

        class Block:
            def find_spec(self, name, path=None, target=None):
                if name == "torch" or name.startswith("torch."):
                    raise ImportError("torch blocked")

        sys.meta_path.insert(0, Block())
        from hipkin_core.testing import data
        from hipkin_plugins.lifters.videopose3d_onnx import VideoPose3DOnnx
        kp, _ = data.example_keypoints2d("coco17", length=40)
        out = VideoPose3DOnnx(weights={str(ONNX)!r}).lift(kp)
        assert len(out) == 40 and np.isfinite(out.positions).all()
        assert "torch" not in sys.modules
        print("ok")
        """
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-2000:]
