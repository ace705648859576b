"""ViTPose checkpoints in both published key layouts, read safely and checked key by key.

- ``vitpose-original`` (the ViTPose repository, mmpose 0.x): ``backbone.patch_embed.proj``,
  ``backbone.pos_embed`` [1, 193, D], ``backbone.blocks.N.{norm1, attn.qkv, attn.proj, norm2, mlp.fc1,
  mlp.fc2}``, ``backbone.last_norm``, ``keypoint_head.{deconv_layers.{0,1,3,4}, final_layer}``. Its ViT
  has no class token, but its position embedding keeps the class entry and adds it to every token
  (``x + pos_embed[:, 1:] + pos_embed[:, :1]``); converting folds it in: ``pos[:, 1:] + pos[:, :1]``.
- ``mmpose-1.x`` (mmpretrain's ``VisionTransformer`` + mmpose's ``HeatmapHead``):
  ``backbone.patch_embed.projection``, ``backbone.pos_embed`` [1, 192, D], ``backbone.layers.N.{ln1,
  attn.qkv, attn.proj, ln2, ffn.layers.0.0, ffn.layers.1}``, ``backbone.ln1``, ``head.{deconv_layers.*,
  final_layer}`` — the native model's own names. A 193-long ``pos_embed`` in this layout is read as
  mmpretrain reads it (``_prepare_pos_embed`` drops the class entry; it is not added).

Files are read with :func:`hipkin_core.weights.safe_torch_load` (tensors only). A ``state_dict``
wrapper (mmcv/mmengine) and a ``module.`` prefix (DataParallel) are accepted; the layout is detected
from the key names. Keys that do not fit — unexpected, missing, or of the wrong shape — are reported
by name in one :class:`~hipkin_core.errors.ValidationError`. ``num_batches_tracked`` counters (BN
buffers no inference reads) may be absent.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from hipkin_core.errors import ValidationError
from hipkin_core.weights import safe_torch_load
from hipkin_plugins.pose2d.vitpose_arch import VitPoseArchitecture
from hipkin_plugins.pose2d.vitpose_model import VitPose

ORIGINAL = "vitpose-original"
MMPOSE = "mmpose-1.x"
LAYOUTS = (ORIGINAL, MMPOSE)

StateDict = dict[str, torch.Tensor]

#: The same module in each layout: (ViTPose repository, mmpose 1.x = native); ``{i}`` is a layer index.
_RENAMES = (
    ("backbone.patch_embed.proj.", "backbone.patch_embed.projection."),
    ("backbone.blocks.{i}.norm1.", "backbone.layers.{i}.ln1."),
    ("backbone.blocks.{i}.norm2.", "backbone.layers.{i}.ln2."),
    ("backbone.blocks.{i}.attn.", "backbone.layers.{i}.attn."),
    ("backbone.blocks.{i}.mlp.fc1.", "backbone.layers.{i}.ffn.layers.0.0."),
    ("backbone.blocks.{i}.mlp.fc2.", "backbone.layers.{i}.ffn.layers.1."),
    ("backbone.last_norm.", "backbone.ln1."),
    ("keypoint_head.", "head."),
)


def _rules(forward: bool) -> tuple[tuple[str, str], ...]:
    """(regular expression, replacement) pairs from one layout's prefixes to the other's."""
    rules = []
    for original, native in _RENAMES:
        source, target = (original, native) if forward else (native, original)
        rules.append(("^" + re.escape(source).replace(r"\{i\}", r"(\d+)"), target.replace("{i}", r"\1")))
    return tuple(rules)


_ORIGINAL_TO_NATIVE = _rules(True)
_NATIVE_TO_ORIGINAL = _rules(False)
#: Key prefixes that tell the layouts apart.
_MARKERS = {
    ORIGINAL: ("backbone.blocks.", "backbone.patch_embed.proj.", "backbone.last_norm.", "keypoint_head."),
    MMPOSE: ("backbone.layers.", "backbone.patch_embed.projection.", "backbone.ln1.", "head."),
}
#: Non-persistent in mmengine, but tolerated if a converter saved them: nothing the network uses.
_IGNORED = ("data_preprocessor.",)
_OPTIONAL_SUFFIX = ".num_batches_tracked"


def _rename(key: str, rules: tuple[tuple[str, str], ...]) -> str:
    for pattern, replacement in rules:
        renamed, count = re.subn(pattern, replacement, key)
        if count:
            return renamed
    return key


def unwrap(checkpoint: Any, source: str = "checkpoint") -> StateDict:
    """The tensors of a loaded checkpoint: the ``state_dict`` entry when there is one, ``module.``
    prefixes removed."""
    state = checkpoint.get("state_dict", checkpoint) if isinstance(checkpoint, Mapping) else checkpoint
    if not isinstance(state, Mapping) or not state:
        raise ValidationError(
            f"{source}: expected a state dict (a mapping of names to tensors, possibly under 'state_dict'), "
            f"found {type(state).__name__}{' (empty)' if isinstance(state, Mapping) else ''}"
        )
    out: StateDict = {}
    for key, value in state.items():
        if not isinstance(value, torch.Tensor):
            raise ValidationError(f"{source}: entry {key!r} is a {type(value).__name__}, expected a tensor")
        out[str(key).removeprefix("module.")] = value
    return out


def numpy_array_globals() -> list[Any]:
    """What ``torch.load(weights_only=True)`` must be allowed to rebuild numpy arrays and scalars — no
    other objects. mmengine checkpoints keep the dataset's metainfo under ``meta`` (COCO's keypoint
    sigmas, colours, joint weights: numpy arrays), which OpenMMLab's ``publish_model`` keeps. Alias
    names cover files written with numpy 1.x (``numpy.core``)."""
    import numpy

    try:
        from numpy._core import multiarray
    except ImportError:  # numpy < 2
        from numpy.core import multiarray  # type: ignore[no-redef]

    kinds = (numpy.float16, numpy.float32, numpy.float64, numpy.int8, numpy.int16, numpy.int32, numpy.int64)
    kinds += (numpy.uint8, numpy.uint16, numpy.uint32, numpy.uint64, numpy.bool_, numpy.str_)
    return [
        multiarray._reconstruct,
        multiarray.scalar,
        numpy.ndarray,
        numpy.dtype,
        *(type(numpy.dtype(kind)) for kind in kinds),
        (multiarray._reconstruct, "numpy.core.multiarray._reconstruct"),
        (multiarray.scalar, "numpy.core.multiarray.scalar"),
    ]


def read_checkpoint(path: str | Path) -> StateDict:
    """A ViTPose checkpoint file's state dict (safe loading: tensors, containers, primitives and the numpy
    arrays of mmengine's ``meta``; nothing else is unpickled)."""
    return unwrap(safe_torch_load(path, allow=numpy_array_globals()), str(path))


def detect_layout(state: Mapping[str, Any], source: str = "checkpoint") -> str:
    """``vitpose-original`` or ``mmpose-1.x``, from the key names."""
    found = {
        layout: sorted({p for p in prefixes for k in state if k.startswith(p)}) for layout, prefixes in _MARKERS.items()
    }
    if found[ORIGINAL] and not found[MMPOSE]:
        return ORIGINAL
    if found[MMPOSE] and not found[ORIGINAL]:
        return MMPOSE
    sample = ", ".join(sorted(state)[:6]) + (", ..." if len(state) > 6 else "")
    if not found[ORIGINAL]:
        raise ValidationError(
            f"{source}: not a ViTPose checkpoint: expected keys under backbone.blocks./keypoint_head. (ViTPose "
            f"repository) or backbone.layers./head. (mmpose 1.x), found {sample}"
        )
    raise ValidationError(
        f"{source}: keys of both ViTPose layouts ({', '.join(found[ORIGINAL])} and {', '.join(found[MMPOSE])}); "
        "expected one layout"
    )


def to_native(state: Mapping[str, torch.Tensor], layout: str = "auto", source: str = "checkpoint") -> StateDict:
    """A state dict of either layout in the native (mmpose 1.x) names and the 192-long position
    embedding, each layout's embedding read the way its own code reads it."""
    layout = detect_layout(state, source) if layout == "auto" else layout
    if layout not in LAYOUTS:
        raise ValidationError(f"{source}: layout: expected auto, {' or '.join(LAYOUTS)}, found {layout!r}")
    rules = _ORIGINAL_TO_NATIVE if layout == ORIGINAL else ()
    out = {_rename(k, rules): v for k, v in state.items() if not k.startswith(_IGNORED)}
    pos = out.get("backbone.pos_embed")
    if pos is not None and pos.ndim == 3 and pos.shape[1] >= 2 and _has_class_entry(pos, out):
        # the original adds the class entry to every token; mmpretrain drops it
        out["backbone.pos_embed"] = pos[:, 1:] + pos[:, :1] if layout == ORIGINAL else pos[:, 1:]
    return out


def _has_class_entry(pos: torch.Tensor, state: Mapping[str, torch.Tensor]) -> bool:
    """Whether ``pos`` has one entry more than the patch grid (193 for 16x12)."""
    weight = state.get("backbone.patch_embed.projection.weight")
    if weight is None:
        return pos.shape[1] == 193
    arch = VitPoseArchitecture(embed_dim=int(weight.shape[0]), depth=1, heads=1, patch_size=int(weight.shape[-1]))
    rows, cols = arch.grid_hw
    return bool(pos.shape[1] == rows * cols + 1)


def to_original(state: Mapping[str, torch.Tensor]) -> StateDict:
    """A native (mmpose 1.x) state dict in the ViTPose repository's names, with a 193-long position
    embedding whose class entry is zero (so the original's sum gives the same tokens)."""
    out = {_rename(k, _NATIVE_TO_ORIGINAL): v for k, v in state.items()}
    pos = out.get("backbone.pos_embed")
    if pos is not None:
        out["backbone.pos_embed"] = torch.cat([torch.zeros_like(pos[:, :1]), pos], dim=1)
    return out


def in_layout(model: VitPose, layout: str) -> StateDict:
    """The model's weights as a checkpoint of ``layout`` would hold them."""
    state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    if layout == MMPOSE:
        return state
    if layout == ORIGINAL:
        return to_original(state)
    raise ValidationError(f"layout: expected {' or '.join(LAYOUTS)}, found {layout!r}")


def problems(model: VitPose, native: Mapping[str, torch.Tensor]) -> list[str]:
    """What keeps ``native`` from loading into ``model``: unexpected, missing and wrongly shaped keys."""
    expected = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    unexpected = sorted(set(native) - set(expected))
    missing = sorted(k for k in set(expected) - set(native) if not k.endswith(_OPTIONAL_SUFFIX))
    shapes = [
        f"{k}: found {list(native[k].shape)}, expected {list(shape)}"
        for k, shape in expected.items()
        if k in native and tuple(native[k].shape) != shape
    ]
    out = []
    if unexpected:
        out.append(f"{len(unexpected)} unexpected key(s): {_listed(unexpected)}")
    if missing:
        out.append(f"{len(missing)} missing key(s): {_listed(missing)}")
    if shapes:
        out.append(f"{len(shapes)} key(s) of the wrong shape: {_listed(shapes)}")
    return out


def _listed(items: list[str], most: int = 8) -> str:
    return ", ".join(items[:most]) + (f", ... ({len(items) - most} more)" if len(items) > most else "")


def check_fits(
    model: VitPose, state: Mapping[str, torch.Tensor], layout: str = "auto", source: str = "checkpoint"
) -> StateDict:
    """``state`` in native names, after checking that it fits ``model`` exactly (works on the meta
    device: only names and shapes are compared)."""
    native = to_native(state, layout, source)
    found = problems(model, native)
    if found:
        layout_name = detect_layout(state, source) if layout == "auto" else layout
        raise ValidationError(
            f"{source} ({layout_name} layout) does not fit ViTPose {_describe(model.arch)}: " + "; ".join(found)
        )
    return native


def _describe(arch: VitPoseArchitecture) -> str:
    size = arch.size_name()
    shown = f"D={arch.embed_dim}, depth {arch.depth}, {arch.head} head, {arch.num_keypoints} keypoints"
    return f"{size} ({shown})" if size else f"({shown})"


def load_weights(
    model: VitPose, state: Mapping[str, torch.Tensor], layout: str = "auto", source: str = "checkpoint"
) -> VitPose:
    """Load a state dict of either layout (``auto``: detected) into ``model``, strictly; returns it."""
    native = check_fits(model, state, layout, source)
    current = model.state_dict()
    for key in current:
        if key.endswith(_OPTIONAL_SUFFIX) and key not in native:
            native[key] = current[key]
    model.load_state_dict(native, strict=True)
    return model.eval()


def load_mmpose_state_dict(model: VitPose, state: Mapping[str, torch.Tensor]) -> VitPose:
    """Load a mmpose 1.x state dict (``backbone.layers.*`` / ``head.*``) into ``model``."""
    return load_weights(model, unwrap(state), MMPOSE, "mmpose 1.x state dict")


def infer_architecture(
    state: Mapping[str, torch.Tensor], *, heads: int | None = None, source: str = "checkpoint"
) -> VitPoseArchitecture:
    """The architecture a state dict of either layout was saved from. The head count is not in the
    weights: a published width and depth give theirs, otherwise pass ``heads``."""
    native = to_native(state, "auto", source)
    try:
        projection = native["backbone.patch_embed.projection.weight"]
        final = native["head.final_layer.weight"]
        fc1 = native["backbone.layers.0.ffn.layers.0.0.weight"]
    except KeyError as error:
        raise ValidationError(
            f"{source}: not a complete ViTPose checkpoint: no {error.args[0]} (in native names)"
        ) from None
    dim = int(projection.shape[0])
    depth = 1 + max(int(m.group(1)) for k in native if (m := re.match(r"backbone\.layers\.(\d+)\.", k)))
    classic = "head.deconv_layers.0.weight" in native
    fields: dict[str, Any] = {
        "embed_dim": dim,
        "depth": depth,
        "ffn_dim": None if int(fc1.shape[0]) == 4 * dim else int(fc1.shape[0]),
        "head": "classic" if classic else "simple",
        "num_keypoints": int(final.shape[0]),
        "patch_size": int(projection.shape[-1]),
    }
    if classic:
        fields["deconv_channels"] = int(native["head.deconv_layers.0.weight"].shape[1])
    if heads is None:
        published = {
            (a.embed_dim, a.depth): a.heads
            for a in map(VitPoseArchitecture.of_size, ("small", "base", "large", "huge"))
        }
        heads = published.get((dim, depth))
        if heads is None:
            raise ValidationError(
                f"{source}: width {dim} and depth {depth} are no published ViTPose size; pass the number of heads"
            )
    fields["heads"] = heads
    return VitPoseArchitecture.parse(fields)


def save_checkpoint(model: VitPose, path: str | Path, layout: str = MMPOSE) -> Path:
    """Write the model's weights as a ``{'state_dict': ...}`` checkpoint in ``layout`` (tests, fixtures)."""
    path = Path(path)
    torch.save({"state_dict": in_layout(model, layout)}, path)
    return path


__all__ = [
    "LAYOUTS",
    "MMPOSE",
    "ORIGINAL",
    "check_fits",
    "detect_layout",
    "in_layout",
    "infer_architecture",
    "load_mmpose_state_dict",
    "load_weights",
    "numpy_array_globals",
    "problems",
    "read_checkpoint",
    "save_checkpoint",
    "to_native",
    "to_original",
    "unwrap",
]
