"""3D pointing task: target placement, selection logic, timeouts, reward terms, determinism."""

from __future__ import annotations

import dataclasses
from collections import Counter

import numpy as np
import pytest

from tasks import DEFAULT_WORKSPACE, TRIAL_FIELDS, PointingConfig, PointingTask

DT = 0.05
UP = np.array([False, False])
SELECT = np.array([True, False])


def started(config: PointingConfig | None = None, seed: int = 0, cursor=(0.0, 0.15, 0.0)) -> PointingTask:
    task = PointingTask(config)
    task.reset(np.array(cursor), np.random.default_rng(seed))
    return task


def run_reaching_user(task: PointingTask, rng: np.random.Generator, steps_per_reach: int = 6, scatter: float = 0.0):
    """Move straight to each target in a few steps, press select, release; returns all TaskSteps."""
    cursor = task.trials[-1]["selection"] if task.trials else np.array([0.0, 0.15, 0.0])
    t, out = 0.0, []
    while not task.done:
        start, goal = cursor.copy(), task.target + scatter * rng.standard_normal(3)
        for k in range(1, steps_per_reach + 1):
            t += DT
            cursor = start + (goal - start) * k / steps_per_reach
            out.append(task.step(cursor, UP, t))
        t += DT
        out.append(task.step(cursor, SELECT, t))
    return out


# ---------------------------------------------------------------------------------- targets
def test_targets_always_inside_workspace_and_at_nominal_distance():
    cfg = PointingConfig(trials_per_episode=600)
    task = started(cfg, seed=3)
    rng = np.random.default_rng(4)
    t = 0.0
    while not task.done:  # the cursor jumps anywhere in the workspace and selects there
        t += DT
        task.step(DEFAULT_WORKSPACE.sample(rng), UP, t)
        t += DT
        task.step(DEFAULT_WORKSPACE.sample(rng), SELECT, t)
    recs = task.trials
    assert len(recs) == 600
    targets = np.array([r["target"] for r in recs])
    radii = np.array([r["radius"] for r in recs])
    inside = [DEFAULT_WORKSPACE.contains(c, margin=r) for c, r in zip(targets, radii, strict=True)]
    assert all(inside)
    exact = [r for r in recs if not r["target_clipped"]]
    assert len(exact) >= 0.97 * len(recs)  # only cursors in the workspace's very corners force the fallback
    err = [abs(np.linalg.norm(r["target"] - r["start"]) - r["distance"]) for r in exact]
    assert max(err) < 1e-12
    # directions cover 3D: every axis sign occurs, both up and down
    dirs = np.array([(r["target"] - r["start"]) / r["distance"] for r in exact])
    assert np.all(dirs.min(axis=0) < -0.9) and np.all(dirs.max(axis=0) > 0.9)


def test_start_in_inner_box_never_needs_fallback():
    cfg = PointingConfig(trials_per_episode=1)
    rng = np.random.default_rng(7)
    for seed in range(200):
        cursor = DEFAULT_WORKSPACE.sample(rng, margin=0.05)
        for distance in cfg.distances:
            for radius in cfg.radii:
                task = started(dataclasses.replace(cfg, distances=(distance,), radii=(radius,)), seed, cursor)
                target = task.target
                assert DEFAULT_WORKSPACE.contains(target, margin=radius)
                assert np.linalg.norm(target - cursor) == pytest.approx(distance, abs=1e-12)


def test_fallback_clamps_target_into_workspace_when_no_direction_fits():
    task = started(PointingConfig(trials_per_episode=2), cursor=(1.0, 1.0, 1.0))  # far outside the box
    radius = task.observation()[3]
    assert DEFAULT_WORKSPACE.contains(task.target, margin=radius)
    step = task.step(np.array([1.0, 1.0, 1.0]), SELECT, DT)
    assert step.trial["target_clipped"] is True
    assert step.trial["target_distance"] != pytest.approx(step.trial["distance"])


def test_balanced_condition_order_uses_every_condition_equally():
    cfg = PointingConfig(trials_per_episode=27)
    task = started(cfg, seed=11)
    run_reaching_user(task, np.random.default_rng(0))
    counts = Counter(r["condition"] for r in task.trials)
    assert set(counts) == set(cfg.conditions) and set(counts.values()) == {3}


# ---------------------------------------------------------------------------------- selection
def test_selection_is_rising_edge_of_button_0_only():
    task = started(PointingConfig(trials_per_episode=10), cursor=(0.0, 0.15, 0.0))
    c = np.array([0.0, 0.15, 0.0])
    assert task.step(c, np.array([False, True]), 0.1).trial is None  # little finger: nothing
    assert task.step(c, SELECT, 0.2).trial is not None  # press: selection
    assert task.step(c, SELECT, 0.3).trial is None  # held: no second selection
    assert task.step(c, SELECT, 0.4).trial is None
    assert task.step(c, UP, 0.5).trial is None  # release: nothing
    assert task.step(c, np.array([True, True]), 0.6).trial is not None  # press again
    assert len(task.trials) == 2


def test_button_held_at_reset_does_not_select():
    task = PointingTask()
    c = np.array([0.0, 0.15, 0.0])
    task.reset(c, np.random.default_rng(0), buttons=SELECT)
    assert task.step(c, SELECT, 0.1).trial is None
    assert task.step(c, UP, 0.2).trial is None
    assert task.step(c, SELECT, 0.3).trial is not None


def test_hit_inside_sphere_miss_outside():
    cfg = PointingConfig(trials_per_episode=10, distances=(0.1,), radii=(0.02,))
    task = started(cfg)
    t = 0.0
    for factor, expect_hit in ((0.0, True), (0.99, True), (1.01, False), (3.0, False)):
        target, radius = task.target, task.observation()[3]
        offset = np.array([1.0, -2.0, 2.0]) / 3.0 * factor * radius
        t += DT
        task.step(target + offset, UP, t)
        t += DT
        step = task.step(target + offset, SELECT, t)
        rec = step.trial
        assert rec["hit"] is expect_hit and rec["timeout"] is False
        assert step.reward_terms["hit"] == (cfg.hit_weight if expect_hit else 0.0)
        assert step.reward_terms["miss"] == (0.0 if expect_hit else -cfg.miss_weight)
        np.testing.assert_array_equal(rec["selection"], target + offset)
        # the next trial starts from the cursor where this one ended
        np.testing.assert_allclose(np.linalg.norm(task.target - (target + offset)), 0.1, atol=1e-12)


def test_trial_record_fields_and_times():
    task = started(PointingConfig(trials_per_episode=3), seed=5)
    start = np.array([0.0, 0.15, 0.0])
    target = task.target
    task.step(start, UP, 0.4)
    step = task.step(target, SELECT, 0.9)
    rec = step.trial
    assert tuple(rec) == TRIAL_FIELDS
    assert rec["index"] == 0 and rec["hit"] and rec["condition"] == (rec["distance"], rec["radius"])
    np.testing.assert_array_equal(rec["start"], start)
    np.testing.assert_array_equal(rec["target"], target)
    assert rec["t_start"] == 0.0 and rec["t_end"] == 0.9 and rec["movement_time"] == pytest.approx(0.9)
    assert task.trials[1:] == [] and task.trial_index == 1


@pytest.mark.parametrize("timeout_weight", [None, 5.0])
def test_timeout_ends_trial_as_miss_and_next_starts_from_cursor(timeout_weight):
    cfg = PointingConfig(trials_per_episode=3, max_trial_time=1.0, timeout_weight=timeout_weight)
    task = started(cfg)
    c = np.array([0.05, 0.1, 0.05])
    records = []
    for i in range(1, 21):  # 20 steps of 0.1 s without a press
        step = task.step(c, UP, 0.1 * i)
        if step.trial is not None:
            records.append((i, step))
    assert [i for i, _ in records] == [10, 20]
    for _, step in records:
        assert step.trial["timeout"] is True and step.trial["hit"] is False
        assert step.trial["movement_time"] == pytest.approx(1.0)
        assert step.reward_terms["miss"] == -(cfg.miss_weight if timeout_weight is None else timeout_weight)
    np.testing.assert_array_equal(task.trials[1]["start"], c)
    assert task.observation()[4] == pytest.approx(0.0)  # time in the new trial


def test_selection_at_time_limit_wins_over_timeout():
    task = started(PointingConfig(trials_per_episode=2, max_trial_time=1.0))
    step = task.step(task.target, SELECT, 1.0)
    assert step.trial["hit"] is True and step.trial["timeout"] is False


def test_episode_done_after_last_trial_then_zero_terms():
    task = started(PointingConfig(trials_per_episode=4))
    steps = run_reaching_user(task, np.random.default_rng(1))
    assert [s.done for s in steps].index(True) == len(steps) - 1
    assert len(task.trials) == 4 and all(r["hit"] for r in task.trials)
    after = task.step(np.zeros(3), SELECT, 100.0)
    assert after.done and after.trial is None and after.reward == 0.0
    assert task.view()["targets"] == []


# ---------------------------------------------------------------------------------- rewards
def test_progress_across_trials_is_one_potential_over_the_episode():
    """Shaping across trials: the episode's progress and closing sum to the change of the
    potential from the first start to the last selection, and a trial's first step pays for
    the jump to the new target; hit, miss and time terms are untouched."""
    base = PointingConfig(trials_per_episode=9, closing_weight=0.5)
    across = dataclasses.replace(base, progress_across_trials=True)
    runs = {}
    for cfg in (base, across):
        task = started(cfg, seed=21)
        runs[cfg.progress_across_trials] = (task, run_reaching_user(task, np.random.default_rng(2), steps_per_reach=5,
                                                                    scatter=0.02))
    (task_b, steps_b), (task_a, steps_a) = runs[False], runs[True]
    assert len(steps_a) == len(steps_b) and [r["hit"] for r in task_a.trials] == [r["hit"] for r in task_b.trials]
    for name in ("hit", "miss", "time"):
        assert [s.reward_terms[name] for s in steps_a] == [s.reward_terms[name] for s in steps_b]
    first, last = task_a.trials[0], task_a.trials[-1]
    d0, d1 = first["target_distance"], np.linalg.norm(last["selection"] - last["target"])
    f0, f1 = across.closing_floor * first["radius"], across.closing_floor * last["radius"]
    progress = sum(s.reward_terms["progress"] for s in steps_a)
    closing = sum(s.reward_terms["closing"] for s in steps_a)
    assert progress == pytest.approx(across.progress_weight * (d0 - d1), abs=1e-9)
    assert closing == pytest.approx(across.closing_weight * (np.log(max(d0, f0) / f0) - np.log(max(d1, f1) / f1)),
                                    abs=1e-9)
    # the jump: the first step of trial 1 loses about the new target's distance
    start1 = next(i for i, s in enumerate(steps_a) if s.trial is not None) + 1
    assert steps_a[start1].reward_terms["progress"] < steps_b[start1].reward_terms["progress"] - 0.3


def test_reward_terms_sum_and_progress_sums_to_distance_reduction():
    cfg = PointingConfig(trials_per_episode=12, progress_weight=7.0, time_weight=0.02, closing_weight=0.5)
    task = started(cfg, seed=21)
    steps = run_reaching_user(task, np.random.default_rng(2), steps_per_reach=5, scatter=0.02)
    keys = {"progress", "closing", "hit", "miss", "time"}
    assert all(set(s.reward_terms) == keys for s in steps)
    for s in steps:
        assert s.reward == pytest.approx(sum(s.reward_terms.values()), abs=1e-15)
    # per trial, progress sums to weight * (start distance - distance at selection)
    ends = [i for i, s in enumerate(steps) if s.trial is not None]
    begin = 0
    for end in ends:
        rec = steps[end].trial
        progress = sum(s.reward_terms["progress"] for s in steps[begin : end + 1])
        reduction = rec["target_distance"] - np.linalg.norm(rec["selection"] - rec["target"])
        assert progress == pytest.approx(cfg.progress_weight * reduction, abs=1e-12)
        # closing sums to weight * ln(start / final distance), both floored at half the radius
        closing = sum(s.reward_terms["closing"] for s in steps[begin : end + 1])
        floor = cfg.closing_floor * rec["radius"]
        final = np.linalg.norm(rec["selection"] - rec["target"])
        expected_closing = cfg.closing_weight * np.log(max(rec["target_distance"], floor) / max(final, floor))
        assert closing == pytest.approx(expected_closing, abs=1e-9)
        begin = end + 1
    hits = sum(r["hit"] for r in task.trials)
    assert 0 < hits < len(task.trials)  # the scatter gives both hits and misses
    total = sum(s.reward for s in steps)
    expected = (
        sum(s.reward_terms["progress"] + s.reward_terms["closing"] for s in steps)
        + cfg.hit_weight * hits
        - cfg.miss_weight * (len(task.trials) - hits)
        - cfg.time_weight * DT * len(steps)  # per second: every step is DT long
    )
    assert total == pytest.approx(expected, abs=1e-12)


# ---------------------------------------------------------------------------------- determinism, observation
def _target_sequence(seed: int) -> list[np.ndarray]:
    task = started(PointingConfig(trials_per_episode=9), seed=seed)
    run_reaching_user(task, np.random.default_rng(99), scatter=0.01)
    return [r["target"] for r in task.trials] + [np.array(r["condition"]) for r in task.trials]


def test_seeded_determinism_of_target_sequence():
    a, b, c = _target_sequence(5), _target_sequence(5), _target_sequence(6)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def test_observation_and_view():
    task = started(PointingConfig(trials_per_episode=2))
    obs = task.observation()
    assert obs.shape == (len(task.observation_names),) == (5,)
    np.testing.assert_array_equal(obs[:3], task.target)
    task.step(np.zeros(3) + np.array([0, 0.1, 0]), UP, 0.7)
    assert task.observation()[4] == pytest.approx(0.7)
    (target,) = task.view()["targets"]
    assert target["state"] == "active" and target["radius"] == obs[3]
    np.testing.assert_array_equal(target["centre"], obs[:3])


def test_bad_inputs_raise_with_messages():
    with pytest.raises(RuntimeError, match="reset"):
        PointingTask().step(np.zeros(3), UP, 0.0)
    task = started()
    with pytest.raises(ValueError, match="shape"):
        task.step(np.zeros(2), UP, 0.1)
    with pytest.raises(ValueError, match="finite"):
        task.step(np.array([0.0, np.nan, 0.0]), UP, 0.1)
    with pytest.raises(ValueError, match="buttons"):
        task.step(np.zeros(3), np.array([True]), 0.1)
    task.step(np.zeros(3), UP, 0.5)
    with pytest.raises(ValueError, match="non-decreasing"):
        task.step(np.zeros(3), UP, 0.4)
    with pytest.raises(TypeError, match="Generator"):
        PointingTask().reset(np.zeros(3), 0)
    with pytest.raises(ValueError, match="condition_order"):
        PointingConfig(condition_order="latin")
    with pytest.raises(ValueError, match="radii"):
        PointingConfig(radii=(0.0,))
    with pytest.raises(ValueError, match="distances"):
        PointingConfig(distances=(0.1, np.inf))  # was taken: a target "infinitely" far, an infinite ID
