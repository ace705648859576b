"""The native ViTPose network and its checkpoints: architectures, parameter counts (ViTPose-B =
89,993,745 as mmpose counts it), key names of both published layouts, random-weight save/load round
trips (small and base on disk, large and huge on the meta device), the position embedding of each
layout, and checkpoints that do not fit, reported by name."""

from __future__ import annotations

import re

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the native ViTPose network needs torch: pip install 'hipkin[vision]'")

from hipkin_core.errors import ValidationError  # noqa: E402
from hipkin_plugins.pose2d import vitpose_checkpoint as ckpt  # noqa: E402
from hipkin_plugins.pose2d.vitpose_arch import VitPoseArchitecture  # noqa: E402
from hipkin_plugins.pose2d.vitpose_model import build_model, parameter_count, random_init, run_heatmaps  # noqa: E402

TINY = VitPoseArchitecture(embed_dim=32, depth=2, heads=2, deconv_channels=16)


def _expected_count(arch: VitPoseArchitecture, pos_tokens: int = 192) -> int:
    """Parameters from the architecture alone (mmpose's modules, counted by hand)."""
    d, ff, k = arch.embed_dim, arch.feedforward, arch.num_keypoints
    layer = 2 * d + (3 * d * d + 3 * d) + (d * d + d) + 2 * d + (d * ff + ff) + (ff * d + d)
    backbone = (3 * 16 * 16 * d + d) + pos_tokens * d + arch.depth * layer + 2 * d
    c = arch.deconv_channels
    head = d * c * 16 + 2 * c + c * c * 16 + 2 * c + c * k + k if arch.head == "classic" else d * k * 9 + k
    return backbone + head


def _crops(count: int = 2, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).standard_normal((count, 3, 256, 192)).astype(np.float32)


@pytest.fixture(scope="module")
def small():
    return build_model("small", seed=3)


def test_vitpose_b_has_mmposes_parameter_count():
    model = build_model("base", device="meta")
    assert parameter_count(model) == 89_993_745  # mmpose 1.3.2's td-hm_ViTPose-base, random weights
    assert len(model.state_dict()) == 163
    original = ckpt.in_layout(build_model(TINY), ckpt.ORIGINAL)
    assert original["backbone.pos_embed"].shape == (1, 193, 32)  # the ViTPose repository keeps the class entry


@pytest.mark.parametrize("size", ["small", "base", "large", "huge"])
def test_published_sizes_build_on_the_meta_device(size):
    arch = VitPoseArchitecture.of_size(size)
    model = build_model(size, device="meta")
    assert parameter_count(model) == _expected_count(arch)
    state = model.state_dict()
    d = arch.embed_dim
    assert len(state) == 5 + 12 * arch.depth + 14  # embedding + final norm, layers, classic head (BN buffers too)
    assert state["backbone.patch_embed.projection.weight"].shape == (d, 3, 16, 16)
    assert state["backbone.pos_embed"].shape == (1, 192, d)
    last = arch.depth - 1
    assert state[f"backbone.layers.{last}.attn.qkv.weight"].shape == (3 * d, d)
    assert state[f"backbone.layers.{last}.ffn.layers.0.0.weight"].shape == (4 * d, d)
    assert state[f"backbone.layers.{last}.ffn.layers.1.weight"].shape == (d, 4 * d)
    assert state["head.deconv_layers.0.weight"].shape == (d, 256, 4, 4)
    assert state["head.deconv_layers.4.running_var"].shape == (256,)
    assert state["head.final_layer.weight"].shape == (17, 256, 1, 1)
    # the original layout's names and shapes for the same model
    original = ckpt.to_original({k: v for k, v in state.items()})
    assert original["backbone.pos_embed"].shape == (1, 193, d)
    assert original[f"backbone.blocks.{last}.mlp.fc2.weight"].shape == (d, 4 * d)
    assert {"backbone.patch_embed.proj.weight", "backbone.last_norm.bias", "keypoint_head.final_layer.weight"} <= set(
        original
    )
    assert not [k for k in original if k.startswith(("backbone.layers.", "head.", "backbone.ln1"))]
    assert ckpt.check_fits(model, original) is not None  # names and shapes fit, nothing loaded
    assert ckpt.infer_architecture(original) == arch


def test_simple_head_shapes_and_count():
    arch = VitPoseArchitecture(embed_dim=32, depth=2, heads=2, head="simple")
    model = random_init(build_model(arch))
    assert run_heatmaps(model, _crops(1)).shape == (1, 17, 64, 48)
    assert parameter_count(model) == _expected_count(arch)
    state = ckpt.in_layout(model, ckpt.ORIGINAL)
    assert state["keypoint_head.final_layer.weight"].shape == (17, 32, 3, 3)
    assert not [k for k in state if "deconv" in k]
    assert ckpt.infer_architecture(state, heads=2) == arch


@pytest.fixture(scope="module")
def base():
    return build_model("base", seed=5)


@pytest.mark.parametrize("size", ["small", "base"])
@pytest.mark.parametrize("layout", [ckpt.ORIGINAL, ckpt.MMPOSE])
def test_random_weights_round_trip_through_a_file(size, layout, tmp_path, request):
    model = request.getfixturevalue(size)
    path = ckpt.save_checkpoint(model, tmp_path / f"{size}.pth", layout)
    state = ckpt.read_checkpoint(path)
    assert ckpt.detect_layout(state) == layout
    arch = ckpt.infer_architecture(state)
    assert arch.size_name() == size
    loaded = ckpt.load_weights(build_model(arch, seed=99), state).state_dict()
    expected = model.state_dict()
    assert set(loaded) == set(expected)
    different = [k for k in expected if not torch.equal(loaded[k], expected[k])]
    assert not different, f"{len(different)} tensors changed on the way, e.g. {different[:3]}"


def test_original_and_mmpose_layouts_convert_both_ways(small):
    crops = _crops()
    expected = run_heatmaps(small, crops)
    there = ckpt.in_layout(small, ckpt.ORIGINAL)
    back = ckpt.to_native(there)
    assert set(back) == set(small.state_dict())
    from_original = ckpt.load_weights(build_model("small"), there)
    from_mmpose = ckpt.load_weights(build_model("small"), back, ckpt.MMPOSE)
    for model in (from_original, from_mmpose):
        np.testing.assert_allclose(run_heatmaps(model, crops), expected, atol=1e-5, rtol=0)


def test_each_layout_reads_its_position_embedding_as_its_own_code_does():
    model = random_init(build_model(TINY), seed=1)
    state = ckpt.in_layout(model, ckpt.ORIGINAL)
    with_class = torch.randn(1, 193, 32)
    state["backbone.pos_embed"] = with_class
    # ViTPose repository: x + pos[:, 1:] + pos[:, :1] (the class entry is added to every token)
    loaded = ckpt.load_weights(build_model(TINY), state)
    torch.testing.assert_close(loaded.backbone.pos_embed.data, with_class[:, 1:] + with_class[:, :1])
    # mmpretrain's _prepare_pos_embed drops the class entry of a 193-long embedding
    native = ckpt.to_native(state)
    native["backbone.pos_embed"] = with_class
    loaded = ckpt.load_weights(build_model(TINY), native, ckpt.MMPOSE)
    torch.testing.assert_close(loaded.backbone.pos_embed.data, with_class[:, 1:])


def test_state_dict_wrapper_and_module_prefix_are_accepted(tmp_path):
    model = random_init(build_model(TINY), seed=2)
    wrapped = {"meta": {"epoch": 210}, "state_dict": {f"module.{k}": v for k, v in model.state_dict().items()}}
    path = tmp_path / "wrapped.pth"
    torch.save(wrapped, path)
    state = ckpt.read_checkpoint(path)
    assert all(not k.startswith("module.") for k in state)
    loaded = ckpt.load_mmpose_state_dict(build_model(TINY), wrapped["state_dict"])
    crops = _crops(1)
    np.testing.assert_allclose(run_heatmaps(loaded, crops), run_heatmaps(model, crops), atol=1e-6, rtol=0)


@pytest.mark.parametrize("legacy", [False, True])
def test_mmengine_meta_with_numpy_arrays_loads_but_other_objects_do_not(tmp_path, legacy):
    model = build_model(TINY, seed=2)
    meta = {"dataset_meta": {"sigmas": np.array([0.026, 0.025], np.float32), "weight": np.float64(1.5)}}
    path = tmp_path / "published.pth"  # publish_model writes the legacy (non-zip) format
    torch.save({"meta": meta, "state_dict": model.state_dict()}, path, _use_new_zipfile_serialization=not legacy)
    assert set(ckpt.read_checkpoint(path)) == set(model.state_dict())
    torch.save({"meta": {"sampler": np.random.RandomState(0)}, "state_dict": model.state_dict()}, path)
    with pytest.raises(ValidationError, match="refused by safe loading"):
        ckpt.read_checkpoint(path)


def test_missing_batchnorm_counters_are_tolerated():
    model = random_init(build_model(TINY), seed=2)
    state = {k: v for k, v in ckpt.in_layout(model, ckpt.ORIGINAL).items() if not k.endswith("num_batches_tracked")}
    ckpt.load_weights(build_model(TINY), state)


def _fails(state, pattern: str, model=None):
    with pytest.raises(ValidationError, match=pattern):
        ckpt.load_weights(model if model is not None else build_model(TINY), state, source="ckpt.pth")


def test_checkpoints_that_do_not_fit_are_reported_by_name():
    good = ckpt.in_layout(random_init(build_model(TINY)), ckpt.ORIGINAL)
    extra = {**good, "backbone.blocks.0.attn.relative_position_bias_table": torch.zeros(3)}
    _fails(extra, r"ckpt\.pth \(vitpose-original layout\).*1 unexpected key\(s\): backbone\.layers\.0\.attn\.relative")
    lacking = {k: v for k, v in good.items() if k != "backbone.blocks.1.mlp.fc2.bias"}
    _fails(lacking, r"1 missing key\(s\): backbone\.layers\.1\.ffn\.layers\.1\.bias")
    wrong = {**good, "keypoint_head.final_layer.weight": torch.zeros(16, 16, 1, 1)}
    _fails(wrong, re.escape("head.final_layer.weight: found [16, 16, 1, 1], expected [17, 16, 1, 1]"))
    deeper = build_model(TINY.model_copy(update={"depth": 3}))
    _fails(good, r"does not fit ViTPose \(D=32, depth 3.*missing key\(s\): backbone\.layers\.2\.", deeper)


def test_not_a_vitpose_or_a_mix_of_layouts_is_refused():
    with pytest.raises(ValidationError, match="not a ViTPose checkpoint.*found conv1.weight"):
        ckpt.detect_layout({"conv1.weight": torch.zeros(1)}, "resnet.pth")
    mixed = {"backbone.blocks.0.norm1.weight": torch.zeros(1), "head.final_layer.weight": torch.zeros(1)}
    with pytest.raises(ValidationError, match="keys of both ViTPose layouts"):
        ckpt.detect_layout(mixed)
    with pytest.raises(ValidationError, match="entry 'x' is a str, expected a tensor"):
        ckpt.unwrap({"x": "text"})
    with pytest.raises(ValidationError, match="expected a state dict"):
        ckpt.unwrap([1, 2])


def test_heads_are_needed_for_an_unpublished_width():
    state = ckpt.in_layout(build_model(TINY, device="meta"), ckpt.MMPOSE)
    with pytest.raises(ValidationError, match="width 32 and depth 2 are no published ViTPose size; pass the number"):
        ckpt.infer_architecture(state)
    assert ckpt.infer_architecture(state, heads=2) == TINY


def test_architectures_are_validated():
    with pytest.raises(ValidationError, match="embed_dim 30 is not a multiple of heads 4"):
        VitPoseArchitecture.parse({"embed_dim": 30, "depth": 1, "heads": 4})
    with pytest.raises(ValidationError, match="expected one of small, base, large, huge, found 'giant'"):
        VitPoseArchitecture.of_size("giant")
    assert TINY.grid_hw == (16, 12) and TINY.heatmap_size_hw == (64, 48)


def test_random_weights_are_reproducible_and_leave_the_global_generator_alone():
    torch.manual_seed(123)
    before = torch.random.get_rng_state()
    a = build_model(TINY, seed=7).state_dict()
    assert torch.equal(torch.random.get_rng_state(), before)
    b = random_init(build_model(TINY), seed=7).state_dict()
    c = build_model(TINY, seed=8).state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not torch.equal(a["backbone.layers.0.attn.qkv.weight"], c["backbone.layers.0.attn.qkv.weight"])


def _repository_forward(state: dict, x: torch.Tensor, heads: int) -> torch.Tensor:
    """The ViTPose repository's forward (``ViT.forward_features`` + ``TopdownHeatmapSimpleHead``), written
    out in functional torch from its original-layout state dict: an independent reference."""
    import torch.nn.functional as F

    def ln(t, name):
        return F.layer_norm(t, t.shape[-1:], state[f"{name}.weight"], state[f"{name}.bias"], eps=1e-6)

    def fc(t, name):
        return F.linear(t, state[f"{name}.weight"], state[f"{name}.bias"])

    p = F.conv2d(x, state["backbone.patch_embed.proj.weight"], state["backbone.patch_embed.proj.bias"], 16, 2)
    batch, dim, rows, cols = p.shape
    t = p.flatten(2).transpose(1, 2)
    pos = state["backbone.pos_embed"]
    t = t + pos[:, 1:] + pos[:, :1]
    depth = len({k.split(".")[2] for k in state if k.startswith("backbone.blocks.")})
    for i in range(depth):
        block = f"backbone.blocks.{i}"
        qkv = fc(ln(t, f"{block}.norm1"), f"{block}.attn.qkv").reshape(batch, -1, 3, heads, dim // heads)
        q, k, v = qkv.permute(2, 0, 3, 1, 4)
        attention = ((q * (dim // heads) ** -0.5) @ k.transpose(-2, -1)).softmax(dim=-1)
        t = t + fc((attention @ v).transpose(1, 2).reshape(batch, -1, dim), f"{block}.attn.proj")
        t = t + fc(F.gelu(fc(ln(t, f"{block}.norm2"), f"{block}.mlp.fc1")), f"{block}.mlp.fc2")
    out = ln(t, "backbone.last_norm").permute(0, 2, 1).reshape(batch, -1, rows, cols)
    for conv, norm in ((0, 1), (3, 4)):
        head = "keypoint_head.deconv_layers"
        out = F.conv_transpose2d(out, state[f"{head}.{conv}.weight"], stride=2, padding=1)
        bn = {key: state[f"{head}.{norm}.{key}"] for key in ("weight", "bias", "running_mean", "running_var")}
        out = F.relu(F.batch_norm(out, bn["running_mean"], bn["running_var"], bn["weight"], bn["bias"], False))
    return F.conv2d(out, state["keypoint_head.final_layer.weight"], state["keypoint_head.final_layer.bias"])


def test_native_model_computes_what_the_vitpose_repository_computes():
    arch = VitPoseArchitecture(embed_dim=48, depth=2, heads=4, deconv_channels=16)
    state = ckpt.in_layout(build_model(arch, seed=4), ckpt.ORIGINAL)
    generator = torch.Generator().manual_seed(0)
    state["backbone.pos_embed"] = torch.randn(1, 193, 48, generator=generator) * 0.5  # a class entry that matters
    for name in ("running_mean", "running_var"):  # BatchNorm statistics that matter
        for index in (1, 4):
            state[f"keypoint_head.deconv_layers.{index}.{name}"] = torch.rand(16, generator=generator) + 0.5
    crops = torch.from_numpy(_crops(2))
    expected = _repository_forward(state, crops, heads=4)
    found = run_heatmaps(ckpt.load_weights(build_model(arch, seed=None), state), crops.numpy())
    np.testing.assert_allclose(found, expected.numpy(), atol=1e-5, rtol=1e-4)
