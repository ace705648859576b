"""The ONNX ViTPose stages (``vitpose-*-onnx``): the pose2d contract kit, export verified against torch
and cached, fp32 = torch, the dynamic int8 variant against fp32, inference with torch blocked, and files
of the wrong size refused.

Random weights only (no trained checkpoint is available offline): fp32 must match torch tightly; for
int8 only the heatmaps' agreement with fp32 is checked — with random weights the heatmaps are flat and
noise-like, so how far int8 moves the keypoints says nothing about trained models.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

pytest.importorskip("onnxruntime", reason="the ONNX ViTPose stages need onnxruntime")
pytest.importorskip("cv2", reason="ViTPose's crops need OpenCV")
torch = pytest.importorskip("torch", reason="exporting ViTPose to ONNX needs torch: pip install 'hipkin[vision]'")
pytest.importorskip("onnx", reason="exporting ViTPose to ONNX needs onnx")

from hipkin_core.errors import ValidationError  # noqa: E402
from hipkin_core.testing import data, parametrize_with_checks  # noqa: E402
from hipkin_plugins.pose2d import vitpose_export  # noqa: E402
from hipkin_plugins.pose2d.vitpose import VitPoseSmall  # noqa: E402
from hipkin_plugins.pose2d.vitpose_model import build_model  # noqa: E402
from hipkin_plugins.pose2d.vitpose_onnx import VitPoseBaseOnnx, VitPoseSmallOnnx, export_vitpose_onnx  # noqa: E402

#: Exported on first use into this run's weights cache (tests/conftest.py); the flip test off only to
#: keep the kit quick on two cores.
ONNX_SMALL = VitPoseSmallOnnx(weights="random", seed=1, flip_test=False)
BOXES = np.array([[40.0, 30.0, 60.0, 104.0], [100.0, 20.0, 180.0, 70.0]])
#: The kit's synthetic walker, first frame (144x192 RGB).
FRAME = next(iter(data.example_video()[0])).image


@parametrize_with_checks([ONNX_SMALL])
def test_vitpose_onnx_keeps_the_pose2d_contract(plugin, check):
    check(plugin)


@pytest.fixture(scope="module")
def fp32():
    return export_vitpose_onnx("small", "random", seed=1)


@pytest.fixture(scope="module")
def int8(fp32):
    return export_vitpose_onnx("small", fp32, precision="int8")


def test_export_is_verified_stamped_and_cached(fp32):
    assert fp32 == ONNX_SMALL.onnx_file and fp32.name == "vitpose-small-random-seed1.fp32.onnx"
    stamp = fp32.stat().st_mtime_ns
    assert export_vitpose_onnx("small", "random", seed=1) == fp32 and fp32.stat().st_mtime_ns == stamp
    session = ONNX_SMALL._session()
    meta = session.get_modelmeta().custom_metadata_map
    assert float(meta[vitpose_export.CHECK_KEY]) <= vitpose_export.TOLERANCE
    assert '"embed_dim":384' in meta[vitpose_export.ARCH_KEY] and "seed 1" in meta[vitpose_export.SOURCE_KEY]
    assert [i.shape for i in session.get_inputs()] == [["batch", 3, 256, 192]]  # dynamic batch


def test_fp32_keypoints_match_torch():
    torch_stage = VitPoseSmall(weights="random", seed=1)  # flip test on, as by default
    onnx_stage = VitPoseSmallOnnx(weights="random", seed=1)
    expected, found = torch_stage.estimate(FRAME, BOXES), onnx_stage.estimate(FRAME, BOXES)
    np.testing.assert_allclose(found[..., :2], expected[..., :2], atol=0.01, rtol=0)
    np.testing.assert_allclose(found[..., 2], expected[..., 2], atol=1e-4, rtol=0)


def test_int8_heatmaps_follow_fp32(fp32, int8):
    assert int8.stat().st_size < 0.4 * fp32.stat().st_size  # int8 weights for the linear layers
    quantised = VitPoseSmallOnnx(weights=fp32, precision="int8", seed=1, flip_test=False)
    assert quantised.onnx_file == int8
    from hipkin_plugins.pose2d import vitpose_preprocess as pre

    inputs = pre.normalise(np.stack([pre.warp(FRAME, pre.center_scale(box)) for box in BOXES]))
    a, b = ONNX_SMALL.heatmaps(inputs), quantised.heatmaps(inputs)
    correlation = np.corrcoef(a.ravel(), b.ravel())[0, 1]
    assert correlation > 0.9, correlation
    out = quantised.estimate(FRAME, BOXES)
    assert out.shape == (2, 17, 3) and np.isfinite(out).all()


def test_inference_needs_no_torch(fp32, int8, tmp_path):
    np.save(tmp_path / "frame.npy", FRAME)
    code = textwrap.dedent(f"""
        import importlib.abc, sys
        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] == "torch":
                    raise ImportError("blocked: " + name)
        sys.meta_path.insert(0, Block())
        import numpy as np
        from hipkin_plugins.pose2d.vitpose_onnx import VitPoseSmallOnnx
        frame = np.load({str(tmp_path / "frame.npy")!r})
        for path in ({str(fp32)!r}, {str(int8)!r}):
            out = VitPoseSmallOnnx(weights=path, flip_test=False).estimate(frame, np.array([[40., 30., 60., 104.]]))
            assert out.shape == (1, 17, 3) and np.isfinite(out).all()
        assert "torch" not in sys.modules
        print("OK-NO-TORCH")
    """)
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0 and "OK-NO-TORCH" in result.stdout, result.stderr


def test_a_file_of_another_size_is_refused(fp32):
    with pytest.raises(ValidationError, match="width 384 and depth 12 \\(small\\); expected ViTPose-base"):
        VitPoseBaseOnnx(weights=fp32).estimate(FRAME, BOXES)
    with pytest.raises(ValidationError, match="precision: expected one of fp32, int8"):
        VitPoseSmallOnnx(weights="random", precision="fp16")


def test_vitpose_h_is_too_large_for_one_onnx_file(tmp_path):
    with pytest.raises(ValidationError, match=r"fp32 weights \(2.55 GB\) exceed the 2 GB"):
        vitpose_export.export_onnx(build_model("huge", device="meta"), tmp_path / "huge.onnx")
    assert not list(tmp_path.iterdir())
