"""ViTPose architectures (no torch): the published S/B/L/H sizes, or any description of the same family.

A :class:`VitPoseArchitecture` says everything :func:`~hipkin_plugins.pose2d.vitpose_model.build_model`
needs: embedding width, depth, heads, feed-forward width, the heatmap head (``classic``: two 4x4
stride-2 deconvolutions to 256 channels, BN, ReLU and a 1x1 convolution; ``simple``: ReLU, bilinear x4
and a 3x3 convolution), the input and heatmap sizes. Sizes as the ViTPose repository and mmpose 1.x
configure them (``ViTPose_*_coco_256x192.py`` / ``td-hm_ViTPose-*_8xb64-210e_coco-256x192.py``):

========  =====  =====  =====  ============
size      width  depth  heads  feed-forward
========  =====  =====  =====  ============
small       384     12     12          1536
base        768     12     12          3072
large      1024     24     16          4096
huge       1280     32     16          5120
========  =====  =====  =====  ============

A tiny architecture (``VitPoseArchitecture(embed_dim=64, depth=2, heads=2)``) builds in milliseconds,
for tests and parity fixtures.
"""

from __future__ import annotations

from typing import Literal

import pydantic
from pydantic import BaseModel, ConfigDict, Field, model_validator

from hipkin_core.errors import ValidationError

HeadKind = Literal["classic", "simple"]

SIZES = ("small", "base", "large", "huge")
#: size: (embedding width, depth, heads)
_PUBLISHED = {"small": (384, 12, 12), "base": (768, 12, 12), "large": (1024, 24, 16), "huge": (1280, 32, 16)}

#: COCO-17's mirror image: keypoint k of a horizontally flipped person is keypoint FLIP_INDICES[k].
COCO_FLIP_INDICES = (0, 2, 1, 4, 3, 6, 5, 8, 7, 10, 9, 12, 11, 14, 13, 16, 15)


class VitPoseArchitecture(BaseModel):
    """One ViTPose network: a plain ViT (no class token, LayerNorm eps 1e-6, GELU, qkv bias) over 16x16
    patches of a 256x192 crop (padding 2: a 16x12 token grid), and a heatmap head (64x48 for 17
    keypoints)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    embed_dim: int = Field(ge=1, description="token width D")
    depth: int = Field(ge=1, description="transformer layers")
    heads: int = Field(ge=1, description="attention heads (D must be a multiple)")
    ffn_dim: int | None = Field(default=None, ge=1, description="feed-forward width (default 4 D)")
    head: HeadKind = "classic"
    deconv_channels: int = Field(default=256, ge=1, description="channels of the classic head's deconvolutions")
    num_keypoints: int = Field(default=17, ge=1)
    input_size_hw: tuple[int, int] = (256, 192)
    patch_size: int = Field(default=16, ge=1)
    patch_padding: int = Field(default=2, ge=0)
    layer_norm_eps: float = Field(default=1e-6, gt=0)

    @model_validator(mode="after")
    def _consistent(self) -> VitPoseArchitecture:
        if self.embed_dim % self.heads:
            raise ValueError(f"embed_dim {self.embed_dim} is not a multiple of heads {self.heads}")
        height, width = self.input_size_hw
        if min(self.input_size_hw) < self.patch_size:
            raise ValueError(f"input_size_hw {self.input_size_hw} is smaller than a patch ({self.patch_size})")
        if height <= 0 or width <= 0:
            raise ValueError(f"input_size_hw must be positive, found {self.input_size_hw}")
        return self

    @property
    def feedforward(self) -> int:
        return self.ffn_dim if self.ffn_dim is not None else 4 * self.embed_dim

    @property
    def grid_hw(self) -> tuple[int, int]:
        """Token grid (rows, columns): the patch convolution's output size (16x12 for 256x192)."""
        k, p = self.patch_size, self.patch_padding
        return tuple((n + 2 * p - k) // k + 1 for n in self.input_size_hw)  # type: ignore[return-value]

    @property
    def heatmap_size_hw(self) -> tuple[int, int]:
        """Heatmap (rows, columns): 4x the token grid (two stride-2 deconvolutions, or bilinear x4)."""
        rows, cols = self.grid_hw
        return rows * 4, cols * 4

    @property
    def input_size_wh(self) -> tuple[int, int]:
        return self.input_size_hw[1], self.input_size_hw[0]

    @classmethod
    def of_size(cls, size: str, *, head: HeadKind = "classic") -> VitPoseArchitecture:
        """The published ViTPose-S/B/L/H (``small``, ``base``, ``large``, ``huge``)."""
        if size not in _PUBLISHED:
            raise ValidationError(f"ViTPose size: expected one of {', '.join(SIZES)}, found {size!r}")
        dim, depth, heads = _PUBLISHED[size]
        return cls(embed_dim=dim, depth=depth, heads=heads, head=head)

    @classmethod
    def parse(cls, description: dict[str, object]) -> VitPoseArchitecture:
        """An architecture from a mapping (e.g. JSON), with a ValidationError naming the bad field."""
        try:
            return cls.model_validate(description)
        except pydantic.ValidationError as error:
            problems = "; ".join(
                f"{'.'.join(str(p) for p in item['loc']) or '(root)'}: {item['msg']}" for item in error.errors()
            )
            raise ValidationError(f"ViTPose architecture {description!r}: {problems}") from None

    def size_name(self) -> str | None:
        """``small`` … ``huge`` when this is a published size (any head), else None."""
        for name, (dim, depth, heads) in _PUBLISHED.items():
            if (self.embed_dim, self.depth, self.heads, self.feedforward) == (dim, depth, heads, 4 * dim):
                return name
        return None


__all__ = ["COCO_FLIP_INDICES", "SIZES", "HeadKind", "VitPoseArchitecture"]
