"""Vision labels → a training session (hipkin_core.label_sessions): on a simulated walker (the
``simulated`` sensor source from the registry), side-view 2D keypoints → ``sagittal-2d`` → ``savgol`` as
VideoLabels on a video clock of their own, resampled onto the IMU clock with low-confidence samples
masked; the session is written, read back and accepted by ``hipkin adapt`` (the ``transfer`` adapter);
and the checks on offsets, overlaps and rates."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hipkin_core.containers import BoxTrack, JointAngles
from hipkin_core.errors import ValidationError
from hipkin_core.label_confidence import label_confidence
from hipkin_core.label_sessions import CONFIDENCE_PREFIX, MASKED_PREFIX, ShortOverlapWarning, labels_to_session
from hipkin_core.labelling import VideoLabels
from hipkin_core.plugins import get_registry
from hipkin_core.sessions import read_session, write_dataset, write_session
from hipkin_plugins.sensors.simulator.cameras import camera_for_view, error_model_for_view, simulate_keypoints2d

REGISTRY = get_registry()
VIDEO_START_S = 100.0  # the camera's clock: its first frame is 100 s after the IMU clock's zero + offset


@pytest.fixture(scope="module")
def walker():
    return REGISTRY.get("sensor", "simulated", subject=2, gait="SK", protocol="1.0:24", seed=4)


@pytest.fixture(scope="module")
def video_labels(walker):
    """What ``hipkin label`` would make of a right-side video of the walker, on the camera's clock."""
    trial = walker.trial
    camera = camera_for_view("right-side", trial.subject.height_m)
    keypoints = simulate_keypoints2d(trial.motion, camera, error_model_for_view("right-side"), fps=30.0, rng=5)
    keypoints = keypoints.replace(times=keypoints.times - keypoints.times[0] + VIDEO_START_S)
    extractor = REGISTRY.get("angles", "sagittal-2d")
    unfiltered = extractor.extract(keypoints)
    xy = keypoints.xy
    boxes = np.stack(
        [np.nanmin(xy[..., 0], 1), np.nanmin(xy[..., 1], 1), np.nanmax(xy[..., 0], 1), np.nanmax(xy[..., 1], 1)], 1
    )
    track = BoxTrack(boxes, np.full(len(boxes), 0.9), keypoints.times, keypoints.image_size)
    provenance = {"driver": "test", "stages": [{"role": "angles", "name": "sagittal-2d"}]}
    return VideoLabels(
        REGISTRY.get("filter", "savgol").apply(unfiltered), unfiltered, track, keypoints, None, provenance
    )


def _offset(walker) -> float:
    """The offset that puts the video frames back at the simulated walker's times (the IMU clock)."""
    return float(walker.trial.motion.times[0]) - VIDEO_START_S


def test_vision_labels_land_on_the_imu_clock_masked_and_recorded(walker, video_labels):
    imu = walker.session
    offset = _offset(walker)
    session = labels_to_session(video_labels, imu, offset_s=offset)
    assert session.metadata.label_source == "vision" and session.labels is not None
    np.testing.assert_array_equal(session.labels.times, imu.imu.times)
    record = session.metadata.extra["vision_labels"]
    assert record["offset_s"] == offset and record["stages"] == video_labels.provenance["stages"]
    assert record["confidence"]["rule"]["threshold"] == 0.2 and record["confidence"]["side_cue"] == "2d-scores"
    assert record["masked_samples"] > 0 and record["labelled_samples"] > 0.9 * len(imu)
    # the labels are the vision angles (not the simulator's truth), within the vision error of it
    rmse = np.sqrt(np.nanmean((session.labels.values - imu.labels.values) ** 2))
    assert 3.0 < rmse < 12.0  # measured 8.8 deg
    late = labels_to_session(video_labels, imu, offset_s=offset + 0.25).labels.values
    assert np.sqrt(np.nanmean((late - imu.labels.values) ** 2)) > 1.5 * rmse  # the offset is really applied
    for name in session.labels.columns:
        masked = session.annotations[MASKED_PREFIX + name]
        confidence = session.annotations[CONFIDENCE_PREFIX + name]
        assert masked.dtype == bool and np.isnan(session.labels.column(name)[masked]).all()
        assert (confidence[masked] < 0.2).all() and ((confidence >= 0) & (confidence <= 1)).all()
    # the far-side (left) knee is the less trusted label in a right-side view
    assert session.annotations[CONFIDENCE_PREFIX + "left_knee_flexion"].mean() < 0.5 * (
        session.annotations[CONFIDENCE_PREFIX + "right_knee_flexion"].mean()
    )
    assert "speed_interval" in session.annotations  # the IMU session's own annotations are kept


def test_the_written_session_reads_back_and_hipkin_adapt_accepts_it(tmp_path, walker, video_labels):
    pytest.importorskip("torch", reason="hipkin adapt trains the TCN, which needs torch (pip install 'hipkin[train]')")
    from typer.testing import CliRunner

    from hipkin_core.cli import app
    from hipkin_core.models import load_estimator

    session = labels_to_session(video_labels, walker.session, offset_s=_offset(walker))
    write_session(session, tmp_path / "one")
    back = read_session(tmp_path / "one.csv")
    np.testing.assert_array_equal(back.labels.values, session.labels.values)
    np.testing.assert_array_equal(
        back.annotations[MASKED_PREFIX + "left_knee_flexion"], session.annotations[MASKED_PREFIX + "left_knee_flexion"]
    )
    assert back.metadata.extra["vision_labels"] == json.loads(json.dumps(session.metadata.extra["vision_labels"]))

    able = REGISTRY.get("sensor", "simulated", subject=1, gait="AB", protocol="1.0:20", seed=4).session
    tiny = {"channels": 8, "levels": 2, "kernel_size": 3, "max_epochs": 1, "num_threads": 1, "progress": False}
    base = REGISTRY.get("estimator", "tcn", validation_fraction=0.0, **tiny).fit([able])
    base.save(tmp_path / "ab.pt")
    write_dataset([session], tmp_path / "vision")
    files = [str(tmp_path / name) for name in ("ab.pt", "vision", "ad.pt")]
    options = ["--ratio", "0.06", "--set", "max_epochs=1", "--set", "num_threads=1", "--out", files[2]]
    result = CliRunner().invoke(app, ["adapt", *files[:2], *options])
    assert result.exit_code == 0, result.stdout
    assert "adapted with" in result.stdout
    adaptation = load_estimator(files[2]).provenance_["adaptation"]
    assert adaptation["label_sources"] == ["vision"] and adaptation["labelled_samples"] > 0


def test_bare_angles_with_or_without_a_confidence(walker, video_labels):
    angles = video_labels.angles
    plain = labels_to_session(angles, walker.session, offset_s=_offset(walker), provenance={"chain": "given"})
    record = plain.metadata.extra["vision_labels"]
    assert record["chain"] == "given" and record["confidence"] is None and record["masked_samples"] == 0
    assert not any(k.startswith(CONFIDENCE_PREFIX) for k in plain.annotations)
    confidence = label_confidence(video_labels.keypoints2d, track=video_labels.track)
    masked = labels_to_session(angles, walker.session, offset_s=_offset(walker), confidence=confidence)
    assert np.isnan(masked.labels.values).sum() > np.isnan(plain.labels.values).sum()


def test_an_imu_recording_needs_metadata(walker, video_labels):
    with pytest.raises(ValidationError, match="metadata is required when given an ImuRecording"):
        labels_to_session(video_labels, walker.session.imu, offset_s=_offset(walker))
    session = labels_to_session(
        video_labels, walker.session.imu, offset_s=_offset(walker), metadata=walker.session.metadata
    )
    assert session.metadata.session_id == walker.session.metadata.session_id


def test_no_overlap_names_both_ranges_and_the_offset(walker, video_labels):
    with pytest.raises(
        ValidationError,
        match=r"does not overlap the video: the video covers 100\.000–1\d\d\.\d{3} s on the IMU clock "
        r"\(offset \+0\.000 s.*the IMU session '[^']+' 0\.000–2\d\.\d{3} s; check --offset",
    ):
        labels_to_session(video_labels, walker.session, offset_s=0.0)


def test_a_short_overlap_warns(walker, video_labels):
    end = float(walker.session.imu.times[-1])
    with pytest.warns(ShortOverlapWarning, match=r"overlaps the IMU session by only 1\.\d\d s"):
        session = labels_to_session(video_labels, walker.session, offset_s=end - 1.5 - VIDEO_START_S)
    assert np.isfinite(session.labels.values).any(axis=1).sum() < 2.0 * 50


def test_implausible_rates_are_refused(walker, video_labels):
    angles = video_labels.angles
    in_ms = angles.replace(times=angles.times * 1000.0)
    with pytest.raises(
        ValidationError,
        match=r"video labels: a median sample rate of 0\.03 Hz.*expected 5–1000 Hz \(are the time stamps in seconds",
    ):
        labels_to_session(in_ms, walker.session, offset_s=0.0)
    imu = walker.session.imu
    slow = imu.replace(times=imu.times * 100.0, rate_hz=imu.rate_hz / 100.0)
    with pytest.raises(ValidationError, match=r"IMU session '[^']+': a median sample rate of 0\.5 Hz"):
        labels_to_session(angles, slow, offset_s=0.0, metadata=walker.session.metadata)
    with pytest.raises(ValidationError, match="offset_s: expected a finite number"):
        labels_to_session(angles, walker.session, offset_s=float("nan"))
    with pytest.raises(ValidationError, match="expected VideoLabels or JointAngles, found dict"):
        labels_to_session({"angles": 1}, walker.session)


def test_a_session_that_already_has_confidence_columns_is_refused(walker, video_labels):
    first = labels_to_session(video_labels, walker.session, offset_s=_offset(walker))
    with pytest.raises(ValidationError, match="already has an annotation 'label_confidence_left_hip_flexion'"):
        labels_to_session(video_labels, first, offset_s=_offset(walker))


def test_columns_of_the_confidence_must_cover_the_angles(walker, video_labels):
    confidence = label_confidence(video_labels.keypoints2d, columns=("left_knee_flexion",))
    with pytest.raises(ValidationError, match="LabelConfidence has no column 'left_hip_flexion'"):
        labels_to_session(video_labels.angles, walker.session, offset_s=_offset(walker), confidence=confidence)
    assert isinstance(video_labels.angles, JointAngles)
