"""Link and tip detectors (tracker.features) on synthetic images of known geometry.

Images are drawn with cv2 at 8× resolution (sub-pixel vertices via `shift`) and reduced
with INTER_AREA, which anti-aliases exactly: low-resolution pixel (u, v) covers the
high-resolution pixels [8u, 8u + 8) × [8v, 8v + 8), so a point (u, v) in the image's pixel
convention (integer values at pixel centres, as `cv2.remap` samples) is drawn at
high-resolution coordinates 8 (u, v) + 3.5.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from tracker.features import FeatureConfig, detect_links, detect_palm_edges, detect_tips

WIDTH, HEIGHT = 200, 150
SUPER = 8
SHIFT = 4  # fixed-point bits of the high-resolution vertices
BACKGROUND, FOREGROUND = 50.0, 200.0
CFG = FeatureConfig()


def _to_super(points: np.ndarray) -> np.ndarray:
    """Image points (n, 2) -> fixed-point high-resolution vertices (n, 2) int32."""
    hi = SUPER * np.asarray(points, dtype=float) + (SUPER - 1) / 2
    return np.round(hi * (1 << SHIFT)).astype(np.int32)


def _finish(
    canvas: np.ndarray, background: float, foreground: float, noise: float, rng: np.random.Generator | None
) -> np.ndarray:
    """High-resolution mask (0/1) -> float32 grey image with optional Gaussian noise."""
    cover = cv2.resize(canvas, (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA)
    image = background + (foreground - background) * cover
    if noise > 0:
        assert rng is not None
        image = image + rng.normal(0.0, noise, image.shape)
    return np.clip(np.rint(image), 0, 255).astype(np.float32)


def bar_image(
    p0,
    p1,
    half_width: float,
    *,
    cap: bool = False,
    background: float = BACKGROUND,
    foreground: float = FOREGROUND,
    noise: float = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """A bright bar of centre line p0 -> p1 and half width `half_width` (pixels) on a dark
    background; with `cap`, a filled circle of that radius centred on p1 rounds its end."""
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    d = (p1 - p0) / np.linalg.norm(p1 - p0)
    n = np.array([-d[1], d[0]])
    corners = np.array([p0 + half_width * n, p1 + half_width * n, p1 - half_width * n, p0 - half_width * n])
    canvas = np.zeros((HEIGHT * SUPER, WIDTH * SUPER), dtype=np.float32)
    cv2.fillPoly(canvas, [_to_super(corners)], 1.0, lineType=cv2.LINE_8, shift=SHIFT)
    if cap:
        centre = tuple(int(c) for c in _to_super(p1[None])[0])
        radius = round(SUPER * half_width * (1 << SHIFT))
        cv2.circle(canvas, centre, radius, 1.0, thickness=-1, lineType=cv2.LINE_8, shift=SHIFT)
    return _finish(canvas, background, foreground, noise, rng)


def _rotate(points: np.ndarray, centre: np.ndarray, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    return (points - centre) @ rot.T + centre


def _true_line(p0: np.ndarray, p1: np.ndarray, predicted_dir: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit normal [a, b] (oriented like the detector's: [-d_v, d_u] of the direction turned
    like the prediction) and rho of the line through p0, p1."""
    d = (p1 - p0) / np.linalg.norm(p1 - p0)
    if d @ predicted_dir < 0:
        d = -d
    normal = np.array([-d[1], d[0]])
    return normal, float(normal @ p0)


# A long bar (its ends well outside the searched part of the predicted link).
TRUE_P0 = np.array([25.3, 30.7])
TRUE_P1 = np.array([172.6, 112.2])
TRUE_HW = 6.0


def _prediction(offset_px: float, angle_deg: float, shrink: float = 0.25):
    """A predicted link axis: the middle part of the true bar, turned by `angle_deg` about
    its middle and moved `offset_px` along the normal."""
    mid = 0.5 * (TRUE_P0 + TRUE_P1)
    axis = TRUE_P1 - TRUE_P0
    start, end = TRUE_P0 + shrink * axis, TRUE_P1 - shrink * axis
    pts = _rotate(np.array([start, end]), mid, np.radians(angle_deg))
    d = (pts[1] - pts[0]) / np.linalg.norm(pts[1] - pts[0])
    pts = pts + offset_px * np.array([-d[1], d[0]])
    return pts[0], pts[1]


def _detect_one(image: np.ndarray, start, end, half_width: float, config: FeatureConfig = CFG):
    links = detect_links(
        image,
        np.asarray([start], dtype=float),
        np.asarray([end], dtype=float),
        np.array([half_width], dtype=float),
        config,
    )
    return links


# ---------------------------------------------------------------------- links
@pytest.mark.parametrize(
    ("offset_px", "angle_deg", "noise", "hw_scale"),
    [
        (3.0, 4.0, 0.0, 1.0),
        (-2.5, -3.0, 0.0, 1.0),
        (2.0, 5.0, 2.0, 1.0),
        (-3.5, 2.0, 2.0, 1.15),  # width predicted 15 % too large
        (1.5, -5.0, 2.0, 0.85),  # and 15 % too small
    ],
)
def test_detect_links_recovers_the_line(offset_px: float, angle_deg: float, noise: float, hw_scale: float) -> None:
    rng = np.random.default_rng(11)
    image = bar_image(TRUE_P0, TRUE_P1, TRUE_HW, noise=noise, rng=rng)
    assert image.dtype == np.float32
    start, end = _prediction(offset_px, angle_deg)
    links = _detect_one(image, start, end, TRUE_HW * hw_scale)
    assert links.found.shape == (1,) and links.found[0], "a clean bar must be found"
    pred_dir = (end - start) / np.linalg.norm(end - start)
    normal, rho = _true_line(TRUE_P0, TRUE_P1, pred_dir)
    assert np.isclose(np.linalg.norm(links.normal[0]), 1.0, atol=1e-9)
    angle_error = abs(
        np.arctan2(normal[0] * links.normal[0][1] - normal[1] * links.normal[0][0], normal @ links.normal[0])
    )
    assert angle_error < 0.01, f"line angle off by {angle_error:.4f} rad"
    # Offset: distance of the true centre line from the measured one over the searched
    # stretch of the link (comparing raw rho would mix in angle error × distance to the
    # image origin).
    along = np.linspace(*CFG.axis_range, 5)
    on_axis = start[None, :] + along[:, None] * (end - start)[None, :]
    on_true = on_axis - ((on_axis - TRUE_P0) @ normal)[:, None] * normal[None, :]
    offset = np.abs(on_true @ links.normal[0] - links.rho[0]).max()
    assert offset < 0.3, f"line offset off by {offset:.3f} px (angle error {angle_error:.4f} rad)"
    # Direction is the normal turned back, oriented like the prediction.
    np.testing.assert_allclose(links.direction[0], [links.normal[0][1], -links.normal[0][0]], atol=1e-12)
    assert links.direction[0] @ pred_dir > 0
    # The accepted midpoints lie on the true centre line.
    mids = links.midpoints[0][np.isfinite(links.midpoints[0][:, 0])]
    assert len(mids) >= CFG.min_edge_pairs
    assert np.abs(mids @ normal - rho).max() < 0.6 + 0.3 * noise


def test_detect_links_vectorised_over_links() -> None:
    """Several links in one call: each measured as if alone; a blank-area link is rejected."""
    image = bar_image(TRUE_P0, TRUE_P1, TRUE_HW)
    s1, e1 = _prediction(2.0, 3.0)
    s2, e2 = _prediction(-2.0, -2.0)
    s3, e3 = np.array([20.0, 130.0]), np.array([60.0, 140.0])  # nothing there
    links = detect_links(image, np.array([s1, s2, s3]), np.array([e1, e2, e3]), np.full(3, TRUE_HW), CFG)
    assert list(links.found) == [True, True, False]
    for k, (s, e) in enumerate(((s1, e1), (s2, e2))):
        alone = _detect_one(image, s, e, TRUE_HW)
        np.testing.assert_allclose(links.normal[k], alone.normal[0], atol=1e-9)
        np.testing.assert_allclose(links.rho[k], alone.rho[0], atol=1e-6)


def test_detect_links_rejects_blank_image() -> None:
    start, end = _prediction(0.0, 0.0)
    for level in (0.0, 120.0):
        image = np.full((HEIGHT, WIDTH), level, dtype=np.float32)
        assert not _detect_one(image, start, end, TRUE_HW).found[0]
    noise_only = (BACKGROUND + np.random.default_rng(3).normal(0, 2.0, (HEIGHT, WIDTH))).astype(np.float32)
    assert not _detect_one(noise_only, start, end, TRUE_HW).found[0]


def test_detect_links_rejects_low_contrast_stripe() -> None:
    start, end = _prediction(1.0, 2.0)
    # Control: the same geometry with a step well above min_contrast is found...
    strong = bar_image(TRUE_P0, TRUE_P1, TRUE_HW, foreground=BACKGROUND + 4 * CFG.min_contrast)
    assert _detect_one(strong, start, end, TRUE_HW).found[0]
    # ...a step of half min_contrast (its steepest gradient is at most that) is not.
    weak = bar_image(TRUE_P0, TRUE_P1, TRUE_HW, foreground=BACKGROUND + 0.5 * CFG.min_contrast)
    assert not _detect_one(weak, start, end, TRUE_HW).found[0]


def test_detect_links_rejects_implausible_width() -> None:
    start, end = _prediction(1.0, 2.0)
    wide = bar_image(TRUE_P0, TRUE_P1, TRUE_HW)
    # Predicted far narrower than the stripe (ratio 2.4 > width_ratio[1]).
    assert not _detect_one(wide, start, end, TRUE_HW / 2.4).found[0]
    narrow = bar_image(TRUE_P0, TRUE_P1, 2.0)
    # A stripe a third of the predicted width (ratio 0.33 < width_ratio[0]).
    assert not _detect_one(narrow, start, end, 6.0).found[0]
    # Control: the narrow stripe with a matching prediction is found.
    assert _detect_one(narrow, start, end, 2.0).found[0]


@pytest.mark.parametrize(
    ("start", "end"),
    [
        ((-60.0, -40.0), (-20.0, -10.0)),  # wholly off the image
        ((WIDTH + 10.0, 40.0), (WIDTH + 60.0, 80.0)),
    ],
)
def test_detect_links_rejects_prediction_off_image(start, end) -> None:
    image = bar_image((-40.0, 12.0), (170.0, 117.0), TRUE_HW)
    links = _detect_one(image, start, end, TRUE_HW)
    assert not links.found[0]
    assert np.isfinite(links.normal).all() and np.isfinite(links.rho).all()


def test_detect_links_rejects_short_link() -> None:
    image = bar_image(TRUE_P0, TRUE_P1, TRUE_HW)
    mid = 0.5 * (TRUE_P0 + TRUE_P1)
    d = (TRUE_P1 - TRUE_P0) / np.linalg.norm(TRUE_P1 - TRUE_P0)
    half = 0.4 * CFG.min_link_pixels
    assert not _detect_one(image, mid - half * d, mid + half * d, TRUE_HW).found[0]


def test_detect_links_rejects_large_turn() -> None:
    """A prediction turned far more than max_angle_change from the stripe is not matched."""
    image = bar_image(TRUE_P0, TRUE_P1, TRUE_HW)
    start, end = _prediction(0.0, np.degrees(CFG.max_angle_change) + 30.0, shrink=0.4)
    assert not _detect_one(image, start, end, TRUE_HW).found[0]


# ---------------------------------------------------------------------- tips
TIP_BASE = np.array([30.4, 110.3])
TIP_CENTRE = np.array([120.7, 52.2])
TIP_HW = 5.0


@pytest.mark.parametrize(
    ("along_px", "lateral_px", "noise"),
    [(3.0, 0.0, 0.0), (-3.0, 0.0, 0.0), (2.5, 0.5, 2.0), (-2.0, -0.5, 2.0), (0.0, 0.0, 2.0)],
)
def test_detect_tips_finds_bar_end(along_px: float, lateral_px: float, noise: float) -> None:
    rng = np.random.default_rng(5)
    image = bar_image(TIP_BASE, TIP_CENTRE, TIP_HW, cap=True, noise=noise, rng=rng)
    d = (TIP_CENTRE - TIP_BASE) / np.linalg.norm(TIP_CENTRE - TIP_BASE)
    n = np.array([-d[1], d[0]])
    predicted = TIP_CENTRE + along_px * d + lateral_px * n
    found, tip = detect_tips(image, predicted[None], d[None], np.array([TIP_HW]), CFG)
    assert found.shape == (1,) and found[0]
    # The measured centre lies on the search line through the prediction...
    assert abs((tip[0] - predicted) @ n) < 1e-9
    # ...within half a pixel of the true cap centre along the finger.
    along_error = (tip[0] - TIP_CENTRE) @ d
    assert abs(along_error) <= 0.5, f"tip off by {along_error:.3f} px along the finger"
    assert np.linalg.norm(tip[0] - TIP_CENTRE) <= 0.5 + abs(lateral_px)


def test_detect_tips_rejects_blank_and_off_image() -> None:
    d = np.array([[1.0, 0.0]])
    blank = np.full((HEIGHT, WIDTH), BACKGROUND, dtype=np.float32)
    found, _ = detect_tips(blank, np.array([[100.0, 75.0]]), d, np.array([TIP_HW]), CFG)
    assert not found[0]
    image = bar_image(TIP_BASE, TIP_CENTRE, TIP_HW, cap=True)
    found, _ = detect_tips(image, np.array([[-50.0, -50.0]]), d, np.array([TIP_HW]), CFG)
    assert not found[0]
    # A tip whose search line runs off the image is not trusted either.
    found, _ = detect_tips(image, np.array([[WIDTH - 3.0, 75.0]]), d, np.array([TIP_HW]), CFG)
    assert not found[0]


# ---------------------------------------------------------------------- palm edges
def _palm_edge_profiles(u: float, v0: float, v1: float, k: int = 8, reach: int = 6) -> np.ndarray:
    """Profiles (1, k, 2 reach + 1, 2) across a vertical edge predicted at u, from v0 to v1,
    running outwards along +u a pixel apart (as `Tracker` lays them out)."""
    v = v0 + (np.arange(k) + 0.5) / k * (v1 - v0)
    offsets = np.arange(-reach, reach + 1, dtype=float)
    at = np.zeros((1, k, len(offsets), 2))
    at[0, :, :, 0] = u + offsets[None, :]
    at[0, :, :, 1] = v[:, None]
    return at


@pytest.mark.parametrize("noise", [0.0, 2.0])
def test_detect_palm_edges_takes_the_outermost_edge(noise: float) -> None:
    # A bright face (u < 97.5), a grey face seen nearly edge-on (97.5 <= u < 100.3), the dark
    # table beyond: the silhouette is the grey face's outer boundary at u = 100.3, though the
    # crease at 97.5 is the stronger step (230 -> 140 against 140 -> 60).
    rng = np.random.default_rng(3)
    uu = np.arange(WIDTH)[None, :] + np.zeros((HEIGHT, 1))
    image = np.clip(60.0 + 80.0 * np.clip(100.3 - uu + 0.5, 0, 1) + 90.0 * np.clip(97.5 - uu + 0.5, 0, 1), 0, 255)
    image = np.clip(np.rint(image + rng.normal(0.0, noise, image.shape)), 0, 255).astype(np.uint8)
    edges = detect_palm_edges([image], _palm_edge_profiles(99.0, 30.0, 120.0), np.ones((1, 8), bool), 1.0, CFG)
    assert edges.found[0]
    normal, rho = edges.normal[0], edges.rho[0]
    assert abs(abs(normal[0]) - 1.0) < 1e-3
    assert abs(rho / normal[0] - 100.3) < 0.25, rho / normal[0]  # the edge's u, whichever way the normal turns


def test_detect_palm_edges_measures_only_what_is_shown() -> None:
    image = np.full((HEIGHT, WIDTH), 60, np.uint8)
    image[:, :100] = 220
    at = _palm_edge_profiles(100.0, 30.0, 120.0)
    shown = np.zeros((1, 8), bool)
    shown[0, :3] = True  # fewer than `min_edge_pairs` profiles
    assert not detect_palm_edges([image], at, shown, 1.0, CFG).found[0]
    assert detect_palm_edges([image], at, np.ones((1, 8), bool), 1.0, CFG).found[0]
    # The other polarity (a hand darker than the table) finds no edge here.
    assert not detect_palm_edges([image], at, np.ones((1, 8), bool), -1.0, CFG).found[0]


def test_detect_palm_edges_in_several_images_at_once_measures_each_as_alone() -> None:
    # Two cameras' edges in one call: each image sampled where its own edges ask, each with
    # its own noise threshold (the noisy image's would hide the quiet one's weak edge).
    rng = np.random.default_rng(5)
    quiet = np.full((HEIGHT, WIDTH), 60, np.uint8)
    quiet[:, :100] = 100  # a 40-grey step: found against a quiet image's threshold
    noisy = np.full((HEIGHT, WIDTH), 60.0)
    noisy[:, :120] = 220
    noisy = np.clip(np.rint(noisy + rng.normal(0.0, 12.0, noisy.shape)), 0, 255).astype(np.uint8)
    at = np.concatenate([_palm_edge_profiles(100.0, 30.0, 120.0), _palm_edge_profiles(120.0, 20.0, 110.0),
                         _palm_edge_profiles(100.0, 30.0, 120.0)])
    shown = np.ones((3, 8), bool)
    both = detect_palm_edges([quiet, noisy], at, shown, 1.0, CFG, image_of_edge=np.array([0, 1, 1]))
    alone = [detect_palm_edges([quiet], at[:1], shown[:1], 1.0, CFG),
             detect_palm_edges([noisy], at[1:], shown[1:], 1.0, CFG)]
    assert both.found.tolist() == [True, True, False]  # the noisy image has no edge at u = 100
    for field in ("found", "normal", "rho"):
        assert np.array_equal(getattr(both, field), np.concatenate([getattr(a, field) for a in alone]))
    with pytest.raises(ValueError, match="image_of_edge"):
        detect_palm_edges([quiet, noisy], at, shown, 1.0, CFG)
    with pytest.raises(ValueError, match="grouped by image"):  # each image's rows are one slice
        detect_palm_edges([quiet, noisy], at, shown, 1.0, CFG, image_of_edge=np.array([1, 0, 0]))
