"""The hard cases' own promises: a hand sent out of view leaves every image."""

from __future__ import annotations

import numpy as np
import pytest

import digiteyes_env
from digiteyes_env import hard_cases


@pytest.mark.parametrize("name", ["mouse", "full-stereo", "full-mono"])
def test_out_of_view_leaves_no_part_of_the_hand_in_any_image(name: str) -> None:
    rig = digiteyes_env.rig(name, noise_sigma=0.0)
    try:
        model = rig.model
        far = model.start_state()
        along = [0, 1] if model.palm == "table" else [model.state_index("palm_x"), model.state_index("palm_z")]
        far[along] += 50.0  # the scene without the hand
        empty = rig.renderer.render_unclipped(far)
        for seed in range(6):
            case = hard_cases.out_of_view(rig, n_away=2, n_back=2, seed=seed)
            gone = case.truth[6]  # after the 5-frame slide: wholly away
            changed = [int(np.count_nonzero(np.abs(a.astype(int) - b.astype(int)) > 8))
                       for a, b in zip(rig.renderer.render_unclipped(gone), empty, strict=True)]
            assert max(changed) == 0, (seed, changed)
            assert not case.in_view[6] and case.in_view[-1]
    finally:
        rig.close()
