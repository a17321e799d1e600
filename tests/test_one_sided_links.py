"""One-sided link normals (`FeatureConfig.one_sided_links`, the mouse rig): where the index
crosses the little finger, a link with one boundary hidden, or lying against the finger it
crosses, is measured from its other boundary. On the accuracy motions whose frames were
flagged lost there (motion seeds 7 and 12, `digiteyes_env.accuracy`), measured at the true
state, the index's links get lines on many more of the overlapping frames, and those lines
lie on the true axis; tracking those motions then flags no frame lost."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from digiteyes_env.accuracy import FRAMES, MOTIONS, NOISE_SIGMA, measure_motion
from digiteyes_env.motion import finger_separation, smooth_sequence
from digiteyes_env.rigs import rig as make_rig
from tracker import Tracker

INDEX_LINKS = (0, 1, 2)
"""The mouse model's index links (proximal, middle, distal)."""


def _index_lines(seed: int, one_sided: bool) -> tuple[int, np.ndarray]:
    """At the true state of every 3rd overlapping frame of motion `seed`: how many index
    links got a line, and each such line's largest distance (pixels) from the true axis's
    end points (the link's projected joint centres)."""
    rig = make_rig("mouse", noise_sigma=NOISE_SIGMA, seed=seed + 10_000)  # the accuracy motion's images
    try:
        model, config = rig.model, rig.tracker_config
        config = dataclasses.replace(config, features=dataclasses.replace(config.features, one_sided_links=one_sided))
        truth = smooth_sequence(model, FRAMES[model.palm], seed=seed, **MOTIONS[model.palm])
        overlapping = [q for q in truth if finger_separation(model, rig.cameras, q) < 0][::3]
        tracker = Tracker(model, rig.cameras, truth[0], config)
        count, errors = 0, []
        for q in overlapping:
            measured, _ = tracker.measure(rig.render(q), q, search="near", remember=False)
            segments = model.link_segments(model.forward(q))
            for cam, m in zip(rig.cameras, measured, strict=True):
                for link, normal, rho in zip(m.link_index, m.normal, m.rho, strict=True):
                    if link in INDEX_LINKS:
                        ends = cam.project(segments[link])
                        count += 1
                        errors.append(float(np.max(np.abs(ends @ normal - rho))))
    finally:
        rig.close()
    return count, np.array(errors)


@pytest.mark.parametrize("seed", [7, 12])
def test_index_links_are_measured_from_one_side_on_the_true_axis(seed: int) -> None:
    before, _ = _index_lines(seed, one_sided=False)
    after, errors = _index_lines(seed, one_sided=True)
    print(f"seed {seed}: index lines {before} -> {after}; distance from the true axis median "
          f"{np.median(errors):.2f} px, 95th percentile {np.percentile(errors, 95):.2f} px")
    assert after >= 1.2 * before
    assert np.percentile(errors, 95) <= 1.5


@pytest.mark.parametrize("seed", [7, 12])
def test_the_crossing_motions_track_without_a_frame_lost(seed: int) -> None:
    row = measure_motion("mouse", seed)
    assert row["lost_fraction"] == 0.0  # measured: 2 and 1 frames of 500 without the setting
    assert row["meets_bars"]
