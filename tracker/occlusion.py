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
  closest-point computation per frame, whatever the number of pixels. The model's joint
  limits let neighbouring fingers pass through each other: two such capsules are not
  disjoint, either may be in front at a pixel, and each is taken as hidden by the other
  (`OcclusionConfig.interpenetrating`; measured: a finger in front along most of another's
  boundary but ordered behind it measured that link 4-8 px too narrow).

The rule (`OcclusionConfig`): a profile sample of link i that lies inside the region of a
nearer link j, dilated by `edge_band` pixels, is masked: no edge is searched for there, so
the boundary of the nearer link, which is a strong edge right beside the hidden link's
edges, is never taken for one of the hidden link's edges. Where a farther link's outline
runs beside link i, outside i's region dilated by `edge_band`, the samples within
`edge_band` of it are masked too (`OcclusionConfig.outline`).

Neighbouring links of one finger share their joint and are never ordered (their regions
always overlap at the joint). The link detector's profiles stay clear of a straight
finger's joints, but not of a bent one's: on the inner side of the bend the next link's
image covers the ends of this link's profiles, or runs a pixel beside them (measured: a
finger's middle link tilted 2-4 px at its end where its distal link bends towards the
camera). `OcclusionConfig.neighbours` masks the samples within `edge_band` of a neighbour's
image beyond the shared joint (before the joint lies the joint's disc, which both links'
images share: a straight finger masks nothing); it is off on every rig (its docstring says
why).

The palm joins each finger at its proximal link's base, as neighbouring links join at a
joint, but there the link detector's profiles do not stay clear of it: the first normals
of a proximal link cross the palm's boundary (a strong edge beside the finger's own) or
lie on the palm, where the finger's boundary is hidden or merges with the palm's. Such a
profile's edge pair is biased (measured: 0.9 px on the 3D-mouse thumb, which biased the
calibrated thumb and little finger by 1.3-1.5%). So (`OcclusionConfig.palm`) the samples
of every finger's proximal link that lie within `edge_band` of the palm box's image (its
projected corners' convex hull) are masked too.

Cost: candidate pairs are culled by their image bounding boxes (all pairs of a camera in one
broadcast test; a rig of several cameras tests, measures and orders every camera's pairs
together, `predict_occlusions`), then by the distance between their projected axes; only the
few overlapping pairs are ordered in 3D. The masks of a frame's link and tip profiles are one
pass (`OcclusionMap.row_masks`) over the rows of the links in an overlapping pair (those
whose box misses the pair's other link's dilated box dropped before any distance) and of
the proximal links; a proximal row meets the palm's polygon in one interval of its line,
one bound per polygon edge (so a frame without overlaps pays little for the palm's mask).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from tracker.camera import Camera
from tracker.checks import number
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
    """Mask the samples of a link, outside its own region dilated by `edge_band`, within
    `edge_band` of a farther link's outline (the farther link's boundary, seen beside this one)."""
    palm: bool = True
    """Mask the samples of each finger's proximal link within `edge_band` of the palm's
    image (module docstring)."""
    behind_palm: bool = True
    """The palm's mask covers, besides each finger's proximal link, every link the palm
    hides from the camera in part (`_links_behind_palm`): a finger curled under the palm or
    behind it. Random 3-D palm rotations put fingers behind the palm in most views."""
    neighbours: bool = False
    """Mask the samples of each link that lie within `edge_band` of a neighbouring link's
    image (same finger, sharing a joint) beyond their joint (`_beyond_joint`): where a
    finger bends, the next link's image covers or lies beside the ends of this link's
    profiles (on the inner side of the bend), whose edges there are the neighbour's, not this
    link's. Points before the joint are the shared joint's disc, which this link's own end
    covers too, so a straight finger masks nothing. Off on every rig: on full-stereo it held
    95 rather than 92 of 100 random static poses from the truth (pose seeds 2024, 7, 101, 202,
    303) but flagged 5.5% of the confidence pool's good frames, over the 5% bar (4.8% off;
    RESULTS.md, "Fingers that pass through each other, and a bent finger's next link")."""
    interpenetrating: bool = True
    """Two links whose capsules pass through each other (their axes closer than the sum of
    their radii: the model's joint limits let neighbouring fingers cross, and the renderer
    draws whichever surface is nearer at each pixel) have no separating plane, and either
    may be in front where their images overlap: each is taken as hidden by the other there.
    False: they are ordered at their axes' closest points like disjoint links."""
    crowd_band: float = 2.0
    """Pixels by which other links' regions are dilated when a tip search line is tested
    for crowding (`OcclusionMap.crowded`)."""
    min_visible: float = 0.5
    """A link whose normals see both predicted boundaries on fewer than this fraction of
    them contributes no feature (nor does its tip when its boundary is hidden): the
    stabiliser and the other features carry its state."""

    def __post_init__(self) -> None:
        for name in ("enabled", "outline", "palm", "behind_palm", "neighbours", "interpenetrating"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        for name in ("edge_band", "crowd_band"):
            number(name, getattr(self, name), minimum=0.0, unit="pixels")
        if not 0.0 <= number("min_visible", self.min_visible) <= 1.0:
            raise ValueError(f"min_visible must be a fraction within 0-1, got {self.min_visible!r}")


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
    """(p,) link index of each overlapping pair's farther link (a pair whose capsules pass
    through each other, `OcclusionConfig.interpenetrating`, is listed both ways round)."""
    occluder: np.ndarray
    """(p,) link index of each overlapping pair's nearer link (the other of such a pair)."""
    tip_link: np.ndarray
    """(n_chains,) the link that carries each fingertip (`HandModel.tip_link`)."""
    config: OcclusionConfig
    """The rule's settings."""
    palm: np.ndarray | None = None
    """(c, 2) the palm box's image, a convex polygon (pixels, in order); None: not masked."""
    palm_links: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    """Links whose samples near the palm's image are masked (each finger's proximal link)."""
    joined: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=int))
    """(p, 2) neighbouring links of one finger, the first's end joined to the second's start,
    whose samples beyond the joint in each other's image are masked (`OcclusionConfig.neighbours`;
    none: not masked)."""
    palm_pixels: np.ndarray | None = None
    """(8, 2) the palm box's corners projected (pixels, `HandModel.palm_corners` order) where the
    palm's image was predicted (`palm`); None: not projected."""

    @property
    def masks(self) -> bool:
        """Some samples may be masked: links overlap, or the palm masks the proximal links."""
        return len(self.hidden) > 0 or len(self.joined) > 0 or (self.palm is not None and len(self.palm_links) > 0)

    def masked(self, points: np.ndarray, owner: np.ndarray) -> np.ndarray:
        """Bool (r, q): which sample points (r, q, 2) of the rows of links `owner` (r,) hold
        no edge of their own link: those inside a nearer link's region dilated by
        `edge_band` (hidden, or on the nearer link's boundary), those outside the own
        link's dilated region within `edge_band` of a farther link's outline (the farther
        link's boundary, seen beside this one), those within `edge_band` of a neighbouring
        link's image beyond their shared joint (`OcclusionConfig.neighbours`), and those of
        proximal links within `edge_band` of the palm's image."""
        return self.row_masks(points, owner, crowding=False)[0]

    def crowded(self, points: np.ndarray, owner: np.ndarray) -> np.ndarray:
        """Bool (r,): rows of sample points (r, q, 2) of links `owner` (r,) that, outside
        their own link's region, enter the region of another overlapping link, nearer or
        farther, dilated by `crowd_band`. A tip search line that does is ambiguous (beyond
        the tip lies the other link's own end or outline, or a weak skin-on-skin boundary),
        so the tip is not measured."""
        return self.row_masks(points, owner, crowding=True)[1]

    def row_masks(self, points: np.ndarray, owner: np.ndarray, own_distance: np.ndarray | None = None,
              crowding: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """`masked` and (`crowding`; else all False) `crowded` of rows of sample points
        (r, q, 2) of links `owner` (r,; a link may own several rows), in one pass: only the
        rows of links in an overlapping pair are tested, and each row's distances from the
        pair's other link are computed once for both. `own_distance` (r, q): the points'
        distances from their own link's axis where the caller knows them (the link
        detector's normals start on the axis: their offsets), NaN rows where not; only read
        when links overlap. Each row is evenly spaced samples of a straight line (the
        detectors' profiles), so a proximal row meets the palm's dilated polygon in one
        interval of it (`_line_within`)."""
        out = np.zeros(points.shape[:2], dtype=bool)
        crowded = np.zeros(len(points), dtype=bool)
        owner = np.asarray(owner)
        band = self.config.edge_band
        if self.palm is not None and len(self.palm_links):  # rows of proximal links: near the palm
            near_palm = _rows_of(tuple(self.palm_links.tolist()), owner.dtype.str, owner.tobytes())
            if len(near_palm):
                out[near_palm] = _line_within(points[near_palm, 0], points[near_palm, -1], points.shape[1],
                                              _polygon_edges(self.palm), band)
        if len(self.joined):
            self._beyond_joint(points, owner, band, out)
        n_pairs = len(self.hidden)
        if n_pairs == 0:  # the usual frame: no link overlaps another
            return out, crowded
        # Every overlapping pair twice: for the hidden link's rows (the other is nearer),
        # then for the nearer link's rows (the other is farther).
        own = np.concatenate([self.hidden, self.occluder])
        other = np.concatenate([self.occluder, self.hidden])
        pair, rows = np.nonzero(own[:, None] == owner[None, :])
        if len(rows) == 0:
            return out, crowded
        own, other, nearer = own[pair], other[pair], pair < n_pairs
        # Most of these rows pass far from the pair's other link: a row whose box (a row is
        # a straight line, so its end samples bound it) misses the other link's box dilated
        # by every band tested below (and a pixel for rounding) has no sample within reach
        # of it, so it is dropped before the distances, the same masks for less arithmetic.
        reach = self.radius[other] + max(band, self.config.crowd_band if crowding else band) + 1.0
        first, last = points[rows, 0], points[rows, -1]  # (r, 2) each
        row_lo, row_hi = np.minimum(first, last), np.maximum(first, last)
        other_start, other_end = self.start[other], self.end[other]
        link_lo = np.minimum(other_start, other_end) - reach[:, None]
        link_hi = np.maximum(other_start, other_end) + reach[:, None]
        # NaN (behind the camera) compares False.
        near = np.logical_and.reduce((row_lo <= link_hi) & (row_hi >= link_lo), axis=1)
        if not near.any():
            return out, crowded
        pair, rows, own, other, nearer = pair[near], rows[near], own[near], other[near], nearer[near]
        pts = points[rows]
        d = point_segment_distance(pts, other_start[near][:, None], other_end[near][:, None])
        r_other = self.radius[other][:, None]
        hit = nearer[:, None] & (d <= r_other + band)  # inside a nearer link's dilated region
        if self.config.outline or crowding:
            if own_distance is None:
                d_own = point_segment_distance(pts, self.start[own][:, None], self.end[own][:, None])
            else:
                d_own = own_distance[rows]
                unknown = np.isnan(d_own[:, 0])
                if unknown.any():
                    d_own[unknown] = point_segment_distance(pts[unknown], self.start[own[unknown]][:, None],
                                                             self.end[own[unknown]][:, None])
            r_own = self.radius[own][:, None]
            if self.config.outline:  # a farther link's outline beside this one, outside its own region
                hit |= ~nearer[:, None] & (np.abs(d - r_other) <= band) & (d_own >= r_own + band)
            if crowding:
                entered = (d_own > r_own) & (d <= r_other + self.config.crowd_band)
                crowded[rows[entered.any(axis=1)]] = True
        # A row may be in several pairs; every write is True, so plain assignment is an "or".
        hit_pair, column = np.nonzero(hit)
        out[rows[hit_pair], column] = True
        return out, crowded


    def _beyond_joint(self, points: np.ndarray, owner: np.ndarray, band: float, out: np.ndarray) -> None:
        """Set in `out` (r, q) the samples of rows `points` (r, q, 2) of links `owner` (r,)
        that lie within `band` of a neighbouring link's image beyond their shared joint J:
        within the neighbour's radius plus `band` of its axis segment, on the far side of the
        line through J perpendicular to that axis (the near side is the joint's disc, the
        same for both links). A row is a straight line, so a row whose two ends lie on the
        near side has every sample there and is skipped before any distance."""
        first, second = self.joined[:, 0], self.joined[:, 1]
        own = np.concatenate([first, second])
        other = np.concatenate([second, first])
        # The joint and the neighbour's far end: the second's start and end, or the first's end and start.
        joint = np.concatenate([self.start[second], self.end[first]])
        far = np.concatenate([self.end[second], self.start[first]])
        pair, rows = np.nonzero(own[:, None] == owner[None, :])
        if len(rows) == 0:
            return
        axis = far[pair] - joint[pair]
        length2 = np.maximum((axis**2).sum(axis=1), 1e-12)
        ends = points[rows[:, None], [0, points.shape[1] - 1]]  # (r, 2, 2)
        t_ends = ((ends - joint[pair][:, None]) * axis[:, None]).sum(axis=2)
        beyond = (t_ends > 0).any(axis=1)  # NaN (behind the camera) compares False
        if not beyond.any():
            return
        pair, rows, axis = pair[beyond], rows[beyond], axis[beyond]
        pts = points[rows]
        rel = pts - joint[pair][:, None]
        t = (rel * axis[:, None]).sum(axis=2) / length2[beyond][:, None]
        d = point_segment_distance(pts, joint[pair][:, None], far[pair][:, None])
        hit = (t > 0) & (d <= self.radius[other[pair]][:, None] + band)
        hit_pair, column = np.nonzero(hit)
        out[rows[hit_pair], column] = True


@lru_cache(maxsize=8)
def joined_links(model: HandModel) -> np.ndarray:
    """(p, 2) neighbouring links of one finger, the first's end joined to the second's start
    (consecutive in their chain's links: the thumb's metacarpal and proximal links are two
    DH frames apart)."""
    chain = model.link_chain
    order = np.lexsort((model.link_frame, chain))  # links by chain, then along the chain
    same = chain[order[:-1]] == chain[order[1:]]
    joined = np.column_stack([order[:-1][same], order[1:][same]])
    joined.flags.writeable = False  # cached: shared by every call
    return joined


@lru_cache(maxsize=8)
def _pairs(model: HandModel) -> np.ndarray:
    """Bool (n_links, n_links): the link pairs (i < j) that can occlude each other, every
    pair except neighbours of one finger (they share a joint). Neighbours are consecutive
    in their chain's links, not in DH frames: the thumb's metacarpal and proximal links are
    two frames apart (the MCP abduction frame between them carries no link)."""
    chain = model.link_chain
    order = np.lexsort((model.link_frame, chain))  # links by chain, then along the chain
    rank = np.empty(model.n_links, dtype=int)
    rank[order] = np.arange(model.n_links)
    neighbours = (chain[:, None] == chain[None, :]) & (np.abs(rank[:, None] - rank[None, :]) <= 1)
    pairs = np.triu(~neighbours, k=1)
    pairs.flags.writeable = False  # cached: shared by every call
    return pairs


@lru_cache(maxsize=8)
def _camera_pairs(model: HandModel, n_cams: int) -> np.ndarray:
    """`_pairs` of `n_cams` cameras' links one after another (n_cams n_links square): the pairs
    within each camera's links (block diagonal)."""
    if n_cams == 1:
        return _pairs(model)
    pairs = np.kron(np.eye(n_cams, dtype=bool), _pairs(model))
    pairs.flags.writeable = False  # cached: shared by every call
    return pairs


@lru_cache(maxsize=8)
def _proximal_links(model: HandModel) -> np.ndarray:
    """Each finger's link that joins the palm (its first)."""
    return np.array([np.flatnonzero(model.link_chain == c)[0] for c in range(len(model.chains))
                     if np.any(model.link_chain == c)], dtype=int)


_BEHIND_FRACTIONS = np.array([0.18, 0.82])
"""Points along each link's axis tested for lying behind the palm (`_links_behind_palm`):
the ends of the span of the link detector's normals (`FeatureConfig.axis_range`)."""


@lru_cache(maxsize=8)
def _behind_palm_constants(model: HandModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For `_links_behind_palm`: the corners spanning the palm box's axes from corner 0, the
    thinnest (the mid-plane's normal) first (`BOX_CORNERS` order: corner 4 ix + 2 iy + iz);
    the axes' full lengths; the (3 n_links, 2 n_links) weights that take the links' axis end
    points to their `_BEHIND_FRACTIONS` points (fraction-major); and how far from the palm's
    centre, along its two long axes, a line of sight may cross the mid-plane and be hidden
    (half the palm, plus the link's radius), per point."""
    order = np.argsort(model.palm_half_extents)
    length = 2 * np.asarray(model.palm_half_extents, dtype=float)[order]
    n = model.n_links
    weights = np.zeros((len(_BEHIND_FRACTIONS), n, n, 2))
    weights[:, np.arange(n), np.arange(n), 0] = 1 - _BEHIND_FRACTIONS[:, None]
    weights[:, np.arange(n), np.arange(n), 1] = _BEHIND_FRACTIONS[:, None]
    reach = 0.5 * length[1:] + np.tile(model.link_radius, len(_BEHIND_FRACTIONS))[:, None]
    return np.array([4, 2, 1])[order], length, weights.reshape(-1, 2 * n), reach


def _links_behind_palm(model: HandModel, segments: np.ndarray, cams: Sequence[Camera], palm_corners: np.ndarray
                       ) -> list[np.ndarray]:
    """Per camera of `cams`, bool (n_links,): the links with a point of their axis
    (`_BEHIND_FRACTIONS`) that the palm hides from the camera: the line of sight from the
    point to the camera crosses the palm's mid-plane inside the palm's rectangle, grown by the
    link's radius. A finger curled under the palm, or lying behind it, is seen only where it
    comes out beside the palm; its profiles that reach the palm's image hold the palm's
    outline, not the finger's edges. The points in the palm's frame are the same for every
    camera, computed once; the orthographic cameras are tested together."""
    corner, length, weights, reach = _behind_palm_constants(model)
    c = palm_corners
    frame = (c[corner] - c[0]) / length[:, None]  # rows: the palm's axes, the normal first
    points = weights @ segments.reshape(-1, 3)
    local = (points - 0.5 * (c[0] + c[7])) @ frame.T
    out: dict[int, np.ndarray] = {}  # by camera
    # Along the line of sight p + t towards, the mid-plane is met at t = -height / rate;
    # the palm hides p when that is on the way to the camera (t > 0), inside the rectangle.
    views, directions = [], []  # the orthographic cameras, and the way back along each one's view
    for k, cam in enumerate(cams):
        rotation, translation = cam.cam_from_world[:3, :3], cam.cam_from_world[:3, 3]
        if cam.is_perspective:  # towards the eye
            towards = (-rotation.T @ translation - points) @ frame.T
            t = -local[:, 0] / np.where(towards[:, 0] == 0, np.inf, towards[:, 0])
            # (np.all and np.any, without their wrappers.)
            hidden = (t > 0) & np.logical_and.reduce(np.abs(local[:, 1:] + t[:, None] * towards[:, 1:]) <= reach,
                                                     axis=1)
            out[k] = np.logical_or.reduce(hidden.reshape(len(_BEHIND_FRACTIONS), -1), axis=0)
        else:  # against the viewing direction, the same for every point
            towards = frame @ -rotation[2]
            if towards[0] == 0:  # the palm seen edge-on hides nothing
                out[k] = np.zeros(model.n_links, dtype=bool)
            else:
                views.append(k)
                directions.append(towards)
    if views:
        towards = np.array(directions)  # (v, 3): each camera's t below is its own numbers
        t = local[:, 0] * (-1.0 / towards[:, :1])  # (v, points)
        hidden = (t > 0) & np.logical_and.reduce(np.abs(local[:, 1:] + t[:, :, None] * towards[:, None, 1:])
                                                 <= reach, axis=2)
        for k, links in zip(views, np.logical_or.reduce(hidden.reshape(len(views), len(_BEHIND_FRACTIONS), -1),
                                                        axis=1), strict=True):
            out[k] = links
    return [out[k] for k in range(len(cams))]


_NO_LINKS, _NO_JOINED = np.zeros(0, dtype=int), np.zeros((0, 2), dtype=int)
"""No overlapping pairs, no joined links (read-only: shared by the maps of every frame)."""
_NO_LINKS.flags.writeable = _NO_JOINED.flags.writeable = False


def predict_occlusion(model: HandModel, segments: np.ndarray, cam: Camera, start: np.ndarray, end: np.ndarray,
                      radius: np.ndarray, config: OcclusionConfig, palm_corners: np.ndarray | None = None
                      ) -> OcclusionMap:
    """The occlusion map of one camera. `predict_occlusions` is the same rule for several cameras
    in one pass: a change here is made there too (`tests/test_occlusion_speed.py` holds the two
    bit for bit).

    segments : (n_links, 2, 3) world end points of every link's axis (`HandModel.link_segments`).
    start, end : (n_links, 2) their projections (pixels); radius : (n_links,) projected radii.
    palm_corners : (8, 3) the palm box's world corners (`HandModel.palm_corners`); None (or
    `OcclusionConfig.palm` off, or a corner behind the camera): the palm masks nothing.
    Links behind the camera never occlude (their projections are not finite)."""
    reach = radius + 0.5 * config.edge_band
    lo, hi = np.minimum(start, end) - reach[:, None], np.maximum(start, end) + reach[:, None]
    palm, palm_links, pixels = None, _proximal_links(model), None
    joined = joined_links(model) if config.neighbours else _NO_JOINED
    if config.palm and palm_corners is not None:
        in_cam = palm_corners @ cam.cam_from_world[:3, :3].T + cam.cam_from_world[:3, 3]
        if not cam.is_perspective or np.minimum.reduce(in_cam[:, 2]) > 1e-3:
            pixels = cam.project_in_front(in_cam)
            corners = pixels.astype(np.float32)
            palm = cv2.convexHull(corners)[:, 0, :].astype(float)
            if config.behind_palm:
                # A point the palm hides projects inside the palm's image grown by the link's
                # radius: only when another link's box meets that is the 3-D test needed.
                # (fmax skips NaN, a link behind a perspective camera, at a fifth of nanmax's cost.)
                # (np.max, np.min and np.all are these reductions, without their wrappers.)
                grow = float(np.fmax.reduce(reach, initial=0.0))
                meets = np.logical_and.reduce((lo <= np.maximum.reduce(corners, axis=0) + grow)
                                              & (hi >= np.minimum.reduce(corners, axis=0) - grow), axis=1)
                meets[palm_links] = False
                if meets.any():  # the union, sorted (np.union1d's result at a fraction of its cost)
                    union = _links_behind_palm(model, segments, [cam], palm_corners)[0]
                    union[palm_links] = True
                    palm_links = np.flatnonzero(union)
    # Bounding boxes first (all pairs at once), then the segment distances of the pairs
    # whose boxes meet.
    below = (lo[:, None, 0] <= hi[None, :, 0]) & (lo[:, None, 1] <= hi[None, :, 1])  # box i starts before box j ends
    i, j = np.nonzero(_pairs(model) & below & below.T)  # NaN (behind the camera) compares False
    if len(i) == 0:
        return OcclusionMap(start, end, radius, _NO_LINKS, _NO_LINKS, model.tip_link, config, palm, palm_links, joined,
                            pixels)
    gap = _segment_distance_2d(start[i], end[i], start[j], end[j]) - radius[i] - radius[j] - config.edge_band
    overlap = gap < 0  # NaN (a point behind the camera) compares False
    i, j = i[overlap], j[overlap]
    if len(i) == 0:
        return OcclusionMap(start, end, radius, _NO_LINKS, _NO_LINKS, model.tip_link, config, palm, palm_links, joined,
                            pixels)
    link_radius = model.link_radius
    ci, cj, dist, unit, plane_point = _separating_planes(segments, i, j, link_radius)
    rotation, translation = cam.cam_from_world[:3, :3], cam.cam_from_world[:3, 3]
    if cam.is_perspective:
        eye = -rotation.T @ translation
        towards_camera = eye[None, :] - plane_point
    else:
        towards_camera = -rotation[2]  # the camera looks along +z (broadcast over the pairs)
    j_nearer = np.add.reduce(towards_camera * unit, axis=1) > 0
    # Axes that meet (interpenetrating links, dist ~ 0) give no plane: compare the depths of
    # the closest points instead.
    meet = dist < 1e-6
    if meet.any():
        depth_i = (ci[meet] @ rotation.T + translation)[:, 2]
        depth_j = (cj[meet] @ rotation.T + translation)[:, 2]
        j_nearer[meet] = depth_j < depth_i
    hidden = np.where(j_nearer, i, j)
    occluder = np.where(j_nearer, j, i)
    if config.interpenetrating:
        # Capsules that pass through each other have no separating plane, and either may be in
        # front where their images overlap: each is hidden by the other there (the pair twice).
        both = dist < link_radius[i] + link_radius[j]
        hidden, occluder = np.concatenate([hidden, occluder[both]]), np.concatenate([occluder, hidden[both]])
    return OcclusionMap(start, end, radius, hidden, occluder, model.tip_link, config, palm, palm_links, joined,
                            pixels)


def predict_occlusions(model: HandModel, segments: np.ndarray, cams: Sequence[Camera], start: np.ndarray,
                       end: np.ndarray, radius: np.ndarray, config: OcclusionConfig,
                       palm_corners: np.ndarray | None = None) -> list[OcclusionMap]:
    """`predict_occlusion` of every camera of `cams` at once, each camera's links one after
    another: start, end (n_cams n_links, 2) and radius (n_cams n_links,). The cameras' pairs
    are culled, measured and ordered in one set of array operations (a frame's few pairs cost
    numpy calls, not arithmetic), the same maps as camera by camera. For several cameras: one
    camera's `predict_occlusion` makes fewer calls."""
    n_cams, n_links = len(cams), model.n_links
    parts = [slice(c * n_links, (c + 1) * n_links) for c in range(n_cams)]  # each camera's links
    reach = radius + 0.5 * config.edge_band
    lo, hi = np.minimum(start, end) - reach[:, None], np.maximum(start, end) + reach[:, None]
    proximal = _proximal_links(model)
    joined = joined_links(model) if config.neighbours else _NO_JOINED
    palms: list[np.ndarray | None] = [None] * n_cams
    pixels: list[np.ndarray | None] = [None] * n_cams  # the box's corners, projected
    palm_links = [proximal] * n_cams
    if config.palm and palm_corners is not None:
        shown, shown_corners = [], []  # the cameras that see the whole box, and its corners' images
        for c, cam in enumerate(cams):
            in_cam = palm_corners @ cam.cam_from_world[:3, :3].T + cam.cam_from_world[:3, 3]
            if cam.is_perspective and not np.minimum.reduce(in_cam[:, 2]) > 1e-3:
                continue
            pixels[c] = cam.project_in_front(in_cam)
            corners = pixels[c].astype(np.float32)
            palms[c] = cv2.convexHull(corners)[:, 0, :].astype(float)
            shown.append(c)
            shown_corners.append(corners)
        if config.behind_palm and shown:
            # A point the palm hides projects inside the palm's image grown by the link's
            # radius: only when another link's box meets that is the 3-D test needed (every
            # camera's boxes tested at once; the growth in the corners' float32, as
            # `predict_occlusion` adds it).
            # (fmax skips NaN, a link behind a perspective camera, at a fifth of nanmax's cost.)
            # (np.max, np.min and np.all are these reductions, without their wrappers.)
            corners = np.array(shown_corners)  # (v, 8, 2)
            seen = slice(None) if len(shown) == n_cams else shown
            grow = np.fmax.reduce(reach.reshape(n_cams, n_links)[seen], axis=1, initial=0.0).astype(np.float32)
            box_lo, box_hi = lo.reshape(n_cams, n_links, 2)[seen], hi.reshape(n_cams, n_links, 2)[seen]
            meets = np.logical_and.reduce((box_lo <= (np.maximum.reduce(corners, axis=1) + grow[:, None])[:, None])
                                          & (box_hi >= (np.minimum.reduce(corners, axis=1) - grow[:, None])[:, None]),
                                          axis=2)
            meets[:, proximal] = False
            behind = [c for c, any_meets in zip(shown, np.logical_or.reduce(meets, axis=1).tolist(), strict=True)
                      if any_meets]
            if behind:
                for c, union in zip(behind, _links_behind_palm(model, segments, [cams[c] for c in behind],
                                                               palm_corners), strict=True):
                    union[proximal] = True  # the union, sorted (np.union1d's result at a fraction of its cost)
                    palm_links[c] = np.flatnonzero(union)
    # Bounding boxes first (all pairs of every camera at once: the pairs within each camera's
    # links), then the segment distances of the pairs whose boxes meet.
    below = (lo[:, None, 0] <= hi[None, :, 0]) & (lo[:, None, 1] <= hi[None, :, 1])  # box i starts before box j ends
    flat_i, flat_j = np.nonzero(_camera_pairs(model, n_cams) & below & below.T)  # NaN (behind the camera): False
    if len(flat_i):
        gap = (_segment_distance_2d(start[flat_i], end[flat_i], start[flat_j], end[flat_j])
               - radius[flat_i] - radius[flat_j] - config.edge_band)
        overlap = gap < 0  # NaN (a point behind the camera) compares False
        flat_i, flat_j = flat_i[overlap], flat_j[overlap]
    if len(flat_i) == 0:  # the usual frame
        return [OcclusionMap(start[part], end[part], radius[part], _NO_LINKS, _NO_LINKS, model.tip_link, config,
                             palms[c], palm_links[c], joined, pixels[c]) for c, part in enumerate(parts)]
    cam_of = flat_i // n_links  # each pair's camera (in order: `np.nonzero` goes row by row), its links there
    i, j = flat_i - cam_of * n_links, flat_j - cam_of * n_links
    link_radius = model.link_radius
    ci, cj, dist, unit, plane_point = _separating_planes(segments, i, j, link_radius)
    if any(cam.is_perspective for cam in cams):  # towards each pair's camera's eye, or against its view
        towards = np.array([_towards_camera(c) for c in cams])[cam_of]
        perspective = np.array([c.is_perspective for c in cams])[cam_of]
        towards[perspective] -= plane_point[perspective]
        j_nearer = np.add.reduce(towards * unit, axis=1) > 0
    else:  # against each camera's viewing direction, its +z: the negated sum's sign, the same numbers
        j_nearer = np.add.reduce(np.array([c.cam_from_world[2, :3] for c in cams])[cam_of] * unit, axis=1) < 0
    # Axes that meet (interpenetrating links, dist ~ 0) give no plane: compare the depths of
    # the closest points instead.
    meet = dist < 1e-6
    if meet.any():
        for c, cam in enumerate(cams):
            here = meet & (cam_of == c)
            if here.any():
                rotation, translation = cam.cam_from_world[:3, :3], cam.cam_from_world[:3, 3]
                depth_i = (ci[here] @ rotation.T + translation)[:, 2]
                depth_j = (cj[here] @ rotation.T + translation)[:, 2]
                j_nearer[here] = depth_j < depth_i
    hidden = np.where(j_nearer, i, j)
    occluder = np.where(j_nearer, j, i)
    # Capsules that pass through each other have no separating plane, and either may be in
    # front where their images overlap: each is hidden by the other there (the pair twice).
    both = dist < link_radius[i] + link_radius[j] if config.interpenetrating else None
    bounds = np.searchsorted(cam_of, np.arange(n_cams + 1)).tolist()  # each camera's pairs, one run
    maps = []
    for c, part in enumerate(parts):
        first, last = bounds[c], bounds[c + 1]
        hidden_c, occluder_c = _NO_LINKS, _NO_LINKS
        if last > first:
            hidden_c, occluder_c = hidden[first:last], occluder[first:last]
            if both is not None:
                both_c = both[first:last]
                hidden_c, occluder_c = (np.concatenate([hidden_c, occluder_c[both_c]]),
                                        np.concatenate([occluder_c, hidden_c[both_c]]))
        maps.append(OcclusionMap(start[part], end[part], radius[part], hidden_c, occluder_c, model.tip_link, config,
                                 palms[c], palm_links[c], joined, pixels[c]))
    return maps


def _towards_camera(cam: Camera) -> np.ndarray:
    """A perspective camera's eye (world), or the way back along an orthographic camera's
    viewing direction (it looks along its +z)."""
    rotation, translation = cam.cam_from_world[:3, :3], cam.cam_from_world[:3, 3]
    return -rotation.T @ translation if cam.is_perspective else -rotation[2]


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances from points p (..., 2) to segments a-b (..., 2), broadcasting."""
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    px, py = p[..., 0] - a[..., 0], p[..., 1] - a[..., 1]
    t = _unit_clip((px * dx + py * dy) / np.maximum(dx * dx + dy * dy, 1e-12))
    return np.hypot(px - t * dx, py - t * dy)


def _polygon_edges(polygon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The outward unit normals (c, 2) and offsets (c,) of the edge lines of a convex polygon
    (c, 2) (its vertices in order): a point p lies normal · p - offset beyond each line.
    A hull's handful of vertices in Python floats: the same IEEE operations, per edge, as
    numpy's on the arrays, at half the cost of a dozen small-array calls."""
    points = polygon.tolist()
    after = points[1:] + points[:1]
    # The signed area's sign says which way the vertices turn (summed as np.add.reduce sums).
    area2 = np.add.reduce(np.array([x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(points, after, strict=True)]))
    turn_x, turn_y = (1.0, -1.0) if area2 > 0 else (-1.0, 1.0)  # outward
    normal, offset = [], []
    for (x0, y0), (x1, y1) in zip(points, after, strict=True):
        nx, ny = (y1 - y0) * turn_x, (x1 - x0) * turn_y
        length = max(math.sqrt(nx * nx + ny * ny), 1e-12)
        nx, ny = nx / length, ny / length
        normal += (nx, ny)  # (flat: one array of floats is made faster than one of pairs)
        offset.append(nx * x0 + ny * y0)
    return np.array(normal).reshape(-1, 2), np.array(offset)


def _line_within(first: np.ndarray, last: np.ndarray, q: int, edges: tuple[np.ndarray, np.ndarray], band: float
                 ) -> np.ndarray:
    """Bool (r, q): which of q evenly spaced samples of each straight row from `first` to
    `last` (r, 2) (the detectors' profiles) lie within `band` of a convex polygon of `edges`
    (`_polygon_edges`): beyond none of its edge lines by more than `band` (the polygon dilated
    by `band` with mitred corners). A line meets that polygon in one interval of its parameter (one bound per
    edge line), so the cost is one bound per row and edge, not one distance per point and edge."""
    normal, offset = edges
    # Along the row first + u (last - first), u = sample / (q - 1): normal . p - offset - band
    # = a + u b <= 0 for every edge. A row parallel to an edge line (b = 0) is taken as barely
    # descending: its lower bound -a / b is then at most 0 (every sample) for a <= 0 and huge
    # (no sample) for a > 0, as the line's own test says. Edge-major (c, r): a reduction over
    # the few edges runs ~3x faster along the first axis, and the products come out that way
    # (the same numbers as the row-major products transposed); -a is taken as (offset + band)
    # less the product, the same number as the negated difference.
    minus_a = (offset + band)[:, None] - normal @ first.T  # (c, r)
    b = normal @ (last - first).T
    if not b.all():
        b[b == 0] = -1e-300
    bound = minus_a / b
    # (np.max and np.min are these reductions, without their wrappers' overhead.)
    lo = np.maximum.reduce(bound, axis=0, where=b < 0, initial=-np.inf)
    hi = np.minimum.reduce(bound, axis=0, where=b > 0, initial=np.inf)
    u = _row_fractions(q)
    return (u >= lo[:, None]) & (u <= hi[:, None])


@lru_cache(maxsize=32)
def _rows_of(links: tuple[int, ...], dtype: str, owner: bytes) -> np.ndarray:
    """Indices of the rows whose owner (an integer array of `dtype`, as bytes) is one of
    `links` (cached: a frame's rows and masked links are mostly the last frame's)."""
    owners = np.frombuffer(owner, dtype=dtype)
    table = np.zeros(max(max(links, default=-1), int(owners.max(initial=-1))) + 1, dtype=bool)
    table[list(links)] = True
    rows = np.flatnonzero(table[owners])
    rows.flags.writeable = False  # cached: shared by every call
    return rows


@lru_cache(maxsize=8)
def _row_fractions(q: int) -> np.ndarray:
    """The parameters u (q,) of q evenly spaced samples along a row, 0 .. 1 (`_line_within`)."""
    u = np.arange(q) / max(q - 1, 1)
    u.flags.writeable = False  # cached: shared by every call
    return u


def _segment_distance_2d(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """Distances (n,) between 2D segments a0-a1 and b0-b1 (n, 2): 0 where they cross. The
    four end-point distances and sides are computed in one stacked call each."""
    points = np.concatenate([a0, a1, b0, b1])
    seg0, seg1 = np.concatenate([b0, b0, a0, a0]), np.concatenate([b1, b1, a1, a1])
    d, p = seg1 - seg0, points - seg0
    dx, dy, px, py = d[:, 0], d[:, 1], p[:, 0], p[:, 1]
    # `point_segment_distance` of the points from the segments, on the differences made once.
    t = _unit_clip((px * dx + py * dy) / np.maximum(dx * dx + dy * dy, 1e-12))
    ends = np.minimum.reduce(np.hypot(px - t * dx, py - t * dy).reshape(4, -1), axis=0)
    side = (dx * py - dy * px).reshape(4, -1)  # which side of the other segment
    crossing = (side[0] * side[1] < 0) & (side[2] * side[3] < 0)
    return np.where(crossing, 0.0, ends)


def _unit_clip(x: np.ndarray) -> np.ndarray:
    """x clamped to [0, 1] (NaN stays NaN): np.clip's result at about half its overhead on
    the few-element arrays of one frame's pairs."""
    return np.minimum(np.maximum(x, 0.0), 1.0)


def _separating_planes(segments: np.ndarray, i: np.ndarray, j: np.ndarray,
                       link_radius: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per pair of links (i, j) with axes `segments` (n_links, 2, 3): the closest points of the
    two axes ci, cj (m, 3), their distance (m,), the unit vector from ci to cj (m, 3), and a
    point of the plane that separates the two capsules (m, 3): midway between their surfaces
    along that unit."""
    ci, cj = _closest_points_3d(segments[i, 0], segments[i, 1], segments[j, 0], segments[j, 1])
    between = cj - ci
    dist = np.sqrt(np.add.reduce(between**2, axis=1))
    unit = between / np.maximum(dist, 1e-12)[:, None]
    plane_point = ci + (link_radius[i] + 0.5 * (dist - link_radius[i] - link_radius[j]))[:, None] * unit
    return ci, cj, dist, unit, plane_point


def _closest_points_3d(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Closest points (n, 3) on segments p0-p1 and q0-q1 (n, 3) (Ericson, Real-Time
    Collision Detection, 5.1.9), vectorised. The five dot products are one Gram matrix per
    pair (one call, not five). A frame's few pairs take the segments' parameters in Python
    floats (`_FEW_PAIRS`): the same IEEE operations, without two dozen small-array calls."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    vectors = np.array((d1, d2, r)).transpose(1, 0, 2)  # (n, 3 vectors, 3); np.stack costs 4x
    gram = vectors @ vectors.transpose(0, 2, 1)
    if len(gram) <= _FEW_PAIRS:
        s, t = np.array([_segment_parameters(*row[0], *row[1][1:]) for row in gram.tolist()]).reshape(-1, 2).T
        return p0 + s[:, None] * d1, q0 + t[:, None] * d2
    a, b, c, e, f = gram[:, 0, 0], gram[:, 0, 1], gram[:, 0, 2], gram[:, 1, 1], gram[:, 1, 2]
    denom = a * e - b * b
    general = denom > 1e-18  # else parallel segments: any s, take 0
    s = np.where(general, _unit_clip((b * f - c * e) / np.where(general, denom, 1.0)), 0.0)
    t = (b * s + f) / np.maximum(e, 1e-18)
    # t outside [0, 1]: clamp it and recompute s for the clamped t.
    a_safe = np.maximum(a, 1e-18)
    s = np.where(t < 0, _unit_clip(-c / a_safe), np.where(t > 1, _unit_clip((b - c) / a_safe), s))
    t = _unit_clip(t)
    return p0 + s[:, None] * d1, q0 + t[:, None] * d2


_FEW_PAIRS = 6
"""Up to this many segment pairs `_closest_points_3d` solves one by one in Python floats (a
frame's usual one or two overlapping pairs: ~2 us a pair against ~15 us of numpy calls)."""


def _segment_parameters(a: float, b: float, c: float, e: float, f: float) -> tuple[float, float]:
    """`_closest_points_3d`'s parameters s, t of one pair from its Gram entries (d1·d1, d1·d2,
    d1·r, d2·d2, d2·r), the vectorised branch's operations in the same order (finite
    segments: no NaN to carry)."""
    denom = a * e - b * b
    s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > 1e-18 else 0.0  # else parallel: take 0
    t = (b * s + f) / max(e, 1e-18)
    if t < 0 or t > 1:  # clamp t and recompute s for the clamped t
        a_safe = max(a, 1e-18)
        s = min(max((-c if t < 0 else b - c) / a_safe, 0.0), 1.0)
    return s, min(max(t, 0.0), 1.0)
