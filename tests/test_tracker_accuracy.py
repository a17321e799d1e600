"""Tracking accuracy on rendered sequences with known ground truth: the project's official
accuracy bars. Sensor noise sigma = 2 grey levels; tracking starts from the true start
state (as in the paper); motions from `digiteyes_env.motion.smooth_sequence`."""

from __future__ import annotations

import functools

import numpy as np
import pytest

import digiteyes_env
from digiteyes_env.motion import finger_separation, smooth_sequence
from tracker import Tracker

NOISE_SIGMA = 2.0

# Mouse rig (paper, section 5: the 3D mouse).
MOUSE_FRAMES = 500
MOUSE_TIP_HEIGHT_RMS_MM = 2.0
MOUSE_PALM_RMS_MM = 2.0
MOUSE_ABDUCTION_RMS_DEG = 2.0

# Full hand, 27 DOF.
FULL_FRAMES = 180
FULL_JOINT_RMS_DEG = {"full-stereo": 3.0, "full-mono": 5.0}
FULL_TIP_MEAN_MM = 5.0
FULL_MOTION = {"amplitude": 0.08, "palm_amplitude": 0.04, "rotation_amplitude": 0.12}
"""`smooth_sequence` amplitudes: every joint swings by 8% of its range, the palm translates
by 4% of its range and turns by up to 0.12 rad."""


def _track(rig_name: str, seq: np.ndarray, seed: int) -> tuple[np.ndarray, list]:
    """Render `seq` through the rig with sensor noise and track it from seq[0]."""
    r = digiteyes_env.rig(rig_name, noise_sigma=NOISE_SIGMA, seed=seed)
    try:
        trk = Tracker(r.model, r.cameras, seq[0], r.tracker_config)  # the rig's recommended settings
        estimates, reports = [], []
        for q in seq:
            estimates.append(trk.update(r.render(q)))
            reports.append(trk.report)
    finally:
        r.close()
    return np.array(estimates), reports


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


@functools.cache
def _mouse_run() -> dict:
    model = digiteyes_env.rig("mouse").model
    seq = smooth_sequence(model, MOUSE_FRAMES, seed=101, amplitude=0.25, palm_amplitude=0.2)
    est, reports = _track("mouse", seq, seed=202)
    lost = [i for i, rep in enumerate(reports) if rep.lost]
    tip_true = np.array([model.fingertips(q)["index"][1] for q in seq])
    tip_est = np.array([model.fingertips(q)["index"][1] for q in est])
    palm = {n: 1000 * _rms(est[:, model.state_index(n)] - seq[:, model.state_index(n)]) for n in ("palm_x", "palm_z")}
    abd = {
        n: float(np.degrees(_rms(est[:, model.state_index(n)] - seq[:, model.state_index(n)])))
        for n in ("little_abd", "thumb_abd")
    }
    run = {"finite": bool(np.isfinite(est).all()), "lost": lost, "tip_rms_mm": 1000 * _rms(tip_est - tip_true),
           "palm": palm, "abd": abd}
    run["summary"] = (
        f"mouse {MOUSE_FRAMES} frames: lost {len(lost)} (first {lost[:5]}), index tip height RMS "
        f"{run['tip_rms_mm']:.2f} mm, palm RMS x {palm['palm_x']:.2f} mm z {palm['palm_z']:.2f} mm, abduction RMS "
        f"little {abd['little_abd']:.2f} deg thumb {abd['thumb_abd']:.2f} deg"
    )
    print(run["summary"])
    return run


@pytest.mark.slow
def test_mouse_no_frame_lost() -> None:
    run = _mouse_run()
    assert run["finite"] and not run["lost"], run["summary"]


@pytest.mark.slow
def test_mouse_index_tip_height() -> None:
    run = _mouse_run()
    assert run["tip_rms_mm"] <= MOUSE_TIP_HEIGHT_RMS_MM, run["summary"]


@pytest.mark.slow
def test_mouse_palm_position() -> None:
    run = _mouse_run()
    for name, value in run["palm"].items():
        assert value <= MOUSE_PALM_RMS_MM, f"{name}: {run['summary']}"


@pytest.mark.slow
def test_mouse_abduction() -> None:
    run = _mouse_run()
    for name, value in run["abd"].items():
        assert value <= MOUSE_ABDUCTION_RMS_DEG, f"{name}: {run['summary']}"


@functools.cache
def _full_run(rig_name: str) -> dict:
    # A motion without self-occlusion (the paper's tracker assumes none), checked below;
    # `scripts/tracker_accuracy.py` measures the same on many motions.
    seq_seed, noise_seed = {"full-stereo": (303, 404), "full-mono": (1, 606)}[rig_name]
    r = digiteyes_env.rig(rig_name)
    model = r.model
    seq = smooth_sequence(model, FULL_FRAMES, seed=seq_seed, **FULL_MOTION)
    gaps = [finger_separation(model, r.cameras, q) for q in seq[::3]]
    assert min(gaps) >= 0, f"test motion has self-occlusion (finger gap {min(gaps):.1f} px)"
    est, reports = _track(rig_name, seq, seed=noise_seed)
    joints = slice(7, 28)
    names = model.state_names[joints]
    assert len(names) == 21 and not any(n.startswith("palm_") for n in names)
    joint_rms_deg = float(np.degrees(_rms(est[:, joints] - seq[:, joints])))
    per_joint = np.degrees(np.sqrt(np.mean((est[:, joints] - seq[:, joints]) ** 2, axis=0)))
    worst = np.argsort(per_joint)[::-1][:3]
    tip_errors = np.array(
        [
            [
                np.linalg.norm(a - b)
                for a, b in zip(model.tips(model.forward(qt)), model.tips(model.forward(qe)), strict=True)
            ]
            for qt, qe in zip(seq, est, strict=True)
        ]
    )
    tip_mean_mm = 1000 * float(tip_errors.mean())
    lost = sum(rep.lost for rep in reports)
    summary = (
        f"{rig_name} {FULL_FRAMES} frames: joint RMS {joint_rms_deg:.2f} deg (worst "
        + ", ".join(f"{model.state_names[7 + i]} {per_joint[i]:.1f}" for i in worst)
        + f"), mean fingertip error {tip_mean_mm:.2f} mm (final frame {1000 * tip_errors[-1].mean():.1f} mm), "
        f"lost {lost} frames"
    )
    print(summary)
    return {"finite": bool(np.isfinite(est).all()), "joint_rms_deg": joint_rms_deg, "tip_mean_mm": tip_mean_mm,
            "summary": summary}


@pytest.mark.slow
@pytest.mark.parametrize("rig_name", ["full-stereo", "full-mono"])
def test_full_hand_estimates_are_finite(rig_name: str) -> None:
    run = _full_run(rig_name)
    assert run["finite"], run["summary"]


@pytest.mark.slow
@pytest.mark.parametrize("rig_name", ["full-stereo", "full-mono"])
def test_full_hand_joint_angles(rig_name: str) -> None:
    run = _full_run(rig_name)
    assert run["joint_rms_deg"] <= FULL_JOINT_RMS_DEG[rig_name], run["summary"]


@pytest.mark.slow
@pytest.mark.parametrize("rig_name", ["full-stereo", "full-mono"])
def test_full_hand_fingertips(rig_name: str) -> None:
    run = _full_run(rig_name)
    assert run["tip_mean_mm"] <= FULL_TIP_MEAN_MM, run["summary"]
