"""The shape of a VideoPose3D temporal model, without torch: filter widths, channels, joints in and out.

:class:`TemporalConfig` is what a checkpoint's state dict determines (read by
:func:`~hipkin_plugins.lifters.checkpoint.infer_config`) and what :class:`~.model.TemporalModel` is built
from. The receptive field and padding follow upstream's ``TemporalModelBase``: block ``i`` pads
``(w_i // 2) · Π w_<i`` frames on each side, so widths 3,3,3 → 27 frames, 3,3,3,3 → 81, 3,3,3,3,3 → 243.
"""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, Field, field_validator


class TemporalConfig(BaseModel):
    """VideoPose3D's ``TemporalModel(num_joints_in, in_features, num_joints_out, filter_widths, causal,
    dropout, channels)`` (dense=False: dilated blocks)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    joints_in: int = Field(17, gt=0)
    features_in: int = Field(2, gt=0, description="2: x, y (normalised); 3: x, y, score")
    joints_out: int = Field(17, gt=0)
    filter_widths: tuple[int, ...] = (3, 3, 3, 3, 3)
    channels: int = Field(1024, gt=0)
    dropout: float = Field(0.25, ge=0.0, lt=1.0)
    causal: bool = False

    @field_validator("filter_widths")
    @classmethod
    def _odd_widths(cls, widths: tuple[int, ...]) -> tuple[int, ...]:
        if not widths:
            raise ValueError("filter_widths: expected at least one width, found none")
        even = [w for w in widths if w < 1 or w % 2 == 0]
        if even:
            raise ValueError(f"filter_widths: every width must be a positive odd number, found {list(widths)}")
        return widths

    @property
    def pads(self) -> tuple[int, ...]:
        """Frames each block trims from each side (upstream's ``pad`` list)."""
        return tuple((w // 2) * math.prod(self.filter_widths[:i]) for i, w in enumerate(self.filter_widths))

    @property
    def dilations(self) -> tuple[int, ...]:
        """Dilation of each block's wide convolution (the expand convolution's is 1)."""
        return tuple(math.prod(self.filter_widths[:i]) for i in range(len(self.filter_widths)))

    @property
    def receptive_field(self) -> int:
        return 1 + 2 * sum(self.pads)

    @property
    def padding(self) -> tuple[int, int]:
        """Frames of edge padding before and after a sequence so that every frame gets an output (causal
        models look only backwards: all the padding goes before)."""
        half = (self.receptive_field - 1) // 2
        return (2 * half, 0) if self.causal else (half, half)

    @property
    def in_channels(self) -> int:
        return self.joints_in * self.features_in

    def parameter_count(self) -> int:
        """Trainable parameters (convolutions, BN scales and shifts, the shrink bias), as torch counts them."""
        c = self.channels
        total = self.in_channels * c * self.filter_widths[0] + 2 * c
        for width in self.filter_widths[1:]:
            total += c * c * width + 2 * c + c * c + 2 * c
        return total + c * self.joints_out * 3 + self.joints_out * 3

    def describe(self) -> str:
        widths = ",".join(str(w) for w in self.filter_widths)
        return (
            f"widths {widths} ({self.receptive_field} frames{', causal' if self.causal else ''}), {self.channels} "
            f"channels, {self.joints_in}×{self.features_in} in, {self.joints_out}×3 out"
        )


__all__ = ["TemporalConfig"]
