"""Self-occlusion predicted by the model (Rehg & Kanade, "Visual tracking of self-occluding
articulated objects", ICCV 1995: the extension of DigitEyes to occlusion).

Each frame and camera, the predicted state gives every link's image region and depth order
analytically, without rendering:

- region: a link is a capsule (its axis segment swept by its radius), so its image is,
  to first order, a "stadium": the pixels within the projected radius of the projected axis
  segment (two lines and two end discs). Perspective shortens the radius with depth; the
  radius at the axis' mean depth is used, as the link detector predicts widths.
- order: two disjoint convex bodies are separated by a plane, and the one on the camera's
  side of it is in front wherever their images overlap. For two capsules the plane is
  perpendicular to the segment joining their axes' closest points, so one pair needs one
  closest-point computation per frame, whatever the number of pixels.

The rule (`OcclusionConfig`): a profile sample of link i that lies inside the region of a
nearer link j, dilated by `edge_band` pixels, is masked: no edge is searched for there, so
the boundary of the nearer link, which is a strong edge right beside the hidden link's
edges, is never taken for one of the hidden link's edges. Neighbouring links of one finger
share their joint and are never ordered (their regions always overlap at the joint, and
the link detector's profiles stay clear of the joints). Candidate pairs are culled by the
distance between their projected axes, so a frame without overlaps costs one vectorised
segment-distance test over all link pairs of a camera.

The palm joins each finger at its proximal link's base, as neighbouring links join at a
joint, but there the link detector's profiles do not stay clear of it: the first normals
of a proximal link cross the palm's boundary (a strong edge beside the finger's own) or
lie on the palm, where the finger's boundary is hidden or merges with the palm's. Such a
profile's edge pair is biased (measured: 0.9 px on the 3D-mouse thumb, which biased the
calibrated thumb and little finger by 1.3-1.5%). So (`OcclusionConfig.palm`) the samples
of every finger's proximal link that lie within `edge_band` of the palm box's image (its
projected corners' convex hull) are masked too.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from tracker.camera import Camera
from tracker.hand_model import HandModel


@dataclass(frozen=True)
class OcclusionConfig:
    """Occlusion predicted by the model (module docstring): the masking rule's settings."""

    enabled: bool = True
    """Mask profile samples hidden by nearer links; False is the 1994 tracker (no occlusion)."""
    edge_band: float = 2.0
    """Pixels by which a nearer link's predicted region is dilated before masking: its
    boundary edge (blurred over ~1 px by rendering or optics) plus the prediction's error
    at a normal frame-to-frame motion."""
    outline: bool = True
    palm: bool = True
    """Mask the samples of each finger's proximal link within `edge_band` of the palm's
    image (module docstring)."""
    crowd_band: float = 2.0
    """Pixels by which other links' regions are dilated when a tip search line is tested
    for crowding (`OcclusionMap.crowded`)."""
    min_visible: float = 0.5
    """A link whose normals see both predicted boundaries on fewer than this fraction of
    them contributes no feature (nor does its tip when its boundary is hidden): the
    stabiliser and the other features carry its state."""

    def __post_init__(self) -> None:
        if self.edge_band < 0:
            raise ValueError(f"edge_band must be >= 0 pixels, got {self.edge_band}")
        if not 0.0 <= self.min_visible <= 1.0:
            raise ValueError(f"min_visible must be a fraction in [0, 1], got {self.min_visible}")


@dataclass(frozen=True)
class OcclusionMap:
    """Which links hide which in one camera image, predicted from a state."""

    start: np.ndarray
    """(n_links, 2) predicted image axis start points (pixels)."""
    end: np.ndarray
    """(n_links, 2) predicted image axis end points (pixels)."""
    radius: np.ndarray
    """(n_links,) predicted image radius of each link (pixels)."""
    hidden: np.ndarray
    """(p,) link index of each overlapping pair's farther link."""
    occluder: np.ndarray
    """(p,) link index of each overlapping pair's nearer link."""
    tip_link: np.ndarray
    """(n_chains,) the link that carries each fingertip (`HandModel.tip_link`)."""
    config: OcclusionConfig
    """The rule's settings."""
    palm: np.ndarray | None = None
    """(c, 2) the palm box's image, a convex polygon (pixels, in order); None: not masked."""
    palm_links: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    """Links whose samples near the palm's image are masked (each finger's proximal link)."""

    @property
    def masks(self) -> bool:
        """Some samples may be masked: links overlap, or the palm masks the proximal links."""
        return len(self.hidden) > 0 or (self.palm is not None and len(self.palm_links) > 0)

    def masked(self, points: np.ndarray, owner: np.ndarray) -> np.ndarray:
        """Bool (r, q): which sample points (r, q, 2) of the rows of links `owner` (r,; each
        link owns at most one row) hold no edge of their own link: those inside a nearer
        link's region dilated by `edge_band` (hidden, or on the nearer link's boundary), and
        those outside the own link's dilated region within `edge_band` of a farther link's
        outline (the farther link's boundary, seen beside this one). Vectorised over the
        overlapping pairs."""
        out = np.zeros(points.shape[:2], dtype=bool)
        band = self.config.edge_band
        row_of = np.full(len(self.radius), -1)
        row_of[owner] = np.arange(len(owner))
        # Rows hidden by a nearer link.
        rows, other = row_of[self.hidden], self.occluder
        keep = rows >= 0
        if keep.any():
            rows, other = rows[keep], other[keep]
            d = _point_segment_distance(points[rows], self.start[other][:, None], self.end[other][:, None])
            np.logical_or.at(out, rows, d <= (self.radius[other] + band)[:, None])
        # Rows in front of a farther link: its outline beside them.
        rows, other, own = row_of[self.occluder], self.hidden, self.occluder
        keep = (rows >= 0) & self.config.outline
        if keep.any():
            rows, other, own = rows[keep], other[keep], own[keep]
            pts = points[rows]
            d = _point_segment_distance(pts, self.start[other][:, None], self.end[other][:, None])
            d_own = _point_segment_distance(pts, self.start[own][:, None], self.end[own][:, None])
            outline = (np.abs(d - self.radius[other][:, None]) <= band) & (d_own >= (self.radius[own] + band)[:, None])
            np.logical_or.at(out, rows, outline)
        # Rows of proximal links: near the palm.
        if self.palm is not None:
            rows = row_of[self.palm_links]
            rows = rows[rows >= 0]
            if len(rows):
                out[rows] |= _convex_distance(points[rows], self.palm) <= band
        return out

    def crowded(self, points: np.ndarray, owner: np.ndarray) -> np.ndarray:
        """Bool (r,): rows of sample points (r, q, 2) of links `owner` (r,; one row per link
        at most) that, outside their own link's region, enter the region of another
        overlapping link, nearer or farther, dilated by `crowd_band`. A tip search line that
        does is ambiguous (beyond the tip lies the other link's own end or outline, or a weak
        skin-on-skin boundary), so the tip is not measured."""
        out = np.zeros(len(points), dtype=bool)
        row_of = np.full(len(self.radius), -1)
        row_of[owner] = np.arange(len(owner))
        own = np.concatenate([self.hidden, self.occluder])
        other = np.concatenate([self.occluder, self.hidden])
        rows = row_of[own]
        keep = rows >= 0
        if not keep.any():
            return out
        rows, own, other = rows[keep], own[keep], other[keep]
        pts = points[rows]
        d_own = _point_segment_distance(pts, self.start[own][:, None], self.end[own][:, None])
        d = _point_segment_distance(pts, self.start[other][:, None], self.end[other][:, None])
        entered = (d_own > self.radius[own][:, None]) & (d <= (self.radius[other] + self.config.crowd_band)[:, None])
        np.logical_or.at(out, rows, entered.any(axis=1))
        return out


@lru_cache(maxsize=8)
def _pairs(model: HandModel) -> tuple[np.ndarray, np.ndarray]:
    """All link pairs (i < j) that can occlude each other: every pair except neighbours of
    one finger (they share a joint)."""
    i, j = np.triu_indices(model.n_links, k=1)
    chain, frame = model.link_chain, model.link_frame
    neighbours = (chain[i] == chain[j]) & (np.abs(frame[i] - frame[j]) <= 1)
    return i[~neighbours], j[~neighbours]


@lru_cache(maxsize=8)
def _proximal_links(model: HandModel) -> np.ndarray:
    """Each finger's link that joins the palm (its first)."""
    return np.array([np.flatnonzero(model.link_chain == c)[0] for c in range(len(model.chains))
                     if np.any(model.link_chain == c)], dtype=int)


def predict_occlusion(model: HandModel, segments: np.ndarray, cam: Camera, start: np.ndarray, end: np.ndarray,
                      radius: np.ndarray, config: OcclusionConfig, palm_corners: np.ndarray | None = None
                      ) -> OcclusionMap:
    """The occlusion map of one camera.

    segments : (n_links, 2, 3) world end points of every link's axis (`HandModel.link_segments`).
    start, end : (n_links, 2) their projections (pixels); radius : (n_links,) projected radii.
    palm_corners : (8, 3) the palm box's world corners (`HandModel.palm_corners`); None (or
    `OcclusionConfig.palm` off, or a corner behind the camera): the palm masks nothing.
    Links behind the camera never occlude (their projections are not finite)."""
    palm, palm_links = None, _proximal_links(model)
    if config.palm and palm_corners is not None:
        in_cam = palm_corners @ cam.cam_from_world[:3, :3].T + cam.cam_from_world[:3, 3]
        if not cam.is_perspective or (in_cam[:, 2] > 1e-3).all():
            corners = cam.project(palm_corners).astype(np.float32)
            palm = cv2.convexHull(corners)[:, 0, :].astype(float)
    i, j = _pairs(model)
    # Bounding boxes first (cheap), then the segment distances of the pairs whose boxes meet.
    reach = radius + 0.5 * config.edge_band
    lo, hi = np.minimum(start, end) - reach[:, None], np.maximum(start, end) + reach[:, None]
    boxes = np.all((lo[i] <= hi[j]) & (lo[j] <= hi[i]), axis=1)
    i, j = i[boxes], j[boxes]
    gap = _segment_distance_2d(start[i], end[i], start[j], end[j]) - radius[i] - radius[j] - config.edge_band
    overlap = gap < 0  # NaN (a point behind the camera) compares False
    i, j = i[overlap], j[overlap]
    if len(i) == 0:
        empty = np.zeros(0, dtype=int)
        return OcclusionMap(start, end, radius, empty, empty, model.tip_link, config, palm, palm_links)
    ci, cj = _closest_points_3d(segments[i, 0], segments[i, 1], segments[j, 0], segments[j, 1])
    link_radius = model.link_radius
    between = cj - ci
    dist = np.sqrt((between**2).sum(axis=1))
    unit = between / np.maximum(dist, 1e-12)[:, None]
    # The separating plane: midway between the two capsules' surfaces along the unit.
    plane_point = ci + (link_radius[i] + 0.5 * (dist - link_radius[i] - link_radius[j]))[:, None] * unit
    rotation, translation = cam.cam_from_world[:3, :3], cam.cam_from_world[:3, 3]
    if cam.is_perspective:
        eye = -rotation.T @ translation
        towards_camera = eye[None, :] - plane_point
    else:
        towards_camera = np.broadcast_to(-rotation[2], plane_point.shape)  # the camera looks along +z
    j_nearer = (towards_camera * unit).sum(axis=1) > 0
    # Axes that meet (interpenetrating links, dist ~ 0) give no plane: compare the depths of
    # the closest points instead.
    meet = dist < 1e-6
    if meet.any():
        depth_i = (ci[meet] @ rotation.T + translation)[:, 2]
        depth_j = (cj[meet] @ rotation.T + translation)[:, 2]
        j_nearer[meet] = depth_j < depth_i
    hidden = np.where(j_nearer, i, j)
    occluder = np.where(j_nearer, j, i)
    return OcclusionMap(start, end, radius, hidden, occluder, model.tip_link, config, palm, palm_links)


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances from points p (..., 2) to segments a-b (..., 2), broadcasting."""
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    px, py = p[..., 0] - a[..., 0], p[..., 1] - a[..., 1]
    t = np.clip((px * dx + py * dy) / np.maximum(dx * dx + dy * dy, 1e-12), 0.0, 1.0)
    return np.hypot(px - t * dx, py - t * dy)


def _convex_distance(p: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """How far points p (..., 2) lie outside the convex polygon (c, 2) (its vertices in order):
    the largest signed distance beyond its edges' lines, <= 0 inside (so `<= band` is the
    polygon dilated by band with mitred corners)."""
    edge = np.roll(polygon, -1, axis=0) - polygon
    area2 = (polygon[:, 0] * np.roll(polygon[:, 1], -1) - np.roll(polygon[:, 0], -1) * polygon[:, 1]).sum()
    normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1) * (1.0 if area2 > 0 else -1.0)  # outward
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    offset = (normal * polygon).sum(axis=1)
    return (p @ normal.T - offset).max(axis=-1)


def _segment_distance_2d(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """Distances (n,) between 2D segments a0-a1 and b0-b1 (n, 2): 0 where they cross."""
    def cross(o: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        return (p[:, 0] - o[:, 0]) * (q[:, 1] - o[:, 1]) - (p[:, 1] - o[:, 1]) * (q[:, 0] - o[:, 0])

    crossing = (cross(a0, a1, b0) * cross(a0, a1, b1) < 0) & (cross(b0, b1, a0) * cross(b0, b1, a1) < 0)
    ends = np.minimum(np.minimum(_point_segment_distance(a0, b0, b1), _point_segment_distance(a1, b0, b1)),
                      np.minimum(_point_segment_distance(b0, a0, a1), _point_segment_distance(b1, a0, a1)))
    return np.where(crossing, 0.0, ends)


def _closest_points_3d(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Closest points (n, 3) on segments p0-p1 and q0-q1 (n, 3) (Ericson, Real-Time
    Collision Detection, 5.1.9), vectorised."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e = (d1 * d1).sum(axis=1), (d2 * d2).sum(axis=1)
    f, c, b = (d2 * r).sum(axis=1), (d1 * r).sum(axis=1), (d1 * d2).sum(axis=1)
    denom = a * e - b * b
    s = np.where(denom > 1e-18, np.clip((b * f - c * e) / np.where(denom > 1e-18, denom, 1.0), 0.0, 1.0), 0.0)
    t = (b * s + f) / np.maximum(e, 1e-18)
    # t outside [0, 1]: clamp it and recompute s for the clamped t.
    s = np.where(t < 0, np.clip(-c / np.maximum(a, 1e-18), 0.0, 1.0), s)
    s = np.where(t > 1, np.clip((b - c) / np.maximum(a, 1e-18), 0.0, 1.0), s)
    t = np.clip(t, 0.0, 1.0)
    return p0 + s[:, None] * d1, q0 + t[:, None] * d2
