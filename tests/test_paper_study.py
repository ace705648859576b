"""``hipkin experiment paper`` at tiny size: the paper preset reaches the label path, the cycles-per-speed
view labels N cycles of every speed, ``base=MODEL`` trains no AB model and scores the given one, and
results.md's findings follow from the study's own numbers."""

import csv
import re

import numpy as np
import pytest

pytest.importorskip("torch", reason="the study trains TCNs (pip install 'hipkin[train]')")

from hipkin_core.errors import ValidationError  # noqa: E402
from hipkin_plugins.experiments import paper as paper_module  # noqa: E402
from hipkin_plugins.experiments import personalisation  # noqa: E402
from hipkin_plugins.experiments.paper import run_paper_experiment  # noqa: E402

TINY = {"channels": 8, "levels": 2, "kernel_size": 3, "chunk_s": 2.0, "batch_size": 8, "num_threads": 1}
PROTOCOLS = ("1.0:20,0.6:20", "0:2,0.8:10")  # short walks: two constant speeds to label, one to score
STUDY = {
    "subjects": 2, "seed": 5, "ratio": 0.1, "ratios": (0.05, 0.1), "epochs": 1, "tcn_params": TINY,
    "adapter_params": {"max_epochs": 1, "num_threads": 1}, "protocols": PROTOCOLS,
}  # fmt: skip


def _rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """The paper preset with a cycles view (1 and 2 per speed), two strategies; the prepared subjects kept."""
    prepared = []

    def spying(*args, **kwargs):
        person = real(*args, **kwargs)
        prepared.append(person)
        return person

    real = personalisation.prepare_subject
    out = tmp_path_factory.mktemp("paper")
    with pytest.MonkeyPatch.context() as patch, pytest.warns(UserWarning):
        patch.setattr(personalisation, "prepare_subject", spying)
        run_paper_experiment(out, **STUDY, cycles_per_speed=(1, 2), preset="paper", strategies=("fine-tune", "head"))
    return out, prepared


def test_the_paper_preset_labels_through_paper_3d_and_the_presets_filter(study):
    out, prepared = study
    assert len(prepared) == 2
    for person in prepared:
        assert person.sk_vision.labels.definition == "paper-3d"
        assert person.sk_vision.metadata.label_source == "vision"
        assert any("using 51 samples" in note for note in person.label_notes), person.label_notes
    text = (out / "results.md").read_text()
    assert "preset paper: angles paper-3d, filter savgol {'window': 50, 'polyorder': 4}" in text
    assert "label path note: SavitzkyGolayFilter: window=50 is even; using 51 samples" in text


def test_the_cycles_view_labels_n_cycles_of_every_speed(study):
    out, _ = study
    rows = _rows(out / "cycles_sweep.csv")
    assert [(r["subject"], r["cycles_per_speed"]) for r in rows] == [("S01", "1"), ("S02", "1"), ("S01", "2"),
                                                                     ("S02", "2")]  # fmt: skip
    for row in rows:
        assert row["cycles_per_speed_min"] == row["cycles_per_speed_max"] == row["cycles_per_speed"]
        assert np.isfinite(
            [float(row[k]) for k in ("SK→SK_rmse_deg", "AB+SK→SK_rmse_deg", "AB+SK→SK (head)_rmse_deg")]
        ).all()
    one, two = (sum(int(r["labelled_samples"]) for r in rows if r["cycles_per_speed"] == n) for n in "12")
    assert 1.5 * one < two < 2.5 * one
    assert (out / "cycles_sweep.png").stat().st_size > 0 and len(_rows(out / "ratio_sweep.csv")) == 4
    text = (out / "results.md").read_text()
    assert "## Cycles-per-speed sweep" in text and re.search(r"^\| 2 \| [0-9.]+ ± [0-9.]+ \| 2 \|", text, re.M)


def test_results_give_reductions_per_strategy_and_adaptation_time(study):
    text = (study[0] / "results.md").read_text()
    assert re.search(r"^\| AB\+SK→SK \| [0-9.]+ ± [0-9.]+ \| -?[0-9.]+ \|", text, re.M)
    assert re.search(r"^\| AB\+SK→SK \(head\) \| ", text, re.M) and "| paper | | 9.7 | | 19.9 | |" in text
    assert re.search(r"^\| adaptation, fine-tune \| [0-9.]+ ± [0-9.]+ \| 1\.0 ± 0\.0 \|", text, re.M)
    assert re.search(r"^\| adaptation, head \| ", text, re.M)
    assert re.search(r"^\| SK model \(trained from scratch\) \| [0-9.]+ ± [0-9.]+ \| 1\.0 ± 0\.0 \|", text, re.M)
    assert re.search(r"^\| AB model \(per fold\) \| [0-9.]+ ± [0-9.]+ \| 1\.0 ± 0\.0 \|", text, re.M)


def test_the_findings_follow_from_the_studys_numbers(study):
    out, _ = study
    rows = _rows(out / "results.csv")
    means = {}
    for model in ("AB→SK", "SK→SK", "AB+SK→SK"):
        per_subject = [
            np.mean([float(r["rmse_deg"]) for r in rows if r["model"] == model and r["subject"] == s])
            for s in ("S01", "S02")
        ]
        means[model] = np.mean(per_subject)
    text = (out / "results.md").read_text()
    findings = text[text.index("## The paper's findings") :]
    worst = max(means, key=means.get)
    verdict = "reproduced" if worst == "SK→SK" else "not reproduced"
    assert f"**SK→SK is the worst pairing on SK subjects** — {verdict}: " in findings
    assert f"the worst is {worst}." in findings
    beats = means["AB+SK→SK"] < min(means["AB→SK"], means["SK→SK"])
    verdict = "reproduced" if beats else "not reproduced"
    assert f"**AB+SK→SK beats the AB and the SK model on SK subjects** — {verdict}: " in findings
    assert "**AB+SK→SK (head) beats the AB and the SK model" in findings
    joints = {}
    for model in ("AB→AB", "AB→SK", "SK→SK", "AB+SK→SK"):
        of = [r for r in rows if r["model"] == model]
        joints[model] = {j: np.mean([float(r["rmse_deg"]) for r in of if j in r["column"]]) for j in ("hip", "knee")}
    verdict = "reproduced" if all(j["knee"] > j["hip"] for j in joints.values()) else "not reproduced"
    assert f"**the knee error is above the hip error** — {verdict}: " in findings
    sweep = _rows(out / "ratio_sweep.csv")
    gap = {}
    for x in {float(r["ratio_requested"]) for r in sweep}:
        at = [r for r in sweep if float(r["ratio_requested"]) == x]
        sk, adapted = ([float(r[f"{m}_rmse_deg"]) for r in at] for m in ("SK→SK", "AB+SK→SK"))
        gap[x] = np.mean(sk) - np.mean(adapted)
    first, last = gap[min(gap)], gap[max(gap)]
    verdict = "reproduced" if first > 0 and (first - last) / first >= 0.5 else "not reproduced"
    assert f"**the SK model approaches the AB+SK model as the labelled data grow** — {verdict}: " in findings
    assert "Judged on the main comparison (ratio 0.1) and the ratio sweep" in text


@pytest.fixture(scope="module")
def base_model(tmp_path_factory):
    """A tiny TCN trained on one simulated AB walk of another seed, saved as a model file."""
    from hipkin_core.plugins import get_registry

    registry = get_registry()
    walk = personalisation.simulated_walk(registry, subject=9, gait="AB", protocol="1.0:20", seed=77, repeat=0)
    model = registry.get("estimator", "tcn", **TINY, max_epochs=1, progress=False, validation_fraction=0.0)
    path = tmp_path_factory.mktemp("base") / "ab.pt"
    model.fit([walk.session]).save(path)
    return path


def test_a_given_base_model_replaces_the_ab_training(base_model, tmp_path, monkeypatch):
    from hipkin_core.evaluation import evaluate
    from hipkin_core.models import load_estimator
    from hipkin_core.plugins import get_registry

    def no_training(*args):
        raise AssertionError("an AB model was trained although a base model was given")

    monkeypatch.setattr(paper_module, "_fit", no_training)
    study = {**STUDY, "ratios": (0.1,)}
    run_paper_experiment(tmp_path, **study, base=str(base_model))
    text = (tmp_path / "results.md").read_text()
    assert f"AB model: the given model {base_model} for every fold (no AB training" in text
    assert "| AB model (per fold) |" not in text
    walk = personalisation.simulated_walk(
        get_registry(), subject=1, gait="SK", protocol=PROTOCOLS[1], seed=STUDY["seed"], repeat=1
    )
    expected = evaluate(load_estimator(base_model), [walk.session]).scores[0]
    rows = [r for r in _rows(tmp_path / "results.csv") if r["model"] == "AB→SK" and r["subject"] == "S01"]
    got = {r["column"]: float(r["rmse_deg"]) for r in rows}
    assert got == pytest.approx(dict(zip(expected.columns, map(float, expected.rmse))))


def test_a_base_model_that_does_not_read_the_simulated_sessions_is_refused(tmp_path):
    from hipkin_core.imu_resample import resample_session
    from hipkin_core.plugins import get
    from hipkin_core.testing import data

    fitting = {**TINY, "max_epochs": 1, "progress": False, "validation_fraction": 0.0}
    fast = [resample_session(s, 100.0) for s in data.example_sessions(2)]
    get("estimator", "tcn", **fitting, rate_hz=100.0).fit(fast).save(tmp_path / "at-100hz.pt")
    hips = ("left_hip_flexion", "right_hip_flexion")
    get("estimator", "tcn", **fitting, output_names=hips).fit(data.example_sessions(2)).save(tmp_path / "hips.pt")
    for name, message in (
        ("at-100hz.pt", r"does not match the simulated sessions: .*model expects 100.0 Hz, recording is 50.0 Hz"),
        ("hips.pt", r"does not match the simulated sessions: it estimates .* \(missing \['left_knee_flexion'"),
    ):
        with pytest.raises(ValidationError, match=rf"--base .*{name}: {message}"):
            run_paper_experiment(tmp_path / "study", **STUDY, base=str(tmp_path / name))
    with pytest.raises(ValidationError, match=r"--base tcn-sim-ab-onnx: an inference-only model"):
        run_paper_experiment(tmp_path / "study", **STUDY, base="tcn-sim-ab-onnx")
    assert not (tmp_path / "study").exists(), "refused before any work"


def test_a_base_the_adapter_cannot_adapt_is_refused_before_any_subject_is_simulated(tmp_path, monkeypatch):
    from hipkin_core.plugins import get
    from hipkin_core.testing import data

    def no_simulation(*args, **kwargs):
        raise AssertionError("a subject was simulated although the base cannot be adapted")

    monkeypatch.setattr(personalisation, "prepare_subject", no_simulation)
    monkeypatch.setattr(personalisation, "simulated_walk", no_simulation)
    ridge = get("estimator", "ridge").fit(data.example_sessions(2))
    path = tmp_path / "ridge.npz"
    ridge.save(path)
    expected = r"cannot adapt a \w+; expected a trained TcnEstimator"
    with pytest.raises(ValidationError, match=rf"--base {re.escape(str(path))}: TransferAdapter: {expected}"):
        run_paper_experiment(tmp_path / "study", **STUDY, base=str(path))
    assert not (tmp_path / "study").exists(), "refused before any work"
