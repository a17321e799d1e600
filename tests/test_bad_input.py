"""Malformed input fails loudly with a message naming what was expected; out-of-range states
follow the documented `HandModel.clip` rule."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import digiteyes_env
from digiteyes_env import hard_cases
from digiteyes_env.mjcf import mujoco_camera_attributes
from digiteyes_env.render import HandRenderer
from digiteyes_env.rigs import native_size
from tracker import Camera, HandModel, HandShape, Tracker, calibrate, calibration_motion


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
    with pytest.raises(ValueError, match="real numbers"):  # numpy casts it with a warning, dropping 1j
        model.check_state(np.zeros(model.n_states, complex) + 1j)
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


# ---------------------------------------------------------------------- public API arguments
def test_hand_model_presets_take_only_a_hand_shape() -> None:
    for bad in ("x", 1, {}, {"hand_length": 0.2}):  # {} was taken as "no shape" (falsy), "x" crashed
        for preset in (HandModel.mouse, HandModel.full):
            with pytest.raises(ValueError, match="HandShape"):
                preset(shape=bad)
    assert HandModel.mouse(shape=None).shape == HandShape()
    for bad in ("x", {}):  # with_shape gave the string to the preset: an AttributeError
        with pytest.raises(ValueError, match="HandShape"):
            HandModel.mouse().with_shape(bad)


def test_sample_state_rejects_a_non_generator_and_a_bad_margin() -> None:
    m = HandModel.mouse()
    for bad in (None, 5, np.random.RandomState(0)):
        with pytest.raises(ValueError, match=r"numpy\.random\.Generator"):
            m.sample_state(bad)
    for margin in (-0.1, 0.5, 0.6, np.nan, "0.1"):  # 0.6 said "high - low < 0", NaN raised OverflowError
        with pytest.raises(ValueError, match="margin"):
            m.sample_state(np.random.default_rng(0), margin=margin)


def test_hand_shape_sampling_arguments() -> None:
    for bad in (None, 3):
        with pytest.raises(ValueError, match=r"numpy\.random\.Generator"):
            HandShape.sample(bad)
    with pytest.raises(ValueError, match="ansur2"):
        HandShape.sample(np.random.default_rng(0), population=["ansur2"])
    for bad in ("50", None, np.nan):
        with pytest.raises(ValueError, match="percentile"):
            HandShape.percentile(bad, "male")


@pytest.mark.parametrize("change, match", [
    ({"alpha_u": 0.0}, "nonzero"), ({"alpha_v": np.nan}, "alpha_v"), ({"u0": np.inf}, "u0"), ({"v0": "1"}, "v0"),
    ({"width": 320.5}, "image size"), ({"height": "240"}, "image size"), ({"width": True}, "image size"),
    ({"cam_from_world": np.full((4, 4), np.nan)}, "rigid"), ({"cam_from_world": 2 * np.eye(4)}, "rigid"),
    ({"cam_from_world": np.diag([1.0, 1.0, -1.0, 1.0])}, "rigid"), ({"cam_from_world": np.ones((4, 4))}, "rigid"),
])
def test_camera_rejects_what_no_camera_is(change: dict, match: str) -> None:
    good = dict(name="c", width=320, height=240, alpha_u=300.0, alpha_v=300.0, u0=159.5, v0=119.5,
                cam_from_world=np.eye(4))
    with pytest.raises(ValueError, match=match):
        Camera(**{**good, **change})
    cam = Camera(**{**good, "width": np.int64(320), "alpha_u": -300.0})  # a mirrored image is a camera
    assert type(cam.width) is int


@pytest.mark.parametrize("kwargs, match", [
    (dict(eye=(0.0, 0.0, 0.0)), "differ"), (dict(eye=(np.nan, 0.3, 0.0)), "finite"),
    (dict(eye=(0.3, 0.3)), r"finite points \(3,\)"),
    (dict(fovy=0.0), "fovy"), (dict(fovy=np.pi), "fovy"), (dict(fovy=-1.0), "fovy"), (dict(fovy=np.nan), "fovy"),
    (dict(projection="orthographic", view_height=0.0), "view_height"), (dict(width=320.5), "image size"),
])
def test_look_at_rejects_degenerate_views(kwargs: dict, match: str) -> None:
    args = dict(eye=(0.3, 0.3, 0.0), target=(0.0, 0.0, 0.0)) | kwargs
    with pytest.raises(ValueError, match=match):
        Camera.look_at("c", args.pop("eye"), args.pop("target"), **args)


def test_project_rejects_non_numeric_points_and_marks_points_behind() -> None:
    cam = Camera.look_at("c", (0.3, 0.3, 0.0), (0.0, 0.0, 0.0))
    for bad in ("abc", [[0.0, 0.0, 0.0], [1.0, 2.0]], None):
        with pytest.raises(ValueError, match=r"\(n, 3\)"):
            cam.project(bad)
    uv = cam.project(np.array([[0.6, 0.6, 0.0], [np.nan, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    assert np.isnan(uv[:2]).all() and np.isfinite(uv[2]).all()  # behind the camera, NaN in: NaN rows


def test_tracker_rejects_what_is_not_a_model_cameras_or_config(rigs) -> None:
    r = rigs["mouse"]
    q0 = r.model.start_state()
    for bad in (None, "mouse", r.model.shape):
        with pytest.raises(ValueError, match="HandModel"):
            Tracker(bad, r.cameras, q0)
    for bad in (None, "abc", [None], [r.cameras[0], "side"], iter(r.cameras)):
        with pytest.raises(ValueError, match="Camera"):
            Tracker(r.model, bad, q0)
    for bad in ("x", {"iterations": 2}):
        with pytest.raises(ValueError, match="TrackerConfig"):
            Tracker(r.model, r.cameras, q0, bad)
    # One camera may be given bare, as one image may.
    image = r.render(q0)
    np.testing.assert_array_equal(Tracker(r.model, r.cameras[0], q0).update(image),
                                  Tracker(r.model, r.cameras, q0).update(image))


@pytest.mark.parametrize("field, bad", [
    ("iterations", 0), ("iterations", 1.5), ("detection_passes", 0), ("polish_passes", -1),
    ("stabiliser_angle", 0.0), ("stabiliser_translation", np.nan), ("stabiliser_quaternion", -1.0),
    ("velocity_prediction", np.nan),  # raised "hand state has non-finite values" from the first update
    ("tip_weight", -1.0), ("refine_motion", np.nan), ("max_refinements", -1), ("max_refinements", 2.0),
    ("settle_passes", -1), ("settle_passes", 4.0), ("settle_passes", True), ("extrapolate_from_lost", 0),
    ("stop_on_step_taken", 1),
    ("hold_check_motion", -np.inf), ("robust_residual", "3"),
    ("wide_search_found", 1.5), ("polish_below", -0.1), ("link_points", ()), ("link_points", (0.2, 1.2)),
    ("link_points", [0.2, 0.8]), ("features", None), ("verify", "strict"), ("acquire", True), ("occlusion", {}),
    ("search_unobserved", 1), ("keep_verified_last", "yes"), ("keep_verified_prediction", 0),
])
def test_tracker_config_rejects_bad_settings(field: str, bad: object) -> None:
    from tracker import TrackerConfig

    with pytest.raises(ValueError, match=field):
        TrackerConfig(**{field: bad})
    TrackerConfig().without_extensions()  # infinity means "never" where it is documented so


@pytest.mark.parametrize("field, bad", [
    ("samples_per_link", 1), ("profile_points", 2.0), ("min_edge_pairs", True), ("search_margin", 0.0),
    ("max_line_rms", np.nan), ("motion_margin", -1.0), ("min_contrast", "10"), ("axis_range", (0.8, 0.2)),
    ("axis_range", [0.2, 0.8]), ("width_ratio", (0.0, 1.6, 2.0)), ("tip_lateral", ()), ("tip_lateral", (0.0, np.inf)),
    ("one_sided_links", 1), ("one_sided_measured_width", "yes"), ("joined_union", 0), ("link_width_band", (1.1, 0.9)),
    ("link_width_spread", 0.0), ("link_width_near", -1.0),
])
def test_feature_config_rejects_bad_settings(field: str, bad: object) -> None:
    from tracker import FeatureConfig

    with pytest.raises(ValueError, match=field):
        FeatureConfig(**{field: bad})


@pytest.mark.parametrize("field, bad", [
    ("enabled", 1), ("outline", "yes"), ("palm", None), ("behind_palm", 0), ("neighbours", 1.0),
    ("interpenetrating", "no"), ("edge_band", -1.0), ("edge_band", np.nan), ("edge_band", np.inf), ("edge_band", "2"),
    ("crowd_band", -0.5), ("crowd_band", np.nan), ("min_visible", 1.5), ("min_visible", np.nan), ("min_visible", True),
])
def test_occlusion_config_rejects_bad_settings(field: str, bad: object) -> None:
    from tracker.occlusion import OcclusionConfig

    with pytest.raises(ValueError, match=field):
        OcclusionConfig(**{field: bad})


def test_a_verification_reach_too_wide_for_its_edge_code_is_a_clear_error(rigs) -> None:
    """A reach of 6 tripped an `assert` deep in the verifier; reach 5 works."""
    from dataclasses import replace

    rig = rigs["mouse"]
    for reach, works in ((5, True), (6, False)):
        config = replace(rig.tracker_config, verify=replace(rig.tracker_config.verify, reach=reach))
        if works:
            Tracker(rig.model, rig.cameras, rig.model.start_state(), config)
        else:
            with pytest.raises(ValueError, match="smaller reach"):
                Tracker(rig.model, rig.cameras, rig.model.start_state(), config)


def test_calibration_rejects_what_is_not_a_model_or_frames(rigs) -> None:
    r = rigs["mouse"]
    q0 = r.model.start_state()
    with pytest.raises(ValueError, match="frames"):
        calibrate(r.model, r.cameras, None, q0)
    with pytest.raises(ValueError, match="HandModel"):
        calibrate(None, r.cameras, [r.render(q0)] * 10, q0)
    with pytest.raises(ValueError, match="HandModel"):
        calibration_motion(None, 20)


@pytest.mark.parametrize("kwargs, match", [
    (dict(noise_sigma=np.nan), "noise_sigma"), (dict(noise_sigma=np.inf), "noise_sigma"),
    (dict(noise_sigma="2"), "noise_sigma"), (dict(seed=1.5), "seed"), (dict(seed="a"), "seed"), (dict(seed=-1), "seed"),
])
def test_rig_rejects_bad_noise_and_seed_when_made(kwargs: dict, match: str) -> None:
    """A NaN noise rendered black frames (with a RuntimeWarning), a float seed raised a TypeError
    from numpy at the first render."""
    with pytest.raises(ValueError, match=match):
        digiteyes_env.rig("mouse", **kwargs)
    cams = digiteyes_env.rig("mouse").cameras
    with pytest.raises(ValueError, match=match):
        HandRenderer(HandModel.mouse(), cams, **kwargs)


# ---------------------------------------------------------------------- the envs' arguments
@pytest.mark.parametrize("env_id", ["DigitEyes/Pointing-v0", "DigitEyes/SphereManipulation-v0"])
@pytest.mark.parametrize("kwargs, match", [
    (dict(camera_hz=0), "camera_hz"),  # was silently the default 10 Hz
    (dict(camera_hz=np.nan), "camera_hz"), (dict(camera_hz=np.inf), "camera_hz"),  # inf hung the first step
    (dict(camera_hz="10"), "camera_hz"), (dict(control_hz=np.inf), "control_hz"), (dict(control_hz="60"), "control_hz"),
    (dict(processing_delay=np.nan), "processing_delay"), (dict(processing_delay=np.inf), "processing_delay"),
    (dict(processing_delay="0.1"), "processing_delay"), (dict(image_noise=-1.0), "image_noise"),
    (dict(image_noise=np.nan), "image_noise"), (dict(image_size=(320,)), "image_size"),
    (dict(image_size="320x240"), "image_size"),
])
def test_env_rejects_bad_clocks_and_noise(env_id: str, kwargs: dict, match: str) -> None:
    import gymnasium as gym

    with pytest.raises(ValueError, match=rf"{match} must be a"):
        gym.make(env_id, sensor="ideal", disable_env_checker=True, **kwargs)


def test_sensor_config_rejects_non_finite_values() -> None:
    from digiteyes_env.sensor import SensorConfig

    for name in ("camera_hz", "processing_delay", "image_noise", "ideal_noise_translation", "ideal_noise_angle"):
        for bad in (np.nan, np.inf, -1.0, "1", None):
            with pytest.raises(ValueError, match=name):
                SensorConfig(**{name: bad})


@pytest.mark.parametrize("options, match", [
    ({"procesing_delay": 0.1}, "unknown reset option"),  # a typo was silently ignored
    ("processing_delay", "dict"), ([("processing_delay", 0.1)], "dict"),
    ({"processing_delay": None}, "pair"), ({"processing_delay": (0.1,)}, "pair"),
    ({"processing_delay": (0.1, 0.2, 0.3)}, "pair"), ({"processing_delay": np.nan}, "finite"),
    ({"processing_delay": (0.0, np.nan)}, "finite"), ({"processing_delay": (0.2, 0.1)}, "low <= high"),
    ({"processing_delay": "x"}, "finite"),
])
def test_env_reset_rejects_bad_options(options, match: str) -> None:
    import gymnasium as gym

    env = gym.make("DigitEyes/Pointing-v0", sensor="ideal", disable_env_checker=True)
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)
    _, info = env.reset(seed=0, options={"processing_delay": np.array([0.1, 0.1])})
    assert info["processing_delay"] == 0.1
    env.close()


def test_hand_simulation_rejects_bad_speeds() -> None:
    """A NaN speed failed the first step with a message about the hand state, a negative one
    moved the hand against its action, a zero one left users dividing by it (`affordances`)."""
    from digiteyes_env.hand_sim import HandSimConfig, HandSimulation

    for config in (HandSimConfig(finger_max_speed=np.nan), HandSimConfig(finger_max_speed=-1.0),
                   HandSimConfig(max_speed=(("palm_x", 0.0),)), HandSimConfig(max_speed=(("palm_ry", "fast"),))):
        with pytest.raises(ValueError, match="max speed of"):
            HandSimulation(HandModel.mouse(), config)


@pytest.mark.parametrize("kwargs, match", [
    (dict(gain=np.nan), "gain"),  # the cursor came out NaN
    (dict(gain=0.0), "gain"), (dict(palm_gain=np.nan), "palm_gain"),  # a TypeError at the first state
    (dict(palm_gain=(4.0, 0.0)), "nonzero"), (dict(height_gain=0.0), "nonzero"), (dict(palm_centre=(0.0,)), "pair"),
    (dict(palm_centre=(np.nan, 0.0)), "palm_centre"), (dict(height_zero=np.inf), "height_zero"),
    (dict(thumb="x"), "ButtonConfig"), (dict(workspace=None), "Workspace"),
])
def test_scaling_config_rejects_what_would_make_a_nan_or_crashing_cursor(kwargs: dict, match: str) -> None:
    from digiteyes_env.interface import ScalingConfig

    with pytest.raises(ValueError, match=match):
        ScalingConfig(**kwargs)


@pytest.mark.parametrize("kwargs, match", [
    (dict(press=0.3, release=0.45), "hysteresis band"),  # inverted: the button chattered at 0.4
    (dict(press=0.45, release=0.45), "hysteresis band"),
    (dict(press=-0.40, release=-0.28), "hysteresis band"),  # the little finger's band read as +1
    (dict(press=0.45, release=0.30, direction=0.0), "direction"), (dict(press=np.nan, release=0.30), "press"),
    (dict(press=0.45, release=np.inf), "release"), (dict(press="high", release=0.30), "press"),
])
def test_button_config_rejects_a_band_that_would_chatter_or_never_press(kwargs: dict, match: str) -> None:
    from digiteyes_env.interface import ButtonConfig

    with pytest.raises(ValueError, match=match):
        ButtonConfig("thumb_abd", **kwargs)
    ButtonConfig("little_abd", press=-0.40, release=-0.28, direction=-1.0)  # the same band the other way is one


@pytest.mark.parametrize("kwargs, match", [
    (dict(thumb_hold_time=0.0), "thumb_hold_time"),  # divided by it: an inf/NaN thumb command
    (dict(seen_speed_window=-1.0), "seen_speed_window"), (dict(seen_speed_window=np.nan), "seen_speed_window"),
    (dict(adaptation_rate=5.0), "adaptation_rate"), (dict(adaptation_rate=-1.0), "adaptation_rate"),
    (dict(adaptation_rate=np.nan), "adaptation_rate"), (dict(max_adapted_delay=-1.0), "max_adapted_delay"),
    (dict(body="x"), "HumanBody"),
])
def test_human_user_config_rejects_bad_settings(kwargs: dict, match: str) -> None:
    from agents.human import HumanUserConfig

    with pytest.raises(ValueError, match=match):
        HumanUserConfig(**kwargs)
    HumanUserConfig(adaptation_rate=0.0, max_adapted_delay=0.0)  # the ends of the ranges are settings


# ---------------------------------------------------------------------- session 19: fuzzed as a new user would
@pytest.mark.parametrize("field, bad", [
    ("global_steps", 1.5), ("steps", np.nan), ("steps", "3"), ("steps_per_measurement", True),  # 1.5: a TypeError
    ("feature_sd", "1"), ("feature_sd", np.inf), ("min_feature_sd", np.inf),  # inf: a NaN fit
    ("min_found", np.nan), ("min_found", 2.0), ("min_found", -1.0), ("max_residual_rms", np.nan),  # NaN: never fails
    ("max_residual_rms", -1.0), ("min_gesture_match", np.nan), ("min_gesture_match", 5.0),
    ("tracker", "x"), ("tracker", {}),  # failed only in `calibrate`, as a Tracker's config
])
def test_calibration_config_rejects_bad_settings(field: str, bad: object) -> None:
    from tracker import CalibrationConfig

    with pytest.raises(ValueError, match=field):
        CalibrationConfig(**{field: bad})
    CalibrationConfig(link_prior_sd=np.inf, max_step=np.inf, max_residual_rms=np.inf)  # no prior, region, test


def test_calibration_on_images_with_no_hand_fails_without_a_nan(rigs) -> None:
    """Blank frames: the report said residual_rms NaN (an env's info then never equals itself)."""
    r = rigs["mouse"]
    for image in (np.zeros((240, 320), np.uint8), np.full((240, 320), 255, np.uint8)):
        out = calibrate(r.model, r.cameras, [[image]] * 10, r.model.start_state(), r.calibration_config)
        report = out.calibration
        assert not report.success and "features were found" in report.reason
        assert report.residual_rms == np.inf and report.found_fraction == 0.0
        assert not any(isinstance(v, float) and np.isnan(v) for v in report.as_dict().values())
        assert np.isfinite(report.states).all() and out.shape == r.model.shape


def test_camera_name_must_be_a_non_empty_string() -> None:
    good = dict(name="c", width=320, height=240, alpha_u=300.0, alpha_v=300.0, u0=159.5, v0=119.5,
                cam_from_world=np.eye(4))
    for bad in (None, 5, ""):  # None, 5: AttributeError in the MJCF writer; "": "camera does not exist"
        with pytest.raises(ValueError, match="camera name"):
            Camera(**{**good, "name": bad})
        with pytest.raises(ValueError, match="camera name"):
            Camera.look_at(bad, (0.3, 0.3, 0.0), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="image size"):  # a TypeError from the focal length
        Camera.look_at("c", (0.3, 0.3, 0.0), (0.0, 0.0, 0.0), width="320")


def test_cameras_sharing_one_name_track_as_if_named_apart(rigs) -> None:
    """The tracker kept each camera's last prediction and link polarity under its name: two
    cameras named alike shared them, and the estimates changed."""
    r = rigs["full-stereo"]
    case = hard_cases.self_occlusion(r, 3, seed=4)  # (random actions seldom reach that state)
    estimates = []
    for names in (("left", "right"), ("cam", "cam")):
        cameras = [dataclasses.replace(c, name=n) for c, n in zip(r.cameras, names, strict=True)]
        trk = Tracker(r.model, cameras, case.truth[0], r.tracker_config)
        estimates.append(np.array([trk.update(images) for images in case.images]))
    np.testing.assert_array_equal(estimates[0], estimates[1])


def test_renderer_rejects_what_it_cannot_render() -> None:
    m = HandModel.mouse()
    cam = digiteyes_env.rig("mouse").cameras[0]
    with pytest.raises(ValueError, match="HandModel"):
        HandRenderer("mouse", [cam])  # an AttributeError in the MJCF writer
    for bad in ([], None, ["mouse_cam"]):  # []: "must share one image size, got []"
        with pytest.raises(ValueError, match="Camera"):
            HandRenderer(m, bad)
    other = Camera.look_at(cam.name, (0.0, 0.3, 0.3), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="distinct"):  # MuJoCo's "XML Error: repeated name"
        HandRenderer(m, [cam, other])


def test_an_image_too_large_for_the_gl_says_so() -> None:
    """16385 px is beyond this machine's GL framebuffer: the message said to install EGL."""
    r = digiteyes_env.rig("mouse", width=16385, height=16)
    with pytest.raises(ValueError, match="image size 16385x16 is larger than OpenGL"):
        r.render(r.model.start_state())
    r.close()


def test_unknown_rig_of_any_type_raises() -> None:
    for bad in (["mouse"], {"mouse": 1}):  # "unhashable type"
        with pytest.raises(ValueError, match="unknown rig"):
            digiteyes_env.rig(bad)


def test_mapping_objects_reject_what_they_are_not_given() -> None:
    from digiteyes_env.interface import (
        MappingConfig,
        OneEuroFilter,
        ScalingConfig,
        ScalingMapping,
        make_mapping,
    )

    m = HandModel.mouse()
    for bad in ("mouse", None, HandModel):  # each an AttributeError
        with pytest.raises(ValueError, match="HandModel"):
            ScalingMapping(bad)
    for bad in ("plain", MappingConfig()):
        with pytest.raises(ValueError, match="ScalingConfig"):
            ScalingMapping(m, bad)
    for bad in (5, {}, {"scaling": 1}):  # {} was taken for "plain"
        with pytest.raises(ValueError, match="MappingConfig"):
            make_mapping(m, bad)
    with pytest.raises(ValueError, match="scaling"):
        MappingConfig(scaling="x")
    with pytest.raises(ValueError, match="one_euro"):
        MappingConfig(one_euro="x")
    with pytest.raises(ValueError, match="OneEuroConfig"):
        OneEuroFilter("x")
    assert isinstance(make_mapping(m, None), ScalingMapping)
    assert ScalingMapping(m, ScalingConfig()).config == ScalingConfig()


@pytest.mark.parametrize("kwargs, match", [
    (dict(coupling=((np.nan, 0, 0), (0, 0, 0), (0, 0, 0))), "finite"),  # a NaN cursor
    (dict(coupling=((-1, 0, 0), (0, 0, 0), (0, 0, 0))), "invertible"),  # numpy's LinAlgError
    (dict(coupling=((0, 0, 0), (0, 0))), "3 × 3"), (dict(coupling="abc"), "3 × 3"),
    (dict(coupling=((0, 0), (0, 0))), "3 × 3"),
    (dict(hold_when_lost="no"), "hold_when_lost"), (dict(hold_when_lost=None), "hold_when_lost"),  # "no" held
])
def test_scaling_config_rejects_a_bad_coupling_or_hold_rule(kwargs: dict, match: str) -> None:
    from digiteyes_env.interface import ScalingConfig

    with pytest.raises(ValueError, match=match):
        ScalingConfig(**kwargs)


@pytest.mark.parametrize("kwargs, match", [
    (dict(min_cutoff=np.nan), "min_cutoff"), (dict(beta=np.nan), "beta"), (dict(d_cutoff=np.nan), "d_cutoff"),
    (dict(beta=np.inf), "beta"), (dict(beta="1"), "beta"), (dict(min_cutoff=0.0), "min_cutoff"),
])
def test_one_euro_config_rejects_what_would_make_a_nan_cursor(kwargs: dict, match: str) -> None:
    """Each was accepted (NaN passed `<= 0`; an infinite beta at rest gave inf × 0) and the cursor came out NaN."""
    from digiteyes_env.interface import OneEuroConfig

    with pytest.raises(ValueError, match=match):
        OneEuroConfig(**kwargs)


def test_mapping_inputs_that_would_make_a_nan_raise() -> None:
    from digiteyes_env.interface import ButtonConfig, make_mapping

    m = HandModel.mouse()
    q = m.start_state()
    filtered = make_mapping(m, "one_euro")
    filtered(q, 0.0)
    with pytest.raises(ValueError, match="finite time"):  # the filter's state turned NaN for good
        filtered(q, np.nan)
    assert np.isfinite(filtered(q, 0.1)[0]).all()
    plain = make_mapping(m)
    with pytest.raises(ValueError, match="height"):  # a NaN index_mcp
        plain.mcp_for_height(q, np.nan)
    with pytest.raises(ValueError, match=r"\(3,\)"):  # numpy's broadcast error
        plain.state_for(np.zeros(2))
    with pytest.raises(ValueError, match="state"):
        ButtonConfig(None, press=0.45, release=0.3)


@pytest.mark.parametrize("config, match", [
    ("x", "HandSimConfig"), ({}, "HandSimConfig"),  # "x": an AttributeError; {}: the default
    (dict(force_noise=np.nan), "force_noise"), (dict(motor_noise=np.nan), "motor_noise"),  # a NaN hand state
    (dict(motor_noise_time=np.inf), "motor_noise_time"), (dict(tremor_angle=np.nan), "tremor_angle"),
    (dict(tremor_translation=np.nan), "tremor_translation"), (dict(tremor_band=(8.0,)), "tremor_band"),
    (dict(tremor_band=(8.0, np.nan)), "tremor_band"), (dict(tremor_band=(12.0, 8.0)), "tremor_band"),
    (dict(max_speed=(("palm_q", 1.0),)), "palm_q"),  # a misspelt state kept the finger speed
])
def test_hand_simulation_rejects_bad_configs(config, match: str) -> None:
    from digiteyes_env.hand_sim import HandSimConfig, HandSimulation

    with pytest.raises(ValueError, match=match):
        HandSimulation(HandModel.mouse(), HandSimConfig(**config) if isinstance(config, dict) and config else config)
    HandSimulation(HandModel.mouse(), HandSimConfig(max_speed=(("palm_y", 1.0),)))  # a default of either hand


@pytest.mark.parametrize("kwargs, match", [
    (dict(calibrate="no"), "calibrate"), (dict(calibrate=None), "calibrate"),  # each taken as true / false
    (dict(max_episode_time="5"), "max_episode_time"),  # a TypeError
    (dict(mapping=5), "MappingConfig"), (dict(mapping={}), "MappingConfig"), (dict(hand="x"), "HandSimConfig"),
])
def test_env_rejects_more_bad_arguments(kwargs: dict, match: str) -> None:
    import gymnasium as gym

    with pytest.raises(ValueError, match=match):
        gym.make("DigitEyes/Pointing-v0", sensor="ideal", disable_env_checker=True, **kwargs)


def test_env_rejects_complex_actions_and_bad_seeds() -> None:
    import gymnasium as gym

    env = gym.make("DigitEyes/Pointing-v0", sensor="ideal", disable_env_checker=True)
    for bad in (1.5, -1, "a", True):  # gymnasium's own error.Error (no ValueError); True was seed 1
        with pytest.raises(ValueError, match="seed"):
            env.reset(seed=bad)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="real numbers"):  # the imaginary part dropped with a warning
        env.step(np.zeros(8, complex) + 1j)
    obs, reward, *_ = env.step(np.full(8, np.nan))  # a NaN command moves nothing
    assert np.isfinite(obs).all() and np.isfinite(reward)
    env.close()


@pytest.mark.parametrize("kwargs, match", [
    (dict(latency_seconds=np.nan), "latency_seconds"), (dict(latency_seconds=-1.0), "latency_seconds"),
    (dict(noise_seconds=np.inf), "noise_seconds"), (dict(latency_seconds=2.05), "at least 5 samples"),
    (dict(noise_seconds=1.0), "at least 2 samples"), (dict(episodes=1.5), "episodes"),
])
def test_study_spec_rejects_recordings_its_jobs_cannot_measure(kwargs: dict, match: str) -> None:
    """Each passed and failed every interface job of the study after it started (NaN from round)."""
    from agents.study import StudySpec

    with pytest.raises(ValueError, match=match):
        StudySpec(measures=("interface", "pointing"), **kwargs)
    StudySpec(measures=("pointing",), latency_seconds=2.05)  # only the interface measure records


def test_probes_reject_a_recording_too_short_before_driving() -> None:
    import gymnasium as gym

    from agents.probes import measure_latency, measure_noise

    env = gym.make("DigitEyes/Free-v0", sensor="ideal", disable_env_checker=True)
    with pytest.raises(ValueError, match="latency_seconds"):  # "cannot convert float NaN to integer"
        measure_latency(env, 0, seconds=np.nan)
    with pytest.raises(ValueError, match="at least 5 samples"):  # a zero-size reduction in the correlation
        measure_latency(env, 0, seconds=1.0)
    with pytest.raises(ValueError, match="noise_seconds"):  # OverflowError
        measure_noise(env, 0, seconds=np.inf)
    env.close()


@pytest.mark.parametrize("script, args, match", [
    ("play.py", ["--scripted", "--frames", "2", "--sensor", "ideal", "--key-speed", "nan"], "--key-speed"),
    ("train_user.py", ["--threads", "0"], "--threads must be an integer >= 1"),  # torch's error after args.json
])
def test_scripts_refuse_bad_numbers_before_making_out(script: str, args: list[str], match: str, tmp_path) -> None:
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "out"
    env = {**os.environ, "MUJOCO_GL": "egl", "SDL_VIDEODRIVER": "dummy"}
    proc = subprocess.run([sys.executable, str(root / "scripts" / script), "--out", str(out), *args], cwd=root,
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and match in proc.stderr, proc.stderr[-2000:]
    assert not out.exists()
