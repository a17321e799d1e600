"""Two biases of the mouse's link lines at poses where its hand came back into view and the fit
held the index tip 2.3-2.7 mm off from the truth (`hard_cases.run_recovery`, seeds 358 and 403,
20 frames away: never within 2 mm before these settings).

- A one-sided midpoint (`FeatureConfig.one_sided_links`) put half the *predicted* width inward
  from its one boundary: a shaded link's edges lie inside its silhouette, so the midpoint lay
  off the axis (358: a lifted index crossing its little finger, its middle link 1.6 px narrower
  than predicted). `FeatureConfig.one_sided_measured_width` puts it half the measured width in.
- A normal by a bent joint took the edge pair of the two links' union (403: the curled index's
  distal link, 0.7 px off by its joint). `FeatureConfig.joined_union` takes no pair where a
  predicted boundary lies inside the joined link's predicted image. It is off on the mouse: it
  mends 403 but held a calibrated 95th-percentile male hand's return (seed 14) 3.5 mm off,
  verified, for 6 frames (RESULTS.md).

Each is measured where it acts: the fit iterated from the true state on the fifth frame back in
view (σ = 0: the renderer's and the model's bias alone), with the setting on and off; and the
recovery the mouse's settings now make."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from digiteyes_env import hard_cases
from digiteyes_env.rigs import rig as make_rig
from tracker import Tracker
from tracker.features import _inside_joined

FIT_STEPS = 25
"""Measure-and-step iterations from the truth: the fit's own minimum (it moves < 0.05 mm by then)."""


def _fit_from_truth(seed: int, **features) -> float:
    """Index tip height error (mm) of the fit iterated from the true state on the fifth frame
    after the hand of `run_recovery("mouse", "out_of_view", seed)` is back in view, image noise
    0, the mouse's settings with `features` overridden."""
    rig = make_rig("mouse", noise_sigma=0.0, seed=seed + 20_000)
    try:
        config = rig.tracker_config
        config = dataclasses.replace(config, features=dataclasses.replace(config.features, **features))
        case = hard_cases.out_of_view(rig, 20, 12, seed)
        k = int(np.flatnonzero(~case.in_view)[-1]) + 1 + 5
        truth = case.truth[k]
        trk = Tracker(rig.model, rig.cameras, truth, config)
        frames = trk.check_images(case.images[k])
        q = truth.copy()
        for _ in range(FIT_STEPS):
            measured, _ = trk.measure(frames, q, search="near", remember=False)
            q = trk._clip(q - trk._gauss_newton_step(q, measured)[0])
        tip_mm, _ = hard_cases.errors(rig.model, rig.model, q, truth)
    finally:
        rig.close()
    return tip_mm


@pytest.mark.parametrize(("seed", "setting"), [(358, "one_sided_measured_width"), (403, "joined_union")])
def test_the_fit_from_the_truth_holds_the_index_tip_within_2mm(seed: int, setting: str) -> None:
    """Measured: 358 1.82 mm (2.68 with the predicted width), 403 1.34 mm (2.34 with the
    union's pairs)."""
    with_it, without = _fit_from_truth(seed, **{setting: True}), _fit_from_truth(seed, **{setting: False})
    print(f"seed {seed}: the fit from the truth {with_it:.2f} mm, without {setting} {without:.2f} mm")
    assert with_it <= hard_cases.GOOD_MM < without


def test_that_hand_back_in_view_is_within_2mm_within_5_frames() -> None:
    """Seed 358 with the mouse's settings (measured: 1 frame; never before)."""
    row = hard_cases.run_recovery("mouse", "out_of_view", 358, frames_away=20)
    assert row["within_5"], row


def test_a_bent_joints_inner_side_is_the_joined_links() -> None:
    """Two links of 4 px half width joined at (20, 0), the second bent 90° (to +v): the normals
    by the joint, the first link's last and the second's first, have their inner boundary inside
    the other's image, the rest none; straight on, with equal widths, no boundary is."""
    half_width = np.array([4.0, 4.0])
    fractions = np.linspace(0.18, 0.82, 8)
    for bend, first_inside, second_inside in ((np.pi / 2, fractions > 0.8, fractions < 0.2),
                                              (0.0, np.zeros(8, bool), np.zeros(8, bool))):
        start = np.array([[0.0, 0.0], [20.0, 0.0]])
        end = np.array([[20.0, 0.0], [20.0 + 20.0 * np.cos(bend), 20.0 * np.sin(bend)]])
        axis = end - start
        direction = axis / np.linalg.norm(axis, axis=1)[:, None]
        normal = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
        centres = start[:, None, :] + fractions[None, :, None] * axis[:, None, :]
        inside = _inside_joined(centres, normal, start, end, half_width, np.array([[0, 1]]))
        inside = np.zeros((2, 8), bool) if inside is None else inside  # None: no boundary inside
        assert (inside[0] == first_inside).all() and (inside[1] == second_inside).all(), (bend, inside)
