"""Interface mappings: the paper's scaling, buttons with hysteresis, the 1€ filter, the hand
simulation's limits and table constraint."""

from __future__ import annotations

import numpy as np
import pytest

from digiteyes_env.hand_sim import HandSimConfig, HandSimulation
from digiteyes_env.interface import (
    MAPPING_PRESETS,
    ButtonConfig,
    Hysteresis,
    MappingConfig,
    OneEuroConfig,
    OneEuroFilter,
    ScalingConfig,
    ScalingMapping,
    make_mapping,
)
from digiteyes_env.motion import table_clearance
from tracker import HandModel


@pytest.fixture(scope="module")
def mouse() -> HandModel:
    return HandModel.mouse()


def test_scaling_decouples_palm_and_height(mouse: HandModel) -> None:
    mapping = ScalingMapping(mouse)
    q = mouse.start_state()
    base, _ = mapping(q, 0.0)
    moved = q.copy()
    moved[mouse.state_index("palm_x")] += 0.01
    cursor, _ = mapping(moved, 0.0)
    assert cursor[0] - base[0] == pytest.approx(0.04, abs=1e-12)  # gain 4
    assert cursor[1] == pytest.approx(base[1], abs=1e-12)  # palm motion leaves the height alone
    raised = q.copy()
    raised[mouse.state_index("index_mcp")] -= 0.2
    cursor, _ = mapping(raised, 0.0)
    dh = mapping.index_tip_height(raised) - mapping.index_tip_height(q)
    assert dh > 0.005
    assert cursor[1] - base[1] == pytest.approx(5.0 * dh, abs=1e-12)
    assert cursor[0] == pytest.approx(base[0], abs=1e-12) and cursor[2] == pytest.approx(base[2], abs=1e-12)


def test_gain_scales_the_cursor_and_workspace_clips(mouse: HandModel) -> None:
    q = mouse.start_state()
    q[mouse.state_index("palm_x")] = 0.02
    plain, _ = ScalingMapping(mouse)(q, 0.0)
    double, _ = ScalingMapping(mouse, ScalingConfig(gain=2.0))(q, 0.0)
    assert double[0] == pytest.approx(2 * plain[0])
    q[mouse.state_index("palm_x")] = 0.05
    clipped, _ = ScalingMapping(mouse, ScalingConfig(gain=2.0))(q, 0.0)
    assert clipped[0] == pytest.approx(0.2)  # workspace edge


def test_buttons_have_hysteresis() -> None:
    button = Hysteresis(ButtonConfig("thumb_abd", press=0.45, release=0.30))
    values = [0.0, 0.44, 0.46, 0.40, 0.31, 0.29, 0.44, 0.46]
    states = [button(v) for v in values]
    assert states == [False, False, True, True, True, False, False, True]
    little = Hysteresis(ButtonConfig("little_abd", press=-0.40, release=-0.28, direction=-1.0))
    assert [little(v) for v in (-0.1, -0.41, -0.3, -0.27)] == [False, True, True, False]


def test_start_state_presses_no_button(mouse: HandModel) -> None:
    _, buttons = ScalingMapping(mouse)(mouse.start_state(), 0.0)
    assert not buttons.any()


def test_one_euro_filter_smooths_at_rest_and_follows_motion() -> None:
    rng = np.random.default_rng(0)
    f = OneEuroFilter(OneEuroConfig(min_cutoff=1.0, beta=5.0))
    t = np.arange(300) * 0.01
    still = 0.002 * rng.standard_normal((300, 3))
    out = np.array([f(x, ti) for x, ti in zip(still, t, strict=True)])
    assert out[50:].std() < 0.3 * still[50:].std()  # jitter strongly reduced at rest
    f.reset()
    ramp = np.outer(t, [0.5, 0.0, 0.0])  # 0.5 display m/s
    out = np.array([f(x, ti) for x, ti in zip(ramp, t, strict=True)])
    lag = (ramp[-1, 0] - out[-1, 0]) / 0.5
    assert lag < 0.05  # s: the speed term keeps lag small in motion
    slow = OneEuroFilter(OneEuroConfig(min_cutoff=1.0, beta=0.0))
    out_slow = np.array([slow(x, ti) for x, ti in zip(ramp, t, strict=True)])
    assert (ramp[-1, 0] - out_slow[-1, 0]) / 0.5 > 2 * lag  # without beta it lags more


def test_one_euro_rejects_bad_config() -> None:
    with pytest.raises(ValueError, match="min_cutoff"):
        OneEuroFilter(OneEuroConfig(min_cutoff=0.0))


def test_mapping_presets_and_unknown(mouse: HandModel) -> None:
    for name in MAPPING_PRESETS:
        cursor, buttons = make_mapping(mouse, name)(mouse.start_state(), 0.0)
        assert cursor.shape == (3,) and buttons.shape == (2,)
    with pytest.raises(ValueError, match="unknown mapping"):
        make_mapping(mouse, "nope")
    with pytest.raises(ValueError, match="mouse"):
        make_mapping(HandModel.full())


def test_hand_simulation_speeds_limits_and_table(mouse: HandModel) -> None:
    sim = HandSimulation(mouse)
    rng = np.random.default_rng(0)
    q0 = sim.reset()
    q1 = sim.step(np.eye(8)[0] * 0.1, 0.1, rng)  # palm_x at a tenth of full speed for 100 ms
    assert q1[0] - q0[0] == pytest.approx(0.01 * sim.max_speed[0])
    for _ in range(100):
        q = sim.step(np.ones(8), 0.1, rng)
    assert np.all(q <= mouse.upper + 1e-12) and np.all(q >= mouse.lower - 1e-12)
    assert table_clearance(mouse, q) >= -1e-6  # flexed fingers stop at the table
    for _ in range(100):
        q = sim.step(-np.ones(8), 0.1, rng)
    assert table_clearance(mouse, q) >= -1e-6


def test_motor_noise_is_signal_dependent(mouse: HandModel) -> None:
    sim = HandSimulation(mouse, HandSimConfig(motor_noise=0.2))
    rng = np.random.default_rng(1)
    sim.reset()
    still = [sim.step(np.zeros(8), 0.1, rng)[0] for _ in range(10)]
    assert np.ptp(still) == 0.0  # no command, no noise
    sim.reset()
    steps = []
    for _ in range(30):
        before = sim.q[0]
        steps.append(sim.step(np.eye(8)[0] * 0.01, 0.1, rng)[0] - before)  # 2 cm/s
    steps = np.array(steps[:10])  # before the limit
    assert 0.1 < steps.std() / steps.mean() < 0.3  # ≈ motor_noise


def test_hold_rule_lost_holds_cursor_and_buttons_unverified_finger_holds_its_button() -> None:
    """While lost the cursor stays and no button changes; a button whose finger is unverified
    keeps its state; once verified again both follow the hand."""
    model = HandModel.mouse()
    hold = ScalingConfig(hold_when_lost=True)
    for config in (MappingConfig(scaling=hold), MappingConfig(scaling=hold, one_euro=OneEuroConfig())):
        mapping = make_mapping(model, config)
        mapping.reset()
        q = model.start_state()
        cursor0, buttons0 = mapping(q, 0.0)
        assert not buttons0.any()
        moved = q.copy()
        moved[model.state_index("palm_x")] += 0.03
        moved[model.state_index("thumb_abd")] = 0.8  # beyond the thumb button's press threshold
        moved[model.state_index("little_abd")] = -0.55  # beyond the little finger's
        for k in range(1, 4):
            cursor, buttons = mapping(moved, 0.1 * k, lost=True, unverified=("index", "thumb", "little"))
            np.testing.assert_array_equal(cursor, cursor0)
            np.testing.assert_array_equal(buttons, buttons0)
        cursor, buttons = mapping(moved, 0.4, unverified=("thumb",))  # found again; the thumb unsure
        assert cursor[0] > cursor0[0] + 0.01
        assert not buttons[0] and buttons[1]
        cursor, buttons = mapping(moved, 0.5)
        assert buttons[0] and buttons[1]
        _, buttons = mapping(q, 0.6, unverified=("thumb", "little"))  # released, but unverified: held
        assert buttons[0] and buttons[1]
    assert ScalingConfig().hold_when_lost  # the rule is on by default
    plain = make_mapping(model, MappingConfig(scaling=ScalingConfig(hold_when_lost=False)))  # off: the estimate passes
    plain.reset()
    cursor0, _ = plain(model.start_state(), 0.0)
    moved = model.start_state()
    moved[model.state_index("palm_x")] += 0.03
    assert plain(moved, 0.1, lost=True)[0][0] > cursor0[0] + 0.01
