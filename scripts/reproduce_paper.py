"""Reproduce the 3D-mouse experiment of the paper (section 5, Figures 6–10) in the full loop.

    python scripts/reproduce_paper.py --out out/paper
    python scripts/reproduce_paper.py --out /tmp/paper --frames 40

The paper's user (`agents.paper.PaperUser`) drives DigitEyes/Free-v0 along the four-phase,
500-frame motion (`agents.paper.paper_motion`: the index raised and lowered twice; held up
while the thumb clicks; height held while the pole base moves; everything at once). Every
frame goes render -> DigitEyes tracker -> the paper's plain scaling mapping -> pole cursor.

Written under --out:

- frames.csv: per frame (written as it goes: an interrupted run keeps what it did) the time,
  the true and estimated hand states by name, the true and estimated index fingertip height,
  pole base x, z and height, buttons, the tracker's residual, features found and lost flag;
- fig6_pole_positions.png: the pole cursor in the 3D display at frames 0, 30, 75, 260, 300,
  370, truth above, estimate below (paper Fig. 6);
- fig7_palm_rotation_index_joints.png (Fig. 7), fig8_thumb_little.png (Fig. 8, with the
  button thresholds and the button events), fig9_translation.png (Fig. 9, palm x, z and the
  y = 0 table constraint), fig10_pole_states.png (Fig. 10): estimate beside truth;
- summary.json: tracking error (RMS per state, index fingertip height), pole error per
  phase, the coupling the paper saw (pole height change while the thumb clicks, frames
  150–200, estimated against true), noise amplification (the still-finger segment 200–350,
  and the ratio of cursor errors to hand-state errors), the decoupling matrices, runtime.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import digiteyes_env  # noqa: F401  (registers the envs)
from agents.paper import FIGURE6_FRAMES, PAPER_FRAMES, PHASES, THUMB_EVENT, PaperUser, paper_motion
from agents.rollout import rollout
from digiteyes_env.cli import exit_on_interrupt, mapping_preset, non_negative, out_dir, output_folder, rng_seed
from tasks.metrics import decoupling_matrix, noise_amplification, segment_deltas
from tasks.records import json_ready

POLE = ("base_x", "base_z", "height")
"""Pole states, as the paper's Fig. 10 names them (cursor x, z and y)."""
STILL_FINGER = PHASES["pole"]
"""Frames where the index finger (hence the true pole height) is still: the noise segment."""
THUMB_WINDOW = PHASES["thumb"]
"""Frames of the thumb actuation, where the paper saw the pole height drop."""


PAPER_HZ = 10.0
"""The paper's camera and control rate: a frame every 100 ms."""

def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=out_dir, required=True, help="output folder (created)")
    parser.add_argument("--frames", type=int, default=PAPER_FRAMES,
                        help=f"frames to run from the start of the motion (default {PAPER_FRAMES}, the paper's)")
    parser.add_argument("--seed", type=rng_seed, default=0, help="seed of the env (image noise)")
    parser.add_argument("--sensor", choices=("tracker", "ideal"), default="tracker",
                        help="tracker: render and track (the paper); ideal: the true state")
    parser.add_argument("--image-noise", type=non_negative, default=2.0, help="camera sensor noise (grey levels)")
    parser.add_argument("--mapping", type=mapping_preset, default="plain",
                        help="interface mapping preset (default: the paper's plain scaling)")
    parser.add_argument("--no-figures", action="store_true", help="skip the figures (frames.csv and summary.json only)")
    args = parser.parse_args(argv)
    if args.frames < 2:
        parser.error("--frames must be >= 2")
    return args


def csv_fields(state_names: tuple[str, ...]) -> list[str]:
    fields = ["frame", "time"]
    fields += [f"{kind}_{n}" for n in state_names for kind in ("true", "est")]
    fields += ["true_tip_height", "est_tip_height"]
    fields += [f"{kind}_{p}" for kind in ("true", "est") for p in POLE]
    fields += ["true_select", "true_little", "est_select", "est_little"]
    fields += ["residual_rms", "links_found", "tips_found", "lost", "confidence", "reacquired"]
    return fields


def frame_row(frame: int, info: dict, state_names: tuple[str, ...], mapping) -> dict:
    row: dict = {"frame": frame, "time": round(float(info["t"]), 6)}
    for i, n in enumerate(state_names):
        row[f"true_{n}"] = float(info["hand_true"][i])
        row[f"est_{n}"] = float(info["hand_est"][i])
    row["true_tip_height"] = mapping.index_tip_height(info["hand_true"])
    row["est_tip_height"] = mapping.index_tip_height(info["hand_est"])
    for kind, cursor in (("true", info["cursor_true"]), ("est", info["cursor"])):
        row[f"{kind}_base_x"], row[f"{kind}_height"], row[f"{kind}_base_z"] = (float(v) for v in cursor)
    row["true_select"], row["true_little"] = (int(b) for b in info["buttons_true"])
    row["est_select"], row["est_little"] = (int(b) for b in info["buttons"])
    diag = info["tracker"]
    row["residual_rms"] = float(diag["residual_rms"])  # 0.0 where the tracker found no feature
    row["links_found"] = int(np.sum(diag.get("links_found", [])))
    row["tips_found"] = int(np.sum(diag.get("tips_found", [])))
    row["lost"] = int(bool(info["lost"]))
    row["confidence"] = float(diag.get("confidence", 1.0))
    row["reacquired"] = int(bool(info.get("frame_fresh", True) and diag.get("reacquired", False)))
    return row


def run_loop(args: argparse.Namespace, out: Path) -> tuple[dict[str, np.ndarray], float, dict]:
    """Drive the env along the paper's motion; write frames.csv as it goes; return its
    columns, the loop's seconds and the buttons' thresholds."""
    # The paper's loop: one frame every 100 ms, the camera and the control steps together.
    env = gym.make("DigitEyes/Free-v0", sensor=args.sensor, mapping=args.mapping, image_noise=args.image_noise,
                   control_hz=PAPER_HZ, camera_hz=PAPER_HZ, max_episode_steps=args.frames + 1,
                   disable_env_checker=True)
    model = env.unwrapped.model
    mapping = env.unwrapped.true_mapping.base
    user = PaperUser(env, paper_motion(model, n_frames=args.frames, dt=env.unwrapped.dt))
    fields = csv_fields(model.state_names)
    rows = []
    started = time.perf_counter()
    with open(out / "frames.csv", "w", newline="") as f, tqdm(total=args.frames, desc="paper motion",
                                                               unit="frame") as bar:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()

        def keep(_episode: int, frame: int, info: dict) -> None:
            row = frame_row(frame, info, model.state_names, mapping)
            writer.writerow(row)
            f.flush()
            rows.append(row)
            bar.update(1)

        rollout(env, user, seeds=[args.seed], max_steps=args.frames - 1, on_step=keep)
    elapsed = time.perf_counter() - started
    env.close()
    columns = {k: np.array([r[k] for r in rows], dtype=float) for k in fields}
    thresholds = {name: {"press": b.press, "release": b.release}
                  for name, b in (("select", mapping.config.thumb), ("little", mapping.config.little))}
    return columns, elapsed, thresholds


# ---------------------------------------------------------------------------- summary
def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if a.size else float("nan")


def _window(n: int, frames: tuple[int, int]) -> slice | None:
    lo, hi = frames
    return slice(lo, min(hi, n)) if n - lo >= 3 else None


def summarise(c: dict[str, np.ndarray], state_names: tuple[str, ...], elapsed: float, args) -> dict:
    n = len(c["frame"])
    mm = 1000.0
    summary: dict = {
        "frames": n, "sensor": args.sensor, "mapping": args.mapping, "seed": args.seed,
        "image_noise": args.image_noise, "loop_seconds": elapsed, "frames_per_second": n / max(elapsed, 1e-9),
        "lost_frames": int(c["lost"].sum()), "reacquisitions": int(c["reacquired"].sum()),
        "residual_rms_median_px": float(np.nanmedian(c["residual_rms"]))
        if np.isfinite(c["residual_rms"]).any() else float("nan"),
    }
    err = {s: c[f"est_{s}"] - c[f"true_{s}"] for s in state_names}
    summary["tracking_rms"] = {
        "states": {s: _rms(e) for s, e in err.items()},
        "units": {s: ("m" if s in ("palm_x", "palm_z") else "rad") for s in state_names},
        "index_tip_height_mm": mm * _rms(c["est_tip_height"] - c["true_tip_height"]),
        "pole_mm": {p: mm * _rms(c[f"est_{p}"] - c[f"true_{p}"]) for p in POLE},
        "pole_by_phase_mm": {
            phase: {p: mm * _rms(c[f"est_{p}"][w] - c[f"true_{p}"][w]) for p in POLE}
            for phase, frames in PHASES.items() if (w := _window(n, frames)) is not None
        },
    }
    summary["buttons"] = {
        "true_select_frames": [int(i) for i in np.nonzero(c["true_select"])[0]],
        "est_select_frames": [int(i) for i in np.nonzero(c["est_select"])[0]],
        "select_agreement": float(np.mean(c["true_select"] == c["est_select"])),
        "little_agreement": float(np.mean(c["true_little"] == c["est_little"])),
    }

    # The coupling the paper saw: "The largest coupling error occurs around frame 150 when the
    # pole height drops as the thumb is actuated." Reference: the frame the thumb starts.
    summary["coupling_thumb"] = None  # None: the run is too short to reach the phase
    w = _window(n, THUMB_WINDOW)
    if w is not None:
        dt = float(np.median(np.diff(c["time"]))) if n > 1 else 0.1
        ref = min(round(THUMB_EVENT[0] / dt), n - 1)
        win = slice(ref, w.stop)
        coupling = {"frames": [ref, w.stop]}
        if win.stop - win.start >= 3:
            thumb_est, thumb_true = c["est_thumb_abd"][win], c["true_thumb_abd"][win]
            for kind in ("true", "est"):
                h = c[f"{kind}_height"][win]
                coupling[f"height_change_{kind}_mm"] = mm * float(np.max(np.abs(h - h[0])))
                coupling[f"height_drop_{kind}_mm"] = mm * float(h[0] - np.min(h))
                coupling[f"base_change_{kind}_mm"] = mm * float(np.max(np.hypot(
                    c[f"{kind}_base_x"][win] - c[f"{kind}_base_x"][win][0],
                    c[f"{kind}_base_z"][win] - c[f"{kind}_base_z"][win][0])))
                thumb = thumb_true if kind == "true" else thumb_est
                coupling[f"height_per_thumb_{kind}_mm_per_rad"] = (
                    mm * float(np.polyfit(thumb, h, 1)[0]) if np.ptp(thumb) > 1e-6 else 0.0)
            coupling["thumb_range_true_rad"] = float(np.ptp(thumb_true))
        summary["coupling_thumb"] = coupling

    # Noise amplification. (a) The still-finger segment: the true index (so the true height)
    # does not move, whatever the estimate's jitter is there is noise, before and after the
    # mapping's scaling. (b) Over the whole run: cursor errors against hand-state errors.
    noise: dict = {"still_finger": None}
    w = _window(n, STILL_FINGER)
    if w is not None:
        tip_err = c["est_tip_height"][w] - c["true_tip_height"][w]
        height_err = c["est_height"][w] - c["true_height"][w]
        noise["still_finger"] = {
            "frames": [w.start, w.stop],
            "tip_height_jitter_mm": mm * float(np.std(tip_err, ddof=1)),
            "cursor_height_jitter_mm": mm * float(np.std(height_err, ddof=1)),
            "cursor_per_tip_height": float(noise_amplification(tip_err, height_err)),
            "index_joint_jitter_mrad": {s: mm * float(np.std(err[s][w], ddof=1))
                                        for s in ("index_mcp", "index_pip", "index_dip")},
            "cursor_height_per_index_mcp_mm_per_mrad": float(
                noise_amplification(err["index_mcp"][w], height_err)),
        }
    pairs = {"base_x_per_palm_x": ("base_x", err["palm_x"]), "base_z_per_palm_z": ("base_z", err["palm_z"]),
             "height_per_tip_height": ("height", c["est_tip_height"] - c["true_tip_height"])}
    noise["error_ratio"] = {k: float(noise_amplification(hand_err, c[f"est_{p}"] - c[f"true_{p}"]))
                            for k, (p, hand_err) in pairs.items()}
    summary["noise_amplification"] = noise

    # Decoupling: cursor (x, height, z) changes per true hand (palm x, tip height, palm z)
    # change over 10-frame segments; the true mapping is diagonal (the gains).
    summary["decoupling"] = None
    starts = np.arange(0, n - 10, 10)
    if starts.size >= 4:
        segments = [(int(s), int(s) + 10) for s in starts]
        hand = np.column_stack([c["true_palm_x"], c["true_tip_height"], c["true_palm_z"]])
        d_in = segment_deltas(hand, segments)
        out = {}
        for kind in ("true", "est"):
            cursor = np.column_stack([c[f"{kind}_base_x"], c[f"{kind}_height"], c[f"{kind}_base_z"]])
            try:
                out[kind] = decoupling_matrix(d_in, segment_deltas(cursor, segments))
            except ValueError:  # a short run that does not move every DOF
                out[kind] = None
        summary["decoupling"] = {"rows": ["cursor_x", "cursor_height", "cursor_z"],
                                 "columns": ["palm_x", "tip_height", "palm_z"], **out}
    return json_ready(summary)


# ---------------------------------------------------------------------------- figures
def _phase_lines(ax, n: int) -> None:
    for lo, _ in list(PHASES.values())[1:]:
        if lo < n:
            ax.axvline(lo, color="0.75", lw=0.8, zorder=0)


def _plot_states(path: Path, c: dict, names: list[tuple[str, str, str]], title: str, n: int, extra=None) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(names), 1, figsize=(8, 1.9 * len(names) + 0.6), sharex=True, squeeze=False)
    frames = c["frame"]
    for ax, (key, label, unit) in zip(axes[:, 0], names, strict=True):
        scale = 100.0 if unit == "cm" else 1.0
        if f"true_{key}" in c:
            ax.plot(frames, scale * c[f"true_{key}"], color="k", ls="--", lw=1.0, label="true")
            ax.plot(frames, scale * c[f"est_{key}"], color="tab:blue", lw=1.2, label="estimated")
        else:  # the constrained palm height: zero by the table
            ax.plot(frames, np.zeros_like(frames), color="tab:blue", lw=1.2, label="estimated (constrained)")
        ax.set_ylabel(f"{label} ({unit})")
        _phase_lines(ax, n)
        if extra is not None:
            extra(ax, key)
    axes[0, 0].legend(loc="upper right", fontsize=8, ncol=2)
    axes[-1, 0].set_xlabel("frame (100 ms)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_figures(out: Path, c: dict[str, np.ndarray], button_config: dict) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from digiteyes_env.display import MouseDisplay

    n = len(c["frame"])
    written = []

    # Fig. 6: the pole at the paper's sample frames, truth above, estimate below.
    frames6 = [f for f in FIGURE6_FRAMES if f < n] or [n - 1]
    display = MouseDisplay()
    fig, axes = plt.subplots(2, len(frames6), figsize=(2.6 * len(frames6), 4.4), squeeze=False)
    for j, f in enumerate(frames6):
        for i, kind in enumerate(("true", "est")):
            cursor = np.array([c[f"{kind}_base_x"][f], c[f"{kind}_height"][f], c[f"{kind}_base_z"][f]])
            buttons = np.array([c[f"{kind}_select"][f], c[f"{kind}_little"][f]], dtype=bool)
            axes[i, j].imshow(display.draw(cursor, buttons))
            axes[i, j].set_xticks([])
            axes[i, j].set_yticks([])
            if i == 0:
                axes[i, j].set_title(f"frame {f}")
        axes[0, 0].set_ylabel("true")
        axes[1, 0].set_ylabel("estimated")
    fig.suptitle("Fig. 6: the mouse pole cursor at six frames of the sequence")
    fig.tight_layout()
    fig.savefig(out / "fig6_pole_positions.png", dpi=100)
    plt.close(fig)
    written.append("fig6_pole_positions.png")

    _plot_states(out / "fig7_palm_rotation_index_joints.png", c,
                 [("palm_ry", "palm rotation", "rad"), ("index_mcp", "index MCP", "rad"),
                  ("index_pip", "index PIP", "rad"), ("index_dip", "index DIP", "rad")],
                 "Fig. 7: palm rotation and first-finger joint angles", n)
    written.append("fig7_palm_rotation_index_joints.png")

    def buttons(ax, key: str) -> None:
        which = "select" if key == "thumb_abd" else "little"
        cfg = button_config[which]
        ax.axhline(cfg["press"], color="tab:red", lw=0.8, ls=":", label="press / release")
        ax.axhline(cfg["release"], color="tab:red", lw=0.8, ls=":")
        # Button-down spans: the truth's in the lower half of the axes, the estimate's above.
        for kind, colour, (lo, hi) in (("true", "0.4", (0.0, 0.5)), ("est", "tab:orange", (0.5, 1.0))):
            pressed = c[f"{kind}_{which}"] > 0
            if pressed.any():
                ax.fill_between(c["frame"], lo, hi, where=pressed, transform=ax.get_xaxis_transform(),
                                color=colour, alpha=0.25, lw=0, label=f"button down ({kind})")
        ax.legend(loc="lower right", fontsize=7, ncol=3)

    _plot_states(out / "fig8_thumb_little.png", c,
                 [("thumb_abd", "thumb abduction", "rad"), ("little_abd", "fourth-finger abduction", "rad")],
                 'Fig. 8: thumb and fourth finger; the "button event" around frame 175', n, extra=buttons)
    written.append("fig8_thumb_little.png")

    _plot_states(out / "fig9_translation.png", c,
                 [("palm_x", "palm X", "cm"), ("palm_y", "palm Y", "cm"), ("palm_z", "palm Z", "cm")],
                 "Fig. 9: palm translation (Y constrained to zero by the tabletop)", n)
    written.append("fig9_translation.png")

    _plot_states(out / "fig10_pole_states.png", c,
                 [("base_x", "pole base x", "cm"), ("base_z", "pole base z", "cm"), ("height", "pole height", "cm")],
                 "Fig. 10: pole base position and height (display)", n)
    written.append("fig10_pole_states.png")
    return written


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    out: Path = args.out
    started = time.perf_counter()
    with output_folder(out):  # a run that fails before its first frame leaves no folder
        columns, elapsed, thresholds = run_loop(args, out)
    from tracker import HandModel

    summary = summarise(columns, HandModel.mouse().state_names, elapsed, args)
    if not args.no_figures:
        summary["figures"] = write_figures(out, columns, thresholds)
    summary["total_seconds"] = time.perf_counter() - started
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    t = summary["tracking_rms"]
    print(f"{summary['frames']} frames in {summary['total_seconds']:.1f} s; index tip height RMS "
          f"{t['index_tip_height_mm']:.2f} mm; pole RMS (mm) "
          + ", ".join(f"{k} {v:.2f}" for k, v in t["pole_mm"].items())
          + f"; lost {summary['lost_frames']}; results in {out}")
    return summary


if __name__ == "__main__":
    with exit_on_interrupt():
        main()
