"""Reading and writing VideoPose3D checkpoints in both layouts users meet, with the architecture read
from the state dict's shapes.

Layouts
-------
``videopose3d`` (facebookresearch/VideoPose3D ``run.py``)
    A dict ``{epoch, lr, random_state, optimizer, model_pos, model_traj, random_state_semi}``, the
    ``random_state`` a pickled numpy ``RandomState`` (hence :data:`VIDEOPOSE3D_ALLOWED_GLOBALS`).
    ``model_pos`` holds ``expand_conv.weight``, ``expand_bn.*``, ``layers_conv.N.weight``,
    ``layers_bn.N.*`` and ``shrink.{weight,bias}`` — this module's native names. A bare state dict with
    those keys is read too.
``mmpose`` (mmpose's ``PoseLifter``: ``TCN`` backbone + ``TemporalRegressionHead``)
    ``{meta, state_dict}`` with ``backbone.expand_conv.{conv,bn}.*``, ``backbone.tcn_blocks.B.conv1.0.
    {conv,bn}.*`` (the dilated convolution of block B), ``backbone.tcn_blocks.B.conv2.0.{conv,bn}.*``
    (its 1×1 convolution) and the head's ``conv.{weight,bias}`` — ``keypoint_head.`` in the files mmpose
    0.x saved (those the 1.x configs list), ``head.`` in mmpose 1.x. ``use_stride_conv`` models have the
    same weights. A semi-supervised file's trajectory model (``traj_backbone.*``, ``traj_head.*``), like
    the official ``model_traj``, is not a pose model and is skipped (and reported as skipped).

The architecture (:class:`~.architecture.TemporalConfig`) comes from the shapes: the expand convolution
gives the channels, the input channels and the first filter width; the wide convolutions (even
``layers_conv`` indices) give the other widths; ``shrink`` gives the output joints. Every missing or
unexpected key and every wrong shape is reported by name.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hipkin_core import weights as weights_module
from hipkin_core.errors import ValidationError
from hipkin_core.weights import safe_torch_load
from hipkin_plugins.lifters.architecture import TemporalConfig
from hipkin_plugins.lifters.model import TemporalModel

#: The key under which files this library writes keep their own metadata (input layout, training record).
HIPKIN_KEY = "hipkin"
HIPKIN_FORMAT = "hipkin-videopose3d-1"
OFFICIAL_KEYS = ("epoch", "lr", "random_state", "optimizer", "model_pos", "model_traj", "random_state_semi")
_BN_FIELDS = ("weight", "bias", "running_mean", "running_var", "num_batches_tracked")
_TRAJECTORY_PREFIXES = ("traj_backbone.", "traj_head.")
_HEADS = ("head.conv.", "keypoint_head.conv.")
_MMPOSE_BLOCK = re.compile(r"backbone\.tcn_blocks\.(\d+)\.conv([12])\.0\.(conv|bn)\.(\w+)")
_NATIVE_LAYER = re.compile(r"layers_(conv|bn)\.(\d+)\.(\w+)")
_SHOWN = 8


@dataclass(frozen=True)
class LifterCheckpoint:
    """A pose model read from a file: its state dict (native names, float32), the architecture its shapes
    give, the layout it was stored in, what was skipped, and the metadata stored beside it."""

    path: Path
    layout: str
    state: dict[str, torch.Tensor]
    config: TemporalConfig
    skipped: tuple[str, ...] = ()
    epoch: int | None = None
    hipkin: dict[str, Any] = field(default_factory=dict)

    def model(self) -> TemporalModel:
        """The network with these weights, in eval mode (float32)."""
        model = TemporalModel(self.config)
        check_state(model, self.state, str(self.path))
        model.load_state_dict(self.state)
        return model.eval()


# ------------------------------------------------------------------------------------------ key names


def _from_mmpose(key: str) -> str | None:
    """The native name of an mmpose key, or None for a key that is not part of the pose model."""
    for prefix, native in (("backbone.expand_conv.conv.", "expand_conv."), ("backbone.expand_conv.bn.", "expand_bn.")):
        if key.startswith(prefix):
            return native + key[len(prefix) :]
    match = _MMPOSE_BLOCK.fullmatch(key)
    if match:
        block, which, kind, rest = match.groups()
        return f"layers_{kind}.{2 * int(block) + int(which) - 1}.{rest}"
    for head in _HEADS:
        if key.startswith(head):
            return "shrink." + key[len(head) :]
    return None


def _to_mmpose(key: str, head: str) -> str:
    for native, prefix in (("expand_conv.", "backbone.expand_conv.conv."), ("expand_bn.", "backbone.expand_conv.bn.")):
        if key.startswith(native):
            return prefix + key[len(native) :]
    match = _NATIVE_LAYER.fullmatch(key)
    if match:
        kind, index, rest = match.groups()
        block, which = divmod(int(index), 2)
        return f"backbone.tcn_blocks.{block}.conv{which + 1}.0.{kind}.{rest}"
    if key.startswith("shrink."):
        return f"{head}.conv.{key[len('shrink.') :]}"
    raise ValidationError(f"to_mmpose_state: {key!r} is not a VideoPose3D model_pos key")


def to_mmpose_state(state: Mapping[str, torch.Tensor], *, head: str = "head") -> dict[str, torch.Tensor]:
    """A native (``model_pos``) state dict under mmpose's names; ``head`` is ``"head"`` (mmpose 1.x) or
    ``"keypoint_head"`` (the files mmpose 0.x saved)."""
    if head not in ("head", "keypoint_head"):
        raise ValidationError(f"to_mmpose_state: head must be 'head' or 'keypoint_head', found {head!r}")
    return {_to_mmpose(key, head): value for key, value in state.items()}


def from_mmpose_state(state: Mapping[str, Any], where: str) -> tuple[dict[str, Any], tuple[str, ...]]:
    """mmpose keys → native names, and the trajectory-model keys skipped. Keys that are neither are refused."""
    native: dict[str, Any] = {}
    skipped: list[str] = []
    unknown: list[str] = []
    for key, value in state.items():
        if key.startswith(_TRAJECTORY_PREFIXES):
            skipped.append(key)
            continue
        name = _from_mmpose(key)
        if name is None:
            unknown.append(key)
        else:
            native[name] = value
    if unknown:
        raise ValidationError(
            f"{where}: mmpose state_dict keys {_listed(unknown)} are not part of mmpose's VideoPose3D (TCN backbone "
            "+ TemporalRegressionHead); expected backbone.expand_conv.*, backbone.tcn_blocks.N.conv{1,2}.0.*, "
            "head.conv.* or keypoint_head.conv.*"
        )
    return native, tuple(skipped)


def _listed(keys: list[str]) -> str:
    shown = ", ".join(repr(k) for k in sorted(keys)[:_SHOWN])
    return shown + (f" and {len(keys) - _SHOWN} more" if len(keys) > _SHOWN else "")


# ----------------------------------------------------------------------------------- the architecture


def _shape(state: Mapping[str, Any], key: str, where: str, ndim: int) -> tuple[int, ...]:
    if key not in state:
        raise ValidationError(f"{where}: the state dict has no {key!r}; expected a VideoPose3D model_pos")
    shape = tuple(state[key].shape)
    if len(shape) != ndim:
        raise ValidationError(f"{where}: {key!r} has shape {list(shape)}, expected {ndim} dimensions")
    return shape


def infer_config(
    state: Mapping[str, Any], where: str, *, joints_in: int = 17, dropout: float = 0.25, causal: bool = False
) -> TemporalConfig:
    """The architecture of a native state dict, from its shapes. ``joints_in`` (the declared input layout's
    joint count) splits the expand convolution's input channels into joints × features."""
    channels, in_channels, first = _shape(state, "expand_conv.weight", where, 3)
    indices = sorted({int(m.group(2)) for k in state if (m := _NATIVE_LAYER.fullmatch(k)) and m.group(1) == "conv"})
    if indices != list(range(len(indices))) or len(indices) % 2:
        raise ValidationError(
            f"{where}: layers_conv indices {indices}; expected pairs 0..2n-1 (a wide and a 1×1 convolution per block)"
        )
    widths = [first] + [_shape(state, f"layers_conv.{i}.weight", where, 3)[2] for i in indices[::2]]
    outputs, _, _ = _shape(state, "shrink.weight", where, 3)
    if outputs % 3:
        raise ValidationError(f"{where}: shrink.weight has {outputs} outputs, expected 3 per joint")
    if in_channels % joints_in:
        raise ValidationError(
            f"{where}: expand_conv.weight takes {in_channels} input channels, which is not a whole number of "
            f"features for {joints_in} input joints (the declared input layout)"
        )
    try:
        return TemporalConfig(
            joints_in=joints_in,
            features_in=in_channels // joints_in,
            joints_out=outputs // 3,
            filter_widths=tuple(widths),
            channels=channels,
            dropout=dropout,
            causal=causal,
        )
    except ValueError as error:
        raise ValidationError(f"{where}: the state dict's shapes give no valid VideoPose3D model: {error}") from None


def check_state(model: torch.nn.Module, state: Mapping[str, Any], where: str) -> None:
    """Missing keys, unexpected keys and wrong shapes of ``state`` against ``model``, all named at once."""
    expected = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    found = {k: tuple(v.shape) for k, v in state.items()}
    problems = []
    missing = [k for k in expected if k not in found]
    unexpected = [k for k in found if k not in expected]
    wrong = [
        f"{k} {list(found[k])} (expected {list(expected[k])})"
        for k in expected
        if k in found and found[k] != expected[k]
    ]
    if missing:
        problems.append(f"missing keys {_listed(missing)}")
    if unexpected:
        problems.append(f"unexpected keys {_listed(unexpected)}")
    if wrong:
        problems.append(
            "wrong shapes "
            + ", ".join(wrong[:_SHOWN])
            + (f" and {len(wrong) - _SHOWN} more" if len(wrong) > _SHOWN else "")
        )
    if problems:
        raise ValidationError(f"{where}: not a model_pos of {model.config.describe()}: " + "; ".join(problems))


# ------------------------------------------------------------------------------------------- reading


def _strip_module(state: Mapping[str, Any]) -> dict[str, Any]:
    """Keys saved from ``nn.DataParallel`` lose their ``module.`` prefix."""
    if state and all(k.startswith("module.") for k in state):
        return {k[len("module.") :]: v for k, v in state.items()}
    return dict(state)


def _tensors(state: Mapping[str, Any], where: str) -> dict[str, torch.Tensor]:
    out = {}
    for key, value in state.items():
        if not isinstance(value, torch.Tensor):
            raise ValidationError(f"{where}: {key!r} is a {type(value).__name__}, expected a tensor")
        out[key] = value if value.dtype == torch.int64 else value.to(torch.float32)
    return out


def _split(content: Any, where: str) -> tuple[str, dict[str, Any], tuple[str, ...], int | None, dict[str, Any]]:
    if not isinstance(content, Mapping):
        raise ValidationError(f"{where}: found a {type(content).__name__}, expected a checkpoint dict")
    hipkin = content.get(HIPKIN_KEY) if isinstance(content.get(HIPKIN_KEY), Mapping) else {}
    epoch = content.get("epoch") if isinstance(content.get("epoch"), int) else None
    if "model_pos" in content:
        skipped = ("model_traj",) if content.get("model_traj") is not None else ()
        return "videopose3d", _strip_module(content["model_pos"]), skipped, epoch, dict(hipkin)
    if "state_dict" in content or any(str(k).startswith("backbone.") for k in content):
        state = _strip_module(content.get("state_dict", content))
        native, skipped = from_mmpose_state(state, where)
        return "mmpose", native, skipped, epoch, dict(hipkin)
    if "expand_conv.weight" in content:
        return "videopose3d", _strip_module(content), (), None, {}
    keys = ", ".join(repr(k) for k in list(content)[:_SHOWN])
    raise ValidationError(
        f"{where}: neither a VideoPose3D checkpoint (model_pos) nor an mmpose one (state_dict with backbone.*); "
        f"found keys {keys}"
    )


def settle_causal(given: bool | None, declared: bool | None, declared_by: str) -> bool:
    """Whether the model is causal: what ``declared_by`` (a file's metadata, a catalogue entry) says, or
    ``given`` where nothing is declared (default False). A ``given`` value that contradicts the declared one
    is refused: the residual alignment and the padding must be the ones the model was trained with."""
    if given is not None and not isinstance(given, bool):
        raise ValidationError(f"causal: expected True, False or None, found {given!r}")
    if declared is None:
        return bool(given)
    if given is not None and given != declared:
        raise ValidationError(
            f"causal: {declared_by} says causal={declared}, found causal={given} (given); a model runs only as it "
            f"was trained: pass causal={declared} or leave it out"
        )
    return declared


def read_checkpoint(
    path: str | Path, *, joints_in: int = 17, causal: bool | None = None, dropout: float = 0.25
) -> LifterCheckpoint:
    """Load a VideoPose3D pose model from ``path`` (either layout), safely: ``torch.load(weights_only=True)``
    allowing only the numpy ``RandomState`` of the official files. ``causal`` (not visible in the weights):
    what the file's own metadata (``hipkin.architecture.causal``) says — a contradicting ``causal`` is
    refused — else as given, else False."""
    path = Path(path)
    where = str(path)
    content = safe_torch_load(path, allow=weights_module.VIDEOPOSE3D_ALLOWED_GLOBALS)
    layout, state, skipped, epoch, hipkin = _split(content, where)
    state = _tensors(state, where)
    architecture = hipkin.get("architecture") if isinstance(hipkin.get("architecture"), Mapping) else {}
    declared = architecture.get("causal")
    is_causal = settle_causal(causal, None if declared is None else bool(declared), f"{where}'s hipkin.architecture")
    config = infer_config(state, where, joints_in=joints_in, dropout=dropout, causal=is_causal)
    return LifterCheckpoint(path, layout, state, config, skipped, epoch, hipkin)


# ------------------------------------------------------------------------------------------- writing


def save_official(
    path: str | Path,
    state: Mapping[str, torch.Tensor],
    *,
    epoch: int = 0,
    lr: float = 0.0,
    seed: int = 0,
    dtype: torch.dtype | None = None,
    hipkin: Mapping[str, Any] | None = None,
) -> Path:
    """Write ``state`` (native names) as VideoPose3D's ``run.py`` does: ``{epoch, lr, random_state (a numpy
    RandomState), optimizer, model_pos, model_traj, random_state_semi}``. ``dtype`` (e.g. float16) stores
    the floating tensors smaller; ``hipkin`` adds this library's metadata (input layout, training record)."""
    model_pos = {
        key: (value.to(dtype) if dtype is not None and value.is_floating_point() else value).detach().cpu().clone()
        for key, value in state.items()
    }
    content: dict[str, Any] = {
        "epoch": int(epoch),
        "lr": float(lr),
        "random_state": np.random.RandomState(seed),
        "optimizer": {},
        "model_pos": model_pos,
        "model_traj": None,
        "random_state_semi": np.random.RandomState(seed + 1),
    }
    if hipkin is not None:
        content[HIPKIN_KEY] = {"format": HIPKIN_FORMAT, **hipkin}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(content, str(path))
    return path


def save_mmpose(path: str | Path, state: Mapping[str, torch.Tensor], *, head: str = "head") -> Path:
    """Write ``state`` (native names) as an mmpose checkpoint: ``{meta, state_dict}`` under mmpose's names."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"mmpose_version": "written by hipkin", "head": head}
    torch.save({"meta": meta, "state_dict": to_mmpose_state(state, head=head)}, str(path))
    return path


__all__ = [
    "HIPKIN_FORMAT",
    "HIPKIN_KEY",
    "LifterCheckpoint",
    "OFFICIAL_KEYS",
    "check_state",
    "from_mmpose_state",
    "infer_config",
    "read_checkpoint",
    "save_mmpose",
    "save_official",
    "settle_causal",
    "to_mmpose_state",
]
