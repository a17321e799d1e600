"""Tracker accuracy over many motions: the accuracy bars of the test suite, measured on a
spread of seeded motions per rig instead of one.

    python scripts/tracker_accuracy.py --out out/accuracy
    python scripts/tracker_accuracy.py --out /tmp/acc --rigs full-mono --motions 4 --frames 60
    python scripts/tracker_accuracy.py --out out/acc_wide --rigs full-mono,full-stereo --amplitude 0.16

Each motion is `smooth_sequence` from the rig model's start state (seed = --seed + i), the
same kind of motion as `tests/test_tracker_accuracy.py`: the mouse moves every state, the
full hand all 27 DOF (`--amplitude` widens the joints' motion). Images carry sigma = 2
grey-level noise; tracking starts from the true start state with the rig's recommended
settings. The paper's tracker assumes no self-occlusion, so each motion is checked with
`finger_separation` and the summary counts only the occlusion-free ones (the others are
still tracked and written, flagged).

Results: OUT/accuracy.csv (one row per rig and motion, written as each finishes) and
OUT/accuracy.json (the rows and, per rig, mean, median and worst of every metric over the
occlusion-free motions, and how many meet the bars).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from degradation import accuracy, csv_list, run_rows, track  # scripts/ is on sys.path

import digiteyes_env
from digiteyes_env.motion import finger_separation, smooth_sequence
from tracker import HandModel

NOISE_SIGMA = 2.0
MOTIONS = {
    "table": {"amplitude": 0.25, "palm_amplitude": 0.2},
    "free": {"amplitude": 0.08, "palm_amplitude": 0.04, "rotation_amplitude": 0.12},
}
"""smooth_sequence amplitudes per palm kind, as in tests/test_tracker_accuracy.py."""
FRAMES = {"table": 500, "free": 180}

BARS = {
    "mouse": {"index_tip_height_rms_mm": 2.0, "palm_rms_mm": 2.0, "abduction_rms_deg": 2.0, "lost_fraction": 0.0},
    "full-stereo": {"joint_rms_deg": 3.0, "tip_mean_mm": 5.0},
    "full-mono": {"joint_rms_deg": 5.0, "tip_mean_mm": 5.0},
}
"""The project's accuracy bars (the tracker issue; tests/test_tracker_accuracy.py): a motion
meets them when every listed metric is at most its bar."""

FIELDS = (
    "rig", "motion", "seed", "frames", "occlusion_free", "finger_gap_px", "meets_bars",
    "joint_rms_deg", "tip_mean_mm", "index_tip_height_rms_mm", "palm_rms_mm", "abduction_rms_deg",
    "lost_fraction", "track_seconds",
)


def _state_rms(model: HandModel, error: np.ndarray, names: tuple[str, ...]) -> float:
    """The largest per-state RMS of `error` (n, n_states) over the states `names`."""
    return max(float(np.sqrt(np.mean(error[:, model.state_index(n)] ** 2))) for n in names)


def measure_motion(name: str, index: int, seed: int, frames: int | None = None,
                   amplitude: float | None = None) -> dict:
    """Track motion `index` (seed `seed`) through rig `name` and measure it; `amplitude`
    replaces the motion's joint amplitude (a fraction of each joint's range)."""
    rig = digiteyes_env.rig(name, noise_sigma=NOISE_SIGMA, seed=seed + 10_000)
    model = rig.model
    motion = MOTIONS[model.palm] | ({} if amplitude is None else {"amplitude": amplitude})
    try:
        truth = smooth_sequence(model, frames or FRAMES[model.palm], seed=seed, **motion)
        gap = min(finger_separation(model, rig.cameras, q) for q in truth[::3])
        images = [rig.render(q) for q in truth]
    finally:
        rig.close()
    estimate, lost, _, seconds = track(model, rig.cameras, truth[0], images, rig.tracker_config)
    acc = accuracy(model, truth, estimate)
    error = estimate - truth
    row = {
        "rig": name, "motion": index, "seed": seed, "frames": len(truth), "occlusion_free": bool(gap >= 0),
        "finger_gap_px": float(gap), "joint_rms_deg": acc["joint_rms_deg"], "tip_mean_mm": acc["tip_mean_mm"],
        "index_tip_height_rms_mm": acc["index_tip_height_rms_mm"], "lost_fraction": float(lost.mean()),
        "track_seconds": seconds,
    }
    if model.palm == "table":
        row["palm_rms_mm"] = 1000 * _state_rms(model, error, ("palm_x", "palm_z"))
        row["abduction_rms_deg"] = float(np.degrees(_state_rms(model, error, ("little_abd", "thumb_abd"))))
    else:
        row["palm_rms_mm"] = 1000 * float(np.sqrt(np.mean(np.sum(error[:, 4:7] ** 2, axis=1))))
        row["abduction_rms_deg"] = float(np.degrees(np.sqrt(np.mean(
            [error[:, model.state_index(n)] ** 2 for n in model.state_names if n.endswith("_abd")]))))
    row["meets_bars"] = all(row[k] <= bar for k, bar in BARS[name].items())
    return row


def summarise(rows: list[dict]) -> dict:
    """Per rig, over its occlusion-free motions: mean, median and worst of each metric, and
    how many motions meet the bars."""
    summary = {}
    for name in dict.fromkeys(r["rig"] for r in rows):
        free = [r for r in rows if r["rig"] == name and r["occlusion_free"]]
        entry: dict = {"motions": sum(r["rig"] == name for r in rows), "occlusion_free": len(free),
                       "meet_bars": sum(r["meets_bars"] for r in free), "bars": BARS[name]}
        for key in ("joint_rms_deg", "tip_mean_mm", "index_tip_height_rms_mm", "palm_rms_mm",
                    "abduction_rms_deg", "lost_fraction"):
            values = np.array([r[key] for r in free])
            entry[key] = ({"mean": float(values.mean()), "median": float(np.median(values)),
                           "worst": float(values.max())} if len(values) else None)
        summary[name] = entry
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="output folder (created); gets accuracy.csv/.json")
    parser.add_argument("--rigs", type=csv_list(str, digiteyes_env.RIG_NAMES),
                        default=",".join(digiteyes_env.RIG_NAMES), help="comma-separated rigs (default: %(default)s)")
    parser.add_argument("--motions", type=int, default=12, help="motions per rig (default: %(default)s)")
    parser.add_argument("--frames", type=int, default=None,
                        help="frames per motion (default: 500 for the mouse, 180 for the full hand, as the tests)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the first motion (default: %(default)s)")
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
    args.out.mkdir(parents=True, exist_ok=True)

    jobs = [(name, i) for name in args.rigs for i in range(args.motions)]
    config = {"rigs": args.rigs, "motions": args.motions, "frames": args.frames, "seed": args.seed,
              "noise_sigma": NOISE_SIGMA, "motion": MOTIONS, "amplitude": args.amplitude}
    csv_path, json_path = args.out / "accuracy.csv", args.out / "accuracy.json"
    start = time.perf_counter()
    rows, interrupted = run_rows(
        jobs, lambda job: measure_motion(job[0], job[1], args.seed + job[1], args.frames, args.amplitude),
        csv_path, FIELDS, report=lambda rows: {"config": config, "summary": summarise(rows), "rows": rows},
        describe=lambda job: f"{job[0]} motion {job[1]}", unit="motion")
    print(f"{'rig':12s} {'motion':>6s} {'free':>5s} {'joint deg':>9s} {'tip mm':>7s} {'tip h mm':>8s} "
          f"{'palm mm':>7s} {'abd deg':>7s} {'lost':>5s} bars")
    for r in rows:
        print(f"{r['rig']:12s} {r['motion']:6d} {'yes' if r['occlusion_free'] else 'no':>5s} {r['joint_rms_deg']:9.2f} "
              f"{r['tip_mean_mm']:7.2f} {r['index_tip_height_rms_mm']:8.2f} {r['palm_rms_mm']:7.2f} "
              f"{r['abduction_rms_deg']:7.2f} {r['lost_fraction']:5.2f} {'met' if r['meets_bars'] else 'NOT met'}")
    for name, entry in summarise(rows).items():
        print(f"{name}: {entry['meet_bars']} of {entry['occlusion_free']} occlusion-free motions meet the bars "
              f"({entry['motions']} tracked)")
    print(f"{len(rows)} of {len(jobs)} motions in {time.perf_counter() - start:.0f} s"
          + (" (interrupted)" if interrupted else "") + f"; wrote {csv_path}, {json_path}")
    if interrupted:
        raise SystemExit(130)


if __name__ == "__main__":
    main()
