"""A tracked hand's finger that the fit lost is searched for again (`TrackerConfig.refind_fingers`)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import digiteyes_env
from digiteyes_env import hard_cases
from digiteyes_env.accuracy import NOISE_SIGMA
from tracker import Tracker, TrackerConfig


def _thumb_after_bad_frames(refind: tuple[str, ...]) -> tuple[list[float], list[bool]]:
    """Mouse, 20 blank frames then 12 clean ones (recovery seed 1, where the thumb came back
    0.41 rad off and stayed there): the thumb's error (rad) and verified flag on each clean frame."""
    rig = digiteyes_env.rig("mouse", noise_sigma=NOISE_SIGMA, seed=1 + 20_000)
    try:
        case = hard_cases.bad_frames(rig, "blank", 20, 12, 1)
    finally:
        rig.close()
    config = replace(rig.tracker_config, refind_fingers=refind)
    trk = Tracker(rig.model, rig.cameras, case.truth[0], config)
    thumb = rig.model.state_index("thumb_abd")
    errors, verified = [], []
    for images, truth in zip(case.images, case.truth, strict=True):
        q = trk.update(images)
        errors.append(abs(q[thumb] - truth[thumb]))
        verified.append("thumb" not in trk.report.unverified_fingers)
    clean = slice(len(case.images) - 12, None)
    return errors[clean], verified[clean]


def test_a_lost_thumb_is_found_again_on_the_first_clean_frame() -> None:
    errors, verified = _thumb_after_bad_frames(("thumb", "little"))
    assert max(errors) < 0.05 and all(verified), (np.round(errors, 3), verified)


def test_without_the_search_the_lost_thumb_stays_lost_and_flagged() -> None:
    errors, verified = _thumb_after_bad_frames(())
    assert min(errors) > 0.3 and not any(verified), (np.round(errors, 3), verified)


def test_refind_fingers_must_be_fingers_of_the_model() -> None:
    rig = digiteyes_env.rig("mouse")
    try:
        with pytest.raises(ValueError, match="refind_fingers"):
            Tracker(rig.model, rig.cameras, rig.model.start_state(), TrackerConfig(refind_fingers=("ring",)))
        with pytest.raises(ValueError, match="refind_values"):
            TrackerConfig(refind_values=0)
    finally:
        rig.close()
