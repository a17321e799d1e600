"""A scripted user of the 3D mouse: minimum-jerk reaches, motor noise, corrective submovements, clicks.

The user sees what a person would: the display (the observed cursor, which lags and jitters
because the DigitEyes tracker produced it, the buttons and the task's objects: the
observation) and its own hand (proprioception: the observation's ``hand_*`` part). It knows
the interface's gains (the mapping's `ScalingConfig`), as a practised user would, and its
own body (the hand model's kinematics and the hand's maximum speeds). It never reads
``info``.

Each reach is a sequence of submovements (Meyer et al. 1988; Woodworth's two components):

1. a *look*: the visual error ``e = aim - cursor_seen`` (the aim is the target centre);
2. a *plan*: the cursor displacement ``e`` (with amplitude and direction noise) turned into a
   hand displacement by the inverse of the mapping: palm x, z for the pole base; the index
   fingertip's height for the cursor height, reached by `index_mcp` alone (pip and dip are
   held), inverted numerically through the model's forward kinematics;
3. a *minimum-jerk* movement of the hand to that goal (Flash & Hogan 1985), lasting
   ``MT = max(a + b·log2(|e| / W + 1), speed limits)`` (Fitts-like planning, slowed down so
   that the peak speeds stay below what the tracker follows at the camera rate), sent to the
   env as normalised velocity commands with signal-dependent motor noise;
4. a *reaction time* with the hand still, then the next look.

When a look finds the cursor inside the target (a margin inside its radius) on
``dwell_steps`` consecutive steps, the user clicks: the thumb abducts beyond the select
button's press threshold (further if the display does not show the button down) and back,
in minimum-jerk strokes (abrupt thumb strokes make the tracker misjudge the other fingers).
For the sphere task the same reach brings the cursor into the sphere, the thumb presses and
holds (grab), the reach carries the sphere to the goal (aiming the cursor so that the
sphere's centre lands on the goal's), and the thumb comes back (release).

    user = ScriptedUser(env, ScriptedUserConfig(), seed=0)
    obs, info = env.reset(seed=0)
    user.reset(obs, info)
    while True:
        obs, reward, terminated, truncated, info = env.step(user.act(obs, info))
        if terminated or truncated:
            break
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from digiteyes_env.envs import affordances
from digiteyes_env.motion import MINIMUM_JERK_PEAK, minimum_jerk
from tasks import SphereConfig


@dataclass(frozen=True)
class ScriptedUserConfig:
    """How the scripted user moves, looks and clicks (seconds, metres, radians)."""

    reaction_time: float = 0.2
    """Time from a new target, or from the end of a submovement, to the next look and plan
    (s); the hand is held still meanwhile. Rounded up to whole control steps."""
    fitts_a: float = 0.2
    """Intercept a of the planned movement time MT = a + b·log2(D / W + 1) (s)."""
    fitts_b: float = 0.2
    """Slope b of the planned movement time (s/bit); D is the seen distance to the aim, W
    the target's diameter (or the goal tolerance's, carrying the sphere)."""
    min_movement_time: float = 0.3
    """Shortest submovement (s)."""
    max_palm_speed: float = 0.06
    """Peak palm speed a plan may reach (m/s, hand metres). A minimum-jerk movement of
    length L in time T peaks at 1.875·L/T, so T >= 1.875·L / max_palm_speed. At the
    paper's 10 Hz camera the tracker followed palm moves peaking at 6 cm/s in pointing runs
    (no track losses in 360 trials); faster users lose it more often."""
    max_finger_speed: float = 0.45
    """Peak index-joint speed a plan may reach (rad/s); the tracker loses the index finger
    above ~0.6 rad/s at 10 Hz."""
    motor_noise: float = 0.05
    """The user's own signal-dependent motor noise: each step's velocity command is
    multiplied by (1 + motor_noise · N(0, 1)) per state (Harris & Wolpert 1998). Independent
    of, and in addition to, the env's `HandSimConfig.motor_noise`."""
    amplitude_noise: float = 0.06
    """Relative SD of each submovement's planned amplitude (planning noise: the endpoint
    spread grows with the distance moved)."""
    direction_noise: float = 0.03
    """SD of the isotropic planning error of each submovement's goal, relative to its
    amplitude."""
    perception_noise: float = 0.0005
    """SD of the user's error in reading the cursor's position off the display (display m)."""
    accept_fraction: float = 0.7
    """A look judges the cursor inside when its seen distance to the aim is below this
    fraction of the target radius (or of the goal tolerance)."""
    dwell_steps: int = 2
    """Consecutive looks judging the cursor inside before the user clicks (verification)."""
    click_angle: float = 0.6
    """Thumb abduction a click aims for (rad); the select button's press threshold is
    0.45 rad by default (`ScalingConfig.thumb`)."""
    click_max_angle: float = 0.85
    """If the display does not show the button down at `click_angle`, the thumb presses on up
    to this angle (rad) before giving up and releasing."""
    click_speed: float = 1.5
    """Peak thumb speed of the minimum-jerk press and release strokes (rad/s). Fast strokes
    (constant 2 rad/s, or abrupt starts and stops) disturb the tracker's estimates of the
    other fingers: the paper's thumb-to-height coupling."""
    click_margin: float = 0.05
    """Releasing, the thumb goes back to within this of its rest angle (rad), well below the
    button's release threshold."""
    max_corrections: int = 30
    """Submovements per target before the user stops correcting and clicks where it is."""

    def __post_init__(self) -> None:
        for name in ("reaction_time", "fitts_a", "fitts_b", "motor_noise", "amplitude_noise", "direction_noise",
                     "perception_noise"):
            if getattr(self, name) < 0:
                raise ValueError(f"ScriptedUserConfig.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("min_movement_time", "max_palm_speed", "max_finger_speed", "click_speed", "accept_fraction"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ScriptedUserConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.dwell_steps < 1 or self.max_corrections < 1:
            raise ValueError("ScriptedUserConfig.dwell_steps and max_corrections must be >= 1")
        if not self.click_max_angle >= self.click_angle:
            raise ValueError("ScriptedUserConfig.click_max_angle must be >= click_angle")


@dataclass
class _Submovement:
    """A planned minimum-jerk movement of the hand from `start` to `goal` over `n_steps` steps."""

    start: np.ndarray
    goal: np.ndarray
    n_steps: int
    k: int = 0

    def position(self, k: int) -> np.ndarray:
        return self.start + (self.goal - self.start) * minimum_jerk(k / self.n_steps)

    @property
    def done(self) -> bool:
        return self.k >= self.n_steps


class ObservationReader:
    """Named access to an env's vector observation (its `Affordances.layout`)."""

    def __init__(self, env) -> None:
        offer = affordances(env)
        names = [name for name, _ in offer.layout]
        self.index = {name: i for i, name in enumerate(names)}
        self.model = offer.model
        state_names = self.model.state_names
        self._hand = np.array([self.index[f"hand_{n}"] for n in state_names])
        self._mid = (self.model.upper + self.model.lower) / 2
        self._span = (self.model.upper - self.model.lower) / 2

    def has(self, name: str) -> bool:
        return name in self.index

    def get(self, obs: np.ndarray, *names: str) -> np.ndarray:
        return np.array([obs[self.index[n]] for n in names], dtype=float)

    def cursor(self, obs: np.ndarray) -> np.ndarray:
        return self.get(obs, "cursor_x", "cursor_y", "cursor_z")

    def select(self, obs: np.ndarray) -> bool:
        return bool(obs[self.index["button_select"]] > 0.5)

    def hand(self, obs: np.ndarray) -> np.ndarray:
        """Own hand state, unscaled from [-1, 1] by the model's limits."""
        return self._mid + self._span * np.asarray(obs, dtype=float)[self._hand]


class ScriptedUser:
    """A scripted user (see the module docstring) for DigitEyes/Pointing-v0 and
    DigitEyes/SphereManipulation-v0 (on DigitEyes/Free-v0 it holds the hand still).

    A sensor-paced driver for tracker studies, not a model of people: its parameters
    (`ScriptedUserConfig`: reaction and movement times, planning and perception noise, the
    acceptance margin) are not from the literature, and its speed limits are set by what the
    tracker follows at the camera rate. The model of people pointing, with published
    parameters, is `agents.human.HumanUser`.

    env: the (wrapped) env it acts in, read once for the layout of its observation, the
    interface mapping's gains and button thresholds, the hand model, the hand's maximum
    speeds, the time step and (sphere task) the sizes of the sphere and the goal, which the
    display shows. Per step it reads only the observation, never ``info``.
    seed: of the user's own noise (perception, planning, motor).

    Counters for bookkeeping: `submovements` (planned for the current target), `clicks`.
    """

    def __init__(self, env, config: ScriptedUserConfig | None = None, seed: int | None = None) -> None:
        offer = affordances(env)
        if offer.observation_mode != "vector":
            raise ValueError("ScriptedUser reads the vector observation: make the env with observation='vector'")
        self.config = config or ScriptedUserConfig()
        self.rng = np.random.default_rng(seed)
        self.model = offer.model
        self.dt = offer.dt
        self.max_speed = offer.max_speed
        self.mapping = offer.mapping  # the interface as the user knows it: its scaling and inverse
        self.reader = ObservationReader(env)
        thumb = self.mapping.config.thumb
        self.press_threshold = thumb.press
        self.release_threshold = thumb.release
        self.i_thumb = self.model.state_index(thumb.state)
        self.rest_thumb = float(self.model.start_state()[self.i_thumb])
        m = self.model
        self.i_x, self.i_z, self.i_mcp = (m.state_index(n) for n in ("palm_x", "palm_z", "index_mcp"))
        if self.reader.has("task_target_x"):
            self.task = "pointing"
        elif self.reader.has("task_sphere_x"):
            self.task = "sphere"
            assert isinstance(offer.task_config, SphereConfig)
            self.sphere_radius = float(offer.task_config.sphere_radius)
            self.goal_tolerance = float(offer.task_config.goal_tolerance)
        else:
            self.task = "free"
        self._reaction_steps = int(np.ceil(self.config.reaction_time / self.dt - 1e-9))
        self._min_steps = max(1, int(np.ceil(self.config.min_movement_time / self.dt - 1e-9)))
        self.reset_state()

    # ------------------------------------------------------------------ User protocol
    def reset_state(self) -> None:
        self._move: _Submovement | None = None
        self._wait = self._reaction_steps
        self._dwell = 0
        self._aim_key: tuple | None = None
        self._trial_time = -np.inf
        self._thumb = "rest"  # rest | press | hold | release
        self._thumb_goal = "click"  # what a press is for: click (press, release) or grab (press, hold)
        self._thumb_stroke: _Submovement | None = None
        self.submovements = 0
        self.clicks = 0

    def reset(self, obs: np.ndarray, info: dict | None = None) -> None:
        """Start an episode at its first observation (info is not read)."""
        self.reset_state()
        self._update_aim(np.asarray(obs, dtype=float))

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        """The action (float32 (8,), in [-1, 1]) for this observation (info is not read)."""
        obs = np.asarray(obs, dtype=float)
        q = self.reader.hand(obs)
        velocity = np.zeros(self.model.n_states)  # rad/s or m/s per state
        if self.task != "free":
            aim, tolerance, intent = self._update_aim(obs)
            velocity += self._reach(obs, q, aim, tolerance, intent)
            velocity[self.i_thumb] = self._thumb_velocity(obs, q)
        command = velocity / self.max_speed
        if self.config.motor_noise > 0:
            command = command * (1.0 + self.config.motor_noise * self.rng.standard_normal(command.shape))
        return np.clip(command, -1.0, 1.0).astype(np.float32)

    # ------------------------------------------------------------------ what to aim at
    def _update_aim(self, obs: np.ndarray) -> tuple[np.ndarray, float, str]:
        """(aim point for the cursor, tolerance radius, intent) from the display; a changed
        target restarts the reach after a reaction time."""
        r = self.reader
        if self.task == "pointing":
            target = r.get(obs, "task_target_x", "task_target_y", "task_target_z")
            radius = float(obs[r.index["task_target_radius"]])
            trial_time = float(obs[r.index["task_trial_time"]])
            key = (*np.round(target, 6), round(radius, 6))
            new_trial = trial_time < self._trial_time - 1e-9
            self._trial_time = trial_time
            aim, tolerance, intent = target, radius, "click"
        elif self.task == "sphere":
            held = obs[r.index["task_held"]] > 0.5
            sphere = r.get(obs, "task_sphere_x", "task_sphere_y", "task_sphere_z")
            if held:
                goal = r.get(obs, "task_goal_x", "task_goal_y", "task_goal_z")
                offset = sphere - r.cursor(obs)  # the sphere keeps its grab offset from the cursor
                aim, tolerance, intent = goal - offset, self.goal_tolerance, "release"
                key = ("carry", *np.round(goal, 6))
            else:
                aim, tolerance, intent = sphere, self.sphere_radius, "grab"
                key = ("reach", *np.round(sphere, 6))
            new_trial = False
        else:
            return np.zeros(3), 0.0, "none"
        if key != self._aim_key or new_trial:
            if self._aim_key is not None:  # not at reset: the display changed; look again after reacting
                self._move = None
                self._wait = self._reaction_steps
                if self._thumb == "press" and self.task == "pointing":
                    self._thumb = "release"  # a click begun for the old target (timed out) is abandoned
            self._aim_key = key
            self._dwell = 0
            self.submovements = 0
        return aim, tolerance, intent

    # ------------------------------------------------------------------ reaching
    def _reach(self, obs: np.ndarray, q: np.ndarray, aim: np.ndarray, tolerance: float, intent: str) -> np.ndarray:
        velocity = np.zeros(self.model.n_states)
        if self._move is not None:
            move = self._move
            velocity = (move.position(move.k + 1) - move.position(move.k)) / self.dt
            move.k += 1
            if move.done:
                self._move = None
                self._wait = self._reaction_steps
            velocity[self.i_thumb] = 0.0
            return velocity
        if self._wait > 0:
            self._wait -= 1
            return velocity
        if self._thumb in ("press", "release") or (intent != "release" and self._thumb == "hold"):
            return velocity  # the hand is still while the thumb clicks
        seen = self.reader.cursor(obs) + self.config.perception_noise * self.rng.standard_normal(3)
        error = aim - seen
        distance = float(np.linalg.norm(error))
        if distance <= self.config.accept_fraction * tolerance or self.submovements >= self.config.max_corrections:
            self._dwell += 1
            if self._dwell >= self.config.dwell_steps:
                self._dwell = 0
                self._start_thumb(intent)
            return velocity
        self._dwell = 0
        self._plan(q, error, 2.0 * tolerance)
        return self._reach(obs, q, aim, tolerance, intent)

    def _plan(self, q: np.ndarray, error: np.ndarray, width: float) -> None:
        """Plan a minimum-jerk submovement of the hand that should move the cursor by `error`."""
        c = self.config
        distance = float(np.linalg.norm(error))
        planned = error * (1.0 + c.amplitude_noise * self.rng.standard_normal())
        planned = planned + c.direction_noise * distance * self.rng.standard_normal(3)
        goal = self.mapping.goal_state(q, planned)
        goal[self.i_thumb] = q[self.i_thumb]
        delta = np.abs(goal - q)
        palm = max(delta[self.i_x], delta[self.i_z])
        fingers = delta[self.i_mcp]
        duration = max(
            c.min_movement_time,
            c.fitts_a + c.fitts_b * float(np.log2(distance / max(width, 1e-9) + 1.0)),
            MINIMUM_JERK_PEAK * palm / c.max_palm_speed,
            MINIMUM_JERK_PEAK * fingers / c.max_finger_speed,
        )
        n_steps = max(self._min_steps, int(np.ceil(duration / self.dt - 1e-9)))
        self._move = _Submovement(start=q.copy(), goal=goal, n_steps=n_steps)
        self.submovements += 1

    # ------------------------------------------------------------------ the thumb button
    def _start_thumb(self, intent: str) -> None:
        if intent in ("click", "grab") and self._thumb == "rest":
            self._thumb, self._thumb_goal, self._thumb_stroke = "press", intent, None
        elif intent == "release" and self._thumb == "hold":
            self._thumb = "release"

    def _thumb_velocity(self, obs: np.ndarray, q: np.ndarray) -> float:
        """Thumb speed (rad/s) this step, advancing the click state machine: the thumb moves
        in minimum-jerk strokes (press, release), which the tracker follows far better than
        strokes of constant speed."""
        c = self.config
        thumb = float(q[self.i_thumb])
        seen_down = self.reader.select(obs)
        if self._thumb == "press":
            stroke = self._thumb_stroke
            if stroke is not None and stroke.done:
                pressed_hard = float(stroke.goal[0]) >= c.click_max_angle - 1e-9
                if seen_down or pressed_hard:
                    if self._thumb_goal == "click":
                        self.clicks += 1
                        self._thumb = "release"
                    else:
                        self._thumb = "hold"  # a grab that did not take is let go below
                else:  # the display does not show the button down: press harder
                    return self._stroke(thumb, c.click_max_angle)
            else:
                return self._stroke(thumb, c.click_angle if stroke is None else float(stroke.goal[0]))
        if self._thumb == "hold":
            if self.task == "sphere" and not self._held_seen(obs):
                self._thumb = "release"  # the grab did not take, or the sphere was dropped: let go
            else:
                return self._stroke(thumb, float(self._thumb_stroke.goal[0]) if self._thumb_stroke else c.click_angle)
        if self._thumb == "release":
            stroke = self._thumb_stroke
            if stroke is not None and stroke.done and float(stroke.goal[0]) == self.rest_thumb and not seen_down:
                self._thumb = "rest"
                self._thumb_stroke = None
            else:
                return self._stroke(thumb, self.rest_thumb)
        if abs(thumb - self.rest_thumb) > c.click_margin:  # drifted (motor noise): back to rest
            self._thumb = "release"
            return self._stroke(thumb, self.rest_thumb)
        return 0.0

    def _stroke(self, thumb: float, goal: float) -> float:
        """Velocity (rad/s) this step of a minimum-jerk thumb stroke to `goal` (planned anew
        when the goal changes), peaking at `click_speed`."""
        stroke = self._thumb_stroke
        if stroke is None or float(stroke.goal[0]) != goal:
            duration = MINIMUM_JERK_PEAK * abs(goal - thumb) / self.config.click_speed
            n_steps = max(1, int(np.ceil(duration / self.dt - 1e-9)))
            stroke = self._thumb_stroke = _Submovement(np.array([thumb]), np.array([goal]), n_steps)
        if stroke.done:
            return 0.0
        velocity = float(stroke.position(stroke.k + 1)[0] - stroke.position(stroke.k)[0]) / self.dt
        stroke.k += 1
        return velocity

    def _held_seen(self, obs: np.ndarray) -> bool:
        return bool(obs[self.reader.index["task_held"]] > 0.5)
