"""The validity study of the simulated users against published human pointing figures.

    python scripts/validate_users.py --out out/validity
    python scripts/validate_users.py --out /tmp/v --episodes 5 --lags 0,0.225 --camera-hz 10
    python scripts/validate_users.py --out out/validity --learned runs/user/model.zip
    python scripts/validate_users.py --out /tmp/v --processing-delay 0,0.225 --hands nominal,population --workers 2

For the human motor model (`agents.human.HumanUser`, user "human" in the tables) and, with
--learned, a learned one, every hand (--hands) × interface delay (--processing-delay, s; --lags
is the same) × camera rate (--camera-hz), the ISO conditions of DigitEyes/Pointing-v0
(`agents.validity`, whose docstring lists the files written under --out: trials.csv,
conditions.csv, validity.csv / .md, mt_vs_ide.png, endpoints.png, speed_profiles.png). Each
condition is a job on --engine (local processes, --workers of them, or Ray); a rerun into the
same folder continues an interrupted one.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from agents.engine import ENGINES
from agents.validity import ValidityConfig, run_study
from digiteyes_env.cli import comma_separated, exit_on_interrupt, hand_shape, non_negative, out_dir, positive, rng_seed


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=out_dir, required=True, help="output folder (created)")
    parser.add_argument("--processing-delay", "--lags", dest="lags", type=comma_separated(non_negative),
                        default=(0.0, 0.075, 0.225),
                        help="interface processing delays (s), comma-separated")
    parser.add_argument("--camera-hz", type=comma_separated(positive), default=(10.0, 30.0, 60.0),
                        help="camera rates (Hz), comma-separated")
    parser.add_argument("--control-hz", type=positive, default=60.0, help="control and display rate (Hz)")
    parser.add_argument("--hands", type=comma_separated(hand_shape), default=["nominal"],
                        help="users' hands: nominal and/or population (a new ANSUR II hand each episode)")
    parser.add_argument("--sensor", choices=("ideal", "tracker"), default="ideal",
                        help="ideal: the true hand state (plus the env's sensor noise; default); "
                             "tracker: the DigitEyes tracker estimates the hand from the camera image")
    parser.add_argument("--episodes", type=int, default=30, help="episodes of 18 trials per condition")
    parser.add_argument("--learned", type=Path, default=None, help="also a learned user (model.zip)")
    parser.add_argument("--seed", type=rng_seed, default=0,
                        help="env episodes are seeded seed, seed + 1, ...; the user's own noise with seed")
    parser.add_argument("--engine", choices=ENGINES, default="local", help="local processes or Ray")
    parser.add_argument("--workers", type=int, default=1, help="worker processes, or CPUs of a local Ray")
    parser.add_argument("--address", default=None, help="ray engine: an existing cluster's address")
    args = parser.parse_args(argv)
    if args.learned is not None and not args.learned.exists():
        parser.error(f"--learned {args.learned}: no such file")
    if args.workers < 1:
        parser.error("--workers must be >= 1")
    users = ("human",) + ((f"learned:{args.learned}",) if args.learned else ())
    try:
        config = ValidityConfig(users=users, hands=tuple(args.hands), lags=tuple(args.lags),
                                camera_hz=tuple(args.camera_hz), sensor=args.sensor, control_hz=args.control_hz,
                                episodes=args.episodes, seed=args.seed)
    except ValueError as e:
        parser.error(str(e))
    report = run_study(config, args.out, engine=args.engine, workers=args.workers, address=args.address)
    for row in report["validity"]:
        print(f"{row['user']:>10} {row['hands']:>10} {row['camera_hz']:>4g} Hz  {row['metric']:<22} "
              f"{row['simulated']:<24} people: {row['people']}")


if __name__ == "__main__":
    with exit_on_interrupt():
        main()
