"""Tracker accuracy protocols on rendered sequences with known ground truth: the project's
accuracy bars, the test motions they are measured on, and the degradation sweeps.

One table, shared by ``tests/test_tracker_accuracy.py``, ``scripts/tracker_accuracy.py``,
``scripts/degradation.py`` and ``scripts/bench.py``:

- `MOTIONS`: `smooth_sequence` amplitudes per palm kind (the mouse moves every state by a
  quarter of its range; the full hand every joint by 8% of its range, the palm by 4% of its
  range, turning by up to 0.12 rad), `FRAMES` per palm kind, sensor noise `NOISE_SIGMA`;
- `BARS`: per rig, the metrics a motion must keep at or below;
- `TEST_MOTIONS`: the motion and noise seeds of the test suite's one motion per rig.

The tracker starts from the true start state (as in the paper) with the rig's recommended
settings and sees only the images (`track`). This module renders, so it lives beside the
renderer, not in ``tracker/`` (which never imports ``digiteyes_env``).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from digiteyes_env.motion import finger_separation, smooth_sequence
from digiteyes_env.rigs import rig as make_rig
from tracker import Camera, HandModel, Tracker, TrackerConfig

NOISE_SIGMA = 2.0
"""Camera sensor noise of the accuracy measurements (grey levels)."""
MOTIONS = {
    "table": {"amplitude": 0.25, "palm_amplitude": 0.2},
    "free": {"amplitude": 0.08, "palm_amplitude": 0.04, "rotation_amplitude": 0.12},
}
"""`smooth_sequence` amplitudes per palm kind ("table": the 3D mouse; "free": the full hand):
fractions of each joint's (and the palm translation's) range, the free palm's turn in rad."""
FRAMES = {"table": 500, "free": 180}
"""Frames of an accuracy motion per palm kind."""
BARS = {
    "mouse": {"index_tip_height_rms_mm": 2.0, "palm_rms_mm": 2.0, "abduction_rms_deg": 2.0, "lost_fraction": 0.0},
    "full-stereo": {"joint_rms_deg": 3.0, "tip_mean_mm": 5.0},
    "full-mono": {"joint_rms_deg": 5.0, "tip_mean_mm": 5.0},
}
"""The project's accuracy bars: a motion meets them when every listed metric is at most its bar."""
TEST_MOTIONS = {"mouse": (101, 202), "full-stereo": (303, 404), "full-mono": (1, 606)}
"""(motion seed, image-noise seed) of the test suite's motion per rig; the full-hand ones are
free of self-occlusion (the paper's tracker assumes none)."""
WIDE_MOTIONS = {"full-stereo": 0.16, "full-mono": 0.12}
"""Joint amplitudes (fractions of each joint's range) of the wider full-hand motions, in which
fingers pass over and beside each other (`scripts/tracker_accuracy.py --amplitude`)."""
WIDE_BARS = {"full-stereo": {"joint_rms_deg": 4.0, "tip_mean_mm": 5.0}, "full-mono": {"joint_rms_deg": 5.0}}
"""The occlusion issue's bars on the wider motions: the mean over the motions, overlapping
ones included, at most these."""
WIDE_TEST_MOTIONS = {"full-stereo": (1, 10_001), "full-mono": (2, 10_002)}
"""(motion seed, image-noise seed) of the test suite's wider motion per rig: both overlap
fingers in the image (`finger_separation` < 0)."""
PRIMARY_METRIC = {"table": "index_tip_height_rms_mm", "free": "tip_mean_mm"}
"""The headline accuracy of each palm kind: the 3D mouse reads the index tip's height."""
ACCURACY_FIELDS = (
    "rig", "motion", "seed", "frames", "occlusion_free", "finger_gap_px", "meets_bars",
    "joint_rms_deg", "tip_mean_mm", "index_tip_height_rms_mm", "palm_rms_mm", "abduction_rms_deg",
    "lost_fraction", "track_seconds",
)
"""Columns of a `measure_motion` row."""

NOISE_SIGMAS = (0.0, 2.0, 5.0, 10.0, 20.0, 40.0)
"""The degradation noise sweep (grey levels)."""
MOTION_STEPS = (1, 2, 4, 8, 16)
"""The degradation motion sweep: every k-th frame of one trajectory (k-fold inter-frame motion)."""
MOTION_SIGMA = 2.0
"""Noise of the motion sweep (grey levels)."""
DEGRADATION_FIELDS = (
    "rig", "sweep", "noise_sigma", "motion_step", "frames", "metric", "error",
    "state_rms", "joint_rms_deg", "tip_mean_mm", "index_tip_height_rms_mm",
    "lost_fraction", "first_lost_frame", "residual_rms_median", "true_tips_in_view",
    "true_max_joint_step_deg", "true_max_palm_step_mm", "true_max_palm_turn_deg",
    "est_max_joint_step_deg", "est_max_palm_step_mm", "est_max_palm_turn_deg",
    "track_seconds",
)
"""Columns of a `run_condition` row (with its sweep and step)."""


def ground_truth(model: HandModel, n_states: int, seed: int, step: int = 1) -> np.ndarray:
    """`n_states` states of the accuracy motion of `model` (`MOTIONS`), every `step`-th one of
    a smooth trajectory (per-frame motion grows `step`-fold), from the model's start state."""
    long = smooth_sequence(model, (n_states - 1) * step + 1, seed, **MOTIONS[model.palm])
    return long[::step]


def _tips(model: HandModel, states: np.ndarray) -> np.ndarray:
    """Fingertip centres (n, n_chains, 3) in `model.chain_names` order."""
    return np.array([model.tips(model.forward(q)) for q in states])


def tips_in_view(model: HandModel, cameras: Sequence[Camera], states: np.ndarray) -> float:
    """Fraction of (frame, camera, fingertip) whose true tip centre projects inside the image:
    below 1, part of the error is a hand that left the view, not the tracker."""
    tips = _tips(model, states).reshape(-1, 3)
    inside = []
    for cam in cameras:
        u, v = cam.project(tips).T  # NaN (behind the camera) compares False
        inside.append((u >= 0) & (u <= cam.width - 1) & (v >= 0) & (v <= cam.height - 1))
    return float(np.mean(inside))


def _state_rms(model: HandModel, error: np.ndarray, names: Sequence[str]) -> float:
    """The largest per-state RMS of `error` (n, n_states) over the states `names`."""
    return max(float(np.sqrt(np.mean(error[:, model.state_index(n)] ** 2))) for n in names)


def accuracy(model: HandModel, truth: np.ndarray, estimate: np.ndarray,
             estimate_model: HandModel | None = None) -> dict[str, float]:
    """Errors of an estimated sequence against the truth, both (n, n_states); the truth's
    fingertips from `model`, the estimate's from `estimate_model` (the model the tracker
    used, e.g. a calibrated one; default `model`).

    state_rms mixes units (m, rad, quaternion components); joint angles are the states after
    the palm's; tip errors are 3D distances of the fingertip centres; palm_rms_mm is the
    worse of palm x and z (the mouse) or the palm position's RMS (the full hand);
    abduction_rms_deg the worse abduction (the mouse) or the RMS over all abductions."""
    err = estimate - truth
    joints = err[:, model.n_palm_states:]
    tip_err = _tips(estimate_model or model, estimate) - _tips(model, truth)
    index = model.chain_names.index("index")
    if model.palm == "table":
        palm = 1000 * _state_rms(model, err, ("palm_x", "palm_z"))
        abduction = float(np.degrees(_state_rms(model, err, ("little_abd", "thumb_abd"))))
    else:
        palm = 1000 * float(np.sqrt(np.mean(np.sum(err[:, 4:7] ** 2, axis=1))))
        abd = [model.state_index(n) for n in model.state_names if n.endswith("_abd")]
        abduction = float(np.degrees(np.sqrt(np.mean(err[:, abd] ** 2))))
    return {
        "state_rms": float(np.sqrt(np.mean(err**2))),
        "joint_rms_deg": float(np.degrees(np.sqrt(np.mean(joints**2)))),
        "tip_mean_mm": float(1000 * np.linalg.norm(tip_err, axis=2).mean()),
        "index_tip_height_rms_mm": float(1000 * np.sqrt(np.mean(tip_err[:, index, 1] ** 2))),
        "palm_rms_mm": palm,
        "abduction_rms_deg": abduction,
    }


def max_steps(model: HandModel, states: np.ndarray) -> dict[str, float]:
    """Largest per-frame change of a sequence (n, n_states): of any joint angle (deg), of the
    palm position (mm) and of the palm orientation (deg)."""
    diff = np.diff(states, axis=0)
    joint = np.abs(diff[:, model.n_palm_states:]).max()
    if model.palm == "free":
        move = np.linalg.norm(diff[:, 4:7], axis=1).max()
        dots = np.abs((states[1:, :4] * states[:-1, :4]).sum(axis=1))
        turn = (2 * np.arccos(np.clip(dots, 0.0, 1.0))).max()
    else:
        move = np.linalg.norm(diff[:, 0:2], axis=1).max()
        turn = np.abs(diff[:, 2]).max()
    return {"max_joint_step_deg": float(np.degrees(joint)), "max_palm_step_mm": float(1000 * move),
            "max_palm_turn_deg": float(np.degrees(turn))}


def track(model: HandModel, cameras: Sequence[Camera], q0: np.ndarray, images: Sequence[Sequence[np.ndarray]],
          config: TrackerConfig | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Track pre-rendered frames from the known state q0. Returns the estimates (n, n_states),
    the lost flags (n,), the residual RMS (n,) and the seconds spent in `Tracker.update`."""
    trk = Tracker(model, cameras, q0, config)
    estimates, lost, rms = [], [], []
    start = time.perf_counter()
    for frame in images:
        estimates.append(trk.update(frame))
        assert trk.report is not None
        lost.append(trk.report.lost)
        rms.append(trk.report.residual_rms)
    return np.array(estimates), np.array(lost), np.array(rms), time.perf_counter() - start


def measure_motion(rig_name: str, seed: int, noise_seed: int | None = None, frames: int | None = None,
                   amplitude: float | None = None, motion: int = 0) -> dict:
    """Track one accuracy motion (seed `seed`, `MOTIONS`, `FRAMES`) through rig `rig_name`
    with `NOISE_SIGMA` image noise (seed `noise_seed`, default seed + 10000) and measure it
    against `BARS` (a row of `ACCURACY_FIELDS`). amplitude replaces the motion's joint
    amplitude (a fraction of each joint's range); motion is the row's index label."""
    if rig_name not in BARS:
        raise ValueError(f"unknown rig {rig_name!r}; expected one of {', '.join(BARS)}")
    rig = make_rig(rig_name, noise_sigma=NOISE_SIGMA, seed=seed + 10_000 if noise_seed is None else noise_seed)
    model = rig.model
    amplitudes = MOTIONS[model.palm] | ({} if amplitude is None else {"amplitude": amplitude})
    try:
        truth = smooth_sequence(model, frames or FRAMES[model.palm], seed=seed, **amplitudes)
        gap = min(finger_separation(model, rig.cameras, q) for q in truth[::3])
        images = [rig.render(q) for q in truth]
    finally:
        rig.close()
    estimate, lost, _, seconds = track(model, rig.cameras, truth[0], images, rig.tracker_config)
    acc = accuracy(model, truth, estimate)
    row = {"rig": rig_name, "motion": motion, "seed": seed, "frames": len(truth), "occlusion_free": bool(gap >= 0),
           "finger_gap_px": float(gap), "lost_fraction": float(lost.mean()), "track_seconds": seconds,
           **{k: acc[k] for k in ("joint_rms_deg", "tip_mean_mm", "index_tip_height_rms_mm", "palm_rms_mm",
                                  "abduction_rms_deg")}}
    # NaN (a diverged estimate) fails every bar: `nan <= bar` is False.
    row["meets_bars"] = all(row[k] <= bar for k, bar in BARS[rig_name].items())
    return {k: row[k] for k in ACCURACY_FIELDS}


def summarise_accuracy(rows: Sequence[dict]) -> dict:
    """Per rig, over all its motions (the tracker predicts self-occlusion, so the motions
    that overlap fingers count too): mean, median and worst of each metric, how many motions
    meet the bars, and how many of the occlusion-free ones do."""
    summary = {}
    for name in dict.fromkeys(r["rig"] for r in rows):
        mine = [r for r in rows if r["rig"] == name]
        free = [r for r in mine if r["occlusion_free"]]
        entry: dict = {"motions": len(mine), "meet_bars": sum(bool(r["meets_bars"]) for r in mine),
                       "occlusion_free": len(free),
                       "meet_bars_occlusion_free": sum(bool(r["meets_bars"]) for r in free), "bars": BARS[name]}
        for key in ("joint_rms_deg", "tip_mean_mm", "index_tip_height_rms_mm", "palm_rms_mm",
                    "abduction_rms_deg", "lost_fraction"):
            values = np.array([r[key] for r in mine], dtype=float)
            entry[key] = {"mean": float(values.mean()), "median": float(np.median(values)),
                          "worst": float(values.max())}
        summary[name] = entry
    return summary


def run_condition(rig_name: str, sweep: str, sigma: float, step: int, frames: int, seed: int) -> dict:
    """One degradation point: the accuracy motion of `rig_name` (every `step`-th frame of one
    trajectory, `frames` + 1 states) rendered with noise `sigma`, tracked from its first
    state, measured (a row of `DEGRADATION_FIELDS`)."""
    rig = make_rig(rig_name, noise_sigma=sigma, seed=seed)
    model = rig.model
    truth = ground_truth(model, frames + 1, seed, step=step)
    try:
        images = [rig.render(q) for q in truth[1:]]
    finally:
        rig.close()
    estimate, lost, rms, seconds = track(model, rig.cameras, truth[0], images, rig.tracker_config)
    acc = accuracy(model, truth[1:], estimate)
    metric = PRIMARY_METRIC[model.palm]
    finite = rms[np.isfinite(rms)]
    row: dict = {
        "rig": rig_name, "sweep": sweep, "noise_sigma": sigma, "motion_step": step, "frames": len(images),
        "metric": metric, "error": acc[metric], **acc,
        "lost_fraction": float(lost.mean()),
        "first_lost_frame": int(np.argmax(lost)) + 1 if lost.any() else -1,
        "residual_rms_median": float(np.median(finite)) if len(finite) else float("nan"),
        "true_tips_in_view": tips_in_view(model, rig.cameras, truth[1:]),
        "track_seconds": seconds,
    }
    row.update({f"true_{k}": v for k, v in max_steps(model, truth).items()})
    # The estimate's steps include the first one, from the known start state.
    row.update({f"est_{k}": v for k, v in max_steps(model, np.vstack([truth[:1], estimate])).items()})
    return {k: row[k] for k in DEGRADATION_FIELDS}
