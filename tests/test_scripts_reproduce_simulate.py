"""Smoke tests of scripts/reproduce_paper.py and scripts/simulate.py: the real scripts, run as
subprocesses with tiny budgets, and the files and keys they write."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run_script(name: str, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"), SDL_VIDEODRIVER="dummy")
    result = subprocess.run([sys.executable, str(ROOT / "scripts" / name), *args], cwd=ROOT, env=env,
                            capture_output=True, text=True, timeout=240)
    if check:
        assert result.returncode == 0, result.stderr[-3000:]
    return result


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("name", ["reproduce_paper.py", "simulate.py"])
def test_help(name: str) -> None:
    out = run_script(name, "--help").stdout
    assert "--out" in out and "--seed" in out


def test_reproduce_paper_tiny(tmp_path: Path) -> None:
    out = tmp_path / "paper"
    run_script("reproduce_paper.py", "--frames", "40", "--out", str(out), "--seed", "1")
    rows = read_csv(out / "frames.csv")
    assert len(rows) == 40
    names = ("palm_x", "palm_z", "palm_ry", "index_mcp", "index_pip", "index_dip", "little_abd", "thumb_abd")
    for key in ("frame", "time", "residual_rms", "lost", "true_tip_height", "est_tip_height",
                "true_select", "est_select", "true_little", "est_little",
                *(f"{k}_{p}" for k in ("true", "est") for p in ("base_x", "base_z", "height")),
                *(f"{k}_{n}" for k in ("true", "est") for n in names)):
        assert key in rows[0], key
    assert float(rows[1]["time"]) == pytest.approx(0.1)
    # The index lifts over the first frames (phase 1), in the truth and the estimate.
    assert float(rows[-1]["true_height"]) > float(rows[0]["true_height"]) + 0.05
    assert abs(float(rows[-1]["est_height"]) - float(rows[-1]["true_height"])) < 0.03
    for fig in ("fig6_pole_positions.png", "fig7_palm_rotation_index_joints.png", "fig8_thumb_little.png",
                "fig9_translation.png", "fig10_pole_states.png"):
        assert (out / fig).stat().st_size > 5000, fig
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 40
    for key in ("tracking_rms", "coupling_thumb", "noise_amplification", "decoupling", "lost_frames",
                "total_seconds"):
        assert key in summary
    rms = summary["tracking_rms"]
    assert set(rms["states"]) == set(names)
    assert rms["index_tip_height_mm"] < 5.0
    assert set(rms["pole_mm"]) == {"base_x", "base_z", "height"}
    assert summary["coupling_thumb"] is None  # 40 frames do not reach the thumb's phase
    assert summary["noise_amplification"]["error_ratio"]["height_per_tip_height"] == pytest.approx(5.0, rel=1e-6)


def test_reproduce_paper_full_sequence(tmp_path: Path) -> None:
    # The paper's whole 500 frames (a few seconds here): the phases' measures are all there.
    out = tmp_path / "paper"
    run_script("reproduce_paper.py", "--out", str(out), "--no-figures")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 500
    assert summary["lost_frames"] <= 10
    assert summary["tracking_rms"]["index_tip_height_mm"] < 3.0
    assert max(summary["tracking_rms"]["pole_mm"].values()) < 10.0
    coupling = summary["coupling_thumb"]
    assert coupling["height_change_true_mm"] < 1e-3  # the true height is held while the thumb clicks
    assert coupling["height_change_est_mm"] < 20.0
    # The button event around frame 175, seen by the tracker too.
    assert 175 in summary["buttons"]["true_select_frames"]
    assert summary["buttons"]["select_agreement"] > 0.95
    still = summary["noise_amplification"]["still_finger"]
    assert still["cursor_per_tip_height"] == pytest.approx(5.0, rel=1e-6)  # the height gain
    assert 0.0 < still["cursor_height_jitter_mm"] < 10.0
    assert len(summary["decoupling"]["est"]) == 3


def test_simulate_tiny_scripted_tracker(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    run_script("simulate.py", "--trials", "4", "--out", str(out), "--seed", "2", "--user", "scripted",
               "--control-hz", "10", "--distances", "0.08,0.16", "--radii", "0.02,0.04")
    rows = read_csv(out / "trials.csv")
    assert len(rows) == 4
    for key in ("distance", "radius", "start_x", "target_z", "selection_y", "movement_time", "hit", "timeout",
                "submovements", "lost_steps", "endpoint_error"):
        assert key in rows[0]
    assert {float(r["distance"]) for r in rows} <= {0.08, 0.16}
    assert {float(r["radius"]) for r in rows} <= {0.02, 0.04}
    assert sum(int(r["hit"]) for r in rows) >= 3
    summary = json.loads((out / "summary.json").read_text())
    for key in ("throughput", "error_rate", "movement_time_mean", "fit_effective", "fit_nominal", "conditions",
                "n_trials", "hit_rate", "sensor", "user"):
        assert key in summary
    assert summary["n_trials"] == 4 and summary["sensor"] == "tracker" and summary["user"] == "scripted"
    assert set(summary["fit_effective"]) == {"a", "b", "r2", "n"}
    assert (out / "mt_vs_ide.png").stat().st_size > 5000


def test_simulate_ideal_fitts_study(tmp_path: Path) -> None:
    # A small full study: every condition several times; movement time grows with ID.
    out = tmp_path / "sim"
    run_script("simulate.py", "--trials", "54", "--sensor", "ideal", "--out", str(out))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_trials"] == 54
    assert summary["hit_rate"] >= 0.9
    assert summary["fit_nominal"]["b"] > 0  # harder targets take longer
    assert summary["throughput"] > 0
    assert all(c["n_trials"] == 6 for c in summary["conditions"])


def test_simulate_learned_user_needs_a_model(tmp_path: Path) -> None:
    result = run_script("simulate.py", "--user", "learned", "--out", str(tmp_path), check=False)
    assert result.returncode != 0 and "--model" in result.stderr
    result = run_script("simulate.py", "--user", "learned", "--model", str(tmp_path / "missing.zip"),
                        "--out", str(tmp_path), "--trials", "1", check=False)
    assert result.returncode == 2 and "missing.zip" in result.stderr


def test_simulate_says_why_throughput_is_missing_and_checks_its_arguments(tmp_path: Path) -> None:
    from tasks.metrics import THROUGHPUT_NEEDS

    # 9 trials of 9 conditions: one each, no SD, no throughput; the output says why.
    result = run_script("simulate.py", "--trials", "9", "--sensor", "ideal", "--out", str(tmp_path / "sim"))
    assert f"TP n/a ({THROUGHPUT_NEEDS})" in result.stdout
    assert THROUGHPUT_NEEDS in " ".join(run_script("simulate.py", "--help").stdout.split())
    for args, words in ((["--mapping", "gain_3"], "choose from plain, one_euro, gain_0.5, gain_2"),
                        (["--user", "learned", "--model", str(tmp_path / "none.zip")], "train_user.py"),
                        (["--radii", "0.01,inf"], "--radii: expected a finite number > 0, got 'inf'")):
        out = tmp_path / "never"
        result = run_script("simulate.py", "--out", str(out), *args, check=False)
        assert result.returncode == 2 and words in result.stderr.splitlines()[-1], result.stderr
        assert not out.exists()
    result = run_script("reproduce_paper.py", "--out", str(tmp_path / "never"), "--mapping", "gain_3", check=False)
    assert result.returncode == 2 and "choose from plain" in result.stderr and not (tmp_path / "never").exists()
