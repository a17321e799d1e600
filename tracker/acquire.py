"""Global search for the hand in the images alone: the tracker's re-acquisition.

The per-frame tracker needs a prediction close to the truth. When it has none (started with
``q0=None``) or has lost the hand (its confidence fell, `tracker.verify`), this search
finds the hand from the images without any prior state:

1. **Segment** each image: the hand is brighter than the table behind it, so an Otsu
   threshold on a half-resolution image, opened to remove speckle, leaves the hand as the
   largest bright blob. An image whose two Otsu classes are not clearly apart (a blank,
   white or noise frame) or whose blob is implausibly small or large holds no hand.
2. **Palm from the blob's moments**: starting from the model's start state, the palm's
   position and turn about the vertical are solved (a few damped Gauss-Newton steps with
   numerical derivatives) so that the model's predicted silhouette has the blob's centroid,
   principal direction and, for a free palm, area (which fixes its depth).
3. **Fingers from the elongated parts**: each finger's states are searched on a coarse grid,
   finger by finger, for the predicted silhouette that best overlaps the blob (intersection
   over union); the palm is re-solved after the fingers moved.
4. **Refine and verify**: the caller's start (the per-frame estimate) if its silhouette
   overlaps the blob, then the best few hypotheses one by one (then a start far from the
   blob), are refined by the tracker's own Gauss-Newton fit over several detection passes
   and verified against the image; the first whose confidence clears
   `AcquireConfig.accept_above` ends the search (the later hypotheses are never built), else
   the most confident one is returned. A frame lost right after verified ones may first try
   a local recovery, the continued fit alone before any segmentation, stopped at its first
   settled pass that verifies (`AcquireConfig.keep_verified_start`).

The tracker accepts the result as the hand found again only when its confidence clears
`AcquireConfig.accept_above`; a result the image supports better than the per-frame fit,
but not that well, becomes the estimate while the frame stays lost (and, before the hand was
ever found, the search's best result does, and the next frame's search starts from it).

A free palm (the full hand, 27 DOF) may be turned any way, and its blob's moments cannot
tell a 3-D rotation; there (`AcquireConfig.rotation_directions`) steps 2-3 are instead:

2. **Every orientation of a grid over all 3-D rotations** (`rotation_grid`), fingers at the
   start state, is placed on the blobs (`place`: the centroids triangulated, the depth from
   the area under perspective) and ranked by overlap.
3. For the best few distinct ones, **the fingers' curls** on a coarse grid (first flexion x
   the later ones together), the orientation ascended, the curls again, then **the contour
   fit** (`align`): the model's predicted occluding contour pulled onto the blob's outline by
   its distance transform, Gauss-Newton with analytic Jacobians (paper eq. 7-10), which
   attracts the model from much further than the edge fit's search window; for the best of
   them every flexion on a finer grid and the contour fit again.

Each is verified as it stands and refined by the edge fit; the search's start (the best result
so far, the next frame) has its fingers chosen by the image's edges instead (`choose_fingers`:
other flexions of each finger, each refined and verified, the best supported outline kept),
which the silhouettes cannot tell apart. The results are ranked by
their overlap with the blobs (`AcquireConfig.rank_by_overlap`): one wrong finger puts the
confidence, a minimum, near 0 for nearly every hypothesis, and the edge fit from wrong
fingers often pulls a well placed palm off. The states the search verified often each hold a
different finger right: an unaccepted best result has each finger grafted from the verified
state of its palm that supports that finger best (`graft`, `AcquireConfig.graft_fingers`),
refined, and then the fingers of `AcquireConfig.nudge_fingers` (full-stereo and the mouse:
the index) that its image supports poorly are nudged (`nudge`: each state moved a little
each way, refined and verified), since the edge fit from a finger a little off settles a
few millimetres off at its tip, where the fit from the truth holds it (both only while the
hand was never found). Before the nudge, a best result not fully verified has the flexions
of `AcquireConfig.limit_fingers` (the mouse: the index) tried at their limits (`limits`): a
short distal link barely changes the silhouette, so its grid value may be anywhere in its
range, and the edge fit does not move it far; so does a lost per-frame estimate's search
that found nothing accepted. With `AcquireConfig.tip_search` (full-stereo) a result still not
accepted then has each poorly supported finger set by inverse kinematics to each fingertip the
views' outlines agree on, triangulated (`search_tips`), and refined with the palm held.
And the searches of a run that never found the hand, each continuing from the last one's
result, build the next orientations of the ranking, not the same ones again, ranked with
the fingers curled (`AcquireConfig.explore_rounds`, `explore_curls`): a flat hand's
silhouette ranks the orientation near a curled hand's anywhere from 1st to 75th of 300.
With `AcquireConfig.far_every_ranking`, the first search after images that held no hand,
whose lost estimate is away from the blob (the hand back in view elsewhere), builds the
candidates of all those rankings at once.
Generic over hand models and cameras (README, "Confidence and re-acquisition").
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from tracker import checks
from tracker.camera import Camera
from tracker.hand_model import HandModel
from tracker.rotations import matrix_from_quaternion, quaternion_from_matrix, rot_y
from tracker.verify import Verification

Refine = Callable[[np.ndarray, float | None], tuple[np.ndarray, Verification | None]]
"""`Acquirer.search`'s refinement: (start state, confidence enough to stop, or None: refined
to convergence) -> (refined state, its verification or None)."""

RefineStates = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""`Acquirer.search`'s refinement of some states alone: (start state, indices of the states
the fit may move) -> the refined state (the tracker's edge fit, every other state held)."""

RECENT_SILHOUETTES = 8
"""Silhouettes kept by `Acquirer.silhouettes` for states asked for again (and posed hands
kept in the palm frame per finger state, `Acquirer._draw_all`)."""

POOL_KEPT = 64
"""Verified states of the last search kept for the next one's graft (`Acquirer.graft`),
where it continues from the last one's result."""

CONTOUR_FRACTIONS = np.linspace(0.1, 0.9, 5)
"""Where along each link's axis the contour fit's side points lie (`Acquirer._contour`)."""
PALM_SIDE_FRACTIONS = np.linspace(0.15, 0.85, 4)
"""... and where along each side of the palm box's image outline."""

OUTLINE_STEP = 3
"""A blob's outline is kept every this many of its (half-resolution) pixels (`Blob.outline`)."""

TIP_DEPTH = 0.5
"""A fingertip seen on an outline is where the outline turns as a round cap does: the chord a
quarter of the cap either side of it passes at least this many fingertip radii inside the blob
(a round cap: 1), the most of its neighbours (`Acquirer.seen_fingertips`)."""
TIP_STEPS = 12
"""Damped Gauss-Newton steps of a finger's inverse kinematics (`Acquirer.reach_tip`)."""
TIP_DAMPING = 1e-4
"""Their damping (m² per rad²): small against a finger's lever arms (~0.01 m² per rad²), it keeps the
redundant finger's steps near their start."""
TIP_REACH = 0.004
"""A seen fingertip is a finger's candidate where its inverse kinematics reaches it within this (m)."""
TIP_DISTAL = (0.1, 0.5, 0.9)
"""Starts of a finger's inverse kinematics: its last flexion at these fractions of its range."""

SUPPORT_GRID = 4
"""`AcquireConfig.support_search`: values of each of a finger's flexions on its grid (3 of an
abduction, and of each state of a finger of more than 4)."""
SUPPORT_STARTS = 6
"""... of which those whose contour lies best on the outlines are each fitted and climbed."""
SUPPORT_ALIGN_STEPS = 10
"""Steps of a finger's own contour fit (`Acquirer.align` of its states alone)."""
SUPPORT_STEPS = (0.04, 0.02, 0.01)
"""Steps (rad) of the coordinate climb of a finger's own support, coarse to fine (the true
state's support peak is ~0.03 rad wide: RESULTS.md)."""
SUPPORT_CLIMBS = 12
"""At most this many improving rounds over the finger's states at each step."""


@dataclass(frozen=True)
class AcquireConfig:
    """Settings of the global search (pixels of the full-resolution image unless stated)."""

    min_contrast: float = 40.0
    """The two Otsu classes must differ by at least this (grey levels) for an image to hold a hand."""
    area_range: tuple[float, float] = (0.25, 4.0)
    """The blob's area must be within these multiples of the start state's predicted
    silhouette area (a speck or a flood is no hand)."""
    part_area: float = 0.05
    """Where the largest bright blob is too small for the hand (`area_range`), the blob is the
    union of the bright components each at least this multiple of the start state's predicted
    silhouette area: the hand may image as several parts, a finger apart from the palm where
    the image's border cuts across the hand; smaller ones are specks, not hand."""
    palm_iterations: int = 6
    """Gauss-Newton steps of the moment matching."""
    finger_grid: int = 3
    """Values tried per finger state (spread over its range, the start value among them)."""
    max_finger_states: int = 3
    """Fingers with more actuated states than this are not searched (kept at the start)."""
    finger_sweeps: int = 1
    """Rounds of the finger-by-finger search."""
    palm_turns: tuple[float, ...] = (-0.4, -0.2, 0.0, 0.2, 0.4)
    """Turns about the vertical (rad) from the start state tried for the palm."""
    polish_rounds: int = 3
    """Rounds of the final coordinate ascent of the silhouette overlap."""
    hypotheses: int = 3
    """Hypotheses refined by the Gauss-Newton fit."""
    refine_passes: int = 8
    """Detection passes (one Gauss-Newton step each) of each refinement."""
    accept_above: float = 0.85
    """A hypothesis is accepted when its verified confidence is at least this."""
    start_overlap: float = 0.5
    """The caller's start state is refined before the hypotheses when its predicted
    silhouette overlaps the blob at least this much (intersection over union), else after
    them: a hand that jumped far from the estimate is not worth refining from there."""
    keep_verified_start: bool = False
    """A frame that turns lost right after verified ones (the per-frame fit most likely
    nearly right) first tries a local recovery, the continued fit alone before the image is
    segmented, and ends the search there once it verifies, even below `accept_above`: the
    hypotheses are never built once it is no longer lost (`VerifyConfig.lost_below`); the
    global search runs only if it stays lost. On for the full-mono
    rig, where the blob's hypotheses (no finger grid on the full hand) rarely beat a fit
    that overlaps the blob, and which mostly loses such frames by a pixel or two (RESULTS.md,
    "Confidence and re-acquisition"); off for the mouse, whose finger grid finds better
    states after fast motion (random actions at 30 Hz: 8 more frames > 5 mm off unflagged
    with it on)."""

    rotation_directions: int = 0
    """A free palm's orientations searched over all 3-D rotations: this many directions of
    the palm's normal, spread evenly over the sphere (`rotation_grid`), each with
    `rotation_rolls` turns about it. 0: the start state turned about the vertical alone
    (`palm_turns`)."""
    rotation_rolls: int = 12
    """Turns about each normal direction of that grid."""
    rotation_candidates: int = 6
    """Orientations of the grid, best overlap first and at least `distinct_angle` apart, whose
    fingers are searched."""
    distinct_angle: float = 0.5
    """Rotation (rad) between two orientations kept as different candidates."""
    curl_grid: int = 0
    """A free palm's fingers on a grid of curls, this many values each of the first flexion
    and of the later flexions together (the abductions stay at the start state), finger by
    finger, for the best overlap. 0: no finger search on the full hand."""
    fine_grid: int = 0
    """Then, for the `hypotheses` best candidates, every flexion state of each finger on a grid
    of this many values (after the contour fit, before another). 0: none."""
    local_turn: float = 0.12
    """Turns (rad) about each axis tried by the overlap ascent of a candidate's orientation,
    halved each round (`polish_rounds`)."""
    contour_steps: int = 0
    """Gauss-Newton steps fitting the model's predicted occluding contour to the blob's
    outline by its distance transform (`Acquirer.align`) before the edge fit takes over. 0: none."""
    contour_scale: float = 6.0
    """Pixels at which a contour point's distance to the outline starts to count less
    (Cauchy weight): a point far off is more likely a wrong finger than a small error."""

    finger_choices: int = 0
    """The search's start near the blob (the best result so far before the hand was ever
    found, or the lost per-frame estimate) has its fingers chosen by the image's edges:
    this many other flexions of each finger of the fine grid, each refined by the edge fit
    and verified (`Acquirer.choose_fingers`). 0: the start is only refined."""
    choice_abductions: int = 0
    """The choices also turn the finger's (first) abduction, to this many values of its range
    (each with every flexion of the fine grid): the search's abductions stay at the start
    state's, and a finger turned aside cannot find its flexions. 0: the flexions alone."""
    choice_spacing: float = 0.35
    """A finger's choices differ by at least this much (rad) in some state."""
    choice_enough: float = 0.8
    """A finger whose outline's verified support is at least this keeps its flexions."""

    graft_fingers: bool = False
    """A search for a hand never found (no start, or continuing from the last search's result)
    whose best result is not accepted has each of its fingers grafted from the verified state
    that supports it best among those with its palm, this search's and, where it continues,
    the last one's too (`Acquirer.graft`); the grafted state, refined, wins where it ranks
    higher or its whole outline is better supported. (A lost per-frame estimate's search
    keeps its own result.) False: none."""
    explore_rounds: int = 1
    """A search that continues from the last one's result (the hand never found yet) builds its
    candidates from the next orientations of the grid's ranking, those the run's earlier
    searches passed over (the same images rank the same ones first, whose best result is the
    start already), for up to this many searches in a row, then from the top again (the hand
    may have turned meanwhile). 1: every search from the top."""
    explore_curls: tuple[float, ...] = ()
    """The continued searches of a run (`explore_rounds`) rank the orientations with the
    fingers curled instead of at the start state's: every flexion at the first of these
    fractions of its range for the second search, the next for the third, and so on (a
    curled hand's silhouette ranks the orientations near its own better than a flat one's
    does). Empty: the start state's fingers for every search."""
    far_every_ranking: bool = False
    """A lost estimate's search whose start does not overlap the blob (`start_overlap`: the hand
    came back into view elsewhere, or jumped) builds its candidates from every round's ranking
    at once (`explore_rounds`: the start state's fingers, then each of `explore_curls`), all
    ranked together by their overlap: that estimate tells nothing of the hand's orientation,
    and a lost estimate's searches, not a continued run, never try the curled rankings. Only
    the first search after searches whose images held no hand (the hand left the view, or bad
    frames): a lost estimate far from a hand seen all along (fast motion) keeps the one
    ranking. That search costs ~1.7x (0.95 -> 1.58 s on full-stereo). False (the default, and
    full-stereo's for now: RESULTS.md): the start state's ranking alone."""
    nudge_fingers: tuple[str, ...] = ()
    """A search for a hand never found whose best result is not accepted then nudges these
    fingers where their support is below `choice_enough` (`Acquirer.nudge`): each state
    moved by `nudge_step`, refined and verified. On full-stereo and the mouse the index alone,
    the finger the interface reads (each costs 2 refinements per state: 8 for the full hand's
    index, 6 for the mouse's). Empty: none."""
    nudge_step: float = 0.2
    """Radians a nudged finger's state is moved each way (`nudge_fingers`)."""
    limit_fingers: tuple[str, ...] = ()
    """A search for a hand never found whose best result is not fully verified (confidence
    below 1, accepted or not), and a lost per-frame estimate's search whose result is not
    accepted (`accept_above`), then try these fingers' flexions at their limits
    (`Acquirer.limits`): each flexion state set to its lower and to its upper limit in turn,
    refined and verified, the most confident state kept; before the nudge (`nudge_fingers`).
    A finger's distal link is short: its flexion changes the silhouette's overlap by a
    fraction of a percent over its whole range, so the finger search keeps whichever grid
    value, and the edge fit from 0.6 rad off hardly moves it, while refined from the limit
    near it the state verifies. On the mouse the index, the finger the cursor reads (2
    refinements per flexion, 6 in all). Empty: none."""
    graft_reach: float = 0.004
    """Palm positions (m) within this of the best result's count as its palm for the graft."""
    graft_turn: float = 0.1
    """Palm rotations (rad) within this of the best result's count as its palm for the graft."""

    tip_search: bool = False
    """A search whose best result is not accepted (a hand never found: after the nudge; a lost
    estimate's: after the limits) then has each finger whose support is below `choice_enough`
    set by inverse kinematics to each fingertip two views' outlines agree on, triangulated
    (`Acquirer.search_tips`). Full-stereo (RESULTS.md, "Fingertips the two views show"): from no
    start state 19 / 16 / 15 of 20 random poses on pose seeds 2024 / 7 / 11 against 16 / 18 / 14
    without, 15 / 14 / 13 on the held-out 101 / 202 / 303 against 13 / 14 / 15; the confidence
    pools' good frames flagged 3.6% against 4.8%; ~1.4x the CPU of a never-found search."""

    support_search: bool = False
    """After the fingertips' search (`tip_search`), a search of a hand never found (no start
    state, or the last such search's result) left below `accept_above` has each
    finger whose support is below `choice_enough` searched alone, the palm and the other
    fingers held, coarse to fine (`Acquirer.search_support`): a grid over its joints ranked by
    the silhouette contour's fit to the blobs' outlines, the best pulled onto them by that
    finger's own contour fit, each climbed on the finger's verified support in steps down to
    0.01 rad; of the climbs that verify the finger at least `choice_enough`, the one whose
    contour fits best is kept. The edge fit cannot do this where the detector finds none of
    the finger's features (a finger along a view, or over the palm): refined, such a finger
    stays where it starts; and the support alone also rises on wrong states (RESULTS.md). Not
    on a lost per-frame estimate's search: there it left more states verified while wrong (the
    hand back in view, full-stereo: 40 of 60 held-out runs within 5 frames against 44)."""

    rank_by_overlap: bool = False
    """Results below `accept_above` are ranked by their silhouette's overlap with the blobs,
    and each hypothesis is a result as it stands as well as refined, not by confidence alone:
    on the full hand one wrong finger sets the confidence (a minimum) near 0 for nearly
    every hypothesis, while the overlap still tells a palm in place; and the edge fit from
    wrong fingers often pulls a placed palm off. False: by confidence (the mouse)."""

    def __post_init__(self) -> None:
        for name in ("palm_iterations", "finger_grid", "max_finger_states", "finger_sweeps", "polish_rounds",
                     "hypotheses", "refine_passes", "rotation_directions", "rotation_rolls", "rotation_candidates",
                     "curl_grid", "fine_grid", "contour_steps", "finger_choices",
                     "choice_abductions", "explore_rounds"):
            checks.integer(f"AcquireConfig.{name}", getattr(self, name), minimum=0)
        if (self.hypotheses < 1 or self.refine_passes < 1 or self.finger_grid < 2 or self.palm_iterations < 1
                or self.explore_rounds < 1):
            raise ValueError(f"AcquireConfig needs hypotheses, refine_passes, palm_iterations, explore_rounds >= 1 and "
                             f"finger_grid >= 2, got {self}")
        if not (0.0 <= self.accept_above <= 1.0 and 0.0 <= self.start_overlap <= 1.0 and 0.0 < self.part_area <= 1.0):
            raise ValueError(f"accept_above and start_overlap must be in [0, 1], part_area in (0, 1], got {self}")
        grids = (self.curl_grid, self.fine_grid)
        if (self.rotation_directions < 0 or self.rotation_rolls < 1 or self.rotation_candidates < 1
                or self.contour_steps < 0 or min(grids) < 0 or 1 in grids):
            raise ValueError(f"AcquireConfig needs rotation_directions, contour_steps >= 0, rotation_rolls and "
                             f"rotation_candidates >= 1, curl_grid and fine_grid 0 or >= 2, got {self}")
        for name in ("rank_by_overlap", "graft_fingers", "keep_verified_start", "tip_search", "far_every_ranking",
                     "support_search"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"AcquireConfig.{name} must be True or False, got {getattr(self, name)!r}")
        if self.finger_choices and not self.fine_grid:
            raise ValueError(f"finger_choices picks among the fine grid's flexions: it needs fine_grid >= 2, "
                             f"got {self}")
        if not all(isinstance(c, (int, float)) and 0.0 <= c <= 1.0 for c in self.explore_curls):
            raise ValueError(f"AcquireConfig.explore_curls must be fractions in [0, 1], got {self}")
        if len(self.explore_curls) > self.explore_rounds - 1:
            raise ValueError("AcquireConfig.explore_curls ranks the continued searches (rounds 2 .. explore_rounds): "
                             f"at most explore_rounds - 1 = {self.explore_rounds - 1} values, got {self.explore_curls}")
        if self.part_area > self.area_range[0]:
            raise ValueError(f"AcquireConfig.part_area ({self.part_area}) above area_range's lower bound "
                             f"({self.area_range[0]}) keeps no part of a hand the largest component misses")
        if not (self.nudge_step > 0 and np.isfinite(self.nudge_step)) or not all(
                isinstance(n, str) for n in self.nudge_fingers + self.limit_fingers):
            raise ValueError(f"AcquireConfig needs nudge_step > 0 and finite, nudge_fingers and limit_fingers names, "
                             f"got {self}")
        if not (self.graft_reach >= 0 and self.graft_turn >= 0
                and np.isfinite([self.graft_reach, self.graft_turn]).all()):
            raise ValueError(f"AcquireConfig needs graft_reach and graft_turn >= 0 and finite, got {self}")
        if not (self.distinct_angle >= 0 and self.local_turn >= 0 and self.contour_scale > 0
                and self.choice_spacing >= 0 and 0 <= self.choice_enough <= 1
                and np.isfinite([self.distinct_angle, self.local_turn, self.contour_scale, self.choice_spacing]).all()):
            raise ValueError(f"AcquireConfig needs distinct_angle, local_turn, choice_spacing >= 0, finite, "
                             f"contour_scale > 0 and choice_enough in [0, 1], got {self}")


@dataclass
class Blob:
    """The hand's blob in one image (half resolution)."""

    mask: np.ndarray
    """uint8 (h, w) 0/1 at half resolution."""
    moments: np.ndarray
    """Centroid u, v (full-resolution pixels), principal angle (rad), area (full-resolution pixels²)."""
    area: int
    """Pixels of `mask` (half resolution)."""
    distance: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    """The outline's signed distance and its gradient (`Acquirer._signed_distance`), once asked for."""
    outline: np.ndarray | None = None
    """Points (n, 2) along the mask's outer outline, every `OUTLINE_STEP`-th pixel, in
    full-resolution pixels (`Acquirer._signed_distance`), once asked for."""


def moments_of(mask: np.ndarray) -> np.ndarray | None:
    """(cu, cv, angle, area) of a 0/1 half-resolution mask in full-resolution pixels; None if empty."""
    x, y, w, h = cv2.boundingRect(mask)  # the moments of the mask's bounding box alone: the same, cheaper
    if w == 0 or h == 0:
        return None
    # A 0/1 mask's grey-level moments are its binary ones, which OpenCV computes slower.
    m = cv2.moments(mask[y:y + h, x:x + w])
    if m["m00"] < 1:
        return None
    cu, cv = m["m10"] / m["m00"] + x, m["m01"] / m["m00"] + y
    angle = 0.5 * np.arctan2(2 * m["mu11"], m["mu20"] - m["mu02"])
    return np.array([2 * cu + 0.5, 2 * cv + 0.5, angle, 4 * m["m00"]])


class Acquirer:
    """Finds `model` in images of `cameras` without a prior state (module docstring)."""

    def __init__(self, model: HandModel, cameras: Sequence[Camera], config: AcquireConfig | None = None,
                 polarity: float = 1.0) -> None:
        self.model = model
        self.cameras = list(cameras)
        self.config = config or AcquireConfig()
        if self.config.tip_search and len(self.cameras) < 2:
            raise ValueError(f"AcquireConfig.tip_search triangulates fingertips: it needs two or more cameras, "
                             f"got {len(self.cameras)}")
        self.polarity = polarity
        self._palm_corners = model.palm_box
        self._buffers = [np.zeros(((c.height + 1) // 2, (c.width + 1) // 2), np.uint8) for c in self.cameras]
        # Per camera: rotation (transposed) and translation to the camera frame, focal scales,
        # principal point, and each link's radius in half-scale pixels at unit depth (a
        # perspective camera's is divided by the link's depth).
        self._projection = [(c.cam_from_world[:3, :3].T.copy(), c.cam_from_world[:3, 3].copy(),
                             np.array([c.alpha_u, c.alpha_v]), np.array([c.u0, c.v0]),
                             model.link_radius * abs(c.alpha_u) * (0.5 if c.is_perspective else 1.0))
                            for c in self.cameras]
        self._thickness = [np.maximum(np.round(p[4]), 1).astype(int).tolist() for p in self._projection]
        self._recent: dict[bytes, list[np.ndarray]] = {}
        self._n_palm = 3 if model.palm == "table" else 7  # the palm's states come first
        self._in_palm: dict[bytes, np.ndarray] = {}
        self._start_area = [float(sil.sum()) * 4 for sil in self.silhouettes(model.start_state())]
        self._finger_values = self._finger_grid()
        self._curls = self._flexion_grid(self.config.curl_grid, coupled=True)
        self._fine = self._flexion_grid(self.config.fine_grid, coupled=False)
        self._choices = self._flexion_grid(self.config.fine_grid, coupled=False,
                                           abductions=self.config.choice_abductions)
        self._choice_names = [model.chains[model.link_chain[links[0]]].name for _, links, _ in self._choices]
        self._finger_states = [(name, np.array(model.chain_states(name), int)) for name in model.chain_names]
        for field_name in ("nudge_fingers", "limit_fingers"):
            if not set(getattr(self.config, field_name)) <= set(model.chain_names):
                raise ValueError(f"AcquireConfig.{field_name} {getattr(self.config, field_name)} must be fingers of "
                                 f"the model: {model.chain_names}")
        if model.palm != "free" and (self.config.graft_fingers or self.config.explore_rounds > 1
                                     or self.config.far_every_ranking):
            # They read a free palm's quaternion and position, and its search over 3-D rotations.
            raise ValueError("AcquireConfig.graft_fingers, explore_rounds > 1 and far_every_ranking need a free "
                             "(full-hand) palm; "
                             f"the model's palm is {model.palm!r}")
        self._pool: list[tuple[np.ndarray, Verification]] = []
        self._last: np.ndarray | None = None
        self._explored: list[list[np.ndarray]] = []
        self._gone = False  # the last search's images held no hand
        self._flexions = np.array([i for _, states in self._finger_states for i in states
                                   if "abd" not in model.state_names[i]], int)
        self._rotations = (rotation_grid(self.config.rotation_directions, self.config.rotation_rolls)
                           if model.palm == "free" and self.config.rotation_directions else None)

    # ------------------------------------------------------------------ model silhouettes
    def silhouettes(self, q: np.ndarray) -> list[np.ndarray]:
        """The predicted silhouettes of state q, one per camera: uint8 0/1 at half resolution
        (not to be written to: the last few are kept and handed out again). The hand is posed
        once for all cameras (the search evaluates thousands of states, so this is its inner
        loop). Kept because the search asks again for states it has just drawn: a placed
        palm's overlap after its moments, the overlap and moments of the state a step ends on."""
        key = q.tobytes()
        if key in self._recent:
            return self._recent[key]
        if len(self._recent) >= RECENT_SILHOUETTES:
            del self._recent[next(iter(self._recent))]  # the oldest (dicts keep insertion order)
        self._recent[key] = sils = self._draw_all(q)
        for sil in sils:
            sil.flags.writeable = False
        return sils

    def _draw_all(self, q: np.ndarray) -> list[np.ndarray]:
        # States that differ in the palm alone (the palm's placement, half the polish) move
        # the posed hand rigidly: its points in the palm frame are kept per finger state, and
        # only moved, which costs a tenth of the forward kinematics.
        model = self.model
        world_from_palm = model.world_from_palm(q)
        rot, trans = world_from_palm[:3, :3], world_from_palm[:3, 3]
        key = q[self._n_palm:].tobytes()
        in_palm = self._in_palm.get(key)
        if in_palm is not None:
            points = in_palm @ rot.T + trans
        else:
            links = model.link_segments(model.forward(q)).reshape(-1, 3)
            points = np.concatenate([links, self._palm_corners @ rot.T + trans])
            if len(self._in_palm) >= RECENT_SILHOUETTES:
                del self._in_palm[next(iter(self._in_palm))]
            self._in_palm[key] = np.concatenate([(links - trans) @ rot, self._palm_corners])
        return [self._draw(points, camera) for camera in range(len(self.cameras))]

    def _draw(self, points: np.ndarray, camera: int, links: list[int] | None = None,
              base: np.ndarray | None = None) -> np.ndarray:
        """The silhouette of posed world points (link ends, then palm corners) in a camera;
        given `links`, only those links, drawn over a copy of `base` (with no base, over the
        palm: the silhouette of the hand without the other links)."""
        n, cam = self.model.n_links, self.cameras[camera]
        rot_t, trans, scale, centre, radius = self._projection[camera]
        in_cam = points @ rot_t + trans
        mask = np.zeros(self._buffers[camera].shape, np.uint8) if base is None else base.copy()
        if cam.is_perspective:
            depth = in_cam[:, 2]
            if not depth.min() > 1e-3:  # part of the hand behind the camera (or NaN): nothing drawn
                return mask
            inv = 1.0 / depth
            uv = in_cam[:, :2] * inv[:, None] * scale + centre
            radius = radius * (inv[0:2 * n:2] + inv[1:2 * n:2])
        else:
            uv = in_cam[:, :2] * scale + centre
        if not np.abs(uv).max() <= 1e5:  # also catches NaN
            return mask
        fixed = np.round(uv * 4).astype(np.int32)  # half scale with 3 fractional bits
        # Half the diameter at half scale (an orthographic view's the same for every state, made once).
        thickness = np.maximum(np.round(radius), 1).astype(int).tolist() if cam.is_perspective else (
            self._thickness[camera])
        # One cv2.line per link: the same pixels as a two-point open polyline, with less
        # conversion work per call (plain Python ints).
        ends = fixed[: 2 * n].reshape(n, 4)
        if links is not None:
            ends, thickness = ends[links], [thickness[k] for k in links]
        for (u0, v0, u1, v1), t in zip(ends.tolist(), thickness, strict=True):
            cv2.line(mask, (u0, v0), (u1, v1), 1, t, cv2.LINE_8, 3)
        if base is None:
            cv2.fillConvexPoly(mask, cv2.convexHull(fixed[2 * n:]), 1, cv2.LINE_8, 3)
        return mask

    # ------------------------------------------------------------------ segmentation
    def segment(self, frames: Sequence[np.ndarray]) -> list[Blob] | None:
        """The hand's blob in every image, or None when some image holds no hand."""
        blobs = []
        for i, image in enumerate(frames):
            half = cv2.resize(image, (self._buffers[i].shape[1], self._buffers[i].shape[0]),
                              interpolation=cv2.INTER_AREA)
            if self.polarity < 0:
                half = 255 - half
            _, bright = cv2.threshold(half, 0, 1, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
            fg, bg = half[bright > 0], half[bright == 0]
            if len(fg) == 0 or len(bg) == 0 or float(fg.mean()) - float(bg.mean()) < self.config.min_contrast:
                return None
            bright = cv2.morphologyEx(bright, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
            count, labels, stats, _ = cv2.connectedComponentsWithStats(bright, connectivity=8)
            if count < 2:
                return None
            areas = stats[1:, cv2.CC_STAT_AREA]
            largest = 1 + int(np.argmax(areas))
            mask = (labels == largest).astype(np.uint8)
            lo, hi = self.config.area_range
            if 4 * areas.max() < lo * self._start_area[i]:
                # Too small for the hand alone: the hand may image as several parts (a finger
                # apart from the palm where the image's border cuts across the hand), so the
                # union of those no speck.
                parts = 1 + np.flatnonzero(4 * areas >= self.config.part_area * self._start_area[i])
                mask = np.isin(labels, parts).astype(np.uint8)
            mom = moments_of(mask)
            if mom is None or not lo * self._start_area[i] <= mom[3] <= hi * self._start_area[i]:
                return None
            blobs.append(Blob(mask=mask, moments=mom, area=int(np.count_nonzero(mask))))
        return blobs

    # ------------------------------------------------------------------ hypotheses
    def _palm_params(self) -> list[int]:
        """States the moment matching moves: table palm x, z, ry; free palm x, y, z (its turn
        about the vertical is a separate parameter, see `_with_palm`)."""
        if self.model.palm == "table":
            return [0, 1, 2]
        return [4, 5, 6]

    def _with_palm(self, q: np.ndarray, params: np.ndarray) -> np.ndarray:
        """q with the palm parameters set: table (x, z, ry); free (x, y, z, turn about the
        vertical applied to q's orientation)."""
        out = q.copy()
        if self.model.palm == "table":
            out[:3] = params
        else:
            out[4:7] = params[:3]
            turned = rot_y(params[3]) @ matrix_from_quaternion(q[:4])
            out[:4] = quaternion_from_matrix(turned)
        return self.model.clip(out)

    def _moment_residual(self, q: np.ndarray, blobs: list[Blob], with_angle: bool) -> np.ndarray:
        res = []
        for sil, blob in zip(self.silhouettes(q), blobs, strict=True):
            mom = moments_of(sil)
            if mom is None:
                mom = np.array([-1e3, -1e3, 0.0, 0.0])
            target = blob.moments
            size = np.sqrt(target[3])
            res += [mom[0] - target[0], mom[1] - target[1]]
            if with_angle:
                turn = (mom[2] - target[2] + np.pi / 2) % np.pi - np.pi / 2  # principal axes are mod pi
                res.append(0.5 * size * turn)
            if self.model.palm == "free":
                res.append(np.sqrt(mom[3]) - size)
        return np.array(res)

    def match_palm(self, q: np.ndarray, blobs: list[Blob], turn: bool = True,
                   jacobian: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """q with its palm moved (and, if `turn`, turned about the vertical) so that the
        predicted silhouette's centroid (and principal direction; a free palm's area too)
        matches the blobs', and the Jacobian of the moments last used (None if none was).

        Damped Gauss-Newton with a numerical Jacobian that is kept from step to step (and
        taken as `jacobian` from an earlier match of the same kind): the moments move nearly
        linearly with the palm's position and turn, so it is measured again only where a step
        with the kept one fails to lower the residual. Each measurement costs a silhouette per
        moved parameter, the search's largest share of them."""
        cfg, free = self.config, self.model.palm == "free"
        params = np.concatenate([q[4:7], [0.0]]) if free else q[:3].copy()
        steps = np.array([0.003, 0.003, 0.003, 0.03]) if free else np.array([0.003, 0.003, 0.03])
        moved = np.arange(len(params)) if turn else np.arange(len(params) - 1)
        current = q
        r = self._moment_residual(current, blobs, turn)
        jac, fresh, taken = jacobian, False, 0
        while taken < cfg.palm_iterations:
            if jac is None:
                jac = np.empty((len(r), len(moved)))
                for col, j in enumerate(moved):
                    p = params.copy()
                    p[j] += steps[j]
                    jac[:, col] = (self._moment_residual(self._with_palm(q, p), blobs, turn) - r) / steps[j]
                fresh = True
            normal = jac.T @ jac
            damping = 1e-3 * np.trace(normal) / len(moved) + 1e-9
            step = np.linalg.solve(normal + damping * np.eye(len(moved)), jac.T @ r)
            new_params = params.copy()
            new_params[moved] -= step
            r_new = None
            if np.isfinite(step).all():
                trial = self._with_palm(q, new_params)
                r_new = self._moment_residual(trial, blobs, turn)
            if r_new is None or r_new @ r_new >= r @ r:
                if fresh:
                    break
                jac = None  # the kept Jacobian misled: measure it here and try again
                continue
            params, current, r, fresh, taken = new_params, trial, r_new, False, taken + 1
            if r @ r < 0.25 * len(r):  # within half a pixel
                break
        return current, jac

    def _finger_grid(self) -> list[tuple[np.ndarray, list[np.ndarray]]]:
        """Per searchable finger: its state indices and the value combinations tried."""
        model, cfg = self.model, self.config
        grid = []
        for chain in model.chains:
            idx = np.array(model.chain_states(chain.name))
            if len(idx) == 0 or len(idx) > cfg.max_finger_states:
                continue
            axes = []
            for s in idx:
                lo, hi = model.lower[s], model.upper[s]
                axes.append(np.linspace(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo), cfg.finger_grid))
            grid.append((idx, [np.array(v) for v in itertools.product(*axes)]))
        return grid

    def _iou(self, q: np.ndarray, blobs: list[Blob]) -> float:
        return _overlap(self.silhouettes(q), blobs)

    def _palm_starts(self) -> list[np.ndarray]:
        """Start states of the palm search: the start state turned about the vertical by each
        of `palm_turns` (the blob's principal axis mixes palm and fingers, so the turn is
        searched, not read off it)."""
        start = self.model.start_state()
        out = []
        for turn in self.config.palm_turns:
            if self.model.palm == "table":
                q = start.copy()
                q[2] += turn
            else:
                q = self._with_palm(start, np.concatenate([start[4:7], [turn]]))
            out.append(self.model.clip(q))
        return out

    def _search_fingers(self, q: np.ndarray, blobs: list[Blob]) -> np.ndarray:
        """Finger by finger, the grid values whose silhouette best overlaps the blobs."""
        for idx, combos in self._finger_values:
            best_iou, best_q = -1.0, q
            for values in combos:
                trial = q.copy()
                trial[idx] = values
                iou = self._iou(trial, blobs)
                if iou > best_iou:
                    best_iou, best_q = iou, trial
            q = best_q
        return q

    def _polish(self, q: np.ndarray, blobs: list[Blob]) -> tuple[float, np.ndarray]:
        """Coordinate ascent of the silhouette IoU over the searched states (palm and grid
        fingers), with steps of a third of the grid spacing, halved each round."""
        iou = self._iou(q, blobs)
        states = self._palm_params()
        if self.model.palm == "free":
            states = states[:3]
        steps = {s: (0.004 if s in states[:2] or self.model.palm == "free" else 0.06) for s in states}
        for idx, _ in self._finger_values:
            for s in idx:
                steps[int(s)] = (self.model.upper[s] - self.model.lower[s]) * 0.8 / (self.config.finger_grid - 1) / 3
        for _ in range(self.config.polish_rounds):
            for s, h in steps.items():
                for sign in (1.0, -1.0):
                    trial = q.copy()
                    trial[s] += sign * h
                    trial = self.model.clip(trial)
                    trial_iou = self._iou(trial, blobs)
                    if trial_iou > iou:
                        q, iou = trial, trial_iou
                        break
            steps = {s: h / 2 for s, h in steps.items()}
        return iou, q

    def hypotheses(self, blobs: list[Blob], every_ranking: bool = False) -> Iterator[tuple[float, np.ndarray]]:
        """(silhouette IoU, state) hypotheses from the blobs, lazily, most promising first: the
        palm placed on the blob's centroid from each palm turn, ranked by overlap; for the best
        `hypotheses` of those in turn, the fingers searched, the palm matched again (turn
        included) and everything polished. Lazily, so that a search that accepts an early
        hypothesis pays nothing for the later ones. `every_ranking`: a free palm's candidates
        from every round's ranking at once (`_free_hypotheses`)."""
        cfg = self.config
        if self._rotations is not None:
            yield from self._free_hypotheses(blobs, every_ranking)
            return
        placed, jac = [], None
        for start in self._palm_starts():  # the starts differ in turn alone: one Jacobian serves all
            q, jac = self.match_palm(start, blobs, turn=False, jacobian=jac)
            placed.append(q)
        ranked = sorted(((self._iou(q, blobs), q) for q in placed), key=lambda t: -t[0])
        for _, q in ranked[: cfg.hypotheses]:
            for _ in range(cfg.finger_sweeps if self._finger_values else 0):
                q = self._search_fingers(q, blobs)
                q, _ = self.match_palm(q, blobs)
            yield self._polish(q, blobs)

    # ------------------------------------------------------------------ free palm: all rotations
    def _flexion_grid(self, n: int, coupled: bool, abductions: int = 0
                      ) -> list[tuple[np.ndarray, list[int], list[np.ndarray]]]:
        """Per finger: its searched states, its links and the values tried, `n` fractions of
        each flexion's range; `coupled`: the first flexion and the later ones together (n * n
        values), else every flexion on its own (n ** flexions). Given `abductions`, the
        finger's first abduction too, on that many fractions of its range (each with every
        flexion value); else the abductions stay where they are."""
        model = self.model
        fractions = np.linspace(0.1, 0.9, n) if coupled else np.linspace(0.05, 0.95, n)
        spread = np.linspace(0.1, 0.9, abductions)
        out = []
        for c, chain in enumerate(model.chains):
            names = [f"{chain.name}_{j.name}" for j in chain.joints if j.actuated]
            flex = np.array([model.state_index(s) for s in names if "abd" not in s])
            abd = [model.state_index(s) for s in names if "abd" in s][:1 if abductions else 0]
            if n == 0 or len(flex) == 0:
                continue
            states = np.concatenate([abd, flex]).astype(int)
            lo, span = model.lower[states], model.upper[states] - model.lower[states]
            if coupled:
                curls = [[a] + [b] * (len(flex) - 1) for a in fractions for b in fractions]
            else:
                curls = [list(v) for v in itertools.product(fractions, repeat=len(flex))]
            combos = [np.array([a, *v]) for a in spread for v in curls] if abd else [np.array(v) for v in curls]
            out.append((states, np.flatnonzero(model.link_chain == c).tolist(), [lo + v * span for v in combos]))
        return out

    def _rotated(self, q: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        out = q.copy()
        out[:4] = quaternion_from_matrix(rotation)
        return out

    def place(self, q: np.ndarray, blobs: list[Blob]) -> np.ndarray:
        """q with its free palm moved so that the predicted silhouettes' centroids (and, in a
        perspective camera, areas) match the blobs'. The silhouette moves with the palm, so
        each step solves, in least squares over the cameras, for the translation that moves
        the palm origin's image by the centroid's offset and, in a perspective camera, its
        depth by the square root of the areas' ratio: exact in an orthographic view (one
        step; two cameras triangulate the blob) but where the image's border or the limits
        cut the silhouette, two steps under perspective. Two silhouettes a step, where
        `match_palm` measures a Jacobian. (Two steps in orthographic views too placed more
        exactly but found fewer poses: 6 and 3 of 20 on the two pose seeds, RESULTS.md.)"""
        perspective = any(cam.is_perspective for cam in self.cameras)
        for _ in range(2 if perspective else 1):
            rows, offsets = [], []
            for cam, sil, blob in zip(self.cameras, self.silhouettes(q), blobs, strict=True):
                mom = moments_of(sil)
                if mom is None:
                    return q
                rotation = cam.cam_from_world[:3, :3]
                x, y, z = cam.to_camera(q[None, 4:7])[0]
                if cam.is_perspective:
                    grad = np.array([[cam.alpha_u / z, 0, -cam.alpha_u * x / z**2],
                                     [0, cam.alpha_v / z, -cam.alpha_v * y / z**2]])
                    rows += [grad @ rotation, cam.alpha_u / z * rotation[2:]]
                    offsets += [blob.moments[:2] - mom[:2], [cam.alpha_u * (np.sqrt(mom[3] / blob.moments[3]) - 1)]]
                else:
                    rows.append(np.diag([cam.alpha_u, cam.alpha_v]) @ rotation[:2])
                    offsets.append(blob.moments[:2] - mom[:2])
            move = np.linalg.lstsq(np.concatenate(rows), np.concatenate(offsets), rcond=None)[0]
            q = q.copy()
            q[4:7] += move
            q = self.model.clip(q)
        return q

    def _search_curls(self, q: np.ndarray, blobs: list[Blob], grid: list[tuple[np.ndarray, list[int], list[np.ndarray]]]
                      ) -> tuple[float, np.ndarray]:
        """Finger by finger, the grid's flexions whose silhouette best overlaps the blobs."""
        iou = self._iou(q, blobs)
        for flex, links, values in grid:
            overlaps = self._finger_overlaps(q, blobs, flex, links, values)
            best = int(np.argmax(overlaps))
            if overlaps[best] > iou:
                iou, q = float(overlaps[best]), q.copy()
                q[flex] = values[best]
        return iou, q

    def _finger_overlaps(self, q: np.ndarray, blobs: list[Blob], flex: np.ndarray, links: list[int],
                         values: list[np.ndarray]) -> np.ndarray:
        """The overlap with the blobs of q with one finger's states `flex` set to each of
        `values`. Only the finger moves, so only its links are posed (for all values at once,
        `HandModel.chain_link_segments`) and drawn, over the rest of the hand drawn once, and
        counted in the box they cover (`_finger_counts`)."""
        model = self.model
        pose = model.forward(q)
        others = [k for k in range(model.n_links) if k not in links]
        segments = model.link_segments(pose)
        points = np.concatenate([segments.reshape(-1, 3), model.palm_corners(pose)])
        trials = np.repeat(segments[None], len(values), axis=0)  # (values, n_links, 2, 3)
        trials[:, links] = model.chain_link_segments(q, int(model.link_chain[links[0]]), flex, np.array(values))
        inter, union = [0] * len(values), [0] * len(values)
        for c, blob in enumerate(blobs):
            both, drawn = self._finger_counts(trials.reshape(len(values), -1, 3), c, links,
                                              self._draw(points, c, others), blob.mask)
            inter = [i + b for i, b in zip(inter, both, strict=True)]
            union = [u + d + blob.area - b for u, d, b in zip(union, drawn, both, strict=True)]
        return np.array([i / u if u else 0.0 for i, u in zip(inter, union, strict=True)])

    def _finger_counts(self, trials: np.ndarray, camera: int, links: list[int], rest: np.ndarray,
                       mask: np.ndarray) -> tuple[list[int], list[int]]:
        """For each trial's posed link ends (m, 2 n_links, 3), the pixels of its silhouette in a
        camera, the links `links` drawn over `rest` (`_draw` with a base: the same operations,
        batched), that are in `mask`, and all of them. A trial's links that lie well inside the
        image are drawn in the box they cover alone, the counts of `rest` corrected there: the
        same pixels, since OpenCV draws a shape moved by whole pixels moved where no border
        clips it."""
        n, cam = self.model.n_links, self.cameras[camera]
        rot_t, trans, scale, centre, radius = self._projection[camera]
        in_cam = trials @ rot_t + trans
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            if cam.is_perspective:
                depth = in_cam[..., 2]
                drawn = depth.min(axis=1) > 1e-3  # else nothing drawn (part of the hand behind the camera)
                inv = 1.0 / depth
                uv = in_cam[..., :2] * inv[..., None] * scale + centre
                radius = radius * (inv[:, 0:2 * n:2] + inv[:, 1:2 * n:2])
            else:
                drawn = np.ones(len(trials), bool)
                uv = in_cam[..., :2] * scale + centre
                radius = np.broadcast_to(radius, (len(trials), n))
            drawn &= np.abs(uv).max(axis=(1, 2)) <= 1e5  # also catches NaN
            uv = np.where(drawn[:, None, None], uv, 0.0)
            fixed = np.round(uv * 4).astype(np.int32)  # half scale with 3 fractional bits
            thickness = np.maximum(np.round(np.where(drawn[:, None], radius, 1.0)), 1).astype(int)
        ends = fixed[:, : 2 * n].reshape(len(trials), n, 4)[:, links]
        thickness = thickness[:, links]
        # The box the links cover: their ends' pixels, widened by a line's width and more.
        u, v = ends[..., 0::2] >> 3, ends[..., 1::2] >> 3
        pad = thickness.max(axis=1) + 2
        x0, x1 = u.min(axis=(1, 2)) - pad, u.max(axis=(1, 2)) + pad + 1
        y0, y1 = v.min(axis=(1, 2)) - pad, v.max(axis=(1, 2)) + pad + 1
        h, w = rest.shape
        boxed = (x0 >= 0) & (y0 >= 0) & (x1 <= w) & (y1 <= h)
        rest_both, rest_drawn = int(np.count_nonzero(rest & mask)), int(np.count_nonzero(rest))
        both, count = [rest_both] * len(trials), [rest_drawn] * len(trials)
        for i, lines, thick, left, top, right, bottom, in_box in zip(
                np.flatnonzero(drawn).tolist(), ends[drawn].tolist(), thickness[drawn].tolist(), x0[drawn].tolist(),
                y0[drawn].tolist(), x1[drawn].tolist(), y1[drawn].tolist(), boxed[drawn].tolist(), strict=True):
            if in_box:
                box = (slice(top, bottom), slice(left, right))
                under = rest[box]
                sil = under.copy()
                ox, oy = 8 * left, 8 * top
                for (u0, v0, u1, v1), t in zip(lines, thick, strict=True):
                    cv2.line(sil, (u0 - ox, v0 - oy), (u1 - ox, v1 - oy), 1, t, cv2.LINE_8, 3)
                added = sil ^ under
                both[i] += np.count_nonzero(added & mask[box])
                count[i] += np.count_nonzero(added)
            else:
                sil = rest.copy()
                for (u0, v0, u1, v1), t in zip(lines, thick, strict=True):
                    cv2.line(sil, (u0, v0), (u1, v1), 1, t, cv2.LINE_8, 3)
                both[i], count[i] = np.count_nonzero(sil & mask), np.count_nonzero(sil)
        return both, count

    def choose_fingers(self, q: np.ndarray, blobs: list[Blob], refine: Refine,
                       verify: Callable[[np.ndarray], Verification]) -> tuple[np.ndarray, Verification]:
        """q's fingers chosen by the image's edges, and its verification: the silhouettes admit
        several flexions of a finger (one bent towards a camera and one straight look alike),
        but the right one puts its outline on the image's edges. q is refined (`refine`, the
        tracker's edge fit) and verified; then finger by finger, for those whose verified
        support is below `choice_enough`, `finger_choices` other flexions from the fine grid
        (`fine_grid`; the best overlaps, at least `choice_spacing` apart) are each set on the
        state, refined and verified, and the state whose whole outline is best supported
        (`Verification.support`) is kept for the next finger. (Judged by that finger's support
        alone, or by the confidence, it chose worse: the edge fit from a wrong other finger
        moves the palm, and one wrong finger sets the confidence near 0.)"""
        cfg, model = self.config, self.model
        best, evidence = self._refined(q, None, refine, verify)
        for (states, links, values), name in zip(self._choices, self._choice_names, strict=True):
            if evidence.finger_support[name] >= cfg.choice_enough:
                continue
            overlaps = self._finger_overlaps(best, blobs, states, links, values)
            chosen: list[np.ndarray] = [best[states]]
            for i in np.argsort(-overlaps, kind="stable"):
                if len(chosen) > cfg.finger_choices:
                    break
                if all(np.abs(values[i] - c).max() >= cfg.choice_spacing for c in chosen):
                    chosen.append(values[i])
            base = best
            for value in chosen[1:]:
                trial = base.copy()
                trial[states] = value
                refined, trial_evidence = self._refined(model.clip(trial), None, refine, verify)
                if trial_evidence.support > evidence.support:
                    best, evidence = refined, trial_evidence
        return best, evidence

    def _turn_ascent(self, q: np.ndarray, blobs: list[Blob], iou: float) -> tuple[float, np.ndarray]:
        """Coordinate ascent of the overlap over turns of the palm about the world's axes
        (`local_turn`, halved each round), the palm placed again after each turn."""
        size = self.config.local_turn
        for _ in range(self.config.polish_rounds):
            for axis in np.eye(3):
                for sign in (1.0, -1.0):
                    turn = cv2.Rodrigues(sign * size * axis)[0]
                    trial = self.place(self._rotated(q, turn @ matrix_from_quaternion(q[:4])), blobs)
                    trial_iou = self._iou(trial, blobs)
                    if trial_iou > iou:
                        q, iou = trial, trial_iou
                        break
            size /= 2
        return iou, q

    def _free_hypotheses(self, blobs: list[Blob], every_ranking: bool = False
                         ) -> Iterator[tuple[float, np.ndarray]]:
        """A free palm's hypotheses over all 3-D rotations (`rotation_directions`): every
        orientation of the grid, fingers at the start state, placed on the blobs (position
        and depth, `place`) and ranked by overlap; for the best distinct ones, the
        fingers' curls searched, the orientation ascended, the curls again, then the contour
        fit (`align`). Orientations the run's earlier searches built (`explore_rounds`) are
        passed over. `every_ranking`: the candidates of every round's ranking at once (the
        start state's fingers, then each of `explore_curls`), each distinct from those before,
        all ranked together by their overlap (`AcquireConfig.far_every_ranking`)."""
        cfg = self.config
        rounds = len(self._explored)  # this search's place in the run
        if every_ranking:
            curls: list[float | None] = [None, *cfg.explore_curls]
        else:
            curls = [cfg.explore_curls[rounds - 1] if 0 < rounds <= len(cfg.explore_curls) else None]
        kept: list[np.ndarray] = []
        skipped = [r for rotations in self._explored for r in rotations]
        self._explored.append(kept)
        candidates = []
        for curl in curls:
            start = self.model.start_state()
            if curl is not None:
                start[self._flexions] = self.model.lower[self._flexions] + curl * (
                    self.model.upper[self._flexions] - self.model.lower[self._flexions])
            placed = []
            for rotation in self._rotations:
                q = self.place(self._rotated(start, rotation), blobs)
                placed.append((self._iou(q, blobs), q))
            placed.sort(key=lambda t: -t[0])
            built = 0
            for _, q in placed:
                rotation = matrix_from_quaternion(q[:4])
                if all(_angle(rotation, other) >= cfg.distinct_angle for other in kept + skipped):
                    kept.append(rotation)
                    built += 1
                    iou, q = self._search_curls(q, blobs, self._curls)
                    q = self.place(q, blobs)
                    iou, q = self._turn_ascent(q, blobs, self._iou(q, blobs))
                    iou, q = self._search_curls(q, blobs, self._curls)
                    if cfg.contour_steps:
                        q = self.align(q, blobs)
                        iou = self._iou(q, blobs)
                    candidates.append((iou, q))
                if built >= cfg.rotation_candidates:
                    break
        candidates.sort(key=lambda t: -t[0])
        for iou, q in candidates[: cfg.hypotheses]:
            if self._fine:
                iou, q = self._search_curls(q, blobs, self._fine)
                if cfg.contour_steps:
                    q = self.align(q, blobs)
                    iou = self._iou(q, blobs)
            yield iou, q

    # ------------------------------------------------------------------ contour alignment
    def _signed_distance(self, blob: Blob) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The blob outline's signed distance (half-resolution pixels, negative inside), its
        gradient along u and v, and its outline's points (`Blob.outline`), computed once per
        blob. (At full resolution, the image thresholded near the blob, it found fewer poses:
        6 of 20 where this finds 9, RESULTS.md.)"""
        if blob.distance is None:
            contours, _ = cv2.findContours(blob.mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            blob.outline = np.concatenate([c.reshape(-1, 2) for c in contours])[::OUTLINE_STEP] * 2.0 + 0.5
            inside = cv2.distanceTransform(blob.mask, cv2.DIST_L2, 3)
            outside = cv2.distanceTransform(1 - blob.mask, cv2.DIST_L2, 3)
            signed = np.where(blob.mask > 0, 0.5 - inside, outside - 0.5).astype(np.float32)
            grad_v, grad_u = np.gradient(signed)
            blob.distance = (signed, grad_u.astype(np.float32), grad_v.astype(np.float32))
        return blob.distance

    def _contour(self, q: np.ndarray, blobs: list[Blob], with_jacobian: bool = True
                 ) -> tuple[np.ndarray, np.ndarray | None]:
        """Residuals (full-resolution pixels) of the model's predicted occluding contour
        against the blobs' outlines: at points on both sides of every link's image, the
        fingertips' caps and the palm box's image outline, in every camera, each point's
        signed distance to the blob's outline; points another part of the predicted hand
        covers (not on its silhouette's outline) or outside the image are left out. And
        their Jacobians (n, n_states): the distance's gradient times the pixel Jacobian of
        the point (paper eq. 7-10; the side offset of a link's image is taken as rigid)."""
        r, jacobian = self._contour_lazily(q, blobs)
        return r, jacobian() if with_jacobian else None

    def _contour_lazily(self, q: np.ndarray, blobs: list[Blob]) -> tuple[np.ndarray, Callable[[], np.ndarray]]:
        """`_contour`'s residuals, and a function that makes their Jacobians: the contour fit
        asks for those of the steps it keeps alone."""
        model = self.model
        pose = model.forward(q)
        ends = model.link_segments(pose)
        fractions = CONTOUR_FRACTIONS
        axis_points = (ends[:, :1] + fractions[None, :, None] * (ends[:, 1:] - ends[:, :1])).reshape(-1, 3)
        corners = model.palm_corners(pose)
        n_axis = len(axis_points)
        points = np.concatenate([axis_points, model.tips(pose), corners])
        radius = np.concatenate([np.repeat(model.link_radius, len(fractions)), model.link_radius[model.tip_link]])
        n_tips = len(model.chains)
        res, kept = [], []
        for cam, sil, blob in zip(self.cameras, self.silhouettes(q), blobs, strict=True):
            in_cam = cam.to_camera(points)
            if not in_cam[:, 2].min() > 1e-3 and cam.is_perspective:
                continue
            uv = cam.project_camera_points(in_cam)
            size = abs(cam.alpha_u)  # pixels per metre at unit depth (a mirrored image keeps sizes)
            scale = size / in_cam[:, 2] if cam.is_perspective else np.full(len(points), size)
            # Link sides: the axis point moved by the link's image radius across its image direction.
            link_uv = uv[:n_axis].reshape(model.n_links, len(fractions), 2)
            seg_uv = cam.project(ends.reshape(-1, 3)).reshape(model.n_links, 2, 2)
            along = _unit(seg_uv[:, 1] - seg_uv[:, 0])
            normal = np.stack([-along[:, 1], along[:, 0]], axis=1)
            rho = (radius[:n_axis] * scale[:n_axis]).reshape(model.n_links, len(fractions), 1)
            sides = [link_uv + rho * normal[:, None], link_uv - rho * normal[:, None]]
            # Each side's outward normal, its link's normal (and negated) for each of its points.
            outward = np.repeat(normal, len(fractions), axis=0)
            tip_uv = uv[n_axis:n_axis + n_tips]
            tip_dir = along[model.tip_link]
            tip_rho = radius[n_axis:, None] * scale[n_axis:n_axis + n_tips, None]
            samples = [s.reshape(-1, 2) for s in sides] + [tip_uv + tip_rho * tip_dir]
            normals = [outward, -outward, tip_dir]
            carriers = [np.arange(n_axis), np.arange(n_axis), n_axis + np.arange(n_tips)]
            # The palm box's image outline: its corners' convex hull, sampled along each side.
            corner_uv = uv[-8:]
            hull = cv2.convexHull(corner_uv.astype(np.float32), returnPoints=False).ravel()
            if len(hull) >= 3:
                a, b = hull, np.concatenate([hull[1:], hull[:1]])
                s = PALM_SIDE_FRACTIONS
                samples.append((corner_uv[a][:, None] * (1 - s)[None, :, None]
                                + corner_uv[b][:, None] * s[None, :, None]).reshape(-1, 2))
                side = corner_uv[b] - corner_uv[a]
                centre = corner_uv[hull].mean(axis=0)
                out_n = _unit(np.stack([side[:, 1], -side[:, 0]], axis=1))
                out_n *= np.sign(((corner_uv[a] - centre) * out_n).sum(axis=1))[:, None]
                normals.append(np.repeat(out_n, len(s), axis=0))
                carriers.append(np.stack([a, b], axis=1))
            uvs = np.concatenate(samples)
            outs = np.concatenate(normals)
            # On the predicted silhouette's outline: just outside the point, no other part of the hand.
            probe = np.round((uvs + 2.0 * outs - 0.5) / 2).astype(int)
            h, w = sil.shape
            inside_image = (probe[:, 0] >= 0) & (probe[:, 0] < w) & (probe[:, 1] >= 0) & (probe[:, 1] < h)
            keep = inside_image.copy()
            keep[inside_image] = sil[probe[inside_image, 1], probe[inside_image, 0]] == 0
            signed, grad_u, grad_v = self._signed_distance(blob)
            kept_uv, kept_normal = uvs[keep], outs[keep]
            half = (kept_uv - 0.5) / 2
            res.append(2.0 * _bilinear(signed, half))
            # And the other way: each point of the blob's outline to the nearest predicted one,
            # along its normal; a part of the blob no predicted contour comes near (a finger the
            # model holds curled) pulls one there.
            outline = blob.outline
            assert outline is not None  # set with the distance
            nearest = None
            if len(kept_uv):
                # Squared distances (outline, kept): the sum of the two squares, as the sum over
                # a last axis of two, but in contiguous passes (a tenth of its cost).
                du = np.subtract.outer(outline[:, 0], kept_uv[:, 0])
                dv = np.subtract.outer(outline[:, 1], kept_uv[:, 1])
                du *= du
                dv *= dv
                du += dv
                nearest = np.argmin(du, axis=1)
                res.append(((kept_uv[nearest] - outline) * kept_normal[nearest]).sum(axis=1))
            kept.append((cam, in_cam, carriers, keep, half, nearest, kept_normal, grad_u, grad_v))

        def jacobian() -> np.ndarray:
            chain = np.concatenate([np.repeat(model.link_chain, len(fractions)), np.arange(n_tips), np.zeros(8, int)])
            frame = np.concatenate([np.repeat(model.link_frame, len(fractions)), model.tip_frame, np.zeros(8, int)])
            dp = model.point_jacobian(q, pose, chain, frame, points)
            jacs = []
            for cam, in_cam, carriers, keep, half, nearest, kept_normal, grad_u, grad_v in kept:
                duv = cam.pixel_jacobian(in_cam, dp)
                grad = np.stack([_bilinear(grad_u, half), _bilinear(grad_v, half)], axis=1)
                rows = []
                for carrier in carriers:
                    if carrier.ndim == 1:
                        rows.append(duv[carrier])
                    else:  # palm outline samples: interpolated between their corners
                        first_corner = n_axis + n_tips
                        ja, jb = duv[first_corner + carrier[:, 0]], duv[first_corner + carrier[:, 1]]
                        s = PALM_SIDE_FRACTIONS
                        rows.append((ja[:, None] * (1 - s)[None, :, None, None] + jb[:, None] * s[None, :, None, None])
                                    .reshape(-1, 2, model.n_states))
                sample_jac = np.concatenate(rows)[keep]
                jacs.append(np.einsum("na,nas->ns", grad, sample_jac))
                if nearest is not None:
                    jacs.append(np.einsum("na,nas->ns", kept_normal[nearest], sample_jac[nearest]))
            return np.concatenate(jacs) if jacs else np.zeros((0, model.n_states))

        return np.concatenate(res) if res else np.zeros(0), jacobian

    def align(self, q: np.ndarray, blobs: list[Blob], states: np.ndarray | None = None,
              steps: int | None = None) -> np.ndarray:
        """q moved so that the model's predicted occluding contour lies on the blobs'
        outlines (`_contour`): robust damped Gauss-Newton (Cauchy weights at
        `contour_scale`), each step kept only where it lowers the robust cost. The distance
        transform pulls a contour from wherever it lies, so this attracts the model from much
        further than the edge fit's search window, but only to the outline: the edge fit
        finishes the job (`search`). `states`: only these move, the rest of q held (one
        finger's, `search_support`); `steps`: at most this many (default `contour_steps`)."""
        c2 = self.config.contour_scale ** 2
        damping = 1e-2
        # A finger's columns may all vanish (its contour hidden): a floor keeps its step defined.
        floor = 0.0 if states is None else 1e-12
        r, jac = self._contour(q, blobs)
        current = self._robust_cost(r)
        for _ in range(self.config.contour_steps if steps is None else steps):
            if len(r) < (self.model.n_states if states is None else len(states)):
                break
            w = 1.0 / (1.0 + r * r / c2)
            columns = jac if states is None else jac[:, states]
            normal = (columns * w[:, None]).T @ columns
            diag = np.diag(normal).copy()
            step = np.linalg.solve(normal + damping * np.diag(diag + 1e-6 * diag.mean() + floor),
                                   (columns * w[:, None]).T @ r)
            if states is None:
                trial = self.model.clip(q - step)
            else:
                trial = q.copy()
                trial[states] -= step
                trial = self.model.clip(trial)
            r_new, jacobian = self._contour_lazily(trial, blobs)
            new = self._robust_cost(r_new)
            if new < current and len(r_new) >= 0.8 * len(r):
                q, current = trial, new
                r, jac = r_new, jacobian()
                damping = max(damping / 3, 1e-4)
            else:
                damping *= 10
                if damping > 1e3:
                    break
        return q

    def _robust_cost(self, r: np.ndarray) -> float:
        """The contour fit's robust cost of residuals r (`align`): the mean Cauchy loss at `contour_scale`."""
        return float(np.log1p(r * r / self.config.contour_scale ** 2).sum()) / max(len(r), 1)

    # ------------------------------------------------------------------ search
    @property
    def saw_no_hand(self) -> bool:
        """Whether the last search's segmentation found no hand in its images."""
        return self._gone

    def search(self, frames: Sequence[np.ndarray], refine: Refine, verify: Callable[[np.ndarray], Verification],
               start: np.ndarray | None = None, start_enough: float | None = None,
               refine_states: RefineStates | None = None) -> tuple[np.ndarray, Verification] | None:
        """The first refined state whose verified confidence reaches `accept_above`, else the
        most confident one tried (with `AcquireConfig.rank_by_overlap`: the one, refined or as
        it stands, whose silhouette best overlaps the blobs), with its verification; None when
        the images hold no hand.
        Tried in order of promise: `start` (the per-frame estimate, if given) when it overlaps
        the blob (`AcquireConfig.start_overlap`), the blob's hypotheses one by one
        (`hypotheses`), then a start that did not overlap. `refine(q, enough)` runs the
        tracker's fit from q (to convergence: the accepted state is the new estimate, whose
        weakly seen states, such as the index tip's height, the last passes still move; given
        a confidence `enough`, until it has settled and verifies at least that) and returns
        it with its verification where its last pass made one (else `verify(q)` is asked: a
        state is verified once). Stopping at the first accepted state keeps a lost frame's
        cost low where the continued fit or the first hypothesis finds the hand.
        `start_enough`: the local recovery first: `start` is refined until it verifies at
        least this, before any segmentation, and then ends the search even below
        `accept_above` (the tracker passes its lost rule's threshold: a per-frame fit that a
        few more passes make verified is not lost, and the blob's hypotheses, built from the
        model's start state, rarely beat a fit that overlaps the blob).
        `refine_states(q, states)`: the fit of some states alone, the rest held (the tracker's
        `_refine` given `states`); needed by `AcquireConfig.tip_search`."""
        if self.config.tip_search and refine_states is None:
            raise ValueError("AcquireConfig.tip_search refines a finger alone: Acquirer.search needs refine_states")
        best: tuple[np.ndarray, Verification] | None = None
        if start is not None and start_enough is not None:
            best = self._refined(start, start_enough, refine, verify)
            if best[1].confidence >= start_enough:
                return best
        blobs = self.segment(frames)
        # The last search's images held no hand: one now back is anywhere (`far_every_ranking`).
        back, self._gone = self._gone, blobs is None
        if blobs is None:
            return None
        first, last = [], []
        if start is not None and best is None:  # near the blob: tried first; far from it (the hand jumped): last
            (first if self._iou(start, blobs) >= self.config.start_overlap else last).append(start)
        cfg = self.config
        continued = start is not None and self._last is not None and np.array_equal(start, self._last)
        # A lost estimate far from the blob tells nothing of the hand's orientation: every ranking's candidates.
        every_ranking = cfg.far_every_ranking and back and bool(last) and not continued

        def rank(found: tuple[np.ndarray, Verification]) -> tuple[bool, float]:
            accepted = found[1].confidence >= cfg.accept_above
            return accepted, self._iou(found[0], blobs) if cfg.rank_by_overlap else found[1].confidence

        # A start near the blob (the best so far, or the lost per-frame estimate) mostly has its
        # palm in place and wrong fingers: they are chosen by the edges (`finger_choices`).
        tagged = itertools.chain(((q, True) for q in first),
                                 ((q, False) for _, q in self.hypotheses(blobs, every_ranking)),
                                 ((q, False) for q in last))
        if not continued or len(self._explored) >= cfg.explore_rounds:
            self._explored = []
        pool = list(self._pool) if continued else []
        verified = self._pooling(pool, verify)
        for q, near in tagged:
            if near and cfg.finger_choices and self._choices:
                tried = [self.choose_fingers(q, blobs, refine, verified)]
            else:
                tried = [self._refined(q, None, refine, verified)]
            if cfg.rank_by_overlap:  # the edge fit from wrong fingers can pull a well placed palm off
                tried.append((q, verified(q)))
            for found in tried:  # each already in the pool (`verified`)
                if best is None or rank(found) > rank(best):
                    best = found
            if best[1].confidence >= cfg.accept_above:
                break
        # The graft and the nudge only while the hand was never found (no start, or the last
        # search's result): a lost per-frame estimate's search keeps its own rule.
        if (start is None or continued) and best is not None:
            unaccepted = best[1].confidence < cfg.accept_above
            if cfg.graft_fingers and unaccepted:
                grafted = self.graft(best, pool, refine, verified)
                if grafted is not None and (rank(grafted) > rank(best) or grafted[1].support > best[1].support):
                    best = grafted
            if cfg.limit_fingers and best[1].confidence < 1.0:
                best = self.limits(best, refine, verified)
            if cfg.nudge_fingers and best[1].confidence < cfg.accept_above:  # (the limits may have accepted it)
                best = self.nudge(best, refine, verified)
            if cfg.tip_search and refine_states is not None and best[1].confidence < cfg.accept_above:
                best = self.search_tips(best, blobs, refine, refine_states, verified)
            if cfg.support_search and best[1].confidence < cfg.accept_above:
                best = self.search_support(best, blobs, verify)
        elif best is not None and best[1].confidence < cfg.accept_above:
            # A lost per-frame estimate's search: the limits and the fingertips seen too, where
            # it found nothing accepted.
            if cfg.limit_fingers:
                best = self.limits(best, refine, verified)
            if cfg.tip_search and refine_states is not None and best[1].confidence < cfg.accept_above:
                best = self.search_tips(best, blobs, refine, refine_states, verified)
        # Remembered only for a run that has not found the hand: an accepted result, or a lost
        # per-frame estimate's search, starts no continued run (the next search compares with it).
        never_found = (start is None or continued) and best is not None and best[1].confidence < cfg.accept_above
        self._pool = pool[-POOL_KEPT:] if never_found else []
        self._last = best[0].copy() if never_found and best is not None else None
        return best

    def forget(self) -> None:
        """Drop what a run of searches carries between frames (the verified pool, the last
        result, the orientations explored): the tracker was reset or found the hand."""
        self._pool, self._last, self._explored, self._gone = [], None, [], False

    def nudge(self, found: tuple[np.ndarray, Verification], refine: Refine,
              verify: Callable[[np.ndarray], Verification]) -> tuple[np.ndarray, Verification]:
        """`found` with each finger of `nudge_fingers` whose support is below `choice_enough`
        nudged: each of its states moved by +-`nudge_step` in turn, refined and verified, the
        state that supports that finger best kept (its whole outline breaking ties). The edge
        fit from a finger a little off settles a few millimetres off at its tip, where the
        fit from the truth holds it: a nearby start finds the basin. The refinement is the
        whole edge fit, so the palm and the other fingers move too; the trial is kept by the
        nudged finger's support alone (not its confidence or overlap)."""
        cfg, model = self.config, self.model
        best = found
        for name, states in self._finger_states:
            if name not in cfg.nudge_fingers or best[1].finger_support[name] >= cfg.choice_enough:
                continue
            base = best[0]
            for state in states:
                for sign in (1.0, -1.0):
                    trial = base.copy()
                    trial[state] += sign * cfg.nudge_step
                    tried = self._refined(model.clip(trial), None, refine, verify)
                    if _finger_score(tried, name) > _finger_score(best, name):
                        best = tried
        return best

    # ------------------------------------------------------------------ fingertips seen
    def seen_fingertips(self, q: np.ndarray, blobs: list[Blob]) -> tuple[np.ndarray, list[np.ndarray]]:
        """Where the views' outlines show fingertips, given q's palm (`AcquireConfig.tip_search`):
        world points (n, 3), and each view's own fingertips (pixels (m, 2), full resolution).
        In each view a fingertip is where the outline turns as a fingertip's round cap does
        (`TIP_DEPTH`), moved inwards by a fingertip's radius (the outline lies on the
        fingertip's surface, the model's tip at its centre), each closed outline on its own;
        every combination of one per view is triangulated by least squares (the cameras' own
        projections: no axis assumed), kept where every view agrees within a fingertip's radius
        (its own pixels). A finger curled into the blob, or
        seen end on, shows no tip; a palm corner shows one (no finger reaches it)."""
        model = self.model
        palm = model.world_from_palm(q)
        centre = palm[:3, :3] @ model.palm_center + palm[:3, 3]
        radius = float(min(c.joints[-1].radius for c in model.chains))
        views, radii = [], []
        for camera, blob in zip(self.cameras, blobs, strict=True):
            c = camera.project(centre[None])[0]
            r = float(np.linalg.norm(camera.project((centre + radius * camera.world_from_cam[:3, 0])[None])[0] - c))
            radii.append(r)  # a fingertip's radius in this view's pixels, at the palm
            # A fingertip's round cap: the outline a quarter turn of the cap either side of
            # its apex has its chord's midpoint a radius inside the blob (0 along a straight edge).
            w = max(1, round(0.5 * np.pi * r / (2 * OUTLINE_STEP)))
            found = []
            # Each closed outline on its own (a hand the image border cuts is several parts).
            contours, _ = cv2.findContours(blob.mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            for contour in contours:
                outline = contour.reshape(-1, 2)[::OUTLINE_STEP] * 2.0 + 0.5
                if len(outline) < 2 * w + 1:
                    continue  # a speck, no fingertip
                mid = 0.5 * (np.roll(outline, w, axis=0) + np.roll(outline, -w, axis=0))
                depth = np.linalg.norm(mid - outline, axis=1)
                cell = np.clip(((mid - 0.5) / 2).round().astype(int), 0, np.array(blob.mask.shape[::-1]) - 1)
                depth[blob.mask[cell[:, 1], cell[:, 0]] == 0] = 0.0  # concave: no tip
                neighbours = np.stack([np.roll(depth, s) for s in range(-w, w + 1)])
                peaks = np.flatnonzero((depth >= neighbours.max(axis=0)) & (depth >= TIP_DEPTH * r))
                inward = (mid[peaks] - outline[peaks]) / depth[peaks, None]
                found.append(outline[peaks] + r * inward)
            views.append(np.concatenate(found) if found else np.zeros((0, 2)))
        tips = []
        for combination in itertools.product(*views):
            point, errors = self._triangulate(np.array(combination), centre)
            if all(e <= r for e, r in zip(errors, radii, strict=True)):
                tips.append(point)
        return np.array(tips).reshape(-1, 3), views

    def _triangulate(self, pixels: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The world point whose projections best fit `pixels` (one per camera, full
        resolution), by Gauss-Newton from `start`, and each camera's worst pixel residual."""
        point = start.astype(float)
        for _ in range(3):  # exact in one step for orthographic cameras
            residual = np.concatenate([c.project(point[None])[0] - p for c, p in zip(self.cameras, pixels,
                                                                                     strict=True)])
            jacobian = np.concatenate([c.pixel_jacobian(c.to_camera(point[None]), np.eye(3)[None])[0]
                                       for c in self.cameras])
            point = point - np.linalg.lstsq(jacobian, residual, rcond=None)[0]
        residual = np.array([c.project(point[None])[0] - p for c, p in zip(self.cameras, pixels, strict=True)])
        return point, np.abs(residual).max(axis=1)

    def reach_tip(self, q: np.ndarray, name: str, target: np.ndarray, distal: float) -> tuple[np.ndarray, float]:
        """Finger `name`'s states that put its tip at `target` (world) with the rest of q held,
        by damped Gauss-Newton steps from q with the finger's last state set to `distal` of
        its range (a planar finger's three flexions reach a point in its plane along a curve:
        the damped steps stay near their start, which picks one), clipped to the joint limits;
        and the tip's miss (m)."""
        model = self.model
        states = np.array(model.chain_states(name), int)
        c = model.chain_names.index(name)
        trial = q.copy()
        last = states[-1]
        trial[last] = model.lower[last] + distal * (model.upper[last] - model.lower[last])
        for _ in range(TIP_STEPS):
            tip, columns = model.chain_tip(trial, c)  # the finger alone: its tip and Jacobian
            trial = trial.copy()
            trial[states] -= np.linalg.solve(columns.T @ columns + TIP_DAMPING * np.eye(len(states)),
                                             columns.T @ (tip - target))
            trial = model.clip(trial)
        return trial, float(np.linalg.norm(model.chain_tip(trial, c)[0] - target))

    def search_tips(self, found: tuple[np.ndarray, Verification], blobs: list[Blob], refine: Refine,
                    refine_states: RefineStates, verify: Callable[[np.ndarray], Verification]
                    ) -> tuple[np.ndarray, Verification]:
        """`found` with each finger whose support is below `choice_enough` set by inverse
        kinematics to each fingertip the views show (`seen_fingertips`, from found's palm)
        that it reaches within `TIP_REACH` (`reach_tip`, from each of `TIP_DISTAL`), each
        refined by the edge fit of that finger's states alone (`refine_states`: given the palm
        the fingers are nearly independent, and the whole fit from a wrong finger moves the palm
        and the others) and verified; the trial its own outline supports best is kept (the
        whole outline's support breaking ties). Then the whole state is refined once more,
        kept where it is more confident. Nothing is tried where no two views agree on a
        fingertip (the palm is likely off). These candidates do not come from the silhouettes'
        overlap, which ranks a finger's true state low where the fingers overlap in a view."""
        cfg = self.config
        tips, _ = self.seen_fingertips(found[0], blobs)
        best = found
        for name, moved in self._finger_states:
            if best[1].finger_support[name] >= cfg.choice_enough or len(tips) == 0:
                continue
            base = best[0]
            trials = []
            for target, distal in itertools.product(tips, TIP_DISTAL):
                trial, miss = self.reach_tip(base, name, target, distal)
                if miss <= TIP_REACH:
                    trials.append(trial)
            for trial in trials:
                refined = refine_states(trial, moved)
                tried = (refined, verify(refined))
                if _finger_score(tried, name) > _finger_score(best, name):
                    best = tried
        if best is not found:
            whole = self._refined(best[0], None, refine, verify)
            if (whole[1].confidence, whole[1].support) > (best[1].confidence, best[1].support):
                best = whole
        return best

    def search_support(self, found: tuple[np.ndarray, Verification], blobs: list[Blob],
                       verify: Callable[[np.ndarray], Verification]) -> tuple[np.ndarray, Verification]:
        """`found` with each finger whose support is below `choice_enough` searched with the
        palm and the other fingers held (`AcquireConfig.support_search`), coarse to fine: the
        finger set to each state of a grid over its joints (`_support_grid`), ranked by the
        contour's robust cost against the blobs' outlines (`_contour`), the `SUPPORT_STARTS`
        best and its own state each pulled onto the outlines by that finger's contour fit
        (`align` of its states alone, whose distance transform reaches further than the
        verification's 1.5 px), then each climbed one state at a time by +-each of
        `SUPPORT_STEPS` while that finger's verified support rises (its peak is ~0.03 rad
        wide). Of the climbs that support the finger at least `choice_enough`, the one whose
        contour lies best on the outlines is kept: the support alone also rises on wrong
        states whose outline lies on other fingers' edges (a curled finger's outline drawn
        inside the hand), while the blob's outline left with no finger near it says where the
        finger is."""
        model, cfg = self.model, self.config
        best = found
        for name, states in self._finger_states:
            if best[1].finger_support[name] >= cfg.choice_enough or not best[1].finger_judged[name]:
                continue
            base = best[0]
            graded = []
            for values in self._support_grid(states):
                trial = base.copy()
                trial[states] = values
                graded.append((self._contour_cost(trial, blobs), trial))
            graded.sort(key=lambda g: g[0])
            climbs = []
            for start in [base] + [t for _, t in graded[:SUPPORT_STARTS]]:
                here = self.align(start, blobs, states, SUPPORT_ALIGN_STEPS)
                here_found = (here, verify(here))
                for step in SUPPORT_STEPS:
                    for _ in range(SUPPORT_CLIMBS):
                        moved = False
                        for state in states:
                            for sign in (1.0, -1.0):
                                other = here_found[0].copy()
                                other[state] += sign * step
                                other = model.clip(other)
                                if other[state] == here_found[0][state]:
                                    continue
                                tried = (other, verify(other))
                                if _finger_score(tried, name) > _finger_score(here_found, name):
                                    here_found, moved = tried, True
                        if not moved:
                            break
                if here_found[1].finger_support[name] >= cfg.choice_enough:
                    climbs.append((self._contour_cost(here_found[0], blobs), here_found))
            if climbs:
                best = min(climbs, key=lambda c: c[0])[1]
        return best

    def _contour_cost(self, q: np.ndarray, blobs: list[Blob]) -> float:
        """The contour fit's robust cost of q (`align`): the mean Cauchy loss at `contour_scale`."""
        return self._robust_cost(self._contour(q, blobs, with_jacobian=False)[0])

    def _support_grid(self, states: np.ndarray) -> list[np.ndarray]:
        """A grid over one finger's `states`: `SUPPORT_GRID` values of each, over 0.05-0.95
        of its range (3 of an abduction)."""
        model = self.model
        axes = [np.linspace(model.lower[s] + 0.05 * (model.upper[s] - model.lower[s]),
                            model.upper[s] - 0.05 * (model.upper[s] - model.lower[s]),
                            3 if "abd" in model.state_names[s] or len(states) > 4 else SUPPORT_GRID)
                for s in states]
        return [np.array(values) for values in itertools.product(*axes)]

    def limits(self, found: tuple[np.ndarray, Verification], refine: Refine,
               verify: Callable[[np.ndarray], Verification]) -> tuple[np.ndarray, Verification]:
        """`found` with the flexions of each finger of `limit_fingers` set in turn to their
        limits, each trial refined and verified; the most confident state kept (the whole
        outline's support breaking ties). The silhouette barely tells a short link's flexion,
        so the search's value of it may be anywhere in its range; the edge fit's basin is
        narrower than that range, and the limits are where such a joint's grid value is
        furthest off (the grids span 0.05-0.95 or 0.1-0.9 of each range)."""
        model = self.model

        def score(state: tuple[np.ndarray, Verification]) -> tuple[float, float]:
            return state[1].confidence, state[1].support

        best = found
        for name, states in self._finger_states:
            if name not in self.config.limit_fingers:
                continue
            base = best[0]
            for state in states:
                if state not in self._flexions:
                    continue
                for bound in (model.lower[state], model.upper[state]):
                    if base[state] == bound:
                        continue
                    trial = base.copy()
                    trial[state] = bound
                    tried = self._refined(trial, None, refine, verify)
                    if score(tried) > score(best):
                        best = tried
        return best

    @staticmethod
    def _pooling(pool: list[tuple[np.ndarray, Verification]], verify: Callable[[np.ndarray], Verification]
                 ) -> Callable[[np.ndarray], Verification]:
        """`verify`, each state it verifies also put in `pool` (the choices' trials among them)."""
        def verified(q: np.ndarray) -> Verification:
            evidence = verify(q)
            pool.append((q, evidence))
            return evidence
        return verified

    def graft(self, anchor: tuple[np.ndarray, Verification], pool: list[tuple[np.ndarray, Verification]],
              refine: Refine, verify: Callable[[np.ndarray], Verification]
              ) -> tuple[np.ndarray, Verification] | None:
        """The anchor's palm with each finger taken from the verified state of `pool` whose
        palm is the anchor's (within `graft_reach` and `graft_turn`) and that supports that
        finger best, refined and verified; None where no finger changes. Given the palm, the
        fingers are nearly independent, and the states the search verifies often each hold
        a different finger right: one wrong finger sets a state's confidence near 0."""
        cfg, model = self.config, self.model
        q = anchor[0]
        rotation = matrix_from_quaternion(q[:4])
        near = [(p, e) for p, e in pool if np.linalg.norm(p[4:7] - q[4:7]) <= cfg.graft_reach
                and _angle(rotation, matrix_from_quaternion(p[:4])) <= cfg.graft_turn]
        out = q.copy()
        for name, states in self._finger_states:
            judged = [(e.finger_support[name], p) for p, e in near if e.finger_judged[name]]
            if judged:
                out[states] = max(judged, key=lambda t: t[0])[1][states]
        if np.array_equal(out, q):
            return None
        return self._refined(model.clip(out), None, refine, verify)

    @staticmethod
    def _refined(q: np.ndarray, enough: float | None, refine: Refine,
                 verify: Callable[[np.ndarray], Verification]) -> tuple[np.ndarray, Verification]:
        """q refined (`search`'s `refine`) and its verification, asked for only where the
        refinement did not end on one."""
        refined, evidence = refine(q, enough)
        return refined, evidence if evidence is not None else verify(refined)


def _finger_score(state: tuple[np.ndarray, Verification], name: str) -> tuple[float, float]:
    """A trial of finger `name` judged by that finger's own support, the whole outline's
    breaking ties (the nudge's and the fingertips' search's)."""
    return state[1].finger_support[name], state[1].support


def rotation_grid(directions: int, rolls: int) -> np.ndarray:
    """Rotation matrices (directions * rolls, 3, 3) spread over all 3-D rotations,
    deterministically: the palm's normal (its y axis) turned to each of `directions`
    directions on a Fibonacci sphere (nearly even spacing), then rolled about it by each of
    `rolls` even turns."""
    i = np.arange(directions) + 0.5
    height = 1 - 2 * i / directions
    azimuth = np.pi * (3 - np.sqrt(5)) * i
    ring = np.sqrt(1 - height**2)
    normals = np.stack([ring * np.cos(azimuth), height, ring * np.sin(azimuth)], axis=1)
    out = []
    for normal in normals:
        axis = np.cross([0.0, 1.0, 0.0], normal)
        sin, cos = np.linalg.norm(axis), normal[1]
        # The shortest turn from y onto the normal (about x when they are opposite).
        turn = axis / sin * np.arctan2(sin, cos) if sin > 1e-9 else np.array([np.pi if cos < 0 else 0.0, 0, 0])
        tilt = cv2.Rodrigues(turn)[0]
        out += [tilt @ rot_y(2 * np.pi * k / rolls) for k in range(rolls)]
    return np.array(out)


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """The angle (rad) of the rotation between rotation matrices a and b."""
    return float(np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1.0, 1.0)))


def _unit(vectors: np.ndarray) -> np.ndarray:
    return vectors / np.maximum(np.linalg.norm(vectors, axis=1, keepdims=True), 1e-9)


def _bilinear(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """`image` (h, w) sampled bilinearly at points uv (n, 2), clamped to its border.
    Not `features.sample`: `cv2.remap` rounds sub-pixel positions to 1/32 px, which puts
    steps into the contour fit's residuals as a state moves; its Gauss-Newton steps want
    them smooth."""
    h, w = image.shape
    u = np.clip(uv[:, 0], 0, w - 1.001)
    v = np.clip(uv[:, 1], 0, h - 1.001)
    u0, v0 = u.astype(int), v.astype(int)
    fu, fv = u - u0, v - v0
    top = image[v0, u0] * (1 - fu) + image[v0, u0 + 1] * fu
    bottom = image[v0 + 1, u0] * (1 - fu) + image[v0 + 1, u0 + 1] * fu
    return top * (1 - fv) + bottom * fv


def _overlap(silhouettes: Sequence[np.ndarray], blobs: list[Blob]) -> float:
    """Intersection over union of silhouettes and blobs, pooled over the cameras."""
    inter = union = 0
    for sil, blob in zip(silhouettes, blobs, strict=True):
        both = int(np.count_nonzero(sil & blob.mask))
        inter += both
        union += int(np.count_nonzero(sil)) + blob.area - both
    return inter / union if union else 0.0
