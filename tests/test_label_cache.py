"""The resumable per-frame keypoint cache: an interrupted labelling run resumes instead of recomputing."""

import numpy as np
import pytest

from hipkin_core.label_cache import FrameRecords, LabelCache, video_identity
from hipkin_core.labelling import LabellingChain
from hipkin_core.plugins import get_registry
from tests.fake_vision import BlobDetector, ColourDotPose, walking_video

FRAMES = 60
BATCH = 8


class Interrupted(RuntimeError):
    pass


class CountingDetector(BlobDetector):
    """Counts the frames it is asked to detect in; raises once it has seen ``fail_after`` frames."""

    def detect_batch(self, images, times):
        if self.fail_after is not None and self.frames + len(images) > self.fail_after:
            raise Interrupted(f"stopped after {self.frames} frames")
        self.frames += len(images)
        return super().detect_batch(images, times)


class CountingPose(ColourDotPose):
    def estimate_batch(self, images, boxes):
        if self.fail_after is not None and self.crops + len(images) > self.fail_after:
            raise Interrupted(f"stopped after {self.crops} crops")
        self.crops += len(images)
        return super().estimate_batch(images, boxes)


def counting(cls, fail_after=None, **params):
    stage = cls(**params)
    stage.frames = stage.crops = 0
    stage.fail_after = fail_after
    return stage


@pytest.fixture(scope="module")
def video():
    return walking_video(FRAMES)[0]


def chain(detector, pose):
    registry = get_registry()
    return LabellingChain(
        detector=detector,
        tracker=registry.get("tracker", "iou"),
        pose2d=pose,
        angles=registry.get("angles", "sagittal-2d"),
        filter=registry.get("filter", "savgol"),
        batch_size=BATCH,
    )


def cache(tmp_path):
    return LabelCache(tmp_path / "cache", {"name": "walk", "frames": FRAMES})


def test_an_interrupted_run_resumes_and_computes_only_the_rest(tmp_path, video):
    reference = chain(BlobDetector(), ColourDotPose()).run(video)
    detector = counting(CountingDetector, fail_after=3 * BATCH + 4)  # fails in the 4th batch
    with pytest.raises(Interrupted):
        chain(detector, counting(CountingPose)).run(video, cache=cache(tmp_path))
    assert detector.frames == 3 * BATCH

    detector, pose = counting(CountingDetector), counting(CountingPose, fail_after=2 * BATCH + 1)
    with pytest.raises(Interrupted):
        chain(detector, pose).run(video, cache=cache(tmp_path))
    assert detector.frames == FRAMES - 3 * BATCH, "the cached detections were computed again"
    assert pose.crops == 2 * BATCH

    detector, pose = counting(CountingDetector), counting(CountingPose)
    first = cache(tmp_path)
    labels = chain(detector, pose).run(video, cache=first)
    found = int(labels.track.found.sum())
    assert detector.frames == 0
    assert pose.crops == found - 2 * BATCH, "the cached keypoints were computed again"
    assert first.summary() == {
        "detections": {"cached": FRAMES, "computed": 0},
        "pose2d": {"cached": 2 * BATCH, "computed": found - 2 * BATCH},
    }
    np.testing.assert_array_equal(labels.keypoints2d.values, reference.keypoints2d.values)
    np.testing.assert_array_equal(labels.angles.values, reference.angles.values)
    np.testing.assert_array_equal(labels.track.boxes, reference.track.boxes)
    assert labels.provenance["cache"]["segments"] == first.summary()


def test_other_stage_parameters_or_another_video_do_not_read_the_records(tmp_path, video):
    chain(BlobDetector(), ColourDotPose()).run(video, cache=cache(tmp_path))
    detector = counting(CountingDetector, padding=5.0)
    chain(detector, counting(CountingPose)).run(video, cache=cache(tmp_path))
    assert detector.frames == FRAMES, "a detector with other parameters read the cached detections"
    detector = counting(CountingDetector)
    other = LabelCache(tmp_path / "cache", {"name": "walk", "frames": FRAMES, "stride": 2})
    chain(detector, counting(CountingPose)).run(video, cache=other)
    assert detector.frames == FRAMES, "another video's identity read the cached detections"


def test_a_torn_tail_is_cut_and_the_good_records_kept(tmp_path):
    path = tmp_path / "seg.bin"
    records = FrameRecords(path, {"k": 1}, block=2)
    for index in range(5):
        records.put(index, np.full(6, float(index)))
    records.flush()
    good = path.stat().st_size
    with open(path, "ab") as handle:
        handle.write(b"\x07\x00\x00\x00\x00\x00\x00\x00\x30\x00\x00\x00junk")  # a record cut by a kill
    reopened = FrameRecords(path, {"k": 1})
    assert len(reopened) == 5 and path.stat().st_size == good
    np.testing.assert_array_equal(reopened.get(3), np.full(6, 3.0))
    assert len(FrameRecords(path, {"k": 2})) == 0, "records under another key were read"


def test_a_corrupt_record_ends_the_readable_part(tmp_path):
    path = tmp_path / "seg.bin"
    records = FrameRecords(path, {"k": 1})
    for index in range(4):
        records.put(index, np.arange(3.0) + index)
    records.flush()
    data = bytearray(path.read_bytes())
    data[-3] ^= 0xFF  # flip bits in the last record's payload: its CRC no longer matches
    path.write_bytes(bytes(data))
    assert sorted(FrameRecords(path, {"k": 1})._records) == [0, 1, 2]


def test_video_identity_changes_with_the_file(tmp_path):
    path = tmp_path / "clip.bin"
    path.write_bytes(b"a" * 3_000_000)
    before = video_identity(path, frame_count=10)
    with open(path, "r+b") as handle:
        handle.seek(2_999_000)
        handle.write(b"b")  # in the last MiB, same size
    after = video_identity(path, frame_count=10)
    assert before["size"] == after["size"] and before["head_tail_sha256"] != after["head_tail_sha256"]
    assert video_identity(path, frame_count=11) != after
