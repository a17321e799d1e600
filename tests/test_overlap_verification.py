"""The mouse's verification while its fingers overlap in the image (`tracker.verify`): on the
accuracy motions whose frames were flagged lost while the little finger crosses the index
(motion seeds 7 and 12, `digiteyes_env.accuracy`), the true state verifies on every
overlapping frame, and the index bent wrongly there is flagged. So a frame flagged on those
motions is the fit's error, not outline the verification asks for and the image cannot show
(RESULTS.md, "The mouse's 24 motions")."""

from __future__ import annotations

import numpy as np
import pytest

from digiteyes_env.accuracy import FRAMES, MOTIONS, NOISE_SIGMA
from digiteyes_env.motion import finger_separation, smooth_sequence
from digiteyes_env.rigs import rig as make_rig
from tracker import Verifier

WRONG = {"index_pip": 0.15, "index_mcp": 0.1}
"""Index flexions put off (rad) from the truth: 2-4 mm of fingertip height on these frames."""


@pytest.mark.parametrize("seed", [7, 12])
def test_the_true_state_verifies_and_a_wrong_index_is_flagged_while_fingers_overlap(seed: int) -> None:
    rig = make_rig("mouse", noise_sigma=NOISE_SIGMA, seed=seed + 10_000)  # the accuracy motion's images
    try:
        model, config = rig.model, rig.tracker_config.verify
        truth = smooth_sequence(model, FRAMES[model.palm], seed=seed, **MOTIONS[model.palm])
        overlapping = [q for q in truth if finger_separation(model, rig.cameras, q) < 0]
        verifier = Verifier(model, rig.cameras, config)
        true_confidence, flagged = [], {name: [] for name in WRONG}
        for q in overlapping:
            images = [np.ascontiguousarray(image) for image in rig.render(q)]
            true_confidence.append(verifier.verify(images, q).confidence)
            for name, offset in WRONG.items():
                wrong = q.copy()
                wrong[model.state_index(name)] += offset
                flagged[name].append(verifier.verify(images, model.clip(wrong)).confidence < config.lost_below)
    finally:
        rig.close()
    assert len(overlapping) >= 150  # (159 and 305 frames)
    # Measured: the truth's smallest confidence 0.857 (seed 7) and 0.875 (seed 12).
    assert min(true_confidence) >= config.lost_below
    for name, flags in flagged.items():  # measured: every frame flagged, both seeds
        assert np.mean(flags) >= 0.95, name
