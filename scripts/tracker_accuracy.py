"""Tracker accuracy over many motions: the accuracy bars of the test suite, measured on a
spread of seeded motions per rig instead of one.

    python scripts/tracker_accuracy.py --out out/accuracy
    python scripts/tracker_accuracy.py --out /tmp/acc --rigs full-mono --motions 4 --frames 60
    python scripts/tracker_accuracy.py --out out/acc_wide --rigs full-mono,full-stereo --amplitude 0.16

Each motion is `smooth_sequence` from the rig model's start state (seed = --seed + i), the
same kind of motion as `tests/test_tracker_accuracy.py`: the mouse moves every state, the
full hand all 27 DOF (`--amplitude` widens the joints' motion). Images carry sigma = 2
grey-level noise; tracking starts from the true start state with the rig's recommended
settings. Each motion is checked with `finger_separation` and flagged when fingers overlap
in the image; the tracker predicts that self-occlusion, so the summary covers all motions
(and says how the occlusion-free ones fare).

Results: OUT/accuracy.csv (one row per rig and motion, written as each finishes) and
OUT/accuracy.json (the rows and, per rig, mean, median and worst of every metric over all
motions, and how many meet the bars, of all and of the occlusion-free ones).
"""

from __future__ import annotations

import argparse
import time

import digiteyes_env
from agents.engine import run_rows
from digiteyes_env.accuracy import ACCURACY_FIELDS, MOTIONS, NOISE_SIGMA, measure_motion, summarise_accuracy
from digiteyes_env.cli import comma_separated, out_dir, output_folder, rig_name, rng_seed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=out_dir, required=True, help="output folder (created); gets accuracy.csv/.json")
    parser.add_argument("--rigs", type=comma_separated(rig_name),
                        default=",".join(digiteyes_env.RIG_NAMES), help="comma-separated rigs (default: %(default)s)")
    parser.add_argument("--motions", type=int, default=12, help="motions per rig (default: %(default)s)")
    parser.add_argument("--frames", type=int, default=None,
                        help="frames per motion (default: 500 for the mouse, 180 for the full hand, as the tests: "
                        "digiteyes_env.accuracy.FRAMES)")
    parser.add_argument("--seed", type=rng_seed, default=1, help="seed of the first motion (default: %(default)s)")
    parser.add_argument("--amplitude", type=float, default=None,
                        help="joint motion amplitude, a fraction of each joint's range (default: 0.25 for the mouse, "
                        "0.08 for the full hand, as the tests)")
    args = parser.parse_args()
    if args.amplitude is not None and not 0 < args.amplitude <= 1:
        parser.error("--amplitude must be in (0, 1]")
    if args.motions < 1:
        parser.error("--motions must be at least 1")
    if args.frames is not None and args.frames < 2:
        parser.error("--frames must be at least 2")
    with output_folder(args.out):  # a run that fails before writing leaves no folder
        jobs = [(name, i) for name in args.rigs for i in range(args.motions)]
        config = {"rigs": args.rigs, "motions": args.motions, "frames": args.frames, "seed": args.seed,
                  "noise_sigma": NOISE_SIGMA, "motion": MOTIONS, "amplitude": args.amplitude}
        csv_path, json_path = args.out / "accuracy.csv", args.out / "accuracy.json"
        start = time.perf_counter()
        rows, interrupted = run_rows(
            jobs, lambda job: measure_motion(job[0], args.seed + job[1], frames=args.frames, amplitude=args.amplitude,
                                       motion=job[1]),
            csv_path, ACCURACY_FIELDS,
            report=lambda rows: {"config": config, "summary": summarise_accuracy(rows), "rows": rows},
            describe=lambda job: f"{job[0]} motion {job[1]}", unit="motion")
        print(f"{'rig':12s} {'motion':>6s} {'free':>5s} {'joint deg':>9s} {'tip mm':>7s} {'tip h mm':>8s} "
              f"{'palm mm':>7s} {'abd deg':>7s} {'lost':>5s} bars")
        for r in rows:
            free = "yes" if r["occlusion_free"] else "no"
            print(f"{r['rig']:12s} {r['motion']:6d} {free:>5s} {r['joint_rms_deg']:9.2f} "
                  f"{r['tip_mean_mm']:7.2f} {r['index_tip_height_rms_mm']:8.2f} {r['palm_rms_mm']:7.2f} "
                  f"{r['abduction_rms_deg']:7.2f} {r['lost_fraction']:5.2f} {'met' if r['meets_bars'] else 'NOT met'}")
        for name, entry in summarise_accuracy(rows).items():
            print(f"{name}: {entry['meet_bars']} of {entry['motions']} motions meet the bars "
                  f"({entry['meet_bars_occlusion_free']} of the {entry['occlusion_free']} occlusion-free ones)")
        print(f"{len(rows)} of {len(jobs)} motions in {time.perf_counter() - start:.0f} s"
              + (" (interrupted)" if interrupted else "") + f"; wrote {csv_path}, {json_path}")
        if interrupted:
            raise SystemExit(130)


if __name__ == "__main__":
    main()
