"""``hipkin experiment paper``: the whole personalisation study on simulated data.

For every subject held out in turn (leave-one-subject-out, ≥ 5 subjects from a seed the models never
saw): AB→AB, AB→SK, SK→SK and AB+SK→SK on the validation profile, per joint and speed interval; then
the SK-ratio sweep (SK model vs AB+SK model as the labelled fraction grows). Writes ``results.md``,
``results.csv``, ``ratio_sweep.csv`` and the figures (RMSE per joint, per speed interval, traces,
ratio sweep) — the analogues of the paper's Fig. 4c, 5b, 5c and 6. ``--strategies`` compares the
transfer adapter's strategies (an ``AB+SK→SK (strategy)`` row each). The work is three rounds of
tasks on an executor (``--executor local|ray``, docs/cluster.md). The estimators, the adapter and the
simulated data come from the registry by name (see :mod:`.personalisation`).
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
import typer
from rich.console import Console

from hipkin_core.cli_models import check_ratio
from hipkin_core.errors import ValidationError
from hipkin_core.executor_options import AddressOpt, ExecutorOpt
from hipkin_core.outputs import output_folder, reporting_os_errors
from hipkin_core.plugins import Registry
from hipkin_plugins.experiments.paper_options import (
    LOSO,
    STRATEGIES,
    check_strategies,
    describe_label_path,
    label_path,
    load_base,
    parse_cycles,
    parse_numbers,
)

if TYPE_CHECKING:
    from hipkin_core.executor import Executor
    from hipkin_core.stages import Estimator

__all__ = ["DEFAULT_RATIOS", "STRATEGIES", "check_strategies", "paper", "run_paper_experiment"]

console = Console()


DEFAULT_RATIOS = (0.02, 0.04, 0.06, 0.1, 0.2)


def run_paper_experiment(
    out: Path,
    *,
    subjects: int = 5,
    seed: int = 100,
    ratio: float = 0.06,
    ratios: tuple[float, ...] = DEFAULT_RATIOS,
    cycles_per_speed: tuple[int, ...] = (),
    epochs: int = 50,
    view: str = "right-side",
    tcn_params: dict | None = None,
    adapter_params: dict | None = None,
    registry: Registry | None = None,
    executor: Executor | None = None,
    protocols: tuple[str, str] = ("train", "validation"),
    strategies: tuple[str, ...] | None = None,
    preset: str = "default",
    base: str | Estimator = LOSO,
) -> Path:
    """The study, fanned out on ``executor`` (default: in this process) in three rounds of tasks: one
    per subject (simulation and vision labels), one per fold (the AB model; none with a given ``base``),
    one per fold × labelled set × strategy (the SK model, the adaptation and the scores). Every TCN trains
    with ``num_threads`` = the CPUs its task declares (unless ``tcn_params`` says otherwise), so a Ray run
    gives the local run's numbers. ``strategies``: the transfer adapter's strategies to compare (default:
    the one of ``adapter_params``, else fine-tune); the first is the study's AB+SK model, each other one
    adds an ``AB+SK→SK (strategy)`` row and sweep column (``replay`` mixes in the fold's AB data).
    ``ratios``: the ratio sweep; ``cycles_per_speed``: the cycles-per-speed sweep (N whole labelled cycles
    of every speed); points whose labelled cycles coincide are one task. ``preset``: the vision label
    path (:mod:`.paper_options`); ``base``: ``loso`` or the AB model (file, packaged name or estimator)."""
    from hipkin_core.evaluation import write_report
    from hipkin_core.executor import LocalExecutor, Task, TaskProgress, resources_of
    from hipkin_core.plugins import get_registry
    from hipkin_plugins.experiments.paper_report import cost_lines, findings, plot_sweep, reduction_lines
    from hipkin_plugins.experiments.personalisation import (
        PAIRINGS,
        CyclesPerSpeed,
        StageFactory,
        choose_small_set,
        concatenate,
        merge,
        prepare_subject,
        require_stages,
    )

    registry = get_registry() if registry is None else registry
    path = label_path(preset)
    require_stages(registry, _stages(path))
    executor = LocalExecutor() if executor is None else executor
    resources = resources_of(registry.spec("estimator", "tcn").load_factory())
    threads = max(1, int(resources.cpus))
    params = {"max_epochs": epochs, "progress": False, "seed": seed, "num_threads": threads, **(tcn_params or {})}
    in_tasks = registry if executor.kind == "local" else None  # a worker uses its own registry
    ab_tcn = StageFactory("estimator", "tcn", {"validation_fraction": 0.15, **params}, in_tasks)
    # the SK model stops early too: its epoch count is chosen on a held-out labelled cycle per speed
    sk_tcn = StageFactory("estimator", "tcn", {"validation": "cycles", "validation_fraction": 0.15, **params}, in_tasks)
    adapting = {"seed": seed, "num_threads": threads, **(adapter_params or {})}
    strategies = check_strategies(strategies, adapting)
    adapters = {s: StageFactory("adapter", "transfer", {**adapting, "strategy": s}, in_tasks) for s in strategies}
    base_model = load_base(base, registry, seed=seed)  # checked before any work
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()

    def fan_out(tasks: list[Task], what: str) -> list:
        with TaskProgress(console, len(tasks), what) as progress:
            return [r.value for r in executor.run(tasks, on_result=progress)]

    people = fan_out(
        [
            Task(prepare_subject, (i, seed),
                 {"view": view, "protocols": protocols, "registry": in_tasks, "label_path": path},
                 name=f"subject {i + 1}", resources=resources)
            for i in range(subjects)
        ],
        "simulated subjects",
    )  # fmt: skip
    if base_model is None:
        fitted = fan_out(
            [
                Task(_fit, (ab_tcn, [p.ab_train for p in people if p.subject != person.subject]),
                     name=f"AB model without {person.subject}", resources=resources)
                for person in people
            ],
            "AB models",
        )  # fmt: skip
        ab_models, ab_seconds = [m for m, _ in fitted], [t for _, t in fitted]
    else:
        ab_models, ab_seconds = [base_model] * len(people), []
    amounts: list = [*dict.fromkeys((*ratios, ratio)), *(CyclesPerSpeed(n) for n in cycles_per_speed)]
    smalls = {(p.subject, a): choose_small_set(p, a) for p in people for a in amounts}
    sets: dict[tuple, tuple] = {}  # (subject, labelled cycles) → the point's inputs: one task per distinct set
    for person, ab in zip(people, ab_models):
        for amount in amounts:
            small = smalls[person.subject, amount]
            sets.setdefault((person.subject, small.key), (person, ab, small, _amount_name(amount)))
    keys = [(key, s) for key in sets for s in strategies]
    done = fan_out([_point_task(*sets[key], s, people, sk_tcn, adapters, strategies[0], resources) for key, s in keys],
                   "folds × labelled sets × strategies")  # fmt: skip
    results = dict(zip(keys, done))

    def point(person: Any, amount: Any, strategy: str = strategies[0]) -> Any:
        return results[(person.subject, smalls[person.subject, amount].key), strategy]

    def sweep_rows(values: Sequence, x_key: str) -> list[dict]:
        return [_sweep_row(person, value, x_key, point, smalls, strategies) for value in values for person in people]

    folds = [point(p, ratio) for p in people]
    merged = merge(folds)
    others = [concatenate([point(p, ratio, s).evaluation for p in people], _pairing(s)) for s in strategies[1:]]
    write_report([*(merged[p] for p in PAIRINGS), *others], out, title="hipkin personalisation study (simulated)")
    sweep = sweep_rows(ratios, "ratio_requested")
    _write_csv(sweep, out / "ratio_sweep.csv")
    plot_sweep(sweep, "ratio_requested", "SK-to-AB ratio of labelled samples (%)", out / "ratio_sweep.png", scale=100)
    cycles = sweep_rows([CyclesPerSpeed(n) for n in cycles_per_speed], "cycles_per_speed")
    if cycles:
        _write_csv(cycles, out / "cycles_sweep.csv")
        plot_sweep(cycles, "cycles_per_speed", "labelled cycles per speed", out / "cycles_sweep.png")
    costs = [
        (f"adaptation, {strategies[0]}", [f.seconds["adapt"] for f in folds], [f.adaptation_epochs for f in folds]),
        *((f"adaptation, {s}", [point(p, ratio, s).seconds for p in people],
           [point(p, ratio, s).epochs for p in people]) for s in strategies[1:]),
        ("SK model (trained from scratch)", [f.seconds["train SK"] for f in folds], [None] * len(folds)),
        *([("AB model (per fold)", ab_seconds, [None] * len(ab_seconds))] if ab_seconds else []),
    ]  # fmt: skip
    setup = _setup_lines(
        subjects=subjects, seed=seed, view=view, preset=preset, path=path, people=people, folds=folds, ratio=ratio,
        base=base, epochs=epochs, protocols=protocols, strategies=strategies,
    )  # fmt: skip
    lines = [
        (out / "summary.md").read_text(),
        *setup,
        "",
        "## RMSE reduction on SK subjects (AB+SK vs AB and vs SK, per strategy)",
        "",
        *reduction_lines([merged["AB+SK→SK"], *others], merged["AB→SK"], merged["SK→SK"]),
        "",
        f"## Adaptation time (at ratio {ratio:g}, mean ± SD over subjects)",
        "",
        *cost_lines(costs),
        *_sweep_section("Ratio sweep", sweep, "ratio_requested", "ratio", "ratio_sweep", strategies, smalls),
        *_sweep_section(
            "Cycles-per-speed sweep", cycles, "cycles_per_speed", "cycles per speed", "cycles_sweep", strategies, smalls
        ),
        "",
        "## The paper's findings",
        "",
        f"Judged on the main comparison (ratio {ratio:g}) and the ratio sweep; each line gives the numbers it "
        "rests on.",
        "",
        *(f.line() for f in findings(merged, sweep, others=others)),
        f"\nElapsed: {time.perf_counter() - started:.0f} s.",
    ]
    (out / "results.md").write_text("\n".join(lines) + "\n")
    return out / "results.md"


def _stages(path: dict[str, Any]) -> tuple[tuple[str, str], ...]:
    """The registered stages a study with the label ``path`` needs."""
    from hipkin_plugins.experiments.personalisation import SIMULATED_SOURCE, STUDY_STAGES

    if not path:
        return STUDY_STAGES
    vision = (("angles", path["angles"]), *((("filter", path["filter"]),) if path.get("filter") else ()))
    return (("estimator", "tcn"), ("adapter", "transfer"), SIMULATED_SOURCE, *vision)


def _amount_name(amount: Any) -> str:
    count = getattr(amount, "count", None)
    return f"ratio {amount:g}" if count is None else f"{count} cycles per speed"


def _sweep_row(
    person: Any, amount: Any, x_key: str, point: Callable, smalls: dict, strategies: tuple[str, ...]
) -> dict[str, Any]:
    """One subject × sweep point: what was labelled and the RMSE (deg, mean over the angles) per model."""
    from hipkin_plugins.experiments.paper_report import SK_PAIRINGS

    result, small = point(person, amount), smalls[person.subject, amount]
    per_speed = list(small.cycles_by_speed().values()) or [0]
    return {
        "subject": person.subject,
        x_key: getattr(amount, "count", amount),
        "ratio": result.ratio,
        "labelled_samples": result.labelled_samples,
        "cycles_per_speed_min": min(per_speed),
        "cycles_per_speed_max": max(per_speed),
        "label_rmse_deg": float(np.nanmean(result.label_rmse)),
        **{f"{p}_rmse_deg": float(np.nanmean(result.evaluations[p].scores[0].rmse)) for p in SK_PAIRINGS},
        **{
            f"{_pairing(s)}_rmse_deg": float(np.nanmean(point(person, amount, s).evaluation.scores[0].rmse))
            for s in strategies[1:]
        },
    }


def _write_csv(rows: list[dict], path: Path) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _sweep_section(
    title: str, rows: list[dict], x_key: str, x_name: str, stem: str, strategies: tuple[str, ...], smalls: dict
) -> list[str]:
    """A sweep's table (mean ± SD over subjects), its files and the requests it could not meet."""
    from hipkin_plugins.experiments.paper_report import SK_PAIRINGS, sweep_table

    if not rows:
        return []
    models = [*SK_PAIRINGS, *(_pairing(s) for s in strategies[1:])]
    lines = ["", f"## {title} (RMSE deg, mean ± SD over subjects; `{stem}.csv`, `{stem}.png`)", ""]
    lines += sweep_table(rows, x_key, x_name, models)
    asked = {r[x_key] for r in rows}
    notes = {
        note: None
        for (_, amount), small in smalls.items()
        if getattr(amount, "count", amount) in asked and isinstance(amount, float) == (x_key == "ratio_requested")
        for note in small.notes
    }
    if notes:
        lines += ["", "Requests that could not be met as asked:", "", *(f"- {n}" for n in notes)]
    return lines


def _setup_lines(
    *, subjects: int, seed: int, view: str, preset: str, path: dict, people: list, folds: list, ratio: float,
    base: Any, epochs: int, protocols: tuple[str, str], strategies: tuple[str, ...],
) -> list[str]:  # fmt: skip
    """What the study ran: subjects, protocols, the base model, the label path, the labelled cycles."""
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
        f"- Subjects: {subjects} simulated (seed {seed}), one fold per held-out subject; protocols: {protocols[0]} "
        f"(training), {protocols[1]} (scoring); TCNs up to {epochs} epochs with early stopping.",
        f"- AB model: {ab}.",
        f"- Vision labels of the SK training walk from the {view} view, {describe_label_path(preset, path)}; "
        f"label RMSE {label:.2f}° on the labelled cycles at ratio {ratio:g}.",
        *(f"  - label path note: {n}" for n in notes),
        f"- Labelled cycles: whole cycles per constant speed (right thigh, spread over each speed); SK-to-AB "
        f"ratio {ratio} of the main comparison = labelled samples ÷ one subject's AB training samples.",
        f"- Adaptation strategy of the AB+SK model: {strategies[0]}"
        + (f"; also compared: {', '.join(strategies[1:])}." if strategies[1:] else "."),
    ]


def _pairing(strategy: str) -> str:
    return f"AB+SK→SK ({strategy})"


def _point_task(
    person: Any,
    ab_model: Any,
    small: Any,
    what: str,
    strategy: str,
    people: list,
    sk_tcn: Any,
    adapters: dict,
    main: str,
    resources: Any,
) -> Any:
    """The task of one fold × labelled set × strategy: the whole point for the main strategy, only the
    adapted model for the others."""  # fmt: skip
    from hipkin_core.executor import Task
    from hipkin_plugins.experiments.personalisation import prepared_adaptation, prepared_point

    replay = [p.ab_train for p in people if p.subject != person.subject] if strategy == "replay" else None
    name = f"{person.subject} {what}" + ("" if strategy == main else f" {strategy}")
    if strategy == main:
        arguments: tuple = (person, small, ab_model, sk_tcn, adapters[strategy], replay)
        return Task(prepared_point, arguments, name=name, resources=resources)
    arguments = (person, small, ab_model, adapters[strategy], _pairing(strategy), replay)
    return Task(prepared_adaptation, arguments, name=name, resources=resources)


def _fit(make_estimator: Any, sessions: list) -> tuple[Any, float]:
    """A fresh estimator fitted on ``sessions`` and the seconds it took (one task)."""
    started = time.perf_counter()
    model = make_estimator().fit(sessions)
    return model, time.perf_counter() - started


@reporting_os_errors
def paper(
    out: Annotated[Path, typer.Option(help="Folder for results.md, CSVs and figures.")] = Path("experiment-paper"),
    subjects: Annotated[int, typer.Option(min=2, help="Subjects (the paper had 3; use ≥ 5).")] = 5,
    seed: Annotated[int, typer.Option(help="Simulation seed (unseen by any model).")] = 100,
    ratio: Annotated[
        float,
        typer.Option(
            help="SK-to-AB ratio of the main comparison: labelled samples ÷ one subject's AB training samples, met "
            "with whole cycles per speed (on the 242 s protocol ≈ 0.02 per cycle per speed: 0.06 ≈ 3)."
        ),
    ] = 0.06,
    ratios: Annotated[str, typer.Option(help="Comma list of ratios for the ratio sweep.")] = ",".join(
        f"{r:g}" for r in DEFAULT_RATIOS
    ),
    cycles_per_speed: Annotated[
        str,
        typer.Option(
            help="Comma list of N for the cycles-per-speed sweep (N whole labelled cycles of every speed), or none."
        ),
    ] = "1,2,3",
    preset: Annotated[
        str,
        typer.Option(
            help="Vision label path: default (the simulator's: sagittal angles, savgol 0.2 s) or paper (the "
            "paper's angle definitions and filter, as hipkin label --preset paper)."
        ),
    ] = "default",
    base: Annotated[
        str,
        typer.Option(
            help="AB model per fold: loso (trained on the other subjects, the paper's protocol) or a model file or "
            "packaged name (e.g. tcn-sim-ab) used for every fold, with no AB training."
        ),
    ] = LOSO,
    epochs: Annotated[int, typer.Option(min=1, help="Maximum epochs of each TCN.")] = 50,
    view: Annotated[str, typer.Option(help="Camera view of the vision labels.")] = "right-side",
    force: Annotated[bool, typer.Option("--force", help="Replace an existing output folder.")] = False,
    strategies: Annotated[
        str,
        typer.Option(
            help="Comma list of the transfer adapter's strategies (fine-tune, head, replay) to compare; the first "
            "is the AB+SK model."
        ),
    ] = "fine-tune",
    executor: ExecutorOpt = "local",
    address: AddressOpt = None,
) -> None:
    """The paper's study: AB→AB, AB→SK, SK→SK, AB+SK→SK per joint and speed, the ratio and cycles-per-speed
    sweeps, adaptation time and the paper's findings (docs/experiments.md).

    Subjects, folds and folds × labelled sets × strategies are tasks: ``--executor ray`` runs them on a Ray
    cluster (docs/cluster.md), with the local run's numbers for the same seed."""
    from hipkin_core.executor import check_executor_options, executor_from_options

    check_executor_options(executor, address)
    check_ratio(ratio)
    values = parse_numbers(ratios, "--ratios", float, "numbers in (0, 1]")
    if not values:
        raise ValidationError(f"--ratios {ratios!r}: expected at least one ratio")
    for value in values:
        check_ratio(value, "--ratios")
    cycles = parse_cycles(cycles_per_speed)
    label_path(preset)  # checked before any work
    chosen = check_strategies(tuple(v.strip() for v in strategies.split(",") if v.strip()), {})
    with (
        output_folder(out, force=force, what="experiment folder") as work,  # moved into place at the end
        executor_from_options(executor, address, console) as runner,
    ):
        run_paper_experiment(
            work, subjects=subjects, seed=seed, ratio=ratio, ratios=values, cycles_per_speed=cycles, epochs=epochs,
            view=view, executor=runner, strategies=chosen, preset=preset, base=base,
        )  # fmt: skip
    console.print((out / "results.md").read_text())
