"""The personalisation study on simulated data: AB model, SK model, AB+SK adapted model, per subject.

One fold (``run_fold``) for held-out subject *s*:

1. the **AB model** is a TCN trained on the able-bodied training sessions of every other subject;
2. subject *s* walks the training protocol with a knee brace (SK); its video labels come from the
   vision path (simulated camera keypoints → angles → Savitzky–Golay → IMU clock), never from the
   simulator's ground truth; whole gait cycles per speed are kept up to ``ratio`` × the samples of one
   subject's AB training session (or :class:`CyclesPerSpeed` N cycles of every speed; a cycle runs from one
   peak flexion of the right thigh to the next, :mod:`hipkin_core.cycles`), every other label is masked
   (the IMU history stays);
3. the **SK model** is a TCN trained from scratch on that small set; the **AB+SK model** is the AB
   model adapted to it (the ``transfer`` adapter);
4. all are scored against the ground truth of subject *s*'s validation-protocol sessions (SK, and AB
   for AB→AB). Test sessions are never given to any fit or adapt call.

Like any third-party plugin, the experiments import no other plugin: the estimators, the adapter and the
simulated data come from the registry by name. The simulated walks are ``simulated`` sensor sources
(``registry.get("sensor", "simulated", subject=i, gait=..., protocol=..., seed=..., repeat=...)``), whose
public ``session`` is the walk with ground-truth labels and whose ``vision_labelled(view, ...)`` labels
it through the vision path (angle extractor and filter, again from the registry by name).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hipkin_core.containers import JointAngles, Session
from hipkin_core.cycles import Cycle, CycleRequestWarning, keep_labels_in, labelled_samples, select_cycles
from hipkin_core.errors import HipkinError, ValidationError
from hipkin_core.evaluation import Evaluation, evaluate
from hipkin_core.metrics import rmse
from hipkin_core.plugins import Registry, get_registry
from hipkin_core.stages import Estimator, SensorSource

PAIRINGS = ("AB→AB", "AB→SK", "SK→SK", "AB+SK→SK")
#: The registered stages the study runs on: (stage kind, name).
SIMULATED_SOURCE = ("sensor", "simulated")
VISION_STAGES = (("angles", "sagittal"), ("filter", "savgol"))
STUDY_STAGES = (("estimator", "tcn"), ("adapter", "transfer"), SIMULATED_SOURCE, *VISION_STAGES)


def require_stages(registry: Registry, stages=STUDY_STAGES) -> None:
    """Fail before any work when a stage the study needs is not registered or cannot load here (the
    registry's own "no ... plugin named ..." error, or the missing requirements with the install hint)."""
    for kind, name in stages:
        spec = registry.spec(kind, name)
        missing = spec.missing_requirements()
        if missing:
            hint = f"; install: {spec.install}" if spec.install else ""
            raise HipkinError(f"{kind} {name!r} (plugin {spec.plugin!r}) needs {', '.join(missing)}{hint}")


@dataclass
class SubjectData:
    """The sessions of one simulated subject used by a fold."""

    subject: str
    ab_train: Session
    ab_test: Session
    sk_train_source: SensorSource  # the 'simulated' source of the SK training walk: .session, .vision_labelled()
    sk_test: Session


@dataclass
class FoldResult:
    subject: str
    evaluations: dict[str, Evaluation]
    label_rmse: np.ndarray  # vision labels vs ground truth on the labelled cycles (per angle)
    labelled_samples: int
    ratio: float
    seconds: dict[str, float] = field(default_factory=dict)
    adapted: Estimator | None = None
    small_set: list[Session] = field(default_factory=list)
    adaptation_epochs: int | None = None  # what the adapter recorded in the model's provenance
    sk_epochs: int | None = None  # epochs the SK model trained (its training history), None if unknown


@dataclass(frozen=True)
class CyclesPerSpeed:
    """Label ``count`` whole cycles of every constant speed (instead of an SK-to-AB ratio)."""

    count: int


#: How much of the SK training walk is labelled: the SK-to-AB ratio, or whole cycles per speed.
Amount = float | CyclesPerSpeed


@dataclass
class SmallSet:
    """The personalisation set of one study point: the vision-labelled walk with labels kept only in the
    chosen ``cycles``, the label error there (per angle), and ``notes``: how the request fell short, if
    it did (:class:`~hipkin_core.cycles.CycleRequestWarning` messages)."""

    sessions: list[Session]
    label_error: np.ndarray
    cycles: list[Cycle]
    notes: tuple[str, ...] = ()

    @property
    def key(self) -> tuple[tuple[str, int, int], ...]:
        """The chosen cycles: two requests with the same key train and score the same models."""
        return tuple((c.session_id, c.start, c.stop) for c in self.cycles)

    def cycles_by_speed(self) -> dict[str, int]:
        """Labelled cycles per constant-speed interval."""
        counts: dict[str, int] = {}
        for cycle in self.cycles:
            counts[cycle.interval] = counts.get(cycle.interval, 0) + 1
        return dict(sorted(counts.items()))


def simulated_walk(
    registry: Registry, *, subject: int, gait: str, protocol: str, seed: int, repeat: int
) -> SensorSource:
    """The ``simulated`` sensor source of one walk, obtained from ``registry`` by name."""
    kind, name = SIMULATED_SOURCE
    source = registry.get(kind, name, subject=subject, gait=gait, protocol=protocol, seed=seed, repeat=repeat)
    for attribute in ("session", "vision_labelled", "subject_id"):
        if not hasattr(source, attribute):
            raise ValidationError(
                f"{kind} {name!r} ({type(source).__name__}) does not offer simulated walks: it lacks {attribute!r}"
            )
    return source  # type: ignore[return-value]


def simulate_subjects(
    count: int, seed: int, *, view: str = "right-side", registry: Registry | None = None
) -> list[SubjectData]:
    """AB and SK sessions (train + validation protocols) of ``count`` subjects from ``seed``.

    Walk ``p`` (0 train, 1 validation) of subject ``i`` and gait ``g`` is the ``simulated`` source with
    ``subject=i + 1, gait=g, seed=seed, repeat=p``."""
    registry = get_registry() if registry is None else registry
    subjects = []
    for index in range(count):
        walks = _walks(registry, index, seed, ("train", "validation"))
        ab_train, ab_test, sk_train, sk_test = walks
        subjects.append(SubjectData(ab_train.subject_id, ab_train.session, ab_test.session, sk_train, sk_test.session))
    return subjects


def _walks(registry: Registry, index: int, seed: int, protocols: tuple[str, str]) -> list[SensorSource]:
    """AB train, AB validation, SK train, SK validation walks of subject ``index + 1`` (protocol ``p``
    of ``protocols`` is walk ``repeat=p``)."""
    return [
        simulated_walk(registry, subject=index + 1, gait=gait, protocol=protocol, seed=seed, repeat=p)
        for gait in ("AB", "SK")
        for p, protocol in enumerate(protocols)
    ]


@dataclass
class PreparedSubject:
    """One simulated subject as a study's tasks need it, small enough to send to a worker: its sessions
    and the vision-labelled SK training walk with its ground truth (the simulated trial behind them, a
    few hundred MB at 500 Hz, stays in the process that made it)."""

    subject: str
    ab_train: Session
    ab_test: Session
    sk_test: Session
    sk_vision: Session
    sk_truth: JointAngles
    label_notes: tuple[str, ...] = ()  # the warnings the vision label path gave (e.g. the filter's)


def prepare_subject(
    index: int,
    seed: int,
    *,
    view: str = "right-side",
    protocols: tuple[str, str] = ("train", "validation"),
    registry: Registry | None = None,
    label_path: Mapping[str, Any] | None = None,
) -> PreparedSubject:
    """Subject ``index + 1`` of ``seed`` as :func:`simulate_subjects` makes it, its SK training walk
    labelled through the vision path from ``view`` (``protocols``: training and test protocols;
    ``label_path``: keyword arguments of the source's ``vision_labelled`` — ``angles``, ``filter``,
    ``filter_params``, ``kind``, ``model`` — default: its own defaults)."""
    registry = get_registry() if registry is None else registry
    ab_train, ab_test, sk_train, sk_test = _walks(registry, index, seed, protocols)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        vision = sk_train.vision_labelled(view, seed=0, registry=registry, **dict(label_path or {}))
    notes = tuple(dict.fromkeys(str(w.message) for w in caught))
    truth = sk_train.session.labels
    return PreparedSubject(
        ab_train.subject_id, ab_train.session, ab_test.session, sk_test.session, vision, truth, notes
    )


def choose_small_set(person: PreparedSubject, amount: Amount) -> SmallSet:
    """The personalisation set of ``person`` for ``amount`` (a ratio or :class:`CyclesPerSpeed`), with the
    shortfall warnings of the cycle choice kept as notes instead of printed."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CycleRequestWarning)
        cycles = _cycles(person.sk_vision, amount, len(person.ab_train))
    for warning in caught:
        if not issubclass(warning.category, CycleRequestWarning):
            warnings.warn_explicit(warning.message, warning.category, warning.filename, warning.lineno)
    notes = tuple(str(w.message) for w in caught if issubclass(w.category, CycleRequestWarning))
    small, label_error = _keep(person.sk_vision, person.sk_truth, cycles)
    return SmallSet(small, label_error, cycles, notes)


def prepared_point(
    person: PreparedSubject,
    small: SmallSet,
    ab_model: Estimator,
    make_tcn: Callable[[], Estimator],
    make_adapter: Callable[[], Any],
    replay: list[Session] | None = None,
) -> FoldResult:
    """:func:`run_fold` of a :class:`PreparedSubject` with its AB model on the personalisation set
    ``small``: one point of a study (``replay``: the AB training sessions a ``replay`` adapter mixes in)."""
    return score_point(
        person.subject, small.sessions, small.label_error, person.ab_test, person.sk_test, len(person.ab_train),
        ab_model, make_tcn, make_adapter, replay=replay,
    )  # fmt: skip


@dataclass
class Adaptation:
    """Another adaptation strategy's model at one study point: its scores and what adapting cost."""

    evaluation: Evaluation
    seconds: float
    epochs: int | None


def prepared_adaptation(
    person: PreparedSubject,
    small: SmallSet,
    ab_model: Estimator,
    make_adapter: Callable[[], Any],
    name: str,
    replay: list[Session] | None = None,
) -> Adaptation:
    """Only the adapted model of a study point (another adaptation strategy), scored as ``name``."""
    started = time.perf_counter()
    adapted = _adapt(make_adapter, ab_model, small.sessions, replay)
    seconds = time.perf_counter() - started
    return Adaptation(evaluate(adapted, [person.sk_test], name=name), seconds, adaptation_epochs(adapted))


def trained_epochs(model: Estimator) -> int | None:
    """The epochs a fitted model trained, from its training history (``history_["epochs"]``, as the TCN
    keeps it); None for an estimator that keeps none."""
    history = getattr(model, "history_", None)
    epochs = history.get("epochs") if isinstance(history, dict) else None
    return len(epochs) if isinstance(epochs, list) else None


def adaptation_epochs(model: Estimator) -> int | None:
    """The epochs the adapter recorded in ``model``'s provenance (None when it recorded none)."""
    from hipkin_core.models import describe_estimator

    record = describe_estimator(model)["adaptation"] or {}
    epochs = record.get("epochs") if isinstance(record, dict) else None
    return int(epochs) if isinstance(epochs, (int, float)) else None


def _adapt(make_adapter: Callable[[], Any], base: Estimator, small: list[Session], replay: list[Session] | None) -> Any:
    adapter = make_adapter()
    return adapter.adapt(base, small, replay_sessions=replay) if replay else adapter.adapt(base, small)


@dataclass(frozen=True)
class StageFactory:
    """A picklable ``make_*`` callable: the stage ``kind``/``name`` with ``params`` from ``registry``
    (``None``: the registry of the process it runs in — a worker's own)."""

    kind: str
    name: str
    params: dict[str, Any] = field(default_factory=dict)
    registry: Registry | None = None

    def __call__(self) -> Any:
        return (self.registry or get_registry()).get(self.kind, self.name, **self.params)


def vision_small_set(
    data: SubjectData, ratio: float, *, view: str = "right-side", seed: int = 0, registry: Registry | None = None
) -> tuple[list[Session], np.ndarray]:
    """The vision-labelled personalisation set and the label error on its labelled samples."""
    labelled = data.sk_train_source.vision_labelled(view, seed=seed, registry=registry)
    return small_set_of(labelled, data.sk_train_source.session.labels, ratio, len(data.ab_train))


def small_set_of(
    labelled: Session, truth: JointAngles, amount: Amount, ab_samples: int
) -> tuple[list[Session], np.ndarray]:
    """Whole cycles per speed of the vision-``labelled`` session up to ``amount`` × ``ab_samples`` (or
    :class:`CyclesPerSpeed` of them), and their label error against ``truth``."""
    return _keep(labelled, truth, _cycles(labelled, amount, ab_samples))


def _cycles(labelled: Session, amount: Amount, ab_samples: int) -> list[Cycle]:
    if isinstance(amount, CyclesPerSpeed):
        return select_cycles([labelled], cycles_per_speed=amount.count)
    return select_cycles([labelled], budget_samples=int(round(amount * ab_samples)))


def _keep(labelled: Session, truth: JointAngles, cycles: list[Cycle]) -> tuple[list[Session], np.ndarray]:
    small = keep_labels_in(labelled, cycles)
    label_error = rmse(small.labels.replace(warmup=np.zeros(len(small), bool)), truth)
    return [small], label_error


def run_fold(
    subjects: list[SubjectData],
    held_out: str,
    *,
    ratio: float,
    make_tcn: Callable[[], Estimator],
    make_adapter: Callable[[], Any],
    view: str = "right-side",
    ab_model: Estimator | None = None,
    log: Callable[[str], None] = lambda _: None,
    registry: Registry | None = None,
) -> FoldResult:
    test = next(s for s in subjects if s.subject == held_out)
    others = [s.ab_train for s in subjects if s.subject != held_out]
    seconds: dict[str, float] = {}
    started = time.perf_counter()
    if ab_model is None:
        ab_model = make_tcn().fit(others)
        seconds["train AB"] = time.perf_counter() - started
        log(f"{held_out}: AB model trained on {len(others)} sessions in {seconds['train AB']:.0f} s")
    small, label_error = vision_small_set(test, ratio, view=view, registry=registry)
    point = score_point(
        held_out, small, label_error, test.ab_test, test.sk_test, len(test.ab_train), ab_model, make_tcn, make_adapter
    )
    point.seconds.update(seconds)
    log(
        f"{held_out}: {point.labelled_samples} vision-labelled samples (ratio {point.ratio:.3f}, label RMSE "
        f"{np.nanmean(label_error):.1f}°); SK model {point.seconds['train SK']:.0f} s, adaptation "
        f"{point.seconds['adapt']:.0f} s"
    )
    return point


def score_point(
    subject: str,
    small: list[Session],
    label_error: np.ndarray,
    ab_test: Session,
    sk_test: Session,
    ab_samples: int,
    ab_model: Estimator,
    make_tcn: Callable[[], Estimator],
    make_adapter: Callable[[], Any],
    *,
    replay: list[Session] | None = None,
) -> FoldResult:
    """The SK model trained on the ``small`` set and the ``ab_model`` adapted to it (with the ``replay``
    sessions, for a replay adapter), all four pairings scored on the held-out subject's validation
    sessions."""
    count = labelled_samples(small)
    seconds: dict[str, float] = {}
    started = time.perf_counter()
    sk_model = make_tcn().fit(small)
    seconds["train SK"] = time.perf_counter() - started
    started = time.perf_counter()
    adapted = _adapt(make_adapter, ab_model, small, replay)
    seconds["adapt"] = time.perf_counter() - started
    evaluations = {
        "AB→AB": evaluate(ab_model, [ab_test], name="AB→AB"),
        "AB→SK": evaluate(ab_model, [sk_test], name="AB→SK"),
        "SK→SK": evaluate(sk_model, [sk_test], name="SK→SK"),
        "AB+SK→SK": evaluate(adapted, [sk_test], name="AB+SK→SK"),
    }
    return FoldResult(
        subject, evaluations, label_error, count, count / ab_samples, seconds, adapted, small,
        adaptation_epochs(adapted), trained_epochs(sk_model),
    )  # fmt: skip


def merge(folds: list[FoldResult]) -> dict[str, Evaluation]:
    """One evaluation per pairing over all folds (each fold contributes its held-out subject)."""
    return {pairing: concatenate([f.evaluations[pairing] for f in folds], pairing) for pairing in PAIRINGS}


def concatenate(parts: list[Evaluation], name: str) -> Evaluation:
    """One evaluation ``name`` holding the sessions, estimates and scores of ``parts`` in order."""
    return Evaluation(
        name,
        sum((p.sessions for p in parts), []),
        sum((p.estimates for p in parts), []),
        sum((p.scores for p in parts), []),
    )


def improvement(reference: float, new: float) -> float:
    """% RMSE reduction of ``new`` relative to ``reference``."""
    return 100.0 * (reference - new) / reference
