"""Studies (`agents.study`) and their engines (`agents.engine`): the spec and its jobs, identical
rows on one and two local workers and on Ray, an interrupted study rerun to every job exactly
once, failed jobs retried once and reported, the summary's numbers, the command line's errors."""

from __future__ import annotations

import importlib.util
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from agents.engine import WORKER_ENV, Job, read_table, run_jobs, write_json
from agents.probes import INTERFACE_METRICS
from agents.study import JOB_FIELDS, StudySpec, env_kwargs, run_job, run_study, summarize
from digiteyes_env.envs import DEFAULT_CAMERA_HZ
from digiteyes_env.sensor import SensorConfig
from tasks.metrics import THROUGHPUT_NEEDS

ROOT = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent
HAVE_RAY = importlib.util.find_spec("ray") is not None

pytestmark = pytest.mark.xdist_group("study")
"""One test process runs this file (pytest-xdist): the reference study is made once, and one
local Ray instance runs at a time."""

SMALL = {"grid": {"mapping": ["plain", "one_euro"], "sensor": ["ideal", "tracker"], "user": ["scripted"]},
         "seeds": [0, 1], "episodes": 1, "trials_per_episode": 3}
"""A small pointing study: 2 mappings × 2 sensors × 2 seeds, the tracker ones included (its
sums are where worker counts could show)."""


def _tables(out: Path) -> dict[str, str]:
    return {name: (out / f"{name}.csv").read_text() for name in ("jobs", "trials")}


def test_spec_expands_to_jobs_and_rejects_bad_settings(tmp_path: Path) -> None:
    spec = StudySpec.from_dict({**SMALL, "grid": {**SMALL["grid"], "user": ["scripted", "random"]},
                                "measures": ["pointing", "interface"]})
    jobs = spec.jobs()
    assert len(jobs) == 16 + 8 and len({j.key for j in jobs}) == 24  # interface jobs: one for both users
    pointing = [j for j in jobs if j.labels["measure"] == "pointing"]
    assert {j.labels["user"] for j in pointing} == {"scripted", "random"}
    interface = [j for j in jobs if j.labels["measure"] == "interface"]
    assert all("user" not in j.kwargs["condition"] and j.labels["user"] == "" for j in interface)
    job = pointing[0]
    assert job.labels == {"measure": "pointing", "mapping": "plain", "sensor": "ideal", "user": "scripted", "seed": 0}
    assert job.kwargs["settings"]["pointing"]["trials_per_episode"] == 3
    toml = tmp_path / "study.toml"
    toml.write_text('seeds = [3]\nepisodes = 2\n[grid]\nmapping = ["one_euro"]\ncamera_hz = [10.0, 30.0]\n'
                    '[env]\nimage_noise = 4.0\n[pointing]\ndistances = [0.1, 0.2]\n')
    spec = StudySpec.from_toml(toml)
    assert [j.key for j in spec.jobs()] == ["measure=pointing,mapping=one_euro,camera_hz=10.0,user=scripted,seed=3",
                                            "measure=pointing,mapping=one_euro,camera_hz=30.0,user=scripted,seed=3"]
    assert spec.jobs()[1].kwargs["condition"] == {"image_noise": 4.0, "mapping": "one_euro", "camera_hz": 30.0,
                                                  "user": "scripted"}
    for bad, match in (({"grid": {"mapping": ["gain_3"]}}, "unknown mapping 'gain_3'"),
                       ({"grid": {"colour": ["red"]}}, "unknown condition 'colour'"),
                       ({"grid": {"user": ["learned:nope.zip"]}}, "train_user.py"),
                       ({"measures": ["speed"]}, "measures"), ({"seeds": [1, 1]}, "seeds"),
                       ({"trials": 3}, "unknown study settings"), ({"pointing": {"radii": [-1.0]}}, "radii")):
        with pytest.raises(ValueError, match=match):
            StudySpec.from_dict(bad)


def test_any_env_keyword_is_an_axis_the_hand_shape_too() -> None:
    spec = StudySpec.from_dict({"grid": {"hand_shape": ["nominal", "population"], "sensor": ["ideal"]},
                                "seeds": [4], "episodes": 1, "trials_per_episode": 2})
    conditions = [j.kwargs["condition"] for j in spec.jobs()]
    kwargs = [env_kwargs(c) for c in conditions]
    assert [k["hand_shape"] for k in kwargs] == ["nominal", "population"]
    assert kwargs[0]["sensor"] == "ideal"  # by name: the env's own defaults for the rest
    noisy = env_kwargs({"sensor": "ideal", "control_hz": 20.0, "ideal_noise_angle": 0.01, "processing_delay": 0.1})
    assert noisy["sensor"] == SensorConfig(mode="ideal", camera_hz=DEFAULT_CAMERA_HZ, ideal_noise_angle=0.01,
                                           processing_delay=0.1)
    assert noisy["control_hz"] == 20.0 and "processing_delay" not in noisy
    result = run_job("pointing", conditions[1], 4, spec.jobs()[1].kwargs["settings"])
    assert result["row"]["n_trials"] == 2 and len(result["trials"]) == 2


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The small study on one local worker."""
    out = tmp_path_factory.mktemp("study") / "local1"
    result = run_study(StudySpec.from_dict(SMALL), out, engine="local", workers=1, progress=False, plots=False)
    assert result.run.finished == 8 and result.run.complete
    return out


@pytest.mark.slow
def test_the_study_measures_what_it_should(reference: Path) -> None:
    rows = read_table(reference / "jobs.csv")
    trials = read_table(reference / "trials.csv")
    assert len(rows) == 8 and len(trials) == 8 * 3  # every job's 3 trials
    for r in rows:
        assert r["n_trials"] == 3 and r["latency_s"] == "" and r["success_rate"] >= 2 / 3, r
    assert {(t["key"], t["trial"]) for t in trials} == {(r["key"], i) for r in rows for i in range(3)}
    summary = [s for s in summarize(rows) if s["metric"] == "n_trials"]
    assert len(summary) == 4 and {s["mean"] for s in summary} == {3.0} and all(s["seeds"] == 2 for s in summary)
    # An interface job: the ideal sensor with a 50 ms delay at 100 Hz lags by 50 ms, measured.
    result = run_job("interface", {"mapping": "plain", "sensor": "ideal", "control_hz": 100.0, "camera_hz": 100.0,
                                   "processing_delay": 0.05}, 0, {"latency_seconds": 20.0, "noise_seconds": 1.5})
    assert set(result["row"]) == set(INTERFACE_METRICS) and abs(result["row"]["latency_s"] - 0.05) < 0.005


@pytest.mark.slow
def test_two_local_workers_give_identical_tables(reference: Path, tmp_path: Path) -> None:
    out = tmp_path / "local2"
    run_study(StudySpec.from_dict(SMALL), out, engine="local", workers=2, progress=False, plots=False)
    assert _tables(out) == _tables(reference)


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray instance for the Ray tests (its workers inherit this environment: the
    project and tests/ on the path, one thread per library)."""
    if not HAVE_RAY:
        pytest.skip("ray is not installed (pip install -e '.[ray]')")
    import ray

    saved = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(TESTS)])
    os.environ.update({k: os.environ.get(k, v) for k, v in WORKER_ENV.items()})
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()
    if saved is None:
        os.environ.pop("PYTHONPATH", None)
    else:
        os.environ["PYTHONPATH"] = saved


@pytest.mark.slow
@pytest.mark.skipif(not HAVE_RAY, reason="ray is not installed (pip install -e '.[ray]')")
def test_ray_gives_identical_tables(reference: Path, tmp_path: Path) -> None:
    # The engine starts (and stops) its own local instance, as --engine ray does.
    out = tmp_path / "ray"
    result = run_study(StudySpec.from_dict(SMALL), out, engine="ray", workers=2, progress=False, plots=False)
    assert result.run.finished == 8
    assert _tables(out) == _tables(reference)
    assert {r["engine"] for r in read_table(out / "timing.csv")} == {"ray"}


@pytest.mark.slow
def test_ray_retries_a_failed_job_once_then_reports_it(tmp_path: Path, local_ray) -> None:
    jobs = [Job(key="once", fn="flaky_jobs:fail_once", kwargs={"marker": str(tmp_path / "m"), "value": 1}),
            Job(key="never", fn="flaky_jobs:always_fail", kwargs={"value": 2})]
    run = run_jobs(jobs, tmp_path / "out", job_fields=("value",), engine="ray", workers=2, progress=False)
    assert run.finished == 1 and [k for k, _ in run.failed] == ["never"] and "always fails" in run.failed[0][1]
    assert read_table(tmp_path / "out" / "timing.csv")[0]["attempts"] == 2
    assert local_ray.is_initialized()  # an instance the caller started is left running


@pytest.mark.slow
def test_an_interrupted_study_rerun_ends_with_every_job_exactly_once(reference: Path, tmp_path: Path) -> None:
    out = tmp_path / "interrupted"
    driver = ("import json, sys; from agents.study import StudySpec, run_study; "
              "r = run_study(StudySpec.from_dict(json.loads(sys.argv[1])), sys.argv[2], workers=1, progress=False, "
              "plots=False); print(f'{r.run.finished} jobs run, {r.run.skipped} found finished')")
    args = [sys.executable, "-c", driver, json.dumps(SMALL), str(out)]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(args, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    jobs = out / "jobs.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (not jobs.exists() or len(jobs.read_text().splitlines()) < 3):
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)  # the whole run, workers too, mid-write or not
    proc.communicate(timeout=60)
    done_before = len(read_table(jobs))
    assert 2 <= done_before < 8
    with open(out / "trials.csv", "a") as f:  # what a kill mid-write leaves: a partial line
        f.write('"measure=pointing,mapping=one_euro,sensor=tracker,user=scripted,seed=1",pointing,one')
    rerun = subprocess.run(args, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr[-2000:]
    assert f"{8 - done_before} jobs run, {done_before} found finished" in rerun.stdout
    # Every job exactly once, every trial exactly once: the tables of an uninterrupted run.
    assert _tables(out) == _tables(reference)


def test_ctrl_c_stops_the_local_workers_and_keeps_the_finished_jobs(tmp_path: Path, monkeypatch) -> None:
    """Ctrl-C while a job runs: KeyboardInterrupt reaches the caller, the finished job's row
    stays, and the busy worker is stopped. It raised AttributeError instead (the pool's table
    of processes read after the shutdown had dropped it), and the worker ran on."""
    import agents.engine

    real_wait, calls = agents.engine.wait, []

    def wait_then_ctrl_c(*args, **kwargs):
        calls.append(1)
        if len(calls) > 1:  # the first job is in; the second is running
            raise KeyboardInterrupt
        return real_wait(*args, **kwargs)

    monkeypatch.setattr(agents.engine, "wait", wait_then_ctrl_c)
    marker = tmp_path / "finished"
    jobs = [Job(key="fast", fn="flaky_jobs:mark_later", kwargs={"marker": str(tmp_path / "fast"), "seconds": 0.0,
                                                               "value": 1}),
            Job(key="slow", fn="flaky_jobs:mark_later", kwargs={"marker": str(marker), "seconds": 2.0, "value": 2})]
    with pytest.raises(KeyboardInterrupt):
        run_jobs(jobs, tmp_path / "out", job_fields=("value",), workers=1, progress=False)
    assert [r["value"] for r in read_table(tmp_path / "out" / "jobs.csv")] == [1]
    time.sleep(3.0)
    assert not marker.exists()  # the slow job's worker was stopped, not left to finish


def test_a_failed_job_is_retried_once_then_reported_not_fatal(tmp_path: Path) -> None:
    jobs = [Job(key=f"v={v}", fn="flaky_jobs:fail_once", kwargs={"marker": str(tmp_path / f"m{v}"), "value": v},
                labels={"v": v}) for v in range(3)]
    jobs.append(Job(key="v=9", fn="flaky_jobs:always_fail", kwargs={"value": 9}, labels={"v": 9}))
    run = run_jobs(jobs, tmp_path / "out", job_fields=("value",), workers=2, progress=False)
    assert run.finished == 3 and [k for k, _ in run.failed] == ["v=9"]
    assert "always fails" in run.failed[0][1]
    assert [r["value"] for r in read_table(tmp_path / "out" / "jobs.csv")] == [0, 1, 2]
    assert {r["attempts"] for r in read_table(tmp_path / "out" / "timing.csv")} == {2}
    failures = read_table(tmp_path / "out" / "failures.csv")
    assert [(f["key"], f["attempts"]) for f in failures] == [("v=9", 2)]
    # A rerun retries only the failed job.
    again = run_jobs(jobs, tmp_path / "out", job_fields=("value",), workers=1, progress=False)
    assert again.skipped == 3 and again.finished == 0 and len(again.failed) == 1


def test_another_study_in_the_same_folder_is_refused(tmp_path: Path) -> None:
    jobs = [Job(key="a", fn="agents.engine:noop_job", kwargs={"value": 1})]
    run_jobs(jobs, tmp_path, job_fields=("value",), progress=False)
    with pytest.raises(ValueError, match="another --out"):
        run_jobs([Job(key="b", fn="agents.engine:noop_job")], tmp_path, job_fields=("value",), progress=False)
    with pytest.raises(ValueError, match="other columns"):
        run_jobs(jobs, tmp_path, job_fields=("value", "extra"), progress=False)


def test_summary_is_mean_std_and_count_over_seeds() -> None:
    blank = dict.fromkeys(JOB_FIELDS, "")
    rows = [dict(blank, key=f"k{s}", measure="pointing", mapping="plain", user="scripted", seed=s,
                 throughput=tp, error_rate=0.0, success_rate=1.0, movement_time=1.0, n_trials=6, lost_fraction=0.0,
                 episodes=1) for s, tp in enumerate((2.0, 4.0, math.nan))]
    tp = next(s for s in summarize(rows) if s["metric"] == "throughput")
    assert (tp["n"], tp["mean"], tp["std"], tp["seeds"]) == (2, 3.0, pytest.approx(math.sqrt(2)), 3)


def test_command_line_errors_are_one_line_and_leave_no_folder(tmp_path: Path) -> None:
    script = str(ROOT / "scripts" / "evaluate_mappings.py")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    file = tmp_path / "a_file"
    file.write_text("")
    for args, words in ((["--mappings", "gain_3"], "choose from plain, one_euro"),
                        (["--users", "learned:" + str(tmp_path / "nope.zip")], "train_user.py"),
                        (["--users", "someone"], "scripted, random, learned:PATH"),
                        (["--axis", "colour=red"], "unknown condition 'colour'")):
        out = tmp_path / "never"
        proc = subprocess.run([sys.executable, script, "--out", str(out), *args], cwd=ROOT, env=env,
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2 and words in proc.stderr.splitlines()[-1], proc.stderr
        assert not out.exists()
    proc = subprocess.run([sys.executable, script, "--out", str(file)], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2 and "not a folder" in proc.stderr
    out = tmp_path / "hands"
    proc = subprocess.run([sys.executable, script, "--out", str(out), "--hands", "population", "--sensors", "ideal",
                           "--mappings", "plain", "--seeds", "0", "--measures", "pointing", "--episodes", "1",
                           "--trials-per-episode", "2", "--workers", "1", "--no-plots", "--no-progress"],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert [(r["hand_shape"], r["n_trials"]) for r in read_table(out / "jobs.csv")] == [("population", 2)]
    proc = subprocess.run([sys.executable, script, "--help"], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=60)
    assert THROUGHPUT_NEEDS in " ".join(proc.stdout.split())


def test_the_ray_extra_is_declared() -> None:
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert any(r.startswith("ray") for r in project["optional-dependencies"]["ray"])
    assert not any(r.startswith("ray") for r in project["dependencies"])  # the local engine needs none



def test_a_json_rewrite_cut_short_leaves_the_last_complete_version(tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "report.json"
    write_json(path, {"rows": [1, 2]})
    real_write_text = Path.write_text

    def interrupted(self: Path, text: str, *args, **kwargs) -> int:
        real_write_text(self, text[: len(text) // 2])  # half written, then Ctrl-C
        raise KeyboardInterrupt

    monkeypatch.setattr(Path, "write_text", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_json(path, {"rows": [1, 2, 3]})
    monkeypatch.undo()
    assert json.loads(path.read_text()) == {"rows": [1, 2]}
    write_json(path, {"rows": [1, 2, 3]})
    assert json.loads(path.read_text()) == {"rows": [1, 2, 3]}
    assert [p.name for p in tmp_path.iterdir()] == ["report.json"]  # the cut-short temporary replaced


def test_a_script_starting_a_study_unguarded_gets_a_clear_error(tmp_path: Path) -> None:
    # Spawned workers import the script again and die starting: before, every job was recorded
    # in failures.csv and the study "finished"; the error now names the `__main__` guard.
    script = tmp_path / "study.py"
    script.write_text("from pathlib import Path\nfrom agents.engine import Job, run_jobs\n"
                      "jobs = [Job(key=f'v={v}', fn='agents.engine:noop_job', kwargs={'value': v}) for v in range(2)]\n"
                      f"run_jobs(jobs, Path({str(tmp_path / 'out')!r}), job_fields=('value',), workers=2, "
                      "progress=False)\n")
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=dict(os.environ, PYTHONPATH=str(ROOT)),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert "RuntimeError" in proc.stderr and 'if __name__ == "__main__":' in proc.stderr, proc.stderr[-2000:]
    assert not (tmp_path / "out" / "failures.csv").exists() or not read_table(tmp_path / "out" / "failures.csv")
