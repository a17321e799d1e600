"""Compare interface mappings of the 3D mouse: pointing performance, latency, decoupling, noise.

    python scripts/evaluate_mappings.py --out runs/mappings                       # all presets, scripted user
    python scripts/evaluate_mappings.py --out runs/mappings --sensor ideal \\
        --users scripted,learned:runs/ppo_ideal/model.zip --seeds 0,1,2 --workers 2

For every mapping (digiteyes_env.interface.MAPPING_PRESETS: the paper's plain scaling, the
1€-filtered cursor, gains 0.5 and 2), user and seed, through the whole loop (camera ->
DigitEyes tracker -> mapping, or the ideal sensor):

- **pointing**: the user runs ``--episodes`` episodes of DigitEyes/Pointing-v0; the trial
  records (``info["trial"]``) give the ISO 9241-411 throughput (bits/s, mean of the
  per-condition IDe / MT, `tasks.metrics.fitts_analysis`), the error rate (misses and
  timeouts over trials), the success rate (hits over trials) and the mean movement time.
- **latency** (s, measured, never read from the configuration): DigitEyes/Free-v0 is driven
  by a band-limited random hand motion (palm x, palm z and index height at once: sums of
  sinusoids of random phase between 0.1 and 1 Hz, small and slow enough for the tracker to follow);
  the lag of the cursor (``info["cursor"]``) behind the cursor the unfiltered mapping gives
  for the true hand is estimated by cross-correlating their first differences
  (`tasks.metrics.latency_from_signals`, 3 channels, sub-sample parabola refinement). This
  is the end-to-end latency: camera rate, processing delay, tracker lag and cursor filter
  together. ``latency_sensor_s`` is the lag
  behind ``info["cursor_true"]`` (the same mapping, filter included, on the true hand): the
  sensor's share alone.
- **decoupling matrix** M (3 × 4): the hand is moved in separate segments, one controlled
  DOF at a time, out and back (palm x only, index height only, palm z only, and the thumb
  "button" only), each followed by a hold; M = `tasks.metrics.decoupling_matrix` of the
  estimated cursor's changes (averaged over the end of each hold, `segment_deltas`) against
  the inputs' changes. Inputs: the intended cursor move of each DOF (the unfiltered,
  uncoupled mapping of the true hand: display m) and the thumb angle (rad). So M[:, :3] is
  the identity for a perfectly decoupled mapping (M[i, j]: display metres cursor i moves per
  display metre DOF j was meant to move), and M[:, 3] the cursor drift per radian of a
  button press (the paper's largest coupling error). ``crosstalk`` = max |M[:, :3] - diag|
  off the diagonal; ``thumb_to_height`` = M[1, 3].
- **noise amplification** (per cursor DOF x, y, z): the hand is held still at its start
  pose; amplification_j = std(cursor_j) / std(u_j(hand_est)), where u = (palm_x, index
  fingertip height from the estimated state's kinematics, palm_z) in hand metres. It reads
  "display metres of cursor jitter per metre of hand-estimate jitter": the paper's plain
  scaling gives exactly its gains (4, 5, 5); a filter lowers it. ``jitter_mm_*`` is std of
  the cursor itself (display mm). With a noise-free ideal sensor both stds are 0 (nan).

The latency, decoupling and noise measurements depend on mapping, sensor and seed, not on
the user: they run once per (mapping, seed) and are joined to each user's row.

Writes under --out: results.csv (one row per mapping × user × seed, appended as each
finishes), summary.json (means and stds over seeds, mean decoupling matrices), and plots
pointing.png (throughput and error rate by mapping and user), latency.png, noise.png,
decoupling.png (heatmaps). Every job builds its own envs in its own worker process.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("LP_NUM_THREADS", "1")  # llvmpipe threads per GL context
os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import digiteyes_env  # noqa: F401  (registers the envs)
from agents.base import RandomUser
from digiteyes_env.interface import MAPPING_PRESETS, MappingConfig, ScalingMapping
from digiteyes_env.sensor import SensorConfig
from tasks import PointingConfig, decoupling_matrix, fitts_analysis, latency_from_signals, segment_deltas

DOFS = ("x", "y", "z")
"""Cursor DOFs: pole base x, cursor height y, pole base z."""
DECOUPLING_INPUTS = ("x", "y", "z", "thumb")
"""Columns of the decoupling matrix: intended cursor moves (display m) and the thumb (rad)."""
POINTING_COLUMNS = ("throughput", "error_rate", "success_rate", "movement_time", "n_trials")
INTERFACE_COLUMNS = (
    "latency_s", "latency_sensor_s", "crosstalk", "thumb_to_height",
    *(f"decoupling_{o}_{i}" for o in DOFS for i in DECOUPLING_INPUTS),
    *(f"noise_amplification_{d}" for d in DOFS), *(f"jitter_mm_{d}" for d in DOFS), "lost_fraction",
)
CSV_COLUMNS = ("mapping", "user", "seed", "sensor", *POINTING_COLUMNS, *INTERFACE_COLUMNS, "wall_s")


# ---------------------------------------------------------------------- users
def check_user_spec(spec: str) -> None:
    """Fail early, in the main process, on a user that cannot be made (missing module or model)."""
    kind, _, arg = spec.partition(":")
    if kind == "scripted":
        try:
            import agents.scripted  # noqa: F401
        except ImportError as e:
            raise SystemExit(f"--users scripted: the scripted user (agents/scripted.py, ScriptedUser) is not "
                             f"available ({e}); use --users random or learned:PATH meanwhile") from e
    elif kind == "learned":
        from agents.learned import algo_of

        if not arg:
            raise SystemExit("--users learned:PATH needs the path of a model.zip (scripts/train_user.py --out DIR)")
        algo_of(Path(arg) / "model.zip" if Path(arg).is_dir() else arg)  # raises FileNotFoundError / ValueError
    elif kind != "random":
        raise SystemExit(f"unknown user {spec!r}: use scripted, random or learned:PATH")


def make_user(spec: str, env: gym.Env, seed: int) -> Any:
    """A User for the env from its spec: "scripted", "random" or "learned:PATH"."""
    kind, _, arg = spec.partition(":")
    if kind == "scripted":
        from agents.scripted import ScriptedUser, ScriptedUserConfig

        return ScriptedUser(env, config=ScriptedUserConfig(), seed=seed)
    if kind == "learned":
        from agents.learned import LearnedUser

        return LearnedUser.load(arg, env=env)
    if kind == "random":
        return RandomUser(env, seed)
    raise ValueError(f"unknown user {spec!r}")


def user_label(spec: str) -> str:
    """Short name of a user for tables and plots: learned:runs/x/model.zip -> learned:x."""
    kind, _, arg = spec.partition(":")
    if kind != "learned":
        return spec
    p = Path(arg)
    return f"learned:{(p.parent.name if p.suffix == '.zip' else p.name) or arg}"


# ---------------------------------------------------------------------- envs
def env_kwargs(options: Mapping[str, Any], mapping: str | MappingConfig) -> dict[str, Any]:
    """gym.make kwargs from the command-line env options and a mapping (name or config)."""
    hz = float(options.get("control_hz", 10.0))
    camera_hz = options.get("camera_hz") or hz
    sensor = SensorConfig(mode=options.get("sensor", "tracker"), camera_hz=camera_hz,
                          processing_delay=float(options.get("processing_delay", 0.0)),
                          image_noise=float(options.get("image_noise", 2.0)),
                          ideal_noise_translation=float(options.get("ideal_noise_translation", 0.0)),
                          ideal_noise_angle=float(options.get("ideal_noise_angle", 0.0)))
    return {"sensor": sensor, "mapping": mapping, "control_hz": hz}


# ---------------------------------------------------------------------- pointing
def pointing_metrics(trials: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """Throughput (bits/s, ISO 9241-411 mean of per-condition IDe/MT), error rate, success
    rate (hits / trials), mean movement time (s) and trial count of pointing trial records."""
    if len(trials) == 0:
        return {"throughput": math.nan, "error_rate": math.nan, "success_rate": math.nan,
                "movement_time": math.nan, "n_trials": 0}
    analysis = fitts_analysis(trials)
    return {
        "throughput": float(analysis.throughput),
        "error_rate": float(analysis.error_rate),
        "success_rate": float(np.mean([bool(t["hit"]) for t in trials])),
        "movement_time": float(np.mean([float(t["movement_time"]) for t in trials])),
        "n_trials": len(trials),
    }


def run_pointing(env: gym.Env, user: Any, episodes: int, seed: int) -> list[dict[str, Any]]:
    """Trial records of ``episodes`` pointing episodes (env seeds seed·1000 + episode)."""
    trials = []
    for episode in range(episodes):
        obs, info = env.reset(seed=seed * 1000 + episode)
        user.reset(obs, info)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(user.act(obs, info))
            if "trial" in info:
                trials.append(info["trial"])
            done = terminated or truncated
    return trials


# ---------------------------------------------------------------------- the measuring apparatus
class HandDriver:
    """Moves the simulated hand along prescribed paths: the experimenter's apparatus, not a
    user (it reads ``info["hand_true"]`` to servo). Paths are given as intended cursor
    positions, turned into hand states by the inverse of the env's mapping without its
    coupling, filter and clipping (palm x, z linearly; the cursor height by ``index_mcp``
    alone, pip and dip held, inverted through the hand model's kinematics)."""

    def __init__(self, env: gym.Env) -> None:
        base = env.unwrapped
        self.model = base.model
        self.dt = float(base.dt)
        self.max_speed = np.asarray(base.hand.max_speed, dtype=float)
        mapping = base.mapping.mapping if hasattr(base.mapping, "mapping") else base.mapping
        self.scaling = mapping.config
        self.nominal = ScalingMapping(self.model, replace(self.scaling, coupling=()))
        m = self.model
        self.i_x, self.i_z, self.i_mcp, self.i_thumb = (m.state_index(n) for n in
                                                         ("palm_x", "palm_z", "index_mcp", "thumb_abd"))
        self.rest = m.start_state()
        mcp = np.linspace(-0.95, -0.3, 131)  # fingertip well above the table, well inside the limits
        heights = []
        for v in mcp:
            q = self.rest.copy()
            q[self.i_mcp] = v
            heights.append(self.nominal.raw_cursor(q)[1])
        heights = np.array(heights)
        order = np.argsort(heights)
        if not np.all(np.diff(heights[order]) > 0):
            raise RuntimeError("cursor height is not monotone in index_mcp: cannot invert the mapping")
        self._y_grid, self._mcp_grid = heights[order], mcp[order]
        ws = self.scaling.workspace
        c = self.scaling
        reach_x = [c.gain * c.palm_gain[0] * (v - c.palm_centre[0]) + ws.centre[0]
                   for v in (m.lower[self.i_x], m.upper[self.i_x])]
        reach_z = [c.gain * c.palm_gain[1] * (v - c.palm_centre[1]) + ws.centre[2]
                   for v in (m.lower[self.i_z], m.upper[self.i_z])]
        reach = np.array([sorted(reach_x), [self._y_grid[0], self._y_grid[-1]], sorted(reach_z)])
        inner = np.stack([np.asarray(ws.low) + 0.02, np.asarray(ws.high) - 0.02], axis=1)
        low, high = np.maximum(reach[:, 0], inner[:, 0]), np.minimum(reach[:, 1], inner[:, 1])
        self.centre = (low + high) / 2
        """Centre (3,) of the intended-cursor box every path stays in (display m)."""
        self.half_range = (high - low) / 2
        """Half sizes (3,) of that box: the hand can reach it and the cursor is not clipped there."""

    def nominal_cursor(self, q: np.ndarray) -> np.ndarray:
        """The intended cursor (3,) of a hand state: the mapping without coupling, filter, clipping."""
        return self.nominal.raw_cursor(q)

    def state_for(self, cursor: np.ndarray, thumb: float | None = None) -> np.ndarray:
        """A hand state (rest pose otherwise) whose intended cursor is ``cursor`` (3,)."""
        c = self.scaling
        q = self.rest.copy()
        ws_centre = c.workspace.centre
        q[self.i_x] = (cursor[0] - ws_centre[0]) / (c.gain * c.palm_gain[0]) + c.palm_centre[0]
        q[self.i_z] = (cursor[2] - ws_centre[2]) / (c.gain * c.palm_gain[1]) + c.palm_centre[1]
        q[self.i_mcp] = float(np.interp(cursor[1], self._y_grid, self._mcp_grid))
        if thumb is not None:
            q[self.i_thumb] = thumb
        return q

    def action(self, q_now: np.ndarray, q_goal: np.ndarray) -> np.ndarray:
        """The velocity command taking q_now to q_goal in one step (clipped to [-1, 1])."""
        return np.clip((q_goal - q_now) / (self.max_speed * self.dt), -1.0, 1.0).astype(np.float32)

    def drive(self, env: gym.Env, goals: np.ndarray, seed: int) -> dict[str, np.ndarray]:
        """Reset (seed) and servo the hand through ``goals`` (n, n_states), one per step.

        Returns per step (the reset sample first): t (n+1,), hand_true, hand_est (n+1, n_states),
        cursor, cursor_true, nominal (n+1, 3; nominal = the intended cursor of hand_true), lost."""
        _, info = env.reset(seed=seed)
        rec: dict[str, list] = {k: [] for k in ("t", "hand_true", "hand_est", "cursor", "cursor_true", "lost")}

        def keep(info: dict) -> None:
            for k in rec:
                rec[k].append(np.array(info[k], dtype=float))

        keep(info)
        for goal in goals:
            _, _, _, _, info = env.step(self.action(info["hand_true"], goal))
            keep(info)
        out = {k: np.array(v) for k, v in rec.items()}
        out["nominal"] = np.array([self.nominal_cursor(q) for q in out["hand_true"]])
        return out


def smooth_path(n: int, dt: float, rng: np.random.Generator, f_low: float = 0.1, f_high: float = 1.0,
                components: int = 6) -> np.ndarray:
    """A band-limited random signal (n,) in [-1, 1] starting at 0: a sum of ``components``
    sinusoids with frequencies uniform in [f_low, f_high] Hz and random phases, scaled to peak 1."""
    t = np.arange(1, n + 1) * dt
    f = rng.uniform(f_low, f_high, components)
    phase = rng.uniform(0, 2 * np.pi, components)
    s = np.sum(np.sin(2 * np.pi * f[:, None] * t[None, :] + phase[:, None]) - np.sin(phase[:, None]), axis=0)
    return s / max(float(np.max(np.abs(s))), 1e-12)


def measure_latency(env: gym.Env, seed: int, seconds: float = 40.0, amplitude: float = 0.2,
                    settle: float = 2.0) -> dict[str, float]:
    """End-to-end latency (s) of the env's loop from a band-limited random hand motion (see the
    module docstring): ``latency_s`` behind the intended cursor of the true hand,
    ``latency_sensor_s`` behind ``info["cursor_true"]``. amplitude: fraction of the reachable,
    unclipped cursor box the motion spans (small: the tracker must follow); settle: seconds
    ramped in and then dropped.

    The signals are correlated as first differences (cursor velocities): the lag of a
    derivative is the lag of the signal, and its correlation peak is sharp and free of the
    slow drift that biases the peak of a slowly varying signal's own correlation (at 100 Hz,
    a 0.05-0.3 Hz motion gave lags off by up to 20 ms; differenced, 0.1-1 Hz: within 1 ms)."""
    driver = HandDriver(env)
    rng = np.random.default_rng(seed)
    n = round(seconds / driver.dt)
    ramp = np.clip(np.arange(1, n + 1) * driver.dt / settle, 0, 1)
    paths = np.stack([smooth_path(n, driver.dt, rng) for _ in DOFS], axis=1)
    rest_cursor = driver.nominal_cursor(driver.rest)
    cursor_goals = rest_cursor + ramp[:, None] * (driver.centre + amplitude * driver.half_range * paths - rest_cursor)
    goals = np.array([driver.state_for(c) for c in cursor_goals])
    rec = driver.drive(env, goals, seed)
    keep = rec["t"] >= settle
    t, cursor = rec["t"][keep], rec["cursor"][keep]
    ws = driver.scaling.workspace
    intended = ws.clip(rec["nominal"][keep])

    def lag(reference: np.ndarray) -> float:
        return latency_from_signals(t[1:], np.diff(reference, axis=0), np.diff(cursor, axis=0), max_lag=1.0)

    return {
        "latency_s": lag(intended),
        "latency_sensor_s": lag(rec["cursor_true"][keep]),
        "lost_fraction": float(np.mean(rec["lost"])),
    }


def measure_decoupling(env: gym.Env, seed: int, move: float = 1.5, hold: float = 2.0, average: float = 0.5,
                       amplitude: float = 0.6, thumb_angle: float = 0.6) -> dict[str, Any]:
    """Decoupling matrix M (3 × 4) of the env's loop (see the module docstring).

    Eight segments: each input (x, y, z intended-cursor moves; the thumb) moved out by
    ``amplitude`` of its reachable half range (the thumb to ``thumb_angle`` rad) and back, in
    ``move`` seconds (minimum-jerk), each followed by ``hold`` seconds still. The cursor and the
    inputs are averaged over the last ``average`` seconds of each hold and before the first
    segment; `segment_deltas` of those averages give the changes M is fitted to."""
    driver = HandDriver(env)
    dt = driver.dt
    n_move, n_hold, n_avg = (max(1, round(s / dt)) for s in (move, hold, average))
    tau = np.arange(1, n_move + 1) / n_move
    profile = 10 * tau**3 - 15 * tau**4 + 6 * tau**5  # minimum jerk 0 -> 1
    start = driver.nominal_cursor(driver.rest)
    rest_thumb = float(driver.rest[driver.i_thumb])
    goals = [np.repeat(driver.rest[None], n_hold, axis=0)]  # settle before the first segment
    windows = [(n_hold - n_avg + 1, n_hold + 1)]  # sample indices (rec has the reset sample first)
    for j, name in enumerate(DECOUPLING_INPUTS):
        for out_and_back in (profile, 1 - profile):
            if name == "thumb":
                seg = [driver.state_for(start, thumb=rest_thumb + (thumb_angle - rest_thumb) * p)
                       for p in out_and_back]
            else:
                offset = np.zeros(3)
                offset[j] = amplitude * driver.half_range[j]
                seg = [driver.state_for(start + p * offset) for p in out_and_back]
            goals.append(np.array(seg))
            goals.append(np.repeat(np.array(seg[-1])[None], n_hold, axis=0))
            end = sum(len(g) for g in goals)
            windows.append((end - n_avg + 1, end + 1))
    rec = driver.drive(env, np.concatenate(goals), seed)
    inputs = np.column_stack([rec["nominal"], rec["hand_true"][:, driver.i_thumb]])
    held_in = np.array([inputs[a:b].mean(axis=0) for a, b in windows])
    held_out = np.array([rec["cursor"][a:b].mean(axis=0) for a, b in windows])
    segments = [(k, k + 1) for k in range(len(windows) - 1)]
    m = decoupling_matrix(segment_deltas(held_in, segments), segment_deltas(held_out, segments))
    translation = m[:, :3]
    off_diagonal = translation - np.diag(np.diag(translation))
    return {"decoupling": m, "crosstalk": float(np.max(np.abs(off_diagonal))), "thumb_to_height": float(m[1, 3])}


def measure_noise(env: gym.Env, seed: int, seconds: float = 20.0, settle: float = 1.0) -> dict[str, Any]:
    """Noise amplification with the hand held still at its start pose (module docstring):
    per DOF std(cursor_j) / std(u_j(hand_est)), u = (palm_x, index tip height, palm_z) in
    hand metres; and the cursor jitter std (display mm). nan where the estimate does not jitter."""
    driver = HandDriver(env)
    n = round(seconds / driver.dt)
    rec = driver.drive(env, np.repeat(driver.rest[None], n, axis=0), seed)
    keep = rec["t"] >= settle
    est = rec["hand_est"][keep]
    u = np.column_stack([est[:, driver.i_x], [driver.nominal.index_tip_height(q) for q in est], est[:, driver.i_z]])
    cursor = rec["cursor"][keep]
    sd_in, sd_out = np.std(u, axis=0, ddof=1), np.std(cursor, axis=0, ddof=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        still = sd_in <= 1e-9  # below a nanometre: the estimate does not jitter (rounding only)
        ratio = np.where(still, np.nan, sd_out / np.where(still, 1.0, sd_in))
    return {"noise_amplification": ratio, "jitter_mm": 1000.0 * sd_out}


# ---------------------------------------------------------------------- jobs (one per worker call)
def resolve_mapping(name: str) -> MappingConfig:
    if name not in MAPPING_PRESETS:
        raise ValueError(f"unknown mapping {name!r}; presets: {', '.join(MAPPING_PRESETS)}")
    return MAPPING_PRESETS[name]


def interface_job(mapping: str, seed: int, options: dict[str, Any]) -> dict[str, Any]:
    """Latency, decoupling and noise of one mapping with one seed (its own Free-v0 env)."""
    _init_worker()
    start = time.perf_counter()
    env = gym.make("DigitEyes/Free-v0", **env_kwargs(options, resolve_mapping(mapping)))
    try:
        out: dict[str, Any] = measure_latency(env, seed, seconds=options.get("latency_seconds", 40.0))
        dec = measure_decoupling(env, seed + 1)
        noise = measure_noise(env, seed + 2, seconds=options.get("noise_seconds", 20.0))
    finally:
        env.close()
    out["crosstalk"], out["thumb_to_height"] = dec["crosstalk"], dec["thumb_to_height"]
    for i, o in enumerate(DOFS):
        for j, name in enumerate(DECOUPLING_INPUTS):
            out[f"decoupling_{o}_{name}"] = float(dec["decoupling"][i, j])
    for k, d in enumerate(DOFS):
        out[f"noise_amplification_{d}"] = float(noise["noise_amplification"][k])
        out[f"jitter_mm_{d}"] = float(noise["jitter_mm"][k])
    out["wall_s"] = time.perf_counter() - start
    return out


def pointing_job(mapping: str, user: str, seed: int, options: dict[str, Any]) -> dict[str, Any]:
    """Pointing metrics of one user with one mapping and seed (its own Pointing-v0 env)."""
    _init_worker()
    start = time.perf_counter()
    task = PointingConfig(trials_per_episode=int(options.get("trials_per_episode", 6)))
    env = gym.make("DigitEyes/Pointing-v0", task=task, **env_kwargs(options, resolve_mapping(mapping)))
    try:
        trials = run_pointing(env, make_user(user, env, seed), int(options.get("episodes", 9)), seed)
    finally:
        env.close()
    out: dict[str, Any] = pointing_metrics(trials)
    out["wall_s"] = time.perf_counter() - start
    return out


def _init_worker() -> None:
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a dependency
        pass


# ---------------------------------------------------------------------- aggregation and output
def summarize(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Mean and std over seeds of every numeric column, per mapping and user, plus the mean
    decoupling matrix (3 × 4, rows x, y, z; columns x, y, z, thumb). NaNs are skipped."""
    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault((str(r["mapping"]), str(r["user"])), []).append(r)
    out: dict[str, Any] = {}
    for (mapping, user), rs in sorted(groups.items()):
        entry: dict[str, Any] = {"n_seeds": len(rs), "seeds": sorted(int(r["seed"]) for r in rs)}
        for col in (*POINTING_COLUMNS, *INTERFACE_COLUMNS):
            values = np.array([float(r[col]) for r in rs if col in r], dtype=float)
            finite = values[np.isfinite(values)]
            entry[col] = {"mean": float(finite.mean()) if finite.size else None,
                          "std": float(finite.std(ddof=1)) if finite.size > 1 else None}
        entry["decoupling_matrix"] = [[entry[f"decoupling_{o}_{i}"]["mean"] for i in DECOUPLING_INPUTS] for o in DOFS]
        out.setdefault(mapping, {})[user] = entry
    return out


def _fmt(v: Any) -> Any:
    if isinstance(v, float):
        return "nan" if not math.isfinite(v) else f"{v:.6g}"
    return v


def plot(summary: dict[str, Any], mappings: Sequence[str], users: Sequence[str], out: Path) -> None:
    """pointing.png, latency.png, noise.png, decoupling.png from a `summarize` result."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def stat(m: str, u: str, col: str, key: str = "mean") -> float:
        v = summary.get(m, {}).get(u, {}).get(col, {}).get(key)
        return math.nan if v is None else float(v)

    x = np.arange(len(mappings))
    width = 0.8 / max(len(users), 1)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, col, label in ((axes[0], "throughput", "throughput (bits/s)"), (axes[1], "error_rate", "error rate")):
        for k, u in enumerate(users):
            ax.bar(x + (k - (len(users) - 1) / 2) * width, [stat(m, u, col) for m in mappings], width,
                   yerr=[np.nan_to_num(stat(m, u, col, "std")) for m in mappings], label=u, capsize=3)
        ax.set_xticks(x, mappings)
        ax.set_ylabel(label)
    axes[0].legend(fontsize=8)
    fig.suptitle("Pointing by mapping (mean ± std over seeds)")
    fig.tight_layout()
    fig.savefig(out / "pointing.png", dpi=100)
    plt.close(fig)

    first = users[0]
    fig, ax = plt.subplots(figsize=(6, 4))
    for k, (col, label) in enumerate((("latency_s", "end to end"), ("latency_sensor_s", "sensor only"))):
        ax.bar(x + (k - 0.5) * 0.4, [1000 * stat(m, first, col) for m in mappings], 0.4, label=label,
               yerr=[1000 * np.nan_to_num(stat(m, first, col, "std")) for m in mappings], capsize=3)
    ax.set_xticks(x, mappings)
    ax.set_ylabel("measured latency (ms)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "latency.png", dpi=100)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    for k, d in enumerate(DOFS):
        ax.bar(x + (k - 1) * 0.27, [stat(m, first, f"noise_amplification_{d}") for m in mappings], 0.27, label=d)
    ax.set_xticks(x, mappings)
    ax.set_ylabel("cursor jitter / hand-estimate jitter (display m / m)")
    ax.legend(title="cursor DOF")
    fig.tight_layout()
    fig.savefig(out / "noise.png", dpi=100)
    plt.close(fig)

    fig, axes = plt.subplots(1, len(mappings), figsize=(3.2 * len(mappings), 3), squeeze=False)
    for ax, m in zip(axes[0], mappings, strict=True):
        matrix = np.array([[stat(m, first, f"decoupling_{o}_{i}") for i in DECOUPLING_INPUTS] for o in DOFS])
        ax.imshow(np.abs(matrix), vmin=0, vmax=1.2, cmap="viridis")
        for (r, c), v in np.ndenumerate(matrix):
            ax.text(c, r, f"{v:.2f}", ha="center", va="center", color="w" if abs(v) < 0.6 else "k", fontsize=8)
        ax.set_xticks(range(len(DECOUPLING_INPUTS)), ["x", "y", "z", "thumb\n(/rad)"])
        ax.set_yticks(range(3), [f"cursor {d}" for d in DOFS])
        ax.set_title(m)
    fig.suptitle("Decoupling: cursor move per intended move (|value| coloured)")
    fig.tight_layout()
    fig.savefig(out / "decoupling.png", dpi=100)
    plt.close(fig)


# ---------------------------------------------------------------------- command line
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="output folder (results.csv, summary.json, *.png)")
    p.add_argument("--mappings", default=",".join(MAPPING_PRESETS),
                   help=f"comma-separated mapping presets to compare (default: {','.join(MAPPING_PRESETS)})")
    p.add_argument("--users", default="scripted",
                   help="comma-separated users: scripted (agents.scripted.ScriptedUser), random (uniform "
                        "actions) and learned:PATH (a model.zip from scripts/train_user.py) (default: scripted)")
    p.add_argument("--seeds", default="0,1,2", help="comma-separated integer seeds (default: 0,1,2)")
    p.add_argument("--workers", type=int, default=2, help="parallel worker processes (default: 2)")
    p.add_argument("--sensor", choices=("tracker", "ideal"), default="tracker",
                   help="hand sensor: the DigitEyes tracker on rendered images, or the ideal sensor (default: tracker)")
    p.add_argument("--control-hz", type=float, default=10.0, help="env step rate (Hz) (default: 10)")
    p.add_argument("--camera-hz", type=float, default=None, help="camera rate (Hz) (default: the control rate)")
    p.add_argument("--processing-delay", type=float, default=0.0,
                   help="extra delay from capture to estimate (s) (default: 0)")
    p.add_argument("--image-noise", type=float, default=2.0, help="camera image noise (grey levels) (default: 2)")
    p.add_argument("--ideal-noise-translation", type=float, default=0.0,
                   help="ideal sensor: noise std on the palm position (m) (default: 0)")
    p.add_argument("--ideal-noise-angle", type=float, default=0.0,
                   help="ideal sensor: noise std on the joint angles (rad) (default: 0)")
    p.add_argument("--episodes", type=int, default=9, help="pointing episodes per row (default: 9)")
    p.add_argument("--trials-per-episode", type=int, default=6,
                   help="pointing trials per episode (the conditions are PointingConfig's) (default: 6)")
    p.add_argument("--latency-seconds", type=float, default=40.0,
                   help="length of the random hand motion the latency is measured on (s) (default: 40)")
    p.add_argument("--noise-seconds", type=float, default=20.0,
                   help="length of the still-hand recording for noise amplification (s) (default: 20)")
    p.add_argument("--no-plots", action="store_true", help="skip the plots")
    return p


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = build_parser()
    args = p.parse_args(argv)
    args.mapping_list = [m.strip() for m in args.mappings.split(",") if m.strip()]
    args.user_list = [u.strip() for u in args.users.split(",") if u.strip()]
    try:
        args.seed_list = [int(s) for s in args.seeds.split(",") if s.strip()]
    except ValueError:
        p.error(f"--seeds must be comma-separated integers, got {args.seeds!r}")
    for m in args.mapping_list:
        if m not in MAPPING_PRESETS:
            p.error(f"unknown mapping {m!r}; presets: {', '.join(MAPPING_PRESETS)}")
    if not (args.mapping_list and args.user_list and args.seed_list):
        p.error("--mappings, --users and --seeds must each name at least one")
    if args.workers < 1 or args.episodes < 1 or args.trials_per_episode < 1:
        p.error("--workers, --episodes and --trials-per-episode must be >= 1")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    for u in args.user_list:
        check_user_spec(u)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    options = {k: getattr(args, k) for k in ("sensor", "control_hz", "camera_hz", "processing_delay", "image_noise",
                                               "ideal_noise_translation", "ideal_noise_angle", "episodes",
                                               "trials_per_episode", "latency_seconds", "noise_seconds")}
    labels = {u: user_label(u) for u in args.user_list}
    results_path = out / "results.csv"
    with open(results_path, "w", newline="") as f:
        csv.writer(f).writerow(CSV_COLUMNS)

    interface: dict[tuple[str, int], dict] = {}
    pointing: dict[tuple[str, str, int], dict] = {}
    rows: list[dict[str, Any]] = []
    n_jobs = len(args.mapping_list) * len(args.seed_list) * (1 + len(args.user_list))
    with ProcessPoolExecutor(max_workers=args.workers, mp_context=get_context("spawn")) as pool, \
            tqdm(total=n_jobs, unit="job", desc="evaluate mappings") as bar:
        futures: dict[Future, tuple] = {}
        for m in args.mapping_list:
            for s in args.seed_list:
                futures[pool.submit(interface_job, m, s, options)] = ("interface", m, s)
                for u in args.user_list:
                    futures[pool.submit(pointing_job, m, u, s, options)] = ("pointing", m, s, u)
        pending = set(futures)
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                key = futures[fut]
                result = fut.result()
                bar.update(1)
                ready = []
                if key[0] == "interface":
                    interface[(key[1], key[2])] = result
                    ready = [(key[1], key[2], u) for u in args.user_list if (key[1], u, key[2]) in pointing]
                else:
                    pointing[(key[1], key[3], key[2])] = result
                    ready = [(key[1], key[2], key[3])] if (key[1], key[2]) in interface else []
                for m, s, u in ready:
                    p_res, i_res = pointing[(m, u, s)], interface[(m, s)]
                    row = {"mapping": m, "user": labels[u], "seed": s, "sensor": args.sensor, **i_res, **p_res,
                           "wall_s": p_res["wall_s"] + i_res["wall_s"]}
                    rows.append(row)
                    with open(results_path, "a", newline="") as f:
                        csv.writer(f).writerow([_fmt(row.get(c, "")) for c in CSV_COLUMNS])
                    bar.set_postfix_str(f"{m}/{labels[u]}/{s}: TP {row['throughput']:.2f} b/s, "
                                        f"latency {1000 * row['latency_s']:.0f} ms")

    summary = {"options": options, "mappings": args.mapping_list, "users": [labels[u] for u in args.user_list],
               "seeds": args.seed_list, "results": summarize(rows)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False, default=_json_default))
    if not args.no_plots:
        plot(summary["results"], args.mapping_list, [labels[u] for u in args.user_list], out)
    print(f"wrote {results_path} ({len(rows)} rows), {out / 'summary.json'}" + ("" if args.no_plots else ", plots"))
    return 0


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


if __name__ == "__main__":
    sys.exit(main())
