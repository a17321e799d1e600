"""First use as a new user meets it: a window under a real X display and without any, argparse
errors instead of tracebacks, output folders only for runs that write something, help text.

The display tests run the scripts in fresh processes with the environment a user has: the
default MUJOCO_GL (egl) and no SDL_VIDEODRIVER. Under X (xvfb-run) SDL opens a real x11
window beside MuJoCo's EGL context; without a display SDL falls back to its offscreen driver.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.passive_env_checker import data_shares_objects

from digiteyes_env import ENV_IDS
from digiteyes_env.cli import comma_separated, env_id, format_ms, mapping_preset, out_dir, output_folder

ROOT = Path(__file__).resolve().parents[1]
PLAY = ROOT / "scripts" / "play.py"
TRAIN = ROOT / "scripts" / "train_user.py"
XVFB_RUN = shutil.which("xvfb-run")
needs_xvfb = pytest.mark.skipif(XVFB_RUN is None, reason="xvfb-run is not installed (apt-get install xvfb)")
one_x_server_at_a_time = pytest.mark.xdist_group("x_display")
"""For the tests that start an X server: one test process runs them all, since two `xvfb-run -a`
starting at once can pick the same display number."""


def _user_env(display: bool) -> dict[str, str]:
    """A user's environment: no SDL or GL overrides; no display unless xvfb-run gives one."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("SDL_", "MUJOCO_GL", "PYOPENGL")) and k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    return env


def _run(args: list[str], *, x_display: bool = False, timeout: float = 180) -> subprocess.CompletedProcess:
    prefix = [XVFB_RUN, "-a", "-s", "-screen 0 1024x768x24"] if x_display else []
    return subprocess.run([*prefix, sys.executable, *args], cwd=ROOT, env=_user_env(x_display),
                          capture_output=True, text=True, timeout=timeout)


def _check_play_session(done: subprocess.CompletedProcess, out: Path, frames: int) -> None:
    assert done.returncode == 0, done.stderr[-3000:]
    assert "X Error" not in done.stderr and "EGL_BAD" not in done.stderr, done.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == frames and summary["select_presses"] >= 1
    assert (out / "final.png").stat().st_size > 1000
    assert len((out / "session.csv").read_text().splitlines()) == frames + 1


@needs_xvfb
@one_x_server_at_a_time
def test_play_under_an_x_display(tmp_path: Path) -> None:
    """The reported crash: BadAccess in X_GLXMakeCurrent as soon as the window and MuJoCo's EGL
    context met. The scripted demo clicks once within 20 steps."""
    out = tmp_path / "play"
    done = _run([str(PLAY), "--scripted", "--frames", "20", "--fps", "100", "--out", str(out)], x_display=True)
    _check_play_session(done, out, 20)


def test_play_headless_without_sdl_videodriver(tmp_path: Path) -> None:
    """The reported crash: EGL_BAD_DISPLAY in env.close() after the window closed, --out never written."""
    out = tmp_path / "play"
    done = _run([str(PLAY), "--scripted", "--frames", "20", "--out", str(out)])
    _check_play_session(done, out, 20)
    # And with no frame limit it refuses to start, since nothing could ever close the window.
    endless = _run([str(PLAY), "--scripted"], timeout=60)
    assert endless.returncode == 2 and "--frames or --seconds" in endless.stderr


HUMAN_MODE = textwrap.dedent("""
    import json, sys
    import gymnasium as gym
    import numpy as np
    import pygame
    import digiteyes_env

    env = gym.make(sys.argv[1], render_mode="human")
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(env.action_space.shape, np.float32))
    shown = pygame.surfarray.array3d(pygame.display.get_surface()).swapaxes(0, 1)
    base = env.unwrapped
    base.render_mode = "rgb_array"  # the same frame, returned instead of shown
    frame = base.render()
    base.render_mode = "human"
    camera = frame[:240, 320:]
    result = {"driver": pygame.display.get_driver(), "same": bool(np.array_equal(shown, frame)),
              "camera_grey_levels": int(np.unique(camera).size)}
    env.close()
    print(json.dumps(result))
""")


@pytest.mark.parametrize("x_display", [pytest.param(True, marks=[needs_xvfb, one_x_server_at_a_time]), False],
                         ids=["x11", "headless"])
def test_render_mode_human_shows_the_env_frame(x_display: bool) -> None:
    """render_mode="human" under X and headless: the window shows exactly the rgb_array frame,
    camera image included (MuJoCo kept rendering beside the window), and close() is clean."""
    done = _run(["-c", HUMAN_MODE, ENV_IDS[0]], x_display=x_display)
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["driver"] == ("x11" if x_display else "offscreen")
    assert result["same"]
    assert result["camera_grey_levels"] > 20  # a rendered hand, not a black or empty panel


# ---------------------------------------------------------------------- argparse errors
def _one_line_error(done: subprocess.CompletedProcess) -> str:
    assert done.returncode == 2, done.stderr[-2000:]
    assert "Traceback" not in done.stderr
    errors = [line for line in done.stderr.splitlines() if ": error: " in line]
    assert len(errors) == 1, done.stderr
    return errors[0]


def test_play_rejects_an_unknown_env_id() -> None:
    line = _one_line_error(_run([str(PLAY), "--env", "DigitEyes/Pointng-v0", "--frames", "1"], timeout=60))
    assert "did you mean DigitEyes/Pointing-v0" in line
    assert all(name in line for name in ENV_IDS)


def test_train_user_rejects_bad_arguments_before_making_anything(tmp_path: Path) -> None:
    out = tmp_path / "new" / "run"
    line = _one_line_error(_run([str(TRAIN), "--env", "Foo-v0", "--out", str(out)], timeout=120))
    assert "Foo-v0" in line and all(name in line for name in ENV_IDS)
    assert not (tmp_path / "new").exists()
    existing = tmp_path / "a_file"
    existing.write_text("not a folder")
    line = _one_line_error(_run([str(TRAIN), "--out", str(existing)], timeout=120))
    assert "existing file" in line and existing.read_text() == "not a folder"
    line = _one_line_error(_run([str(TRAIN), "--total-timesteps", "10"], timeout=120))
    assert "--out" in line and "required" in line
    line = _one_line_error(_run([str(TRAIN), "--out", str(out), "--mapping", "gain_3"], timeout=120))
    assert "gain_3" in line and "gain_2" in line and "one_euro" in line
    line = _one_line_error(_run([str(TRAIN), "--out", str(out), "--resume", str(tmp_path / "nope.zip")], timeout=120))
    assert "nope.zip" in line and "no model .zip" in line
    for flag, value, expected in (("--camera-hz", "0", "> 0"), ("--processing-delay", "-1", ">= 0")):  # tracebacks
        line = _one_line_error(_run([str(TRAIN), "--out", str(out), flag, value], timeout=120))
        assert flag in line and expected in line, line
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize("script, args, option", [
    ("reproduce_paper.py", ["--image-noise", "-1"], "--image-noise"),  # a traceback, after writing frames.csv
    ("reproduce_paper.py", ["--image-noise", "nan"], "--image-noise"),  # ran, on black frames
    ("reproduce_paper.py", ["--seed", "-1"], "--seed"),
    ("simulate.py", ["--camera-hz", "inf"], "--camera-hz"),  # hung
    ("simulate.py", ["--control-hz", "inf"], "--control-hz"),  # ZeroDivisionError
    ("simulate.py", ["--processing-delay", "nan"], "--processing-delay"),
    ("render_hands.py", ["--width", "5", "--height", "5"], "--width"),
    ("render_hands.py", ["--noise", "-1"], "--noise"),
    ("tracker_accuracy.py", ["--seed", "-3"], "--seed"),
    ("evaluate_mappings.py", ["--camera-hz", "10,0"], "--camera-hz"),
    ("validate_users.py", ["--control-hz", "inf"], "--control-hz"),
    ("validate_users.py", ["--camera-hz", "10,inf"], "--camera-hz"),
    ("simulate.py", ["--trials-per-episode", "0"], "--trials-per-episode"),  # ran, as if not given
    ("play.py", ["--frames", "3", "--fps", "-1"], "--fps"),
    ("play.py", ["--seconds", "-1"], "--seconds"),  # ran, and wrote a session of 0 steps
])
def test_bad_numbers_are_argparse_errors_before_any_output(tmp_path: Path, script: str, args: list[str],
                                                            option: str) -> None:
    out = tmp_path / "run"
    line = _one_line_error(_run([str(ROOT / "scripts" / script), "--out", str(out), *args], timeout=120))
    assert option in line
    assert not out.exists()


@pytest.mark.parametrize("script, args, table", [
    ("reproduce_paper.py", ["--no-figures"], "frames.csv"),
    ("simulate.py", ["--sensor", "ideal", "--trials", "2000"], "trials.csv"),
])
def test_ctrl_c_ends_a_script_in_one_line_and_keeps_its_rows(tmp_path: Path, script: str, args: list[str],
                                                             table: str) -> None:
    """Ctrl-C printed a KeyboardInterrupt traceback from these two (the others said one line)."""
    import signal
    import time

    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, str(ROOT / "scripts" / script), "--out", str(out), *args], cwd=ROOT,
                            env=_user_env(False), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (not (out / table).exists() or
                                           len((out / table).read_text().splitlines()) < 3):
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr[-2000:]
    assert "Traceback" not in stderr and "interrupted" in stderr
    assert len((out / table).read_text().splitlines()) >= 3  # header and the rows written before


def test_ctrl_c_inside_a_ctypes_call_ends_a_script_the_same() -> None:
    """Ctrl-C landing while a ctypes call converts its arguments (the GL context's, every frame)
    comes as ctypes.ArgumentError("argument 2: KeyboardInterrupt: "): a CI run of
    reproduce_paper.py printed its traceback and exited 1. It ends the script with 130 as a
    KeyboardInterrupt does; any other ArgumentError still raises."""
    import ctypes

    from digiteyes_env.cli import exit_on_interrupt

    for error in (KeyboardInterrupt(), ctypes.ArgumentError("argument 2: KeyboardInterrupt: ")):
        with pytest.raises(SystemExit) as ended, exit_on_interrupt():
            raise error
        assert ended.value.code == 130
    with pytest.raises(ctypes.ArgumentError, match="wrong type"), exit_on_interrupt():
        raise ctypes.ArgumentError("argument 1: TypeError: wrong type")


def test_train_user_help_keeps_the_example_lines() -> None:
    done = _run([str(TRAIN), "--help"], timeout=120)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    # The fine-tuning example is three lines joined by backslashes; each starts its own line.
    assert any(line.strip().startswith("--n-envs 2 --vec-env subproc") for line in lines)
    assert any(line.strip().startswith("--eval-episodes 5") for line in lines)
    assert not any("runs/" in line for line in lines)  # the examples write under out/, as the README


# ---------------------------------------------------------------------- the shared helpers
def test_env_id_mapping_and_out_dir_types(tmp_path: Path) -> None:
    assert env_id("DigitEyes/Free-v0") == "DigitEyes/Free-v0"
    with pytest.raises(argparse.ArgumentTypeError, match="did you mean DigitEyes/Free-v0"):
        env_id("DigitEyes/Fre-v0")
    mappings = comma_separated(mapping_preset)
    assert mappings("plain, one_euro") == ["plain", "one_euro"]
    with pytest.raises(argparse.ArgumentTypeError, match=r"unknown mapping 'gain_3'.*gain_0\.5"):
        mappings("plain,gain_3")
    with pytest.raises(argparse.ArgumentTypeError, match="comma-separated"):
        mappings(",")
    assert out_dir(str(tmp_path / "x")) == tmp_path / "x" and not (tmp_path / "x").exists()
    assert out_dir(str(tmp_path)) == tmp_path  # an existing folder is fine
    (tmp_path / "f").write_text("")
    with pytest.raises(argparse.ArgumentTypeError, match="existing file"):
        out_dir(str(tmp_path / "f" / "below"))


def test_output_folder_removes_only_what_a_failed_run_left_empty(tmp_path: Path) -> None:
    target = tmp_path / "a" / "b"
    with pytest.raises(RuntimeError), output_folder(target) as out:
        (out / "empty_subfolder").mkdir()
        raise RuntimeError("the run failed before writing")
    assert not (tmp_path / "a").exists()
    with pytest.raises(KeyboardInterrupt), output_folder(target) as out:
        (out / "partial.csv").write_text("row\n")
        raise KeyboardInterrupt  # what was written survives an interrupted run
    assert (target / "partial.csv").read_text() == "row\n"
    existing = tmp_path / "existing"
    existing.mkdir()
    with pytest.raises(RuntimeError), output_folder(existing):
        raise RuntimeError
    assert existing.is_dir()  # not created by the run: left alone
    with output_folder(tmp_path / "ok") as out:
        pass
    assert out.is_dir()


# ---------------------------------------------------------------------- packaging
def test_the_package_builds_without_warnings_and_ships_its_scenes(tmp_path: Path) -> None:
    """A wheel of the project (built from a copy, so the work tree gets no build/ folder) holds
    every module and the MJCF scenes, and setuptools warns about nothing in the configuration
    (it warned that digiteyes_env.assets was absent from `packages`)."""
    pytest.importorskip("setuptools", minversion="68")  # pyproject's build requirement
    source = tmp_path / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "build")
    for name in ("tracker", "digiteyes_env", "tasks", "agents"):
        shutil.copytree(ROOT / name, source / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    done = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-w",
                           str(tmp_path / "wheel"), str(source)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    log = done.stdout + done.stderr
    assert "absent from" not in log and "Warning" not in log, log[-3000:]
    (wheel,) = (tmp_path / "wheel").glob("*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {str(p.relative_to(ROOT)) for name in ("tracker", "digiteyes_env", "tasks", "agents")
                for p in (ROOT / name).rglob("*") if p.suffix in (".py", ".xml")}
    assert expected <= names and {"digiteyes_env/assets/mouse.xml"} <= names


def test_format_ms_never_prints_negative_zero() -> None:
    assert f"{1000 * -0.0003:.0f}" == "-0"  # what the progress bar printed
    assert format_ms(-0.0003) == "0 ms" and format_ms(-0.0) == "0 ms"
    assert format_ms(0.1234) == "123 ms" and format_ms(-0.02) == "-20 ms"
    assert format_ms(float("nan")) == "n/a"


@pytest.mark.parametrize("sensor", ["ideal", "tracker"])
def test_infos_share_no_object_between_steps(sensor: str) -> None:
    """A reading held over steps (camera slower than control, processing delay) gave every
    step's info the same links_found lists: gymnasium's checker warned in the test summary."""
    env = gym.make("DigitEyes/Free-v0", sensor=sensor, control_hz=20.0, camera_hz=10.0, processing_delay=0.1,
                   disable_env_checker=True)
    _, previous = env.reset(seed=0)
    for _ in range(4):
        info = env.step(np.zeros(env.action_space.shape, np.float32))[4]
        assert not data_shares_objects(previous, info)
        previous = info
    env.close()
