"""Property-based fuzzing (hypothesis, bounded budgets): the session reader, the model loaders and the
streaming API either work or raise hipkin's own one-line errors — never anything else."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hipkin_core.errors import HipkinError
from hipkin_core.models import load_estimator
from hipkin_core.sessions import read_session, write_session
from hipkin_core.testing.data import example_sessions
from hipkin_plugins.estimators.ridge import RidgeEstimator

BUDGET = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzz")
    session = example_sessions(1, length=120)[0]
    csv_path, json_path = write_session(session, root / "s")
    model = RidgeEstimator().fit(example_sessions(2, length=300))
    model.save(root / "ridge.npz")
    return root, csv_path.read_bytes(), json_path.read_bytes(), (root / "ridge.npz").read_bytes(), model


def _read(folder: Path, csv_bytes: bytes, json_bytes: bytes) -> None:
    (folder / "f.csv").write_bytes(csv_bytes)
    (folder / "f.json").write_bytes(json_bytes)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            session = read_session(folder / "f.csv")
        except HipkinError as error:
            assert "\n" not in str(error)
            return
    assert np.isfinite(session.imu.values).all()


@BUDGET
@given(data=st.data())
def test_reader_survives_byte_edits_of_the_csv(files, tmp_path, data):
    _, csv_bytes, json_bytes, _, _ = files
    edited = bytearray(csv_bytes)
    for _ in range(data.draw(st.integers(1, 4))):
        at = data.draw(st.integers(0, len(edited) - 1))
        edited[at] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(0, len(edited)))
    _read(tmp_path, bytes(edited[:cut]), json_bytes)


@BUDGET
@given(data=st.data())
def test_reader_survives_edits_of_the_sidecar(files, tmp_path, data):
    _, csv_bytes, json_bytes, _, _ = files
    text = json_bytes.decode()
    at = data.draw(st.integers(0, len(text) - 1))
    replacement = data.draw(st.text(alphabet='0123456789-.,"{}[]:eanultrsf ', max_size=6))
    _read(tmp_path, csv_bytes, (text[:at] + replacement + text[at + 1 :]).encode())


@BUDGET
@given(blob=st.binary(max_size=400), prefix=st.sampled_from([b"", b"PK\x03\x04", b"\x93NUMPY", b"PK\x05\x06"]))
def test_model_loaders_never_crash_on_random_files(files, tmp_path, blob, prefix):
    for name in ("m.npz", "m.pt"):
        path = tmp_path / name
        path.write_bytes(prefix + blob)
        assert RidgeEstimator.can_load(path) in (True, False)
        with pytest.raises(HipkinError):
            load_estimator(path)


@BUDGET
@given(cut=st.integers(0, 10_000))
def test_truncated_model_files_are_refused(files, tmp_path, cut):
    _, _, _, model_bytes, _ = files
    path = tmp_path / "t.npz"
    path.write_bytes(model_bytes[: cut % len(model_bytes)])
    assert not RidgeEstimator.can_load(path)
    with pytest.raises(HipkinError):
        load_estimator(path)


values = st.floats(allow_nan=True, allow_infinity=True, width=64)


@BUDGET
@given(
    steps=st.lists(st.tuples(st.floats(0.0, 0.2), st.booleans(), st.one_of(st.none(), values)), min_size=1, max_size=40)
)
def test_streaming_is_finite_or_refuses_and_its_time_line_holds(files, steps):
    *_, model = files
    model.reset()
    row = example_sessions(1, length=2)[0].imu.values[0]
    t = 0.0
    for dt, gap_call, poke in steps:
        sample = np.array(row)
        if poke is not None:
            sample[3] = poke
        t += dt
        if gap_call:
            model.gap()
        try:
            out = model.step(sample, time=t)
        except HipkinError as error:
            assert "\n" not in str(error)
            continue
        assert out.shape == (len(model.output_names),) and np.isfinite(out).all()
        status = model.stream_status()
        assert status.samples_since_reset >= 1 and status.last_time == t
