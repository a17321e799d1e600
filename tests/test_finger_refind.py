"""A tracked hand's finger that the fit lost is searched for again (`TrackerConfig.refind_fingers`)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import digiteyes_env
from digiteyes_env import hard_cases
from digiteyes_env.accuracy import NOISE_SIGMA
from tracker import Tracker, TrackerConfig

THUMB_LOST_SEED = 6
"""A recovery seed where the fit alone loses the thumb after bad frames (a scan of seeds 0-29,
each kind: the fit alone leaves the thumb or little finger > 0.3 rad off on all 12 clean frames
only on seed 6's bad frames, seed 12 and seed 22 out of view). With one-sided link normals
(`FeatureConfig.one_sided_links`), or with the tips' boundaries expected where their spheres'
images end (`FeatureConfig.tip_sphere_extent`), or with no edge pair taken across a joint
(`FeatureConfig.joined_union`), the fit alone finds that thumb again, so these tests run the fit
without them."""


def _as_found(config: TrackerConfig) -> TrackerConfig:
    """The rig's config with the detectors the case was found with: edge pairs only (a joint's
    too), and each tip's boundary one projected radius out."""
    return replace(config, features=replace(config.features, one_sided_links=False, tip_sphere_extent=False,
                                            joined_union=False))


def _thumb_after_bad_frames(refind: tuple[str, ...]) -> tuple[list[float], list[bool]]:
    """Mouse, 20 blank frames then 12 clean ones (recovery seed 6, where the fit alone brings the
    thumb back more than 0.3 rad off and leaves it there): the thumb's error (rad) and verified
    flag on each clean frame."""
    rig = digiteyes_env.rig("mouse", noise_sigma=NOISE_SIGMA, seed=THUMB_LOST_SEED + 20_000)
    try:
        case = hard_cases.bad_frames(rig, "blank", 20, 12, THUMB_LOST_SEED)
    finally:
        rig.close()
    config = replace(_as_found(rig.tracker_config), refind_fingers=refind)
    trk = Tracker(rig.model, rig.cameras, case.truth[0], config)
    thumb = rig.model.state_index("thumb_abd")
    errors, verified = [], []
    for images, truth in zip(case.images, case.truth, strict=True):
        q = trk.update(images)
        errors.append(abs(q[thumb] - truth[thumb]))
        verified.append("thumb" not in trk.report.unverified_fingers)
    clean = slice(len(case.images) - 12, None)
    return errors[clean], verified[clean]


def test_a_lost_thumb_is_found_again_within_three_clean_frames_and_flagged_till_then() -> None:
    """Measured: the hand is found again by the global search on the first clean frame, the
    thumb by the finger search on the third; a wrong thumb is never left verified."""
    errors, verified = _thumb_after_bad_frames(("thumb", "little"))
    wrong = np.array(errors) >= 0.05
    assert max(errors[2:]) < 0.05 and all(verified[2:]), (np.round(errors, 3), verified)
    assert not any(np.array(verified) & wrong), (np.round(errors, 3), verified)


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


def test_no_finger_is_searched_again_on_a_clean_motion() -> None:
    """The bench's clean smooth motion (seed 0, σ = 2): every finger verifies, so no trial is
    refined (the search costs clean frames nothing)."""
    from digiteyes_env.accuracy import ground_truth

    rig = digiteyes_env.rig("mouse", noise_sigma=NOISE_SIGMA, seed=0)
    try:
        truth = ground_truth(rig.model, 101, 0)
        frames = [rig.render(q) for q in truth[1:]]
    finally:
        rig.close()
    trk = Tracker(rig.model, rig.cameras, truth[0], rig.tracker_config)
    refined = []
    refine = trk._refine
    trk._refine = lambda *args, **kw: refined.append(1) or refine(*args, **kw)
    for images in frames:
        trk.update(images)
        assert not trk.report.lost
    assert not refined, len(refined)


def test_the_found_fingers_jump_is_no_velocity() -> None:
    """The prediction extrapolates the last motion (`velocity_prediction`): after the thumb is
    found again, the difference of the last two estimates is what it was before the search."""
    rig = digiteyes_env.rig("mouse", noise_sigma=NOISE_SIGMA, seed=THUMB_LOST_SEED + 20_000)
    try:
        case = hard_cases.bad_frames(rig, "blank", 20, 12, THUMB_LOST_SEED)
    finally:
        rig.close()
    trk = Tracker(rig.model, rig.cameras, case.truth[0], _as_found(rig.tracker_config))
    thumb = rig.model.state_index("thumb_abd")
    calls = []
    search = trk._refind_fingers

    def watched(frames, q, evidence):
        before = q - trk._q_previous
        found = search(frames, q, evidence)
        calls.append((before, found - trk._q_previous, abs(found[thumb] - q[thumb])))
        return found

    trk._refind_fingers = watched
    for images in case.images:
        trk.update(images)
    moved = [(before, after) for before, after, jump in calls if jump > 0.2]
    assert moved, "the thumb was never found again"
    for before, after in moved:
        np.testing.assert_allclose(after, before, atol=1e-12)
