"""The command line over a table of bad inputs: each one exits with status 1 or 2, prints no traceback
and names the problem (one line for hipkin's own errors), and nothing is written or replaced.

Classes: damaged or implausible data files, time gaps and wrong rates, outputs that must not be
overwritten or cannot be written, numeric options out of range, damaged model files, non-finite
estimates. The commands run in process through ``hipkin_core.cli.main`` (as the console script does),
so any exception other than a clean exit fails the test with its traceback.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from hipkin_core import cli, cli_models
from hipkin_core.containers import SensorPlacement
from hipkin_core.locks import lock_path
from hipkin_core.sessions import write_dataset
from hipkin_core.testing.data import example_sessions
from hipkin_plugins.estimators.ridge import RidgeEstimator

PLACED = {s: SensorPlacement(segment=s, accel_range_g=8.0, gyro_range_dps=1000.0) for s in ("pelvis", "left_thigh")}


def _dataset_sessions():
    sessions = []
    for index, session in enumerate(example_sessions(4, length=300)):
        meta = session.metadata.model_copy(
            update={"subject": f"P{index % 2}", "protocol": "train" if index < 2 else "validation"}
        )
        sessions.append(session.replace(metadata=meta, imu=session.imu.replace(placements=PLACED)))
    return sessions


@pytest.fixture(scope="module")
def golden(tmp_path_factory):
    root = tmp_path_factory.mktemp("golden")
    write_dataset(_dataset_sessions(), root / "ds")
    RidgeEstimator().fit(_dataset_sessions()[:2]).save(root / "ridge.npz")
    return root


@dataclass
class Env:
    root: Path

    @property
    def ds(self) -> Path:
        return self.root / "ds"

    @property
    def model(self) -> Path:
        return self.root / "ridge.npz"

    def session(self, index: int = 0) -> tuple[Path, Path]:
        entry = json.loads((self.ds / "manifest.json").read_text())["sessions"][index]
        return self.ds / entry["csv"], self.ds / entry["sidecar"]

    def single(self) -> Path:
        """The first session's CSV, for commands that take one session file."""
        return self.session()[0]

    def edit_sidecar(self, **changes) -> None:
        _, sidecar = self.session()
        raw = json.loads(sidecar.read_text())
        raw.update(changes)
        sidecar.write_text(json.dumps(raw))

    def edit_cell(self, line: int, column: int, text: str) -> None:
        csv_path, _ = self.session()
        lines = csv_path.read_text().split("\n")
        cells = lines[line - 1].split(",")
        cells[column - 1] = text
        lines[line - 1] = ",".join(cells)
        csv_path.write_text("\n".join(lines))

    def set_times(self, times: np.ndarray) -> None:
        csv_path, _ = self.session()
        lines = csv_path.read_text().split("\n")
        for i, t in enumerate(times):
            cells = lines[i + 1].split(",")
            cells[0] = repr(float(t))
            lines[i + 1] = ",".join(cells)
        csv_path.write_text("\n".join(lines))
        self.edit_sidecar(sha256=None, block_rows=None, block_sha256=[])


@pytest.fixture
def env(golden, tmp_path):
    shutil.copytree(golden, tmp_path / "w")
    return Env(tmp_path / "w")


def run(args: list[str], capsys) -> tuple[int, str]:
    try:
        cli.main([str(a) for a in args])
        code = 0
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 1)
    captured = capsys.readouterr()
    return code, captured.out + captured.err


def TRAIN(e: Env, *extra) -> list:
    return ["train", e.ds, "--estimator", "ridge", "--out", e.root / "new.npz", *extra]


def TRAIN1(e: Env, *extra) -> list:
    """Train on the first session file alone (its own checks, not the manifest's sha256, see the edit)."""
    return ["train", e.single(), "--estimator", "ridge", "--out", e.root / "new.npz", *extra]


def EVAL(e: Env, model=None, *extra) -> list:
    return ["evaluate", model or e.model, e.ds, *extra]


def _pk_bytes(path: Path) -> Path:
    path.write_bytes(b"PK\x03\x04" + np.random.default_rng(0).bytes(300))
    return path


def _truncated(path: Path, source: Path) -> Path:
    data = source.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


def _locked(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    lock_path(path).write_text(json.dumps({"pid": os.getpid(), "host": os.uname().nodename, "created": 0.0}))
    return path


def _nan_model(e: Env) -> Path:
    model = RidgeEstimator.load(e.model)
    model.coef_ = np.array(model.coef_)
    model.coef_[0, 0] = np.nan
    model.save(e.root / "nan.npz")
    return e.root / "nan.npz"


def _export_dir(e: Env, meta) -> Path:
    folder = e.root / "export"
    folder.mkdir()
    if meta is not None:
        (folder / "model.json").write_text(meta if isinstance(meta, str) else json.dumps(meta))
    return folder


def _drop_rows(e: Env) -> None:
    csv_path, _ = e.session()
    lines = csv_path.read_text().split("\n")
    csv_path.write_text("\n".join(lines[:10] + lines[11:]))


def _cut_after_edit(e: Env) -> None:
    e.edit_cell(5, 2, "0.25")
    csv_path, _ = e.session()
    data = csv_path.read_bytes()
    csv_path.write_bytes(data[:-7])


def _manifest(e: Env, index: int = 0, **changes) -> None:
    path = e.ds / "manifest.json"
    raw = json.loads(path.read_text())
    raw["sessions"][index].update(changes)
    path.write_text(json.dumps(raw))


def _manifest_subjects(e: Env) -> None:
    """Make both training sessions one subject's (sidecars, manifest and checksums kept consistent)."""
    for index in (0, 1):
        csv_path, sidecar = e.session(index)
        raw = json.loads(sidecar.read_text())
        raw["metadata"]["subject"] = "P0"
        sidecar.write_text(json.dumps(raw))
        _manifest(e, index, subject="P0")


def _gap(e: Env) -> None:
    times = np.arange(300) / 50.0
    times[150:] += 4.0
    e.set_times(times)


# Each case: id -> (setup returning the arguments, words the message must contain).
Case = tuple[Callable[[Env], list], tuple[str, ...]]
CASES: dict[str, Case] = {
    # ------------------------------------------------------------------ data files
    "data-missing": (lambda e: TRAIN(e)[:1] + [e.root / "nope"] + TRAIN(e)[2:], ("nope", "no such dataset")),
    "csv-empty": (lambda e: (e.session()[0].write_bytes(b""), TRAIN1(e))[1], ("found no data rows, expected 300",)),
    "csv-header-only": (
        lambda e: (e.session()[0].write_text(e.session()[0].read_text().split("\n")[0] + "\n"), TRAIN1(e))[1],
        ("found no data rows, expected 300",),
    ),
    "sidecar-missing": (lambda e: (e.session()[1].unlink(), TRAIN(e))[1], ("not found",)),
    "sidecar-bad-json": (lambda e: (e.session()[1].write_text("{nope"), TRAIN(e))[1], ("invalid JSON", "line 1")),
    "sidecar-a-list": (lambda e: (e.session()[1].write_text("[1, 2]"), TRAIN(e))[1], ("expected a JSON object",)),
    "sidecar-a-folder": (
        lambda e: (e.session()[1].unlink(), e.session()[1].mkdir(), ["plot", e.single()])[2],
        ("sidecar not found",),
    ),
    "sidecar-wrong-format": (lambda e: (e.edit_sidecar(format="other"), TRAIN(e))[1], ("format is 'other'",)),
    "sidecar-version-99": (lambda e: (e.edit_sidecar(version=99), TRAIN(e))[1], ("version 99 is not supported",)),
    "sidecar-rate-negative": (lambda e: (e.edit_sidecar(rate_hz=-50), TRAIN(e))[1], ("rate_hz",)),
    "sidecar-bad-blocks": (lambda e: (e.edit_sidecar(block_sha256=["xyz"]), TRAIN(e))[1], ("block_sha256",)),
    "sidecar-unknown-unit": (
        lambda e: (
            e.edit_sidecar(channels=[{**c, "unit": "g"} for c in json.loads(e.session()[1].read_text())["channels"]]),
            TRAIN(e),
        )[1],
        ("unknown unit 'g'",),
    ),
    "cell-not-a-number": (lambda e: (e.edit_cell(5, 3, "3x"), TRAIN1(e))[1], ("line 5, column 3", "'3x'")),
    "cell-nan-imu": (lambda e: (e.edit_cell(6, 2, "nan"), TRAIN1(e))[1], ("line 6, column 2", "finite")),
    "cell-inf-label": (lambda e: (e.edit_cell(7, 21, "inf"), TRAIN1(e))[1], ("line 7, column 21",)),
    "cell-accel-beyond-full-scale": (
        lambda e: (e.edit_cell(8, 2, "500.0"), e.edit_sidecar(sha256=None, block_sha256=[]), TRAIN1(e))[2],
        ("line 8, column 2 ('pelvis_accel_x')", "found 500.0", "8 g full scale"),
    ),
    "cell-1e30": (
        lambda e: (e.edit_cell(9, 14, "1e30"), e.edit_sidecar(sha256=None, block_sha256=[]), TRAIN1(e))[2],
        ("line 9, column 14 ('right_thigh_accel_x')", "1e+30", "physical limit"),
    ),
    "cell-beyond-float32": (
        lambda e: (e.edit_cell(9, 5, "3.5e38"), e.edit_sidecar(sha256=None, block_sha256=[]), TRAIN1(e))[2],
        ("line 9, column 5", "3.5e+38"),
    ),
    "label-1e30": (
        lambda e: (e.edit_cell(10, 20, "1e30"), e.edit_sidecar(sha256=None, block_sha256=[]), TRAIN1(e))[2],
        ("line 10, column 20", "deg, expected an angle within ±180"),
    ),
    "fields-missing": (lambda e: (e.edit_cell(11, 3, "1,2"), TRAIN1(e))[1], ("line 11: found 24 fields, expected 23",)),
    "time-not-increasing": (lambda e: (e.edit_cell(12, 1, "0.0"), TRAIN1(e))[1], ("line 12", "does not increase")),
    "time-gap-4s": (lambda e: (_gap(e), TRAIN1(e))[1], ("line 152", "a gap of 4.02 s", "--split-gaps")),
    "time-46hz-as-50hz": (
        lambda e: (e.set_times(np.arange(300) / 46.0), TRAIN1(e))[1],
        ("advance at 46 Hz", "declared rate is 50 Hz"),
    ),
    "time-gap-evaluate": (lambda e: (_gap(e), ["evaluate", e.model, e.single()])[1], ("a gap of 4.02 s",)),
    "row-edited": (lambda e: (e.edit_cell(5, 2, "0.25"), TRAIN1(e))[1], ("sha256", "does not match")),
    "row-edited-then-cut": (
        lambda e: (_cut_after_edit(e), TRAIN1(e))[1],
        ("lines 2-300 (the last block before the cut", "does not match"),
    ),
    "row-removed": (lambda e: (_drop_rows(e), TRAIN1(e))[1], ("found 299 data rows, expected 300",)),
    "csv-not-utf8": (lambda e: (e.session()[0].write_bytes(b"time\n\xff\xfe\n1\n"), TRAIN1(e))[1], ("not UTF-8",)),
    "header-missing-column": (
        lambda e: (e.edit_cell(1, 3, "other"), TRAIN1(e))[1],
        ("line 1", "missing column(s) 'pelvis_accel_y'"),
    ),
    "manifest-bad-json": (lambda e: ((e.ds / "manifest.json").write_text("{"), TRAIN(e))[1], ("invalid JSON",)),
    "manifest-missing-file": (lambda e: (_manifest(e, csv="gone.csv"), TRAIN(e))[1], ("gone.csv",)),
    "manifest-sha": (lambda e: (_manifest(e, sha256="0" * 64), TRAIN(e))[1], ("sha256 of", "expected 0000")),
    "manifest-subject": (lambda e: (_manifest(e, subject="P9"), TRAIN(e))[1], ("subject is 'P9' in the manifest",)),
    "manifest-absent": (lambda e: ((e.ds / "manifest.json").unlink(), TRAIN(e))[1], ("manifest not found",)),
    "sidecar-drops-label-columns": (
        lambda e: (e.edit_sidecar(labels=None), ["train", e.single(), "--estimator", "ridge", "--out", e.root / "m"])[
            1
        ],
        ("line 1",),
    ),
    "gait-matches-none": (lambda e: TRAIN(e, "--gait", "XX"), ("no sessions match gait='XX'",)),
    "plot-missing-session": (lambda e: ["plot", e.root / "none.csv"], ("sidecar not found",)),
    # ------------------------------------------------------------------ outputs
    "train-out-exists": (
        lambda e: ((e.root / "notes.txt").write_text("mine"), TRAIN(e)[:-1] + [e.root / "notes.txt"])[1],
        ("notes.txt: already exists; pass --force",),
    ),
    "train-out-is-folder": (lambda e: TRAIN(e)[:-1] + [e.ds], ("is a folder; expected a file name",)),
    "train-out-missing-folder": (
        lambda e: TRAIN(e)[:-1] + [e.root / "no" / "m.npz"],
        ("does not exist; expected an existing folder",),
    ),
    "train-out-parent-is-file": (lambda e: TRAIN(e)[:-1] + [e.model / "m.npz"], ("is not a folder",)),
    "train-out-locked": (
        lambda e: TRAIN(e)[:-1] + [_locked(e.root / "busy.npz")],
        ("another writer", f"pid {os.getpid()}", "model file"),
    ),
    "evaluate-out-is-file": (lambda e: EVAL(e, None, "--out", e.model), ("is a file; expected a folder",)),
    "evaluate-out-not-empty": (lambda e: EVAL(e, None, "--out", e.ds), ("already holds files; pass --force",)),
    "loso-out-not-empty": (
        lambda e: ["loso", e.ds, "--estimator", "ridge", "--out", e.ds],
        ("already holds files; pass --force",),
    ),
    "adapt-out-exists": (
        lambda e: ["adapt", e.model, e.ds, "--out", e.model],
        ("already exists; pass --force",),
    ),
    "export-out-is-file": (lambda e: ["export", e.model, "--out", e.model], ("ridge.npz",)),
    "simulate-into-dataset": (
        lambda e: ["simulate", "--out", e.ds, "--subjects", "1"],
        ("already holds dataset files", "--overwrite"),
    ),
    "simulate-out-is-file": (lambda e: ["simulate", "--out", e.model, "--subjects", "1"], ("not a folder",)),
    "simulate-locked": (
        lambda e: ["simulate", "--out", (_locked(e.root / "fresh" / "manifest.json"), e.root / "fresh")[1]],
        ("another writer", "dataset"),
    ),
    "demo-out-not-empty": (lambda e: ["demo", "--out", e.ds], ("already holds files; pass --force",)),
    "paper-out-not-empty": (lambda e: ["experiment", "paper", "--out", e.ds], ("already holds files; pass --force",)),
    # ------------------------------------------------------------------ numeric options
    "adapt-ratio-negative": (
        lambda e: ["adapt", e.model, e.ds, "--out", e.root / "a.pt", "--ratio", "-0.5"],
        ("--ratio: found -0.5, expected a number in (0, 1]",),
    ),
    "adapt-ratio-nan": (lambda e: ["adapt", e.model, e.ds, "--out", e.root / "a.pt", "--ratio", "nan"], ("nan",)),
    "adapt-ratio-above-1": (lambda e: ["adapt", e.model, e.ds, "--out", e.root / "a", "--ratio", "1.5"], ("1.5",)),
    "adapt-ratio-zero": (lambda e: ["adapt", e.model, e.ds, "--out", e.root / "a", "--ratio", "0"], ("found 0.0",)),
    "adapt-ratio-inf": (lambda e: ["adapt", e.model, e.ds, "--out", e.root / "a", "--ratio", "inf"], ("inf",)),
    "adapt-ratio-text": (lambda e: ["adapt", e.model, e.ds, "--out", e.root / "a", "--ratio", "lots"], ("--ratio",)),
    "demo-ratio-negative": (lambda e: ["demo", "--out", e.root / "d", "--ratio", "-1"], ("--ratio: found -1.0",)),
    "demo-epochs-zero": (lambda e: ["demo", "--out", e.root / "d", "--epochs", "0"], ("--epochs",)),
    "paper-ratios-text": (
        lambda e: ["experiment", "paper", "--out", e.root / "p", "--ratios", "0.1,abc"],
        ("--ratios '0.1,abc'",),
    ),
    "paper-ratios-above-1": (
        lambda e: ["experiment", "paper", "--out", e.root / "p", "--ratios", "0.1,2"],
        ("--ratios: found 2.0",),
    ),
    "paper-ratio-nan": (lambda e: ["experiment", "paper", "--out", e.root / "p", "--ratio", "nan"], ("--ratio",)),
    "paper-subjects-one": (
        lambda e: ["experiment", "paper", "--out", e.root / "p", "--subjects", "1"],
        ("--subjects",),
    ),
    "train-epochs-zero": (lambda e: TRAIN(e, "--epochs", "0"), ("--epochs",)),
    "simulate-subjects-zero": (lambda e: ["simulate", "--out", e.root / "s", "--subjects", "0"], ("--subjects",)),
    "simulate-protocol-negative": (
        lambda e: ["simulate", "--out", e.root / "s", "--subjects", "1", "--protocol", "-1:5"],
        ("--protocol '-1:5'",),
    ),
    "simulate-protocol-nan": (
        lambda e: ["simulate", "--out", e.root / "s", "--subjects", "1", "--protocol", "nan:5"],
        ("--protocol 'nan:5'",),
    ),
    "simulate-protocol-bogus": (
        lambda e: ["simulate", "--out", e.root / "s", "--protocol", "bogus"],
        ("unknown protocol 'bogus'",),
    ),
    "simulate-profile-bad": (
        lambda e: ["simulate", "--out", e.root / "s", "--protocol", "1.0:"],
        ("speed profile '1.0:'",),
    ),
    "simulate-gait-bad": (lambda e: ["simulate", "--out", e.root / "s", "--gait", "xx"], ("--gait",)),
    "train-set-no-equals": (lambda e: TRAIN(e, "--set", "alpha"), ("--set 'alpha': expected KEY=VALUE",)),
    "train-set-unknown": (lambda e: TRAIN(e, "--set", "alpah=3"), ("takes no parameter alpah",)),
    "train-config-missing": (lambda e: TRAIN(e, "--config", e.root / "none.toml"), ("none.toml",)),
    "train-config-bad": (
        lambda e: ((e.root / "c.toml").write_text("[estimator\n"), TRAIN(e, "--config", e.root / "c.toml"))[1],
        ("c.toml: cannot read the TOML config",),
    ),
    "train-estimator-unknown": (lambda e: TRAIN(e)[:3] + ["nope"] + TRAIN(e)[4:], ("nope",)),
    # ------------------------------------------------------------------ model files
    "model-missing": (lambda e: EVAL(e, e.root / "none.npz"), ("no such model file",)),
    "model-empty-npz": (lambda e: EVAL(e, (e.root / "e.npz", (e.root / "e.npz").write_bytes(b""))[0]), ("e.npz",)),
    "model-truncated-npz": (lambda e: EVAL(e, _truncated(e.root / "t.npz", e.model)), ("t.npz",)),
    "model-pk-bytes-npz": (lambda e: EVAL(e, _pk_bytes(e.root / "pk.npz")), ("pk.npz",)),
    "model-pk-bytes-pt": (lambda e: EVAL(e, _pk_bytes(e.root / "pk.pt")), ("pk.pt",)),
    "model-empty-pt": (lambda e: EVAL(e, (e.root / "e.pt", (e.root / "e.pt").write_bytes(b""))[0]), ("e.pt",)),
    "model-text-file": (lambda e: EVAL(e, (e.root / "m.txt", (e.root / "m.txt").write_text("hi"))[0]), ("m.txt",)),
    "model-pk-forced-loader": (
        lambda e: EVAL(e, _pk_bytes(e.root / "pk.npz"), "--estimator", "ridge"),
        ("pk.npz: not a hipkin ridge model",),
    ),
    "model-folder-without-json": (lambda e: EVAL(e, _export_dir(e, None)), ("export",)),
    "onnx-json-bad": (lambda e: EVAL(e, _export_dir(e, "{nope")), ("model.json",)),
    "onnx-json-list": (lambda e: EVAL(e, _export_dir(e, [1])), ("model.json",)),
    "onnx-json-wrong-types": (
        lambda e: EVAL(
            e,
            _export_dir(
                e,
                {
                    "format": "hipkin-tcn-onnx",
                    "format_version": 1,
                    **{k: [] for k in ("channels", "units", "outputs", "sha256", "state")},
                    "files": ["a"],
                    "rate_hz": 50,
                    "receptive_field": 3,
                    "frame_convention": "x",
                },
            ),
        ),
        ("model.json",),
    ),
    "model-wrong-loader": (
        lambda e: EVAL(e, e.model, "--estimator", "tcn-onnx"),
        ("ridge.npz", "not a hipkin TCN ONNX export"),
    ),
    "nonfinite-estimates": (lambda e: EVAL(e, _nan_model(e)), ("estimates are not finite", "--allow-nonfinite")),
    "loso-no-test-sessions": (
        lambda e: ["loso", e.ds, "--estimator", "ridge", "--test-protocol", "none"],
        ("--test-protocol 'none'", "protocols ['train', 'validation']"),
    ),
    "loso-no-train-sessions": (
        lambda e: ["loso", e.ds, "--estimator", "ridge", "--train-protocol", "x"],
        ("--train-protocol 'x'",),
    ),
    "loso-one-training-subject": (
        lambda e: (
            ["loso", e.ds, "--estimator", "ridge", "--train-protocol", "train", "--gait", "AB"] + ["--set", "lags=[0]"]
            if (_manifest_subjects(e) or True)
            else []
        ),
        ("at least 2 subjects",),
    ),
    # ------------------------------------------------------------------ plot --out, OS errors in every command
    "plot-out-exists": (
        lambda e: ((e.root / "walk.png").write_text("mine"), ["plot", e.single(), "--out", e.root / "walk.png"])[1],
        ("walk.png: already exists; pass --force",),
    ),
    "plot-default-out-exists": (
        lambda e: (e.single().with_suffix(".png").write_text("mine"), ["plot", e.single()])[1],
        (".png: already exists; pass --force",),
    ),
    "plot-out-is-folder": (lambda e: ["plot", e.single(), "--out", e.ds], ("is a folder; expected a file name",)),
    "plot-out-name-too-long": (
        lambda e: ["plot", e.single(), "--out", e.root / ("x" * 300 + ".png")],
        ("x" * 300 + ".png: File name too long",),
    ),
}


#: Cases whose loader needs an optional module: without it (the torch-free core profile) the refusal must
#: instead name the missing module and the extra that brings it.
NEEDS = {
    case: ("onnxruntime", "pip install 'hipkin[runtime]'")
    for case in ("model-wrong-loader", "onnx-json-bad", "onnx-json-list", "onnx-json-wrong-types")
}


def _traceback_free(text: str) -> bool:
    return "Traceback" not in text and 'File "' not in text


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_is_refused_cleanly(case, env, capsys, monkeypatch):
    monkeypatch.setattr(cli.errors, "width", 4000)  # one line must not be wrapped by the terminal width
    setup, words = CASES[case]
    if case in NEEDS and importlib.util.find_spec(NEEDS[case][0]) is None:
        words = NEEDS[case]
    args = setup(env)
    before = {p: p.read_bytes() for p in env.root.rglob("*") if p.is_file()}
    code, text = run(args, capsys)
    assert code in (1, 2), f"{case}: exit status {code}, expected 1 or 2; output:\n{text}"
    assert _traceback_free(text), f"{case}: traceback printed:\n{text}"
    for word in words:
        assert word in text, f"{case}: message does not name {word!r}:\n{text}"
    if code == 1:
        errors = [line for line in text.splitlines() if line.startswith("error:")]
        assert len(errors) == 1 and text.strip().endswith(errors[0].strip()), f"{case}: not one error line:\n{text}"
    after = {p: p.read_bytes() for p in env.root.rglob("*") if p.is_file()}
    changed = [p for p in before if p in after and after[p] != before[p]]
    lost = [p for p in before if p not in after and p.suffix != ".lock"]
    assert not changed and not lost, f"{case}: files changed {changed} or lost {lost}"


def test_the_table_covers_eighty_cases():
    assert len(CASES) >= 80


def test_nonfinite_estimates_are_counted_when_allowed(env, capsys, monkeypatch):
    monkeypatch.setattr(cli_models.console, "width", 4000)
    code, text = run(EVAL(env, _nan_model(env), "--allow-nonfinite", "--out", env.root / "rep"), capsys)
    assert code == 0, text
    assert "estimates are not finite" in text
    assert "non-finite estimates (NaN/inf) were left out" in (env.root / "rep" / "summary.md").read_text()


def test_train_force_replaces_and_leaves_no_temporary_file(env, capsys):
    (env.root / "notes.txt").write_text("mine")
    code, text = run(TRAIN(env)[:-1] + [env.root / "notes.txt", "--force"], capsys)
    assert code == 0, text
    assert RidgeEstimator.can_load(env.root / "notes.txt")
    assert not [p for p in env.root.iterdir() if p.name.startswith(".") or p.suffix == ".lock"]


def test_split_gaps_trains_on_the_segments(env, capsys, monkeypatch):
    monkeypatch.setattr(cli_models.console, "width", 4000)
    _gap(env)
    code, text = run(TRAIN1(env, "--split-gaps"), capsys)
    assert code == 0, text
    assert "trained ridge on 2 sessions" in text


def test_an_os_error_in_models_is_one_line(env, capsys, monkeypatch):
    """``hipkin models import`` with a weights cache that is a file: the OS error is ``error: FILE: reason``."""
    monkeypatch.setattr(cli.errors, "width", 4000)
    blocker = env.root / "cache-is-a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("HIPKIN_WEIGHTS_DIR", str(blocker))
    code, text = run(["models", "import", "yolo11n-pose", env.model], capsys)
    assert code == 1 and _traceback_free(text), text
    assert text.strip().splitlines() == [f"error: {blocker}: File exists"], text
    assert blocker.read_text() == "not a folder"


def test_plot_force_replaces_the_picture_and_leaves_no_temporary_file(env, capsys):
    target = env.root / "walk.png"
    target.write_text("mine")
    code, text = run(["plot", env.single(), "--out", target, "--force"], capsys)
    assert code == 0, text
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p for p in env.root.iterdir() if p.name.startswith(".") or p.suffix == ".lock"]
