"""The adapter's regularisers: L2-SP pull toward the base weights, WiSE-FT interpolation, weight soups,
rotation augmentation of the adaptation chunks; and the training loop's ``penalty`` hook."""

from __future__ import annotations

import re

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="adapting the TCN needs torch (pip install 'hipkin[train]')")

from hipkin_core.errors import ValidationError  # noqa: E402
from hipkin_core.testing import data  # noqa: E402
from hipkin_plugins.estimators.tcn.estimator import TcnEstimator  # noqa: E402
from hipkin_plugins.estimators.tcn.training import torch_settings, train_network  # noqa: E402
from hipkin_plugins.estimators.transfer import TransferAdapter  # noqa: E402

TINY = dict(channels=8, levels=2, kernel_size=3, chunk_s=2.0, batch_size=8, num_threads=1, progress=False)
FAST = dict(max_epochs=4, lr=1e-2, num_threads=1)


@pytest.fixture(scope="module")
def base():
    return TcnEstimator(**TINY, max_epochs=3, validation_fraction=0.0).fit(data.example_sessions(2, length=600))


@pytest.fixture(scope="module")
def new_sessions():
    """Other sessions with a shifted target: adapting to them moves the weights."""
    sessions = data.example_sessions(1, length=600, seed=5)
    return [s.replace(labels=s.labels.replace(values=s.labels.values + 10.0)) for s in sessions]


def _distance(model, base) -> float:
    ours, theirs = model.network_.state_dict(), base.network_.state_dict()
    return float(sum(((ours[k] - theirs[k]) ** 2).sum() for k in theirs if theirs[k].is_floating_point()))


def _weights(model) -> dict:
    return model.network_.state_dict()


def test_anchor_pulls_the_adapted_weights_toward_the_base(base, new_sessions):
    free = TransferAdapter(**FAST, anchor=0.0).adapt(base, new_sessions)
    anchored = TransferAdapter(**FAST, anchor=10.0).adapt(base, new_sessions)
    assert 0 < _distance(anchored, base) < 0.5 * _distance(free, base)


def test_wise_alpha_zero_gives_the_base_outputs_exactly(base, new_sessions):
    adapted = TransferAdapter(**FAST, wise_alpha=0.0).adapt(base, new_sessions)
    recording = new_sessions[0].imu
    np.testing.assert_array_equal(adapted.predict(recording).values, base.predict(recording).values)
    assert adapted.provenance_["adaptation"]["wise_alpha"] == 0.0


def test_wise_alpha_interpolates_between_base_and_fine_tuned_weights(base, new_sessions):
    tuned = _weights(TransferAdapter(**FAST).adapt(base, new_sessions))
    half = _weights(TransferAdapter(**FAST, wise_alpha=0.5).adapt(base, new_sessions))
    start = _weights(base)
    for name, value in start.items():
        torch.testing.assert_close(half[name], 0.5 * (value + tuned[name]))


def test_soup_averages_fine_tunes_with_consecutive_seeds(base, new_sessions):
    first = _weights(TransferAdapter(**FAST, seed=3).adapt(base, new_sessions))
    second = _weights(TransferAdapter(**FAST, seed=4).adapt(base, new_sessions))
    soup = _weights(TransferAdapter(**FAST, seed=3, soup=2).adapt(base, new_sessions))
    assert any(not torch.equal(first[k], second[k]) for k in first), "the seeds must give different fine-tunes"
    for name in first:
        torch.testing.assert_close(soup[name], (first[name] + second[name]) / 2)


def test_rotation_augmentation_changes_the_adaptation_and_is_reproducible(base, new_sessions):
    plain = _weights(TransferAdapter(**FAST, augment_rotation_deg=0.0).adapt(base, new_sessions))
    rotated = _weights(TransferAdapter(**FAST, augment_rotation_deg=20.0).adapt(base, new_sessions))
    again = _weights(TransferAdapter(**FAST, augment_rotation_deg=20.0).adapt(base, new_sessions))
    assert any(not torch.equal(plain[k], rotated[k]) for k in plain)
    assert all(torch.equal(rotated[k], again[k]) for k in rotated)


def test_rotation_defaults_to_the_base_models_own(base, new_sessions):
    assert base.training_config.augment_rotation_deg == 30.0
    default = TransferAdapter(**FAST).adapt(base, new_sessions)
    explicit = _weights(TransferAdapter(**FAST, augment_rotation_deg=30.0).adapt(base, new_sessions))
    assert all(torch.equal(w, explicit[k]) for k, w in _weights(default).items())
    assert default.provenance_["adaptation"]["augment_rotation_deg"] is None
    assert default.provenance_["adaptation"]["rotation_applied_deg"] == 30.0, "the rotation applied is recorded"
    off = TransferAdapter(**FAST, augment_rotation_deg=0.0).adapt(base, new_sessions)
    assert off.provenance_["adaptation"]["rotation_applied_deg"] == 0.0


def test_provenance_records_every_soup_run(base, new_sessions):
    one = TransferAdapter(**FAST, seed=3).adapt(base, new_sessions).provenance_["adaptation"]
    assert [(r["seed"], r["epochs"]) for r in one["soup_runs"]] == [(3, 4)]
    soup = TransferAdapter(**FAST, seed=3, soup=2).adapt(base, new_sessions).provenance_["adaptation"]
    assert [(r["seed"], r["epochs"]) for r in soup["soup_runs"]] == [(3, 4), (4, 4)]
    assert soup["seconds"] == pytest.approx(sum(r["seconds"] for r in soup["soup_runs"]))


def test_a_zero_penalty_leaves_training_bit_identical(base, new_sessions):
    chunks = base.training_chunks([base.session_arrays(s) for s in new_sessions], 2.0, partial_history=False)
    config = base.training_config.model_copy(update={"max_epochs": 2, "validation_fraction": 0.0})
    trained = []
    for penalty in (None, lambda: torch.zeros(())):
        network = base.trained_network()
        with torch_settings(0, 1):
            train_network(network, chunks, [], config, rng=np.random.default_rng(0), penalty=penalty)
        trained.append(network.state_dict())
    assert all(torch.equal(trained[0][k], trained[1][k]) for k in trained[0])


@pytest.mark.parametrize(
    ("name", "value"), [("anchor", -1.0), ("wise_alpha", 1.5), ("soup", 0), ("augment_rotation_deg", 90.0)]
)
def test_bad_regulariser_values_are_refused_by_name(name, value):
    with pytest.raises(ValidationError, match=name):
        TransferAdapter(**{name: value})


@pytest.mark.parametrize(
    ("name", "value", "expected"),
    [
        ("anchor", "0.1", "a number"),
        ("augment_rotation_deg", "5", "None or a number"),
        ("wise_alpha", [0.5], "a number"),
        ("soup", True, "an integer"),
        ("soup", 2.0, "an integer"),
        ("lr", False, "a number"),
        ("patience", "8", "an integer"),
        ("num_threads", 1.5, "None or an integer"),
    ],
)
def test_a_parameter_of_the_wrong_type_is_refused_by_name(name, value, expected):
    message = rf"TransferAdapter\.{name}: expected {expected}, found {re.escape(repr(value))}"
    with pytest.raises(ValidationError, match=message):
        TransferAdapter(**{name: value})


def test_numpy_numbers_are_numbers():
    adapter = TransferAdapter(anchor=np.float32(0.5), soup=np.int64(2))
    assert adapter.anchor == 0.5 and adapter.soup == 2 and type(adapter.soup) is int


def test_a_base_the_adapter_cannot_adapt_is_refused_by_name(new_sessions):
    from hipkin_core.plugins import get

    ridge = get("estimator", "ridge").fit(data.example_sessions(2, length=600))
    adapter = TransferAdapter(**FAST)
    for model, message in (
        (ridge, r"cannot adapt a \w*Ridge\w*; expected a trained TcnEstimator"),
        (TcnEstimator(**TINY), r"cannot adapt an untrained TcnEstimator"),
    ):
        with pytest.raises(ValidationError, match=message):
            adapter.check_base(model)
        with pytest.raises(ValidationError, match=message):
            adapter.adapt(model, new_sessions)
