"""The validity study (agents.validity, scripts/validate_users.py): its tables from known
trials, a tiny study of the human and a learned user end to end, resumed, and the study
flags (hands, delays, engine and workers) with the same tables on one worker and two."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from agents.learned import LearnedUser, LearnedUserConfig, attach_view, make_vec_env
from agents.motor import HumanBody
from agents.validity import ValidityConfig, read_trials, run_study, summarise, validity_table
from tasks import PointingConfig


def _trial(distance: float, radius: float, dx: float, mt: float, hit: bool = True, timeout: bool = False) -> dict:
    start = np.zeros(3)
    target = np.array([distance, 0.0, 0.0])
    return {"user": "u", "sensor": "ideal", "lag": 0.0, "camera_hz": 10.0, "distance": distance, "radius": radius,
            "start": start, "target": target, "selection": target + np.array([dx, 0.0, 0.0]), "movement_time": mt,
            "hit": hit, "timeout": timeout, "submovements": 1, "peak_palm_speed": 0.5}


def test_summary_and_table_from_known_trials() -> None:
    """Two conditions of two trials each, end points ±1 mm and ±2 mm: We = 4.133·SD, IDe and
    MT by hand; a lagged copy 50% slower gives +50% in the table."""
    trials = [_trial(0.1, 0.01, -0.001, 0.5), _trial(0.1, 0.01, 0.001, 0.7),
              _trial(0.2, 0.01, -0.002, 0.9, hit=False), _trial(0.2, 0.01, 0.002, 1.1)]
    row = summarise(trials)
    we1, we2 = 4.133 * np.std([-0.001, 0.001], ddof=1), 4.133 * np.std([-0.002, 0.002], ddof=1)
    ide = np.log2(np.array([0.1, 0.2]) / np.array([we1, we2]) + 1)
    assert row["mean_mt_s"] == pytest.approx(0.8)
    assert row["throughput_bits_s"] == pytest.approx(np.mean(ide / np.array([0.6, 1.0])))
    assert row["error_rate"] == 0.25 and row["timeout_rate"] == 0.0
    assert row["we_over_w"] == pytest.approx(np.mean([we1, we2]) / 0.02)
    lagged = [dict(t, lag=0.225, movement_time=1.5 * t["movement_time"]) for t in trials]
    table = validity_table([row, summarise(lagged)])
    shown = {r["metric"]: r["simulated"] for r in table}
    assert shown["lag225_mt_increase"].startswith("+50%")
    assert all(r["people"] and r["source"] for r in table)


def test_tiny_study_of_the_human_and_a_learned_user_resumes(tmp_path) -> None:
    """Both users through the study (two lags, one camera, one short episode each): the
    tables hold both, a rerun into the same folder adds no trial."""
    torch.set_num_threads(1)
    venv = make_vec_env("DigitEyes/Pointing-v0", 2, seed=3, sensor="ideal", user=LearnedUserConfig(),
                        body=HumanBody())
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=3, device="cpu",
                policy_kwargs=dict(net_arch=[16, 16]))
    model.learn(128)
    attach_view(model, venv.get_attr("view", [0])[0])
    LearnedUser(model).save(tmp_path / "user" / "model.zip")
    spec = "learned:" + str(tmp_path / "user" / "model.zip")
    config = ValidityConfig(users=("human", spec), lags=(0.0, 0.225), camera_hz=(60.0,), episodes=1,
                            pointing=PointingConfig(trials_per_episode=3, max_trial_time=1.0))
    out = tmp_path / "study"
    report = run_study(config, out)
    trials = read_trials(out / "trials.csv")
    assert {t["user"] for t in trials} == {"human", spec}
    assert len(trials) == 2 * 2 * 3
    assert {(c["user"], c["lag"]) for c in report["conditions"]} == {(u, lag) for u in ("human", spec)
                                                                     for lag in (0.0, 0.225)}
    assert {r["user"] for r in report["validity"]} == {"human", "learned:user"}  # the run folder names it
    for name in ("validity.md", "validity.csv", "conditions.csv", "mt_vs_ide.png", "endpoints.png",
                 "speed_profiles.png"):
        assert (out / name).stat().st_size > 100
    run_study(config, out)  # every condition is there already: nothing is run again
    with open(out / "trials.csv") as f:
        assert len(list(csv.DictReader(f))) == len(trials)
    with pytest.raises(ValueError, match="learned:PATH"):
        ValidityConfig(users=("nobody",))


def test_the_human_motor_model_is_human_and_bad_delays_are_refused(tmp_path) -> None:
    """The study called `agents.human.HumanUser` "scripted", the name of `agents.ScriptedUser`
    elsewhere: the old spelling is an error saying so, not an alias."""
    assert ValidityConfig().users == ("human",)
    with pytest.raises(ValueError, match="'scripted' is now 'human'"):
        ValidityConfig(users=("scripted",))
    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "never"
    done = subprocess.run([sys.executable, str(root / "scripts" / "validate_users.py"), "--out", str(out),
                           "--processing-delay", "0,nan"], cwd=root, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "expected a finite number >= 0, got 'nan'" in done.stderr, done.stderr
    assert not out.exists()


def test_hands_and_delays_on_two_workers_give_the_one_worker_tables(tmp_path) -> None:
    """The study flags DESIGN promises every study script: --hands, --processing-delay,
    --engine local --workers N; the tables are byte-identical on one worker and two."""
    root = Path(__file__).resolve().parents[1]
    outs = []
    for workers in ("1", "2"):
        out = tmp_path / f"w{workers}"
        done = subprocess.run([sys.executable, str(root / "scripts" / "validate_users.py"), "--out", str(out),
                               "--episodes", "1", "--processing-delay", "0,0.225", "--camera-hz", "60",
                               "--hands", "nominal,population", "--engine", "local", "--workers", workers],
                              cwd=root, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr[-2000:]
        outs.append(out)
    for name in ("trials.csv", "jobs.csv", "conditions.csv", "validity.csv"):
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes(), name
    trials = read_trials(outs[0] / "trials.csv")
    assert {(t["hands"], t["lag"]) for t in trials} == {(h, lag) for h in ("nominal", "population")
                                                          for lag in (0.0, 0.225)}
    assert len(trials) == 4 * PointingConfig().trials_per_episode
    with open(outs[0] / "validity.csv") as f:
        assert {r["hands"] for r in csv.DictReader(f)} == {"nominal", "population"}
    with pytest.raises(ValueError, match="unknown hands"):
        ValidityConfig(hands=("giant",))
