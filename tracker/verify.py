"""Verification of a fitted hand state against image evidence the fit did not use.

The Gauss-Newton fit (`tracker.tracker`) matches link *midlines* (bisectors of edge pairs)
and tip points found near its prediction. A fit that has latched onto the wrong edges can
have a small residual, so the residual cannot say whether it is right. Here the fitted
state is checked against the image directly, in every camera: the model's predicted
occluding outline (both sides of every link capsule, its rounded fingertip, and the
silhouette edges of the palm box, which the paper's fit does not use at all; the full-hand
rigs' fit measures them as lines too, `TrackerConfig.palm_edge_weight`, so there the palm's
support is partly the fit's own evidence: RESULTS.md, "The palm's outline in the fit", for the
confidence bars measured with it) is sampled every few pixels, and a sample is *supported*
when the strongest edge across the outline there, within `VerifyConfig.reach` pixels, has
the predicted polarity (the hand brighter than what lies behind it) and lies within
`VerifyConfig.tolerance` pixels of the predicted outline.

Only outline the image can show is asked for: a sample whose outside is predicted to be
another part of the hand (fingers crossing, a finger over the palm) or off the image is not
counted; where a rig asks (`VerifyConfig.covered_distal_excused`), neither is a fingertip's
outline that something as bright as the hand covers, in the test of its distal part. A hand
hidden by an occluder, out of view, of another size or fitted to the wrong edges loses support
where the image contradicts the model.

The confidence of a frame is the smallest of: the palm's support and, for each *decisive*
finger whose outline is visible enough, the smaller of its whole outline's support and its
distal part's (its last link and tip: what a fingertip reading rests on), and, where a rig
asks (`VerifyConfig.min_cap_samples`), its rounded tip's where under half of it is supported.
Every finger's support is reported too. A frame is lost when the confidence is below
`VerifyConfig.lost_below`.

Each finger's own confidence (`Verification.finger_confidence`, what the 3D mouse's buttons
trust) rests on what is read of it: a decisive finger's as in the frame's confidence; another
finger's on its whole outline (a button reads the finger's abduction, its direction, which the
whole outline shows); a finger whose outline the image does not show enough of has none.

Generic over hand models (table or free palm) and cameras (perspective or orthographic):
it needs only the model's capsules, its palm box and the cameras.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from tracker.camera import Camera
from tracker.features import REMAP_ROW
from tracker.hand_model import BOX_CORNERS, BOX_EDGES, HandModel, HandPose

# The palm box (corners `BOX_CORNERS`, ±1 in units of its half extents): for each of its
# edges (`BOX_EDGES`) its two faces (face 2 k + (s > 0) is the face x_k = s).


def _edge_faces() -> np.ndarray:
    faces = []
    for a, b in BOX_EDGES:
        fixed = [k for k in range(3) if BOX_CORNERS[a, k] == BOX_CORNERS[b, k]]
        faces.append([2 * k + int(BOX_CORNERS[a, k] > 0) for k in fixed])
    return np.array(faces)


_EDGE_FACES = _edge_faces()


def _edge_turn(edge: int, face: int) -> float:
    """+1 when `face` (one of the edge's two), seen from outside the box, lies to the left of
    the edge's direction a -> b; -1 when to the right."""
    a, b = BOX_EDGES[edge]
    other = _EDGE_FACES[edge][1] if _EDGE_FACES[edge][0] == face else _EDGE_FACES[edge][0]
    outward, inward = np.zeros(3), np.zeros(3)
    outward[face // 2] = 1.0 if face % 2 else -1.0  # face 2 k + (s > 0) is x_k = s
    inward[other // 2] = -1.0 if other % 2 else 1.0  # across the face, away from the other one
    return float(np.sign(np.cross(BOX_CORNERS[b] - BOX_CORNERS[a], inward) @ outward))


def _palm_cases() -> tuple[np.ndarray, np.ndarray]:
    """Per case of the palm box's faces turned to the camera (each axis: none, + or - face; case
    9 a_x + 3 a_y + a_z): which box edges lie on its silhouette, uint8 (27, 12), and the sign
    of each such edge's image normal (-dy, dx) of its direction (dx, dy) that points outwards,
    away from its face turned to the camera, for a camera that does not mirror the image,
    float32 (27, 12) (1 elsewhere). The same for every model: computed once."""
    on_silhouette = np.zeros((27, len(BOX_EDGES)), np.uint8)
    outwards = np.ones((27, len(BOX_EDGES)), np.float32)
    for case in range(27):
        axes = (case // 9, case // 3 % 3, case % 3)
        facing = np.array([axes[k] == (1 if s > 0 else 2) for k in range(3) for s in (-1, 1)])
        on_silhouette[case] = facing[_EDGE_FACES[:, 0]] != facing[_EDGE_FACES[:, 1]]
        for e in np.flatnonzero(on_silhouette[case]):
            front = _EDGE_FACES[e][0] if facing[_EDGE_FACES[e][0]] else _EDGE_FACES[e][1]
            # The face to the left of (dx, dy) in the image, v downwards, lies at -(-dy, dx).
            outwards[case, e] = _edge_turn(e, front)
    return on_silhouette, outwards


_PALM_CASES = _palm_cases()
for _table in _PALM_CASES:  # shared by every Verifier
    _table.flags.writeable = False

_PERPENDICULAR = np.array([[0.0, 1.0], [-1.0, 0.0]], np.float32)
"""A unit direction (x, y) times this is its unit normal (-y, x)."""

_OFF_MASK = -2e9
"""A pad that puts a looked-up point beyond the silhouette mask (`Verifier._camera_constants`):
image points lie far nearer (a camera in front of the hand projects it within ~1e7 pixels)."""


@dataclass(frozen=True)
class VerifyConfig:
    """Settings of the verification (pixels and grey levels)."""

    side_samples: int = 5
    """Outline samples along each side of a link (fractions 0.1 .. 0.9 of its axis)."""
    tip_angles: tuple[float, ...] = (-0.9, -0.45, 0.0, 0.45, 0.9)
    """Angles (rad, from the finger's direction) of the samples on each rounded fingertip."""
    palm_edge_samples: int = 4
    """Samples along each silhouette edge of the palm box."""
    reach: int = 4
    """Half length (whole pixels, 1-pixel steps) of the profile read across the outline."""
    tolerance: float = 1.5
    """A sample is supported when the strongest edge on its profile lies this close (pixels)
    to the predicted outline and has the predicted polarity."""
    palm_tolerance: float = 2.5
    """`tolerance` for the palm's outline: the paper's fit places the palm only through the
    fingers' bases, so a good fit's palm outline may lie a pixel or two off (full hand,
    640x480, without `TrackerConfig.palm_edge_weight`)."""
    min_contrast: float = 12.0
    """Smallest edge accepted (grey levels per pixel)."""
    noise_factor: float = 5.0
    """Edges must also exceed this many times the gradient noise, 1.4826 × the median
    |gradient| at the profiles' outer ends (predicted background), so noise frames verify nothing."""
    polarity: float = 1.0
    """+1: the hand is brighter than what lies behind it (the testbed's dark table); -1: darker."""
    outside_offset: float = 3.0
    """A sample counts only where the point this far (pixels) outside the outline is
    predicted background (no other part of the hand) and inside the image."""
    min_finger_samples: int = 6
    """A finger's support enters the confidence only when this many of its outline samples
    are visible (all cameras together); a finger hidden or edge-on is not judged."""
    min_distal_samples: int = 4
    """A finger's distal part (last link and tip) is judged on its own only when this many of
    its samples are visible; a fingertip seen end-on is judged with its finger."""
    covered_distal_excused: bool = False
    """Judge a finger's distal part without its *overflowed* samples: unsupported ones where
    the image on the predicted outline is as bright as the hand (nearer the hand's grey than
    the table's, both the means of the supported samples' profile ends in that camera, where
    at least `min_finger_samples` are supported), as where an object of the hand's grey covers
    the fingertip; the finger's whole outline still counts them unsupported. Such a cover
    cannot be told from the hand reaching further than the model there (a fingertip fitted
    short of the true one), so this is for rigs whose fit holds the tip under it: two views do
    (full-stereo), while one view's fit follows the cover's edge and would leave the tip off
    unflagged (full-mono: 15 of its occluder case's 19 frames more than 5 mm off; RESULTS.md)."""
    min_cap_samples: int | None = None
    """Judge a decisive finger's rounded tip on its own: where at least this many of its tip's
    samples (`tip_angles`, all cameras together) are visible and fewer than `cap_support` of
    them are supported, the finger's support is at most that fraction. The distal part's sides
    can be supported while the tip is not (an object over the fingertip: the fit ends the
    finger short of it and lifts its tip, which the sides barely show from above); the tip is
    what the fingertip reading rests on. None: the tip is judged within its distal part only."""
    cap_support: float = 0.5
    """With `min_cap_samples`: a judged tip with fewer than this fraction of its visible samples
    supported is unsupported. (Half: a tip beside another finger, one or two of its samples
    against that finger's edge, is not.)"""
    decisive_fingers: tuple[str, ...] | None = None
    """Fingers whose support enters the confidence (None: all). The 3D mouse reads its cursor
    from the palm and the index finger; its other fingers are reported per finger."""
    lost_below: float = 0.6
    """The frame is lost when the confidence is below this. The mouse rig uses 0.7, chosen on
    its pooled hard cases so that frames > 5 mm off are flagged and frames within 2 mm are
    not (RESULTS.md); the full-hand rigs keep 0.6, which their accuracy motions pass unflagged."""

    def __post_init__(self) -> None:
        if self.side_samples < 1 or self.palm_edge_samples < 1:
            raise ValueError(f"VerifyConfig needs side_samples and palm_edge_samples >= 1, got {self}")
        if not (isinstance(self.reach, int) and self.reach >= 2 and 0 < min(self.tolerance, self.palm_tolerance)
                and max(self.tolerance, self.palm_tolerance) < self.reach):
            raise ValueError(f"VerifyConfig needs an integer reach >= 2 and 0 < tolerance < reach, got {self}")
        if not isinstance(self.covered_distal_excused, bool):
            raise ValueError(f"covered_distal_excused must be a bool, got {self.covered_distal_excused!r}")
        if self.min_cap_samples is not None and not (isinstance(self.min_cap_samples, int)
                                                     and not isinstance(self.min_cap_samples, bool)
                                                     and self.min_cap_samples >= 1):
            raise ValueError(f"min_cap_samples must be None or an int >= 1 (visible tip samples), "
                             f"got {self.min_cap_samples!r}")
        if not 0.0 < self.cap_support <= 1.0:
            raise ValueError(f"cap_support must be in (0, 1], got {self.cap_support}")
        if self.polarity not in (1.0, -1.0):
            raise ValueError(f"polarity must be +1 or -1, got {self.polarity}")
        if not 0.0 <= self.lost_below <= 1.0:
            raise ValueError(f"lost_below must be in [0, 1], got {self.lost_below}")


@dataclass
class Verification:
    """The evidence of one frame."""

    confidence: float
    """The smallest of the palm's and the judged decisive fingers' support, in [0, 1]."""
    support: float
    """Fraction of all visible outline samples supported (all cameras; 0 when none is visible)."""
    palm_support: float
    """Fraction of the palm's visible outline samples supported (0 when none is visible)."""
    finger_support: dict[str, float]
    """Per finger: the smaller of its outline's and its distal part's support (0 when none is
    visible; see `finger_judged`)."""
    finger_judged: dict[str, bool]
    """Per finger: enough of its outline was visible for its support to be judged."""
    samples: int
    """Visible outline samples (all cameras)."""
    reading_support: dict[str, float] = field(default_factory=dict)
    """Per finger that is not decisive (`VerifyConfig.decisive_fingers`): its whole outline's
    support, what is read of it (a button reads the finger's abduction, which the whole outline
    shows; the distal test would hold a right button whose fingertip the fit leaves a pixel or
    two short: RESULTS.md, "Per-finger confidence"). A decisive finger's reading rests on its
    fingertip too: its `finger_support`."""
    decisive: float | None = field(default=None, compare=False, repr=False)
    """`Verifier.decisive_support` of this evidence, where `Verifier.verify` made it (None: not
    made here; computed when asked)."""
    confidences: dict[str, float] | None = field(default=None, compare=False, repr=False)
    """`finger_confidence`, where `Verifier.verify` made it (None: computed when asked)."""

    def finger_confidence(self) -> dict[str, float]:
        """Per finger where judged, the support of what is read of it (`reading_support`, else
        `finger_support`); 0 where not judged: a finger the image does not show enough of is
        not verified by it (its button holds, `digiteyes_env.interface`). (It was the palm's
        support, "as sure as its hand"; a wrong finger fitted behind the palm or another finger
        then verified: RESULTS.md.)"""
        if self.confidences is not None:  # (made in the verification's own loop: a copy)
            return self.confidences.copy()
        judged, reading = self.finger_judged, self.reading_support
        if not reading:
            return {n: (s if judged[n] else 0.0) for n, s in self.finger_support.items()}
        return {n: (reading.get(n, s) if judged[n] else 0.0) for n, s in self.finger_support.items()}


def _ratio(num: float, den: float) -> float:
    return float(num) / float(den) if den > 0 else 0.0


class Verifier:
    """Checks states of `model` against images of `cameras` (see the module docstring)."""

    def __init__(self, model: HandModel, cameras: Sequence[Camera], config: VerifyConfig | None = None) -> None:
        self.model = model
        self.cameras = list(cameras)
        self.config = config or VerifyConfig()
        c = self.config
        names = model.chain_names
        if c.decisive_fingers is not None and not set(c.decisive_fingers) <= set(names):
            raise ValueError(f"decisive_fingers {c.decisive_fingers} must be fingers of the model: {names}")
        self._decisive = [i for i, n in enumerate(names) if c.decisive_fingers is None or n in c.decisive_fingers]
        self._decisive_names = [names[i] for i in self._decisive]
        # Per finger (`verify`'s tallies): its bin, its name, its distal part's bin, its tip's bin
        # (judged where `min_cap_samples` asks: else None), whether it is decisive, and whether its
        # reading is its whole outline (`Verification.reading_support`).
        self._chain_bins = [(i, n, len(names) + 1 + i,
                             None if c.min_cap_samples is None else 2 * len(names) + 1 + i,
                             i in self._decisive, i not in self._decisive)
                            for i, n in enumerate(names)]
        n_links, n_chains = model.n_links, len(names)
        self._n_links, self._n_chains = n_links, n_chains
        s = c.side_samples
        self._fractions = np.linspace(0.1, 0.9, s)
        self._tip_angles = np.asarray(c.tip_angles, dtype=float)
        self._offsets = np.arange(-c.reach, c.reach + 1, dtype=float)
        self._offsets_out = np.append(self._offsets, c.outside_offset).astype(np.float32)
        self._offset_column = self._offsets_out[:, None, None]
        # The projected points: first the silhouette mask's runs of link axis ends (a link that
        # starts where the one before it ended, the same frame origin, continues its run, so
        # each finger is drawn as one polyline: a joint's round cap once, not twice, the same
        # pixels), then each link's axis start and end, then the palm box's corners. Which
        # frame origins (chain, frame) they are; the corners, homogeneous (8, 4), are world
        # points in one product with the palm's pose.
        L, k_edge = n_links, c.palm_edge_samples
        run_chain, run_ends, runs = [], [], []
        for i, (chain, frame) in enumerate(zip(model.link_chain.tolist(), model.link_frame.tolist(), strict=True)):
            if not (i and model.link_chain[i - 1] == chain and model.link_frame[i - 1] == frame - 1):
                runs.append(len(run_ends))
                run_chain.append(chain)
                run_ends.append(frame - 1)
            run_chain.append(chain)
            run_ends.append(frame)
        self._runs = list(zip(runs, [*runs[1:], len(run_ends)], strict=True))
        self._n_run_points = r = len(run_ends)
        self._palm_corners = np.hstack([model.palm_box, np.ones((8, 1))])
        self._end_chain = np.concatenate([run_chain, np.repeat(model.link_chain, 2)])
        self._end_frame = np.concatenate([run_ends, np.stack([model.link_frame - 1, model.link_frame], axis=1).ravel()])
        # Their homogeneous origins' flat indices in the frames laid out (frame, chain, 4, 4).
        self._end_index = ((self._end_frame * n_chains + self._end_chain) * 16)[:, None] + np.arange(3, 16, 4)
        # Every outline sample is a fixed linear combination of per-frame basis rows: the
        # projected points after the runs (each link's axis start and end, then the palm box's
        # corners), then each link's radius x unit normal, then its radius x unit direction
        # (pixels). Precomputed once, one matrix product per frame.
        m = 2 * L + 8
        self._n_points = m
        rows, nrm_rows, bins, distal, cap, sample_link = [], [], [], [], [], []
        is_tip_link = np.zeros(n_links, bool)
        is_tip_link[model.tip_link] = True
        # The links' normals are combinations of the segments' unit frames (`outline`'s `frame`:
        # unit normals, then unit directions, of the links and then the palm box's edges).
        n_segments = L + len(BOX_EDGES)
        for i in range(L):
            for sign in (1.0, -1.0):
                for f in self._fractions:
                    w = np.zeros(m + 2 * L)
                    w[2 * i], w[2 * i + 1], w[m + i] = 1 - f, f, sign
                    wn = np.zeros(2 * n_segments)
                    wn[i] = sign
                    rows.append(w)
                    nrm_rows.append(wn)
                    bins.append(model.link_chain[i])
                    distal.append(n_chains + 1 + model.link_chain[i] if is_tip_link[i] else -1)
                    cap.append(-1)
                    sample_link.append(i)
        for ch, i in enumerate(model.tip_link):
            for a in self._tip_angles:
                w = np.zeros(m + 2 * L)
                w[2 * i + 1], w[m + i], w[m + L + i] = 1.0, np.sin(a), np.cos(a)
                wn = np.zeros(2 * n_segments)
                wn[i], wn[n_segments + i] = np.sin(a), np.cos(a)
                rows.append(w)
                nrm_rows.append(wn)
                bins.append(ch)
                distal.append(n_chains + 1 + ch)
                cap.append(2 * n_chains + 1 + ch)
                sample_link.append(i)
        self._n_link_samples = len(rows)
        for e, (a, b) in enumerate(BOX_EDGES):
            for t in (np.arange(k_edge) + 0.5) / k_edge:
                w = np.zeros(m + 2 * L)
                w[2 * L + a], w[2 * L + b] = 1 - t, t
                wn = np.zeros(2 * n_segments)
                wn[L + e] = 1.0  # its edge's normal (outwards: `_camera_constants`' "differences")
                rows.append(w)
                nrm_rows.append(wn)
                bins.append(n_chains)
                distal.append(-1)
                cap.append(-1)
        self._weights = np.array(rows, np.float32)
        if len(self._offsets) * len(self._weights) > REMAP_ROW:  # the profiles are read as one row
            raise ValueError(f"{len(self._weights)} outline samples are more than one cv2.remap row holds")
        self._normal_weights = np.array(nrm_rows, np.float32)
        self._bins = np.array(bins)
        self._distal = np.array(distal)
        self._cap = np.array(cap)
        # Segments (each link's axis, then each box edge) as differences of projected points.
        segment_ends = np.concatenate([np.arange(2 * L), 2 * L + BOX_EDGES.ravel()]).reshape(-1, 2)
        self._segment_difference = np.zeros((n_segments, m), np.float32)
        self._segment_difference[np.arange(n_segments), segment_ends[:, 0]] = -1.0
        self._segment_difference[np.arange(n_segments), segment_ends[:, 1]] = 1.0
        self._edge_of_sample = np.repeat(np.arange(len(BOX_EDGES)), k_edge)
        self._pad = int(np.ceil(c.reach + c.outside_offset)) + 2  # odd by default (`_camera_constants`)
        self._sample_link = np.array(sample_link)
        # Tally bins of every sample (its part), then again (its finger's distal part; the palm's
        # samples go to a spare bin that is dropped), and, with `min_cap_samples`, its finger's tip.
        n_bins = 2 * n_chains + 1 if c.min_cap_samples is None else 3 * n_chains + 1
        tallies = [self._bins, np.where(self._distal < 0, n_bins, self._distal)]
        if c.min_cap_samples is not None:
            tallies.append(np.where(self._cap < 0, n_bins, self._cap))
        self._tally = np.concatenate(tallies)
        self._rows = np.arange(len(self._weights))
        # Per sample, the profile positions close enough to the predicted outline.
        tolerance = np.where(self._bins == n_chains, c.palm_tolerance, c.tolerance)
        self._near = np.abs(self._offsets[1:-1])[None, :] <= tolerance[:, None]
        self._k_edge = k_edge
        # The same tallies as one product: sample i adds 1 to its bins' columns.
        self._tally_matrix = np.zeros((len(self._weights), n_bins + 1))
        np.add.at(self._tally_matrix, (np.tile(self._rows, len(self._tally) // len(self._rows)), self._tally), 1.0)
        self._tally_matrix = self._tally_matrix[:, :n_bins].copy()
        # The strongest edge on a profile, at its first position among equals (as np.argmax),
        # and whether that position is near, in one maximum: each strength times 16 plus a code
        # of its position, decreasing along the profile, odd where near (laid out (position,
        # sample), as the profiles).
        codes, code = np.zeros(self._near.shape, np.int16), np.full(len(self._weights), -1)
        for position in reversed(range(self._near.shape[1])):
            code = code + 1 + (((code + 1) % 2 == 1) != self._near[:, position])
            codes[:, position] = code
        if codes.max() >= 16:  # the code must fit below the strengths' factor of 16
            raise ValueError(f"VerifyConfig reach {c.reach} (tolerance {c.tolerance}, palm_tolerance "
                             f"{c.palm_tolerance}) gives profiles too long for the verifier's edge code: "
                             "take a smaller reach (5 or less with the default tolerances)")
        self._codes = np.ascontiguousarray(codes.T)
        self._codes_below: dict[int, np.ndarray] = {}  # `verify`'s codes less 16 x twice a threshold, by that
        self._palm_half = np.asarray(model.palm_half_extents, dtype=float)
        # Per case of the faces turned to the camera (`_palm_cases`): which palm samples lie on a
        # silhouette edge, and which way is outwards from each edge (`_camera_constants`).
        on_silhouette, self._outwards = _PALM_CASES
        self._silhouette = on_silhouette[:, self._edge_of_sample]
        self._points = np.empty((r + m, 4))  # homogeneous world points of a state, shared by the cameras
        self._corner_points = self._points[-8:]
        # `palm_outline`: the palm samples' rows of the products, their points from the box's
        # corners alone (the other weights are 0), and the offsets of its rows.
        n_link = self._n_link_samples
        self._palm_weights = np.ascontiguousarray(self._weights[n_link:, 2 * L:2 * L + 8])
        assert not self._weights[n_link:, :2 * L].any() and not self._weights[n_link:, 2 * L + 8:].any()
        self._palm_offset_column = self._offsets_out[[c.reach, c.reach + 1, -1]][:, None, None].copy()
        # Per sample: visible, supported, overflowed (`verify`), as 1 or 0: the visibility lookup
        # and the support test write their rows in place, and the tallies (whole numbers, exact in
        # float32) are one product.
        self._evidence = np.zeros((3, len(self._weights)), np.uint8)
        self._visible, self._supported, self._overflowed = self._evidence
        self._supported_bool = self._supported.view(bool)
        # Without `covered_distal_excused` no sample is overflowed: its row (zeros) is not tallied.
        self._tallied = self._evidence if c.covered_distal_excused else self._evidence[:2]
        self._tally_matrix = self._tally_matrix.astype(np.float32)
        self._cams = [self._camera_constants(cam) for cam in self.cameras]
        # A grey at least as near the hand's as `level` (the midpoint of the hand's and the table's).
        self._as_bright_as = np.greater_equal if c.polarity > 0 else np.less_equal

    def _camera_constants(self, cam: Camera) -> dict:
        # Samples are judged visible by looking up the point just outside the outline in a
        # mask of the predicted silhouette at half resolution, padded: image point x at mask
        # point (x + pad) / 2, 1 where background; the pad and an inner border as wide as the
        # profile's reach are 0, "not background", so samples off the image drop out too (1 for
        # background: the lookup is the visibility, no comparison). (The pad is odd: mask
        # pixels centred on odd image pixels; centred on even ones, full-mono's clean frames
        # verified ~0.005 lower on average, 2 of the bench's 100 frames below `lost_below`.)
        pad, border = self._pad, self.config.reach + 1
        mask = np.zeros(((cam.height + 2 * pad + 1) // 2, (cam.width + 2 * pad + 1) // 2), np.uint8)
        lo, hi_v, hi_u = (pad + border + 1) // 2, (pad + cam.height - border) // 2, (pad + cam.width - border) // 2
        # The projection as one product of homogeneous world points with a (4, 3) matrix, to
        # (u z, v z, z), z the depth (orthographic: to (u, v, 1)), so the pixels are one division.
        rotation, translation = cam.cam_from_world[:3, :3].T, cam.cam_from_world[:3, 3]
        if cam.is_perspective:
            intrinsics = np.array([[cam.alpha_u, 0.0, cam.u0], [0.0, cam.alpha_v, cam.v0], [0.0, 0.0, 1.0]])
            offset = np.zeros(3)
        else:
            intrinsics = np.diag([cam.alpha_u, cam.alpha_v, 0.0])
            offset = np.array([cam.u0, cam.v0, 1.0])
        n_links, n = self.model.n_links, len(self._weights)
        # Each link's radius in pixels, r alpha / 2 times the sum of its ends' inverse depths,
        # and last their mean (the mask's line width), as one product with the inverse depths.
        link_radius = self.model.link_radius * (0.5 * abs(cam.alpha_u))  # a mirror keeps sizes
        radius = np.zeros((self._n_points, n_links + 1))
        ends = np.arange(2 * n_links)
        radius[ends, ends // 2] = np.repeat(link_radius, 2)
        radius[ends, n_links] = np.repeat(link_radius, 2) / n_links
        # A camera that mirrors the image (one negative scale, or a reflection) turns every side.
        mirrors = cam.alpha_u * cam.alpha_v * np.linalg.det(cam.cam_from_world[:3, :3]) < 0
        m, n_link = self._n_points, self._n_link_samples
        # Buffers refilled every frame, and the views of them each step reads and writes (made
        # once: a frame's few dozen calls would otherwise make as many views again).
        r = self._n_run_points
        image = np.empty((r + m, 3))
        plane = np.empty((r + m + 2 * n_links, 2), np.float32)  # the runs' points, then the basis
        basis = plane[r:]
        frame = np.empty((2, n_links + len(BOX_EDGES), 2), np.float32)
        normals = np.empty((n, 2), np.float32)
        half = np.empty((r + m, 2), np.int32)
        coords = np.empty((len(self._offsets_out), n, 2), np.float32)  # as cv2.remap reads them
        lookup = np.empty((1, n, 2), np.float32)
        profiles = np.empty((1, (len(self._offsets)) * n), np.uint8)  # one row, as cv2.remap samples it
        background_at = self._evidence[:1]  # then which samples are shown, as 1 or 0 (`_visible`)
        shown = background_at[0]
        rows = profiles.reshape(-1, n)
        inner, outer = rows[:-2], rows[2:]
        key = np.empty((len(self._offsets) - 2, n), np.int16)
        n_segments = n_links + len(BOX_EDGES)
        axis, length = np.empty((n_segments, 2), np.float32), np.empty(n_segments, np.float32)
        pixel_radius = np.empty(n_links + 1)
        palm_coords = np.empty((3, n - n_link, 2), np.float32)
        palm_lookup = np.empty((1, n - n_link, 2), np.float32)
        palm_background_at = np.empty((1, n - n_link), np.uint8)
        # The segments' axes from the projected points, per case of `_silhouette`: a box edge's
        # the other way round where its outward normal is the opposite of (-dy, dx) of its
        # direction (b - a), so that every segment's normal, `direction` times `_PERPENDICULAR`,
        # is its outward one (the same numbers as the normal times the sign: the products of
        # the negated matrix are negated exactly).
        outwards = -self._outwards if mirrors else self._outwards
        difference = np.repeat(self._segment_difference[None], len(outwards), axis=0)
        difference[:, n_links:] *= outwards[:, :, None]
        # The lookup's pad per case of `_silhouette`: a palm sample off the case's silhouette is
        # looked up far beyond the mask (its replicated border, 0: not shown), so the lookup alone
        # says which samples are shown (the same lookup of every other sample).
        half_pads = np.full((len(outwards), n, 2), 0.5 * pad, np.float32)
        half_pads[:, n_link:][self._silhouette == 0] = 0.5 * _OFF_MASK
        return {"differences": list(difference),  # (views made once)
                "inverse_depth": np.empty(m), "pixel_radius": pixel_radius,
                "radius_column": pixel_radius[None, :n_links, None],
                "axis": axis, "axis_uv": (axis[:, 0], axis[:, 1]), "length": length, "length_column": length[:, None],
                "pts": np.empty((n, 2), np.float32),
                "project": np.vstack([rotation @ intrinsics.T, translation @ intrinsics.T + offset]),
                "radius": radius,
                "eye": cam.world_from_cam[:3, 3].copy(), "view": cam.cam_from_world[2, :3].copy(),
                # The silhouette mask: the pad and border stay 0; drawing writes only 0s, so each
                # frame sets the inside alone (a copy of the whole mask costs more).
                "mask": mask, "inside": mask[lo:hi_v, lo:hi_u],
                "perspective": cam.is_perspective,
                "limit": self._palm_half.tolist() if cam.is_perspective else [0.0] * 3,
                "palm_centre": self.model.palm_center.tolist() if cam.is_perspective else [0.0] * 3,
                "image": image, "scaled": image[:, :2], "depth": image[:, 2], "depth_column": image[:, 2:],
                "basis_depth": image[r:, 2], "projected": plane[: r + m],
                "basis": basis, "uv": basis[:m], "radial": basis[m:].reshape(2, n_links, 2),
                "frame": frame, "frame_flat": frame.reshape(-1, 2), "direction": frame[1], "normal": frame[0],
                "link_frame": frame[:, :n_links], "edge_normal": frame[0, n_links:], "normals": normals,
                "half": half, "half_links": [half[a:b] for a, b in self._runs],
                "half_palm": half[r + 2 * n_links:],
                "coords": coords, "profile_map": coords[:-1].reshape(1, -1, 2), "outside": coords[-1],
                "lookup": lookup, "lookup_row": lookup[0], "half_pads": list(half_pads),
                "palm_half_pads": [pads[n_link:] for pads in half_pads],
                "pad_times_4": np.full((r + m, 2), 4.0 * self._pad, np.float32),  # (`_draw_mask`)
                "background_at": background_at, "shown": shown,
                "shown_bool": shown.view(bool), "links_shown": shown[:n_link],
                "profiles": profiles, "deep_inside": rows[0], "on_outline": rows[self.config.reach],
                "far_outside": rows[-1],
                # Outwards the intensity drops (polarity +1): the edge strength is -dI/dt
                # (`cv2.addWeighted`'s arguments, 16 times it).
                "rise": (inner, 16.0, outer, -16.0) if self.config.polarity > 0 else (outer, 16.0, inner, -16.0),
                "background": key[-2:], "key": key,
                "low": np.empty(n, np.int16), "bright": np.empty(n, bool),
                # `palm_outline`'s: the box edges' segment frames, the corners' pixels, and its
                # own samples' normals, points, rows (outline, a pixel outwards, outside) and lookup.
                "edge_axis": axis[n_links:], "edge_length": length[n_links:],
                "edge_length_column": length[n_links:, None], "edge_direction": frame[1, n_links:],
                "corners_uv": basis[2 * n_links:m], "palm_normals": np.empty((n - n_link, 2), np.float32),
                "palm_pts": np.empty((n - n_link, 2), np.float32),
                "palm_coords": palm_coords, "palm_lookup": palm_lookup, "palm_lookup_row": palm_lookup[0],
                "palm_background_at": palm_background_at, "palm_shown_only": palm_background_at[0]}

    # ------------------------------------------------------------------ geometry
    def _world_points(self, pose: HandPose) -> np.ndarray:
        """The mask's runs of link axis ends, then each link's axis start and end (its frames'
        origins, as `HandModel.link_segments`), then the palm box's corners, in the world,
        homogeneous (r + m, 4)."""
        points = self._points
        # One gather of flat indices from the frames laid out depth-major, as `HandModel.forward`
        # stores them (the transpose back is then a view, which `take` reads flat; another layout
        # is copied, the same numbers). The indices are in range: "clip" only skips the checks'
        # buffered output.
        pose.frames.transpose(1, 0, 2, 3).take(self._end_index, out=points[:-8], mode="clip")
        np.matmul(self._palm_corners, pose.world_from_palm.T, out=self._corner_points)
        return points

    def outline(self, pose: HandPose, camera: int) -> tuple[np.ndarray, np.ndarray]:
        """Outline samples of a posed hand (`pose` of a state as `HandModel.clip` makes it) in
        camera number `camera`: positions (2 reach + 2, n, 2) along each sample's outward
        normal, at offsets -reach .. reach pixels (row `reach`: the outline point itself) and
        last `outside_offset`; and which samples the image can show (n,). Sample i is tallied
        in bins `_tally[i]` and `_tally[n + i]` (its part, its finger's distal part), and with
        `VerifyConfig.min_cap_samples` in `_tally[2 n + i]` (its finger's tip)."""
        coords = self._outline(pose, self._world_points(pose), camera)
        if coords is None:
            return np.zeros((len(self._offsets_out), len(self._weights), 2)), np.zeros(len(self._weights), bool)
        return coords.copy(), self._visible > 0

    def _outline(self, pose: HandPose, points: np.ndarray, camera: int) -> np.ndarray | None:
        """`outline` from the pose's world points (`_world_points`): the positions (a buffer
        refilled by the next call), which samples the image can show written into `_visible`
        (n,) as 1 or 0; None when part of the hand lies behind the camera (not verified there).

        A frame costs a few dozen numpy calls on ~200 samples, and their number, not their
        arithmetic, is the cost: each step is written to keep it small (buffers filled in
        place, products with precomputed weights instead of gathers and copies)."""
        k = self._cams[camera]
        view_case = self._segment_frames(pose, points, camera)
        if view_case is None:
            return None
        n_links = self._n_links
        length = k["length"]
        lengths = length.tolist()
        shown_links = True
        if min(lengths) <= 1.0:  # (usually none: every segment longer than a pixel)
            shown_links = min(lengths[:n_links]) > 1.0  # a link seen end-on has no outline
            if not shown_links:
                shown_link = length > 1.0
            if min(lengths) < 1e-9:  # else np.maximum would change none (no float32 lies in [1e-9, float32(1e-9)))
                np.maximum(length, 1e-9, out=length)
        np.divide(k["axis"], k["length_column"], out=k["direction"])
        np.matmul(k["direction"], _PERPENDICULAR, out=k["normal"])
        np.multiply(k["radius_column"], k["link_frame"], out=k["radial"])
        pts = np.matmul(self._weights, k["basis"], out=k["pts"])
        np.matmul(self._normal_weights, k["frame_flat"], out=k["normals"])
        coords = k["coords"]  # profile positions, then outside points
        np.multiply(self._offset_column, k["normals"], out=coords)
        coords += pts
        self._draw_mask(k)
        # (x + pad) / 2 in float32 (one rounding, as x / 2 + pad / 2 is exact); off the mask for
        # a palm sample off the silhouette. (`cv2.addWeighted`, as `_draw_mask`: the second call
        # of an OpenCV function costs a third of the first's inside `Tracker.update`.)
        cv2.addWeighted(k["outside"], 0.5, k["half_pads"][view_case], 1.0, 0.0, k["lookup_row"])
        cv2.remap(k["mask"], k["lookup"], None, cv2.INTER_NEAREST, k["background_at"], cv2.BORDER_REPLICATE)
        if not shown_links:
            k["links_shown"] *= shown_link[self._sample_link]
        return coords

    def palm_outlines(self, pose: HandPose) -> list[tuple[np.ndarray, np.ndarray, np.ndarray] | None]:
        """The palm's part of `outline` alone, in every camera (the tracker's palm edges,
        `TrackerConfig.palm_edge_weight`): of its samples (`palm_edge_samples` per box edge,
        `BOX_EDGES` order), the outline point, the point a pixel outwards (n_palm, 2, float32)
        and which the image can show (n_palm, bool), the same numbers as `outline`'s row
        `reach`, row `reach` + 1 and visibility there; None for a camera that part of the hand
        lies behind (`outline` shows none there). Buffers refilled by the next call. The links'
        samples are not placed (their silhouette is still drawn: a finger beside the palm hides
        its outline), so it costs ~85% of `outline` (most of that is the silhouette mask)."""
        points = self._world_points(pose)
        return [self._palm_outline(pose, points, camera) for camera in range(len(self.cameras))]

    def _palm_outline(self, pose: HandPose, points: np.ndarray, camera: int
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """`palm_outlines` in one camera, from the pose's world points (`_world_points`)."""
        k = self._cams[camera]
        view_case = self._segment_frames(pose, points, camera)
        if view_case is None:
            return None
        # The box edges' frames only (`_outline` computes every segment's the same way).
        edge_length, edge_direction = k["edge_length"], k["edge_direction"]
        np.maximum(edge_length, 1e-9, out=edge_length)
        np.divide(k["edge_axis"], k["edge_length_column"], out=edge_direction)
        np.matmul(edge_direction, _PERPENDICULAR, out=k["edge_normal"])  # outwards (`_segment_frames`)
        # The palm rows of `_outline`'s products: each sample's normal is its edge's, and its
        # point a combination of the corners' pixels (the same product of the same rows).
        k["edge_normal"].take(self._edge_of_sample, axis=0, out=k["palm_normals"], mode="clip")  # (indices in range)
        pts = np.matmul(self._palm_weights, k["corners_uv"], out=k["palm_pts"])
        coords = k["palm_coords"]
        np.multiply(self._palm_offset_column, k["palm_normals"], out=coords)
        coords += pts
        self._draw_mask(k)
        lookup = k["palm_lookup_row"]  # as `_outline`'s
        cv2.addWeighted(coords[2], 0.5, k["palm_half_pads"][view_case], 1.0, 0.0, lookup)
        cv2.remap(k["mask"], k["palm_lookup"], None, cv2.INTER_NEAREST, k["palm_background_at"],
                  cv2.BORDER_REPLICATE)
        return coords[0], coords[1], k["palm_shown_only"].view(bool)

    def _segment_frames(self, pose: HandPose, points: np.ndarray, camera: int) -> int | None:
        """The first steps of `_outline` and `palm_outline`: the projected points, the links'
        pixel radii, every segment's image axis and length (buffers of camera `camera`), and
        which faces of the palm box are turned to the camera (the case of `_silhouette`);
        None when part of the hand lies behind the camera."""
        k = self._cams[camera]
        depth = k["depth"]
        np.matmul(points, k["project"], out=k["image"])
        if not min(depth.tolist()) > 1e-3:  # part of the hand behind the camera: not verified there
            return None
        uv = k["uv"]
        np.divide(k["scaled"], k["depth_column"], out=k["projected"])
        inverse_depth, radius = k["inverse_depth"], k["pixel_radius"]
        np.divide(1.0, k["basis_depth"], out=inverse_depth)
        np.matmul(inverse_depth, k["radius"], out=radius)  # per link, then their mean
        rot, trans = pose.world_from_palm[:3, :3], pose.world_from_palm[:3, 3]
        if k["perspective"]:
            # Palm face k = s is turned to the camera when the eye, in the palm's frame, lies
            # beyond that face's plane: s (eye - centre)_k > half extent_k.
            eye = ((k["eye"] - trans) @ rot).tolist()
        else:
            # Face k = s is turned to the camera when s (view direction)_k < 0 in the palm's frame.
            eye = (-(k["view"] @ rot)).tolist()
        # Per segment (links, then box edges): its axis and length, for its unit direction and
        # normal. Palm: the box edges between a face turned to the camera and one turned away;
        # normals point away from the face turned to the camera. Each axis of the box has one
        # face turned to the camera (the + or - one) or none; the 27 cases' silhouettes are tabled.
        (ex, ey, ez), (cx, cy, cz), (lx, ly, lz) = eye, k["palm_centre"], k["limit"]  # 3 floats each: Python's
        view_case = (9 * (1 if ex - cx > lx else 2 if cx - ex > lx else 0)
                     + 3 * (1 if ey - cy > ly else 2 if cy - ey > ly else 0)
                     + (1 if ez - cz > lz else 2 if cz - ez > lz else 0))
        np.matmul(k["differences"][view_case], uv, out=k["axis"])
        np.hypot(*k["axis_uv"], out=k["length"])
        return view_case

    def _draw_mask(self, k: dict) -> None:
        """The predicted silhouette at half resolution into camera buffers `k`'s mask (0 on the
        hand), from the points `_segment_frames` projected: each finger's links one polyline
        as wide as the links' mean pixel radius, the palm box the convex hull of its corners.
        Visible is where the point just outside is predicted background and in the image: looked
        up in this mask (cheap, and fine enough `outside_offset` pixels out), at its nearest
        pixel (`cv2.remap` rounds; the border replicated, clipped to the pad, which is not
        background)."""
        mask, half = k["mask"], k["half"]
        k["inside"].fill(1)
        # The runs' points, the links' ends, the palm's corners: (x + pad) 4, half scale with 3
        # fractional bits (cv2 `shift`), as one x 4 + 4 pad in float32 (one rounding: 4 is a power
        # of 2), rounded to int32 (half to even, as np.rint): `cv2.addWeighted` works in float32
        # for float32 images and rounds into an integer result, in one call.
        cv2.addWeighted(k["projected"], 4.0, k["pad_times_4"], 1.0, 0.0, half, cv2.CV_32S)
        width = max(1, round(k["pixel_radius"].item(-1)))  # the links' mean pixel radius
        cv2.polylines(mask, k["half_links"], False, 0, width, cv2.LINE_8, 3)
        # The box's silhouette: the convex hull of its projected corners (one convex fill).
        cv2.fillConvexPoly(mask, cv2.convexHull(k["half_palm"]), 0, cv2.LINE_8, 3)

    # ------------------------------------------------------------------ evidence
    def decisive_support(self, evidence: Verification) -> float:
        """The smallest support among the judged decisive fingers of `evidence` (1 when none is
        judged): the fingers' part of its confidence (the rest is the palm's)."""
        if evidence.decisive is not None:  # (made with it, in `verify`)
            return evidence.decisive
        support, judged = evidence.finger_support, evidence.finger_judged
        return min([support[n] for n in self._decisive_names if judged[n]], default=1.0)

    def verify(self, frames: Sequence[np.ndarray], q: np.ndarray) -> Verification:
        """The evidence for state q in validated grey images (one per camera)."""
        c = self.config
        pose = self.model.forward(q)
        points = self._world_points(pose)
        n_chains = self._n_chains
        counts = None  # per bin: visible, supported, overflowed samples
        tallied = self._tallied  # per sample: visible, supported(, overflowed)
        visible, supported, overflowed = self._visible, self._supported, self._overflowed
        supported_bool = self._supported_bool
        for camera, image in enumerate(frames):
            coords = self._outline(pose, points, camera)
            if coords is None:
                continue
            # The profiles, as one row of samples (uint8, as the image; `features.sample`).
            k = self._cams[camera]
            cv2.remap(image, k["profile_map"], None, cv2.INTER_LINEAR, k["profiles"], cv2.BORDER_REPLICATE)
            # The edge strength across the outline, here doubled (central differences without
            # the 0.5; the thresholds are doubled too), times 16 (whole numbers: one cv2 call,
            # exact), the key's upper part. (Inside `Tracker.update` an OpenCV function the fit
            # does not call costs 3-5 times what it costs called again: `_draw_mask` and the
            # lookup call this one first.)
            key = k["key"]
            cv2.addWeighted(*k["rise"], 0.0, key, cv2.CV_16S)
            # Outside the outline: background, mostly flat.
            mag = k["background"].compress(k["shown_bool"], axis=1).ravel()
            if not len(mag):  # no sample visible
                continue
            half = len(mag) // 2
            np.abs(mag, out=mag)
            mag.partition(half)  # the median in its place (a sort's, without sorting the rest)
            noise = 1.4826 * (0.03125 * float(mag[half]))  # (0.5 / 16, exact: a power of 2)
            threshold = max(c.min_contrast, c.noise_factor * noise)
            # Supported: the strongest edge (strength 16 x key // 16, integer, at least twice the
            # threshold; strengths are at most 255) lies near (odd key): the position codes are
            # added less 16 x twice the threshold (the same for every sample: the codes less it,
            # made once per threshold), so that the strongest key is odd and not negative (its
            # sign and lowest bit).
            below = 16 * min(math.ceil(2.0 * threshold), 256)
            codes = self._codes_below.get(below)
            if codes is None:
                codes = self._codes_below[below] = self._codes - below  # (int16: |key| < 8192)
            key += codes
            low = np.maximum.reduce(key, axis=0, out=k["low"])
            np.bitwise_and(low, -32767, out=low)
            found = np.equal(low, 1, out=supported_bool)
            found &= k["shown_bool"]
            # Overflowed: unsupported where the image on the predicted outline itself is nearer
            # the hand's grey than the table's, both judged by the supported samples' profile
            # ends (the hand's grey seen beyond where the model ends it: an object in front, or
            # a hand reaching further).
            # (Without `covered_distal_excused` none is: the row stays as made, zeros.)
            if c.covered_distal_excused and (n_found := np.count_nonzero(found)) >= c.min_finger_samples:
                level = 0.5 * float(np.matmul(k["deep_inside"], supported, dtype=float)
                                    + np.matmul(k["far_outside"], supported, dtype=float)) / n_found
                bright = self._as_bright_as(k["on_outline"], level, out=k["bright"])
                np.subtract(visible, supported, out=overflowed)
                overflowed *= bright
            elif c.covered_distal_excused:
                overflowed.fill(0)
            tally = tallied @ self._tally_matrix
            counts = tally if counts is None else counts + tally
        if counts is None:  # no camera shows any of the outline
            counts = np.zeros((len(tallied), self._tally_matrix.shape[1]))
        # Per finger: a handful of numbers, cheaper as Python floats than as numpy calls (the
        # counts are whole numbers: their sums are exact in any order).
        rows = counts.tolist()
        seen, backed, over = rows[0], rows[1], rows[-1]  # (over: only with `covered_distal_excused`)
        palm_seen, palm_backed = seen[n_chains], backed[n_chains]
        palm = palm_backed / palm_seen if palm_seen > 0 else 0.0
        min_distal, min_finger, excused = c.min_distal_samples, c.min_finger_samples, c.covered_distal_excused
        min_cap, cap_support = c.min_cap_samples, c.cap_support
        confidence, total_visible, total_supported, decisive_support = palm, palm_seen, palm_backed, 1.0
        finger_support, finger_judged, reading, confidences = {}, {}, {}, {}
        for i, name, distal, cap, decisive, read in self._chain_bins:
            v, s = seen[i], backed[i]
            total_visible += v
            total_supported += s
            whole = s / v if v > 0 else 0.0
            # A finger's support: its outline's, or its distal part's where smaller and judged.
            # With `covered_distal_excused` the distal part is judged on the outline the image
            # can show: where something as bright as the hand covers it (overflowed samples) it
            # is not asked for; the whole outline still counts them unsupported.
            shown_distal = seen[distal] - over[distal] if excused else seen[distal]
            finger = min(whole, backed[distal] / shown_distal) if shown_distal >= min_distal else whole
            if cap is not None and decisive and seen[cap] >= min_cap and backed[cap] < cap_support * seen[cap]:
                finger = min(finger, backed[cap] / seen[cap])  # (`min_cap_samples`: an unsupported tip)
            finger_support[name] = finger
            finger_judged[name] = judged = v >= min_finger
            if read:
                reading[name] = whole
            # (`Verification.finger_confidence` and `decisive_support`, here in the same loop.)
            confidences[name] = (whole if read else finger) if judged else 0.0
            if decisive and judged:
                if finger < confidence:
                    confidence = finger
                if finger < decisive_support:
                    decisive_support = finger
        return Verification(
            confidence=confidence, support=_ratio(total_supported, total_visible), palm_support=palm,
            finger_support=finger_support, finger_judged=finger_judged, samples=int(total_visible),
            reading_support=reading, decisive=decisive_support, confidences=confidences,
        )
