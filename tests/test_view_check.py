"""The side-on cue of sagittal-2d (plugins/angles/view_check.py) on simulated walks seen from several
azimuths, and the warning the extractor gives on a view that is not side-on."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from hipkin_core.containers import Keypoints2D
from hipkin_core.plugins import get_registry
from hipkin_plugins.angles.view_check import MAX_SIDE_ON_CUE, ViewAngleWarning, view_cue
from hipkin_plugins.sensors.simulator.cameras import camera_for_view, simulate_keypoints2d
from hipkin_plugins.sensors.simulator.chain import forward_kinematics
from hipkin_plugins.sensors.simulator.gait import simulate_gait
from hipkin_plugins.sensors.simulator.protocols import SpeedProfile
from hipkin_plugins.sensors.simulator.subjects import random_subject


@pytest.fixture(scope="module")
def walk():
    rng = np.random.default_rng(0)
    subject = random_subject("AB0", "AB", rng)
    motion = forward_kinematics(simulate_gait(subject, SpeedProfile.from_spec("1.0:3"), 1000.0, rng), subject)
    return subject, motion


def keypoints(walk, view: str) -> Keypoints2D:
    subject, motion = walk
    return simulate_keypoints2d(motion, camera_for_view(view, subject.height_m), None, 30.0)


@pytest.mark.parametrize("view", ["right-side", "left-side"])
def test_a_side_view_is_side_on_and_sagittal_2d_says_nothing(walk, view):
    cue = view_cue(keypoints(walk, view))
    assert cue.side_on is True and cue.shoulder_ratio < 0.2 and cue.degrees_from_side_on < 15
    with warnings.catch_warnings():
        warnings.simplefilter("error", ViewAngleWarning)
        get_registry().get("angles", "sagittal-2d").extract(keypoints(walk, view))


@pytest.mark.parametrize("view", ["right-front", "left-back"])
def test_a_view_45_degrees_off_side_on_is_reported_with_its_angle(walk, view):
    cue = view_cue(keypoints(walk, view))
    assert cue.side_on is False and cue.shoulder_ratio > MAX_SIDE_ON_CUE
    assert 35 < cue.degrees_from_side_on < 55
    with pytest.warns(ViewAngleWarning, match=r"does not look side-on \(shoulder width 0\.6\d .* about \d\d° from"):
        get_registry().get("angles", "sagittal-2d").extract(keypoints(walk, view))


def test_too_few_frames_with_the_four_joints_give_no_verdict(walk):
    found = keypoints(walk, "right-front")
    values = np.array(found.values)
    values[5:, found.layout.index("left_shoulder"), 2] = 0.0  # confident in 5 frames only
    cue = view_cue(found.replace(values=values))
    assert cue.frames == 5 and cue.side_on is None
    with warnings.catch_warnings():
        warnings.simplefilter("error", ViewAngleWarning)
        get_registry().get("angles", "sagittal-2d").extract(found.replace(values=values))
