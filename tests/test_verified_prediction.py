"""A per-frame fit verified lost gives way to the verified prediction it started from
(`TrackerConfig.keep_verified_prediction`, the mouse rig's). On accuracy motion seed 17
(`digiteyes_env.accuracy`) at frame 390 the index crosses its little finger and its tip is not
measured: its distal flexion rests on one short line tilted half a pixel, and the step from a
prediction the image verifies at 1.0 (its fingertip 1.25 mm off) carries the fingertip's
outline 1.5-2 px off, verified 0.56: the only frame of the motion flagged lost, while the true
state verifies at 1.0. Held at the prediction, no frame is flagged and the index stays within
the accuracy bars."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from digiteyes_env.accuracy import BARS, FRAMES, MOTIONS, NOISE_SIGMA, accuracy, track
from digiteyes_env.motion import smooth_sequence
from digiteyes_env.rigs import rig as make_rig

SEED, FRAME = 17, 390
"""The accuracy motion and its frame that the fit alone flags lost."""


def _track(keep: bool) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """The motion's first FRAME + 1 frames tracked from the true start: the lost flags, the
    index tip's 3-D error per frame (mm), and the accuracy of the whole stretch."""
    rig = make_rig("mouse", noise_sigma=NOISE_SIGMA, seed=SEED + 10_000)  # the accuracy motion's images
    try:
        model = rig.model
        truth = smooth_sequence(model, FRAMES[model.palm], seed=SEED, **MOTIONS[model.palm])[:FRAME + 1]
        images = [rig.render(q) for q in truth]
        config = replace(rig.tracker_config, keep_verified_prediction=keep)
        estimate, lost, _, _ = track(model, rig.cameras, truth[0], images, config)
    finally:
        rig.close()
    index = model.chain_names.index("index")
    tips = [np.array([model.tips(model.forward(q))[index] for q in states]) for states in (estimate, truth)]
    return lost, 1000 * np.linalg.norm(tips[0] - tips[1], axis=1), accuracy(model, truth, estimate)


def test_a_lost_fit_gives_way_to_its_verified_prediction() -> None:
    lost_before, tip_before, _ = _track(keep=False)
    lost_after, tip_after, acc = _track(keep=True)
    print(f"frame {FRAME}: lost {lost_before[FRAME]} -> {lost_after[FRAME]}, index tip {tip_before[FRAME]:.2f} -> "
          f"{tip_after[FRAME]:.2f} mm; frames lost {lost_before.sum()} -> {lost_after.sum()}")
    assert lost_before[FRAME]  # the case: the fit alone flags it
    assert not lost_after.any()
    assert tip_after[FRAME] <= 1.5
    assert acc["index_tip_height_rms_mm"] <= BARS["mouse"]["index_tip_height_rms_mm"]
