"""``hipkin label V1 V2 --calibration CAMS.toml``: two losslessly written views of a known walk, toy
per-view stages through the registry, triangulated labels written like a single video's."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from hipkin_core import cli, plugins
from hipkin_core.camera_calibration import CameraRig
from hipkin_core.plugins import Registry, get_registry
from tests.test_multiview import RIG, SIZE, walk

cv2 = pytest.importorskip("cv2", reason="hipkin label reads video files with OpenCV (pip install 'hipkin[video]')")

FAKES = """
import numpy as np
from hipkin_core import hookimpl
from hipkin_core.stages import Pose2D

TABLE = {}


@hookimpl
def register_stages(register):
    register("detector", "mv-frame", "tests.test_multiview:FullFrameDetector", summary="one box")
    register("pose2d", "mv-lookup", "tmp_mv_toys:CodedPose", summary="exact projections", produces="coco17")


class CodedPose(Pose2D):
    output_layout = "coco17"

    def estimate(self, image, boxes):
        view, low, high = (int(np.median(image[:4, :4, c])) for c in range(3))
        return TABLE[view][low + 256 * high][None]
"""


def write_video(path: Path, view: int, frames: int) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 30.0, SIZE)
    for index in range(frames):
        image = np.zeros((SIZE[1], SIZE[0], 3), dtype=np.uint8)
        image[:4, :4] = (view, index % 256, index // 256)  # RGB, read back by CodedPose
        writer.write(cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    writer.release()
    return path


@pytest.fixture(autouse=True)
def toy_registry(fake_distribution, monkeypatch):
    fake_distribution({"tmp_mv_toys": FAKES}, {"tmp-mv-toys": "tmp_mv_toys"}, name="hipkin-mv-toys")
    monkeypatch.setattr(plugins, "_registry", Registry.from_entry_points())


def run(args, capsys) -> tuple[int, str]:
    try:
        cli.main(["label", *map(str, args)])
        code = 0
    except SystemExit as exit_:
        code = int(exit_.code or 0)
    captured = capsys.readouterr()
    return code, " ".join((captured.out + captured.err).split())


def test_two_videos_and_a_calibration_file_give_triangulated_labels(tmp_path, capsys):
    import tmp_mv_toys  # noqa: PLC0415 - the throw-away plugin module, installed by the fixture

    world = walk(45)
    cameras = RIG.cameras[:2]
    for view, camera in enumerate(cameras):
        pixels = camera.project(world.positions)
        tmp_mv_toys.TABLE[view] = np.concatenate([pixels, np.full(pixels.shape[:2] + (1,), 0.8)], axis=-1)
    videos = [write_video(tmp_path / f"{camera.name}.avi", view, 45) for view, camera in enumerate(cameras)]
    calibration = tmp_path / "cams.toml"
    CameraRig(cameras).write(calibration)
    out = tmp_path / "labels"
    toys = ["--calibration", calibration, "--detector", "mv-frame", "--pose2d", "mv-lookup"]
    code, text = run([*videos, *toys, "--out", out, "--filter", "none"], capsys)
    assert code == 0, text
    assert "mv-frame → iou → mv-lookup → triangulation → sagittal" in text
    assert "not run on several views: far_leg (the hidden-leg fill is for one side view)" in text
    assert sorted(p.name for p in out.iterdir()) == ["angles.png", "labels.csv", "labels.mot", "provenance.json"]
    with open(out / "labels.csv", newline="") as handle:
        rows = list(csv.reader(handle))
    values = np.array([[float(v) for v in row[1:5]] for row in rows[1:]])
    expected = get_registry().get("angles", "sagittal").extract(world).values
    np.testing.assert_allclose(values, expected, atol=2e-3)  # the CSV keeps 3 decimals
    provenance = json.loads((out / "provenance.json").read_text())
    assert provenance["driver"] == "hipkin_core.multiview"
    assert [view["camera"] for view in provenance["views"]] == ["side", "front"]
    assert provenance["triangulation"]["triangulated"] == 45 * 17
    code, text = run([videos[0], "--calibration", calibration, "--out", tmp_path / "one"], capsys)
    assert code == 1 and "give two or more VIDEOs, one per camera" in text
    code, text = run([*videos, *toys, "--out", tmp_path / "bad", "--video-offsets", "0,x"], capsys)
    assert code == 1 and "--video-offsets '0,x': expected comma-separated seconds" in text
