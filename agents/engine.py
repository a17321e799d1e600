"""Running many jobs and keeping every result: tidy tables written as each job finishes, on a
local process pool or on Ray.

A `Job` names a module-level function (``"module:function"``), its keyword arguments and the
condition labels its rows carry. `run_jobs` runs a list of them and writes, under ``out``:

- ``jobs.csv``: one row per finished job: ``key``, the labels, the job's measures;
- ``trials.csv``: one row per trial (jobs that return trials): ``key``, the labels, ``trial``
  (its index in the job) and the trial's columns;
- ``timing.csv``: per finished job its attempts, wall seconds and engine (the only numbers
  that differ between engines and worker counts, so they are kept out of the result tables);
- ``failures.csv``: jobs that failed twice (the error), reported, not fatal.

A job's rows are appended when it finishes (its trials first, then its ``jobs.csv`` row, which
marks it done), flushed to disk. Rerunning the same jobs into the same folder skips the keys
already in ``jobs.csv`` and first drops anything an interrupted run left half-written (a
partial line, the trials of a job without its row): every job ends up in the tables exactly
once. At the end the tables are rewritten in job order, so a study's files are identical
whatever the engine, the worker count or the order jobs finished in.

Engines: ``"local"`` (a pool of ``workers`` spawned processes; nothing beyond the standard
library) and ``"ray"`` (one Ray task per job on ``ray.init()``, a local instance by default or
the cluster at ``address``; results stream back as they finish via ``ray.wait``; the optional
extra ``pip install -e ".[ray]"``). A job that raises is retried once, then reported in
``failures.csv``; the other jobs go on. Workers run with one thread per library (BLAS, OpenMP,
llvmpipe), so each job computes the same numbers wherever it runs.

`run_rows` is the in-process runner of the tracker measurement scripts (one CSV and a JSON
report, rewritten as each row finishes).
"""

from __future__ import annotations

import csv
import importlib
import importlib.util
import io
import json
import math
import os
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from tqdm import tqdm

ENGINES = ("local", "ray")
"""The engines `run_jobs` runs on."""
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "LP_NUM_THREADS": "1",
              "OPENCV_FOR_THREADS_NUM": "1", "MUJOCO_GL": "egl"}
"""Environment every worker runs with (defaults; the caller's own values win): one thread per
library (BLAS, OpenMP and torch, which reads OMP_NUM_THREADS; llvmpipe; OpenCV's own thread
pool, one thread per core otherwise), so parallel jobs do not oversubscribe the cores and
compute the same sums, and headless EGL rendering."""
ATTEMPTS = 2
"""Tries per job: a job that raises is retried once, then reported."""

UNSTARTABLE_WORKERS = (
    "the local engine's worker processes died, twice, before any job ran. A script that starts a "
    "study must do it under `if __name__ == \"__main__\":` (the workers are spawned and import the "
    "script again), and a job must not end its process.")
"""Raised when no worker of two fresh pools ran a job: nothing is lost, none had finished."""


@dataclass(frozen=True)
class Job:
    """One unit of a study: a function call whose result becomes table rows."""

    key: str
    """Unique name of the job within its study (made from its labels); a rerun skips the keys
    already in ``jobs.csv``."""
    fn: str
    """``"module:function"``, importable in any worker; called as ``fn(**kwargs)``, it returns
    ``{"row": {measure: value}, "trials": [{column: value}, ...]}`` ("trials" optional)."""
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    """Its keyword arguments (picklable: they travel to the worker)."""
    labels: Mapping[str, Any] = field(default_factory=dict)
    """Condition columns written at the front of each of its rows (mapping, user, seed, ...)."""


@dataclass
class JobsRun:
    """What `run_jobs` did."""

    out: Path
    finished: int = 0
    """Jobs finished in this run."""
    skipped: int = 0
    """Jobs found finished by an earlier run and not run again."""
    failed: list[tuple[str, str]] = field(default_factory=list)
    """(key, last error) of the jobs that failed every attempt."""
    seconds: float = 0.0
    """Wall time of this run."""

    @property
    def complete(self) -> bool:
        return not self.failed


def resolve(fn: str) -> Callable[..., dict]:
    """The function a ``"module:function"`` string names."""
    module, _, name = fn.partition(":")
    if not module or not name:
        raise ValueError(f"a job function is named 'module:function', got {fn!r}")
    return getattr(importlib.import_module(module), name)


def call_job(fn: str, kwargs: Mapping[str, Any]) -> tuple[dict, float]:
    """Run one job here: its result and wall seconds (what every engine's worker does)."""
    start = time.perf_counter()
    result = resolve(fn)(**kwargs)
    if not isinstance(result, dict) or not isinstance(result.get("row"), dict):
        raise TypeError(f"job function {fn} must return {{'row': {{...}}, 'trials': [...]}}, got {type(result)}")
    return result, time.perf_counter() - start


def noop_job(value: int = 0) -> dict:
    """A job that does nothing: what the bench times to measure an engine's per-job overhead."""
    return {"row": {"value": value}}


# ---------------------------------------------------------------------- the tables
def _fmt(v: Any) -> Any:
    """CSV text of a value: floats by repr (exact, so equal runs write equal files), nan as nan."""
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else repr(v)
    if hasattr(v, "item"):  # numpy scalars
        return _fmt(v.item())
    return v


class _Table:
    """One CSV table: a fixed header, complete rows appended and flushed."""

    def __init__(self, path: Path, header: Sequence[str]) -> None:
        self.path, self.header = path, list(header)

    def read(self) -> list[dict]:
        """The complete rows already there (a partial last line dropped); ValueError if the
        file holds another header (another study)."""
        if not self.path.exists() or self.path.stat().st_size == 0:
            return []
        text = self.path.read_text()
        if not text.endswith("\n"):  # a write cut short: the last line is not whole
            text = text[: text.rfind("\n") + 1]
        reader = csv.reader(io.StringIO(text, newline=""))
        header = next(reader, None)
        if header != self.header:
            raise ValueError(f"{self.path} holds other columns ({header}) than this study's ({self.header}): "
                             "a different study was run into this folder; use another --out")
        return [dict(zip(self.header, r, strict=True)) for r in reader if len(r) == len(self.header)]

    def rewrite(self, rows: Iterable[Mapping[str, Any]]) -> None:
        tmp = self.path.with_suffix(".tmp")
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=self.header)
            writer.writeheader()
            writer.writerows(rows)
        os.replace(tmp, self.path)

    def append(self, rows: Sequence[Mapping[str, Any]]) -> None:
        buffer = io.StringIO()
        csv.DictWriter(buffer, fieldnames=self.header, extrasaction="raise").writerows(
            {k: _fmt(v) for k, v in r.items()} for r in rows)
        with open(self.path, "a", newline="") as f:
            f.write(buffer.getvalue())
            f.flush()
            os.fsync(f.fileno())


def _label_names(jobs: Sequence[Job]) -> list[str]:
    names: dict[str, None] = {}
    for job in jobs:
        names.update(dict.fromkeys(job.labels))
    return list(names)


# ---------------------------------------------------------------------- the runner
def check_engine(engine: str) -> None:
    """ValueError for an unknown engine, RuntimeError (how to install it) for Ray missing."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    if engine == "ray" and importlib.util.find_spec("ray") is None:
        raise RuntimeError('the ray engine needs Ray: pip install -e ".[ray]"')


def run_jobs(jobs: Sequence[Job], out: Path, *, job_fields: Sequence[str], trial_fields: Sequence[str] = (),
             engine: str = "local", workers: int = 1, address: str | None = None, progress: bool = True,
             describe: Callable[[Job, dict], str] | None = None, desc: str = "jobs") -> JobsRun:
    """Run the jobs not finished yet in ``out`` on an engine, writing the tables as each
    finishes (the module docstring).

    job_fields / trial_fields: the measure columns of ``jobs.csv`` / ``trials.csv`` (a job's
    row may leave some blank; its trials must have exactly these keys; no trial_fields: no
    trial table).
    engine: "local" or "ray"; workers: processes (local) or CPUs of a local Ray instance;
    address: an existing Ray cluster ("auto" or "ray://host:port"). describe(job, row): the
    progress bar's text for a finished job."""
    check_engine(engine)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    keys = [j.key for j in jobs]
    if len(set(keys)) != len(keys):
        raise ValueError("job keys must be unique")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    labels = _label_names(jobs)
    tables = {"jobs": _Table(out / "jobs.csv", ["key", *labels, *job_fields]),
              "timing": _Table(out / "timing.csv", ["key", "attempts", "wall_s", "engine"]),
              "failures": _Table(out / "failures.csv", ["key", "attempts", "error"])}
    if trial_fields:
        tables["trials"] = _Table(out / "trials.csv", ["key", *labels, "trial", *trial_fields])
    # Keep what earlier runs finished, exactly once; drop what they left half-written.
    done_rows: dict[str, dict] = {}
    for row in tables["jobs"].read():
        done_rows.setdefault(row["key"], row)
    known = set(keys)
    stray = set(done_rows) - known
    if stray:
        raise ValueError(f"{out} holds jobs this study does not have ({sorted(stray)[:3]} ...): use another --out")
    for name, table in tables.items():
        kept = list(done_rows.values()) if name == "jobs" else [
            r for r in table.read() if r["key"] in done_rows and name != "failures"]
        if name == "timing":
            kept = list({r["key"]: r for r in kept}.values())
        table.rewrite(kept)
    todo = [j for j in jobs if j.key not in done_rows]
    run = JobsRun(out=out, skipped=len(jobs) - len(todo))
    started = time.perf_counter()
    label_blank = dict.fromkeys(labels, "")

    def record(job: Job, result: dict, attempts: int, seconds: float) -> None:
        row = result["row"]
        if not set(row) <= set(job_fields):
            raise ValueError(f"job {job.key} returned columns {sorted(set(row) - set(job_fields))} "
                             f"that are not among {list(job_fields)}")
        row = {**dict.fromkeys(job_fields, ""), **row}  # blank: a measure this job does not have
        front = {"key": job.key, **label_blank, **job.labels}
        if "trials" in tables:
            tables["trials"].append([{**front, "trial": i, **t} for i, t in enumerate(result.get("trials", []))])
        tables["timing"].append([{"key": job.key, "attempts": attempts, "wall_s": seconds, "engine": engine}])
        tables["jobs"].append([{**front, **row}])  # last: the job is done once this row is written
        run.finished += 1

    def fail(job: Job, attempts: int, error: str) -> None:
        run.failed.append((job.key, error))
        tables["failures"].append([{"key": job.key, "attempts": attempts, "error": error[-2000:]}])
        tqdm.write(f"job {job.key} failed {attempts} times; last error:\n{error.strip().splitlines()[-1]}")

    bar = tqdm(total=len(jobs), initial=run.skipped, unit="job", desc=desc, disable=not progress, smoothing=0.1)
    try:
        runner = _run_local if engine == "local" else _run_ray
        for job, outcome, attempts, seconds in runner(todo, workers, address) if todo else ():  # none: no start-up
            if isinstance(outcome, dict):
                record(job, outcome, attempts, seconds)
                if describe is not None:
                    bar.set_postfix_str(describe(job, outcome["row"]), refresh=False)
            else:
                fail(job, attempts, outcome)
            bar.update(1)
    finally:
        bar.close()
        run.seconds = time.perf_counter() - started
    _sort_tables(tables, keys)
    return run


def _sort_tables(tables: dict[str, _Table], keys: Sequence[str]) -> None:
    """Rewrite the result tables in job order (trials keep their order within a job)."""
    order = {k: i for i, k in enumerate(keys)}
    for name in ("jobs", "trials", "timing"):
        if name in tables:
            rows = tables[name].read()
            tables[name].rewrite(sorted(rows, key=lambda r: (order[r["key"]], int(r.get("trial") or 0))))


Outcome = tuple[Job, dict | str, int, float]
"""(job, its result or the last error's traceback, attempts, wall seconds of the last attempt)."""


def _worker_environ() -> dict[str, str]:
    return {k: os.environ.get(k, v) for k, v in WORKER_ENV.items()}


def _run_local(jobs: Sequence[Job], workers: int, address: str | None) -> Iterable[Outcome]:
    """Jobs on a pool of spawned processes, yielded as they finish; a crashed pool is replaced."""
    if address is not None:
        raise ValueError("--address is for the ray engine")
    saved = {k: os.environ.get(k) for k in WORKER_ENV}
    os.environ.update(_worker_environ())  # spawned workers inherit it before importing numpy
    attempts = {j.key: 0 for j in jobs}
    pending = list(jobs)
    ran = False  # some job returned or raised in a worker: the workers can start
    try:
        while pending:
            pool = ProcessPoolExecutor(max_workers=min(workers, len(pending)), mp_context=get_context("spawn"))
            futures: dict[Future, Job] = {}

            def submit(job: Job, pool: ProcessPoolExecutor = pool, futures: dict = futures) -> None:
                attempts[job.key] += 1
                futures[pool.submit(call_job, job.fn, dict(job.kwargs))] = job

            for job in pending:
                submit(job)
            pending = []
            try:
                while futures:
                    finished, _ = wait(futures, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        job = futures.pop(fut)
                        try:
                            result, seconds = fut.result()
                        except Exception as e:
                            broken = isinstance(e, BrokenProcessPool)
                            ran = ran or not broken
                            if broken and not ran and attempts[job.key] >= ATTEMPTS:
                                raise RuntimeError(UNSTARTABLE_WORKERS) from e
                            if attempts[job.key] >= ATTEMPTS:
                                yield job, _error_text(e), attempts[job.key], 0.0
                            elif broken:  # a worker died: retry in a new pool
                                pending.append(job)
                            else:
                                submit(job)
                            continue
                        ran = True
                        yield job, result, attempts[job.key], seconds
            finally:  # interrupted too: stop the workers now instead of finishing their jobs
                # Taken before the shutdown, which drops the pool's table of its processes.
                busy = list((getattr(pool, "_processes", None) or {}).values()) if futures else []
                pool.shutdown(wait=not futures, cancel_futures=True)
                for process in busy:
                    process.terminate()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _error_text(e: BaseException) -> str:
    """The worker's traceback (carried as the cause) and the error line."""
    cause = f"{e.__cause__}\n" if e.__cause__ is not None else ""
    return cause + "".join(traceback.format_exception_only(type(e), e))


def _run_ray(jobs: Sequence[Job], workers: int, address: str | None) -> Iterable[Outcome]:
    """One Ray task per job on ``ray.init()``, yielded as they finish (``ray.wait``); a task
    that raises is resubmitted once."""
    try:
        import ray
    except ImportError as e:
        raise RuntimeError('the ray engine needs Ray: pip install -e ".[ray]"') from e
    root = str(Path(__file__).resolve().parents[1])
    env_vars = _worker_environ()
    env_vars["PYTHONPATH"] = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)
    started_here = not ray.is_initialized()
    if started_here:
        if address is None:  # a local instance: this machine's project tree is the workers'
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                     runtime_env={"env_vars": env_vars})
        else:  # a cluster: ship the project's packages to it
            import agents
            import digiteyes_env
            import tasks
            import tracker

            ray.init(address=address, log_to_driver=False,
                     runtime_env={"env_vars": {k: v for k, v in env_vars.items() if k != "PYTHONPATH"},
                                  "py_modules": [agents, digiteyes_env, tasks, tracker]})
    task = ray.remote(num_cpus=1, max_retries=0)(_ray_call)
    try:
        refs = {}
        attempts = {j.key: 1 for j in jobs}
        for job in jobs:
            refs[task.remote(job.fn, dict(job.kwargs))] = job
        while refs:
            finished, _ = ray.wait(list(refs), num_returns=1)
            for ref in finished:
                job = refs.pop(ref)
                try:
                    result, seconds = ray.get(ref)
                except Exception as e:  # RayTaskError wraps the job's own exception
                    if attempts[job.key] < ATTEMPTS:
                        attempts[job.key] += 1
                        refs[task.remote(job.fn, dict(job.kwargs))] = job
                    else:
                        yield job, f"{type(e).__name__}: {e}", attempts[job.key], 0.0
                    continue
                yield job, result, attempts[job.key], seconds
    finally:
        if started_here:
            ray.shutdown()


def _ray_call(fn: str, kwargs: dict) -> tuple[dict, float]:
    return call_job(fn, kwargs)


# ---------------------------------------------------------------------- reading the tables back
def read_table(path: Path) -> list[dict[str, Any]]:
    """A table written by `run_jobs`, values parsed back (ints, floats, nan; text stays)."""
    def parse(v: str) -> Any:
        for kind in (int, float):
            try:
                return kind(v)
            except ValueError:
                pass
        return v

    with open(path, newline="") as f:
        return [{k: parse(v) for k, v in r.items()} for r in csv.DictReader(f)]


# ---------------------------------------------------------------------- in-process rows
def write_json(path: Path, obj: Any, indent: int = 1) -> None:
    """Write `obj` as JSON to `path` atomically (a temporary file beside it, then renamed over
    it): a file rewritten as a run goes on is, even when Ctrl-C lands mid-write, the last
    complete version or the new one, never empty or cut short."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=indent))
    os.replace(tmp, path)


def run_rows(jobs: Sequence, run: Callable[[Any], dict], csv_path: Path, fields: Sequence[str],
             report: Callable[[list[dict]], dict], describe: Callable[[Any], str], unit: str,
             postfix: Callable[[dict], dict] | None = None) -> tuple[list[dict], bool]:
    """Run every job in this process with a progress bar, appending each result row to
    `csv_path` (flushed) and rewriting the JSON file next to it with `report(rows)` as each
    finishes, so results survive an interrupted run. Ctrl-C stops early and keeps what
    finished. Returns (rows, interrupted)."""
    rows: list[dict] = []
    json_path = csv_path.with_suffix(".json")
    with open(csv_path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        try:
            with tqdm(jobs, unit=unit) as progress:
                for job in progress:
                    progress.set_description(describe(job))
                    row = run(job)
                    rows.append(row)
                    writer.writerow(row)
                    f.flush()
                    write_json(json_path, report(rows))
                    if postfix is not None:
                        progress.set_postfix(postfix(row))
        except KeyboardInterrupt:
            return rows, True
    return rows, False
