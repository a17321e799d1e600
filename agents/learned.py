"""Learned users: stable-baselines3 policies (PPO or SAC) trained on the DigitEyes envs.

A `LearnedUser` wraps a trained model (and the observation normaliser it was trained
with, when there was one) behind the `agents.base.User` protocol, so scripts can swap it
for any other user (`agents.human.HumanUser`, `agents.ScriptedUser`)::

    user = LearnedUser.load("runs/ppo/model.zip")   # finds runs/ppo/vecnormalize.pkl too
    obs, info = env.reset(seed=0)
    user.reset(obs, info)
    obs, reward, terminated, truncated, info = env.step(user.act(obs, info))

Between the policy and the env stands the user's own perception and body
(`LearnedUserConfig`, applied by a `UserView` that is saved inside the model zip): what a
person has to go on, the display as the eyes deliver it (delayed) and its own last commands
(an efference copy), not the exact joint angles; the target relative to the cursor as extra
observations; a decision every 50 ms (three 60 Hz steps); peak speeds at the low ends of
the physiological ranges (`TRACKER_SAFE_SPEED` for tracker fine-tuning) through a squared
command (fine control near rest); and clicks as one brief ballistic thumb program triggered
by the policy's thumb channel. Without the last,
PPO settles on never clicking (the thumb must travel 0.45 rad with consistent sign for several
steps, which exploration does not find). The body is the human user's (`agents.human`):
``make_env(..., body=HumanBody())`` gives the env the person's hand (signal-dependent force noise, tremor) and
eyes (the visual delay, `agents.motor.VisualDelay`).

The rest are the pieces `scripts/train_user.py` builds its training on: `make_env` (one
env factory with `TrialStats`, `Monitor` and `UserViewWrapper`), `make_vec_env`,
`LEARNING_TASK` (a pointing task suited to learning), `TrialEvalCallback` (SB3's
`EvalCallback` recording the pointing success rate, hits / trials). Final evaluations run
the user through `agents.rollout.rollout`, like every other study.
"""

from __future__ import annotations

import dataclasses
import json
import pickle
import resource
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecNormalize

from digiteyes_env.envs import affordances
from tasks import PointingConfig, SphereConfig

ALGOS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}
"""Algorithms a learned user can be trained with, by their command-line name."""

VECNORMALIZE_NAME = "vecnormalize.pkl"
"""File name of the observation normaliser saved beside ``model.zip`` (same folder)."""

LEARNING_TASK = PointingConfig(trials_per_episode=6, max_trial_time=3.0, miss_weight=3.0, timeout_weight=6.0,
                               closing_weight=0.5)
"""The pointing task the learned users train on: the default conditions, but 6 trials an
episode (shorter episodes: more resets from the start pose, quicker feedback) and a 3 s
timeout (people take 0.4-1.5 s for these targets; a long timeout only spends training time
on a trial already failed); and its reward:

- "closing" (0.5 per e-fold of distance, `PointingConfig.closing_weight`): the last
  centimetres of homing in earn as much as the first, where the metric progress gives them
  almost nothing;
- a miss (or timeout) costs three times what a hit earns: a trial's progress and closing
  (~2.6 on average) are paid hit or not, so with a miss as dear as a hit quick, sloppy
  trials pay more per second than accurate ones (measured with closing and miss 1: 67%
  success after 100k decisions, then 40% at 150k-200k, its trials 0.57 s long and 37% of
  them hits); a timeout costs six, or a learner that cannot yet hit waits for the timeout
  (miss 3 alone: no hits at all by 140k decisions; discounted, a later penalty costs less).
  Measuring progress across trials instead (`progress_across_trials`, a trial
  then earns nothing but its hit or miss) made it stop clicking (2% hits at 130k decisions:
  a later timeout and a postponed drop to the next target's potential cost less, discounted,
  than a miss now).

None of them names a movement time."""


TRACKER_SAFE_SPEED = {"palm_x": 0.04, "palm_z": 0.04, "palm_ry": 0.0, "index_mcp": 0.45, "index_pip": 0.0,
                      "index_dip": 0.0, "little_abd": 0.0, "thumb_abd": 1.2}
"""Peak speeds (m/s, rad/s) a learned user can be capped at (not the default): what the DigitEyes tracker
follows at the paper's 10 Hz camera (the scripted user's limits, `ScriptedUserConfig`:
palm a few cm/s, index joints below ~0.6 rad/s, clicks at 1.2 rad/s). Faster hands make the
tracker lose the hand, and a policy trained with the ideal sensor at the env's full speed
is useless through the tracker. States the pointing task does not need (palm rotation,
index pip and dip, the little finger) are held still (0), as the scripted user holds them."""


@dataclass(frozen=True)
class LearnedUserConfig:
    """What stands between a learned policy and the env: the user's perception and body.

    Both are the user's, not the interface's: they are stored with the model (its `UserView`
    in the zip) and `LearnedUser` applies them whatever env it acts in.
    """

    relative_target: bool = True
    """Append what a person reads off the display at a glance to the observation: the target
    centre minus the cursor (3, display m) and the cursor's distance to it over the target's
    radius (1, clipped to [0, 10]; < 1: inside); with `offset_in_radii` also the offset in
    target radii. Pointing envs only (others: no-op)."""
    offset_in_radii: bool = True
    """With `relative_target`: also the offset in target radii (3, each clipped to ±10: the
    error on the target's own scale, as a person judges "how far off" against the target's
    size). Without it the last millimetres to a 1 cm target are a few hundredths of the
    normalised offset's spread, and the measured user without it missed 40-70% of the 1 cm
    targets (RESULTS.md: the learned user's runs with and without it)."""
    max_speed: tuple[tuple[str, float], ...] = (("palm_x", 1.0), ("palm_z", 1.0), ("index_mcp", 10.0),
                                                ("palm_ry", 0.0), ("index_pip", 0.0), ("index_dip", 0.0),
                                                ("little_abd", 0.0))
    """(state, peak speed) pairs: the policy's ±1 moves that state at this speed (m/s or
    rad/s), capped at the env's own maximum; states not named move at the env's maximum (the
    physiological ceilings). By default: the palm at 1 m/s and the index MCP joint at 10 rad/s,
    the low ends of the physiological ranges (reaches peak at 0.5-1.5 m/s, Flash & Hogan 1985,
    J. Neurosci. 5:1688; fast finger movements above 10 rad/s, Darling, Cole & Abbs 1988, Exp.
    Brain Res. 73:225) and 3-5 times the peaks of people's hand movements of 1-6 cm here (so
    none binds a human-speed movement), and the states pointing does not need held (as the
    scripted user holds them); ``tuple(TRACKER_SAFE_SPEED.items())`` caps it to what the
    tracker follows at 10 Hz."""
    click: bool = True
    """The thumb's action channel triggers a click instead of moving the thumb: above
    `click_trigger` (with the thumb at rest) the thumb abducts to `click_angle` at
    `click_speed` and comes back (a ballistic motor program; the select button's press
    threshold is 0.45 rad); meanwhile and at rest it is servoed by the program alone, and the
    observation gets a 0/1 "clicking" entry. A click is then one decision, not seven steps of
    consistent thumb velocity that exploration would have to find."""
    click_trigger: float = 0.5
    """Thumb action above which a click starts (about one decision in ten at the initial
    exploration, `scripts/train_user.py --click-log-std-init`)."""
    click_angle: float = 0.6
    """Thumb abduction a click goes to (rad)."""
    click_speed: float = 6.0
    """Thumb speed of a click (rad/s): 0.6 rad in 0.1 s, the keystroke-level model's button
    press (Card, Moran & Newell 1980), as the human user's (`agents.human`)."""
    proprioception: bool = False
    """Whether the policy reads the own hand's exact state (the ``hand_*`` entries). A person
    does not: proprioceptive position sense is ~1 cm imprecise at the hand (van Beers, Sittig
    & Denier van der Gon 1998, Exp. Brain Res. 122:367), four to five times that on the display
    through the interface's gains, wider than most targets; exact joint angles would also let
    the policy read the cursor undelayed and bypass the eyes' `HumanBody.visual_delay`. So by
    default it sees the display (delayed) and its own recent commands (`efference_copy`),
    what the human user's Smith predictor uses (`agents.human`). The click program still
    feels the thumb (it runs below the policy)."""
    efference_copy: int = 6
    """The policy's last this many decisions (its moving channels, [-1, 1]) among its inputs:
    the efference copy a forward model predicts the unseen movement from (von Holst &
    Mittelstaedt 1950; Wolpert, Ghahramani & Jordan 1995, Science 269:1880). Six decisions of
    50 ms span the visual delay and the 10 Hz camera's frame age (0.1 + 0.1 s) with the
    decay of a velocity error (`HumanBody.force_noise_decay`) to spare. 0: none."""
    action_repeat: int = 3
    """Env steps each policy decision is held for (the click program still runs every step):
    3 at the 60 Hz display is a decision every 50 ms, within the 40-100 ms intermittent-
    control interval of visuomotor tracking (Gawthrop, Loram, Lakie & Gollee 2011, Biol.
    Cybern. 104:31; Card, Moran & Newell 1983: 70 ms motor cycle), at a third of the policy
    evaluations (the training budget)."""

    action_power: float = 2.0
    """The policy's output a moves a state at ``sign(a)·|a|^action_power`` of its peak speed:
    ±1 is still the peak (`max_speed`), but the speeds of a person's reaches with the 3D mouse
    (hand movements of 1-6 cm in a few tenths of a second, ~0.05-0.3 m/s) lie at |a| ~ 0.2-0.5
    rather than ~0.05-0.3, and near rest the network's resolution and its Gaussian exploration
    move the hand by millimetres per second, not centimetres (exploration grows with the
    commanded speed, as the body's own noise does). A reparameterisation of the command, not
    a cap (1: linear)."""

    def __post_init__(self) -> None:
        if not self.action_power > 0:
            raise ValueError(f"LearnedUserConfig.action_power must be > 0, got {self.action_power}")
        if self.action_repeat < 1 or self.efference_copy < 0:
            raise ValueError(f"LearnedUserConfig: action_repeat must be >= 1 and efference_copy >= 0, got "
                             f"{self.action_repeat}, {self.efference_copy}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class UserView:
    """The transforms a `LearnedUserConfig` makes for one env: observation -> policy input and
    policy output -> env action (`action_power`), with the user's state (the click program, the held decision,
    the efference copy: call `reset` every episode). Shared by the training wrapper
    (`UserViewWrapper`) and `LearnedUser`, so both see exactly the same thing; stored with the
    model (`to_dict`), so a saved user needs no env to act.

    Fields (all from `for_env`): action_scale (n_actions,): policy action -> env action factor
    per state (user speed over env speed); relative: (cursor indices (3), target indices (3),
    radius index) in the env's observation, or None; click: None, or a dict with the thumb's
    action index, its observation index and limits (to read the angle back from the scaled
    observation), rest angle, env speed, dt and the config's click settings; keep: indices of
    the env observation the policy reads (None: all); repeat: env steps per decision;
    efference: past decisions in the input; moving: the action channels they carry.
    """

    def __init__(self, action_scale: np.ndarray, relative: tuple[list[int], list[int], int] | None = None,
                 click: dict[str, float] | None = None, keep: list[int] | None = None, repeat: int = 1,
                 efference: int = 0, moving: list[int] | None = None, power: float = 1.0,
                 offset_in_radii: bool = True) -> None:
        self.action_scale = np.asarray(action_scale, dtype=np.float32)
        self.offset_in_radii = bool(offset_in_radii)
        self.power = float(power)
        self.relative = relative
        self.click = click
        self.keep = keep
        self.repeat = int(repeat)
        self.efference = int(efference)
        self.moving = list(range(self.action_scale.size)) if moving is None else list(moving)
        self.reset()

    @classmethod
    def for_env(cls, env: gym.Env, config: LearnedUserConfig) -> UserView:
        offer = affordances(env)
        names = [name for name, _ in offer.layout]
        relative = None
        if config.relative_target and "task_target_x" in names:
            relative = ([names.index(n) for n in ("cursor_x", "cursor_y", "cursor_z")],
                        [names.index(n) for n in ("task_target_x", "task_target_y", "task_target_z")],
                        names.index("task_target_radius"))
        model = offer.model
        limits = dict(config.max_speed)
        unknown = set(limits) - set(model.state_names)
        if unknown:
            raise ValueError(f"LearnedUserConfig.max_speed names unknown states {sorted(unknown)}; "
                             f"the hand has {model.state_names}")
        env_speed = offer.max_speed
        wanted = np.array([limits.get(n, np.inf) for n in model.state_names])
        click = None
        if config.click:
            i = model.state_index("thumb_abd")
            click = {"action_index": i, "obs_index": names.index("hand_thumb_abd"),
                     "low": float(model.lower[i]), "high": float(model.upper[i]),
                     "rest": float(model.start_state()[i]), "env_speed": float(env_speed[i]),
                     "dt": offer.dt, "trigger": config.click_trigger, "angle": config.click_angle,
                     "speed": min(config.click_speed, float(env_speed[i]))}
        scale = np.minimum(wanted, env_speed) / env_speed
        keep = None if config.proprioception else [i for i, n in enumerate(names) if not n.startswith("hand_")]
        moving = [i for i in range(scale.size) if scale[i] > 0 and (click is None or i != click["action_index"])]
        return cls(scale, relative, click, keep, config.action_repeat, config.efference_copy, moving,
                   config.action_power, config.offset_in_radii)

    def to_dict(self) -> dict[str, Any]:
        return {"action_scale": self.action_scale.tolist(), "relative": self.relative, "click": self.click,
                "keep": self.keep, "repeat": self.repeat, "efference": self.efference, "moving": self.moving,
                "power": self.power, "offset_in_radii": self.offset_in_radii}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> UserView:
        rel = d.get("relative")
        return cls(np.asarray(d["action_scale"]), None if rel is None else (list(rel[0]), list(rel[1]), int(rel[2])),
                   d.get("click"), d.get("keep"), d.get("repeat", 1), d.get("efference", 0), d.get("moving"),
                   d.get("power", 1.0), d.get("offset_in_radii", False))

    def reset(self) -> None:
        """Start an episode: no click in progress, no decision held, no commands remembered."""
        self.phase = "rest"  # rest | press | release
        self.held: np.ndarray | None = None  # the decision being held
        self.held_steps = 0  # env steps it has been held for
        self.past = np.zeros((self.efference, len(self.moving)), dtype=np.float32)  # newest last

    def decide(self, action: np.ndarray) -> np.ndarray:
        """Take a new policy decision (clipped to [-1, 1]): held for `repeat` env steps and
        remembered in the efference copy. Returns it."""
        a = np.clip(np.asarray(action, dtype=np.float32).reshape(-1), -1.0, 1.0)
        self.held, self.held_steps = a, 0
        if self.efference:
            self.past = np.concatenate([self.past[1:], a[self.moving][None]], axis=0)
        return a

    @property
    def deciding(self) -> bool:
        """Whether the next env step takes a new decision (the held one has run its steps)."""
        return self.held is None or self.held_steps >= self.repeat

    def observation_space(self, space: spaces.Box) -> spaces.Box:
        keep = slice(None) if self.keep is None else self.keep
        low, high = [space.low[keep]], [space.high[keep]]
        if self.relative is not None:
            low.append(np.array([-0.5, -0.5, -0.5, 0.0] + [-10.0] * 3 * self.offset_in_radii))
            high.append(np.array([0.5, 0.5, 0.5, 10.0] + [10.0] * 3 * self.offset_in_radii))
        if self.click is not None:
            low.append(np.zeros(1))
            high.append(np.ones(1))
        if self.efference:
            low.append(-np.ones(self.past.size))
            high.append(np.ones(self.past.size))
        return spaces.Box(np.concatenate(low).astype(np.float32), np.concatenate(high).astype(np.float32),
                          dtype=np.float32)

    def observation(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        parts = [obs if self.keep is None else obs[self.keep]]
        if self.relative is not None:
            cursor_i, target_i, radius_i = self.relative
            rel = obs[target_i] - obs[cursor_i]
            radius = max(float(obs[radius_i]), 1e-6)
            ratio = min(float(np.linalg.norm(rel)) / radius, 10.0)
            parts.append(np.array([*rel, ratio], dtype=np.float32))
            if self.offset_in_radii:
                parts.append(np.clip(rel / radius, -10.0, 10.0).astype(np.float32))
        if self.click is not None:
            parts.append(np.array([float(self.phase != "rest")], dtype=np.float32))
        if self.efference:
            parts.append(self.past.reshape(-1))
        return np.concatenate(parts).astype(np.float32)

    def action(self, action: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """The env action for one env step of a policy action (see `decide`), given the env
        observation of this step (the click program feels the thumb in it)."""
        a = np.clip(np.asarray(action, dtype=np.float32).reshape(-1), -1.0, 1.0)
        self.held_steps += 1
        shaped = a if self.power == 1.0 else np.sign(a) * np.abs(a) ** self.power
        out = shaped * self.action_scale
        c = self.click
        if c is not None:
            scaled = float(np.asarray(obs, dtype=np.float64)[int(c["obs_index"])])
            thumb = (c["low"] + c["high"]) / 2 + scaled * (c["high"] - c["low"]) / 2  # proprioception
            if self.phase == "rest" and a[int(c["action_index"])] > c["trigger"]:
                self.phase = "press"
            if self.phase == "press" and thumb >= c["angle"] - 1e-6:
                self.phase = "release"
            if self.phase == "release" and thumb <= c["rest"] + 0.05:
                self.phase = "rest"
            goal = c["angle"] if self.phase == "press" else c["rest"]
            velocity = np.clip((goal - thumb) / c["dt"], -c["speed"], c["speed"])
            out[int(c["action_index"])] = velocity / c["env_speed"]
        return out.astype(np.float32)


class UserViewWrapper(gym.Wrapper):
    """Trains a policy through a `UserView`: the policy's observations and actions, each action
    held for the view's `repeat` env steps (rewards summed; the trials of every step kept in
    ``info["trials"]``, the last in ``info["trial"]``)."""

    def __init__(self, env: gym.Env, config: LearnedUserConfig) -> None:
        super().__init__(env)
        self.view = UserView.for_env(env, config)
        assert isinstance(env.observation_space, spaces.Box)
        self.observation_space = self.view.observation_space(env.observation_space)

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict]:
        obs, info = self.env.reset(**kwargs)
        self.view.reset()
        self._obs = obs
        return self.view.observation(obs), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = self.view.decide(action)
        total, trials = 0.0, []
        for _ in range(self.view.repeat):
            obs, reward, terminated, truncated, info = self.env.step(self.view.action(a, self._obs))
            self._obs = obs
            total += float(reward)
            trials += info.get("trials", [info["trial"]] if "trial" in info else [])
            if terminated or truncated:
                break
        if trials:
            info["trial"], info["trials"] = trials[-1], trials
        return self.view.observation(obs), total, terminated, truncated, info


def env_id_for_subprocess(env_id: str) -> str:
    """``"digiteyes_env:DigitEyes/Pointing-v0"``: an id that registers the envs in any process."""
    return env_id if ":" in env_id else f"digiteyes_env:{env_id}"


# ---------------------------------------------------------------------- wrappers and env factories
class TrialStats(gym.Wrapper):
    """Counts the pointing trials of an episode and their hits from ``info["trial"]`` records.

    Every step's info gets ``"episode_trials"`` and ``"episode_hits"`` (running counts of the
    current episode), so ``Monitor(info_keywords=("episode_hits", "episode_trials"))`` writes
    them into the monitor CSV at each episode's end. An env that logs no trials counts 0.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.trials = 0
        self.hits = 0

    def reset(self, **kwargs: Any) -> tuple[Any, dict]:
        self.trials = self.hits = 0
        obs, info = self.env.reset(**kwargs)
        info["episode_trials"], info["episode_hits"] = 0, 0
        return obs, info

    def set_task_config(self, config: PointingConfig | SphereConfig) -> None:
        """Give the env's task new settings from its next step on (e.g. `RewardWarmup`)."""
        self.env.unwrapped.task.config = config

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if "trial" in info:
            self.trials += 1
            self.hits += int(bool(info["trial"]["hit"]))
        info["episode_trials"], info["episode_hits"] = self.trials, self.hits
        return obs, reward, terminated, truncated, info


class EpisodeLag(gym.Wrapper):
    """Each episode's processing delay drawn uniformly from `delay_range` (s) by the env's seeded
    RNG (the env's ``reset(options={"processing_delay": (low, high)})``), for training users
    that meet lag as people do: people under lag move more slowly and correct more rather than
    miss (225 ms: +64% MT, errors x3; MacKenzie & Ware 1993, "Lag as a determinant of human
    performance in interactive systems", INTERCHI '93) and adapt to a feedback delay with
    practice (Cunningham, Billock & Tsou 2001, Psychol. Sci. 12:532). The policy is not told
    the delay; a delay the caller passes in the options wins."""

    def __init__(self, env: gym.Env, delay_range: tuple[float, float]) -> None:
        super().__init__(env)
        low, high = delay_range
        if not 0 <= low <= high:
            raise ValueError(f"delay_range must be 0 <= low <= high (s), got {delay_range}")
        self.delay_range = (float(low), float(high))

    def reset(self, **kwargs: Any) -> tuple[Any, dict]:
        options = {"processing_delay": self.delay_range} | (kwargs.pop("options", None) or {})
        return self.env.reset(options=options, **kwargs)


class Continuing(gym.Wrapper):
    """Reports an episode's end as a truncation, not a termination: the pointing task goes on
    from trial to trial, and the policy cannot see which trial is an episode's last, so the
    learner should bootstrap across the cut rather than learn an unforeseeable end (Pardo,
    Tavakoli, Levdik & Kormushev 2018, "Time limits in reinforcement learning", ICML)."""

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, False, terminated or truncated, info


def make_env(
    env_id: str = "DigitEyes/Pointing-v0",
    *,
    sensor: str = "ideal",
    seed: int = 0,
    rank: int = 0,
    task: PointingConfig | SphereConfig | None = LEARNING_TASK,
    monitor_path: str | None = None,
    user: LearnedUserConfig | None = None,
    body: Any = None,
    continuing: bool = False,
    delay_range: tuple[float, float] | None = None,
    **env_kwargs: Any,
) -> Callable[[], gym.Env]:
    """A factory of one training env: ``gym.make`` (-> `EpisodeLag`) -> `TrialStats` -> `Monitor`
    -> `UserViewWrapper` (-> `Continuing`).

    env_id: a registered id (the ``digiteyes_env:`` module prefix is added, so subprocesses
    register the envs themselves). sensor: "ideal" or "tracker". seed + rank seeds the env's
    first reset and its action space. task: the task config (None: the env's default).
    monitor_path: Monitor's CSV file prefix (None: keep the stats in memory only).
    user: the learned user's perception and body (None: the env's raw observation and actions).
    body: an `agents.motor.HumanBody`: the env's hand gets its noise and tremor and the
    observation its visual delay (`agents.motor.human_env`); None: the env's plain hand.
    continuing: end episodes as truncations (`Continuing`; for training).
    delay_range: (low, high) s: each episode's processing delay drawn from it (`EpisodeLag`).
    env_kwargs: passed on to ``gym.make`` (mapping, control_hz, camera_hz, ...).
    """

    def _init() -> gym.Env:
        import digiteyes_env  # noqa: F401  (registers the envs in this process)

        kwargs = dict(env_kwargs, sensor=sensor)
        if task is not None:
            kwargs["task"] = task
        if body is not None:
            from agents.motor import human_env

            env = human_env(env_id_for_subprocess(env_id), body, **kwargs)
        else:
            env = gym.make(env_id_for_subprocess(env_id), **kwargs)
        if delay_range is not None:
            env = EpisodeLag(env, delay_range)
        env = TrialStats(env)
        env = Monitor(env, monitor_path, info_keywords=("episode_hits", "episode_trials"))
        if user is not None:
            env = UserViewWrapper(env, user)
        if continuing:
            env = Continuing(env)
        env.reset(seed=seed + rank)
        env.action_space.seed(seed + rank)
        return env

    return _init


def make_vec_env(
    env_id: str = "DigitEyes/Pointing-v0",
    n_envs: int = 1,
    *,
    seed: int = 0,
    vec_env: str = "dummy",
    monitor_dir: str | None = None,
    **kwargs: Any,
) -> VecEnv:
    """n_envs envs from `make_env` in a ``DummyVecEnv`` ("dummy", one process) or a
    ``SubprocVecEnv`` ("subproc", one process each); ``monitor_dir``: one Monitor CSV per env."""
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    fns = []
    for rank in range(n_envs):
        path = None if monitor_dir is None else str(Path(monitor_dir) / str(rank))
        fns.append(make_env(env_id, seed=seed, rank=rank, monitor_path=path, **kwargs))
    if vec_env == "dummy":
        return DummyVecEnv(fns)
    if vec_env == "subproc":
        return SubprocVecEnv(fns, start_method="forkserver")
    raise ValueError(f"vec_env must be 'dummy' or 'subproc', got {vec_env!r}")


# ---------------------------------------------------------------------- the user
def vecnormalize_path(model_path: str | Path) -> Path:
    """Where the normaliser of a model lives: ``vecnormalize.pkl`` beside ``model.zip``, or
    ``NAME_vecnormalize.pkl`` beside any other ``NAME.zip`` (checkpoints:
    ``rl_model_1000_steps.zip`` -> ``rl_model_vecnormalize_1000_steps.pkl``, SB3's naming)."""
    path = Path(model_path)
    if path.suffix != ".zip":
        path = path.with_suffix(".zip")
    if path.stem == "model":
        return path.with_name(VECNORMALIZE_NAME)
    stem = path.stem
    if stem.endswith("_steps") and "_" in stem[: -len("_steps")]:
        prefix, steps = stem[: -len("_steps")].rsplit("_", 1)
        if steps.isdigit():
            return path.with_name(f"{prefix}_vecnormalize_{steps}_steps.pkl")
    return path.with_name(f"{stem}_vecnormalize.pkl")


def algo_of(model_path: str | Path) -> str:
    """"ppo" or "sac": which algorithm saved the SB3 zip (read from its ``data`` entry)."""
    path = Path(model_path)
    if path.suffix != ".zip":
        path = path.with_suffix(".zip")
    if not path.is_file():
        raise FileNotFoundError(f"no saved model at {path} (train one: python scripts/train_user.py --out DIR)")
    with zipfile.ZipFile(path) as archive:
        data = json.loads(archive.read("data").decode())
    if "n_epochs" in data and "clip_range" in data:
        return "ppo"
    if "target_entropy" in data and "tau" in data:
        return "sac"
    raise ValueError(f"{path} is not a PPO or SAC model saved by stable-baselines3")


def load_normalizer(path: str | Path) -> VecNormalize:
    """A saved ``VecNormalize`` without its venv: enough for ``normalize_obs``."""
    with open(path, "rb") as f:
        normalizer = pickle.load(f)
    if not isinstance(normalizer, VecNormalize):
        raise TypeError(f"{path} does not hold a VecNormalize (got {type(normalizer).__name__})")
    normalizer.training = False
    return normalizer


VIEW_ATTRIBUTE = "learned_user_view"
"""Attribute of the SB3 model holding its `UserView` (``to_dict``); SB3 saves it in the zip,
checkpoints included. A model without it acts on raw observations at the env's full speed."""


def attach_view(model: BaseAlgorithm, view: UserView | None) -> None:
    """Store the user view on the model, so ``model.save`` (and every checkpoint) keeps it."""
    setattr(model, VIEW_ATTRIBUTE, None if view is None else view.to_dict())


class LearnedUser:
    """A simulated user driven by a trained stable-baselines3 policy (`agents.base.User`).

    ``act``: the observation goes through the user's view (`UserView`: e.g. relative-target
    features) and the normaliser, the policy predicts (deterministic: its mean action), and
    the action is scaled to the user's speeds: float32 (8,) in [-1, 1]. Only the observation
    is read (display + own hand), never ``info``.

    model: a PPO or SAC model. normalizer: the ``VecNormalize`` the model was trained behind
    (its observation statistics; None: none). view: the `UserView` it was trained through
    (None: the one stored on the model, else raw observations and full-speed actions).
    """

    def __init__(
        self,
        model: BaseAlgorithm,
        normalizer: VecNormalize | None = None,
        view: UserView | None = None,
        *,
        deterministic: bool = True,
    ) -> None:
        self.model = model
        self.normalizer = normalizer
        stored = getattr(model, VIEW_ATTRIBUTE, None)
        n_actions = int(np.prod(model.action_space.shape))
        self.view = view or (UserView.from_dict(stored) if stored else UserView(np.ones(n_actions)))
        self.deterministic = deterministic
        self._state: Any = None

    @classmethod
    def load(
        cls,
        path: str | Path,
        env: gym.Env | None = None,
        *,
        algo: str | None = None,
        deterministic: bool = True,
        device: str = "cpu",
    ) -> LearnedUser:
        """Load ``path`` (a ``model.zip``, a checkpoint or a run folder) and its normaliser if
        one lies beside it (`vecnormalize_path`).

        env: if given, it must give the observations and actions the model was trained on (an
        early, clear error instead of silent nonsense). algo: "ppo" or "sac" (None: from the zip).
        """
        path = Path(path)
        if path.is_dir():
            path = path / "model.zip"
        algo = algo or algo_of(path)
        if algo not in ALGOS:
            raise ValueError(f"algo must be one of {sorted(ALGOS)}, got {algo!r}")
        model = ALGOS[algo].load(str(path), device=device)
        norm_path = vecnormalize_path(path)
        normalizer = load_normalizer(norm_path) if norm_path.is_file() else None
        user = cls(model, normalizer, deterministic=deterministic)
        if env is not None:
            assert isinstance(env.observation_space, spaces.Box)
            obs_shape = user.view.observation_space(env.observation_space).shape
            act_shape = env.action_space.shape
            if obs_shape != model.observation_space.shape or act_shape != model.action_space.shape:
                raise ValueError(
                    f"{path} was trained on observations {model.observation_space.shape} and actions "
                    f"{model.action_space.shape}, but this env gives {obs_shape} and {act_shape}: "
                    "train a user on this env (scripts/train_user.py --env ...)"
                )
        return user

    def save(self, path: str | Path) -> None:
        """Write the model (with its view) to ``path`` (.zip) and its normaliser beside it."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        attach_view(self.model, self.view)
        self.model.save(str(path))
        if self.normalizer is not None:
            # A normaliser that was itself unpickled lacks what VecNormalize.__getstate__ drops.
            for attr, default in (("venv", None), ("class_attributes", {}), ("returns", np.zeros(1))):
                if attr not in vars(self.normalizer):  # (hasattr would recurse into the missing venv)
                    setattr(self.normalizer, attr, default)
            self.normalizer.save(str(vecnormalize_path(path)))

    def policy_input(self, obs: np.ndarray) -> np.ndarray:
        """What the policy sees for an env observation: the view's features, normalised."""
        x = self.view.observation(obs)
        if self.normalizer is not None:
            x = np.asarray(self.normalizer.normalize_obs(x), dtype=np.float32)
        return x

    def reset(self, obs: np.ndarray, info: dict) -> None:
        self._state = None
        self.view.reset()

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        """The env action for this step: a new decision every `UserView.repeat` steps (held
        between), through the view as in training."""
        if self.view.deciding:
            action, self._state = self.model.predict(self.policy_input(obs), state=self._state,
                                                     deterministic=self.deterministic)
            self.view.decide(action)
        assert self.view.held is not None
        return self.view.action(self.view.held, obs)


# ---------------------------------------------------------------------- evaluation
class TrialEvalCallback(EvalCallback):
    """SB3's ``EvalCallback`` whose ``eval/success_rate`` is the pointing success rate.

    SB3 averages one ``info["is_success"]`` per episode; here every finished trial
    (``info["trial"]``) adds its ``hit`` to the buffer instead, so the logged success rate
    is hits / trials over the evaluation episodes (timeouts count as failures).
    ``last_success_rate`` keeps the latest value (nan before the first evaluation).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.last_success_rate = float("nan")
        self.history: list[dict[str, float]] = []

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        info = locals_["info"]
        for trial in info.get("trials", [info["trial"]] if "trial" in info else []):
            self._is_success_buffer.append(bool(trial["hit"]))

    def _on_step(self) -> bool:
        evaluating = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        result = super()._on_step()
        if evaluating:
            buffer = self._is_success_buffer
            self.last_success_rate = float(np.mean(buffer)) if buffer else float("nan")
            self.history.append({"timesteps": int(self.num_timesteps), "success_rate": self.last_success_rate,
                                 "mean_reward": float(self.last_mean_reward), "n_trials": len(buffer)})
        return result


WARMUP_TASK = dataclasses.replace(LEARNING_TASK, miss_weight=1.0, timeout_weight=None)
"""`LEARNING_TASK` with a miss and a timeout costing what a hit earns: the reward the learned
users start on (`RewardWarmup`). From the start with the dearer misses, PPO stops clicking
(a click that misses costs more than waiting); with these it learns to click and to home in
(67% success after 100k decisions in one measured run), and then to rush."""


class RewardWarmup(BaseCallback):
    """Trains on `WARMUP_TASK`'s reward for the first `decisions` decisions, then on `task`
    (`TrialStats.set_task_config` in every env of the training and the evaluation envs)."""

    def __init__(self, decisions: int, task: PointingConfig, eval_env: VecEnv | None = None) -> None:
        super().__init__()
        self.decisions, self.task, self.eval_env = int(decisions), task, eval_env
        self.warm: bool | None = None  # None: not set yet

    def _set(self, warm: bool) -> None:
        config = dataclasses.replace(self.task, miss_weight=WARMUP_TASK.miss_weight,
                                     timeout_weight=WARMUP_TASK.timeout_weight) if warm else self.task
        for venv in (self.training_env, self.eval_env):
            if venv is not None:
                venv.env_method("set_task_config", config)
        self.warm = warm

    def _on_training_start(self) -> None:
        self._set(self.num_timesteps < self.decisions)

    def _on_step(self) -> bool:
        warm = self.num_timesteps < self.decisions
        if warm != self.warm:
            self._set(warm)
        return True


def cpu_seconds() -> float:
    """CPU time used so far by this process and its finished, waited-for children (s)."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


class CpuBudget(BaseCallback):
    """Stops training once the process (and its children) used `budget` CPU seconds since
    `start` (`cpu_seconds`); checked every rollout step, so it overshoots by at most one
    PPO update. Subprocess envs count only once they have exited: use the dummy vec env."""

    def __init__(self, budget: float, start: float) -> None:
        super().__init__()
        self.budget, self.start = budget, start
        self.stopped = False

    def _on_step(self) -> bool:
        if cpu_seconds() - self.start >= self.budget:
            self.stopped = True
            return False
        return True
