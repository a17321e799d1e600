"""The per-frame Tracker: residual Jacobians, bad input, lost frames, determinism, limits."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import digiteyes_env
from digiteyes_env.motion import smooth_sequence
from tracker import Tracker, TrackerConfig, Verification

FD_STEP = 1e-6
JAC_TOLERANCE = 1e-5


def _perturbed(model, rng: np.random.Generator, q: np.ndarray, scale: float) -> np.ndarray:
    """q moved by `scale` of a small random step (joint angles ~0.1 rad, palm ~5 mm, palm
    rotation ~0.1 rad), clipped (the free palm's quaternion normalised: the kinematic
    Jacobian is that of the unit-quaternion formula, valid on the unit sphere)."""
    span = model.upper - model.lower
    out = q + scale * rng.uniform(-1, 1, model.n_states) * np.minimum(0.1, 0.1 * span)
    if model.palm == "free":
        out[4:7] = q[4:7] + scale * rng.uniform(-0.005, 0.005, 3)
        out[0:4] = q[0:4] + scale * rng.uniform(-0.05, 0.05, 4)
    else:
        out[0:2] = q[0:2] + scale * rng.uniform(-0.005, 0.005, 2)
    return model.clip(out)


def _fd_jacobian(trk: Tracker, q: np.ndarray, measured, h: float = FD_STEP) -> np.ndarray:
    """Central differences of the residual vector in every raw state component."""
    cols = []
    for j in range(len(q)):
        dq = np.zeros_like(q)
        dq[j] = h
        plus, _ = trk.residuals(q + dq, measured, with_jacobian=False)
        minus, _ = trk.residuals(q - dq, measured, with_jacobian=False)
        cols.append((plus - minus) / (2 * h))
    return np.column_stack(cols)


def _assert_jacobian_matches(trk: Tracker, q: np.ndarray, measured, where: str) -> None:
    residual, jac = trk.residuals(q, measured)
    assert jac is not None and jac.shape == (len(residual), len(q))
    no_jac, none = trk.residuals(q, measured, with_jacobian=False)
    assert none is None
    np.testing.assert_array_equal(no_jac, residual)
    fd = _fd_jacobian(trk, q, measured)
    total = np.linalg.norm(fd)
    assert total > 0
    rel_total = np.linalg.norm(jac - fd) / total
    assert rel_total < JAC_TOLERANCE, f"{where}: |J - J_fd| / |J_fd| = {rel_total:.2e}"
    # Per state column too (small columns must not hide in the large translation ones).
    col_err = np.linalg.norm(jac - fd, axis=0) / np.maximum(np.linalg.norm(fd, axis=0), 1e-3 * total)
    worst = int(np.argmax(col_err))
    assert col_err[worst] < JAC_TOLERANCE, (
        f"{where}: column {trk.model.state_names[worst]} relative error {col_err[worst]:.2e}"
    )


@pytest.mark.parametrize("rig_name", ["mouse", "full-stereo", "full-mono"])
@pytest.mark.parametrize(
    "config",
    [TrackerConfig(), TrackerConfig(tip_weight=2.5, link_points=(0.1, 0.5, 0.9)),
     TrackerConfig(width_weight=1.5, width_gate=50.0),  # every width residual kept
     TrackerConfig(palm_edge_weight=1.5)],
    ids=["default", "weighted", "widths", "palm_edges"],
)
def test_residual_jacobian_matches_finite_differences(rig_name: str, config: TrackerConfig, rigs) -> None:
    r = rigs[rig_name]
    model = r.model
    rng = np.random.default_rng(7)
    q0 = model.start_state()
    trk = Tracker(model, r.cameras, q0, config)
    truths = [q0, _perturbed(model, rng, q0, 1.0), _perturbed(model, rng, q0, 2.0)]
    for k, truth in enumerate(truths):
        frames = trk.check_images(r.render(truth))
        # Measured around a prediction a little off the truth, as in tracking.
        predicted = _perturbed(model, rng, truth, 0.3)
        measured, expected = trk.measure(frames, predicted)
        n_found = sum(len(m.link_index) + len(m.tip_chain) for m in measured)
        assert expected > 0 and n_found >= 0.5 * expected, f"state {k}: found {n_found} of {expected} features"
        if config.palm_edge_weight > 0:
            assert sum(len(m.palm_edge) for m in measured) >= 2, f"state {k}: no palm edges measured"
        # At the prediction, at the truth, and at a state away from both.
        for label, q in (("prediction", predicted), ("truth", truth), ("away", _perturbed(model, rng, truth, 1.0))):
            _assert_jacobian_matches(trk, q, measured, f"{rig_name} state {k} at {label}")


def test_residual_jacobian_quaternion_columns_are_raw(rigs) -> None:
    """Residuals use the unit-quaternion rotation formula directly (no normalisation), so
    their Jacobian is that of the raw components: it has a radial part, which only the
    Gauss-Newton step projects out. A tangent-projected J would fail this."""
    r = rigs["full-stereo"]
    model = r.model
    q = model.clip(model.start_state() + np.r_[0.05, -0.1, 0.08, 0.03, np.zeros(model.n_states - 4)])
    trk = Tracker(model, r.cameras, q)
    measured, _ = trk.measure(trk.check_images(r.render(q)), q)
    _, jac = trk.residuals(q, measured)
    radial = jac[:, :4] @ q[:4]
    assert np.linalg.norm(radial) > 1e-3 * np.linalg.norm(jac[:, :4])
    fd = _fd_jacobian(trk, q, measured)
    np.testing.assert_allclose(radial, fd[:, :4] @ q[:4], rtol=1e-5, atol=1e-5 * np.abs(radial).max())


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize("rig_name", digiteyes_env.RIG_NAMES)
def test_malformed_images_raise(rig_name: str, rigs) -> None:
    r = rigs[rig_name]
    n_cam = len(r.cameras)
    cam = r.cameras[0]
    h, w = cam.height, cam.width
    trk = Tracker(r.model, r.cameras, r.model.start_state())
    good = r.render(r.model.start_state())
    before = trk.q.copy()

    def raises(images, pattern: str) -> None:
        with pytest.raises(ValueError, match=pattern):
            trk.update(images)
        with pytest.raises(ValueError, match=pattern):
            trk.check_images(images)

    raises([*good, good[0]], rf"expected {n_cam} image\(s\).*got {n_cam + 1}")
    raises([], rf"expected {n_cam} image\(s\).*got 0")
    if n_cam > 1:
        raises(good[:1], rf"expected {n_cam} image\(s\).*got 1")
    for dtype in (np.float32, np.float64, np.uint16, np.int32, bool):
        raises([im.astype(dtype) for im in good], rf"uint8.*{np.dtype(dtype).name}")
    raises([np.repeat(im[:, :, None], 3, axis=2) for im in good], rf"single-channel.*\({h}, {w}, 3\)")
    raises([im[None] for im in good], r"single-channel")
    raises([im[:, :-1] for im in good], rf"shape \({h}, {w}\).*\({h}, {w - 1}\)")
    raises([im.T.copy() for im in good], rf"shape \({h}, {w}\).*\({w}, {h}\)")
    raises([None] * n_cam, r"uint8")
    raises([im.tolist() for im in good], r"uint8")  # nested lists: int64, not an image
    raises(["image"] * n_cam, r"uint8")
    # Nothing changed by the refused frames.
    np.testing.assert_array_equal(trk.q, before)
    assert trk.report is None and trk.frame == 0


@pytest.mark.parametrize("bad", [None, 3, 2.5, object()], ids=["None", "int", "float", "object"])
def test_non_sequence_images_raise_value_error(bad, rigs) -> None:
    """update's contract: malformed images raise ValueError (not TypeError)."""
    r = rigs["mouse"]
    trk = Tracker(r.model, r.cameras, r.model.start_state())
    with pytest.raises(ValueError, match=r"image"):
        trk.update(bad)


def test_single_camera_accepts_a_bare_image(rigs) -> None:
    r = rigs["mouse"]
    q0 = r.model.start_state()
    image = r.render(q0)[0]
    a, b = Tracker(r.model, r.cameras, q0), Tracker(r.model, r.cameras, q0)
    np.testing.assert_array_equal(a.update(image), b.update([image]))


@pytest.mark.parametrize("rig_name", digiteyes_env.RIG_NAMES)
def test_non_finite_q0_raises(rig_name: str, rigs) -> None:
    r = rigs[rig_name]
    for value in (np.nan, np.inf):
        q0 = r.model.start_state()
        q0[-1] = value
        with pytest.raises(ValueError, match=r"non-finite"):
            Tracker(r.model, r.cameras, q0)
        trk = Tracker(r.model, r.cameras, r.model.start_state())
        with pytest.raises(ValueError, match=r"non-finite"):
            trk.reset(q0)
    with pytest.raises(ValueError, match=rf"\({r.model.n_states},\)"):
        Tracker(r.model, r.cameras, np.zeros(r.model.n_states + 1))
    with pytest.raises(ValueError, match=r"camera"):
        Tracker(r.model, [], r.model.start_state())


def _assert_lost_keeps_estimate(trk: Tracker, images, previous: np.ndarray) -> None:
    q = trk.update(images)
    assert q.dtype == np.float64 and q.shape == previous.shape
    assert np.isfinite(q).all()
    np.testing.assert_array_equal(q, previous)
    np.testing.assert_array_equal(trk.q, previous)
    rep = trk.report
    assert rep.lost
    assert sum(rep.links_found) == 0 and sum(rep.tips_found) == 0
    assert rep.residual_rms == 0.0 and rep.confidence == 0.0  # documented: 0 when no feature was found
    assert np.isfinite(rep.step_norm) and rep.iterations == 0


@pytest.mark.parametrize("rig_name", digiteyes_env.RIG_NAMES)
def test_black_and_empty_images_are_lost_and_keep_the_estimate(rig_name: str, rigs) -> None:
    r = rigs[rig_name]
    model = r.model
    seq = smooth_sequence(model, 4, seed=2, amplitude=0.05, palm_amplitude=0.02, rotation_amplitude=0.03)
    trk = Tracker(model, r.cameras, seq[0])
    for q in seq:
        trk.update(r.render(q))
        assert not trk.report.lost
    previous = trk.q.copy()
    shape = (r.cameras[0].height, r.cameras[0].width)
    black = [np.zeros(shape, np.uint8) for _ in r.cameras]
    for _ in range(3):
        _assert_lost_keeps_estimate(trk, black, previous)
    # An empty scene: the background level with sensor noise, no hand.
    rng = np.random.default_rng(0)
    backgrounds = [float(np.median(im)) for im in r.render(seq[-1])]
    empty = [np.clip(np.rint(rng.normal(bg, 2.0, shape)), 0, 255).astype(np.uint8) for bg in backgrounds]
    _assert_lost_keeps_estimate(trk, empty, previous)
    # The hand comes back where it was left: tracked again.
    q = trk.update(r.render(seq[-1]))
    assert not trk.report.lost, trk.report
    assert np.isfinite(q).all()


@pytest.mark.parametrize("rig_name", digiteyes_env.RIG_NAMES)
def test_hand_moved_out_of_place_is_lost_and_finite(rig_name: str, rigs) -> None:
    """The hand jumps far from the prediction (out of view, or far across it): without the
    global search, lost, finite, inside the limits; with it (the default), the mouse hand,
    still in view, is found again at once."""
    r = rigs[rig_name]
    model = r.model
    q0 = model.start_state()
    far = q0.copy()
    if model.palm == "free":
        far[model.state_index("palm_x")] = model.lower[model.state_index("palm_x")]
        far[model.state_index("palm_z")] = model.upper[model.state_index("palm_z")]
        far[model.state_index("palm_y")] = model.lower[model.state_index("palm_y")]
    else:
        far[model.state_index("palm_x")] = model.upper[model.state_index("palm_x")]
        far[model.state_index("palm_z")] = model.lower[model.state_index("palm_z")]
    trk = Tracker(model, r.cameras, q0, dataclasses.replace(r.tracker_config, acquire=None))
    images = r.render(far)
    for _ in range(3):
        q = trk.update(images)
        assert trk.report.lost and not trk.report.reacquired, trk.report
        assert np.isfinite(q).all()
        assert np.all(q >= model.lower - 1e-12) and np.all(q <= model.upper + 1e-12)
    if rig_name == "full-mono":  # out of view altogether: nothing measured, estimate kept
        np.testing.assert_array_equal(q, model.clip(q0))
    if rig_name == "mouse":
        trk = Tracker(model, r.cameras, q0, r.tracker_config)
        q = trk.update(images)
        assert trk.report.reacquired and not trk.report.lost, trk.report
        assert np.abs(q[:2] - far[:2]).max() < 0.002


# ---------------------------------------------------------------------- determinism
@pytest.mark.parametrize("rig_name", digiteyes_env.RIG_NAMES)
def test_tracking_is_deterministic_and_reset_restarts(rig_name: str) -> None:
    r = digiteyes_env.rig(rig_name, noise_sigma=2.0, seed=31)
    twin = digiteyes_env.rig(rig_name, noise_sigma=2.0, seed=31)
    try:
        model = r.model
        seq = smooth_sequence(model, 25, seed=4, amplitude=0.1, palm_amplitude=0.05, rotation_amplitude=0.05)
        frames = [r.render(q) for q in seq]
        # Seeded sensor noise: a second rig with the same seed renders the same images.
        for a, b in zip(frames, (twin.render(q) for q in seq), strict=True):
            for x, y in zip(a, b, strict=True):
                np.testing.assert_array_equal(x, y)

        def track(trk: Tracker) -> tuple[np.ndarray, list[dict]]:
            out, reports = [], []
            for images in frames:
                out.append(trk.update([im.copy() for im in images]))
                reports.append(trk.report.as_dict())
            return np.array(out), reports

        first, rep1 = track(Tracker(model, r.cameras, seq[0]))
        second, rep2 = track(Tracker(model, r.cameras, seq[0]))
        np.testing.assert_array_equal(first, second)
        assert rep1 == rep2 or _reports_equal_with_nan(rep1, rep2)
        assert np.abs(first[-1] - first[0]).max() > 0  # it did track the motion

        trk = Tracker(model, r.cameras, seq[0])
        track(trk)
        assert trk.frame == len(frames)
        trk.reset(seq[0])
        assert trk.frame == 0 and trk.report is None
        np.testing.assert_array_equal(trk.q, model.clip(seq[0]))
        again, rep3 = track(trk)
        np.testing.assert_array_equal(again, first)
        assert _reports_equal_with_nan(rep1, rep3)
    finally:
        r.close()
        twin.close()


def _reports_equal_with_nan(a: list[dict], b: list[dict]) -> bool:
    def norm(d: dict) -> dict:
        return {k: ("nan" if isinstance(v, float) and np.isnan(v) else v) for k, v in d.items()}

    return [norm(x) for x in a] == [norm(x) for x in b]


# ---------------------------------------------------------------------- limits
@pytest.mark.parametrize("rig_name", digiteyes_env.RIG_NAMES)
def test_update_keeps_states_in_limits_and_unit_quaternion(rig_name: str, rigs) -> None:
    r = rigs[rig_name]
    model = r.model
    # A wide motion: many joints are driven to (and clipped at) their limits.
    seq = smooth_sequence(
        model, 20, seed=9, amplitude=0.6, palm_amplitude=0.1, rotation_amplitude=0.3, periods=(12.0, 30.0)
    )
    at_limit = (np.isclose(seq, model.lower) | np.isclose(seq, model.upper))[:, model.n_palm_states :]
    assert at_limit.any(), "the sequence should touch some joint limits"
    q0 = seq[0].copy()
    if model.palm == "free":
        q0[:4] *= 1.7  # a non-unit starting quaternion is normalised (HandModel.clip)
    trk = Tracker(model, r.cameras, q0)
    np.testing.assert_allclose(trk.q, model.clip(q0), atol=0)
    for q_true in seq:
        q = trk.update(r.render(q_true))
        assert np.isfinite(q).all()
        assert np.all(q >= model.lower) and np.all(q <= model.upper), [
            model.state_names[i] for i in np.flatnonzero((q < model.lower) | (q > model.upper))
        ]
        if model.palm == "free":
            assert abs(np.linalg.norm(q[:4]) - 1.0) < 1e-12
        rep = trk.report
        assert rep.iterations <= trk.config.iterations * (trk.config.detection_passes + trk.config.max_refinements)
        assert rep.features_expected >= 0 and np.isfinite(rep.step_norm)
        assert len(rep.links_found) == len(r.cameras) == len(rep.tips_found)


@pytest.mark.parametrize("rig_name", ["mouse", "full-stereo"])
def test_fused_projection_equals_the_camera_model(rig_name: str) -> None:
    """The tracker's inner-loop projection is Camera.project and Camera.pixel_jacobian fused."""
    from tracker.tracker import _project

    r = digiteyes_env.rig(rig_name)
    model = r.model
    q = model.start_state()
    pose = model.forward(q)
    points = model.tips(pose)
    dp = model.point_jacobian(q, pose, np.arange(len(model.chains)), model.tip_frame, points)
    for cam in r.cameras:
        uv, duv = _project(cam, points, dp)
        np.testing.assert_allclose(uv, cam.project(points), rtol=0, atol=1e-9)
        np.testing.assert_allclose(duv, cam.pixel_jacobian(cam.to_camera(points), dp), rtol=1e-12, atol=1e-9)


def test_palm_crowding_distances_are_each_points_from_each_segment_of_its_image() -> None:
    """`_measure_palm`'s distances are the plain point-to-segment distances of each point from
    the segments of its own image, a segment of no length (an edge seen end-on) included."""
    from tracker.occlusion import point_segment_distance
    from tracker.tracker import _segment_distances

    rng = np.random.default_rng(5)
    points, image = rng.uniform(0, 200, size=(40, 2)), np.sort(rng.integers(0, 2, size=40))
    start, end = rng.uniform(0, 200, size=(2, 27, 2)), rng.uniform(0, 200, size=(2, 27, 2))
    end[:, 3] = start[:, 3]
    distance = _segment_distances(points, image, start.transpose(0, 2, 1), (end - start).transpose(0, 2, 1))
    assert distance.shape == (40, 27) and 0 < image.sum() < 40
    expected = point_segment_distance(points[:, None], start[image], end[image])
    np.testing.assert_allclose(distance, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(distance[:, 3], np.linalg.norm(points - start[image, 3], axis=1), rtol=0, atol=1e-9)


@pytest.mark.parametrize("rig_name", ["mouse", "full-stereo"])
def test_public_stabiliser_and_clip(rig_name: str, rigs) -> None:
    """What a batch fit on the tracker's residuals (calibration) reads: S of eq. 1 from the
    config (a copy, so the tracker cannot be changed through it) and the tracker's clip."""
    r = rigs[rig_name]
    cfg = TrackerConfig(stabiliser_angle=7.0, stabiliser_translation=900.0, stabiliser_quaternion=33.0)
    trk = Tracker(r.model, r.cameras, r.model.start_state(), cfg)
    s = np.diag(trk.stabiliser)
    assert s.shape == (r.model.n_states,)
    palm = r.model.n_palm_states
    expected_palm = [33.0] * 4 + [900.0] * 3 if r.model.palm == "free" else [900.0, 900.0, 7.0]
    np.testing.assert_array_equal(s[:palm], expected_palm)
    np.testing.assert_array_equal(s[palm:], 7.0)
    trk.stabiliser[0, 0] = -1.0
    assert trk.stabiliser[0, 0] > 0
    q = r.model.start_state() + 5.0  # far outside the joint limits
    if r.model.palm == "free":
        q[:4] = (2.0, 0.0, 0.0, 0.0)
    np.testing.assert_allclose(trk.clip(q), r.model.clip(q), atol=1e-12)


@pytest.mark.parametrize(("palm", "index", "polished"), [(0.94, 1.0, False), (1.0, 0.94, True), (0.94, 0.96, False)])
def test_the_polish_answers_the_fingers_not_the_palm(rigs, palm: float, index: float, polished: bool) -> None:
    # The mouse rig polishes below 0.95: a frame whose index verifies below it is refined by
    # more passes; a palm outline short of it with the index in place is not (the fit places
    # the palm only through the fingers' bases). The little finger is not decisive there.
    rig = rigs["mouse"]
    model = rig.model
    assert rig.tracker_config.polish_below == 0.95
    q = model.start_state()
    images = rig.render(q)
    # (The little finger's search, `refind_fingers`, refines too: off here, the polish alone counted.)
    trk = Tracker(model, rig.cameras, q, dataclasses.replace(rig.tracker_config, refind_fingers=()))
    support = dict.fromkeys(model.chain_names, 1.0) | {"index": index, "little": 0.5}
    evidence = Verification(confidence=min(palm, index), support=min(palm, index), palm_support=palm,
                            finger_support=support, finger_judged=dict.fromkeys(model.chain_names, True), samples=100)
    trk.verifier.verify = lambda frames, state: evidence
    refined = []
    refine = trk._refine
    trk._refine = lambda *args, **kw: refined.append(1) or refine(*args, **kw)
    trk.update(images)
    assert not trk.report.lost and bool(refined) == polished


# ---------------------------------------------------------------------- the palm's silhouette edges
def _least_squares_palm_mm(rig, config: TrackerConfig, q: np.ndarray) -> float:
    """Palm position error (mm) of the fit's least-squares minimum on the features measured
    at the true state q (frozen; the Gauss-Newton step iterated to convergence)."""
    trk = Tracker(rig.model, rig.cameras, q, config)
    measured, _ = trk.measure(trk.check_images(rig.render(q)), q, remember=False)
    x = q.copy()
    for _ in range(30):
        solved = trk._gauss_newton_step(x, measured)
        assert solved is not None
        x = trk.clip(x - solved[0])
    return 1000 * float(np.linalg.norm(x[4:7] - q[4:7]))


def test_palm_edges_pin_the_full_stereo_palm(rigs) -> None:
    """With the palm box's silhouette edges in the fit (the rig's `palm_edge_weight`), the
    least-squares minimum of noise-free features measured at the truth keeps the palm within
    0.5 mm on 10 random static poses (0.08-0.39 mm measured); placed through the fingers'
    bases alone, with the fingers' features masked as before the masks of bent and
    interpenetrating fingers (`OcclusionConfig.neighbours`, `interpenetrating`, which mend
    some of the bases' bias), it lies
    2.8-6.2 mm off on 4 of them (RESULTS.md, "The palm's outline in the fit")."""
    from digiteyes_env import hard_cases

    rig = rigs["full-stereo"]
    assert rig.tracker_config.palm_edge_weight > 0
    without = dataclasses.replace(rig.tracker_config, palm_edge_weight=0.0, occlusion=dataclasses.replace(
        rig.tracker_config.occlusion, neighbours=False, interpenetrating=False))
    poses = hard_cases.static_poses(rig, 10, seed=2024)
    fitted = [_least_squares_palm_mm(rig, rig.tracker_config, q) for q in poses]
    fingers_only = [_least_squares_palm_mm(rig, without, q) for q in poses]
    assert max(fitted) <= 0.5, [round(e, 2) for e in fitted]
    assert sum(e > 2.0 for e in fingers_only) >= 3, [round(e, 2) for e in fingers_only]


def test_palm_edge_settings_are_checked_and_shape_residuals_refuse_them(rigs) -> None:
    for bad in ({"palm_edge_weight": -1.0}, {"palm_edge_samples": 0}, {"palm_edge_samples": 3},
                {"palm_edge_reach": 1}):
        with pytest.raises(ValueError):
            TrackerConfig(**bad)
    assert rigs["full-stereo"].tracker_config.palm_edge_weight > 0
    assert rigs["full-stereo"].tracker_config.without_extensions().palm_edge_weight == 0.0
    rig = rigs["full-stereo"]
    q = rig.model.start_state()
    trk = Tracker(rig.model, rig.cameras, q, rig.tracker_config)
    measured, _ = trk.measure(trk.check_images(rig.render(q)), q)
    assert sum(len(m.palm_edge) for m in measured) > 0
    with pytest.raises(ValueError, match="palm box's shape"):
        trk.residuals(q, measured, with_shape=True)


# ---------------------------------------------------------------------- the tip's measured radius
def _index_tip_shortfall_px(rig, config: TrackerConfig, poses: np.ndarray) -> float:
    """Median, over `poses`, of how far (pixels) the index tip measured at the true state lies
    beyond its true projection along the distal link's image direction (negative: short)."""
    cam, model, along = rig.cameras[0], rig.model, []
    for q in poses:
        trk = Tracker(model, rig.cameras, q, config)
        measured = trk.measure(trk.check_images(rig.render(q)), q, remember=False)[0][0]
        if 0 not in measured.tip_chain:
            continue
        pose = model.forward(q)
        start, end = cam.project(model.link_segments(pose)[model.tip_link[0]])
        tip = measured.tip_point[list(measured.tip_chain).index(0)]
        along.append((tip - cam.project(model.tips(pose))[0]) @ (end - start) / np.linalg.norm(end - start))
    assert len(along) >= 0.9 * len(poses), len(along)
    return float(np.median(along))


def test_the_mouse_tip_is_one_measured_radius_back_from_its_boundary(rigs) -> None:
    """A shaded finger's edges lie inside its silhouette (its measured widths fall ~0.4 px short
    of the model's): a tip centre one model radius back from its measured boundary lies short
    along the finger, which the mouse's single view trades against the index's flexions. One
    measured radius back (`FeatureConfig.tip_measured_radius`, the mouse rig) it lies nearer.
    Noiseless renders at 100 random static poses (pose seed 11), the index tip measured at the
    truth: median -0.13 px with it, -0.33 px without (seeds 2024 / 5: -0.15 / -0.16 against
    -0.33 / -0.34). (+0.02 and -0.15 while the tip's boundary was expected one projected radius
    out: the tips near the image's sides, whose spheres' images reach farther, lay long and
    offset the shading; `test_a_perspective_tip_lies_where_its_spheres_image_ends`.)"""
    from digiteyes_env import hard_cases

    rig = rigs["mouse"]
    assert rig.tracker_config.features.tip_measured_radius
    assert not rig.tracker_config.without_extensions().features.tip_measured_radius
    poses = hard_cases.static_poses(rig, 100, seed=11)
    model_radius = dataclasses.replace(rig.tracker_config, features=dataclasses.replace(
        rig.tracker_config.features, tip_measured_radius=False))
    measured = _index_tip_shortfall_px(rig, rig.tracker_config, poses)
    assert abs(measured) <= 0.16
    assert measured - _index_tip_shortfall_px(rig, model_radius, poses) >= 0.15


def _ray_sphere_extent(cam, centre: np.ndarray, radius: float, direction: np.ndarray) -> float:
    """How far (pixels) from the image of `centre` along the image `direction` (unit) the pixels
    whose rays meet the sphere reach: by bisection on the rays themselves."""
    in_cam = cam.cam_from_world[:3, :3] @ centre + cam.cam_from_world[:3, 3]
    start = cam.project(centre[None])[0]
    low, high = 0.0, 100.0
    for _ in range(60):
        middle = 0.5 * (low + high)
        u, v = start + middle * direction
        ray = np.array([(u - cam.u0) / cam.alpha_u, (v - cam.v0) / cam.alpha_v, 1.0])
        hits = np.linalg.norm(np.cross(in_cam, ray)) <= radius * np.linalg.norm(ray)
        low, high = (middle, high) if hits else (low, middle)
    return low


def test_a_perspective_tip_lies_where_its_spheres_image_ends(rigs) -> None:
    """Off a perspective camera's axis a fingertip's sphere projects as an ellipse stretched
    away from the image centre, so along a finger pointing outwards its image reaches farther
    than one projected radius (alpha r / Z): 0.3-0.5 px farther on a third of the mouse's random
    poses. The tip's boundary is expected where the sphere's image ends along the finger
    (`FeatureConfig.tip_sphere_extent`), which the rays that touch the sphere pin, and the tip measured at the
    truth lies as far off whether its sphere's image is stretched or not. Noiseless renders,
    pose seed 11, the index tip: median -0.10 px on the poses stretched more than 0.3 px, -0.18
    px on those stretched less than 0.1 px (seeds 2024 / 5: -0.11 / -0.14 against -0.17 /
    -0.17); one projected radius out the stretched ones lay +0.29 px long against -0.10 (seed
    226's return in view, `hard_cases.out_of_view`: the index tip 0.8 px long, held 1.8-2.1 mm
    off from the truth by the palm's turn against the index's flexion)."""
    from digiteyes_env import hard_cases

    rig = rigs["mouse"]
    cam, model = rig.cameras[0], rig.model
    assert rig.tracker_config.features.tip_sphere_extent
    assert not rig.tracker_config.without_extensions().features.tip_sphere_extent
    trk = Tracker(model, rig.cameras, model.start_state(), rig.tracker_config)
    offsets, stretched = [], []
    for q in hard_cases.static_poses(rig, 100, seed=11):
        pose = model.forward(q)
        segments, tips = model.link_segments(pose), model.tips(pose)
        _, _, _, tip_uv, tip_hw, _, _ = trk._predict(np.concatenate([segments.reshape(-1, 3), tips]), cam)
        start, end = cam.project(segments[model.tip_link[0]])
        direction = (end - start) / np.linalg.norm(end - start)
        radius = model.link_radius[model.tip_link[0]]
        extent = _ray_sphere_extent(cam, tips[0], radius, direction)
        assert abs(tip_hw[0] - extent) <= 0.01  # the prediction is the sphere's image
        measured = trk.measure(trk.check_images(rig.render(q)), q, remember=False)[0][0]
        if 0 in measured.tip_chain:
            tip = measured.tip_point[list(measured.tip_chain).index(0)]
            offsets.append((tip - tip_uv[0]) @ direction)
            depth = (cam.cam_from_world[:3, :3] @ tips[0] + cam.cam_from_world[:3, 3])[2]
            stretched.append(extent - radius * cam.alpha_u / depth)
    offsets, stretched = np.array(offsets), np.array(stretched)
    assert len(offsets) >= 90 and (stretched > 0.3).sum() >= 15 and (stretched < 0.1).sum() >= 15
    assert abs(np.median(offsets[stretched > 0.3]) - np.median(offsets[stretched < 0.1])) <= 0.15
    # Without it (the 1994 tracker), and in an orthographic view whatever the setting (its spheres
    # project as circles): one projected radius.
    q = model.start_state()
    pose = model.forward(q)
    trk = Tracker(model, rig.cameras, q, rig.tracker_config.without_extensions())
    tip_hw = trk._predict(np.concatenate([model.link_segments(pose).reshape(-1, 3), model.tips(pose)]), cam)[4]
    depth = model.tips(pose) @ cam.cam_from_world[2, :3] + cam.cam_from_world[2, 3]
    assert np.allclose(tip_hw, model.link_radius[model.tip_link] * cam.alpha_u / depth)
    stereo = rigs["full-stereo"]
    q = stereo.model.start_state()
    pose = stereo.model.forward(q)
    config = dataclasses.replace(stereo.tracker_config, features=dataclasses.replace(
        stereo.tracker_config.features, tip_sphere_extent=True))
    trk = Tracker(stereo.model, stereo.cameras, q, config)
    tip_hw = trk._predict(np.concatenate([stereo.model.link_segments(pose).reshape(-1, 3),
                                          stereo.model.tips(pose)]), stereo.cameras[0])[4]
    assert np.allclose(tip_hw, stereo.model.link_radius[stereo.model.tip_link] * stereo.cameras[0].alpha_u)


def test_the_mouse_holds_seed_226s_return_from_the_truth() -> None:
    """Seed 226's return in view (`hard_cases.out_of_view`: the index raised, its tip near the
    image's side) held from the true state: within 1 mm of index tip height every frame (0.15-0.5
    mm); with the tip's boundary expected one projected radius out, the index tip measured 0.8
    px long and the fit held the pose 1.8-2.1 mm off (palm_ry -0.014, index MCP +0.03 rad)."""
    from digiteyes_env import hard_cases
    from digiteyes_env.accuracy import NOISE_SIGMA

    rig = digiteyes_env.rig("mouse", noise_sigma=NOISE_SIGMA, seed=20_226)
    try:
        rng = np.random.default_rng(226)
        rng.normal(size=2)  # (the case's direction of leaving, drawn first)
        q = hard_cases.respect_table(rig.model, rig.model.sample_state(rng, margin=0.05))
        trk = Tracker(rig.model, rig.cameras, q, rig.tracker_config)
        tips = [hard_cases.errors(rig.model, rig.model, trk.update(rig.render(q)), q)[0] for _ in range(6)]
    finally:
        rig.close()
    assert max(tips) <= 1.0, tips


def test_tip_radius_shortfall_is_each_fingers_median_of_its_measured_links(rigs) -> None:
    """Per finger: the median of (model half width - measured width / 2) over the samples of
    its links with a measured line; 0 where its last link has no line or too few widths."""
    rig = rigs["mouse"]
    model = rig.model
    trk = Tracker(model, rig.cameras, model.start_state(), rig.tracker_config)
    s = rig.tracker_config.features.samples_per_link
    half_width = np.full(model.n_links, 8.0)
    width = np.full((model.n_links, s), 15.0)  # 0.5 px short on every link
    index, little, thumb = (np.flatnonzero(model.link_chain == c) for c in range(3))
    width[index[0]] = 14.0  # 1 px short on the index's proximal link
    width[index[1], :3] = np.nan  # not measured there
    width[little[0]] = 10.0  # a wrong edge, on an unmeasured link: ignored
    found = np.ones(model.n_links, dtype=bool)
    found[little[0]] = False
    found[thumb[-1]] = False  # no line on the thumb's last link: its tip keeps the model radius
    shortfall = trk._tip_radius_shortfall(width, half_width, found)
    # The index's 3 s - 3 samples: s at 1.0, more at 0.5 (the median); the little's unmeasured link left out.
    assert shortfall[0] == pytest.approx(0.5)
    assert shortfall[1] == pytest.approx(0.5)
    assert shortfall[2] == 0.0
    few = np.full((model.n_links, s), np.nan)
    few[index[-1], :3] = 15.0  # fewer than min_edge_pairs widths
    assert trk._tip_radius_shortfall(few, half_width, np.ones(model.n_links, dtype=bool))[0] == 0.0


@pytest.mark.parametrize("rig_name", ["mouse", "full-stereo"])
def test_a_mirrored_camera_tracks_as_the_unmirrored_one(rig_name: str, rigs) -> None:
    """A camera with alpha_u < 0 (a mirrored image, which `Camera` accepts) sees the same hand at
    the same size: the tracker predicts the same widths and tip extents (mirrored in u), and on a
    short smooth motion, its images mirrored, tracks what the unmirrored tracker tracks (it used
    to take the signed alpha as a length: negative half widths, an IndexError in the edge search)."""
    rig = rigs[rig_name]
    model = rig.model
    mirrored = [dataclasses.replace(cam, alpha_u=-cam.alpha_u, u0=cam.width - 1 - cam.u0) for cam in rig.cameras]
    states = smooth_sequence(model, 20, seed=3)
    plain = Tracker(model, rig.cameras, states[0], rig.tracker_config)
    mirror = Tracker(model, mirrored, states[0], rig.tracker_config)
    pose = model.forward(states[5])
    points = np.concatenate([model.link_segments(pose).reshape(-1, 3), model.tips(pose)])
    for cam, flipped in zip(rig.cameras, mirrored, strict=True):
        expected, got = plain._predict(points, cam), mirror._predict(points, flipped)
        np.testing.assert_allclose(got[2], expected[2], rtol=1e-9)  # link half widths
        np.testing.assert_allclose(got[4], expected[4], rtol=1e-9)  # tip extents
        np.testing.assert_allclose(cam.width - 1 - got[3][:, 0], expected[3][:, 0], atol=1e-9)
    errors = {"plain": [], "mirrored": []}
    for q in states:
        images = rig.render(q)
        truth = np.stack(list(model.fingertips(q).values()))
        for name, trk, views in (("plain", plain, images),
                                 ("mirrored", mirror, [np.ascontiguousarray(image[:, ::-1]) for image in images])):
            estimate = trk.update(views)
            assert not trk.report.lost, (name, trk.report.confidence)
            errors[name].append(1000 * np.linalg.norm(np.stack(list(model.fingertips(estimate).values())) - truth,
                                                      axis=1).max())
    plain_mm, mirrored_mm = np.array(errors["plain"]), np.array(errors["mirrored"])
    # mm: the fits differ where the renderer's pixels do (measured: full-stereo worst 1.80 / 1.64,
    # means 0.66 / 0.60; the mouse alike).
    assert mirrored_mm.max() <= plain_mm.max() + 0.5 and mirrored_mm.mean() <= plain_mm.mean() + 0.2, (
        plain_mm.round(2), mirrored_mm.round(2))


def test_a_mirrored_camera_finds_the_hand_with_no_start_state(rigs) -> None:
    """The global search (`q0=None`) through a mirrored camera draws its silhouettes at the hand's
    size too: on the mouse's first static poses of pose seed 5, it finds what the unmirrored
    search finds, within 2 mm (index tip height and palm) in 5 frames."""
    from digiteyes_env import hard_cases

    rig = rigs["mouse"]
    model = rig.model
    mirrored = [dataclasses.replace(cam, alpha_u=-cam.alpha_u, u0=cam.width - 1 - cam.u0) for cam in rig.cameras]
    found = {"plain": 0, "mirrored": 0}
    for q in hard_cases.static_poses(rig, 4, seed=5):
        images = rig.render(q)
        for name, cams, views in (("plain", rig.cameras, images),
                                  ("mirrored", mirrored, [np.ascontiguousarray(image[:, ::-1]) for image in images])):
            trk = Tracker(model, cams, None, rig.tracker_config)
            for _ in range(5):
                estimate = trk.update(views)
            found[name] += max(hard_cases.errors(model, model, estimate, q)) <= hard_cases.GOOD_MM
    assert found["plain"] >= 3 and found["mirrored"] >= found["plain"], found
