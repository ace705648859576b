"""The options of ``hipkin experiment paper``, checked: label preset, ratios, cycles per speed, strategies
and the AB base model.

* ``preset``: ``default`` labels the simulated walks with the simulator's own vision path (``sagittal``
  angles, Savitzky–Golay at the filter's default window); ``paper`` with the paper's label definitions
  and filter, exactly as ``hipkin label --preset paper`` defines them (its angles and filter stages,
  read from that preset, not repeated here), on the simulated lifted 3D keypoints of ViTPose-B.
* ``base``: ``loso`` trains the AB model of each fold on the other subjects (the paper's protocol); any
  other value is a model file or a packaged model name (as ``hipkin adapt`` loads it), used for every
  fold, after a check that its inputs and outputs match the simulated sessions.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from hipkin_core.errors import ModelMismatchError, ValidationError
from hipkin_core.plugins import Registry
from hipkin_core.stages import Adapter, Estimator

PRESETS = ("default", "paper")
STRATEGIES = ("fine-tune", "head", "replay")
LOSO = "loso"
#: A short walk of the ``simulated`` source: the channels, rate and labels every study session has.
PROBE_PROTOCOL = "1.0:2"


def label_path(preset: str) -> dict[str, Any]:
    """Keyword arguments of the simulated source's ``vision_labelled`` for ``preset`` (module docstring)."""
    if preset not in PRESETS:
        raise ValidationError(f"--preset {preset!r}: expected one of {', '.join(PRESETS)}")
    if preset == "default":
        return {}
    from hipkin_core.cli_label import PRESETS as LABEL_PRESETS
    from hipkin_core.labelling import LabellingConfig

    chain = LabellingConfig.model_validate(LABEL_PRESETS["paper"])
    path: dict[str, Any] = {"kind": "3d", "model": "base", "angles": chain.angles.name}
    if chain.angles.params:
        path["angles_params"] = dict(chain.angles.params)
    path["filter"] = None if chain.filter is None else chain.filter.name
    if chain.filter is not None and chain.filter.params:
        path["filter_params"] = dict(chain.filter.params)
    return path


def describe_label_path(preset: str, path: dict[str, Any]) -> str:
    """One line saying which label path a preset ran."""
    if not path:
        return f"preset {preset}: the simulator's vision path (angles sagittal, filter savgol at its defaults)"
    params = path.get("filter_params")
    filtered = "no filter" if path.get("filter") is None else f"filter {path['filter']} {params or '(defaults)'}"
    keypoints = f"{path.get('kind', '3d').upper()} keypoints of ViTPose-{path.get('model', 'base')}"
    return (
        f"preset {preset}: angles {path['angles']}, {filtered} (as `hipkin label --preset {preset}`), on "
        f"simulated {keypoints} at the video's 30 fps"
    )


def parse_numbers(text: str, option: str, convert: Callable[[str], Any], expected: str) -> tuple[Any, ...]:
    """A comma list of ``option`` values, each through ``convert``; ``none`` (or nothing) is the empty list."""
    if text.strip().lower() in ("", "none"):
        return ()
    try:
        values = tuple(convert(v.strip()) for v in text.split(",") if v.strip())
    except ValueError:
        raise ValidationError(f"{option} {text!r}: expected a comma list of {expected}") from None
    if len(set(values)) != len(values):
        raise ValidationError(f"{option} {text!r}: a value is repeated; expected distinct {expected}")
    return values


def parse_cycles(text: str) -> tuple[int, ...]:
    """``--cycles-per-speed``: distinct whole numbers ≥ 1, or none."""
    values = parse_numbers(text, "--cycles-per-speed", int, "whole numbers >= 1 (or none)")
    if any(v < 1 for v in values):
        raise ValidationError(f"--cycles-per-speed {text!r}: expected whole numbers >= 1, found {min(values)}")
    return values


def check_strategies(strategies: tuple[str, ...] | None, adapter_params: dict) -> tuple[str, ...]:
    """The strategies to compare, checked: known, no repeats; the default is the one the adapter
    parameters name (else fine-tune), and those parameters must not name another."""
    given = adapter_params.get("strategy")
    chosen = tuple(strategies) if strategies else (given or "fine-tune",)
    unknown = [s for s in chosen if s not in STRATEGIES]
    if unknown or len(set(chosen)) != len(chosen):
        raise ValidationError(
            f"--strategies {','.join(chosen)}: expected distinct names out of {', '.join(STRATEGIES)}"
        )
    if given is not None and given != chosen[0]:
        raise ValidationError(f"adapter strategy {given!r} and --strategies {','.join(chosen)}: give one of them")
    return chosen


def load_base(base: str | Estimator, registry: Registry, *, seed: int, adapter: Adapter) -> Estimator | None:
    """``None`` for ``loso``; else the model ``base`` names (a file or packaged name, or an estimator
    given as is), refused unless ``adapter`` can adapt it (its ``check_base``) and it
    reads and labels the simulated sessions."""
    if isinstance(base, str) and base == LOSO:
        return None
    from hipkin_core.models import describe_estimator, load_estimator

    name = base if isinstance(base, str) else type(base).__name__
    model = load_estimator(base, registry=registry) if isinstance(base, str) else base
    if describe_estimator(model)["inference_only"]:
        raise ValidationError(
            f"--base {name}: an inference-only model (e.g. an ONNX export) cannot be adapted; give the trainable "
            "model file (e.g. the .pt it was exported from)"
        )
    try:
        adapter.check_base(model)
    except ValidationError as exc:
        raise ValidationError(f"--base {name}: {exc}") from None
    from hipkin_plugins.experiments.personalisation import simulated_walk

    probe = simulated_walk(registry, subject=1, gait="AB", protocol=PROBE_PROTOCOL, seed=seed, repeat=0).session
    check_base(model, probe, name)
    return model


def check_base(model: Estimator, session: Any, name: str) -> None:
    """Refuse a base model that cannot read ``session``'s IMU (channels, rate, units, frame convention) or
    does not estimate every angle it labels."""
    try:
        model.check_compatible(session.imu)
    except ModelMismatchError as exc:
        raise ValidationError(f"--base {name}: does not match the simulated sessions: {exc}") from None
    outputs = tuple(model.model_header().outputs)
    missing = [c for c in session.labels.columns if c not in outputs]
    if missing:
        raise ValidationError(
            f"--base {name}: does not match the simulated sessions: it estimates {list(outputs)}, the sessions "
            f"are labelled {list(session.labels.columns)} (missing {missing})"
        )
