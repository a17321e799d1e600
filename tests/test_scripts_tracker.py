"""Smoke tests of the tracker's measurement scripts, scripts/tracker_accuracy.py and
scripts/degradation.py: the real scripts as subprocesses with tiny budgets, the files they
write, and an interrupted run keeping what finished."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_scripts_reproduce_simulate import ROOT, read_csv, run_script


@pytest.mark.parametrize("name", ["tracker_accuracy.py", "degradation.py"])
def test_help(name: str) -> None:
    out = run_script(name, "--help").stdout
    assert "--out" in out and "--seed" in out and "--rigs" in out


def test_tracker_accuracy_tiny(tmp_path: Path) -> None:
    out = tmp_path / "acc"
    run_script("tracker_accuracy.py", "--out", str(out), "--rigs", "mouse,full-mono", "--motions", "2",
               "--frames", "30")
    rows = read_csv(out / "accuracy.csv")
    assert [(r["rig"], r["motion"]) for r in rows] == [("mouse", "0"), ("mouse", "1"), ("full-mono", "0"),
                                                       ("full-mono", "1")]
    for r in rows:
        assert r["frames"] == "30"
        for key in ("joint_rms_deg", "tip_mean_mm", "index_tip_height_rms_mm", "palm_rms_mm", "lost_fraction"):
            assert math.isfinite(float(r[key])), (key, r)
    # 30 frames from the true start: the tracker has barely moved off the truth.
    for r in rows:
        assert float(r["tip_mean_mm"]) < 3.0 and float(r["lost_fraction"]) == 0.0, r
    report = json.loads((out / "accuracy.json").read_text())
    assert len(report["rows"]) == 4
    for name in ("mouse", "full-mono"):
        summary = report["summary"][name]
        mine = [r for r in rows if r["rig"] == name]
        free = [r for r in mine if r["occlusion_free"] == "True"]
        assert summary["motions"] == 2 and summary["occlusion_free"] == len(free)
        assert summary["meet_bars"] == sum(r["meets_bars"] == "True" for r in mine)  # overlapping ones too
        assert summary["meet_bars_occlusion_free"] == sum(r["meets_bars"] == "True" for r in free)
        tips = [float(r["tip_mean_mm"]) for r in mine]
        assert summary["tip_mean_mm"]["worst"] == pytest.approx(max(tips))


def test_tracker_accuracy_interrupted_keeps_finished_motions(tmp_path: Path) -> None:
    out = tmp_path / "acc"
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "scripts" / "tracker_accuracy.py"), "--out", str(out), "--rigs", "mouse",
         "--motions", "50", "--frames", "20"],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    csv_path = out / "accuracy.csv"
    deadline = time.monotonic() + 300  # rows come slowly on a loaded machine; waits only as long as needed
    while time.monotonic() < deadline and (not csv_path.exists() or len(csv_path.read_text().splitlines()) < 3):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr[-2000:]
    rows = read_csv(csv_path)
    assert 2 <= len(rows) < 50
    report = json.loads((out / "accuracy.json").read_text())
    assert len(report["rows"]) >= len(rows) - 1  # the JSON follows the CSV row by row


@pytest.mark.parametrize("flag, value, expected", [("--sigmas", "0,nan", ">= 0"), ("--camera-hz", "10,inf", "> 0"),
                                                   ("--speeds", "0", "> 0")])
def test_degradation_refuses_bad_numbers_before_any_output(tmp_path: Path, flag: str, value: str,
                                                           expected: str) -> None:
    """--sigmas nan and --camera-hz inf ran (the later min(...) checks do not see NaN)."""
    out = tmp_path / "never"
    result = run_script("degradation.py", "--out", str(out), flag, value, check=False)
    assert result.returncode == 2 and f"{flag}: expected a finite number {expected}" in result.stderr, result.stderr
    assert not out.exists()


def test_degradation_tiny(tmp_path: Path) -> None:
    out = tmp_path / "deg"
    run_script("degradation.py", "--out", str(out), "--rigs", "mouse", "--frames", "20", "--sigmas", "0,40",
               "--steps", "1,4", "--sweeps", "noise,motion", "--recovery", "0", "--acquisition", "0")
    rows = read_csv(out / "degradation.csv")
    assert [(r["sweep"], float(r["noise_sigma"]), int(r["motion_step"])) for r in rows] == [
        ("noise", 0.0, 1), ("noise", 40.0, 1), ("motion", 2.0, 1), ("motion", 2.0, 4)]
    clean, noisy = rows[0], rows[1]
    # sigma = 40 buries the edges: the tracker reports it lost; clean images track.
    assert float(clean["lost_fraction"]) == 0.0 and float(noisy["lost_fraction"]) > 0.5
    slow, fast = rows[2], rows[3]
    assert float(fast["true_max_joint_step_deg"]) > 3 * float(slow["true_max_joint_step_deg"])
    assert (out / "noise.png").stat().st_size > 1000 and (out / "motion.png").stat().st_size > 1000
    assert len(json.loads((out / "degradation.json").read_text())["rows"]) == 4
    assert not any((out / name).exists() for name in ("speed.csv", "recovery.csv", "acquisition.csv"))
    # The speed sweep alone (it skipped the recovery and acquisition asked for): 0.45 m/s at 10 Hz
    # is a 45 mm step, tracked over a few frames; 100 m/s is not generated.
    out = tmp_path / "speed"
    run_script("degradation.py", "--out", str(out), "--rigs", "mouse", "--sweeps", "speed", "--camera-hz", "10",
               "--speeds", "0.45,100", "--recovery", "1", "--acquisition", "3")
    speed = read_csv(out / "speed.csv")
    assert [(float(r["palm_speed_m_s"]), int(r["frames"]) > 0) for r in speed] == [(0.45, True), (100.0, False)]
    assert not (out / "degradation.csv").exists()
    # The recovery times: one run per kind; the distribution in the JSON.
    recovery = read_csv(out / "recovery.csv")
    assert [r["kind"] for r in recovery] == ["out_of_view", "blank", "white", "noise"]
    summary = json.loads((out / "recovery.json").read_text())["summary"]
    assert set(summary) == {f"mouse {r['kind']}" for r in recovery}
    for r in recovery:
        assert int(r["frames_away"]) >= 20 and summary[f"mouse {r['kind']}"]["runs"] == 1
        assert summary[f"mouse {r['kind']}"]["distribution"] == {r["recovery_frames"]: 1}
    assert (out / "recovery.png").stat().st_size > 1000
    # The acquisition: 3 static poses from no state and from the truth; the mouse finds them.
    acquisition = read_csv(out / "acquisition.csv")
    assert [(r["start"], r["pose"]) for r in acquisition] == [(s, str(k)) for s in ("none", "truth") for k in range(3)]
    summary = json.loads((out / "acquisition.json").read_text())["summary"]
    assert summary["mouse from none"]["good"] >= 2 and summary["mouse from truth"]["good"] == 3, summary
