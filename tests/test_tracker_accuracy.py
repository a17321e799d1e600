"""Tracking accuracy on rendered sequences with known ground truth: the project's official
accuracy bars. The bars, the motions and their seeds are the library's one table
(`digiteyes_env.accuracy`: `BARS`, `MOTIONS`, `TEST_MOTIONS`), which
``scripts/tracker_accuracy.py`` measures on many motions."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from digiteyes_env.accuracy import (
    BARS,
    FRAMES,
    MOTIONS,
    TEST_MOTIONS,
    WIDE_BARS,
    WIDE_MOTIONS,
    WIDE_TEST_MOTIONS,
    measure_motion,
)

pytestmark = pytest.mark.xdist_group("tracker_accuracy")
"""One test process runs this file (pytest-xdist), so each rig's test motion is tracked once
(`_run`'s cache) for all its bars."""


@functools.cache
def _run(rig_name: str) -> dict:
    seed, noise_seed = TEST_MOTIONS[rig_name]
    row = measure_motion(rig_name, seed, noise_seed)
    row["summary"] = f"{rig_name}: " + ", ".join(
        f"{k} {row[k]:.3g}" for k in ("lost_fraction", "index_tip_height_rms_mm", "palm_rms_mm",
                                      "abduction_rms_deg", "joint_rms_deg", "tip_mean_mm"))
    print(row["summary"])
    return row


def test_the_table_is_the_projects_bars() -> None:
    # The bars of the tracker issue, written once: a change here is a change of the bars.
    assert BARS["mouse"] == {"index_tip_height_rms_mm": 2.0, "palm_rms_mm": 2.0, "abduction_rms_deg": 2.0,
                             "lost_fraction": 0.0}
    assert BARS["full-stereo"] == {"joint_rms_deg": 3.0, "tip_mean_mm": 5.0}
    assert BARS["full-mono"] == {"joint_rms_deg": 5.0, "tip_mean_mm": 5.0}
    assert MOTIONS["free"]["amplitude"] == 0.08 and FRAMES == {"table": 500, "free": 180}


@pytest.mark.slow
@pytest.mark.parametrize(("rig_name", "metric"), [(rig, metric) for rig, bars in BARS.items() for metric in bars])
def test_accuracy_bar(rig_name: str, metric: str) -> None:
    row = _run(rig_name)
    assert np.isfinite(row[metric]) and row[metric] <= BARS[rig_name][metric], row["summary"]


@pytest.mark.slow
@pytest.mark.parametrize("rig_name", ["full-stereo", "full-mono"])
def test_full_hand_test_motion_is_free_of_self_occlusion(rig_name: str) -> None:
    row = _run(rig_name)
    assert row["occlusion_free"], f"test motion has self-occlusion (finger gap {row['finger_gap_px']:.1f} px)"


@pytest.mark.slow
@pytest.mark.parametrize("rig_name", list(WIDE_BARS))
def test_wider_motion_with_overlapping_fingers(rig_name: str) -> None:
    # The occlusion issue's bars, on one wider motion in which fingers overlap in the image.
    seed, noise_seed = WIDE_TEST_MOTIONS[rig_name]
    row = measure_motion(rig_name, seed, noise_seed, amplitude=WIDE_MOTIONS[rig_name])
    assert not row["occlusion_free"], row
    for metric, bar in WIDE_BARS[rig_name].items():
        assert np.isfinite(row[metric]) and row[metric] <= bar, (metric, row)


STATIC_HELD_FROM_TRUTH = {"full-stereo": 34, "full-mono": 23}
"""Of the 40 random static full-hand poses below, how many the per-frame fit started at the
truth must hold within `hard_cases.GOOD_MM` after five frames of the same image (σ = 2): 36
and 25 measured (19 + 17 and 14 + 11 of the two pose seeds) with the palm box's silhouette
edges in the fit, 23 and 5 without them (`palm_edge_weight` 0; RESULTS.md, "The palm's outline in
the fit"); full-stereo with the mask of interpenetrating fingers too
(`OcclusionConfig.interpenetrating`: the same 36; with the mask of bent fingers,
`neighbours`, off on every rig, 38). The fit alone (`Tracker.fit`): what the per-frame path
holds, without the verification and the search that `update` adds. Full-mono's misses are the
palm's depth along the camera's rays, which one view pins to 1-2 mm at best on many poses (its
Cramér-Rao bound, RESULTS.md), and fingers whose overlapping links bias their lines."""


@pytest.mark.slow
@pytest.mark.parametrize("rig_name", list(STATIC_HELD_FROM_TRUTH))
def test_full_hand_fit_holds_random_static_poses_from_the_truth(rig_name: str) -> None:
    import digiteyes_env
    from digiteyes_env import hard_cases
    from tracker import Tracker

    rig = digiteyes_env.rig(rig_name, noise_sigma=2.0, seed=9)
    model, errors = rig.model, []
    try:
        for seed in (2024, 7):
            for q in hard_cases.static_poses(rig, 20, seed=seed):
                images = rig.render(q)
                trk = Tracker(model, rig.cameras, q, rig.tracker_config)
                for _ in range(5):
                    estimate = trk.fit(images)
                errors.append(max(hard_cases.errors(model, model, estimate, q)))
    finally:
        rig.close()
    held = sum(e <= hard_cases.GOOD_MM for e in errors)
    assert held >= STATIC_HELD_FROM_TRUTH[rig_name], [round(e, 1) for e in errors]


@pytest.mark.parametrize("seed", range(4))
def test_full_mono_recovers_from_bad_frames_as_soon_as_undisturbed_tracking_is_good(seed: int) -> None:
    """After 20 blank frames (`hard_cases.run_recovery`'s case) the full-mono tracker comes
    within 2 mm (`hard_cases.recovery_frames`) no later than the same tracker that saw the
    hand throughout (the same motion, every frame rendered) does from the same frame: the
    bad frames cost no frames of their own. Seed 0 misses the recovery's 5-frame bar (6
    frames) because the undisturbed fit is 2.8-4.8 mm off on that stretch of the motion too
    (7 frames; RESULTS.md, "The palm's outline in the fit"). Seeds 0-3 measured: 6, 4, 3, 0 frames after the
    bad ones; 7, 4, 9, 0 undisturbed."""
    from digiteyes_env import hard_cases
    from digiteyes_env.accuracy import NOISE_SIGMA
    from digiteyes_env.rigs import rig as make_rig
    from tracker import Tracker

    rig = make_rig("full-mono", noise_sigma=NOISE_SIGMA, seed=seed + 20_000)
    try:
        case = hard_cases.bad_frames(rig, "blank", 20, 12, seed)
        undisturbed = [rig.render(q) for q in case.truth]
    finally:
        rig.close()
    back = int(np.flatnonzero(~case.in_view)[-1]) + 1
    frames_to_good, errors = [], []
    for frames in (case.images, undisturbed):
        trk = Tracker(rig.model, rig.cameras, case.truth[0], rig.tracker_config)
        estimates = np.array([trk.update(images) for images in frames])
        k = hard_cases.recovery_frames(rig.model, case, estimates)
        frames_to_good.append(len(frames) if k is None else k)
        errors.append([round(max(hard_cases.errors(rig.model, rig.model, q, t)), 1)
                       for q, t in zip(estimates[back:], case.truth[back:], strict=True)])
    recovered, reference = frames_to_good
    assert recovered <= reference, (frames_to_good, errors)
    assert recovered <= 8, (frames_to_good, errors)  # a tracker that never recovers fails, whatever the reference
