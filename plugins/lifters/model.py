"""VideoPose3D's temporal convolutional network (Pavllo et al., CVPR 2019) in native torch.

Module and parameter names are upstream's (``expand_conv``, ``expand_bn``, ``layers_conv.N``,
``layers_bn.N``, ``shrink``), so an official ``model_pos`` state dict loads with ``load_state_dict``
as it is. Structure: an expand convolution (width ``w_0``, no bias) + BN + ReLU + dropout, then per
further width ``w_i`` a block — a dilated convolution (width ``w_i``, dilation ``Π w_<i``) + BN + ReLU +
dropout, a 1×1 convolution + BN + ReLU + dropout, plus the block input's centre slice as a residual —
and a 1×1 ``shrink`` convolution to ``joints_out × 3``. A sequence of ``T`` frames gives
``T − receptive_field + 1`` poses.
"""

from __future__ import annotations

import torch
from torch import nn

from hipkin_core.errors import ValidationError
from hipkin_plugins.lifters.architecture import TemporalConfig

#: Upstream's BatchNorm momentum (``TemporalModelBase``); it matters only when training.
BN_MOMENTUM = 0.1


class TemporalModel(nn.Module):
    """(B, T, joints_in, features_in) → (B, T − receptive_field + 1, joints_out, 3)."""

    def __init__(self, config: TemporalConfig) -> None:
        super().__init__()
        self.config = config
        channels = config.channels
        self.expand_conv = nn.Conv1d(config.in_channels, channels, config.filter_widths[0], bias=False)
        self.expand_bn = nn.BatchNorm1d(channels, momentum=BN_MOMENTUM)
        convs: list[nn.Module] = []
        norms: list[nn.Module] = []
        for width, dilation in zip(config.filter_widths[1:], config.dilations[1:]):
            convs.append(nn.Conv1d(channels, channels, width, dilation=dilation, bias=False))
            norms.append(nn.BatchNorm1d(channels, momentum=BN_MOMENTUM))
            convs.append(nn.Conv1d(channels, channels, 1, bias=False))
            norms.append(nn.BatchNorm1d(channels, momentum=BN_MOMENTUM))
        self.layers_conv = nn.ModuleList(convs)
        self.layers_bn = nn.ModuleList(norms)
        self.shrink = nn.Conv1d(channels, config.joints_out * 3, 1)
        self.drop = nn.Dropout(config.dropout)
        self.relu = nn.ReLU(inplace=True)
        # residual slices: block i drops pads[i] frames each side (shifted back for a causal model)
        pads = config.pads[1:]
        self._slices = tuple((p + (p if config.causal else 0), p - (p if config.causal else 0)) for p in pads)

    @property
    def receptive_field(self) -> int:
        return self.config.receptive_field

    def forward(self, keypoints: torch.Tensor) -> torch.Tensor:
        if keypoints.dim() != 4:
            raise ValidationError(f"TemporalModel: expected input (B, T, J, F), found {tuple(keypoints.shape)}")
        batch, frames = keypoints.shape[0], keypoints.shape[1]
        x = keypoints.reshape(batch, frames, -1).permute(0, 2, 1)
        x = self.drop(self.relu(self.expand_bn(self.expand_conv(x))))
        for block, (before, after) in enumerate(self._slices):
            residual = x[:, :, before : x.shape[2] - after]
            x = self.drop(self.relu(self.layers_bn[2 * block](self.layers_conv[2 * block](x))))
            x = residual + self.drop(self.relu(self.layers_bn[2 * block + 1](self.layers_conv[2 * block + 1](x))))
        x = self.shrink(x)
        return x.permute(0, 2, 1).reshape(batch, -1, self.config.joints_out, 3)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


__all__ = ["BN_MOMENTUM", "TemporalModel", "count_parameters"]
