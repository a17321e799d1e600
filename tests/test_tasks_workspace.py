"""Cursor workspace, the tolerance shaping primitive, the free task and the common interface."""

from __future__ import annotations

import numpy as np
import pytest

from tasks import DEFAULT_WORKSPACE, FreeTask, PointingTask, SphereTask, Task, TaskStep, Workspace, tolerance


def test_default_workspace_is_the_papers_display_box():
    ws = DEFAULT_WORKSPACE
    assert ws.low == (-0.20, 0.0, -0.20) and ws.high == (0.20, 0.30, 0.20) and ws.ground_y == 0.0
    np.testing.assert_allclose(ws.size, [0.4, 0.3, 0.4])
    np.testing.assert_allclose(ws.centre, [0.0, 0.15, 0.0])
    np.testing.assert_array_equal(ws.pole_base(np.array([0.1, 0.2, -0.1])), [0.1, 0.0, -0.1])


def test_clip_and_contains():
    ws = DEFAULT_WORKSPACE
    p = np.array([[0.3, -0.1, 0.0], [0.0, 0.1, 0.0], [-0.5, 0.5, 0.19]])
    np.testing.assert_allclose(ws.clip(p), [[0.2, 0.0, 0.0], [0.0, 0.1, 0.0], [-0.2, 0.3, 0.19]])
    np.testing.assert_array_equal(ws.contains(p), [False, True, False])
    assert ws.contains(ws.clip(p)).all()
    assert ws.contains(np.array([0.2, 0.3, -0.2])) is True  # boundary included
    assert ws.contains(np.array([0.19, 0.15, 0.0]), margin=0.02) is False
    np.testing.assert_allclose(ws.clip(np.array([1.0, 1.0, 1.0]), margin=0.05), [0.15, 0.25, 0.15])
    rng = np.random.default_rng(0)
    assert all(ws.contains(ws.sample(rng, margin=0.1), margin=0.1) for _ in range(100))
    with pytest.raises(ValueError, match="margin"):
        ws.bounds(0.2)
    with pytest.raises(ValueError, match="low < high"):
        Workspace(low=(0.0, 0.0, 0.0), high=(1.0, 0.0, 1.0))


def test_tolerance_values():
    assert tolerance(0.5, bounds=(0.0, 1.0)) == 1.0
    assert tolerance(1.5, bounds=(0.0, 1.0)) == 0.0  # margin 0: an indicator
    for sigmoid in ("gaussian", "linear", "long_tail"):
        assert tolerance(1.0 + 0.3, (0.0, 1.0), margin=0.3, sigmoid=sigmoid) == pytest.approx(0.1)
        assert tolerance(-0.3, (0.0, 1.0), margin=0.3, sigmoid=sigmoid, value_at_margin=0.5) == pytest.approx(0.5)
        x = np.linspace(-3, 4, 701)
        v = tolerance(x, (0.0, 1.0), margin=0.5, sigmoid=sigmoid)
        assert v.shape == x.shape and np.all((v >= 0) & (v <= 1))
        outside = x > 1.0
        assert np.all(np.diff(v[outside]) <= 0)  # decays away from the bounds
    assert tolerance(1.0 + 0.3 / 0.9, (0.0, 1.0), margin=0.3, sigmoid="linear") == pytest.approx(0.0, abs=1e-12)
    assert tolerance(1.6, (0.0, 1.0), margin=0.3) == pytest.approx(np.exp(-0.5 * 4 * 2 * np.log(10)))
    with pytest.raises(ValueError, match="sigmoid"):
        tolerance(0.0, sigmoid="cosine")


def test_free_task_scores_nothing():
    task = FreeTask()
    task.reset(np.zeros(3), np.random.default_rng(0))
    for i in range(5):
        step = task.step(np.array([0.0, 0.01 * i, 0.0]), np.array([i % 2 == 0, False]), 0.1 * i)
        assert step.reward_terms == {} and step.reward == 0.0 and step.trial is None and not step.done
    assert task.observation().shape == (0,) and task.observation_names == () and task.view() == {}


def test_all_tasks_satisfy_the_interface():
    for task in (PointingTask(), SphereTask(), FreeTask()):
        assert isinstance(task, Task)
        task.reset(np.array([0.0, 0.15, 0.0]), np.random.default_rng(1))
        step = task.step(np.array([0.0, 0.15, 0.0]), np.array([False, False]), 0.1)
        assert isinstance(step, TaskStep)
        obs = task.observation()
        assert obs.dtype == np.float64 and obs.shape == (len(task.observation_names),)
