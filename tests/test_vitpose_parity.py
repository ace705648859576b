"""hipkin's native ViTPose against the real mmpose 1.3.2 (golden fixtures, made once by
``tests/fixtures/vitpose_mmpose/make_fixtures.py`` in an OpenMMLab venv; CI never installs that stack).

The weights are rebuilt from their recipe (``recipe.py``) from the key names and shapes of mmpose's own
state dict, so the first check is that the native model, written in mmpose 1.x's layout, has exactly
those keys and shapes. Then, per variant (a two-layer ViT with the classic head, ViTPose-S with the
simple head, ViTPose-B with the classic head): the network input of both boxes (one cut by the image
edge), the head's heatmaps, the flip-tested heatmaps, and the keypoints and scores in image pixels with
the flip test off and on — through the functions and through the stage, from a checkpoint file in each
published layout.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the native ViTPose needs torch (the vision extra)")
pytest.importorskip("cv2", reason="ViTPose's crops use OpenCV (the vision or video extra)")

from hipkin_plugins.pose2d import vitpose_checkpoint as checkpoint  # noqa: E402
from hipkin_plugins.pose2d.vitpose_arch import VitPoseArchitecture  # noqa: E402
from hipkin_plugins.pose2d.vitpose_decode import decode, flip_test, heatmap_maximum  # noqa: E402
from hipkin_plugins.pose2d.vitpose_model import build_model, run_heatmaps  # noqa: E402
from hipkin_plugins.pose2d.vitpose_preprocess import crop_to_image, preprocess  # noqa: E402

FIXTURES = Path(__file__).parent / "fixtures" / "vitpose_mmpose"
sys.path.insert(0, str(FIXTURES))
from recipe import VARIANTS, state_dict_arrays  # noqa: E402

GOLDEN = np.load(FIXTURES / "vitpose_mmpose.npz")
META = json.loads((FIXTURES / "vitpose_mmpose.json").read_text())
IMAGE, BOXES = GOLDEN["image"], GOLDEN["boxes"]
HEATMAP_ATOL = 1e-4  # the bound; float32 sums in a different order differ by ~1e-6
# Keypoints in image pixels (the crop's ~4 px per heatmap pixel): even a DARK step under one heatmap pixel
# turns the heatmaps' ~1e-7 float noise (summation order varies with threads and load) into up to ~4e-3 px
# on random weights' flat peaks (measured); the decoding itself is checked exactly on mmpose's own heatmaps.
PIXEL_ATOL = 1e-2


def _architecture(name: str) -> VitPoseArchitecture:
    dims, layers, heads, head = VARIANTS[name]
    return VitPoseArchitecture(embed_dim=dims, depth=layers, heads=heads, head=head)


def _mmpose_shapes(name: str) -> dict[str, tuple[int, ...]]:
    return {key: tuple(shape) for key, shape in META["variants"][name]["state_dict"].items()}


def _state(name: str) -> dict[str, torch.Tensor]:
    return {key: torch.from_numpy(value) for key, value in state_dict_arrays(_mmpose_shapes(name)).items()}


_MODELS: dict[str, object] = {}


def _model(name: str):
    if name not in _MODELS:
        model = build_model(_architecture(name), seed=None)
        _MODELS[name] = checkpoint.load_mmpose_state_dict(model, _state(name))
    return _MODELS[name]


def _inputs() -> tuple[np.ndarray, list]:
    pairs = [preprocess(IMAGE, box) for box in BOXES]
    return np.stack([inputs for inputs, _ in pairs]), [crop for _, crop in pairs]


def _golden(name: str, key: str) -> np.ndarray:
    return GOLDEN[f"{name}/{key}"]


def test_fixture_provenance():
    assert META["mmpose"] == "1.3.2" and set(META["variants"]) == set(VARIANTS)


@pytest.mark.parametrize("name", list(VARIANTS))
def test_mmpose_layout_keys_and_shapes_are_mmposes(name):
    model = build_model(_architecture(name), device="meta")
    ours = {key: tuple(value.shape) for key, value in checkpoint.in_layout(model, checkpoint.MMPOSE).items()}
    assert ours == _mmpose_shapes(name)


def test_network_input_matches_mmposes_pipeline():
    inputs, _ = _inputs()
    for name in VARIANTS:  # the same crops for every variant (a check of the fixtures, too)
        np.testing.assert_allclose(inputs[:, :, ::8, ::8], _golden(name, "inputs_sub8"), atol=1e-4)
        np.testing.assert_allclose(inputs.sum(axis=(2, 3)), _golden(name, "inputs_sum"), rtol=1e-5, atol=1e-2)


@pytest.mark.parametrize("name", list(VARIANTS))
def test_heatmaps_match_mmpose(name):
    model = _model(name)
    inputs, _ = _inputs()
    raw = np.asarray(run_heatmaps(model, inputs))
    np.testing.assert_allclose(raw[0], _golden(name, "raw_heatmaps0"), atol=HEATMAP_ATOL)
    flipped = flip_test(lambda batch: np.asarray(run_heatmaps(model, batch)), inputs)
    np.testing.assert_allclose(flipped[0], _golden(name, "flip_heatmaps0"), atol=HEATMAP_ATOL)


def _native_keypoints(name: str, flip: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Keypoints (2, 17, 2) in image pixels, scores, and the DARK step of each (heatmap pixels)."""
    model = _model(name)
    inputs, crops = _inputs()

    def run(batch):
        return np.asarray(run_heatmaps(model, batch))

    heatmaps = flip_test(run, inputs) if flip else run(inputs)
    located, scores = decode(heatmaps)
    steps = np.abs(located - heatmap_maximum(heatmaps)[0]).max(axis=-1)
    keypoints = np.stack([crop_to_image(xy, crop, heatmaps.shape[:1:-1]) for xy, crop in zip(located, crops)])
    return keypoints, scores, steps


@pytest.mark.parametrize("name", list(VARIANTS))
def test_decoding_of_mmposes_own_heatmaps_is_mmposes(name):
    """The decoding alone, on the very heatmaps mmpose decoded (the first box, flip test on)."""
    _, crops = _inputs()
    heatmaps = _golden(name, "flip_heatmaps0")[None]
    located, scores = decode(heatmaps)
    keypoints = crop_to_image(located[0], crops[0], heatmaps.shape[:1:-1])
    np.testing.assert_allclose(keypoints, _golden(name, "flip_keypoints")[0], atol=1e-6)
    np.testing.assert_allclose(scores[0], _golden(name, "flip_scores")[0], atol=1e-6)


@pytest.mark.parametrize("name", list(VARIANTS))
@pytest.mark.parametrize("flip", [False, True], ids=["noflip", "flip"])
def test_keypoints_match_mmpose(name, flip):
    """Where the DARK step is a refinement (under one heatmap pixel, as on a trained model's peaks) the
    keypoints agree to PIXEL_ATOL. Random weights also make flat or saddle-shaped maxima whose Newton step
    runs tens of heatmap pixels: there the ~1e-7 float differences of the heatmaps are amplified, so such
    keypoints are held to 0.5 % of the step's length instead (measured: at most 0.2 %)."""
    keypoints, scores, steps = _native_keypoints(name, flip)
    tag = "flip" if flip else "noflip"
    golden = _golden(name, f"{tag}_keypoints")
    error = np.abs(keypoints - golden).max(axis=-1)
    refined = steps <= 1.0
    assert refined.sum() >= 4, f"too few well-conditioned keypoints to compare ({refined.sum()})"
    assert error[refined].max() <= PIXEL_ATOL, f"refined keypoints off by {error[refined].max():.2e} px"
    pixels_per_heatmap_pixel = 256 * 1.25 / 64 * 1.5  # a bound on the crops' scale here
    bound = PIXEL_ATOL + 0.005 * steps * pixels_per_heatmap_pixel
    assert (error <= bound).all(), f"keypoints off by {error.max():.3f} px (DARK steps up to {steps.max():.1f})"
    np.testing.assert_allclose(scores, _golden(name, f"{tag}_scores"), atol=HEATMAP_ATOL)


@pytest.mark.parametrize(
    "name,size,layout",
    [
        ("small-simple", "small", checkpoint.MMPOSE),
        ("small-simple", "small", checkpoint.ORIGINAL),
        ("base-classic", "base", checkpoint.ORIGINAL),  # the original layout's 193-token position embedding
    ],
)
def test_stage_from_checkpoint_file_is_the_checked_functions(tmp_path, name, size, layout):
    """The registered stage, reading a checkpoint file of either published layout, gives what the
    functions checked against mmpose above give (and mmpose's scores, clipped to [0, 1])."""
    from hipkin_core.plugins import Registry

    path = checkpoint.save_checkpoint(_model(name), tmp_path / f"vitpose-{name}.pth", layout=layout)
    stage = Registry.from_entry_points().get("pose2d", f"vitpose-{size}", weights=path, max_dark_step=None)
    for flip in (False, True):
        stage.flip_test = flip
        found = stage.estimate(IMAGE.copy(), BOXES)
        keypoints, _, _ = _native_keypoints(name, flip)
        np.testing.assert_allclose(found[..., :2], keypoints, atol=1e-4)
        tag = "flip" if flip else "noflip"  # a stage's scores are confidences: the heatmap maxima clipped to [0, 1]
        expected_scores = np.clip(_golden(name, f"{tag}_scores"), 0.0, 1.0)
        np.testing.assert_allclose(found[..., 2], expected_scores, atol=HEATMAP_ATOL)
