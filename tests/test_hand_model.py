"""HandModel: kinematic Jacobians against finite differences, the public API (ARCHITECTURE.md) and
the frame conventions (table plane y = 0, flexion towards the palm, abduction towards the thumb)."""

from __future__ import annotations

import numpy as np
import pytest

from tracker import FINGER_NAMES, HandModel, HandPose

MOUSE_NAMES = (
    "palm_x",
    "palm_z",
    "palm_ry",
    "index_mcp",
    "index_pip",
    "index_dip",
    "little_abd",
    "thumb_abd",
)
FULL_NAMES = (
    "palm_qw",
    "palm_qx",
    "palm_qy",
    "palm_qz",
    "palm_x",
    "palm_y",
    "palm_z",
    *(f"{f}_{j}" for f in ("index", "middle", "ring", "little") for j in ("abd", "mcp", "pip", "dip")),
    "thumb_cmc_abd",
    "thumb_cmc_flex",
    "thumb_mcp_abd",
    "thumb_mcp_flex",
    "thumb_ip",
)
FOUR_FINGERS = ("index", "middle", "ring", "little")


# ---------------------------------------------------------------------- Jacobians
class _PointSet:
    """Material points of the hand, each attached to a DH frame, recomputable at any state.

    Kinds: every frame origin, every tip, points at fractions s along every link's axis (which
    move with `link_frame`), and points at fixed offsets in every frame (off the joint axes)."""

    def __init__(self, model: HandModel, rng: np.random.Generator) -> None:
        self.model = model
        n_chains = len(model.chains)
        self.origin_chain, self.origin_frame = [], []
        for c, chain in enumerate(model.chains):
            for f in range(len(chain.joints) + 1):
                self.origin_chain.append(c)
                self.origin_frame.append(f)
        self.origin_chain = np.array(self.origin_chain)
        self.origin_frame = np.array(self.origin_frame)
        self.link = np.repeat(np.arange(model.n_links), 3)
        self.s = rng.uniform(0.0, 1.0, size=len(self.link))
        self.local = rng.uniform(-0.03, 0.03, size=(len(self.origin_chain), 3))
        self.chain = np.concatenate(
            [self.origin_chain, np.arange(n_chains), model.link_chain[self.link], self.origin_chain]
        )
        self.frame = np.concatenate(
            [self.origin_frame, model.tip_frame, model.link_frame[self.link], self.origin_frame]
        )

    def points(self, pose: HandPose) -> np.ndarray:
        m = self.model
        origins = pose.origins[self.origin_chain, self.origin_frame]
        tips = m.tips(pose)
        seg = m.link_segments(pose)[self.link]
        on_links = (1 - self.s)[:, None] * seg[:, 0] + self.s[:, None] * seg[:, 1]
        frames = pose.frames[self.origin_chain, self.origin_frame]
        rigid = np.einsum("nab,nb->na", frames[:, :3, :3], self.local) + frames[:, :3, 3]
        return np.concatenate([origins, tips, on_links, rigid])


@pytest.mark.parametrize("name", ["mouse", "full"])
def test_point_jacobian_matches_central_differences(name: str) -> None:
    model = HandModel.mouse() if name == "mouse" else HandModel.full()
    rng = np.random.default_rng(7 if name == "mouse" else 8)
    pts = _PointSet(model, rng)
    h = 1e-6
    worst = 0.0
    n_trials = 120
    for _ in range(n_trials):
        q = model.sample_state(rng)
        pose = model.forward(q)
        points = pts.points(pose)
        jac = model.point_jacobian(q, pose, pts.chain, pts.frame, points)
        assert jac.shape == (len(points), 3, model.n_states)
        fd = np.empty_like(jac)
        for k in range(model.n_states):
            dq = np.zeros(model.n_states)
            dq[k] = h
            plus = pts.points(model.forward(q + dq))
            minus = pts.points(model.forward(q - dq))
            fd[:, :, k] = (plus - minus) / (2 * h)
        scale = np.abs(fd).max()
        assert scale > 1e-3  # the test itself is not vacuous
        rel = np.abs(jac - fd).max() / scale
        worst = max(worst, rel)
    assert worst < 1e-6, f"{name}: worst relative Jacobian error {worst:.3g} over {n_trials} states"


def test_point_jacobian_every_actuated_joint_moves_its_tip(model: HandModel) -> None:
    """Each finger joint state moves the tip of its own chain and no other chain's tip."""
    q = model.start_state()
    pose = model.forward(q)
    n_chains = len(model.chains)
    jac = model.point_jacobian(q, pose, np.arange(n_chains), model.tip_frame, model.tips(pose))
    for s, state in enumerate(model.state_names[model.n_palm_states :], start=model.n_palm_states):
        chain = model.chain_names.index(state.split("_")[0])
        norms = np.linalg.norm(jac[:, :, s], axis=1)
        assert norms[chain] > 5e-3, f"{state} barely moves the {model.chain_names[chain]} tip"
        others = np.delete(norms, chain)
        assert np.all(others == 0.0), f"{state} moves other chains' tips: {others}"


# ---------------------------------------------------------------------- public API
def test_state_names_mouse() -> None:
    m = HandModel.mouse()
    assert m.n_states == 8
    assert m.state_names == MOUSE_NAMES


def test_state_names_full() -> None:
    m = HandModel.full()
    assert m.n_states == 28
    assert m.state_names == FULL_NAMES


def test_limits_and_start(model: HandModel) -> None:
    n = model.n_states
    assert isinstance(model.n_states, int)
    assert isinstance(model.state_names, tuple)
    assert len(set(model.state_names)) == n
    assert model.lower.shape == (n,) and model.upper.shape == (n,)
    assert np.all(model.lower < model.upper)
    q0 = model.start_state()
    assert q0.shape == (n,) and q0.dtype == np.float64
    assert np.all(q0 >= model.lower) and np.all(q0 <= model.upper)
    q0[0] += 1.0  # a copy: the model's start is not mutated
    assert model.start_state()[0] == q0[0] - 1.0
    if model.palm == "free":
        assert np.linalg.norm(model.start_state()[:4]) == pytest.approx(1.0, abs=1e-12)
    for i, name in enumerate(model.state_names):
        assert model.state_index(name) == i


def test_sample_state_inside_limits(model: HandModel, rng: np.random.Generator) -> None:
    margin = 0.05
    span = model.upper - model.lower
    joints = slice(4 if model.palm == "free" else 0, None)
    for _ in range(200):
        q = model.sample_state(rng, margin=margin)
        assert q.shape == (model.n_states,)
        assert np.all(q[joints] >= (model.lower + margin * span)[joints] - 1e-12)
        assert np.all(q[joints] <= (model.upper - margin * span)[joints] + 1e-12)
        if model.palm == "free":
            assert np.linalg.norm(q[:4]) == pytest.approx(1.0, abs=1e-12)


def test_fingertips(model: HandModel, rng: np.random.Generator) -> None:
    expected = {"mouse": ("index", "little", "thumb"), "full": ("index", "middle", "ring", "little", "thumb")}
    q = model.sample_state(rng)
    tips = model.fingertips(q)
    assert isinstance(tips, dict)
    assert set(tips) == set(expected[model.name])
    assert set(tips) <= set(FINGER_NAMES)
    ref = model.tips(model.forward(q))
    for c, name in enumerate(model.chain_names):
        assert tips[name].shape == (3,)
        assert np.all(np.isfinite(tips[name]))
        np.testing.assert_array_equal(tips[name], ref[c])
    # The tip caps its chain's last link: it is the far end of that link's axis.
    seg = model.link_segments(model.forward(q))
    np.testing.assert_allclose(seg[model.tip_link, 1], ref, atol=1e-15)
    tips["index"][:] = 99.0  # the dict holds copies
    assert np.all(model.fingertips(q)["index"] != 99.0)


# ---------------------------------------------------------------------- conventions
def test_mouse_palm_rests_on_table(rng: np.random.Generator) -> None:
    m = HandModel.mouse()
    for q in [m.start_state()] + [m.sample_state(rng) for _ in range(50)]:
        assert m.world_from_palm(q)[1, 3] == 0.0
        # The palm turns about the vertical only: its y axis stays up.
        np.testing.assert_allclose(m.world_from_palm(q)[:3, 1], [0.0, 1.0, 0.0], atol=1e-15)
    # The palm box's underside lies on the table.
    assert m.palm_center[1] - m.palm_half_extents[1] == pytest.approx(0.0, abs=1e-12)


def test_mouse_start_fingers_above_table() -> None:
    m = HandModel.mouse()
    q = m.start_state()
    for name, tip in m.fingertips(q).items():
        assert tip[1] > 0.0, f"{name} tip below the table: y = {tip[1]}"
    seg = m.link_segments(m.forward(q))
    bottoms = seg[:, :, 1].min(axis=1) - m.link_radius
    assert np.all(bottoms >= -1e-6), f"links under the table: {dict(zip(m.link_names, bottoms, strict=True))}"
    # At start the index finger is lifted clear of the table (paper: raised finger = pole).
    assert m.fingertips(q)["index"][1] > 0.015


def test_mouse_conventions() -> None:
    m = HandModel.mouse()
    q0 = m.start_state()
    tip0 = m.fingertips(q0)
    # Positive index flexion curls towards the palm, i.e. down to the table.
    for joint in ("index_mcp", "index_pip", "index_dip"):
        q = q0.copy()
        q[m.state_index(joint)] += 0.2
        assert m.fingertips(q)["index"][1] - tip0["index"][1] < -1e-3, joint
    # Positive little-finger abduction turns towards the thumb (-z), about the vertical.
    q = q0.copy()
    q[m.state_index("little_abd")] += 0.2
    d = m.fingertips(q)["little"] - tip0["little"]
    assert d[2] < -5e-3 and abs(d[1]) < 1e-12
    q = q0.copy()
    q[m.state_index("thumb_abd")] += 0.2
    assert abs(m.fingertips(q)["thumb"][1] - tip0["thumb"][1]) < 1e-12
    # Palm translation on the table and rotation about +y.
    q = q0.copy()
    q[m.state_index("palm_x")] += 0.03
    q[m.state_index("palm_z")] -= 0.02
    for name in tip0:
        np.testing.assert_allclose(m.fingertips(q)[name] - tip0[name], [0.03, 0.0, -0.02], atol=1e-12)
    a = 0.4
    q = q0.copy()
    q[m.state_index("palm_ry")] = a
    rot = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    for name in tip0:
        np.testing.assert_allclose(m.fingertips(q)[name], rot @ tip0[name], atol=1e-12)
    # The thumb is on the -z side of the index finger, the little finger on the +z side.
    assert tip0["thumb"][2] < tip0["index"][2] < tip0["little"][2]


def _flat_full_state(m: HandModel) -> np.ndarray:
    """Identity palm rotation, fingers straight (all four-finger joints zero)."""
    q = m.start_state()
    q[:4] = (1.0, 0.0, 0.0, 0.0)
    for finger in FOUR_FINGERS:
        for joint in ("abd", "mcp", "pip", "dip"):
            q[m.state_index(f"{finger}_{joint}")] = 0.0
    return q


def test_full_flexion_towards_palm_and_abduction_towards_thumb() -> None:
    m = HandModel.full()
    for q0 in (_flat_full_state(m), m.start_state()):
        tip0 = m.fingertips(q0)
        for finger in FOUR_FINGERS:
            for joint in ("mcp", "pip", "dip"):
                q = q0.copy()
                q[m.state_index(f"{finger}_{joint}")] += 0.2
                dy = m.fingertips(q)[finger][1] - tip0[finger][1]
                assert dy < -1e-3, f"{finger}_{joint}: tip moved {dy:+.4f} m in palm y (expected towards -y)"
            q = q0.copy()
            q[m.state_index(f"{finger}_abd")] += 0.2
            dz = m.fingertips(q)[finger][2] - tip0[finger][2]
            assert dz < -5e-3, f"{finger}_abd: tip moved {dz:+.4f} m in palm z (expected towards -z)"
    # Straight fingers point distally (+x) in the palm plane.
    q = _flat_full_state(m)
    palm = q[4:7]
    for finger in FOUR_FINGERS:
        d = m.fingertips(q)[finger] - palm
        assert d[0] > 0.08 and abs(d[1]) < 1e-12
    tips = m.fingertips(m.start_state())
    assert tips["thumb"][2] < tips["index"][2] < tips["middle"][2] < tips["ring"][2] < tips["little"][2]
    for name, tip in tips.items():
        assert tip[1] > 0.0, f"{name} tip below the table at start"


def test_full_palm_quaternion_convention(rng: np.random.Generator) -> None:
    """Quaternion (w, x, y, z): the hand turns rigidly by the rotation it stands for."""
    m = HandModel.full()
    q0 = m.start_state()
    palm = q0[4:7]
    tip0 = m.fingertips(q0)
    for _ in range(10):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(-np.pi, np.pi)
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        rot = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k  # Rodrigues
        q = q0.copy()
        q[:4] = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
        np.testing.assert_allclose(m.world_from_palm(q)[:3, :3], rot, atol=1e-12)
        for name in tip0:
            np.testing.assert_allclose(m.fingertips(q)[name] - palm, rot @ (tip0[name] - palm), atol=1e-12)
        q[:4] *= -1  # q and -q are the same rotation
        for name in tip0:
            np.testing.assert_allclose(m.fingertips(q)[name] - palm, rot @ (tip0[name] - palm), atol=1e-12)


def test_forward_frames_are_rigid(model: HandModel, rng: np.random.Generator) -> None:
    for _ in range(20):
        pose = model.forward(model.sample_state(rng))
        rots = pose.frames[..., :3, :3]
        eye = np.broadcast_to(np.eye(3), rots.shape)
        np.testing.assert_allclose(np.swapaxes(rots, -1, -2) @ rots, eye, atol=1e-12)
        np.testing.assert_allclose(np.linalg.det(rots), 1.0, atol=1e-12)
        np.testing.assert_array_equal(pose.frames[..., 3, :], np.broadcast_to([0.0, 0, 0, 1], (*rots.shape[:-2], 4)))
        # Link lengths are those of the DH parameters, whatever the state.
        seg = model.link_segments(pose)
        lengths = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
        expected = [
            np.hypot(model.chains[c].joints[f - 1].a, model.chains[c].joints[f - 1].d)
            for c, f in zip(model.link_chain, model.link_frame, strict=True)
        ]
        np.testing.assert_allclose(lengths, expected, atol=1e-12)


def test_chain_states_name_each_fingers_states_base_to_tip() -> None:
    mouse = HandModel.mouse()
    assert [mouse.state_names[i] for i in mouse.chain_states("index")] == ["index_mcp", "index_pip", "index_dip"]
    assert [mouse.state_names[i] for i in mouse.chain_states("thumb")] == ["thumb_abd"]
    with pytest.raises(ValueError, match="unknown finger"):
        mouse.chain_states("ring")


def test_one_fingers_kinematics_are_forwards_to_the_bit(model: HandModel, rng: np.random.Generator) -> None:
    """`chain_link_segments` (a finger's links for many values of its states) and `chain_tip`
    (its tip and the tip's Jacobian) are `forward`'s and `point_jacobian`'s numbers exactly,
    down to the layout the tip search's normal equations read: the search relies on it to
    stay bit for bit what it was."""
    for _ in range(20):
        q = model.sample_state(rng)
        for c, name in enumerate(model.chain_names):
            states = np.array(model.chain_states(name), int)
            values = np.array([model.sample_state(rng)[states] for _ in range(5)])
            links = np.flatnonzero(model.link_chain == c)
            segments = model.chain_link_segments(q, c, states, values)
            for value, got in zip(values, segments, strict=True):
                trial = q.copy()
                trial[states] = value
                np.testing.assert_array_equal(got, model.link_segments(model.forward(trial))[links])
            pose = model.forward(q)
            tip = model.tips(pose)[c]
            columns = model.point_jacobian(q, pose, np.array([c]), np.array([model.tip_frame[c]]), tip[None])[0]
            got_tip, got_columns = model.chain_tip(q, c)
            np.testing.assert_array_equal(got_tip, tip)
            np.testing.assert_array_equal(got_columns, columns[:, states])
            assert got_columns.strides == columns[:, states].strides
