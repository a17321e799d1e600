"""The generated MJCF against the tracker's HandModel, projections against where MuJoCo draws,
and the rendered grey images (shape, contrast, sensor noise, seeds, image size)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

import digiteyes_env
from digiteyes_env.mjcf import hand_mjcf
from digiteyes_env.render import HandRenderer, mujoco
from digiteyes_env.rigs import native_size
from tracker import Camera, HandModel

NAMED_TAGS = ("body", "joint", "freejoint", "geom", "site", "camera", "light", "material", "key")
"""MJCF elements that MuJoCo lets us name; every one must be named."""


def _site_pairs(model: HandModel, pose) -> list[tuple[str, np.ndarray]]:
    """(MJCF site name, the tracker's position of it) for every joint centre and tip."""
    origins, tips = pose.origins, model.tips(pose)
    pairs = [("palm", pose.world_from_palm[:3, 3])]
    for c, chain in enumerate(model.chains):
        for j, joint in enumerate(chain.joints):
            pairs.append((f"{chain.name}_{joint.name}", origins[c, j]))
        pairs.append((f"{chain.name}_tip", tips[c]))
    return pairs


# ---------------------------------------------------------------------- MJCF vs HandModel
@pytest.mark.parametrize("rig_name", digiteyes_env.RIG_NAMES)
def test_mujoco_sites_match_forward_kinematics(rig_name: str, rigs) -> None:
    r = rigs[rig_name]
    model, renderer = r.model, r.renderer
    rng = np.random.default_rng(100 + digiteyes_env.RIG_NAMES.index(rig_name))
    worst = 0.0
    n_sites = 0
    for _ in range(300):
        q = model.sample_state(rng)
        renderer.set_state(q)
        pose = model.forward(q)
        pairs = _site_pairs(model, pose)
        n_sites = len(pairs)
        for name, expected in pairs:
            worst = max(worst, float(np.abs(renderer.site_position(name) - expected).max()))
    assert n_sites == 1 + sum(len(c.joints) + 1 for c in model.chains)
    assert worst < 1e-9, f"{rig_name}: MuJoCo sites differ from forward kinematics by up to {worst:.3g} m"


@pytest.mark.parametrize("rig_name", ["mouse", "full-mono"])
def test_mujoco_joints_geoms_and_qpos_match_model(rig_name: str, rigs, rng: np.random.Generator) -> None:
    """Joint axes, named joint values, link capsules and the palm box are the tracker's."""
    r = rigs[rig_name]
    model, renderer = r.model, r.renderer
    mj_model, mj_data = renderer.mj_model, renderer.mj_data
    for _ in range(30):
        q = model.sample_state(rng)
        renderer.set_state(q)
        pose = model.forward(q)
        for c, chain in enumerate(model.chains):
            for j, joint in enumerate(chain.joints):
                if not joint.actuated:
                    continue
                name = f"{chain.name}_{joint.name}"
                assert mj_data.joint(name).qpos[0] == pytest.approx(q[model.state_index(name)], abs=1e-15)
                np.testing.assert_allclose(mj_data.joint(name).xaxis, pose.axes[c, j], atol=1e-9)
                np.testing.assert_allclose(mj_data.joint(name).xanchor, pose.origins[c, j], atol=1e-9)
        if model.palm == "free":
            np.testing.assert_allclose(mj_data.joint("palm_free").qpos, np.r_[q[4:7], q[0:4]], atol=1e-15)
        else:
            for name in ("palm_x", "palm_z", "palm_ry"):
                assert mj_data.joint(name).qpos[0] == pytest.approx(q[model.state_index(name)], abs=1e-15)
        seg = model.link_segments(pose)
        for i, name in enumerate(model.link_names):
            geom_m, geom_d = mj_model.geom(name), mj_data.geom(name)
            assert geom_m.type[0] == mujoco.mjtGeom.mjGEOM_CAPSULE
            half = np.linalg.norm(seg[i, 1] - seg[i, 0]) / 2
            np.testing.assert_allclose(geom_m.size[:2], [model.link_radius[i], half], atol=1e-12)
            np.testing.assert_allclose(geom_d.xpos, seg[i].mean(axis=0), atol=1e-9)
            axis = (seg[i, 1] - seg[i, 0]) / (2 * half)
            assert abs(geom_d.xmat.reshape(3, 3)[:, 2] @ axis) == pytest.approx(1.0, abs=1e-9)
        palm = pose.world_from_palm
        np.testing.assert_allclose(mj_model.geom("palm").size, model.palm_half_extents, atol=1e-12)
        np.testing.assert_allclose(mj_data.geom("palm").xpos, palm[:3, :3] @ model.palm_center + palm[:3, 3], atol=1e-9)
        np.testing.assert_allclose(mj_data.geom("palm").xmat.reshape(3, 3), palm[:3, :3], atol=1e-9)


@pytest.mark.parametrize("rig_name", digiteyes_env.RIG_NAMES)
def test_mjcf_every_element_named(rig_name: str, rigs) -> None:
    r = rigs[rig_name]
    root = ET.fromstring(hand_mjcf(r.model, r.cameras, marker_radius=0.004))
    seen: dict[str, set[str]] = {}
    counts = {tag: 0 for tag in NAMED_TAGS}
    # Everything but <default> (whose children are templates, not elements).
    elements = [el for sec in root if sec.tag != "default" for el in sec.iter()]
    for el in elements:
        if el.tag not in NAMED_TAGS:
            continue
        counts[el.tag] += 1
        name = el.get("name")
        assert name, f"unnamed <{el.tag}> {el.attrib}"
        kind = "joint" if el.tag == "freejoint" else el.tag
        assert name not in seen.setdefault(kind, set()), f"duplicate {kind} name {name!r}"
        seen[kind].add(name)
    assert counts["camera"] == len(r.cameras)
    assert counts["light"] >= 1 and counts["key"] >= 1
    assert counts["site"] == 1 + sum(len(c.joints) + 1 for c in r.model.chains)
    # Every hand state is a MuJoCo joint of the same name (the free palm is one joint).
    joints = seen["joint"]
    for name in r.model.state_names[r.model.n_palm_states :]:
        assert name in joints
    assert {c.name for c in r.cameras} == seen["camera"]


@pytest.mark.parametrize("rig_name", digiteyes_env.RIG_NAMES)
def test_mjcf_compiles_and_steps_without_warnings(rig_name: str, rigs) -> None:
    r = rigs[rig_name]
    mj_model = mujoco.MjModel.from_xml_string(hand_mjcf(r.model, r.cameras, marker_radius=0.004))
    mj_data = mujoco.MjData(mj_model)
    mujoco.mj_resetDataKeyframe(mj_model, mj_data, mj_model.key("start").id)
    mujoco.mj_forward(mj_model, mj_data)
    counts = [int(w.number) for w in mj_data.warning]
    assert sum(counts) == 0, f"warnings after mj_forward: {counts}"
    for _ in range(100):
        mujoco.mj_step(mj_model, mj_data)
    counts = [int(w.number) for w in mj_data.warning]
    assert sum(counts) == 0, f"warnings after stepping: {counts}"
    assert np.all(np.isfinite(mj_data.qpos))


@pytest.mark.parametrize("rig_name", digiteyes_env.RIG_NAMES)
def test_keyframe_start_is_start_state(rig_name: str, rigs) -> None:
    r = rigs[rig_name]
    model, mj_model = r.model, r.renderer.mj_model
    mj_data = mujoco.MjData(mj_model)
    mujoco.mj_resetDataKeyframe(mj_model, mj_data, mj_model.key("start").id)
    mujoco.mj_kinematics(mj_model, mj_data)
    for name, expected in _site_pairs(model, model.forward(model.start_state())):
        np.testing.assert_allclose(mj_data.site(name).xpos, expected, atol=1e-9, err_msg=name)


@pytest.mark.parametrize("rig_name", digiteyes_env.RIG_NAMES)
def test_mujoco_cameras_placed_as_tracker_cameras(rig_name: str, rigs) -> None:
    r = rigs[rig_name]
    renderer = r.renderer
    renderer.set_state(r.model.start_state())
    for cam in r.cameras:
        wfc = cam.world_from_cam
        mj_cam = renderer.mj_data.cam(cam.name)
        np.testing.assert_allclose(mj_cam.xpos, wfc[:3, 3], atol=1e-9)
        # MuJoCo cameras look along -z with y up; ours look along +z with y down.
        np.testing.assert_allclose(mj_cam.xmat.reshape(3, 3), wfc[:3, :3] @ np.diag([1.0, -1.0, -1.0]), atol=1e-9)


# ---------------------------------------------------------------------- projection vs drawing
def _move_marker(renderer: HandRenderer, pos: np.ndarray) -> None:
    mocap = renderer.mj_model.body("marker").mocapid[0]
    renderer.mj_data.mocap_pos[mocap] = pos
    mujoco.mj_kinematics(renderer.mj_model, renderer.mj_data)
    mujoco.mj_camlight(renderer.mj_model, renderer.mj_data)


@pytest.mark.parametrize("rig_name", ["mouse", "full-stereo"])
def test_projection_matches_mujoco_drawing(rig_name: str) -> None:
    """A small black sphere's image centroid lies where Camera.project puts its centre."""
    base = digiteyes_env.rig(rig_name)
    model, cameras = base.model, base.cameras
    assert {c.projection for c in cameras} == {"mouse": {"perspective"}, "full-stereo": {"orthographic"}}[rig_name]
    radius = 0.004
    renderer = HandRenderer(model, cameras, marker_radius=radius)
    rng = np.random.default_rng(5)
    try:
        q = model.start_state()
        renderer.set_state(q)
        pose = model.forward(q)
        seg = model.link_segments(pose)
        top = float((seg[:, :, 1].max(axis=1) + model.link_radius).max())
        for k, cam in enumerate(cameras):
            # Reference: the marker far outside every view.
            right = cam.world_from_cam[:3, 0]
            away = cam.world_from_cam[:3, 3] + cam.world_from_cam[:3, 2] * 0.3 + 5.0 * right
            uv_away = cam.project(away)[0]
            assert not (0 <= uv_away[0] < cam.width and 0 <= uv_away[1] < cam.height)
            _move_marker(renderer, away)
            ref = renderer.render_current()[k].astype(int)
            hand = ref > 110
            assert hand.mean() > 0.02, "the hand is not in view"
            # Candidates: on the table away from the hand's image, and above the hand.
            grid = rng.uniform(-0.2, 0.25, size=(200, 2))
            table_pts = np.column_stack([grid[:, 0], np.full(len(grid), radius + 0.001), grid[:, 1]])
            chosen = []
            for p, (u, v) in zip(table_pts, cam.project(table_pts), strict=True):
                if not (15 <= u < cam.width - 15 and 15 <= v < cam.height - 15):
                    continue
                iu, iv = round(u), round(v)
                if hand[iv - 15 : iv + 16, iu - 15 : iu + 16].any():
                    continue
                chosen.append(p)
                if len(chosen) == 6:
                    break
            assert len(chosen) == 6
            for tip in model.tips(pose)[:2]:
                chosen.append(np.array([tip[0], top + 0.03, tip[2]]))
            chosen.append(np.r_[pose.world_from_palm[0, 3], top + 0.05, pose.world_from_palm[2, 3]])
            errors = []
            for p in chosen:
                _move_marker(renderer, p)
                img = renderer.render_current()[k].astype(int)
                mask = np.abs(img - ref) > 15
                rows, cols = np.nonzero(mask)
                predicted = cam.project(p)[0]
                depth = cam.to_camera(p)[0, 2]
                rho = cam.alpha_u * radius / (depth if cam.is_perspective else 1.0)
                area = np.pi * rho**2
                assert 0.7 * area < mask.sum() < 1.3 * area, f"marker blob {mask.sum()} px, expected ~{area:.1f}"
                centroid = np.array([cols.mean(), rows.mean()])
                # One compact blob around the centroid (nothing else changed in the image).
                assert np.hypot(cols - centroid[0], rows - centroid[1]).max() < rho + 2
                errors.append(np.linalg.norm(centroid - predicted))
            assert max(errors) < 0.5, f"{cam.name}: projection vs drawing errors (px) {np.round(errors, 3)}"
    finally:
        renderer.close()


# ---------------------------------------------------------------------- rendering
def _visible_tips(model: HandModel, cam: Camera, q: np.ndarray, margin: int = 4) -> np.ndarray:
    tips = np.array([t for t in model.fingertips(q).values() if t[1] > 0.005])
    if len(tips) == 0:
        return np.zeros((0, 2))
    uv = cam.project(tips)
    ok = cam.in_front(tips) & (uv[:, 0] >= margin) & (uv[:, 0] < cam.width - margin)
    ok &= (uv[:, 1] >= margin) & (uv[:, 1] < cam.height - margin)
    return uv[ok]


@pytest.mark.parametrize("rig_name", digiteyes_env.RIG_NAMES)
def test_render_shapes_and_hand_contrast(rig_name: str, rigs) -> None:
    r = rigs[rig_name]
    rng = np.random.default_rng(17)
    states = [r.model.start_state()] + [r.model.sample_state(rng) for _ in range(6)]
    n_checked = 0
    for i, q in enumerate(states):
        images = r.render(q)
        assert isinstance(images, list) and len(images) == len(r.cameras)
        for cam, img in zip(r.cameras, images, strict=True):
            assert img.dtype == np.uint8 and img.shape == (cam.height, cam.width) == native_size(rig_name)[::-1]
            median = float(np.median(img))
            uv = _visible_tips(r.model, cam, q)
            if i == 0:
                assert len(uv) == len(r.model.chains), f"{cam.name}: not every tip in view at start"
            for u, v in uv:
                iu, iv = round(u), round(v)
                patch = img[iv - 1 : iv + 2, iu - 1 : iu + 2].astype(float)
                assert patch.mean() > median + 30, (
                    f"{cam.name}: fingertip at ({u:.0f}, {v:.0f}) grey {patch.mean():.0f}, image median {median:.0f}"
                )
                n_checked += 1
    assert n_checked >= 2 * len(r.cameras) * len(r.model.chains)


def test_render_noise_sigma_and_seeds(rigs) -> None:
    sigma = 6.0
    clean_rig = rigs["mouse"]
    q = clean_rig.model.start_state()
    clean = clean_rig.render(q)[0].astype(float)
    assert np.array_equal(clean_rig.render(q)[0], clean.astype(np.uint8))  # no noise: deterministic
    # A flat table region: the bottom-left corner, away from the hand.
    region = (slice(170, 240), slice(0, 90))
    assert clean[region].std() < 0.5 and clean[region].max() < 110
    noisy_a = digiteyes_env.rig("mouse", noise_sigma=sigma, seed=11)
    noisy_b = digiteyes_env.rig("mouse", noise_sigma=sigma, seed=11)
    noisy_c = digiteyes_env.rig("mouse", noise_sigma=sigma, seed=12)
    try:
        frames_a = [noisy_a.render(q)[0] for _ in range(3)]
        frames_b = [noisy_b.render(q)[0] for _ in range(3)]
        frames_c = [noisy_c.render(q)[0] for _ in range(3)]
        for fa, fb, fc in zip(frames_a, frames_b, frames_c, strict=True):
            assert fa.dtype == np.uint8 and fa.shape == (240, 320)
            np.testing.assert_array_equal(fa, fb)  # same seed, same images
            assert (fa != fc).mean() > 0.5  # another seed, other noise
            diff = fa[region].astype(float) - clean[region]
            assert abs(diff.std() - sigma) < 0.2 * sigma, f"noise std {diff.std():.2f}, expected {sigma}"
            assert abs(fa[region].astype(float).std() - sigma) < 0.2 * sigma
            assert abs(diff.mean()) < 0.2 * sigma
        assert (frames_a[0] != frames_a[1]).mean() > 0.5  # fresh noise every frame
    finally:
        for rr in (noisy_a, noisy_b, noisy_c):
            rr.close()


@pytest.mark.parametrize(("rig_name", "width", "height"), [("mouse", 160, 120), ("full-stereo", 200, 100)])
def test_render_image_size_option(rig_name: str, width: int, height: int, rigs) -> None:
    r = digiteyes_env.rig(rig_name, width=width, height=height)
    try:
        images = r.render(r.model.start_state())
        assert len(images) == len(r.cameras)
        for cam, img in zip(r.cameras, images, strict=True):
            assert (cam.width, cam.height) == (width, height)
            assert img.shape == (height, width) and img.dtype == np.uint8
    finally:
        r.close()
    # Half the size: the same view, pixel coordinates halved about the image corner.
    if (width, height) == (160, 120):
        big, small = rigs[rig_name].cameras[0], r.cameras[0]
        tips = np.array(list(r.model.fingertips(r.model.start_state()).values()))
        np.testing.assert_allclose(small.project(tips), (big.project(tips) + 0.5) / 2 - 0.5, atol=1e-9)


def _same_xml(a: ET.Element, b: ET.Element, where: str = "") -> None:
    """Two MJCF trees alike: tags, attribute names, text values equal; numbers within 1e-9."""
    here = f"{where}/{a.tag}[{a.get('name', '')}]"
    assert a.tag == b.tag and a.attrib.keys() == b.attrib.keys(), here
    for key, value in a.attrib.items():
        try:
            np.testing.assert_allclose(np.array(value.split(), float), np.array(b.attrib[key].split(), float),
                                       rtol=0.0, atol=1e-9, err_msg=f"{here} {key}")
        except ValueError:  # not numbers
            assert value == b.attrib[key], (here, key)
    assert len(a) == len(b), here
    for x, y in zip(a, b, strict=True):
        _same_xml(x, y, here)


@pytest.mark.parametrize("rig_name", digiteyes_env.RIG_NAMES)
def test_the_shipped_scenes_are_the_models_scenes(rig_name: str, rigs) -> None:
    """The MJCF files shipped for MuJoCo's viewer (`digiteyes_env.asset_path`) are what the hand
    model and the rig's cameras generate today (`write_assets` regenerates them)."""
    rig = rigs[rig_name]
    shipped = ET.parse(digiteyes_env.rigs.asset_path(rig_name)).getroot()
    _same_xml(shipped, ET.fromstring(hand_mjcf(rig.model, rig.cameras)))
