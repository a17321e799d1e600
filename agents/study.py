"""Studies of interface designs: a grid of conditions, expanded into jobs, run on an engine,
written as tidy tables, summarised and plotted per metric.

A study is declared once, as a small spec (a TOML file or the command line)::

    name = "mappings"
    measures = ["pointing", "interface"]   # what each condition is measured by
    seeds = [0, 1, 2]
    episodes = 3                            # pointing episodes per job
    trials_per_episode = 6

    [grid]                                  # the conditions: every combination of these
    mapping = ["plain", "one_euro"]
    sensor = ["ideal", "tracker"]
    camera_hz = [10.0, 30.0]
    processing_delay = [0.0, 0.1]
    user = ["scripted", "learned:runs/ppo/model.zip"]
    # control_hz, image_noise, any other env keyword (hand_shape, ...) may be an axis too

    [env]                                   # fixed for every job: any condition key
    image_noise = 2.0

    [pointing]                              # tasks.PointingConfig fields
    distances = [0.06, 0.12, 0.24]

Condition keys: ``user`` (``human``, ``scripted``, ``random`` or ``learned:PATH``), ``sensor`` (the
sensor mode), the fields of `digiteyes_env.sensor.SensorConfig` (``camera_hz``: default the
env's 10 Hz, ``processing_delay``, ``image_noise``, ...) and any keyword of the envs
(``mapping``, ``control_hz``, and e.g. ``hand_shape`` where the envs take it; not ``render_mode``,
``task`` or ``observation``, which a study fixes), passed to ``gym.make`` as they are: an axis is
an env keyword per condition.

Jobs: measure "pointing" runs, per condition and seed, the user through ``episodes`` fresh
DigitEyes/Pointing-v0 episodes (`agents.rollout.rollout`; env seeds seed·1000 + episode,
the user seeded with the seed): `tasks.metrics.pointing_metrics` per job and one row per
trial. Measure "interface" runs, per condition without its user (they do not depend on it)
and seed, the probes of `agents.probes` (latency, decoupling, noise) on a fresh
DigitEyes/Free-v0. Each job builds its own env in its worker: the same spec and seeds give the
same rows on any engine and worker count (`agents.engine`).

Written under ``out``: the engine's ``jobs.csv``, ``trials.csv``, ``timing.csv``,
``failures.csv``; ``study.json`` (the spec); ``summary.csv`` (one row per condition and
metric: mean, std and count over seeds) and ``summary.json``; ``plots/METRIC.png`` (mean ±
std per condition) and, with the interface measure, ``plots/decoupling.png``.
"""

from __future__ import annotations

import csv
import inspect
import itertools
import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.engine import Job, JobsRun, check_engine, read_table, run_jobs
from agents.probes import (
    DECOUPLING_INPUTS,
    DOFS,
    INTERFACE_METRICS,
    LATENCY_SAMPLES,
    LATENCY_SETTLE,
    NOISE_SAMPLES,
    NOISE_SETTLE,
    measure_interface,
    recording_steps,
)
from agents.rollout import rollout
from digiteyes_env.cli import format_ms
from digiteyes_env.envs import DEFAULT_CAMERA_HZ, DEFAULT_CONTROL_HZ, MouseEnv
from digiteyes_env.interface import MAPPING_PRESETS
from digiteyes_env.sensor import SENSOR_MODES, SensorConfig
from tasks.metrics import POINTING_METRICS, THROUGHPUT_NEEDS, pointing_metrics
from tasks.pointing import PointingConfig
from tasks.records import TRIAL_ROW_FIELDS, json_ready, trial_row

MEASURES = ("pointing", "interface")
"""What a study measures each condition by."""
SENSOR_KEYS = tuple(f.name for f in fields(SensorConfig) if f.name not in ("mode", "tracker"))
"""Condition keys that configure the sensor (`SensorConfig` fields)."""
ENV_KEYS = tuple(p for p in inspect.signature(MouseEnv.__init__).parameters
                 if p not in ("self", "render_mode", "sensor", "task", "observation"))
"""Condition keys passed to ``gym.make`` as they are (the envs' keywords)."""
CONDITION_KEYS = tuple(dict.fromkeys(("user", "sensor", *ENV_KEYS, *SENSOR_KEYS)))
"""Every key a grid axis or the fixed env section may name."""
POINTING_FIELDS = (*POINTING_METRICS, "lost_fraction", "episodes")
"""Columns of a pointing job's row: `pointing_metrics`, the fraction of steps the tracker was
lost, the episodes run."""
JOB_FIELDS = tuple(dict.fromkeys((*POINTING_FIELDS, *INTERFACE_METRICS)))
"""Columns of ``jobs.csv`` after the labels (blank where a job's measure has none)."""
USER_KINDS = ("human", "scripted", "random", "learned:PATH")
UNPLOTTED = ("episodes",)
"""Bookkeeping columns with no plot of their own."""


# ---------------------------------------------------------------------- users
def check_user(spec: str) -> None:
    """ValueError, in words, for a user spec that cannot be made: human, scripted, random or
    learned:PATH (a model.zip, or the folder of one, written by scripts/train_user.py)."""
    kind, _, arg = spec.partition(":")
    if kind == "learned":
        path = Path(arg) / "model.zip" if arg and Path(arg).is_dir() else Path(arg)
        if not arg or not path.is_file():
            raise ValueError(f"user {spec!r}: learned:PATH needs an existing model.zip "
                             "(train one: python scripts/train_user.py --out DIR)")
    elif kind not in ("human", "scripted", "random") or arg:
        raise ValueError(f"unknown user {spec!r}; choose from {', '.join(USER_KINDS)}")


def make_user(spec: str, env: gym.Env, seed: int) -> Any:
    """A User for the env from its spec: "human" (`agents.human.HumanUser`: the env must come
    from `make_pointing_env`, which gives it the body and eyes), "scripted", "random" or
    "learned:PATH"."""
    check_user(spec)
    kind, _, arg = spec.partition(":")
    if kind == "human":
        from agents.human import HumanUser

        return HumanUser(env, seed=seed)
    if kind == "scripted":
        from agents.scripted import ScriptedUser

        return ScriptedUser(env, seed=seed)
    if kind == "learned":
        from agents.learned import LearnedUser

        return LearnedUser.load(arg, env=env)
    from agents.base import RandomUser

    return RandomUser(env, seed)


def user_label(spec: str) -> str:
    """Short name of a user for tables and plots: learned:runs/x/model.zip -> learned:x."""
    kind, _, arg = spec.partition(":")
    if kind != "learned":
        return spec
    p = Path(arg)
    return f"learned:{(p.parent.name if p.suffix == '.zip' else p.name) or arg}"


# ---------------------------------------------------------------------- the spec
@dataclass(frozen=True)
class StudySpec:
    """A study: conditions (a grid of axes) × seeds, measured by `measures`."""

    grid: tuple[tuple[str, tuple], ...] = (("mapping", ("plain",)), ("user", ("scripted",)))
    """(condition key, values) per axis, in order; every combination is a condition."""
    seeds: tuple[int, ...] = (0,)
    """Seeds: one job per condition and seed."""
    measures: tuple[str, ...] = ("pointing",)
    """"pointing" and/or "interface" (`MEASURES`)."""
    env: tuple[tuple[str, Any], ...] = ()
    """(condition key, value) fixed for every job (overridden by an axis of the same key)."""
    pointing: tuple[tuple[str, Any], ...] = ()
    """`tasks.PointingConfig` fields for the pointing task (trials_per_episode aside)."""
    episodes: int = 3
    """Pointing episodes per job."""
    trials_per_episode: int = 6
    """Pointing trials per episode."""
    latency_seconds: float = 40.0
    """Length of the random hand motion latency is measured on (s)."""
    noise_seconds: float = 20.0
    """Length of the still-hand recording for noise amplification (s)."""
    name: str = "study"
    """Label of the progress bar and the summary."""

    def __post_init__(self) -> None:
        keys = [k for k, _ in self.grid]
        for key in (*keys, *(k for k, _ in self.env)):
            if key not in CONDITION_KEYS:
                raise ValueError(f"unknown condition {key!r}; conditions are {', '.join(CONDITION_KEYS)} "
                                 "(the envs' keywords but render_mode, task and observation, which a study fixes)")
        if len(set(keys)) != len(keys):
            raise ValueError(f"an axis is named twice in the grid: {keys}")
        for key, values in self.grid:
            if len(values) == 0:
                raise ValueError(f"axis {key!r} has no values")
        bad = [m for m in self.measures if m not in MEASURES]
        if bad or not self.measures:
            raise ValueError(f"measures must be some of {MEASURES}, got {list(self.measures)}")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct integers, at least one, got {list(self.seeds)}")
        if not all(isinstance(n, int | np.integer) and not isinstance(n, bool) and n >= 1
                   for n in (self.episodes, self.trials_per_episode)):
            raise ValueError(f"episodes and trials_per_episode must be integers >= 1, got {self.episodes!r}, "
                             f"{self.trials_per_episode!r}")
        for condition in self.conditions():
            if "pointing" in self.measures:
                check_user(str(condition.get("user", "scripted")))
            if "interface" in self.measures:  # here, not in every job after the study started
                control_hz = condition.get("control_hz", DEFAULT_CONTROL_HZ)
                if isinstance(control_hz, int | float) and control_hz > 0:  # else the env's own error
                    recording_steps("latency_seconds", self.latency_seconds, 1 / control_hz, LATENCY_SETTLE,
                                    LATENCY_SAMPLES)
                    recording_steps("noise_seconds", self.noise_seconds, 1 / control_hz, NOISE_SETTLE, NOISE_SAMPLES)
            mapping = condition.get("mapping", "plain")
            if isinstance(mapping, str) and mapping not in MAPPING_PRESETS:
                raise ValueError(f"unknown mapping {mapping!r}; presets: {', '.join(MAPPING_PRESETS)}")
            if condition.get("sensor", "tracker") not in SENSOR_MODES:
                raise ValueError(f"unknown sensor {condition.get('sensor')!r}; modes: {', '.join(SENSOR_MODES)}")
        PointingConfig(**self.pointing_config())  # its own checks

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> StudySpec:
        """From a plain mapping (a parsed TOML file): the module docstring's layout."""
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown study settings {sorted(unknown)}; expected some of {sorted(known)}")
        d = dict(data)
        grid = d.get("grid", dict(cls.grid))
        if not isinstance(grid, Mapping):
            raise ValueError("grid must be a table of axis = [values]")
        d["grid"] = tuple((k, tuple(v) if isinstance(v, list | tuple) else (v,)) for k, v in grid.items())
        for key in ("env", "pointing"):
            d[key] = tuple(dict(d.get(key, {})).items())
        d["pointing"] = tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in d["pointing"])
        for key in ("seeds", "measures"):
            if key in d:
                d[key] = tuple(d[key])
        return cls(**d)

    @classmethod
    def from_toml(cls, path: str | Path) -> StudySpec:
        """From a TOML file (the module docstring's layout)."""
        with open(path, "rb") as f:
            return cls.from_dict(tomllib.load(f))

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "measures": list(self.measures), "seeds": list(self.seeds),
                "grid": {k: list(v) for k, v in self.grid}, "env": dict(self.env), "pointing": dict(self.pointing),
                "episodes": self.episodes, "trials_per_episode": self.trials_per_episode,
                "latency_seconds": self.latency_seconds, "noise_seconds": self.noise_seconds}

    def conditions(self) -> list[dict[str, Any]]:
        """Every combination of the axes' values, as {key: value} (fixed env keys included)."""
        keys = [k for k, _ in self.grid]
        return [{**dict(self.env), **dict(zip(keys, combo, strict=True))}
                for combo in itertools.product(*(v for _, v in self.grid))]

    def pointing_config(self) -> dict[str, Any]:
        return {**dict(self.pointing), "trials_per_episode": self.trials_per_episode}

    def jobs(self) -> list[Job]:
        """The study's jobs (module docstring): per measure, condition and seed."""
        axes = [k for k, _ in self.grid]
        jobs: list[Job] = []
        seen: set[str] = set()
        settings = {"episodes": self.episodes, "pointing": self.pointing_config(),
                    "latency_seconds": self.latency_seconds, "noise_seconds": self.noise_seconds}
        for measure in self.measures:
            for condition in self.conditions():
                if measure == "interface":
                    condition = {k: v for k, v in condition.items() if k != "user"}
                else:
                    condition.setdefault("user", "scripted")
                for seed in self.seeds:
                    labels = {"measure": measure, **{a: _label(a, condition.get(a, "")) for a in axes}}
                    if measure == "pointing" and "user" not in axes:
                        labels["user"] = user_label(condition["user"])
                    labels["seed"] = seed
                    key = ",".join(f"{k}={v}" for k, v in labels.items())
                    if key in seen:  # interface jobs of conditions that differ only by user
                        continue
                    seen.add(key)
                    jobs.append(Job(key=key, fn="agents.study:run_job", labels=labels,
                                    kwargs={"measure": measure, "condition": condition, "seed": seed,
                                            "settings": settings}))
        return jobs


def _label(axis: str, value: Any) -> Any:
    return user_label(value) if axis == "user" and value != "" else value


# ---------------------------------------------------------------------- one job
def env_kwargs(condition: Mapping[str, Any]) -> dict[str, Any]:
    """``gym.make`` keywords of a condition: the sensor's name and every env keyword as they
    are (the env's own defaults hold for what the condition leaves out); a `SensorConfig` only
    where the condition sets a field the envs take no keyword for (ideal_noise_*), its
    camera_hz then defaulting to the envs' own camera rate (`DEFAULT_CAMERA_HZ`)."""
    mode = str(condition.get("sensor", "tracker"))
    direct = {k: v for k, v in condition.items() if k in ENV_KEYS}
    if not any(k in condition and k not in ENV_KEYS for k in SENSOR_KEYS):
        return {"sensor": mode, **direct}
    sensor = {k: condition[k] for k in SENSOR_KEYS if k in condition}
    sensor.setdefault("camera_hz", DEFAULT_CAMERA_HZ)
    return {"sensor": SensorConfig(mode=mode, **sensor), **{k: v for k, v in direct.items() if k not in SENSOR_KEYS}}


def make_pointing_env(user: str, **kwargs: Any) -> gym.Env:
    """DigitEyes/Pointing-v0 for a user spec: for "human" and "learned:..." users, with the
    person's body and eyes (`agents.motor.human_env`; learned users are trained with it, see
    scripts/train_user.py --body); else ``gym.make`` as it is."""
    if user.partition(":")[0] in ("human", "learned"):
        from agents.motor import human_env

        return human_env("DigitEyes/Pointing-v0", **kwargs)
    return gym.make("DigitEyes/Pointing-v0", disable_env_checker=True, **kwargs)


def run_job(measure: str, condition: dict[str, Any], seed: int, settings: dict[str, Any]) -> dict[str, Any]:
    """One job of a study (the module docstring): {"row": measures, "trials": trial rows}."""
    if measure == "pointing":
        env = make_pointing_env(str(condition.get("user", "scripted")), task=PointingConfig(**settings["pointing"]),
                                **env_kwargs(condition))
        try:
            user = make_user(str(condition.get("user", "scripted")), env, seed)
            result = rollout(env, user, [seed * 1000 + e for e in range(int(settings["episodes"]))])
        finally:
            env.close()
        row = {**pointing_metrics(result.trials), "lost_fraction": result.lost_fraction, "episodes": result.episodes}
        return {"row": row, "trials": [trial_row(t) for t in result.trials]}
    if measure == "interface":
        env = gym.make("DigitEyes/Free-v0", **env_kwargs(condition))
        try:
            row = measure_interface(env, seed, latency_seconds=float(settings["latency_seconds"]),
                                    noise_seconds=float(settings["noise_seconds"]))
        finally:
            env.close()
        return {"row": row}
    raise ValueError(f"unknown measure {measure!r}; expected one of {MEASURES}")


def describe(job: Job, row: dict[str, Any]) -> str:
    """A finished job in a few words, for the progress bar."""
    name = "/".join(str(v) for k, v in job.labels.items() if k != "measure" and v != "")
    if job.labels.get("measure") == "pointing":
        tp = row["throughput"]
        return f"{name}: TP " + (f"{tp:.2f} bits/s" if math.isfinite(tp) else "n/a") + \
            f", hits {row['success_rate']:.0%}"
    return f"{name}: latency {format_ms(row['latency_s'])}"


# ---------------------------------------------------------------------- running, summarising
@dataclass
class StudyResult:
    """What `run_study` did and found."""

    run: JobsRun
    summary: list[dict[str, Any]] = field(default_factory=list)
    """One row per (measure, condition, metric): labels, metric, n, mean, std (over seeds)."""
    plots: list[Path] = field(default_factory=list)


def run_study(spec: StudySpec, out: str | Path, *, engine: str = "local", workers: int = 1,
              address: str | None = None, progress: bool = True, plots: bool = True) -> StudyResult:
    """Run the study's unfinished jobs into ``out`` (a rerun skips finished ones), then write
    the summary and the plots from all finished jobs."""
    check_engine(engine)  # before anything is written
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    record = out / "study.json"
    settings = {k: v for k, v in spec.to_dict().items() if k not in ("grid", "seeds", "name")}
    if record.exists():
        before = json.loads(record.read_text())
        if {k: before.get(k) for k in settings} != json_ready(settings):
            raise ValueError(f"{out} holds a study with other settings ({record}): use another --out")
    record.write_text(json.dumps(json_ready(spec.to_dict()), indent=1))
    run = run_jobs(spec.jobs(), out, job_fields=JOB_FIELDS, trial_fields=TRIAL_ROW_FIELDS, engine=engine,
                   workers=workers, address=address, progress=progress, describe=describe, desc=spec.name)
    rows = read_table(out / "jobs.csv")
    summary = summarize(rows)
    write_summary(out, summary, run)
    result = StudyResult(run=run, summary=summary)
    if plots and summary:
        result.plots = plot_metrics(summary, out / "plots")
    return result


def summarize(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Mean, std (ddof 1) and count of the finite values over seeds of every metric, per
    measure and condition (the labels but the seed). NaN-only metrics: n 0, mean/std nan."""
    labels = [k for k in (rows[0] if rows else {}) if k not in ("key", "seed", *JOB_FIELDS)]
    groups: dict[tuple, list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in labels), []).append(r)
    out = []
    for group, rs in groups.items():
        measure = dict(zip(labels, group, strict=True))["measure"]
        for metric in POINTING_FIELDS if measure == "pointing" else INTERFACE_METRICS:
            values = np.array([float(r[metric]) for r in rs], dtype=float)
            finite = values[np.isfinite(values)]
            out.append({**dict(zip(labels, group, strict=True)), "metric": metric, "n": int(finite.size),
                        "mean": float(finite.mean()) if finite.size else math.nan,
                        "std": float(finite.std(ddof=1)) if finite.size > 1 else math.nan,
                        "seeds": len(rs)})
    return out


def write_summary(out: Path, summary: Sequence[Mapping[str, Any]], run: JobsRun) -> None:
    """summary.csv (the tidy rows) and summary.json (the rows, the run's counts and failures)."""
    if summary:
        with open(out / "summary.csv", "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(summary[0]))
            writer.writeheader()
            writer.writerows(summary)
    report = {"summary": list(summary), "finished_this_run": run.finished, "skipped": run.skipped,
              "failed": [{"key": k, "error": e.strip().splitlines()[-1] if e.strip() else e} for k, e in run.failed],
              "seconds": run.seconds}
    (out / "summary.json").write_text(json.dumps(json_ready(report), indent=1))


def _conditions(rows: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[str]]:
    """The label columns of summary rows that vary (the x axis first, the rest the hue)."""
    labels = [k for k in rows[0] if k not in ("measure", "metric", "n", "mean", "std", "seeds")]
    return [k for k in labels if len({r[k] for r in rows}) > 1], labels


def plot_metrics(summary: Sequence[Mapping[str, Any]], folder: Path) -> list[Path]:
    """plots/METRIC.png for every metric (bars: mean ± std over seeds; x: the first condition
    that varies, colours: the others), and plots/decoupling.png (the mean decoupling matrix
    of each condition) when the interface was measured."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for metric in dict.fromkeys(r["metric"] for r in summary):
        if metric in UNPLOTTED or metric.startswith("decoupling_"):  # the matrix has its own plot
            continue
        rows = [r for r in summary if r["metric"] == metric]
        varying, _ = _conditions(rows)
        x_axis, hue_axes = (varying[0], varying[1:]) if varying else (None, [])
        xs = list(dict.fromkeys(r[x_axis] for r in rows)) if x_axis else [""]
        hues = list(dict.fromkeys(tuple(r[a] for a in hue_axes) for r in rows))
        width = 0.8 / max(len(hues), 1)
        fig, ax = plt.subplots(figsize=(max(5.0, 1.2 * len(xs) * max(1, len(hues)) ** 0.5), 3.8))
        for k, hue in enumerate(hues):
            pick = {(r[x_axis] if x_axis else ""): r for r in rows if tuple(r[a] for a in hue_axes) == hue}
            means = [pick[x]["mean"] if x in pick else math.nan for x in xs]
            stds = [np.nan_to_num(pick[x]["std"]) if x in pick else 0.0 for x in xs]
            label = ", ".join(f"{a}={v}" for a, v in zip(hue_axes, hue, strict=True)) or None
            ax.bar(np.arange(len(xs)) + (k - (len(hues) - 1) / 2) * width, means, width, yerr=stds, capsize=3,
                   label=label)
        if not any(math.isfinite(r["mean"]) for r in rows):  # say why, instead of an empty plot
            why = THROUGHPUT_NEEDS if metric == "throughput" else "no finite value in any job"
            ax.text(0.5, 0.5, f"n/a: {why}", transform=ax.transAxes, ha="center", va="center", wrap=True,
                    fontsize=9)
        ax.set_xticks(range(len(xs)), [str(x) for x in xs])
        ax.set_xlabel(x_axis or "")
        ax.set_ylabel(metric)
        if len(hues) > 1:
            ax.legend(fontsize=7)
        ax.set_title(f"{metric} (mean ± std over seeds)", fontsize=10)
        fig.tight_layout()
        path = folder / f"{metric}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        written.append(path)
    interface = [r for r in summary if r["measure"] == "interface"]
    if interface:
        varying, _ = _conditions(interface)
        names = list(dict.fromkeys(tuple(r[a] for a in varying) for r in interface)) or [()]
        fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 3), squeeze=False)
        for ax, name in zip(axes[0], names, strict=True):
            means = {r["metric"]: r["mean"] for r in interface if tuple(r[a] for a in varying) == name}
            matrix = np.array([[means[f"decoupling_{o}_{i}"] for i in DECOUPLING_INPUTS] for o in DOFS])
            ax.imshow(np.abs(matrix), vmin=0, vmax=1.2, cmap="viridis")
            for (r, c), v in np.ndenumerate(matrix):
                ax.text(c, r, f"{v:.2f}", ha="center", va="center", color="w" if abs(v) < 0.6 else "k", fontsize=8)
            ax.set_xticks(range(len(DECOUPLING_INPUTS)), ["x", "y", "z", "thumb\n(/rad)"])
            ax.set_yticks(range(3), [f"cursor {d}" for d in DOFS])
            ax.set_title(", ".join(map(str, name)), fontsize=8)
        fig.suptitle("Decoupling: cursor move per intended move (|value| coloured)")
        fig.tight_layout()
        path = folder / "decoupling.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        written.append(path)
    return written


def format_summary(summary: Sequence[Mapping[str, Any]]) -> str:
    """The summary as text: one line per condition with its headline metrics (mean ± std over
    seeds), and why a throughput is missing, once."""
    shown = {"pointing": ("throughput", "success_rate", "movement_time", "lost_fraction"),
             "interface": ("latency_s", "crosstalk", "thumb_to_height", "noise_amplification_y")}
    groups: dict[tuple, dict[str, Mapping[str, Any]]] = {}
    for r in summary:
        labels = tuple((k, v) for k, v in r.items() if k not in ("metric", "n", "mean", "std", "seeds"))
        groups.setdefault(labels, {})[r["metric"]] = r
    lines, missing_tp = [], False
    for labels, metrics in groups.items():
        measure = dict(labels)["measure"]
        name = ", ".join(f"{k}={v}" for k, v in labels if k != "measure" and v != "")
        parts = []
        for metric in shown[measure]:
            r = metrics[metric]
            if metric == "throughput" and not math.isfinite(r["mean"]):
                parts.append("throughput n/a")
                missing_tp = True
                continue
            std = f" ± {r['std']:.3g}" if math.isfinite(r["std"]) else ""
            parts.append(f"{metric} {r['mean']:.3g}{std}")
        lines.append(f"{measure:9s} {name}: " + "; ".join(parts) + f" ({metrics[shown[measure][0]]['seeds']} seeds)")
    if missing_tp:
        lines.append(f"throughput n/a: {THROUGHPUT_NEEDS}")
    return "\n".join(lines)
