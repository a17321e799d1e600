"""Play the 3D mouse yourself: drive the simulated hand with keyboard and mouse.

You move the simulated hand; the camera sees it, the DigitEyes tracker estimates it from the
image, and the interface mapping turns the estimate into the paper's pole cursor, shown in
the 3D display beside the camera image with the tracked model drawn over it.

    python scripts/play.py                                          # 3D pointing, tracked
    python scripts/play.py --env DigitEyes/SphereManipulation-v0 --sensor ideal
    python scripts/play.py --env DigitEyes/Free-v0 --out out/play   # log the session
    SDL_VIDEODRIVER=dummy python scripts/play.py --scripted --frames 30 --out out/play   # headless demo

Controls (hold keys; the hand moves while they are down):

    arrows / W A S D      move the palm on the table: the pole's base (left/right, away/towards you)
    Q / E                 rotate the palm (about the vertical)
    R / F, mouse wheel    raise / lower the index finger: the cursor's height
    drag (left button)    move the palm with the mouse
    space                 abduct the thumb while held: button 0, "select" (click targets, grab the sphere)
    left shift            abduct the little finger while held: button 1
    Esc, closing window   quit

Actions are the env's normalised velocities (palm_x, palm_z, palm_ry, index_mcp, index_pip,
index_dip, little_abd, thumb_abd); a released button key springs its finger back to where
the episode started. The session is `digiteyes_env.player.play`: the env's
``render_mode="rgb_array"`` frames, shown in a `digiteyes_env.display.HumanWindow`; without a
display (or under SDL_VIDEODRIVER=dummy) no window appears and the keyboard does nothing, so
give --frames or --seconds (and --scripted for a built-in demo of key presses, posted as real
pygame events). With --out DIR the session is logged to
DIR/session.csv (one row per step: keys, action, cursor, buttons, reward), DIR/final.png
(the last frame) and DIR/summary.json.
"""

from __future__ import annotations

import argparse
import math

from digiteyes_env.cli import env_id, out_dir, positive, rng_seed
from digiteyes_env.display import headless_display
from digiteyes_env.player import play


def _controls_help() -> str:
    """The "Controls" paragraph of the module docstring."""
    text = __doc__ or ""
    start, end = text.find("Controls"), text.find("Actions are")
    return text[start:end].strip() if 0 <= start < end else "Esc quits"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", type=env_id, default="DigitEyes/Pointing-v0", metavar="ID",
                        help="gymnasium id: DigitEyes/Pointing-v0 (default), DigitEyes/SphereManipulation-v0, "
                             "DigitEyes/Free-v0")
    parser.add_argument("--sensor", default="tracker", choices=("tracker", "ideal"),
                        help="tracker: the DigitEyes tracker estimates the hand from the camera image (default); "
                             "ideal: the true hand state (plus the env's sensor noise)")
    parser.add_argument("--seconds", type=positive, default=None, help="quit after this many seconds (wall clock)")
    parser.add_argument("--frames", type=int, default=None, help="quit after this many env steps")
    parser.add_argument("--out", type=out_dir, default=None, metavar="DIR",
                        help="folder (created) for session.csv, final.png and summary.json; nothing written if omitted")
    parser.add_argument("--seed", type=rng_seed, default=0, help="seed of env.reset (targets, sensor noise)")
    parser.add_argument("--scripted", action="store_true",
                        help="drive the hand by a built-in demo sequence of key presses (posted as pygame events)")
    parser.add_argument("--fps", type=positive, default=None,
                        help="frames (= steps) per second; default: 10 (PLAY_HZ), unpaced when headless")
    parser.add_argument("--key-speed", type=float, default=1.0,
                        help="multiplier of every key, wheel and drag speed (default 1; see Controls)")
    return parser


def main(argv: list[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.frames is not None and args.frames < 0:
        parser.error("--frames must be >= 0")
    if not (math.isfinite(args.key_speed) and args.key_speed > 0):  # NaN passed a `<= 0` test
        parser.error("--key-speed must be > 0 (a finite number)")
    if args.frames is None and args.seconds is None and headless_display():
        parser.error("headless (no display, or SDL_VIDEODRIVER=dummy): nothing can close the window, "
                     "give --frames or --seconds")
    play(args.env, sensor=args.sensor, seed=args.seed, frames=args.frames, seconds=args.seconds,
         scripted=args.scripted, fps=args.fps, key_speed=args.key_speed, out=args.out,
         controls_help=_controls_help())


if __name__ == "__main__":
    main()
