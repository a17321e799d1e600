"""Kinematic hand models of DigitEyes: Denavit–Hartenberg chains on a rigid palm.

Conventions (pinned by tests):

- World frame: the table is the plane y = 0, y points up. Metres and radians.
- The palm frame has x pointing distally (towards the fingers), y out of the back of the
  hand (dorsal) and z = x × y (towards the little finger of a right hand).
- Each finger is a chain of revolute joints in standard DH form,
  ``frame_i = frame_{i-1} · Rz(theta0 + q) · Tz(d) · Tx(a) · Rx(alpha)``; joint i turns about
  the z axis of frame i-1. Its base frame (frame 0, fixed in the palm at the finger's anchor
  point) has z along the palm normal, so the first joint is abduction; positive abduction
  turns the finger towards the thumb, positive flexion curls it towards the palm.
- A link is the cylinder between the origins of frames i-1 and i (when a or d is non-zero);
  it moves with frame i. A fingertip's centre is the end of its last link's axis (the centre
  of the capsule's rounded end).
- The full model's palm pose is a unit quaternion (w, x, y, z) and a translation; the mouse
  model's palm slides on the table (x, z) and turns about the vertical (ry).

States outside the limits: kinematics (`forward`, `fingertips`, Jacobians) compute exactly
the state they are given, so that derivatives are honest (the palm Jacobian assumes a unit
quaternion, as `clip` makes it and the tracker keeps it); `clip` is the documented rule
that maps any finite state into the model's range (joint states clamped to
[lower, upper], the palm quaternion normalised), and the renderer and the tracker apply it.
Malformed states (wrong length, NaN or inf) raise ``ValueError``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from tracker import checks
from tracker.rotations import (
    matrix_from_quaternion_derivatives,
    rot_x,
    rot_y,
)
from tracker.shape import HandShape

FINGER_NAMES = ("thumb", "index", "middle", "ring", "little")
_IDENTITY4 = np.eye(4)
FORWARD_CACHE_SIZE = 3
"""Poses `HandModel.forward` keeps: in the env's step, 3 instead of 1 spare a tenth of its
kinematics (the table constraint's search comes back to the state it was given, the sensor
reads the hand the step left a few calls earlier)."""
BOX_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
"""Corners of a unit box about its centre, in units of its half extents."""
BOX_EDGES = np.array([(a, b) for a in range(8) for b in range(a + 1, 8)
                      if np.count_nonzero(BOX_CORNERS[a] != BOX_CORNERS[b]) == 1])
"""The box's 12 edges: pairs of `BOX_CORNERS` rows that differ in one coordinate."""


@dataclass(frozen=True)
class DHJoint:
    """One revolute joint of a chain, in standard Denavit–Hartenberg parameters."""

    name: str
    """Joint name, e.g. ``"mcp"``; the MJCF joint is named ``{finger}_{name}``."""
    a: float
    """Link length along x_i (m): the length of the link this joint carries."""
    alpha: float
    """Link twist about x_i (rad)."""
    d: float = 0.0
    """Offset along z_{i-1} (m)."""
    theta0: float = 0.0
    """Joint angle at state 0 (rad); for a fixed joint, its constant angle."""
    actuated: bool = True
    """True when a hand state drives the joint (state name ``{finger}_{name}``)."""
    radius: float = 0.0
    """Radius of the link this joint carries (m); ignored for zero-length links."""
    link: str = ""
    """Name of the link this joint carries (``"proximal"``, ...); empty for none."""


@dataclass(frozen=True)
class Chain:
    """A finger: a DH chain fixed in the palm at its anchor point."""

    name: str
    """Finger name, one of FINGER_NAMES."""
    anchor: tuple[float, float, float]
    """Base joint centre in the palm frame (m)."""
    base_rotation: np.ndarray = field(repr=False)
    """Rotation (3, 3) palm_from_base; its z column is the abduction axis."""
    joints: tuple[DHJoint, ...]
    """The joints from the palm outwards."""


@dataclass(frozen=True)
class HandPose:
    """Forward kinematics of one state, in the world frame."""

    world_from_palm: np.ndarray
    """Palm pose, shape (4, 4)."""
    frames: np.ndarray
    """DH frames of every chain, shape (n_chains, max_joints + 1, 4, 4); frame 0 is the base."""

    @property
    def origins(self) -> np.ndarray:
        """Frame origins, shape (n_chains, max_joints + 1, 3)."""
        return self.frames[:, :, :3, 3]

    @property
    def axes(self) -> np.ndarray:
        """Frame z axes (joint i+1 turns about axis i), shape (n_chains, max_joints + 1, 3)."""
        return self.frames[:, :, :3, 2]


class HandModel:
    """An articulated hand: a rigid palm and DH finger chains, with states and limits."""

    def __init__(
        self,
        name: str,
        palm: str,
        chains: tuple[Chain, ...],
        palm_limits: tuple[tuple[float, float], ...],
        joint_limits: dict[str, tuple[float, float]],
        start: dict[str, float],
        palm_half_extents: tuple[float, float, float],
        palm_center: tuple[float, float, float],
        *,
        shape: HandShape | None = None,
        preset: Callable[[HandShape], HandModel] | None = None,
    ) -> None:
        if palm not in ("free", "table"):
            raise ValueError(f"palm must be 'free' or 'table', got {palm!r}")
        self.name = name
        self.palm = palm
        self.chains = chains
        self.palm_half_extents = np.asarray(palm_half_extents, dtype=float)
        """Half sizes (x, y, z) of the palm box (m), in the palm frame."""
        self.palm_center = np.asarray(palm_center, dtype=float)
        """Centre of the palm box in the palm frame (m)."""
        self.shape = shape
        """The HandShape the geometry was made from (None for a hand built directly)."""
        self._preset = preset
        self.calibration = None
        """Set by `tracker.calibrate` on the model it returns: its CalibrationReport."""

        palm_names = (
            ("palm_qw", "palm_qx", "palm_qy", "palm_qz", "palm_x", "palm_y", "palm_z")
            if palm == "free"
            else ("palm_x", "palm_z", "palm_ry")
        )
        names = list(palm_names)
        for chain in chains:
            names += [f"{chain.name}_{j.name}" for j in chain.joints if j.actuated]
        self.state_names: tuple[str, ...] = tuple(names)
        self.n_states = len(names)
        if len(palm_limits) != len(palm_names):
            raise ValueError(f"need {len(palm_names)} palm limits, got {len(palm_limits)}")
        limits = list(palm_limits) + [joint_limits[n] for n in names[len(palm_names) :]]
        self.lower = np.array([lo for lo, _ in limits], dtype=float)
        self.upper = np.array([hi for _, hi in limits], dtype=float)
        # Read-only: the limits are the model's (clip, the tracker and the renderer share
        # them); a caller's `m.lower[0] = ...` would silently change every one of them.
        self.lower.flags.writeable = False
        self.upper.flags.writeable = False
        self._start = np.array([start[n] for n in names], dtype=float)
        self.n_palm_states = len(palm_names)

        # Chains padded to a common depth with identity joints, so that forward
        # kinematics is one batched matrix product per depth for all fingers.
        n_chains, depth = len(chains), max(len(c.joints) for c in chains)
        self.max_joints = depth
        self._a = np.zeros((n_chains, depth))
        self._d = np.zeros((n_chains, depth))
        self._alpha = np.zeros((n_chains, depth))
        self._theta0 = np.zeros((n_chains, depth))
        self._state_of_joint = np.full((n_chains, depth), -1)
        self._palm_from_base = np.zeros((n_chains, 4, 4))
        link_chain, link_frame, link_radius, link_names, link_a, link_d = [], [], [], [], [], []
        for c, chain in enumerate(chains):
            self._palm_from_base[c] = np.eye(4)
            self._palm_from_base[c, :3, :3] = chain.base_rotation
            self._palm_from_base[c, :3, 3] = chain.anchor
            for j, joint in enumerate(chain.joints):
                self._a[c, j], self._d[c, j] = joint.a, joint.d
                self._alpha[c, j], self._theta0[c, j] = joint.alpha, joint.theta0
                if joint.actuated:
                    s = names.index(f"{chain.name}_{joint.name}")
                    self._state_of_joint[c, j] = s
                if abs(joint.a) > 0 or abs(joint.d) > 0:
                    link_chain.append(c)
                    link_frame.append(j + 1)
                    link_radius.append(joint.radius)
                    link_names.append(f"{chain.name}_{joint.link}")
                    link_a.append(joint.a)
                    link_d.append(joint.d)
        self._cos_alpha, self._sin_alpha = np.cos(self._alpha), np.sin(self._alpha)
        self._actuated = self._state_of_joint >= 0
        self._actuated_state = self._state_of_joint[self._actuated]
        # `forward`'s depth-major copies, each contiguous like its angles (mixed layouts slow the
        # products): the joint offsets, which are driven by which state, and the DH constants
        # cos alpha, sin alpha, a, -cos alpha, -sin alpha.
        self._theta0_by_depth = np.ascontiguousarray(self._theta0.T)
        self._actuated_by_depth = np.ascontiguousarray(self._actuated.T)
        self._actuated_state_by_depth = self._state_of_joint.T[self._actuated_by_depth]
        self._twists_by_depth = tuple(np.ascontiguousarray(x.T) for x in (
            self._cos_alpha, self._sin_alpha, self._a, -self._cos_alpha, -self._sin_alpha))
        self._step_template = np.zeros((depth, n_chains, 4, 4))
        self._step_template[..., 2, 1], self._step_template[..., 2, 2] = self._sin_alpha.T, self._cos_alpha.T
        self._step_template[..., 2, 3], self._step_template[..., 3, 3] = self._d.T, 1.0
        self._poses: dict[bytes, HandPose] = {}  # the last FORWARD_CACHE_SIZE results, by state bytes
        self._joint_terms_cache: dict[tuple, tuple[np.ndarray, ...]] = {}  # `_joint_terms`, by its arrays
        self._chain_constants: dict[int, tuple[np.ndarray, ...]] = {}  # `chain_tip`'s, by chain
        self._jacobian_templates: dict[int, np.ndarray] = {}  # `point_jacobian`'s, by its number of points
        self.link_chain = np.array(link_chain)
        """Chain index of each link, shape (n_links,)."""
        self.link_frame = np.array(link_frame)
        """The frame each link moves with; it spans origins link_frame-1 .. link_frame."""
        self.link_radius = np.array(link_radius)
        """Cylinder radius of each link (m), shape (n_links,)."""
        self._link_chain_pairs = self.link_chain[:, None].repeat(2, axis=1)
        self._link_frame_pairs = np.stack([self.link_frame - 1, self.link_frame], axis=1)
        self.link_names: tuple[str, ...] = tuple(link_names)
        self.n_links = len(link_names)
        self._link_a, self._link_d = np.array(link_a), np.array(link_d)
        self.link_lengths = np.hypot(self._link_a, self._link_d)
        """Length of each link's axis (m), shape (n_links,)."""
        self._anchor = self._palm_from_base[:, :3, 3].copy()
        self.chain_names: tuple[str, ...] = tuple(c.name for c in chains)
        self.tip_link = np.array(
            [max(i for i in range(self.n_links) if link_chain[i] == c) for c in range(n_chains)]
        )
        """Index of each chain's last link (the one its tip caps), shape (n_chains,)."""
        self.tip_frame = np.array([len(c.joints) for c in chains])
        """Frame index of each chain's tip, shape (n_chains,)."""

    # ------------------------------------------------------------------ presets
    @classmethod
    def full(cls, shape: HandShape | None = None) -> HandModel:
        """The paper's 27-DOF hand: 28 states (palm quaternion, translation, 4 × 4 + 5), of
        `shape` (default `HandShape()`, the preset hand exactly)."""
        return _full_hand(_shape(shape))

    @classmethod
    def mouse(cls, shape: HandShape | None = None) -> HandModel:
        """The paper's 8-state 3D-mouse hand: palm on the table, index 3, little 1, thumb 1,
        of `shape` (default `HandShape()`, the preset hand exactly)."""
        return _mouse_hand(_shape(shape))

    def with_shape(self, shape: HandShape) -> HandModel:
        """The same preset (mouse or full) with another shape; ValueError for a hand not
        built from a preset."""
        if self._preset is None:
            raise ValueError(f"hand model {self.name!r} was not built from a preset (HandModel.mouse or .full); "
                             "it cannot take another HandShape")
        return self._preset(_shape(shape))

    # ------------------------------------------------------------------ states
    def start_state(self) -> np.ndarray:
        """The known starting configuration (tracking starts there), shape (n_states,)."""
        return self._start.copy()

    def check_state(self, q: np.ndarray) -> np.ndarray:
        """`q` as a float64 array, or ValueError when it is not a finite (n_states,) vector."""
        if getattr(q, "dtype", None) is not None and q.dtype.kind == "c":  # numpy would drop the imaginary part
            raise ValueError(f"hand state must be real numbers, shape ({self.n_states},), got dtype {q.dtype}")
        try:
            arr = np.asarray(q, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise ValueError(f"hand state must be numeric, shape ({self.n_states},)") from err
        if arr.shape != (self.n_states,):
            raise ValueError(
                f"hand state of the {self.name!r} model must have shape ({self.n_states},) "
                f"({', '.join(self.state_names)}), got shape {arr.shape}"
            )
        if not _all_finite(arr):
            which = [n for n, v in zip(self.state_names, arr, strict=True) if not np.isfinite(v)]
            raise ValueError(f"hand state has non-finite values in {which}")
        return arr

    def clip(self, q: np.ndarray) -> np.ndarray:
        """The documented rule for out-of-range states: clamp to [lower, upper], normalise
        the palm quaternion. Raises ValueError for malformed states or a zero quaternion."""
        q = self.check_state(q)
        out = np.minimum(np.maximum(q, self.lower), self.upper)  # np.clip, at a third of its overhead
        if self.palm == "free":
            norm = np.linalg.norm(q[:4])  # normalise, not clamp: clamping would change the rotation
            if norm < 1e-9:
                raise ValueError("palm quaternion (palm_qw..palm_qz) is zero; cannot normalise")
            out[:4] = q[:4] / norm
        return out

    def sample_state(self, rng: np.random.Generator, margin: float = 0.05) -> np.ndarray:
        """A random state inside the limits, `margin` (fraction of range, at least 0
        and below 0.5) away from them."""
        checks.generator("rng", rng)
        if not 0 <= checks.number("margin", margin) < 0.5:
            raise ValueError(f"margin must be a fraction of each state's range, >= 0 and < 0.5, got {margin!r}")
        span = self.upper - self.lower
        q = rng.uniform(self.lower + margin * span, self.upper - margin * span)
        if self.palm == "free":
            quat = rng.normal(size=4)
            q[:4] = quat / np.linalg.norm(quat)
        return q

    def state_index(self, name: str) -> int:
        """Index of a state by name; ValueError listing the names when unknown."""
        try:
            return self.state_names.index(name)
        except ValueError:
            raise ValueError(f"unknown state {name!r}; states are {self.state_names}") from None

    def chain_states(self, name: str) -> list[int]:
        """Indices of finger `name`'s states (its actuated joints, base to tip); ValueError
        listing the fingers when unknown."""
        for chain in self.chains:
            if chain.name == name:
                return [self.state_index(f"{name}_{j.name}") for j in chain.joints if j.actuated]
        raise ValueError(f"unknown finger {name!r}; fingers are {self.chain_names}")

    # ------------------------------------------------------------------ kinematics
    def world_from_palm(self, q: np.ndarray) -> np.ndarray:
        """Palm pose (4, 4) of state q."""
        if self.palm == "free":
            # `matrix_from_quaternion`'s formula in Python floats (the same IEEE operations as on
            # numpy's scalars, at a fifth of their cost: a global search poses ~3,000 palms).
            w, x, y, z, tx, ty, tz = q[:7].tolist()
            return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y), tx],
                             [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x), ty],
                             [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y), tz],
                             [0.0, 0.0, 0.0, 1.0]])
        c, s = np.cos(q[2]), np.sin(q[2])  # rot_y(q[2]) and the table translation, in one go
        pose = _IDENTITY4.copy()  # filled in place: a third of the cost of a nested-list array
        pose[0, 0] = pose[2, 2] = c
        pose[0, 2], pose[2, 0] = s, -s
        pose[0, 3], pose[2, 3] = q[0], q[1]
        return pose

    def forward(self, q: np.ndarray) -> HandPose:
        """Forward kinematics: every DH frame of every chain in the world frame.

        The last FORWARD_CACHE_SIZE results are cached (the interface loop asks for the same
        state several times a step, the table constraint comes back to the state it started
        from); callers must treat the returned arrays as read-only."""
        if not (type(q) is np.ndarray and q.dtype == np.float64 and q.shape == (self.n_states,)
                and _all_finite(q)):  # the fast path skips conversions, not the checks
            q = self.check_state(q)
        key = q.tobytes()
        pose = self._poses.get(key)
        if pose is not None:
            return pose
        world_from_palm = self.world_from_palm(q)
        theta = self._theta0_by_depth.copy()  # depth-major, like `steps`
        theta[self._actuated_by_depth] += q[self._actuated_state_by_depth]
        ct, st = np.cos(theta), np.sin(theta)
        steps = self._step_template.copy()  # (depth, chain, 4, 4); rows 2 and 3 are constant
        # (-x) y is x (-y) to the bit: the negated constants are kept, one product each.
        ca, sa, a, neg_ca, neg_sa = self._twists_by_depth
        steps[..., 0, 0], steps[..., 0, 1], steps[..., 0, 2], steps[..., 0, 3] = ct, st * neg_ca, st * sa, a * ct
        steps[..., 1, 0], steps[..., 1, 1], steps[..., 1, 2], steps[..., 1, 3] = st, ct * ca, ct * neg_sa, a * st
        # Depth-major storage keeps each depth's (n_chains, 4, 4) block contiguous, so the
        # batched products run twice as fast; `frames` is a chain-major view of it.
        by_depth = np.empty((self.max_joints + 1, len(self.chains), 4, 4))
        np.matmul(world_from_palm, self._palm_from_base, out=by_depth[0])
        for j in range(self.max_joints):
            np.matmul(by_depth[j], steps[j], out=by_depth[j + 1])
        pose = HandPose(world_from_palm=world_from_palm, frames=by_depth.transpose(1, 0, 2, 3))
        if len(self._poses) >= FORWARD_CACHE_SIZE:
            del self._poses[next(iter(self._poses))]  # the oldest
        self._poses[key] = pose
        return pose

    def chain_link_segments(self, q: np.ndarray, chain: int, states: np.ndarray, values: np.ndarray) -> np.ndarray:
        """End points of chain `chain`'s links (`link_segments`' rows of that chain, in order)
        for q with its states `states` (the chain's own) set to each row of `values` (m,
        len(states)): shape (m, links of the chain, 2, 3), to the bit `forward`'s of each such
        state, without the other chains: a search tries many values of one finger."""
        frames = self._chain_frames(q, chain, states, values)
        return frames[self._link_frame_pairs[self.link_chain == chain], :, :3, 3].transpose(2, 0, 1, 3)

    def chain_tip(self, q: np.ndarray, chain: int) -> tuple[np.ndarray, np.ndarray]:
        """Chain `chain`'s fingertip centre (3,) at state q and its Jacobian (3, the chain's
        states, in `chain_states` order): to the bit `tips(forward(q))[chain]` and those columns
        of `point_jacobian` at it (the same operations), without the other chains (a finger's
        inverse kinematics)."""
        constants = self._chain_constants.get(chain)
        if constants is None:
            joints = np.flatnonzero(self._state_of_joint[chain] >= 0)  # the actuated joints, in order
            constants = (joints, self._state_of_joint[chain, joints], self._theta0_by_depth[:, chain].copy(),
                         self._step_template[:, chain].copy(), *(x[:, chain].copy() for x in self._twists_by_depth))
            self._chain_constants[chain] = constants
        joints, states, theta0, template, ca, sa, a, neg_ca, neg_sa = constants
        theta = theta0.copy()
        theta[joints] += q[states]
        ct, st = np.cos(theta), np.sin(theta)
        steps = template.copy()
        steps[:, 0, 0], steps[:, 0, 1], steps[:, 0, 2], steps[:, 0, 3] = ct, st * neg_ca, st * sa, a * ct
        steps[:, 1, 0], steps[:, 1, 1], steps[:, 1, 2], steps[:, 1, 3] = st, ct * ca, ct * neg_sa, a * st
        frames = np.empty((self.max_joints + 1, 4, 4))
        np.matmul(self.world_from_palm(q), self._palm_from_base[chain], out=frames[0])
        for j in range(self.max_joints):
            np.matmul(frames[j], steps[j], out=frames[j + 1])
        tip = frames[self.tip_frame[chain], :3, 3]
        # (The transpose of a (states, 3) array: the layout of `point_jacobian`'s columns, which the
        # products of their normal equations follow to the bit.)
        return tip, _cross(frames[joints, :3, 2], tip - frames[joints, :3, 3]).T

    def _chain_frames(self, q: np.ndarray, chain: int, states: np.ndarray, values: np.ndarray) -> np.ndarray:
        """`forward`'s frames of chain `chain` alone, (max_joints + 1, m, 4, 4), for q with its
        states `states` set to each row of `values` (m, len(states)): the same operations,
        batched over the values instead of the chains."""
        m = len(values)
        state = self._state_of_joint[chain]  # per depth: the state driving the joint, or -1
        theta = np.repeat(self._theta0_by_depth[:, chain, None], m, axis=1)  # (depth, m)
        trials = np.repeat(q[None], m, axis=0)
        trials[:, states] = values
        actuated = state >= 0
        theta[actuated] += trials[:, state[actuated]].T
        ct, st = np.cos(theta), np.sin(theta)
        steps = np.repeat(self._step_template[:, chain, None], m, axis=1)  # (depth, m, 4, 4)
        ca, sa, a, neg_ca, neg_sa = (x[:, chain, None] for x in self._twists_by_depth)
        steps[..., 0, 0], steps[..., 0, 1], steps[..., 0, 2], steps[..., 0, 3] = ct, st * neg_ca, st * sa, a * ct
        steps[..., 1, 0], steps[..., 1, 1], steps[..., 1, 2], steps[..., 1, 3] = st, ct * ca, ct * neg_sa, a * st
        frames = np.empty((self.max_joints + 1, m, 4, 4))
        frames[0] = self.world_from_palm(q) @ self._palm_from_base[chain]
        for j in range(self.max_joints):
            np.matmul(frames[j], steps[j], out=frames[j + 1])
        return frames

    def link_segments(self, pose: HandPose) -> np.ndarray:
        """End points of every link's central axis, shape (n_links, 2, 3)."""
        return pose.origins[self._link_chain_pairs, self._link_frame_pairs]

    def tips(self, pose: HandPose) -> np.ndarray:
        """Fingertip centres of every chain, shape (n_chains, 3), in `chain_names` order."""
        return pose.origins[np.arange(len(self.chains)), self.tip_frame]

    @property
    def palm_box(self) -> np.ndarray:
        """The eight corners of the palm box in the palm frame, shape (8, 3), in `BOX_CORNERS` order."""
        return self.palm_center + BOX_CORNERS * self.palm_half_extents

    def palm_corners(self, pose: HandPose) -> np.ndarray:
        """The eight corners of the palm box in the world frame, shape (8, 3)."""
        rotation, translation = pose.world_from_palm[:3, :3], pose.world_from_palm[:3, 3]
        return self.palm_box @ rotation.T + translation

    def fingertips(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Finger name -> fingertip centre (3,) in the world frame."""
        tips = self.tips(self.forward(q))
        return {name: tips[c].copy() for c, name in enumerate(self.chain_names)}

    def point_jacobian(
        self, q: np.ndarray, pose: HandPose, chain: np.ndarray, frame: np.ndarray, points: np.ndarray
    ) -> np.ndarray:
        """Kinematic Jacobians dP/dq of world points rigidly attached to DH frames.

        Computed the robotics way: a revolute joint contributes axis × lever arm; the palm
        contributes its translation and the derivative of its rotation.

        chain, frame : int arrays, shape (n,): the frame `frame` of chain `chain` carries
            point n (frame 0 is the palm-fixed base; a link moves with `link_frame`).
        points : shape (n, 3), world positions at state q (with `pose = forward(q)`).
        Returns shape (n, 3, n_states).
        """
        points = np.asarray(points, dtype=float)
        # Each actuated joint drives one state: point i's column of that state is the joint's
        # axis × lever arm where the joint moves the point (a joint before its frame), else 0.
        point, chain_of, joint, flat = self._joint_terms(chain, frame)
        # Starting from the palm translation's constant columns (zeros elsewhere): the joints'
        # terms and the palm rotation's write other columns.
        template = self._jacobian_templates.get(len(points))
        if template is None:
            template = np.zeros((len(points), 3, self.n_states))
            if self.palm == "free":
                template[:, :, 4:7] = np.eye(3)
            else:
                template[:, 0, 0] = template[:, 2, 1] = 1.0
            if len(self._jacobian_templates) >= 16:
                self._jacobian_templates.clear()
            self._jacobian_templates[len(points)] = template
        jac = template.copy()
        # (Written through the flat indices of jac[point, :, state]: the same entries, at a
        # fraction of the cost of that multi-axis index.)
        jac.reshape(-1)[flat] = _cross(pose.axes[chain_of, joint], points[point] - pose.origins[chain_of, joint])
        palm_origin = pose.world_from_palm[:3, 3]
        if self.palm == "free":
            rotation = pose.world_from_palm[:3, :3]
            in_palm = (points - palm_origin) @ rotation  # R^T (P - t), row-wise
            jac[:, :, 0:4] = np.einsum("kab,nb->nak", matrix_from_quaternion_derivatives(q[:4]), in_palm)
        else:
            lever = points - palm_origin  # e_y × lever = (lever_z, 0, -lever_x)
            jac[:, 0, 2] += lever[:, 2]
            jac[:, 2, 2] -= lever[:, 0]
        return jac

    def _joint_terms(self, chain: np.ndarray, frame: np.ndarray) -> tuple[np.ndarray, ...]:
        """For `point_jacobian`'s points carried by frames `frame` of chains `chain`: the
        (point, chain, joint) of every actuated joint that moves a point, each (u,), and the
        flat indices (u, 3) of the entries [point, :, state] of the (n, 3, n_states) Jacobian
        that the joint's state drives. Cached by the arrays' contents (a tracker asks for the
        same points every step)."""
        key = (chain.dtype.char, frame.dtype.char, chain.tobytes(), frame.tobytes())
        terms = self._joint_terms_cache.get(key)
        if terms is None:
            state = self._state_of_joint[chain]  # (n, max_joints); -1 where no state drives the joint
            point, joint = np.nonzero((np.arange(self.max_joints)[None, :] < frame[:, None]) & (state >= 0))
            flat = (point * 3 * self.n_states + state[point, joint])[:, None] + np.arange(3) * self.n_states
            terms = (point, chain[point], joint, flat)
            if len(self._joint_terms_cache) >= 16:
                self._joint_terms_cache.clear()
            self._joint_terms_cache[key] = terms
        return terms

    N_SHAPE_GLOBALS = 2
    """Shape parameters before the per-link ones in `shape_jacobian`: log length, log breadth factor."""

    def shape_jacobian(self, pose: HandPose, chain: np.ndarray, frame: np.ndarray, fraction: np.ndarray
                       ) -> np.ndarray:
        """Jacobians dP/dθ of points on the hand with respect to its shape, analytically.

        θ = (log hand-length factor, log hand-breadth factor, log factor of each link's
        length), relative to this model: a link's length enters its DH step as a translation
        (a along x_k, d along z_(k-1)), so scaling it by e^θ moves every point beyond it by
        that translation (a point on the link itself by `fraction` of it); the length factor
        scales every link and the anchors' palm-x positions, the breadth factor the anchors'
        palm y and z positions (see `tracker.shape`). Radii (also scaled by breadth) do not
        move the link axes and tips and have no part here.

        chain, frame : int arrays, shape (n,): the point lies on the link that frame `frame`
            of chain `chain` carries (frame 0: the base), at `fraction` (n,) of it from its
            inner end (1 for a tip or a frame origin).
        Returns shape (n, 3, 2 + n_links).
        """
        chain, frame = np.asarray(chain), np.asarray(frame)
        fraction = np.asarray(fraction, dtype=float)
        k, c = self.link_frame, self.link_chain
        frames = pose.frames
        step = self._link_a[:, None] * frames[c, k, :3, 0] + self._link_d[:, None] * frames[c, k - 1, :3, 2]
        weight = np.where(frame[:, None] > k[None, :], 1.0,
                          np.where(frame[:, None] == k[None, :], fraction[:, None], 0.0))
        weight *= chain[:, None] == c[None, :]
        g = self.N_SHAPE_GLOBALS
        out = np.empty((len(chain), 3, g + self.n_links))
        out[:, :, g:] = weight[:, None, :] * step.T[None, :, :]
        rotation = pose.world_from_palm[:3, :3]
        anchor = self._anchor[chain]
        out[:, :, 0] = out[:, :, g:].sum(axis=2) + anchor[:, 0:1] * rotation[:, 0]
        out[:, :, 1] = anchor[:, 1:2] * rotation[:, 1] + anchor[:, 2:3] * rotation[:, 2]
        return out


def _shape(shape: HandShape | None) -> HandShape:
    """The preset's `shape` argument: a HandShape, or None for today's hand."""
    if shape is None:
        return HandShape()
    if not isinstance(shape, HandShape):
        raise ValueError(f"shape must be a tracker.HandShape (or None for the preset hand), got {type(shape).__name__}")
    return shape


def _all_finite(arr: np.ndarray) -> bool:
    """Whether every entry of a 1-D float array is finite. Their sum is finite only if they are
    (Python's sum of the floats: a fifth of the cost of np.isfinite(arr).all(), and it never
    warns); a sum that overflows takes the entry-wise test."""
    return math.isfinite(sum(arr.tolist())) or bool(np.isfinite(arr).all())


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products over the last axis (np.cross is slow on small arrays)."""
    out = np.empty(a.shape if a.shape == b.shape else np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


# ---------------------------------------------------------------------- presets
_HALF_PI = np.pi / 2
# palm_from_base for a finger pointing distally: x0 = palm x, z0 = palm y (abduction axis).
_FINGER_BASE = rot_x(-_HALF_PI)


def _shaped(chain: Chain, shape: HandShape) -> Chain:
    """`chain` made to `shape`: link lengths times the length factor and the link's own
    factor, radii times the breadth factor, the anchor's palm x times the length factor and
    its y and z times the breadth factor (`tracker.shape`). Factors of 1 change nothing."""
    length, breadth = shape.length_factor, shape.breadth_factor
    joints = []
    for j in chain.joints:
        factor = length * (shape.link_factor(f"{chain.name}_{j.link}") if j.link else 1.0)
        joints.append(replace(j, a=j.a * factor, d=j.d * factor, radius=j.radius * breadth))
    x, y, z = chain.anchor
    return replace(chain, anchor=(x * length, y * breadth, z * breadth), joints=tuple(joints))


def _palm_box(half_extents: tuple[float, float, float], center: tuple[float, float, float], shape: HandShape
              ) -> dict[str, tuple[float, float, float]]:
    """The palm box made to `shape`: palm x (length) by the length factor, y and z by breadth."""
    factors = (shape.length_factor, shape.breadth_factor, shape.breadth_factor)
    return {"palm_half_extents": tuple(v * f for v, f in zip(half_extents, factors, strict=True)),
            "palm_center": tuple(v * f for v, f in zip(center, factors, strict=True))}


def _finger(
    name: str,
    anchor: tuple[float, float, float],
    lengths: tuple[float, float, float],
    radii: tuple[float, float, float],
    actuated: tuple[bool, bool, bool, bool] = (True, True, True, True),
    base_rotation: np.ndarray = _FINGER_BASE,
) -> Chain:
    """A planar finger: abduction, then MCP, PIP and DIP flexion (paper Fig. 1)."""
    return Chain(
        name=name,
        anchor=anchor,
        base_rotation=base_rotation,
        joints=(
            DHJoint("abd", a=0.0, alpha=-_HALF_PI, actuated=actuated[0]),
            DHJoint("mcp", a=lengths[0], alpha=0.0, actuated=actuated[1], radius=radii[0], link="proximal"),
            DHJoint("pip", a=lengths[1], alpha=0.0, actuated=actuated[2], radius=radii[1], link="middle"),
            DHJoint("dip", a=lengths[2], alpha=0.0, actuated=actuated[3], radius=radii[2], link="distal"),
        ),
    )


def _full_hand(shape: HandShape) -> HandModel:
    """An adult right hand of `shape`, palm towards -y at start; the preset's numbers are the
    nominal hand (`tracker.shape.NOMINAL_HAND_LENGTH`, `NOMINAL_HAND_BREADTH`)."""
    fingers = (
        _finger("index", (0.045, 0.0, -0.033), (0.042, 0.025, 0.019), (0.0085, 0.0078, 0.0072)),
        _finger("middle", (0.048, 0.0, -0.011), (0.046, 0.028, 0.020), (0.0088, 0.0080, 0.0074)),
        _finger("ring", (0.045, 0.0, 0.011), (0.043, 0.026, 0.019), (0.0083, 0.0076, 0.0070)),
        _finger("little", (0.040, 0.0, 0.032), (0.034, 0.020, 0.017), (0.0074, 0.0068, 0.0062)),
    )
    thumb = Chain(
        name="thumb",
        anchor=(-0.030, -0.004, -0.040),
        base_rotation=rot_y(0.9) @ _FINGER_BASE,
        joints=(
            DHJoint("cmc_abd", a=0.0, alpha=-_HALF_PI),
            DHJoint("cmc_flex", a=0.040, alpha=_HALF_PI, radius=0.0115, link="metacarpal"),
            DHJoint("mcp_abd", a=0.0, alpha=-_HALF_PI),
            DHJoint("mcp_flex", a=0.032, alpha=0.0, radius=0.0100, link="proximal"),
            DHJoint("ip", a=0.026, alpha=0.0, radius=0.0092, link="distal"),
        ),
    )
    joint_limits = {}
    for finger, abd in (("index", 0.35), ("middle", 0.30), ("ring", 0.30), ("little", 0.45)):
        joint_limits[f"{finger}_abd"] = (-abd, abd)
        joint_limits[f"{finger}_mcp"] = (-0.35, 1.57)
        joint_limits[f"{finger}_pip"] = (0.0, 1.75)
        joint_limits[f"{finger}_dip"] = (0.0, 1.40)
    joint_limits |= {
        "thumb_cmc_abd": (-0.5, 1.0),
        "thumb_cmc_flex": (-0.6, 0.8),
        "thumb_mcp_abd": (-0.3, 0.3),
        "thumb_mcp_flex": (-0.2, 1.0),
        "thumb_ip": (-0.3, 1.3),
    }
    start = {"palm_qw": 1.0, "palm_qx": 0.0, "palm_qy": 0.0, "palm_qz": 0.0}
    start |= {"palm_x": 0.0, "palm_y": 0.12, "palm_z": 0.0}
    for finger, abd in (("index", 0.28), ("middle", 0.09), ("ring", -0.10), ("little", -0.30)):
        start |= {f"{finger}_abd": abd, f"{finger}_mcp": 0.25, f"{finger}_pip": 0.25, f"{finger}_dip": 0.15}
    start |= {"thumb_cmc_abd": 0.35, "thumb_cmc_flex": 0.1, "thumb_mcp_abd": 0.0}
    start |= {"thumb_mcp_flex": 0.15, "thumb_ip": 0.15}
    return HandModel(
        name="full",
        palm="free",
        chains=tuple(_shaped(c, shape) for c in (*fingers, thumb)),
        palm_limits=((-1, 1), (-1, 1), (-1, 1), (-1, 1), (-0.25, 0.25), (0.03, 0.40), (-0.25, 0.25)),
        joint_limits=joint_limits,
        start=start,
        **_palm_box((0.045, 0.012, 0.046), (0.0, 0.0, 0.0), shape),
        shape=shape,
        preset=_full_hand,
    )


def _mouse_hand(shape: HandShape) -> HandModel:
    """The 3D-mouse hand (paper Fig. 4): the palm rests on the table (its frame origin on the
    table surface), index with 3 flexion DOF, little finger and thumb with abduction only.
    Fingers at rest lie on the table; the index lifts by hyperextension (negative MCP). Of
    `shape`: the anchors' heights scale with breadth like the radii, so fingers of any shape
    rest on the table."""
    index = _finger(
        "index", (0.045, 0.0095, -0.022), (0.042, 0.025, 0.019), (0.0095, 0.0088, 0.0080),
        actuated=(False, True, True, True),
    )
    little = _finger(
        "little", (0.040, 0.0082, 0.030), (0.034, 0.020, 0.017), (0.0082, 0.0076, 0.0070),
        actuated=(True, False, False, False),
    )
    thumb = Chain(
        name="thumb",
        anchor=(-0.005, 0.0100, -0.042),
        base_rotation=rot_y(0.8) @ _FINGER_BASE,
        joints=(
            DHJoint("abd", a=0.0, alpha=-_HALF_PI),
            DHJoint("mcp", a=0.034, alpha=0.0, actuated=False, radius=0.0100, link="proximal"),
            DHJoint("ip", a=0.028, alpha=0.0, actuated=False, radius=0.0092, link="distal"),
        ),
    )
    return HandModel(
        name="mouse",
        palm="table",
        chains=tuple(_shaped(c, shape) for c in (index, little, thumb)),
        palm_limits=((-0.05, 0.05), (-0.04, 0.04), (-0.4, 0.4)),
        joint_limits={
            "index_mcp": (-1.0, 0.0),
            "index_pip": (-0.1, 1.2),
            "index_dip": (0.0, 0.9),
            "little_abd": (-0.6, 0.25),
            "thumb_abd": (-0.4, 0.9),
        },
        start={
            "palm_x": 0.0, "palm_z": 0.0, "palm_ry": 0.0,
            "index_mcp": -0.35, "index_pip": 0.3, "index_dip": 0.15,
            "little_abd": -0.1, "thumb_abd": 0.0,
        },
        **_palm_box((0.045, 0.012, 0.040), (0.0, 0.012, 0.0), shape),
        shape=shape,
        preset=_mouse_hand,
    )
