"""The simulated person's body and senses, shared by the human motor model (`agents.human`) and learned users.

A `HumanBody` is what a person brings to the 3D mouse, each figure from the motor-control
literature (sources on each field), none tuned to the tracker:

- the hand (the env's `HandSimConfig`): the env's physiological speed ceilings, signal-
  dependent motor noise (an Ornstein-Uhlenbeck multiplier on every velocity, so a faster
  movement ends with a larger spread) and physiological tremor at 8-12 Hz;
- the eyes: the display reaches the user through a visual delay (`VisualDelay`, a gym
  wrapper delaying the display part of the observation; proprioception, the ``hand_*``
  part, is not delayed).

``human_env(env_id, body, **env_kwargs)`` makes an env with that hand behind that delay, for any
user. `endpoint_spread` is the body's speed–accuracy trade-off in closed form: the standard
deviation of where a minimum-jerk movement ends under this noise, which the human user
(`agents.human`) knows as a practised person knows their own body.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from functools import lru_cache

import gymnasium as gym
import numpy as np

from digiteyes_env.hand_sim import HandSimConfig


@dataclass(frozen=True)
class HumanBody:
    """A person's body and senses for the 3D mouse (seconds, metres, radians)."""

    force_noise: float = 0.14
    """Signal-dependent noise on the motor command's force (`HandSimConfig.force_noise`; Harris
    & Wolpert 1998, Nature 394:780; van Beers, Haggard & Wolpert 2004, J. Neurophysiol.
    91:1050). Set so that a 0.3 s minimum-jerk reach ends with a spread of ~8% of its extent
    along each axis it moves (`endpoint_spread`), as fast aimed reaches do (Gordon, Ghilardi
    & Ghez 1994, Exp. Brain Res. 99:97: extent variability 5-10% of the distance); the
    spread grows as the movement gets faster (Schmidt, Zelaznik, Hawkins, Frank & Quinn
    1979, Psychol. Rev. 86:415)."""
    force_noise_decay: float = 0.1
    """Decay time of a velocity error (s; `HandSimConfig.force_noise_decay`): viscoelastic and
    long-latency reflex stabilisation of the limb, acting within 50-100 ms (Matthews 1991,
    Trends Neurosci. 14:87)."""
    motor_noise_time: float = 0.04
    """Correlation time of the force noise (s): motor-unit fluctuations reach the limb through
    the muscles' low-pass activation dynamics (~40 ms time constants in Harris & Wolpert's
    arm model): one stage's time constant, where `HandSimConfig.motor_noise_time`'s default
    (80 ms) is the integral correlation time of both cascaded stages. The body keeps the one
    stage, the value `force_noise` was calibrated with; what it matches is the published
    spread, and the calibration absorbs the choice at 0.3 s: with 80 ms, force_noise 0.131
    gives the same 8.2%, and the spread grows more slowly with speed (14.9% / 3.8% / 2.0%
    at 0.15 / 0.6 / 1.0 s instead of 17.4% / 3.3% / 1.6%; `endpoint_spread`)."""
    tremor_translation: float = 20e-6
    """Palm tremor, rms displacement per axis (m): physiological hand tremor peaks near 0.01 g
    at its dominant frequency (normative study of 97 people, Wade, Gresty & Findley 1982,
    Arch. Neurol. 39:358), 30 µm at 9 Hz; finger tremor averages ~30 µm (Growdon et al.
    2000, Electromyogr. Clin. Neurophysiol. 40:295); 30 µm peak is ~20 µm rms."""
    tremor_angle: float = 3e-4
    """Joint tremor, rms angle (rad): the same ~30 µm at a ~9 cm finger (0.3 mrad)."""
    tremor_band: tuple[float, float] = (8.0, 12.0)
    """Tremor frequency band (Hz): physiological tremor peaks at 8-12 Hz (Elble 2003,
    Handbook of Clinical Neurophysiology vol. 1 ch. 22)."""
    visual_delay: float = 0.1
    """Delay from the display to the user's use of what it shows (s): visual feedback starts
    to act on aimed movements ~100-135 ms after the event (Zelaznik, Hawkins & Kisselburgh
    1983, J. Motor Behav. 15:217; Carlton 1981, J. Exp. Psychol. HPP 7:1019); the Model
    Human Processor's perceptual cycle is 100 ms (Card, Moran & Newell 1983)."""

    def __post_init__(self) -> None:
        for name in ("force_noise", "tremor_translation", "tremor_angle", "visual_delay"):
            if getattr(self, name) < 0:
                raise ValueError(f"HumanBody.{name} must be >= 0, got {getattr(self, name)}")
        if not (self.motor_noise_time > 0 and self.force_noise_decay > 0):
            raise ValueError("HumanBody.motor_noise_time and force_noise_decay must be > 0 s")

    def hand_config(self, base: HandSimConfig | None = None) -> HandSimConfig:
        """The env's hand with this body's noise and tremor (speed ceilings from `base`, by
        default the env's physiological ones)."""
        from dataclasses import replace

        return replace(base or HandSimConfig(), force_noise=self.force_noise, force_noise_decay=self.force_noise_decay,
                       motor_noise_time=self.motor_noise_time, tremor_translation=self.tremor_translation,
                       tremor_angle=self.tremor_angle,
                       tremor_band=self.tremor_band)

    def endpoint_spread(self, duration: float) -> float:
        """Standard deviation of a minimum-jerk movement's end point along one axis, as a
        fraction of the movement along that axis, for a movement lasting ``duration`` s.

        The velocity error left by the force noise integrates to force_noise_decay times
        itself, so the end point's error is ``force_noise · decay · ∫ a(s) ξ(s) ds``, a the
        acceleration: spread / D = force_noise · decay / T · sqrt(∫∫ a'(u) a'(w) ρ(T |u - w|)),
        a' the unit minimum-jerk acceleration profile, ρ the noise's correlation."""
        factor = _shape_factor(round(duration / self.motor_noise_time, 3))
        return self.force_noise * self.force_noise_decay * factor / duration


@lru_cache(maxsize=4096)
def _shape_factor(ratio: float) -> float:
    """sqrt of ∫∫ a(u) a(w) exp(-|u - w|·ratio) du dw for the unit minimum-jerk acceleration
    profile a(u) = 60u - 180u² + 120u³ (u in [0, 1])."""
    u = (np.arange(400) + 0.5) / 400
    a = (60 * u - 180 * u**2 + 120 * u**3) / 400
    kernel = np.exp(-np.abs(u[:, None] - u[None, :]) * ratio)
    return float(np.sqrt(max(a @ kernel @ a, 0.0)))


class VisualDelay(gym.Wrapper):
    """Delays what the display shows (cursor, buttons, task) by ``delay`` seconds before the
    user gets it; the own hand (``hand_*`` entries, proprioception) is passed on at once.

    The observation at time t carries the display as it was at t - delay (the reset's
    display until then), sampled at the env's steps."""

    def __init__(self, env: gym.Env, delay: float) -> None:
        super().__init__(env)
        if delay < 0:
            raise ValueError(f"visual delay must be >= 0 s, got {delay}")
        from digiteyes_env.envs import affordances

        offer = affordances(env)
        if offer.observation_mode != "vector":
            raise ValueError("VisualDelay works on the vector observation (observation='vector')")
        self.delay = float(delay)
        self._display = np.array([not name.startswith("hand_") for name, _ in offer.layout])
        self._steps = round(self.delay / offer.dt)
        self._past: deque[np.ndarray] = deque()

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._past = deque([obs.copy()] * (self._steps + 1), maxlen=self._steps + 1)
        return self._seen(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._past.append(obs.copy())
        return self._seen(obs), reward, terminated, truncated, info

    def _seen(self, obs: np.ndarray) -> np.ndarray:
        seen = obs.copy()
        seen[self._display] = self._past[0][self._display]
        return seen


def human_env(env_id: str, body: HumanBody | None = None, **env_kwargs) -> gym.Env:
    """``gym.make(env_id, hand=body's hand, **env_kwargs)`` behind the body's visual delay."""
    body = body or HumanBody()
    if "hand" in env_kwargs:
        raise ValueError("human_env sets the hand from the body: pass body=HumanBody(...), not hand=")
    env = gym.make(env_id, hand=body.hand_config(), disable_env_checker=True, **env_kwargs)
    return VisualDelay(env, body.visual_delay)
