"""Benchmarks (not tests): speed measured side by side in one run, on one core.

    python scripts/bench.py --out out/bench                  # everything
    python scripts/bench.py --out out/bench --only render    # one section

Sections:
  render   rendered frames/s of every rig at 160x120, 320x240 and 640x480, beside a trivial
           MuJoCo scene (one capsule, same settings) as the floor of what MuJoCo can do here.
  tracker  Tracker.update frames/s and accuracy on a pre-rendered smooth sequence of every rig
           (sigma = 2 noise), beside a peer that fits the same residuals to the same measured
           features with scipy.optimize.least_squares ('trf', finite-difference Jacobian),
           timed in turn with it (a pass of the peer after each of the tracker's).
           Targets: mouse >= 1500 frames/s, full-stereo >= 300, >= 5x the peer at equal or
           better accuracy. Also timed, in turn on the same frames: the tracker without its
           occlusion and fast-motion extensions (the 1994 baseline; target: clean frames, free
           of self-occlusion, cost <= 1.3x it), without occlusion prediction (its share) and, on
           the rigs that fit the palm's outline, without the palm edges (their share, and the cost
           against the 1994 tracker without them).
  env      steps/s of DigitEyes/Pointing-v0 with the ideal and the tracker sensor, beside the
           floor of the tracker mode (render + Tracker.update alone on the same hand states).
           Targets: ideal >= 10,000 steps/s; the env adds <= 25% over the floor.
  confidence  the verification's and the global search's cost: Tracker.update on clean frames
           against the per-frame path alone (prediction + Gauss-Newton fit, the tracker as it was
           before it verified itself), the two advanced in turn frame by frame (target: <= +20%); the
           global search in frames/s (Tracker(q0=None) on random static poses); the env's
           steps/s over the steps on which the tracker was lost and searched (random actions
           until 150 such steps; target >= 20).
  study    the study engines (wall clock, every core): one small tracker study on 1 and 2
           local workers (target: 2 workers >= 1.6x faster on 2 cores, identical tables), and
           the per-job overhead of the local pool and of Ray on empty jobs.

The process pins itself to one CPU core, asks Mesa's llvmpipe, OpenBLAS and OpenCV for one
thread each (more would only spin on the one core), and times
with its own CPU time (`--wall` for wall time), so the numbers read as "per core" even while
the machine is shared. Results go to OUT/bench.json (each section written as it ends).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("LP_NUM_THREADS", "1")  # llvmpipe threads; must precede the GL context
# One core: helper threads would only spin on it (set before numpy loads its BLAS).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
from scipy.optimize import least_squares

import digiteyes_env
from agents.engine import write_json
from digiteyes_env.accuracy import PRIMARY_METRIC, accuracy, ground_truth, tips_in_view
from digiteyes_env.cli import out_dir, positive, rng_seed
from digiteyes_env.envs import DEFAULT_CAMERA_HZ, DEFAULT_CONTROL_HZ
from digiteyes_env.hand_sim import HandSimulation
from digiteyes_env.hard_cases import GOOD_MM, errors
from digiteyes_env.motion import finger_separation, respect_table
from digiteyes_env.render import HandRenderer
from tracker import Camera, HandModel, Tracker, TrackerConfig

SIZES = ((160, 120), (320, 240), (640, 480))
ALL_CORES = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else set()
"""The cores this process may use before it pins itself to one (the study section uses all)."""

clock = time.process_time
"""The benchmark clock: CPU seconds of this process (all its threads). On a shared machine
wall time mostly measures the neighbours; `--wall` switches to wall time."""


def rate(step: Callable[[int], object], seconds: float, min_calls: int = 20) -> float:
    """Calls per second of step(i), after a warm-up, over at least `seconds`."""
    for i in range(5):
        step(i)
    calls, start = 0, clock()
    while calls < min_calls or clock() - start < seconds:
        step(calls)
        calls += 1
    return calls / (clock() - start)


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


TRACKER_FRAMES = 300
"""Frames of each rig's sequence the tracker is timed on."""
PEER_FRAMES = 60
"""Leading frames the peer tracks; speed and accuracy are compared on these."""
TRACKER_NOISE = 2.0
TARGET_FPS = {"mouse": 1500.0, "full-stereo": 300.0}
TARGET_SPEEDUP = 5.0
TARGET_COST_VS_1994 = 1.3
"""Clean-frame cost of the tracker with its occlusion and fast-motion extensions, at most
this many times the 1994 tracker's (`TrackerConfig.without_extensions`)."""
ACCURACY_TOLERANCE = 1.1
"""The tracker's error may be this many times the peer's and still count as equal."""


def _track_timed(model: HandModel, cameras: list[Camera], q0: np.ndarray, images: list[list[np.ndarray]],
                 config: TrackerConfig | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Estimates (n, n_states), seconds per Tracker.update (n,) and lost flags (n,)."""
    trk = Tracker(model, cameras, q0, config)
    estimates, seconds, lost = [], [], []
    for frame in images:
        start = clock()
        estimates.append(trk.update(frame))
        seconds.append(clock() - start)
        lost.append(trk.report is not None and trk.report.lost)
    return np.array(estimates), np.array(seconds), np.array(lost)


def _tracks_side_by_side(model: HandModel, cameras: list[Camera], q0: np.ndarray, images: list[list[np.ndarray]],
                         configs: dict[str, TrackerConfig]) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """`_track_timed` of each config, the trackers updated in turn on each frame: a load
    spike on a shared machine then falls on every variant alike, not on whichever ran alone
    during it (the ratios between them are the measurement). The order turns by one each
    frame, so that no variant always runs first, on caches the previous frame's last one left."""
    trackers = {key: Tracker(model, cameras, q0, config) for key, config in configs.items()}
    runs: dict[str, tuple[list, list, list]] = {key: ([], [], []) for key in configs}
    keys = list(trackers)
    for i, frame in enumerate(images):
        for key in keys[i % len(keys):] + keys[:i % len(keys)]:
            trk = trackers[key]
            estimates, seconds, lost = runs[key]
            start = clock()
            estimates.append(trk.update(frame))
            seconds.append(clock() - start)
            lost.append(trk.report is not None and trk.report.lost)
    return {key: tuple(np.array(x) for x in run) for key, run in runs.items()}


def _peer_timed(model: HandModel, cameras: list[Camera], q0: np.ndarray, images: list[list[np.ndarray]],
                config: TrackerConfig | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The least-squares peer: estimates, seconds per frame (measure + least_squares) and
    residual evaluations per frame, finite-difference ones included."""
    trk = Tracker(model, cameras, q0, config)
    q = model.clip(q0)
    estimates, seconds, nfev = [], [], []
    for images_now in images:
        start = clock()
        frames = trk.check_images(images_now)
        measured, _ = trk.measure(frames, q)

        def fun(x: np.ndarray, measured=measured) -> np.ndarray:
            # clip keeps the quaternion unit, as the palm Jacobian of the residuals assumes.
            return trk.residuals(model.clip(x), measured, with_jacobian=False)[0]

        if sum(len(m.link_index) + len(m.tip_chain) for m in measured):  # else keep q, as the tracker does
            solution = least_squares(fun, q)
            q = model.clip(solution.x)
            nfev.append(solution.nfev + (solution.njev or 0) * model.n_states)
        else:
            nfev.append(0)
        seconds.append(clock() - start)
        estimates.append(q.copy())
    return np.array(estimates), np.array(seconds), np.array(nfev)


def bench_tracker(seconds: float, seed: int) -> dict:
    results: dict = {"frames": TRACKER_FRAMES, "peer_frames": PEER_FRAMES, "noise_sigma": TRACKER_NOISE,
                     "targets": {"frames_per_s": TARGET_FPS, "speedup": TARGET_SPEEDUP,
                                 "accuracy_tolerance": ACCURACY_TOLERANCE}, "rigs": {}}
    for name in digiteyes_env.RIG_NAMES:
        rig = digiteyes_env.rig(name, noise_sigma=TRACKER_NOISE, seed=seed)
        model, cameras = rig.model, rig.cameras
        truth = ground_truth(model, TRACKER_FRAMES + 1, seed)
        try:
            rig.render(truth[0])  # the GL context is made on the first frame: not rendering speed
            # Rendered before the tracker is timed, and timed themselves: the tracker's speed is
            # also given against rendering these very frames, a ratio that holds on any machine.
            start = clock()
            images = [rig.render(q) for q in truth[1:]]
            render_fps = len(images) / (clock() - start)
        finally:
            rig.close()
        _track_timed(model, cameras, truth[0], images[:5], rig.tracker_config)  # warm-up
        # The tracker is deterministic: repeats only lengthen the timing window. The 1994
        # baseline (occlusion and fast-motion extensions off) and the tracker without
        # occlusion prediction are timed side by side with it, frame by frame, on the same
        # frames.
        variants = {"default": rig.tracker_config, "1994": rig.tracker_config.without_extensions(),
                    "no_occlusion": replace(rig.tracker_config,
                                            occlusion=replace(rig.tracker_config.occlusion, enabled=False))}
        palm_edges = rig.tracker_config.palm_edge_weight > 0
        if palm_edges:  # and without the palm's outline in the fit (its share)
            variants["no_palm_edges"] = replace(rig.tracker_config, palm_edge_weight=0.0)
        times = {k: np.zeros(len(images)) for k in variants}
        peer_seconds = np.zeros(PEER_FRAMES)
        repeats, tracked = 0, 0.0
        while repeats == 0 or tracked < 3 * seconds:
            start = clock()
            runs = _tracks_side_by_side(model, cameras, truth[0], images, variants)
            tracked += clock() - start
            for key, result in runs.items():
                times[key] += result[1]
            estimate, _, lost = runs["default"]
            # The peer is timed in turn with the tracker, one pass of its frames after each of the
            # tracker's: both then see the same spells of machine load, and their ratio is the
            # measurement (timed once, apart, the same code's ratio spanned 2.7-5.2x on a loaded
            # machine). Deterministic, as the tracker: every pass gives the same estimates.
            peer_estimate, peer_dt, nfev = _peer_timed(model, cameras, truth[0], images[:PEER_FRAMES],
                                                       rig.tracker_config)
            peer_seconds += peer_dt
            repeats += 1
        per_frame = times["default"] / repeats
        # Clean frames: no self-occlusion in the true state (finger_separation >= 0).
        clean = np.array([finger_separation(model, cameras, q) >= 0 for q in truth[1:]])
        head = slice(0, PEER_FRAMES)
        tracker_fps = len(images) / per_frame.sum()
        tracker_head_fps = PEER_FRAMES / per_frame[head].sum()
        peer_fps = PEER_FRAMES * repeats / peer_seconds.sum()
        metric = PRIMARY_METRIC[model.palm]
        tracker_head = accuracy(model, truth[1:][head], estimate[head])
        peer_head = accuracy(model, truth[1:][head], peer_estimate)
        compared = [metric] if model.palm == "table" else [metric, "joint_rms_deg"]
        results["rigs"][name] = {
            "metric": metric,
            "compared_metrics": compared,
            "tracker_frames_per_s": tracker_fps,
            "tracker_frames_per_s_first_frames": tracker_head_fps,
            "render_frames_per_s": render_fps,
            "tracker_vs_render": tracker_fps / render_fps,
            "tracker_repeats": repeats,
            "clean_frames": int(clean.sum()),
            "cost_vs_1994_clean": float(times["default"][clean].sum() / times["1994"][clean].sum())
            if clean.any() else None,
            "cost_vs_1994_all": float(times["default"].sum() / times["1994"].sum()),
            # The baseline's own speed: a change to code both run (the fit, the verification) moves
            # it too, and so the cost against it by less than the tracker's own frames/s.
            "tracker_1994_frames_per_s": float(repeats * len(images) / times["1994"].sum()),
            "occlusion_share_all": float(1 - times["no_occlusion"].sum() / times["default"].sum()),
            "occlusion_share_clean": float(1 - times["no_occlusion"][clean].sum() / times["default"][clean].sum())
            if clean.any() else None,
            # The palm edges (`TrackerConfig.palm_edge_weight`; None where the rig has none):
            # their share of the time, and the cost against the 1994 tracker without them.
            "palm_edge_share_all": float(1 - times["no_palm_edges"].sum() / times["default"].sum())
            if palm_edges else None,
            "palm_edge_share_clean": float(1 - times["no_palm_edges"][clean].sum() / times["default"][clean].sum())
            if palm_edges and clean.any() else None,
            "cost_vs_1994_clean_without_palm_edges": float(times["no_palm_edges"][clean].sum()
                                                           / times["1994"][clean].sum())
            if palm_edges and clean.any() else None,
            "peer_frames_per_s": peer_fps,
            "speed_ratio": tracker_head_fps / peer_fps,
            "peer_residual_evaluations_per_frame": float(nfev.mean()),
            "tracker_accuracy": accuracy(model, truth[1:], estimate),
            "tracker_accuracy_first_frames": tracker_head,
            "peer_accuracy_first_frames": peer_head,
            "tracker_lost_fraction": float(lost.mean()),
            "tracker_lost_fraction_first_frames": float(lost[head].mean()),
            "true_tips_in_view": tips_in_view(model, cameras, truth[1:]),
            "true_tips_in_view_first_frames": tips_in_view(model, cameras, truth[1:][head]),
            "target_frames_per_s": TARGET_FPS.get(name),
            "meets_fps": None if name not in TARGET_FPS else bool(tracker_fps >= TARGET_FPS[name]),
            "meets_speedup": bool(tracker_head_fps / peer_fps >= TARGET_SPEEDUP),
            "accuracy_equal_or_better": bool(
                all(tracker_head[m] <= ACCURACY_TOLERANCE * peer_head[m] for m in compared)),
        }
    return results


def _verdict(ok: bool | None) -> str:
    return "" if ok is None else ("ok" if ok else "MISS")


def print_tracker(results: dict) -> None:
    n, p = results["frames"], results["peer_frames"]
    print(f"tracker: frames/s on one core (sigma {results['noise_sigma']:g}, rendering excluded); "
          f"peer = scipy least_squares trf, finite differences, same residuals and features")
    print(f"  {'rig':12s} {f'all {n} frames':>12s} {'target':>12s} {'render':>7s} {'ratio':>6s} | "
          f"{f'first {p}:':>10s} {'tracker':>8s} {'peer':>7s} {'ratio':>6s} {'target':>10s}")
    for name, r in results["rigs"].items():
        target = f">={r['target_frames_per_s']:.0f} {_verdict(r['meets_fps'])}" if r["target_frames_per_s"] else "-"
        speedup = f">={TARGET_SPEEDUP:g}x {_verdict(r['meets_speedup'])}"
        print(f"  {name:12s} {r['tracker_frames_per_s']:12.0f} {target:>12s} {r['render_frames_per_s']:7.0f} "
              f"{r['tracker_vs_render']:6.2f} | {'':10s} "
              f"{r['tracker_frames_per_s_first_frames']:8.0f} {r['peer_frames_per_s']:7.1f} {r['speed_ratio']:6.1f} "
              f"{speedup:>10s}")
    print(f"  accuracy, first {p} frames (tracker / peer; equal = within x{ACCURACY_TOLERANCE:g}), "
          f"and the tracker over all {n}:")
    print(f"  {'rig':12s} {'metric':24s} {'tracker':>8s} {'peer':>8s} {'verdict':>7s} {'in view':>7s} | "
          f"{'all frames':>10s} {'lost':>5s} {'in view':>7s}")
    for name, r in results["rigs"].items():
        for i, m in enumerate(r["compared_metrics"]):
            first = i == 0
            verdict = _verdict(r["accuracy_equal_or_better"]) if first else ""
            view = f"{r['true_tips_in_view_first_frames']:7.2f}" if first else ""
            tail = f"{r['tracker_lost_fraction']:5.2f} {r['true_tips_in_view']:7.2f}" if first else ""
            print(f"  {name if first else '':12s} {m:24s} {r['tracker_accuracy_first_frames'][m]:8.2f} "
                  f"{r['peer_accuracy_first_frames'][m]:8.2f} {verdict:>7s} {view:>7s} | "
                  f"{r['tracker_accuracy'][m]:10.2f} {tail}")
    print("  (render: frames/s rendering the same frames, ratio = tracker / render; in view: fraction of true "
          "fingertips inside the images; lost: frames the tracker reported lost)")
    print(f"  cost against the 1994 tracker (occlusion and fast-motion extensions off; target <= "
          f"{TARGET_COST_VS_1994:g}x on clean frames), the occlusion prediction's and the palm edges' shares of "
          f"the time, and the cost without the palm edges:")
    for name, r in results["rigs"].items():
        clean = "-" if r["cost_vs_1994_clean"] is None else f"{r['cost_vs_1994_clean']:.2f}x"
        share = "-" if r["occlusion_share_clean"] is None else f"{100 * r['occlusion_share_clean']:.0f}%"
        palm, palm_all = "", ""
        if r["palm_edge_share_all"] is not None:
            # A negative share: the rig is faster with them (a fit that holds the hand searches less).
            palm_clean = "-" if r["palm_edge_share_clean"] is None else f"{100 * r['palm_edge_share_clean']:+.0f}%"
            without = ("-" if r["cost_vs_1994_clean_without_palm_edges"] is None
                       else f"{r['cost_vs_1994_clean_without_palm_edges']:.2f}x")
            palm = f", palm edges {palm_clean} (without them {without})"
            palm_all = f", palm edges {100 * r['palm_edge_share_all']:+.0f}%"
        print(f"  {name:12s} clean frames {r['clean_frames']:4d}: {clean} "
              f"{_verdict(r['cost_vs_1994_clean'] is not None and r['cost_vs_1994_clean'] <= TARGET_COST_VS_1994)}"
              f", occlusion {share}{palm}; all frames: {r['cost_vs_1994_all']:.2f}x, occlusion "
              f"{100 * r['occlusion_share_all']:.0f}%{palm_all}; the 1994 tracker "
              f"{r['tracker_1994_frames_per_s']:.0f} frames/s")


ENV_ID = "DigitEyes/Pointing-v0"
ENV_TARGETS = {"ideal_steps_per_s": 10_000.0, "tracker_overhead": 0.25}


def _env_steps_per_s(sensor: str, actions: np.ndarray, seed: int, repeats: int = 3) -> tuple[float, np.ndarray]:
    """Best steps/s over `repeats` passes of the registered env (wrappers included) through a
    fixed action sequence (the best pass is the one least disturbed by the machine's other
    work), and the true hand states of the last pass."""
    import gymnasium as gym

    env = gym.make(ENV_ID, sensor=sensor)
    best = 0.0
    for _ in range(repeats):
        env.reset(seed=seed)
        states = []
        start = clock()
        for action in actions:
            _, _, terminated, truncated, info = env.step(action)
            states.append(info["hand_true"])
            if terminated or truncated:
                env.reset()
        best = max(best, len(actions) / (clock() - start))
    env.close()
    return best, np.array(states)


def bench_env(seconds: float, seed: int) -> dict:
    """Env steps/s in both sensor modes (the default control and camera rates), and the floor
    of the tracker mode side by side: rendering and tracking the camera's frames of the same
    hand states, nothing else, per env step."""
    rng = np.random.default_rng(seed)
    # A smooth random user (the tracker follows it): slow sinusoidal velocity commands.
    n = max(200, int(seconds * 200))
    phase, period = rng.uniform(0, 2 * np.pi, 8), rng.uniform(15, 40, 8)
    actions = (0.25 * np.sin(2 * np.pi * np.arange(n)[:, None] / period + phase)).astype(np.float32)
    ideal_actions = rng.uniform(-1, 1, (max(2000, int(seconds * 4_000)), 8)).astype(np.float32)
    ideal_rate, _ = _env_steps_per_s("ideal", ideal_actions, seed)
    # Where the ideal step goes: the hand simulation alone (the command, the limits and the
    # table constraint, the env's default hand) on the same actions, best of three passes.
    hand = HandSimulation(HandModel.mouse())
    hand_rate = 0.0
    for _ in range(3):
        hand.reset()
        motor_rng = np.random.default_rng(seed)
        start = clock()
        for action in ideal_actions.astype(np.float64):
            hand.step(action, 1.0 / DEFAULT_CONTROL_HZ, motor_rng)
        hand_rate = max(hand_rate, len(ideal_actions) / (clock() - start))
    tracker_rate, states = _env_steps_per_s("tracker", actions, seed)
    # The floor: rendering and tracking what the env's camera saw (every `steps_per_frame`-th
    # step's hand, near enough to its capture instants), per env step.
    steps_per_frame = round(DEFAULT_CONTROL_HZ / DEFAULT_CAMERA_HZ)
    captured = states[steps_per_frame - 1::steps_per_frame]
    rig = digiteyes_env.rig("mouse", noise_sigma=2.0, seed=seed)
    floor_rate = 0.0
    for _ in range(3):  # best of three, as for the env
        trk = Tracker(rig.model, rig.cameras, rig.model.start_state(), rig.tracker_config)
        start = clock()
        for q in captured:
            trk.update(rig.render(q))
        floor_rate = max(floor_rate, steps_per_frame * len(captured) / (clock() - start))
    rig.close()
    return {"env": ENV_ID, "ideal_steps_per_s": ideal_rate, "hand_simulation_steps_per_s": hand_rate,
            "hand_simulation_share": ideal_rate / hand_rate, "tracker_steps_per_s": tracker_rate,
            "floor_render_plus_tracker_per_s": floor_rate, "tracker_overhead": floor_rate / tracker_rate - 1.0,
            "targets": ENV_TARGETS}


def print_env(results: dict) -> None:
    t = results["targets"]
    print(f"env: {results['env']} steps/s on one core (wrappers included)")
    print(f"  ideal sensor    {results['ideal_steps_per_s']:8.0f}   target >= {t['ideal_steps_per_s']:.0f}; the hand "
          f"simulation alone {results['hand_simulation_steps_per_s']:.0f}: "
          f"{100 * results['hand_simulation_share']:.0f}% of the step")
    print(f"  tracker sensor  {results['tracker_steps_per_s']:8.0f}   floor (render + tracker of its frames alone) "
          f"{results['floor_render_plus_tracker_per_s']:.0f}: overhead {100 * results['tracker_overhead']:+.0f}% "
          f"(target <= {100 * t['tracker_overhead']:.0f}%)")


CONFIDENCE_TARGETS = {"clean_frame_cost_increase": 0.20, "env_steps_per_s_while_lost": 20.0}
ENV_SEARCHED_STEPS = 150


def _fit_and_update_side_by_side(model: HandModel, cameras: list[Camera], q0: np.ndarray,
                                 images: list[list[np.ndarray]], config: TrackerConfig) -> tuple[float, float]:
    """CPU seconds of the per-frame fit alone and of `Tracker.update` over the same frames,
    two trackers advanced in turn on each frame (a load spike falls on both alike), in
    alternating order. The fit alone (`Tracker.fit`) is the tracker as it ran before it
    verified itself: prediction from the last two estimates and the Gauss-Newton fit, no
    verification, no polish, no search. Each tracker has its own copy of the model: they
    track the same states, and one model's cache of recent poses would hand the second on
    each frame the first one's forward kinematics."""
    fit_only, updated = Tracker(copy.deepcopy(model), cameras, q0, config), Tracker(model, cameras, q0, config)
    fit_seconds = update_seconds = 0.0
    for i, frame in enumerate(images):
        # Alternating which runs first: the second finds the image (and more) in the caches.
        for path in ("fit", "update") if i % 2 == 0 else ("update", "fit"):
            start = clock()
            if path == "fit":
                fit_only.fit(frame)
                fit_seconds += clock() - start
            else:
                updated.update(frame)
                update_seconds += clock() - start
    return fit_seconds, update_seconds


def bench_confidence(seconds: float, seed: int) -> dict:
    import gymnasium as gym

    results: dict = {"targets": CONFIDENCE_TARGETS, "rigs": {}}
    for name in digiteyes_env.RIG_NAMES:
        rig = digiteyes_env.rig(name, noise_sigma=TRACKER_NOISE, seed=seed)
        model, cameras = rig.model, rig.cameras
        truth = ground_truth(model, 101, seed)
        rng = np.random.default_rng(seed)
        poses = [respect_table(model, model.sample_state(rng, margin=0.0)) for _ in range(10)]
        try:
            images = [rig.render(q) for q in truth[1:]]
            static = [rig.render(q) for q in poses]
        finally:
            rig.close()
        _fit_and_update_side_by_side(model, cameras, truth[0], images[:5], rig.tracker_config)  # warm-up
        fit_seconds = update_seconds = 0.0
        passes, start = 0, clock()
        while passes < 5 or clock() - start < 2 * seconds:
            fit_more, update_more = _fit_and_update_side_by_side(model, cameras, truth[0], images, rig.tracker_config)
            fit_seconds, update_seconds, passes = fit_seconds + fit_more, update_seconds + update_more, passes + 1
        trk = Tracker(model, cameras, None, rig.tracker_config)
        found, start = 0, clock()
        for q, frame in zip(poses, static, strict=True):
            trk.reset(None)
            estimate = trk.update(frame)
            assert trk.report is not None
            found += bool(trk.report.reacquired) and max(errors(model, model, estimate, q)) <= GOOD_MM
        search_fps = len(static) / (clock() - start)
        results["rigs"][name] = {
            "fit_only_frames_per_s": passes * len(images) / fit_seconds,
            "update_frames_per_s": passes * len(images) / update_seconds, "passes": passes,
            "clean_frame_cost_increase": update_seconds / fit_seconds - 1.0,
            "search_frames_per_s": search_fps, "search_found_within_2mm": found, "search_poses": len(static),
        }
    env = gym.make(ENV_ID)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    lost_time, lost_steps, all_time, steps = 0.0, 0, 0.0, 0
    # Until enough searched steps for a steady rate (31 of them, as once, gave 19-23 steps/s).
    while (lost_steps < ENV_SEARCHED_STEPS or steps < int(seconds * 100)) and steps < 50 * ENV_SEARCHED_STEPS:
        start = clock()
        _, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 8).astype(np.float32))
        spent = clock() - start
        all_time, steps = all_time + spent, steps + 1
        searched = info["frame_fresh"] and (info["lost"] or info["tracker"]["reacquired"])
        if searched:
            lost_time, lost_steps = lost_time + spent, lost_steps + 1
        if terminated or truncated:
            env.reset()
    env.close()
    results["env"] = {"env": ENV_ID, "steps": steps, "steps_per_s": steps / all_time,
                      "steps_searched": lost_steps,
                      "steps_per_s_while_lost": lost_steps / lost_time if lost_time else None}
    return results


def print_confidence(results: dict) -> None:
    t = results["targets"]
    print("confidence: per-frame cost of the verification and the global search (one core)")
    print(f"  {'rig':12s} {'fit only':>9s} {'update':>9s} {'increase':>9s} {'target':>7s} | {'search/s':>8s} "
          f"{'found':>6s}")
    for name, r in results["rigs"].items():
        ok = "ok" if r["clean_frame_cost_increase"] <= t["clean_frame_cost_increase"] else "MISS"
        print(f"  {name:12s} {r['fit_only_frames_per_s']:9.0f} {r['update_frames_per_s']:9.0f} "
              f"{100 * r['clean_frame_cost_increase']:+8.0f}% {ok:>7s} | {r['search_frames_per_s']:8.1f} "
              f"{r['search_found_within_2mm']:3d}/{r['search_poses']}")
    e = results["env"]
    lost = e["steps_per_s_while_lost"]
    verdict = "-" if lost is None else ("ok" if lost >= t["env_steps_per_s_while_lost"] else "MISS")
    print(f"  env {e['env']} random actions: {e['steps_per_s']:.0f} steps/s; on the {e['steps_searched']} steps the "
          f"tracker searched: {'-' if lost is None else f'{lost:.1f}'} steps/s (target >= "
          f"{t['env_steps_per_s_while_lost']:.0f} {verdict})")


def machine(args: argparse.Namespace) -> dict:
    """What the absolute figures came from: CPU, cores used, clock, GL backend, library versions."""
    import platform

    import mujoco

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"cpu": cpu, "cores_seen": os.cpu_count(), "cores_used": "all" if args.all_cores else 1,
            "clock": "wall" if args.wall else "process CPU time", "MUJOCO_GL": os.environ.get("MUJOCO_GL"),
            "mujoco": mujoco.__version__, "numpy": np.__version__, "python": platform.python_version()}


STUDY_JOBS = 8
"""Pointing jobs of the engine benchmark (equal size: the tracker, the scripted user, 2 episodes of 6 trials)."""
OVERHEAD_JOBS = 40
"""Empty jobs the per-job overhead of each engine is timed on."""
STUDY_TARGET_SPEEDUP = 1.6
"""2 local workers against 1 on this 2-core machine."""
STUDY_REPEATS = 2
"""Passes of each worker count (best kept)."""


def bench_study(seconds: float, seed: int) -> dict:
    """The study engines side by side, on the wall clock and on every core (the study runs
    worker processes; `--all-cores` or not, the pinning is lifted for this section): one
    small tracker study on 1 and 2 local workers (speedup, pool start-up included), and empty
    jobs on the local pool and on a local Ray instance (per-job overhead; Ray's start-up apart)."""
    import tempfile

    from agents.engine import Job, run_jobs
    from agents.study import StudySpec, run_study

    pinned = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    if pinned is not None:
        os.sched_setaffinity(0, ALL_CORES)
    spec = StudySpec.from_dict({"grid": {"mapping": ["plain", "one_euro"], "sensor": ["tracker"]},
                                "seeds": list(range(seed, seed + STUDY_JOBS // 2)), "episodes": 2,
                                "trials_per_episode": 6, "name": "bench"})
    results: dict = {"jobs": len(spec.jobs()), "cores": len(ALL_CORES), "load_before": os.getloadavg(),
                     "target_speedup": STUDY_TARGET_SPEEDUP}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            # Interleaved repeats, the best of each kept: the passes least disturbed by the
            # machine's other work (a fresh folder each time, so every job runs).
            for repeat in range(STUDY_REPEATS):
                for workers in (1, 2):
                    start = time.perf_counter()
                    run_study(spec, Path(tmp) / f"w{workers}_{repeat}", workers=workers, progress=False, plots=False)
                    seconds = time.perf_counter() - start
                    key = f"local_{workers}_workers_s"
                    results[key] = min(results.get(key, math.inf), seconds)
                    results.setdefault(f"{key}_all", []).append(seconds)
            same = all((Path(tmp) / "w1_0" / f).read_text() == (Path(tmp) / f"w2_{r}" / f).read_text()
                       for f in ("jobs.csv", "trials.csv") for r in range(STUDY_REPEATS))
            noop = [Job(key=str(i), fn="agents.engine:noop_job", kwargs={"value": i}) for i in range(OVERHEAD_JOBS)]
            start = time.perf_counter()
            run_jobs(noop, Path(tmp) / "noop_local", job_fields=("value",), workers=2, progress=False)
            results["local_overhead_per_job_s"] = (time.perf_counter() - start) / OVERHEAD_JOBS
            try:
                import ray
            except ImportError:
                results["ray"] = "not installed"
            else:
                start = time.perf_counter()
                ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
                results["ray_init_s"] = time.perf_counter() - start
                start = time.perf_counter()
                run_jobs(noop, Path(tmp) / "noop_ray", job_fields=("value",), engine="ray", workers=2, progress=False)
                results["ray_overhead_per_job_s"] = (time.perf_counter() - start) / OVERHEAD_JOBS
                ray.shutdown()
    finally:
        if pinned is not None:
            os.sched_setaffinity(0, pinned)
    results["speedup_2_vs_1"] = results["local_1_workers_s"] / results["local_2_workers_s"]
    autogroup = Path("/proc/sys/kernel/sched_autogroup_enabled")
    results["autogroup_scheduling"] = autogroup.exists() and autogroup.read_text().strip() == "1"
    results["identical_tables"] = same
    results["load_after"] = os.getloadavg()
    return results


def print_study(results: dict) -> None:
    ok = results["speedup_2_vs_1"] >= results["target_speedup"]
    print(f"study engines: {results['jobs']} tracker pointing jobs, wall clock, {results['cores']} cores "
          f"(load average {results['load_before'][0]:.1f} before, {results['load_after'][0]:.1f} after)")
    print(f"  local, best of {len(results['local_1_workers_s_all'])}: 1 worker {results['local_1_workers_s']:.1f} s, "
          f"2 workers {results['local_2_workers_s']:.1f} s: "
          f"{results['speedup_2_vs_1']:.2f}x (target >= {results['target_speedup']:g}x {'ok' if ok else 'MISS'}); "
          f"tables identical: {results['identical_tables']}")
    if results.get("autogroup_scheduling") and results["load_before"][0] > results["cores"]:
        print("  (the kernel shares the CPU between sessions, not processes (autogroup): while other sessions keep "
              "the cores busy, a second worker only splits this session's share; the speedup needs a quiet machine)")
    ray_text = (f"Ray {1000 * results['ray_overhead_per_job_s']:.1f} ms (start-up {results['ray_init_s']:.1f} s)"
                if "ray_overhead_per_job_s" in results else f"Ray {results.get('ray')}")
    print(f"  per-job overhead (empty jobs, 2 workers): local pool {1000 * results['local_overhead_per_job_s']:.1f} ms "
          f"(pool start-up included), {ray_text}")


SECTIONS = {"render": (bench_render, print_render), "tracker": (bench_tracker, print_tracker),
            "confidence": (bench_confidence, print_confidence),
            "env": (bench_env, print_env), "study": (bench_study, print_study)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=out_dir, required=True, help="output folder (created)")
    parser.add_argument("--only", choices=sorted(SECTIONS), action="append", help="run only these sections")
    parser.add_argument("--seconds", type=positive, default=1.5, help="timing window per measurement")
    parser.add_argument("--seed", type=rng_seed, default=0, help="seed of the benchmark states")
    parser.add_argument("--all-cores", action="store_true", help="do not pin the process to one core")
    parser.add_argument("--wall", action="store_true", help="time with the wall clock instead of CPU time")
    args = parser.parse_args()
    if args.wall:
        global clock
        clock = time.perf_counter
    if not args.all_cores and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
        import cv2

        cv2.setNumThreads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "bench.json"
    report = json.loads(path.read_text()) if path.exists() else {}
    report["machine"] = machine(args)  # absolute figures mean something only beside the machine
    print("machine: " + ", ".join(f"{k} {v}" for k, v in report["machine"].items()))
    for section in args.only or list(SECTIONS):
        run, show = SECTIONS[section]
        report[section] = run(args.seconds, args.seed)
        write_json(path, report)  # a section interrupted leaves the finished ones readable
        show(report[section])
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
