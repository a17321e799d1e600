"""Malformed input fails loudly with a message naming what was expected; out-of-range states
follow the documented `HandModel.clip` rule."""

from __future__ import annotations

import numpy as np
import pytest

import digiteyes_env
from digiteyes_env.mjcf import mujoco_camera_attributes
from digiteyes_env.render import HandRenderer
from digiteyes_env.rigs import native_size
from tracker import Camera, HandModel


# ---------------------------------------------------------------------- states
def test_wrong_state_length_raises(model: HandModel) -> None:
    n = model.n_states
    for bad in (np.zeros(n - 1), np.zeros(n + 1), np.zeros((1, n)), np.zeros((n, 1)), 0.0, []):
        for call in (model.forward, model.fingertips, model.clip, model.check_state):
            with pytest.raises(ValueError, match=rf"\({n},\)"):
                call(bad)


def test_non_numeric_state_raises(model: HandModel) -> None:
    for bad in (["a"] * model.n_states, "abc", {"palm_x": 0.0}):
        with pytest.raises(ValueError, match=rf"\({model.n_states},\)"):
            model.forward(bad)
    # None converts to NaN: reported as non-finite, naming the states.
    with pytest.raises(ValueError, match=rf"non-finite.*{model.state_names[0]}"):
        model.forward([None] * model.n_states)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_state_raises_naming_the_state(model: HandModel, value: float) -> None:
    q = model.start_state()
    name = model.state_names[-2]
    q[-2] = value
    for call in (model.forward, model.fingertips, model.clip):
        with pytest.raises(ValueError, match=rf"non-finite.*{name}"):
            call(q)


@pytest.mark.parametrize("rig_name", digiteyes_env.RIG_NAMES)
def test_render_rejects_bad_states(rig_name: str, rigs) -> None:
    r = rigs[rig_name]
    n = r.model.n_states
    with pytest.raises(ValueError, match=rf"\({n},\)"):
        r.render(np.zeros(n - 1))
    q = r.model.start_state()
    q[3] = np.nan
    with pytest.raises(ValueError, match=r"non-finite"):
        r.render(q)
    with pytest.raises(ValueError, match=rf"\({n},\)"):
        r.renderer.set_state(np.zeros(n + 2))


def test_clip_clamps_joints_to_limits(model: HandModel, rng: np.random.Generator) -> None:
    joints = np.arange(4 if model.palm == "free" else 0, model.n_states)
    span = model.upper - model.lower
    for _ in range(50):
        q = model.sample_state(rng)
        q[joints] = rng.uniform(model.lower - span, model.upper + span)[joints]
        out = model.clip(q)
        assert out.shape == (model.n_states,) and out.dtype == np.float64
        expected = np.minimum(np.maximum(q, model.lower), model.upper)
        np.testing.assert_array_equal(out[joints], expected[joints])
        assert np.all(out >= model.lower) and np.all(out <= model.upper)
    # In-range states are unchanged, and the input is not modified.
    q = model.sample_state(rng)
    before = q.copy()
    np.testing.assert_allclose(model.clip(q), q, atol=1e-15)
    np.testing.assert_array_equal(q, before)
    # Exactly at the limits stays there.
    q = model.start_state()
    q[joints] = model.upper[joints]
    np.testing.assert_array_equal(model.clip(q)[joints], model.upper[joints])


def test_clip_normalises_the_quaternion(rng: np.random.Generator) -> None:
    m = HandModel.full()
    q = m.start_state()
    q[:4] = (2.0, 0.0, 0.0, 0.0)
    np.testing.assert_allclose(m.clip(q)[:4], [1.0, 0.0, 0.0, 0.0], atol=1e-15)
    for scale in (1e-3, 0.3, 0.99, 1.01, 1.5, 4.0, 100.0):
        for _ in range(10):
            quat = rng.normal(size=4)
            quat /= np.linalg.norm(quat)
            q = m.start_state()
            q[:4] = scale * quat
            out = m.clip(q)
            assert np.linalg.norm(out[:4]) == pytest.approx(1.0, abs=1e-12)
            # Normalising keeps the rotation: the same unit quaternion, not a clamped one.
            np.testing.assert_allclose(
                out[:4], quat, atol=1e-12, err_msg=f"clip changed the rotation of a quaternion scaled by {scale}"
            )
            np.testing.assert_allclose(out[4:], q[4:], atol=0)


def test_clip_rejects_zero_quaternion() -> None:
    m = HandModel.full()
    q = m.start_state()
    q[:4] = 0.0
    with pytest.raises(ValueError, match="quaternion"):
        m.clip(q)
    q[:4] = 1e-12
    with pytest.raises(ValueError, match="quaternion"):
        m.clip(q)


def test_render_clips_out_of_range_states(rigs) -> None:
    """The renderer applies clip: a state beyond the limits draws as its clipped state."""
    r = rigs["full-mono"]
    m = r.model
    q = m.start_state()
    q[:4] = (3.0, 0.0, 0.0, 0.0)
    q[m.state_index("index_mcp")] = 5.0
    r.renderer.set_state(q)
    clipped = m.clip(q)
    assert clipped[m.state_index("index_mcp")] == m.upper[m.state_index("index_mcp")]
    np.testing.assert_allclose(r.renderer.site_position("index_tip"), m.fingertips(clipped)["index"], atol=1e-9)
    np.testing.assert_array_equal(r.render(q)[0], r.render(clipped)[0])


def test_unknown_state_name_raises() -> None:
    m = HandModel.mouse()
    with pytest.raises(ValueError, match="palm_x"):
        m.state_index("index_abd")


# ---------------------------------------------------------------------- rigs and renderers
def test_unknown_rig_raises() -> None:
    for name in ("Mouse", "full", "stereo", ""):
        with pytest.raises(ValueError, match="unknown rig") as err:
            digiteyes_env.rig(name)
        for known in digiteyes_env.RIG_NAMES:
            assert known in str(err.value)


@pytest.mark.parametrize(
    "size",
    [
        dict(width=0),
        dict(height=0),
        dict(width=-320),
        dict(width=320.0),
        dict(height=240.5),
        dict(width="320"),
        dict(width=[320]),
        dict(height=8),
        dict(width=15),
    ],
)
def test_bad_image_size_raises(size: dict) -> None:
    with pytest.raises(ValueError, match="image size must be integers"):
        digiteyes_env.rig("mouse", **({"width": 320, "height": 240} | size))


def test_integer_like_image_sizes_accepted() -> None:
    r = digiteyes_env.rig("mouse", width=np.int64(64), height=np.int32(48))
    assert (r.cameras[0].width, r.cameras[0].height) == (64, 48)
    assert type(r.cameras[0].width) is int


def test_image_size_defaults_to_the_rigs_native_size() -> None:
    assert native_size("mouse") == (320, 240) and native_size("full-mono") == native_size("full-stereo") == (640, 480)
    for name in digiteyes_env.RIG_NAMES:
        for cam in digiteyes_env.rig(name, width=None, height=None).cameras:
            assert (cam.width, cam.height) == native_size(name)
    with pytest.raises(ValueError, match="both width and height"):
        digiteyes_env.rig("full-mono", width=320)
    with pytest.raises(ValueError, match="unknown rig"):
        native_size("quad")


def test_negative_noise_raises() -> None:
    m = HandModel.mouse()
    cams = digiteyes_env.rig("mouse").cameras
    with pytest.raises(ValueError, match="noise_sigma"):
        HandRenderer(m, cams, noise_sigma=-1.0)
    with pytest.raises(ValueError, match="noise_sigma"):
        digiteyes_env.rig("mouse", noise_sigma=-1.0).render(m.start_state())


def test_renderer_rejects_mixed_image_sizes() -> None:
    m = HandModel.mouse()
    a = Camera.look_at("a", (0.3, 0.3, 0.0), (0.0, 0.0, 0.0), width=320, height=240)
    b = Camera.look_at("b", (0.0, 0.3, 0.3), (0.0, 0.0, 0.0), width=160, height=120)
    with pytest.raises(ValueError, match="image size"):
        HandRenderer(m, [a, b])


def test_mujoco_camera_rejects_what_mujoco_cannot_render() -> None:
    cam = Camera.look_at("a", (0.3, 0.3, 0.0), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="square pixels"):
        mujoco_camera_attributes(Camera(**{**_fields(cam), "alpha_v": cam.alpha_u * 1.1}))
    with pytest.raises(ValueError, match="principal point"):
        mujoco_camera_attributes(Camera(**{**_fields(cam), "u0": cam.u0 + 3.0}))


def _fields(cam: Camera) -> dict:
    return {f: getattr(cam, f) for f in cam.__dataclass_fields__}


@pytest.mark.parametrize("backend", ["bogus", "osmesa"])
def test_missing_gl_backend_says_what_to_install(backend: str) -> None:
    """With no working GL backend the renderer fails with instructions, not a deep traceback."""
    import subprocess
    import sys

    code = "import digiteyes_env; r = digiteyes_env.rig('mouse'); r.render(r.model.start_state())"
    env = {**__import__("os").environ, "MUJOCO_GL": backend}
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    if backend == "osmesa" and result.returncode == 0:
        pytest.skip("OSMesa is installed here, so this backend works")
    assert result.returncode != 0
    assert "RuntimeError: MuJoCo could not create an OpenGL context" in result.stderr
    assert "apt-get install libegl1" in result.stderr
