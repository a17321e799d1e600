"""Pointing studies with a simulated user: ISO 9241-411 style 3D pointing, Fitts analysis.

    python scripts/simulate.py --out out/simulate                          # human model, tracker
    python scripts/simulate.py --out /tmp/sim --sensor ideal --trials 540  # the ISO bars (README)
    python scripts/simulate.py --out /tmp/sim --sensor ideal --processing-delay 0.225 --camera-hz 60
    python scripts/simulate.py --out /tmp/sim --distances 0.05,0.1,0.2 --radii 0.01,0.03
    python scripts/simulate.py --out /tmp/sim --user learned --model runs/user.zip

Runs DigitEyes/Pointing-v0 episodes (every distance × radius condition in shuffled blocks;
targets at the condition's distance in a random 3D direction) with the human motor model
(``--user human``, the default: `agents.human.HumanUser` with the body and eyes of
`agents.motor.HumanBody`), the older scripted user (``scripted``: `agents.scripted.ScriptedUser`,
sensor-paced) or a learned one (`agents.learned.LearnedUser.load(path, env)`), until --trials
trials are done. Clocks: --control-hz (control and display, default 60) and --camera-hz
(default 10, the paper's), independent.

Written under --out:

- trials.csv: one row per trial, appended as trials finish (an interrupted run keeps them):
  condition, start, target and selection points, movement time, hit, timeout, the user's
  submovements (scripted), the tracker's lost steps;
- summary.json: the Fitts / ISO 9241-411 analysis (`tasks.metrics.fitts_analysis`: effective
  width We = 4.133·SD of the endpoints along the task axis, IDe = log2(De/We + 1),
  throughput TP = IDe/MT, the mean of the per-condition TPs; a condition needs two trials for
  its SD, so with fewer trials than twice the conditions the throughput is n/a), error rate,
  movement time, the regressions MT = a + b·ID (nominal and effective, with R²), the run's
  settings and time;
- mt_vs_ide.png: mean MT of each condition against IDe (and nominal ID), with the fits.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

import digiteyes_env  # noqa: F401  (registers the envs)
from agents.rollout import rollout
from agents.study import check_user, make_pointing_env, make_user
from digiteyes_env.cli import (
    comma_separated,
    exit_on_interrupt,
    hand_shape,
    mapping_preset,
    non_negative,
    out_dir,
    output_folder,
    positive,
    rng_seed,
)
from digiteyes_env.envs import DEFAULT_CAMERA_HZ, DEFAULT_CONTROL_HZ
from digiteyes_env.interface import MAPPING_PRESETS
from tasks import PointingConfig, fitts_analysis
from tasks.metrics import THROUGHPUT_NEEDS, throughput_text
from tasks.records import TRIAL_ROW_FIELDS, json_ready, trial_row


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    defaults = PointingConfig()
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=out_dir, required=True, help="output folder (created)")
    parser.add_argument("--user", choices=("human", "scripted", "learned"), default="human",
                        help="simulated user: human (motor model), scripted (sensor-paced), learned")
    parser.add_argument("--model", type=Path, default=None,
                        help="saved learned user, a model.zip or its folder (--user learned)")
    parser.add_argument("--sensor", choices=("tracker", "ideal"), default="tracker",
                        help="tracker: render and track the hand (the paper's loop); ideal: the true state")
    parser.add_argument("--trials", type=int, default=54,
                        help=f"trials to run in all; {THROUGHPUT_NEEDS} (default 54)")
    parser.add_argument("--distances", type=comma_separated(positive), default=defaults.distances,
                        help="target distances D, display m, comma-separated (default %(default)s)")
    parser.add_argument("--radii", type=comma_separated(positive), default=defaults.radii,
                        help="target radii, display m, comma-separated; W = 2 r (default %(default)s)")
    parser.add_argument("--trials-per-episode", type=int, default=None,
                        help="trials per env episode (default: one block of every condition)")
    parser.add_argument("--max-trial-time", type=positive, default=defaults.max_trial_time,
                        help="a trial without a selection times out after this (s)")
    parser.add_argument("--mapping", type=mapping_preset, default="plain",
                        help=f"interface mapping preset: {', '.join(MAPPING_PRESETS)} (default plain)")
    parser.add_argument("--processing-delay", type=non_negative, default=0.0, help="extra sensor latency (s)")
    parser.add_argument("--control-hz", type=positive, default=DEFAULT_CONTROL_HZ, help="control and display rate (Hz)")
    parser.add_argument("--camera-hz", type=positive, default=DEFAULT_CAMERA_HZ, help="camera rate (Hz)")
    parser.add_argument("--image-noise", type=non_negative, default=2.0, help="camera sensor noise (grey levels)")
    parser.add_argument("--hands", type=hand_shape, default="nominal",
                        help="the user's hand: nominal (the preset the tracker assumes) or population (a new ANSUR II "
                        "hand every episode, calibrated at reset) (default nominal)")
    parser.add_argument("--seed", type=rng_seed, default=0, help="seed of the env episodes and the user")
    args = parser.parse_args(argv)
    if args.trials < 1:
        parser.error("--trials must be >= 1")
    if args.trials_per_episode is not None and args.trials_per_episode < 1:  # 0 was taken as "not given"
        parser.error("--trials-per-episode must be >= 1")
    if not (args.control_hz > 0 and args.camera_hz > 0):
        parser.error("--control-hz and --camera-hz must be > 0")
    if args.user == "learned" and args.model is None:
        parser.error("--user learned needs --model PATH (a user saved by scripts/train_user.py)")
    args.user_spec = args.user if args.user != "learned" else f"learned:{args.model}"
    try:
        check_user(args.user_spec)
    except ValueError as e:
        parser.error(f"--model {args.model}: {e}")
    return args


def run_trials(args: argparse.Namespace, out: Path) -> tuple[list[dict], dict]:
    """Run episodes (seeds seed, seed + 1, ...) until args.trials trials are done; append each
    to trials.csv as it finishes."""
    conditions = len(args.distances) * len(args.radii)
    per_episode = args.trials_per_episode or min(args.trials, conditions)
    task = PointingConfig(distances=tuple(args.distances), radii=tuple(args.radii), trials_per_episode=per_episode,
                          max_trial_time=args.max_trial_time)
    env = make_pointing_env(args.user_spec, sensor=args.sensor, mapping=args.mapping, task=task,
                            processing_delay=args.processing_delay, image_noise=args.image_noise,
                            control_hz=args.control_hz, camera_hz=args.camera_hz, hand_shape=args.hands,
                            max_episode_time=per_episode * args.max_trial_time + 1.0)  # never cuts a trial
    user = make_user(args.user_spec, env, args.seed)
    with open(out / "trials.csv", "w", newline="") as f, tqdm(total=args.trials, desc="trials", unit="trial") as bar:
        writer = csv.DictWriter(f, fieldnames=("trial", *TRIAL_ROW_FIELDS))
        writer.writeheader()

        def write(trial: dict) -> None:
            writer.writerow({"trial": bar.n, **trial_row(trial)})
            f.flush()
            bar.update(1)

        result = rollout(env, user, itertools.count(args.seed), max_trials=args.trials, on_trial=write)
    env.close()
    stats = {"steps": result.steps, "lost_steps": result.lost_steps, "reacquisitions": result.reacquisitions,
             "episodes": result.episodes,
             "truncated_episodes": result.truncated_episodes, "trials_per_episode": per_episode}
    return result.trials, stats


def plot_mt_vs_ide(path: Path, analysis) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    conds = analysis.conditions
    ide = np.array([c.id_effective for c in conds])
    idn = np.array([c.id_nominal for c in conds])
    mt = np.array([c.mt for c in conds])
    ax.scatter(idn, mt, facecolors="none", edgecolors="0.5", label="nominal ID")
    ax.scatter(ide, mt, color="tab:blue", label="effective IDe")
    for c in conds:
        if np.isfinite(c.id_effective) and np.isfinite(c.mt):
            ax.annotate(f"D{c.distance:g} r{c.radius:g}", (c.id_effective, c.mt), fontsize=7,
                        xytext=(3, 3), textcoords="offset points")
    finite = np.concatenate([ide[np.isfinite(ide)], idn[np.isfinite(idn)]])
    if finite.size:
        xs = np.linspace(0.0, finite.max() * 1.05 + 0.1, 50)
        for fit, style, name in ((analysis.fit_effective, "-", "IDe"), (analysis.fit_nominal, "--", "ID")):
            if np.isfinite(fit.a) and np.isfinite(fit.b):
                ax.plot(xs, fit.a + fit.b * xs, style, color="tab:red" if name == "IDe" else "0.5",
                        label=f"MT = {fit.a:.2f} + {fit.b:.2f}·{name} (R² {fit.r2:.2f})")
    ax.set_xlabel("index of difficulty (bits)")
    ax.set_ylabel("movement time (s)")
    tp = analysis.throughput
    ax.set_title(f"3D pointing: TP {tp:.2f} bits/s, errors {100 * analysis.error_rate:.0f} %"
                 if np.isfinite(tp) else f"3D pointing: errors {100 * analysis.error_rate:.0f} %, TP n/a")
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    out: Path = args.out
    started = time.perf_counter()
    with output_folder(out):  # a run that fails before its first trial leaves no folder
        records, stats = run_trials(args, out)
    analysis = fitts_analysis(records)
    mt = np.array([r["movement_time"] for r in records])
    hits = np.array([r["hit"] for r in records])
    summary = {
        "user": args.user, "model": None if args.model is None else str(args.model), "sensor": args.sensor,
        "mapping": args.mapping, "seed": args.seed, "distances": list(args.distances), "radii": list(args.radii),
        "max_trial_time": args.max_trial_time, "processing_delay": args.processing_delay, "hands": args.hands,
        "control_hz": args.control_hz, "camera_hz": args.camera_hz,
        "n_trials": len(records), "hit_rate": float(hits.mean()), "error_rate": analysis.error_rate,
        "timeouts": int(sum(r["timeout"] for r in records)),
        "movement_time_mean": float(mt.mean()), "movement_time_hits_mean": float(mt[hits].mean()) if hits.any()
        else float("nan"),
        "throughput": analysis.throughput, "fit_effective": analysis.to_dict()["fit_effective"],
        "fit_nominal": analysis.to_dict()["fit_nominal"], "conditions": analysis.to_dict()["conditions"],
        "lost_fraction": stats["lost_steps"] / max(stats["steps"], 1), **stats,
        "seconds": time.perf_counter() - started,
    }
    summary = json_ready(summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    plot_mt_vs_ide(out / "mt_vs_ide.png", analysis)
    print(f"{len(records)} trials ({args.user} user, {args.sensor} sensor): hits {100 * summary['hit_rate']:.0f} %, "
          f"MT {summary['movement_time_mean']:.2f} s, TP {throughput_text(analysis.throughput)}; tracker lost "
          f"{100 * summary['lost_fraction']:.1f} % of steps, {summary['reacquisitions']} re-acquisitions; "
          f"results in {out}")
    return summary


if __name__ == "__main__":
    with exit_on_interrupt():
        main()
