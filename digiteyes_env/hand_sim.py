"""The simulated hand the user moves: normalised velocity commands, motor noise, limits, table."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from digiteyes_env.motion import respect_table
from tracker import HandModel

DEFAULT_MAX_SPEED = {
    "palm_x": 0.12, "palm_z": 0.12, "palm_y": 0.12,  # m/s
    "palm_ry": 1.2,  # rad/s
}
"""Maximum speed per state (m/s, rad/s) by name; finger joints default to FINGER_MAX_SPEED."""
FINGER_MAX_SPEED = 2.5
"""rad/s for finger joints (a quick finger tap is ~3 rad/s)."""


@dataclass(frozen=True)
class HandSimConfig:
    """How actions move the simulated hand."""

    max_speed: tuple[tuple[str, float], ...] = tuple(DEFAULT_MAX_SPEED.items())
    """(state name, maximum speed) pairs overriding FINGER_MAX_SPEED; an action of ±1 moves a
    state at this speed (m/s or rad/s)."""
    finger_max_speed: float = FINGER_MAX_SPEED
    """Maximum speed of every state not named in `max_speed` (rad/s)."""
    motor_noise: float = 0.0
    """Signal-dependent motor noise: each state's velocity is multiplied by
    (1 + motor_noise · N(0, 1)) (Harris & Wolpert 1998: noise grows with the command)."""


class HandSimulation:
    """True hand state under velocity control, kept within the joint limits and above the table."""

    def __init__(self, model: HandModel, config: HandSimConfig | None = None) -> None:
        self.model = model
        self.config = config or HandSimConfig()
        speeds = dict(self.config.max_speed)
        self.max_speed = np.array([speeds.get(n, self.config.finger_max_speed) for n in model.state_names])
        self.q = model.start_state()

    def reset(self, q0: np.ndarray | None = None) -> np.ndarray:
        self.q = self.model.clip(self.model.start_state() if q0 is None else q0)
        return self.q.copy()

    def step(self, action: np.ndarray, dt: float, rng: np.random.Generator) -> np.ndarray:
        """Advance by dt seconds under a normalised velocity command in [-1, 1] (clipped)."""
        action = np.where(np.isnan(action), 0.0, action)  # a NaN command moves nothing
        velocity = np.minimum(np.maximum(action, -1.0), 1.0) * self.max_speed
        if self.config.motor_noise > 0:
            velocity = velocity * (1.0 + self.config.motor_noise * rng.standard_normal(len(velocity)))
        # Clipped to the limits; flexion that would press into the table stops at it.
        self.q = respect_table(self.model, self.q + velocity * dt, previous=self.q)
        return self.q.copy()
