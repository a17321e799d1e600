"""Occlusion predicted by the model, fast motion and hand speed per camera rate (the
protocols of `digiteyes_env.stress`; bars of the occlusion and fast-motion issue)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import digiteyes_env
from digiteyes_env.motion import crossing_sequence, reach_sequence, smooth_sequence
from digiteyes_env.stress import (
    CROSSING,
    FAST_BARS,
    FAST_MOTIONS,
    OCCLUSION_BARS,
    largest_tracked,
    measure_fast,
    measure_overlap,
    speed_condition,
)
from tracker import Camera, Tracker
from tracker import occlusion as occlusion_module
from tracker import tracker as tracker_module
from tracker.features import detect_features
from tracker.occlusion import OcclusionConfig, OcclusionMap, predict_occlusion, predict_occlusions


@pytest.fixture(scope="module")
def crossing() -> dict:
    """The mouse rig at the crossing pose: the lifted index across the little finger."""
    rig = digiteyes_env.rig("mouse", noise_sigma=2.0, seed=3)
    model = rig.model
    q = crossing_sequence(model, 300, seed=0, **CROSSING)[150]
    trk = Tracker(model, rig.cameras, q, rig.tracker_config)
    pose = model.forward(q)
    segments = model.link_segments(pose)
    points = np.concatenate([segments.reshape(-1, 3), model.tips(pose)])
    cam = rig.cameras[0]
    start, end, hw, tip_uv, tip_hw, _, _ = trk._predict(points, cam)
    occlusion = predict_occlusion(model, segments, cam, start, end, hw, trk.config.occlusion)
    image = rig.render(q)[0]
    rig.close()
    return {"model": model, "q": q, "cam": cam, "start": start, "end": end, "hw": hw, "tip_uv": tip_uv,
            "tip_hw": tip_hw, "occlusion": occlusion, "image": image, "trk": trk, "segments": segments}


def _link(model, name: str) -> int:
    return model.link_names.index(name)


def test_occlusion_order_is_the_depth_order(crossing) -> None:
    model, occ, cam, segments = crossing["model"], crossing["occlusion"], crossing["cam"], crossing["segments"]
    pairs = set(zip(occ.hidden.tolist(), occ.occluder.tolist(), strict=True))
    assert (_link(model, "little_distal"), _link(model, "index_distal")) in pairs, pairs
    # Every predicted order agrees with the depths where the two axes pass closest in the image.
    for hidden, front in pairs:
        depth = cam.to_camera(segments[[hidden, front]].reshape(-1, 3))[:, 2].reshape(2, 2).mean(axis=1)
        assert depth[1] < depth[0] + 0.02, (model.link_names[hidden], model.link_names[front], depth)
    # No pair of neighbouring links of one finger is ever ordered (they share a joint).
    for hidden, front in pairs:
        same_finger = model.link_chain[hidden] == model.link_chain[front]
        assert not (same_finger and abs(model.link_frame[hidden] - model.link_frame[front]) <= 1)


def test_a_link_behind_another_is_masked_and_the_front_one_keeps_its_features(crossing) -> None:
    c = crossing
    # The edge-pair-only detector: one-sided normals (`FeatureConfig.one_sided_links`, the rig's)
    # measure a hidden link's seen side (tests/test_one_sided_links.py).
    model, cfg = c["model"], dataclasses.replace(c["trk"].config.features, one_sided_links=False)
    last = model.tip_link
    tip_dir = c["end"][last] - c["start"][last]
    tip_dir /= np.linalg.norm(tip_dir, axis=1)[:, None]
    args = (c["image"], c["start"], c["end"], c["hw"], c["tip_uv"], tip_dir, c["tip_hw"], cfg)
    with_mask, _, _ = detect_features(*args, c["occlusion"])
    without, _, _ = detect_features(*args)
    hidden = _link(model, "little_distal")
    assert with_mask.visible[hidden] < c["trk"].config.occlusion.min_visible  # mostly behind the index
    assert not with_mask.found[hidden]  # contributes no feature

    def line_error(links, i: int) -> float:  # px, of the true axis' end points from the measured line
        return float(np.abs(np.array([c["start"][i], c["end"][i]]) @ links.normal[i] - links.rho[i]).max())

    for i in np.unique(c["occlusion"].occluder):  # the links in front: unmasked, measured where clean
        assert with_mask.visible[i] == 1.0, model.link_names[i]
        if with_mask.found[i]:
            assert line_error(with_mask, i) <= 1.0, model.link_names[i]
        if without.found[i] and line_error(without, i) <= 1.0:
            assert with_mask.found[i], model.link_names[i]
    assert without.visible.min() == 1.0  # no map: nothing is hidden


def test_an_edge_on_a_nearer_links_boundary_is_never_the_hidden_links() -> None:
    # Two crossing links in a 100 x 100 image: link 0 behind, link 1 in front.
    start, end = np.array([[10.0, 50.0], [50.0, 10.0]]), np.array([[90.0, 50.0], [50.0, 90.0]])
    radius = np.array([6.0, 5.0])
    occ = OcclusionMap(start, end, radius, hidden=np.array([0]), occluder=np.array([1]), tip_link=np.array([0, 1]),
                       config=OcclusionConfig(edge_band=2.0))
    angles = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    on_boundary = np.array([[50.0, 50.0]]) + np.c_[np.zeros(40) + 5.0 * np.cos(angles), 5.0 * np.sin(angles)]
    on_boundary = on_boundary[None]  # (1, 40, 2): points on the front link's outline (its middle)
    far = np.array([[[20.0, 50.0], [80.0, 50.0]]])  # on the hidden link, away from the front one
    assert occ.masked(on_boundary, np.array([0])).all()  # hidden link: never its edge
    assert not occ.masked(far, np.array([0])).any()
    # The front link's own boundary stays its own; the hidden link's outline beside it is masked.
    assert not occ.masked(on_boundary, np.array([1])).any()
    beside = np.array([[[40.0, 44.0], [60.0, 56.0]]])  # on link 0's outline, outside link 1's region
    assert occ.masked(beside, np.array([1])).all()


def test_one_pass_masks_equal_the_separate_ones(crossing) -> None:
    # The link detector's shortcut (its normals' offsets as the distances from their own
    # axis) and rows sharing an owner give the masks computed point by point.
    occ, model = crossing["occlusion"], crossing["model"]
    links = np.unique(np.concatenate([occ.hidden, occ.occluder]))
    offsets = np.linspace(-1.0, 1.0, 41) * (occ.radius[links, None] + 7.0)  # (l, k) pixels
    rows, own_distance, owner = [], [], []
    for i, off in zip(links, offsets, strict=True):
        axis = occ.end[i] - occ.start[i]
        normal = np.array([-axis[1], axis[0]]) / np.linalg.norm(axis)
        for f in (0.2, 0.5, 0.8):  # several rows of one link
            rows.append(occ.start[i] + f * axis + off[:, None] * normal)
            own_distance.append(np.abs(off))
            owner.append(i)
    points, owner = np.array(rows), np.array(owner)
    own_distance = np.array(own_distance)
    masked, crowded = occ.row_masks(points, owner)
    assert masked.any() and (~masked).any()
    shortcut = occ.row_masks(points, owner, np.where(np.arange(len(owner))[:, None] % 2 == 0, own_distance, np.nan))
    np.testing.assert_array_equal(shortcut[0], masked)
    np.testing.assert_array_equal(shortcut[1], crowded)
    for r in range(len(owner)):  # row by row, as the separate calls see them
        np.testing.assert_array_equal(occ.masked(points[r:r + 1], owner[r:r + 1])[0], masked[r])
        assert occ.crowded(points[r:r + 1], owner[r:r + 1])[0] == crowded[r]
    assert model.n_links == len(occ.radius)


def test_every_cameras_occlusion_in_one_pass_equals_camera_by_camera() -> None:
    # `predict_occlusions` (the rigs of several cameras) gives each camera the map
    # `predict_occlusion` gives it alone, bit for bit: orthographic and perspective cameras,
    # mixed, poses from the bench's smooth motion to random ones full of overlaps and fingers
    # behind the palm, and the rule's switches.
    rig = digiteyes_env.rig("full-stereo")
    model = rig.model
    perspective = [Camera.look_at("near", np.array([0.0, -0.05, 0.45]), np.zeros(3), width=640, height=480),
                   Camera.look_at("side", np.array([0.25, 0.3, 0.3]), np.array([0.0, 0.02, 0.0]),
                              width=640, height=480)]
    camera_sets = [rig.cameras, perspective, [rig.cameras[0], perspective[0], rig.cameras[1]]]
    configs = [OcclusionConfig(), OcclusionConfig(neighbours=True), OcclusionConfig(interpenetrating=False),
               OcclusionConfig(behind_palm=False)]
    trk = Tracker(model, rig.cameras, model.start_state(), rig.tracker_config)
    rng = np.random.default_rng(3)
    states = smooth_sequence(model, 40, seed=1, amplitude=0.16)
    pairs = behind = projected = 0
    for trial in range(60):
        q = model.clip(states[trial % len(states)] + rng.normal(size=model.n_states) * (0.05, 0.4, 1.0)[trial % 3])
        pose = model.forward(q)
        segments, corners = model.link_segments(pose), model.palm_corners(pose)
        points = np.concatenate([segments.reshape(-1, 3), model.tips(pose)])
        for cams in camera_sets:
            predictions = [trk._predict(points, cam) for cam in cams]
            links = [np.concatenate([p[k] for p in predictions]) for k in range(3)]
            for config in configs:
                together = predict_occlusions(model, segments, cams, *links, config, corners)
                for cam, p, occ in zip(cams, predictions, together, strict=True):
                    alone = predict_occlusion(model, segments, cam, p[0], p[1], p[2], config, corners)
                    for name in ("start", "end", "radius", "hidden", "occluder", "palm", "palm_links", "joined",
                                 "palm_pixels"):
                        np.testing.assert_array_equal(getattr(occ, name), getattr(alone, name), err_msg=name)
                    # The box's corners as the tracker's palm edges would project them (it takes these),
                    # where the palm's image is predicted (not: a corner behind the camera).
                    assert (alone.palm_pixels is None) == (alone.palm is None)
                    if alone.palm_pixels is not None:
                        np.testing.assert_array_equal(alone.palm_pixels, tracker_module._project(cam, corners, None)[0])
                        projected += 1
                    pairs += len(alone.hidden)
                    behind += len(alone.palm_links) > 5
    assert pairs > 1000 and behind > 50 and projected > 500, (pairs, behind, projected)  # the cases were met


def test_a_few_pairs_closest_points_equal_the_vectorised_ones(monkeypatch) -> None:
    # `_closest_points_3d` solves a frame's few pairs in Python floats: the same numbers as
    # its vectorised branch, parallel segments, points and nearly meeting axes included.
    rng = np.random.default_rng(0)
    for trial in range(600):
        n = int(rng.integers(1, occlusion_module._FEW_PAIRS + 1))
        p0, p1, q0, q1 = (rng.normal(size=(n, 3)) * 0.05 for _ in range(4))
        kind = trial % 4
        if kind == 1:
            q1 = q0 + (p1 - p0) * rng.normal()  # parallel
        elif kind == 2:
            p1 = p0.copy()  # a point
        elif kind == 3:
            q0 = p0 + 1e-9 * rng.normal(size=(n, 3))  # axes that nearly meet
        few = occlusion_module._closest_points_3d(p0, p1, q0, q1)
        with monkeypatch.context() as m:
            m.setattr(occlusion_module, "_FEW_PAIRS", 0)
            vectorised = occlusion_module._closest_points_3d(p0, p1, q0, q1)
        for a, b in zip(few, vectorised, strict=True):
            np.testing.assert_array_equal(a, b)


def test_the_thumbs_neighbouring_links_are_never_ordered() -> None:
    # The thumb's metacarpal and proximal links share the MCP joint but are two DH frames
    # apart (the MCP abduction frame carries no link): they overlap at the joint in every
    # image and must not be taken for one hiding the other.
    rig = digiteyes_env.rig("full-mono")
    model, cam = rig.model, rig.cameras[0]
    trk = Tracker(model, rig.cameras, model.start_state(), rig.tracker_config)
    metacarpal, proximal = _link(model, "thumb_metacarpal"), _link(model, "thumb_proximal")
    assert model.link_frame[proximal] - model.link_frame[metacarpal] == 2
    for q in smooth_sequence(model, 30, seed=4, amplitude=0.12)[::10]:
        pose = model.forward(q)
        segments = model.link_segments(pose)
        start, end, hw, *_ = trk._predict(np.concatenate([segments.reshape(-1, 3), model.tips(pose)]), cam)
        occ = predict_occlusion(model, segments, cam, start, end, hw, trk.config.occlusion)
        pairs = {frozenset(p) for p in zip(occ.hidden.tolist(), occ.occluder.tolist(), strict=True)}
        assert frozenset((metacarpal, proximal)) not in pairs


def test_occlusion_config_is_checked() -> None:
    with pytest.raises(ValueError, match="edge_band"):
        OcclusionConfig(edge_band=-1.0)
    with pytest.raises(ValueError, match="min_visible"):
        OcclusionConfig(min_visible=1.5)


def test_reach_sequence_peaks_exactly_and_sweeps_reverse_abruptly() -> None:
    model = digiteyes_env.rig("mouse").model
    for name, (amplitudes, peak, sweep) in FAST_MOTIONS.items():
        seq = reach_sequence(model, amplitudes, peak, sweep=sweep)
        first = model.state_index(next(iter(amplitudes)))
        steps = np.abs(np.diff(seq[:, first]))
        assert steps.max() == pytest.approx(peak, rel=1e-3), name
        assert np.all(seq >= model.lower - 1e-12) and np.all(seq <= model.upper + 1e-12)
    sweep = reach_sequence(model, {"palm_z": 0.03}, 0.015, sweep=True)
    velocity = np.diff(sweep[:, model.state_index("palm_z")])
    moving = velocity[np.abs(velocity) > 0]
    assert np.all(np.abs(moving) == pytest.approx(0.015))
    assert (np.diff(np.sign(moving)) != 0).sum() >= 4  # reversals from full speed to full speed
    with pytest.raises(ValueError, match="limits"):
        reach_sequence(model, {"palm_x": 0.2}, 0.01)


@pytest.mark.slow
@pytest.mark.parametrize("kind,seed", [("crossing", 0), ("smooth", 7)])
def test_index_tip_height_during_and_after_overlaps(kind: str, seed: int) -> None:
    row = measure_overlap(kind, seed)
    assert row["overlap_frames"] > 50, row
    assert row["during_mm"] <= OCCLUSION_BARS["during_mm"], row
    assert row["after_mm"] <= OCCLUSION_BARS["after_mm"], row


@pytest.mark.slow
def test_without_occlusion_prediction_the_crossing_fails() -> None:
    # The same crossing through the 1994 tracker (no global search either: with
    # `tracker.acquire`'s resets it gives 5.9 mm, still above the bar): the bars above are
    # the extension's doing.
    config = dataclasses.replace(digiteyes_env.rig("mouse").tracker_config.without_extensions(), acquire=None)
    row = measure_overlap("crossing", 0, config=config)
    assert row["during_mm"] > 2 * OCCLUSION_BARS["during_mm"], row
    # The occlusion prediction alone off, everything else on: still above the bar.
    config = digiteyes_env.rig("mouse").tracker_config
    row = measure_overlap("crossing", 0, config=dataclasses.replace(
        config, occlusion=dataclasses.replace(config.occlusion, enabled=False)))
    assert row["during_mm"] > OCCLUSION_BARS["during_mm"], row


@pytest.mark.slow
@pytest.mark.parametrize("name", list(FAST_MOTIONS))
def test_fast_motion_is_tracked(name: str) -> None:
    row = measure_fast(name, seed=0)
    assert row["meets_bars"], row


@pytest.mark.slow
def test_a_60_hz_camera_tracks_pointing_speed() -> None:
    row = speed_condition(60.0, 0.9)  # 15 mm and 0.15 rad per frame
    assert row["tracked"], row
    assert row["index_tip_height_rms_mm"] <= FAST_BARS["index_tip_height_rms_mm"]


def test_largest_tracked_stops_at_the_first_failure() -> None:
    rows = [{"camera_hz": hz, "palm_speed_m_s": v, "index_speed_rad_s": 10 * v, "tracked": ok}
            for hz, v, ok in ((10, 0.1, True), (10, 0.2, True), (10, 0.3, False), (10, 0.45, True),
                              (60, 0.1, False), (60, 0.2, True))]
    best = largest_tracked(rows)
    assert best[10] == {"palm_speed_m_s": 0.2, "index_speed_rad_s": 2.0}
    assert best[60]["palm_speed_m_s"] == 0.0
    with pytest.raises(ValueError, match="camera_hz"):
        speed_condition(0.0, 1.0)


def test_without_extensions_switches_everything_off() -> None:
    base = digiteyes_env.rig("mouse").tracker_config.without_extensions()
    assert not base.occlusion.enabled and base.features.motion_margin == 0.0
    assert not base.features.pairs_where_overlapping
    assert not (base.features.one_sided_links or base.features.one_sided_measured_width or base.features.joined_union)
    assert base.refine_motion == np.inf and base.hold_check_motion == np.inf and base.wide_search_found == 0.0
    assert base.polish_below == 0.0 and base.width_weight == 0.0 and base.refind_fingers == ()
    assert dataclasses.replace(base, occlusion=OcclusionConfig()).occlusion.enabled


def test_palm_masks_the_proximal_links_where_they_join_it() -> None:
    """At the mouse start pose the thumb's proximal link runs beside the palm's corner: its
    first normals, unmasked, pair the thumb's edge with the palm's, and the measured line is
    off by ~1 px at the true state; with the palm's image masked it is within 0.3 px."""
    rig = digiteyes_env.rig("mouse")
    model, q = rig.model, rig.model.start_state()
    image = rig.render(q)
    rig.close()
    thumb = _link(model, "thumb_proximal")
    worst = {}
    for palm in (False, True):
        config = dataclasses.replace(rig.tracker_config,
                                     occlusion=dataclasses.replace(rig.tracker_config.occlusion, palm=palm))
        trk = Tracker(model, rig.cameras, q, config)
        measured, _ = trk.measure(trk.check_images(image), q)
        residual, _ = trk.residuals(q, measured, with_jacobian=False)
        m = measured[0]
        assert thumb in m.link_index
        row = int(np.flatnonzero(m.link_index == thumb)[0]) * len(config.link_points)
        worst[palm] = float(np.abs(residual[row:row + len(config.link_points)]).max())
    assert worst[False] > 0.6 and worst[True] < 0.3, worst
    # The map: only proximal links are tested against the palm, and a sample on the palm is masked.
    pose = model.forward(q)
    segments = model.link_segments(pose)
    trk = Tracker(model, rig.cameras, q, rig.tracker_config)
    start, end, hw, *_ = trk._predict(np.concatenate([segments.reshape(-1, 3), model.tips(pose)]), rig.cameras[0])
    occ = predict_occlusion(model, segments, rig.cameras[0], start, end, hw, trk.config.occlusion,
                            model.palm_corners(pose))
    assert occ.masks and set(occ.palm_links.tolist()) == {
        _link(model, n) for n in ("index_proximal", "little_proximal", "thumb_proximal")}
    on_palm = rig.cameras[0].project(model.palm_corners(pose)).mean(axis=0)
    assert occ.masked(on_palm[None, None], occ.palm_links[:1])[0, 0]
    assert not occ.masked(on_palm[None, None], np.array([_link(model, "index_distal")]))[0, 0]


def _box_hides(corners: np.ndarray, point: np.ndarray, towards: np.ndarray) -> bool:
    """The palm box (8 corners, `BOX_CORNERS` order) crosses the line of sight from `point`
    along `towards` (to the camera): the slab test in the box's own axes."""
    centre = corners.mean(axis=0)
    edges = np.array([corners[4] - corners[0], corners[2] - corners[0], corners[1] - corners[0]])
    half = 0.5 * np.linalg.norm(edges, axis=1)
    axes = edges / (2 * half[:, None])
    p, d = axes @ (point - centre), axes @ towards
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (-half - p) / d, (half - p) / d
    near = np.where(d == 0, np.where(np.abs(p) <= half, -np.inf, np.inf), np.minimum(t0, t1)).max()
    far = np.where(d == 0, np.where(np.abs(p) <= half, np.inf, -np.inf), np.maximum(t0, t1)).min()
    return bool(near <= far and far > 0)


def test_links_the_palm_hides_take_its_mask() -> None:
    """A random static full-hand pose (full-stereo, static pose 16 of seed 2024) with fingers
    behind the palm in the top view: every link whose axis the palm box hides (a slab test
    on the box itself) takes the palm's mask, so it is not expected to be found; before, the
    inflated expectation made the tracker redo its first pass with the widest search on a
    static frame, which took other edges and threw the palm 42 mm off the truth."""
    from digiteyes_env import hard_cases

    rig = digiteyes_env.rig("full-stereo", noise_sigma=0.0, seed=9)
    model, q = rig.model, hard_cases.static_poses(rig, 20, seed=2024)[16]
    images = rig.render(q)
    rig.close()
    pose = model.forward(q)
    segments = model.link_segments(pose)
    corners = model.palm_corners(pose)
    config = rig.tracker_config
    trk = Tracker(model, rig.cameras, q, config)
    points = np.concatenate([segments.reshape(-1, 3), model.tips(pose)])
    extra = set()
    for cam in rig.cameras:
        start, end, hw, *_ = trk._predict(points, cam)
        occ = predict_occlusion(model, segments, cam, start, end, hw, config.occlusion, corners)
        towards = -cam.cam_from_world[2, :3]  # orthographic: against the viewing direction
        hidden = {i for i in range(model.n_links) for f in (0.18, 0.82)
                  if _box_hides(corners, (1 - f) * segments[i, 0] + f * segments[i, 1], towards)}
        assert hidden <= set(occ.palm_links.tolist()), (cam.name, hidden, occ.palm_links)
        extra |= hidden - {_link(model, n) for n in ("index_proximal", "middle_proximal", "ring_proximal",
                                                        "little_proximal", "thumb_metacarpal")}
    assert extra  # the pose has fingers behind the palm
    expected = {}
    for behind in (False, True):
        # Without the palm's own silhouette edges in the fit, which hold the palm here even
        # without the mask (checked last), nor the masks of bent and interpenetrating fingers:
        # the mask's effect alone.
        cfg = dataclasses.replace(config, palm_edge_weight=0.0, occlusion=dataclasses.replace(
            config.occlusion, behind_palm=behind, neighbours=False, interpenetrating=False))
        trk = Tracker(model, rig.cameras, q, cfg)
        expected[behind] = trk.measure(trk.check_images(images), q, remember=False)[1]
        trk.fit(images)
        palm_mm = hard_cases.errors(model, model, trk.q, q)[1]
        assert (palm_mm < 2.0) == behind, (behind, palm_mm)
    assert expected[True] < expected[False] - 4, expected
    assert config.palm_edge_weight > 0
    trk = Tracker(model, rig.cameras, q, dataclasses.replace(
        config, occlusion=dataclasses.replace(config.occlusion, behind_palm=False)))
    trk.fit(images)
    assert hard_cases.errors(model, model, trk.q, q)[1] < 2.0
