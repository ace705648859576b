"""The files of ``hipkin experiment paper`` (:func:`write_results`): the evaluation report of the main
comparison, and beyond it the reductions next to the paper's, adaptation time, the ratio and
cycles-per-speed sweeps, and the paper's findings, each judged "reproduced" or "not reproduced" from the
numbers by a small function of them (:func:`findings`).

Every number here is a mean over subjects (leave-one-subject-out: one held-out subject per fold), ± the
SD over subjects where one is given; an RMSE of a subject is its mean over the four angles.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hipkin_core.errors import ValidationError
from hipkin_core.evaluation import Evaluation
from hipkin_plugins.experiments.paper_options import LOSO, describe_label_path
from hipkin_plugins.experiments.paper_points import SK_PAIRINGS, StudyPoints, amount_value, pairing, write_csv
from hipkin_plugins.experiments.personalisation import PAIRINGS, concatenate, improvement, merge

#: The paper's RMSE reductions of the AB+SK model on SK subjects: vs the AB model, vs the SK model (%).
PAPER_VS_AB = 9.7
PAPER_VS_SK = 19.9
#: Finding (d) counts as reproduced when the SK − AB+SK gap closes by at least this fraction over the sweep.
APPROACH_CLOSED = 0.5
#: The sweeps' x keys (columns of their CSVs) and the names the report gives them.
SWEEP_NAMES = {"ratio_requested": "ratio", "cycles_per_speed": "cycles per speed"}


def pm(values: Sequence[float], digits: int = 2) -> str:
    """``mean ± SD`` of ``values`` (SD over them, ddof 1; the mean alone for one value)."""
    data = np.asarray([v for v in values if v is not None and np.isfinite(v)], dtype=float)
    if data.size == 0:
        return "—"
    if data.size == 1:
        return f"{data[0]:.{digits}f}"
    return f"{data.mean():.{digits}f} ± {data.std(ddof=1):.{digits}f}"


def subject_means(evaluation: Evaluation) -> dict[str, float]:
    """Each subject's RMSE (deg, mean over the angles and its sessions)."""
    table: dict[str, list[float]] = {}
    for score in evaluation.scores:
        table.setdefault(score.subject, []).append(float(np.nanmean(score.rmse)))
    return {subject: float(np.mean(values)) for subject, values in table.items()}


def joint_means(evaluation: Evaluation) -> dict[str, float]:
    """Mean RMSE over subjects of the hip angles and of the knee angles (``hip``, ``knee``)."""
    summary = evaluation.summary
    return {
        joint: float(np.nanmean([m for c, m in zip(summary.columns, summary.mean) if joint in c]))
        for joint in ("hip", "knee")
    }


def reduction_lines(adapted: Sequence[Evaluation], ab: Evaluation, sk: Evaluation) -> list[str]:
    """Per adapted model (strategy): its RMSE reductions on SK subjects vs the AB and the SK model, from
    the means over subjects and as mean ± SD of the per-subject reductions, next to the paper's."""
    ab_of, sk_of = subject_means(ab), subject_means(sk)
    lines = [
        "| AB+SK model | RMSE (deg) | reduction vs AB (%) | per subject | reduction vs SK (%) | per subject |",
        "|---|---|---|---|---|---|",
    ]
    for evaluation in adapted:
        own = subject_means(evaluation)
        mean = float(np.mean(list(own.values())))
        cells = [evaluation.name, pm(list(own.values()))]
        for reference in (ab_of, sk_of):
            cells.append(f"{improvement(float(np.mean(list(reference.values()))), mean):.1f}")
            cells.append(pm([improvement(reference[s], own[s]) for s in own], 1))
        lines.append("| " + " | ".join(cells) + " |")
    lines.append(f"| paper | | {PAPER_VS_AB} | | {PAPER_VS_SK} | |")
    return lines


def cost_lines(rows: Sequence[tuple[str, Sequence[float], Sequence[int | None]]]) -> list[str]:
    """``(what, seconds per subject, epochs per subject)`` rows as a table of mean ± SD."""
    lines = ["| model | seconds per subject | epochs |", "|---|---|---|"]
    for what, seconds, epochs in rows:
        known = [float(e) for e in epochs if e is not None]
        lines.append(f"| {what} | {pm(seconds, 1)} | {pm(known, 1) if known else 'not recorded'} |")
    return lines


def sweep_points(rows: Sequence[Mapping], x_key: str) -> list[Any]:
    """The distinct ``x_key`` values of a sweep's rows, smallest first (whatever order they were asked in)."""
    return sorted(dict.fromkeys(r[x_key] for r in rows))


def sweep_table(rows: Sequence[Mapping], x_key: str, x_name: str, models: Sequence[str]) -> list[str]:
    """A sweep (``ratio_sweep.csv`` / ``cycles_sweep.csv`` rows) as a table of mean ± SD over subjects,
    smallest sweep point first."""
    header = [f"{x_name} asked", "ratio taken", "cycles per speed taken", "labelled samples", *models, "label RMSE"]
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for x in sweep_points(rows, x_key):
        at = [r for r in rows if r[x_key] == x]
        low, high = min(r["cycles_per_speed_min"] for r in at), max(r["cycles_per_speed_max"] for r in at)
        cells = [f"{x:g}", pm([r["ratio"] for r in at], 3), f"{low}" if low == high else f"{low}–{high}"]
        cells.append(pm([r["labelled_samples"] for r in at], 0))
        cells += [pm([r[f"{m}_rmse_deg"] for r in at]) for m in models]
        cells.append(pm([r["label_rmse_deg"] for r in at]))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def sweep_means(rows: Sequence[Mapping], x_key: str, model: str) -> list[tuple[float, float]]:
    """``(x, mean RMSE over subjects of model)`` per sweep point, smallest x first."""
    return [
        (float(x), float(np.mean([r[f"{model}_rmse_deg"] for r in rows if r[x_key] == x])))
        for x in sweep_points(rows, x_key)
    ]


def plot_sweep(rows: Sequence[Mapping], x_key: str, x_label: str, path: Path, *, scale: float = 1.0) -> None:
    """RMSE (mean ± SD over subjects) of the AB, SK and AB+SK models along a sweep."""
    from hipkin_core.plots import _pyplot, _save

    plt = _pyplot()
    xs = sweep_points(rows, x_key)
    figure, axis = plt.subplots(figsize=(6, 4))
    for key, label in (
        ("SK→SK_rmse_deg", "SK model"),
        ("AB+SK→SK_rmse_deg", "AB+SK model"),
        ("AB→SK_rmse_deg", "AB model"),
    ):
        values = [np.array([r[key] for r in rows if r[x_key] == x]) for x in xs]
        means = [v.mean() for v in values]
        spread = [v.std(ddof=1) if len(v) > 1 else 0.0 for v in values]
        axis.errorbar(np.array(xs, dtype=float) * scale, means, yerr=spread, capsize=3, label=label)
    axis.set_xlabel(x_label)
    axis.set_ylabel("RMSE on SK validation (deg)")
    axis.legend()
    axis.grid(alpha=0.3)
    _save(figure, path, plt)


@dataclass(frozen=True)
class Finding:
    """One of the paper's findings: ``reproduced`` (None: the study cannot tell) and the numbers why."""

    claim: str
    reproduced: bool | None
    evidence: str

    def line(self) -> str:
        verdict = {True: "reproduced", False: "not reproduced", None: "not assessed"}[self.reproduced]
        return f"- **{self.claim}** — {verdict}: {self.evidence}"


def adaptation_finding(name: str, ab_sk: float, ab: float, sk: float) -> Finding:
    """(a) The AB+SK model beats both the AB and the SK model on SK subjects (paper: by 9.7 % and 19.9 %)."""
    vs_ab, vs_sk = improvement(ab, ab_sk), improvement(sk, ab_sk)
    beats = vs_ab > 0 and vs_sk > 0
    size = [
        f"{what} {value:.1f} % ({'above' if value > paper else 'below'} the paper's {paper} %)"
        for what, value, paper in (("vs AB", vs_ab, PAPER_VS_AB), ("vs SK", vs_sk, PAPER_VS_SK))
    ]
    return Finding(
        f"{name} beats the AB and the SK model on SK subjects",
        beats,
        f"{name} {ab_sk:.2f}°, AB→SK {ab:.2f}°, SK→SK {sk:.2f}°; RMSE reduction " + ", ".join(size) + ".",
    )


def worst_pairing_finding(means: Mapping[str, float]) -> Finding:
    """(b) SK→SK is the worst pairing on SK subjects (``means``: RMSE of AB→SK, SK→SK, AB+SK→SK)."""
    worst = max(SK_PAIRINGS, key=lambda p: means[p])
    listed = ", ".join(f"{p} {means[p]:.2f}°" for p in SK_PAIRINGS)
    return Finding(
        "SK→SK is the worst pairing on SK subjects",
        worst == "SK→SK",
        f"{listed}; the worst is {worst}.",
    )


def knee_finding(by_pairing: Mapping[str, Mapping[str, float]]) -> Finding:
    """(c) The knee error is above the hip error — in every pairing (``by_pairing``: hip and knee RMSE)."""
    above = [p for p, joints in by_pairing.items() if joints["knee"] > joints["hip"]]
    listed = "; ".join(f"{p} hip {j['hip']:.2f}° knee {j['knee']:.2f}°" for p, j in by_pairing.items())
    return Finding(
        "the knee error is above the hip error",
        len(above) == len(by_pairing),
        f"knee above hip in {len(above)} of {len(by_pairing)} pairings ({listed}).",
    )


def approach_finding(
    sk: Sequence[tuple[float, float]], adapted: Sequence[tuple[float, float]], what: str = "ratio"
) -> Finding:
    """(d) The SK model approaches the adapted one as the labelled data grow: the gap SK − AB+SK, positive
    at the smallest sweep point, has closed by at least half at the largest (:data:`APPROACH_CLOSED`;
    ``sk`` / ``adapted``: ``(x, RMSE)`` per point, in any order; both must hold the same points)."""
    claim = "the SK model approaches the AB+SK model as the labelled data grow"
    adapted_at = dict(adapted)
    if sorted(adapted_at) != sorted(x for x, _ in sk):
        raise ValidationError(
            f"approach_finding: the SK points {[x for x, _ in sk]} and the adapted ones {list(adapted_at)} differ; "
            "expected the same sweep points"
        )
    if len(sk) < 2:
        plural = "" if len(sk) == 1 else "s"
        return Finding(claim, None, f"the sweep has {len(sk)} {what} value{plural}; two or more are needed.")
    gaps = [(x, s - adapted_at[x]) for x, s in sorted(sk)]
    first, last = gaps[0][1], gaps[-1][1]
    listed = ", ".join(f"{x:g}: {g:+.2f}°" for x, g in gaps)
    if first <= 0:
        why = f"the SK model is already as good as or better than the AB+SK model at the smallest {what}"
        return Finding(claim, False, f"gap SK→SK − AB+SK→SK per {what}: {listed}; {why}.")
    closed = (first - last) / first
    return Finding(
        claim,
        closed >= APPROACH_CLOSED,
        f"gap SK→SK − AB+SK→SK per {what}: {listed}; from the smallest to the largest {what} it closes by "
        f"{100 * closed:.0f} % ({first:.2f}° → {last:.2f}°; reproduced means at least {100 * APPROACH_CLOSED:.0f} %).",
    )


def findings(
    merged: Mapping[str, Evaluation],
    sweep: Sequence[Mapping],
    x_key: str = "ratio_requested",
    *,
    others: Sequence[Evaluation] = (),
) -> list[Finding]:
    """The paper's four findings judged on the main comparison (``merged``: the four pairings) and a sweep
    (``sweep`` rows, swept along ``x_key``: ``ratio_requested`` or ``cycles_per_speed``); (a) once per
    adapted model (``others``: the other strategies' AB+SK→SK)."""
    if x_key not in SWEEP_NAMES:
        raise ValidationError(f"findings: x_key {x_key!r}: expected one of {', '.join(SWEEP_NAMES)}")
    means = {p: _mean(merged[p]) for p in merged}
    return [
        *(adaptation_finding(e.name, _mean(e), means["AB→SK"], means["SK→SK"]) for e in (merged["AB+SK→SK"], *others)),
        worst_pairing_finding(means),
        knee_finding({p: joint_means(e) for p, e in merged.items()}),
        approach_finding(
            sweep_means(sweep, x_key, "SK→SK"),
            sweep_means(sweep, x_key, "AB+SK→SK"),
            SWEEP_NAMES[x_key],
        ),
    ]


def approach_sweep(ratio_rows: Sequence[Mapping], cycle_rows: Sequence[Mapping]) -> tuple[Sequence[Mapping], str]:
    """The sweep finding (d) is judged on, and its x key: the ratio sweep, unless it has fewer than two
    points and the cycles-per-speed sweep has two or more."""
    if len(sweep_points(ratio_rows, "ratio_requested")) < 2 <= len(sweep_points(cycle_rows, "cycles_per_speed")):
        return cycle_rows, "cycles_per_speed"
    return ratio_rows, "ratio_requested"


def _mean(evaluation: Evaluation) -> float:
    return float(np.mean(list(subject_means(evaluation).values())))


def write_results(
    out: Path, points: StudyPoints, ratio: float, ratios: Sequence[float], cycles: Sequence, setup: dict[str, Any]
) -> list[str]:
    """Write the evaluation report of the main comparison (``ratio``), the sweeps' CSVs and figures, and
    return the lines of results.md (``setup``: the study's parameters, for :func:`setup_lines`)."""
    from hipkin_core.evaluation import write_report

    people, strategies = points.people, points.strategies
    folds = [points.of(p, ratio) for p in people]
    merged = merge(folds)
    others = [concatenate([points.of(p, ratio, s).evaluation for p in people], pairing(s)) for s in strategies[1:]]
    write_report([*(merged[p] for p in PAIRINGS), *others], out, title="hipkin personalisation study (simulated)")
    sweeps, swept = [], {}
    for title, amounts, x_key, x_name, stem, x_label, scale in (
        ("Ratio sweep", ratios, "ratio_requested", "ratio", "ratio_sweep", "SK-to-AB ratio of labelled samples (%)",
         100.0),
        ("Cycles-per-speed sweep", cycles, "cycles_per_speed", "cycles per speed", "cycles_sweep",
         "labelled cycles per speed", 1.0),
    ):  # fmt: skip
        rows = swept[x_key] = points.sweep(sorted(amounts, key=amount_value), x_key)  # smallest first
        if rows:
            write_csv(rows, out / f"{stem}.csv")
            plot_sweep(rows, x_key, x_label, out / f"{stem}.png", scale=scale)
            sweeps += sweep_section(title, rows, x_key, x_name, stem, strategies, points.notes(amounts))
    costs = [
        (f"adaptation, {strategies[0]}", [f.seconds["adapt"] for f in folds], [f.adaptation_epochs for f in folds]),
        *((f"adaptation, {s}", [points.of(p, ratio, s).seconds for p in people],
           [points.of(p, ratio, s).epochs for p in people]) for s in strategies[1:]),
        ("SK model (trained from scratch)", [f.seconds["train SK"] for f in folds], [f.sk_epochs for f in folds]),
        *([("AB model (per fold)", setup["ab_seconds"], setup["ab_epochs"])] if setup["ab_seconds"] else []),
    ]  # fmt: skip
    judged, x_key = approach_sweep(swept["ratio_requested"], swept["cycles_per_speed"])
    return [
        (out / "summary.md").read_text(),
        *setup_lines(setup, people, folds, strategies),
        "",
        "## RMSE reduction on SK subjects (AB+SK vs AB and vs SK, per strategy)",
        "",
        *reduction_lines([merged["AB+SK→SK"], *others], merged["AB→SK"], merged["SK→SK"]),
        "",
        f"## Adaptation time (at ratio {ratio:g}, mean ± SD over subjects)",
        "",
        *cost_lines(costs),
        *sweeps,
        "",
        "## The paper's findings",
        "",
        f"Judged on the main comparison (ratio {ratio:g}) and the {SWEEP_NAMES[x_key]} sweep; each line gives the "
        "numbers it rests on.",
        "",
        *(f.line() for f in findings(merged, judged, x_key, others=others)),
    ]


def sweep_section(
    title: str, rows: list[dict], x_key: str, x_name: str, stem: str, strategies: Sequence[str], notes: list[str]
) -> list[str]:
    """A sweep's table (mean ± SD over subjects), its files and the requests it could not meet (``notes``)."""
    models = [*SK_PAIRINGS, *(pairing(s) for s in strategies[1:])]
    lines = ["", f"## {title} (RMSE deg, mean ± SD over subjects; `{stem}.csv`, `{stem}.png`)", ""]
    lines += sweep_table(rows, x_key, x_name, models)
    if notes:
        lines += ["", "Requests that could not be met as asked:", "", *(f"- {n}" for n in notes)]
    return lines


def setup_lines(setup: dict[str, Any], people: Sequence, folds: Sequence, strategies: Sequence[str]) -> list[str]:
    """What the study ran: subjects, protocols, the base model, the label path, the labelled cycles."""
    subjects, base, ratio, protocols = setup["subjects"], setup["base"], setup["ratio"], setup["protocols"]
    label = np.nanmean([np.nanmean(f.label_rmse) for f in folds])
    if isinstance(base, str) and base == LOSO:
        others = f"{subjects - 1} subject" + ("s" if subjects > 2 else "")
        ab = f"trained per fold on the AB training walks of the other {others} (leave-one-subject-out)"
    else:
        name = base if isinstance(base, str) else type(base).__name__
        ab = f"the given model {name} for every fold (no AB training; AB→AB and AB→SK are its scores)"
    notes = list(dict.fromkeys(n for p in people for n in p.label_notes))
    return [
        "## The study",
        "",
        f"- Subjects: {subjects} simulated (seed {setup['seed']}), one fold per held-out subject; protocols: "
        f"{protocols[0]} (training), {protocols[1]} (scoring); the AB and SK TCNs up to {setup['epochs']} "
        f"epoch{'s' if setup['epochs'] != 1 else ''} with early stopping (the adapter: its own budget).",
        f"- AB model: {ab}.",
        f"- Vision labels of the SK training walk from the {setup['view']} view, "
        f"{describe_label_path(setup['preset'], setup['path'])}; label RMSE {label:.2f}° on the labelled cycles "
        f"at ratio {ratio:g}.",
        *(f"  - label path note: {n}" for n in notes),
        f"- Labelled cycles: whole cycles per constant speed (right thigh, spread over each speed); SK-to-AB "
        f"ratio {ratio:g} of the main comparison = labelled samples ÷ one subject's AB training samples.",
        f"- Adaptation strategy of the AB+SK model: {strategies[0]}"
        + (f"; also compared: {', '.join(strategies[1:])}." if strategies[1:] else "."),
    ]
