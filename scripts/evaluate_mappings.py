"""Studies of interface designs: mappings × sensors × camera and control rates × latencies ×
users × seeds, on local processes or Ray (`agents.study`).

    python scripts/evaluate_mappings.py --out out/mappings                      # every mapping preset
    python scripts/evaluate_mappings.py --out out/mappings --sensors ideal --seeds 0,1,2 \\
        --users human,learned:runs/ppo_ideal/model.zip --workers 2
    python scripts/evaluate_mappings.py --out out/rates --mappings plain --camera-hz 10,30 \\
        --processing-delay 0,0.1 --measures pointing
    python scripts/evaluate_mappings.py --out out/study --spec study.toml --engine ray

Each condition (every combination of the comma-separated values; ``--hands`` varies the
users' hands; ``--axis KEY=V1,V2`` adds an env keyword as an axis, e.g. ``--axis
calibrate=1,0``) and seed is a job with a fresh env:

- **pointing** (per user): ``--episodes`` episodes of DigitEyes/Pointing-v0; ISO 9241-411
  throughput (bits/s, mean of the per-condition IDe / MT; it needs at least two trials of a
  condition, so with fewer trials it is n/a), error and success rates, movement time;
- **interface** (per mapping and sensor; users do not change it): latency measured by
  cross-correlation (end to end, and the sensor's share), the decoupling matrix (3 × 4, the
  thumb's drift included), noise amplification (`agents.probes`).

Written under --out as each job finishes (a rerun into the same folder skips finished jobs):
jobs.csv (one row per job), trials.csv (one row per trial), timing.csv, failures.csv,
study.json, summary.csv / summary.json (mean, std, count over seeds per condition and
metric), plots/METRIC.png and plots/decoupling.png. A ``--spec`` TOML file declares the
same study (layout in `agents.study`); it replaces the grid options.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from agents.engine import ENGINES
from agents.study import MEASURES, USER_KINDS, StudySpec, format_summary, run_study
from digiteyes_env.cli import (
    choice,
    comma_separated,
    hand_shape,
    mapping_preset,
    non_negative,
    out_dir,
    output_folder,
    positive,
    rng_seed,
)
from digiteyes_env.envs import HAND_SHAPES
from digiteyes_env.interface import MAPPING_PRESETS
from digiteyes_env.sensor import SENSOR_MODES
from tasks.metrics import THROUGHPUT_NEEDS

GRID_OPTIONS = ("mappings", "users", "sensors", "control_hz", "camera_hz", "processing_delay", "hands", "axis")
"""Options that declare the grid (not allowed beside --spec)."""


def _value(text: str) -> Any:
    """A command-line axis value: an int, else a float, else the text."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def sensor_mode(text: str) -> str:
    return choice(text, SENSOR_MODES, "sensor")


def measure(text: str) -> str:
    return choice(text, MEASURES, "measure")


def _axis(text: str) -> tuple[str, list]:
    key, sep, values = text.partition("=")
    if not sep or not key or not values:
        raise argparse.ArgumentTypeError(f"expected KEY=V1,V2,..., got {text!r}")
    return key.strip(), [_value(v.strip()) for v in values.split(",") if v.strip()]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=out_dir, required=True, help="output folder (tables, summary, plots)")
    p.add_argument("--spec", type=Path, default=None, help="a study TOML file (replaces the grid options)")
    p.add_argument("--mappings", type=comma_separated(mapping_preset), default=list(MAPPING_PRESETS),
                   help=f"comma-separated mapping presets (default: {','.join(MAPPING_PRESETS)})")
    p.add_argument("--users", type=comma_separated(str), default=["human"],
                   help=f"comma-separated users: {', '.join(USER_KINDS)} (a model.zip from scripts/train_user.py) "
                        "(default: human, the motor model of agents.human)")
    p.add_argument("--seeds", type=comma_separated(rng_seed), default=[0, 1, 2],
                   help="comma-separated seeds (default: 0,1,2)")
    p.add_argument("--sensors", "--sensor", type=comma_separated(sensor_mode), default=["tracker"],
                   help="hand sensors: the DigitEyes tracker on rendered images and/or the ideal sensor "
                        "(default: tracker)")
    p.add_argument("--control-hz", type=comma_separated(positive), default=[60.0],
                   help="control and display rates, Hz (default: 60)")
    p.add_argument("--camera-hz", type=comma_separated(positive), default=None,
                   help="camera rates, Hz (default: the env's, 10: the paper's)")
    p.add_argument("--processing-delay", type=comma_separated(non_negative), default=[0.0],
                   help="extra delays from capture to estimate, s (default: 0)")
    p.add_argument("--hands", type=comma_separated(hand_shape), default=None,
                   help=f"users' hands: {' and/or '.join(HAND_SHAPES)} (a new ANSUR II hand each episode, "
                        "calibrated at reset) (default: nominal)")
    p.add_argument("--axis", type=_axis, action="append", default=[],
                   help="another axis, KEY=V1,V2: an env keyword (not render_mode, task or observation) or a "
                        "SensorConfig field (repeatable)")
    p.add_argument("--image-noise", type=non_negative, default=2.0, help="camera image noise, grey levels (default: 2)")
    p.add_argument("--ideal-noise-translation", type=non_negative, default=0.0,
                   help="ideal sensor: noise std on the palm position, m (default: 0)")
    p.add_argument("--ideal-noise-angle", type=non_negative, default=0.0,
                   help="ideal sensor: noise std on the joint angles, rad (default: 0)")
    p.add_argument("--measures", type=comma_separated(measure), default=list(MEASURES),
                   help="what to measure: pointing (per user) and/or interface (default: both)")
    p.add_argument("--episodes", type=int, default=9, help="pointing episodes per job (default: 9)")
    p.add_argument("--trials-per-episode", type=int, default=6,
                   help=f"pointing trials per episode; {THROUGHPUT_NEEDS} (default: 6)")
    p.add_argument("--latency-seconds", type=positive, default=40.0,
                   help="length of the random hand motion latency is measured on, s (default: 40)")
    p.add_argument("--noise-seconds", type=positive, default=20.0,
                   help="length of the still-hand recording for noise amplification, s (default: 20)")
    p.add_argument("--engine", choices=ENGINES, default="local",
                   help="local: a process pool; ray: Ray tasks (pip install -e '.[ray]') (default: local)")
    p.add_argument("--workers", type=int, default=2, help="worker processes, or CPUs of a local Ray (default: 2)")
    p.add_argument("--address", default=None, help="ray engine: an existing cluster's address (default: a local one)")
    p.add_argument("--no-plots", action="store_true", help="skip the plots")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def spec_from_args(p: argparse.ArgumentParser, args: argparse.Namespace) -> StudySpec:
    """The study the options declare (or --spec's), argparse errors for bad values."""
    try:
        if args.spec is not None:
            given = [o for o in GRID_OPTIONS if getattr(args, o) != p.get_default(o)]
            if given:
                p.error(f"--spec declares the grid: drop {', '.join('--' + o.replace('_', '-') for o in given)}")
            return StudySpec.from_toml(args.spec)
        grid: dict[str, list] = {"mapping": args.mappings, "sensor": args.sensors, "control_hz": args.control_hz}
        if args.camera_hz is not None:
            grid["camera_hz"] = args.camera_hz
        grid["processing_delay"] = args.processing_delay
        if args.hands is not None:
            grid["hand_shape"] = args.hands
        grid.update(dict(args.axis))
        grid["user"] = args.users
        env = {"image_noise": args.image_noise}
        for key in ("ideal_noise_translation", "ideal_noise_angle"):  # a SensorConfig field: only when set
            if getattr(args, key):
                env[key] = getattr(args, key)
        return StudySpec.from_dict({"grid": grid, "env": env, "seeds": args.seeds, "measures": args.measures,
                                    "episodes": args.episodes, "trials_per_episode": args.trials_per_episode,
                                    "latency_seconds": args.latency_seconds, "noise_seconds": args.noise_seconds,
                                    "name": "evaluate mappings"})
    except (ValueError, OSError) as e:
        p.error(str(e))


def main(argv: list[str] | None = None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    if args.workers < 1:
        p.error("--workers must be >= 1")
    spec = spec_from_args(p, args)
    try:
        with output_folder(args.out):  # a run that fails before any job finished leaves no folder
            result = run_study(spec, args.out, engine=args.engine, workers=args.workers, address=args.address,
                               progress=not args.no_progress, plots=not args.no_plots)
    except (ValueError, RuntimeError) as e:  # another study in --out, Ray missing
        p.exit(1, f"{p.prog}: error: {e}\n")
    except KeyboardInterrupt:
        p.exit(130, f"interrupted: the finished jobs are in {args.out}; the same command finishes the study\n")
    print(format_summary(result.summary))
    run = result.run
    print(f"{run.finished} jobs run, {run.skipped} found finished, {len(run.failed)} failed, in {run.seconds:.0f} s; "
          f"wrote {args.out}/jobs.csv, trials.csv, summary.csv" + ("" if args.no_plots else ", plots/"))
    if run.failed:
        print(f"failed jobs (see {args.out}/failures.csv; a rerun retries them): "
              + ", ".join(k for k, _ in run.failed), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
