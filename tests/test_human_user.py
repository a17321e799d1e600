"""The human motor model: the body's noise and tremor, the visual delay, and the pointing it
produces (Fitts' law emerging, the lag effect), on short fixed-seed runs."""

from __future__ import annotations

import numpy as np
import pytest

from agents.human import HumanUser, HumanUserConfig
from agents.motor import HumanBody, VisualDelay, human_env
from agents.rollout import rollout
from digiteyes_env.hand_sim import HandSimulation
from tasks.metrics import fitts_analysis
from tracker import HandModel


@pytest.mark.parametrize("control_hz", [60.0, 240.0])
def test_endpoint_spread_matches_the_body_at_any_control_rate(control_hz: float) -> None:
    # Minimum-jerk palm moves of 4 cm: the simulated hand's end points spread as the closed
    # form the user plans with says, and faster moves spread more (speed-accuracy trade-off).
    body = HumanBody(tremor_translation=0.0, tremor_angle=0.0)
    sim = HandSimulation(HandModel.mouse(), body.hand_config())
    rng = np.random.default_rng(0)
    dt, extent = 1.0 / control_hz, 0.04
    spreads = {}
    for duration in (0.15, 0.4):
        ends = []
        for _ in range(150):
            sim.reset(rng=rng)
            for k in range(round((duration + 0.4) / dt)):
                u = (k + 0.5) * dt / duration
                action = np.zeros(8)
                action[0] = (30 * u**2 * (1 - u) ** 2 * extent / duration if u < 1 else 0.0) / sim.max_speed[0]
                sim.step(action, dt, rng)
            ends.append(sim.q[0])
        spreads[duration] = np.std(ends) / extent
        assert np.mean(ends) == pytest.approx(extent, rel=0.05)
        assert spreads[duration] == pytest.approx(body.endpoint_spread(duration), rel=0.25)
    assert spreads[0.15] > 2.5 * spreads[0.4]


def test_tremor_is_in_the_physiological_band_with_its_amplitude() -> None:
    body = HumanBody(force_noise=0.0)
    sim = HandSimulation(HandModel.mouse(), body.hand_config())
    sim.reset(rng=np.random.default_rng(3))
    dt = 1 / 240
    x = np.array([sim.step(np.zeros(8), dt, np.random.default_rng(0))[0] for _ in range(2400)])
    x -= x.mean()
    assert np.sqrt(np.mean(x**2)) == pytest.approx(body.tremor_translation, rel=0.35)
    spectrum = np.abs(np.fft.rfft(x)) ** 2
    freqs = np.fft.rfftfreq(len(x), dt)
    in_band = spectrum[(freqs >= 8) & (freqs <= 12)].sum()
    assert in_band > 0.9 * spectrum.sum()


def test_visual_delay_delays_the_display_not_the_hand() -> None:
    env = human_env("DigitEyes/Pointing-v0", sensor="ideal", camera_hz=60.0)
    inner = env.env  # the env without the eyes
    assert isinstance(env, VisualDelay)
    env.reset(seed=0)
    seen, truth = [], []
    action = np.zeros(8, dtype=np.float32)
    action[0] = 0.02  # the palm moves: the cursor moves
    for _ in range(30):
        obs, *_ = env.step(action)
        seen.append(obs.copy())
        truth.append(inner.unwrapped._observation().copy())
    lag = round(0.1 * 60)
    np.testing.assert_allclose(seen[20][:3], truth[20 - lag][:3], atol=1e-6)  # cursor: 100 ms old
    np.testing.assert_allclose(seen[20][-8:], truth[20][-8:], atol=1e-6)  # own hand: now
    env.close()


def test_human_user_needs_its_eyes() -> None:
    import gymnasium as gym

    env = gym.make("DigitEyes/Pointing-v0", sensor="ideal", disable_env_checker=True)
    with pytest.raises(ValueError, match="human_env"):
        HumanUser(env)
    env.close()


def _study(delay: float, episodes: int = 8) -> tuple:
    env = human_env("DigitEyes/Pointing-v0", sensor="ideal", processing_delay=delay)
    user = HumanUser(env, HumanUserConfig(), seed=0)
    result = rollout(env, user, seeds=range(episodes))
    env.close()
    return result, fitts_analysis(result.trials), user


@pytest.mark.slow
def test_fitts_law_emerges_and_lag_slows_people_down() -> None:
    # Default clocks (60 Hz control, the paper's 10 Hz camera), ideal sensor, plain mapping,
    # 144 trials per lag. Nothing in the model is a Fitts formula.
    base, fitts, _ = _study(0.0)
    mt = np.mean([t["movement_time"] for t in base.trials])
    assert fitts.fit_effective.r2 >= 0.85
    assert 0.4 <= mt <= 1.5
    assert 2.0 <= fitts.throughput <= 5.0
    assert 0.01 <= fitts.error_rate <= 0.10
    assert np.mean([t["timeout"] for t in base.trials]) <= 0.01
    # MacKenzie & Ware (1993): 225 ms of lag raised MT by 64%, more for harder targets.
    lagged, fitts_lag, user = _study(0.225)
    mt_lag = np.mean([t["movement_time"] for t in lagged.trials])
    assert 1.3 <= mt_lag / mt <= 2.0
    assert fitts_lag.fit_effective.b >= 1.25 * fitts.fit_effective.b  # the bar
    assert user.adapted_delay == pytest.approx(0.225, abs=0.05)  # it learnt the lag, not told


def test_human_user_moves_the_sphere_without_reading_info() -> None:
    """The paper's sphere task with the same body, eyes and planner (ideal sensor): every
    episode grabs the sphere, carries it and releases it in the goal, within 4 s, and the
    user is given the (delayed) observation only."""
    env = human_env("DigitEyes/SphereManipulation-v0", sensor="ideal")
    user = HumanUser(env, seed=0)
    for seed in range(6):
        obs, _ = env.reset(seed=seed)
        user.reset(obs)
        t, success = 0.0, False
        while t < 4.0:
            obs, _, terminated, truncated, info = env.step(user.act(obs))
            t = info["t"]
            if terminated or truncated:
                success = terminated and info.get("trial", {}).get("success", False)
                break
        assert success, f"seed {seed}: no success within {t:.1f} s"
        assert 1 <= user.clicks <= 3
    env.close()
