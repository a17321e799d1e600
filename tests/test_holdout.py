"""The mouse rig's issue-9 bars on cases nobody tuned on (image noise 2): fresh seeds of the
hard cases, and hands of other sizes tracked with the nominal model calibrated to them
(`hard_cases.calibrated_model`, the envs' ``hand_shape="population"``).

The seeds here were first used to measure, never to choose a setting: pose seeds 101, 202,
303 and 404 for bar (c) (the search was tuned on 2024), recovery seeds 10-19 for (a) and (b)
(the tests use 100-103 and 7), confidence pools at seeds 31-33 (the test's are 11-13), env
seeds 10-13 for (d) (the test's are 0-1). Since then (c)'s index limits were chosen on pose
seeds 808-6363 and measured once on 7171-8383 (`test_no_start_state_on_fresh_pose_seeds`
says which); those sets stay here as what the search must keep. The bars that hold here
with margin are asserted; what does not hold on fresh cases is said in the docstrings of
`test_no_start_state_on_fresh_pose_seeds` and
`test_no_start_state_with_calibrated_hands_holds_what_the_fit_holds`."""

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
    nominal model among them, as in `test_confidence`): measured 99.0% of 390 frames > 5 mm
    off flagged, 2.8% of 782 frames within 2 mm flagged (98.5% of 393 and 3.3% of 781 before
    session 10's index limits in the lost frames' search)."""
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
    the user's): measured 95.3% of 149 and 96.6% of 146 frames > 5 mm off flagged, 3.0% of 788
    and 1.9% of 785 frames within 2 mm flagged (96.7% of 152, 97.4% of 151, 3.0% of 779 and
    1.6% of 773 before session 10's index limits in the lost frames' search)."""
    rows = []
    for shape in OTHER_HANDS.values():
        rig = user_rig(shape)
        try:
            rows += pooled_errors(rig, hard_cases.calibrated_model(rig))
        finally:
            rig.close()
    assert_confidence_bar(rows)


FRESH_POSE_SEEDS = (101, 202, 303, 404, 505, 606, 707, 808, 909, 1111, 1212, 1313, 1414, 1515, 1616, 1717, 1818,
                    1919, 2121, 2222, 2323, 2424, 2525, 2626, 2727, 2828, 3131, 3232, 3333, 3434, 3535, 3636,
                    3737, 3838, 3939, 4141, 4242, 4343, 5151, 5252, 5353, 5454, 5555, 5656, 5757, 5858, 5959,
                    6161, 6262, 6363, 7171, 7272, 7373, 7474, 7575, 7676, 7777, 7878, 7979, 8181, 8282, 8383)
"""Pose seeds of (c), each with a rig of its own (sensor-noise seed 9). Session 10's index limits
were chosen looking at 808-4343 and 5151-6363; 101-707 and 7171-8383 were not looked at then
(session 11's tips' measured radius was diagnosed on 808, 5353 and 8282)."""
SHORT_SETS = 0
"""Sets allowed below 19 of 20 (measured: none; 808, 5353 and 8282 at 18 each before the tip's
measured radius, `FeatureConfig.tip_measured_radius`)."""


@pytest.mark.slow
def test_no_start_state_on_fresh_pose_seeds() -> None:
    """(c) on 62 pose seeds: at least 19 of 20 on all but `SHORT_SETS`, 18 on those, and at
    least 1,218 of 1,240 poses (measured 1,229 since session 16's tips' sphere extent and settled
    refinement; 1,222 before them, no set below 19 either way; 1,221 with 808, 5353 and 8282
    at 18 before the tip's measured radius; before session 10's index limits 8 sets fell
    below 19: 808, 1313, 2222, 4343, 5252, 5353, 7878, 8282).

    Session 10's index limits (`AcquireConfig.limit_fingers`) and nudge on the mouse were
    chosen on 808-4343 and 5151-6363 (1313 among them, diagnosed: the index's distal joint
    near its limit, which the silhouette does not tell), then measured once on 7171-8383
    (231 -> 234 of 240 poses). The three short sets give 18 of 20 at states the image
    verifies at confidence 1.0 with the index tip 2.0-3.8 mm off (the edge fit hardly sees
    the distal flexion: refined from distal flexions 0.35-0.78 rad, one such pose stays put,
    each verified at 1.0, tip 0-3.9 mm off), the per-frame fit's limit, not the search's.
    The tip's measured radius (session 11, tuned on 808, 5353 and 8282) took out its tip bias:
    4 of those 6 poses now hold."""
    counts, misses = {}, {}
    rig = digiteyes_env.rig("mouse", noise_sigma=2.0, seed=9)
    try:
        for seed in FRESH_POSE_SEEDS:
            rig.renderer.reseed(9)  # each set's noise from sensor seed 9, as a rig of its own: as measured
            rows = hard_cases.run_acquisition(rig, hard_cases.static_poses(rig, 20, seed), start="none",
                                              frames=WITHIN_FRAMES)
            counts[seed] = sum(r["good"] for r in rows)
            misses[seed] = [(r["pose"], round(r["tip_mm"], 1), round(r["palm_mm"], 1)) for r in rows if not r["good"]]
    finally:
        rig.close()
    short = {seed: misses[seed] for seed, n in counts.items() if n < 19}
    print(f"(c) fresh pose seeds: {sum(counts.values())} of {20 * len(counts)}; below 19: {short}")
    assert len(short) <= SHORT_SETS and min(counts.values()) >= 18, short
    assert sum(counts.values()) >= 1218, (sum(counts.values()), short)


CALIBRATED_HANDS = {**{f"h{k}": HandShape.sample(np.random.default_rng(k)) for k in range(1, 9)}, **OTHER_HANDS}
"""Hands of other sizes for (c): 8 drawn from the population (`HandShape.sample`), the two extremes."""


SEARCH_SHORT = {("h4", 202)}
"""Calibrated sets below 19 from no start state that hold 19 from the truth (measured: this one,
18 against 19, since the mouse's tips' sphere extent and settled refinement: its pose 2 ends
2.33 mm off at confidence 1.0 from no start state, 1.37 mm from the truth; before them male p95
101, 18 against 20, since the tips' measured radius; none before that)."""


@pytest.mark.slow
def test_no_start_state_with_calibrated_hands_holds_what_the_fit_holds() -> None:
    """(c) with 10 hands of other sizes, each tracked with its calibrated model, pose seeds
    101-404 (40 sets of 20): measured 786 of 800 poses from no start state, 787 started at the
    truth, since the mouse's tips' sphere extent and settled refinement (782 and 779 before them;
    772 and 773 before the tip's measured radius; 767 from no start state before session 10's
    index limits). 4 sets fall below 19 from no start state (h2 303, h4 101, h6 202: 18 each, 18
    from the truth too, the calibrated model's fit, not the search; h4 202: 18 against 19 from
    the truth). Before the sphere extent: h4 101, 404: 18, 18; h6 202: 17; male p95 101: 18, the
    first three below 19 from the truth too (17, 18, 17); male p95 101 then held 20 from the
    truth but 18 from no start state: its pose 16 ended 2.03 mm off at confidence 1.0, the
    search's result with the distal flexion 0.085 rad high, which the fit moved back by ~0.004
    rad a frame (before the tip's measured radius: 5 sets below 19, h2 303: 17; h4 101, 202, 303: 18,
    17, 16; h6 202: 18, each below 19 from the truth too, and every set holding 19 from the
    truth held 19 from no start state). Asserted: at least 780 in all, at most 4 sets below 19
    from no start state, and every set that holds 19 from the truth holds 19 from no start
    state but those of `SEARCH_SHORT`."""
    found = truth_held = 0
    short = []
    for name, shape in CALIBRATED_HANDS.items():
        rig = user_rig(shape)
        try:
            model = hard_cases.calibrated_model(rig)
            for seed in (101, 202, 303, 404):
                counts = {}
                for start in ("none", "truth"):
                    rig.renderer.reseed(9)  # each run's noise from sensor seed 9, as a rig of its own
                    rows = hard_cases.run_acquisition(rig, hard_cases.static_poses(rig, 20, seed), start=start,
                                                      frames=WITHIN_FRAMES, model=model)
                    counts[start] = sum(r["good"] for r in rows)
                found, truth_held = found + counts["none"], truth_held + counts["truth"]
                if counts["none"] < 19:
                    short.append((name, seed, counts))
        finally:
            rig.close()
    print(f"(c) calibrated hands: {found} of 800 from no start state, {truth_held} from the truth; short {short}")
    assert found >= 780 and len(short) <= 4, (found, truth_held, short)
    search_short = {(name, seed) for name, seed, counts in short if counts["truth"] >= 19}
    assert search_short <= SEARCH_SHORT, search_short


@pytest.mark.slow
@pytest.mark.parametrize("hand_shape", ["nominal", "population"])
def test_pointing_random_actions_at_30hz_on_fresh_env_seeds(hand_shape: str) -> None:
    """(d) at camera_hz=30 on env seeds 10-13: measured 3.8% of steps lost and 92.5% within
    2 mm (nominal hand), 3.9% and 90.7% (a new ANSUR II hand each reset, calibrated); 6.6% /
    89.7% and 8.0% / 88.3% before session 10's index limits in the lost frames' search."""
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
    """(d) at the default 10 Hz on env seeds 10-15 (nominal hands: 10-21): every lost stretch ends
    in a good estimate (measured 13 stretches judged, nominal; 15, population). Seeds 14-15 were
    added when the index limits in the lost frames' search left 20 and 30 stretches on seeds 10-13
    (35 and 44 before), and 16-21 when one-sided link normals (`FeatureConfig.one_sided_links`)
    left 7 nominal ones on seeds 10-15 (28 and 42 before): the tracker is lost less, so at least
    10 stretches, as in test_env_reacquisition, make the case."""
    judged = 0
    for seed in range(10, 22 if hand_shape == "nominal" else 16):
        lost, good = random_episode(seed, 400, control_hz=10.0, processing_delay=0.0, hand_shape=hand_shape)
        for first, last in lost_stretches(lost):
            if first + GOOD_WITHIN_STEPS >= len(lost):
                continue  # no room to recover before the episode ends (as in test_env_reacquisition)
            window = slice(last + 1, last + 1 + GOOD_WITHIN_STEPS)
            assert (good[window] & ~lost[window]).any(), (seed, first, last)
            judged += 1
    assert judged >= 10, judged
