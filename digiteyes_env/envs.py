"""The gymnasium environments of the 3D mouse: the whole interface loop of the paper, headless.

One step (one display frame, 1/control_hz): the user's action moves the simulated hand
(normalised velocity per state); the camera captures it at its own rate and the DigitEyes
tracker estimates the hand state from the image (or an ideal sensor reports it); the interface
mapping turns each estimate into the cursor and buttons at the instant it becomes available
(capture + processing_delay, exact at any control rate) and the task scores it there. Track
losses are reported in ``info``, never raised.

Clocks: the control (display) rate and the camera rate are independent; the time of a step is
``steps · (1 / control_hz)`` (no accumulated rounding), episode limits are in seconds.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from digiteyes_env import MAX_EPISODE_SECONDS
from digiteyes_env.hand_sim import HandSimConfig, HandSimulation
from digiteyes_env.interface import MappingConfig, ScalingMapping, make_mapping
from digiteyes_env.rigs import rig as make_rig
from digiteyes_env.sensor import Sensor as HandSensor
from digiteyes_env.sensor import SensorConfig
from tasks import FreeTask, PointingConfig, PointingTask, SphereConfig, SphereTask
from tasks.base import SELECT
from tracker import HandModel, HandShape, checks
from tracker.calibration import calibrate, calibration_motion
from tracker.tracker import REPORT_FIELDS

DEFAULT_CONTROL_HZ = 60.0
"""Control and display rate (Hz): a 60 Hz display, the user acting on every frame."""
DEFAULT_CAMERA_HZ = 10.0
"""Camera rate (Hz): the paper sampled every 100 ms."""

OBSERVATION_MODES = ("vector", "pixels")
HAND_SHAPES = ("nominal", "population")
"""Named `hand_shape` choices: the preset hand, or a new ANSUR II hand every reset."""
SENSOR_KEYWORDS = ("camera_hz", "processing_delay", "image_noise")
"""MouseEnv keywords that build a SensorConfig; with a SensorConfig they belong in it."""


@dataclass(frozen=True)
class Affordances:
    """What an env offers the simulated user in it, read once when the user is made: its
    body, the interface as a practised user knows it, and what the display shows. Every user
    reads these fields instead of the env's internals (`affordances(env)`)."""

    model: HandModel
    """The hand's kinematics and joint limits (the user's own body)."""
    dt: float
    """Control step (s): one action per step."""
    max_speed: np.ndarray
    """Speed (m/s or rad/s) per hand state that an action of ±1 commands (n_states,)."""
    mapping: ScalingMapping
    """The interface's scaling (gains, height zero, coupling, buttons) and its inverse, as a
    practised user knows it; a copy of the env's, without the filter."""
    layout: tuple[tuple[str, str], ...]
    """(name, meaning) of every entry of the vector observation (`observation_layout`)."""
    observation_mode: str
    """"vector" or "pixels"."""
    task_name: str
    """"pointing", "sphere" or "free"."""
    task_config: PointingConfig | SphereConfig | None
    """The task's settings (the sizes the display shows); None for the free task."""


def affordances(env: gym.Env) -> Affordances:
    """What a (possibly wrapped) DigitEyes env offers its user (`Affordances`)."""
    base = env.unwrapped
    if not isinstance(base, MouseEnv):
        raise ValueError(f"expected a DigitEyes env (MouseEnv), got {type(base).__name__}")
    return base.affordances()


_SHARED_TYPES = frozenset({bool, int, float, str, type(None), np.bool_, np.int64, np.float64})


def _copied(value: Any) -> Any:
    """A copy of a report (nested dicts, lists, tuples, arrays, numbers) that shares nothing
    mutable with it, like `copy.deepcopy` at a fraction of its cost per step; immutable
    scalars are shared, anything else is deep-copied."""
    kind = type(value)
    if kind in _SHARED_TYPES:
        return value
    if kind is dict:
        return {k: v if type(v) in _SHARED_TYPES else _copied(v) for k, v in value.items()}
    if kind is list:
        return [v if type(v) in _SHARED_TYPES else _copied(v) for v in value]
    if kind is tuple:
        return tuple(_copied(v) for v in value)
    if kind is np.ndarray:
        return value.copy()
    return copy.deepcopy(value)


RESET_OPTIONS = ("processing_delay",)
"""The keys `MouseEnv.reset` takes in ``options``."""


def _reset_options(options: object) -> dict:
    """`reset`'s options, checked: None or a dict of `RESET_OPTIONS`; a processing delay is a
    number of seconds >= 0 or a (low, high) pair of them, low <= high. Else ValueError."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ValueError(f"reset options must be a dict (keys {RESET_OPTIONS}) or None, got {type(options).__name__}")
    unknown = sorted(set(options) - set(RESET_OPTIONS), key=str)
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; the options are {RESET_OPTIONS}")
    if "processing_delay" not in options:
        return options
    delay = options["processing_delay"]
    if np.isscalar(delay):
        checks.number("processing_delay", delay, minimum=0, unit="s")
        return options
    pair = list(delay) if isinstance(delay, list | tuple) or (isinstance(delay, np.ndarray) and delay.ndim == 1) else []
    if len(pair) != 2:
        raise ValueError(f"processing_delay must be a number (s) or a (low, high) pair, got {delay!r}")
    low, high = (checks.number("processing_delay", d, minimum=0, unit="s") for d in pair)
    if low > high:
        raise ValueError(f"processing_delay range must have low <= high, got {delay!r}")
    return options


def observation_layout(task_names: tuple[str, ...], state_names: tuple[str, ...]) -> list[tuple[str, str]]:
    """(name, meaning) of every element of the vector observation, in order."""
    rows = [("cursor_x", "cursor x (display m)"), ("cursor_y", "cursor height (display m)"),
            ("cursor_z", "cursor z (display m)"), ("button_select", "thumb button (0/1)"),
            ("button_little", "little-finger button (0/1)")]
    rows += [(f"task_{n}", "task: " + n.replace("_", " ")) for n in task_names]
    rows += [(f"hand_{n}", f"own hand: {n}, scaled to [-1, 1] by its limits") for n in state_names]
    return rows


class MouseEnv(gym.Env):
    """Base of the 3D-mouse environments; the subclasses fix the task (docstrings there)."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array", "human"], "render_fps": int(DEFAULT_CONTROL_HZ)}
    task_name = "free"
    env_id = "DigitEyes/Free-v0"

    def __init__(
        self,
        render_mode: str | None = None,
        sensor: str | SensorConfig = "tracker",
        mapping: str | MappingConfig = "plain",
        control_hz: float = DEFAULT_CONTROL_HZ,
        camera_hz: float | None = None,
        processing_delay: float | None = None,
        image_noise: float | None = None,
        image_size: tuple[int, int] = (320, 240),
        hand: HandSimConfig | None = None,
        task: PointingConfig | SphereConfig | None = None,
        observation: str = "vector",
        max_episode_time: float | None = None,
        hand_shape: str | HandShape = "nominal",
        calibrate: bool = True,
    ) -> None:
        if not (isinstance(hand_shape, HandShape) or hand_shape in HAND_SHAPES):
            raise ValueError(f"hand_shape must be one of {HAND_SHAPES} or a HandShape, got {hand_shape!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        if observation not in OBSERVATION_MODES:
            raise ValueError(f"observation must be one of {OBSERVATION_MODES}, got {observation!r}")
        checks.number("control_hz", control_hz, positive=True, unit="Hz")
        if not (isinstance(image_size, tuple | list) and len(image_size) == 2):
            raise ValueError(f"image_size must be a (width, height) pair of pixels, got {image_size!r}")
        if max_episode_time is not None:  # infinite: never truncated
            checks.number("max_episode_time", max_episode_time, positive=True, unit="s (or None)", infinite_ok=True)
        if not isinstance(calibrate, bool | np.bool_):  # "no" would have been true
            raise ValueError(f"calibrate must be True or False, got {calibrate!r}")
        self.render_mode = render_mode
        self.observation_mode = observation
        self.control_hz = float(control_hz)
        self.dt = 1.0 / control_hz
        self.max_episode_time = float(max_episode_time or MAX_EPISODE_SECONDS[self.env_id])
        """Episode time limit (s): the step reaching it is truncated."""
        if isinstance(sensor, SensorConfig):
            given = [k for k, v in zip(SENSOR_KEYWORDS, (camera_hz, processing_delay, image_noise), strict=True)
                     if v is not None]
            if given:
                raise ValueError(f"{', '.join(given)} given with a SensorConfig: set them in the SensorConfig "
                                 "(they would be ignored)")
        else:
            defaults = SensorConfig()
            sensor = SensorConfig(mode=sensor, camera_hz=DEFAULT_CAMERA_HZ if camera_hz is None else camera_hz,
                                  processing_delay=defaults.processing_delay if processing_delay is None
                                  else processing_delay,
                                  image_noise=defaults.image_noise if image_noise is None else image_noise)
        self.sensor_config = sensor
        self._processing_delay = sensor.processing_delay  # what a reset without the option restores
        self.hand_shape = hand_shape
        self.calibrate_at_reset = bool(calibrate)
        """Whether a reset of a non-nominal hand runs the calibration phase (`_calibrate_hand`)."""
        self._image_size, self._hand_config, self._mapping_config = image_size, hand, mapping
        self.rig = None
        self._use_hand(HandShape() if hand_shape in HAND_SHAPES else hand_shape)
        self.task = self._make_task(task)
        self._display = None
        self._window = None

        n = self.model.n_states
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        self.layout = observation_layout(tuple(self.task.observation_names), self.model.state_names)
        if observation == "vector":
            ws = self.mapping_workspace()
            task_low, task_high = self.task.observation_bounds()
            low = np.concatenate([ws.low, [0, 0], task_low, -np.ones(n)])
            high = np.concatenate([ws.high, [1, 1], task_high, np.ones(n)])
            self.observation_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        else:
            d = self._display_config()
            self.observation_space = spaces.Box(0, 255, shape=(d.height, d.width, 3), dtype=np.uint8)
        self._span = (self.model.upper - self.model.lower) / 2
        self._mid = (self.model.upper + self.model.lower) / 2
        self.t = 0.0
        self._steps = 0
        self._cursor = np.zeros(3)
        self._buttons = np.zeros(2, dtype=bool)
        self._reading = None
        self._true_presses: list[list[float]] = []  # [onset, release] of the true select presses

    # ------------------------------------------------------------------ pieces
    def _use_hand(self, shape: HandShape, tracker_model: HandModel | None = None) -> None:
        """The user's hand is `shape`: `model` (the true hand), the rig rendering it, the hand
        simulation and the true mapping; `tracker_model` (default: the nominal hand) is what
        the tracker and the interface mapping believe the hand to be."""
        width, height = self._image_size
        if self.rig is None or self.rig.model.shape != shape:
            if self.rig is not None:
                self.rig.close()
            self.rig = make_rig("mouse", width=width, height=height, noise_sigma=self.sensor_config.image_noise,
                                model=HandModel.mouse(shape=shape))
            self.model = self.rig.model
            self.hand = HandSimulation(self.model, self._hand_config)
            self.true_mapping = make_mapping(self.model, self._mapping_config)  # the cursor a perfect sensor would give
        self.tracker_model = tracker_model or HandModel.mouse()
        """The hand the tracker and the interface mapping use: nominal, or calibrated at reset."""
        if self.sensor_config.mode == "ideal":
            self.tracker_model = self.model  # the ideal sensor knows the hand
        self.sensor = HandSensor(self.rig, self.sensor_config, model=self.tracker_model)
        self.mapping = make_mapping(self.tracker_model, self._mapping_config)
        self.calibration: dict | None = None
        """The reset's calibration (`CalibrationReport.as_dict` and ``link_error``, the RMS
        relative error of the calibrated link lengths), None when none ran."""

    def _calibrate_hand(self, rng: np.random.Generator) -> None:
        """The calibration phase of a reset: the user performs `tracker.calibration_motion`
        (50 frames, 5 s at 10 Hz, from the start state) before the episode's clock starts; the
        rig renders it with sensor noise and `tracker.calibrate` fits the nominal hand to the
        images; the tracker and the mapping then use the calibrated hand (or, if calibration
        fails, the nominal one; `info["calibration"]` says which)."""
        nominal = HandModel.mouse()
        q0 = self.model.start_state()
        self.rig.renderer.reseed(int(rng.integers(2**63)))
        frames = [self.rig.render(q) for q in calibration_motion(nominal, q0=q0)]
        config = replace(self.rig.calibration_config, tracker=self.sensor_config.tracker or self.rig.tracker_config)
        calibrated = calibrate(nominal, self.rig.cameras, frames, q0, config)
        self._use_hand(self.model.shape, calibrated)
        report = calibrated.calibration.as_dict()
        error = (calibrated.link_lengths - self.model.link_lengths) / self.model.link_lengths
        self.calibration = report | {"link_error": float(np.sqrt(np.mean(error**2)))}

    def mapping_workspace(self):
        """The cursor space of the interface mapping (tasks.Workspace)."""
        return self.mapping.base.config.workspace

    def affordances(self) -> Affordances:
        """What this env offers its user (`Affordances`)."""
        speed = np.array(self.hand.max_speed, dtype=float)
        speed.flags.writeable = False
        return Affordances(model=self.model, dt=float(self.dt), max_speed=speed,
                           mapping=ScalingMapping(self.model, self.mapping.base.config),
                           layout=tuple(self.layout), observation_mode=self.observation_mode,
                           task_name=self.task_name, task_config=getattr(self.task, "config", None))

    def _make_task(self, config: PointingConfig | SphereConfig | None) -> Any:
        return FreeTask()

    @staticmethod
    def _display_config():
        from digiteyes_env.display import DisplayConfig

        return DisplayConfig()

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode. ``options={"processing_delay": d}``: this episode's processing delay
        (s), a number or a (low, high) pair drawn uniformly from the env's seeded RNG after
        every other stream (so those are unchanged); a reset without it restores the
        constructor's delay. It is not in the observation (`info["processing_delay"]` says it)."""
        checks.seed("seed", seed)  # gymnasium's own error for 1.5 or -1 is no ValueError
        super().reset(seed=seed)
        rng = self.np_random
        self._motor_rng = np.random.default_rng(rng.integers(2**63))
        self._task_rng = np.random.default_rng(rng.integers(2**63))
        sensor_rng = np.random.default_rng(rng.integers(2**63))
        shape_rng = np.random.default_rng(rng.integers(2**63))  # drawn last: the other streams are unchanged
        delay = _reset_options(options).get("processing_delay", self._processing_delay)
        if not np.isscalar(delay):
            low, high = delay
            delay = rng.uniform(low, high)
        if delay != self.sensor_config.processing_delay:
            self.sensor_config = replace(self.sensor_config, processing_delay=float(delay))  # validates it
            self.sensor.config = self.sensor_config
        if self.hand_shape == "population":
            self._use_hand(HandShape.sample(shape_rng))
        if self.calibrate_at_reset and self.hand_shape != "nominal" and self.sensor_config.mode == "tracker":
            self._calibrate_hand(shape_rng)
        self.t = 0.0
        self._steps = 0
        q = self.hand.reset(rng=self._motor_rng)
        self.mapping.reset()
        self.true_mapping.reset()
        self._reading = self.sensor.reset(q, self.t, sensor_rng)
        self._cursor, self._buttons = self._map(self._reading, self.t)
        self._cursor_true, self._buttons_true = self.true_mapping(q, self.t)
        self._true_presses = [[self.t, np.inf]] if self._buttons_true[SELECT] else []
        self.task.reset(self._cursor, self._task_rng, self.t)
        info = self._info({})
        if self.render_mode == "human":
            self.render()
        return self._observation(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        action = np.asarray(action)
        if action.dtype.kind == "c":  # float64 would drop the imaginary part with only a warning
            raise ValueError(f"action must be real numbers, got dtype {action.dtype}")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape} "
                             f"({', '.join(self.model.state_names)}), got {action.shape}")
        t0, q0 = self.t, self.hand.q.copy()
        q1 = self.hand.step(action, self.dt, self._motor_rng)
        self._steps += 1
        t1 = self.t = self._steps * self.dt

        def path(s: float) -> np.ndarray:  # the hand between the two frames (constant velocity)
            return q0 + (q1 - q0) * min(max((s - t0) / (t1 - t0), 0.0), 1.0)

        self._cursor_true, self._buttons_true = self.true_mapping(q1, t1)
        self._track_true_press(t1)
        # Each estimate acts at the instant it becomes available, then the frame ends at t1.
        terms: dict[str, float] = {}
        trials: list[dict] = []
        done = fresh = False
        events = [(r.available_time, r) for r in self.sensor.advance(path, t1)]
        if not events or events[-1][0] < t1 - 1e-9:
            events.append((t1, None))
        for t_event, reading in events:
            if reading is not None:
                self._reading, fresh = reading, True
                self._cursor, self._buttons = self._map(reading, t_event)
            result = self.task.step(self._cursor, self._buttons, t_event, press_onset=self._press_onset())
            for name, value in result.reward_terms.items():
                terms[name] = terms.get(name, 0.0) + value
            if result.trial is not None:
                trials.append(result.trial)
            done = done or bool(result.done)
        if not fresh:
            self._reading = self.sensor.stale()
        reward = float(sum(terms.values()))
        info = self._info(terms)
        if trials:
            info["trial"] = trials[-1]
            info["trials"] = trials
        truncated = not done and self.t >= self.max_episode_time - 1e-9
        if self.render_mode == "human":
            self.render()
        return self._observation(), reward, done, truncated, info

    def _track_true_press(self, t: float) -> None:
        """Log when the user's own select press begins and ends (the true hand, not the estimate)."""
        pressed = bool(self._buttons_true[SELECT])
        is_open = bool(self._true_presses) and self._true_presses[-1][1] == np.inf
        if pressed and not is_open:
            self._true_presses.append([t, np.inf])
            del self._true_presses[:-8]  # only recent presses can still be in the delay line
        elif not pressed and is_open:
            self._true_presses[-1][1] = t

    def _press_onset(self) -> float:
        """When the press shown by the current estimate began: the onset of the user's true press
        under way at that frame's capture, else (a press the sensor made up) the capture itself."""
        assert self._reading is not None
        captured = self._reading.capture_time
        for onset, release in reversed(self._true_presses):
            if onset <= captured + 1e-9 < release:
                return onset
        return captured

    def _map(self, reading, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The interface mapping of a sensor reading at time t, holding what is not verified
        (the hold rule, `digiteyes_env.interface`)."""
        diag = reading.diagnostics
        return self.mapping(reading.hand_est, t, lost=bool(diag.get("lost", False)),
                            unverified=diag.get("unverified_fingers", ()))

    # ------------------------------------------------------------------ observation and info
    def _observation(self) -> np.ndarray:
        if self.observation_mode == "pixels":
            return self._draw_display()
        hand = (self.hand.q - self._mid) / self._span
        return np.concatenate([self._cursor, self._buttons, self.task.observation(), hand]).astype(np.float32)

    def _info(self, reward_terms: dict) -> dict:
        reading = self._reading
        assert reading is not None
        return {
            "t": self.t,
            "hand_true": self.hand.q.copy(),
            "hand_est": reading.hand_est.copy(),
            "hand_captured": reading.hand_captured.copy(),
            "cursor": self._cursor.copy(),
            "cursor_true": self._cursor_true.copy(),
            "buttons": self._buttons.copy(),
            "buttons_true": self._buttons_true.copy(),
            "frame_fresh": reading.fresh,
            "capture_time": reading.capture_time,
            "available_time": reading.available_time,
            "tracker": _copied(reading.diagnostics),  # stale readings share it between steps
            "lost": bool(reading.diagnostics.get("lost", False)),
            "reward_terms": dict(reward_terms),
            "hand_shape": self.model.shape.as_dict(),
            "calibration": _copied(self.calibration),
            "processing_delay": self.sensor_config.processing_delay,
        }

    # ------------------------------------------------------------------ rendering
    def _draw_display(self) -> np.ndarray:
        if self._display is None:
            from digiteyes_env.display import MouseDisplay

            self._display = MouseDisplay(self._display_config())
        lost = self._reading is not None and bool(self._reading.diagnostics.get("lost", False))
        return self._display.draw(self._cursor, self._buttons, self.task.view(), lost=lost)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from digiteyes_env.display import compose
        from tracker.overlay import draw_model

        images = self.sensor.last_images or self.rig.render(self.hand.q)
        estimate = self._reading.hand_est if self._reading is not None else self.hand.q
        overlays = [draw_model(im, self.tracker_model, cam, estimate)
                    for im, cam in zip(images, self.rig.cameras, strict=True)]
        diag = self._reading.diagnostics if self._reading is not None else {}
        lines = [f"t {self.t:5.1f} s  buttons {int(self._buttons[0])}{int(self._buttons[1])}",
                 f"sensor {self.sensor_config.mode}  residual {diag.get('residual_rms', 0.0):.2f} px"
                 f"  confidence {diag.get('confidence', 1.0):.2f}"
                 + ("  LOST" if diag.get("lost") else "") + ("  REACQUIRED" if diag.get("reacquired") else "")]
        frame = compose(self._draw_display(), images, overlays, lines)
        if self.render_mode == "human":
            if self._window is None:
                from digiteyes_env.display import HumanWindow

                self._window = HumanWindow(title=f"DigitEyes {self.task_name}")
            self._window.show(frame)
            return None
        return frame

    def close(self) -> None:
        # MuJoCo's GL context goes before the window's video subsystem: nothing of SDL's
        # teardown can then reach a live context (display._init_display keeps SDL off GL).
        self.rig.close()
        if self._window is not None:
            self._window.close()
            self._window = None


# ---------------------------------------------------------------------- the registered envs
_ENV_DOC = """{title}

## Description
{description}

The loop of every step: the action moves the simulated hand (the paper's 8-state 3D-mouse
hand); the camera (the "mouse" rig: one perspective camera about 60° to the table, grey
{width}×{height}, sensor noise) captures it at the camera rate; the DigitEyes tracker estimates
the hand state from the image alone; the interface mapping turns the estimate into the
cursor (palm position -> pole base, index fingertip height -> cursor height) and two buttons
(thumb and little-finger abduction, with hysteresis). With ``sensor="ideal"`` the true state
plus noise replaces camera and tracker.

## Action Space
``Box(-1, 1, ({n_states},), float32)``: a normalised velocity command per hand state, scaled
by the per-state maximum speeds (`HandSimConfig`), clipped to the joint limits and the table.

| Num | Action | Unit at ±1 |
|-----|--------|------------|
{action_rows}

## Observation Space
``Box(low, high, ({n_obs},), float32)`` with ``observation="vector"`` (below; positions within
the workspace, buttons and flags 0/1, the own hand scaled to [-1, 1]); with
``observation="pixels"`` the RGB image of the 3D display, ``Box(0, 255, (H, W, 3), uint8)``.

| Num | Observation | Meaning |
|-----|-------------|---------|
{observation_rows}

## Rewards
{rewards}
The named, weighted terms are in ``info["reward_terms"]`` and sum to the reward.

## Starting State
The hand starts at the model's known start state (the tracker is initialised there, as in
the paper); {start}

## Episode End
{episode_end} Time limit: {max_seconds} s of simulated time (``max_episode_time``), truncated.

## Arguments
``gym.make("{env_id}", render_mode=None | "rgb_array" | "human", sensor="tracker" | "ideal" |
SensorConfig, mapping="plain" | "one_euro" | "gain_0.5" | "gain_2" | MappingConfig,
control_hz=60 (control and display), camera_hz=None (= 10, the paper's camera),
processing_delay=0.0 (s, exact at any control rate), image_noise=2.0 (these three only with a
sensor name: a SensorConfig carries its own, and giving them beside one is an error),
image_size=(320, 240), hand=HandSimConfig, task=task config, observation="vector" | "pixels",
max_episode_time=None (s; None = the env's default), hand_shape="nominal" | "population" |
HandShape, calibrate=True)``.

``hand_shape``: the user's hand. ``"nominal"`` is the preset hand the tracker assumes;
``"population"`` draws a new hand every reset from ANSUR II (`tracker.HandShape.sample`, from
the reset's seed); a `tracker.HandShape` fixes one. For any hand but the nominal one, each
reset begins with a calibration phase (unless ``calibrate=False``, which studies uncalibrated
use): the user performs `tracker.calibration_motion` before the clock starts, the tracker
fits the nominal hand to its images (`tracker.calibrate`) and tracks with the result.

``info`` of every step: ``hand_true``, ``hand_est``, ``hand_captured`` (the true state at the
capture of the frame behind ``hand_est``, ``capture_time``: between captures the estimate is
older than ``hand_true``; its own error is against this), ``cursor``, ``cursor_true`` (the cursor a
perfect sensor would give), ``buttons``, ``buttons_true``, ``tracker`` (the tracker's
`tracker.FrameReport` as a dict: {report_fields}; with the ideal sensor
`FrameReport.untracked`: nothing found, residual 0), ``lost``,
``frame_fresh``, ``capture_time``, ``available_time`` (capture + processing_delay), ``t``,
``reward_terms``, ``hand_shape`` (the true hand's ``hand_length``, ``hand_breadth``,
``link_scale``), ``calibration`` (None, or the reset's calibration report with ``link_error``,
the RMS relative error of its link lengths){trial_info}.

## Version History
* v0: initial version.
"""


def _table(rows: list[tuple[str, str]]) -> str:
    return "\n".join(f"| {i} | {name} | {meaning} |" for i, (name, meaning) in enumerate(rows))


def _action_rows() -> list[tuple[str, str]]:
    from tracker import HandModel

    speeds = HandSimulation(HandModel.mouse()).max_speed
    return [(n, f"{s:g} {'m/s' if n in ('palm_x', 'palm_z') else 'rad/s'}")
            for n, s in zip(HandModel.mouse().state_names, speeds, strict=True)]


def _document(cls: type[MouseEnv], task_names: tuple[str, ...], **text: str) -> type[MouseEnv]:
    from tracker import HandModel

    model = HandModel.mouse()
    layout = observation_layout(task_names, model.state_names)
    cls.__doc__ = _ENV_DOC.format(
        n_states=model.n_states, n_obs=len(layout), width=320, height=240, report_fields=", ".join(REPORT_FIELDS),
        action_rows=_table(_action_rows()), observation_rows=_table(layout), **text)
    return cls


class PointingEnv(MouseEnv):
    task_name = "pointing"
    env_id = "DigitEyes/Pointing-v0"

    def _make_task(self, config: PointingConfig | SphereConfig | None) -> PointingTask:
        if config is not None and not isinstance(config, PointingConfig):
            raise ValueError(f"DigitEyes/Pointing-v0 takes a PointingConfig, got {type(config).__name__}")
        return PointingTask(config or PointingConfig())


class SphereManipulationEnv(MouseEnv):
    task_name = "sphere"
    env_id = "DigitEyes/SphereManipulation-v0"

    def _make_task(self, config: PointingConfig | SphereConfig | None) -> SphereTask:
        if config is not None and not isinstance(config, SphereConfig):
            raise ValueError(f"DigitEyes/SphereManipulation-v0 takes a SphereConfig, got {type(config).__name__}")
        return SphereTask(config or SphereConfig())


class FreeEnv(MouseEnv):
    task_name = "free"

    def _make_task(self, config: PointingConfig | SphereConfig | None) -> FreeTask:
        if config is not None:
            raise ValueError("DigitEyes/Free-v0 has no task config")
        return FreeTask()


_document(
    PointingEnv, tuple(PointingTask(PointingConfig()).observation_names),
    title="DigitEyes/Pointing-v0: 3D pointing with the vision-based 3D mouse.",
    description="ISO 9241-411 style pointing extended to 3D: spheres of several sizes at several "
                "distances appear one after another in the workspace above the ground plane; a "
                "target is selected by clicking the thumb button while the cursor is inside it. "
                "Every trial is logged with what a Fitts analysis needs (info['trial'] when it ends).",
    rewards="``progress`` (weighted decrease of the cursor's distance to the target), ``hit`` "
            "(selection inside the target), ``miss`` (selection outside or a timeout), ``time`` "
            "(a small cost per step); weights in PointingConfig.",
    start="the first target appears at a sampled distance from the cursor.",
    episode_end="Terminates when all the episode's trials (PointingConfig) are done.",
    max_seconds=f"{MAX_EPISODE_SECONDS['DigitEyes/Pointing-v0']:g}", env_id="DigitEyes/Pointing-v0",
    trial_info=", and ``trial`` (the finished trial's record) and ``trials`` (all the trials that "
               "ended in this step, in order) on a step where a trial ends",
)
_document(
    SphereManipulationEnv, tuple(SphereTask(SphereConfig()).observation_names),
    title="DigitEyes/SphereManipulation-v0: the paper's sphere, grabbed and carried with the 3D mouse.",
    description="The paper's graphical environment (Fig. 3): bring the cursor to the sphere, press "
                "the thumb button to grab it, carry it to the goal region and release it there.",
    rewards="``reach`` (shaping towards the sphere), ``carry`` (shaping the held sphere towards the "
            "goal), ``grab``, ``success`` and ``time``; weights in SphereConfig.",
    start="sphere and goal are placed at sampled positions in the workspace.",
    episode_end="Terminates when the sphere is released inside the goal.",
    max_seconds=f"{MAX_EPISODE_SECONDS['DigitEyes/SphereManipulation-v0']:g}",
    env_id="DigitEyes/SphereManipulation-v0", trial_info="",
)
_document(
    FreeEnv, (),
    title="DigitEyes/Free-v0: the 3D-mouse loop with no task.",
    description="No task: for replaying the paper's motion, driving the hand by hand and measuring "
                "interface mappings (latency, decoupling, noise amplification).",
    rewards="Always 0 (no terms).", start="nothing else.", episode_end="Never terminates.",
    max_seconds=f"{MAX_EPISODE_SECONDS['DigitEyes/Free-v0']:g}", env_id="DigitEyes/Free-v0", trial_info="",
)
