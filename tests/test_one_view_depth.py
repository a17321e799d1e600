"""Full-mono's one camera looks nearly straight down (elevation 80 degrees), so the index
tip's height is nearly the camera's depth: one frame's features place the palm to a fraction
of a millimetre but leave the tip's height millimetres uncertain. After bad frames, while the
hand moved unseen, the re-acquired index flexion is held near its stale value (eq. 1's
stabiliser) and the image cannot correct it (RESULTS.md, "Full-mono's recovery after bad
frames"); nor can a search of its states, which the outline supports as well off
as at the truth."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

import digiteyes_env
from digiteyes_env import hard_cases
from digiteyes_env.accuracy import NOISE_SIGMA
from tracker import Tracker

STALE_SEED = 7
"""The recovery seed (`hard_cases.run_recovery("full-mono", "blank", 7)`) whose index tip is
held 2-4 mm off after the 20 blank frames while the undisturbed tracker holds it within 1.2 mm."""


def _case(seed: int, n_after: int = 12) -> tuple[digiteyes_env.Rig, hard_cases.Case]:
    rig = digiteyes_env.rig("full-mono", noise_sigma=NOISE_SIGMA, seed=seed + 20_000)
    return rig, hard_cases.bad_frames(rig, "blank", 20, n_after, seed)


def _bounds(trk: Tracker, images: list[np.ndarray], q: np.ndarray) -> tuple[float, float]:
    """The Cramer-Rao bounds (mm, one standard deviation) on the index tip's height and the
    palm's position given one frame's features measured at the state q: the Gauss-Newton
    information J'J / sigma^2 of its residuals, sigma their RMS at q (noise and model bias
    together, so a generous noise), without eq. 1's stabiliser (the one-frame evidence)."""
    model = trk.model
    measured, _ = trk.measure(trk.check_images(images), q, search="near", remember=False)
    residual, jacobian = trk.residuals(q, measured)
    quat = q[:4]
    jacobian[:, :4] -= np.outer(jacobian[:, :4] @ quat, quat)  # the quaternion's tangent steps, as the fit takes
    sigma2 = float(residual @ residual) / (len(residual) - model.n_states)
    covariance = np.linalg.inv(jacobian.T @ jacobian / sigma2 + 1e-9 * np.eye(model.n_states))
    gradient = np.zeros(model.n_states)
    for s in range(model.n_states):
        dq = np.zeros(model.n_states)
        dq[s] = 1e-5
        gradient[s] = (model.fingertips(q + dq)["index"][1] - model.fingertips(q - dq)["index"][1]) / 2e-5
    # The tip's gradient in the same tangent steps: along the quaternion's radial direction, which
    # no residual sees (its variance the regulariser's 1e9), the unnormalised quaternion scales
    # the hand, and that leak alone made the bound ~900 m.
    gradient[:4] -= (gradient[:4] @ quat) * quat
    tip = float(np.sqrt(gradient @ covariance @ gradient))
    return 1000 * tip, 1000 * float(np.sqrt(np.trace(covariance[4:7, 4:7])))


def test_one_view_places_the_palm_but_not_the_index_tip_height() -> None:
    """At the true states of the stale seed's clean frames, one frame's features bound the palm
    within 1 mm but the index tip's height only to more than the recovery's 2 mm bar (measured:
    tip 2.1-4.0 mm, palm 0.27-0.51 mm on frames 23-34; seeds 4 and 15: tip 3.8-5.3 and 5.7-7.8,
    palm 0.5-0.9 and 0.35-0.45)."""
    rig, case = _case(STALE_SEED)
    try:
        trk = Tracker(rig.model, rig.cameras, case.truth[0], rig.tracker_config)
        back = int(np.flatnonzero(~case.in_view)[-1]) + 1
        bounds = [_bounds(trk, case.images[k], case.truth[k]) for k in range(back, len(case.images))]
    finally:
        rig.close()
    assert all(tip > hard_cases.GOOD_MM for tip, _ in bounds), bounds
    assert all(palm < 1.0 for _, palm in bounds), bounds


def test_a_search_of_the_unobserved_states_finds_wrong_tips_the_outline_supports() -> None:
    """Why full-mono does not search its unobserved states (`TrackerConfig.search_unobserved`,
    every finger decisive there): from the truth, with every frame searched, the third frame
    keeps an index tip more than 2 mm off that the verification supports at least as well as
    the true state (measured: 3.5 mm off at confidence 1.0 against the truth's 0.971; without
    the search 1.1 mm off; recovery seed 0's frames: 9.2 mm off at the truth's 0.947)."""
    rig, case = _case(STALE_SEED, n_after=0)
    try:
        config = replace(rig.tracker_config, search_unobserved=True, polish_below=1.0)
        trk = Tracker(rig.model, rig.cameras, case.truth[0], config)
        for k in range(3):
            estimate = trk.update(case.images[k])
        at_truth = trk.verifier.verify(trk.check_images(case.images[2]), case.truth[2]).confidence
    finally:
        rig.close()
    tip = hard_cases.errors(rig.model, rig.model, estimate, case.truth[2])[0]
    assert tip > hard_cases.GOOD_MM, tip
    assert trk.report.confidence >= at_truth, (trk.report.confidence, at_truth)


def _fit_minimum(rig: digiteyes_env.Rig, q: np.ndarray, images: list[np.ndarray], passes: int = 30
                 ) -> tuple[float, float]:
    """The per-frame fit's own minimum on one image: `passes` detection passes from the true state q
    on that image alone (no velocity prediction), as (index tip height error, signed; palm error), mm."""
    trk = Tracker(rig.model, rig.cameras, q, replace(rig.tracker_config, velocity_prediction=0.0))
    for _ in range(passes):
        estimate = trk.fit(images)
    tip = rig.model.fingertips(estimate)["index"][1] - rig.model.fingertips(q)["index"][1]
    return 1000 * float(tip), 1000 * float(np.linalg.norm(estimate[4:7] - q[4:7]))


def test_the_one_view_error_is_a_bias_fresh_noise_does_not_average_out() -> None:
    """Whether information carried across frames (a recursive prior in place of eq. 1's
    stabiliser) could bring full-mono within 2 mm: only if the per-frame error were the sensor
    noise's. It is not. At the true states of recovery seeds 7 (index tip) and 4 (palm), the
    fit's own minimum on one image of the true pose, rendered again with fresh noise, lands on
    the same wrong state each time: more than 2 mm off, scattered by a fraction of a millimetre;
    the tip's scatter a fraction of its Cramer-Rao bound above (whose noise, the residual RMS at
    the truth, is the features' bias: 0.21-0.39 px on noise-free images against 0.22-0.38 px on
    noisy ones). Measured, 8 draws, frames 23-34: seed 7 tip means -3.9 to +13.1 mm, spreads
    0.05-1.3 mm (bound 2.1-4.0); seed 4 palm means 0.8-3.5 mm, spreads 0.02-0.8 mm (bound
    0.5-0.9). Seed 7's largest errors come from one link's width change
    (`TrackerConfig.width_weight`): on frame 25 the index proximal link's measured +1.2 px (a
    whole-pixel step in the point-sampled widths along it) against -0.4 px predicted pulls the
    minimum's tip 8.4 mm; seed 4's palm is the box's short edges (RESULTS.md)."""
    for seed, frames, reading in ((STALE_SEED, (25, 28), 0), (4, (30, 32), 1)):
        rig, case = _case(seed, n_after=10)
        try:
            trk = Tracker(rig.model, rig.cameras, case.truth[0], rig.tracker_config)
            for k in frames:
                q = case.truth[k]
                errors = np.array([_fit_minimum(rig, q, rig.render(q))[reading] for _ in range(4)])
                bound = _bounds(trk, case.images[k], q)[reading]
                assert abs(errors.mean()) > hard_cases.GOOD_MM, (seed, k, errors)
                assert errors.std() < 0.5, (seed, k, errors)
                assert reading == 1 or errors.std() < 0.25 * bound, (seed, k, errors, bound)
        finally:
            rig.close()
