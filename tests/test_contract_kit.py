"""Every registered plugin passes the contract kit, built from the registry the way users get them."""

import importlib.util
import tempfile
from pathlib import Path

import pytest

from hipkin_core.plugins import get_registry
from hipkin_core.sessions import write_session
from hipkin_core.testing import check_names, data, parametrize_with_checks


def _recorded_session() -> dict:
    """A session file for the replay source (kept for the whole test run)."""
    folder = Path(tempfile.mkdtemp(prefix="hipkin-kit-"))
    write_session(data.example_sessions(1, length=300)[0], folder / "recorded")
    return {"path": str(folder / "recorded.csv")}


TINY_TCN = {
    "channels": 8,
    "levels": 3,
    "kernel_size": 3,
    "chunk_s": 2.0,
    "max_epochs": 6,
    "lr": 1e-2,
    "batch_size": 8,
    "progress": False,
    "num_threads": 1,
}


def _exported_tcn() -> dict:
    """An ONNX export of a small trained TCN, for the inference-only tcn-onnx estimator."""
    from hipkin_plugins.estimators.onnx_export import export_tcn
    from hipkin_plugins.estimators.tcn.estimator import TcnEstimator

    folder = Path(tempfile.mkdtemp(prefix="hipkin-kit-onnx-"))
    export_tcn(TcnEstimator(**TINY_TCN).fit(data.example_sessions(2, length=600)), folder / "export", simulate=False)
    return {"path": str(folder / "export")}


BUILTIN_CONFIGS = {
    ("filter", "savgol"): [{}, {"window": 9, "polyorder": 2, "min_cutoff_hz": 0.0}, {"target_cutoff_hz": 6.0}],
    ("filter", "butterworth"): [{}, {"cutoff_hz": 4.0, "order": 4}],
    ("angles", "sagittal"): [{}, {"axis_window_s": 1.0}],
    ("angles", "paper-3d"): [{}],
    ("angles", "sagittal-2d"): [{}, {"facing": "right"}],
    ("estimator", "ridge"): [{}, {"alpha": 1.0, "lags": (0, 3, 9), "windows": ()}],
    # Small networks: the kit checks behaviour, not accuracy at the paper's size (see test_tcn.py for that).
    ("estimator", "tcn"): [TINY_TCN],
    ("estimator", "tcn-onnx"): [_exported_tcn],
    ("adapter", "transfer"): [
        {"max_epochs": 5, "num_threads": 1},
        {"strategy": "head", "max_epochs": 5, "lr": 1e-2, "num_threads": 1},
    ],
    ("sensor", "simulated"): [{"protocol": "1.0:4"}, {"protocol": "0:1,0.5:3", "gait": "SK", "subject": 2}],
    ("sensor", "replay"): [_recorded_session, lambda: {**_recorded_session(), "loop": True}],
}


_VITPOSE_SIZES = (
    "same classes as vitpose-small, larger networks: the sizes differ only in architecture, whose keys, shapes "
    "and parameter counts tests/test_vitpose_model.py checks"
)

#: Stages whose kit runs in their own test file (building them here would double a slow kit or needs
#: hardware): (file whose parametrize_with_checks covers them, why not here).
KIT_ELSEWHERE: dict[tuple[str, str], tuple[str, str]] = {
    ("pose2d", "vitpose-small"): ("test_vitpose.py", "random weights, flip test off: the kit costs ~30 s once"),
    ("pose2d", "vitpose-small-onnx"): ("test_vitpose_onnx.py", "an ONNX export of random weights, made once"),
    **{("pose2d", f"vitpose-{size}"): ("test_vitpose.py", _VITPOSE_SIZES) for size in ("base", "large", "huge")},
    **{("pose2d", f"vitpose-{s}-onnx"): ("test_vitpose_onnx.py", _VITPOSE_SIZES) for s in ("base", "large", "huge")},
    **{
        ("pose2d", f"blazepose-{variant}"): (
            "test_blazepose_tflite.py",
            "needs the model files from the npm package (one class: the kit runs on lite)",
        )
        for variant in ("lite", "full", "heavy")
    },
    ("pose2d", "onnx-pose"): ("test_onnx_pose.py", "needs an ONNX model and its TOML: tiny models exported there"),
    ("sensor", "icm20948-emulated"): ("test_icm20948_emulator.py", "needs a suit file: the example suit there"),
    ("sensor", "icm20948"): ("test_icm20948_emulator.py", "real I2C hardware; its code is the emulated source's"),
}

#: What building a configuration needs beyond the stage's own ``requires`` (tcn-onnx runs without torch,
#: but the kit gets its model by training and exporting a TCN).
CONFIG_NEEDS = {("estimator", "tcn-onnx"): ("torch", "onnx")}


def _unavailable(spec) -> str | None:
    """Why this stage's kit configurations cannot be built here (missing optional modules), or None."""
    own = spec.missing_requirements()
    extra = [m for m in CONFIG_NEEDS.get((spec.stage.value, spec.name), ()) if importlib.util.find_spec(m) is None]
    if not own and not extra:
        return None
    install = spec.install if spec.install and not extra else "pip install 'hipkin[train]'"
    return f"{spec.stage.value} {spec.name!r} needs {', '.join(dict.fromkeys(own + extra))} ({install})"


def _instances(skipped: dict):
    registry = get_registry()
    for spec in registry.list():
        if (spec.stage.value, spec.name) in KIT_ELSEWHERE:
            continue
        reason = _unavailable(spec)
        if reason:
            skipped[(spec.stage.value, spec.name)] = reason
            continue
        for params in BUILTIN_CONFIGS.get((spec.stage.value, spec.name), [{}]):
            yield registry.get(spec.stage, spec.name, **(params() if callable(params) else params))


#: Stages left out because their optional dependencies are missing (e.g. a core install without torch).
SKIPPED: dict[tuple[str, str], str] = {}
PLUGINS = list(_instances(SKIPPED))


@pytest.mark.parametrize("key", list(KIT_ELSEWHERE), ids="-".join)
def test_stages_whose_kit_runs_elsewhere_are_registered_and_checked_there(key):
    file_name, _why = KIT_ELSEWHERE[key]
    assert get_registry().spec(*key) is not None
    text = (Path(__file__).parent / file_name).read_text()
    assert "parametrize_with_checks" in text, f"{file_name} runs no contract kit"


def test_every_registered_stage_is_covered():
    covered = {(p.stage.value, type(p).__name__) for p in PLUGINS}
    assert len(covered) >= len(BUILTIN_CONFIGS) - len(SKIPPED.keys() & BUILTIN_CONFIGS.keys())
    for plugin in PLUGINS:
        assert len(check_names(plugin)) >= 4, f"{plugin!r} gets too few checks"


@parametrize_with_checks(PLUGINS)
def test_builtin_plugins_pass_the_kit(plugin, check):
    check(plugin)


if SKIPPED:

    @pytest.mark.parametrize("reason", [pytest.param(r, id="-".join(k)) for k, r in SKIPPED.items()])
    def test_builtin_plugins_needing_missing_extras(reason):
        pytest.skip(reason)
