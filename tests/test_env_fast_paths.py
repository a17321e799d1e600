"""The ideal-sensor env's fast paths (RESULTS.md, "Benchmarks": env steps/s) give what the plain
formulas they replace give, exactly, and a seeded trajectory stays what it was before them."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest

import digiteyes_env  # noqa: F401 (registers the envs)
from agents.motor import HumanBody
from digiteyes_env.envs import _copied
from digiteyes_env.hand_sim import HandSimulation
from digiteyes_env.motion import table_clearance
from tracker import HandModel, HandShape


def _models() -> list[HandModel]:
    rng = np.random.default_rng(5)
    return [HandModel.mouse(), HandModel.full(), HandModel.mouse(HandShape.sample(rng))]


@pytest.mark.parametrize("distal_only", [False, True])
def test_table_clearance_is_the_lowest_link_surface_of_the_link_segments(distal_only: bool) -> None:
    rng = np.random.default_rng(0)
    for model in _models():
        for _ in range(200):
            q = model.sample_state(rng, margin=0.0)
            ends = model.link_segments(model.forward(q))[:, 1 if distal_only else 0:]
            surface = ends[:, :, 1] - model.link_radius[:, None]
            links = rng.random(model.n_links) < 0.5
            links[0] = True
            assert table_clearance(model, q, distal_only=distal_only) == surface.min()
            assert table_clearance(model, q, links, distal_only=distal_only) == surface[links].min()
            assert table_clearance(model, q, np.flatnonzero(links), distal_only) == surface[links].min()


def test_report_copy_equals_a_deep_copy_and_shares_nothing_mutable() -> None:
    class Mark:  # not a known container: deep-copied
        def __init__(self) -> None:
            self.items = [1]

        def __eq__(self, other: object) -> bool:
            return isinstance(other, Mark) and other.items == self.items

    report = {"residual_rms": 0.5, "links_found": [3, 4], "finger_confidence": {"index": 0.9},
              "nested": {"deep": [[1.0, 2.0], ({"x": [5]}, np.arange(3.0))]}, "flag": np.bool_(True),
              "name": "index", "none": None, "mark": Mark()}
    copied = _copied(report)
    expected = copy.deepcopy(report)
    np.testing.assert_equal(copied, expected)
    copied["links_found"].append(9)
    copied["finger_confidence"]["index"] = 0.0
    copied["nested"]["deep"][0][0] = -1.0
    copied["nested"]["deep"][1][0]["x"].append(6)
    copied["nested"]["deep"][1][1][0] = 7.0
    copied["mark"].items.append(2)
    np.testing.assert_equal(report, expected)


def test_hand_step_treats_nan_as_zero_and_clamps_infinite_commands() -> None:
    model = HandModel.mouse()
    wild, clean = HandSimulation(model), HandSimulation(model)
    wild.reset(), clean.reset()
    rng = np.random.default_rng(1)
    for _ in range(50):
        action = rng.uniform(-2, 2, model.n_states)
        action[rng.random(model.n_states) < 0.3] = np.nan
        action[rng.random(model.n_states) < 0.2] = np.inf
        action[rng.random(model.n_states) < 0.2] = -np.inf
        tame = np.clip(np.where(np.isnan(action), 0.0, action), -1.0, 1.0)
        assert np.array_equal(wild.step(action, 1 / 60, rng), clean.step(tame, 1 / 60, rng))


def test_forward_accepts_finite_states_too_large_to_sum() -> None:
    model = HandModel.mouse()
    q = model.start_state()
    q[0] = q[1] = 1e308  # their sum overflows: the check falls back to the entry-wise test, which accepts it
    assert np.array_equal(model.check_state(q), q) and model.clip(q)[0] == model.upper[0]
    assert model.forward(q).world_from_palm[0, 3] == 1e308


# Seeded runs of 600 steps of uniform random actions, ideal sensor: the return, the number of
# trials and the last true hand state and cursor as the code before the fast paths gave them.
PINNED = {
    "pointing": (-23.617933634473957, 11, [0.05, 0.01914463450511297, 0.0648049876093865, -0.9036522200331092,
                                           0.270208445150638, 0.7893830005545169, -0.022101499140262604,
                                           0.25707863047719004], [0.2, 0.22171053747346003, 0.09572317252556485]),
    "sphere": (-1.20973173928491, 0, [0.05, 0.01914463450511297, 0.0648049876093865, -0.9036522200331092,
                                      0.270208445150638, 0.7893830005545169, -0.022101499140262604,
                                      0.25707863047719004], [0.2, 0.22171053747346003, 0.09572317252556485]),
    "pointing_human_body": (-18.532251206392026, 8, [0.05, 0.020054714674120483, -0.08789951452200177,
                                                     -0.8118918810548934, -0.004764612416733164, 0.9,
                                                     0.022437665231616773, 0.04366052332693651],
                            [0.2, 0.23307309043198488, 0.10027357337060241]),
}


@pytest.mark.parametrize("case", sorted(PINNED))
def test_seeded_ideal_sensor_trajectory_is_pinned(case: str) -> None:
    env_id = "DigitEyes/SphereManipulation-v0" if case == "sphere" else "DigitEyes/Pointing-v0"
    hand = HumanBody().hand_config() if case == "pointing_human_body" else None
    env = gym.make(env_id, sensor="ideal", hand=hand, disable_env_checker=True)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    total, trials = 0.0, 0
    for _ in range(600):
        _, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 8).astype(np.float32))
        total += reward
        trials += len(info.get("trials", []))
        assert not (terminated or truncated)
    env.close()
    pinned_return, pinned_trials, pinned_hand, pinned_cursor = PINNED[case]
    # To 1e-9, not bit for bit: another BLAS kernel may round the kinematics differently.
    assert total == pytest.approx(pinned_return, rel=1e-9)
    assert trials == pinned_trials
    np.testing.assert_allclose(info["hand_true"], pinned_hand, rtol=0, atol=1e-9)
    np.testing.assert_allclose(info["cursor"], pinned_cursor, rtol=0, atol=1e-9)
