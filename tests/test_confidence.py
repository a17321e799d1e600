"""The tracker's confidence against the truth on hard cases (image noise 2): frames whose
estimate is more than 5 mm off are flagged lost, frames within 2 mm are not (the mouse and
full-stereo rigs; full-mono with the other-size hands left out of the first, see below); and
per finger, on the same pools: the mouse's button fingers wrong are not trusted and right are,
the full hand's fingers more than 5 mm off are flagged."""

from __future__ import annotations

import numpy as np
import pytest

import digiteyes_env
from digiteyes_env import hard_cases
from digiteyes_env.accuracy import ground_truth
from digiteyes_env.interface import LITTLE_BUTTON, THUMB_BUTTON, Hysteresis
from tracker import HandModel, HandShape, Tracker
from tracker.shape import NOMINAL_HAND_BREADTH, NOMINAL_HAND_LENGTH

FLAG_BAD_AT_LEAST = 0.90
"""Of the frames more than 5 mm off (index tip height or palm position), at least this
fraction must be flagged lost (the issue's bar)."""
FLAG_GOOD_AT_MOST = 0.05
"""Of the frames within 2 mm, at most this fraction may be flagged lost."""


POOL_SEEDS = (11, 12, 13)
"""Seeds of the pooled cases: three pools of ~360 frames each, so that one frame moves the
measured rates by well under a percent."""


def scaled_mouse(scale: float) -> HandModel:
    """The mouse hand `scale` times the preset's length and breadth: another hand size for
    the tracker's unchanged model."""
    return HandModel.mouse(shape=HandShape(hand_length=scale * NOMINAL_HAND_LENGTH,
                                           hand_breadth=scale * NOMINAL_HAND_BREADTH))


def scaled_full(scale: float) -> HandModel:
    """The full hand `scale` times the preset's length and breadth."""
    return HandModel.full(shape=HandShape(hand_length=scale * NOMINAL_HAND_LENGTH,
                                          hand_breadth=scale * NOMINAL_HAND_BREADTH))


def pooled_rows(rig, other_model) -> list[dict]:
    """`track_case` rows of the rig's pooled cases at every seed of `POOL_SEEDS`."""
    rows = []
    for seed in POOL_SEEDS:
        for case in hard_cases.confidence_cases(rig, seed=seed, other_model=other_model, frames=40):
            rows += track_case(rig, case)
    return rows


def flag_rates(rows: list[dict]) -> tuple[float, int, float, int, dict]:
    """(fraction of the frames > 5 mm off flagged, their number, fraction of the frames within
    2 mm flagged, their number, per case: (bad flagged, bad, good flagged, good))."""
    worst = np.array([max(r["tip_mm"], r["palm_mm"]) for r in rows])
    lost = np.array([r["lost"] for r in rows])
    bad, good = worst > hard_cases.BAD_MM, worst <= hard_cases.GOOD_MM
    names = np.array([r["case"] for r in rows])
    by_case = {name: (int(lost[bad & (names == name)].sum()), int((bad & (names == name)).sum()),
                      int(lost[good & (names == name)].sum()), int((good & (names == name)).sum()))
               for name in dict.fromkeys(names)}
    return float(lost[bad].mean()), int(bad.sum()), float(lost[good].mean()), int(good.sum()), by_case


def track_case(rig, case: hard_cases.Case, q0=None) -> list[dict]:
    """Per frame: errors (mm), confidence and lost, of the rig's tracker on a case."""
    trk = Tracker(rig.model, rig.cameras, case.truth[0] if q0 is None else q0, rig.tracker_config)
    rows = []
    for truth, images in zip(case.truth, case.images, strict=True):
        q = trk.update(images)
        rep = trk.report
        assert np.isfinite(q).all() and np.isfinite(rep.confidence) and 0.0 <= rep.confidence <= 1.0
        assert all(0.0 <= c <= 1.0 for c in rep.finger_confidence.values())
        tip, palm = hard_cases.errors(rig.model, case.truth_model, q, truth)
        tips, true_tips = rig.model.fingertips(q), case.truth_model.fingertips(truth)
        rows.append({"case": case.name, "tip_mm": tip, "palm_mm": palm, "lost": rep.lost,
                     "confidence": rep.confidence, "frame": len(rows), "in_view": bool(case.in_view[len(rows)]),
                     "estimate": q.copy(), "truth": truth.copy(), "unverified": set(rep.unverified_fingers),
                     "finger_mm": {n: 1000 * float(np.linalg.norm(tips[n] - true_tips[n])) for n in tips}})
    return rows


BUTTON_WRONG_RAD = 0.1
"""A mouse button finger is wrong when the button read from its estimate differs from the one
read from the truth and its abduction is more than this off (the buttons' hysteresis is 0.15 rad
wide; a press read a frame apart at a threshold is not a wrong finger); right within it."""


def button_honesty(model: HandModel, rows: list[dict]) -> dict[str, tuple[int, int, int, int]]:
    """Per button finger of the mouse (`digiteyes_env.interface`): (wrong frames trusted, wrong
    frames, right frames flagged, right frames). Each button is read through its hysteresis case
    by case, from the estimates and from the truth. Trusted: the finger verified and the frame not
    lost (what the hold rule lets through); right frames: in view and not lost, the button as the
    truth's and the finger within `BUTTON_WRONG_RAD`; flagged: the finger unverified (its button
    held)."""
    honesty = {}
    for config in (THUMB_BUTTON, LITTLE_BUTTON):
        finger, state = config.state.split("_")[0], model.state_index(config.state)
        trusted = wrong = flagged = right = 0
        for r in rows:
            if r["frame"] == 0:
                from_estimate, from_truth = Hysteresis(config), Hysteresis(config)
            differs = from_estimate(r["estimate"][state]) != from_truth(r["truth"][state])
            off = abs(r["estimate"][state] - r["truth"][state]) > BUTTON_WRONG_RAD
            if differs and off:
                wrong += 1
                trusted += finger not in r["unverified"] and not r["lost"]
            elif not (differs or off) and r["in_view"] and not r["lost"]:
                right += 1
                flagged += finger in r["unverified"]
        honesty[finger] = (trusted, wrong, flagged, right)
    return honesty


def finger_honesty(rows: list[dict]) -> dict[str, tuple[int, int, int, int]]:
    """Per finger: (frames its tip is more than 5 mm off and it is verified, such frames, frames
    in view within 2 mm and it is unverified, such frames)."""
    honesty = {}
    for finger in rows[0]["finger_mm"]:
        bad = [finger not in r["unverified"] for r in rows if r["finger_mm"][finger] > hard_cases.BAD_MM]
        good = [finger in r["unverified"] for r in rows
                if r["finger_mm"][finger] <= hard_cases.GOOD_MM and r["in_view"]]
        honesty[finger] = (sum(bad), len(bad), sum(good), len(good))
    return honesty


def assert_honest(honesty: dict[str, tuple[int, int, int, int]], least_wrong: int, least_right: int,
                  wrong_passed: float, right_flagged: float) -> None:
    """Per finger of `button_honesty` / `finger_honesty` (wrong passed, wrong, right flagged,
    right): enough frames of each, at most these fractions passed while wrong and flagged
    while right."""
    for finger, (passed, wrong, flagged, right) in honesty.items():
        assert wrong >= least_wrong and right >= least_right, (finger, wrong, right)
        assert passed <= wrong_passed * wrong, (finger, passed, wrong)
        assert flagged <= right_flagged * right, (finger, flagged, right)


@pytest.fixture(scope="module")
def mouse_rig():
    rig = digiteyes_env.rig("mouse", noise_sigma=2.0, seed=5)
    yield rig
    rig.close()


@pytest.fixture(scope="module")
def mouse_pool(mouse_rig) -> list[dict]:
    return pooled_rows(mouse_rig, scaled_mouse)


@pytest.fixture(scope="module")
def stereo_pool() -> list[dict]:
    rig = digiteyes_env.rig("full-stereo", noise_sigma=2.0, seed=5)
    try:
        return pooled_rows(rig, scaled_full)
    finally:
        rig.close()


@pytest.mark.slow
@pytest.mark.xdist_group("mouse_pool")  # one worker builds the shared pool once
def test_mouse_flags_frames_more_than_5mm_off_and_spares_good_ones(mouse_pool) -> None:
    flagged_bad, n_bad, flagged_good, n_good, by_case = flag_rates(mouse_pool)
    assert n_bad >= 200 and n_good >= 200, (n_bad, n_good)
    print(f"flagged: {flagged_bad:.3f} of {n_bad} bad, {flagged_good:.3f} of {n_good} good", by_case)
    assert flagged_bad >= FLAG_BAD_AT_LEAST, (flagged_bad, by_case)
    assert flagged_good <= FLAG_GOOD_AT_MOST, flagged_good


@pytest.mark.slow
@pytest.mark.xdist_group("mouse_pool")  # one worker builds the shared pool once
def test_mouse_buttons_wrong_fingers_are_held_and_right_ones_trusted(mouse_pool) -> None:
    """Per button finger on the mouse's pools (`button_honesty`): no wrong finger passes the hold
    rule, and a right one is rarely held (RESULTS.md, "Per-finger confidence")."""
    honesty = button_honesty(HandModel.mouse(), mouse_pool)
    print("mouse buttons (wrong trusted, wrong, right flagged, right):", honesty)
    # Enough wrong frames to judge the hold rule, the two buttons together: since the tips'
    # boundaries are expected where their spheres' images end, the little finger's fit is wrong
    # on 5 frames of the pools (23 before; the thumb's 48 against 49).
    assert sum(wrong for _, wrong, _, _ in honesty.values()) >= 40, honesty
    assert_honest(honesty, least_wrong=1, least_right=500, wrong_passed=0.02, right_flagged=0.02)


@pytest.mark.slow
@pytest.mark.xdist_group("stereo_pool")
def test_full_stereo_flags_frames_more_than_5mm_off_and_spares_good_ones(stereo_pool) -> None:
    """The same bar on the full hand seen by two cameras (every finger decides; an object of
    the hand's grey over the index tip, `hard_cases.occluder`, leaves its covered outline
    unasked, `VerifyConfig.covered_distal_excused`). Its lost frames are searched over all
    3-D rotations (~1 s each), so the pools take ~2 minutes."""
    flagged_bad, n_bad, flagged_good, n_good, by_case = flag_rates(stereo_pool)
    assert n_bad >= 200 and n_good >= 200, (n_bad, n_good)
    print(f"full-stereo flagged: {flagged_bad:.3f} of {n_bad} bad, {flagged_good:.3f} of {n_good} good", by_case)
    assert flagged_bad >= FLAG_BAD_AT_LEAST, (flagged_bad, by_case)
    assert flagged_good <= FLAG_GOOD_AT_MOST, (flagged_good, by_case)


@pytest.mark.slow
@pytest.mark.xdist_group("stereo_pool")
def test_full_stereo_flags_fingers_more_than_5mm_off(stereo_pool) -> None:
    """Per finger on the full-stereo pools (`finger_honesty`): a finger whose tip is more than
    5 mm off is rarely left verified (a finger fitted where the image cannot show it is not
    verified: `Verification.finger_confidence`; with the palm's support there, the little
    finger's were 26 of 656), one within 2 mm rarely flagged."""
    honesty = finger_honesty(stereo_pool)
    print("full-stereo fingers (bad verified, bad, good flagged, good):", honesty)
    assert_honest(honesty, least_wrong=200, least_right=200, wrong_passed=0.035, right_flagged=0.10)


@pytest.mark.slow
def test_full_mono_flags_frames_more_than_5mm_off_but_another_hand_size() -> None:
    """The bar on the full hand seen by one camera, the other-size hands left out of the frames
    that must be flagged: scaling the hand about the camera's centre leaves a perspective image
    unchanged, so one view cannot tell a 10% larger hand further away from the model's hand
    nearer (only calibration can, RESULTS.md); their frames still count among the good ones."""
    rig = digiteyes_env.rig("full-mono", noise_sigma=2.0, seed=5)
    try:
        rows = pooled_rows(rig, scaled_full)
    finally:
        rig.close()
    _, _, flagged_good, n_good, _ = flag_rates(rows)
    flagged_bad, n_bad, _, _, by_case = flag_rates([r for r in rows if not r["case"].startswith("other_hand")])
    assert n_bad >= 200 and n_good >= 200, (n_bad, n_good)
    print(f"full-mono flagged: {flagged_bad:.3f} of {n_bad} bad (other sizes left out), "
          f"{flagged_good:.3f} of {n_good} good", by_case)
    assert flagged_bad >= FLAG_BAD_AT_LEAST, (flagged_bad, by_case)
    assert flagged_good <= FLAG_GOOD_AT_MOST, (flagged_good, by_case)


def test_fit_alone_is_the_unverified_per_frame_path(mouse_rig) -> None:
    """`Tracker.fit` (the benchmark's baseline) tracks as `update` does on frames `update`
    neither polishes nor searches, and says nothing of the image's support: a blank frame
    leaves it unflagged where `update` flags it lost."""
    model = mouse_rig.model
    truth = ground_truth(model, 6, seed=3)
    frames = [mouse_rig.render(q) for q in truth[1:]]
    fitted = Tracker(model, mouse_rig.cameras, truth[0], mouse_rig.tracker_config)
    updated = Tracker(model, mouse_rig.cameras, truth[0], mouse_rig.tracker_config)
    for images in frames:
        q = fitted.fit(images)
        assert np.array_equal(q, updated.update(images))
        assert updated.report.confidence >= mouse_rig.tracker_config.polish_below  # nothing polished
        assert fitted.report.confidence == 0.0 and not fitted.report.lost
    blank = [np.zeros_like(image) for image in frames[-1]]
    fitted.fit(blank)
    updated.update(blank)
    assert updated.report.lost and not fitted.report.lost
    with pytest.raises(ValueError):
        fitted.fit([np.zeros((3, 3), np.uint8)])


def test_a_full_hand_out_of_view_is_flagged_until_found_again() -> None:
    """The free hand slides (mostly) out of both views and comes back at a random pose: every frame
    whose estimate is more than 5 mm off is flagged lost, whether the hand is leaving, away,
    or back in view and not yet found (while it is still partly in view the fit may follow
    it, and that is not flagged)."""
    rig = digiteyes_env.rig("full-stereo", noise_sigma=2.0, seed=5)
    try:
        case = hard_cases.out_of_view(rig, n_away=3, n_back=6, seed=3)
        assert (~case.in_view).sum() >= 5 and case.in_view[-6:].all()
        back = case.truth[-1]
        assert ((rig.model.lower <= back) & (back <= rig.model.upper)).all()
        rows = track_case(rig, case)
    finally:
        rig.close()
    bad = [max(r["tip_mm"], r["palm_mm"]) > hard_cases.BAD_MM for r in rows]
    assert sum(bad) >= 5  # at least the frames with the hand wholly away
    assert all(r["lost"] for r, b in zip(rows, bad, strict=True) if b), [
        (round(r["tip_mm"], 1), round(r["palm_mm"], 1), r["lost"]) for r in rows]


@pytest.mark.slow
def test_a_small_object_over_the_index_tip_is_flagged() -> None:
    """A disc of 8 px (the fingertip's own size) darker than the hand over the mouse's index
    tip: the fit ends the finger short of it and lifts the tip 10-24 mm while the distal link's
    sides stay supported. Judged on its own (`VerifyConfig.min_cap_samples`, the rig's), the
    uncovered part of the tip flags those frames. Measured (seeds 11-16, greys 20 and 100): 86
    of 106 frames more than 5 mm off flagged, 13 of 301 within 2 mm (the tip covered, the
    estimate right by luck); without the tip judged alone 39 of 79 and 17 of 328."""
    import dataclasses

    rig = digiteyes_env.rig("mouse", noise_sigma=2.0, seed=3)
    config = rig.tracker_config
    without = dataclasses.replace(config, verify=dataclasses.replace(config.verify, min_cap_samples=None))
    rates = {}
    try:
        cases = [hard_cases.occluder(rig, 40, seed, radius_px=8, grey=grey) for grey in (20, 100)
                 for seed in range(11, 17)]
        for name, settings in (("tip judged", config), ("without", without)):
            bad = bad_flagged = good = good_flagged = 0
            for case in cases:
                trk = Tracker(rig.model, rig.cameras, case.truth[0], settings)
                for truth, images in zip(case.truth, case.images, strict=True):
                    worst = max(hard_cases.errors(rig.model, rig.model, trk.update(images), truth))
                    if worst > hard_cases.BAD_MM:
                        bad, bad_flagged = bad + 1, bad_flagged + trk.report.lost
                    elif worst <= hard_cases.GOOD_MM:
                        good, good_flagged = good + 1, good_flagged + trk.report.lost
            rates[name] = (bad_flagged / bad, bad, good_flagged / good, good)
    finally:
        rig.close()
    print("small dark disc over the index tip (bad flagged, bad, good flagged, good):", rates)
    assert rates["tip judged"][1] >= 60 and rates["tip judged"][0] >= 0.75, rates
    assert rates["tip judged"][2] <= 0.08, rates
    assert rates["without"][0] <= 0.65, rates
