"""Transfer-learning adapter: an able-bodied TCN → a model personalised from a few labelled gait cycles.

The labelled set is tiny (the paper: 6 % SK-to-AB, "approximately 1 to 2" cycles per speed; on our 242 s
protocol 6 % is 3 cycles per speed, see :mod:`hipkin_core.cycles`) while the network looks
7.5 s back, so :meth:`TransferAdapter.adapt` takes whole sessions whose labels are NaN outside the
chosen cycles (:func:`hipkin_core.cycles.keep_labels_in`): every chunk carries the unlabelled IMU
history before its labelled samples, and the masked loss counts only the labelled ones.

Strategies:

* ``fine-tune`` — all weights adapt, starting from the base model;
* ``head`` — the temporal blocks are frozen, only the per-time-step output layer adapts;
* ``replay`` — like ``fine-tune``, but every epoch mixes in chunks of the base model's own (able-bodied)
  training data (``replay_sessions`` given to :meth:`adapt`, or a dataset folder / session file named by
  the ``replay_data`` parameter — what ``hipkin adapt --set replay_data=DIR`` passes), ``replay_ratio`` AB
  chunks per new chunk, so the model does not forget the gait it knew.

In every strategy the input/output normalisation stays that of the base model (frozen) and the base
estimator is never modified.

Epochs (``validation``): the default ``"none"`` trains the fixed budget of ``max_epochs`` (40): early
stopping on a held-out *vision-labelled* cycle scores against labels whose own error (≈ 5° on the
simulator) dominates the signal, and stopped too early — measured on ``hipkin demo``'s held-out subject,
AB+SK→SK 5.13° with it against 4.18° with the fixed budget (SK→SK 4.34°; one subject, one seed:
docs/tcn.md). With ``"cycles"`` and two or more labelled cycles at one speed, one
cycle per such speed is held out (:func:`hipkin_core.splits.label_run_split`), the base weights are
trained on the rest with early stopping (``patience``) to choose the epoch count, and then trained
again from the base weights on *every* cycle for that many epochs — no labelled cycle is lost. With one
cycle per speed it trains the fixed budget of ``max_epochs``
(a :class:`FixedBudgetWarning` says so in the first case). docs/tcn.md explains the defaults.

Label confidence (``confidence``): sessions from ``hipkin label --imu`` carry per-sample, per-angle
confidence columns (``label_confidence_<angle>``, :mod:`hipkin_core.label_sessions`). With ``"weight"``
(default) each labelled sample and angle counts in the loss in proportion to its confidence (Σ w e² / Σ w;
samples below ``min_confidence`` not at all); ``"mask"`` keeps those at or above ``min_confidence`` at
weight 1; ``"ignore"`` trusts every label equally. Sessions without the columns train unweighted.

Joints (``joints``): adapt only these outputs, e.g. the knees when the hip labels are worse than the
base model's hips. The other outputs keep the base model's behaviour: their targets are the base
model's own estimates wherever an adapted joint is labelled (so the shared layers cannot drift them),
and early stopping scores the adapted joints only.

Regularisation against a few noisy labels — chosen on DEV subjects only (simulator seed 300, 4 subjects,
leave-one-subject-out AB bases, ``benchmarks/adapter_methods.py``; never the study's seed 100):

* ``anchor`` (default 0.1): L2-SP (Li, Grandvalet & Davoine 2018, "Explicit inductive bias for transfer
  learning with convolutional networks"): ``anchor × Σ (w − w_base)²`` over the weights that adapt is
  added to the loss, a pull toward the base weights instead of toward zero; 0 turns it off.
* ``augment_rotation_deg`` (default None: the base model's own ``augment_rotation_deg``, 30° for the
  TCN's default and the shipped models; 0 = off): the adaptation chunks get the base's random mounting
  rotation, so adapting keeps the invariance the base was trained with (device effects stay off).
* ``wise_alpha`` (default 1): WiSE-FT (Wortsman et al. 2022, "Robust fine-tuning of zero-shot models"):
  the returned weights are ``w_base + wise_alpha × (w_adapted − w_base)``; 0 gives the base back exactly.
* ``soup`` (default 1): a uniform "model soup" (Wortsman et al. 2022, "Model soups"): ``soup`` fine-tunes
  with seeds ``seed, seed + 1, ...`` averaged weight by weight — still one network, ``soup`` × the time.

Measured, subject-mean RMSE (deg) on the held-out SK validation sessions, mean of adapter seeds 0–2:
ratio 0.02 (1 cycle per speed) the old default (no anchor, no rotation) 5.45, anchor 0.1 + rotation
5.13 (SK→SK 6.15, AB→SK 8.33); ratio 0.06 (3 cycles per speed) 4.59 → 4.25 (SK→SK 5.21). WiSE-FT
(alpha 0.5) and longer training (100 epochs, batch 8) were worse, a soup of 3 no better than one
fine-tune with the anchor — so they stay off (docs/tcn.md has the table).

The adapter uses only the TCN's public API (docs/tcn.md): :meth:`TcnEstimator.session_arrays` for the
chunks, :meth:`~TcnEstimator.trained_network` for a copy of the weights to train, and
:meth:`~TcnEstimator.with_network` to return the adapted model with its provenance.
"""

from __future__ import annotations

import numbers
import os
import warnings
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from hipkin_core.containers import Session
from hipkin_core.errors import ValidationError
from hipkin_core.stages import Adapter, Estimator
from hipkin_plugins.estimators.budget import FixedBudgetWarning

Strategy = Literal["fine-tune", "head", "replay"]
#: The device effects of the base's training stay off while adapting (only ``augment_rotation_deg`` applies).
NO_DEVICE_EFFECTS = {
    "augment_gain_pct": 0.0,
    "augment_accel_bias_mg": 0.0,
    "augment_gyro_bias_dps": 0.0,
    "augment_accel_noise_mg": 0.0,
    "augment_gyro_noise_dps": 0.0,
    "augment_clip_prob": 0.0,
}


#: The parameters that take a whole number (the others of :func:`_check_types` take any real number).
INTEGER_PARAMS = ("num_threads", "patience", "soup")
#: The parameters that may be None (the base model's own / no override).
OPTIONAL_PARAMS = ("num_threads", "truncate_prob", "augment_rotation_deg")


def _check_types(**params: Any) -> None:
    """Refuse a parameter of the wrong type by name before any range check: a number (never a bool, a
    string or a list), a whole number for :data:`INTEGER_PARAMS`, None allowed for :data:`OPTIONAL_PARAMS`."""
    for name, value in params.items():
        if value is None and name in OPTIONAL_PARAMS:
            continue
        kind = numbers.Integral if name in INTEGER_PARAMS else numbers.Real
        if isinstance(value, bool) or not isinstance(value, kind):
            expected = "an integer" if kind is numbers.Integral else "a number"
            if name in OPTIONAL_PARAMS:
                expected = f"None or {expected}"
            raise ValidationError(
                f"TransferAdapter.{name}: expected {expected}, found {value!r} ({type(value).__name__})"
            )


class TransferAdapter(Adapter):
    def __init__(
        self,
        *,
        strategy: Strategy = "fine-tune",
        lr: float = 1e-3,
        max_epochs: int = 40,
        batch_size: int = 32,
        chunk_s: float = 2.0,
        replay_ratio: float = 1.0,
        seed: int = 0,
        num_threads: int | None = None,
        progress: bool = False,
        replay_data: str | os.PathLike | None = None,
        validation: Literal["cycles", "none"] = "none",
        patience: int = 8,
        partial_history: bool = True,
        truncate_prob: float | None = None,
        confidence: Literal["weight", "mask", "ignore"] = "weight",
        min_confidence: float = 0.0,
        joints: Sequence[str] | None = None,
        anchor: float = 0.1,
        wise_alpha: float = 1.0,
        soup: int = 1,
        augment_rotation_deg: float | None = None,
    ):
        _check_types(
            lr=lr, max_epochs=max_epochs, batch_size=batch_size, chunk_s=chunk_s, replay_ratio=replay_ratio, seed=seed,
            num_threads=num_threads, patience=patience, truncate_prob=truncate_prob, min_confidence=min_confidence,
            anchor=anchor, wise_alpha=wise_alpha, soup=soup, augment_rotation_deg=augment_rotation_deg,
        )  # fmt: skip
        if strategy not in ("fine-tune", "head", "replay"):
            raise ValidationError(f"TransferAdapter.strategy: expected fine-tune, head or replay, found {strategy!r}")
        if not (lr > 0 and max_epochs >= 1 and batch_size >= 1 and chunk_s > 0 and replay_ratio >= 0):
            raise ValidationError(
                "TransferAdapter: lr, max_epochs, batch_size and chunk_s must be positive, replay_ratio >= 0"
            )
        self.strategy, self.lr, self.max_epochs, self.batch_size = strategy, float(lr), int(max_epochs), int(batch_size)
        self.chunk_s, self.replay_ratio, self.seed = float(chunk_s), float(replay_ratio), int(seed)
        self.num_threads, self.progress = num_threads, bool(progress)
        self.replay_data = None if replay_data is None else os.fspath(replay_data)
        if validation not in ("cycles", "none"):
            raise ValidationError(f"TransferAdapter.validation: expected 'cycles' or 'none', found {validation!r}")
        if not patience >= 1:
            raise ValidationError(f"TransferAdapter.patience: expected an integer >= 1, found {patience!r}")
        self.validation, self.patience = validation, int(patience)
        if truncate_prob is not None and not 0 <= truncate_prob <= 1:
            raise ValidationError(
                f"TransferAdapter.truncate_prob: expected None or a number in [0, 1], found {truncate_prob!r}"
            )
        self.partial_history = bool(partial_history)
        self.truncate_prob = None if truncate_prob is None else float(truncate_prob)
        if confidence not in ("weight", "mask", "ignore"):
            raise ValidationError(
                f"TransferAdapter.confidence: expected 'weight', 'mask' or 'ignore', found {confidence!r}"
            )
        if not 0 <= min_confidence <= 1:
            raise ValidationError(
                f"TransferAdapter.min_confidence: expected a number in [0, 1], found {min_confidence!r}"
            )
        if isinstance(joints, str) or (joints is not None and not joints):
            raise ValidationError(f"TransferAdapter.joints: expected a list of output names or None, found {joints!r}")
        self.confidence, self.min_confidence = confidence, float(min_confidence)
        self.joints = None if joints is None else tuple(str(j) for j in joints)
        if not anchor >= 0:
            raise ValidationError(f"TransferAdapter.anchor: expected a number >= 0, found {anchor!r}")
        if not 0 <= wise_alpha <= 1:
            raise ValidationError(f"TransferAdapter.wise_alpha: expected a number in [0, 1], found {wise_alpha!r}")
        if not soup >= 1:
            raise ValidationError(f"TransferAdapter.soup: expected an integer >= 1, found {soup!r}")
        if augment_rotation_deg is not None and not 0 <= augment_rotation_deg <= 45:
            raise ValidationError(
                "TransferAdapter.augment_rotation_deg: expected None (the base model's own) or a number in [0, 45], "
                f"found {augment_rotation_deg!r}"
            )
        self.anchor, self.wise_alpha, self.soup = float(anchor), float(wise_alpha), int(soup)
        self.augment_rotation_deg = None if augment_rotation_deg is None else float(augment_rotation_deg)

    def get_params(self) -> dict[str, Any]:
        return {
            "strategy": self.strategy,
            "lr": self.lr,
            "max_epochs": self.max_epochs,
            "batch_size": self.batch_size,
            "chunk_s": self.chunk_s,
            "replay_ratio": self.replay_ratio,
            "seed": self.seed,
            "num_threads": self.num_threads,
            "progress": self.progress,
            "replay_data": self.replay_data,
            "validation": self.validation,
            "patience": self.patience,
            "partial_history": self.partial_history,
            "truncate_prob": self.truncate_prob,
            "confidence": self.confidence,
            "min_confidence": self.min_confidence,
            "joints": None if self.joints is None else list(self.joints),
            "anchor": self.anchor,
            "wise_alpha": self.wise_alpha,
            "soup": self.soup,
            "augment_rotation_deg": self.augment_rotation_deg,
        }

    def _replay_data_sessions(self) -> list[Session]:
        """The labelled sessions of ``replay_data`` (a dataset folder or one session file), or none."""
        if self.replay_data is None:
            return []
        from pathlib import Path

        from hipkin_core.sessions import read_dataset, read_session

        path = Path(self.replay_data)
        if not path.exists():
            raise ValidationError(f"TransferAdapter.replay_data: {path}: no such dataset folder or session file")
        sessions = list(read_dataset(path)) if path.is_dir() else [read_session(path)]
        return [s for s in sessions if s.labels is not None]

    def _chunks(self, model, sessions: Sequence[Session]) -> list:
        arrays = []
        for session in sessions:
            if session.labels is None:
                raise ValidationError(f"TransferAdapter: session {session.metadata.session_id!r} has no labels")
            model.check_compatible(session.imu)
            arrays.append(self._weighted(model, session, model.session_arrays(session)))
        return model.training_chunks(arrays, self.chunk_s, partial_history=self.partial_history)

    def _weighted(self, model, session: Session, arrays):
        """The session's arrays with loss weights from its label confidence (module docstring) and, for the
        outputs outside ``joints``, the base model's own estimates as targets where the others are labelled."""
        from hipkin_core.label_sessions import CONFIDENCE_PREFIX

        outputs = model.output_names
        weight = np.ones(arrays.y.shape)
        columns = [session.annotations.get(CONFIDENCE_PREFIX + name) for name in outputs]
        weighted = self.confidence != "ignore" and any(c is not None for c in columns)
        if not weighted and self.joints is None:
            return arrays
        if weighted:
            for k, column in enumerate(columns):
                if column is None:
                    continue
                value = np.clip(np.nan_to_num(np.asarray(column, dtype=float)), 0.0, 1.0)
                keep = value >= self.min_confidence if self.min_confidence > 0 else value > 0
                weight[k] = np.where(keep, value if self.confidence == "weight" else 1.0, 0.0)
        y = np.array(arrays.y)
        if self.joints is not None:
            unknown = sorted(set(self.joints) - set(outputs))
            if unknown:
                raise ValidationError(f"TransferAdapter.joints: {unknown} are not outputs of the model {list(outputs)}")
            adapted = np.array([name in self.joints for name in outputs])
            labelled = np.isfinite(y[adapted]).any(axis=0)
            own = model.predict(session.imu).values.T  # the base model's estimates, kept for the other joints
            y[~adapted] = np.where(labelled, own[~adapted], np.nan)
            weight[~adapted] = 1.0
        return type(arrays)(arrays.x, y, arrays.loss_from, arrays.offset, weight)

    def adapt(
        self, base: Estimator, sessions: Sequence[Session], *, replay_sessions: Sequence[Session] = ()
    ) -> Estimator:
        self.check_base(base)
        replay_sessions = list(replay_sessions) or (self._replay_data_sessions() if self.strategy == "replay" else [])
        if self.strategy == "replay" and not replay_sessions:
            raise ValidationError(
                "TransferAdapter(strategy='replay'): give the base model's training sessions "
                "as replay_sessions (or a dataset folder as replay_data)"
            )
        new_chunks = self._chunks(base, sessions)
        if not new_chunks:
            where = "" if self.partial_history else f" after the warm-up of {base.receptive_field - 1} samples"
            raise ValidationError(f"TransferAdapter.adapt: the sessions hold no labelled sample{where}")
        rng = np.random.default_rng(self.seed)
        pool = self._chunks(base, replay_sessions) if self.strategy == "replay" else []
        config = base.training_config.model_copy(
            update={
                "lr": self.lr,
                "max_epochs": self.max_epochs,
                "batch_size": self.batch_size,
                "patience": self.patience,
                "seed": self.seed,
                "validation_fraction": 0.0,
                "validation_sessions": (),
                "augment_rotation_deg": self._rotation_deg(base),
                **NO_DEVICE_EFFECTS,
                "progress": self.progress,
                "num_threads": self.num_threads,
                **({} if self.truncate_prob is None else {"truncate_prob": self.truncate_prob}),
            }
        )
        selection = None
        split = self._validation_split(base, sessions)
        if split is not None:
            train_sessions, validation = split
            train_chunks = self._chunks(base, train_sessions)
            if train_chunks:
                _, selection = self._train(base, self._with_replay(train_chunks, pool, rng), validation, config)
                config = config.model_copy(update={"max_epochs": selection.best_epoch})
        chunks = self._with_replay(new_chunks, pool, rng)
        network, history, runs = self._final(base, chunks, config)
        labelled = int(sum(c.mask().any(axis=0).sum() for c in new_chunks))
        return base.with_network(
            network,
            provenance={
                **base.provenance_,
                "adaptation": {
                    "adapter": "transfer",
                    **self.get_params(),
                    "sessions": [s.metadata.session_id for s in sessions],
                    "subjects": sorted({s.metadata.subject for s in sessions}),
                    "label_sources": sorted({s.metadata.label_source for s in sessions}),
                    "labelled_samples": int(sum(np.isfinite(s.labels.values).any(axis=1).sum() for s in sessions)),
                    "loss_samples_per_epoch": labelled,
                    "replay_chunks": len(chunks) - len(new_chunks),
                    "seconds": history.seconds + (selection.seconds if selection is not None else 0.0),
                    "epochs": len(history.epochs),
                    "rotation_applied_deg": self._rotation_deg(base),
                    "soup_runs": runs,
                    "selection": None if selection is None else selection.to_dict(),
                },
            },
        )

    def check_base(self, base: Estimator) -> None:
        """Refuse a base model this adapter cannot adapt — anything but a trained TCN (e.g. a ridge model
        or an untrained TCN) — with a :class:`ValidationError` naming it; called by :meth:`adapt`, and by a
        caller that wants to refuse the base before any other work (``hipkin experiment paper --base``)."""
        try:
            from hipkin_plugins.estimators.tcn.estimator import TcnEstimator
        except ImportError as exc:  # no torch: no TCN could have been loaded either
            raise ValidationError(
                f"TransferAdapter: adapting needs torch (pip install 'hipkin[train]'): {exc}"
            ) from None
        if not isinstance(base, TcnEstimator):
            raise ValidationError(
                f"TransferAdapter: cannot adapt a {type(base).__name__}; expected a trained "
                "TcnEstimator (a TCN model file, e.g. one `hipkin train --estimator tcn` wrote)"
            )
        if not base.is_fitted:
            raise ValidationError("TransferAdapter: cannot adapt an untrained TcnEstimator; expected a trained one")

    def _with_replay(self, chunks: list, pool: list, rng: np.random.Generator) -> list:
        """``chunks`` plus ``replay_ratio`` × as many chunks of the base model's data (strategy replay)."""
        if not pool:
            return list(chunks)
        count = min(len(pool), int(round(self.replay_ratio * len(chunks))))
        return list(chunks) + [pool[i] for i in rng.choice(len(pool), count, replace=False)]

    def _validation_split(self, base, sessions: Sequence[Session]):
        """``(training sessions, validation arrays)`` holding out one cycle per speed, or None (fixed budget)."""
        if self.validation == "none":
            return None
        from hipkin_core.splits import label_run_split

        try:
            train, held = label_run_split(sessions)
        except ValidationError as exc:
            warnings.warn(
                f"TransferAdapter: no early stopping ({exc}); training the fixed budget of max_epochs="
                f"{self.max_epochs}",
                FixedBudgetWarning,
                stacklevel=3,
            )
            return None
        validation = [
            a
            for s in held
            for a in base.block_arrays(s, s.metadata.extra["split"]["blocks"], partial_history=self.partial_history)
        ]
        if self.joints is not None:  # choose the epoch on the joints that adapt
            others = np.array([name not in self.joints for name in base.output_names])
            validation = [
                type(a)(a.x, np.where(others[:, None], np.nan, a.y), a.loss_from, a.offset) for a in validation
            ]
        if not any(v.mask().any() for v in validation):
            warnings.warn(
                "TransferAdapter: the held-out cycles have no sample the model can score (all in warm-up); "
                f"training the fixed budget of max_epochs={self.max_epochs}",
                FixedBudgetWarning,
                stacklevel=3,
            )
            return None
        return train, validation

    def _rotation_deg(self, base) -> float:
        """The mounting rotation applied to the adaptation chunks: ``augment_rotation_deg``, or the base's own."""
        if self.augment_rotation_deg is not None:
            return self.augment_rotation_deg
        return float(base.training_config.augment_rotation_deg)

    def _final(self, base, chunks: list, config):
        """The adapted network: ``soup`` fine-tunes (seeds ``seed``, ``seed + 1``, ...) averaged weight by
        weight, then moved ``wise_alpha`` of the way from the base weights toward that average; the
        history of the first run (its seconds: those of all runs), and each run's seed, epochs and seconds."""
        import torch

        runs = [self._train(base, chunks, [], config, seed=self.seed + k) for k in range(self.soup)]
        summary = [
            {"seed": self.seed + k, "epochs": len(h.epochs), "seconds": h.seconds} for k, (_, h) in enumerate(runs)
        ]
        network, history = runs[0]
        if self.soup == 1 and self.wise_alpha == 1.0:
            return network, history, summary
        start = base.trained_network().state_dict()
        states = [n.state_dict() for n, _ in runs]
        merged = {}
        for name, value in start.items():
            if not value.is_floating_point():
                merged[name] = value
                continue
            mean = torch.stack([s[name] for s in states]).mean(dim=0)
            merged[name] = torch.lerp(value, mean, self.wise_alpha)
        network.load_state_dict(merged)
        history.seconds = sum(h.seconds for _, h in runs)
        return network, history, summary

    def _train(self, base, chunks: list, validation: list, config, *, seed: int | None = None):
        """A copy of the base network trained on ``chunks`` (early stopping on ``validation`` if any),
        with the L2-SP pull ``anchor × Σ (w − w_base)²`` toward the base weights when ``anchor`` > 0."""
        from hipkin_plugins.estimators.tcn.augment import RotationAugmenter
        from hipkin_plugins.estimators.tcn.training import torch_settings, train_network

        seed = self.seed if seed is None else seed
        network = base.trained_network()
        degrees = self._rotation_deg(base)
        augmenter = RotationAugmenter(base.input_channels, degrees) if degrees else None
        with torch_settings(seed, self.num_threads):
            for parameter in network.blocks.parameters():
                parameter.requires_grad_(self.strategy != "head")
            trained = [p for p in network.parameters() if p.requires_grad]
            anchors = [p.detach().clone() for p in trained]

            def pull():
                return self.anchor * sum(((p - a) ** 2).sum() for p, a in zip(trained, anchors))

            history = train_network(
                network, chunks, validation, config, augmenter=augmenter, rng=np.random.default_rng(seed),
                penalty=pull if self.anchor > 0 else None,
            )  # fmt: skip
            for parameter in network.parameters():
                parameter.requires_grad_(True)
        return network, history

    def example_base(self) -> Estimator:
        """A small trained TCN for the contract kit."""
        from hipkin_core.testing import data
        from hipkin_plugins.estimators.tcn.estimator import TcnEstimator

        model = TcnEstimator(
            channels=8, levels=2, kernel_size=3, max_epochs=3, validation_fraction=0.0, progress=False, seed=self.seed
        )
        return model.fit(data.example_sessions(2, length=600))
