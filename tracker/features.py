"""Link and tip feature detectors (paper, section 3), vectorised over all links of a camera.

A link feature is the bisector of a finger link's two occluding boundaries, found by
searching along normals to the link's predicted image axis for two intensity edges of
opposite sign; the measured feature is the infinite line ``a u + b v - rho = 0`` with
``a² + b² = 1`` fitted to the edge-pair midpoints. A tip feature is the tip boundary found
beyond the last link along its axis, turned into a measured tip-centre point by stepping
back as far as the tip's image reaches beyond its centre (the tracker's prediction: one
projected radius, or in a perspective view where the sphere's off-axis image ends,
`FeatureConfig.tip_sphere_extent`). Features
that are not found cleanly (no edge pair, low contrast, implausible width, off the image, a
poor line fit) are rejected, never guessed.

The palm box's silhouette edges (`detect_palm_edges`, the full-hand rigs' fit) are single
edges of the hand's polarity, the outermost along each profile, fitted as lines too.

Image sampling is one ``cv2.remap`` call per camera for all links, and one per image for
the palm's edges.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from tracker.checks import integer, number
from tracker.occlusion import OcclusionMap, point_segment_distance


@dataclass(frozen=True)
class FeatureConfig:
    """Settings of the link and tip detectors (pixels and grey levels)."""

    samples_per_link: int = 10
    """Normals searched along each link's predicted axis."""
    axis_range: tuple[float, float] = (0.18, 0.82)
    """Fractions of the link's length covered by the normals (joint regions are ambiguous)."""
    profile_points: int = 81
    """Samples along each normal (and tip line): ~0.5 px apart on the full hand's links at
    640x480 (~0.35 px at 320x240, where these denser profiles cut the full hand's
    joint-angle error by a quarter)."""
    search_margin: float = 7.0
    """How far (pixels) beyond the predicted boundary an edge is searched for."""
    motion_margin: float = 0.0
    """Extra search margin per pixel of predicted image motion of a link or tip (given to
    `detect_features`): a prediction that extrapolates v is off by up to (1 + k) v at an
    abrupt reversal (k = `TrackerConfig.velocity_prediction`), so 2.5 covers it. 0 keeps the
    search fixed: where fingers lie side by side a finger's width apart (the full hand), a
    widened search takes the neighbour's edges. The mouse rig uses 2.5."""
    motion_allowance: float = 4.0
    """Image motion (pixels per frame) that `search_margin` already covers: only motion
    beyond it widens the search (a wider search with the same samples is coarser)."""
    pairs_where_overlapping: bool = False
    """Links predicted to overlap another (`tracker.occlusion`) take the edge-pair test too
    (the mouse rig: a finger crossing another; not where fingers lie side by side)."""
    max_search_margin: float = 45.0
    """Largest search margin (pixels); a widened search keeps `profile_points` samples, so it
    is a coarser search, refined by the tracker's second pass."""
    min_contrast: float = 10.0
    """Smallest edge step accepted (grey levels per pixel, central difference)."""
    noise_factor: float = 4.0
    """Edges must also exceed this many times the image's gradient noise, estimated each
    frame from the profiles (1.4826 × median |gradient|), so noise is not taken for edges."""
    width_ratio: tuple[float, float] = (0.55, 1.6)
    """Accepted measured/predicted link width ratios."""
    min_link_pixels: float = 6.0
    """Links shorter than this in the image are not measured."""
    min_edge_pairs: int = 4
    """Edge pairs needed to fit a link line."""
    max_line_rms: float = 1.2
    """Largest RMS distance (pixels) of the midpoints from the fitted line."""
    max_angle_change: float = 0.45
    """Largest angle (rad) between the predicted and measured link directions."""
    tip_lateral: tuple[float, ...] = (-0.4, 0.0, 0.4)
    """Lateral offsets (in projected radii) of the averaged tip search lines."""
    tip_measured_radius: bool = False
    """The tracker steps a measured tip boundary back by the finger's measured radius (half
    its links' measured widths, this image's) rather than the model's projected one. A
    shaded finger's edges lie a fraction of a pixel inside its silhouette (its dark limb):
    a link's two edges cancel it, the tip's one does not, so a tip measured one model radius
    back from its boundary lies that much short along the finger, and a single view, which
    sees the index's flexions nearly edge-on, trades them to match it. The mouse rig uses it
    (RESULTS.md, "The mouse rig's bars")."""
    tip_sphere_extent: bool = False
    """In a perspective view the tracker expects a tip's boundary where its sphere's image ends
    along the finger rather than one projected radius (alpha r / Z) beyond its centre, and
    steps the measured boundary back by that much. Off the optical axis a sphere's image is an
    ellipse stretched away from the image centre, so a finger pointing outwards reaches farther
    (0.3-0.5 px on a third of the mouse's random poses): one projected radius back, such a tip
    lay long and the single view traded the palm's turn against the index's flexions (seed
    226's return in view held 1.8-2.1 mm off from the truth; with it 0.15-0.5 mm). The mouse rig
    uses it, with `tip_measured_radius`: without that, the tip's shading (its boundary ~0.35 px
    inside the silhouette) is left uncorrected, which the stretch had partly offset (full-mono,
    40 noiseless poses: its tips measured at the truth a median 0.37 px short, spread 0.24 px,
    against 0.15 px and 0.32 px; its pools' good frames flagged 4.7% of 385 against 2.9% of 374)."""
    link_width_band: tuple[float, float] | None = None
    """A link whose median measured width (over its accepted edge pairs) lies outside this band
    of its predicted width is not found. Each pair passes `width_ratio` alone, but where a
    finger is seen nearly end-on, or its edges merge with a wider neighbour's outline, every
    pair is the same few pixels too wide or narrow and their midpoints sit a pixel or two to
    one side: a line measured off the link. None: no test."""
    link_width_spread: float | None = None
    """Edge pairs whose width differs from their link's median measured width by more than
    this fraction of it are dropped before the line fit. A link's own widths agree within the
    staircase of its point-sampled boundary (~4% of a full-stereo finger); where one of its
    boundaries runs into a neighbour's outline that pair is 10-20% wider or narrower and its
    midpoint 1.5-3 px to one side. None: no test."""
    link_width_near: float | None = None
    """`link_width_spread` and `link_width_band` test only where another link's predicted image
    comes within this many pixels of a link's predicted boundary (a pair whose either boundary
    point does; a link with such a pair): there a neighbour's outline can merge with the
    link's. None: they test every pair and link."""
    one_sided_links: bool = False
    """Measure a link from one boundary where the occlusion map makes its other unusable to
    the edge-pair test: hidden by a nearer link, or, on a nearer link, lying against the
    farther link it crosses (`_against_farther`: there a shaded limb before a brighter
    finger is an edge of the wrong sign, or none). On a normal with exactly one such
    boundary and no edge pair, the other boundary is the nearest edge, on its half of the
    normal and not hidden, to its predicted place, of the sign the link's last measured
    polarity gives it where that is known; the normal's midpoint is that edge moved inward
    by the predicted half width, and the line fit takes these with the edge pairs (their
    normals count as visible). Without it a finger crossing another has its links measured
    on neither side of the crossing. A shaded link's edges lie 0.05-0.15 px inside its
    silhouette (measured widths run 0.1-0.3 px narrow), so such a midpoint lies that much
    off the axis towards the unused side (`one_sided_measured_width` corrects it). Only links
    predicted to overlap another take it: the palm's mask, which hides one side of a proximal
    link on most frames, is left to the edge pairs (taking it there too cost the mouse 1.39x the
    1994 tracker on clean frames). The mouse rig uses it."""
    one_sided_measured_width: bool = False
    """A one-sided midpoint (`one_sided_links`) is put half the link's measured width inward
    (the median of its edge pairs in this image, where it has at least `MEASURED_WIDTH_PAIRS`)
    rather than half the predicted one: the boundary seen alone lies inside the silhouette by
    the shading, as both of a pair's do, and measured widths ran up to 1.6 px narrow of the
    prediction on a lifted index crossing its little finger (seed 358's return in view held
    2.7 mm off from the truth). The mouse rig uses it (RESULTS.md, "The mouse rig's bars")."""
    joined_union: bool = False
    """No edge pair on a normal whose predicted boundary lies inside the predicted image of the
    link it is joined to (its finger's next or last link, `detect_features`' `joined`): there
    the outline is the two links' union, not this link's side (the inner side of a bent joint,
    or a thicker neighbour's rounded end). Without it the normal by a joint bent 0.75 rad took
    a pair 0.7 px off the axis and held seed 403's curled index 2.3 mm off from the truth. Off on
    every rig: on the mouse it held a calibrated large hand's return 3.5 mm off, verified
    (RESULTS.md, "The mouse rig's bars"). The occlusion map's same-finger mask
    (`OcclusionConfig.neighbours`, also off) is the coarser rule: every sample within
    `edge_band` of the neighbour's image beyond the joint, which left seed 358 further off."""

    def __post_init__(self) -> None:
        for name, least in (("samples_per_link", 2), ("profile_points", 3), ("min_edge_pairs", 2)):
            integer(name, getattr(self, name), minimum=least)
        for name in ("search_margin", "max_line_rms", "max_angle_change"):
            number(name, getattr(self, name), positive=True, infinite_ok=True)
        for name in ("motion_margin", "motion_allowance", "max_search_margin", "min_contrast", "noise_factor",
                     "min_link_pixels"):
            number(name, getattr(self, name), minimum=0.0, infinite_ok=True)
        for name in ("pairs_where_overlapping", "tip_measured_radius", "tip_sphere_extent", "one_sided_links",
                     "one_sided_measured_width", "joined_union"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        _increasing_pair("axis_range", self.axis_range, 0.0, 1.0)
        _increasing_pair("width_ratio", self.width_ratio, 0.0, float("inf"))
        if self.link_width_band is not None:
            _increasing_pair("link_width_band", self.link_width_band, 0.0, float("inf"))
        if not (isinstance(self.tip_lateral, tuple) and self.tip_lateral):
            raise ValueError(f"tip_lateral must be a non-empty tuple of fractions of the tip's radius, "
                             f"got {self.tip_lateral!r}")
        for value in self.tip_lateral:
            number("tip_lateral", value)
        if self.link_width_spread is not None:
            number("link_width_spread", self.link_width_spread, positive=True)
        if self.link_width_near is not None:
            number("link_width_near", self.link_width_near, minimum=0.0)


def _increasing_pair(what: str, value: object, low: float, high: float) -> None:
    """ValueError unless `value` is a tuple (a, b) of numbers with low <= a < b <= high."""
    if not (isinstance(value, tuple) and len(value) == 2):
        raise ValueError(f"{what} must be a tuple (low, high), got {value!r}")
    a, b = (number(what, v, infinite_ok=True) for v in value)
    if not low <= a < b <= high:
        raise ValueError(f"{what} must be (low, high) with {low:g} <= low < high <= {high:g}, got {value!r}")


@dataclass(frozen=True)
class LinkMeasurements:
    """Link features measured in one image."""

    found: np.ndarray
    """Bool (n_links,): a clean line was measured."""
    normal: np.ndarray
    """(n_links, 2): unit normal [a, b] of each measured line (oriented like the prediction)."""
    rho: np.ndarray
    """(n_links,): line offset, a u + b v = rho."""
    direction: np.ndarray
    """(n_links, 2): unit direction of each measured line (oriented like the prediction)."""
    midpoints: np.ndarray
    """(n_links, samples_per_link, 2): edge-pair midpoints (NaN where none was accepted)."""
    polarity: np.ndarray
    """(n_links,): sign of the gradient at each measured link's first (left) boundary,
    +1 a link brighter than its left side, 0 where not found: the link's appearance, which
    a widened search of the next frame requires again."""
    width: np.ndarray
    """(n_links, samples_per_link): measured link widths (pixels) at each normal (NaN where
    no edge pair was accepted)."""
    visible: np.ndarray
    """(n_links,): fraction of each link's normals whose two predicted boundaries are not
    hidden by a nearer link (1 without an occlusion map; `tracker.occlusion`); with
    `FeatureConfig.one_sided_links`, whose boundaries are not both hidden."""


@lru_cache(maxsize=16)
def _grids(config: FeatureConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Constant sample grids of a config (cached: the same every frame): axis fractions,
    normalised profile offsets, tip lateral offsets, and the tip lines' cap offsets (a line
    at lateral offset λ r meets a round cap sqrt(1 - λ²) r beyond its centre)."""
    lateral = np.asarray(config.tip_lateral, dtype=float)
    return (
        np.linspace(*config.axis_range, config.samples_per_link),
        np.linspace(-1.0, 1.0, config.profile_points),
        lateral,
        np.sqrt(np.maximum(1.0 - lateral**2, 0.0)),
    )


@lru_cache(maxsize=64)
def _search_masks(n_link_rows: int, n_tips: int, n_points: int) -> np.ndarray:
    """Allowed samples of the stacked edge search: link rows twice (left half, then right
    half of each normal), then the tip rows (everywhere), shape (2 n_link_rows + n_tips, k)."""
    unit = np.linspace(-1.0, 1.0, n_points)
    return np.concatenate([np.broadcast_to(unit < 0, (n_link_rows, n_points)),
                           np.broadcast_to(unit > 0, (n_link_rows, n_points)),
                           np.ones((n_tips, n_points), dtype=bool)])


@lru_cache(maxsize=16)
def _unmasked_tips(n_tips: int, n_points: int) -> np.ndarray:
    """All False (n_tips, n_points): no tip sample hidden (cached: the same every frame)."""
    none = np.zeros((n_tips, n_points), dtype=bool)
    none.flags.writeable = False  # cached: shared by every call
    return none


@lru_cache(maxsize=16)
def _row_owners(n: int, s: int, tip_link: tuple[int, ...], n_lat: int) -> tuple[np.ndarray, np.ndarray]:
    """Which link owns each row of `detect_features`' stacked profiles (`s` normals of each of
    `n` links, then `n_lat` lines of each tip, carried by the links `tip_link`), and the link
    rows' indices (cached: the same every frame)."""
    owner = np.concatenate([np.repeat(np.arange(n), s), np.repeat(np.array(tip_link, dtype=int), n_lat)])
    rows = np.arange(n * s)
    owner.flags.writeable = rows.flags.writeable = False  # cached: shared by every call
    return owner, rows


def _edge_threshold(gradient: np.ndarray, config: FeatureConfig) -> float:
    """The edge strength a peak must exceed: `min_contrast`, raised in noisy images."""
    mag = np.abs(gradient).ravel()
    noise = 1.4826 * float(np.partition(mag, len(mag) // 2)[len(mag) // 2])  # the median, cheaply
    return max(config.min_contrast, config.noise_factor * noise)


OUTLIER_DISTANCE = 1.5
"""Midpoints farther than this (pixels) from a link's first line fit are dropped."""

MEASURED_WIDTH_PAIRS = 2
"""Edge pairs a link needs in an image for its median width to place its one-sided midpoints
(`FeatureConfig.one_sided_measured_width`); with fewer, the predicted width does."""


REMAP_ROW = 32_000
"""Samples per row of the `cv2.remap` map (its rows and columns must stay below 32767)."""


def sample(image: np.ndarray, coords: np.ndarray) -> np.ndarray:
    """Bilinear samples (float32, shape (m, k)) of a uint8 or float32 image at pixel
    coordinates (m, k, 2) = (u, v). Outside the image the border is replicated: a flat
    continuation holds no edge, so a profile that leaves the image finds nothing there
    rather than a false boundary at the image's rim.

    The samples go to `cv2.remap` as one long row: OpenCV splits a remap into stripes of
    map rows for its thread pool, and for the few thousand samples of a frame that costs
    more than it saves (OpenCV 5.1 spent 2.7x the CPU time on a (300, 9) map than on the
    same samples as one row; README, "OpenCV versions")."""
    m, k = coords.shape[:2]
    n = m * k
    flat = coords.reshape(1, n, 2).astype(np.float32)
    if n > REMAP_ROW:
        rows = -(-n // REMAP_ROW)
        flat = np.concatenate([flat, np.zeros((1, rows * REMAP_ROW - n, 2), np.float32)], axis=1)
        flat = flat.reshape(rows, REMAP_ROW, 2)
    values = cv2.remap(image, flat, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    # uint8 images are sampled as they are (converting a few thousand samples is cheaper
    # than the whole image; the interpolated values round to whole grey levels).
    return values.reshape(-1)[:n].reshape(m, k).astype(np.float32, copy=False)


def _nearest_edges(gradient: np.ndarray, offsets: np.ndarray, expected: np.ndarray, allowed: np.ndarray,
                   min_contrast: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each profile, the local extremum of |gradient| above `min_contrast` nearest to
    `expected` among `allowed` samples, with parabolic sub-sample refinement.

    gradient : (m, k) central differences at `offsets` (k,) pixels. expected : (m,).
    Returns (found (m,), position (m,) pixels, signed gradient (m,))."""
    mag = np.abs(gradient)
    peak = np.zeros_like(mag, dtype=bool)
    peak[:, 1:-1] = (mag[:, 1:-1] >= mag[:, :-2]) & (mag[:, 1:-1] > mag[:, 2:]) & (mag[:, 1:-1] > min_contrast)
    peak &= allowed
    distance = np.where(peak, np.abs(offsets[None, :] - expected[:, None]), np.inf)
    best = np.argmin(distance, axis=1)
    rows = np.arange(len(best))
    found = np.isfinite(distance[rows, best])
    inner = np.minimum(np.maximum(best, 1), mag.shape[1] - 2)
    left, centre, right = mag[rows, inner - 1], mag[rows, inner], mag[rows, inner + 1]
    curvature = left - 2 * centre + right
    peaked = curvature < 0
    shift = np.where(peaked, 0.5 * (left - right) / np.where(peaked, curvature, -1.0), 0.0)
    step = offsets[1] - offsets[0]
    position = offsets[inner] + np.minimum(np.maximum(shift, -0.5), 0.5) * step
    return found, position, gradient[rows, inner]


def _peaks(gradient: np.ndarray, allowed: np.ndarray, threshold: float) -> np.ndarray:
    """Bool (m, k): local maxima of |gradient| above `threshold` among `allowed` samples."""
    mag = np.abs(gradient)
    peak = np.zeros_like(mag, dtype=bool)
    peak[:, 1:-1] = (mag[:, 1:-1] >= mag[:, :-2]) & (mag[:, 1:-1] > mag[:, 2:]) & (mag[:, 1:-1] > threshold)
    return peak & allowed


def _edge_pairs(gradient: np.ndarray, offsets: np.ndarray, half_width: np.ndarray, allowed: np.ndarray,
                threshold: float, width_ratio: tuple[float, float], pixels: np.ndarray, polarity: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The widened search's robust edge-pair test. Candidates on each profile are pairs of
    consecutive edge peaks (no edge between them: a link's profile is smooth between its
    boundaries, while a pair spanning a gap and part of another finger has that finger's
    edge inside) of opposite signs, both `allowed`, whose separation is a plausible link
    width (`width_ratio` times the predicted 2 `half_width`, in units of `offsets`), the
    first of the sign `polarity` (m,) where that is not 0 (the other polarity is a dark gap
    between two bright things, or the reverse). Each profile takes the candidate whose
    midpoint is nearest the predicted axis (offset 0), a quarter of the width error added
    (`pixels`: pixels per offset unit, per row). Returns (found (m,), left offset (m,),
    right offset (m,))."""
    m = len(gradient)
    rows, cols = np.nonzero(_peaks(gradient, np.ones_like(allowed), threshold))  # sorted by row, then sample
    same = rows[:-1] == rows[1:]
    r, a, b = rows[:-1][same], cols[:-1][same], cols[1:][same]
    sign = np.sign(gradient[r, a])
    width = offsets[b] - offsets[a]
    ratio = width / (2 * half_width[r])
    ok = (allowed[r, a] & allowed[r, b] & (sign == -np.sign(gradient[r, b])) & (ratio > width_ratio[0])
          & (ratio < width_ratio[1]) & ((polarity[r] == 0) | (sign == polarity[r])))
    r, a, b = r[ok], a[ok], b[ok]
    score = (np.abs(offsets[a] + offsets[b]) / 2 + 0.25 * np.abs(width[ok] - 2 * half_width[r])) * pixels[r]
    order = np.lexsort((score, r))
    first = order[np.r_[True, r[order][1:] != r[order][:-1]]] if len(order) else order
    found = np.zeros(m, dtype=bool)
    left, right = np.zeros(m), np.zeros(m)
    found[r[first]] = True
    left[r[first]], right[r[first]] = offsets[a[first]], offsets[b[first]]
    return found, left, right


def detect_features(image: np.ndarray, start: np.ndarray, end: np.ndarray, half_width: np.ndarray,
                    tip_centre: np.ndarray, tip_direction: np.ndarray, tip_half_width: np.ndarray,
                    config: FeatureConfig, occlusion: OcclusionMap | None = None,
                    motion: tuple[np.ndarray, np.ndarray] | None = None, polarity: np.ndarray | None = None,
                    joined: np.ndarray | None = None) -> tuple[LinkMeasurements, np.ndarray, np.ndarray]:
    """Measure link lines and tip points around their predictions, in one sampling pass.

    image : uint8 or float32 (h, w).
    start, end : (n, 2) predicted pixel end points of each link's axis; half_width : (n,) its
        predicted projected radius (pixels).
    tip_centre : (t, 2) predicted tip-centre pixels; tip_direction : (t, 2) unit image
        direction of the finger's last link, pointing out of the finger; tip_half_width :
        (t,) how far beyond the centre the tip's boundary is expected along that direction
        (its projected radius, or its sphere's image's reach, `FeatureConfig.tip_sphere_extent`).
    occlusion : the predicted occlusion of this image (`tracker.occlusion`; tips in chain
        order): samples inside a nearer link's region hold no edge; a normal whose predicted
        boundary is hidden measures nothing; a link hidden on more than `min_visible` of its
        normals, or a tip whose boundary is hidden, is not found.
    motion : predicted image motion (pixels per frame) of each link (n,) and tip (t,): their
        search reaches `motion_margin` times its excess over `motion_allowance` farther (inf:
        `max_search_margin`, the widest search). A
        widened link search takes the edge pair of opposite signs and plausible width nearest
        the predicted axis anywhere on the normal (a link that moved more than its half width
        has both edges on one side),
        with the `polarity` (n,) of the link's last measurement where it is not 0.
    joined : (p, 2) links of one finger joined end to start (`tracker.occlusion.joined_links`),
        read with `FeatureConfig.joined_union`.
    Returns (links, tip_found (t,), tip_point (t, 2)).
    """
    fractions, unit, lateral_unit, cap = _grids(config)
    s, k = config.samples_per_link, config.profile_points
    n, t, n_lat = len(start), len(tip_centre), len(lateral_unit)

    # Link profiles: normals to the predicted axis at `s` points along it.
    axis = end - start
    # (Sums by np.add.reduce, as ndarray.sum takes them, without its wrapper.)
    length = np.sqrt(np.add.reduce(axis**2, axis=1))
    direction = axis / np.maximum(length, 1e-9)[:, None]
    normal = _normals(direction)
    centres = start[:, None, :] + fractions[None, :, None] * axis[:, None, :]  # (n, s, 2)
    if motion is None:
        link_margin, tip_margin = np.full(n, config.search_margin), np.full(t, config.search_margin)
    else:
        link_margin, tip_margin = _search_margins(motion[0], config), _search_margins(motion[1], config)
    reach = half_width + link_margin  # (n,)
    link_uv = centres[:, :, None, :] + (unit[None, :] * reach[:, None])[:, None, :, None] * normal[:, None, None, :]

    # Tip profiles: lines along the finger at lateral offsets, each shifted so that its
    # expected boundary sits at unit = 0 (then their average is unbiased).
    tip_normal = _normals(tip_direction)
    tip_reach = tip_half_width + tip_margin
    along = cap[None, :, None] * tip_half_width[:, None, None] + unit[None, None, :] * tip_reach[:, None, None]
    lateral = (lateral_unit[None, :] * tip_half_width[:, None])[:, :, None]
    tip_uv = (tip_centre[:, None, None, :] + along[..., None] * tip_direction[:, None, None, :]
              + lateral[..., None] * tip_normal[:, None, None, :])  # (t, l, k, 2)

    coords = np.concatenate([link_uv.reshape(n * s, k, 2), tip_uv.reshape(t * n_lat, k, 2)])
    profiles = sample(image, coords)  # (n s + t l, k)
    steps = np.concatenate([np.repeat(reach, s), np.repeat(tip_reach, n_lat)]) * (2.0 / (k - 1))
    gradient = np.zeros_like(profiles)
    gradient[:, 1:-1] = (profiles[:, 2:] - profiles[:, :-2]) / (2 * steps[:, None])
    link_grad = gradient[: n * s]
    # Lateral lines averaged against noise (the mean as np.mean takes it, without its overhead).
    tip_grad = np.add.reduce(gradient[n * s:].reshape(t, n_lat, k), axis=1) / n_lat

    # One edge search for everything: each link row twice (its left then its right boundary,
    # on normalised offsets so one offset vector serves every link), then the tips.
    m = n * s
    hw = np.repeat(half_width / reach, s)
    allowed = _search_masks(m, t, k)
    # Without a mask every sample is seen (None: nothing to test).
    seen = tip_seen = visible = link_hidden = one_sided = None
    if occlusion is not None and occlusion.masks:
        # Link and tip rows in one pass. A normal's samples lie |offset| from their own
        # link's axis (the normals start on it); a tip line's distances are computed.
        own_distance = None if len(occlusion.hidden) == 0 else np.concatenate(
            [np.repeat(np.abs(unit)[None, :] * reach[:, None], s, axis=0), np.full((t * n_lat, k), np.nan)])
        owner, rows = _row_owners(n, s, tuple(occlusion.tip_link.tolist()), n_lat)
        hidden, crowded_rows = occlusion.row_masks(coords, owner, own_distance)
        if hidden.any() or crowded_rows.any():  # else every sample stays seen
            link_hidden = hidden[:m]
            tip_rows_hidden, tip_rows_crowded = hidden[m:], crowded_rows[m:]
            # A tip line touched by no mask (the usual frame: the palm masks the proximal links
            # only) leaves its tip seen: tested first, as one reduction each.
            tips_masked = tip_rows_hidden.any() or tip_rows_crowded.any()
            if tips_masked:
                tip_hidden = np.logical_or.reduce(tip_rows_hidden.reshape(t, n_lat, k), axis=1)
                tip_crowded = np.logical_or.reduce(tip_rows_crowded.reshape(t, n_lat), axis=1)
            else:
                tip_hidden = _unmasked_tips(t, k)
            # (On booleans a > b is a & ~b: allowed where not hidden, in one call.)
            allowed = allowed > np.concatenate([link_hidden, link_hidden, tip_hidden])
            left = np.rint((1 - hw) * (0.5 * (k - 1))).astype(int)  # (the same products: 0.5 scales exactly)
            hidden_left, hidden_right = link_hidden[rows, left], link_hidden[rows, k - 1 - left]
            seen = ~(hidden_left | hidden_right).reshape(n, s)
            if config.one_sided_links and len(occlusion.hidden):
                # Only links that overlap another: a boundary the palm's mask hides is left
                # to the edge pairs (clean frames cost what they did).
                against = _against_farther(centres, normal, half_width, occlusion)
                unusable_left = hidden_left | against[..., 0].ravel()
                one_sided = (unusable_left ^ (hidden_right | against[..., 1].ravel())).reshape(n, s)
                crossing = np.zeros(n, dtype=bool)
                crossing[occlusion.hidden] = crossing[occlusion.occluder] = True
                one_sided &= crossing[:, None]
            # (The mean as np.mean takes it, the float sum divided by the count, without its overhead.)
            visible = np.add.reduce(seen if one_sided is None else seen | one_sided, axis=1, dtype=float) / s
            if tips_masked:  # (else every tip is seen: None, as without a mask)
                tip_seen = ~(tip_hidden[:, k // 2] | tip_crowded)
    threshold = _edge_threshold(gradient, config)
    expected = np.concatenate([-hw, hw, np.zeros(t)])
    # The edge-pair test where the search was widened, and where the occlusion map predicts
    # another link's edges beside this one's (the nearest edge there may be the other link's).
    widened = link_margin > config.search_margin + 0.5
    if occlusion is not None and len(occlusion.hidden):
        widened[np.concatenate([occlusion.hidden, occlusion.occluder])] |= config.pairs_where_overlapping
    wide = np.repeat(widened, s)
    if wide.any():  # widened rows: the best edge pair anywhere on the normal, refined below
        everywhere = np.ones((m, k), dtype=bool) if link_hidden is None else ~link_hidden
        sides = np.zeros(m) if polarity is None else np.repeat(polarity, s)
        paired, left_at, right_at = _edge_pairs(link_grad[wide], unit, hw[wide], everywhere[wide], threshold,
                                                config.width_ratio, np.repeat(reach, s)[wide], sides[wide])
        rows = np.flatnonzero(wide)
        expected[rows], expected[m + rows] = left_at, right_at
        allowed = allowed.copy()
        allowed[rows], allowed[m + rows] = everywhere[rows] & paired[:, None], everywhere[rows] & paired[:, None]
    found, pos, sign = _nearest_edges(np.concatenate([link_grad, link_grad, tip_grad]), unit, expected, allowed,
                                      threshold)
    reach_rep = np.repeat(reach, s)
    pos_l, pos_r = pos[:m] * reach_rep, pos[m:2 * m] * reach_rep
    width = pos_r - pos_l
    predicted = 2 * np.repeat(half_width, s)
    left_sign = np.sign(sign[:m])
    ok = (
        found[:m] & found[m:2 * m]
        & (left_sign == -np.sign(sign[m:2 * m]))
        & (width > config.width_ratio[0] * predicted)
        & (width < config.width_ratio[1] * predicted)
    ).reshape(n, s)
    if seen is not None:
        ok &= seen
    middle = 0.5 * (pos_l + pos_r)
    if config.joined_union and joined is not None and len(joined):
        inside = _inside_joined(centres, normal, start, end, half_width, joined)
        if inside is not None:
            ok &= ~inside
    if one_sided is not None and (one_sided & ~ok).any():
        # One boundary hidden or against a farther link, and no edge pair: the other boundary
        # alone (on its half of the normal), the midpoint half a predicted (or the link's
        # measured, `one_sided_measured_width`) width inward.
        ok = ok.ravel()  # a view: one-sided rows are set in place
        one = np.flatnonzero(one_sided.ravel() & ~ok)
        left_seen = ~unusable_left[one]
        side = np.where(left_seen, 1.0, -1.0)  # the seen edge's sign relative to the left edge's
        want = side * (0.0 if polarity is None else np.repeat(polarity, s)[one])
        grad = link_grad[one]
        allow = (~link_hidden[one] & ((unit < 0) == left_seen[:, None])
                 & ((want[:, None] == 0) | (np.sign(grad) == want[:, None])))
        inward = hw[one]
        if config.one_sided_measured_width:
            paired = ok.reshape(n, s) & np.isfinite(width.reshape(n, s))
            measured = np.add.reduce(paired, axis=1) >= MEASURED_WIDTH_PAIRS
            inward = np.where(measured, 0.5 * _median_widths(width.reshape(n, s), paired), half_width)[one // s] / (
                reach_rep[one])
        got, at, edge_sign = _nearest_edges(grad, unit, -side * hw[one], allow, threshold)
        ok[one] = got
        middle[one] = (at + side * inward) * reach_rep[one]
        left_sign[one] = side * np.sign(edge_sign)
        width[one] = np.nan
        ok = ok.reshape(n, s)
    if config.link_width_band is not None or config.link_width_spread is not None:
        widths = width.reshape(n, s)
        paired = ok & np.isfinite(widths)  # (a one-sided midpoint has no width)
        median = _median_widths(widths, paired)
        tested = np.ones((n, s), dtype=bool)
        if config.link_width_near is not None:
            tested = (np.zeros((n, s), dtype=bool) if occlusion is None
                      else _near_other_links(centres, normal, half_width, occlusion, config.link_width_near))
        if config.link_width_spread is not None:
            ok &= ~(paired & tested) | (np.abs(widths - median[:, None]) <= config.link_width_spread * median[:, None])
        if config.link_width_band is not None:
            ratio = median / (2 * half_width)
            ok &= ~(np.isfinite(ratio) & np.logical_or.reduce(tested, axis=1))[:, None] | (
                (ratio >= config.link_width_band[0]) & (ratio <= config.link_width_band[1]))[:, None]
    midpoints = centres + middle.reshape(n, s)[..., None] * normal[:, None, :]
    line_found, line_normal, rho, line_dir = _fit_lines(midpoints, ok, direction, config)
    if visible is None:
        visible = np.ones(n)
    elif occlusion is not None:
        line_found &= visible >= occlusion.config.min_visible
    links = LinkMeasurements(found=line_found & (length >= config.min_link_pixels), normal=line_normal, rho=rho,
                             direction=line_dir, midpoints=np.where(ok[..., None], midpoints, np.nan),
                             polarity=line_found * np.sign(
                                 np.add.reduce(np.where(ok, left_sign.reshape(n, s), 0), axis=1)),
                             width=np.where(ok, width.reshape(n, s), np.nan), visible=visible)
    tip_point = tip_centre + (pos[2 * m:] * tip_reach)[:, None] * tip_direction
    tip_found = found[2 * m:] if tip_seen is None else found[2 * m:] & tip_seen
    return links, tip_found, tip_point


def _median_widths(width: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Each link's median width (n,) over its `ok` pairs (width, ok: (n, s)); inf where none."""
    count = np.add.reduce(ok, axis=1)
    ordered = np.sort(np.where(ok, width, np.inf), axis=1)  # each link's accepted widths first
    rows = np.arange(len(width))
    return 0.5 * (ordered[rows, np.maximum(count - 1, 0) // 2] + ordered[rows, count // 2])


def _inside_joined(centres: np.ndarray, normal: np.ndarray, start: np.ndarray, end: np.ndarray,
                   half_width: np.ndarray, joined: np.ndarray) -> np.ndarray | None:
    """Bool (n, s): normals (at `centres` (n, s, 2), unit `normal` (n, 2)) either of whose
    predicted boundaries (half widths (n,) out) lies inside the predicted image of a link
    `joined` (p, 2) to this one (within its half width of its axis, links from `start` to `end`
    (n, 2)); None where none does.
    Where a joint bends by at most a right angle in the image, a boundary's distance from the
    neighbour's axis grows away from the joint, so the normals inside are the ones nearest it:
    each link is walked from the joint until a normal is not (in Python floats, the operations
    of `occlusion.point_segment_distance`: a frame's few pairs cost less than numpy calls), and
    only a pair bent back is tested at every normal."""
    centre, half, normals = centres.tolist(), half_width.tolist(), normal.tolist()
    ends, heads = start.tolist(), end.tolist()
    inside: np.ndarray | None = None
    for a, b in joined.tolist():
        (ax, ay), (jx, jy), (bx, by) = ends[a], heads[a], heads[b]
        bent_back = (jx - ax) * (bx - jx) + (jy - ay) * (by - jy) < 0
        # The first link from its last normal back, against the second's axis; the second
        # from its first normal on, against the first's.
        for own, other, order in ((a, b, range(len(centre[a]) - 1, -1, -1)), (b, a, range(len(centre[b])))):
            (sx, sy), (ex, ey) = ends[other], heads[other]
            dx, dy, r, reach = ex - sx, ey - sy, half[own], half[other]
            length2 = max(dx * dx + dy * dy, 1e-12)
            nx, ny = normals[own]
            for k in order:
                cx, cy = centre[own][k]
                hit = False
                for side in (-r, r):
                    px, py = cx + side * nx - sx, cy + side * ny - sy
                    t = min(max((px * dx + py * dy) / length2, 0.0), 1.0)
                    hit = hit or math.hypot(px - t * dx, py - t * dy) < reach
                if hit:
                    if inside is None:
                        inside = np.zeros(centres.shape[:2], dtype=bool)
                    inside[own, k] = True
                elif not bent_back:
                    break
    return inside


def _near_other_links(centres: np.ndarray, normal: np.ndarray, half_width: np.ndarray, occlusion: OcclusionMap,
                      gap: float) -> np.ndarray:
    """Bool (n, s): whether the point `gap` pixels outside either predicted boundary of each
    normal (normals at `centres` (n, s, 2), unit `normal` (n, 2), predicted half widths (n,))
    lies in another link's predicted image (the occlusion map's capsules): a neighbour beside
    the link, or its own next link bent towards that side (a straight finger's next link,
    as wide, never reaches there)."""
    n, s = centres.shape[:2]
    out = (half_width + gap)[:, None, None, None] * np.array([-1.0, 1.0])[None, None, :, None]
    points = (centres[:, :, None, :] + out * normal[:, None, None, :]).reshape(n, s * 2, 1, 2)
    inside = point_segment_distance(points, occlusion.start, occlusion.end) < occlusion.radius  # (n, 2s, n)
    inside[np.arange(n), :, np.arange(n)] = False  # not its own capsule
    return np.logical_or.reduce(inside.reshape(n, s, 2 * n), axis=2)


def _against_farther(centres: np.ndarray, normal: np.ndarray, half_width: np.ndarray,
                     occlusion: OcclusionMap) -> np.ndarray:
    """Bool (n, s, 2): whether the image just beyond (`edge_band`) each normal's left and right
    predicted boundary (normals at `centres` (n, s, 2), unit `normal` (n, 2), predicted half
    widths (n,)) lies on a farther link this link overlaps: that boundary is one finger
    against another, of either sign or none (a shaded limb before a brighter finger behind)."""
    n, s = centres.shape[:2]
    against = np.zeros((n, s, 2), dtype=bool)
    far, near = occlusion.hidden, occlusion.occluder
    if len(far) == 0:
        return against
    out = (half_width[near] + occlusion.config.edge_band)[:, None] * np.array([-1.0, 1.0])  # (p, 2)
    points = centres[near][:, :, None, :] + out[:, None, :, None] * normal[near][:, None, None, :]  # (p, s, 2, 2)
    a, ab = occlusion.start[far][:, None, None, :], (occlusion.end[far] - occlusion.start[far])[:, None, None, :]
    t = np.clip(np.add.reduce((points - a) * ab, axis=3) / np.maximum(np.add.reduce(ab**2, axis=3), 1e-9), 0.0, 1.0)
    distance = np.sqrt(np.add.reduce((points - a - t[..., None] * ab) ** 2, axis=3))
    np.logical_or.at(against, near, distance < occlusion.radius[far][:, None, None])
    return against


def _search_margins(motion: np.ndarray, config: FeatureConfig) -> np.ndarray:
    """The search margins (pixels) of features whose predictions moved `motion` (pixels per
    frame; inf: the widest search, whatever the gain, a fixed search's too): `search_margin`
    plus `motion_margin` times the motion beyond `motion_allowance`, at most `max_search_margin`."""
    widest = motion == np.inf
    extra = config.motion_margin * np.maximum(np.where(widest, 0.0, motion) - config.motion_allowance, 0.0)
    extra[widest] = config.max_search_margin
    return np.minimum(config.search_margin + extra, config.max_search_margin)


def _normals(direction: np.ndarray) -> np.ndarray:
    """The normals (-y, x) (n, 2) of directions (n, 2), written in place (a column stack of the
    same numbers costs several times more)."""
    normal = np.empty_like(direction)
    np.negative(direction[:, 1], out=normal[:, 0])
    normal[:, 1] = direction[:, 0]
    return normal


def detect_links(image: np.ndarray, start: np.ndarray, end: np.ndarray, half_width: np.ndarray,
                 config: FeatureConfig) -> LinkMeasurements:
    """Measure link lines around their predicted image axes (see `detect_features`)."""
    empty = np.zeros((0, 2))
    return detect_features(image, start, end, half_width, empty, empty, np.zeros(0), config)[0]


def _fit_lines(pts: np.ndarray, valid: np.ndarray, predicted_dir: np.ndarray, config: FeatureConfig
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Total-least-squares lines through each link's valid points (n, s, 2); the second pass
    drops points farther than `OUTLIER_DISTANCE` from the first line. Returns found, normal,
    rho, direction (oriented like the prediction)."""
    for pass_ in range(2):
        count = np.add.reduce(valid, axis=1)
        w = valid.astype(float)[..., None]
        mean = np.add.reduce(pts * w, axis=1) / np.maximum(count, 1)[:, None]
        centred = pts - mean[:, None, :]
        d = centred * w
        sxx, syy = np.add.reduce(d[..., 0] ** 2, axis=1), np.add.reduce(d[..., 1] ** 2, axis=1)
        sxy = np.add.reduce(d[..., 0] * d[..., 1], axis=1)
        angle = 0.5 * np.arctan2(2 * sxy, sxx - syy)
        direction = np.empty((len(pts), 2))  # filled in place (np.stack costs more than the trig)
        np.cos(angle, out=direction[:, 0])
        np.sin(angle, out=direction[:, 1])
        cos_change = np.add.reduce(direction * predicted_dir, axis=1)
        turn = cos_change < 0  # oriented like the prediction
        direction[turn] *= -1
        cos_change = np.abs(cos_change)
        normal = np.empty_like(direction)
        np.negative(direction[:, 1], out=normal[:, 0])
        normal[:, 1] = direction[:, 0]
        distance = np.abs(np.add.reduce(centred * normal[:, None, :], axis=2))
        outliers = valid & (distance > OUTLIER_DISTANCE)
        if pass_ == 1 or not outliers.any():  # refit only when the first fit had outliers
            break
        valid = valid & ~outliers
    count = np.add.reduce(valid, axis=1)
    rms = np.sqrt(np.add.reduce(np.where(valid, distance, 0.0) ** 2, axis=1) / np.maximum(count, 1))
    rho = np.add.reduce(normal * mean, axis=1)
    found = (count >= config.min_edge_pairs) & (rms <= config.max_line_rms) & (
        cos_change >= np.cos(config.max_angle_change)
    )
    return found, normal, rho, direction


def detect_tips(image: np.ndarray, centre: np.ndarray, direction: np.ndarray, half_width: np.ndarray,
                config: FeatureConfig) -> tuple[np.ndarray, np.ndarray]:
    """Measure fingertip centres: the tip boundary searched along each finger's axis (see
    `detect_features`). Returns (found (n,), tip centre (n, 2))."""
    empty = np.zeros((0, 2))
    _, found, tip = detect_features(image, empty, empty, np.zeros(0), centre, direction, half_width, config)
    return found, tip


@dataclass(frozen=True)
class PalmEdges:
    """The palm box's silhouette edges measured in one or more images (`detect_palm_edges`)."""

    found: np.ndarray
    """Bool (n_edges,): a clean line was measured along the edge."""
    normal: np.ndarray
    """(n_edges, 2): unit normal [a, b] of each measured line."""
    rho: np.ndarray
    """(n_edges,): line offset, a u + b v = rho."""


def detect_palm_edges(images: Sequence[np.ndarray], profiles_at: np.ndarray, shown: np.ndarray, polarity: float,
                      config: FeatureConfig, image_of_edge: np.ndarray | None = None) -> PalmEdges:
    """Measure the palm box's silhouette edges as lines, like the links' (paper, eq. 3).

    images : the grey images the edges are measured in (one camera's, or every camera's:
        all are measured in one vectorised pass).
    profiles_at : (n_edges, k, p, 2) pixel positions of p profile samples, 1 pixel apart and
        running outwards across the predicted silhouette edge (its middle sample on it), at k
        points along each edge (`Verifier.palm_outlines`' samples).
    shown : bool (n_edges, k): the image can show the edge there (it is on the predicted
        silhouette, with background predicted outside it: no finger in front of or behind it).
    polarity : +1 where the hand is brighter than what lies behind it.
    image_of_edge : (n_edges,) which of `images` each edge is measured in, non-decreasing (the
        edges grouped by image, as `np.nonzero` lists them); None: the one image.
    On each shown profile the outermost edge of the predicted polarity (the intensity falling
    outwards, for +1) above the detectors' noise threshold (each image's own) is the edge
    point, refined to a fraction of a pixel; a line is fitted to each edge's points as to a
    link's midpoints (`min_edge_pairs`, `max_line_rms`, `max_angle_change` against the
    predicted direction). Edges shorter in the image than `min_link_pixels` are not measured."""
    n_edges, k, p = profiles_at.shape[:3]
    along = profiles_at[:, -1, p // 2] - profiles_at[:, 0, p // 2]
    span = np.sqrt(np.add.reduce(along**2, axis=1))
    predicted_dir = along / np.maximum(span, 1e-9)[:, None]
    length = span * k / max(k - 1, 1)  # the samples lie at the middles of k equal parts
    rows = profiles_at.reshape(n_edges * k, p, 2)
    visible = shown.reshape(-1)
    if image_of_edge is None:
        if len(images) != 1:
            raise ValueError(f"detect_palm_edges needs image_of_edge to measure in {len(images)} images")
        image_of_edge = np.zeros(n_edges, int)
    # Each image's rows, a slice: sampled, and its noise threshold found, as if measured alone
    # (a frame's handful of edges: Python's lists are cheaper than numpy calls here).
    edge_images = image_of_edge.tolist()
    if edge_images != sorted(edge_images):
        raise ValueError("detect_palm_edges needs the edges grouped by image (image_of_edge non-decreasing)")
    bounds = [bisect.bisect_left(edge_images, i) * k for i in range(len(images) + 1)]
    parts = [(i, slice(lo, hi)) for i, (lo, hi) in enumerate(itertools.pairwise(bounds)) if hi > lo]
    values = np.empty(rows.shape[:2], np.float32)
    for i, part in parts:
        values[part] = sample(images[i], rows[part])
    # Outward drop of intensity (polarity +1) at samples 1 .. p-2, in grey levels per pixel.
    strength = polarity * 0.5 * (values[:, :-2] - values[:, 2:])
    threshold = np.full(len(rows), np.inf, np.float32)  # each image's own, from its shown profiles
    for _, part in parts:
        if visible[part].any():
            threshold[part] = _edge_threshold(strength[part][visible[part]], config)
    inner = strength[:, 1:-1]
    peak = (inner >= strength[:, :-2]) & (inner > strength[:, 2:]) & (inner > threshold[:, None])
    # The outermost such edge: where the box's face beside the silhouette edge is seen nearly
    # edge-on, its crease with the face in front is an edge of the same polarity a pixel or two
    # inside, often the stronger one (on the strongest, the full-stereo fit's palm drifted 3 mm
    # and its joints 10 degrees over a smooth motion).
    best = peak.shape[1] - 1 - np.argmax(peak[:, ::-1], axis=1)
    ok = peak.any(axis=1) & visible
    # The strengths before, at and after it (`inner` is `strength` one sample on), gathered
    # through their flat indices (the same entries as strength[row, best + 0..2], for less).
    width = strength.shape[1]
    left, centre, right = strength.reshape(-1)[(np.arange(0, len(best) * width, width) + best)[:, None] + _THREE].T
    curvature = left - 2 * centre + right
    # (np.clip as a minimum of a maximum: the same numbers, without np.clip's overhead.)
    shift = np.minimum(np.maximum(0.5 * (left - right) / np.where(curvature < 0, curvature, -1.0), -0.5), 0.5)
    offset = best + 2 + shift - p // 2  # pixels outwards from the predicted edge
    outwards = rows[:, p // 2 + 1] - rows[:, p // 2]
    points = (rows[:, p // 2] + offset[:, None] * outwards).reshape(n_edges, k, 2)
    found, normal, rho, _ = _fit_lines(points, ok.reshape(n_edges, k), predicted_dir, config)
    return PalmEdges(found=found & (length >= config.min_link_pixels), normal=normal, rho=rho)


_THREE = np.arange(3)
