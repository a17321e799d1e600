"""What every simulated user is: an object that looks at the display and moves the hand."""

from __future__ import annotations

from typing import Protocol

import gymnasium as gym
import numpy as np


class User(Protocol):
    """A simulated user of a DigitEyes env.

    ``reset`` is called with the env's first observation and info of an episode, ``act``
    with every later one; ``act`` returns the env action (float32, shape (8,), in [-1, 1]).
    A user sees what a person would: the display (cursor, buttons, task: the observation)
    and its own hand (proprioception: the observation's ``hand_*`` part); ``info`` carries
    the same and is there for bookkeeping, not for cheating: users must not read
    ``hand_est`` or ``cursor_true``.
    """

    def reset(self, obs: np.ndarray, info: dict) -> None: ...

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray: ...


class RandomUser:
    """Uniform random actions (seeded): the floor of the pointing metrics, the baseline a
    learner must beat, and a driver for smoke tests."""

    def __init__(self, env: gym.Env, seed: int | None = None) -> None:
        self.space = env.action_space
        self.space.seed(seed)

    def reset(self, obs: np.ndarray, info: dict) -> None:
        pass

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        return self.space.sample()
