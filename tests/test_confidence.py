"""The tracker's confidence against the truth on hard cases (mouse rig, image noise 2):
frames whose estimate is more than 5 mm off are flagged lost, frames within 2 mm are not."""

from __future__ import annotations

import numpy as np
import pytest

import digiteyes_env
from digiteyes_env import hard_cases
from digiteyes_env.accuracy import ground_truth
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
        rows.append({"case": case.name, "tip_mm": tip, "palm_mm": palm, "lost": rep.lost,
                     "confidence": rep.confidence})
    return rows


@pytest.fixture(scope="module")
def mouse_rig():
    rig = digiteyes_env.rig("mouse", noise_sigma=2.0, seed=5)
    yield rig
    rig.close()


@pytest.mark.slow
def test_lost_flags_frames_more_than_5mm_off_and_spares_good_ones(mouse_rig) -> None:
    rows = []
    for seed in POOL_SEEDS:
        for case in hard_cases.confidence_cases(mouse_rig, seed=seed, other_model=scaled_mouse, frames=40):
            rows += track_case(mouse_rig, case)
    worst = np.array([max(r["tip_mm"], r["palm_mm"]) for r in rows])
    lost = np.array([r["lost"] for r in rows])
    bad, good = worst > hard_cases.BAD_MM, worst <= hard_cases.GOOD_MM
    by_case = {name: (int(lost[bad & (np.array([r["case"] for r in rows]) == name)].sum()),
                      int((bad & (np.array([r["case"] for r in rows]) == name)).sum()))
               for name in dict.fromkeys(r["case"] for r in rows)}
    assert bad.sum() >= 200 and good.sum() >= 200, (bad.sum(), good.sum())
    print(f"flagged: {lost[bad].mean():.3f} of {bad.sum()} bad, {lost[good].mean():.3f} of {good.sum()} good", by_case)
    assert lost[bad].mean() >= FLAG_BAD_AT_LEAST, (lost[bad].mean(), by_case)
    assert lost[good].mean() <= FLAG_GOOD_AT_MOST, lost[good].mean()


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
