"""Chunked sequence-to-sequence training of a :class:`~hipkin_plugins.estimators.tcn.model.TcnNetwork`.

Each session is cut into long chunks: ``receptive_field - 1`` samples of history followed by the
loss-bearing samples. One forward pass per chunk gives an estimate at every time step; the loss is a
mean squared error (in normalised label units) over the entries that are labelled (not NaN) *and*
lie after the chunk's warm-up, so label gaps, zero-padded warm-up and batch padding contribute
nothing, not even a gradient. Validation RMSE (degrees, all outputs pooled) is computed by one
causal forward over each validation sequence, with the same masking; early stopping keeps the
weights of the best validation epoch.
"""

from __future__ import annotations

import contextlib
import copy
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from hipkin_plugins.estimators.tcn.augment import Augmenter, RotationAugmenter, with_device_effects
from hipkin_plugins.estimators.tcn.config import TrainingConfig
from hipkin_plugins.estimators.tcn.model import TcnNetwork


@dataclass(frozen=True)
class Arrays:
    """One session's arrays: ``x`` (C, T) inputs in sensor units, ``y`` (O, T) labels (NaN = none).
    ``loss_from``: the first index that may carry a loss (warm-up before it); ``offset``: where a chunk
    starts in the sequence it was cut from; ``w``: optional (O, T) loss weights (e.g. label confidence;
    0 = not in the loss; None = 1 everywhere)."""

    x: np.ndarray
    y: np.ndarray
    loss_from: int = 0
    offset: int = 0
    w: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.x.shape[1])

    def mask(self) -> np.ndarray:
        mask = np.isfinite(self.y)
        if self.w is not None:
            mask &= self.w > 0
        mask[:, : self.loss_from] = False
        return mask

    def cut(self, start: int, stop: int | None = None, *, loss_from: int | None = None) -> Arrays:
        """Columns ``start:stop`` (weights too), ``loss_from`` relative to ``start`` (default: kept in place)."""
        stop = len(self) if stop is None else stop
        loss = max(0, self.loss_from - start) if loss_from is None else loss_from
        w = None if self.w is None else self.w[:, start:stop]
        return Arrays(self.x[:, start:stop], self.y[:, start:stop], loss, self.offset + start, w)

    def weights(self) -> np.ndarray:
        """(O, T) loss weight of every entry: ``w`` (or 1) inside :meth:`mask`, 0 elsewhere."""
        weight = np.ones(self.y.shape) if self.w is None else np.nan_to_num(self.w)
        return np.where(self.mask(), weight, 0.0)


@dataclass
class TrainingHistory:
    """Per-epoch records (``epoch``, ``train_loss`` — masked MSE in normalised units —, ``val_rmse`` in
    degrees or None, ``seconds``) and the outcome of early stopping. ``train_samples`` counts loss
    samples per epoch (a sample in two overlapping chunks counts twice); ``val_samples`` the
    validation time steps with a label."""

    epochs: list[dict] = field(default_factory=list)
    best_epoch: int | None = None
    best_val_rmse: float | None = None
    stopped_early: bool = False
    seconds: float = 0.0
    train_chunks: int = 0
    train_samples: int = 0
    val_samples: int = 0

    def to_dict(self) -> dict:
        return {
            "epochs": self.epochs,
            "best_epoch": self.best_epoch,
            "best_val_rmse": self.best_val_rmse,
            "stopped_early": self.stopped_early,
            "seconds": self.seconds,
            "train_chunks": self.train_chunks,
            "train_samples": self.train_samples,
            "val_samples": self.val_samples,
        }


# ------------------------------------------------------------------------------------------ chunks


def chunk_sequence(
    sequence: Arrays, history: int, length: int, stride: int, *, first_loss: int | None = None
) -> list[Arrays]:
    """Chunks of ``history`` warm-up samples + up to ``length`` loss samples, loss starts ``stride`` apart.

    Loss regions start at ``first_loss`` (default ``history``: the first sample with a full receptive
    field; 0 lets the outputs at the start of a recording, with partial history, carry a loss), then every
    ``stride`` samples. A last chunk that would run past the end is moved back (more history, same
    loss start) so that chunks keep one length; a sequence shorter than one chunk is one chunk.
    Chunks without a single labelled loss sample are dropped.
    """
    total = len(sequence)
    window = history + length
    chunks = []
    start = history if first_loss is None else max(0, int(first_loss))
    while start < total:
        stop = min(start + length, total)
        first = max(0, min(start - history, total - window))
        chunk = sequence.cut(first, stop, loss_from=start - first)
        if chunk.mask().any():
            chunks.append(chunk)
        start += stride
    return chunks


def truncate(chunk: Arrays, rng: np.random.Generator) -> Arrays:
    """The chunk cut at a random start in its warm-up, ``[0, loss_from]``: as if the recording began there
    (the network pads zeros before it), with every labelled sample from the cut on in the loss — outputs
    with anything from no history to a full receptive field."""
    cut = int(rng.integers(0, chunk.loss_from + 1))
    return chunk.cut(cut, loss_from=0)


def batches(
    chunks: Sequence[Arrays], order: np.ndarray, batch_size: int, *, weighted: bool = False
) -> Iterator[tuple[np.ndarray, ...]]:
    """Stacked (x, y, mask) batches in ``order`` — (x, y, mask, weight) with ``weighted`` —; shorter
    chunks are padded on the right (masked)."""
    for begin in range(0, len(order), batch_size):
        picked = [chunks[i] for i in order[begin : begin + batch_size]]
        width = max(len(c) for c in picked)
        x = np.zeros((len(picked), picked[0].x.shape[0], width), dtype=np.float32)
        y = np.zeros((len(picked), picked[0].y.shape[0], width), dtype=np.float32)
        mask = np.zeros(y.shape, dtype=bool)
        weight = np.zeros(y.shape, dtype=np.float32)
        for row, chunk in enumerate(picked):
            n = len(chunk)
            x[row, :, :n] = chunk.x
            chunk_mask = chunk.mask()
            y[row, :, :n] = np.where(chunk_mask, chunk.y, 0.0)
            mask[row, :, :n] = chunk_mask
            if weighted:
                weight[row, :, :n] = chunk.weights()
        yield (x, y, mask, weight) if weighted else (x, y, mask)


def masked_mse(
    prediction: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, weight: torch.Tensor | None = None
) -> torch.Tensor:
    """Mean of squared errors over ``mask`` (weighted by ``weight`` when given: Σ w e² / Σ w); exactly 0
    (with zero gradient) when nothing is masked in.

    ``target`` may hold NaN where ``mask`` is False: those entries are replaced, not multiplied, so no
    NaN reaches the loss or the gradient."""
    error = torch.where(mask, prediction - torch.nan_to_num(target, nan=0.0), torch.zeros_like(prediction))
    if weight is None:
        return (error**2).sum() / mask.sum().clamp(min=1)
    weight = torch.where(mask, weight, torch.zeros_like(weight))
    return (weight * error**2).sum() / weight.sum().clamp(min=1e-12)


# ------------------------------------------------------------------------------------- evaluation


@torch.no_grad()
def evaluate(network: TcnNetwork, sequences: Sequence[Arrays]) -> tuple[float, list[float], int]:
    """Pooled RMSE (deg), per-output RMSE and number of evaluated entries over masked samples."""
    was_training = network.training
    network.eval()
    dtype = network.head.weight.dtype
    squared = np.zeros(network.n_outputs)
    counts = np.zeros(network.n_outputs)
    try:
        for seq in sequences:
            prediction = network(torch.as_tensor(seq.x[None], dtype=dtype))[0].double().numpy()
            mask = seq.mask()
            error = np.where(mask, prediction - np.nan_to_num(seq.y), 0.0)
            squared += (error**2).sum(axis=1)
            counts += mask.sum(axis=1)
    finally:
        network.train(was_training)
    total = counts.sum()
    pooled = float(np.sqrt(squared.sum() / total)) if total else float("nan")
    per_output = [float(np.sqrt(s / c)) if c else float("nan") for s, c in zip(squared, counts)]
    return pooled, per_output, int(total)


# --------------------------------------------------------------------------------------- settings


@contextlib.contextmanager
def torch_settings(seed: int, num_threads: int | None) -> Iterator[None]:
    """Seed torch's RNG (restored afterwards), force deterministic algorithms and set the thread count
    for the duration of the block."""
    previous_threads = torch.get_num_threads()
    previous_deterministic = torch.are_deterministic_algorithms_enabled()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        torch.use_deterministic_algorithms(True)
        if num_threads is not None:
            torch.set_num_threads(int(num_threads))
        try:
            yield
        finally:
            torch.use_deterministic_algorithms(previous_deterministic)
            if num_threads is not None:
                torch.set_num_threads(previous_threads)


# --------------------------------------------------------------------------------------- training


def _progress(enabled: bool):
    if not enabled:
        return contextlib.nullcontext(None)
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(
        TextColumn("[bold]TCN[/bold] epoch"),
        MofNCompleteColumn(),
        BarColumn(),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
        console=Console(stderr=True),
    )


def train_network(
    network: TcnNetwork,
    chunks: Sequence[Arrays],
    validation: Sequence[Arrays],
    config: TrainingConfig,
    *,
    augmenter: Augmenter | None = None,
    rng: np.random.Generator | None = None,
    penalty: Callable[[], torch.Tensor] | None = None,
) -> TrainingHistory:
    """Train ``network`` in place (Adam, early stopping on ``validation`` if given); returns the history.

    ``augmenter`` transforms each chunk's inputs every epoch; a :class:`RotationAugmenter` is followed by
    the device effects ``config`` asks for (:func:`~hipkin_plugins.estimators.tcn.augment.with_device_effects`).
    ``penalty`` (e.g. the adapter's pull toward its base weights) is added to every step's loss; the
    recorded ``train_loss`` stays the data loss.

    Call inside :func:`torch_settings` for reproducible results. Ends with the best validation
    weights loaded (the last ones without validation) and the network in eval mode."""
    rng = np.random.default_rng(config.seed) if rng is None else rng
    augmenter = with_device_effects(augmenter, config)
    optimiser = torch.optim.Adam(network.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    history = TrainingHistory(
        train_chunks=len(chunks),
        train_samples=int(sum(c.mask().any(axis=0).sum() for c in chunks)),
        val_samples=int(sum(v.mask().any(axis=0).sum() for v in validation)),
    )
    best_state, bad_epochs = None, 0
    weighted = any(c.w is not None for c in chunks)
    dtype = network.head.weight.dtype
    started = time.perf_counter()
    with _progress(config.progress) as progress:
        task = progress.add_task("train", total=config.max_epochs, info="") if progress else None
        for epoch in range(1, config.max_epochs + 1):
            tick = time.perf_counter()
            network.train()
            order = rng.permutation(len(chunks))
            source = list(chunks)
            if augmenter is not None and augmenter.active:
                source = [Arrays(augmenter(c.x, rng), c.y, c.loss_from, c.offset, c.w) for c in source]
            if config.truncate_prob > 0:
                cut = rng.random(len(source)) < config.truncate_prob
                source = [truncate(c, rng) if cut[i] else c for i, c in enumerate(source)]
            loss_sum, weight_sum = 0.0, 0
            for x, y, mask, *weight in batches(source, order, config.batch_size, weighted=weighted):
                x_t, y_t, mask_t = (
                    torch.as_tensor(x, dtype=dtype),
                    torch.as_tensor(y, dtype=dtype),
                    torch.as_tensor(mask),
                )
                w_t = torch.as_tensor(weight[0], dtype=dtype) if weighted else None
                prediction = network(x_t, normalised_output=True)
                loss = masked_mse(prediction, network.normalise_target(y_t), mask_t, w_t)
                optimiser.zero_grad(set_to_none=True)
                (loss if penalty is None else loss + penalty()).backward()
                optimiser.step()
                count = int(mask.sum())
                loss_sum += float(loss.detach()) * count
                weight_sum += count
            record = {
                "epoch": epoch,
                "train_loss": loss_sum / max(weight_sum, 1),
                "val_rmse": None,
                "val_rmse_per_output": None,
            }
            if validation:
                pooled, per_output, _ = evaluate(network, validation)
                record["val_rmse"], record["val_rmse_per_output"] = pooled, per_output
                if history.best_val_rmse is None or pooled < history.best_val_rmse - config.min_delta:
                    history.best_val_rmse, history.best_epoch, bad_epochs = pooled, epoch, 0
                    best_state = copy.deepcopy(network.state_dict())
                else:
                    bad_epochs += 1
            record["seconds"] = time.perf_counter() - tick
            history.epochs.append(record)
            if progress is not None:
                val = f"val RMSE {record['val_rmse']:.2f}°" if record["val_rmse"] is not None else "no validation"
                best = f" (best {history.best_val_rmse:.2f}° @ {history.best_epoch})" if validation else ""
                progress.update(task, advance=1, info=f"loss {record['train_loss']:.4f}  {val}{best}")
            if validation and bad_epochs >= config.patience:
                history.stopped_early = True
                break
    if best_state is not None:
        network.load_state_dict(best_state)
    if not validation:
        history.best_epoch = len(history.epochs)
    network.eval()
    history.seconds = time.perf_counter() - started
    return history


__all__ = [
    "RotationAugmenter",
    "Arrays",
    "TrainingHistory",
    "batches",
    "chunk_sequence",
    "evaluate",
    "masked_mse",
    "torch_settings",
    "train_network",
    "truncate",
]
