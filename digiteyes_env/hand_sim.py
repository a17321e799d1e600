"""The simulated hand the user moves: normalised velocity commands, motor noise, tremor,
limits, table.

Every random process here is defined in continuous time, so a body behaves the same at any
control rate: the signal-dependent noise is an Ornstein-Uhlenbeck process sampled exactly at
the step times, the tremor a sum of sinusoids evaluated at the step times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from digiteyes_env.motion import respect_table
from tracker import HandModel, checks

_SQRT2 = np.sqrt(2.0)

DEFAULT_MAX_SPEED = {
    "palm_x": 2.0, "palm_z": 2.0, "palm_y": 2.0,  # m/s
    "palm_ry": 10.0,  # rad/s
}
"""Maximum speed per state (m/s, rad/s) by name; finger joints default to FINGER_MAX_SPEED.

Physiological ceilings, not typical speeds (a user model chooses its own speed): fast aimed
hand movements of 10-30 cm in 140-200 ms (Schmidt, Zelaznik, Hawkins, Frank & Quinn 1979,
Psychol. Rev. 86:415) average up to ~2 m/s; planar reaches of 20-40 cm peak at 0.5-1.5 m/s
(Flash & Hogan 1985, J. Neurosci. 5:1688). Those are reaches in the plane of the table;
``palm_y`` (lifting the hand) gets the same 2 m/s, a setting of the simulation, not a
measured ceiling. ``palm_ry`` (the hand turning about the vertical on the table) has no
published ceiling we found: 10 rad/s is a setting, of the same order as the finger joints'
`FINGER_MAX_SPEED`, well above the few rad/s the user models use (they choose their own speed,
so the ceiling only scales an action of ±1)."""
FINGER_MAX_SPEED = 15.0
"""rad/s for finger joints: fast pinch movements move the finger and thumb joints through their
excursion in ~100 ms with bell-shaped velocity profiles (Darling, Cole & Abbs 1988, Exp. Brain
Res. 73:225), i.e. peak joint speeds above 10 rad/s."""


@dataclass(frozen=True)
class HandSimConfig:
    """How actions move the simulated hand."""

    max_speed: tuple[tuple[str, float], ...] = tuple(DEFAULT_MAX_SPEED.items())
    """(state name, maximum speed) pairs overriding FINGER_MAX_SPEED; an action of ±1 moves a
    state at this speed (m/s or rad/s)."""
    finger_max_speed: float = FINGER_MAX_SPEED
    """Maximum speed of every state not named in `max_speed` (rad/s)."""
    motor_noise: float = 0.0
    """Signal-dependent motor noise (Harris & Wolpert 1998, Nature 394:780: noise grows with
    the command): each state's velocity is multiplied by (1 + n(t)), n an Ornstein-Uhlenbeck
    process of standard deviation `motor_noise`, independent per state. 0: none."""
    motor_noise_time: float = 0.08
    """Correlation time of that noise and of `force_noise` (s): the motor command reaches the
    limb through the muscles' low-pass dynamics (two cascaded ~40 ms stages in Harris &
    Wolpert's arm model), so its fluctuations last tens of milliseconds, whatever the control
    rate. One Ornstein-Uhlenbeck process stands for both stages here: white noise through two
    cascaded τ = 40 ms stages has an integral correlation time of 2τ = 80 ms, the correlation
    time of the one process with the same low-frequency power. `agents.motor.HumanBody` sets
    its own, one stage's 40 ms, the value its `force_noise` is calibrated with (why the two
    differ: its docstring), so this default acts only on a hand whose noise is set here."""
    force_noise: float = 0.0
    """Signal-dependent noise of the motor command's force (Harris & Wolpert 1998: the noise
    is on the command, the force, and grows with it): every change of a state's commanded
    velocity over a step (an acceleration impulse) is realised with a relative error
    ``force_noise · ξ(t)``, ξ a unit Ornstein-Uhlenbeck process of correlation time
    `motor_noise_time`; the velocity error it leaves decays with `force_noise_decay`. A
    movement of extent D in time T then ends with a spread growing like D / T^1.5: faster
    is less accurate. 0: none."""
    force_noise_decay: float = 0.1
    """Time constant (s) with which a velocity error dies away once made: the limb's
    viscoelasticity and its long-latency stretch reflexes, which act within 50-100 ms
    (Matthews 1991, Trends Neurosci. 14:87)."""
    tremor_translation: float = 0.0
    """Physiological tremor of the palm: root-mean-square displacement (m) per translation
    state; 0: none."""
    tremor_angle: float = 0.0
    """Physiological tremor of the joints: root-mean-square angle (rad) per angle state; 0: none."""
    tremor_band: tuple[float, float] = (8.0, 12.0)
    """Frequency band of the tremor (Hz): physiological hand tremor peaks at 8-12 Hz
    (Elble 2003, Handbook of Clinical Neurophysiology vol. 1 ch. 22; Lakie et al. 2015,
    J. Physiol. 593:4411: 6-12 Hz). Four sinusoids per state, frequencies and phases drawn
    per episode in this band."""


class HandSimulation:
    """True hand state under velocity control, kept within the joint limits and above the table.

    ``q`` is what the camera sees: the commanded hand plus the tremor offset (both within
    the limits)."""

    def __init__(self, model: HandModel, config: HandSimConfig | None = None) -> None:
        if not isinstance(model, HandModel):
            raise ValueError(f"model must be a tracker.HandModel, got {type(model).__name__}")
        if config is not None and not isinstance(config, HandSimConfig):  # {} was taken for the default
            raise ValueError(f"config must be a HandSimConfig or None, got {type(config).__name__}")
        self.model = model
        self.config = config or HandSimConfig()
        c = self.config
        # A NaN noise or tremor passed the old `< 0` tests and made the hand state NaN.
        checks.number("force_noise", c.force_noise, minimum=0)
        checks.number("force_noise_decay", c.force_noise_decay, positive=True, unit="s")
        checks.number("motor_noise", c.motor_noise, minimum=0)
        checks.number("motor_noise_time", c.motor_noise_time, positive=True, unit="s")
        checks.number("tremor_translation", c.tremor_translation, minimum=0, unit="m")
        checks.number("tremor_angle", c.tremor_angle, minimum=0, unit="rad")
        band = c.tremor_band
        if not (isinstance(band, tuple | list) and len(band) == 2) or not (
                0 < checks.number("tremor_band", band[0], unit="Hz") <= checks.number("tremor_band", band[1])):
            raise ValueError(f"tremor_band must be a (low, high) pair with 0 < low <= high Hz, got {band!r}")
        speeds = dict(c.max_speed)
        # A misspelt state would be silently left at the finger speed; the defaults name the
        # palm states of both hands, so those are known to every model.
        unknown = sorted(set(speeds) - set(model.state_names) - set(DEFAULT_MAX_SPEED))
        if unknown:
            raise ValueError(f"max_speed names unknown state(s) {unknown}; states are {model.state_names}")
        for name, speed in {**speeds, "finger_max_speed": c.finger_max_speed}.items():
            checks.number(f"max speed of {name}", speed, positive=True, unit="m/s or rad/s")
        self.max_speed = np.array([speeds.get(n, c.finger_max_speed) for n in model.state_names])
        is_translation = np.array([n in ("palm_x", "palm_y", "palm_z") for n in model.state_names])
        self._tremor_rms = np.where(is_translation, c.tremor_translation, c.tremor_angle)
        self._trembles = bool(self._tremor_rms.any())
        self.q = model.start_state()
        self._base = self.q.copy()  # the commanded hand, without tremor
        self._t = 0.0
        self._noise = np.zeros(model.n_states)
        self._force_xi = np.zeros(model.n_states)  # unit OU process of the force noise
        self._velocity_error = np.zeros(model.n_states)
        self._command = np.zeros(model.n_states)  # the previous step's commanded velocity
        self._tremor_freq = np.zeros((4, model.n_states))
        self._tremor_omega = np.zeros((4, model.n_states))  # 2π · frequency (rad/s)
        self._tremor_phase = np.zeros((4, model.n_states))
        self._decays_of: tuple[float, tuple[float, float, float]] = (np.nan, (0.0, 0.0, 0.0))  # (dt, `_decays`)

    def reset(self, q0: np.ndarray | None = None, rng: np.random.Generator | None = None) -> np.ndarray:
        """Start at q0 (default: the start state); ``rng`` draws the noise's initial state and
        the tremor's frequencies and phases (default: a fixed seed)."""
        self._base = self.model.clip(self.model.start_state() if q0 is None else q0)
        self._t = 0.0
        c = self.config
        rng = rng if rng is not None else np.random.default_rng(0)
        self._noise = c.motor_noise * rng.standard_normal(self.model.n_states)  # stationary start
        self._force_xi = rng.standard_normal(self.model.n_states)
        self._velocity_error = np.zeros(self.model.n_states)
        self._command = np.zeros(self.model.n_states)
        self._tremor_freq = rng.uniform(*c.tremor_band, size=self._tremor_freq.shape)
        self._tremor_omega = 2 * np.pi * self._tremor_freq
        self._tremor_phase = rng.uniform(0, 2 * np.pi, size=self._tremor_phase.shape)
        self.q = self._with_tremor()
        return self.q.copy()

    def step(self, action: np.ndarray, dt: float, rng: np.random.Generator) -> np.ndarray:
        """Advance by dt seconds under a normalised velocity command in [-1, 1] (clipped)."""
        action = np.asarray(action, dtype=float)
        if math.isnan(sum(action.tolist())):  # a NaN command (or inf beside -inf, left as they are)
            action = np.where(np.isnan(action), 0.0, action)  # a NaN command moves nothing
        velocity = np.minimum(np.maximum(action, -1.0), 1.0) * self.max_speed
        c = self.config
        previous, self._command = self._command, velocity
        # Exact Ornstein-Uhlenbeck updates over dt: the same processes at any step length.
        if c.motor_noise > 0 or c.force_noise > 0:
            decay, innovation, error_decay = self._decays(dt)
        if c.motor_noise > 0:
            self._noise = decay * self._noise + c.motor_noise * innovation * rng.standard_normal(len(velocity))
            velocity = velocity * (1.0 + self._noise)
        if c.force_noise > 0:
            self._force_xi = decay * self._force_xi + innovation * rng.standard_normal(len(velocity))
            impulse = self._command - previous
            self._velocity_error = self._velocity_error * error_decay + c.force_noise * impulse * self._force_xi
            velocity = velocity + self._velocity_error
        # Clipped to the limits; flexion that would press into the table stops at it.
        self._base = respect_table(self.model, self._base + velocity * dt, previous=self._base)
        self._t += dt
        self.q = self._with_tremor()
        return self.q.copy()

    def _decays(self, dt: float) -> tuple[float, float, float]:
        """Over a step of dt: the noise processes' decay, the scale of their innovation and
        the velocity error's decay; computed once per step length (the env's is fixed)."""
        if self._decays_of[0] != dt:
            c = self.config
            decay = np.exp(-dt / c.motor_noise_time)
            self._decays_of = (dt, (decay, np.sqrt(1 - decay**2), np.exp(-dt / c.force_noise_decay)))
        return self._decays_of[1]

    def _with_tremor(self) -> np.ndarray:
        if not self._trembles:
            return self._base.copy()
        # Four unit sinusoids (rms 1/sqrt(2) each), scaled to unit rms in sum.
        wave = np.add.reduce(np.sin(self._tremor_omega * self._t + self._tremor_phase), axis=0) / _SQRT2
        return respect_table(self.model, self._base + self._tremor_rms * wave, previous=self._base)
