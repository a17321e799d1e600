"""Hands of real sizes: the tracker's accuracy on hidden hands that differ from the nominal one,
tracked with the nominal model (uncalibrated) and with the calibrated one.

    python scripts/hand_sensitivity.py --out out/hands                     # RESULTS.md's table
    python scripts/hand_sensitivity.py --out out/bars --hands bars         # the calibration bars
    python scripts/hand_sensitivity.py --out /tmp/h --rigs mouse --hands sensitivity

For every rig and hidden hand (`digiteyes_env.hand_shapes`: SENSITIVITY_HANDS or BAR_HANDS),
twice: the rig's test motion rendered with the hidden hand and tracked with the nominal model;
then the hidden hand performs the calibration gesture, `tracker.calibrate` fits the nominal
model to its images, and the same motion is tracked with the calibrated model. Sensor noise
sigma = 2. Results: OUT/hands.csv (one row per rig, hand and model, written as each
finishes), OUT/hands.json and OUT/sensitivity.md (RESULTS.md's table).
"""

from __future__ import annotations

import argparse
import time

from agents.engine import run_rows
from digiteyes_env.cli import choice, comma_separated, out_dir, output_folder, rig_name, rng_seed
from digiteyes_env.hand_shapes import (
    BAR_HANDS,
    CPU_BAR_S,
    HAND_FIELDS,
    LINK_RMS_BAR,
    SENSITIVITY_HANDS,
    measure_hand,
    sensitivity_table,
)

HAND_SETS = {"sensitivity": SENSITIVITY_HANDS, "bars": BAR_HANDS}
ALL_LABELS = (*SENSITIVITY_HANDS, *BAR_HANDS)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=out_dir, required=True, help="output folder (created); gets hands.csv/.json, "
                        "sensitivity.md")
    parser.add_argument("--rigs", type=comma_separated(rig_name), default="mouse,full-stereo",
                        help="comma-separated rigs (default: %(default)s)")
    parser.add_argument("--hands", choices=tuple(HAND_SETS), default="sensitivity",
                        help="which hidden hands (default: %(default)s)")
    parser.add_argument("--only", type=comma_separated(lambda label: choice(label, ALL_LABELS, "hand")), default=None,
                        help="comma-separated labels of the hands to run (default: all of the set)")
    parser.add_argument("--frames", type=int, default=None,
                        help="frames of the test motion (default: 500 for the mouse, 180 for the full hand)")
    parser.add_argument("--seed", type=rng_seed, default=None,
                        help="seed of the test motion (default: each rig's test motion, accuracy.TEST_MOTIONS)")
    args = parser.parse_args()
    hands = HAND_SETS[args.hands]
    if args.only:
        unknown = [label for label in args.only if label not in hands]
        if unknown:
            parser.error(f"unknown hands {unknown}; the {args.hands} set has {list(hands)}")
        hands = {label: hands[label] for label in args.only}
    if args.frames is not None and args.frames < 2:
        parser.error("--frames must be at least 2")
    with output_folder(args.out):  # a run that fails before writing leaves no folder
        run(args, hands)


def run(args: argparse.Namespace, hands: dict) -> None:
    """Every (rig, hand, nominal or calibrated model) run, written as it finishes; the table."""
    jobs = [(rig, label, calibrated) for rig in args.rigs for label in hands for calibrated in (False, True)]
    csv_path = args.out / "hands.csv"
    config = {"rigs": args.rigs, "hands": {k: v.as_dict() for k, v in hands.items()}, "seed": args.seed,
              "bars": {"link_rms": LINK_RMS_BAR, "calibration_cpu_s": CPU_BAR_S}}
    start = time.perf_counter()
    rows, interrupted = run_rows(
        jobs, lambda job: measure_hand(job[0], job[1], hands[job[1]], job[2], seed=args.seed,
                                  frames=args.frames), csv_path, HAND_FIELDS,
        report=lambda rows: {"config": config, "rows": rows},
        describe=lambda job: f"{job[0]} {job[1]} {'calibrated' if job[2] else 'nominal model'}", unit="run")
    table = sensitivity_table(rows)
    (args.out / "sensitivity.md").write_text(table)
    print(table)
    for r in rows:
        if r["calibrated"]:
            print(f"{r['rig']:12s} {r['hand']:22s} calibration {'ok' if r['calibration_success'] else 'FAILED'} "
                  f"link error {100 * r['link_error']:.2f}% (bar {100 * LINK_RMS_BAR:.0f}%), "
                  f"{r['calibration_cpu_s']:.1f} s CPU; tracking bars {'met' if r['meets_bars'] else 'NOT met'}")
    print(f"{len(rows)} of {len(jobs)} runs in {time.perf_counter() - start:.0f} s"
          + (" (interrupted)" if interrupted else "") + f"; wrote {csv_path}, {csv_path.with_suffix('.json')}, "
          f"{args.out / 'sensitivity.md'}")
    if interrupted:
        raise SystemExit(130)


if __name__ == "__main__":
    main()
