"""A decisive finger's state that the frame's features do not observe is searched when its finger
verifies poorly (`TrackerConfig.search_unobserved`): the fit alone holds it while the hand moves."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

import digiteyes_env
from digiteyes_env import hard_cases
from tracker import Tracker, TrackerConfig

CROSSED_SEED = 140
"""The sensor seed of the one fresh rig of 52 (100-151; `hard_cases.bad_frames(rig, "noise", 20,
8, seed=7)`) on which the index was not held within 2 mm after the bad frames: meanwhile the
hand moved its index over its little finger, where neither its distal link nor its tip is
measured, so its distal flexion is unobserved on every clean frame after the first. That holds
for the edge-pair-only link detector; one-sided link normals (`FeatureConfig.one_sided_links`,
the rig's) measure the distal link there, so the search's tests run the fit without them. They
also expect each tip's boundary one projected radius out, as when the case was found: with the
rig's sphere extent (`FeatureConfig.tip_sphere_extent`) the global search places the hand 2.5 mm
off on the first clean frame and the fit alone then holds the index within 1.6 mm. And the frame
found is not fitted on until settled (`TrackerConfig.settle_passes`): under these features the
settled state has the tip 1.51 mm off on it, against the search's 1.32."""


def _as_found(config: TrackerConfig) -> TrackerConfig:
    return replace(config, settle_passes=0,
                   features=replace(config.features, one_sided_links=False, tip_sphere_extent=False))


def _crossed_case() -> tuple[digiteyes_env.Rig, hard_cases.Case]:
    rig = digiteyes_env.rig("mouse", noise_sigma=2.0, seed=CROSSED_SEED)
    return rig, hard_cases.bad_frames(rig, "noise", n_bad=20, n_after=8, seed=7)


def _tip_errors(search: bool, settled: bool = True) -> tuple[list[float], int | None]:
    """The index tip's height error (mm) on each clean frame, and the recovery frames; not
    `settled`: with the refinement that stopped once a step moved no feature by
    `refine_motion` (2 extra passes at most, before `TrackerConfig.refine_settled`)."""
    rig, case = _crossed_case()
    try:
        config = replace(_as_found(rig.tracker_config), search_unobserved=search)
        if not settled:
            config = replace(config, max_refinements=2, refine_settled=config.refine_motion)
        trk = Tracker(rig.model, rig.cameras, case.truth[0], config)
        estimates = np.array([trk.update(images) for images in case.images])
    finally:
        rig.close()
    back = int(np.flatnonzero(~case.in_view)[-1]) + 1
    tips = [hard_cases.errors(rig.model, rig.model, q, t)[0] for q, t in zip(estimates[back:], case.truth[back:],
                                                                          strict=True)]
    return tips, hard_cases.recovery_frames(rig.model, case, estimates)


def test_the_index_over_the_little_finger_leaves_its_distal_flexion_unobserved() -> None:
    """At the true state of the clean frames after the first, the index's distal link (its far
    edge lies against the little finger: a shaded valley, not an edge pair) and its tip (its
    search lines enter the little finger's region) are not measured: no feature depends on its
    distal flexion. (On the first clean frame, and before the bad frames, both are.) With the
    rig's one-sided link normals the distal link is measured from its near edge on every one."""
    rig, case = _crossed_case()
    try:
        two_sided = Tracker(rig.model, rig.cameras, case.truth[0], _as_found(rig.tracker_config))
        one_sided = Tracker(rig.model, rig.cameras, case.truth[0], rig.tracker_config)
        distal = int(rig.model.tip_link[0])
        measured, from_one_side = [], []
        for k in range(24, len(case.images)):
            found = two_sided.measure(two_sided.check_images(case.images[k]), case.truth[k], remember=False)[0][0]
            measured.append(distal in found.link_index or 0 in found.tip_chain)
            found = one_sided.measure(one_sided.check_images(case.images[k]), case.truth[k], remember=False)[0][0]
            from_one_side.append(distal in found.link_index)
        first = two_sided.measure(two_sided.check_images(case.images[23]), case.truth[23], remember=False)[0][0]
    finally:
        rig.close()
    assert not any(measured), measured
    assert distal in first.link_index and 0 in first.tip_chain
    assert all(from_one_side), from_one_side


def test_the_unobserved_distal_flexion_is_searched_and_the_index_held() -> None:
    """Measured: with the search the tip is within 1.4 mm on every clean frame (1.32 mm on the
    first, where the global search found the hand, then 0.2-0.9 mm); the fit alone holds the
    distal flexion while the hand bends it, 1.1-2.4 mm off, never within 2 mm for 3 frames, where
    each refined frame stopped once a step moved no feature by 3 px. Measured again until its
    step settles (`TrackerConfig.refine_settled`, the rig's), the fit alone follows it too
    (0.05-0.81 mm)."""
    tips, recovery = _tip_errors(search=True)
    assert recovery == 0 and max(tips) < 1.5, np.round(tips, 2)
    tips, recovery = _tip_errors(search=False, settled=False)
    assert recovery is None and max(tips) > 2.0, np.round(tips, 2)
    tips, recovery = _tip_errors(search=False)
    assert recovery == 0 and max(tips) < 1.5, np.round(tips, 2)
