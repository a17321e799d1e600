"""Learned users: a tiny learning test (PPO beats a random user) and save/load round trips."""

from __future__ import annotations

import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecNormalize

import digiteyes_env  # noqa: F401  (registers the envs)
from agents.base import RandomUser
from agents.learned import (
    LEARNING_TASK,
    TRACKER_SAFE_SPEED,
    WARMUP_TASK,
    Continuing,
    CpuBudget,
    LearnedUser,
    LearnedUserConfig,
    RewardWarmup,
    TrialEvalCallback,
    TrialStats,
    UserView,
    attach_view,
    cpu_seconds,
    make_env,
    make_vec_env,
    vecnormalize_path,
)
from agents.motor import HumanBody, human_env
from agents.rollout import rollout
from digiteyes_env.envs import affordances
from tasks.metrics import success_rate

ENV_ID = "DigitEyes/Pointing-v0"


def tiny_model(steps: int = 256, normalize: bool = True,
               user: LearnedUserConfig | None = None) -> tuple[PPO, VecNormalize | None]:
    venv = make_vec_env(ENV_ID, 2, seed=3, sensor="ideal", user=user)
    env = VecNormalize(venv, gamma=0.98) if normalize else venv
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=3, device="cpu",
                policy_kwargs=dict(net_arch=[32, 32]))
    model.learn(steps)
    if user is not None:
        attach_view(model, venv.get_attr("view", [0])[0])
    return model, model.get_vec_normalize_env()


def test_learned_user_save_load_round_trip_gives_identical_actions(tmp_path) -> None:
    torch.set_num_threads(1)
    model, normalizer = tiny_model()
    assert normalizer is not None
    user = LearnedUser(model, normalizer)
    path = tmp_path / "run" / "model.zip"
    user.save(path)
    assert vecnormalize_path(path).is_file()

    env = gym.make(ENV_ID, sensor="ideal", task=LEARNING_TASK)
    loaded = LearnedUser.load(path, env=env)
    assert callable(loaded.reset) and callable(loaded.act)  # the User protocol
    assert loaded.normalizer is not None
    np.testing.assert_array_equal(loaded.normalizer.obs_rms.mean, normalizer.obs_rms.mean)
    rng = np.random.default_rng(0)
    space = env.observation_space
    for _ in range(20):
        obs = rng.uniform(space.low, space.high).astype(np.float32)
        a, b = user.act(obs, {}), loaded.act(obs, {})
        assert a.dtype == np.float32 and a.shape == (8,)
        np.testing.assert_array_equal(a, b)

    # The normaliser matters: the model on raw observations acts differently.
    raw = LearnedUser(loaded.model, None)
    obs = rng.uniform(space.low, space.high).astype(np.float32)
    assert not np.array_equal(raw.act(obs, {}), loaded.act(obs, {}))

    # A loaded user saves again (the unpickled normaliser lacks what VecNormalize drops).
    loaded.save(tmp_path / "again" / "model.zip")
    again = LearnedUser.load(tmp_path / "again")
    np.testing.assert_array_equal(again.act(obs, {}), loaded.act(obs, {}))
    env.close()


def test_round_trip_with_the_user_view_along_a_rollout(tmp_path) -> None:
    """Trained through the default view (features, speeds, click program: state), saved and
    loaded, the user acts identically step by step along a whole episode."""
    torch.set_num_threads(1)
    model, normalizer = tiny_model(user=LearnedUserConfig(click_trigger=-0.99))  # clicks whenever at rest
    user = LearnedUser(model, normalizer)
    assert user.view.click is not None and user.view.relative is not None
    user.save(tmp_path / "model.zip")
    loaded = LearnedUser.load(tmp_path / "model.zip")
    env = gym.make(ENV_ID, sensor="ideal", task=LEARNING_TASK)
    obs, info = env.reset(seed=4)
    user.reset(obs, info)
    loaded.reset(obs, info)
    phases = set()
    for _ in range(100):
        a = user.act(obs, info)
        np.testing.assert_array_equal(a, loaded.act(obs, info))
        phases.add(loaded.view.phase)
        obs, _, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            break
    assert phases == {"rest", "press", "release"}  # the click program ran, and ran the same
    env.close()


def test_user_view_features_speeds_and_click_program() -> None:
    env = gym.make(ENV_ID, sensor="ideal", task=LEARNING_TASK, control_hz=10.0, camera_hz=10.0)  # 100 ms steps
    # Tracker-safe caps and the older slow click: the numbers below are worked out for them.
    view = UserView.for_env(env, LearnedUserConfig(max_speed=tuple(TRACKER_SAFE_SPEED.items()), click_speed=1.2,
                                                   proprioception=True, efference_copy=0, action_repeat=1,
                                                   offset_in_radii=True))
    assert view.observation_space(env.observation_space).shape == (env.observation_space.shape[0] + 8,)
    names = env.unwrapped.model.state_names
    speeds = affordances(env).max_speed
    for name, speed in TRACKER_SAFE_SPEED.items():
        if name != "thumb_abd":  # the click program drives the thumb
            assert view.action_scale[names.index(name)] == pytest.approx(min(speed, speeds[names.index(name)])
                                                                         / speeds[names.index(name)])
    again = UserView.from_dict(json.loads(json.dumps(view.to_dict())))  # plain JSON: stored in the zip
    np.testing.assert_array_equal(again.action_scale, view.action_scale)

    obs, info = env.reset(seed=0)
    features = view.observation(obs)
    rel = obs[5:8] - obs[0:3]
    np.testing.assert_allclose(features[-8:-5], rel, rtol=1e-6)
    assert features[-5] == pytest.approx(min(np.linalg.norm(rel) / obs[8], 10.0), rel=1e-5)
    np.testing.assert_allclose(features[-4:-1], np.clip(rel / obs[8], -10, 10), rtol=1e-5)
    assert features[-1] == 0.0

    thumb = names.index("thumb_abd")
    trigger = np.zeros(8, dtype=np.float32)
    trigger[thumb] = 1.0
    pressed_at, selections = None, 0
    for k in range(20):
        a = view.action(trigger, obs)  # keep asking: one click at a time, then another
        assert np.all(np.abs(a) <= 1.0)
        obs, _, _, _, info = env.step(a)
        selections += "trial" in info
        if pressed_at is None and info["buttons"][0]:
            pressed_at = k
    assert pressed_at == 3  # 0 -> 0.48 rad at 1.2 rad/s: the fourth step crosses the 0.45 press threshold
    assert selections == 2  # two whole clicks (press 5 steps, release 5, then the next) in 20 steps
    env.close()


def test_default_view_hides_the_joints_and_remembers_its_commands() -> None:
    """The default user reads no exact joint state (the hand_* entries), only the display and
    its own last decisions (efference copy), newest last, of the channels that move."""
    env = gym.make(ENV_ID, sensor="ideal", task=LEARNING_TASK)
    config = LearnedUserConfig()
    view = UserView.for_env(env, config)
    names = [n for n, _ in affordances(env).layout]
    n_hand = sum(n.startswith("hand_") for n in names)
    assert view.moving == [names.index(n) - names.index("hand_palm_x") for n in
                           ("hand_palm_x", "hand_palm_z", "hand_index_mcp")]  # thumb: the click; the rest held
    size = len(names) - n_hand + 4 + 3 * config.offset_in_radii + 1 + config.efference_copy * 3
    assert view.observation_space(env.observation_space).shape == (size,)
    obs, _ = env.reset(seed=0)
    moved = obs.copy()
    moved[[names.index(n) for n in names if n.startswith("hand_")]] += 0.3
    np.testing.assert_array_equal(view.observation(obs), view.observation(moved))  # joints unseen
    first, second = np.linspace(-1, 1, 8), np.linspace(1, -1, 8)
    view.decide(first)
    view.decide(second * 3)  # clipped to [-1, 1]
    memory = view.observation(obs)[-config.efference_copy * 3:].reshape(config.efference_copy, 3)
    np.testing.assert_array_equal(memory[:-2], 0.0)
    np.testing.assert_allclose(memory[-2], first[view.moving], rtol=1e-6)
    np.testing.assert_allclose(memory[-1], np.clip(second * 3, -1, 1)[view.moving], rtol=1e-6)
    with pytest.raises(ValueError, match="action_repeat"):
        LearnedUserConfig(action_repeat=0)
    env.close()


def test_held_decisions_act_the_same_in_training_and_in_a_rollout() -> None:
    """A decision is held for action_repeat env steps: the training wrapper (one policy step,
    three env steps) and LearnedUser (called every env step) give the same trajectory and the
    same trials, and the wrapper passes on every trial of its steps."""
    torch.set_num_threads(1)
    model, _ = tiny_model(steps=128, normalize=False, user=LearnedUserConfig(click_trigger=-0.99))
    user = LearnedUser(model)
    assert user.view.repeat == 3
    wrapped = make_env(ENV_ID, seed=0, user=LearnedUserConfig(click_trigger=-0.99))()
    raw = make_env(ENV_ID, seed=0)()
    obs_w, _ = wrapped.reset(seed=7)
    obs, info = raw.reset(seed=7)
    user.reset(obs, info)
    trials_w, trials = [], []
    for step in range(300):
        if step % 3 == 0:
            np.testing.assert_array_equal(obs_w, user.view.observation(obs))  # the policy's input, both ways
            action_w, _ = model.predict(obs_w, deterministic=True)
            obs_w, _, _, _, info_w = wrapped.step(action_w)
            trials_w += info_w.get("trials", [])
        obs, _, done, _, info = raw.step(user.act(obs, info))
        trials += info.get("trials", [])
        if done:
            break
    assert len(trials) == len(trials_w) > 3
    for a, b in zip(trials, trials_w, strict=True):
        np.testing.assert_array_equal(a["selection"], b["selection"])
    wrapped.close()
    raw.close()


def test_cpu_budget_stops_training_once_spent() -> None:
    torch.set_num_threads(1)
    model, _ = tiny_model(steps=64, normalize=False)
    spent = CpuBudget(0.0, cpu_seconds())
    model.learn(512, callback=spent, reset_num_timesteps=True)
    assert spent.stopped and model.num_timesteps < 64  # stopped at its first step
    ample = CpuBudget(1e6, cpu_seconds())
    model.learn(128, callback=ample)
    assert not ample.stopped and model.num_timesteps >= 128


def test_load_rejects_an_env_with_other_spaces(tmp_path) -> None:
    model, _ = tiny_model(steps=128, normalize=False)
    LearnedUser(model).save(tmp_path / "model.zip")
    free = gym.make("DigitEyes/Free-v0", sensor="ideal")  # no task observations: 13 entries, not 18
    with pytest.raises(ValueError, match="trained on observations"):
        LearnedUser.load(tmp_path / "model.zip", env=free)
    with pytest.raises(FileNotFoundError, match=r"train_user\.py"):
        LearnedUser.load(tmp_path / "nothing.zip")


def test_vecnormalize_path_follows_sb3_checkpoint_names(tmp_path) -> None:
    assert vecnormalize_path(tmp_path / "model.zip") == tmp_path / "vecnormalize.pkl"
    assert vecnormalize_path(tmp_path / "rl_model_4096_steps.zip") == tmp_path / "rl_model_vecnormalize_4096_steps.pkl"
    assert vecnormalize_path(tmp_path / "best_model.zip") == tmp_path / "best_model_vecnormalize.pkl"


def test_trial_stats_and_success_rate_count_trial_records() -> None:
    env = TrialStats(gym.make(ENV_ID, sensor="ideal", task=LEARNING_TASK))
    user = RandomUser(env, 0)
    result = rollout(env, user, seeds=[0])
    _, _, _, _, info = env.step(env.action_space.sample())  # after the end: counts stay
    assert info["episode_trials"] == result.n_trials > 0
    assert info["episode_hits"] == result.n_hits
    assert success_rate([{"hit": True}, {"hit": False}, {"hit": True}, {"hit": False}]) == 0.5
    assert np.isnan(success_rate([]))

    callback = TrialEvalCallback(make_vec_env(ENV_ID, 1, sensor="ideal"))
    for info in ({"trial": {"hit": True}}, {}, {"trial": {"hit": False}}, {"trial": {"hit": True}}):
        callback._log_success_callback({"info": info, "done": False}, {})
    assert callback._is_success_buffer == [True, False, True]
    env.close()


def test_make_env_is_monitored_and_seeded() -> None:
    a, b = make_env(ENV_ID, seed=5)(), make_env(ENV_ID, seed=5)()
    np.testing.assert_array_equal(a.reset(seed=5)[0], b.reset(seed=5)[0])
    assert a.get_wrapper_attr("get_episode_rewards") is not None  # Monitor is in the stack
    a.close()
    b.close()


def test_continuing_env_ends_its_episodes_as_truncations() -> None:
    """The same episode as the plain env's, step for step, but its end is a truncation."""
    task = dataclasses.replace(LEARNING_TASK, trials_per_episode=2, max_trial_time=0.5)
    plain, cont = (make_env(ENV_ID, seed=4, task=task, continuing=c)() for c in (False, True))
    assert isinstance(cont, Continuing)
    for env in (plain, cont):
        env.reset(seed=4)
    ends = []
    for _ in range(200):
        action = np.zeros(8, dtype=np.float32)
        (o1, r1, te1, tr1, _), (o2, r2, te2, tr2, _) = plain.step(action), cont.step(action)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2 and not te2 and tr2 == (te1 or tr1)
        if te1 or tr1:
            ends.append((te1, tr2))
            break
    assert ends == [(True, True)]  # two timeouts of 0.5 s end the plain episode by termination


def test_reward_warmup_trains_on_the_cheap_misses_first_then_the_task() -> None:
    torch.set_num_threads(1)
    venv = make_vec_env(ENV_ID, 2, seed=3, sensor="ideal")
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=32, n_epochs=1, seed=3, device="cpu",
                policy_kwargs=dict(net_arch=[8]))

    def configs() -> list:
        return [env.unwrapped.task.config for env in venv.envs]

    seen = []
    model.learn(64, callback=[RewardWarmup(64, LEARNING_TASK),
                              CallbackOf(lambda: seen.append(configs()[0].miss_weight))])
    assert seen[0] == WARMUP_TASK.miss_weight == 1.0 and WARMUP_TASK.timeout_weight is None
    assert configs() == [LEARNING_TASK] * 2 and seen[-1] == LEARNING_TASK.miss_weight == 3.0
    model.learn(32, callback=RewardWarmup(10**6, LEARNING_TASK), reset_num_timesteps=False)
    assert configs() == [WARMUP_TASK] * 2  # set at the start of a run too (a resumed one)
    venv.close()


class CallbackOf(BaseCallback):
    """Calls `fn` at every step (a probe for the tests)."""

    def __init__(self, fn) -> None:
        super().__init__()
        self.fn = fn

    def _on_step(self) -> bool:
        self.fn()
        return True


@pytest.mark.slow
def test_short_ppo_run_gets_better() -> None:
    """~25 s: PPO through the default human view (delayed display, efference copy, held
    decisions) and body (`HumanBody`: force noise, tremor, visual delay), with the ideal
    sensor: after a short training its episodes score clearly more than before it."""
    torch.set_num_threads(1)
    venv = VecNormalize(make_vec_env(ENV_ID, 8, seed=11, sensor="ideal", user=LearnedUserConfig(),
                                     body=HumanBody()), gamma=0.99)
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, n_epochs=10, gamma=0.99, learning_rate=3e-4,
                seed=11, device="cpu", policy_kwargs=dict(net_arch=[64, 64], log_std_init=-1.5))
    attach_view(model, venv.get_attr("view", [0])[0])
    env = human_env(ENV_ID, HumanBody(), sensor="ideal", task=LEARNING_TASK)

    def score() -> float:
        user = LearnedUser(model, model.get_vec_normalize_env())
        return float(np.mean(rollout(env, user, seeds=range(1000, 1004)).episode_rewards))

    before = score()
    model.learn(STEPS)
    after = score()
    print(f"before {before:.2f}, after {after:.2f}")
    assert after > before + MARGIN, (before, after)
    env.close()


STEPS = 12_000
"""PPO decisions of the learning test (8 envs, 3 env steps each)."""
MARGIN = 2.0
"""Episode reward margin over the untrained policy (`LEARNING_TASK`'s 6 trials: a miss costs 3,
a timeout 6, a hit earns 1, progress towards the targets 10 per display metre and closing on
them 0.5 per e-fold; measured: -37.9 before, -34.4 after)."""
