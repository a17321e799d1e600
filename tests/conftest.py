"""Shared fixtures of the test suite: hand models, rigs (one GL context each, reused), seeds;
one thread per library in each test process."""

from __future__ import annotations

import os

# The suite runs one test process per core (pytest-xdist, README): each computes with one
# thread per library, as the study engine's workers do (agents.engine.WORKER_ENV, which
# cannot be imported before numpy), so the processes do not oversubscribe the cores. Set
# before numpy loads its BLAS, before OpenCV starts its thread pool and before any GL context
# (llvmpipe); the caller's values win.
os.environ.update({name: os.environ.get(name, "1")
                   for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "LP_NUM_THREADS",
                                "OPENCV_FOR_THREADS_NUM")})

import numpy as np
import pytest

import digiteyes_env
from tracker import HandModel

MODEL_NAMES = ("mouse", "full")


def pytest_configure(config: pytest.Config) -> None:
    # pyproject may or may not register it; registering twice is harmless.
    config.addinivalue_line("markers", "slow: takes more than a few seconds (CI still runs it)")
    # pytest-xdist registers it too; registered here, the suite also runs without xdist.
    config.addinivalue_line("markers", "xdist_group(name): tests run by one process (--dist loadgroup)")


def make_model(name: str) -> HandModel:
    return {"mouse": HandModel.mouse, "full": HandModel.full}[name]()


@pytest.fixture(params=MODEL_NAMES)
def model(request: pytest.FixtureRequest) -> HandModel:
    """Each hand model in turn."""
    return make_model(request.param)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240611)


@pytest.fixture(scope="session", autouse=True)
def sb3_logdir(tmp_path_factory: pytest.TempPathFactory):
    """SB3's `learn()` without a logger makes a fresh /tmp/SB3-<date> folder each call (its
    `configure(folder=None)`); point it into pytest's own temporary tree, which pytest prunes."""
    before = os.environ.get("SB3_LOGDIR")
    os.environ["SB3_LOGDIR"] = str(tmp_path_factory.mktemp("sb3"))
    yield
    if before is None:
        os.environ.pop("SB3_LOGDIR")
    else:
        os.environ["SB3_LOGDIR"] = before


@pytest.fixture(scope="session")
def rigs():
    """One noiseless rig per name at the default size; their renderers (GL contexts) are shared."""
    made = {name: digiteyes_env.rig(name) for name in digiteyes_env.RIG_NAMES}
    yield made
    for r in made.values():
        r.close()
