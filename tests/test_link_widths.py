"""The link detector's width tests against a neighbour's outline (`FeatureConfig.link_width_spread`,
`FeatureConfig.link_width_band`, and `FeatureConfig.link_width_near`, which keeps them to where
another link's predicted image lies beside the link), on synthetic bars drawn at 8x and
area-reduced (exact anti-aliasing)."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from tracker.features import FeatureConfig, detect_features, detect_links
from tracker.occlusion import OcclusionConfig, OcclusionMap

WIDTH, HEIGHT, SUPER, SHIFT = 200, 150, 8, 4
BACKGROUND, FOREGROUND = 50.0, 200.0
P0, P1, HALF_WIDTH = np.array([20.0, 60.0]), np.array([180.0, 85.0]), 6.0
SPREAD = FeatureConfig(link_width_spread=0.1)
BAND = FeatureConfig(link_width_band=(0.9, 1.1))
NEAR = FeatureConfig(link_width_spread=0.1, link_width_band=(0.9, 1.1), link_width_near=1.0)


def _image(polygons: list[np.ndarray]) -> np.ndarray:
    """Bright filled polygons (image pixels, (k, 2) each) on a dark background, float32."""
    canvas = np.zeros((HEIGHT * SUPER, WIDTH * SUPER), dtype=np.float32)
    for poly in polygons:
        hi = np.round((SUPER * poly + (SUPER - 1) / 2) * (1 << SHIFT)).astype(np.int32)
        cv2.fillPoly(canvas, [hi], 1.0, lineType=cv2.LINE_8, shift=SHIFT)
    cover = cv2.resize(canvas, (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA)
    return np.rint(BACKGROUND + (FOREGROUND - BACKGROUND) * cover).astype(np.float32)


def _axis(t0: float, t1: float, side: float) -> tuple[np.ndarray, np.ndarray]:
    """The ends of the axis P0 -> P1 between fractions t0, t1, moved `side` pixels along its normal."""
    d = (P1 - P0) / np.linalg.norm(P1 - P0)
    n = np.array([-d[1], d[0]])
    return P0 + t0 * (P1 - P0) + side * n, P0 + t1 * (P1 - P0) + side * n


def _bar(half_width: float, t0: float = 0.0, t1: float = 1.0, side: float = 0.0) -> np.ndarray:
    """The bar P0 -> P1 between fractions t0, t1 of it, `half_width` each side of its axis
    (moved `side` pixels along its normal)."""
    a, b = _axis(t0, t1, side)
    d = (P1 - P0) / np.linalg.norm(P1 - P0)
    n = np.array([-d[1], d[0]])
    return np.array([a + half_width * n, b + half_width * n, b - half_width * n, a - half_width * n])


LINK = (P0 + 0.25 * (P1 - P0), P0 + 0.75 * (P1 - P0))
"""The link predicted on the true axis (its middle half)."""


def _line_error(image: np.ndarray, config: FeatureConfig, half_width: float = HALF_WIDTH,
                others: list[tuple[np.ndarray, np.ndarray]] = ()) -> tuple[bool, float]:
    """`LINK` measured (with `others`, more links predicted at those axes, each `HALF_WIDTH`
    wide, in an occlusion map that masks nothing): found, and the measured line's largest
    distance (pixels) from the true axis at the ends of the searched span."""
    start, end = LINK
    starts = np.array([start] + [a for a, _ in others])
    ends = np.array([end] + [b for _, b in others])
    half_widths = np.array([half_width] + [HALF_WIDTH] * len(others))
    if others:
        empty = np.zeros(0, dtype=int)
        occlusion = OcclusionMap(start=starts, end=ends, radius=half_widths, hidden=empty, occluder=empty,
                                 tip_link=empty, config=OcclusionConfig())
        none = np.zeros((0, 2))
        links = detect_features(image, starts, ends, half_widths, none, none, np.zeros(0), config, occlusion)[0]
    else:
        links = detect_links(image, starts, ends, half_widths, config)
    span = [start + f * (end - start) for f in config.axis_range]
    return bool(links.found[0]), max(abs(float(links.normal[0] @ p - links.rho[0])) for p in span)


def test_a_neighbours_outline_beside_part_of_a_link_is_not_taken_for_its_edge() -> None:
    # A neighbour's outline merges with one boundary over the last 30% of the searched span: those
    # pairs are ~25% wider (inside width_ratio) and their midpoints ~1.5 px to one side.
    image = _image([_bar(HALF_WIDTH), _bar(HALF_WIDTH, 0.56, 0.75, side=3.0)])
    found, before = _line_error(image, FeatureConfig())
    assert found and before > 0.8  # the line tilts through them
    found, after = _line_error(image, SPREAD)
    assert found and after < 0.35 and before > 3 * after  # (the rest: 7 pairs' line extrapolated to the span's end)
    # Control: a clean bar keeps every pair and the same line.
    clean = _image([_bar(HALF_WIDTH)])
    assert _line_error(clean, SPREAD) == pytest.approx(_line_error(clean, FeatureConfig()))


def test_a_link_whose_every_pair_is_too_wide_is_not_found() -> None:
    # Every pair 1.2x the predicted width (the edges of something wider than the link): inside
    # width_ratio, found without the band, not with it.
    wide = _image([_bar(1.2 * HALF_WIDTH)])
    assert _line_error(wide, FeatureConfig())[0]
    assert not _line_error(wide, BAND)[0]
    narrow = _image([_bar(0.8 * HALF_WIDTH)])
    assert not _line_error(narrow, BAND)[0]
    # Control: the link's own width is found, on the same line.
    own = _image([_bar(HALF_WIDTH)])
    assert _line_error(own, BAND) == pytest.approx(_line_error(own, FeatureConfig()))


def test_the_width_tests_near_another_link_only_where_its_image_is_predicted_beside() -> None:
    # The neighbour of the first test, predicted where it is: its capsule reaches past the
    # link's boundary over the pairs it widens, so those are tested and dropped.
    neighbour = _axis(0.56, 0.75, 3.0)
    image = _image([_bar(HALF_WIDTH), _bar(HALF_WIDTH, *(0.56, 0.75), side=3.0)])
    before = _line_error(image, FeatureConfig(), others=[neighbour])[1]
    found, after = _line_error(image, NEAR, others=[neighbour])
    assert before > 0.8 and found and after < 0.35
    # Predicted far from the link, nothing is tested: the line tilts through the wide pairs as
    # without the tests (the spread alone would have dropped them).
    far = _axis(0.56, 0.75, 40.0)
    assert _line_error(image, NEAR, others=[far]) == pytest.approx(_line_error(image, FeatureConfig(), others=[far]))
    assert _line_error(image, SPREAD, others=[far])[1] < 0.35
    # A link 1.2x too wide with nothing predicted beside it is found (the band alone drops it).
    wide = _image([_bar(1.2 * HALF_WIDTH)])
    assert _line_error(wide, NEAR, others=[far])[0] and not _line_error(wide, BAND, others=[far])[0]
    # Its own next link, straight on and as wide, never reaches beside it: nothing is tested.
    next_link = (LINK[1], LINK[1] + (LINK[1] - LINK[0]))
    assert _line_error(wide, NEAR, others=[next_link])[0]


def test_full_stereo_lines_at_the_truth_lie_on_their_links() -> None:
    """Noise-free full-stereo images of random static poses (pose seeds 2024, 7) with the
    features measured at the true state: with both width tests kept to where another link's
    image lies beside the link (`link_width_near` 1 px; off on the rig: RESULTS.md), half as
    many measured link lines or fewer lie more than 1 px off the true axis at the link points
    (measured: 41 -> 19 of ~460; every pair and link tested, 17), and few lines are lost."""
    import digiteyes_env
    from digiteyes_env import hard_cases as hc
    from tracker import Tracker

    rig = digiteyes_env.rig("full-stereo", noise_sigma=0.0, seed=9)
    fcfg = rig.tracker_config.features
    near = replace(rig.tracker_config, features=replace(fcfg, link_width_band=(0.9, 1.1), link_width_spread=0.1,
                                                        link_width_near=1.0))
    counts = {}
    poses = [q for seed in (2024, 7) for q in hc.static_poses(rig, 20, seed)]
    images = [rig.render(q) for q in poses]
    rig.close()
    for name, config in (("near", near), ("without", rig.tracker_config)):
        off = total = 0
        for q, image in zip(poses, images, strict=True):
            trk = Tracker(rig.model, rig.cameras, q, config)
            measured, _ = trk.measure(trk.check_images(image), q, search="near", remember=False)
            segments = rig.model.link_segments(rig.model.forward(q))
            for cam, m in zip(rig.cameras, measured, strict=True):
                for j, link in enumerate(m.link_index):
                    a, b = segments[link]
                    uv = np.array([cam.project((1 - f) * a + f * b) for f in trk.config.link_points]).reshape(-1, 2)
                    off += int(np.abs(uv @ m.normal[j] - m.rho[j]).max() > 1.0)
                    total += 1
        counts[name] = (off, total)
    print(counts)
    assert counts["near"][0] <= 0.5 * counts["without"][0]
    assert counts["near"][1] >= 0.95 * counts["without"][1]  # few lines lost
