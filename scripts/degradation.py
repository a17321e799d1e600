"""Degradation curves of the DigitEyes tracker: how its error grows with image noise and motion.

    python scripts/degradation.py --out out/degradation
    python scripts/degradation.py --out /tmp/deg --rigs mouse --frames 40

Two sweeps per rig, each tracking a rendered smooth sequence from its known start state:

  noise   sensor noise sigma (grey levels) at the default motion;
  motion  inter-frame motion scaled k-fold by taking every k-th frame of one long smooth
          trajectory, at sigma = 2.

Every point records the accuracy (the mouse: RMS of the index fingertip height error; the
full hand: mean fingertip error, and joint-angle RMS), the fraction of frames the tracker
reported lost, and the largest per-frame state change of the truth and of the estimate.
These are curves, not pass/fail thresholds. Results: OUT/degradation.csv (one row per rig
and condition, written as each finishes), OUT/degradation.json, OUT/noise.png, OUT/motion.png.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

import digiteyes_env
from digiteyes_env.motion import smooth_sequence
from tracker import Camera, HandModel, Tracker, TrackerConfig

NOISE_SIGMAS = (0.0, 2.0, 5.0, 10.0, 20.0, 40.0)
MOTION_STEPS = (1, 2, 4, 8, 16)
MOTION_SIGMA = 2.0

MOUSE_MOTION = {"amplitude": 0.25, "palm_amplitude": 0.2}
FULL_MOTION = {"amplitude": 0.12, "palm_amplitude": 0.04, "rotation_amplitude": 0.12}

PRIMARY_METRIC = {"table": "index_tip_height_rms_mm", "free": "tip_mean_mm"}
"""The headline accuracy of each palm kind: the 3D mouse reads the index tip's height."""

FIELDS = (
    "rig", "sweep", "noise_sigma", "motion_step", "frames", "metric", "error",
    "state_rms", "joint_rms_deg", "tip_mean_mm", "index_tip_height_rms_mm",
    "lost_fraction", "first_lost_frame", "residual_rms_median", "true_tips_in_view",
    "true_max_joint_step_deg", "true_max_palm_step_mm", "true_max_palm_turn_deg",
    "est_max_joint_step_deg", "est_max_palm_step_mm", "est_max_palm_turn_deg",
    "track_seconds",
)


def default_motion(model: HandModel) -> dict[str, float]:
    """smooth_sequence amplitudes of the benchmark motion of `model`."""
    return dict(MOUSE_MOTION if model.palm == "table" else FULL_MOTION)


def ground_truth(model: HandModel, n_states: int, seed: int, step: int = 1) -> np.ndarray:
    """`n_states` states of the benchmark motion, every `step`-th one of a smooth trajectory
    (per-frame motion grows `step`-fold), starting at the model's start state."""
    long = smooth_sequence(model, (n_states - 1) * step + 1, seed, **default_motion(model))
    return long[::step]


def _tips(model: HandModel, states: np.ndarray) -> np.ndarray:
    """Fingertip centres (n, n_chains, 3) in `model.chain_names` order."""
    return np.array([list(model.fingertips(q).values()) for q in states])


def tips_in_view(model: HandModel, cameras: Sequence[Camera], states: np.ndarray) -> float:
    """Fraction of (frame, camera, fingertip) whose true tip centre projects inside the image:
    below 1, part of the error is a hand that left the view, not the tracker."""
    tips = _tips(model, states).reshape(-1, 3)
    inside = []
    for cam in cameras:
        u, v = cam.project(tips).T  # NaN (behind the camera) compares False
        inside.append((u >= 0) & (u <= cam.width - 1) & (v >= 0) & (v <= cam.height - 1))
    return float(np.mean(inside))


def accuracy(model: HandModel, truth: np.ndarray, estimate: np.ndarray) -> dict[str, float]:
    """Errors of an estimated sequence against the truth, both (n, n_states).

    state_rms mixes units (m, rad, quaternion components); joint angles are the states after
    the palm's; tip errors are 3D distances of `model.fingertips`."""
    err = estimate - truth
    joints = err[:, model.n_palm_states:]
    tip_err = _tips(model, estimate) - _tips(model, truth)
    index = model.chain_names.index("index")
    return {
        "state_rms": float(np.sqrt(np.mean(err**2))),
        "joint_rms_deg": float(np.degrees(np.sqrt(np.mean(joints**2)))),
        "tip_mean_mm": float(1000 * np.linalg.norm(tip_err, axis=2).mean()),
        "index_tip_height_rms_mm": float(1000 * np.sqrt(np.mean(tip_err[:, index, 1] ** 2))),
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


def run_condition(name: str, truth: np.ndarray, sigma: float, seed: int) -> dict[str, float | int | str]:
    """Render `truth[1:]` with noise `sigma`, track it from `truth[0]`, and measure."""
    rig = digiteyes_env.rig(name, noise_sigma=sigma, seed=seed)
    try:
        images = [rig.render(q) for q in truth[1:]]
    finally:
        rig.close()
    model = rig.model
    estimate, lost, rms, seconds = track(model, rig.cameras, truth[0], images, rig.tracker_config)
    acc = accuracy(model, truth[1:], estimate)
    metric = PRIMARY_METRIC[model.palm]
    finite = rms[np.isfinite(rms)]
    row: dict[str, float | int | str] = {
        "rig": name, "noise_sigma": sigma, "frames": len(images), "metric": metric, "error": acc[metric],
        **acc,
        "lost_fraction": float(lost.mean()),
        "first_lost_frame": int(np.argmax(lost)) + 1 if lost.any() else -1,
        "residual_rms_median": float(np.median(finite)) if len(finite) else float("nan"),
        "true_tips_in_view": tips_in_view(model, rig.cameras, truth[1:]),
        "track_seconds": seconds,
    }
    row.update({f"true_{k}": v for k, v in max_steps(model, truth).items()})
    # The estimate's steps include the first one, from the known start state.
    row.update({f"est_{k}": v for k, v in max_steps(model, np.vstack([truth[:1], estimate])).items()})
    return row


def plot(rows: list[dict], out: Path) -> list[Path]:
    """noise.png and motion.png: error and lost fraction against the swept quantity, a line per rig."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

    written = []
    for sweep, x_key, x_label in (
        ("noise", "noise_sigma", "image noise sigma (grey levels)"),
        ("motion", "true_max_joint_step_deg", "largest true joint step per frame (deg)"),
    ):
        done = [r for r in rows if r["sweep"] == sweep]
        if not done:
            continue
        fig, (ax_err, ax_lost) = plt.subplots(1, 2, figsize=(10, 4))
        for name in dict.fromkeys(r["rig"] for r in done):
            points = sorted((r for r in done if r["rig"] == name), key=lambda r: r[x_key])
            x = [r[x_key] for r in points]
            label = f"{name} ({points[0]['metric']})"
            ax_err.plot(x, [r["error"] for r in points], "o-", label=label)
            ax_lost.plot(x, [r["lost_fraction"] for r in points], "o-", label=name)
            if sweep == "motion":
                for r in points:
                    ax_err.annotate(f"k={r['motion_step']}", (r[x_key], r["error"]), fontsize=7,
                                    textcoords="offset points", xytext=(3, 3))
        for ax in (ax_err, ax_lost):
            ax.set_xlabel(x_label)
            ax.grid(True, which="both", alpha=0.3)
            # sigma = 0 is on the noise axis, so it is linear near zero.
            if sweep == "noise":
                ax.set_xscale("symlog", linthresh=2.0)
                ax.set_xticks(sorted({r[x_key] for r in done}))
            else:
                ax.set_xscale("log")
                ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            ax.xaxis.set_major_formatter(FormatStrFormatter("%g"))
            ax.xaxis.set_minor_formatter(NullFormatter())
        ax_err.set_yscale("log")
        ax_err.set_ylabel("fingertip error (mm)")
        ax_lost.set_ylabel("fraction of frames lost")
        ax_lost.set_ylim(-0.03, 1.03)
        ax_err.legend(fontsize=8)
        condition = f"default motion, {done[0]['frames']} frames" if sweep == "noise" else (
            f"sigma = {MOTION_SIGMA:g}, {done[0]['frames']} frames")
        fig.suptitle(f"DigitEyes tracker: error against {sweep} ({condition})")
        fig.tight_layout()
        path = out / f"{sweep}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def run_rows(jobs: Sequence, run: Callable[[Any], dict], csv_path: Path, fields: Sequence[str],
             report: Callable[[list[dict]], dict], describe: Callable[[Any], str], unit: str,
             postfix: Callable[[dict], dict] | None = None) -> tuple[list[dict], bool]:
    """Run every job with a progress bar, appending each result row to `csv_path` (flushed)
    and rewriting the JSON file next to it with `report(rows)` as each finishes, so results
    survive an interrupted run. Ctrl-C stops early and keeps what finished. Returns (rows,
    interrupted)."""
    rows: list[dict] = []
    json_path = csv_path.with_suffix(".json")
    with open(csv_path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        try:
            with tqdm(jobs, unit=unit) as progress:
                for job in progress:
                    progress.set_description(describe(job))
                    row = run(job)
                    rows.append(row)
                    writer.writerow(row)
                    f.flush()
                    json_path.write_text(json.dumps(report(rows), indent=1))
                    if postfix is not None:
                        progress.set_postfix(postfix(row))
        except KeyboardInterrupt:
            return rows, True
    return rows, False


def csv_list(kind: type, choices: Sequence | None = None) -> Callable[[str], list]:
    """An argparse type: comma-separated values of `kind`, each one of `choices` if given."""
    def parse(text: str) -> list:
        try:
            values = [kind(v) for v in text.split(",") if v.strip()]
        except ValueError as err:
            raise argparse.ArgumentTypeError(f"expected comma-separated {kind.__name__} values, got {text!r}") from err
        bad = [v for v in values if choices is not None and v not in choices]
        if bad or not values:
            raise argparse.ArgumentTypeError(f"choose from {', '.join(map(str, choices or ()))}; got {text!r}")
        return values

    return parse


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True,
                        help="output folder (created); gets degradation.csv/.json, noise.png, motion.png")
    parser.add_argument("--rigs", type=csv_list(str, digiteyes_env.RIG_NAMES),
                        default=",".join(digiteyes_env.RIG_NAMES), help="comma-separated rigs (default: %(default)s)")
    parser.add_argument("--frames", type=int, default=200, help="tracked frames per condition (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the motion and the sensor noise")
    parser.add_argument("--sigmas", type=csv_list(float), default=",".join(f"{v:g}" for v in NOISE_SIGMAS),
                        help="noise sweep, grey levels (default: %(default)s)")
    parser.add_argument("--steps", type=csv_list(int), default=",".join(map(str, MOTION_STEPS)),
                        help=f"motion sweep: take every k-th frame of one trajectory, at sigma {MOTION_SIGMA:g} "
                        "(default: %(default)s)")
    args = parser.parse_args()
    if args.frames < 2:
        parser.error("--frames must be at least 2")
    if min(args.steps) < 1 or min(args.sigmas) < 0:
        parser.error("--steps must be >= 1 and --sigmas >= 0")
    args.out.mkdir(parents=True, exist_ok=True)

    conditions = [(name, "noise", sigma, 1) for name in args.rigs for sigma in args.sigmas]
    conditions += [(name, "motion", MOTION_SIGMA, k) for name in args.rigs for k in args.steps]
    config = {"rigs": args.rigs, "frames": args.frames, "seed": args.seed, "sigmas": args.sigmas,
              "steps": args.steps, "motion_sigma": MOTION_SIGMA, "mouse_motion": MOUSE_MOTION,
              "full_motion": FULL_MOTION}
    def run(condition: tuple) -> dict:
        name, sweep, sigma, k = condition
        truth = ground_truth(digiteyes_env.rig(name).model, args.frames + 1, args.seed, step=k)
        return {"sweep": sweep, "motion_step": k, **run_condition(name, truth, sigma, args.seed)}

    csv_path, json_path = args.out / "degradation.csv", args.out / "degradation.json"
    start = time.perf_counter()
    rows, interrupted = run_rows(  # interrupted: keep and plot what finished
        conditions, run, csv_path, FIELDS, report=lambda rows: {"config": config, "rows": rows},
        describe=lambda c: f"{c[0]} {c[1]} sigma={c[2]:g} k={c[3]}", unit="condition",
        postfix=lambda row: {"error": f"{row['error']:.3g}", "lost": f"{row['lost_fraction']:.2f}"})
    plots = plot(rows, args.out)
    print(f"{'rig':12s} {'sweep':6s} {'sigma':>5s} {'k':>3s} {'step deg':>8s} {'est step':>8s} {'error':>8s}  "
          f"{'metric':26s} {'joint deg':>9s} {'lost':>5s} {'in view':>7s}")
    for r in rows:
        print(f"{r['rig']:12s} {r['sweep']:6s} {r['noise_sigma']:5g} {r['motion_step']:3d} "
              f"{r['true_max_joint_step_deg']:8.2f} {r['est_max_joint_step_deg']:8.2f} {r['error']:8.2f}  "
              f"{r['metric']:26s} {r['joint_rms_deg']:9.2f} {r['lost_fraction']:5.2f} {r['true_tips_in_view']:7.2f}")
    print(f"{len(rows)} of {len(conditions)} conditions in {time.perf_counter() - start:.0f} s"
          + (" (interrupted)" if interrupted else "") + f"; wrote {csv_path}, {json_path}, "
          + ", ".join(map(str, plots)))
    if interrupted:
        raise SystemExit(130)


if __name__ == "__main__":
    main()
