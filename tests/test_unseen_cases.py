"""Cases an outside check meets that the bars' seeded cases do not: a tracker started with no
state (``q0=None``) on a hand resting at the start pose, and bad content of every kind."""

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
