"""The full hand's finger lines measured at the truth on noise-free images: where a bent
finger's next link lies beside a link's boundary, or two fingers pass through each other,
the occlusion masks (`OcclusionConfig.neighbours`, `interpenetrating`) leave that link's
line unbiased or unmeasured, never tilted (the fit's own bias from the truth; RESULTS.md,
"Self-occlusion predicted by the model")."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tracker import Tracker


def _line_errors(rig, q: np.ndarray, images: list[np.ndarray], **occlusion) -> dict[tuple[int, str], float]:
    """Per (camera, link) with a measured line: the largest distance (pixels) of the true
    link's residual points (`TrackerConfig.link_points`) from it, measured at the truth q
    with the rig's settings and these `OcclusionConfig` changes."""
    model, config = rig.model, rig.tracker_config
    config = dataclasses.replace(config, occlusion=dataclasses.replace(config.occlusion, **occlusion))
    trk = Tracker(model, rig.cameras, q, config)
    measured, _ = trk.measure(trk.check_images(images), q, remember=False)
    segments = model.link_segments(model.forward(q))
    out = {}
    for c, (cam, m) in enumerate(zip(rig.cameras, measured, strict=True)):
        for link, normal, rho in zip(m.link_index, m.normal, m.rho, strict=True):
            points = np.array([(1 - f) * segments[link, 0] + f * segments[link, 1] for f in config.link_points])
            out[c, model.link_names[link]] = float(np.abs(cam.project(points) @ normal - rho).max())
    return out


@pytest.mark.parametrize(("seed", "pose", "camera", "link", "mask"), [
    # The index's distal link bends towards the side camera and covers its middle link's last
    # normals (neighbours off: that line tilted 3.8 px at its end).
    (7, 6, 1, "index_middle", "neighbours"),
    # The index and middle fingers' proximal links pass through each other: the middle finger
    # is in front along most of the index's lower boundary, the index at their closest points
    # (interpenetrating off: the index measured 4-8 px too narrow, its line tilted 4.6 px).
    (2024, 10, 0, "index_proximal", "interpenetrating"),
])
def test_bent_and_interpenetrating_fingers_leave_no_tilted_line(rigs, seed: int, pose: int, camera: int, link: str,
                                                                mask: str) -> None:
    from digiteyes_env import hard_cases

    rig = rigs["full-stereo"]
    q = hard_cases.static_poses(rig, 20, seed=seed)[pose]
    images = rig.render(q)
    before = _line_errors(rig, q, images, **{mask: False})
    assert before[camera, link] > 3.0, before
    after = _line_errors(rig, q, images, **{mask: True})
    assert rig.tracker_config.occlusion.interpenetrating  # the rig's (`neighbours` is off on every rig)
    assert after.get((camera, link), 0.0) <= 1.0, after  # the link masked, or measured true
    assert len(after) >= 8, after  # the masks leave most lines measured
