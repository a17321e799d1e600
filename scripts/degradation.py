"""Degradation curves of the DigitEyes tracker: how its error grows with image noise, motion
and hand speed at each camera rate.

    python scripts/degradation.py --out out/degradation
    python scripts/degradation.py --out /tmp/deg --rigs mouse --frames 40 --sweeps noise,motion
    python scripts/degradation.py --out out/speed --sweeps speed --camera-hz 10,30,60,120

Three sweeps, each tracking rendered frames from the known start state:

  noise   sensor noise sigma (grey levels) at the default motion, per rig;
  motion  inter-frame motion scaled k-fold by taking every k-th frame of one long smooth
          trajectory, at sigma = 2, per rig;
  speed   the mouse rig's palm-and-index reach (`digiteyes_env.stress.SPEED_MOTION`) at
          peak hand speeds v (m/s; the index turns 10 rad/s per m/s) seen by a camera at
          f Hz (--camera-hz), so v / f per frame; a point is tracked when the index tip
          height RMS is <= 2 mm with no frame lost. Reports the largest speed tracked at
          each rate (with every slower one) and writes OUT/speed.csv, OUT/speed.json and
          OUT/speed.png (error against hand speed, a line per camera rate).

Every point records the accuracy (the mouse: RMS of the index fingertip height error; the
full hand: mean fingertip error, and joint-angle RMS), the fraction of frames the tracker
reported lost, and the largest per-frame state change of the truth and of the estimate.
These are curves, not pass/fail thresholds. Results: OUT/degradation.csv (one row per rig
and condition, written as each finishes), OUT/degradation.json, OUT/noise.png, OUT/motion.png.

Then the recovery times (``--recovery N`` runs per kind and rig, 0 to skip): the hand leaves
the view and comes back elsewhere (every rig), or 20 blank, white or noise frames replace
it; the frames from its return until the estimate is within 2 mm (index tip height and palm)
and stays so for 3 frames: OUT/recovery.csv, OUT/recovery.json (the distribution per kind),
OUT/recovery.png.

Then the acquisition from no start state (``--acquisition N`` poses per rig, 0 to skip): N
random static poses within the limits with the hand in view, each held 5 frames and tracked
by a new tracker started with no state (``q0=None``) and, for the ceiling of what the fit
holds, at the true state: OUT/acquisition.csv, OUT/acquisition.json (the fraction within
2 mm at the 5th frame per rig and start).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path

import digiteyes_env
from agents.engine import run_rows
from digiteyes_env.accuracy import (
    DEGRADATION_FIELDS,
    MOTION_SIGMA,
    MOTION_STEPS,
    MOTIONS,
    NOISE_SIGMA,
    NOISE_SIGMAS,
    run_condition,
)
from digiteyes_env.cli import (
    choice,
    comma_separated,
    non_negative,
    out_dir,
    output_folder,
    positive,
    rig_name,
    rng_seed,
)
from digiteyes_env.hard_cases import (
    ACQUISITION_FIELDS,
    RECOVERY_FIELDS,
    RECOVERY_KINDS,
    acquire_pose,
    run_recovery,
    static_poses,
    summarise_acquisition,
    summarise_recovery,
)
from digiteyes_env.stress import CAMERA_RATES, FAST_BARS, HAND_SPEEDS, SPEED_FIELDS, largest_tracked, speed_condition

SWEEPS = ("noise", "motion", "speed")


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


def plot_speed(rows: list[dict], out: Path) -> Path:
    """speed.png: index tip height RMS against peak palm speed, a line per camera rate, the
    tracked bar drawn; points beyond the bar or with lost frames are open circles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for hz in sorted({r["camera_hz"] for r in rows}):
        points = sorted((r for r in rows if r["camera_hz"] == hz and r["frames"] > 0),
                        key=lambda r: r["palm_speed_m_s"])
        if not points:
            continue
        x = [r["palm_speed_m_s"] for r in points]
        y = [max(r["index_tip_height_rms_mm"], 1e-2) for r in points]
        line, = ax.plot(x, y, "-", label=f"{hz:g} Hz")
        ax.plot([p for p, r in zip(x, points, strict=True) if r["tracked"]],
                [v for v, r in zip(y, points, strict=True) if r["tracked"]], "o", color=line.get_color())
        ax.plot([p for p, r in zip(x, points, strict=True) if not r["tracked"]],
                [v for v, r in zip(y, points, strict=True) if not r["tracked"]], "o", mfc="none",
                color=line.get_color())
    ax.axhline(FAST_BARS["index_tip_height_rms_mm"], color="k", ls=":", lw=1, label="tracked bar")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("peak palm speed (m/s); the index turns 10 rad/s per m/s")
    ax.set_ylabel("index tip height RMS (mm)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Mouse rig: error against hand speed per camera rate (open: not tracked)")
    fig.tight_layout()
    path = out / "speed.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_speed(args: argparse.Namespace) -> tuple[list[dict], bool]:
    """The speed sweep: one row per camera rate and hand speed, written as each finishes."""
    jobs = [(hz, v) for hz in args.camera_hz for v in args.speeds]
    config = {"camera_hz": args.camera_hz, "speeds_m_s": args.speeds, "seed": args.seed, "bars": FAST_BARS}
    rows, interrupted = run_rows(
        jobs, lambda job: speed_condition(job[0], job[1], args.seed), args.out / "speed.csv", SPEED_FIELDS,
        report=lambda rows: {"config": config, "largest_tracked": largest_tracked(rows), "rows": rows},
        describe=lambda job: f"{job[0]:g} Hz, {job[1]:g} m/s", unit="condition",
        postfix=lambda row: {"tip mm": f"{row['index_tip_height_rms_mm']:.3g}", "tracked": row["tracked"]})
    path = plot_speed(rows, args.out)
    print(f"{'camera Hz':>9s} {'palm m/s':>8s} {'mm/frame':>8s} {'tip h mm':>8s} {'lost':>5s} tracked")
    for r in rows:
        print(f"{r['camera_hz']:9g} {r['palm_speed_m_s']:8g} {r['palm_step_mm']:8.1f} "
              f"{r['index_tip_height_rms_mm']:8.2f} {r['lost_fraction']:5.2f} {'yes' if r['tracked'] else 'no'}")
    for hz, best in largest_tracked(rows).items():
        print(f"largest tracked at {hz:g} Hz: palm {best['palm_speed_m_s']:g} m/s, index "
              f"{best['index_speed_rad_s']:g} rad/s")
    print(f"wrote {args.out / 'speed.csv'}, {args.out / 'speed.json'}, {path}")
    return rows, interrupted


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=out_dir, required=True,
                        help="output folder (created); gets degradation.csv/.json, noise.png, motion.png")
    parser.add_argument("--rigs", type=comma_separated(rig_name),
                        default=",".join(digiteyes_env.RIG_NAMES), help="comma-separated rigs (default: %(default)s)")
    parser.add_argument("--frames", type=int, default=200, help="tracked frames per condition (default: %(default)s)")
    parser.add_argument("--seed", type=rng_seed, default=0, help="seed of the motion and the sensor noise")
    parser.add_argument("--sigmas", type=comma_separated(non_negative),
                        default=",".join(f"{v:g}" for v in NOISE_SIGMAS),
                        help="noise sweep, grey levels (default: %(default)s)")
    parser.add_argument("--steps", type=comma_separated(int), default=",".join(map(str, MOTION_STEPS)),
                        help=f"motion sweep: take every k-th frame of one trajectory, at sigma {MOTION_SIGMA:g} "
                        "(default: %(default)s)")
    parser.add_argument("--sweeps", type=comma_separated(lambda v: choice(v, SWEEPS, "sweep")),
                        default=",".join(SWEEPS), help="sweeps to run (default: %(default)s)")
    parser.add_argument("--camera-hz", type=comma_separated(positive),
                        default=",".join(f"{v:g}" for v in CAMERA_RATES),
                        help="speed sweep: camera rates, Hz (default: %(default)s)")
    parser.add_argument("--speeds", type=comma_separated(positive),
                        default=",".join(f"{v:g}" for v in HAND_SPEEDS),
                        help="speed sweep: peak palm speeds, m/s (default: %(default)s)")
    parser.add_argument("--recovery", type=int, default=10,
                        help="recovery runs per kind and rig (seeds seed .. seed + N - 1; 0: skip; "
                        "default: %(default)s)")
    parser.add_argument("--acquisition", type=int, default=10,
                        help="static poses per rig found from no start state (and held from the truth; "
                        "0: skip; default: %(default)s)")
    args = parser.parse_args()
    if args.recovery < 0 or args.acquisition < 0:
        parser.error("--recovery and --acquisition must be >= 0")
    if args.frames < 2:
        parser.error("--frames must be at least 2")
    if min(args.steps) < 1:
        parser.error("--steps must be >= 1")
    with output_folder(args.out):  # a run that fails before writing leaves no folder
        conditions = [(name, "noise", sigma, 1) for name in args.rigs for sigma in args.sigmas
                      if "noise" in args.sweeps]
        conditions += [(name, "motion", MOTION_SIGMA, k) for name in args.rigs for k in args.steps
                       if "motion" in args.sweeps]
        config = {"rigs": args.rigs, "frames": args.frames, "seed": args.seed, "sigmas": args.sigmas,
                  "steps": args.steps, "motion_sigma": MOTION_SIGMA, "motions": MOTIONS}

        def run(condition: tuple) -> dict:
            name, sweep, sigma, k = condition
            return run_condition(name, sweep, sigma, k, args.frames, args.seed)

        if "speed" in args.sweeps:
            _, interrupted = run_speed(args)
            if interrupted:
                raise SystemExit(130)
        if conditions:  # not with the speed sweep alone; the recovery and acquisition follow either way
            sweep(args, conditions, run, config)
        if args.recovery:
            recover(args, config)
        if args.acquisition:
            acquire(args, config)


def sweep(args: argparse.Namespace, conditions: list[tuple], run: Callable[[tuple], dict], config: dict
          ) -> None:
    """The noise and motion conditions, written as they finish, plotted and printed."""
    csv_path, json_path = args.out / "degradation.csv", args.out / "degradation.json"
    start = time.perf_counter()
    rows, interrupted = run_rows(  # interrupted: keep and plot what finished
        conditions, run, csv_path, DEGRADATION_FIELDS, report=lambda rows: {"config": config, "rows": rows},
        describe=lambda c: f"{c[0]} {c[1]} sigma={c[2]:g} k={c[3]}", unit="condition",
        postfix=lambda row: {"error": f"{row['error']:.3g}", "lost": f"{row['lost_fraction']:.2f}"})
    plots = plot(rows, args.out)
    print(f"{'rig':12s} {'sweep':6s} {'sigma':>5s} {'k':>3s} {'step deg':>8s} {'est step':>8s} {'error':>8s}  "
          f"{'metric':26s} {'joint deg':>9s} {'lost':>5s} {'in view':>7s}")
    for r in rows:
        print(f"{r['rig']:12s} {r['sweep']:6s} {r['noise_sigma']:5g} {r['motion_step']:3d} "
              f"{r['true_max_joint_step_deg']:8.2f} {r['est_max_joint_step_deg']:8.2f} {r['error']:8.2f}  "
              f"{r['metric']:26s} {r['joint_rms_deg']:9.2f} {r['lost_fraction']:5.2f} "
              f"{r['true_tips_in_view']:7.2f}")
    print(f"{len(rows)} of {len(conditions)} conditions in {time.perf_counter() - start:.0f} s"
          + (" (interrupted)" if interrupted else "") + f"; wrote {csv_path}, {json_path}, "
          + ", ".join(map(str, plots)))
    if interrupted:
        raise SystemExit(130)


def recover(args: argparse.Namespace, config: dict) -> None:
    """The recovery-time runs, written as they finish, and their distribution."""
    jobs = [(name, kind, args.seed + i) for name in args.rigs
            for kind in RECOVERY_KINDS
            for i in range(args.recovery)]
    csv_path = args.out / "recovery.csv"
    rows, interrupted = run_rows(
        jobs, lambda job: run_recovery(*job), csv_path, RECOVERY_FIELDS,
        report=lambda rows: {"config": config, "summary": summarise_recovery(rows), "rows": rows},
        describe=lambda j: f"{j[0]} {j[1]} seed={j[2]}", unit="run",
        postfix=lambda row: {"frames": row["recovery_frames"]})
    summary = summarise_recovery(rows)
    plot_recovery(summary, args.out / "recovery.png")
    print(f"{'rig and kind':24s} {'runs':>4s} {'median':>6s} {'worst':>5s} {'recovered':>9s} {'within 5':>8s}  "
          "distribution (frames: runs; -1 never)")
    for key, s in summary.items():
        median = "-" if s["median"] is None else f"{s['median']:.0f}"
        worst = "-" if s["worst"] is None else str(s["worst"])
        print(f"{key:24s} {s['runs']:4d} {median:>6s} {worst:>5s} {s['recovered_fraction']:9.2f} "
              f"{s['within_5_fraction']:8.2f}  {s['distribution']}")
    print(f"wrote {csv_path}, {csv_path.with_suffix('.json')}, {args.out / 'recovery.png'}")
    if interrupted:
        raise SystemExit(130)


def acquire(args: argparse.Namespace, config: dict) -> None:
    """The acquisition runs (q0=None and from the truth on the same poses), written as they finish."""
    rigs = {name: digiteyes_env.rig(name, noise_sigma=NOISE_SIGMA, seed=args.seed + 30_000) for name in args.rigs}
    try:
        poses = {name: static_poses(rig, args.acquisition, args.seed) for name, rig in rigs.items()}
        # Each pose rendered once (one noise draw) for both starts.
        images = {(name, k): rigs[name].render(q) for name in args.rigs for k, q in enumerate(poses[name])}
        jobs = [(name, start, k) for name in args.rigs for start in ("none", "truth") for k in range(args.acquisition)]
        csv_path = args.out / "acquisition.csv"
        rows, interrupted = run_rows(
            jobs, lambda j: acquire_pose(rigs[j[0]], poses[j[0]][j[2]], j[1], pose=j[2], seed=args.seed,
                                         images=images[j[0], j[2]]),
            csv_path, ACQUISITION_FIELDS,
            report=lambda rows: {"config": config, "summary": summarise_acquisition(rows), "rows": rows},
            describe=lambda j: f"{j[0]} from {j[1]} pose {j[2]}", unit="pose",
            postfix=lambda row: {"good": row["good"]})
    finally:
        for rig in rigs.values():
            rig.close()
    print(f"{'rig and start':24s} {'poses':>5s} {'good':>4s} {'median mm':>9s} {'worst mm':>8s} {'s/frame':>7s}")
    for key, s in summarise_acquisition(rows).items():
        print(f"{key:24s} {s['poses']:5d} {s['good']:4d} {s['median_mm']:9.1f} {s['worst_mm']:8.1f} "
              f"{s['seconds_per_frame']:7.3f}")
    print(f"wrote {csv_path}, {csv_path.with_suffix('.json')}")
    if interrupted:
        raise SystemExit(130)


def plot_recovery(summary: dict, path: Path) -> None:
    """Bars of the recovery-frame distribution, one group per rig and kind."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    keys = list(summary)
    width = 0.8 / max(len(keys), 1)
    for i, key in enumerate(keys):
        dist = summary[key]["distribution"]
        ax.bar([v + (i - len(keys) / 2) * width for v in dist], list(dist.values()), width, label=key)
    ax.set_xlabel("frames from the hand's return to within 2 mm (-1: never)")
    ax.set_ylabel("runs")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
