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

Usage: ``python benchmarks/adapter_methods.py [--variants default,l2sp-0.01,...] [--bases loso,pretrained]
[--ratios 0.02,0.06]``; ``--list`` prints the variants.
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

#: Adapter variants: name -> parameters of the ``transfer`` adapter (on top of seed and num_threads).
VARIANTS: dict[str, dict[str, Any]] = {
    "default": {},
    "old-default": {"strategy": "fine-tune", "lr": 1e-3, "max_epochs": 40, "anchor": 0.0, "wise_alpha": 1.0},
    "head": {"strategy": "head"},
    "lr3e-4": {"lr": 3e-4},
    "ep15": {"max_epochs": 15},
    "l2sp-0.01": {"anchor": 0.01},
    "l2sp-0.1": {"anchor": 0.1},
    "l2sp-1": {"anchor": 1.0},
    "wise-0.5": {"wise_alpha": 0.5},
    "wise-0.7": {"wise_alpha": 0.7},
    "rot15": {"augment_rotation_deg": 15.0},
    "soup3": {"soup": 3},
    "l2sp-0.1+wise-0.7": {"anchor": 0.1, "wise_alpha": 0.7},
    "knees": {"joints": ["left_knee_flexion", "right_knee_flexion"]},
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


def score(model, session) -> float:
    return float(np.nanmean(evaluate(model, [session], name="x").scores[0].rmse))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=300)
    parser.add_argument("--subjects", type=int, default=4)
    parser.add_argument("--epochs", type=int, default=50)
    parser.add_argument("--ratios", default="0.02,0.06")
    parser.add_argument("--bases", default="loso,pretrained")
    parser.add_argument("--variants", default="old-default,default")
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
    unknown = sorted(set(variants) - set(VARIANTS))
    if unknown:
        parser.error(f"--variants: unknown {unknown}; --list shows them")
    for ratio in (float(r) for r in args.ratios.split(",")):
        rows: dict[str, dict[str, float]] = {}
        for p in people:
            small, label_error = small_set_of(p.sk_vision, p.sk_truth, ratio, len(p.ab_train))
            sk = cached(
                cache / f"sk_{p.subject}_r{ratio}_e{args.epochs}.pt",
                lambda small=small: registry.get("estimator", "tcn", **{**params, "validation": "cycles"}).fit(small),
                save=save,
                load=load,
            )
            rows.setdefault("SK→SK", {})[p.subject] = cached(
                cache / f"score_sk_{p.subject}_r{ratio}.pkl", lambda sk=sk, p=p: score(sk, p.sk_test)
            )
            rows.setdefault("label RMSE", {})[p.subject] = float(np.nanmean(label_error))
            for base, models in bases.items():
                model = models[p.subject]
                rows.setdefault(f"{base}: AB→SK", {})[p.subject] = cached(
                    cache / f"score_ab_{base}_{p.subject}.pkl", lambda model=model, p=p: score(model, p.sk_test)
                )
                for variant in variants:
                    adapter = registry.get("adapter", "transfer", seed=0, num_threads=1, **VARIANTS[variant])
                    key = json.dumps(adapter.get_params(), sort_keys=True).encode()
                    path = cache / f"score_{base}_{p.subject}_r{ratio}_{hashlib.sha1(key).hexdigest()[:12]}.pkl"

                    def run(model=model, small=small, p=p, adapter=adapter):
                        started = time.perf_counter()
                        adapted = adapter.adapt(model, small)
                        return score(adapted, p.sk_test), time.perf_counter() - started

                    rmse_deg, seconds = cached(path, run)
                    rows.setdefault(f"{base}: {variant}", {})[p.subject] = rmse_deg
                    rows.setdefault(f"{base}: {variant} s", {})[p.subject] = seconds
        print_table(ratio, rows, list(bases), variants)


def print_table(ratio: float, rows: dict[str, dict[str, float]], bases: list[str], variants: list[str]) -> None:
    sk = float(np.mean(list(rows["SK→SK"].values())))
    print(f"\nratio {ratio}: label RMSE {np.mean(list(rows['label RMSE'].values())):.2f}° (vision labels, mean)")
    print(f"{'model':34s} {'RMSE mean ± SD (deg)':>21s} {'vs AB %':>8s} {'vs SK %':>8s} {'adapt s':>8s}")
    values = list(rows["SK→SK"].values())
    print(f"{'SK→SK (from scratch)':34s} {np.mean(values):>13.2f} ± {np.std(values, ddof=1):.2f}")
    for base in bases:
        ab_values = list(rows[f"{base}: AB→SK"].values())
        ab = float(np.mean(ab_values))
        line = f"{base + ': AB→SK':34s} {ab:>13.2f} ± {np.std(ab_values, ddof=1):.2f}"
        print(f"{line} {'':>8s} {improvement(sk, ab):>8.1f}")
        for variant in variants:
            values = list(rows[f"{base}: {variant}"].values())
            mean = float(np.mean(values))
            seconds = float(np.mean(list(rows[f"{base}: {variant} s"].values())))
            print(
                f"{base + ': AB+SK ' + variant:34s} {mean:>13.2f} ± {np.std(values, ddof=1):.2f} "
                f"{improvement(ab, mean):>8.1f} {improvement(sk, mean):>8.1f} {seconds:>8.1f}"
            )


if __name__ == "__main__":
    main()
