"""The public API's promises on malformed input and immutability (found by an outside-style
audit of the README's public API): what a caller cannot change or pass by mistake."""

import copy
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import digiteyes_env  # noqa: F401  (registers the env ids)
from tracker import HandModel, HandShape, calibrate


@pytest.mark.parametrize("kwargs", [{"hand_length": "0.19"}, {"hand_breadth": b"0.085"}, {"hand_length": True},
                                    {"link_scale": {"index_middle": "1.1"}}, {"link_scale": {"index_middle": False}}])
def test_hand_shape_refuses_strings_and_bools(kwargs):
    with pytest.raises(ValueError, match="must be a number"):
        HandShape(**kwargs)


def test_hand_shape_link_scale_is_read_only():
    shape = HandShape(link_scale={"index_middle": 1.1})
    before = hash(shape)
    for change in (lambda s: s.link_scale.__setitem__("index_middle", 5.0), lambda s: s.link_scale.update(a=1),
                   lambda s: s.link_scale.pop("index_middle"), lambda s: s.link_scale.clear()):
        with pytest.raises(TypeError, match="read-only"):
            change(shape)
    assert shape.link_scale == {"index_middle": 1.1} and hash(shape) == before
    for twin in (pickle.loads(pickle.dumps(shape)), copy.deepcopy(shape), copy.copy(shape)):
        assert twin == shape and hash(twin) == before
    assert HandModel.mouse(shape=shape).shape == shape


@pytest.mark.parametrize("make", [HandModel.mouse, HandModel.full])
def test_model_limits_are_read_only(make):
    model = make()
    lower, upper = model.lower.copy(), model.upper.copy()
    with pytest.raises(ValueError, match="read-only"):
        model.lower[0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        model.upper[:] = 0.0
    assert np.array_equal(model.lower, lower) and np.array_equal(model.upper, upper)


def test_calibrate_refuses_a_config_of_the_wrong_type():
    model = HandModel.mouse()
    with pytest.raises(ValueError, match="CalibrationConfig"):
        calibrate(model, [], [], model.start_state(), config="mouse")


def test_population_env_passes_gymnasiums_env_checker():
    # info["calibration"] carried the calibration's measured CPU time, so the same seed's
    # step infos differed and check_env's determinism check failed.
    env = gym.make("DigitEyes/Pointing-v0", hand_shape="population")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # its render-mode notes; the assertions are what count
            check_env(env.unwrapped, skip_render_check=True)
        first = env.reset(seed=5)[1]["calibration"]
        assert first["success"] and first == env.reset(seed=5)[1]["calibration"]
    finally:
        env.close()
