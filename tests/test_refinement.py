"""The per-frame fit's refinement after a large step (`TrackerConfig.max_refinements`,
`refine_settled`): a fast step is measured again until it settles, not left where the fit
was still moving (the mouse's fresh frames at 60 Hz control, RESULTS.md)."""

from __future__ import annotations

import dataclasses

import gymnasium as gym

import digiteyes_env
from digiteyes_env import hard_cases
from digiteyes_env.sensor import SensorConfig
from tracker import Tracker


def _fresh_frame(seed: int, step: int, config) -> tuple[tuple[float, float], bool, int]:
    """(index tip height and palm errors in mm, lost, Gauss-Newton steps) of the fresh frame at
    `step` of `Pointing-v0` under random actions (60 Hz control, 30 Hz camera), judged against
    the hand that frame captured."""
    env = gym.make("DigitEyes/Pointing-v0", sensor=SensorConfig(camera_hz=30, tracker=config))
    env.reset(seed=seed)
    env.action_space.seed(seed)
    for _ in range(step + 1):
        *_, info = env.step(env.action_space.sample())
    env.close()
    assert info["frame_fresh"]
    u = env.unwrapped
    errors = hard_cases.errors(u.tracker_model, u.model, info["hand_est"], info["hand_captured"])
    return errors, info["lost"], info["tracker"]["iterations"]


def test_a_fast_step_is_refined_until_it_settles() -> None:
    """Env seed 217, step 119: in one frame the index's middle flexion extends 0.36 rad, its MCP
    flexes 0.21 and its distal flexion extends 0.19, the palm turns 0.09 rad. The old rule (2 extra
    passes at most, stopped once a step moves no feature by 3 px) leaves the fingertip 7.6 mm off,
    verified 0.95 (not lost); refined until its step settles it is within 0.2 mm. (Until a found
    frame was fitted on until settled, `TrackerConfig.settle_passes`, the case was seed 204's step
    15: since then the old rule's earlier frames there leave the tracker where it holds that step.
    Both runs use the link detectors the case was found with, before session 24's
    `one_sided_measured_width` and `joined_union`, under which the old rule's earlier frames
    leave it there too.)"""
    rig = digiteyes_env.rig("mouse").tracker_config
    assert rig.max_refinements > 2 and rig.refine_settled < rig.refine_motion
    rig = dataclasses.replace(rig, features=dataclasses.replace(rig.features, one_sided_measured_width=False,
                                                                joined_union=False))
    old = dataclasses.replace(rig, max_refinements=2, refine_settled=rig.refine_motion)
    (tip, palm), lost, steps = _fresh_frame(217, 119, old)
    assert tip > 5.0 and not lost, (tip, palm, lost)  # the frame the old rule left wrong, unflagged
    (tip, palm), lost, more = _fresh_frame(217, 119, rig)
    assert max(tip, palm) < 2.0 and not lost, (tip, palm, lost)
    assert steps < more <= 1 + rig.max_refinements, (steps, more)


def test_slow_frames_take_no_refinement() -> None:
    """A hand at rest is fitted by one step a frame: the refinement costs clean slow frames nothing."""
    rig = digiteyes_env.rig("mouse", noise_sigma=2.0, seed=3)
    q = rig.model.start_state()
    trk = Tracker(rig.model, rig.cameras, q, rig.tracker_config)
    image = rig.render(q)
    for _ in range(3):
        trk.update(image)
        assert trk.report is not None and trk.report.iterations == 1 and not trk.report.lost
    assert max(hard_cases.errors(rig.model, rig.model, trk.q, q)) < 1.0  # mm: index tip height, palm
    rig.close()
