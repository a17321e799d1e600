"""The measuring apparatus of interface studies: a hand driven along prescribed paths, and the
latency, decoupling and noise measurements made with it.

The `HandDriver` is the experimenter's apparatus, not a user: it reads ``info["hand_true"]``
to servo the simulated hand. Paths are given as intended cursor positions, turned into hand
states by the inverse of the env's mapping without its coupling, filter and clipping
(`digiteyes_env.interface.ScalingMapping.state_for`). All three measurements run on
DigitEyes/Free-v0 through the whole loop (camera -> tracker -> mapping, or the ideal sensor):

- **latency** (s, measured, never read from the configuration; `measure_latency`): the hand
  follows a band-limited random motion (palm x, palm z and index height at once: sums of
  sinusoids of random phase between 0.1 and 1 Hz, small and slow enough for the tracker to
  follow); the lag of the cursor (``info["cursor"]``) behind the cursor the unfiltered
  mapping gives for the true hand is estimated by cross-correlating their first differences
  (`tasks.metrics.latency_from_signals`, 3 channels, sub-sample parabola refinement): the
  end-to-end latency of camera rate, processing delay, tracker lag and cursor filter.
  ``latency_sensor_s`` is the lag behind ``info["cursor_true"]`` (the same mapping, filter
  included, on the true hand): the sensor's share alone.
- **decoupling matrix** M (3 × 4; `measure_decoupling`): the hand moves one controlled DOF at
  a time, out and back (palm x only, index height only, palm z only, and the thumb "button"
  only), each followed by a hold; M = `tasks.metrics.decoupling_matrix` of the cursor's
  changes (averaged over the end of each hold) against the inputs' changes. Inputs: the
  intended cursor move of each DOF (display m) and the thumb angle (rad). M[:, :3] is the
  identity for a perfectly decoupled mapping, M[:, 3] the cursor drift per radian of a button
  press (the paper's largest coupling error). ``crosstalk`` = max |M[:, :3] - diag| off the
  diagonal; ``thumb_to_height`` = M[1, 3].
- **noise amplification** (per cursor DOF x, y, z; `measure_noise`): the hand is held still at
  its start pose; amplification_j = std(cursor_j) / std(u_j(hand_est)), u = (palm_x, index
  fingertip height, palm_z) in hand metres: display metres of cursor jitter per metre of
  hand-estimate jitter. The paper's plain scaling gives exactly its gains (4, 5, 5); a filter
  lowers it. ``jitter_mm_*`` is the std of the cursor itself (display mm). With a noise-free
  ideal sensor both stds are 0 (nan).

`measure_interface` runs all three and returns one flat row (`INTERFACE_METRICS`).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from digiteyes_env.envs import affordances
from digiteyes_env.motion import minimum_jerk
from tasks.metrics import decoupling_matrix, latency_from_signals, segment_deltas
from tracker import checks

DOFS = ("x", "y", "z")
"""Cursor DOFs: pole base x, cursor height y, pole base z."""
DECOUPLING_INPUTS = ("x", "y", "z", "thumb")
"""Columns of the decoupling matrix: intended cursor moves (display m) and the thumb (rad)."""
INTERFACE_METRICS = (
    "latency_s", "latency_sensor_s", "crosstalk", "thumb_to_height",
    *(f"decoupling_{o}_{i}" for o in DOFS for i in DECOUPLING_INPUTS),
    *(f"noise_amplification_{d}" for d in DOFS), *(f"jitter_mm_{d}" for d in DOFS), "lost_fraction",
)
"""The names `measure_interface` returns."""
LATENCY_SETTLE = 2.0
"""`measure_latency`'s default ramp-in (s), dropped from the signals."""
NOISE_SETTLE = 1.0
"""`measure_noise`'s default settling (s), dropped from the recording."""
LATENCY_SAMPLES = 5
"""Samples after the ramp-in `measure_latency` needs: its correlation needs four differences."""
NOISE_SAMPLES = 2
"""Samples after the settling `measure_noise` needs: a standard deviation needs two."""


def recording_steps(what: str, seconds: float, dt: float, settle: float, samples: int) -> int:
    """Control steps of a recording `seconds` long at step dt, checked to leave `samples`
    after the first `settle` seconds (ValueError otherwise, before any step: a NaN length
    raised from `round`, a short one from deep in the correlation)."""
    checks.number(what, seconds, positive=True, unit="s")
    n = round(seconds / dt)
    if n - settle / dt < samples:
        raise ValueError(f"{what} needs at least {samples} samples after the {settle:g} s settling: it must "
                         f"exceed {settle + samples * dt:g} s at {1 / dt:g} Hz, got {seconds!r}")
    return n


WORKSPACE_MARGIN = 0.02
"""Paths keep this far inside the cursor workspace (display m), so the cursor is never clipped."""


class HandDriver:
    """Moves the simulated hand along prescribed paths (the module docstring).

    env: the (wrapped) DigitEyes env to drive; its mapping, uncoupled, defines the intended
    cursor of a hand state."""

    def __init__(self, env: gym.Env) -> None:
        offer = affordances(env)
        self.model = offer.model
        self.dt = offer.dt
        self.max_speed = offer.max_speed
        self.nominal = offer.mapping.uncoupled()
        """The env's scaling without coupling, filter and clipping: the intended cursor."""
        self.workspace = offer.mapping.config.workspace
        m = self.model
        self.i_x, self.i_z, self.i_thumb = (m.state_index(n) for n in ("palm_x", "palm_z", "thumb_abd"))
        self.rest = m.start_state()
        reach = self.nominal.reach(self.rest)
        low = np.maximum(reach[:, 0], np.asarray(self.workspace.low) + WORKSPACE_MARGIN)
        high = np.minimum(reach[:, 1], np.asarray(self.workspace.high) - WORKSPACE_MARGIN)
        self.centre = (low + high) / 2
        """Centre (3,) of the intended-cursor box every path stays in (display m)."""
        self.half_range = (high - low) / 2
        """Half sizes (3,) of that box: the hand can reach it and the cursor is not clipped there."""

    def nominal_cursor(self, q: np.ndarray) -> np.ndarray:
        """The intended cursor (3,) of a hand state: the mapping without coupling, filter, clipping."""
        return self.nominal.raw_cursor(q)

    def state_for(self, cursor: np.ndarray, thumb: float | None = None) -> np.ndarray:
        """A hand state (rest pose otherwise) whose intended cursor is ``cursor`` (3,)."""
        q = self.nominal.state_for(cursor, self.rest)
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
                    settle: float = LATENCY_SETTLE) -> dict[str, float]:
    """End-to-end latency (s) of the env's loop from a band-limited random hand motion (the
    module docstring): ``latency_s`` behind the intended cursor of the true hand,
    ``latency_sensor_s`` behind ``info["cursor_true"]``, and ``lost_fraction``. amplitude:
    fraction of the reachable, unclipped cursor box the motion spans (small: the tracker must
    follow); settle: seconds ramped in and then dropped.

    The signals are correlated as first differences (cursor velocities): the lag of a
    derivative is the lag of the signal, and its correlation peak is sharp and free of the
    slow drift that biases the peak of a slowly varying signal's own correlation (at 100 Hz,
    a 0.05-0.3 Hz motion gave lags off by up to 20 ms; differenced, 0.1-1 Hz: within 1 ms)."""
    driver = HandDriver(env)
    rng = np.random.default_rng(seed)
    n = recording_steps("latency_seconds", seconds, driver.dt, settle, LATENCY_SAMPLES)
    ramp = np.clip(np.arange(1, n + 1) * driver.dt / settle, 0, 1)
    paths = np.stack([smooth_path(n, driver.dt, rng) for _ in DOFS], axis=1)
    rest_cursor = driver.nominal_cursor(driver.rest)
    cursor_goals = rest_cursor + ramp[:, None] * (driver.centre + amplitude * driver.half_range * paths - rest_cursor)
    goals = np.array([driver.state_for(c) for c in cursor_goals])
    rec = driver.drive(env, goals, seed)
    keep = rec["t"] >= settle
    t, cursor = rec["t"][keep], rec["cursor"][keep]
    intended = driver.workspace.clip(rec["nominal"][keep])

    def lag(reference: np.ndarray) -> float:
        return latency_from_signals(t[1:], np.diff(reference, axis=0), np.diff(cursor, axis=0), max_lag=1.0)

    return {
        "latency_s": lag(intended),
        "latency_sensor_s": lag(rec["cursor_true"][keep]),
        "lost_fraction": float(np.mean(rec["lost"])),
    }


def measure_decoupling(env: gym.Env, seed: int, move: float = 1.5, hold: float = 2.0, average: float = 0.5,
                       amplitude: float = 0.6, thumb_angle: float = 0.6) -> dict[str, Any]:
    """Decoupling matrix M (3 × 4) of the env's loop (the module docstring): ``decoupling``,
    ``crosstalk``, ``thumb_to_height``.

    Eight segments: each input (x, y, z intended-cursor moves; the thumb) moved out by
    ``amplitude`` of its reachable half range (the thumb to ``thumb_angle`` rad) and back, in
    ``move`` seconds (minimum-jerk), each followed by ``hold`` seconds still. The cursor and the
    inputs are averaged over the last ``average`` seconds of each hold and before the first
    segment; `segment_deltas` of those averages give the changes M is fitted to."""
    driver = HandDriver(env)
    dt = driver.dt
    n_move, n_hold, n_avg = (max(1, round(s / dt)) for s in (move, hold, average))
    profile = minimum_jerk(np.arange(1, n_move + 1) / n_move)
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


def measure_noise(env: gym.Env, seed: int, seconds: float = 20.0, settle: float = NOISE_SETTLE) -> dict[str, Any]:
    """Noise amplification with the hand held still at its start pose (the module docstring):
    ``noise_amplification`` per DOF std(cursor_j) / std(u_j(hand_est)), u = (palm_x, index tip
    height, palm_z) in hand metres, nan where the estimate does not jitter; ``jitter_mm``, the
    cursor's std (display mm)."""
    driver = HandDriver(env)
    n = recording_steps("noise_seconds", seconds, driver.dt, settle, NOISE_SAMPLES)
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


def measure_interface(env: gym.Env, seed: int, latency_seconds: float = 40.0,
                      noise_seconds: float = 20.0) -> dict[str, float]:
    """Latency (seed), decoupling (seed + 1) and noise (seed + 2) of a Free-v0 env, as one flat
    row of `INTERFACE_METRICS` (decoupling_{cursor DOF}_{input}, noise_amplification_{DOF}, ...)."""
    out: dict[str, float] = dict(measure_latency(env, seed, seconds=latency_seconds))
    dec = measure_decoupling(env, seed + 1)
    noise = measure_noise(env, seed + 2, seconds=noise_seconds)
    out["crosstalk"], out["thumb_to_height"] = dec["crosstalk"], dec["thumb_to_height"]
    for i, o in enumerate(DOFS):
        for j, name in enumerate(DECOUPLING_INPUTS):
            out[f"decoupling_{o}_{name}"] = float(dec["decoupling"][i, j])
    for k, d in enumerate(DOFS):
        out[f"noise_amplification_{d}"] = float(noise["noise_amplification"][k])
        out[f"jitter_mm_{d}"] = float(noise["jitter_mm"][k])
    return {k: out[k] for k in INTERFACE_METRICS}
