"""The torch TemporalModel against an independent float64 numpy forward of VideoPose3D's network.

The reference below is written from the model's description (Pavllo et al., CVPR 2019, and upstream's
``common/model.py`` read for the formula, not copied): an expand convolution of width ``w_0`` without
bias, then per further width ``w_i`` a block — a convolution of width ``w_i`` dilated by the product of
the earlier widths, a 1×1 convolution, each followed by BatchNorm, ReLU and dropout — whose input is
added back as a residual: the centre frame of each output's window, or for a causal model its last
frame; then a 1×1 ``shrink`` convolution with bias to ``joints × 3``. The parameters are drawn here in
numpy under upstream's names and loaded into the torch model, so a wrong name, a wrong layer order, a
wrong dilation or a residual sliced at the wrong offset all change the output.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the videopose3d network needs torch: pip install 'hipkin[vision]'")

from hipkin_plugins.lifters.architecture import TemporalConfig  # noqa: E402
from hipkin_plugins.lifters.model import TemporalModel  # noqa: E402

BN_EPS = 1e-5  # torch's BatchNorm1d default, as upstream uses it
WIDTHS = [(3, 3, 3), (3, 3, 3, 3), (5, 3), (3, 5, 3)]


def reference_params(widths: tuple[int, ...], joints: int, features: int, channels: int, seed: int) -> dict:
    """Random parameters under upstream's ``model_pos`` names (float64), BN statistics included."""
    rng = np.random.default_rng(seed)

    def conv(out: int, inp: int, width: int) -> np.ndarray:
        return rng.normal(0.0, 1.0 / math.sqrt(inp * width), (out, inp, width))

    def norm(prefix: str) -> dict:
        return {
            f"{prefix}.weight": rng.uniform(0.5, 1.5, channels),
            f"{prefix}.bias": rng.uniform(-0.2, 0.2, channels),
            f"{prefix}.running_mean": rng.uniform(-0.3, 0.3, channels),
            f"{prefix}.running_var": rng.uniform(0.4, 1.6, channels),
        }

    params = {"expand_conv.weight": conv(channels, joints * features, widths[0]), **norm("expand_bn")}
    for block, width in enumerate(widths[1:]):
        params[f"layers_conv.{2 * block}.weight"] = conv(channels, channels, width)
        params[f"layers_conv.{2 * block + 1}.weight"] = conv(channels, channels, 1)
        params.update(norm(f"layers_bn.{2 * block}"))
        params.update(norm(f"layers_bn.{2 * block + 1}"))
    params["shrink.weight"] = conv(17 * 3, channels, 1) * 0.5
    params["shrink.bias"] = rng.uniform(-0.1, 0.1, 17 * 3)
    return params


def load_into(model: TemporalModel, params: dict) -> TemporalModel:
    state = {name: torch.from_numpy(value).float() for name, value in params.items()}
    for name, value in model.state_dict().items():
        if name.endswith("num_batches_tracked"):
            state[name] = value
    model.load_state_dict(state, strict=True)
    return model


def dilated_conv(x: np.ndarray, weight: np.ndarray, dilation: int) -> np.ndarray:
    """Valid 1D convolution over time (cross-correlation, as torch and upstream): x (B, T, C_in),
    weight (C_out, C_in, K) → (B, T − (K − 1)·dilation, C_out)."""
    taps = weight.shape[2]
    out_frames = x.shape[1] - (taps - 1) * dilation
    return sum(x[:, k * dilation : k * dilation + out_frames] @ weight[:, :, k].T for k in range(taps))


def reference_forward(
    params: dict,
    widths: tuple[int, ...],
    x: np.ndarray,
    *,
    causal: bool,
    batch_statistics: bool = False,
    masks: list[np.ndarray] | None = None,
) -> np.ndarray:
    """(B, T, J, F) → (B, T − receptive field + 1, 17, 3). ``batch_statistics``: BN normalises with the
    batch's own mean and (biased) variance, as in training; ``masks``: the dropout multipliers to apply,
    in order (None: dropout is the identity, as at inference)."""
    drops = iter(masks) if masks is not None else None

    def bn(h: np.ndarray, prefix: str) -> np.ndarray:
        if batch_statistics:
            mean, var = h.mean(axis=(0, 1)), h.var(axis=(0, 1))
        else:
            mean, var = params[f"{prefix}.running_mean"], params[f"{prefix}.running_var"]
        return (h - mean) / np.sqrt(var + BN_EPS) * params[f"{prefix}.weight"] + params[f"{prefix}.bias"]

    def unit(h: np.ndarray, prefix: str) -> np.ndarray:
        h = np.maximum(bn(h, prefix), 0.0)
        return h * next(drops) if drops is not None else h

    batch, frames = x.shape[:2]
    h = x.reshape(batch, frames, -1).astype(np.float64)
    h = unit(dilated_conv(h, params["expand_conv.weight"], 1), "expand_bn")
    dilation = widths[0]
    for block, width in enumerate(widths[1:]):
        span = (width - 1) * dilation  # frames one output of this block looks across
        kept = h.shape[1] - span
        start = span if causal else span // 2  # the last frame of each window, or its centre
        residual = h[:, start : start + kept]
        h = unit(dilated_conv(h, params[f"layers_conv.{2 * block}.weight"], dilation), f"layers_bn.{2 * block}")
        h = unit(dilated_conv(h, params[f"layers_conv.{2 * block + 1}.weight"], 1), f"layers_bn.{2 * block + 1}")
        h = residual + h
        dilation *= width
    h = dilated_conv(h, params["shrink.weight"], 1) + params["shrink.bias"]
    return h.reshape(batch, h.shape[1], 17, 3)


def _case(widths: tuple[int, ...], causal: bool, dropout: float = 0.25, seed: int = 0):
    config = TemporalConfig(filter_widths=widths, channels=12, causal=causal, dropout=dropout)
    params = reference_params(widths, config.joints_in, config.features_in, config.channels, seed)
    model = load_into(TemporalModel(config), params)
    x = np.random.default_rng(seed + 100).uniform(-1.0, 1.0, (2, config.receptive_field + 11, 17, 2))
    return config, params, model, x


@pytest.mark.parametrize("causal", [False, True], ids=["symmetric", "causal"])
@pytest.mark.parametrize("widths", WIDTHS, ids=lambda w: ",".join(map(str, w)))
def test_inference_matches_the_reference(widths, causal):
    config, params, model, x = _case(widths, causal)
    with torch.inference_mode():
        found = model.eval()(torch.from_numpy(x).float()).double().numpy()
    expected = reference_forward(params, widths, x, causal=causal)
    assert found.shape == expected.shape == (2, x.shape[1] - config.receptive_field + 1, 17, 3)
    assert np.abs(expected).max() > 0.1  # not a vanishing signal that would match anything
    np.testing.assert_allclose(found, expected, rtol=0, atol=2e-5 * np.abs(expected).max())


@pytest.mark.parametrize("widths", WIDTHS, ids=lambda w: ",".join(map(str, w)))
def test_causal_and_symmetric_models_differ_by_their_residual_alignment(widths):
    """The same weights, causal or not, give different poses (only the residual slices differ), and each
    matches only its own reference: a test that would pass for either alignment proves nothing."""
    _, params, symmetric, x = _case(widths, False)
    causal = load_into(TemporalModel(symmetric.config.model_copy(update={"causal": True})), params)
    tensor = torch.from_numpy(x).float()
    with torch.inference_mode():
        found_symmetric = symmetric.eval()(tensor).double().numpy()
        found_causal = causal.eval()(tensor).double().numpy()
    wrong = reference_forward(params, widths, x, causal=True)
    assert np.abs(found_symmetric - wrong).max() > 1e-3
    np.testing.assert_allclose(found_causal, wrong, rtol=0, atol=2e-5 * np.abs(wrong).max())


def _capture_dropout_masks(model: TemporalModel) -> tuple[list[np.ndarray], list[np.ndarray], object]:
    """Hook the model's dropout: each call's multiplier (output / input where the input is non-zero, else
    0) and where its input was non-zero, channels last as the reference holds its activations."""
    masks: list[np.ndarray] = []
    active: list[np.ndarray] = []

    def hook(module, inputs, output):
        given = inputs[0].detach().double()
        ratio = torch.where(given != 0, output.detach().double() / given, torch.zeros_like(given))
        masks.append(ratio.permute(0, 2, 1).numpy())
        active.append((given != 0).permute(0, 2, 1).numpy())

    return masks, active, model.drop.register_forward_hook(hook)


@pytest.mark.parametrize("causal", [False, True], ids=["symmetric", "causal"])
@pytest.mark.parametrize("widths", [(3, 3, 3), (3, 5, 3)], ids=lambda w: ",".join(map(str, w)))
def test_training_mode_matches_the_reference_with_batch_norm_and_dropout(widths, causal):
    """In training, BN uses the batch's statistics and dropout (p = 0.25) follows every ReLU: one mask for
    the expand convolution and two per block, scaled by 1 / (1 − p)."""
    config, params, model, x = _case(widths, causal, dropout=0.25, seed=3)
    masks, active, handle = _capture_dropout_masks(model)
    torch.manual_seed(0)
    try:
        found = model.train()(torch.from_numpy(x).float()).detach().double().numpy()
    finally:
        handle.remove()
    assert len(masks) == 1 + 2 * (len(widths) - 1)
    multipliers = np.concatenate([m[a] for m, a in zip(masks, active)])
    assert set(np.round(np.unique(multipliers), 4)) == {0.0, round(1 / 0.75, 4)}
    assert 0.15 < (multipliers == 0).mean() < 0.35  # about p of the live activations were dropped
    expected = reference_forward(params, widths, x, causal=causal, batch_statistics=True, masks=masks)
    np.testing.assert_allclose(found, expected, rtol=0, atol=5e-5 * np.abs(expected).max())


@pytest.mark.parametrize("widths", WIDTHS, ids=lambda w: ",".join(map(str, w)))
def test_receptive_field_and_padding_are_upstreams(widths):
    """Receptive field 1 + Σ (w_i − 1) · Π w_<i; a causal model's padding all goes before the sequence."""
    dilations = [math.prod(widths[:i]) for i in range(len(widths))]
    field = 1 + sum((w - 1) * d for w, d in zip(widths, dilations))
    symmetric, causal = TemporalConfig(filter_widths=widths), TemporalConfig(filter_widths=widths, causal=True)
    assert symmetric.receptive_field == causal.receptive_field == field
    assert symmetric.padding == ((field - 1) // 2, (field - 1) // 2) and causal.padding == (field - 1, 0)
