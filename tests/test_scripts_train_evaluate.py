"""scripts/evaluate_mappings.py measurements against known answers, and both scripts end to end.

Known answers: the ideal sensor with a processing delay (latency), a mapping with a known
linear coupling (decoupling matrix), a linear mapping's gains (noise amplification), and
trial sets whose Fitts throughput is computed by hand (pointing aggregation).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import digiteyes_env  # noqa: F401  (registers the envs)
from agents.probes import measure_decoupling, measure_interface, measure_latency, measure_noise
from digiteyes_env.cli import field_docs
from digiteyes_env.interface import MappingConfig, ScalingConfig
from digiteyes_env.sensor import SensorConfig
from tasks.metrics import THROUGHPUT_NEEDS, pointing_metrics

ROOT = Path(__file__).resolve().parents[1]
EVALUATE = ROOT / "scripts" / "evaluate_mappings.py"
TRAIN = ROOT / "scripts" / "train_user.py"


SCRIPT_ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MUJOCO_GL": "egl", "LP_NUM_THREADS": "1"}


# ---------------------------------------------------------------------- latency
@pytest.mark.parametrize("delay", [0.0, 0.05])
def test_measured_latency_equals_the_processing_delay(delay: float) -> None:
    """Ideal sensor, camera and control at 100 Hz: the only lag is the configured delay (a
    whole number of 10 ms steps), so the measurement must find it within 5 ms."""
    env = gym.make("DigitEyes/Free-v0", mapping="plain", control_hz=100.0,
                   sensor=SensorConfig(mode="ideal", camera_hz=100.0, processing_delay=delay))
    result = measure_interface(env, 0, latency_seconds=30.0, noise_seconds=2.0)
    env.close()
    assert abs(result["latency_s"] - delay) < 0.005, result["latency_s"]
    assert abs(result["latency_sensor_s"] - delay) < 0.005
    assert result["lost_fraction"] == 0.0


def test_latency_is_measured_not_configured_filter_lag_shows() -> None:
    """The 1€ filter adds lag that no configuration states: end to end > sensor-only ≈ 0."""
    env = gym.make("DigitEyes/Free-v0", sensor="ideal", mapping="one_euro", camera_hz=60.0)  # a frame per step
    result = measure_latency(env, 0, seconds=30.0)
    assert abs(result["latency_sensor_s"]) < 0.005
    assert result["latency_s"] > 0.05
    env.close()


# ---------------------------------------------------------------------- decoupling
def test_decoupling_matrix_recovers_a_known_coupling() -> None:
    """cursor += C @ (base_x, height, base_z) with C[1, 0] = 0.3: cursor height moves 0.3 m per
    metre the pole base is moved in x. With a noise-free ideal sensor, a linear mapping, no
    clipping (the driver stays 2 cm inside the workspace) and holds longer than any lag, M is
    I + C up to float rounding and the averaging over exactly constant holds: tolerance 1e-6."""
    coupling = ((0.0, 0.0, 0.0), (0.3, 0.0, 0.0), (0.0, 0.0, 0.0))
    env = gym.make("DigitEyes/Free-v0", sensor="ideal",
                   mapping=MappingConfig(scaling=ScalingConfig(coupling=coupling)))
    result = measure_decoupling(env, 0)
    m = result["decoupling"]
    assert m.shape == (3, 4)
    np.testing.assert_allclose(m[:, :3], np.eye(3) + np.array(coupling), atol=1e-6)
    np.testing.assert_allclose(m[:, 3], 0.0, atol=1e-6)  # the thumb moves no cursor DOF
    assert result["crosstalk"] == pytest.approx(0.3, abs=1e-6)
    env.close()


def test_plain_mapping_is_decoupled_with_the_ideal_sensor() -> None:
    env = gym.make("DigitEyes/Free-v0", sensor="ideal", mapping="gain_2")
    m = measure_decoupling(env, 1)["decoupling"]
    np.testing.assert_allclose(m, np.eye(3, 4), atol=1e-6)  # gain-independent: inputs are intended moves
    env.close()


# ---------------------------------------------------------------------- noise amplification
def test_noise_amplification_of_linear_mappings_is_their_gain_and_the_filter_lowers_it() -> None:
    """cursor_j = gain_j · u_j + const for the plain scaling, so std ratios are its gains exactly
    (x: 4, height: 5, z: 5 display m per hand m; doubled by gain 2); the 1€ filter lowers them."""
    sensor = SensorConfig(mode="ideal", ideal_noise_translation=0.001, ideal_noise_angle=0.01)
    ratios = {}
    for mapping in ("plain", "gain_2", "one_euro"):
        env = gym.make("DigitEyes/Free-v0", sensor=sensor, mapping=mapping)
        ratios[mapping] = measure_noise(env, 0, seconds=20.0)["noise_amplification"]
        env.close()
    np.testing.assert_allclose(ratios["plain"], [4.0, 5.0, 5.0], rtol=1e-9)
    np.testing.assert_allclose(ratios["gain_2"], [8.0, 10.0, 10.0], rtol=1e-9)
    assert np.all(ratios["one_euro"] < 0.8 * ratios["plain"])


def test_noise_free_sensor_gives_nan_not_a_division_error() -> None:
    env = gym.make("DigitEyes/Free-v0", sensor="ideal")
    result = measure_noise(env, 0, seconds=3.0)
    assert np.all(np.isnan(result["noise_amplification"]))
    np.testing.assert_allclose(result["jitter_mm"], 0.0, atol=1e-9)
    env.close()


# ---------------------------------------------------------------------- pointing aggregation
def _trial(distance: float, radius: float, overshoot: float, mt: float, hit: bool = True) -> dict:
    start = np.zeros(3)
    target = np.array([distance, 0.0, 0.0])
    return {"distance": distance, "radius": radius, "start": start, "target": target,
            "selection": target + np.array([overshoot, 0.003, 0.0]), "movement_time": mt, "hit": hit,
            "timeout": False}


def test_pointing_metrics_matches_a_hand_computed_throughput() -> None:
    """Two conditions, four trials each, endpoints at ±s along the axis (off-axis error ignored):
    SD(dx) = s·sqrt(4/3) (ddof 1), We = 4.133·SD, De = D, TP = log2(De/We + 1) / MT; overall TP
    is the mean of the two; one miss in eight trials."""
    trials = [_trial(0.1, 0.01, s, 0.5) for s in (-0.004, 0.004, -0.004, 0.004)]
    trials += [_trial(0.2, 0.02, s, 0.8, hit=(k != 0)) for k, s in enumerate((-0.01, 0.01, -0.01, 0.01))]
    expected = []
    for d, s, mt in ((0.1, 0.004, 0.5), (0.2, 0.01, 0.8)):
        we = 4.133 * s * math.sqrt(4 / 3)
        expected.append(math.log2(d / we + 1) / mt)
    result = pointing_metrics(trials)
    assert result["throughput"] == pytest.approx(np.mean(expected), rel=1e-9)
    assert result["error_rate"] == pytest.approx(1 / 8)
    assert result["success_rate"] == pytest.approx(7 / 8)
    assert result["movement_time"] == pytest.approx(0.65)
    assert result["n_trials"] == 8
    assert math.isnan(pointing_metrics([])["throughput"])


# ---------------------------------------------------------------------- the scripts end to end
def _run(args: list[str], timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=ROOT, env=SCRIPT_ENV, capture_output=True, text=True,
                          timeout=timeout)


@dataclasses.dataclass
class _Documented:
    alpha: int = 1
    """The first field, documented."""
    beta: float = 2.0


def test_field_docs_refuses_an_undocumented_field() -> None:
    with pytest.raises(ValueError, match="beta"):
        field_docs(_Documented)


def test_scripts_explain_every_option() -> None:
    proc = _run([str(EVALUATE), "--help"], 60)
    options = [w.rstrip(",") for w in proc.stdout.split() if w.startswith("--")]
    assert len(options) > 20 and proc.returncode == 0, proc.stderr
    assert "--workers" in proc.stdout
    proc = _run([str(TRAIN), "--help"], 60)  # its parser refuses a field without a docstring (cli.field_docs)
    assert proc.returncode == 0, proc.stderr
    for flag in ("--algo", "--sensor", "--env", "--total-timesteps", "--n-envs", "--seed", "--out", "--eval-freq",
                 "--eval-episodes", "--checkpoint-freq", "--resume"):
        assert flag in proc.stdout


@pytest.mark.slow
def test_train_interrupt_resume_then_evaluate_mappings_smoke(tmp_path) -> None:
    """~40 s: a tiny training run is interrupted (SIGTERM) and leaves a checkpoint, a resume
    finishes it (model.zip, eval.json), and evaluate_mappings compares two mappings over the
    random, scripted and that learned user through the real tracker with two workers."""
    run = tmp_path / "run"
    common = ["--n-envs", "2", "--n-steps", "128", "--batch-size", "64", "--eval-episodes", "1",
              "--final-episodes", "1", "--no-progress", "--verbose", "0", "--net-arch", "32,32"]
    proc = subprocess.Popen([sys.executable, str(TRAIN), "--out", str(run), "--total-timesteps", "1000000",
                             "--checkpoint-freq", "0", "--eval-freq", "0", *common], cwd=ROOT, env=SCRIPT_ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not (run / "progress.csv").is_file() or (run / "progress.csv").stat().st_size == 0:
        assert proc.poll() is None and time.time() < deadline, proc.communicate()
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "resume:" in stderr
    checkpoints = list((run / "checkpoints").glob("rl_model_*_steps.zip"))
    assert len(checkpoints) == 1 and list((run / "checkpoints").glob("rl_model_vecnormalize_*_steps.pkl"))
    assert not (run / "model.zip").exists()

    done = _run([str(TRAIN), "--out", str(run), "--resume", str(run), "--total-timesteps", "512",
                 "--eval-freq", "256", *common], 120)
    assert done.returncode == 0, done.stderr
    report = json.loads((run / "eval.json").read_text())
    assert report["resumed_from"].endswith(checkpoints[0].name)
    assert report["timesteps"] >= 512 + 256  # the interrupted run's rollouts plus this run's
    assert report["n_trials"] > 0 and report["success_rate"] == report["n_hits"] / report["n_trials"]
    assert (run / "model.zip").is_file() and (run / "vecnormalize.pkl").is_file()
    # Evaluating the saved model alone (--total-timesteps 0) repeats the final evaluation exactly:
    # eval.json reports the model it saved, and its seeded evaluation is deterministic.
    again = tmp_path / "again"
    proc = _run([str(TRAIN), "--out", str(again), "--resume", str(run / "model.zip"), "--total-timesteps", "0",
                 *common], 120)
    assert proc.returncode == 0, proc.stderr
    repeat = json.loads((again / "eval.json").read_text())
    assert repeat["timesteps_this_run"] == 0 and repeat["timesteps"] == report["timesteps"]
    for key in ("n_trials", "n_hits", "mean_episode_reward"):
        assert repeat[key] == report[key], key

    out = tmp_path / "mappings"
    users = "random,scripted,learned:" + str(run / "model.zip")
    proc = _run([str(EVALUATE), "--out", str(out), "--mappings", "plain,one_euro", "--users", users,
                 "--seeds", "0", "--workers", "2", "--sensors", "tracker", "--episodes", "1",
                 "--trials-per-episode", "2", "--latency-seconds", "8", "--noise-seconds", "3"], 300)
    assert proc.returncode == 0, proc.stderr
    with open(out / "jobs.csv") as f:
        rows = list(csv.DictReader(f))
    pointing = [r for r in rows if r["measure"] == "pointing"]
    interface = [r for r in rows if r["measure"] == "interface"]
    assert len(pointing) == 2 * 3 and len(interface) == 2  # the interface does not depend on the user
    assert {r["mapping"] for r in rows} == {"plain", "one_euro"}
    assert {r["user"] for r in pointing} == {"random", "scripted", "learned:run"}
    for r in interface:
        assert math.isfinite(float(r["latency_s"])) and math.isfinite(float(r["decoupling_x_x"]))
    for r in pointing:
        assert int(r["n_trials"]) == 2 and r["latency_s"] == ""
    with open(out / "trials.csv") as f:
        assert len(list(csv.DictReader(f))) == 6 * 2
    summary = json.loads((out / "summary.json").read_text())["summary"]
    assert {(s["measure"], s["mapping"]) for s in summary} == {(m, p) for m in ("pointing", "interface")
                                                               for p in ("plain", "one_euro")}
    for name in ("throughput.png", "success_rate.png", "latency_s.png", "noise_amplification_y.png",
                 "decoupling.png"):
        assert (out / "plots" / name).stat().st_size > 1000
    # Two trials of two conditions: no throughput, and the summary says why, once.
    assert f"throughput n/a: {THROUGHPUT_NEEDS}" in proc.stdout


def test_evaluate_mappings_rejects_bad_arguments_clearly(tmp_path) -> None:
    proc = _run([str(EVALUATE), "--out", str(tmp_path), "--mappings", "plain,nonsense"], 60)
    assert proc.returncode == 2 and "choose from plain" in proc.stderr
    proc = _run([str(EVALUATE), "--out", str(tmp_path), "--users", "learned:" + str(tmp_path / "none.zip")], 60)
    assert proc.returncode == 2 and "train_user.py" in proc.stderr
