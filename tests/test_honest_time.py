"""Honest time: the camera and control clocks are independent, a processing delay acts exactly,
episode limits are in seconds, and a press begun in one trial never selects in the next."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import digiteyes_env  # noqa: F401  (registers the envs)
from digiteyes_env.envs import affordances
from tasks import PointingConfig, PointingTask

THUMB = 7  # thumb_abd: the select button is pressed above 0.45 rad


def _make(**kwargs) -> gym.Env:
    return gym.make("DigitEyes/Pointing-v0", sensor="ideal", disable_env_checker=True, **kwargs)


def _thumb_speed(env: gym.Env, rad_per_s: float) -> np.ndarray:
    action = np.zeros(8, dtype=np.float32)
    action[THUMB] = rad_per_s / affordances(env).max_speed[THUMB]
    return action


def _first_selection_time(control_hz: float, delay: float) -> float:
    # The thumb opens at 0.42 rad/s from 0: it crosses 0.45 rad at 1.071 s, the 10 Hz camera
    # first sees it at 1.1 s, and the selection must land at exactly 1.1 s + delay.
    env = _make(control_hz=control_hz, camera_hz=10.0, processing_delay=delay)
    env.reset(seed=0)
    action = _thumb_speed(env, 0.42)
    for _ in range(int(3 * control_hz)):
        _, _, _, _, info = env.step(action)
        if "trial" in info:
            env.close()
            return info["trial"]["t_end"]
    raise AssertionError("no selection")


@pytest.mark.parametrize("delay", [0.0, 0.075, 0.225])
def test_processing_delay_is_exact_at_any_control_rate(delay: float) -> None:
    times = [_first_selection_time(hz, delay) for hz in (7.0, 60.0, 240.0)]
    for t in times:
        assert t == pytest.approx(1.1 + delay, abs=1e-3)  # to the millisecond


def test_reset_option_sets_the_episodes_delay_exactly_and_a_plain_reset_restores_it() -> None:
    env = _make(control_hz=60.0, camera_hz=10.0, processing_delay=0.075)
    action = _thumb_speed(env, 0.42)
    for options, delay in (({"processing_delay": 0.225}, 0.225), (None, 0.075), ({"processing_delay": 0.0}, 0.0)):
        _, info = env.reset(seed=0, options=options)
        assert info["processing_delay"] == delay
        while "trial" not in info:
            _, _, _, _, info = env.step(action)
        assert info["trial"]["t_end"] == pytest.approx(1.1 + delay, abs=1e-3)
    with pytest.raises(ValueError, match="processing_delay"):
        env.reset(options={"processing_delay": -0.1})
    env.close()


def test_reset_option_range_is_drawn_by_the_seeded_env_and_leaves_its_other_streams() -> None:
    env, plain = _make(), _make()
    drawn = []
    for seed in (0, 0, 1):
        obs, info = env.reset(seed=seed, options={"processing_delay": (0.0, 0.25)})
        np.testing.assert_array_equal(obs, plain.reset(seed=seed)[0])  # the episode is otherwise the same
        drawn.append(info["processing_delay"])
    assert drawn[0] == drawn[1] != drawn[2]
    assert all(0.0 <= d <= 0.25 for d in drawn)
    env.close()
    plain.close()


def test_defaults_60_hz_control_10_hz_camera_and_seconds_limit() -> None:
    env = _make(max_episode_time=0.5)
    env.reset(seed=0)
    fresh, truncated, steps = 0, False, 0
    while not truncated:
        _, _, _, truncated, info = env.step(np.zeros(8, dtype=np.float32))
        fresh += info["frame_fresh"]
        steps += 1
    assert env.unwrapped.dt == pytest.approx(1 / 60)
    assert steps == 30 and info["t"] == pytest.approx(0.5)  # 0.5 s at 60 Hz
    assert fresh == 5  # frames at 0.1 ... 0.5 s
    env.close()


def _ghost_run(press_at: float) -> list[dict]:
    """Trials of max 1 s, 225 ms lag; the thumb starts a click at press_at s (crossing the
    threshold 20 ms later), holds it 0.3 s, releases, and clicks again at 1.4 s."""
    config = PointingConfig(max_trial_time=1.0, trials_per_episode=4)
    env = _make(processing_delay=0.225, task=config)
    env.reset(seed=3)
    dt = env.unwrapped.dt
    trials = []
    press, release = _thumb_speed(env, 22.5), _thumb_speed(env, -22.5)  # 0.45 rad in 20 ms
    q = env.unwrapped.hand
    for i in range(int(2.0 / dt)):
        t = i * dt
        pressing = press_at <= t < press_at + 0.3 or 1.4 <= t < 1.6
        target = 0.6 if pressing else 0.0
        action = press if q.q[THUMB] < target else release
        if abs(q.q[THUMB] - target) < 1e-9:
            action = np.zeros(8, dtype=np.float32)
        _, _, _, _, info = env.step(action)
        trials += info.get("trials", [])
    env.close()
    return trials


def test_a_press_begun_in_one_trial_never_selects_in_the_next() -> None:
    # The press begins at 0.95 s, before trial 0 times out at 1.0 s; through 225 ms of lag it
    # reaches the interface at 1.225 s, in trial 1: it must not select there.
    trials = _ghost_run(press_at=0.95)
    assert trials[0]["timeout"] and trials[0]["t_end"] == pytest.approx(1.0)
    assert not trials[1]["timeout"]
    assert trials[1]["t_end"] == pytest.approx(1.5 + 0.225, abs=1e-3)  # the second click, seen at 1.5 s


def test_a_press_begun_in_the_trial_does_select() -> None:
    # Control: the same click begun at 1.02 s, after trial 1 started, selects at 1.1 + 0.225 s.
    trials = _ghost_run(press_at=1.02)
    assert trials[0]["timeout"]
    assert trials[1]["t_end"] == pytest.approx(1.1 + 0.225, abs=1e-3)


def test_task_ignores_a_press_with_an_onset_before_the_trial() -> None:
    task = PointingTask(PointingConfig(max_trial_time=1.0))
    task.reset(np.array([0.0, 0.15, 0.0]), np.random.default_rng(0))
    up, down = np.zeros(2, dtype=bool), np.array([True, False])
    cursor = task.target  # inside the target: a counted press would be a hit
    task.step(cursor, up, 0.5)
    assert task.step(cursor, up, 1.0).trial["timeout"]
    cursor = task.target
    assert task.step(cursor, down, 1.2, press_onset=0.9).trial is None  # begun in trial 0
    assert task.step(cursor, up, 1.3).trial is None
    record = task.step(cursor, down, 1.4, press_onset=1.35).trial
    assert record is not None and record["hit"]
