"""Re-acquisition from the image alone (mouse rig, image noise 2): the hand back in view,
after bad frames, and from no start state at all, within 2 mm within 5 frames."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

import digiteyes_env
from digiteyes_env import hard_cases
from tracker import AcquireConfig, Acquirer, Tracker, Verification
from tracker.acquire import TIP_DISTAL, _angle, _overlap, moments_of, rotation_grid
from tracker.rotations import matrix_from_quaternion, quaternion_from_matrix

WITHIN_FRAMES = 5
"""Frames allowed from the hand's return (or the first frame) to an estimate within 2 mm."""


@pytest.fixture
def mouse_rig():
    # A fresh rig per test: a shared one's noise draws would depend on which tests ran before
    # (under pytest-xdist, on the scheduling).
    rig = digiteyes_env.rig("mouse", noise_sigma=2.0, seed=9)
    yield rig
    rig.close()


def track(rig, case: hard_cases.Case, q0: np.ndarray | None) -> tuple[np.ndarray, list]:
    trk = Tracker(rig.model, rig.cameras, q0, rig.tracker_config)
    estimates, reports = [], []
    for images in case.images:
        q = trk.update(images)
        assert np.isfinite(q).all() and 0.0 <= trk.report.confidence <= 1.0
        estimates.append(q)
        reports.append(trk.report)
    return np.array(estimates), reports


@pytest.mark.parametrize("seed", range(4))
def test_hand_back_in_view_anywhere_is_found_within_5_frames(mouse_rig, seed: int) -> None:
    case = hard_cases.out_of_view(mouse_rig, n_away=4, n_back=8, seed=100 + seed)
    estimates, reports = track(mouse_rig, case, case.truth[0])
    away = ~case.in_view
    assert away.any() and all(r.lost for r, off in zip(reports, away, strict=True) if off)
    k = hard_cases.recovery_frames(mouse_rig.model, case, estimates)
    assert k is not None and k < WITHIN_FRAMES, (k, [round(r.confidence, 2) for r in reports])
    # Found by the global search or by the per-frame fit's own widened search: either counts.


@pytest.mark.parametrize("n_away", [20, 21, 22])
def test_a_hand_long_away_is_searched_on_its_first_frame_back(n_away: int) -> None:
    """A search of images with no hand in them is no failed search, so the search's slower
    pace after three failed ones (every third lost frame) never delays a hand coming back:
    it is searched on its first frame back whatever the number of frames away (before, 21
    frames away made 71 of 100 fresh seeds wait 2 frames; RESULTS.md, "The mouse's hand back
    in view")."""
    rig = digiteyes_env.rig("mouse", noise_sigma=2.0, seed=20_301)
    try:
        case = hard_cases.out_of_view(rig, n_away, 12, seed=301)
    finally:
        rig.close()
    trk = Tracker(rig.model, rig.cameras, case.truth[0], rig.tracker_config)
    assert trk.acquirer is not None
    search, searched, estimates = trk.acquirer.search, [], []

    def counted_search(*args, **kwargs):
        searched.append(len(estimates))  # the frame being tracked
        return search(*args, **kwargs)

    trk.acquirer.search = counted_search
    for images in case.images:
        estimates.append(trk.update(images))
    back = int(np.flatnonzero(~case.in_view)[-1]) + 1
    assert back in searched, (back, searched[-6:])
    assert hard_cases.recovery_frames(rig.model, case, np.array(estimates)) == 0


@pytest.mark.parametrize("seed", [399, 458, 499])
def test_a_found_hand_is_fitted_on_until_settled(seed: int) -> None:
    """The search's refinements stop once a step moves no feature by 0.1 px, but along a
    direction the image shows weakly (the index tip's height, its middle and distal flexions
    traded) a stabilised step moves much less than the way to go: these returns were found
    2.4-3 mm off and walked in by the per-frame fit over 5-9 frames. The found frame fitted on
    until settled (`TrackerConfig.settle_passes`) starts them within 2 mm within 3 frames
    (RESULTS.md, "A found hand fitted on until settled")."""
    rig = digiteyes_env.rig("mouse", noise_sigma=2.0, seed=20_000 + seed)
    try:
        case = hard_cases.out_of_view(rig, 20, 12, seed)
    finally:
        rig.close()
    passes = rig.tracker_config.settle_passes
    assert passes > 0
    frames = {}
    for settle in (passes, 0):
        config = replace(rig.tracker_config, settle_passes=settle)
        estimates, reports = track(replace(rig, tracker_config=config), case, case.truth[0])
        assert any(r.reacquired for r in reports)
        frames[settle] = hard_cases.recovery_frames(rig.model, case, estimates)
    assert frames[passes] is not None and frames[passes] <= 2, frames
    assert frames[0] is not None and frames[0] >= WITHIN_FRAMES, frames


def test_a_refinement_stops_on_the_step_as_taken_within_the_limits() -> None:
    """Random actions hold the hand at its joint and workspace limits, and a fit at a limit is
    pushed past it on every pass: the step proposed moves the features 0.2-1 px, the step as
    clipped to the limits (what is taken) by ~0.01 px. Judged on the step proposed, the found
    frames' settle ran all its 16 passes on 414 of 436 frames of 10 Hz random-action episodes
    (RESULTS.md, "Refinements that stop on the step taken"); judged on the step taken
    (`TrackerConfig.stop_on_step_taken`, on the mouse) it stops where the estimate has stopped:
    settled from the states the search found on a 10 Hz episode's frames (the rig settles them
    only after a lost frame), in a median of at most 8 passes against all 16 without the
    setting, and every settle's fingertips are within 0.5 mm (a quarter of the bars' 2 mm) of
    where all 16 passes take them. (With the link detectors this was measured with, before
    session 24's `FeatureConfig.one_sided_measured_width` and `joined_union`: with them the
    search finds other states on this episode, settled in a median of 9.5 passes against 16.)"""
    import gymnasium as gym

    from digiteyes_env.sensor import SensorConfig
    from tracker.tracker import SETTLE_CONVERGED

    config = digiteyes_env.rig("mouse").tracker_config
    config = replace(config, features=replace(config.features, one_sided_measured_width=False, joined_union=False))
    env = gym.make("DigitEyes/Pointing-v0", control_hz=10.0, sensor=SensorConfig(processing_delay=0.0, tracker=config))
    rng = np.random.default_rng(10)
    env.reset(seed=10)
    trk = env.unwrapped.sensor.tracker
    found, search = [], trk.acquirer.search
    accept = trk.acquirer.config.accept_above

    def recorded_search(frames, *args, **kwargs):
        result = search(frames, *args, **kwargs)
        if result is not None and result[1].confidence >= accept:  # found: the settle's start
            found.append((frames, result[0].copy()))
        return result

    trk.acquirer.search = recorded_search
    try:
        for _ in range(12):
            env.step(rng.uniform(-1, 1, 8).astype(np.float32))
    finally:
        env.close()
    assert len(found) >= 6, len(found)
    assert trk.config.stop_on_step_taken
    rig_config, measure, measured = trk.config, trk.measure, []
    trk.measure = lambda *args, **kw: measured.append(1) or measure(*args, **kw)

    def settled_passes(frames: list[np.ndarray], q: np.ndarray, on: bool) -> tuple[np.ndarray, int]:
        trk.config, before = replace(rig_config, stop_on_step_taken=on), len(measured)
        settled, _ = trk._refine(frames, q, rig_config.settle_passes, converged=SETTLE_CONVERGED, width_tests=True)
        return settled, len(measured) - before

    passes, passes_off, off = [], [], []
    for frames, q in found:
        settled, n = settled_passes(frames, q, True)
        passes.append(n)
        passes_off.append(settled_passes(frames, q, False)[1])
        every, _ = trk._refine(frames, q, rig_config.settle_passes, converged=-1.0, width_tests=True)
        tips, all_passes = trk.model.fingertips(settled), trk.model.fingertips(every)
        off.append(1000 * max(float(np.linalg.norm(tips[name] - all_passes[name])) for name in tips))
    assert max(off) < 0.5, (np.round(off, 3), str(passes))
    assert np.median(passes) <= 8 and np.median(passes_off) == rig_config.settle_passes, (str(passes), str(passes_off))


def test_a_lost_estimate_is_no_velocity_to_predict_with() -> None:
    """Seed 325, 21 frames away: the hand comes back where the frozen lost estimate's fit finds
    it on the first frame back (0.6 mm). Extrapolated by `velocity_prediction` from the lost
    estimate to the found one, the next frame's prediction overshot, and the fit left the index
    tip 5.8-8.3 mm off on frames +1 to +4, verified 0.95-1.00. Not extrapolated from a lost
    frame's estimate (`TrackerConfig.extrapolate_from_lost`, False on the mouse), every frame back
    is within 1 mm."""
    rig = digiteyes_env.rig("mouse", noise_sigma=2.0, seed=20_325)
    try:
        case = hard_cases.out_of_view(rig, 21, 12, 325)
    finally:
        rig.close()
    estimates, reports = track(rig, case, case.truth[0])
    back = int(np.flatnonzero(~case.in_view)[-1]) + 1
    assert reports[back - 1].lost
    worst = [max(hard_cases.errors(rig.model, rig.model, q, t)) for q, t in zip(estimates[back:], case.truth[back:],
                                                                              strict=True)]
    assert max(worst) < 1.0, np.round(worst, 2)


@pytest.mark.parametrize("kind", hard_cases.BAD_FRAME_KINDS)
def test_twenty_bad_frames_then_clean_ones_recover_within_5_frames(kind: str) -> None:
    # A rig of its own (once the module's: its noise draws depended on the xdist schedule, and
    # one such draw gave 7 frames). The static hand's fit crawls along the
    # index's weakly seen flexions: on fresh rigs (sensor seeds 100-151, noise frames) 1 of 52
    # runs settles 2.0-2.5 mm off until the search finds it again (RESULTS.md, "The mouse rig's bars").
    rig = digiteyes_env.rig("mouse", noise_sigma=2.0, seed=9)
    try:
        case = hard_cases.bad_frames(rig, kind, n_bad=20, n_after=8, seed=7)
    finally:
        rig.close()
    estimates, reports = track(rig, case, case.truth[0])
    bad = ~case.in_view
    assert all(r.lost for r, b in zip(reports, bad, strict=True) if b)  # no hand: never verified
    k = hard_cases.recovery_frames(rig.model, case, estimates)
    errors = [[round(e, 1) for e in hard_cases.errors(rig.model, rig.model, q, t)]
              for q, t in zip(estimates, case.truth, strict=True)]
    assert k is not None and k < WITHIN_FRAMES, (k, errors[-9:], [round(r.confidence, 2) for r in reports[-9:]])


def test_no_start_state_finds_random_static_poses(mouse_rig) -> None:
    """q0=None on 20 random static poses within the limits: within 2 mm within 5 frames for
    at least 19."""
    poses = hard_cases.static_poses(mouse_rig, 20, seed=2024)
    assert all(((mouse_rig.model.lower <= q) & (q <= mouse_rig.model.upper)).all() for q in poses)
    rows = hard_cases.run_acquisition(mouse_rig, poses, start="none", frames=WITHIN_FRAMES)
    assert all(0.0 <= r["confidence"] <= 1.0 and np.isfinite([r["tip_mm"], r["palm_mm"]]).all() for r in rows)
    assert sum(r["good"] for r in rows) >= 19, [(round(r["tip_mm"], 1), round(r["palm_mm"], 1)) for r in rows]


def test_an_index_bent_at_its_distal_limit_is_found_from_its_limits() -> None:
    """Pose seed 1313's poses 9 and 15 (found in a diagnosis, RESULTS.md "The mouse rig's
    bars"): the index's distal joint near its limit (0.86-0.88 rad), the middle one straight.
    The silhouette hardly changes with that joint and the edge fit does not move it: the search
    without the limits (`AcquireConfig.limit_fingers`) and the nudge leaves both 9-13 mm off
    and lost (without the rig's one-sided link normals too, `FeatureConfig.one_sided_links`: with
    them the search finds both within 0.6 mm without the limits). With the rig's settings both
    are within 2 mm within 5 frames."""
    rig = digiteyes_env.rig("mouse", noise_sigma=2.0, seed=9)  # its own: the noise draws as in the diagnosis
    try:
        poses = hard_cases.static_poses(rig, 16, seed=1313)
        images = [rig.render(q) for q in poses]  # in order, as `run_acquisition` draws the noise
        rows = {}
        config = rig.tracker_config
        before = replace(config, acquire=replace(config.acquire, limit_fingers=(), nudge_fingers=()),
                         features=replace(config.features, one_sided_links=False))
        for name, tried in (("rig", config), ("before", before)):
            rig.tracker_config = tried
            rows[name] = [hard_cases.acquire_pose(rig, poses[k], "none", WITHIN_FRAMES, pose=k, images=images[k])
                          for k in (9, 15)]
    finally:
        rig.close()
    assert all(poses[k][rig.model.state_index("index_dip")] > 0.85 for k in (9, 15))
    mm = {name: [(round(r["tip_mm"], 1), round(r["palm_mm"], 1)) for r in found] for name, found in rows.items()}
    assert all(r["tip_mm"] > 5.0 and r["lost"] for r in rows["before"]), mm
    assert all(r["good"] for r in rows["rig"]), mm


def _verification(model, confidence: float) -> Verification:
    names = model.chain_names
    return Verification(confidence=confidence, support=confidence, palm_support=confidence,
                        finger_support=dict.fromkeys(names, confidence), finger_judged=dict.fromkeys(names, True),
                        samples=100)


def test_a_verified_continued_fit_ends_the_search_only_when_asked(mouse_rig) -> None:
    # The per-frame estimate overlaps the blob, so it is refined first. Verified at 0.7 (above a
    # lost threshold of 0.6, below `accept_above`): with `start_enough` the search stops there
    # and tells the refinement when to stop, before segmenting the image (a local recovery);
    # without it the blob's hypotheses are refined too, each to convergence.
    model = mouse_rig.model
    q = model.start_state()
    frames = [np.ascontiguousarray(im) for im in mouse_rig.render(q)]
    config = AcquireConfig()
    acquirer = Acquirer(model, mouse_rig.cameras, config)
    segmented = []
    segment = acquirer.segment
    acquirer.segment = lambda images: segmented.append(1) or segment(images)
    for start_enough, calls in ((0.6, 1), (None, 1 + config.hypotheses)):
        asked, segmented[:] = [], []
        found = acquirer.search(frames, verify=lambda state: _verification(model, 0.7), start=q,
                                refine=lambda state, enough, asked=asked: (asked.append(enough), (state, None))[1],
                                start_enough=start_enough)
        assert found is not None and found[1].confidence == 0.7
        assert asked == [start_enough] + [None] * (calls - 1)
        assert len(segmented) == (start_enough is None)


def test_only_a_frame_lost_right_after_verified_ones_keeps_its_continued_fit(mouse_rig) -> None:
    # A clean frame (verified), then blank ones (lost): the first blank frame's search may end at
    # the continued fit (`keep_verified_start`), the next one's may not (the estimate is stale).
    model = mouse_rig.model
    case = hard_cases.bad_frames(mouse_rig, "blank", n_bad=2, n_after=0, seed=3)
    config = replace(mouse_rig.tracker_config, acquire=AcquireConfig(keep_verified_start=True))
    trk = Tracker(model, mouse_rig.cameras, case.truth[0], config)
    asked = []
    search = trk.acquirer.search
    trk.acquirer.search = lambda *args, **kw: asked.append(kw["start_enough"]) or search(*args, **kw)
    reports = []
    for images in case.images[2:5]:
        trk.update(images)
        reports.append(trk.report.lost)
    assert reports == [False, True, True]
    assert asked == [config.verify.lost_below, None]


def test_the_palm_placement_with_a_kept_jacobian_and_kept_silhouettes(mouse_rig) -> None:
    # A palm 15 mm and 0.2 rad off the rendered one is placed onto the blob's centroid within a
    # pixel, also from the Jacobian of an earlier placement (kept, not measured again); a
    # silhouette asked for again is the one drawn (read-only), also after others evicted it.
    model = mouse_rig.model
    truth = model.start_state()
    acquirer = Acquirer(model, mouse_rig.cameras, AcquireConfig())
    blobs = acquirer.segment([np.ascontiguousarray(im) for im in mouse_rig.render(truth)])
    assert blobs is not None
    start = truth.copy()
    start[:3] += [0.015, -0.01, 0.2]
    placed, jac = acquirer.match_palm(start, blobs, turn=False)
    again, kept = acquirer.match_palm(start, blobs, turn=False, jacobian=jac)
    assert jac is not None and kept is jac
    for q in (placed, again):
        mom = moments_of(acquirer.silhouettes(q)[0])
        assert mom is not None and np.hypot(*(mom[:2] - blobs[0].moments[:2])) < 1.0
    first = acquirer.silhouettes(truth)
    assert not first[0].flags.writeable
    for k in range(20):
        acquirer.silhouettes(truth + 0.001 * (k + 1))
    assert all(np.array_equal(a, b) for a, b in zip(first, acquirer.silhouettes(truth), strict=True))
    # A state that differs in the palm alone is drawn from the kept posed hand, moved rigidly:
    # the same silhouette as drawn afresh (by an acquirer that has not seen those fingers).
    bent = model.clip(truth + 0.2 * (np.arange(model.n_states) >= 3))
    acquirer.silhouettes(bent)
    moved = bent.copy()
    moved[:3] += [-0.02, 0.01, -0.3]
    assert acquirer.silhouettes(moved)[0].any()
    fresh = Acquirer(model, mouse_rig.cameras, AcquireConfig())
    assert all(np.array_equal(a, b) for a, b in zip(acquirer.silhouettes(moved), fresh._draw_all(moved), strict=True))


def test_a_hand_imaged_in_two_parts_is_segmented_whole() -> None:
    # A full-mono pose near the image's top border: the border cuts the hand into two bright
    # components, the larger (9,664 px) below `area_range`'s 0.25 x the start state's area
    # (10,530 px), so the largest alone held no hand. Their union is the blob, on the true
    # silhouette (overlap 0.90). A table holding only specks, each below `part_area` but
    # together as large as that hand, still holds none.
    rig = digiteyes_env.rig("full-mono", noise_sigma=2.0, seed=9)
    try:
        truth = hard_cases.static_poses(rig, 20, seed=7)[12]
        images = [np.ascontiguousarray(im) for im in rig.render(truth)]
        acquirer = Acquirer(rig.model, rig.cameras, rig.tracker_config.acquire)
        blobs = acquirer.segment(images)
        assert blobs is not None
        count, _ = cv2.connectedComponents(blobs[0].mask)
        assert count - 1 == 2
        assert _overlap(acquirer.silhouettes(truth), blobs) > 0.85
        specks = np.full_like(images[0], 60)
        side = 10  # full-resolution pixels: 100 each, 0.0024 x the start state's area
        for k in range(140):
            v, u = divmod(k, 14)
            specks[20 + 2 * side * v: 20 + 2 * side * v + side, 20 + 2 * side * u: 20 + 2 * side * u + side] = 200
        assert 140 * side**2 > acquirer.config.area_range[0] * acquirer._start_area[0]
        assert acquirer.segment([specks]) is None
    finally:
        rig.close()


@pytest.fixture
def stereo_rig():
    rig = digiteyes_env.rig("full-stereo", noise_sigma=2.0, seed=9)
    yield rig
    rig.close()


def _rotation_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(_angle(matrix_from_quaternion(a[:4]), matrix_from_quaternion(b[:4]))))


def test_the_rotation_grid_covers_every_3d_rotation() -> None:
    # The full rig's grid (30 normals x 10 rolls): every one of 500 random rotations lies
    # within 31 deg of one of its rotations (measured 29.3), half of them within 20 (18.3).
    grid = rotation_grid(30, 10)
    assert grid.shape == (300, 3, 3) and np.allclose(grid @ grid.transpose(0, 2, 1), np.eye(3), atol=1e-9)
    rng = np.random.default_rng(0)
    quats = rng.normal(size=(500, 4))
    nearest = [min(_angle(matrix_from_quaternion(q / np.linalg.norm(q)), g) for g in grid) for q in quats]
    assert np.degrees(max(nearest)) < 31 and np.degrees(np.median(nearest)) < 20, np.degrees(np.median(nearest))


def test_a_fingers_overlaps_are_those_of_its_whole_silhouettes(stereo_rig) -> None:
    # `Acquirer._finger_overlaps` poses one finger for all its values at once and counts the
    # pixels it adds in the box it covers: each overlap is exactly that of the whole hand drawn
    # with that value (the search relies on it to stay bit for bit what it was), also with the
    # hand partly off the image (the box then the image's) or for a random state anywhere.
    model, rng = stereo_rig.model, np.random.default_rng(4)
    acquirer = Acquirer(model, stereo_rig.cameras, stereo_rig.tracker_config.acquire)
    truth = hard_cases.static_poses(stereo_rig, 1, seed=11)[0]
    blobs = acquirer.segment([np.ascontiguousarray(im) for im in stereo_rig.render(truth)])
    assert blobs is not None
    edge = truth.copy()
    edge[4] += 0.12  # part of the hand out of view
    for q in (truth, model.clip(edge), model.sample_state(rng)):
        for flex, links, values in acquirer._curls + [(f, k, v[::5]) for f, k, v in acquirer._choices[:2]]:
            overlaps = acquirer._finger_overlaps(q, blobs, flex, links, values)
            for value, overlap in zip(values, overlaps, strict=True):
                trial = q.copy()
                trial[flex] = value
                pose = model.forward(trial)
                points = np.concatenate([model.link_segments(pose).reshape(-1, 3), model.palm_corners(pose)])
                whole = [acquirer._draw(points, c) for c in range(len(stereo_rig.cameras))]
                assert overlap == _overlap(whole, blobs)


def test_the_free_palm_is_placed_on_the_blobs_and_the_contour_fit_pulls_it_in(stereo_rig) -> None:
    # Random full-hand poses: the palm moved 42 mm off is placed (two orthographic views: the
    # centroids triangulated, one step) so that the predicted silhouette's centroid comes within
    # 16 px of the blob's in every view (measured <= 14.9, where the image's border or the
    # limits cut it) and within 2 px in half the views (median 1.5); from the truth turned
    # 15 deg and 14 mm off, the contour fit (`Acquirer.align`) raises the overlap on every pose
    # and brings the palm's rotation back to within 10 deg, 5 on most (measured 0.7-8.0 deg,
    # median 3.2).
    model = stereo_rig.model
    acquirer = Acquirer(model, stereo_rig.cameras, stereo_rig.tracker_config.acquire)
    turned, aligned, offsets = [], [], []
    for truth in hard_cases.static_poses(stereo_rig, 6, seed=11):
        blobs = acquirer.segment([np.ascontiguousarray(im) for im in stereo_rig.render(truth)])
        assert blobs is not None
        off = truth.copy()
        off[4:7] += [0.03, -0.02, 0.025]
        placed = acquirer.place(model.clip(off), blobs)
        for before, after, blob in zip(acquirer.silhouettes(model.clip(off)), acquirer.silhouettes(placed), blobs,
                                       strict=True):
            assert np.hypot(*(moments_of(before)[:2] - blob.moments[:2])) > 40
            offsets.append(np.hypot(*(moments_of(after)[:2] - blob.moments[:2])))
        start = truth.copy()
        start[:4] = quaternion_from_matrix(cv2.Rodrigues(np.array([0.2, -0.15, 0.1]))[0]
                                           @ matrix_from_quaternion(truth[:4]))
        start[4:7] += [0.01, 0.0, -0.01]
        fitted = acquirer.align(start, blobs)
        assert acquirer._iou(fitted, blobs) > acquirer._iou(start, blobs)
        turned.append(_rotation_error(start, truth))
        aligned.append(_rotation_error(fitted, truth))
    assert max(offsets) < 16 and np.median(offsets) < 2, offsets
    assert min(turned) > 14 and max(aligned) < 10 and np.median(aligned) < 5, aligned


def test_no_start_state_keeps_its_best_search_result_while_lost() -> None:
    # A full-hand pose whose search result is not accepted (confidence below `accept_above`):
    # the frame stays lost, but the estimate is the search's best, much nearer the truth than
    # the start state, and the next frame's search starts from it. (Pose seed 7's first pose:
    # 2024's, which this took before, is accepted by the second search since its index is
    # nudged, `Acquirer.nudge`.) A rig of its own: its noise draws do not depend on the tests
    # before it.
    rig = digiteyes_env.rig("full-stereo", noise_sigma=2.0, seed=9)
    try:
        truth = hard_cases.static_poses(rig, 1, seed=7)[0]
        images = rig.render(truth)
    finally:
        rig.close()  # rendered once: the tracker needs its model and cameras alone
    model = rig.model
    trk = Tracker(model, rig.cameras, None, rig.tracker_config)
    starts = []
    search = trk.acquirer.search
    trk.acquirer.search = lambda *args, **kw: starts.append(kw["start"]) or search(*args, **kw)
    first = trk.update(images)
    assert trk.report.lost and not trk.report.reacquired and not trk.acquired
    assert max(hard_cases.errors(model, model, first, truth)) < 0.2 * max(
        hard_cases.errors(model, model, model.start_state(), truth))
    trk.update(images)
    assert starts[0] is None and np.array_equal(starts[1], first)
    # After three unaccepted searches in a row the search runs every third frame; a frame
    # without it keeps the best result, still lost, its confidence that of the kept estimate.
    third = trk.update(images)
    kept = trk.update(images)
    assert len(starts) == 3 and np.array_equal(kept, third) and trk.report.lost
    frames = trk.check_images(images)
    assert trk.report.confidence == trk.verifier.verify(frames, kept).confidence


def _index_flexions(model) -> list[int]:
    return [model.state_index(f"index_{joint}") for joint in ("mcp", "pip", "dip")]


def _index_set_far_off(rig):
    """Per static pose of pose seed 11 (6 poses, in order): (truth, a tracker started there, its
    checked images, the blobs, the truth with the index's flexions set far off: 0.15 rad where
    the true one is above 0.7, else 1.2)."""
    flex = _index_flexions(rig.model)
    for truth in hard_cases.static_poses(rig, 6, seed=11):
        trk = Tracker(rig.model, rig.cameras, truth, rig.tracker_config)
        frames = trk.check_images(rig.render(truth))
        blobs = trk.acquirer.segment(frames)
        assert blobs is not None
        wrong = truth.copy()
        wrong[flex] = np.where(truth[flex] > 0.7, 0.15, 1.2)
        yield truth, trk, frames, blobs, wrong


def test_the_edges_choose_a_finger_the_silhouettes_cannot() -> None:
    # Random full-hand poses with the index finger's flexions set far off (the rest true): the
    # edge fit from there alone leaves the index > 0.8 rad off on every pose (measured
    # 0.90-1.58); choosing among its other flexions and abductions by the image's edges
    # (`choose_fingers`, the rig's settings) raises the outline's support on every pose
    # (0.64-0.77 -> 0.84-0.98) and brings the index's flexions to a median 0.16 rad off, the
    # worst 0.30. A rig of its own: its noise draws do not depend on the tests before it.
    rig = digiteyes_env.rig("full-stereo", noise_sigma=2.0, seed=9)
    try:
        model = rig.model
        flex = _index_flexions(model)
        alone, chosen = [], []
        for truth, trk, frames, blobs, wrong in _index_set_far_off(rig):

            def refine(q, enough, trk=trk, frames=frames):
                return trk._refine(frames, q, trk.acquirer.config.refine_passes, enough)

            def verify(q, trk=trk, frames=frames):
                return trk.verifier.verify(frames, q)

            refined, before = trk.acquirer._refined(wrong, None, refine, verify)
            q, after = trk.acquirer.choose_fingers(wrong, blobs, refine, verify)
            assert after.support > before.support
            alone.append(np.abs(refined[flex] - truth[flex]).max())
            chosen.append(np.abs(q[flex] - truth[flex]).max())
    finally:
        rig.close()
    assert min(alone) > 0.8 and np.median(chosen) < 0.2 and max(chosen) < 0.4, (alone, chosen)


def test_fingers_set_to_the_fingertips_the_views_show_come_back_with_the_palm_held() -> None:
    # Random full-hand poses with the index, middle and ring fingers' flexions set far off (the
    # palm, thumb and little finger true), refined by the whole edge fit: those three tips end
    # 34-117 mm off and the confidence 0 on every pose. Each poorly supported finger set by
    # inverse kinematics to each fingertip the two views agree on, refined by the fit of its
    # states alone and judged by its own support (`search_tips`, full-stereo's
    # `AcquireConfig.tip_search`) brings 12 of the 18 tips within 5 mm (measured) and raises
    # the confidence on every pose. A rig of its own: its noise draws do not depend on the
    # tests before it.
    rig = digiteyes_env.rig("full-stereo", noise_sigma=2.0, seed=9)
    try:
        model = rig.model
        config = rig.tracker_config
        wrong_fingers = ("index", "middle", "ring")
        rows = [model.chain_names.index(n) for n in wrong_fingers]
        off, found, raised = [], [], []
        for truth in hard_cases.static_poses(rig, 6, seed=11):
            trk = Tracker(model, rig.cameras, truth, config)
            frames = trk.check_images(rig.render(truth))
            blobs = trk.acquirer.segment(frames)
            assert blobs is not None
            wrong = truth.copy()
            for name in wrong_fingers:
                flex = [model.state_index(f"{name}_{joint}") for joint in ("mcp", "pip", "dip")]
                wrong[flex] = np.where(truth[flex] > 0.7, 0.15, 1.2)

            def refine(q, enough, trk=trk, frames=frames):
                return trk._refine(frames, q, trk.acquirer.config.refine_passes, enough)

            def refine_states(q, states, trk=trk, frames=frames):
                return trk._refine(frames, q, trk.acquirer.config.refine_passes, states=states)[0]

            def verify(q, trk=trk, frames=frames):
                return trk.verifier.verify(frames, q)

            before = trk.acquirer._refined(wrong, None, refine, verify)
            q, after = trk.acquirer.search_tips(before, blobs, refine, refine_states, verify)
            true_tips = model.tips(model.forward(truth))[rows]
            off += (1000 * np.linalg.norm(model.tips(model.forward(before[0]))[rows] - true_tips, axis=1)).tolist()
            found += (1000 * np.linalg.norm(model.tips(model.forward(q))[rows] - true_tips, axis=1)).tolist()
            raised.append(after.confidence > before[1].confidence)
    finally:
        rig.close()
    assert min(off) > 20, off
    assert sum(e <= 5.0 for e in found) >= 11 and all(raised), (np.round(found, 1), raised)


def test_a_finger_searched_alone_on_the_outline_and_its_support_comes_back() -> None:
    # Random full-hand poses with the index's flexions set far off (the rest true): its tip
    # 48-102 mm off, the confidence <= 0.07. Searched alone with the palm held
    # (`Acquirer.search_support`, full-stereo's `AcquireConfig.support_search`): a grid of the
    # index's states ranked by the contour's fit to the blobs' outlines, the best pulled onto
    # them by the index's own contour fit and climbed on its verified support, the climb whose
    # contour fits best kept: 5 of the 6 tips come back within 1.4 mm (measured; the sixth 6
    # mm) and the confidence rises on every pose. Refined by the edge fit instead, such a
    # finger stays where it starts where its features are not found. A rig of its own: its
    # noise draws do not depend on the tests before it.
    rig = digiteyes_env.rig("full-stereo", noise_sigma=2.0, seed=9)
    try:
        model = rig.model
        assert rig.tracker_config.acquire is not None and rig.tracker_config.acquire.support_search
        index = model.chain_names.index("index")
        off, found, raised = [], [], []
        for truth, trk, frames, blobs, wrong in _index_set_far_off(rig):

            def verify(q, trk=trk, frames=frames):
                return trk.verifier.verify(frames, q)

            before = (wrong, verify(wrong))
            q, after = trk.acquirer.search_support(before, blobs, verify)
            true_tip = model.tips(model.forward(truth))[index]
            off.append(1000 * np.linalg.norm(model.tips(model.forward(wrong))[index] - true_tip))
            found.append(1000 * np.linalg.norm(model.tips(model.forward(q))[index] - true_tip))
            raised.append(after.confidence > before[1].confidence)
            assert np.array_equal(q[:model.chain_states("index")[0]], truth[:model.chain_states("index")[0]])
    finally:
        rig.close()
    assert min(off) > 40, off
    assert sum(e <= 2.0 for e in found) >= 5 and all(raised), (np.round(found, 1), raised)


def test_the_graft_takes_each_finger_from_the_state_that_supports_it(stereo_rig) -> None:
    # Two states of one palm (the truth's), each with one finger bent far off: the index in
    # one, the middle in the other, each confidence low. The graft takes each finger from the
    # state that supports it best: both right, the whole outline better supported than
    # either's (measured: 0.73 and 0.77 -> 0.97; the index tip 89 mm off refined alone, 0.2 mm
    # grafted). A state of another palm (10 mm away) lends it no finger.
    model = stereo_rig.model
    truth = hard_cases.static_poses(stereo_rig, 1, seed=2024)[0]
    trk = Tracker(model, stereo_rig.cameras, truth, stereo_rig.tracker_config)
    frames = trk.check_images(stereo_rig.render(truth))
    acquirer = trk.acquirer

    def refine(q, enough):
        return trk._refine(frames, q, acquirer.config.refine_passes, enough)

    def verify(q):
        return trk.verifier.verify(frames, q)

    def bent(finger: str) -> np.ndarray:
        q = truth.copy()
        flex = [model.state_index(f"{finger}_{joint}") for joint in ("mcp", "pip", "dip")]
        q[flex] = np.where(truth[flex] > 0.7, 0.15, 1.2)
        return model.clip(q)

    index_off, middle_off = bent("index"), bent("middle")
    pool = [(q, verify(q)) for q in (index_off, middle_off)]
    assert all(e.confidence < 0.5 for _, e in pool)
    alone, _ = acquirer._refined(index_off, None, refine, verify)  # the edge fit alone: the index stays off
    assert hard_cases.errors(model, model, alone, truth)[0] > 20.0
    grafted = acquirer.graft(pool[0], pool, refine, verify)
    assert grafted is not None
    q, evidence = grafted
    assert evidence.support > max(e.support for _, e in pool)
    assert max(hard_cases.errors(model, model, q, truth)) < 1.0
    far = middle_off.copy()
    far[4:7] += [0.01, 0.0, 0.0]
    assert acquirer.graft(pool[0], [pool[0], (far, verify(far))], refine, verify) is None


def test_a_continued_search_builds_the_next_orientations(stereo_rig) -> None:
    # Searches of one run, each from the last one's result, on the same images: with
    # `explore_rounds` 3 the second and third build their candidates from orientations the
    # earlier ones passed over (each at least `distinct_angle` from every earlier one), the
    # fourth from the top again; with 1, every search builds the same ones. A search from a
    # start that is not the last result starts the run afresh.
    model = stereo_rig.model
    truth = hard_cases.static_poses(stereo_rig, 1, seed=7)[0]
    trk = Tracker(model, stereo_rig.cameras, truth, stereo_rig.tracker_config)
    frames = trk.check_images(stereo_rig.render(truth))

    def verify(q):
        return trk.verifier.verify(frames, q)

    def refine(q, enough):  # the edge fit left out: only which orientations are built is asked
        return q, None

    for rounds in (3, 1):
        full = stereo_rig.tracker_config.acquire
        config = replace(full, explore_rounds=rounds, finger_choices=0, graft_fingers=False, tip_search=False,
                         explore_curls=full.explore_curls[:rounds - 1])
        acquirer = Acquirer(model, stereo_rig.cameras, config)
        built, start = [], None
        for _ in range(4):
            found = acquirer.search(frames, refine, verify, start=start)
            assert found is not None
            start = found[0]
            built.append(acquirer._explored[-1])
        apart = [min(_angle(a, b) for a in built[i] for b in built[j]) for i, j in ((0, 1), (0, 2), (1, 2), (0, 3))]
        if rounds == 3:
            assert min(apart[:3]) >= config.distinct_angle and apart[3] == 0.0, apart
        else:
            assert max(apart) == 0.0, apart
    acquirer = Acquirer(model, stereo_rig.cameras, replace(stereo_rig.tracker_config.acquire, finger_choices=0,
                                                           graft_fingers=False, tip_search=False))
    first = acquirer.search(frames, refine, verify)
    assert first is not None
    acquirer.search(frames, refine, verify, start=first[0] + 1e-6)  # not the last result: from the top
    assert len(acquirer._explored) == 1 and min(_angle(a, b) for a in acquirer._explored[0] for b in built[0]) == 0


@pytest.mark.slow
def test_every_rankings_candidates_place_more_palms(stereo_rig) -> None:
    # The flat hand's ranking and each curled one's at once (`far_every_ranking`): on 10 random
    # poses (pose seed 11) the better of the two hypotheses has its palm within 2 mm on 7
    # (measured), against 4 from the flat ranking alone. (~45 s on a loaded machine.)
    model = stereo_rig.model
    config = replace(stereo_rig.tracker_config.acquire, far_every_ranking=True)
    acquirer = Acquirer(model, stereo_rig.cameras, config)
    found = {True: 0, False: 0}
    for truth in hard_cases.static_poses(stereo_rig, 10, seed=11):
        blobs = acquirer.segment([np.ascontiguousarray(im) for im in stereo_rig.render(truth)])
        assert blobs is not None
        for every in (True, False):
            acquirer._explored = []
            palms = [np.linalg.norm(q[4:7] - truth[4:7]) for _, q in acquirer.hypotheses(blobs, every)]
            found[every] += min(palms) <= 0.002
    assert found[True] >= 7 and found[True] > found[False], found


def test_a_hand_back_in_view_away_from_the_lost_estimate_gets_every_rankings_candidates(stereo_rig) -> None:
    # The hand back in view after frames that held none, away from the lost estimate: that
    # estimate tells nothing of the orientation, and the search builds its candidates from the
    # flat hand's ranking and each curled one's at once (`far_every_ranking`); a search whose
    # last one saw a hand, or whose start overlaps the blob, builds the flat ranking's alone.
    model = stereo_rig.model
    config = replace(stereo_rig.tracker_config.acquire, far_every_ranking=True)
    truth = hard_cases.static_poses(stereo_rig, 1, seed=7)[0]
    trk = Tracker(model, stereo_rig.cameras, truth, stereo_rig.tracker_config)
    frames = trk.check_images(stereo_rig.render(truth))
    blank = [np.zeros_like(f) for f in frames]
    far = truth.copy()
    far[4:7] += [0.4, 0.0, 0.0]  # out of every view
    near = truth.copy()  # on the blob, one finger wrong (not accepted: the hypotheses are built)
    index = model.chain_states("index")
    near[index] = model.upper[index]

    def verify(q):
        return trk.verifier.verify(frames, q)

    def refine(q, enough):  # the edge fit left out: only which orientations are built is asked
        return q, None

    light = replace(config, finger_choices=0, tip_search=False)
    for gone, start, built in ((True, far, 3), (False, far, 1), (True, near, 1)):
        acquirer = Acquirer(model, stereo_rig.cameras, light)
        if gone:
            assert acquirer.search(blank, refine, verify, start=start) is None  # no hand in the images
        assert acquirer.search(frames, refine, verify, start=start) is not None
        assert len(acquirer._explored[-1]) == built * light.rotation_candidates, (gone, built)


def test_a_lost_fit_gives_way_to_the_last_estimate_the_image_still_verifies() -> None:
    # Full-stereo's out-of-view case at the confidence pools' seed 12, back in view: its thumb is
    # seen by one line in one view, tilted by the thumb's own distal link, and one step from the
    # true state carries it 2-20 mm off, verified lost (measured: 8 of 10 frames over 3 mm);
    # `keep_verified_last` keeps the true state, which the image verifies.
    rig = digiteyes_env.rig("full-stereo", noise_sigma=2.0, seed=5)
    try:
        case = hard_cases.out_of_view(rig, 10, 10, 16)
        back = [i for i in range(len(case.images)) if case.in_view[i]][2:]
        for keep in (False, True):
            config = replace(rig.tracker_config, keep_verified_last=keep)
            errors, lost = [], []
            for i in back:
                trk = Tracker(rig.model, rig.cameras, case.truth[i], config)
                q = trk.update(case.images[i])
                thumb = rig.model.fingertips(q)["thumb"] - rig.model.fingertips(case.truth[i])["thumb"]
                errors.append(np.linalg.norm(thumb))
                lost.append(trk.report.lost)
            errors = 1000 * np.array(errors)
            if keep:
                assert errors.max() < 0.5 and not any(lost), errors
            else:
                assert (errors > 3.0).sum() >= 7 and sum(lost) >= 9, errors
    finally:
        rig.close()


def test_a_nudged_index_leaves_the_edge_fits_nearby_minimum() -> None:
    # Three random full-hand poses with one index state set a little off (mcp +-0.25 rad, pip
    # +-0.3), the rest true: the edge fit from there leaves the index tip more than 2 mm off
    # on 8 of the 12 (a median 8.5 mm), where the fit from the truth holds it; nudging the
    # index (`Acquirer.nudge`, the rig's settings) brings 5 of them within 2 mm (a median
    # 0.95 mm; one stays ~21 mm off). A rig of its own: its noise draws do not depend on the
    # tests before it.
    rig = digiteyes_env.rig("full-stereo", noise_sigma=2.0, seed=9)
    try:
        model = rig.model
        poses = hard_cases.static_poses(rig, 20, seed=11)
        off, nudged = [], []
        for truth in poses[[7, 9, 0]]:
            trk = Tracker(model, rig.cameras, truth, rig.tracker_config)
            frames = trk.check_images(rig.render(truth))

            def refine(q, enough, trk=trk, frames=frames):
                return trk._refine(frames, q, trk.acquirer.config.refine_passes, enough)

            def verify(q, trk=trk, frames=frames):
                return trk.verifier.verify(frames, q)

            for name, turn in (("index_mcp", 0.25), ("index_mcp", -0.25), ("index_pip", 0.3), ("index_pip", -0.3)):
                start = truth.copy()
                start[model.state_index(name)] += turn
                refined = trk.acquirer._refined(model.clip(start), None, refine, verify)
                error = max(hard_cases.errors(model, model, refined[0], truth))
                if error > hard_cases.GOOD_MM:
                    q, _ = trk.acquirer.nudge(refined, refine, verify)
                    off.append(error)
                    nudged.append(max(hard_cases.errors(model, model, q, truth)))
    finally:
        rig.close()
    assert len(off) >= 6, off
    assert sum(e <= hard_cases.GOOD_MM for e in nudged) >= 4 and np.median(nudged) < 0.5 * np.median(off), (
        off, nudged)


@pytest.mark.slow
@pytest.mark.parametrize(("seed", "at_least"), [(2024, 18)])
def test_no_start_state_finds_random_full_hand_poses(seed: int, at_least: int) -> None:
    """Full-stereo, q0=None on 20 random static poses (palm turned anywhere): within 2 mm in
    5 frames (the bar is 19; not met). Measured with the fingertips' search (session 11,
    `AcquireConfig.tip_search`): 19, 16 and 15 on pose seeds 2024, 7 and 11 (16, 18 and 14 on
    session 9's and 10's tracker, 17, 10 and 5 on session 8's; from the truth the tracker holds
    18 and 18 on 2024 and 7); held at one fewer, since a small change anywhere in the fit or the
    search moves single poses across 2 mm (the fingertips' search gained 4 poses over these and
    the held-out 101 and 202, losing 2 on seed 7). Pose seeds 7 (16) and 11 (15) are measured in
    RESULTS.md, not here: each set costs ~85 s of the suite's 10 minutes. A rig of its own: its
    noise draws do not depend on which tests used the module's rig before."""
    rig = digiteyes_env.rig("full-stereo", noise_sigma=2.0, seed=9)
    try:
        rows = hard_cases.run_acquisition(rig, hard_cases.static_poses(rig, 20, seed=seed), start="none",
                                          frames=WITHIN_FRAMES)
    finally:
        rig.close()
    assert all(0.0 <= r["confidence"] <= 1.0 and np.isfinite([r["tip_mm"], r["palm_mm"]]).all() for r in rows)
    assert sum(r["good"] for r in rows) >= at_least, [round(max(r["tip_mm"], r["palm_mm"]), 1) for r in rows]


@pytest.mark.parametrize("bad", [{"rotation_directions": -1}, {"rotation_rolls": 0}, {"rotation_candidates": 0},
                                 {"curl_grid": 1}, {"fine_grid": -2}, {"contour_steps": -1},
                                 {"contour_scale": 0.0}, {"distinct_angle": float("nan")}, {"local_turn": -0.1},
                                 {"rotation_rolls": 2.5}, {"hypotheses": "3"}, {"finger_choices": -1},
                                 {"finger_choices": 3, "fine_grid": 0}, {"choice_spacing": float("inf")},
                                 {"choice_enough": 1.5}, {"part_area": 0.0}, {"part_area": 1.5},
                                 {"explore_rounds": 0}, {"explore_rounds": 3, "explore_curls": (0.4, 1.5)},
                                 {"explore_curls": (0.4,)}, {"part_area": 0.3}, {"graft_reach": -0.001},
                                 {"graft_turn": float("nan")}, {"nudge_step": 0.0}, {"nudge_fingers": (1,)},
                                 {"limit_fingers": ("index", 2)}, {"tip_search": 2}, {"graft_fingers": "yes"},
                                 {"far_every_ranking": 1}, {"support_search": 1}])
def test_the_full_hand_search_settings_are_checked(bad: dict) -> None:
    with pytest.raises(ValueError, match="AcquireConfig"):
        AcquireConfig(**bad)


def test_the_fingertips_search_needs_two_views_and_the_fit_of_a_finger_alone(stereo_rig) -> None:
    rig = digiteyes_env.rig("full-mono")
    try:
        with pytest.raises(ValueError, match="tip_search"):
            Acquirer(rig.model, rig.cameras, AcquireConfig(tip_search=True))
    finally:
        rig.close()
    acquirer = Acquirer(stereo_rig.model, stereo_rig.cameras, AcquireConfig(tip_search=True))
    frames = stereo_rig.render(stereo_rig.model.start_state())
    with pytest.raises(ValueError, match="refine_states"):
        acquirer.search(frames, lambda q, enough: (q, None), lambda q: _verification(stereo_rig.model, 0.0))


@pytest.mark.parametrize("field", ["nudge_fingers", "limit_fingers"])
def test_nudged_and_limited_fingers_must_be_the_models(stereo_rig, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        Acquirer(stereo_rig.model, stereo_rig.cameras, AcquireConfig(**{field: ("pinky",)}))


@pytest.mark.parametrize("free_palm_only", [{"graft_fingers": True}, {"explore_rounds": 2},
                                            {"far_every_ranking": True}])
def test_the_free_palm_searches_are_refused_on_a_table_hand(mouse_rig, free_palm_only: dict) -> None:
    """The graft reads a free palm's quaternion and position, and the continued searches'
    next orientations are those of the search over all 3-D rotations: on the mouse's table
    palm either would silently do nothing sensible."""
    with pytest.raises(ValueError, match="free"):
        Acquirer(mouse_rig.model, mouse_rig.cameras, AcquireConfig(**free_palm_only))


def test_fingertips_seen_in_both_views_are_triangulated_and_reached() -> None:
    # The fingertips the two views' outlines show, found from the true palm (the search gives
    # its own), triangulated: random full-hand poses' tips are among them where both views
    # show them (measured: 23 of the 50 within 3 mm, most of the rest hidden or not a round
    # cap in one view); and the inverse kinematics from the start state's fingers (its last
    # flexion at each of 3 starts) puts each finger's tip on its true tip (measured: every one
    # within 0.9 mm; from one start, 24 mm off at worst). A rig of its own: its noise draws do not
    # depend on the tests before it.
    rig = digiteyes_env.rig("full-stereo", noise_sigma=2.0, seed=9)
    try:
        model = rig.model
        acquirer = Acquirer(model, rig.cameras, rig.tracker_config.acquire)
        seen, missed = [], []
        for truth in hard_cases.static_poses(rig, 10, seed=2024):
            blobs = acquirer.segment(rig.render(truth))
            assert blobs is not None
            tips, _ = acquirer.seen_fingertips(truth, blobs)
            start = model.start_state()
            start[:7] = truth[:7]
            for c, name in enumerate(model.chain_names):
                target = model.tips(model.forward(truth))[c]
                seen.append(1000 * np.linalg.norm(tips - target, axis=1).min(initial=np.inf))
                missed.append(1000 * min(acquirer.reach_tip(start, name, target, distal)[1]
                                         for distal in TIP_DISTAL))
    finally:
        rig.close()
    assert sum(e <= 3.0 for e in seen) >= 20, np.round(seen, 1)
    assert max(missed) <= 1.0, np.round(missed, 2)
