"""The verification's outline geometry (`tracker.verify`): the palm box's silhouette samples,
whose outward side is tabled per case of faces turned to the camera, face away from the box in
the image for perspective, orthographic and mirrored cameras alike."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import digiteyes_env
from tracker import Camera, Verifier


def _orthographic(cam: Camera) -> Camera:
    distance = float(np.linalg.norm(cam.cam_from_world[:3, 3]))  # pixels per metre at the hand
    return dataclasses.replace(cam, projection="orthographic", alpha_u=cam.alpha_u / distance,
                               alpha_v=cam.alpha_v / distance)


def _mirrored(cam: Camera) -> Camera:
    return dataclasses.replace(cam, alpha_u=-cam.alpha_u, u0=cam.width - 1 - cam.u0)


@pytest.mark.parametrize("rig_name", ["mouse", "full-stereo"])
@pytest.mark.parametrize("variant", [lambda cam: cam, _orthographic, _mirrored],
                         ids=["as is", "orthographic", "mirrored"])
def test_palm_silhouette_normals_point_away_from_the_box(rig_name: str, variant) -> None:
    rig = digiteyes_env.rig(rig_name, seed=0)
    model, cameras = rig.model, [variant(cam) for cam in rig.cameras]
    rig.close()
    verifier = Verifier(model, cameras, rig.tracker_config.verify)
    reach, first_palm = verifier.config.reach, verifier._n_link_samples
    rng = np.random.default_rng(0)
    outward, checked = 0, 0
    for _ in range(30):
        pose = model.forward(model.sample_state(rng, margin=0.0))
        for i, cam in enumerate(cameras):
            coords, shown = verifier.outline(pose, i)
            centre = cam.project(model.palm_corners(pose)).mean(axis=0)  # inside the box's convex outline
            on = coords[reach, first_palm:][shown[first_palm:]]
            step = coords[reach + 1, first_palm:][shown[first_palm:]] - on  # one pixel along the profile
            outward += int((((on - centre) * step).sum(axis=1) > 0).sum())
            checked += len(on)
    assert checked >= 200  # the palm's outline was seen
    assert outward == checked


@pytest.mark.parametrize("rig_name", ["mouse", "full-stereo", "full-mono"])
@pytest.mark.parametrize("variant", [lambda cam: cam, _orthographic, _mirrored],
                         ids=["as is", "orthographic", "mirrored"])
def test_palm_outline_is_the_outlines_palm_part_bit_for_bit(rig_name: str, variant) -> None:
    """`Verifier.palm_outlines` (the tracker's palm edges) places the palm's samples alone: the
    same outline points, points a pixel outwards and visibility as `outline` gives them, bit
    for bit, with the tracker's palm verifier (one link sample a side, one on each tip) and
    the default one; and none shown where `outline` shows none (part of the hand behind a
    perspective camera)."""
    rig = digiteyes_env.rig(rig_name, seed=0)
    model, cameras = rig.model, [variant(cam) for cam in rig.cameras]
    rig.close()
    config = rig.tracker_config.verify
    palm_config = dataclasses.replace(config, palm_edge_samples=8, side_samples=1, tip_angles=(0.0,))
    rng = np.random.default_rng(1)
    states = [model.sample_state(rng, margin=0.0) for _ in range(40)]
    shown_total, missing = 0, 0
    for verifier in (Verifier(model, cameras, palm_config), Verifier(model, cameras, config)):
        reach, first_palm = verifier.config.reach, verifier._n_link_samples
        for q in states:
            pose = model.forward(q)
            for i, palm in enumerate(verifier.palm_outlines(pose)):
                coords, shown = verifier.outline(pose, i)
                if palm is None:
                    missing += 1
                    assert not shown.any()
                    continue
                on, out, seen = palm
                assert on.tobytes() == coords[reach, first_palm:].tobytes()
                assert out.tobytes() == coords[reach + 1, first_palm:].tobytes()
                assert seen.tolist() == shown[first_palm:].tolist()
                shown_total += int(seen.sum())
    assert shown_total >= 300  # the palm's outline was seen
    assert missing <= len(states)  # most states in front of every camera


def test_mask_lookup_rounds_to_the_nearest_pixel_and_reads_the_border_outside() -> None:
    """The visibility lookup (`Verifier._outline`) leaves to `cv2.remap` what it relies on:
    a float map read at its nearest pixel, and a point outside the mask read as the border
    value (not background)."""
    import cv2

    mask = np.arange(10, dtype=np.uint8)[None].repeat(3, axis=0)
    u = np.array([0.4, 0.6, 1.4, 1.6, 8.6, 9.4, 9.6, -0.6], np.float32)
    lookup = np.stack([u, np.ones_like(u)], axis=-1)[None]
    read = cv2.remap(mask, lookup, None, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=99)
    assert read[0].tolist() == [0, 1, 1, 2, 9, 9, 99, 99]


def test_a_point_off_the_mask_reads_its_replicated_border_and_the_drawing_points_round_as_rint() -> None:
    """What `Verifier` leaves to OpenCV besides: a palm sample off the silhouette is looked up at
    `_OFF_MASK` / 2 beyond the mask, read as its replicated border (0 there: not shown); and
    `cv2.addWeighted` of float32 images into int32 (the mask's drawing points) adds in float32
    and rounds half to even, as float32 arithmetic and then `np.rint` do (a float64 sum would
    round ~1% of these points otherwise)."""
    import cv2

    from tracker.verify import _OFF_MASK

    mask = np.ones((5, 7), np.uint8)
    mask[0], mask[-1], mask[:, 0], mask[:, -1] = 0, 0, 0, 0
    lookup = np.array([[[3.0, 2.0], [0.5 * _OFF_MASK, 2.0], [3.0, 0.5 * _OFF_MASK + 1e3], [1e7, 1e7]]], np.float32)
    read = cv2.remap(mask, lookup, None, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
    assert read[0].tolist() == [1, 0, 0, 0]
    rng = np.random.default_rng(0)
    # Points whose x 4 + 4 pad lies within float32 rounding of a half pixel.
    target = np.floor(rng.uniform(0, 2000, 20000)) + 0.5 + rng.choice([-1.0, 0.0, 1.0], 20000) * 2.0**-14
    points = ((target - 36.0) / 4).astype(np.float32).reshape(-1, 2)
    pad = np.full_like(points, 36.0)
    rounded = cv2.addWeighted(points, 4.0, pad, 1.0, 0.0, dtype=cv2.CV_32S)
    expected = np.rint(points * np.float32(4.0) + pad).astype(np.int32)
    assert (expected != np.rint(points.astype(float) * 4.0 + 36.0)).sum() > 100  # the test can tell them apart
    assert np.array_equal(rounded, expected)


def test_an_object_over_the_fingertip_leaves_its_covered_outline_unasked_but_a_wrong_finger_flagged() -> None:
    """`VerifyConfig.covered_distal_excused` (the full-stereo rig's): with a disc of the hand's
    grey over the index tip (`hard_cases.occluder`) the true state verifies, its index ~0.2
    better supported than when the covered outline is asked for too (then 0.54-0.73, around
    `lost_below`); a wrong index finger under the same cover (its first or second flexion
    0.15 / 0.3 rad off, the tip 10-13 mm away) stays lost."""
    from digiteyes_env import hard_cases

    rig = digiteyes_env.rig("full-stereo", noise_sigma=2.0, seed=0)
    try:
        covered = [hard_cases.occluder(rig, 8, seed=seed) for seed in range(4)]
    finally:
        rig.close()
    config = rig.tracker_config.verify
    assert config.covered_distal_excused
    excused = Verifier(rig.model, rig.cameras, config)
    asked = Verifier(rig.model, rig.cameras, dataclasses.replace(config, covered_distal_excused=False))
    names = list(rig.model.state_names)
    gain = []
    for case in covered:
        for i in range(2, 6):  # the disc covers frames 2..5 of 8
            truth, images = case.truth[i], case.images[i]
            right, strict = excused.verify(images, truth), asked.verify(images, truth)
            assert right.confidence >= config.lost_below, right
            gain.append(right.finger_support["index"] - strict.finger_support["index"])
            for joint, off in (("index_mcp", 0.15), ("index_mcp", -0.15), ("index_pip", -0.3)):
                wrong = truth.copy()
                wrong[names.index(joint)] += off
                assert excused.verify(images, wrong).confidence < config.lost_below, (joint, off)
    assert min(gain) > 0.0 and np.mean(gain) >= 0.15, gain


def test_the_covered_distal_setting_is_a_bool() -> None:
    from tracker import VerifyConfig

    with pytest.raises(ValueError, match="covered_distal_excused"):
        VerifyConfig(covered_distal_excused=1)


@pytest.mark.parametrize("bad", [{"min_cap_samples": 0}, {"min_cap_samples": 2.5}, {"min_cap_samples": True},
                                 {"cap_support": 0.0}, {"cap_support": 1.5}, {"cap_support": float("nan")}])
def test_the_tip_rule_settings_are_checked(bad: dict) -> None:
    from tracker import VerifyConfig

    with pytest.raises(ValueError, match=next(iter(bad))):
        VerifyConfig(**bad)


def test_a_supported_tip_judged_alone_changes_nothing(rigs) -> None:
    """`VerifyConfig.min_cap_samples` only lowers a finger whose tip is unsupported: on a clean
    frame of the start state the verification is the same with it on or off, to the bit."""
    import dataclasses

    from tracker import Verifier

    for name in ("mouse", "full-stereo"):
        rig = rigs[name]
        q = rig.model.start_state()
        images = [np.ascontiguousarray(image) for image in rig.render(q)]
        config = rig.tracker_config.verify
        on = Verifier(rig.model, rig.cameras, dataclasses.replace(config, min_cap_samples=3)).verify(images, q)
        off = Verifier(rig.model, rig.cameras, dataclasses.replace(config, min_cap_samples=None)).verify(images, q)
        assert on.confidence == off.confidence and on.finger_support == off.finger_support, name
        assert on.confidence >= config.lost_below, name


@pytest.mark.parametrize("rig_name", ["mouse", "full-stereo"])
def test_a_verification_does_not_depend_on_the_ones_before_it(rig_name: str) -> None:
    """`Verifier` refills its buffers on every call (the silhouette mask, the per-sample
    evidence shared by the cameras): a state verifies to the same numbers whatever was verified
    before it (other states, blank frames where no sample is supported), with the same verifier
    or a fresh one."""
    from digiteyes_env.accuracy import ground_truth

    rig = digiteyes_env.rig(rig_name, noise_sigma=2.0, seed=0)
    model = rig.model
    truth = ground_truth(model, 40, 2)[::5]
    try:
        images = [rig.render(q) for q in truth]
    finally:
        rig.close()
    # The true states, their fingers bent further and further (supported less and less).
    fingers = [i for name in model.chain_names for i in model.chain_states(name)]
    states = [q.copy() for q in truth]
    for k, q in enumerate(states):
        q[fingers] += 0.02 * k
        states[k] = model.clip(q)
    blank = [np.zeros_like(image) for image in images[0]]
    config = rig.tracker_config.verify
    verifier = Verifier(rig.model, rig.cameras, config)
    first = [verifier.verify(image, q) for q, image in zip(states, images, strict=True)]
    again = []
    for i in reversed(range(len(states))):
        verifier.verify(blank, states[(i + 3) % len(states)])
        again.insert(0, verifier.verify(images[i], states[i]))
    fresh = [Verifier(rig.model, rig.cameras, config).verify(image, q) for q, image in zip(states, images, strict=True)]
    assert first == again == fresh  # every field, exactly
    assert len({evidence.support for evidence in first}) == len(states)  # each state its own evidence
    assert max(evidence.confidence for evidence in first) >= config.lost_below
