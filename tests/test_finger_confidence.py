"""Per-finger confidence and the 3D mouse's buttons (`digiteyes_env.interface`, the hold rule):
a button finger whose estimate is wrong is flagged unverified, so the mapping neither presses
nor releases its button from it, while right fingers stay verified; and a finger the image
does not show is not verified by it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from digiteyes_env import hard_cases
from digiteyes_env.accuracy import NOISE_SIGMA
from digiteyes_env.interface import ScalingConfig, ScalingMapping
from digiteyes_env.rigs import rig as make_rig
from tracker import HandModel, Tracker
from tracker.verify import Verification

WRONG_RAD = 0.1
"""A button finger's estimate is wrong when its abduction is more than this off the truth (the
buttons' hysteresis is 0.15 rad wide); right within it."""

BUTTON_FINGERS = ("thumb", "little")


def test_a_finger_the_image_does_not_show_is_not_verified() -> None:
    """A finger too hidden to be judged has confidence 0, not its palm's: a wrong finger fitted
    behind the palm or another finger is not vouched for by the hand it belongs to."""
    names = ("index", "little", "thumb")
    evidence = Verification(confidence=1.0, support=1.0, palm_support=1.0,
                            finger_support=dict.fromkeys(names, 1.0),
                            finger_judged={"index": True, "little": False, "thumb": True}, samples=100,
                            reading_support={"index": 1.0, "little": 1.0, "thumb": 0.8})
    assert evidence.finger_confidence() == {"index": 1.0, "little": 0.0, "thumb": 0.8}


@pytest.mark.parametrize("refind", [False, True], ids=["fit alone", "fingers searched again"])
def test_after_a_recovery_no_wrong_button_finger_moves_a_button(refind: bool) -> None:
    """The hand leaves the view or bad frames replace it, then comes back (`hard_cases.run_recovery`'s
    cases, seeds 6 and 22): the fit alone found the palm and index again but left the little
    finger (seed 22, after the hand was out of view) more than 0.3 rad off, and before one-sided
    link normals (`FeatureConfig.one_sided_links`) the thumb too (seed 6, after bad frames; of
    recovery seeds 0-29, only seeds 6, 12 and 22 left a button finger so). That
    finger is flagged on every frame it is wrong, so its button holds; the mapping changes no
    button while its finger is wrong; right fingers on verified frames stay verified.
    With the rig's search for such fingers (`TrackerConfig.refind_fingers`) they are found again:
    few frames are left wrong (2 measured, against 13 without), and the same holds for those.
    Since a refined frame is measured again until its step settles (`TrackerConfig.refine_settled`),
    the fit alone finds the little finger again too (1 frame left wrong, either way), and so it
    does since the refinements stop on the step as taken within the limits (2 frames wrong,
    `TrackerConfig.stop_on_step_taken`), so the fit alone runs with the refinement and the stop
    rule before them (2 passes at most, `refine_motion`; the step proposed), and with the link
    detectors before session 24's `FeatureConfig.one_sided_measured_width` and `joined_union`
    (with them it leaves 5 frames wrong): its wrong little finger is the case the flags and the
    hold rule must keep out."""
    wrong = wrong_trusted = wrong_changes = right = right_flagged = 0
    for seed in (6, 22):
        for kind in hard_cases.RECOVERY_KINDS:
            rig = make_rig("mouse", noise_sigma=NOISE_SIGMA, seed=seed + 20_000)
            try:
                case = (hard_cases.out_of_view(rig, 20, 12, seed) if kind == "out_of_view"
                        else hard_cases.bad_frames(rig, kind, 20, 12, seed))
            finally:
                rig.close()
            model = rig.model
            states = [model.state_index(f"{f}_abd") for f in BUTTON_FINGERS]
            base = rig.tracker_config
            config = base if refind else replace(
                base, refind_fingers=(), max_refinements=2, refine_settled=base.refine_motion, stop_on_step_taken=False,
                features=replace(base.features, one_sided_measured_width=False, joined_union=False))
            trk = Tracker(model, rig.cameras, case.truth[0], config)
            mapping = ScalingMapping(model)
            last = None
            for frame, (truth, images) in enumerate(zip(case.truth, case.images, strict=True)):
                q = trk.update(images)
                rep = trk.report
                _, buttons = mapping(q, frame / 10, rep.lost, rep.unverified_fingers)
                for b, (finger, state) in enumerate(zip(BUTTON_FINGERS, states, strict=True)):
                    off = abs(q[state] - truth[state]) > WRONG_RAD
                    trusted = not rep.lost and finger not in rep.unverified_fingers
                    if off:
                        wrong += bool(case.in_view[frame])
                        wrong_trusted += bool(case.in_view[frame]) and trusted
                        wrong_changes += last is not None and buttons[b] != last[b]
                    elif case.in_view[frame] and not rep.lost:
                        right += 1
                        right_flagged += finger in rep.unverified_fingers
                last = buttons
    if refind:
        assert wrong <= 10, wrong
    else:
        # The little finger's 12 clean frames (13 measured: one more frame > 0.1 rad; 49 with the
        # thumb's 3 x 12 before one-sided link normals).
        assert wrong >= 12, wrong
    assert wrong_trusted == 0 and wrong_changes == 0, (wrong_trusted, wrong_changes)
    assert right >= 150 and right_flagged <= 0.02 * right, (right_flagged, right)


@pytest.mark.slow
def test_pointing_random_actions_no_wrong_finger_moves_a_button() -> None:
    """End to end: DigitEyes/Pointing-v0 at camera_hz=30 under random actions (env seeds 10-13, up
    to 30 s each). No button the interface shows changes, under the hold rule, to a state the true
    hand's button does not have while its finger's estimate is more than `WRONG_RAD` off the truth
    at capture; the same readings through the mapping without the hold rule do (the per-finger
    flags and the hold rule are what keep them out)."""
    import gymnasium as gym

    model = HandModel.mouse()
    states = [model.state_index(f"{f}_abd") for f in BUTTON_FINGERS]
    wrong_shown, readings = 0, []
    for seed in (10, 11, 12, 13):
        env = gym.make("DigitEyes/Pointing-v0", camera_hz=30)
        try:
            _, info = env.reset(seed=seed)
            env.action_space.seed(seed)
            truth_at = {round(info["t"], 6): info["hand_true"].copy()}
            true_map, shown, capture = ScalingMapping(model), info["buttons"].copy(), None
            for _ in range(1800):
                _, _, terminated, truncated, info = env.step(env.action_space.sample())
                truth_at[round(info["t"], 6)] = info["hand_true"].copy()
                if info["capture_time"] != capture:  # a fresh reading acted this step
                    capture = info["capture_time"]
                    truth = truth_at[round(capture, 6)]
                    _, true_buttons = true_map(truth, info["available_time"])
                    off = np.abs(info["hand_est"][states] - truth[states]) > WRONG_RAD
                    wrong_shown += int((off & (info["buttons"] != shown) & (info["buttons"] != true_buttons)).sum())
                    shown = info["buttons"].copy()
                    diag = info["tracker"]
                    readings.append((seed, info["hand_est"], truth, info["available_time"], true_buttons, off,
                                     bool(diag.get("lost", False)), diag.get("unverified_fingers", ())))
                if terminated or truncated:
                    break
        finally:
            env.close()
    unheld, last_seed, last = 0, None, None
    for seed, estimate, _, t, true_buttons, off, _, _ in readings:
        if seed != last_seed:
            raw, last_seed, last = ScalingMapping(model, ScalingConfig(hold_when_lost=False)), seed, None
        _, buttons = raw(estimate, t)
        unheld += 0 if last is None else int((off & (buttons != last) & (buttons != true_buttons)).sum())
        last = buttons
    print(f"{len(readings)} readings: wrong-finger button changes shown {wrong_shown}, without the hold rule {unheld}")
    assert len(readings) >= 1500
    assert wrong_shown == 0
    # (8 measured; 20 before a refined frame was measured until its step settled, which leaves
    # fewer button fingers wrong to hold)
    assert unheld >= 5
