"""The validity study of the simulated users: do they point like people?

Runs the ISO 9241-411 style conditions of DigitEyes/Pointing-v0 (`tasks.PointingConfig`'s
distances × radii) for each user, hand (``hands``: the env's ``hand_shape``), interface delay
(``lags``) and camera rate, through `agents.motor.human_env` (every user has the same body and
eyes), and compares what people do, as published, with what the users do. Each user × hand ×
lag × camera is one job of `agents.engine.run_jobs` (local processes or Ray; the tables are the
same on either, with any worker count), and:

- ``trials.csv``: one row per trial (the job's key; user, sensor, hands, lag, camera_hz; the
  trial's index in its job and its columns), appended as each condition finishes; a rerun into
  the same folder skips the conditions already there (an interrupted study loses at most the
  conditions it was in); ``jobs.csv``, ``timing.csv``, ``failures.csv`` as every study's;
- ``conditions.csv``: per user, hands, lag and camera: throughput, mean MT, the Fitts fit MT = a +
  b·IDe over the condition means (R²), error and timeout rates, We/W (mean and range), peak
  palm speed, submovements;
- ``validity.csv`` and ``validity.md``: those figures beside the published human ones
  (`HUMAN_FIGURES`, with their sources), incl. the effect of 225 ms of lag; a learned user is
  named by its run folder (`agents.study.user_label`);
- ``mt_vs_ide.png`` (MT against IDe per lag, per user), ``endpoints.png`` (selection end
  points along and across the task axis, in target widths, with the target), and
  ``speed_profiles.png`` (palm speed over normalised time of one-submovement trials against
  the minimum-jerk profile).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.engine import Job, run_jobs
from agents.study import user_label
from tasks import PointingConfig, fitts_analysis
from tasks.metrics import projected_endpoints

HUMAN_FIGURES: tuple[dict[str, str], ...] = (
    {"metric": "throughput_bits_s", "people": "3.7-4.9 (mouse); lower for mid-air hand input",
     "source": "Soukoreff & MacKenzie 2004, Int. J. Hum.-Comput. Stud. 61:751 (mouse, ISO 9241-9 studies); "
               "Bachmann, Weichert & Rinkenauer 2015, Sensors 15:214 (Leap Motion: MT twice the mouse's)"},
    {"metric": "mean_mt_s", "people": "0.4-1.2 for IDs of 1-4 bits",
     "source": "MacKenzie 1992, Hum.-Comput. Interact. 7:91 (mouse: a ~0.1-0.2 s, b ~0.1-0.25 s/bit)"},
    {"metric": "fitts_r2", "people": ">= 0.9", "source": "MacKenzie 1992 (condition means, MT against ID)"},
    {"metric": "error_rate", "people": "~0.04 (2.8% mouse, 7.8% Leap Motion)",
     "source": "Soukoreff & MacKenzie 2004 (the 4% behind We); Bachmann et al. 2015"},
    {"metric": "timeout_rate", "people": "~0 (people finish every trial)", "source": "ISO 9241-411 procedure"},
    {"metric": "we_over_w", "people": "~1 at 4% errors", "source": "MacKenzie 1992 (definition of We)"},
    {"metric": "peak_palm_speed_m_s", "people": "0.5-1.5 for 20-40 cm reaches, less for short ones",
     "source": "Flash & Hogan 1985, J. Neurosci. 5:1688 (bell-shaped, peak 1.875 x mean speed)"},
    {"metric": "lag225_mt_increase", "people": "+64% (errors +214%), more for harder targets",
     "source": "MacKenzie & Ware 1993, CHI (225 ms of lag, mouse)"},
)
"""Published human figures the study compares with, by metric of `conditions.csv`."""

LABEL_COLUMNS = ("user", "sensor", "hands", "lag", "camera_hz")
"""The condition columns at the front of every row."""
TRIAL_FIELDS = ("episode", "index", "distance", "radius", "start", "target", "selection", "movement_time", "hit",
                "timeout", "submovements", "peak_palm_speed", "speed_profile")
"""A trial's own columns in ``trials.csv``, after the labels and its index."""
TRIAL_COLUMNS = LABEL_COLUMNS + TRIAL_FIELDS
"""The columns of a trial as `run_condition` returns it."""
CONDITION_COLUMNS = ("user", "sensor", "hands", "lag", "camera_hz", "n_trials", "throughput_bits_s", "mean_mt_s",
                     "fitts_a_s", "fitts_b_s_per_bit", "fitts_r2", "error_rate", "timeout_rate", "we_over_w",
                     "we_over_w_min", "we_over_w_max", "peak_palm_speed_m_s", "submovements")


@dataclass(frozen=True)
class ValidityConfig:
    """What the validity study runs."""

    users: tuple[str, ...] = ("human",)
    """User specs: "human" (`agents.human.HumanUser`, the human motor model) or "learned:PATH" (a
    model saved by scripts/train_user.py)."""
    hands: tuple[str, ...] = ("nominal",)
    """The users' hands, each an env ``hand_shape`` (`digiteyes_env.envs.HAND_SHAPES`: "nominal",
    the preset hand; "population", a new ANSUR II hand every episode)."""
    lags: tuple[float, ...] = (0.0, 0.075, 0.225)
    """Interface processing delays (s)."""
    camera_hz: tuple[float, ...] = (10.0, 30.0, 60.0)
    """Camera rates (Hz)."""
    sensor: str = "ideal"
    """"ideal" or "tracker"."""
    control_hz: float = 60.0
    """Control and display rate (Hz)."""
    episodes: int = 30
    """Episodes per condition (18 trials each by default: 540 trials)."""
    seed: int = 0
    """Env episodes are seeded seed, seed + 1, ...; the user with seed."""
    pointing: PointingConfig = field(default_factory=PointingConfig)
    """The ISO conditions (distances × radii) and trials per episode."""

    def __post_init__(self) -> None:
        if not self.users or not self.hands or not self.lags or not self.camera_hz:
            raise ValueError("ValidityConfig needs at least one user, hand, lag and camera rate")
        from digiteyes_env.envs import HAND_SHAPES

        for hands in self.hands:
            if hands not in HAND_SHAPES:
                raise ValueError(f"unknown hands {hands!r}: one of {HAND_SHAPES}")
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")
        for user in self.users:
            if user == "scripted":  # this study's old name for the human motor model, not agents.ScriptedUser
                raise ValueError("user 'scripted' is now 'human' (agents.human.HumanUser); "
                                 "'scripted' means agents.ScriptedUser, which this study does not run")
            if user != "human" and not user.startswith("learned:"):
                raise ValueError(f"unknown user {user!r}: 'human' or 'learned:PATH'")


def make_user(spec: str, env: Any, seed: int) -> Any:
    """The user of a spec in an env made by `agents.motor.human_env`."""
    if spec == "human":
        from agents.human import HumanUser

        return HumanUser(env, seed=seed)
    from agents.learned import LearnedUser

    return LearnedUser.load(spec.partition(":")[2], env=env)


def run_condition(config: ValidityConfig, user_spec: str, lag: float, camera_hz: float,
                  hands: str = "nominal") -> list[dict]:
    """The trials of one user, lag, camera rate and hand (`TRIAL_COLUMNS`)."""
    from agents.motor import human_env
    from agents.rollout import rollout

    env = human_env("DigitEyes/Pointing-v0", sensor=config.sensor, processing_delay=lag, camera_hz=camera_hz,
                    control_hz=config.control_hz, task=config.pointing, hand_shape=hands)
    user = make_user(user_spec, env, config.seed)
    palm = [0, 1]  # palm_x, palm_z
    state: dict[str, Any] = {"last": None, "speeds": []}

    def on_step(episode: int, step: int, info: dict) -> None:
        q = info["hand_true"][palm]
        if state["last"] is not None and step > 0:
            state["speeds"].append(float(np.linalg.norm(q - state["last"])) / env.unwrapped.dt)
        state["last"] = q

    rows = []

    def on_trial(trial: dict) -> None:
        rows.append({"user": user_spec, "sensor": config.sensor, "hands": hands, "lag": lag, "camera_hz": camera_hz,
                     "episode": trial["episode"], "index": trial["index"], "distance": trial["distance"],
                     "radius": trial["radius"], "start": trial["start"], "target": trial["target"],
                     "selection": trial["selection"], "movement_time": trial["movement_time"],
                     "hit": trial["hit"], "timeout": trial["timeout"], "submovements": trial["submovements"],
                     "peak_palm_speed": max(state["speeds"], default=0.0),
                     "speed_profile": normalised_profile(state["speeds"])})
        state["speeds"] = []

    rollout(env, user, range(config.seed, config.seed + config.episodes), on_step=on_step, on_trial=on_trial)
    env.close()
    return rows


def normalised_profile(speeds: Sequence[float], samples: int = 21) -> np.ndarray:
    """A trial's palm speed from movement onset to end (first and last sample above 5% of the
    peak), resampled to `samples` points over normalised time and divided by the peak; empty
    when the hand hardly moved."""
    v = np.asarray(speeds, dtype=float)
    if v.size < 4 or v.max() < 1e-3:
        return np.zeros(0)
    moving = np.flatnonzero(v > 0.05 * v.max())
    v = v[moving[0]:moving[-1] + 1]
    return np.interp(np.linspace(0, 1, samples), np.linspace(0, 1, v.size), v) / v.max()


def summarise(trials: Sequence[dict]) -> dict[str, Any]:
    """The row of ``conditions.csv`` for one user, hand, lag and camera's trials (independent of
    the env: recomputed from the trial rows alone)."""
    fitts = fitts_analysis(trials)
    ratios = [c.we / c.width for c in fitts.conditions if np.isfinite(c.we)]
    first = trials[0]
    subs = [t["submovements"] for t in trials if t["submovements"] not in (None, "")]
    return {"user": first["user"], "sensor": first["sensor"], "hands": first.get("hands", "nominal"),
            "lag": float(first["lag"]), "camera_hz": float(first["camera_hz"]), "n_trials": len(trials),
            "throughput_bits_s": fitts.throughput,
            "mean_mt_s": float(np.mean([t["movement_time"] for t in trials])),
            "fitts_a_s": fitts.fit_effective.a, "fitts_b_s_per_bit": fitts.fit_effective.b,
            "fitts_r2": fitts.fit_effective.r2, "error_rate": fitts.error_rate,
            "timeout_rate": float(np.mean([bool(t["timeout"]) for t in trials])),
            "we_over_w": float(np.mean(ratios)) if ratios else float("nan"),
            "we_over_w_min": float(np.min(ratios)) if ratios else float("nan"),
            "we_over_w_max": float(np.max(ratios)) if ratios else float("nan"),
            "peak_palm_speed_m_s": float(np.mean([t["peak_palm_speed"] for t in trials])),
            "submovements": float(np.mean([float(s) for s in subs])) if subs else float("nan")}


def validity_table(conditions: Sequence[dict]) -> list[dict[str, Any]]:
    """Per user (at the lowest lag and the highest camera rate... its baseline, and 225 ms):
    each metric beside the published human figure."""
    table = []
    for user, hands in dict.fromkeys((c["user"], c.get("hands", "nominal")) for c in conditions):
        mine = [c for c in conditions if c["user"] == user and c.get("hands", "nominal") == hands]
        for camera in sorted({c["camera_hz"] for c in mine}):
            base = [c for c in mine if c["camera_hz"] == camera and c["lag"] == 0.0]
            if not base:
                continue
            b = base[0]
            for ref in HUMAN_FIGURES:
                metric = ref["metric"]
                if metric == "lag225_mt_increase":
                    lagged = [c for c in mine if c["camera_hz"] == camera and abs(c["lag"] - 0.225) < 1e-9]
                    if not lagged:
                        continue
                    value = lagged[0]["mean_mt_s"] / b["mean_mt_s"] - 1.0
                    slope = lagged[0]["fitts_b_s_per_bit"] / b["fitts_b_s_per_bit"] - 1.0
                    shown = f"{100 * value:+.0f}% (slope {100 * slope:+.0f}%)"
                elif metric == "we_over_w":
                    shown = f"{b['we_over_w']:.2f} ({b['we_over_w_min']:.2f}-{b['we_over_w_max']:.2f})"
                else:
                    shown = f"{b[metric]:.3g}"
                table.append({"user": user_label(user), "sensor": b["sensor"], "hands": hands, "camera_hz": camera,
                              "metric": metric,
                              "simulated": shown, "people": ref["people"], "source": ref["source"]})
    return table


# ---------------------------------------------------------------------- files
def _cell(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return json.dumps([float(x) for x in v])
    if isinstance(v, (bool, np.bool_)):
        return int(v)
    return v


def _parse(row: dict) -> dict:
    out: dict[str, Any] = dict(row)
    for k in ("start", "target", "selection", "speed_profile"):
        out[k] = np.array(json.loads(row[k]), dtype=float)
    for k in ("lag", "camera_hz", "distance", "radius", "movement_time", "peak_palm_speed"):
        out[k] = float(row[k])
    for k in ("hit", "timeout"):
        out[k] = row[k] in ("1", "True", "true")
    out["submovements"] = float(row["submovements"]) if row["submovements"] not in ("", "None") else None
    return out


def read_trials(path: Path) -> list[dict]:
    """The rows of a ``trials.csv`` written by `run_study`, parsed."""
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return [_parse(r) for r in csv.DictReader(f)]


def _key(user: str, hands: str, lag: float, camera: float) -> tuple[str, str, float, float]:
    return (user, hands, round(float(lag), 6), round(float(camera), 6))


def condition_job(config: ValidityConfig, user: str, hands: str, lag: float, camera_hz: float) -> dict[str, Any]:
    """One condition as a job of `agents.engine.run_jobs`: its trial count and its trials."""
    rows = run_condition(config, user, lag, camera_hz, hands)
    return {"row": {"n_trials": len(rows)}, "trials": [{k: _cell(r[k]) for k in TRIAL_FIELDS} for r in rows]}


def run_study(config: ValidityConfig, out: Path, *, engine: str = "local", workers: int = 1,
              address: str | None = None, progress: bool = True) -> dict[str, Any]:
    """Run every condition not yet in ``out`` (on `agents.engine.run_jobs`' engine: "local"
    processes or "ray"; workers, address as there), then write the tables and plots."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "study.json").write_text(json.dumps(asdict(config), indent=2, default=str))
    jobs = []
    for user in config.users:
        for hands in config.hands:
            for lag in config.lags:
                for camera in config.camera_hz:
                    labels = {"user": user, "sensor": config.sensor, "hands": hands, "lag": float(lag),
                              "camera_hz": float(camera)}
                    jobs.append(Job(key=f"{user_label(user)}_{hands}_lag{lag:g}_cam{camera:g}",
                                    fn="agents.validity:condition_job", labels=labels,
                                    kwargs={"config": config, "user": user, "hands": hands, "lag": float(lag),
                                            "camera_hz": float(camera)}))
    run_jobs(jobs, out, job_fields=("n_trials",), trial_fields=TRIAL_FIELDS, engine=engine, workers=workers,
             address=address, progress=progress, desc="conditions")
    return write_report(read_trials(out / "trials.csv"), out)


def write_report(trials: Sequence[dict], out: Path) -> dict[str, Any]:
    """conditions.csv, validity.csv / .md and the plots, from the trial rows."""
    groups: dict[tuple, list[dict]] = {}
    for t in trials:
        groups.setdefault(_key(t["user"], t["hands"], t["lag"], t["camera_hz"]), []).append(t)
    conditions = [summarise(g) for _, g in sorted(groups.items())]
    _write_csv(out / "conditions.csv", CONDITION_COLUMNS, conditions)
    table = validity_table(conditions)
    _write_csv(out / "validity.csv", ("user", "sensor", "hands", "camera_hz", "metric", "simulated", "people",
                                      "source"), table)
    lines = ["| user | hands | camera Hz | metric | simulated | people | source |", "|---" * 7 + "|"]
    lines += ["| " + " | ".join([r["user"], r["hands"], f"{r['camera_hz']:g}", r["metric"], r["simulated"],
                                 r["people"], r["source"]]) + " |" for r in table]
    (out / "validity.md").write_text("\n".join(lines) + "\n")
    _plots(groups, out)
    return {"conditions": conditions, "validity": table}


def _write_csv(path: Path, columns: Sequence[str], rows: Sequence[dict]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(columns))
        writer.writeheader()
        writer.writerows(rows)


def _who(user: str, hands: str) -> str:
    return user_label(user) + ("" if hands == "nominal" else f", {hands} hands")


def _plots(groups: dict[tuple, list[dict]], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    users = list(dict.fromkeys(k[:2] for k in groups))  # (user, hands)
    cameras = sorted({k[3] for k in groups})
    camera = 10.0 if 10.0 in cameras else cameras[0]
    # MT against IDe, per lag.
    fig, axes = plt.subplots(1, len(users), figsize=(5 * len(users), 4), squeeze=False)
    for ax, user in zip(axes[0], users, strict=True):
        for (*u, lag, cam), trials in sorted(groups.items()):
            if tuple(u) != user or cam != camera:
                continue
            fitts = fitts_analysis(trials)
            ide = [c.id_effective for c in fitts.conditions]
            mt = [c.mt for c in fitts.conditions]
            line = ax.plot(ide, mt, "o", label=f"lag {1000 * lag:.0f} ms (R² {fitts.fit_effective.r2:.2f})")[0]
            xs = np.linspace(0, max(ide) + 0.5, 10)
            ax.plot(xs, fitts.fit_effective.a + fitts.fit_effective.b * xs, "-", color=line.get_color())
        ax.set(title=f"{_who(*user)}, camera {camera:g} Hz", xlabel="IDe (bits)", ylabel="MT (s)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "mt_vs_ide.png", dpi=100)
    plt.close(fig)
    # End points along / across the task axis, in target widths, for the baseline.
    fig, axes = plt.subplots(1, len(users), figsize=(5 * len(users), 4.5), squeeze=False)
    for ax, user in zip(axes[0], users, strict=True):
        trials = groups.get(_key(*user, 0.0, camera), [])
        if trials:
            dx, _, _ = projected_endpoints(trials)
            width = np.array([2 * t["radius"] for t in trials])
            across = []
            for t in trials:
                axis = (t["target"] - t["start"]) / np.linalg.norm(t["target"] - t["start"])
                off = t["selection"] - t["target"]
                across.append(np.linalg.norm(off - (off @ axis) * axis))
            hit = np.array([bool(t["hit"]) for t in trials])
            ax.scatter(dx[hit] / width[hit], np.array(across)[hit] / width[hit], s=6, label="hit")
            ax.scatter(dx[~hit] / width[~hit], np.array(across)[~hit] / width[~hit], s=10, c="r", label="miss")
            ax.add_patch(plt.Circle((0, 0), 0.5, fill=False, color="k", label="target"))
        ax.set(title=f"{_who(*user)}: end points (lag 0, {camera:g} Hz)", xlabel="along the task axis (W)",
               ylabel="off the axis (W)", aspect="equal")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "endpoints.png", dpi=100)
    plt.close(fig)
    # Speed profiles of one-submovement trials at the baseline, beside minimum jerk.
    fig, ax = plt.subplots(figsize=(5, 4))
    for user in users:
        curves = [t["speed_profile"] for t in groups.get(_key(*user, 0.0, camera), [])
                  if t["submovements"] == 1 and t["speed_profile"].size]
        if curves:
            ax.plot(np.linspace(0, 1, curves[0].size), np.mean(curves, axis=0),
                    label=f"{_who(*user)} (n={len(curves)})")
    u = np.linspace(0, 1, 101)
    ax.plot(u, 16 * u**2 * (1 - u) ** 2, "k--", label="minimum jerk (Flash & Hogan 1985)")
    ax.set(xlabel="time / movement duration", ylabel="palm speed / peak",
           title=f"speed profiles (lag 0, {camera:g} Hz)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "speed_profiles.png", dpi=100)
    plt.close(fig)
