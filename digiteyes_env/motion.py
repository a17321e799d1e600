"""Hand motion: the table constraint, smooth test sequences with ground truth, and the
minimum-jerk profile the simulated users and the measuring apparatus move by."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from tracker import HandModel, HandPose
from tracker.rotations import quaternion_from_axis_angle

MINIMUM_JERK_PEAK = 1.875
"""Peak speed of a minimum-jerk movement over its mean speed."""


def minimum_jerk(tau: np.ndarray | float) -> np.ndarray | float:
    """Fraction of the way covered at normalised time tau in [0, 1]: 10τ³ − 15τ⁴ + 6τ⁵
    (Flash & Hogan 1985; zero velocity and acceleration at both ends). Clipped outside."""
    t = np.clip(tau, 0.0, 1.0)
    return t**3 * (10.0 + t * (-15.0 + 6.0 * t))


def minimum_jerk_velocity(tau: np.ndarray | float, duration: float) -> np.ndarray | float:
    """Speed (fraction of the way per second) at normalised time tau of a movement lasting
    `duration` s: 30τ²(1 − τ)² / duration; peaks at 1.875 / duration at τ = 1/2."""
    t = np.clip(tau, 0.0, 1.0)
    return 30.0 * t**2 * (1.0 - t) ** 2 / duration


def table_clearance(model: HandModel, q: np.ndarray, links: np.ndarray | None = None,
                    distal_only: bool = False) -> float:
    """Smallest height (m) of any link's surface above the table (negative: through it),
    over all links or the `links` selected (bool mask or indices); `distal_only` ignores
    each link's inner end (a straight link is lowest at one of its ends)."""
    index, radius = _link_end_heights(model, distal_only)
    if links is not None:
        index, radius = index[links], radius[links]
    return _lowest(model.forward(q), index, radius)


@lru_cache(maxsize=16)
def _link_end_heights(model: HandModel, distal_only: bool) -> tuple[np.ndarray, np.ndarray]:
    """Where the heights of the link ends lie in the flattened depth-major frames of a pose
    (`_lowest`), shape (n_links, 2), or (n_links, 1) for the distal ends only, and the link
    radii, shape (n_links, 1)."""
    ends = np.stack([model.link_frame - 1, model.link_frame], axis=1)[:, 1 if distal_only else 0:]
    index = ((ends * len(model.chains) + model.link_chain[:, None]) * 4 + 1) * 4 + 3  # the y of the origin
    return index, model.link_radius[:, None]


def _lowest(pose: HandPose, index: np.ndarray, radius: np.ndarray) -> float:
    """The lowest link surface of `pose` over the link ends `index` of radius `radius`
    (`_link_end_heights`): one gather of the heights instead of the link segments' copies."""
    heights = pose.frames.transpose(1, 0, 2, 3).reshape(-1)[index] - radius
    return min(heights.ravel().tolist())


@lru_cache(maxsize=8)
def _flexion_masks(model: HandModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The PIP/DIP flexion states, and the distal link ends of the fingers that have them
    with their radii (`_link_end_heights`)."""
    flexion = np.array([n.endswith(("_pip", "_dip")) for n in model.state_names])
    flexing = [c for c, chain in enumerate(model.chains)
               if any(j.actuated and j.name in ("pip", "dip") for j in chain.joints)]
    index, radius = _link_end_heights(model, distal_only=True)
    links = np.isin(model.link_chain, flexing)
    return flexion, index[links], radius[links]


def respect_table(model: HandModel, q: np.ndarray, clearance: float = -1e-6,
                  previous: np.ndarray | None = None) -> np.ndarray:
    """q with the hand above the table (the table constraint). The mouse hand's palm rests
    on the table, so its finger flexion is turned back along the way from `previous` (a state
    known to clear the table, e.g. the last simulated one; default: the straight finger)
    until every link clears it by `clearance` (m; the mouse fingers rest on the table at
    clearance 0, hence the tolerance); the full hand's palm is raised instead. q is clipped
    to the limits first."""
    q = model.clip(q)
    if table_clearance(model, q) >= clearance:
        return q
    if model.palm == "free":
        out = q.copy()
        out[model.state_index("palm_y")] += clearance - table_clearance(model, q)
        return model.clip(out)
    flexion, flexing_ends, flexing_radius = _flexion_masks(model)
    start = np.zeros_like(q) if previous is None else np.asarray(previous, dtype=float)

    def along(t: float) -> np.ndarray:
        return np.where(flexion, start + t * (q - start), q)

    def margin(t: float) -> float:
        # Only the flexing fingers' distal link ends: resting fingers and finger bases sit on
        # the table at clearance 0, which would flatten this function and stall the search.
        return _lowest(model.forward(along(t)), flexing_ends, flexing_radius) - clearance

    # Regula falsi (Illinois) along the flexion path: margin(0) >= 0 at its start, margin(1)
    # < 0; a few evaluations where bisection needs ten, fewer still from the last state. The
    # feasible end is returned, so the hand never ends in the table.
    lo, hi, m_lo, m_hi = 0.0, 1.0, margin(0.0), margin(1.0)
    if m_lo < 0 and previous is not None:
        # The last flexion no longer clears the table (the MCP lowered the finger): start
        # from the straight finger instead.
        start = np.zeros_like(q)
        m_lo = margin(0.0)
    if m_lo < 0:
        return np.where(flexion, 0.0, q)
    side = 0
    for _ in range(3 if previous is not None else 4):
        mid = hi - m_hi * (hi - lo) / (m_hi - m_lo)
        m_mid = margin(mid)
        if m_mid >= 0:
            lo, m_lo = mid, m_mid
            if side == 1:
                m_hi /= 2
            side = 1
        else:
            hi, m_hi = mid, m_mid
            if side == -1:
                m_lo /= 2
            side = -1
    return along(lo)


def smooth_sequence(model: HandModel, n_frames: int, seed: int, amplitude: float = 0.25,
                    palm_amplitude: float = 0.2, rotation_amplitude: float = 0.25,
                    periods: tuple[float, float] = (60.0, 160.0)) -> np.ndarray:
    """A smooth motion that moves every state, from the start state, above the table.

    Each joint state follows ``start + A (sin(w t + phase) - sin(phase))`` with A a fraction
    `amplitude` of its range (`palm_amplitude` for palm translation) and a random period
    in `periods` frames; the full hand's palm turns by up to `rotation_amplitude` rad about
    a random axis. Returns (n_frames, n_states)."""
    rng = np.random.default_rng(seed)
    start = model.start_state()
    span = model.upper - model.lower
    amp = amplitude * span
    if model.palm == "free":
        amp[:4] = 0.0
        amp[4:7] = palm_amplitude * span[4:7]
    else:
        amp[:2] = palm_amplitude * span[:2]
    t = np.arange(n_frames)[:, None]
    phase = rng.uniform(0, 2 * np.pi, model.n_states)
    omega = 2 * np.pi / rng.uniform(*periods, model.n_states)
    states = start + amp * (np.sin(omega * t + phase) - np.sin(phase))
    if model.palm == "free":
        axis = rng.normal(size=3)
        w = 2 * np.pi / rng.uniform(*periods)
        start_rot = start[:4]
        for i in range(n_frames):
            turn = quaternion_from_axis_angle(axis, rotation_amplitude * np.sin(w * i))
            states[i, :4] = _quaternion_product(turn, start_rot)
    return np.array([respect_table(model, q) for q in states])


def _quaternion_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ])


def finger_separation(model: HandModel, cameras: list, q: np.ndarray) -> float:
    """Smallest image gap (pixels) between links of different fingers over all cameras;
    negative where one finger overlaps another (self-occlusion)."""
    segments = model.link_segments(model.forward(q))
    gap = np.inf
    for cam in cameras:
        uv = cam.project(segments.reshape(-1, 3)).reshape(-1, 2, 2)
        depth = cam.to_camera(segments.reshape(-1, 3))[:, 2].reshape(-1, 2).mean(axis=1)
        radius = model.link_radius * (cam.alpha_u / depth if cam.is_perspective else cam.alpha_u)
        for i in range(model.n_links):
            for j in range(i + 1, model.n_links):
                if model.link_chain[i] != model.link_chain[j]:
                    d = _segment_distance(uv[i, 0], uv[i, 1], uv[j, 0], uv[j, 1])
                    gap = min(gap, d - radius[i] - radius[j])
    return float(gap)


def _segment_distance(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> float:
    """Distance between 2D segments a0-a1 and b0-b1 (they are apart unless they cross)."""
    def point_to_segment(p: np.ndarray, s0: np.ndarray, s1: np.ndarray) -> float:
        d = s1 - s0
        t = np.clip(np.dot(p - s0, d) / max(np.dot(d, d), 1e-12), 0.0, 1.0)
        return float(np.linalg.norm(p - (s0 + t * d)))

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    if cross(a0, a1, b0) * cross(a0, a1, b1) < 0 and cross(b0, b1, a0) * cross(b0, b1, a1) < 0:
        return 0.0
    return min(point_to_segment(a0, b0, b1), point_to_segment(a1, b0, b1),
               point_to_segment(b0, a0, a1), point_to_segment(b1, a0, a1))


def crossing_sequence(model: HandModel, n_frames: int, seed: int, lead_in: int = 40, little_abd: float = 0.2,
                      index_mcp: float = -0.8) -> np.ndarray:
    """The 3D mouse's self-occlusion case, held: the index lifts high and the little finger
    abducts across it in the mouse camera's image (the lifted index passes in front of the
    little finger), then the index keeps moving (MCP ±0.15 rad, PIP ±0.3 rad, the palm
    drifting by ±1 cm) while the little finger stays across it, and both return to the start
    over the last `lead_in` frames. Phases and periods are drawn from `seed`. Returns
    (n_frames, n_states); mouse hand only."""
    if model.palm != "table" or "little_abd" not in model.state_names:
        raise ValueError("crossing_sequence needs the 3D-mouse hand (HandModel.mouse())")
    if n_frames < 2 * lead_in + 2:
        raise ValueError(f"n_frames must be at least {2 * lead_in + 2}, got {n_frames}")
    rng = np.random.default_rng(seed)
    start = model.start_state()
    held = start.copy()
    held[model.state_index("little_abd")] = little_abd
    held[model.state_index("index_mcp")] = index_mcp
    t = np.arange(n_frames, dtype=float)
    s = np.clip(t / lead_in, 0.0, 1.0)
    e = np.clip((n_frames - 1 - t) / lead_in, 0.0, 1.0)
    blend = minimum_jerk(s) * minimum_jerk(e)  # 0 at both ends, 1 while held
    wiggle = np.zeros((n_frames, model.n_states))
    for name, amp in (("index_mcp", 0.15), ("index_pip", 0.3), ("palm_x", 0.01), ("palm_z", 0.01)):
        period, phase = rng.uniform(40.0, 90.0), rng.uniform(0, 2 * np.pi)
        wiggle[:, model.state_index(name)] = amp * np.sin(2 * np.pi * t / period + phase)
    states = start + blend[:, None] * (held - start + wiggle)
    return np.array([respect_table(model, q) for q in states])


def reach_sequence(model: HandModel, amplitudes: dict[str, float], peak_step: float, n_reaches: int = 6,
                   hold: int = 8, sweep: bool = False) -> np.ndarray:
    """Fast hand motion: the named states move back and forth between start - A and
    start + A (`amplitudes`, state units, within the limits) in step, the first named state
    changing by exactly `peak_step` (its units) in its largest per-frame step and the others
    in proportion to their amplitudes.

    Reaches are minimum-jerk movements (Flash & Hogan, 1985: people's point-to-point
    movements), each followed by `hold` still frames; `sweep` instead moves at constant speed
    with abrupt reversals at the ends (a triangle wave, no hold): the hardest case for a
    motion model that extrapolates. Starts with `hold` frames at the start state, then goes
    to the +A end first (half a reach) and makes `n_reaches` full ones. Returns
    (n_frames, n_states), the hand above the table."""
    if peak_step <= 0 or not amplitudes:
        raise ValueError("peak_step must be > 0 and amplitudes must name at least one state")
    start = model.start_state()
    half = np.zeros(model.n_states)
    for name, amp in amplitudes.items():
        half[model.state_index(name)] = amp
    if np.any(model.clip(start - half) != start - half) or np.any(model.clip(start + half) != start + half):
        raise ValueError(f"amplitudes {amplitudes} leave the state limits from the start state")
    first = model.state_index(next(iter(amplitudes)))
    span = 2 * half[first]
    if sweep:
        # Constant speed: n_leg equal steps per leg (even, so the first half leg is whole);
        # the amplitude shrinks to a whole number of steps.
        n_leg = 2 * max(int(np.floor(span / (2 * peak_step))), 1)
        half = half * (n_leg * peak_step / span)
        leg = np.arange(1, n_leg + 1) / n_leg
        parts = [np.full(hold, 0.5), np.linspace(0.5, 1.0, n_leg // 2 + 1)[1:]]
        for r in range(n_reaches):
            parts.append(1.0 - leg if r % 2 == 0 else leg)
    else:
        # The duration whose sampled profile peaks at exactly peak_step (a few fixed-point steps).
        duration = MINIMUM_JERK_PEAK * span / peak_step
        for _ in range(20):
            frames = np.arange(0, int(np.ceil(duration)) + 1)
            largest = span * np.abs(np.diff(minimum_jerk(frames / duration))).max()
            duration *= largest / peak_step
        tau = np.arange(1, int(np.ceil(duration)) + 1) / duration
        parts = [np.full(hold, 0.5), 0.5 + 0.5 * minimum_jerk(tau), np.ones(hold)]  # half the way, half as fast
        for r in range(n_reaches):
            target = 0.0 if r % 2 == 0 else 1.0
            parts += [1.0 - target + (2 * target - 1) * minimum_jerk(tau), np.full(hold, target)]
    u = np.concatenate(parts)[:, None]
    states = start - half + 2 * u * half
    out = [respect_table(model, states[0])]
    for q in states[1:]:
        out.append(respect_table(model, q, previous=out[-1]))
    return np.array(out)
