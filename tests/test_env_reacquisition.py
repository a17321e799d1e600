"""The env under random actions (the issue's "new user"): the tracker loses the hand and finds
it again by itself, several seeds (slow)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import digiteyes_env  # noqa: F401  (registers the envs)
from digiteyes_env import hard_cases

LOST_AT_MOST_30HZ = 0.10
"""At camera_hz=30 at most this fraction of steps may be lost (the issue's bar)."""
WITHIN_2MM_AT_LEAST_30HZ = 0.85
"""...and at least this fraction within 2 mm (index tip height and palm)."""
GOOD_WITHIN_STEPS = 5
"""At the default 10 Hz camera a lost stretch must end in an estimate within 2 mm (and not
lost) at most this many steps after its last lost step, before the episode ends (as bar (a)
allows 5 frames from the hand's return). A stretch that begins fewer steps than this before
the episode's end has no room to and is not judged (it is counted)."""

def lost_stretches(lost: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) step of every maximal run of lost steps."""
    edges = np.diff(np.concatenate([[0], lost.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1, strict=True))


def random_episode(seed: int, steps: int, truth: str = "hand_true", **env_kwargs) -> tuple[np.ndarray, np.ndarray]:
    """Lost flags and within-2-mm flags of each step of a uniformly random-action episode (at
    most `steps`: a pointing episode ends when its trials are done). The estimate is a state
    of the tracker's hand (`tracker_model`: calibrated at reset for ``hand_shape="population"``),
    the truth (`info[truth]`: the hand now, or ``"hand_captured"`` the hand the estimate is of)
    of the user's (`model`)."""
    env = gym.make("DigitEyes/Pointing-v0", **env_kwargs)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    user, tracked = env.unwrapped.model, env.unwrapped.tracker_model
    lost, good = [], []
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 8).astype(np.float32))
        assert np.isfinite(info["hand_est"]).all() and np.isfinite(info["tracker"]["confidence"])
        lost.append(info["lost"])
        errors = hard_cases.errors(tracked, user, info["hand_est"], info[truth])
        good.append(max(errors) <= hard_cases.GOOD_MM)
        if terminated or truncated:
            break
    env.close()
    return np.array(lost), np.array(good)


@pytest.mark.slow
def test_random_actions_at_30hz_lose_few_steps_and_are_found_at_the_end() -> None:
    lost_all, good_all = [], []
    for seed in range(2):
        # The conditions: 10 Hz control, no processing delay (the estimate is compared
        # with the hand at its own capture).
        lost, good = random_episode(seed, 250, camera_hz=30, control_hz=10.0, processing_delay=0.0)
        assert not lost[-20:].all(), f"seed {seed}: still lost at the end"
        lost_all.append(lost)
        good_all.append(good)
    lost, good = np.concatenate(lost_all), np.concatenate(good_all)
    print(f"30 Hz: lost {lost.mean():.3f}, within 2 mm {good.mean():.3f}")
    assert lost.mean() <= LOST_AT_MOST_30HZ
    assert good.mean() >= WITHIN_2MM_AT_LEAST_30HZ


@pytest.mark.slow
def test_random_actions_at_10hz_every_lost_stretch_ends_in_a_good_estimate() -> None:
    judged = at_end = 0
    # 12 lost stretches judged on these seeds since the settled refinement (seed 2 never lost; 19
    # of 19 on seeds 0-9); the count asserted below keeps the test from passing on no losses.
    for seed in (0, 1, 2, 3, 5):
        lost, good = random_episode(seed, 400, control_hz=10.0, processing_delay=0.0)  # the default 10 Hz camera
        for first, last in lost_stretches(lost):
            if first + GOOD_WITHIN_STEPS >= len(lost):
                at_end += 1
                continue
            window = slice(last + 1, last + 1 + GOOD_WITHIN_STEPS)  # empty where the episode ended lost
            assert (good[window] & ~lost[window]).any(), (
                f"seed {seed}: lost stretch {first}-{last} not followed by a good estimate within "
                f"{GOOD_WITHIN_STEPS} steps (episode of {len(lost)} steps)")
            judged += 1
    assert judged >= 10, judged
    print(f"10 Hz: {judged} lost stretches ended in a good estimate; {at_end} began in the episode's last steps")


@pytest.mark.slow
def test_random_actions_at_the_default_control_rate_and_30hz() -> None:
    # `gym.make(..., camera_hz=30)` as it comes: 60 Hz control, so on every other step the
    # estimate is a frame old and the hand has moved on (up to 33 mm a step at these speed
    # ceilings); the tracker is judged against the hand it saw (`info["hand_captured"]`).
    lost, good = (np.concatenate(x) for x in zip(*(random_episode(seed, 400, "hand_captured", camera_hz=30)
                                                  for seed in (0, 1)), strict=True))
    print(f"60 Hz control, 30 Hz camera: lost {lost.mean():.3f}, within 2 mm {good.mean():.3f}")
    assert lost.mean() <= LOST_AT_MOST_30HZ
    assert good.mean() >= WITHIN_2MM_AT_LEAST_30HZ
