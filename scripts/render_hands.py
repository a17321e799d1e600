"""Render every rig's hand at its start state (and a few random states) to PNG files.

    python scripts/render_hands.py --out out/render
"""

from __future__ import annotations

import argparse
import json

import cv2
import numpy as np

import digiteyes_env
from digiteyes_env.cli import non_negative, out_dir, output_folder, rng_seed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=out_dir, required=True, help="output folder (created)")
    parser.add_argument("--width", type=int, default=None, help="image width (pixels; default: each rig's native size)")
    parser.add_argument("--height", type=int, default=None, help="image height (pixels; with --width)")
    parser.add_argument("--noise", type=non_negative, default=2.0, help="sensor noise sigma (grey levels)")
    parser.add_argument("--random", type=int, default=2, help="random states per rig besides the start state")
    parser.add_argument("--seed", type=rng_seed, default=0, help="seed of the random states and the noise")
    args = parser.parse_args()
    if (args.width is None) != (args.height is None):
        parser.error("give both --width and --height, or neither")
    if args.width is not None and min(args.width, args.height) < 16:
        parser.error(f"--width and --height must be at least 16 pixels, got {args.width}x{args.height}")
    if args.random < 0:
        parser.error(f"--random must be >= 0, got {args.random}")
    with output_folder(args.out):
        _render(args)


def _render(args: argparse.Namespace) -> None:
    rng = np.random.default_rng(args.seed)
    written = []
    for name in digiteyes_env.RIG_NAMES:
        rig = digiteyes_env.rig(name, width=args.width, height=args.height, noise_sigma=args.noise, seed=args.seed)
        states = [("start", rig.model.start_state())]
        states += [(f"random{i}", rig.model.sample_state(rng, margin=0.25)) for i in range(args.random)]
        for label, q in states:
            for cam, image in zip(rig.cameras, rig.render(q), strict=True):
                path = args.out / f"{name}_{cam.name}_{label}.png"
                cv2.imwrite(str(path), image)
                written.append(str(path))
        rig.close()
    (args.out / "rendered.json").write_text(json.dumps(written, indent=1))
    print(f"wrote {len(written)} images under {args.out}")


if __name__ == "__main__":
    main()
