"""``hipkin experiment paper``: the whole personalisation study on simulated data (docs/experiments.md).

For every subject held out in turn (≥ 5 subjects from a seed the models never saw): AB→AB, AB→SK,
SK→SK and AB+SK→SK on the validation profile, per joint and speed interval; the ratio sweep and the
cycles-per-speed sweep (SK model vs AB+SK model as the labelled cycles grow); adaptation time; the
paper's findings judged from the numbers (:mod:`.paper_report`). ``--strategies`` compares the transfer
adapter's strategies (an ``AB+SK→SK (strategy)`` row each), ``--preset`` picks the vision label path and
``--base`` the AB model (:mod:`.paper_options`). The figures are the analogues of the paper's Fig. 4c,
5b, 5c and 6. The work is three rounds of tasks on an executor (``--executor local|ray``,
docs/cluster.md). The estimators, the adapter and the simulated data come from the registry by name
(see :mod:`.personalisation`).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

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
    from hipkin_core.executor import LocalExecutor, Task, TaskProgress, resources_of
    from hipkin_core.plugins import get_registry
    from hipkin_plugins.experiments.paper_points import StudyPoints
    from hipkin_plugins.experiments.paper_report import write_results
    from hipkin_plugins.experiments.personalisation import (
        CyclesPerSpeed,
        StageFactory,
        choose_small_set,
        prepare_subject,
        require_stages,
        trained_epochs,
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
    main_adapter = registry.get("adapter", "transfer", **{**adapting, "strategy": strategies[0]})  # checks them
    base_model = load_base(base, registry, seed=seed, adapter=main_adapter)  # checked before any work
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
    ab_epochs = [trained_epochs(m) for m in ab_models] if ab_seconds else []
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
    points = StudyPoints(people, smalls, dict(zip(keys, done)), strategies)
    setup = {
        "subjects": subjects, "seed": seed, "view": view, "preset": preset, "path": path, "ratio": ratio,
        "base": base, "epochs": epochs, "protocols": protocols, "ab_seconds": ab_seconds, "ab_epochs": ab_epochs,
    }  # fmt: skip
    lines = write_results(out, points, ratio, ratios, [CyclesPerSpeed(n) for n in cycles_per_speed], setup)
    lines.append(f"\nElapsed: {time.perf_counter() - started:.0f} s.")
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
    from hipkin_plugins.experiments.paper_points import pairing
    from hipkin_plugins.experiments.personalisation import prepared_adaptation, prepared_point

    replay = [p.ab_train for p in people if p.subject != person.subject] if strategy == "replay" else None
    name = f"{person.subject} {what}" + ("" if strategy == main else f" {strategy}")
    if strategy == main:
        arguments: tuple = (person, small, ab_model, sk_tcn, adapters[strategy], replay)
        return Task(prepared_point, arguments, name=name, resources=resources)
    arguments = (person, small, ab_model, adapters[strategy], pairing(strategy), replay)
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
