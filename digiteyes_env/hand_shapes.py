"""Hands of real sizes through the tracker: the accuracy bars on hidden hands that differ from
the nominal one, tracked with the nominal model (uncalibrated) or with the model
`tracker.calibrate` fits to the images of the calibration gesture (calibrated).

One table, shared by ``tests/test_calibration.py`` and ``scripts/hand_sensitivity.py``:

- `SENSITIVITY_HANDS`: the rendered hands of the sensitivity table of RESULTS.md;
- `BAR_HANDS`: the hidden hands of the calibration bars (5th to 95th percentile of ANSUR II
  women and men, and hands with one link 10% off);
- `LINK_RMS_BAR`, `CPU_BAR_S`: the calibration bars; the tracking bars are `accuracy.BARS`.

A row (`measure_hand`): the hidden hand performs the calibration gesture (when calibrated),
then the rig's test motion (`accuracy.TEST_MOTIONS`, `accuracy.MOTIONS`); both are rendered
with `accuracy.NOISE_SIGMA` noise and tracked from the known start state with the rig's
settings; errors are against the truth, fingertips of the estimate from the model the tracker
used and of the truth from the hidden hand.
"""

from __future__ import annotations

import time

import numpy as np

from digiteyes_env.accuracy import BARS, FRAMES, MOTIONS, NOISE_SIGMA, TEST_MOTIONS, accuracy, track
from digiteyes_env.motion import smooth_sequence
from digiteyes_env.rigs import Rig
from digiteyes_env.rigs import rig as make_rig
from tracker import HandModel, HandShape
from tracker.calibration import CALIBRATION_FRAMES, calibrate, calibration_motion
from tracker.shape import NOMINAL_HAND_BREADTH, NOMINAL_HAND_LENGTH

LINK_RMS_BAR = 0.03
"""Calibrated link lengths within this RMS relative error of the true ones (50 frames)."""
CPU_BAR_S = 10.0
"""One calibration within this many seconds of CPU."""


def _all_links(factor: float) -> HandShape:
    from tracker.shape import LINK_NAMES

    return HandShape(link_scale=dict.fromkeys(LINK_NAMES, factor))


SENSITIVITY_HANDS = {
    "nominal": HandShape(),
    "link lengths x0.95": _all_links(0.95),
    "link lengths x1.05": _all_links(1.05),
    "link lengths x0.90": _all_links(0.90),
    "hand breadth x0.8": HandShape(hand_breadth=0.8 * NOMINAL_HAND_BREADTH),
    "whole hand x1.1": HandShape(hand_length=1.1 * NOMINAL_HAND_LENGTH, hand_breadth=1.1 * NOMINAL_HAND_BREADTH),
}
"""The sensitivity table of RESULTS.md: every link (not the palm) scaled; the breadth (link radii,
finger spacing, palm width) scaled; the whole hand scaled."""

BAR_HANDS = {
    "female p5": HandShape.percentile(5, "female"),
    "female p50": HandShape.percentile(50, "female"),
    "male p50": HandShape.percentile(50, "male"),
    "male p95": HandShape.percentile(95, "male"),
    "index_middle x0.9": HandShape(link_scale={"index_middle": 0.9}),
    "index_proximal x1.1": HandShape(link_scale={"index_proximal": 1.1}),
    "little_distal x1.1": HandShape(link_scale={"little_distal": 1.1}),
    "thumb_distal x0.9": HandShape(link_scale={"thumb_distal": 0.9}),
}
"""Hidden hands of the calibration bars: both dimensions at the 5th to 95th percentile of
ANSUR II women and men, and nominal hands with single links 10% off."""

HAND_FIELDS = (
    "rig", "hand", "calibrated", "hand_length", "hand_breadth", "calibration_success", "calibration_reason",
    "link_error_uncalibrated", "link_error", "calibration_cpu_s", "meets_bars", "lost_fraction",
    "index_tip_height_rms_mm", "palm_rms_mm", "abduction_rms_deg", "joint_rms_deg", "tip_mean_mm",
)
"""Columns of a `measure_hand` row."""


def link_error(estimated: HandModel, true: HandModel) -> float:
    """RMS over the links of the relative error of their lengths."""
    relative = (estimated.link_lengths - true.link_lengths) / true.link_lengths
    return float((relative**2).mean() ** 0.5)


def _model(rig_name: str, shape: HandShape | None = None) -> HandModel:
    return HandModel.mouse(shape=shape) if rig_name == "mouse" else HandModel.full(shape=shape)


def calibrate_on_rig(rig: Rig, q0: np.ndarray) -> HandModel:
    """The nominal model calibrated from the rig's images of its (hidden) hand performing
    the calibration gesture from q0 (`CALIBRATION_FRAMES` frames)."""
    nominal = rig.model.with_shape(HandShape())
    frames = [rig.render(q) for q in calibration_motion(nominal, CALIBRATION_FRAMES, q0)]
    return calibrate(nominal, rig.cameras, frames, q0, rig.calibration_config)


def measure_hand(rig_name: str, label: str, shape: HandShape, calibrated: bool, seed: int | None = None,
                 frames: int | None = None) -> dict:
    """One row of `HAND_FIELDS`: hidden hand `shape` (called `label`) seen by `rig_name`,
    tracked with the nominal model or the calibrated one. seed: of the motion (default the
    rig's test motion; the noise seed follows it); frames: of the motion (default `FRAMES`)."""
    if rig_name not in BARS:
        raise ValueError(f"unknown rig {rig_name!r}; expected one of {', '.join(BARS)}")
    motion_seed, noise_seed = TEST_MOTIONS[rig_name] if seed is None else (seed, seed + 10_000)
    nominal, true = _model(rig_name), _model(rig_name, shape)
    rig = make_rig(rig_name, model=true, noise_sigma=NOISE_SIGMA, seed=noise_seed)
    row: dict = {"rig": rig_name, "hand": label, "calibrated": calibrated, "hand_length": shape.hand_length,
                 "hand_breadth": shape.hand_breadth, "link_error_uncalibrated": link_error(nominal, true)}
    try:
        truth = smooth_sequence(true, frames or FRAMES[true.palm], seed=motion_seed, **MOTIONS[true.palm])
        used = nominal
        if calibrated:
            cpu = time.process_time()
            used = calibrate_on_rig(rig, truth[0])
            report = used.calibration
            row |= {"calibration_success": report.success, "calibration_reason": report.reason,
                    "link_error": link_error(used, true), "calibration_cpu_s": time.process_time() - cpu}
        else:
            row |= {"calibration_success": None, "calibration_reason": "", "link_error": row["link_error_uncalibrated"],
                    "calibration_cpu_s": 0.0}
        images = [rig.render(q) for q in truth]
    finally:
        rig.close()
    estimate, lost, _, _ = track(used, rig.cameras, truth[0], images, rig.tracker_config)
    acc = accuracy(true, truth, estimate, estimate_model=used)
    row |= {"lost_fraction": float(lost.mean()), **{k: acc[k] for k in (
        "index_tip_height_rms_mm", "palm_rms_mm", "abduction_rms_deg", "joint_rms_deg", "tip_mean_mm")}}
    # NaN (a diverged estimate) fails every bar: `nan <= bar` is False.
    row["meets_bars"] = all(row[k] <= bar for k, bar in BARS[rig_name].items())
    return {k: row[k] for k in HAND_FIELDS}


def sensitivity_table(rows: list[dict]) -> str:
    """The markdown table of RESULTS.md's sensitivity section: per rendered hand, each rig's headline errors,
    uncalibrated beside calibrated."""
    rigs = list(dict.fromkeys(r["rig"] for r in rows))
    metrics = {"mouse": (("index_tip_height_rms_mm", "tip height RMS", "mm"), ("palm_rms_mm", "palm RMS", "mm")),
               "full-stereo": (("joint_rms_deg", "joint RMS", "°"), ("tip_mean_mm", "fingertips", "mm")),
               "full-mono": (("joint_rms_deg", "joint RMS", "°"), ("tip_mean_mm", "fingertips", "mm"))}
    header = ["rendered hand"] + [f"{rig}: {title} (uncal. / cal.)" for rig in rigs for _, title, _ in metrics[rig]]
    header += [f"{rig}: link error (uncal. / cal.)" for rig in rigs]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for hand in dict.fromkeys(r["hand"] for r in rows):
        cells = [hand]
        found = {(r["rig"], r["calibrated"]): r for r in rows if r["hand"] == hand}
        for rig in rigs:
            for key, _, unit in metrics[rig]:
                cells.append(" / ".join(_cell(found.get((rig, c)), key, unit) for c in (False, True)))
        for rig in rigs:
            cells.append(" / ".join(_cell(found.get((rig, c)), "link_error", "%") for c in (False, True)))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _cell(row: dict | None, key: str, unit: str) -> str:
    if row is None:
        return "–"
    value = float(row[key])
    if unit == "%":
        return f"{100 * value:.1f}%"
    lost = f" ({row['lost_fraction']:.0%} lost)" if row["lost_fraction"] > 0 else ""
    return f"{value:.1f}{'' if unit == '°' else ' '}{unit}{lost}"
