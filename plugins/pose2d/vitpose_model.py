"""The ViTPose network in plain torch (no mmcv, no timm), its module names those of mmpose 1.x.

``VitPose(arch)`` is ``backbone`` (mmpretrain's ``VisionTransformer`` with ``with_cls_token=False``,
``out_type='featmap'``, ``patch_cfg=dict(padding=2)``) + ``head`` (mmpose's ``HeatmapHead``), so its
``state_dict()`` is a mmpose 1.x checkpoint's, key for key:

- ``backbone.patch_embed.projection`` (Conv2d 3→D, kernel = stride = 16, padding 2), no norm after it;
- ``backbone.pos_embed`` [1, 192, D] added to the 16x12 tokens (no class token; mmpretrain's
  ``pre_norm`` is off, so nothing between the embedding and the first layer);
- ``backbone.layers.N``: ``ln1`` → ``attn.qkv`` (D→3D, bias) / ``attn.proj`` → residual, ``ln2`` →
  ``ffn.layers.0.0`` (D→FF) → GELU → ``ffn.layers.1`` (FF→D) → residual (pre-norm blocks, LayerNorm
  eps 1e-6, exact-erf GELU, no layer scale);
- ``backbone.ln1``: the final LayerNorm, after the last layer; the tokens are then reshaped to
  (B, D, 16, 12) — row-major over the grid, like mmpretrain's ``_format_output``;
- ``head.deconv_layers.{0,3}`` (ConvTranspose2d 4x4, stride 2, padding 1, no bias), ``.{1,4}``
  (BatchNorm2d), ReLU after each, ``head.final_layer`` (1x1 conv → 17 heatmaps of 64x48); or, for the
  simple head, ReLU, bilinear x4 (``align_corners=False``, mmpose's ``FeatureMapProcessor``) and a 3x3
  ``head.final_layer``.

The original ViTPose repository's checkpoints load through :mod:`.vitpose_checkpoint`, which renames
their keys and folds their 193-long position embedding into this 192-long one.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from hipkin_plugins.pose2d.vitpose_arch import VitPoseArchitecture


class PatchEmbed(nn.Module):
    def __init__(self, arch: VitPoseArchitecture) -> None:
        super().__init__()
        k = arch.patch_size
        self.projection = nn.Conv2d(3, arch.embed_dim, kernel_size=k, stride=k, padding=arch.patch_padding)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.projection(x).flatten(2).transpose(1, 2)


class Attention(nn.Module):
    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim, bias=True)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        batch, tokens, dim = x.shape
        q, k, v = self.qkv(x).reshape(batch, tokens, 3, self.heads, dim // self.heads).permute(2, 0, 3, 1, 4)
        out = F.scaled_dot_product_attention(q, k, v)  # softmax(q k^T / sqrt(head dim)) v
        return self.proj(out.transpose(1, 2).reshape(batch, tokens, dim))


class FeedForward(nn.Module):
    """``layers.0.0`` (Linear) + GELU, then ``layers.1`` (Linear): mmcv's ``FFN`` key names."""

    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        self.layers = nn.Sequential(nn.Sequential(nn.Linear(dim, hidden), nn.GELU()), nn.Linear(hidden, dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x)


class EncoderLayer(nn.Module):
    def __init__(self, arch: VitPoseArchitecture) -> None:
        super().__init__()
        dim = arch.embed_dim
        self.ln1 = nn.LayerNorm(dim, eps=arch.layer_norm_eps)
        self.attn = Attention(dim, arch.heads)
        self.ln2 = nn.LayerNorm(dim, eps=arch.layer_norm_eps)
        self.ffn = FeedForward(dim, arch.feedforward)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.ln1(x))
        return x + self.ffn(self.ln2(x))


class Backbone(nn.Module):
    def __init__(self, arch: VitPoseArchitecture) -> None:
        super().__init__()
        self.grid_hw = arch.grid_hw
        rows, cols = self.grid_hw
        self.patch_embed = PatchEmbed(arch)
        self.pos_embed = nn.Parameter(torch.zeros(1, rows * cols, arch.embed_dim))
        self.layers = nn.ModuleList(EncoderLayer(arch) for _ in range(arch.depth))
        self.ln1 = nn.LayerNorm(arch.embed_dim, eps=arch.layer_norm_eps)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        tokens = self.patch_embed(x) + self.pos_embed
        for layer in self.layers:
            tokens = layer(tokens)
        tokens = self.ln1(tokens)
        rows, cols = self.grid_hw
        return tokens.reshape(tokens.shape[0], rows, cols, -1).permute(0, 3, 1, 2)


class HeatmapHead(nn.Module):
    def __init__(self, arch: VitPoseArchitecture) -> None:
        super().__init__()
        self.kind = arch.head
        if arch.head == "classic":
            channels = arch.deconv_channels
            layers: list[nn.Module] = []
            width = arch.embed_dim
            for _ in range(2):
                layers += [
                    nn.ConvTranspose2d(width, channels, 4, stride=2, padding=1, output_padding=0, bias=False),
                    nn.BatchNorm2d(channels),
                    nn.ReLU(inplace=True),
                ]
                width = channels
            self.deconv_layers: nn.Module = nn.Sequential(*layers)
            self.final_layer = nn.Conv2d(channels, arch.num_keypoints, 1)
        else:
            self.deconv_layers = nn.Identity()
            self.final_layer = nn.Conv2d(arch.embed_dim, arch.num_keypoints, 3, padding=1)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        if self.kind == "simple":
            features = F.interpolate(F.relu(features), scale_factor=4.0, mode="bilinear", align_corners=False)
        return self.final_layer(self.deconv_layers(features))


class VitPose(nn.Module):
    """Normalised crops (B, 3, 256, 192) → heatmaps (B, 17, 64, 48)."""

    def __init__(self, arch: VitPoseArchitecture) -> None:
        super().__init__()
        self.arch = arch
        self.backbone = Backbone(arch)
        self.head = HeatmapHead(arch)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.backbone(x))


def build_model(
    arch: VitPoseArchitecture | str, *, device: str | torch.device = "cpu", seed: int | None = 0
) -> VitPose:
    """The network of ``arch`` (an architecture, or ``small`` … ``huge``) in eval mode, holding the
    reproducible random weights of ``seed`` (:func:`random_init`; torch's global random state is not
    touched); ``seed=None`` leaves the memory uninitialised, for a checkpoint loaded at once. On
    ``device="meta"`` nothing is allocated (key names, shapes and parameter counts of the large sizes)."""
    if isinstance(arch, str):
        arch = VitPoseArchitecture.of_size(arch)
    with torch.device("meta"):
        model = VitPose(arch)
    if torch.device(device).type != "meta":
        model = model.to_empty(device=device)
        if seed is not None:
            random_init(model, seed)
    return model.eval()


def random_init(model: VitPose, seed: int = 0) -> VitPose:
    """Reproducible random weights: truncated-normal (std 0.02) linear layers and position embedding, zero
    biases, unit LayerNorms, convolutions normal with std 1/sqrt(fan-in) (so the heatmaps are of order
    one and every step of the decoding is exercised), unit BatchNorms with zero running mean and unit
    variance. The global torch random state is left as it was. Keypoints from such weights mean nothing."""
    generator = torch.Generator().manual_seed(int(seed))

    def normal(tensor: torch.Tensor, std: float, truncated: bool = False) -> None:
        values = torch.randn(tensor.shape, generator=generator).mul_(std)
        if truncated:
            values = values.clamp(-2 * std, 2 * std)
        with torch.no_grad():
            tensor.copy_(values.to(tensor.device))

    for module in model.modules():
        if isinstance(module, nn.Linear):
            normal(module.weight, 0.02, truncated=True)
            nn.init.zeros_(module.bias)
        elif isinstance(module, nn.LayerNorm):
            nn.init.ones_(module.weight)
            nn.init.zeros_(module.bias)
        elif isinstance(module, (nn.Conv2d, nn.ConvTranspose2d)):
            # a 4x4 stride-2 deconvolution sums in_channels x 4 taps into each output
            fan_in = module.weight.shape[0] * 4 if isinstance(module, nn.ConvTranspose2d) else module.weight[0].numel()
            normal(module.weight, 1.0 / math.sqrt(fan_in))
            if module.bias is not None:
                nn.init.zeros_(module.bias)
        elif isinstance(module, nn.BatchNorm2d):
            nn.init.ones_(module.weight)
            nn.init.zeros_(module.bias)
            module.reset_running_stats()
    normal(model.backbone.pos_embed, 0.02, truncated=True)
    return model


def parameter_count(model: nn.Module) -> int:
    """Learnable parameters (BatchNorm running statistics are buffers, not counted)."""
    return sum(p.numel() for p in model.parameters())


@torch.inference_mode()
def run_heatmaps(model: VitPose, inputs: object) -> object:
    """Heatmaps (N, K, 64, 48) float32 numpy of normalised crops (N, 3, 256, 192) float32 numpy: one
    model call."""
    import numpy as np

    array = np.ascontiguousarray(inputs, dtype=np.float32)
    parameter = next(model.parameters())
    out = model(torch.from_numpy(array).to(parameter.device, parameter.dtype))
    return out.float().cpu().numpy()


def forward_heatmaps(model: VitPose, inputs: object, *, flip_test: bool = False) -> object:
    """Heatmaps of normalised crops, with mmpose's flip test when ``flip_test`` (the crops and their
    mirror images in one call, the mirrored half flipped back and averaged in)."""
    from hipkin_plugins.pose2d.vitpose_decode import flip_test as flipped

    if not flip_test:
        return run_heatmaps(model, inputs)
    return flipped(lambda batch: run_heatmaps(model, batch), inputs)  # type: ignore[arg-type, return-value]


__all__ = ["VitPose", "build_model", "forward_heatmaps", "parameter_count", "random_init", "run_heatmaps"]
