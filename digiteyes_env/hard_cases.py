"""Hard cases for the tracker, with ground truth: what its confidence and re-acquisition are
measured on (``tests/test_confidence.py``, ``tests/test_reacquisition.py``,
``scripts/degradation.py``).

Each case is a rendered sequence of one rig with the true states behind it:

- `random_actions`: the env's hand driven by uniformly random actions (`HandSimulation`,
  velocity commands in [-1, 1] held for one camera frame);
- `occluder`: a smooth motion with a bright disc (an object of the hand's grey) over the
  index fingertip for part of it;
- `out_of_view`: the hand slides off the image and comes back somewhere else in the
  workspace (rendered beyond the model's limits, `HandRenderer.render_unclipped`);
- `bad_frames`: blank (the table alone), white or random-noise frames, then the hand again;
- `other_hand`: a hand of another size rendered while the tracker keeps its own model;
- `self_occlusion`: large joint motion, fingers crossing each other and the palm;
- `static_poses`: random static states within the limits with the hand in view, the poses
  a tracker started with no state (``q0=None``) must find (`run_acquisition`).

`errors` gives the two readings the 3D mouse relies on: the index fingertip's height and the
palm's position, both in mm. This module renders, so it lives beside the renderer.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from digiteyes_env.accuracy import MOTIONS
from digiteyes_env.hand_sim import HandSimulation
from digiteyes_env.motion import respect_table, smooth_sequence
from digiteyes_env.render import HandRenderer
from digiteyes_env.rigs import Rig
from tracker import HandModel, HandShape
from tracker.acquire import Acquirer

GOOD_MM = 2.0
"""An estimate within this (index tip height and palm position) is good."""
BAD_MM = 5.0
"""An estimate more than this off (either reading) is bad: it must be flagged lost."""


@dataclass
class Case:
    """A rendered sequence with its truth."""

    name: str
    """Which case (and its parameters)."""
    truth: np.ndarray
    """True states (n, n_states) of `truth_model`."""
    images: list[list[np.ndarray]]
    """The rendered frames, one image per camera each."""
    truth_model: HandModel
    """The hand that was rendered (another size than the tracker's model in `other_hand`)."""
    in_view: np.ndarray
    """Bool (n,): the hand is in the images (False for off-view and bad frames)."""


def errors(model: HandModel, truth_model: HandModel, estimate: np.ndarray, truth: np.ndarray
           ) -> tuple[float, float]:
    """(index fingertip height error, palm position error), mm, of one estimate of `model`
    against the truth of `truth_model`. The palm position is (x, z) on the table for the
    mouse hand, (x, y, z) for the full hand."""
    tip = model.fingertips(estimate)["index"][1] - truth_model.fingertips(truth)["index"][1]
    if model.palm == "table":
        palm = np.hypot(estimate[0] - truth[0], estimate[1] - truth[1])
    else:
        palm = np.linalg.norm(estimate[4:7] - truth[4:7])
    return 1000 * abs(float(tip)), 1000 * float(palm)


def random_actions(rig: Rig, n: int, seed: int, dt: float) -> Case:
    """The hand moved by uniformly random actions held `dt` seconds each (one camera frame)."""
    sim = HandSimulation(rig.model)
    rng = np.random.default_rng(seed)
    states = [sim.reset()]
    for _ in range(n - 1):
        states.append(sim.step(rng.uniform(-1, 1, rig.model.n_states), dt, rng))
    truth = np.array(states)
    return Case(f"random_actions dt={dt:.3g}", truth, [rig.render(q) for q in truth], rig.model, np.ones(n, bool))


def _motion(model: HandModel, n: int, seed: int) -> np.ndarray:
    """The accuracy motion of the model's palm kind (`accuracy.MOTIONS`), which the per-frame
    tracker follows within its bars."""
    return smooth_sequence(model, n, seed, **MOTIONS[model.palm])


def occluder(rig: Rig, n: int, seed: int, radius_px: float = 14.0, grey: int = 220) -> Case:
    """A smooth motion; over its middle half a bright disc covers the index fingertip
    (offset by up to ±10 px along the image's u axis, new each frame)."""
    truth = _motion(rig.model, n, seed)
    rng = np.random.default_rng(seed)
    frames = []
    for i, q in enumerate(truth):
        images = [im.copy() for im in rig.render(q)]
        if n // 4 <= i < 3 * n // 4:
            tip = rig.model.fingertips(q)["index"][None]
            for cam, im in zip(rig.cameras, images, strict=True):
                u, v = cam.project(tip)[0]
                if np.isfinite([u, v]).all():
                    centre = (round(float(u) + rng.uniform(-10, 10)), round(float(v)))
                    cv2.circle(im, centre, round(radius_px), grey, -1, cv2.LINE_AA)
        frames.append(images)
    return Case(f"occluder r={radius_px:g}px", truth, frames, rig.model, np.ones(n, bool))


def out_of_view(rig: Rig, n_away: int, n_back: int, seed: int, away: float | None = None) -> Case:
    """The hand slides along a random direction parallel to the table until it is wholly out
    of every camera's view (`away` metres given: that far, whatever stays in view), in 5
    frames, stays there for `n_away` frames, and reappears at a random state within the
    limits for `n_back` frames (holding still). A table hand reappears anywhere on the table;
    a free (full) hand at a random state with the hand in view (`static_poses`' rule), its
    palm turned uniformly over all 3-D rotations."""
    model = rig.model
    rng = np.random.default_rng(seed)
    start = model.start_state()
    direction = rng.normal(size=2)
    direction /= np.linalg.norm(direction)
    along = ([model.state_index("palm_x"), model.state_index("palm_z")] if model.palm == "free"
             else slice(0, 2))
    if away is None:
        silhouettes = Acquirer(model, rig.cameras).silhouettes
        away = _distance_out_of_view(silhouettes, start, along, direction)
        # Along an orthographic camera's view direction the hand never leaves that view:
        # other directions, drawn apart from the case's own stream (its return stays the same).
        turns = np.random.default_rng([seed, 1])
        for _ in range(100):
            if away is not None:
                break
            direction = turns.normal(size=2)
            direction /= np.linalg.norm(direction)
            away = _distance_out_of_view(silhouettes, start, along, direction)
        else:
            raise ValueError(f"rig {rig.name!r}: no slide of up to 1.5 m along the table takes the hand out of view")
    leave = [start.copy() for _ in range(5 + n_away)]
    for i, q in enumerate(leave):
        q[along] += direction * away * min(1.0, (i + 1) / 5)
    if model.palm == "table":
        back = respect_table(model, model.sample_state(rng, margin=0.05))
    else:
        back = _in_view_state(rig, rng)
    truth = np.array([start, *leave, *[back] * n_back])
    renderer = rig.renderer
    frames = [renderer.render_unclipped(q) for q in truth]
    in_view = np.array([_hand_in_view(rig, q) for q in truth])
    return Case(f"out_of_view away={away:.2f}m", truth, frames, model, in_view)


def _distance_out_of_view(silhouettes: Callable[[np.ndarray], list[np.ndarray]], q: np.ndarray,
                          along: slice | list[int], direction: np.ndarray, shortest: float = 0.3,
                          longest: float = 1.5, step: float = 0.05) -> float | None:
    """The shortest slide of state q along `direction` (from `shortest`, in `step`s) that leaves
    no part of the hand in any image (`silhouettes`: the model's, one per camera, which the rig
    renders); None when none up to `longest` does."""
    for distance in np.arange(shortest, longest + step / 2, step):
        moved = q.copy()
        moved[along] += direction * distance
        if not any(mask.any() for mask in silhouettes(moved)):
            return round(float(distance), 3)
    return None


def _in_view_state(rig: Rig, rng: np.random.Generator, tries: int = 1000) -> np.ndarray:
    """A random state within the limits, on or above the table, with the hand in view."""
    for _ in range(tries):  # the full rigs keep about one state in four in view
        q = respect_table(rig.model, rig.model.sample_state(rng, margin=0.0))
        if _hand_in_view(rig, q):
            return q
    raise ValueError(f"rig {rig.name!r}: none of {tries} random states keeps the hand in view")


def _hand_in_view(rig: Rig, q: np.ndarray) -> bool:
    """Every fingertip and the palm origin project inside every image."""
    pose = rig.model.forward(q)
    points = np.concatenate([rig.model.tips(pose), pose.world_from_palm[None, :3, 3]])
    for cam in rig.cameras:
        u, v = cam.project(points).T
        if not ((u >= 0) & (u <= cam.width - 1) & (v >= 0) & (v <= cam.height - 1)).all():
            return False
    return True


def static_poses(rig: Rig, n: int, seed: int) -> np.ndarray:
    """`n` random states (n, n_states) within the limits, on or above the table, each with
    the hand in view (every fingertip and the palm origin inside every image); a full hand's
    palm turned uniformly over all 3-D rotations (`HandModel.sample_state`)."""
    rng = np.random.default_rng(seed)
    return np.array([_in_view_state(rig, rng) for _ in range(n)]).reshape(n, rig.model.n_states)


ACQUISITION_FIELDS = ("rig", "seed", "pose", "start", "frames", "tip_mm", "palm_mm", "good", "first_good",
                      "confidence", "lost", "reacquired", "track_seconds")
"""Columns of a `run_acquisition` row: the errors, confidence and flags of the last frame;
first_good the first frame (0-based) within `GOOD_MM`, -1 if none."""


def run_acquisition(rig: Rig, poses: np.ndarray, start: str = "none", frames: int = 5, seed: int = 0,
                    model: HandModel | None = None) -> list[dict]:
    """`acquire_pose` on each of `poses` (each rendered once, in order): one row of
    `ACQUISITION_FIELDS` per pose."""
    return [acquire_pose(rig, q, start, frames, pose=k, seed=seed, model=model) for k, q in enumerate(poses)]


def acquire_pose(rig: Rig, q: np.ndarray, start: str = "none", frames: int = 5, pose: int = 0, seed: int = 0,
                 images: list[np.ndarray] | None = None, model: HandModel | None = None) -> dict:
    """The static pose q held for `frames` frames, tracked with the rig's settings by a new
    `Tracker` started with no state (`start="none"`: ``q0=None``, the search of the images
    alone) or at the truth (`start="truth"`: what the per-frame fit holds, the search's
    ceiling). `images`: q's rendered images (default: rendered here; pass the same ones to
    compare the two starts on one noise draw). `model`: the tracker's hand (default the
    rig's, the hand rendered; e.g. the nominal hand calibrated to a hand of another size,
    `calibrated_model`); the errors are against the rendered hand. A row of
    `ACQUISITION_FIELDS`; `pose` and `seed` label it."""
    import time

    from tracker import Tracker

    if start not in ("none", "truth"):
        raise ValueError(f"start must be 'none' or 'truth', got {start!r}")
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    model = rig.model if model is None else model
    images = rig.render(q) if images is None else images
    trk = Tracker(model, rig.cameras, None if start == "none" else q, rig.tracker_config)
    clock = time.process_time()
    good = []
    for _ in range(frames):
        est = trk.update(images)
        good.append(max(errors(model, rig.model, est, q)) <= GOOD_MM)
    seconds = time.process_time() - clock
    tip, palm = errors(model, rig.model, est, q)
    return {"rig": rig.name, "seed": seed, "pose": pose, "start": start, "frames": frames, "tip_mm": tip,
            "palm_mm": palm, "good": good[-1], "first_good": good.index(True) if any(good) else -1,
            "confidence": trk.report.confidence, "lost": trk.report.lost, "reacquired": trk.report.reacquired,
            "track_seconds": seconds}


def summarise_acquisition(rows: list[dict]) -> dict:
    """Per rig and start: poses, the fraction good at the last frame, the median and worst
    of the larger error (mm), and the CPU seconds per frame."""
    summary: dict = {}
    for key in dict.fromkeys((r["rig"], r["start"]) for r in rows):
        picked = [r for r in rows if (r["rig"], r["start"]) == key]
        worst = np.array([max(r["tip_mm"], r["palm_mm"]) for r in picked])
        summary[f"{key[0]} from {key[1]}"] = {
            "poses": len(picked), "good": int(sum(r["good"] for r in picked)),
            "good_fraction": float(np.mean([r["good"] for r in picked])),
            "median_mm": float(np.median(worst)), "worst_mm": float(worst.max()),
            "seconds_per_frame": float(np.mean([r["track_seconds"] / r["frames"] for r in picked])),
        }
    return summary


BAD_FRAME_KINDS = ("blank", "white", "noise")


def bad_frame(rig: Rig, kind: str, rng: np.random.Generator, level: float) -> list[np.ndarray]:
    """One frame without a hand: "blank" (the table level `level` with sensor noise),
    "white" (saturated) or "noise" (uniform random grey levels)."""
    out = []
    for cam in rig.cameras:
        shape = (cam.height, cam.width)
        if kind == "blank":
            im = np.clip(np.rint(rng.normal(level, 2.0, shape)), 0, 255).astype(np.uint8)
        elif kind == "white":
            im = np.full(shape, 255, np.uint8)
        elif kind == "noise":
            im = rng.integers(0, 256, shape, dtype=np.uint8)
        else:
            raise ValueError(f"bad frame kind must be one of {BAD_FRAME_KINDS}, got {kind!r}")
        out.append(im)
    return out


def bad_frames(rig: Rig, kind: str, n_bad: int, n_after: int, seed: int) -> Case:
    """A smooth motion whose frames 3 .. 3 + n_bad are replaced by bad frames of `kind`; the
    hand keeps moving meanwhile, then the clean frames return."""
    truth = _motion(rig.model, 3 + n_bad + n_after, seed)
    rng = np.random.default_rng(seed)
    frames = [rig.render(q) for q in truth]
    level = float(np.median(frames[0][0]))
    in_view = np.ones(len(truth), bool)
    for i in range(3, 3 + n_bad):
        frames[i] = bad_frame(rig, kind, rng, level)
        in_view[i] = False
    return Case(f"bad_frames {kind} x{n_bad}", truth, frames, rig.model, in_view)


def other_hand(rig: Rig, truth_model: HandModel, n: int, seed: int, name: str = "other_hand") -> Case:
    """A smooth motion of `truth_model` (e.g. a hand of another size) rendered by the rig's
    cameras; the tracker keeps the rig's model."""
    truth = _motion(truth_model, n, seed)
    renderer = HandRenderer(truth_model, rig.cameras, noise_sigma=rig.noise_sigma, seed=seed)
    try:
        frames = [renderer.render(q) for q in truth]
    finally:
        renderer.close()
    return Case(name, truth, frames, truth_model, np.ones(n, bool))


def self_occlusion(rig: Rig, n: int, seed: int) -> Case:
    """Large, fast joint motion (80% of each range, periods of 20-60 frames): fingers cross
    each other and the palm in the image."""
    truth = smooth_sequence(rig.model, n, seed, amplitude=0.8, palm_amplitude=0.2, rotation_amplitude=0.3,
                            periods=(20.0, 60.0))
    return Case("self_occlusion", truth, [rig.render(q) for q in truth], rig.model, np.ones(n, bool))


def confidence_cases(rig: Rig, seed: int, other_model: Callable[[float], HandModel] | None = None,
                     frames: int = 40) -> list[Case]:
    """The pooled cases the confidence bar is measured on (seeded): a smooth motion, random
    actions at 10 and 30 Hz, an occluder, the hand out of view and back, blank / white /
    noise frames, self-occlusion, and (given `other_model(scale)`) hands 10% larger and smaller."""
    smooth = _motion(rig.model, 2 * frames, seed)
    cases = [Case("smooth", smooth, [rig.render(q) for q in smooth], rig.model, np.ones(len(smooth), bool)),
             random_actions(rig, frames, seed, 0.1), random_actions(rig, frames, seed + 1, 1 / 30),
             occluder(rig, frames, seed + 2), self_occlusion(rig, frames, seed + 3)]
    cases.append(out_of_view(rig, frames // 4, frames // 4, seed + 4))
    cases += [bad_frames(rig, kind, 10, 10, seed + 5 + k) for k, kind in enumerate(BAD_FRAME_KINDS)]
    if other_model is not None:
        cases += [other_hand(rig, other_model(s), frames, seed + 9, f"other_hand x{s:g}") for s in (1.1, 0.9)]
    return cases


def recovery_frames(model: HandModel, case: Case, estimates: np.ndarray, hold: int = 3) -> int | None:
    """Frames from the hand's return into view (the last out-of-view stretch's end) until the
    estimate is within `GOOD_MM` (index tip height and palm) and stays so for `hold` frames
    (or to the case's end); 0 means good on the first frame back. None: never recovered.
    `estimates` are states of `model` (the tracker's hand), compared with `case`'s truth of
    its own hand."""
    away = np.flatnonzero(~case.in_view)
    back = int(away[-1]) + 1 if len(away) else 0
    good = np.array([max(errors(model, case.truth_model, q, t)) <= GOOD_MM
                     for q, t in zip(estimates[back:], case.truth[back:], strict=True)])
    for k in range(len(good)):
        if good[k: k + hold].all():
            return k
    return None


RECOVERY_KINDS = ("out_of_view", *BAD_FRAME_KINDS)
"""What the hand recovers from: leaving the view, or 20 blank / white / noise frames."""
RECOVERY_FIELDS = ("rig", "kind", "seed", "frames_away", "recovery_frames", "recovered", "within_5",
                   "reacquisitions", "lost_fraction_after", "track_seconds")
"""Columns of a `run_recovery` row."""


def calibrated_model(rig: Rig) -> HandModel:
    """The nominal hand calibrated (`tracker.calibrate`) from the rig's images of its hand
    performing the calibration gesture from the start state: the tracker's model of a user
    whose hand is of another size (what the envs' ``hand_shape="population"`` reset does)."""
    from digiteyes_env.hand_shapes import calibrate_on_rig

    return calibrate_on_rig(rig, rig.model.start_state())


def run_recovery(rig_name: str, kind: str, seed: int, frames_away: int = 20, frames_back: int = 12,
                 shape: HandShape | None = None) -> dict:
    """One recovery: the hand leaves the view (`out_of_view`) or bad frames
    of `kind` replace it for `frames_away` frames, then `frames_back` clean frames; tracked
    with the rig's settings from the true start. `shape`: the rendered hand is of that shape
    and the tracker's model is the nominal hand calibrated to it (`calibrated_model`, after
    the case is rendered); default the nominal hand, tracked with itself. A row of
    `RECOVERY_FIELDS` (recovery_frames: `recovery_frames`, -1 when never within 2 mm)."""
    import time

    from digiteyes_env.accuracy import NOISE_SIGMA
    from digiteyes_env.rigs import rig as make_rig
    from tracker import Tracker

    if kind not in RECOVERY_KINDS:
        raise ValueError(f"recovery kind must be one of {RECOVERY_KINDS}, got {kind!r}")
    hand = None
    if shape is not None:
        hand = (HandModel.mouse if rig_name == "mouse" else HandModel.full)(shape=shape)
    rig = make_rig(rig_name, noise_sigma=NOISE_SIGMA, seed=seed + 20_000, model=hand)
    try:
        case = (out_of_view(rig, frames_away, frames_back, seed) if kind == "out_of_view"
                else bad_frames(rig, kind, frames_away, frames_back, seed))
        model = rig.model if shape is None else calibrated_model(rig)
    finally:
        rig.close()
    trk = Tracker(model, rig.cameras, case.truth[0], rig.tracker_config)
    estimates, lost, reacquired = [], [], 0
    start = time.process_time()
    for images in case.images:
        estimates.append(trk.update(images))
        lost.append(trk.report.lost)
        reacquired += trk.report.reacquired
    seconds = time.process_time() - start
    k = recovery_frames(model, case, np.array(estimates))
    back = int(np.flatnonzero(~case.in_view)[-1]) + 1
    return {"rig": rig_name, "kind": kind, "seed": seed, "frames_away": int((~case.in_view).sum()),
            "recovery_frames": -1 if k is None else k, "recovered": k is not None,
            "within_5": k is not None and k < 5, "reacquisitions": reacquired,
            "lost_fraction_after": float(np.mean(lost[back:])), "track_seconds": seconds}


def summarise_recovery(rows: list[dict]) -> dict:
    """Per rig and kind: the distribution of recovery frames (counts by value, -1 never),
    the median and worst of the recovered, and the fractions recovered and within 5 frames."""
    summary: dict = {}
    for key in dict.fromkeys((r["rig"], r["kind"]) for r in rows):
        picked = [r for r in rows if (r["rig"], r["kind"]) == key]
        frames = np.array([r["recovery_frames"] for r in picked])
        done = frames[frames >= 0]
        values, counts = np.unique(frames, return_counts=True)
        summary[f"{key[0]} {key[1]}"] = {
            "runs": len(picked), "distribution": {int(v): int(c) for v, c in zip(values, counts, strict=True)},
            "median": float(np.median(done)) if len(done) else None, "worst": int(done.max()) if len(done) else None,
            "recovered_fraction": float(np.mean(frames >= 0)), "within_5_fraction": float(np.mean((frames >= 0)
                                                                                                 & (frames < 5))),
        }
    return summary
