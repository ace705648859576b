"""Adapter methods compared on DEV subjects only (issue 14): which personalisation method to make the default.

Protocol (the study's, ``hipkin experiment paper``, on other data): simulator seed ``--seed`` (300 by
default — never 100, the seed the study reports), ``--subjects`` subjects (4). For each held-out subject:

* **LOSO base**: a TCN trained on the other subjects' able-bodied training sessions (``max_epochs`` 50,
  the default segment validation, one thread) — the paper's protocol; and the shipped ``tcn-sim-ab``
  (trained on other seeds: a "large AB corpus" base), loaded by name as ``hipkin adapt tcn-sim-ab`` does;
* the small set exactly as the study builds it: the SK training walk labelled through the vision path
  (right-side view), whole cycles per speed up to ``ratio`` × one AB training session
  (:func:`~hipkin_plugins.experiments.personalisation.small_set_of`), at ratios 0.02 and 0.06;
* **SK→SK**: a TCN from scratch on the small set (``validation="cycles"``, as the study), **AB→SK**: the
  base unchanged, and each adapter variant (``AB+SK→SK``), all scored on the held-out subject's SK
  validation session (ground truth, mean RMSE over the four angles).

Prints one table per base and ratio: mean ± SD over subjects, and the reduction vs AB and vs SK (of the
subject-mean RMSE, as the study reports it). Everything expensive (subjects, bases, SK models, each
variant's score) is cached under ``--cache`` (default /tmp/M), so adding a variant reruns only it.

Each variant is scored as the mean over the adapter seeds ``--seeds`` (0, 1, 2: seed noise alone moves a
4-subject mean by ≈ 0.1°); "beats old-default" counts the subjects on which it does.

Usage: ``python benchmarks/adapter_methods.py [--variants default,l2sp-0.1,...] [--bases loso,pretrained]
[--ratios 0.02,0.06] [--seeds 0,1,2]``; ``--list`` prints the variants.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import pickle
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hipkin_core.evaluation import evaluate
from hipkin_core.models import load_estimator
from hipkin_core.plugins import get_registry
from hipkin_plugins.experiments.personalisation import improvement, prepare_subject, small_set_of

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_line  # noqa: E402

#: The adapter as it was before this comparison: plain fine-tuning, no anchor, no rotation.
OLD = {"lr": 1e-3, "max_epochs": 40, "anchor": 0.0, "wise_alpha": 1.0, "soup": 1, "augment_rotation_deg": 0.0}
#: Adapter variants: name -> parameters of the ``transfer`` adapter; each is OLD with one change, except
#: ``default`` (the adapter's defaults today); ``--seeds`` adds the seed.
VARIANTS: dict[str, dict[str, Any]] = {
    "old-default": OLD,
    "default": {},
    "head": {**OLD, "strategy": "head"},
    "lr3e-4": {**OLD, "lr": 3e-4},
    "lr3e-3": {**OLD, "lr": 3e-3},
    "ep100": {**OLD, "max_epochs": 100},
    "bs8": {**OLD, "batch_size": 8},
    "wise-0.5": {**OLD, "wise_alpha": 0.5},
    "soup3": {**OLD, "soup": 3},
    "knees": {**OLD, "joints": ["left_knee_flexion", "right_knee_flexion"]},
    "rot15": {**OLD, "augment_rotation_deg": 15.0},
    "rot30": {**OLD, "augment_rotation_deg": 30.0},
    **{f"l2sp-{a:g}": {**OLD, "anchor": a} for a in (0.01, 0.03, 0.1)},
    **{f"l2sp-{a:g}+rot30": {**OLD, "anchor": a, "augment_rotation_deg": 30.0} for a in (0.01, 0.03, 0.1, 0.3, 1.0)},
    "l2sp-0.03+rot15+soup3": {**OLD, "anchor": 0.03, "augment_rotation_deg": 15.0, "soup": 3},
    # refinements on top of today's default (anchor 0.1, the base's rotation)
    "default+lr3e-3": {"lr": 3e-3},
    "default+lr3e-3+l2sp-0.3": {"lr": 3e-3, "anchor": 0.3},
    "default+soup3": {"soup": 3},
}


def tcn_params(epochs: int, seed: int) -> dict[str, Any]:
    return {"max_epochs": epochs, "progress": False, "seed": seed, "num_threads": 1, "validation_fraction": 0.15}


def cached(path: Path, make, *, save=None, load=None):
    """``make()`` once, then from ``path`` (pickle, or ``save``/``load`` for models)."""
    if path.exists():
        return load(path) if load else pickle.loads(path.read_bytes())
    value = make()
    path.parent.mkdir(parents=True, exist_ok=True)
    if save:
        save(value, path)
    else:
        path.write_bytes(pickle.dumps(value))
    return value


def score(model, session) -> list[float]:
    """RMSE (deg) per angle (L hip, R hip, L knee, R knee) on ``session``'s ground truth."""
    return [float(v) for v in evaluate(model, [session], name="x").scores[0].rmse]


def mean_of(values) -> float:
    """The subject-mean of per-subject scores (a score: per-angle RMSEs, or their mean in older caches)."""
    return float(np.mean([np.mean(v) for v in values]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=300)
    parser.add_argument("--subjects", type=int, default=4)
    parser.add_argument("--epochs", type=int, default=50)
    parser.add_argument("--ratios", default="0.02,0.06")
    parser.add_argument("--bases", default="loso,pretrained")
    parser.add_argument("--variants", default="old-default,default,l2sp-0.03+rot30,rot30")
    parser.add_argument("--seeds", default="0,1,2", help="adapter seeds; each variant's score is their mean")
    parser.add_argument("--cache", type=Path, default=Path("/tmp/M"))
    parser.add_argument("--list", action="store_true")
    args = parser.parse_args()
    if args.list:
        for name, params in VARIANTS.items():
            print(f"{name}: {params}")
        return
    if args.seed == 100:
        parser.error("seed 100 is the study's: choose methods on other seeds")
    torch.set_num_threads(1)
    registry = get_registry()
    print(machine_line())
    print(f"torch {torch.__version__}, 1 thread; simulator seed {args.seed}, {args.subjects} subjects (DEV)")
    from hipkin_plugins.estimators.tcn.estimator import TcnEstimator

    save = lambda model, path: model.save(path)  # noqa: E731
    load = lambda path: TcnEstimator.load(path)  # noqa: E731
    cache = args.cache / f"seed{args.seed}"
    people = [
        cached(cache / f"subject{i}.pkl", lambda i=i: prepare_subject(i, args.seed, registry=registry))
        for i in range(args.subjects)
    ]
    params = tcn_params(args.epochs, args.seed)
    bases: dict[str, dict[str, Any]] = {}
    for base in args.bases.split(","):
        if base == "pretrained":
            model = load_estimator("tcn-sim-ab", registry=registry)
            bases[base] = {p.subject: model for p in people}
        elif base == "loso":
            bases[base] = {
                p.subject: cached(
                    cache / f"ab_loso_{p.subject}_e{args.epochs}.pt",
                    lambda p=p: registry.get("estimator", "tcn", **params).fit(
                        [q.ab_train for q in people if q.subject != p.subject]
                    ),
                    save=save,
                    load=load,
                )
                for p in people
            }
        else:
            parser.error(f"--bases: expected loso or pretrained, found {base!r}")
    variants = [v for v in args.variants.split(",") if v]
    seeds = [int(seed) for seed in args.seeds.split(",")]
    unknown = sorted(set(variants) - set(VARIANTS))
    if unknown:
        parser.error(f"--variants: unknown {unknown}; --list shows them")
    for ratio in (float(r) for r in args.ratios.split(",")):
        rows: dict[str, dict[str, Any]] = {}
        runs: dict[tuple[str, str, str], list] = {}
        for p in people:
            small, label_error = small_set_of(p.sk_vision, p.sk_truth, ratio, len(p.ab_train))
            sk = cached(
                cache / f"sk_{p.subject}_r{ratio}_e{args.epochs}.pt",
                lambda small=small: registry.get("estimator", "tcn", **{**params, "validation": "cycles"}).fit(small),
                save=save,
                load=load,
            )
            rows.setdefault("SK→SK", {})[p.subject] = cached(
                cache / f"angles_sk_{p.subject}_r{ratio}.pkl", lambda sk=sk, p=p: score(sk, p.sk_test)
            )
            rows.setdefault("label RMSE", {})[p.subject] = [float(v) for v in label_error]
            for base, models in bases.items():
                model = models[p.subject]
                rows.setdefault(f"{base}: AB→SK", {})[p.subject] = cached(
                    cache / f"angles_ab_{base}_{p.subject}.pkl", lambda model=model, p=p: score(model, p.sk_test)
                )
                for variant, seed in ((v, s) for v in variants for s in seeds):
                    adapter_params = {**VARIANTS[variant], "seed": seed, "num_threads": 1}
                    adapter = registry.get("adapter", "transfer", **adapter_params)
                    key = json.dumps(adapter.get_params(), sort_keys=True).encode()
                    path = cache / f"angles_{base}_{p.subject}_r{ratio}_{hashlib.sha1(key).hexdigest()[:12]}.pkl"

                    def run(model=model, small=small, p=p, adapter=adapter):
                        started = time.perf_counter()
                        adapted = adapter.adapt(model, small)
                        return score(adapted, p.sk_test), time.perf_counter() - started

                    rmse_deg, seconds = cached(path, run)
                    runs.setdefault((base, variant, p.subject), []).append((rmse_deg, seconds))
        for (base, variant, subject), results in runs.items():  # the mean over the adapter seeds
            rows.setdefault(f"{base}: {variant}", {})[subject] = np.mean([r for r, _ in results], axis=0).tolist()
            rows.setdefault(f"{base}: {variant} s", {})[subject] = float(np.mean([t for _, t in results]))
        print_table(ratio, rows, list(bases), variants)


def print_table(ratio: float, rows: dict[str, dict[str, Any]], bases: list[str], variants: list[str]) -> None:
    """Mean ± SD over subjects of the subject-mean RMSE, the per-angle means, and the reductions."""

    def line(name: str, key: str, ab: float | None = None, reference: str | None = None) -> float:
        values = list(rows[key].values())
        per_subject = [float(np.mean(v)) for v in values]
        mean, spread = float(np.mean(per_subject)), float(np.std(per_subject, ddof=1))
        angles = " ".join(f"{a:5.2f}" for a in np.mean(np.array(values, dtype=float), axis=0))
        versus_ab = f"{improvement(ab, mean):8.1f}" if ab is not None else " " * 8
        versus_sk = f"{improvement(sk, mean):8.1f}" if key != "SK→SK" else " " * 8
        seconds = rows.get(key + " s")
        timing = f"{np.mean(list(seconds.values())):8.1f}" if seconds else " " * 8
        paired = ""
        if reference in rows and reference != key:  # subjects on which this variant beats the reference
            wins = sum(np.mean(rows[key][s]) < np.mean(rows[reference][s]) for s in rows[key])
            paired = f"  {wins}/{len(rows[key])}"
        print(f"{name:34s} {mean:6.2f} ± {spread:4.2f}  {angles}  {versus_ab} {versus_sk} {timing}{paired}")
        return mean

    sk = mean_of(rows["SK→SK"].values())
    print(f"\nratio {ratio}: {len(rows['SK→SK'])} subjects; RMSE (deg) on each subject's SK validation session")
    header = "L hip R hip L kn. R kn."
    columns = f"{'vs AB %':>8s} {'vs SK %':>8s} {'adapt s':>8s}  beats old-default"
    print(f"{'model':34s} {'mean ± SD':>13s}  {header}  {columns}")
    line("vision labels (labelled cycles)", "label RMSE")
    line("SK→SK (from scratch)", "SK→SK")
    for base in bases:
        ab = line(f"{base}: AB→SK", f"{base}: AB→SK")
        for variant in variants:
            line(f"{base}: AB+SK {variant}", f"{base}: {variant}", ab, f"{base}: old-default")


if __name__ == "__main__":
    main()
