"""Two writers of one target at once (issue 10's lost-data class): two ``hipkin simulate`` runs started
together into one folder — one writes a dataset that passes its own checksums, the other is refused with
a one-line message naming the other writer, never both "succeeding" with one run's data gone; and an ONNX
graph whose inputs differ from what its model.json declares is refused naming both shapes."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from hipkin_core.errors import ValidationError
from hipkin_core.sessions import read_dataset


def _simulate(out, seed: int) -> subprocess.Popen:
    command = [sys.executable, "-m", "hipkin_core.cli", "simulate", "--subjects", "1", "--protocol", "1.0:8"]
    return subprocess.Popen(
        [*command, "--seed", str(seed), "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def test_two_simulate_runs_into_one_folder_one_wins_and_the_other_is_refused(tmp_path):
    out = tmp_path / "ds"
    first = _simulate(out, seed=1)
    time.sleep(0.05)  # both start before either finishes: the run takes seconds
    second = _simulate(out, seed=2)
    results = [(p.wait(timeout=300), *p.communicate()) for p in (first, second)]
    codes = sorted(code for code, _, _ in results)
    assert codes == [0, 1], results
    _, _, refused = next(r for r in results if r[0] == 1)
    assert "Traceback" not in refused
    assert "another writer" in refused or "already holds dataset files" in refused, refused
    dataset = read_dataset(out)  # verifies every session's sha256 against the manifest
    assert len(dataset) == 1


def test_an_onnx_graph_with_other_inputs_than_model_json_says_is_refused(tmp_path):
    onnx = pytest.importorskip("onnx", reason="building a test graph needs onnx (pip install 'hipkin[train]')")
    pytest.importorskip("onnxruntime", reason="the ONNX runtime path needs onnxruntime (the runtime extra)")
    from onnx import TensorProto, helper

    from hipkin_plugins.estimators.tcn_onnx import open_session

    graph = helper.make_graph(
        [helper.make_node("Identity", ["x"], ["y"])],
        "identity",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 18])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 18])],
    )
    path = tmp_path / "step.onnx"
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), str(path))
    assert open_session(path, {"x": [1, 18]}) is not None
    with pytest.raises(ValidationError, match=r"input 'x' has shape \[1, 18\], expected \[1, 19\]"):
        open_session(path, {"x": [1, 19]})
    with pytest.raises(ValidationError, match=r"input 'x' has shape \[1, 18\], expected \[1, 18, 1\]"):
        open_session(path, {"x": [1, 18, 1]})
    with pytest.raises(ValidationError, match=r"input 'values' has shape None"):
        open_session(path, {"values": [1, 18]})
