"""The contract checks, one function per promise a stage makes. Each raises AssertionError saying what it
found and what it expected.

Checks receive a plugin *instance* and never change it: estimators are cloned (:func:`clone`, which
first checks that ``get_params()`` covers the constructor) before fitting, and the fitted clone of an
instance is reused by the checks that need one (as a deep copy; ``check_estimator_deterministic`` fits
its own). The vision-stage checks live in :mod:`hipkin_core.testing.vision_checks`.
"""

from __future__ import annotations

import copy
import tempfile
from collections import OrderedDict
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from hipkin_core.containers import (
    ImuRecording,
    ImuSample,
    JointAngles,
    Keypoints2D,
    Keypoints3D,
    Session,
)
from hipkin_core.conventions import ANGLE_NAMES, KNOWN_UNITS
from hipkin_core.errors import HipkinError, LayoutMismatchError, ModelMismatchError, ValidationError
from hipkin_core.model_header import ModelHeader, header_differences
from hipkin_core.plausibility import ChannelLimits
from hipkin_core.stages import (
    Adapter,
    AngleExtractor,
    Estimator,
    Filter,
    SensorSource,
    Stage,
)
from hipkin_core.testing import data
from hipkin_core.testing._asserts import assert_close, assert_equal, assert_raises, param_differences
from hipkin_core.testing._registry import CHECKS, Check, applies, check_for
from hipkin_core.testing.tags import KitTags, get_tags, session_rate

DATA_KINDS = frozenset(
    {"video", "detections", "track", "keypoints2d", "keypoints3d", "angles", "imu", "session", "estimator", "hardware"}
)


def _name(plugin: Any) -> str:
    return type(plugin).__name__


# ------------------------------------------------------------------------------------ params, clone


S = TypeVar("S", bound=Stage)


def round_trip(plugin: S) -> S:
    """``type(plugin)(**plugin.get_params())``, after checking that the parameters describe the plugin:
    ``get_params()`` is a dict naming exactly the constructor's parameters (``param_names()``), and the
    rebuilt instance reports the same values. Raises AssertionError naming what differs."""
    name = _name(plugin)
    params = plugin.get_params()
    assert isinstance(params, dict), f"{name}.get_params() returned {type(params).__name__}, expected a dict"
    expected = set(type(plugin).param_names())
    left_out, extra = sorted(expected - set(params)), sorted(set(params) - expected)
    assert not left_out and not extra, (
        f"{name}.get_params() names {sorted(params)}, expected the constructor's parameters {sorted(expected)}"
        + (f": it leaves out {left_out}, so a clone would silently take their defaults" if left_out else "")
        + (f": {extra} are not parameters of {name}.__init__" if extra else "")
    )
    try:
        rebuilt = type(plugin)(**params)
    except Exception as error:  # noqa: BLE001 - a constructor refusing its own parameters is the finding
        raise AssertionError(
            f"{name}(**get_params()) raised {type(error).__name__}: {error}; expected the constructor to accept "
            f"the parameters get_params() returns"
        ) from error
    differences = param_differences(rebuilt.get_params(), params)
    assert not differences, f"{name}(**get_params()).get_params() differs from get_params(): " + "; ".join(differences)
    return rebuilt


def clone(plugin: S) -> S:
    """A new, unfitted instance with the same configuration (see :func:`round_trip`)."""
    return round_trip(plugin)


_CACHE: OrderedDict[tuple, tuple[Stage, Any]] = OrderedDict()
_CACHE_SIZE = 8


def _fingerprint(plugin: Stage) -> str | None:
    try:
        return repr(sorted(plugin.get_params().items()))
    except Exception:  # noqa: BLE001 - parameters that cannot be read: nothing is reused
        return None


def _reused(kind: str, plugin: Stage, make: Callable[[], Any], *extra: Any) -> Any:
    """``make()``, computed once per plugin instance and configuration (and ``extra`` key) and handed out
    as deep copies, so a check may change what it gets. Values that cannot be deep-copied, and plugins
    whose parameters cannot be read, are remade every time."""
    fingerprint = _fingerprint(plugin)
    if fingerprint is None:
        return make()
    key = (kind, id(plugin), fingerprint, *extra)
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is plugin:
        _CACHE.move_to_end(key)
        return copy.deepcopy(hit[1])
    value = make()
    try:
        kept = copy.deepcopy(value)
    except Exception:  # noqa: BLE001 - not copyable: not reused
        return value
    _CACHE[key] = (plugin, kept)
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return value


def clear_cache() -> None:
    """Forget the fitted clones and example bases the checks reuse."""
    _CACHE.clear()


# ------------------------------------------------------------------------------------------ any stage


@check_for(Stage)
def check_params_round_trip(plugin: Stage) -> None:
    """``get_params()`` names every constructor parameter, and ``type(p)(**p.get_params())`` rebuilds the
    same configuration."""
    round_trip(plugin)


@check_for(Stage)
def check_ports_declared(plugin: Stage) -> None:
    """The stage names what it consumes and produces, and (if registered) matches its registration."""
    from hipkin_core.plugins import get_registry
    from hipkin_core.stages import Port

    name = _name(plugin)
    consumes, produces = plugin.consumes, plugin.produces
    for side, port in (("consumes", consumes), ("produces", produces)):
        assert isinstance(port, Port), f"{name}.{side} is {type(port).__name__}, expected a Port"
        assert port.kinds, f"{name}.{side} names no data kind, expected one of {sorted(DATA_KINDS)}"
    path = f"{type(plugin).__module__}:{type(plugin).__qualname__}"
    for spec in get_registry().list(plugin.stage):
        if spec.factory_path != path:
            continue
        for declared, actual, side in ((spec.consumes, consumes, "consumes"), (spec.produces, produces, "produces")):
            if not declared:
                continue
            names = set(declared.split("|"))
            kinds, layouts = names & DATA_KINDS, names - DATA_KINDS
            if kinds:
                assert kinds & actual.kinds, (
                    f"{name} is registered as {spec.stage} {spec.name!r} with {side}={declared!r}, but the instance "
                    f"{side} {actual}: expected one of the data kinds {sorted(kinds)}"
                )
            if layouts and actual.layouts:
                found = set(actual.layout_names or ())
                assert found <= layouts, (
                    f"{name} is registered as {spec.stage} {spec.name!r} with {side}={declared!r}, but the instance "
                    f"{side} {actual}: layouts {sorted(found - layouts)} are not registered"
                )


@check_for(Stage)
def check_exclusive_params(plugin: Stage) -> None:
    """Each group of :attr:`~hipkin_core.stages.Stage.exclusive_params` names two or more parameters the
    stage takes, of which the configured stage has at most one set (not None) (the command line replaces a
    preset's one by the user's other, so a name the stage does not take would be silently dropped)."""
    name = _name(plugin)
    taken = set(type(plugin).accepted_params())
    params = plugin.get_params()
    for group in type(plugin).exclusive_params:
        assert len(group) >= 2, (
            f"{name}.exclusive_params: a group of {sorted(group)}; expected two or more parameter names"
        )
        unknown = sorted(set(group) - taken)
        assert not unknown, (
            f"{name}.exclusive_params names {unknown}, which {name} does not take; expected names among {sorted(taken)}"
        )
        given = sorted(key for key in group if params.get(key) is not None)
        assert len(given) <= 1, f"{name}: at most one of {sorted(group)} is expected set, found {given}"


@check_for(Stage)
def check_kit_tags(plugin: Stage) -> None:
    """Kit tags, when declared (``kit_tags``), are ones the kit knows, with valid values."""
    try:
        get_tags(plugin)
    except (TypeError, ValueError) as error:
        raise AssertionError(f"{_name(plugin)} declares kit tags the kit cannot use: {error}") from error


# --------------------------------------------------------------------------------------------- filter


def _angles_with_gap() -> JointAngles:
    angles = data.example_angles(length=300)
    values = np.array(angles.values)
    values[100:130, 1] = np.nan
    values[:5, 0] = np.nan
    return angles.replace(values=values)


def _same_type(out: Any, expected: type, what: str) -> None:
    assert isinstance(out, expected), f"{what} returned {type(out).__name__}, expected {expected.__name__}"


@check_for(Filter)
def check_filter_output_types(plugin: Filter) -> None:
    """Angles, 2D and 3D keypoints come back as the same type, shape, times and metadata."""
    name = _name(plugin)
    angles = data.example_angles()
    out = plugin.apply(angles)
    _same_type(out, JointAngles, f"{name}.apply(JointAngles)")
    assert out.values.shape == angles.values.shape, (
        f"{name}.apply(JointAngles): found values of shape {out.values.shape}, expected {angles.values.shape}"
    )
    assert out.columns == angles.columns, (
        f"{name}.apply(JointAngles): found columns {out.columns}, expected {angles.columns}"
    )
    assert_equal(out.times, angles.times, what=f"{name}.apply(JointAngles).times")
    if "keypoints2d" in plugin.accepted_kinds:
        kp2d, _ = data.example_keypoints2d()
        out2d = plugin.apply(kp2d)
        _same_type(out2d, Keypoints2D, f"{name}.apply(Keypoints2D)")
        assert out2d.values.shape == kp2d.values.shape, (
            f"{name}.apply(Keypoints2D): found shape {out2d.values.shape}, expected {kp2d.values.shape}"
        )
        assert out2d.layout == kp2d.layout, (
            f"{name}.apply(Keypoints2D): found layout {out2d.layout.name}, expected {kp2d.layout.name}"
        )
        assert_equal(
            out2d.scores, kp2d.scores, what=f"{name}.apply(Keypoints2D).scores (a filter must not change scores)"
        )
    if "keypoints3d" in plugin.accepted_kinds:
        kp3d, _ = data.example_keypoints3d()
        out3d = plugin.apply(kp3d)
        _same_type(out3d, Keypoints3D, f"{name}.apply(Keypoints3D)")
        assert out3d.positions.shape == kp3d.positions.shape, (
            f"{name}.apply(Keypoints3D): found shape {out3d.positions.shape}, expected {kp3d.positions.shape}"
        )
        found = (out3d.units, out3d.frame, out3d.layout.name)
        expected = (kp3d.units, kp3d.frame, kp3d.layout.name)
        assert found == expected, (
            f"{name}.apply(Keypoints3D): found (units, frame, layout) {found}, expected {expected}"
        )


@check_for(Filter)
def check_filter_no_input_mutation(plugin: Filter) -> None:
    """``filter_array`` must not write into the array it is given."""
    angles = data.example_angles()
    values, times = np.array(angles.values), np.array(angles.times)
    before = values.copy()
    plugin.filter_array(values, times)
    assert_equal(values, before, what=f"{_name(plugin)}.filter_array changed its input in place: the input afterwards")


@check_for(Filter)
def check_filter_nan_gaps(plugin: Filter) -> None:
    """NaN gaps stay NaN, at the same places, and everything else stays finite."""
    angles = _angles_with_gap()
    out = plugin.apply(angles)
    found, expected = np.isnan(out.values), np.isnan(angles.values)
    assert (found == expected).all(), (
        f"{_name(plugin)}.apply: gaps must stay gaps; found {int(found.sum())} NaN values, expected "
        f"{int(expected.sum())} at the input's NaN places ({int((found & ~expected).sum())} new, "
        f"{int((expected & ~found).sum())} filled)"
    )


@check_for(Filter)
def check_filter_deterministic(plugin: Filter) -> None:
    """Two runs on the same input give the same output."""
    angles = data.example_angles()
    assert_equal(
        plugin.apply(angles).values,
        plugin.apply(angles).values,
        what=f"{_name(plugin)}.apply: the second run on the same input, against the first",
    )


@check_for(Filter)
def check_filter_keeps_constants(plugin: Filter) -> None:
    """A constant signal passes unchanged (unit gain at 0 Hz, no offset)."""
    angles = data.example_angles()
    constant = angles.replace(values=np.full_like(angles.values, 23.5))
    assert_close(
        plugin.apply(constant).values,
        constant.values,
        atol=1e-6,
        what=f"{_name(plugin)}.apply(a constant 23.5 deg signal)",
    )


@check_for(Filter)
def check_filter_short_input(plugin: Filter) -> None:
    """Inputs shorter than any window still return one value per sample."""
    angles = data.example_angles(length=4)
    out = plugin.apply(angles)
    assert out.values.shape == angles.values.shape, (
        f"{_name(plugin)}.apply(4 samples): found shape {out.values.shape}, expected {angles.values.shape}"
    )


@check_for(Filter)
def check_filter_reduces_noise(plugin: Filter) -> None:
    """Sample-to-sample jitter on a still signal goes down."""
    rng = np.random.default_rng(1)
    angles = data.example_angles()
    noisy = angles.replace(values=10.0 + rng.normal(0.0, 2.0, angles.values.shape))
    before = np.std(np.diff(noisy.values, axis=0))
    after = np.std(np.diff(plugin.apply(noisy).values, axis=0))
    assert after < 0.8 * before, (
        f"{_name(plugin)} does not smooth: sample-to-sample jitter went from {before:.3f} to {after:.3f} deg, "
        f"expected below {0.8 * before:.3f} (80 %)"
    )


# --------------------------------------------------------------------------------------- angle stage


def _extractor_inputs(plugin: AngleExtractor) -> list[tuple[Keypoints2D | Keypoints3D, np.ndarray]]:
    """Example keypoints in every kit layout that provides the joints the extractor needs."""
    make = data.example_keypoints2d if plugin.input_kind == "keypoints2d" else data.example_keypoints3d
    layouts = [layout for layout in data.kit_layouts() if not layout.missing(plugin.required_joints)]
    assert layouts, (
        f"{_name(plugin)} needs joints {plugin.required_joints}, which none of the kit's layouts "
        f"({', '.join(layout.name for layout in data.kit_layouts())}) provides; expected joints of the shared "
        f"vocabulary"
    )
    return [make(layout) for layout in layouts]


@check_for(AngleExtractor)
def check_angles_output(plugin: AngleExtractor) -> None:
    """One row per frame, the four named angle columns, degrees, input times."""
    name = _name(plugin)
    for kp, _ in _extractor_inputs(plugin):
        out = plugin.extract(kp)
        what = f"{name}.extract({type(kp).__name__}[{kp.layout.name}])"
        _same_type(out, JointAngles, what)
        assert set(ANGLE_NAMES) <= set(out.columns), (
            f"{what}: found columns {out.columns}, expected them to include {ANGLE_NAMES}"
        )
        assert_equal(out.times, kp.times, what=f"{what}.times")
        assert np.isfinite(out.values).all(), (
            f"{what}: found {int((~np.isfinite(out.values)).sum())} non-finite angles from finite keypoints, "
            f"expected none"
        )


@check_for(AngleExtractor)
def check_angles_recover_sagittal_motion(plugin: AngleExtractor) -> None:
    """Pure sagittal hip/knee motion of a constructed skeleton is recovered as signed flexion (±2°)."""
    for kp, truth in _extractor_inputs(plugin):
        out = plugin.extract(kp)
        missing = [n for n in ANGLE_NAMES if n not in out.columns]
        assert not missing, f"{_name(plugin)}.extract: found columns {out.columns}, expected {ANGLE_NAMES}"
        got = np.stack([out.column(name) for name in ANGLE_NAMES], axis=1)
        assert_close(
            got,
            truth,
            atol=2.0,
            what=(f"{_name(plugin)}.extract on layout {kp.layout.name}: angles (deg) against the constructed ones"),
        )


@check_for(AngleExtractor)
def check_angles_rejects_other_inputs(plugin: AngleExtractor) -> None:
    """Keypoints of the other dimensionality are refused with a LayoutMismatchError."""
    other = data.example_keypoints3d if plugin.input_kind == "keypoints2d" else data.example_keypoints2d
    kp, _ = other("coco17")
    assert_raises(
        LayoutMismatchError,
        lambda: plugin.extract(kp),
        what=f"{_name(plugin)} (consumes {plugin.consumes}).extract({type(kp).__name__})",
    )


@check_for(AngleExtractor)
def check_angles_nan_frames(plugin: AngleExtractor) -> None:
    """A frame with no keypoints yields NaN angles in that frame only."""
    kp, _ = _extractor_inputs(plugin)[0]
    if isinstance(kp, Keypoints2D):
        values = np.array(kp.values)
        values[10, :, :2], values[10, :, 2] = np.nan, 0.0
        kp = kp.replace(values=values)
    else:
        positions = np.array(kp.positions)
        positions[10] = np.nan
        kp = kp.replace(positions=positions)
    out = plugin.extract(kp).values
    assert np.isnan(out[10]).all(), (
        f"{_name(plugin)}.extract: frame 10 has no keypoints; found angles {out[10]}, expected NaN"
    )
    others = np.delete(out, 10, axis=0)
    assert np.isfinite(others).all(), (
        f"{_name(plugin)}.extract: one empty frame spoiled others; found {int((~np.isfinite(others)).sum())} "
        f"non-finite angles outside frame 10, expected none"
    )


@check_for(AngleExtractor)
def check_angles_deterministic(plugin: AngleExtractor) -> None:
    """Two runs on the same keypoints give the same angles."""
    kp, _ = _extractor_inputs(plugin)[0]
    assert_equal(
        plugin.extract(kp).values,
        plugin.extract(kp).values,
        what=f"{_name(plugin)}.extract: the second run on the same keypoints, against the first",
    )


# ------------------------------------------------------------------------------------------ estimator


def data_kwargs(estimator: Estimator, tags: KitTags | None = None) -> dict[str, Any]:
    """``rate_hz`` and ``channels`` of the sessions the kit makes for ``estimator`` (its kit tags)."""
    tags = get_tags(estimator) if tags is None else tags
    return {"rate_hz": session_rate(estimator, tags), "channels": tags.channels}


def _sessions(plugin: Estimator, count: int = 3, **kwargs: Any) -> list[Session]:
    return data.example_sessions(count, **data_kwargs(plugin), **kwargs)


def _fit(plugin: Estimator, label_gap: bool = False) -> Estimator:
    model = clone(plugin)
    returned = model.fit(_sessions(plugin, label_gap=label_gap))
    assert returned is model, (
        f"{_name(plugin)}.fit() returned {type(returned).__name__ if returned is not None else None}, "
        f"expected the estimator itself"
    )
    return model


def _fitted(plugin: Estimator, *, label_gap: bool = False) -> Estimator:
    """A fitted clone of ``plugin`` (reused across checks, as a copy) — or, for an inference-only
    estimator, the plugin itself."""
    if plugin.inference_only:
        return plugin
    return _reused("fit", plugin, lambda: _fit(plugin, label_gap), label_gap)


def _held_out(plugin: Estimator, length: int = 800) -> ImuRecording:
    return data.example_sessions(1, seed=99, length=length, **data_kwargs(plugin))[0].imu


@check_for(Estimator)
def check_estimator_predict_output(plugin: Estimator) -> None:
    """predict gives named outputs on the input clock, finite, with warm-up flagged."""
    model = _fitted(plugin)
    name = _name(model)
    recording = _held_out(plugin)
    out = model.predict(recording)
    _same_type(out, JointAngles, f"{name}.predict")
    assert out.columns == model.output_names, (
        f"{name}.predict: found columns {out.columns}, expected output_names {model.output_names}"
    )
    assert_equal(out.times, recording.times, what=f"{name}.predict(...).times")
    assert np.isfinite(out.values).all(), (
        f"{name}.predict: found {int((~np.isfinite(out.values)).sum())} NaN/inf values on valid input, expected none"
    )
    expected = min(max(model.receptive_field - 1, 0), len(recording))
    flagged = int(out.warmup.sum())
    assert out.warmup[:expected].all() and not out.warmup[expected:].any(), (
        f"{name}.predict: found {flagged} warm-up samples (first unflagged: "
        f"{int(np.argmin(out.warmup)) if not out.warmup.all() else len(out.warmup)}), expected exactly the first "
        f"receptive_field - 1 = {expected}"
    )


@check_for(Estimator, needs_fit=True)
def check_estimator_learns(plugin: Estimator) -> None:
    """On learnable synthetic data the held-out error is well below the spread of the labels."""
    model = _fitted(plugin)
    session = data.example_sessions(1, seed=99, length=800, **data_kwargs(plugin))[0]
    assert session.labels is not None, "the kit's example sessions are labelled"
    out = model.predict(session.imu)
    rf = model.receptive_field
    truth = np.stack([session.labels.column(n) for n in model.output_names], axis=1)[rf:]
    rmse = np.sqrt(np.mean((out.values[rf:] - truth) ** 2))
    spread = truth.std()
    assert rmse < 0.5 * spread, (
        f"{_name(model)} did not learn the synthetic data: held-out RMSE {rmse:.2f} deg, expected below half the "
        f"label SD ({0.5 * spread:.2f} deg)"
    )


@check_for(Estimator, needs_fit=True)
def check_estimator_deterministic(plugin: Estimator) -> None:
    """Two fits with the same configuration (and seed) give the same predictions."""
    recording = _held_out(plugin)
    first = _fit(plugin).predict(recording).values
    second = _fit(plugin).predict(recording).values
    assert_close(
        second,
        first,
        atol=1e-6,
        what=f"{_name(plugin)}: a second fit on the same data and seed predicts (deg), against the first",
    )


@check_for(Estimator)
def check_estimator_save_load_round_trip(plugin: Estimator) -> None:
    """A saved and loaded model has the same interface and predicts the same numbers (±1e-6)."""
    model = _fitted(plugin)
    name = _name(model)
    recording = _held_out(plugin)
    with tempfile.TemporaryDirectory() as folder:  # models may read their files lazily: use them inside
        path = Path(folder) / "model"
        model.save(path)
        loaded = type(model).load(path)
        _same_type(loaded, type(model), f"{name}.load")
        for attribute in ("input_channels", "output_names", "rate_hz", "receptive_field"):
            found, expected = getattr(loaded, attribute), getattr(model, attribute)
            assert found == expected, f"{name}.load(saved).{attribute}: found {found!r}, expected {expected!r}"
        differences = header_differences(model.model_header(), loaded.model_header())
        assert not differences, f"{name}.load(saved).model_header() differs from the saved one: {differences}"
        assert_close(
            loaded.predict(recording).values,
            model.predict(recording).values,
            atol=1e-6,
            what=f"{name}: the loaded model's predictions (deg), against the saved model's",
        )


@check_for(Estimator)
def check_estimator_model_header(plugin: Estimator) -> None:
    """model_header() is a ModelHeader that agrees with the estimator's interface, in SI units."""
    model = _fitted(plugin)
    name = _name(model)
    header = model.model_header()
    assert isinstance(header, ModelHeader), (
        f"{name}.model_header() returned {type(header).__name__}, expected a hipkin_core.model_header.ModelHeader"
    )
    for field, expected in (
        ("input_channels", tuple(model.input_channels)),
        ("outputs", tuple(model.output_names)),
        ("rate_hz", float(model.rate_hz)),
        ("receptive_field", int(model.receptive_field)),
    ):
        found = getattr(header, field)
        assert found == expected, f"{name}.model_header().{field}: found {found!r}, expected {expected!r}"
    assert header.format, f"{name}.model_header().format is empty; set the class attribute model_format"
    model.verify_header(header, f"{name} (its own header)")


def _can_load(model_class: type[Estimator], path: Path, what: str) -> bool:
    try:
        answer = model_class.can_load(path)
    except Exception as error:  # noqa: BLE001 - can_load must answer, not raise
        raise AssertionError(
            f"{model_class.__name__}.can_load({what}) raised {type(error).__name__}: {error}; expected True or False"
        ) from error
    assert isinstance(answer, (bool, np.bool_)), (
        f"{model_class.__name__}.can_load({what}) returned {answer!r}, expected True or False"
    )
    return bool(answer)


@check_for(Estimator)
def check_estimator_can_load(plugin: Estimator) -> None:
    """``can_load`` recognises what ``save`` wrote, and says False for an unrelated file, an empty folder
    and a missing path (without raising)."""
    model = _fitted(plugin)
    model_class = type(model)
    name = model_class.__name__
    with tempfile.TemporaryDirectory() as folder:
        saved = Path(folder) / "model"
        model.save(saved)
        assert _can_load(model_class, saved, "the path save() just wrote"), (
            f"{name}.can_load(the path save() just wrote) returned False, expected True: loaders are picked by it"
        )
        note = Path(folder) / "notes.txt"
        note.write_text("not a model, just a note\n")
        empty = Path(folder) / "empty"
        empty.mkdir()
        for path, what in (
            (note, "a small text file"),
            (empty, "an empty folder"),
            (Path(folder) / "no-such-file", "a missing path"),
        ):
            assert not _can_load(model_class, path, what), f"{name}.can_load({what}) returned True, expected False"


@check_for(Estimator)
def check_estimator_streaming_matches_batch(plugin: Estimator) -> None:
    """After reset(), step() on each sample reproduces predict() (±1e-4 deg), twice in a row."""
    model = _fitted(plugin)
    recording = _held_out(plugin).select(model.input_channels)
    batch = model.predict(recording).values
    for attempt in range(2):
        model.reset()
        streamed = np.array([model.step(row) for row in recording.values])
        assert_close(
            streamed,
            batch,
            atol=1e-4,
            what=f"{_name(model)}.step (pass {attempt + 1} after reset) against predict (deg)",
        )


def _replaced(recording: ImuRecording, other: ImuRecording, rows: slice) -> ImuRecording:
    values = np.array(recording.values)
    values[rows] = other.values[rows]
    return recording.replace(values=values)


def _stream(model: Estimator, recording: ImuRecording) -> np.ndarray:
    model.reset()
    return np.array([model.step(row) for row in recording.values])


@check_for(Estimator)
def check_estimator_receptive_field(plugin: Estimator) -> None:
    """Outputs depend on the last ``receptive_field`` samples only — changing older samples leaves late
    outputs unchanged (±1e-6), in predict and in step — and on something within them."""
    model = _fitted(plugin)
    name = _name(model)
    rf = model.receptive_field
    assert isinstance(rf, (int, np.integer)) and rf >= 1, f"{name}.receptive_field is {rf!r}, expected an integer >= 1"
    rf, before, late = int(rf), 24, 16
    length = before + rf - 1 + late  # outputs from index before + rf - 1 on see none of the first `before` samples
    recording = _held_out(plugin, length).select(model.input_channels)
    other = data.example_sessions(1, seed=123, length=length, **data_kwargs(plugin))[0].imu.select(model.input_channels)
    old_changed = _replaced(recording, other, slice(0, before))
    window_changed = _replaced(recording, other, slice(length - rf, length))
    first_late = before + rf - 1
    for mode, run in (("predict", lambda r: model.predict(r).values), ("step", lambda r: _stream(model, r))):
        reference = run(recording)
        found = np.array(run(old_changed))
        found[:first_late] = reference[:first_late]  # only the late outputs are compared
        assert_close(
            found,
            reference,
            atol=1e-6,
            what=(
                f"{name}.{mode}: changing samples 0..{before - 1} changed outputs {first_late}..{length - 1}, "
                f"which lie more than receptive_field = {rf} samples after them — they depend on older samples than "
                f"receptive_field says"
            ),
        )
        change = float(np.max(np.abs(run(window_changed)[-1] - reference[-1])))
        assert change > 1e-6, (
            f"{name}.{mode}: changing the last output's receptive field (samples {length - rf}..{length - 1}) "
            f"changed it by {change:.3g}, expected it to depend on them"
        )


@check_for(Estimator)
def check_estimator_rejects_mismatched_input(plugin: Estimator) -> None:
    """A recording lacking a channel, or at another rate, is refused with ModelMismatchError."""
    model = _fitted(plugin)
    recording = _held_out(plugin)
    kept = [c for c in recording.channels if c != model.input_channels[0]]
    for bad, what in (
        (recording.select(kept), f"a recording lacking channel {model.input_channels[0]!r}"),
        (
            recording.replace(times=recording.times * 2, rate_hz=recording.rate_hz / 2),
            f"a recording at {recording.rate_hz / 2:g} Hz (the model's rate is {model.rate_hz:g} Hz)",
        ),
    ):
        assert_raises(ModelMismatchError, partial(model.predict, bad), what=f"{_name(model)}.predict({what})")


def _impossible(model: Estimator) -> tuple[int, float]:
    """A channel of ``model`` with a physical limit and a value far beyond it (10x)."""
    limits = ChannelLimits.of(model.input_channels, model.input_units, None)
    finite = np.flatnonzero(np.isfinite(limits.high) & (limits.high > 0))
    assert finite.size, (
        f"{_name(model)}: none of its input channels {list(model.input_channels)} (units {list(model.input_units)}) "
        f"has a physical limit, expected IMU channels in known units"
    )
    col = int(finite[0])
    return col, float(limits.high[col]) * 10.0


@check_for(Estimator)
def check_estimator_refuses_impossible_values(plugin: Estimator) -> None:
    """A value 10x beyond its channel's physical limit is refused with ValidationError, by ``step`` —
    leaving the history as it was (later outputs equal those of the stream without it, ±1e-6) — and
    by ``predict``."""
    model = _fitted(plugin)
    name = _name(model)
    recording = _held_out(plugin, 2 * int(model.receptive_field) + 20).select(model.input_channels)
    col, value = _impossible(model)
    channel = model.input_channels[col]
    cut = len(recording) // 2
    reference = _stream(model, recording)
    model.reset()
    streamed = [model.step(row) for row in recording.values[:cut]]
    bad = np.array(recording.values[cut], dtype=np.float64)
    bad[col] = value
    assert_raises(
        ValidationError,
        partial(model.step, bad),
        what=f"{name}.step(a sample with {channel!r} = {value:g}, beyond its physical limit)",
    )
    streamed += [model.step(row) for row in recording.values[cut:]]
    assert_close(
        np.array(streamed),
        reference,
        atol=1e-6,
        what=f"{name}.step after refusing an impossible sample, against the stream without it (the history must "
        f"be left as it was)",
    )
    values = np.array(recording.values)
    values[cut, col] = value
    assert_raises(
        ValidationError,
        partial(model.predict, recording.replace(values=values)),
        what=f"{name}.predict(a recording with {channel!r} = {value:g} at sample {cut}, beyond its physical limit)",
    )


@check_for(Estimator, needs_fit=True)
def check_estimator_label_gaps(plugin: Estimator) -> None:
    """Fitting on labels with NaN gaps works (the gaps are masked) and gives finite predictions."""
    model = _fitted(plugin, label_gap=True)
    out = model.predict(_held_out(plugin)).values
    assert np.isfinite(out).all(), (
        f"{_name(model)} fitted on labels with NaN gaps predicts {int((~np.isfinite(out)).sum())} non-finite "
        f"values, expected none"
    )


# --------------------------------------------------------------------------------------------- sensor


@check_for(SensorSource)
def check_sensor_samples(plugin: SensorSource) -> None:
    """Samples carry finite values for every declared channel at strictly increasing times."""
    plugin = clone(plugin)
    name = _name(plugin)
    channels = plugin.channels
    assert len(set(channels)) == len(channels), (
        f"{name}.channels: found duplicated names {sorted({c for c in channels if channels.count(c) > 1})}, "
        f"expected distinct ones"
    )
    previous = -np.inf
    count = 0
    try:
        for sample in plugin.samples():
            assert isinstance(sample, ImuSample), (
                f"{name}.samples() yielded {type(sample).__name__}, expected ImuSample"
            )
            values = np.asarray(sample.values)
            assert values.shape == (len(channels),), (
                f"{name}: sample {count} holds values of shape {values.shape}, expected ({len(channels)},) for "
                f"its channels"
            )
            assert np.isfinite(values).all(), (
                f"{name}: sample {count} holds non-finite values {values}, expected finite"
            )
            assert sample.time > previous, (
                f"{name}: sample {count} is at {sample.time} s after {previous} s, expected strictly increasing times"
            )
            previous, count = sample.time, count + 1
            if count >= 100:
                break
    finally:
        plugin.close()
    assert count > 0, f"{name}.samples() yielded no samples, expected some"


@check_for(SensorSource)
def check_sensor_record_and_close(plugin: SensorSource) -> None:
    """``record`` gives an ImuRecording of the declared channels in known units; ``close`` is idempotent."""
    plugin = clone(plugin)
    name = _name(plugin)
    recording = plugin.record(50)
    _same_type(recording, ImuRecording, f"{name}.record")
    assert recording.channels == plugin.channels, (
        f"{name}.record: found channels {recording.channels}, expected {plugin.channels}"
    )
    unknown = [u for u in recording.units if u not in KNOWN_UNITS]
    assert not unknown, f"{name}.record: found units {unknown}, expected units from {sorted(KNOWN_UNITS)}"
    plugin.close()
    plugin.close()


def _sensor_tagged(plugin: Any) -> bool:
    try:
        tags = get_tags(plugin)
    except (TypeError, ValueError):
        return False  # check_kit_tags reports the bad tags
    return tags.channels is not None or tags.rate_hz is not None


@check_for(SensorSource, when=_sensor_tagged)
def check_sensor_matches_tags(plugin: SensorSource) -> None:
    """A sensor's ``channels`` and ``rate_hz`` (and its samples' clock) are those its kit tags declare."""
    tags = get_tags(plugin)
    plugin = clone(plugin)
    name = _name(plugin)
    try:
        if tags.channels is not None:
            assert tuple(plugin.channels) == tags.channels, (
                f"{name}.channels: found {tuple(plugin.channels)}, expected {tags.channels} (its kit tags)"
            )
        if tags.rate_hz is not None:
            assert abs(plugin.rate_hz - tags.rate_hz) <= 1e-9 * tags.rate_hz, (
                f"{name}.rate_hz: found {plugin.rate_hz}, expected {tags.rate_hz} (its kit tags)"
            )
            recording = plugin.record(20)
            if len(recording) > 2:
                step = float(np.median(np.diff(recording.times)))
                assert abs(step * tags.rate_hz - 1.0) <= 0.05, (
                    f"{name}: samples come every {step * 1e3:.2f} ms, expected {1e3 / tags.rate_hz:.2f} ms "
                    f"({tags.rate_hz} Hz, its kit tags)"
                )
    finally:
        plugin.close()


# -------------------------------------------------------------------------------------------- adapter


def example_base(plugin: Adapter) -> Estimator:
    """The fitted estimator the adapter checks adapt: the adapter's ``example_base()``, which every adapter
    must define for the kit (reused across checks, as a copy)."""
    name = _name(plugin)
    make = getattr(plugin, "example_base", None)
    assert callable(make), (
        f"{name}.example_base is {make!r}, expected a method `def example_base(self) -> Estimator` returning a "
        f"small fitted estimator that adapt() accepts: the adapter checks adapt it"
    )

    def build() -> Estimator:
        try:
            base = make()
        except NotImplementedError as error:  # the interface's default: not written for this adapter
            raise AssertionError(
                f"{name}.example_base() is not implemented ({error or 'NotImplementedError'}), expected it to return "
                f"a small fitted estimator that adapt() accepts: the adapter checks adapt it"
            ) from error
        assert isinstance(base, Estimator), (
            f"{name}.example_base() returned {type(base).__name__}, expected a fitted Estimator"
        )
        return base

    return _reused("base", plugin, build)


def _adaptation_sessions(base: Estimator, seed: int = 7) -> list[Session]:
    return data.example_sessions(1, seed=seed, length=600, **data_kwargs(base))


@check_for(Adapter)
def check_adapter_example_base(plugin: Adapter) -> None:
    """``example_base()`` returns a fitted estimator that predicts on kit data."""
    base = example_base(plugin)
    out = base.predict(_held_out(base))
    _same_type(out, JointAngles, f"{_name(plugin)}.example_base().predict")


@check_for(Adapter)
def check_adapter_leaves_base_unchanged(plugin: Adapter) -> None:
    """``adapt`` returns a new estimator, leaves the base as it was, and is deterministic."""
    name = _name(plugin)
    base = example_base(plugin)
    recording = _held_out(base)
    before = base.predict(recording).values
    adapted = plugin.adapt(base, _adaptation_sessions(base))
    _same_type(adapted, Estimator, f"{name}.adapt")
    assert adapted is not base, f"{name}.adapt returned the base estimator itself, expected a new one"
    assert_equal(
        base.predict(recording).values, before, what=f"{name}.adapt changed the base: its predictions afterwards"
    )
    again = plugin.adapt(base, _adaptation_sessions(base))
    assert_close(
        again.predict(recording).values,
        adapted.predict(recording).values,
        atol=1e-6,
        what=(f"{name}: a second adapt() of the same base on the same sessions predicts (deg), against the first"),
    )


@check_for(Adapter)
def check_adapter_learns_the_new_data(plugin: Adapter) -> None:
    """After adapting, the model fits the labelled adaptation samples better than the base did."""
    from hipkin_core.metrics import rmse

    base = example_base(plugin)
    sessions = _adaptation_sessions(base)
    adapted = plugin.adapt(base, sessions)
    session = sessions[0]
    assert session.labels is not None, "the kit's example sessions are labelled"
    before = np.nanmean(rmse(base.predict(session.imu), session.labels))
    after = np.nanmean(rmse(adapted.predict(session.imu), session.labels))
    assert after < before, (
        f"{_name(plugin)}.adapt did not reduce the error on its own data: found {after:.2f} deg after, expected "
        f"below the base's {before:.2f} deg"
    )


@check_for(Adapter)
def check_adapter_rejects_unlabelled_sessions(plugin: Adapter) -> None:
    """Sessions without labels are refused with a HipkinError."""
    base = example_base(plugin)
    session = _adaptation_sessions(base, seed=8)[0]
    assert_raises(
        HipkinError,
        lambda: plugin.adapt(base, [session.replace(labels=None)]),
        what=f"{_name(plugin)}.adapt(sessions without labels)",
    )


# The vision-stage checks register themselves on import.
from hipkin_core.testing import vision_checks  # noqa: E402,F401  (registration)

__all__ = [
    "CHECKS",
    "Check",
    "applies",
    "check_for",
    "clear_cache",
    "clone",
    "data_kwargs",
    "example_base",
    "round_trip",
]
