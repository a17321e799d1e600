"""Calibration from images: a user's hand shape, estimated from a short gesture.

The user performs `calibration_motion` from the known start pose: the fingers in turn (two
at a time where they are not neighbours) flex (MCP, PIP and DIP bumps at different times, so
that every link is seen at several angles to its neighbours) and abduct; a free palm rolls a
little so that the flexion planes are not seen edge-on. `calibrate` takes the images of that
gesture, the nominal model and the start pose and estimates the shape θ = (log hand-length
factor, log hand-breadth factor, log factor of every link's length) jointly with every
frame's state: a batch Gauss-Newton over all frames with the shape shared, on the
tracker's own link and tip features and residuals (eq. 2-3, `Tracker.measure`, `Tracker.residuals`) and analytic
Jacobians (`HandModel.point_jacobian` for the states, `HandModel.shape_jacobian` for the
shape). Hand length and breadth are fitted first, on the start frame alone (its state is
known); then the whole shape and every state, the features of every frame re-measured
around the current estimate every few steps, each step solving the normal equations by
eliminating the per-frame states (Schur complement, one (n_states × n_states) block per
frame). Links that images cannot tell apart are scaled together (`link_groups`).

The prior (MAP): hand length and breadth are drawn towards the population's mean with its
covariance (`tracker.shape.Population.log_scale_prior`: ANSUR II, women and men in equal
numbers); every link factor towards 1 (Buchholz et al.'s proportional model) with standard
deviation `link_prior_sd`. The prior enters in pixels² as if the feature residuals had a
standard deviation of `feature_sd` pixels (by default the fit's own residual RMS). Where
the images constrain a link (a bending finger seen from the side) the data outweigh it.

Failure is reported, never guessed at: too few features found, a residual above
`max_residual_rms`, or estimated states that do not follow the gesture mean the images do
not show it, and `calibrate` returns the nominal model (with the report saying why).

Frame 0 must show the hand at the start pose q0; the instructed gesture is the initial guess
of every other frame's state, which is then estimated from the images.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from tracker import checks
from tracker.camera import Camera
from tracker.hand_model import HandModel
from tracker.rotations import quaternion_from_axis_angle
from tracker.shape import HAND_BREADTH_LIMITS, HAND_LENGTH_LIMITS, LINK_SCALE_LIMITS, HandShape, find_population
from tracker.tracker import Tracker, TrackerConfig

LINK_GROUPINGS = ("joints", "fingers")
"""How `calibrate` groups the links it scales together (`link_groups`)."""
CALIBRATION_FRAMES = 50
"""Frames of the default calibration gesture: 5 s at the paper's 10 Hz."""


@dataclass(frozen=True)
class CalibrationConfig:
    """Settings of `calibrate` (pixels, log factors)."""

    global_steps: int = 4
    """First, steps on hand length and breadth only (the links held at the proportional
    model), on the start frame alone (its state is known), re-measuring its features before
    each: a hand far from the nominal one is first brought close enough for every link's
    features to be found around it."""
    steps: int = 8
    """Then, steps on the whole shape."""
    steps_per_measurement: int = 4
    """Steps of the second stage on the same features: every this many the features of every
    frame are measured again around the current estimate (re-measuring at every step lets
    weakly observed directions wander with the features' sub-pixel biases)."""
    groups: str = "joints"
    """Links scaled by one factor (`link_groups`): "joints" (links with an actuated joint
    between them apart) or "fingers" (each finger's links together)."""
    population: str = "ansur2"
    """The population whose mean and covariance of hand length and breadth are the prior."""
    link_prior_sd: float = 0.1
    """Prior standard deviation of each link group's log length factor about the proportional
    model: a weak regulariser (no published figure for individual deviations is used), so
    that the images decide every link they measure and the prior only holds what they do not."""
    feature_sd: float | None = None
    """Standard deviation (pixels) of a feature residual, converting the prior to pixels²;
    None: estimated each iteration as the RMS of the residuals (at least `min_feature_sd`)."""
    min_feature_sd: float = 0.1
    """Floor of the estimated feature standard deviation (pixels)."""
    max_step: float = 0.08
    """Largest change of any shape log factor in one iteration (a trust region while the
    features are still measured around a wrong shape)."""
    min_found: float = 0.5
    """Failure when fewer than this fraction of all features (every link and tip in every
    camera and frame) are found in the last measurement."""
    max_residual_rms: float = 2.0
    """Failure when the residual RMS of the final fit exceeds this (pixels)."""
    min_gesture_match: float = 0.5
    """Failure when the estimated finger motion (from the start pose) matches the instructed
    one less than this (cosine similarity of the two over all frames and finger states; 1 for
    the same motion, about 0 for a hand that did not move): the images do not show the gesture."""
    tracker: TrackerConfig | None = None
    """Feature settings (and state damping, `TrackerConfig.stabiliser_*`); None: the defaults."""

    def __post_init__(self) -> None:
        # Each checked here, not where it is used: a float step count failed at the first list
        # repetition, a NaN threshold passed every fit (or none), a NaN count never stopped.
        checks.integer("global_steps", self.global_steps, minimum=0)
        checks.integer("steps", self.steps, minimum=1)
        checks.integer("steps_per_measurement", self.steps_per_measurement, minimum=1)
        if self.feature_sd is not None:
            checks.number("feature_sd", self.feature_sd, positive=True, unit="pixels")
        checks.number("min_feature_sd", self.min_feature_sd, positive=True, unit="pixels")
        # Infinity is a setting here: no prior on the links, no trust region, no residual test.
        checks.number("link_prior_sd", self.link_prior_sd, positive=True, infinite_ok=True)
        checks.number("max_step", self.max_step, positive=True, infinite_ok=True)
        checks.number("max_residual_rms", self.max_residual_rms, positive=True, unit="pixels", infinite_ok=True)
        if not 0 <= checks.number("min_found", self.min_found) <= 1:  # a fraction
            raise ValueError(f"min_found must be within 0-1, got {self.min_found!r}")
        if not -1 <= checks.number("min_gesture_match", self.min_gesture_match) <= 1:  # a cosine
            raise ValueError(f"min_gesture_match must be within -1-1, got {self.min_gesture_match!r}")
        find_population(self.population)
        if self.groups not in LINK_GROUPINGS:
            raise ValueError(f"groups must be one of {LINK_GROUPINGS}, got {self.groups!r}")
        if self.tracker is not None and not isinstance(self.tracker, TrackerConfig):
            raise ValueError(f"tracker must be a TrackerConfig or None, got {type(self.tracker).__name__}")


@dataclass
class CalibrationReport:
    """What `calibrate` did (on the returned model as ``model.calibration``)."""

    success: bool
    """The images showed the gesture and the fit is good: the returned model is calibrated."""
    reason: str
    """Why it failed ("" on success)."""
    shape: HandShape
    """The estimated shape (also on failure, for diagnosis; the returned model is then nominal)."""
    residual_rms: float
    """RMS of the final residuals over all frames (pixels); inf when no feature was measured
    in any frame (images with no hand), never NaN."""
    found_fraction: float
    """Features found in the last measurement over all features of all frames."""
    gesture_match: float
    """Cosine similarity of the estimated and the instructed finger motion (`min_gesture_match`)."""
    iterations: int
    """Gauss-Newton steps taken."""
    cpu_seconds: float
    """Process CPU time the calibration took (s)."""
    states: np.ndarray = field(repr=False)
    """The estimated state of every frame, shape (n_frames, n_states)."""
    link_sd: np.ndarray = field(repr=False)
    """Posterior standard deviation of each link's log factor (model.link_names order), from
    the final normal equations: small where the images constrain the link."""

    def as_dict(self) -> dict:
        """Plain numbers, for info dicts and JSON: what the inputs determine. `cpu_seconds` is
        left out: a measured time differs from run to run, and an env's info of the same seed
        must repeat (gymnasium's `check_env` compares them)."""
        return {"success": self.success, "reason": self.reason, "shape": self.shape.as_dict(),
                "residual_rms": self.residual_rms, "found_fraction": self.found_fraction,
                "gesture_match": self.gesture_match, "iterations": self.iterations}


# ---------------------------------------------------------------------- the gesture
GESTURE_AMPLITUDE = 0.2
"""Flexion of the gesture: each joint travels this fraction of its room from the start pose
towards its farther limit (a comfortable, deliberate bend, well inside the range)."""
ABDUCTION_AMPLITUDE = 0.12
"""Abduction of the full hand's fingers in the gesture (rad): small, so neighbours stay apart."""


def _bump(t: np.ndarray, start: float, end: float) -> np.ndarray:
    """A raised cosine from 0 to 1 and back over [start, end] of normalised time t."""
    x = np.clip((t - start) / (end - start), 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(2 * np.pi * x)


PALM_ROLL = 0.3
"""The free palm's roll about its long axis during the gesture (rad, towards the little finger):
with the palm flat, the fingers' flexion planes are vertical and seen edge-on from above and
from in front, where a finger's links look collinear and their lengths cannot be told
apart; rolled, the bends show."""


def calibration_motion(model: HandModel, n_frames: int = CALIBRATION_FRAMES, q0: np.ndarray | None = None
                       ) -> np.ndarray:
    """The states (n_frames, n_states) of the calibration gesture, from q0 (default: the
    start state) and back: the fingers in turn (two at a time where they are not neighbours)
    flex their joints (the proximal joint's bump spans the window, the next joints' bumps come later and
    shorter, so the joint angles vary independently) and abducts outwards. A free palm rolls
    by PALM_ROLL first and back last; a palm on the table keeps still."""
    _check_model(model)
    if not isinstance(n_frames, int | np.integer) or n_frames < 10:
        raise ValueError(f"n_frames must be an integer >= 10, got {n_frames!r}")
    q0 = model.start_state() if q0 is None else model.clip(q0)
    t = np.linspace(0.0, 1.0, int(n_frames))
    states = np.repeat(q0[None, :], len(t), axis=0)
    fingers_from, fingers_to = (0.12, 0.88) if model.palm == "free" else (0.0, 1.0)
    if model.palm == "free":
        ramp = np.clip(np.minimum(t / fingers_from, (1 - t) / (1 - fingers_to)), 0.0, 1.0)
        roll = PALM_ROLL * (0.5 - 0.5 * np.cos(np.pi * ramp))
        for k, angle in enumerate(roll):
            states[k, :4] = _quaternion_product(q0[:4], quaternion_from_axis_angle(np.array([1.0, 0.0, 0.0]), angle))
    chains = [c for c in model.chains if any(j.actuated for j in c.joints)]
    # Waves of fingers that move together: never two neighbours (a bent finger's tip would
    # cross its neighbour in the image), the thumb on its own; each wave has its own window.
    waves: list[list[int]] = []
    for i, chain in enumerate(chains):
        wave = next((w for w in waves if chain.name != "thumb" and all(
            abs(i - j) > 1 and chains[j].name != "thumb" for j in w)), None)
        if wave is None:
            waves.append([i])
        else:
            wave.append(i)
    width = (fingers_to - fingers_from) / len(waves)
    for i, chain in enumerate(chains):
        wave = next(k for k, w in enumerate(waves) if i in w)
        start = fingers_from + wave * width
        end = start + width
        actuated = [j for j in chain.joints if j.actuated]
        flexing = [j for j in actuated if "abd" not in j.name]
        for joint in actuated:
            s = model.state_index(f"{chain.name}_{joint.name}")
            room_up, room_down = model.upper[s] - q0[s], q0[s] - model.lower[s]
            if "abd" in joint.name and flexing:
                # A flexing finger's abduction: small and outwards (the way the finger already
                # points from the hand's middle), so that it does not meet its neighbour.
                sign = 1.0 if q0[s] > 0 or (q0[s] == 0 and room_up >= room_down) else -1.0
                amplitude = min(ABDUCTION_AMPLITUDE, 0.5 * (room_up if sign > 0 else room_down))
                states[:, s] += sign * amplitude * _bump(t, start, end)
                continue
            sign = 1.0 if room_up >= room_down else -1.0
            k = flexing.index(joint) if joint in flexing else 0
            # Later joints' bumps start later and end sooner: angles decorrelate.
            lo, hi = start + k * 0.12 * width, end - (len(flexing) - 1 - k) * 0.05 * width - k * 0.05 * width
            states[:, s] += sign * GESTURE_AMPLITUDE * max(room_up, room_down) * _bump(t, lo, hi)
    return np.array([model.clip(q) for q in states])


def _check_model(model: HandModel) -> None:
    if not isinstance(model, HandModel):
        raise ValueError(f"model must be a tracker.HandModel (HandModel.mouse() or .full()), "
                         f"got {type(model).__name__}")


def _quaternion_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b of (w, x, y, z) quaternions: rotation b in the frame of a."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


# ---------------------------------------------------------------------- calibration
def calibrate(model: HandModel, cameras: Sequence[Camera], frames: Sequence[Sequence[np.ndarray]],
              q0: np.ndarray, config: CalibrationConfig | None = None) -> HandModel:
    """The calibrated `HandModel` from the images of the calibration gesture.

    model : the nominal hand (a preset, `HandModel.mouse()` or `.full()`, of any shape).
    cameras : the calibrated cameras the images come from.
    frames : one entry per frame of `calibration_motion(model, len(frames), q0)`, each the
        list of grey images, one per camera (as `Tracker.update` takes them).
    q0 : the known start pose (frame 0).
    Returns the calibrated model, or on failure a copy of `model`; either carries the
    `CalibrationReport` as ``.calibration``. Malformed input raises ValueError."""
    if config is not None and not isinstance(config, CalibrationConfig):
        raise ValueError(f"config must be a CalibrationConfig (e.g. rig.calibration_config) or None, "
                         f"got {type(config).__name__}")
    config = config or CalibrationConfig()
    cpu0 = time.process_time()
    _check_model(model)
    if model.shape is None:
        raise ValueError(f"hand model {model.name!r} was not built from a preset; calibration needs "
                         "HandModel.mouse() or HandModel.full()")
    if not isinstance(frames, Iterable):
        raise ValueError(f"frames must be a sequence of frames, each a list of images (one per camera), "
                         f"got {type(frames).__name__}")
    frames = list(frames)
    if len(frames) < 10:
        raise ValueError(f"calibration needs the images of at least 10 frames, got {len(frames)}")
    checker = Tracker(model, cameras, q0, config.tracker)
    images = [checker.check_images(f) for f in frames]
    q0 = checker.q.copy()
    gesture = calibration_motion(model, len(frames), q0)

    n, n_links = model.n_states, model.n_links
    g = HandModel.N_SHAPE_GLOBALS
    base_shape = model.shape
    # Unknowns φ: the two global log factors and one log factor per rigid group of links;
    # θ = M φ gives every link's (`HandModel.shape_jacobian` order).
    groups = link_groups(model, config.groups)
    mixing = np.zeros((g + n_links, g + len(groups)))
    mixing[:g, :g] = np.eye(g)
    for k, members in enumerate(groups):
        mixing[g + np.array(members), g + k] = 1.0
    mu_global, cov_global = find_population(config.population).log_scale_prior()
    # Each group's factor towards the proportional model (1, relative to any link_scale of `model`).
    link_mean = -np.log([base_shape.link_factor(name) for name in model.link_names])
    prior_mean = np.concatenate([mu_global - np.log([base_shape.length_factor, base_shape.breadth_factor]),
                                 [link_mean[members].mean() for members in groups]])
    prior_precision = np.zeros((len(prior_mean), len(prior_mean)))
    prior_precision[:g, :g] = np.linalg.inv(cov_global)
    prior_precision[g:, g:] = np.eye(len(groups)) / config.link_prior_sd**2

    phi = np.zeros(len(prior_mean))  # log factors relative to `model`
    states = gesture.copy()
    states[0] = q0
    found_fraction, residual_rms, iterations = 0.0, float("inf"), 0
    link_sd = np.full(n_links, np.inf)
    # The schedule: (unknowns free, measure before the step), then a last measurement only.
    free_globals = np.arange(len(phi)) < g
    schedule = [(free_globals, True)] * config.global_steps + [
        (np.ones(len(phi), dtype=bool), k % config.steps_per_measurement == 0) for k in range(config.steps)]
    schedule.append((None, True))
    measured_all: list = []
    for free, remeasure in schedule:
        current = model.with_shape(_shape_from(base_shape, model, mixing @ phi))
        trk = Tracker(current, cameras, q0, config.tracker)
        stabiliser = trk.stabiliser
        if remeasure:
            # The first stage fits the start frame alone: its state is known, so hand length
            # and breadth come out without the other frames' states wandering meanwhile.
            in_use = images[:1] if free is free_globals else images
            measured_all = [trk.measure(frame, states[t])[0] for t, frame in enumerate(in_use)]
        h_shape = np.zeros_like(prior_precision)  # the data's normal equations, states eliminated
        g_shape = np.zeros(len(phi))
        blocks = []
        sq_sum, n_res, n_found = 0.0, 0, 0
        for t, measured in enumerate(measured_all):
            n_found += sum(len(m.link_index) + len(m.tip_chain) for m in measured)
            residual, jac = trk.residuals(states[t], measured, with_shape=True)
            blocks.append(None)
            if len(residual) == 0 or not (np.isfinite(residual).all() and np.isfinite(jac).all()):
                continue
            sq_sum += float(residual @ residual)
            n_res += len(residual)
            j_q, j_s = jac[:, :n], jac[:, n:] @ mixing
            h_shape += j_s.T @ j_s
            g_shape += j_s.T @ residual
            if t == 0:  # the start pose is known
                continue
            if model.palm == "free":  # quaternion steps tangent to the unit sphere, as the tracker's
                quat = states[t, :4]
                j_q[:, :4] -= np.outer(j_q[:, :4] @ quat, quat)
            a = j_q.T @ j_q + stabiliser  # the tracker's own damping of each state
            b, grad = j_q.T @ j_s, j_q.T @ residual
            solved = np.linalg.solve(a, np.column_stack([b, grad]))
            a_inv_b, a_inv_g = solved[:, :-1], solved[:, -1]
            h_shape -= b.T @ a_inv_b
            g_shape -= b.T @ a_inv_g
            blocks[-1] = (a_inv_b, a_inv_g)
        found_fraction = n_found / (len(measured_all) * len(cameras) * (n_links + len(model.chains)))
        if n_res == 0:  # nothing measured in any frame (no hand in the images): no fit at all
            residual_rms = float("inf")
            break
        residual_rms = float(np.sqrt(sq_sum / n_res))
        feature_sd = config.feature_sd or max(residual_rms, config.min_feature_sd)
        h_shape += feature_sd**2 * prior_precision
        g_shape += feature_sd**2 * prior_precision @ (phi - prior_mean)
        try:
            covariance = feature_sd**2 * np.linalg.inv(h_shape)
            link_sd = np.sqrt(np.diag(mixing @ covariance @ mixing.T))[g:]
            if free is None:
                break
            step = np.zeros(len(phi))
            step[free] = np.linalg.solve(h_shape[np.ix_(free, free)], g_shape[free])
        except np.linalg.LinAlgError:
            break
        if not np.isfinite(step).all():
            break
        biggest = np.abs(step).max()
        if biggest > config.max_step:
            step *= config.max_step / biggest
        phi = phi - step
        iterations += 1
        for t, block in enumerate(blocks):
            if block is not None:
                a_inv_b, a_inv_g = block
                states[t] = trk.clip(states[t] - (a_inv_g - a_inv_b @ step))

    theta = mixing @ phi
    shape = _shape_from(base_shape, model, theta)
    fingers = np.array([not n.startswith("palm_") for n in model.state_names])
    instructed, estimated = (gesture - q0)[:, fingers].ravel(), (states - q0)[:, fingers].ravel()
    gesture_match = float(instructed @ estimated / max(np.linalg.norm(instructed) * np.linalg.norm(estimated), 1e-12))
    reason = ""
    if not found_fraction >= config.min_found:
        reason = f"only {found_fraction:.0%} of the features were found (need {config.min_found:.0%})"
    elif not residual_rms <= config.max_residual_rms:
        reason = f"residual RMS {residual_rms:.2f} px exceeds {config.max_residual_rms} px"
    elif not gesture_match >= config.min_gesture_match:
        reason = f"the estimated motion does not follow the gesture (match {gesture_match:.2f})"
    result = model.with_shape(shape) if not reason else model.with_shape(base_shape)
    result.calibration = CalibrationReport(
        success=not reason, reason=reason, shape=shape, residual_rms=residual_rms, found_fraction=found_fraction,
        gesture_match=gesture_match, iterations=iterations, cpu_seconds=time.process_time() - cpu0, states=states,
        link_sd=link_sd)
    return result


def link_groups(model: HandModel, by: str = "joints") -> list[list[int]]:
    """The links (indices) whose lengths calibration scales by one factor; within a group the
    proportional model's split is kept. by="joints": consecutive links of a chain with no
    actuated joint between them, which move as one rigid body, so that where one ends and the
    next begins is invisible (the mouse hand's little finger and thumb); by="fingers": all the
    links of a finger (for views that see the flexion planes edge-on, where a finger's links
    look collinear and only its whole length is measured)."""
    if by not in LINK_GROUPINGS:
        raise ValueError(f"link grouping must be one of {LINK_GROUPINGS}, got {by!r}")
    if by == "fingers":
        return [[int(i) for i in np.flatnonzero(model.link_chain == c)] for c in range(len(model.chains))]
    groups: list[list[int]] = []
    for c, chain in enumerate(model.chains):
        previous: int | None = None
        for i in np.flatnonzero(model.link_chain == c):
            joint = chain.joints[model.link_frame[i] - 1]  # the joint the link turns with
            if previous is None or joint.actuated:
                groups.append([int(i)])
            else:
                groups[-1].append(int(i))
            previous = int(i)
    return groups


def _shape_from(base: HandShape, model: HandModel, theta: np.ndarray) -> HandShape:
    """`base` changed by the log factors θ (relative to it); factors kept within the limits."""
    g = HandModel.N_SHAPE_GLOBALS
    length = float(np.clip(base.hand_length * np.exp(theta[0]), *HAND_LENGTH_LIMITS))
    breadth = float(np.clip(base.hand_breadth * np.exp(theta[1]), *HAND_BREADTH_LIMITS))
    links = {name: float(np.clip(base.link_factor(name) * np.exp(theta[g + i]), *LINK_SCALE_LIMITS))
             for i, name in enumerate(model.link_names)}
    return HandShape(hand_length=length, hand_breadth=breadth, link_scale=links)
