"""Benchmarks (not tests): speed measured side by side in one run, on one core.

    python scripts/bench.py --out out/bench                  # everything
    python scripts/bench.py --out out/bench --only render    # one section

Sections:
  render   rendered frames/s of every rig at 160x120, 320x240 and 640x480, beside a trivial
           MuJoCo scene (one capsule, same settings) as the floor of what MuJoCo can do here.

The process pins itself to one CPU core and asks Mesa's llvmpipe for one thread, so the
numbers read as "per core". Results go to OUT/bench.json (each section written as it ends).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("LP_NUM_THREADS", "1")  # llvmpipe threads; must precede the GL context
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

import digiteyes_env
from digiteyes_env.render import HandRenderer

SIZES = ((160, 120), (320, 240), (640, 480))


def rate(step: Callable[[int], object], seconds: float, min_calls: int = 20) -> float:
    """Calls per second of step(i), after a warm-up, over at least `seconds`."""
    for i in range(5):
        step(i)
    calls, start = 0, time.perf_counter()
    while calls < min_calls or time.perf_counter() - start < seconds:
        step(calls)
        calls += 1
    return calls / (time.perf_counter() - start)


def trivial_scene_fps(width: int, height: int, seconds: float) -> float:
    import mujoco

    xml = f"""<mujoco><visual><quality shadowsize="0" offsamples="0" numslices="12" numstacks="6" numquads="1"/>
    <global offwidth="{width}" offheight="{height}"/></visual>
    <worldbody><light pos="0 0 2"/><geom type="plane" size="1 1 .1"/><geom type="capsule" size=".01 .03" pos="0 0 .1"/>
    <camera name="c" pos="0 -0.5 0.5" xyaxes="1 0 0 0 0.7 0.7"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    renderer = mujoco.Renderer(model, height, width)

    def step(_: int) -> None:
        renderer.update_scene(data, "c")
        renderer.render()

    fps = rate(step, seconds)
    renderer.close()
    return fps


def bench_render(seconds: float, seed: int) -> dict:
    results: dict = {"trivial_scene_fps": {}, "rigs": {}}
    for width, height in SIZES:
        results["trivial_scene_fps"][f"{width}x{height}"] = trivial_scene_fps(width, height, seconds)
    for name in digiteyes_env.RIG_NAMES:
        rig = digiteyes_env.rig(name, width=320, height=240)
        rng = np.random.default_rng(seed)
        states = [rig.model.sample_state(rng, margin=0.2) for _ in range(64)]
        per_size = {}
        for width, height in SIZES:
            cams = digiteyes_env.rig(name, width=width, height=height).cameras
            for sigma in (0.0, 2.0):
                renderer = HandRenderer(rig.model, cams, noise_sigma=sigma, seed=seed)
                fps = rate(lambda i, r=renderer, s=states: r.render(s[i % len(s)]), seconds)
                per_size[f"{width}x{height}" + ("" if sigma == 0 else f"_noise{sigma:g}")] = {
                    "frames_per_s": fps,
                    "images_per_s": fps * len(cams),
                }
                renderer.close()
        results["rigs"][name] = per_size
    return results


def print_render(results: dict) -> None:
    print("render: frames/s on one core (a frame = one image per camera)")
    print("  trivial MuJoCo scene: " + ", ".join(f"{k} {v:.0f}" for k, v in results["trivial_scene_fps"].items()))
    for name, per_size in results["rigs"].items():
        print(f"  {name:12s} " + ", ".join(f"{k} {v['frames_per_s']:.0f}" for k, v in per_size.items()))


SECTIONS = {"render": (bench_render, print_render)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="output folder (created)")
    parser.add_argument("--only", choices=sorted(SECTIONS), action="append", help="run only these sections")
    parser.add_argument("--seconds", type=float, default=1.5, help="timing window per measurement")
    parser.add_argument("--seed", type=int, default=0, help="seed of the benchmark states")
    parser.add_argument("--all-cores", action="store_true", help="do not pin the process to one core")
    args = parser.parse_args()
    if not args.all_cores and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "bench.json"
    report = json.loads(path.read_text()) if path.exists() else {}
    for section in args.only or list(SECTIONS):
        run, show = SECTIONS[section]
        report[section] = run(args.seconds, args.seed)
        path.write_text(json.dumps(report, indent=1))
        show(report[section])
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
