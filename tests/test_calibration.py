"""Calibration from images: the gesture, the batch fit of the shape on rendered hidden hands,
failure on images without the gesture, and the envs' hand_shape / calibrate options."""

from __future__ import annotations

import functools
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import digiteyes_env  # noqa: F401  (registers the envs)
from digiteyes_env import rig as make_rig
from digiteyes_env.hand_shapes import BAR_HANDS, CPU_BAR_S, LINK_RMS_BAR, link_error, measure_hand
from digiteyes_env.motion import finger_separation, table_clearance
from tracker import HandModel, HandShape
from tracker.calibration import CALIBRATION_FRAMES, CalibrationConfig, calibrate, calibration_motion, link_groups

NOISE_SIGMA = 2.0


@functools.cache
def _calibrated(rig_name: str, shape: HandShape, seed: int) -> tuple[HandModel, HandModel]:
    """(true model, calibrated model) for a hidden hand `shape` seen by `rig_name`."""
    make = HandModel.mouse if rig_name == "mouse" else HandModel.full
    nominal, true = make(), make(shape=shape)
    r = make_rig(rig_name, model=true, noise_sigma=NOISE_SIGMA, seed=seed)
    try:
        q0 = nominal.start_state()
        frames = [r.render(q) for q in calibration_motion(nominal, CALIBRATION_FRAMES, q0)]
        return true, calibrate(nominal, r.cameras, frames, q0, r.calibration_config)
    finally:
        r.close()


@pytest.mark.parametrize("name", ["mouse", "full"])
def test_gesture_moves_every_finger_within_limits_and_above_the_table(name: str) -> None:
    model = HandModel.mouse() if name == "mouse" else HandModel.full()
    states = calibration_motion(model, CALIBRATION_FRAMES)
    assert states.shape == (CALIBRATION_FRAMES, model.n_states)
    np.testing.assert_array_equal(states[0], model.start_state())
    assert np.all(states >= model.lower) and np.all(states <= model.upper)
    moved = np.ptp(states, axis=0) > 0.03  # the index abducts by half its 0.07 rad of room
    for name_, m in zip(model.state_names, moved, strict=True):
        if not name_.startswith("palm_"):
            assert m, f"{name_} does not move in the gesture"
    assert min(table_clearance(model, q) for q in states) >= -1e-9
    with pytest.raises(ValueError, match="n_frames"):
        calibration_motion(model, 3)


def test_link_groups_join_links_without_a_joint_between() -> None:
    mouse = HandModel.mouse()
    named = [[mouse.link_names[i] for i in g] for g in link_groups(mouse)]
    assert ["little_proximal", "little_middle", "little_distal"] in named
    assert ["thumb_proximal", "thumb_distal"] in named
    assert ["index_middle"] in named
    assert all(len(g) == 1 for g in link_groups(HandModel.full()))


def test_mouse_gesture_keeps_fingers_apart() -> None:
    r = make_rig("mouse")
    states = calibration_motion(r.model, CALIBRATION_FRAMES)
    assert min(finger_separation(r.model, r.cameras, q) for q in states[::2]) > 0


@pytest.mark.parametrize("rig_name, hand", [
    ("mouse", "female p5"), ("mouse", "male p95"), ("mouse", "index_middle x0.9"),
    ("mouse", "little_distal x1.1"), ("mouse", "thumb_distal x0.9"),
    pytest.param("full-stereo", "male p95", marks=pytest.mark.slow),
    pytest.param("full-stereo", "index_proximal x1.1", marks=pytest.mark.slow),
    pytest.param("full-mono", "male p95", marks=pytest.mark.slow),
])
def test_calibration_meets_the_link_bar(rig_name: str, hand: str) -> None:
    shape = BAR_HANDS[hand]
    true, calibrated = _calibrated(rig_name, shape, seed=11)
    report = calibrated.calibration
    assert report.success, report.reason
    error = link_error(calibrated, true)
    nominal = HandModel.mouse() if rig_name == "mouse" else HandModel.full()
    assert error <= LINK_RMS_BAR, f"link RMS error {error:.2%} (uncalibrated {link_error(nominal, true):.2%})"
    assert abs(report.shape.hand_length / shape.hand_length - 1) < 0.03
    assert report.cpu_seconds <= CPU_BAR_S


@pytest.mark.slow
@pytest.mark.parametrize("rig_name, hand", [("mouse", "male p95"), ("full-stereo", "female p5"),
                                            ("full-mono", "female p5")])
def test_tracking_with_the_calibrated_hand_meets_the_tracker_bars(rig_name: str, hand: str) -> None:
    """The rig's test motion of a hidden hand tracked with the calibrated model meets the
    tracker's bars (`digiteyes_env.accuracy.BARS`); with the nominal model the mouse's misses
    them (`scripts/hand_sensitivity.py --hands bars` measures every BAR_HANDS hand both ways)."""
    calibrated = measure_hand(rig_name, hand, BAR_HANDS[hand], calibrated=True)
    assert calibrated["calibration_success"] and calibrated["meets_bars"], calibrated
    if rig_name == "mouse":
        uncalibrated = measure_hand(rig_name, hand, BAR_HANDS[hand], calibrated=False)
        assert not uncalibrated["meets_bars"], uncalibrated


def test_mouse_calibration_follows_an_imperfect_user() -> None:
    """The user bends 20% less than instructed and starts two frames late: the states are
    estimated from the images (the instructed gesture is only the initial guess), and the
    shape still comes out within the bar."""
    nominal, true = HandModel.mouse(), HandModel.mouse(shape=BAR_HANDS["male p95"])
    r = make_rig("mouse", model=true, noise_sigma=NOISE_SIGMA, seed=5)
    try:
        q0 = nominal.start_state()
        instructed = calibration_motion(nominal, CALIBRATION_FRAMES, q0)
        performed = q0 + 0.8 * (instructed - q0)
        performed = np.concatenate([performed[:1], performed[:1], performed[:-2]])
        calibrated = calibrate(nominal, r.cameras, [r.render(q) for q in performed], q0, r.calibration_config)
    finally:
        r.close()
    report = calibrated.calibration
    assert report.success, report.reason
    assert link_error(calibrated, true) <= LINK_RMS_BAR
    joints = slice(nominal.n_palm_states, None)
    estimate_error = np.sqrt(np.mean((report.states[:, joints] - performed[:, joints]) ** 2))
    deviation = np.sqrt(np.mean((instructed[:, joints] - performed[:, joints]) ** 2))
    assert estimate_error < 0.5 * deviation, (estimate_error, deviation)  # the images, not the instruction


def test_calibration_without_the_gesture_fails_and_returns_nominal() -> None:
    nominal = HandModel.mouse()
    r = make_rig("mouse", model=HandModel.mouse(shape=HandShape(hand_length=0.2)), noise_sigma=NOISE_SIGMA, seed=3)
    try:
        q0 = nominal.start_state()
        still = [r.render(q0) for _ in range(CALIBRATION_FRAMES)]  # the user never moved
        blank = [[np.full_like(im, 40) for im in frame] for frame in still]  # no hand at all
        for frames in (still, blank):
            result = calibrate(nominal, r.cameras, frames, q0, r.calibration_config)
            assert not result.calibration.success
            assert result.calibration.reason
            np.testing.assert_array_equal(result.link_lengths, nominal.link_lengths)
            assert result.shape == nominal.shape
    finally:
        r.close()


def test_calibrate_bad_input() -> None:
    nominal = HandModel.mouse()
    r = make_rig("mouse")
    q0 = nominal.start_state()
    frames = [r.render(q0)] * 12
    with pytest.raises(ValueError, match="at least 10 frames"):
        calibrate(nominal, r.cameras, frames[:5], q0)
    with pytest.raises(ValueError, match="image"):
        calibrate(nominal, r.cameras, [[np.zeros((5, 5), np.uint8)]] * 12, q0)
    with pytest.raises(ValueError, match="shape"):
        calibrate(nominal, r.cameras, frames, q0[:3])
    with pytest.raises(ValueError, match="steps"):
        CalibrationConfig(steps=0)
    with pytest.raises(ValueError, match="groups"):
        CalibrationConfig(groups="knuckles")
    r.close()


# ---------------------------------------------------------------------- the envs
def test_env_hand_shape_options() -> None:
    with pytest.raises(ValueError, match="hand_shape"):
        gym.make("DigitEyes/Free-v0", hand_shape="giant")
    env = gym.make("DigitEyes/Free-v0", hand_shape="population", calibrate=False)
    shapes = [env.reset(seed=s)[1]["hand_shape"] for s in (1, 1, 2)]
    assert shapes[0] == shapes[1] != shapes[2]
    _, info = env.reset(seed=1)
    assert info["calibration"] is None
    assert env.unwrapped.tracker_model.shape == HandShape()  # uncalibrated: the nominal hand
    assert env.unwrapped.model.shape.hand_length == shapes[0]["hand_length"]
    *_, step_info = env.step(np.zeros(8, np.float32))
    assert step_info["hand_shape"] == shapes[0]
    env.close()
    fixed = HandShape(hand_length=0.2, hand_breadth=0.085)
    env = gym.make("DigitEyes/Free-v0", hand_shape=fixed, calibrate=False)
    assert env.reset(seed=0)[1]["hand_shape"] == fixed.as_dict()
    env.close()


def test_env_population_calibrates_at_reset() -> None:
    env = gym.make("DigitEyes/Pointing-v0", hand_shape="population")
    _, info = env.reset(seed=4)
    calibration = info["calibration"]
    assert calibration["success"], calibration["reason"]
    assert calibration["link_error"] <= LINK_RMS_BAR
    assert env.unwrapped.tracker_model.shape != HandShape()
    for _ in range(10):
        *_, info = env.step(np.zeros(8, np.float32))
    assert not info["lost"]
    env.close()


def test_hand_sensitivity_script_writes_the_table(tmp_path: Path) -> None:
    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "hands"
    done = subprocess.run([sys.executable, str(root / "scripts" / "hand_sensitivity.py"), "--out", str(out),
                           "--rigs", "mouse", "--only", "nominal,whole hand x1.1", "--frames", "20"],
                          cwd=root, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    table = (out / "sensitivity.md").read_text()
    assert "| whole hand x1.1 |" in table and "mouse: tip height RMS" in table
    lines = (out / "hands.csv").read_text().splitlines()
    assert len(lines) == 1 + 4  # header, two hands x (nominal model, calibrated)


def test_simulate_script_takes_population_hands(tmp_path: Path) -> None:
    import json

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "sim"
    done = subprocess.run([sys.executable, str(root / "scripts" / "simulate.py"), "--out", str(out),
                           "--hands", "population", "--trials", "2"], cwd=root, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads((out / "summary.json").read_text())["hands"] == "population"
    bad = subprocess.run([sys.executable, str(root / "scripts" / "simulate.py"), "--out", str(tmp_path / "x"),
                          "--hands", "giant"], cwd=root, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "nominal, population" in bad.stderr
