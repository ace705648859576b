"""The scored points of ``hipkin experiment paper`` and the sweep rows made of them.

A point is one held-out subject × labelled set × adaptation strategy. Requests (a ratio, or
:class:`~.personalisation.CyclesPerSpeed`) that select the same labelled cycles of a subject share one
point, so a sweep row is looked up through the cycles its request selected.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from hipkin_plugins.experiments.personalisation import SmallSet

SK_PAIRINGS = ("AB→SK", "SK→SK", "AB+SK→SK")


def pairing(strategy: str) -> str:
    """The row name of an adaptation strategy other than the study's main one."""
    return f"AB+SK→SK ({strategy})"


def amount_value(amount: Any) -> float | int:
    """A request as a sweep value: the ratio, or the cycles per speed."""
    count = getattr(amount, "count", None)
    return amount if count is None else count


@dataclass
class StudyPoints:
    """The results of a study's last round: ``results[(subject, cycles key), strategy]`` is a
    :class:`~.personalisation.FoldResult` for ``strategies[0]`` and an :class:`~.personalisation.Adaptation`
    for the others; ``smalls[subject, request]`` the labelled set each request selected."""

    people: list
    smalls: dict[tuple[str, Any], SmallSet]
    results: dict[tuple[tuple[str, tuple], str], Any]
    strategies: tuple[str, ...]

    def of(self, person: Any, amount: Any, strategy: str | None = None) -> Any:
        """The point of ``person`` for the request ``amount`` and ``strategy`` (default: the main one)."""
        return self.results[(person.subject, self.smalls[person.subject, amount].key), strategy or self.strategies[0]]

    def sweep(self, amounts: Sequence, x_key: str) -> list[dict[str, Any]]:
        """One row per request × subject: what was labelled and each model's RMSE (deg, mean over angles)."""
        return [self._row(person, amount, x_key) for amount in amounts for person in self.people]

    def notes(self, amounts: Sequence) -> list[str]:
        """The distinct reasons why requests of ``amounts`` could not be met as asked."""
        wanted = set(amounts)
        return list(dict.fromkeys(n for (_, a), small in self.smalls.items() if a in wanted for n in small.notes))

    def _row(self, person: Any, amount: Any, x_key: str) -> dict[str, Any]:
        result, small = self.of(person, amount), self.smalls[person.subject, amount]
        per_speed = list(small.cycles_by_speed().values()) or [0]
        return {
            "subject": person.subject,
            x_key: amount_value(amount),
            "ratio": result.ratio,
            "labelled_samples": result.labelled_samples,
            "cycles_per_speed_min": min(per_speed),
            "cycles_per_speed_max": max(per_speed),
            "label_rmse_deg": float(np.nanmean(result.label_rmse)),
            **{f"{p}_rmse_deg": float(np.nanmean(result.evaluations[p].scores[0].rmse)) for p in SK_PAIRINGS},
            **{
                f"{pairing(s)}_rmse_deg": float(np.nanmean(self.of(person, amount, s).evaluation.scores[0].rmse))
                for s in self.strategies[1:]
            },
        }


def write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    """``rows`` (all with the same keys) as a CSV file with a header."""
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
