"""The mouse rig's issue-9 bars on cases nobody tuned on (image noise 2): fresh seeds of the
hard cases, and hands of other sizes tracked with the nominal model calibrated to them
(`hard_cases.calibrated_model`, the envs' ``hand_shape="population"``).

The seeds here were first used to measure, never to choose a setting: pose seeds 101, 202,
303 and 404 for bar (c) (the search was tuned on 2024), recovery seeds 10-19 for (a) and (b)
(the tests use 100-103 and 7), confidence pools at seeds 31-33 (the test's are 11-13), env
seeds 10-13 for (d) (the test's are 0-1). The bars that hold here with margin are asserted;
what does not hold on fresh cases is said in the docstring of
`test_no_start_state_on_fresh_pose_seeds`."""

from __future__ import annotations

import numpy as np
import pytest
from test_confidence import FLAG_BAD_AT_LEAST, FLAG_GOOD_AT_MOST, scaled_mouse
from test_env_reacquisition import (
    GOOD_WITHIN_STEPS,
    LOST_AT_MOST_30HZ,
    WITHIN_2MM_AT_LEAST_30HZ,
    lost_stretches,
    random_episode,
)

import digiteyes_env
from digiteyes_env import hard_cases
from digiteyes_env.rigs import Rig
from tracker import HandModel, HandShape, Tracker

WITHIN_FRAMES = 5
"""Frames allowed from the hand's return (or the first frame) to an estimate within 2 mm."""

OTHER_HANDS = {"female p5": HandShape.percentile(5, "female"), "male p95": HandShape.percentile(95, "male")}
"""The extremes of the calibration bars' hands (`hand_shapes.BAR_HANDS`): 164.5 x 71.8 mm and
209.6 x 95.5 mm against the nominal 183 x 81 mm."""


def user_rig(shape: HandShape, seed: int = 9) -> Rig:
    """The mouse rig rendering a hand of `shape`."""
    return digiteyes_env.rig("mouse", noise_sigma=2.0, seed=seed, model=HandModel.mouse(shape=shape))


def track(rig: Rig, model: HandModel, case: hard_cases.Case) -> tuple[np.ndarray, np.ndarray]:
    """Estimates and lost flags of `model`'s tracker (the rig's settings) on `case`, from its
    first true state."""
    trk = Tracker(model, rig.cameras, case.truth[0], rig.tracker_config)
    estimates, lost = [], []
    for images in case.images:
        estimates.append(trk.update(images))
        lost.append(trk.report.lost)
    return np.array(estimates), np.array(lost)


def flag_rates(rows: list[tuple[float, bool]]) -> tuple[float, int, float, int]:
    """(fraction of frames > 5 mm off flagged lost, their number, fraction of frames within
    2 mm flagged, their number) of (worst error mm, lost) rows."""
    worst = np.array([w for w, _ in rows])
    lost = np.array([flag for _, flag in rows])
    bad, good = worst > hard_cases.BAD_MM, worst <= hard_cases.GOOD_MM
    return float(lost[bad].mean()), int(bad.sum()), float(lost[good].mean()), int(good.sum())


# ---------------------------------------------------------------- fast: the calibrated hand's plumbing
def test_a_hand_of_another_size_is_tracked_with_its_calibrated_model_and_judged_against_itself() -> None:
    """`acquire_pose(model=...)` tracks with the given hand and measures against the rendered
    one: a 95th-percentile male hand held at a static pose and tracked from the truth is
    within 2 mm with its calibrated model and more than 2 mm off with the nominal one (links
    14% longer); the default model is the rendered hand's."""
    rig = user_rig(OTHER_HANDS["male p95"])
    try:
        calibrated = hard_cases.calibrated_model(rig)
        assert calibrated.calibration.success
        assert abs(calibrated.shape.hand_length - rig.model.shape.hand_length) < 0.005
        q = hard_cases.static_poses(rig, 1, seed=101)[0]
        images = rig.render(q)
        rows = {name: hard_cases.acquire_pose(rig, q, "truth", images=images, model=model)
                for name, model in (("calibrated", calibrated), ("nominal", HandModel.mouse()), ("true", None))}
    finally:
        rig.close()
    worst = {name: max(r["tip_mm"], r["palm_mm"]) for name, r in rows.items()}
    assert worst["calibrated"] <= hard_cases.GOOD_MM and worst["true"] <= hard_cases.GOOD_MM, worst
    assert worst["nominal"] > hard_cases.GOOD_MM, worst


def test_run_recovery_of_a_hand_of_another_size() -> None:
    """`run_recovery(shape=...)`: a 5th-percentile female hand leaves the view and comes back
    (recovery seed 10), tracked with its calibrated model: within 2 mm within 5 frames."""
    row = hard_cases.run_recovery("mouse", "out_of_view", 10, shape=OTHER_HANDS["female p5"])
    assert row["frames_away"] >= 20 and row["within_5"], row


# ---------------------------------------------------------------- slow: the bars on fresh seeds
@pytest.mark.slow
def test_recovery_on_fresh_seeds_within_5_frames() -> None:
    """(a) and (b) on recovery seeds 10-19, every kind: measured 0 frames after the hand's
    return on all 10 out-of-view runs, 0-2 frames after 20 blank / white / noise frames."""
    rows = [hard_cases.run_recovery("mouse", kind, seed) for kind in hard_cases.RECOVERY_KINDS
            for seed in range(10, 20)]
    late = [(r["kind"], r["seed"], r["recovery_frames"]) for r in rows if not r["within_5"]]
    assert not late, late


@pytest.mark.slow
@pytest.mark.parametrize("hand", OTHER_HANDS)
def test_recovery_of_other_hand_sizes_within_5_frames(hand: str) -> None:
    """(a) and (b) with the calibrated model, recovery seeds 10-14: measured 0-3 frames."""
    rows = [hard_cases.run_recovery("mouse", kind, seed, shape=OTHER_HANDS[hand])
            for kind in hard_cases.RECOVERY_KINDS for seed in range(10, 15)]
    late = [(r["kind"], r["seed"], r["recovery_frames"]) for r in rows if not r["within_5"]]
    assert not late, late


POOL_SEEDS = (31, 32, 33)
"""Seeds of the fresh confidence pools (`test_confidence` uses 11-13)."""


def pooled_errors(rig, tracker_model, other_model=None) -> list[tuple[float, bool]]:
    """(larger error mm, lost) per frame of the rig's confidence pools at `POOL_SEEDS`, tracked
    with `tracker_model` (the rig's own, or a calibrated one)."""
    rows = []
    for seed in POOL_SEEDS:
        for case in hard_cases.confidence_cases(rig, seed, other_model=other_model):
            estimates, lost = track(rig, tracker_model, case)
            rows += [(max(hard_cases.errors(tracker_model, case.truth_model, q, t)), flag)
                     for q, t, flag in zip(estimates, case.truth, lost, strict=True)]
    return rows


def assert_confidence_bar(rows: list[tuple[float, bool]]) -> None:
    """Enough bad and good frames, and the issue's flag rates on them."""
    flagged_bad, n_bad, flagged_good, n_good = flag_rates(rows)
    assert n_bad >= 200 and n_good >= 200, (n_bad, n_good)
    assert flagged_bad >= FLAG_BAD_AT_LEAST and flagged_good <= FLAG_GOOD_AT_MOST, (flagged_bad, flagged_good)


@pytest.mark.slow
def test_confidence_on_fresh_pools() -> None:
    """The confidence bar on the pools at seeds 31-33 (hands 10% larger and smaller with the
    nominal model among them, as in `test_confidence`): measured 98.5% of 391 frames > 5 mm
    off flagged, 3.3% of 782 frames within 2 mm flagged."""
    rig = digiteyes_env.rig("mouse", noise_sigma=2.0, seed=5)
    try:
        rows = pooled_errors(rig, rig.model, other_model=scaled_mouse)
    finally:
        rig.close()
    assert_confidence_bar(rows)


@pytest.mark.slow
def test_confidence_on_other_hand_sizes_with_their_calibrated_models() -> None:
    """The confidence bar on the 5th-percentile female and 95th-percentile male hands, each
    tracked with its calibrated model, pools at seeds 31-33 (no other-size case: the model is
    the user's): measured 96.7% of 151 and 97.3% of 149 frames > 5 mm off flagged, 3.0% of 779
    and 1.6% of 774 frames within 2 mm flagged."""
    rows = []
    for shape in OTHER_HANDS.values():
        rig = user_rig(shape)
        try:
            rows += pooled_errors(rig, hard_cases.calibrated_model(rig))
        finally:
            rig.close()
    assert_confidence_bar(rows)


@pytest.mark.slow
def test_no_start_state_on_fresh_pose_seeds() -> None:
    """(c) on pose seeds 101, 202, 303 and 404: measured 20 of 20 on each (worst 1.8 mm).

    Not everywhere: on 18 fresh pose seeds (101-404, 505-909, 1111-1919) two fall short, 808
    (18 of 20: tips 2.1 mm twice) and 1313 (16 of 20): the search's silhouettes do not tell
    the index's distal flexion (overlap 0.896-0.903 for distal flexions 0.09-0.81 rad on
    pose 9) and the edge fit does not move it, so two poses with the distal link bent near its
    limit and the middle one straight are found 10-12 mm off (flagged lost); the other
    misses are tips 2.1-2.4 mm off, still converging when the 5 frames end. With calibrated
    hands of other sizes, 774 of 800 (10 hands x 4 pose seeds; 6 of the 40 sets below 19)."""
    rig = digiteyes_env.rig("mouse", noise_sigma=2.0, seed=9)
    try:
        for seed in (101, 202, 303, 404):
            rows = hard_cases.run_acquisition(rig, hard_cases.static_poses(rig, 20, seed), start="none",
                                              frames=WITHIN_FRAMES)
            assert sum(r["good"] for r in rows) >= 19, (seed, [(round(r["tip_mm"], 1), round(r["palm_mm"], 1))
                                                               for r in rows])
    finally:
        rig.close()


@pytest.mark.slow
@pytest.mark.parametrize("hand_shape", ["nominal", "population"])
def test_pointing_random_actions_at_30hz_on_fresh_env_seeds(hand_shape: str) -> None:
    """(d) at camera_hz=30 on env seeds 10-13: measured 6.6% of steps lost and 89.7% within
    2 mm (nominal hand), 8.0% and 88.3% (a new ANSUR II hand each reset, calibrated)."""
    lost_all, good_all = [], []
    for seed in range(10, 14):
        lost, good = random_episode(seed, 250, camera_hz=30, control_hz=10.0, processing_delay=0.0,
                                    hand_shape=hand_shape)
        lost_all.append(lost)
        good_all.append(good)
    lost, good = np.concatenate(lost_all), np.concatenate(good_all)
    assert lost.mean() <= LOST_AT_MOST_30HZ and good.mean() >= WITHIN_2MM_AT_LEAST_30HZ, (lost.mean(), good.mean())


@pytest.mark.slow
@pytest.mark.parametrize("hand_shape", ["nominal", "population"])
def test_pointing_random_actions_at_10hz_on_fresh_env_seeds(hand_shape: str) -> None:
    """(d) at the default 10 Hz on env seeds 10-13: every lost stretch ends in a good estimate
    (measured 35 stretches judged, nominal; 44, population)."""
    judged = 0
    for seed in range(10, 14):
        lost, good = random_episode(seed, 400, control_hz=10.0, processing_delay=0.0, hand_shape=hand_shape)
        for first, last in lost_stretches(lost):
            if first + GOOD_WITHIN_STEPS >= len(lost):
                continue  # no room to recover before the episode ends (as in test_env_reacquisition)
            window = slice(last + 1, last + 1 + GOOD_WITHIN_STEPS)
            assert (good[window] & ~lost[window]).any(), (seed, first, last)
            judged += 1
    assert judged >= 20, judged
