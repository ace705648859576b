"""A stage choice's ``fallback``: built instead where the chosen stage cannot be built here (weights not on
the machine, a module not installed), said on the console and recorded in the provenance — and the default
preset's use of it (BlazePose GHUM heavy, else YOLO11n-pose with the flip test)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hipkin_core import cli, plugins
from hipkin_core.cli_label import DEFAULT_PRESET, build_config
from hipkin_core.labelling import LabellingConfig, StageChoice
from hipkin_core.plugins import Registry
from hipkin_core.weights import WEIGHTS_DIR_ENV
from tests.fake_vision import walking_video

cv2 = pytest.importorskip("cv2", reason="hipkin label reads video files with OpenCV (pip install 'hipkin[video]')")

FAKES = """
from hipkin_core import hookimpl
from hipkin_core.errors import PluginLoadError
from hipkin_core.weights import MissingWeightsError
from tests.fake_vision import ColourDotPose


class NeedsWeights(ColourDotPose):
    def __init__(self, weights=None):
        if weights is None:
            raise MissingWeightsError("weights 'toy-net' are not on this machine: hipkin models download toy-net")
        self.weights = weights


class NeedsModule(ColourDotPose):
    def __init__(self):
        raise PluginLoadError("toy-module needs the module 'nowhere' (pip install nowhere)")


@hookimpl
def register_stages(register):
    register("detector", "toy-blobs", "tests.fake_vision:BlobDetector", summary="toy detector")
    register("pose2d", "toy-dots", "tests.fake_vision:ColourDotPose", summary="toy 2D pose", produces="coco17")
    register("pose2d", "toy-weighted", "tmp_fallback_toys:NeedsWeights", summary="needs weights", produces="coco17")
    register("pose2d", "toy-module", "tmp_fallback_toys:NeedsModule", summary="needs a module", produces="coco17")
"""


@pytest.fixture(autouse=True)
def toy_registry(fake_distribution, monkeypatch, tmp_path):
    fake_distribution({"tmp_fallback_toys": FAKES}, {"tmp-fallback-toys": "tmp_fallback_toys"})
    monkeypatch.setattr(plugins, "_registry", Registry.from_entry_points())
    monkeypatch.setenv(WEIGHTS_DIR_ENV, str(tmp_path / "no-weights"))


@pytest.fixture(scope="module")
def walk(tmp_path_factory) -> Path:
    video, _, _ = walking_video(30)
    frames = np.stack([frame.image for frame in video])
    path = tmp_path_factory.mktemp("video") / "walk.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 30.0, (frames.shape[2], frames.shape[1]))
    for image in frames:
        writer.write(cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    writer.release()
    return path


def _main(args: list[str]) -> int:
    try:
        cli.main(args)
    except SystemExit as exit_:
        return int(exit_.code or 0)
    return 0


def _label(walk: Path, tmp_path: Path, pose2d: str, capsys) -> tuple[dict, str]:
    config = tmp_path / "chain.toml"
    config.write_text(
        f'detector = "toy-blobs"\nangles = "sagittal-2d"\nfilter = false\n'
        f'[pose2d]\nname = "{pose2d}"\nfallback = {{ name = "toy-dots" }}\n'
    )
    assert _main(["label", str(walk), "--config", str(config), "--out", str(tmp_path / "out"), "--no-overlay"]) == 0
    said = " ".join(capsys.readouterr().out.split())
    return json.loads((tmp_path / "out" / "provenance.json").read_text()), said


@pytest.mark.parametrize(("pose2d", "why"), [("toy-weighted", "not on this machine"), ("toy-module", "nowhere")])
def test_a_stage_that_cannot_be_built_here_gives_way_to_its_fallback_said_and_recorded(
    walk, tmp_path, capsys, pose2d, why
):
    provenance, said = _label(walk, tmp_path, pose2d, capsys)
    assert {s["role"]: s["name"] for s in provenance["stages"]}["pose2d"] == "toy-dots"
    (entry,) = provenance["substituted"]
    assert entry["stage"] == pose2d and entry["ran"] == "toy-dots" and why in entry["reason"]
    assert f"pose2d {pose2d} is not available here" in said and "ran its fallback toy-dots" in said
    assert provenance["meaningful"] is True  # the fallback is a real model, not a stand-in


def test_a_stage_that_can_be_built_is_used_and_nothing_is_said(walk, tmp_path, capsys):
    config = tmp_path / "chain.toml"
    config.write_text('detector = "toy-blobs"\nangles = "sagittal-2d"\n[pose2d]\nname = "toy-dots"\n'
                      'fallback = { name = "toy-weighted" }\n')  # fmt: skip
    assert _main(["label", str(walk), "--config", str(config), "--out", str(tmp_path / "out"), "--no-overlay"]) == 0
    provenance = json.loads((tmp_path / "out" / "provenance.json").read_text())
    assert provenance["substituted"] == [] and "fallback" not in capsys.readouterr().out


def test_without_a_fallback_a_missing_model_still_stops_the_chain_before_any_frame(walk, tmp_path, capsys):
    out = str(tmp_path / "o")
    code = _main(["label", str(walk), "--detector", "toy-blobs", "--pose2d", "toy-weighted", "--out", out])
    assert code == 1 and "not on this machine" in " ".join(capsys.readouterr().err.split())


def test_the_default_preset_runs_blazepose_heavy_and_falls_back_to_yolo_pose_with_the_flip_test():
    config = build_config("default", None, {}, [])
    assert config.pose2d == StageChoice(
        name="blazepose-heavy",
        fallback=StageChoice(name="yolo-pose", params={"weights": "yolo11n-pose", "flip_test": True}),
    )
    assert DEFAULT_PRESET["pose2d"]["fallback"]["name"] == "yolo-pose"
    replaced = build_config("default", None, {"pose2d": "yolo-pose"}, [])
    assert replaced.pose2d == StageChoice(name="yolo-pose")  # a stage named on the command line has no fallback


def test_fallbacks_nest_and_are_checked_like_any_choice():
    config = LabellingConfig.model_validate(
        {"detector": "yolov8", "pose2d": {"name": "a", "fallback": {"name": "b", "fallback": {"name": "c"}}}}
    )
    assert config.pose2d is not None and config.pose2d.fallback is not None
    assert config.pose2d.fallback.fallback == StageChoice(name="c")
    with pytest.raises(ValueError, match="fallback"):
        LabellingConfig.model_validate({"detector": "yolov8", "pose2d": {"name": "a", "fallback": {"nam": "b"}}})
