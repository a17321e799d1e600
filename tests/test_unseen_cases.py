"""Cases an outside check meets that the bars' seeded cases do not: a tracker started with no
state (``q0=None``) on a hand resting at the start pose, and the env's estimate judged against
the hand it is of when the control rate is above the camera's."""

from __future__ import annotations

import numpy as np
import pytest

import digiteyes_env
from digiteyes_env import hard_cases
from tracker import Tracker


@pytest.fixture
def mouse_rig():
    rig = digiteyes_env.rig("mouse", noise_sigma=2.0, seed=301)
    yield rig
    rig.close()


@pytest.mark.parametrize("first", ["hand", "blank"])
def test_no_start_state_finds_a_hand_resting_at_the_start_pose(mouse_rig, first: str) -> None:
    # Before it is found the estimate is the start state, which the image of a hand resting
    # there verifies fully: the search's accepted result must still make the hand found
    # (once it stayed lost, untracked, for good).
    rig = mouse_rig
    q = rig.model.start_state()
    q[0] += 0.001  # 1 mm off the start state: the estimate must move, not only its flag
    images = rig.render(q)
    trk = Tracker(rig.model, rig.cameras, None, rig.tracker_config)
    frames = ([rig.render(q)] if first == "hand" else [hard_cases.bad_frame(rig, "blank", np.random.default_rng(1),
                                                                            float(np.median(images[0])))])
    frames += [rig.render(q) for _ in range(4)]
    reports, errors = [], []
    for image in frames:
        est = trk.update(image)
        reports.append(trk.report)
        errors.append(max(hard_cases.errors(rig.model, rig.model, est, q)))
    assert not reports[-1].lost and errors[-1] <= hard_cases.GOOD_MM, (errors, [r.lost for r in reports])
    assert sum(r.reacquired for r in reports) == 1
    assert errors[-1] < 0.8, errors  # tracked, not the start state left 1 mm off


def test_info_gives_the_hand_the_estimate_is_of() -> None:
    # At the default 60 Hz control a 30 Hz camera's estimate is a step old on every other step:
    # measured against `hand_true` it carries the hand's motion since; `hand_captured` is the
    # hand at its capture (the noiseless ideal sensor's estimate exactly).
    import gymnasium as gym

    env = gym.make("DigitEyes/Pointing-v0", sensor="ideal", camera_hz=30)
    _, info = env.reset(seed=3)
    np.testing.assert_array_equal(info["hand_captured"], info["hand_true"])
    env.action_space.seed(3)
    previous, stale = info["hand_true"], 0
    for _ in range(20):
        _, _, _, _, info = env.step(env.action_space.sample())
        np.testing.assert_array_equal(info["hand_est"], info["hand_captured"])
        if info["frame_fresh"]:
            np.testing.assert_array_equal(info["hand_captured"], info["hand_true"])
        else:
            stale += 1
            np.testing.assert_array_equal(info["hand_captured"], previous)
            assert np.abs(info["hand_true"] - previous).max() > 0
        previous = info["hand_true"]
    env.close()
    assert stale == 10
