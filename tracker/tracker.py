"""The per-frame DigitEyes tracker: predict features, measure them, stabilised Gauss-Newton.

Each frame (paper, section 4): the previous estimate predicts every link's image axis and
every fingertip; the detectors measure link lines and tip points around those predictions;
then a few Gauss-Newton steps ``q <- q - (JᵀJ + S)⁻¹ JᵀR`` (eq. 1) fit the model to them,
with the tip residuals ``v = H[P(q)] - t`` (eq. 2) and link residuals
``l = mᵀ H[P(q)] - rho`` (eq. 3) of all cameras stacked into one update; where
`TrackerConfig.palm_edge_weight` asks for them, the palm box's silhouette edges are measured
as lines too and give eq. 3's residuals against points on the box's edges. Jacobians come
from the kinematic Jacobians projected by eq. 7–10 (`Camera.pixel_jacobian`).

The tracker sees only images, cameras, the model's geometry and the starting state.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace

import numpy as np

from tracker import checks
from tracker.acquire import AcquireConfig, Acquirer
from tracker.camera import Camera
from tracker.features import FeatureConfig, detect_features, detect_palm_edges
from tracker.hand_model import BOX_EDGES, HandModel, HandPose
from tracker.occlusion import OcclusionConfig, OcclusionMap, joined_links, predict_occlusion, predict_occlusions
from tracker.verify import Verification, Verifier, VerifyConfig

PALM_CREASE_GAP = 3.0
"""A palm silhouette edge is not measured where another edge of the box sharing no corner with it
projects this close (pixels): the two intensity steps merge (full-stereo's smooth motion: palm
RMS 0.33 -> 0.24 mm with the outermost edge taken; 0.27 at 7 px)."""

REFINE_CONVERGED = 0.1
"""A refinement of the global search (`Tracker._refine`) stops early once a step moves no
feature by more than this (pixels): measuring again around it would find the same features."""

REFINE_SETTLED = 0.5
"""A refinement asked to stop once verified (`Tracker._refine`'s `enough`: the global
search's local recovery) verifies its estimate only after a step that moved no feature by
more than this (pixels): a verified estimate still moving more would be left a pixel off
(and the verification costs a third of a pass)."""

SETTLE_CONVERGED = 0.01
"""A re-acquired frame's settling passes (`TrackerConfig.settle_passes`) stop once a step moves
no feature by more than this (pixels; the step as taken within the limits where
`TrackerConfig.stop_on_step_taken`)."""


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of the estimator (residuals in pixels, states in metres and radians)."""

    iterations: int = 1
    """Gauss-Newton steps per detection pass."""
    detection_passes: int = 1
    """Times features are measured per frame; each pass re-predicts them from the latest
    estimate and runs `iterations` steps. The paper measures once and takes one step per
    frame; with `velocity_prediction` that is as accurate here as measuring twice (RESULTS.md)."""
    stabiliser_angle: float = 60.0
    """Diagonal of S for joint angles and palm rotation about y (pixels² per rad²)."""
    stabiliser_translation: float = 2000.0
    """Diagonal of S for palm translation (pixels² per m²)."""
    stabiliser_quaternion: float = 200.0
    """Diagonal of S for the palm quaternion components (pixels²)."""
    velocity_prediction: float = 0.7
    """Features are predicted at q + k (q - q_previous) with this k: 0 is the paper's
    prediction (the previous estimate); 1 is constant velocity, which follows faster
    motion at the price of overshoot when the hand stops."""
    extrapolate_from_lost: bool = True
    """The prediction extrapolates from a lost frame's estimate too (`velocity_prediction`).
    False: never from a lost frame's estimate, since the fit that finds the hand again from a
    frozen estimate is no motion of the hand: on the mouse that extrapolation carried a found
    index 6-8 mm off, verified
    (RESULTS.md, "A lost estimate is no velocity"). The full-hand rigs keep it: their hand moving
    on through bad frames is followed sooner with it (full-mono seed 0: 6 frames, 9 without)."""
    refine_motion: float = 3.0
    """A second detection pass (measure again around the updated estimate, step again) runs
    when the first pass's step moved a feature by more than this (pixels): only fast motion
    pays for it."""
    max_refinements: int = 2
    """Extra detection passes (each with `iterations` steps) a frame may take after large
    steps (`refine_motion`, `refine_settled`); a redone first pass (`wide_search_found`) takes
    no step of its own."""
    refine_settled: float = 3.0
    """A frame already refined (its first step moved a feature more than `refine_motion`) is
    measured again while its last step moved a feature by more than this (pixels), up to
    `max_refinements` passes."""
    hold_check_motion: float = 8.0
    """When a feature's prediction moved more than this (pixels) since the last frame's, the
    held estimate (no extrapolation) is measured too and the one that finds more features
    kept: an extrapolation overshoots by (1 + k) v at an abrupt reversal."""
    wide_search_found: float = 0.6
    """A first pass that finds fewer than this fraction of the features predicted visible
    is redone with the widest search (`FeatureConfig.max_search_margin`)."""
    robust_residual: float = 3.0
    """The step after a widest search is solved again without the residuals it leaves above
    this (pixels): a wide search matches some features to other fingers' edges."""
    observed_variance: float = 0.5
    """A state counts as observed in a frame when its posterior variance is below this
    fraction of the stabiliser's alone; only observed states are extrapolated by
    `velocity_prediction` (a hidden finger's state is held)."""
    link_points: tuple[float, ...] = (0.18, 0.82)
    """Fractions along each link's model axis where link residuals are evaluated."""
    tip_weight: float = 1.0
    """Weight of tip residuals relative to link residuals."""
    width_weight: float = 0.0
    """Weight of the link-width residuals of perspective cameras (0: none, the paper's
    tracker). A link's image width is 2 r alpha / Z, so its change along the link measures
    the link's slope in depth, which a single view sees of flexion mostly as foreshortening.
    Only the width's change between the link points (`link_points`) is a residual: the
    measured widths carry a bias of their own (the dark limb of a shaded link puts its edges
    0.1-0.3 px inside the silhouette) that is nearly the same along one link and cancels.
    Off in the paper's tracker (`without_extensions`) and for orthographic cameras (whose
    widths do not change with depth); the full-mono rig uses 1, chosen by tracking accuracy
    (RESULTS.md, "Tracker accuracy"; at 2 the steps overshoot)."""
    width_gate: float = 2.0
    """Measured width changes farther than this (pixels; ~3 times their noise) from the
    prediction's are dropped: a width measured on a wrong edge."""
    palm_edge_weight: float = 0.0
    """Weight of the palm box's silhouette edges as line features, relative to the links'
    (0: none, the paper's tracker, which places the palm only through the fingers' bases).
    With no forearm the box's silhouette edges are occluding edges against the table: each
    edge predicted on the silhouette with background beside it (`Verifier.palm_outlines`, no
    finger over or behind it) is measured as a line (`features.detect_palm_edges`) and
    gives eq. 3's residual at `link_points` along the box edge. The full-hand rigs use it
    (RESULTS.md, "The palm's outline in the fit")."""
    palm_edge_samples: int = 8
    """Profiles across each palm silhouette edge (at least `FeatureConfig.min_edge_pairs`: a
    line is fitted to the edges they find)."""
    palm_edge_reach: int = 6
    """Half length (pixels) of those profiles: how far off its prediction an edge is found."""
    features: FeatureConfig = field(default_factory=FeatureConfig)
    """Settings of the link and tip detectors."""
    verify: VerifyConfig = field(default_factory=VerifyConfig)
    """Settings of the verification that gives each frame its confidence and decides `lost`
    (`tracker.verify`)."""
    polish_below: float = 0.0
    """A frame verified (not lost) whose fingers are supported below this (the weakest judged
    decisive finger, `VerifyConfig.decisive_fingers`) gets `polish_passes` more detection
    passes from its estimate, kept when the image supports them better: a fit that lags fast
    motion catches up within the frame. The palm's support does not ask for it: the mouse's
    fit places the palm only through the fingers' bases, so a palm outline a pixel off with
    every finger in place is no lag, and more passes would find the same features. 0: never
    (the full-hand rigs); the mouse rig polishes below 0.95 (RESULTS.md, "Confidence and
    re-acquisition")."""
    polish_passes: int = 4
    """Detection passes (one Gauss-Newton step each) of that polish."""
    refind_fingers: tuple[str, ...] = ()
    """Fingers searched for again while the hand is tracked and verified, when the image shows
    one (`Verification.finger_judged`) but does not support it (below `VerifyConfig.lost_below`):
    each of its states is tried at `refind_values` points spread over its range, refined and
    verified, and the trial its image supports best is kept if the frame's confidence does not
    fall. Without it a finger the fit has lost stays lost, since its features are looked for
    near its wrong prediction (the mouse's buttons: RESULTS.md, "Per-finger confidence")."""
    refind_values: int = 5
    """Trials per state of such a finger, spread evenly over its range, its limits included (at
    least 2)."""
    search_unobserved: bool = False
    """A verified frame whose decisive fingers (`VerifyConfig.decisive_fingers`) are still
    supported below `polish_below` after the polish has each of their states that the frame's
    features did not observe (`observed_variance`) searched: tried at `refind_values` points
    over its range, each refined and verified, and the best supported kept (its confidence,
    then its whole outline's support, above the estimate's). The fit holds such a state where
    it was (eq. 1's stabiliser, nothing else pulls it) while the hand moves on, and no further
    pass can move it: the mouse's index over its little finger hides its distal link's far
    edge and crowds its tip search, so its distal flexion goes unobserved (RESULTS.md)."""
    keep_verified_last: bool = False
    """A per-frame fit verified lost gives way to the last estimate where this image still
    verifies that (at least `VerifyConfig.lost_below`; one more verification, on such frames
    only). A step can carry a state its features barely observe far off on a small bias: on
    full-stereo a thumb seen by one line in one view, that line tilted by the thumb's own
    distal link's outline, leaves the thumb 8-12 mm off after one step from the true state
    (RESULTS.md, "The full-hand rigs' bars"). Off where one view verifies a held estimate far
    off in depth (full-mono: 36 mm)."""
    keep_verified_prediction: bool = False
    """A per-frame fit verified lost gives way to the state its first pass started from (the
    last estimate extrapolated by `velocity_prediction`, or the held one, `hold_check_motion`)
    where this image verifies that (at least `VerifyConfig.lost_below`; one more verification,
    on such frames only; with `keep_verified_last` too, the more confident of the two). The
    step's features can carry a state they fix only weakly off what the image's outline shows:
    on the mouse, an index whose tip is not measured over its little finger has its distal
    flexion set by one short line tilted half a pixel, and the step from a prediction the
    image verifies at 1.0 (its tip 1.25 mm off) leaves the fingertip's outline 1.5-2 px off,
    verified 0.56 (RESULTS.md, "The mouse's 24 motions"). The prediction, not the last estimate:
    a hand in motion has moved on since that."""
    settle_passes: int = 0
    """A frame the global search found the hand on (`FrameReport.reacquired`) after a lost frame
    is fitted on for up to this many more detection passes (the per-frame fit's features, one
    step each) until a step moves no feature by more than `SETTLE_CONVERGED`, and the settled
    state is kept where the image supports it at least as well. The search's refinements stop
    once a step moves no feature by 0.1 px (`REFINE_CONVERGED`), but along a direction the image
    shows weakly (the mouse's index tip height, a trade of its middle and distal flexions) the
    stabilised step (eq. 1's S) moves the state a fraction of the way a pass and a feature by
    less than that, so the found state is left 2-3 mm off, and the per-frame fit, one step a
    frame, walks it in over 5-10 frames (RESULTS.md, "A found hand fitted on until settled"). Not a frame found
    right after a verified one (a fast step the search caught up): at 10 Hz random actions the
    search finds the hand on nearly every frame, and settling each took the env's steps/s on
    searched steps from ~21 to 14-18, under the bar of 20 (RESULTS.md, "Refinements that stop
    on the step taken"). 0: off."""
    stop_on_step_taken: bool = False
    """The detection passes outside the per-frame fit (the global search's refinements, the
    settle, the polish, the fingers' searches: `Tracker._refine`) judge their early stop on the
    step as clipped to the model's limits, not the step proposed. A fit pushed past a limit on
    every pass (random actions hold the mouse's hand against its workspace and joint limits)
    proposes a step that moves the features 0.2-1 px while the state moves nothing, so judged on
    the proposal the settle ran all 16 passes on 414 of 436 found frames of 10 Hz random-action
    episodes; judged on the step taken those episodes cost 25% less CPU, their estimates within
    2 mm as before (RESULTS.md, "Refinements that stop on the step taken"). Off on the full-hand
    rigs: full-stereo's searches cost the same either way."""
    refind_every: int = 5
    """Frames before a finger that was searched for is searched for again (a finger the next
    frames' fit pulls off again is not searched on every frame)."""
    acquire: AcquireConfig | None = field(default_factory=AcquireConfig)
    """Settings of the global search that finds the hand when lost or started without q0
    (`tracker.acquire`); None: no search (lost stays lost, q0 is required)."""
    occlusion: OcclusionConfig = field(default_factory=OcclusionConfig)
    """Self-occlusion predicted from the model (`tracker.occlusion`): samples hidden by a
    nearer link are masked, mostly hidden links measure nothing."""

    def __post_init__(self) -> None:
        for name in ("iterations", "detection_passes", "polish_passes", "palm_edge_samples"):
            checks.integer(name, getattr(self, name), minimum=1)
        checks.integer("settle_passes", self.settle_passes, minimum=0)
        checks.integer("max_refinements", self.max_refinements, minimum=0)
        for name in ("stabiliser_angle", "stabiliser_translation", "stabiliser_quaternion"):
            checks.number(name, getattr(self, name), positive=True)  # zero leaves an unseen state's step singular
        for name in ("velocity_prediction", "tip_weight"):
            checks.number(name, getattr(self, name), minimum=0)
        for name in ("refine_motion", "refine_settled", "hold_check_motion", "observed_variance", "robust_residual"):
            checks.number(name, getattr(self, name), minimum=0, infinite_ok=True)  # inf: never (without_extensions)
        for name, least in (("refind_values", 2), ("refind_every", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ValueError(f"{name} must be a whole number >= {least}, got {value!r}")
        if not (isinstance(self.refind_fingers, tuple) and all(isinstance(n, str) for n in self.refind_fingers)):
            raise ValueError(f"refind_fingers must be a tuple of finger names, got {self.refind_fingers!r}")
        for name in ("search_unobserved", "keep_verified_last", "keep_verified_prediction", "extrapolate_from_lost",
                     "stop_on_step_taken"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        for name in ("wide_search_found", "polish_below"):
            if not 0 <= checks.number(name, getattr(self, name)) <= 1:
                raise ValueError(f"{name} must be a fraction within 0-1, got {getattr(self, name)!r}")
        if not (isinstance(self.link_points, tuple) and self.link_points
                and all(0 <= checks.number("link_points", f) <= 1 for f in self.link_points)):
            raise ValueError(f"link_points must be a non-empty tuple of fractions within 0-1, got {self.link_points!r}")
        for name, kind in (("features", FeatureConfig), ("verify", VerifyConfig), ("occlusion", OcclusionConfig)):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"{name} must be a {kind.__name__}, got {type(getattr(self, name)).__name__}")
        if not (self.acquire is None or isinstance(self.acquire, AcquireConfig)):
            raise ValueError(f"acquire must be an AcquireConfig or None, got {type(self.acquire).__name__}")
        checks.number("palm_edge_weight", self.palm_edge_weight, minimum=0)
        checks.integer("palm_edge_reach", self.palm_edge_reach, minimum=2)
        if self.palm_edge_samples < self.features.min_edge_pairs:  # no line could ever be fitted
            raise ValueError(f"palm_edge_samples must be >= features.min_edge_pairs ({self.features.min_edge_pairs}), "
                             f"got {self.palm_edge_samples}")
        if not (self.width_weight >= 0 and self.width_gate > 0):
            raise ValueError(f"width_weight must be >= 0 and width_gate > 0 pixels, got {self.width_weight}, "
                             f"{self.width_gate}")

    def without_extensions(self) -> TrackerConfig:
        """These settings with the occlusion and fast-motion extensions off: no occlusion
        masks, no widened, repeated or polishing search, no finger searched again, no
        held-estimate check, no lost fit given way to the last estimate or the prediction, no
        link measured from one boundary, no edge pair given up by a joint, every state
        extrapolated, no width residuals, no palm edges, each tip centre one projected model
        radius back from its boundary (the tracker as the 1994 paper assumes: no occlusion, slow
        motion, the palm placed through the fingers). The benchmark's baseline."""
        return replace(self, occlusion=replace(self.occlusion, enabled=False), refine_motion=float("inf"),
                       hold_check_motion=float("inf"), polish_below=0.0, refind_fingers=(),
                       search_unobserved=False, keep_verified_last=False, keep_verified_prediction=False,
                       wide_search_found=0.0,
                       observed_variance=float("inf"), width_weight=0.0, palm_edge_weight=0.0,
                       features=replace(self.features, motion_margin=0.0, pairs_where_overlapping=False,
                                        tip_measured_radius=False, tip_sphere_extent=False, one_sided_links=False,
                                        one_sided_measured_width=False, joined_union=False))


@dataclass
class FrameReport:
    """Diagnostics of one `Tracker.update`."""

    residual_rms: float
    """RMS of all residuals after the update (pixels; linearised about the last step); 0.0
    when no feature was found (see `links_found`, `tips_found`) and in an `untracked` report."""
    links_found: list[int]
    """Link features found, per camera."""
    tips_found: list[int]
    """Tip features found, per camera."""
    features_expected: int
    """Features predicted visible, all cameras together."""
    iterations: int
    """Gauss-Newton steps taken."""
    lost: bool
    """The estimate is not verified by the image: `confidence` < `VerifyConfig.lost_below`;
    and always before the hand was ever found (``q0=None`` and no search result accepted)."""
    step_norm: float
    """Norm of the last Gauss-Newton step (state units)."""
    confidence: float = 0.0
    """How well the image supports the estimate, in [0, 1]: the smallest of the palm's and
    the decisive fingers' outline support (`tracker.verify`)."""
    finger_confidence: dict[str, float] = field(default_factory=dict)
    """Per finger (model chain names), in [0, 1]: a decisive finger's support (its outline's,
    or its distal part's where smaller), another's its whole outline's, and 0 for a finger the
    image does not show enough of (`Verification.finger_confidence`)."""
    unverified_fingers: list[str] = field(default_factory=list)
    """Fingers whose confidence is below `VerifyConfig.lost_below` (the same rule as `lost`):
    what they show (the 3D mouse's buttons) is not to be trusted this frame."""
    reacquired: bool = False
    """This frame's estimate came from a global search (the hand found again, or found for
    the first time after `Tracker(..., q0=None)`), verified by the image at least as well as
    `AcquireConfig.accept_above` asks. (A search result the image supports better than the
    per-frame fit, but less than that, also becomes the estimate; it is not a re-acquisition.)"""

    def as_dict(self) -> dict:
        """The fields by name (lists and dicts copied): what the env's ``info["tracker"]`` carries."""
        return {f.name: (type(v)(v) if isinstance(v := getattr(self, f.name), list | dict) else v)
                for f in fields(self)}

    @classmethod
    def untracked(cls) -> FrameReport:
        """The report of a frame no tracker fitted (the ideal sensor): no features expected or
        found, no iterations, not lost, residual 0.0, confidence 1. Not NaN: nothing was
        fitted, so there is no residual, and a NaN would make two equal reports compare
        unequal (gymnasium's env checker compares infos)."""
        return cls(residual_rms=0.0, links_found=[], tips_found=[], features_expected=0, iterations=0,
                   lost=False, step_norm=0.0, confidence=1.0)


REPORT_FIELDS = tuple(f.name for f in fields(FrameReport))
"""Names of the tracker report's fields, in order (`FrameReport`)."""


@dataclass
class Measurements:
    """Features measured in one camera, ready for residuals (`Tracker.measure`)."""

    link_index: np.ndarray  # (n,) links with a measured line
    normal: np.ndarray  # (n, 2)
    rho: np.ndarray  # (n,)
    tip_chain: np.ndarray  # (t,) chains with a measured tip
    tip_point: np.ndarray  # (t, 2)
    width_change: np.ndarray | None = None
    """(n,) measured change of each link's image width from its first to its last link point
    (pixels; NaN where too few widths were measured); None: no width residuals."""
    tip_projection: np.ndarray | None = None
    """(t, 2, 2) which directions of each tip residual are measured: the identity where the
    last link's line fixed the tip's side-to-side place, else the projection onto the
    finger's image axis (the tip search itself measures only the along-axis place). None:
    the identity for all."""
    palm_edge: np.ndarray | None = None
    """(e,) palm box edges (`BOX_EDGES` rows) with a measured silhouette line; None: none
    measured (`TrackerConfig.palm_edge_weight` 0)."""
    palm_normal: np.ndarray | None = None
    """(e, 2) unit normals of those lines."""
    palm_rho: np.ndarray | None = None
    """(e,) their offsets: a u + b v = rho."""


class Tracker:
    """DigitEyes: tracks a `HandModel` through images of calibrated cameras from a known start."""

    def __init__(self, model: HandModel, cameras: Sequence[Camera], q0: np.ndarray | None = None,
                 config: TrackerConfig | None = None) -> None:
        if not isinstance(model, HandModel):
            raise ValueError(f"model must be a tracker.HandModel, got {type(model).__name__}")
        if isinstance(cameras, Camera):
            cameras = [cameras]
        if not isinstance(cameras, list | tuple) or not all(isinstance(c, Camera) for c in cameras):
            raise ValueError(f"cameras must be a list of tracker.Camera, got {cameras!r:.80}")
        if len(cameras) == 0:
            raise ValueError("Tracker needs at least one camera")
        if config is not None and not isinstance(config, TrackerConfig):
            raise ValueError(f"config must be a TrackerConfig or None, got {type(config).__name__}")
        self.model = model
        self.cameras = list(cameras)
        self.config = config or TrackerConfig()
        if q0 is None and self.config.acquire is None:
            raise ValueError("Tracker(q0=None) finds the hand by a global search: it needs TrackerConfig.acquire")
        self.acquirer = None if self.config.acquire is None else Acquirer(
            model, self.cameras, self.config.acquire, polarity=self.config.verify.polarity)
        self.acquired = q0 is not None
        """The hand has been found (given q0, or verified after a global search)."""
        self._failed_searches = 0
        self._carried = False
        """Not yet found, and the estimate is the best search result so far (not the start state)."""
        unknown = set(self.config.refind_fingers) - set(model.chain_names)
        if unknown:
            raise ValueError(f"TrackerConfig.refind_fingers {sorted(unknown)} are not fingers of the model: "
                             f"{model.chain_names}")
        self._refind_states = {name: model.chain_states(name) for name in model.chain_names
                               if name in self.config.refind_fingers}
        self._refind_after: dict[str, int] = {}  # finger -> the frame before which it is not searched again
        self.q = model.start_state() if q0 is None else model.clip(q0)
        self._q_previous: np.ndarray | None = None
        self._previous_lost = False  # `_q_previous` is a lost frame's estimate
        self._observed = np.ones(model.n_states, dtype=bool)
        self._fit_start: np.ndarray | None = None  # the state the last per-frame fit started from (`_fit`)
        # Per camera by its place in `cameras`, not its name: two cameras may share one.
        self._last_prediction: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._polarity: dict[int, np.ndarray] = {}  # per camera, the last measured polarity of each link
        self._joined = joined_links(model)  # each finger's links joined end to start (`FeatureConfig.joined_union`)
        self._image_motion = 0.0  # largest image motion of a feature's prediction, last "motion" search
        self.report: FrameReport | None = None
        self.frame = 0
        self._stabiliser = self._make_stabiliser()
        self._stabiliser_diagonal = self._stabiliser.diagonal().copy()
        self.verifier = Verifier(model, self.cameras, self.config.verify)
        # The widest search samples its longer profiles as densely as a normal one.
        feat = self.config.features
        dense = int(np.ceil((feat.profile_points - 1) * (1 + feat.max_search_margin / feat.search_margin) / 2)) * 2 + 1
        self._wide_features = replace(feat, profile_points=dense)
        # The search's refinements start from hypotheses whose fingers may lie anywhere, on a
        # neighbour's edges or across two fingers: the pull of those edges is what brings a
        # finger in, and the link width tests, which hold a fit near the truth to each link's
        # own width, would drop it (`measure`'s `width_tests`).
        self._refine_features = replace(feat, link_width_band=None, link_width_spread=None)
        fractions = np.asarray(self.config.link_points)
        self._link_fractions = np.tile(fractions, model.n_links)
        self._link_of_point = np.repeat(np.arange(model.n_links), len(fractions))
        self._point_of_link = np.arange(len(fractions))[None, :]  # a link's (or box edge's) points, in order
        # Each link point from its link's axis ends (`HandModel.link_segments`, the frames' origins
        # as (chain, frame) index pairs), with the weights 1 - f and f.
        self._link_point_weights = ((1 - self._link_fractions)[:, None], self._link_fractions[:, None])
        chain_of_point, frame_of_point = model.link_chain[self._link_of_point], model.link_frame[self._link_of_point]
        self._link_point_start = (chain_of_point, frame_of_point - 1)
        self._link_point_end = (chain_of_point, frame_of_point)
        self._tip_radius = model.link_radius[model.tip_link]
        self._tip_radius_list = self._tip_radius.tolist()
        # Rows of each tip's last link's start and end among `_predict`'s points (link ends interleaved).
        self._tip_axis_rows = np.stack([2 * model.tip_link, 2 * model.tip_link + 1], axis=1).ravel()
        self._camera_constants: dict[int, tuple] = {}  # `_predict`'s, per camera (by identity)
        # Per chain, its links and the link that carries its tip (`_tip_radius_shortfall`).
        self._chain_links = [(np.flatnonzero(model.link_chain == c).tolist(), int(model.tip_link[c]))
                             for c in range(len(model.chains))]
        # Residual points: link-axis points, then the tips; the DH frame that carries each.
        self._point_chain = np.concatenate([model.link_chain[self._link_of_point], np.arange(len(model.chains))])
        self._point_frame = np.concatenate([model.link_frame[self._link_of_point], model.tip_frame])
        # The palm's silhouette edges (`palm_edge_weight`): found where the verification's
        # outline puts them (the box's silhouette in each camera, with polarity and which
        # samples have background outside), sampled more densely and farther out; their
        # residual points are `link_points` along each box edge, carried by the palm (frame 0).
        self._palm_outline = None
        if self.config.palm_edge_weight > 0:
            self._palm_outline = Verifier(model, self.cameras, replace(
                # Only its palm samples are read: one link sample a side and one on each tip
                # keep the rest cheap (the silhouette mask is the same).
                self.config.verify, palm_edge_samples=self.config.palm_edge_samples, side_samples=1,
                tip_angles=(0.0,)))
            reach = self.config.palm_edge_reach
            self._palm_offsets = np.arange(-reach, reach + 1, dtype=float)[None, :, None]
            box = model.palm_box
            # Per palm sample (k per edge), how close each box edge may project: `PALM_CREASE_GAP`
            # for those that share no corner with its own, any distance for the others.
            apart = np.array([[not set(e) & set(f) for f in BOX_EDGES.tolist()] for e in BOX_EDGES.tolist()])
            palm_clearance = np.repeat(np.where(apart, PALM_CREASE_GAP, -np.inf), self.config.palm_edge_samples, axis=0)
            # `_measure_palm`'s distance limits per camera, palm sample and segment (links, box edges).
            self._palm_limit = np.empty((len(self.cameras), len(palm_clearance), model.n_links + len(BOX_EDGES)))
            self._palm_limit[:, :, model.n_links:] = palm_clearance
            # `_measure_palm`'s buffers, per camera: the samples on the edge, a pixel outwards, shown;
            # the box's projected corners; the segments' (links, then box edges) starts and axes (x
            # row, y row).
            n_cams, n_samples, n_segments = len(self.cameras), len(palm_clearance), model.n_links + len(BOX_EDGES)
            self._palm_buffers = (np.empty((n_cams, n_samples, 2)), np.empty((n_cams, n_samples, 2)),
                                  np.empty((n_cams, n_samples), bool), np.empty((n_cams, 8, 2)),
                                  np.empty((n_cams, 2, n_segments)), np.empty((n_cams, 2, n_segments)))
            self._box_edge_start, self._box_edge_end = BOX_EDGES[:, 0].copy(), BOX_EDGES[:, 1].copy()
            self._palm_edge_points = np.concatenate([(1 - f) * box[BOX_EDGES[:, 0]] + f * box[BOX_EDGES[:, 1]]
                                                     for f in fractions], axis=1).reshape(-1, 3)
            self._point_chain = np.concatenate([self._point_chain, np.zeros(len(self._palm_edge_points), int)])
            self._point_frame = np.concatenate([self._point_frame, np.zeros(len(self._palm_edge_points), int)])

    def _make_stabiliser(self) -> np.ndarray:
        cfg, model = self.config, self.model
        s = np.full(model.n_states, cfg.stabiliser_angle)
        if model.palm == "free":
            s[0:4] = cfg.stabiliser_quaternion
            s[4:7] = cfg.stabiliser_translation
        else:
            s[0:2] = cfg.stabiliser_translation
        return np.diag(s)

    def _clip(self, q: np.ndarray) -> np.ndarray:
        """HandModel.clip for the tracker's own finite (n_states,) states, without re-checking."""
        out = np.minimum(np.maximum(q, self.model.lower), self.model.upper)
        if self.model.palm == "free":  # normalised, not clamped: clamping would turn the palm
            out[:4] = q[:4] / np.sqrt(q[:4] @ q[:4])
        return out

    @property
    def stabiliser(self) -> np.ndarray:
        """S of eq. 1 (n_states, n_states), the damping of each state's step (pixels² per
        state unit²), a copy: what a batch fit on the tracker's residuals (calibration) adds
        to each frame's normal equations to damp its states as the tracker does."""
        return self._stabiliser.copy()

    def clip(self, q: np.ndarray) -> np.ndarray:
        """A finite state (n_states,) within the model's limits, the palm quaternion
        normalised: how the tracker keeps its own steps valid (`HandModel.clip` without its
        input checks)."""
        return self._clip(q)

    def reset(self, q0: np.ndarray | None = None) -> None:
        """Start tracking again from the known state q0, or (q0=None) search for the hand in
        the coming frames (the estimate is the model's start state, then the search's best result, until
        it is found)."""
        if q0 is None and self.acquirer is None:
            raise ValueError("Tracker.reset(None) needs TrackerConfig.acquire for the global search")
        self.acquired = q0 is not None
        self._failed_searches = 0
        self._carried = False
        self._refind_after = {}
        if self.acquirer is not None:
            self.acquirer.forget()
        self.q = self.model.start_state() if q0 is None else self.model.clip(q0)
        self._q_previous = None
        self._previous_lost = False
        self._observed = np.ones(self.model.n_states, dtype=bool)
        self._last_prediction = {}
        self._polarity = {}
        self._image_motion = 0.0
        self.report = None
        self.frame = 0

    # ------------------------------------------------------------------ input checks
    def check_images(self, images: Sequence[np.ndarray]) -> list[np.ndarray]:
        """The images, validated (contiguous uint8, one per camera), or ValueError naming what
        was expected."""
        if isinstance(images, np.ndarray) and images.ndim == 2:
            images = [images]
        if not isinstance(images, list | tuple | np.ndarray):
            raise ValueError(f"expected a sequence of {len(self.cameras)} uint8 image(s), one per camera, "
                             f"got {type(images).__name__}")
        if len(images) != len(self.cameras):
            raise ValueError(f"expected {len(self.cameras)} image(s), one per camera, got {len(images)}")
        out = []
        for cam, image in zip(self.cameras, images, strict=True):
            image = np.asarray(image)
            if image.dtype != np.uint8:
                raise ValueError(f"camera {cam.name!r}: expected a uint8 grey image, got dtype {image.dtype}")
            if image.ndim != 2:
                raise ValueError(
                    f"camera {cam.name!r}: expected a single-channel (height, width) image, got shape {image.shape}"
                )
            if image.shape != (cam.height, cam.width):
                raise ValueError(
                    f"camera {cam.name!r}: expected image shape ({cam.height}, {cam.width}), got {image.shape}"
                )
            out.append(np.ascontiguousarray(image))
        return out

    # ------------------------------------------------------------------ the frame
    def update(self, images: Sequence[np.ndarray]) -> np.ndarray:
        """Track one frame: returns the new state estimate, float64 (n_states,).

        Malformed images raise ValueError. The per-frame fit (`_track`) runs from the last
        estimate and is verified (`report.confidence`; a fit verified lost may give way to
        the state it started from or the last estimate where the image verifies those,
        `TrackerConfig.keep_verified_prediction`, `keep_verified_last`); when the verification fails
        (`report.lost`), or before the hand was ever found (``q0=None``), the global search
        (`tracker.acquire`) looks for the hand in the image alone and its result replaces the
        estimate when the image supports it better (`report.reacquired` when it clears
        `AcquireConfig.accept_above`; then, after a lost frame, fitted on until settled,
        `TrackerConfig.settle_passes`);
        before the hand was ever found its best result is the
        estimate even below that (the frame stays lost) and the next frame's search starts
        from it. After three failed searches in a row the search runs on every third lost
        frame only; a search that finds no hand in the images is no failed search, so a hand
        coming back into view is searched on its first frame back. A frame verified below
        `TrackerConfig.polish_below` is first polished by more detection passes; on a verified frame a finger of
        `TrackerConfig.refind_fingers` the image shows but does not support is searched for
        again (`_refind_fingers`)."""
        frames = self.check_images(images)
        cfg = self.config
        # Tracked and verified until now: a frame that turns lost is most likely nearly right.
        was_verified = self.acquired and self.report is not None and not self.report.lost
        fitted = None
        if self.acquired:
            q, fitted = self._track(frames)
        else:
            q = self.q.copy()
            self.frame += 1
            # Never found: the estimate (the start state, or the search's best so far) is not
            # tracked, but its report says how well the image supports it; lost until found.
            kept = self.verifier.verify(frames, q)
            self.report = FrameReport(residual_rms=0.0, links_found=[0] * len(frames), tips_found=[0] * len(frames),
                                      features_expected=0, iterations=0, lost=True, step_norm=0.0,
                                      confidence=kept.confidence, finger_confidence=kept.finger_confidence())
        report = self.report
        assert report is not None
        polished_evidence = None
        if fitted is not None and not report.lost and self.verifier.decisive_support(fitted) < cfg.polish_below:
            # Verified, but not well: more detection passes from the estimate, kept if the
            # image supports them better.
            polished, _ = self._refine(frames, q, cfg.polish_passes)
            better = self.verifier.verify(frames, polished)
            if better.confidence > report.confidence:
                q, polished_evidence = polished, better
                self.q = q.copy()
                report.confidence, report.finger_confidence = better.confidence, better.finger_confidence()
        if fitted is not None and not report.lost and cfg.search_unobserved:
            kept = fitted if polished_evidence is None else polished_evidence
            if self.verifier.decisive_support(kept) < cfg.polish_below:
                q, polished_evidence = self._search_unobserved(frames, q, kept)
        if fitted is not None and not report.lost and self._refind_states:
            q = self._refind_fingers(frames, q, fitted if polished_evidence is None else polished_evidence)
        evidence = None
        if self.acquirer is not None and report.lost and (self._failed_searches < 3 or self.frame % 3 == 0):
            acq = self.acquirer.config
            found = self.acquirer.search(
                frames, refine=lambda start, enough: self._refine(frames, start, acq.refine_passes, enough),
                verify=lambda state: self.verifier.verify(frames, state),
                start=q if self.acquired or self._carried else None,
                start_enough=cfg.verify.lost_below if was_verified and acq.keep_verified_start else None,
                refine_states=lambda start, states: self._refine(frames, start, acq.refine_passes, states=states)[0])
            # Never found yet (q0=None): the search's best, even unaccepted, is a better estimate
            # than the start state, and the next frame's search starts from it (it stays lost).
            carry = found is not None and not self.acquired and found[1].confidence < acq.accept_above
            # Found before, the search must beat the per-frame fit; never found, an accepted result
            # replaces the untracked estimate however well the image supports that (a hand at
            # rest at the start state verifies it fully, yet only the search makes it found).
            better = found is not None and (found[1].confidence > report.confidence if self.acquired
                                            else found[1].confidence >= acq.accept_above)
            if found is not None and (carry or better):
                # Better supported than the per-frame fit (or, never found, the best so far): the
                # new estimate, at rest, judged by the same rule (`lost_below`). Accepted
                # (confidence at least `accept_above`): the hand is found again (`reacquired`);
                # else the next frame's fit or search at least starts from the better state.
                q = found[0]
                self.q, self._q_previous = q.copy(), q.copy()
                self._observed = np.ones(self.model.n_states, dtype=bool)
                self._carried = carry
                report.confidence, report.finger_confidence = found[1].confidence, found[1].finger_confidence()
                report.lost = carry or found[1].confidence < cfg.verify.lost_below
                if found[1].confidence >= acq.accept_above:
                    evidence = found[1]
                    self.acquired = True
                    report.reacquired = True
                    self._refind_after = {}  # the hand found again: its fingers may be searched at once
                    if cfg.settle_passes and not was_verified:
                        # Found after lost frames, not a fast step caught up after a verified one.
                        q, evidence = self._settle(frames, q, evidence)
            # A search of images with no hand in them (it left the view) is no failed search:
            # the frames it comes back on are searched at once, not on the next third frame.
            self._failed_searches = (0 if evidence is not None or self.acquirer.saw_no_hand
                                     else self._failed_searches + 1)
        elif not report.lost:
            self._failed_searches = 0
        confidence, lost_below = report.finger_confidence, cfg.verify.lost_below
        report.unverified_fingers = [n for n in self.model.chain_names if confidence.get(n, 0.0) < lost_below]
        return q.copy()

    def _search_unobserved(self, frames: list[np.ndarray], q: np.ndarray, evidence: Verification
                           ) -> tuple[np.ndarray, Verification]:
        """A verified frame's estimate with each state of the decisive fingers that its features
        did not observe searched (`TrackerConfig.search_unobserved`); sets the report's
        confidences from the state kept. Returns the estimate and its verification."""
        cfg, report = self.config, self.report
        assert report is not None
        decisive = cfg.verify.decisive_fingers or self.model.chain_names  # None: every finger
        states = [s for name in decisive for s in self.model.chain_states(name) if not self._observed[s]]
        passes = cfg.acquire.refine_passes if cfg.acquire else cfg.polish_passes
        best = (q, evidence)
        for state in states:
            for value in np.linspace(self.model.lower[state], self.model.upper[state], cfg.refind_values):
                trial = best[0].copy()
                trial[state] = value
                refined, _ = self._refine(frames, trial, passes)
                verified = self.verifier.verify(frames, refined)
                if (verified.confidence, verified.support) > (best[1].confidence, best[1].support):
                    best = (refined, verified)
        if best[0] is not q:
            if self._q_previous is not None:  # the state found is no velocity to predict with
                self._q_previous = self._q_previous + (best[0] - q)
            self.q = best[0].copy()
            report.confidence, report.finger_confidence = best[1].confidence, best[1].finger_confidence()
        return best

    def _refind_fingers(self, frames: list[np.ndarray], q: np.ndarray, evidence: Verification) -> np.ndarray:
        """A verified frame's estimate with each finger of `TrackerConfig.refind_fingers` that the
        image shows but does not support searched for again (`refind_fingers`); sets the
        report's confidences from the state kept. Returns the estimate."""
        cfg, report = self.config, self.report
        assert report is not None
        low, passes = cfg.verify.lost_below, cfg.acquire.refine_passes if cfg.acquire else cfg.polish_passes
        best, confidence = (q, evidence), report.finger_confidence  # (the report's: evidence's, made once)
        for name, states in self._refind_states.items():
            if (confidence[name] >= low or not best[1].finger_judged[name]
                    or self.frame < self._refind_after.get(name, 0)):
                continue
            for state in states:
                lower, upper = self.model.lower[state], self.model.upper[state]
                for value in np.linspace(lower, upper, cfg.refind_values):
                    trial = best[0].copy()
                    trial[state] = value
                    refined, _ = self._refine(frames, trial, passes)
                    verified = self.verifier.verify(frames, refined)
                    trial_confidence = verified.finger_confidence()
                    if verified.confidence >= best[1].confidence and trial_confidence[name] > confidence[name]:
                        best, confidence = (refined, verified), trial_confidence
            self._refind_after[name] = self.frame + cfg.refind_every
        if best[0] is not q:
            if self._q_previous is not None:  # the found finger's jump is no velocity to predict with
                self._q_previous = self._q_previous + (best[0] - q)
            self.q = best[0].copy()
            report.confidence, report.finger_confidence = best[1].confidence, confidence
        return best[0]

    def fit(self, images: Sequence[np.ndarray]) -> np.ndarray:
        """Only the per-frame fit, from the last estimate: returns the new estimate, float64
        (n_states,), as `update` does before it verifies it.

        The tracker as it ran before it verified itself (prediction, detection passes,
        Gauss-Newton steps): no verification, no polish, no global search, so `report` says
        nothing of the image's support (`lost` False, `confidence` 0) and a hand the fit has
        lost is not looked for. The benchmark's baseline for what the verification costs
        (`scripts/bench.py`).
        Malformed images raise ValueError."""
        return self._fit(self.check_images(images))

    def _refine(self, frames: list[np.ndarray], q: np.ndarray, passes: int, enough: float | None = None,
                states: np.ndarray | None = None, converged: float = REFINE_CONVERGED, width_tests: bool = False
                ) -> tuple[np.ndarray, Verification | None]:
        """The Gauss-Newton fit from state q over up to `passes` detection passes (one step
        each; fewer once converged, `REFINE_CONVERGED`, or, given `enough`, once the estimate
        has settled, `REFINE_SETTLED`, and verifies at least that: a lost frame's continued
        fit, the search's local recovery, stops as soon as the image supports it), for the
        global search; and the verification of the state returned where its last pass
        verified it (given `enough`), else None. Given `states`, only those are fitted, every
        other held (the fingertips' search, `AcquireConfig.tip_search`: finger states only,
        the free palm's quaternion is not kept tangent). `converged`, `width_tests`: the settle of a
        found frame's (`TrackerConfig.settle_passes`) stop and features. A step's feature motion is
        that of the step as taken within the limits where `TrackerConfig.stop_on_step_taken`.
        The tracker's own state is left alone."""
        evidence = None
        for _ in range(passes):
            measured, _ = self.measure(frames, q, search="near", remember=False, width_tests=width_tests)
            if sum(len(m.link_index) + len(m.tip_chain) for m in measured) == 0:
                break
            if states is None:
                solved = self._gauss_newton_step(q, measured, as_taken=self.config.stop_on_step_taken)
                moved = None if solved is None else (solved[0], solved[3])
            else:
                moved = self._gauss_newton_step_of(q, measured, states, as_taken=self.config.stop_on_step_taken)
            if moved is None:
                break
            q, evidence = self._clip(q - moved[0]), None
            if moved[1] < converged:
                break
            if enough is not None and moved[1] < REFINE_SETTLED:
                evidence = self.verifier.verify(frames, q)
                if evidence.confidence >= enough:
                    break
        return q, evidence

    def _settle(self, frames: list[np.ndarray], q: np.ndarray, evidence: Verification
                ) -> tuple[np.ndarray, Verification]:
        """A re-acquired state fitted on (`TrackerConfig.settle_passes`), kept where the image
        supports it at least as well as `evidence` (the found state's); sets the estimate and
        the report's confidence."""
        settled, _ = self._refine(frames, q, self.config.settle_passes, converged=SETTLE_CONVERGED, width_tests=True)
        verified = self.verifier.verify(frames, settled)
        if verified.confidence < evidence.confidence:
            return q, evidence
        self.q, self._q_previous = settled.copy(), settled.copy()
        report = self.report
        assert report is not None
        report.confidence, report.finger_confidence = verified.confidence, verified.finger_confidence()
        report.lost = verified.confidence < self.config.verify.lost_below
        return settled, verified

    def _track(self, frames: list[np.ndarray]) -> tuple[np.ndarray, Verification]:
        """The per-frame fit from the last estimate (`fit`) and its verification; sets `report`.
        A fit verified lost gives way, where this image verifies them, to the state it started
        from (the prediction, `TrackerConfig.keep_verified_prediction`) or to the last estimate
        (`keep_verified_last`), the more confident of the two.

        Malformed images raise ValueError; bad content (no hand, a hand out of view) keeps
        the last estimate where nothing is measured; `report.confidence` says how well the
        image supports the estimate and `report.lost` that it does not."""
        cfg = self.config
        last = self.q  # (`_fit` replaces the estimate, never writes into it)
        q = self._fit(frames)
        report = self.report
        assert report is not None
        evidence = self.verifier.verify(frames, q)
        lost_below = cfg.verify.lost_below
        if evidence.confidence < lost_below:
            held = [s for s, on in ((self._fit_start, cfg.keep_verified_prediction), (last, cfg.keep_verified_last))
                    if on and s is not None and (q != s).any()]
            kept = None
            for state in held:  # (the prediction first: it wins a tie)
                verified = self.verifier.verify(frames, state)
                if verified.confidence >= lost_below and (kept is None or verified.confidence > kept[1].confidence):
                    kept = (state, verified)
            if kept is not None:
                q, evidence = kept
                self.q = q.copy()
        report.lost = evidence.confidence < lost_below
        report.confidence, report.finger_confidence = evidence.confidence, evidence.finger_confidence()
        return q, evidence

    def _fit(self, frames: list[np.ndarray]) -> np.ndarray:
        """`fit` on validated images: sets the estimate and a `report` that is not yet
        verified (not lost, confidence 0)."""
        cfg = self.config
        q = self.q.copy()
        if (cfg.velocity_prediction and self._q_previous is not None
                and (cfg.extrapolate_from_lost or not self._previous_lost)):
            # Gated: a state the last frame's features did not observe (a hidden finger)
            # is held, not extrapolated (and, `extrapolate_from_lost` False, a lost estimate
            # is no place the hand moved from).
            q = self._clip(q + cfg.velocity_prediction * self._observed * (q - self._q_previous))
        self._q_previous = self.q.copy()
        self._previous_lost = self.report is not None and self.report.lost
        links_found, tips_found, expected, steps, step_norm = [0] * len(frames), [0] * len(frames), 0, 0, 0.0
        residual_after = np.zeros(0)
        measured: list[Measurements] = []
        # Passes: the first searches as far as each feature's prediction moved since the
        # last frame; a pass that finds too few of the expected features (the hand jumped
        # or reversed, or a step went astray) is redone once from the prediction with the
        # widest search; a large step is refined by measuring again around it.
        predicted = q.copy()
        passes, done, search, widened, refines = cfg.detection_passes, 0, "motion", False, 0
        while done < passes:
            kind = search
            measured, expected = self.measure(frames, q, search=kind)
            done += 1
            links_found = [len(m.link_index) for m in measured]
            tips_found = [len(m.tip_chain) for m in measured]
            if done == 1 and self._q_previous is not None and self._image_motion > cfg.hold_check_motion:
                # Fast motion: the extrapolation overshoots at a reversal, so the held
                # estimate is measured too and the one that finds more features is kept.
                held, held_expected = self.measure(frames, self._q_previous, search="motion", remember=False)
                if sum(len(m.link_index) + len(m.tip_chain) for m in held) > sum(links_found) + sum(tips_found):
                    q, predicted = self._q_previous.copy(), self._q_previous.copy()
                    measured, expected = held, held_expected
                    links_found = [len(m.link_index) for m in measured]
                    tips_found = [len(m.tip_chain) for m in measured]
            if not widened and sum(links_found) + sum(tips_found) < cfg.wide_search_found * expected:
                q, search, widened, passes = predicted.copy(), "wide", True, done + 1
                continue
            search = "near"
            if sum(links_found) + sum(tips_found) == 0:
                break
            moved = 0.0
            for _ in range(cfg.iterations):
                solved = self._gauss_newton_step(q, measured, robust=kind == "wide")
                if solved is None:
                    break
                step, residual_after, self._observed, feature_motion = solved
                q = self._clip(q - step)
                step_norm = float(np.sqrt(step @ step))
                moved = max(moved, feature_motion)
                steps += 1
            if refines < cfg.max_refinements and moved > (cfg.refine_settled if refines else cfg.refine_motion):
                passes, refines = max(passes, done + 1), refines + 1  # a large step: measure again around it
        self._fit_start = predicted
        found = sum(links_found) + sum(tips_found)
        if found == 0:
            q = self.q.copy()  # nothing seen: keep the estimate rather than extrapolate it
        # The residual after the last step, linearised (R - J step): the fit's quality
        # without another evaluation of the residuals.
        # (The mean as np.mean takes it, the sum divided by the count, without its overhead.)
        rms = float(np.sqrt(np.add.reduce(residual_after**2) / len(residual_after))) if found and steps else 0.0
        self.q = q
        self.frame += 1
        self.report = FrameReport(residual_rms=rms, links_found=links_found, tips_found=tips_found,
                                  features_expected=expected, iterations=steps, lost=False, step_norm=step_norm)
        return q.copy()

    # ------------------------------------------------------------------ prediction and measurement
    def _predict(self, points: np.ndarray, cam: Camera) -> tuple[np.ndarray, ...]:
        """From world points (link end points interleaved, then tips): predicted link axes
        (start, end), link half widths, tip pixels, how far each tip's image reaches beyond its
        centre's along the finger (its projected radius; in a perspective view where the sphere's
        image ends, `FeatureConfig.tip_sphere_extent`), and which links and tips are predicted
        inside the image, in one camera."""
        model = self.model
        constants = self._camera_constants.get(id(cam))
        if constants is None or constants[0] is not cam:  # the camera's own, made once
            margin = 2.0
            constants = self._camera_constants[id(cam)] = (
                cam, cam.cam_from_world[:3, :3].T, cam.cam_from_world[:3, 3], np.array([cam.alpha_u, cam.alpha_v]),
                np.array([cam.u0, cam.v0]), margin, np.array([cam.width - 1 - margin, cam.height - 1 - margin]),
                # Lengths in pixels are |alpha|: a negative alpha mirrors the image, not the hand's size.
                model.link_radius * abs(cam.alpha_u) * 0.5, self._tip_radius * abs(cam.alpha_u),
                (math.copysign(1.0, cam.alpha_u), math.copysign(1.0, cam.alpha_v)))
        _, rotation_t, translation, pixel_scale, centre, margin, far_bound, link_scale, tip_scale, signs = constants
        in_cam = points @ rotation_t + translation
        depth = in_cam[:, 2]
        in_front = depth > 1e-3
        n2 = 2 * model.n_links
        if cam.is_perspective:
            scale = 1.0 / np.maximum(depth, 1e-3)  # points behind are flagged, not projected
            ideal = in_cam[:, :2] * scale[:, None]
        else:
            scale = np.ones(len(points))
            ideal = in_cam[:, :2]
        # Both columns at once (one product, one sum; one test of each bound).
        uv = ideal * pixel_scale + centre
        inside = in_front & np.logical_and.reduce((uv >= margin) & (uv <= far_bound), axis=1)
        start, end = uv[0:n2:2], uv[1:n2:2]
        link_hw = link_scale * (scale[0:n2:2] + scale[1:n2:2])
        if cam.is_perspective and self.config.features.tip_sphere_extent:
            # Off the axis a sphere's image is an ellipse stretched away from the image centre:
            # one projected radius out, a tip near the image's side was measured long (seed 226's
            # index 0.8 px, which the fit traded against the palm's turn: 2 mm of tip height).
            tip_hw = _sphere_extent(self._tip_radius_list, scale[n2:], ideal[n2:], uv[self._tip_axis_rows],
                                    abs(cam.alpha_u), signs)
        else:
            tip_hw = tip_scale * scale[n2:]
        link_visible = inside[0:n2:2] & inside[1:n2:2]
        tip_visible = inside[n2:] & link_visible[model.tip_link]
        return start, end, link_hw, uv[n2:], tip_hw, link_visible, tip_visible

    def measure(self, frames: list[np.ndarray], q: np.ndarray, search: str = "near", remember: bool = True,
                width_tests: bool = True) -> tuple[list[Measurements], int]:
        """Features measured around the prediction from state q in grey images (one per
        camera, as `check_images` returns them), and how many were predicted visible.
        `search`: "near" searches `FeatureConfig.search_margin` around each prediction;
        "motion" farther for features whose prediction moved far since the last frame's
        (`FeatureConfig.motion_margin`; the prediction is remembered for the next frame);
        "wide" searches `FeatureConfig.max_search_margin` around every feature. `remember`:
        a "motion" search keeps its prediction for the next frame, and the largest image
        motion in `_image_motion`. `width_tests` False: a "near" search without the link width
        tests (`FeatureConfig.link_width_band`, `link_width_spread`; the search's refinements)."""
        model, fcfg, ocfg = self.model, self.config.features, self.config.occlusion
        if not width_tests:
            fcfg = self._refine_features
        pose = model.forward(q)
        segments = model.link_segments(pose)
        points = np.concatenate([segments.reshape(-1, 3), model.tips(pose)])
        palm_corners = model.palm_corners(pose)
        last = model.tip_link
        measured, expected, image_motion = [], 0, 0.0
        link_images: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # per camera: link starts, ends, half widths
        occlusion_maps: list[OcclusionMap | None] = []  # per camera, for the palm edges
        predictions = [self._predict(points, cam) for cam in self.cameras]
        occlusions = None  # several cameras: every camera's occlusion prediction in one pass
        if ocfg.enabled and len(self.cameras) > 1:
            occlusions = predict_occlusions(model, segments, self.cameras,
                                            *(np.concatenate([p[k] for p in predictions]) for k in range(3)), ocfg,
                                            palm_corners)
        for c, (cam, image) in enumerate(zip(self.cameras, frames, strict=True)):
            start, end, link_hw, tip_uv, tip_hw, link_visible, tip_visible = predictions[c]
            tip_dir = _unit(end[last] - start[last])
            motion = None
            if search == "wide":
                motion = (np.full(len(start), np.inf), np.full(len(tip_uv), np.inf))
                fcfg = self._wide_features
            elif search == "motion":
                before = self._last_prediction.get(c)
                if before is not None:
                    motion = (np.maximum(_distance(start, before[0]), _distance(end, before[1])),
                              _distance(tip_uv, before[2]))
                    motion = tuple(np.where(np.isfinite(x), x, 0.0) for x in motion)
                if remember:
                    self._last_prediction[c] = (start, end, tip_uv)
                    if motion is not None:  # (np.max is this reduction, without its wrapper)
                        image_motion = max(image_motion, float(np.maximum.reduce(motion[0], initial=0.0)),
                                           float(np.maximum.reduce(motion[1], initial=0.0)))
            if occlusions is not None:
                occlusion = occlusions[c]
            else:
                occlusion = predict_occlusion(model, segments, cam, start, end, link_hw, ocfg,
                                              palm_corners) if ocfg.enabled else None
            occlusion_maps.append(occlusion)
            polarity = self._polarity.setdefault(c, np.zeros(model.n_links))
            links, tip_found, tip_point = detect_features(image, start, end, link_hw, tip_uv, tip_dir, tip_hw, fcfg,
                                                          occlusion, motion, polarity, self._joined)
            self._polarity[c] = np.where(links.polarity != 0, links.polarity, polarity)
            if occlusion is not None:  # a hidden link is not expected to be found
                link_visible = link_visible & (links.visible >= ocfg.min_visible)
            link_ok = links.found & link_visible
            # A tip lies on its finger's axis: where the last link's line was measured, the
            # measured tip is moved onto it (the tip search itself fixes only the along-axis place).
            on_line = link_ok[last]
            normal, rho = links.normal[last], links.rho[last]
            off = np.where(on_line, np.add.reduce(normal * tip_point, axis=1) - rho, 0.0)
            tip_point = tip_point - off[:, None] * normal
            if fcfg.tip_measured_radius:
                # The boundary lies inside the silhouette as the links' edges do: the tip
                # centre is one measured radius back from it, not one model radius.
                tip_point = tip_point + self._tip_radius_shortfall(links.width, link_hw, link_ok)[:, None] * tip_dir
            tip_ok = tip_found & tip_visible
            # Without the last link's line, the side-to-side place of the measured tip is the
            # prediction's: only its along-axis component is a measurement.
            along = tip_dir[:, :, None] * tip_dir[:, None, :]
            projection = np.where(on_line[:, None, None], _IDENTITY2, along)[tip_ok]
            expected += int(np.count_nonzero(link_visible) + np.count_nonzero(tip_visible))
            idx = np.nonzero(link_ok)[0]
            width_change = None
            if self.config.width_weight > 0 and cam.is_perspective:
                width_change = self._width_change(links.width[idx], fcfg)
                # A change the prediction misses by more than `width_gate` is a width
                # measured on a wrong edge (a neighbour's, a shadow's), not a slope.
                f0, f1 = self.config.link_points[0], self.config.link_points[-1]
                ends = np.concatenate([(1 - f0) * segments[idx, 0] + f0 * segments[idx, 1],
                                       (1 - f1) * segments[idx, 0] + f1 * segments[idx, 1]])
                predicted = self._predicted_width_change(cam, ends, idx)[0]
                width_change[np.abs(predicted - width_change) > self.config.width_gate] = np.nan
            link_images.append((start, end, link_hw))
            measured.append(Measurements(link_index=idx, normal=links.normal[idx], rho=links.rho[idx],
                                         tip_chain=np.nonzero(tip_ok)[0], tip_point=tip_point[tip_ok],
                                         width_change=width_change, tip_projection=projection))
        if self._palm_outline is not None:  # all cameras' palm edges in one vectorised pass
            palm = self._measure_palm(frames, pose, link_images, occlusion_maps, palm_corners, fcfg)
            for m, (edge, normal, rho) in zip(measured, palm, strict=True):
                m.palm_edge, m.palm_normal, m.palm_rho = edge, normal, rho
        if search == "motion" and remember:
            self._image_motion = image_motion
        return measured, expected

    def _measure_palm(self, frames: list[np.ndarray], pose: HandPose,
                      link_images: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
                      occlusions: Sequence[OcclusionMap | None], palm_corners: np.ndarray,
                      fcfg: FeatureConfig) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The palm's silhouette edges measured in every camera's image (`frames`) around their
        prediction from `pose` (`TrackerConfig.palm_edge_weight`), given per camera the links
        predicted at start, end (n_links, 2) with half widths (pixels) (`link_images`), its
        occlusion map or None (`occlusions`; where it has projected the box's corners they are
        not projected again) and the box's corners `palm_corners` (8, 3, world): per camera,
        `Measurements`' palm fields (edges, normals, offsets). The cameras are measured together,
        in one set of array operations (a frame's few hundred samples cost numpy calls, not arithmetic)."""
        assert self._palm_outline is not None
        k, n_edges = self.config.palm_edge_samples, len(BOX_EDGES)
        n_cams, n_links = len(frames), self.model.n_links
        # (Buffers made once: each camera's entries are written below before they are read.)
        on_edge, outwards, shown, corners, starts, axes = self._palm_buffers
        # Per camera, how far from each segment (the links, then the box edges) a palm sample
        # must lie: a link's half width plus the profile's reach; `PALM_CREASE_GAP` from the box
        # edges sharing no corner with its own (kept: only the links' part changes).
        limit = self._palm_limit
        outlines = self._palm_outline.palm_outlines(pose)
        for camera, ((start, end, link_hw), palm, occlusion) in enumerate(zip(link_images, outlines, occlusions,
                                                                              strict=True)):
            # The outline's palm samples, k per box edge in `BOX_EDGES` order: the outline point,
            # the point a pixel outwards, which the image can show (none: part of the hand
            # behind the camera).
            if palm is None:
                shown[camera] = False
            else:
                on_edge[camera], outwards[camera], shown[camera] = palm
            projected = None if occlusion is None else occlusion.palm_pixels
            corners[camera] = _project(self.cameras[camera], palm_corners, None)[0] if projected is None else projected
            starts[camera, :, :n_links] = start.T
            np.subtract(end.T, start.T, out=axes[camera, :, :n_links])
            np.add(link_hw, self.config.palm_edge_reach, out=limit[camera, :, :n_links])
        box_start = corners[:, self._box_edge_start].transpose(0, 2, 1)  # (n_cams, 2, n_edges)
        starts[:, :, n_links:] = box_start
        np.subtract(corners[:, self._box_edge_end].transpose(0, 2, 1), box_start, out=axes[:, :, n_links:])
        # Not where a finger's predicted image comes within the profile's reach (the outline's
        # visibility, background just outside, is a coarse mask, and a finger beside, over or
        # behind the edge has edges of its own), nor where another edge of the box sharing no
        # corner with this one (the crease beyond a face seen nearly edge-on) lies within
        # `PALM_CREASE_GAP`, where the two steps merge: one distance test for both.
        cam_of, sample_of = np.nonzero(shown)  # tested on the shown samples only
        distance = _segment_distances(on_edge[cam_of, sample_of], cam_of, starts, axes)
        crowded = ~np.logical_and.reduce(distance > limit[cam_of, sample_of], axis=1)
        shown[cam_of[crowded], sample_of[crowded]] = False
        # Measured: the edges with at least `min_edge_pairs` samples left (per camera and edge).
        shown = shown.reshape(n_cams, n_edges, k)
        cams, candidates = np.nonzero(np.add.reduce(shown, axis=2) >= fcfg.min_edge_pairs)
        if not len(cams):
            return [_NO_PALM_EDGES] * n_cams
        # Profiles `palm_edge_reach` each way, a pixel apart.
        edge_at = on_edge.reshape(n_cams, n_edges, k, 2)[cams, candidates]
        outward_at = outwards.reshape(n_cams, n_edges, k, 2)[cams, candidates]
        at = edge_at[:, :, None, :] + self._palm_offsets * (outward_at - edge_at)[:, :, None, :]
        edges = detect_palm_edges(frames, at, shown[cams, candidates], self.config.verify.polarity, fcfg,
                                  image_of_edge=cams)
        found = np.flatnonzero(edges.found)  # grouped by camera, as `cams`
        bounds = np.searchsorted(cams[found], np.arange(n_cams + 1)).tolist()
        out = []
        for lo, hi in itertools.pairwise(bounds):
            idx = found[lo:hi]
            out.append((candidates[idx], edges.normal[idx], edges.rho[idx]) if hi > lo else _NO_PALM_EDGES)
        return out

    def _tip_radius_shortfall(self, width: np.ndarray, half_width: np.ndarray, found: np.ndarray) -> np.ndarray:
        """Per finger (chain), how far (pixels) its measured radius falls short of the model's
        projected one (`FeatureConfig.tip_measured_radius`): the median, over the measured
        widths (n_links, samples_per_link; NaN where none) of its links with a measured line
        (`found`), of the predicted half width `half_width` (n_links,) less half the measured
        width. 0 (the model's radius) for a finger whose last link has no measured line (its
        widths may be another finger's) or with fewer than `min_edge_pairs` widths.
        In Python floats: a frame's few dozen widths cost less than the numpy calls of a sort
        and gathers (the same IEEE differences, the median of the same sorted values)."""
        shortfall = (half_width[:, None] - 0.5 * width).tolist()
        measured = found.tolist()
        least = self.config.features.min_edge_pairs
        out = []
        for links, tip in self._chain_links:
            values = sorted([x for i in links if measured[i] for x in shortfall[i] if x == x]) if measured[tip] else []
            n = len(values)  # (x == x: not NaN, not measured)
            out.append(0.5 * (values[(n - 1) // 2] + values[n // 2]) if n >= least else 0.0)
        return np.array(out)

    def _width_change(self, width: np.ndarray, fcfg: FeatureConfig) -> np.ndarray:
        """Measured change (n,) of link widths (n, samples_per_link; NaN where not measured)
        from the first to the last link point: the slope of a line fitted to each link's
        widths along its axis; NaN where fewer than `min_edge_pairs` widths were measured."""
        fractions = np.linspace(*fcfg.axis_range, fcfg.samples_per_link)
        valid = np.isfinite(width)
        count = valid.sum(axis=1)
        w = np.where(valid, width, 0.0)
        mean_f = (valid * fractions).sum(axis=1) / np.maximum(count, 1)
        mean_w = w.sum(axis=1) / np.maximum(count, 1)
        df = np.where(valid, fractions[None, :] - mean_f[:, None], 0.0)
        slope = (df * (w - mean_w[:, None])).sum(axis=1) / np.maximum((df**2).sum(axis=1), 1e-12)
        span = self.config.link_points[-1] - self.config.link_points[0]
        return np.where(count >= fcfg.min_edge_pairs, slope * span, np.nan)

    # ------------------------------------------------------------------ estimation
    def residuals(self, q: np.ndarray, measured: list[Measurements], with_jacobian: bool = True,
                  with_shape: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """Stacked residual vector R (pixels) of all cameras and, optionally, its Jacobian dR/dq;
        `with_shape` appends the columns dR/dθ of the model's shape (`HandModel.shape_jacobian`,
        for calibration; not with palm edges, whose box's shape Jacobian is not modelled)."""
        model = self.model
        pose = model.forward(q)
        origins = pose.origins
        before, after = self._link_point_weights
        link_points = before * origins[self._link_point_start] + after * origins[self._link_point_end]
        parts = [link_points, model.tips(pose)]
        if self._palm_outline is not None:
            if with_shape:
                raise ValueError("residuals(with_shape=True) does not model the palm box's shape: "
                                 "calibrate with TrackerConfig.palm_edge_weight 0")
            rotation, translation = pose.world_from_palm[:3, :3], pose.world_from_palm[:3, 3]
            parts.append(self._palm_edge_points @ rotation.T + translation)
        points = np.concatenate(parts)
        dp = model.point_jacobian(q, pose, self._point_chain, self._point_frame, points) if with_jacobian else None
        if dp is not None and with_shape:
            fractions = np.concatenate([self._link_fractions, np.ones(len(model.chains))])
            shape_dp = model.shape_jacobian(pose, self._point_chain, self._point_frame, fractions)
            dp = np.concatenate([dp, shape_dp], axis=2)
        n_per_link = len(self.config.link_points)
        n_link_pts = len(link_points)
        first_palm = n_link_pts + len(model.chains)
        res_parts, jac_parts = [], []
        for cam, m in zip(self.cameras, measured, strict=True):
            rows = (m.link_index[:, None] * n_per_link + self._point_of_link).ravel()
            picked = [rows, n_link_pts + m.tip_chain]
            n_palm = 0 if m.palm_edge is None else len(m.palm_edge) * n_per_link
            if n_palm:  # the palm edges' points (eq. 3 below), projected with the rest
                picked.append(first_palm + (m.palm_edge[:, None] * n_per_link + self._point_of_link).ravel())
            sel = np.concatenate(picked)
            uv, duv = _project(cam, points[sel], None if dp is None else dp[sel])
            n_feature = len(sel) - n_palm
            normal = np.repeat(m.normal, n_per_link, axis=0)
            n_rows = len(rows)
            # (Row sums by np.add.reduce, as ndarray.sum takes them, without its wrapper.)
            link_res = np.add.reduce(normal * uv[:n_rows], axis=1) - np.repeat(m.rho, n_per_link)
            # A weight of 1 and identity projections (every tip on its last link's line, the usual
            # frame) leave the tips' rows as they are: not multiplied.
            tip_weight = self.config.tip_weight
            tip_res = uv[n_rows:n_feature] - m.tip_point
            if tip_weight != 1.0:
                tip_res = tip_res * tip_weight
            tip_duv = None if duv is None else duv[n_rows:n_feature]
            if m.tip_projection is not None and (m.tip_projection != _IDENTITY2).any():
                tip_res = np.einsum("nab,nb->na", m.tip_projection, tip_res)
                tip_duv = None if tip_duv is None else np.einsum("nab,nbs->nas", m.tip_projection, tip_duv)
            res_parts += [link_res, tip_res.ravel()]
            if tip_duv is not None:  # eq. 8 for the links (normal · duv), eq. 7 for the tips
                tip_jac = tip_duv.reshape(-1, duv.shape[2])
                jac_parts += [np.einsum("na,nas->ns", normal, duv[:n_rows]),
                              tip_jac * tip_weight if tip_weight != 1.0 else tip_jac]
            if m.width_change is not None:
                width_res, width_jac = self._width_residuals(cam, m, points, dp)
                res_parts.append(width_res)
                if width_jac is not None:
                    jac_parts.append(width_jac)
            if n_palm:
                # Eq. 3 for the palm's silhouette edges: measured line against points on the box edge
                # (a weight of 1, full-stereo's, leaves them as they are: not multiplied).
                palm_normal, palm_rho = m.palm_normal.repeat(n_per_link, axis=0), m.palm_rho.repeat(n_per_link)
                palm_weight = self.config.palm_edge_weight
                if palm_weight != 1.0:
                    palm_normal, palm_rho = palm_normal * palm_weight, palm_rho * palm_weight
                res_parts.append(np.add.reduce(palm_normal * uv[n_feature:], axis=1) - palm_rho)
                if duv is not None:
                    jac_parts.append(np.einsum("na,nas->ns", palm_normal, duv[n_feature:]))
        residual = np.concatenate(res_parts)
        jacobian = np.concatenate(jac_parts) if dp is not None else None
        return residual, jacobian

    def _width_residuals(self, cam: Camera, m: Measurements, points: np.ndarray, dp: np.ndarray | None
                         ) -> tuple[np.ndarray, np.ndarray | None]:
        """Width residuals of one perspective camera (`TrackerConfig.width_weight`): per link
        with a measured width change, the predicted change 2 r alpha (1/Z_last - 1/Z_first)
        between its first and last link points (`points`, as `residuals` stacks them) minus
        the measured one, and its Jacobian (from dP/dq `dp`)."""
        assert m.width_change is not None
        has = np.isfinite(m.width_change)
        links = m.link_index[has]
        n_per_link = len(self.config.link_points)
        ends = np.concatenate([links * n_per_link, links * n_per_link + n_per_link - 1])
        predicted, depth, scale = self._predicted_width_change(cam, points[ends], links)
        weight = self.config.width_weight
        residual = weight * (predicted - m.width_change[has])
        if dp is None:
            return residual, None
        k = len(links)
        d_depth = np.einsum("b,nbs->ns", cam.cam_from_world[2, :3], dp[ends])
        jacobian = (weight * scale)[:, None] * (d_depth[:k] / depth[:k, None] ** 2 - d_depth[k:] / depth[k:, None] ** 2)
        return residual, jacobian

    def _predicted_width_change(self, cam: Camera, ends: np.ndarray, links: np.ndarray
                                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Predicted change (k,) of the image widths of `links` (k,) from their first to their
        last link points `ends` (2k, 3: the first points, then the last), with the points'
        depths (2k,) and 2 r alpha (k,)."""
        depth = ends @ cam.cam_from_world[2, :3] + cam.cam_from_world[2, 3]
        scale = 2 * self.model.link_radius[links] * abs(cam.alpha_u)
        k = len(links)
        return scale * (1 / depth[k:] - 1 / depth[:k]), depth, scale

    def _gauss_newton_step(self, q: np.ndarray, measured: list[Measurements], robust: bool = False,
                           as_taken: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray, float] | None:
        """One step of eq. 1, the linearised residual after it, which states the features
        observed (`TrackerConfig.observed_variance`) and how far the step moves the
        features (largest |J step|, pixels); None when it cannot be taken (no residuals, or
        non-finite numbers). `robust`: the step is solved again without the residuals it
        leaves above `TrackerConfig.robust_residual` (the wide search's wrong matches).
        `as_taken`: how far the features move is that of the step as `_clip` lets it be taken
        (a state at its limit, pushed past it, moves nothing)."""
        residual, jacobian = self.residuals(q, measured)
        if len(residual) == 0 or not (_all_finite(residual) and _all_finite(jacobian)):
            return None
        if self.model.palm == "free":
            # Keep the quaternion step tangent to the unit sphere: its radial direction only
            # rescales the model and is undone by normalisation.
            quat = q[:4]
            jacobian[:, :4] -= np.outer(jacobian[:, :4] @ quat, quat)
        solved = self._gauss_newton_step_rows(jacobian, residual)
        if solved is not None and robust:
            keep = np.abs(solved[1]) <= self.config.robust_residual  # the linearised post-step residual
            if 0 < keep.sum() < len(keep):
                solved = self._gauss_newton_step_rows(jacobian[keep], residual[keep])
        if solved is not None and as_taken:
            taken = jacobian @ (q - self._clip(q - solved[0]))
            solved = solved[0], solved[1], solved[2], float(np.maximum.reduce(np.abs(taken)))
        return solved

    def _gauss_newton_step_rows(self, jacobian: np.ndarray, residual: np.ndarray
                                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float] | None:
        """The stabilised step (eq. 1) on given residual rows and their Jacobian: the step, the
        linearised residual after it, which states the features observed, the largest change."""
        normal_matrix = jacobian.T @ jacobian + self._stabiliser
        try:
            covariance = np.linalg.inv(normal_matrix)
        except np.linalg.LinAlgError:
            return None
        step = covariance @ (jacobian.T @ residual)
        if not np.isfinite(step).all():
            return None
        # Posterior variance against the stabiliser's alone: near 1, the features said
        # (almost) nothing about that state.
        observed = covariance.diagonal() * self._stabiliser_diagonal < self.config.observed_variance
        change = jacobian @ step
        return step, residual - change, observed, float(np.maximum.reduce(np.abs(change)))


    def _gauss_newton_step_of(self, q: np.ndarray, measured: list[Measurements], states: np.ndarray,
                              as_taken: bool = False) -> tuple[np.ndarray, float] | None:
        """The stabilised step (eq. 1) of `states` alone, as a step of every state (0 for the
        others), and the largest change it makes to the features (pixels; `as_taken`: of the
        step as `_clip` lets it be taken); None when it cannot be taken."""
        residual, jacobian = self.residuals(q, measured)
        if len(residual) == 0 or not np.isfinite(residual).all() or not np.isfinite(jacobian).all():
            return None
        columns = jacobian[:, states]
        try:
            step = np.linalg.solve(columns.T @ columns + self._stabiliser[np.ix_(states, states)],
                                   columns.T @ residual)
        except np.linalg.LinAlgError:
            return None
        if not np.isfinite(step).all():
            return None
        full = np.zeros(self.model.n_states)
        full[states] = step
        if as_taken:
            step = (q - self._clip(q - full))[states]
        return full, float(np.abs(columns @ step).max())

_IDENTITY2 = np.eye(2)

_NO_PALM_EDGES = (np.zeros(0, int), np.zeros((0, 2)), np.zeros(0))
"""A camera's palm fields where no palm edge is measured (read-only: shared by every frame's)."""
for _empty in _NO_PALM_EDGES:
    _empty.flags.writeable = False


def _project(cam: Camera, points: np.ndarray, dp_world: np.ndarray | None
             ) -> tuple[np.ndarray, np.ndarray | None]:
    """Pixels H[P] (n, 2) of world points in front of `cam` and, given dP/dq (n, 3, s), the
    pixel Jacobians C·A·R·dP/dq (n, 2, s) of eq. 5–7: `Camera.project` and
    `Camera.pixel_jacobian` fused, for the tracker's inner loop (tests pin them equal)."""
    rotation, translation = cam.cam_from_world[:3, :3], cam.cam_from_world[:3, 3]
    in_cam = points @ rotation.T + translation
    scale = np.array([cam.alpha_u, cam.alpha_v])
    dp_cam = None if dp_world is None else np.einsum("ab,nbs->nas", rotation, dp_world)
    if cam.is_perspective:
        inv_z = 1.0 / in_cam[:, 2:3]
        ideal = in_cam[:, :2] * inv_z  # (X/Z, Y/Z)
        uv = ideal * scale + (cam.u0, cam.v0)
        if dp_cam is None:
            return uv, None
        duv = (dp_cam[:, :2, :] - ideal[:, :, None] * dp_cam[:, 2:3, :]) * (inv_z[:, :, None] * scale[None, :, None])
        return uv, duv
    uv = in_cam[:, :2] * scale + (cam.u0, cam.v0)
    return uv, None if dp_cam is None else dp_cam[:, :2, :] * scale[None, :, None]


def _sphere_extent(radius: list[float], inv_depth: np.ndarray, ideal: np.ndarray, axis_ends: np.ndarray,
                   alpha: float, signs: tuple[float, float] = (1.0, 1.0)) -> np.ndarray:
    """How far (pixels) the image of each sphere reaches from its centre's image along its finger
    in a perspective camera of square pixels (`alpha` = alpha_u = alpha_v, as `_predict` takes the
    radii): spheres of radius R `radius` (n,), 1 / Z `inv_depth` (n,), centres at normalised image
    coordinates `ideal` (n, 2: X/Z, Y/Z), the finger's direction that of its last link's image
    axis, from `axis_ends` (2n, 2: each start, then its end, pixels; `signs` those of alpha_u and
    alpha_v, -1 where the image is mirrored, turn it into the normalised image's). The ray through the centre's
    image at distance t along the direction touches the sphere where (p·C)² = |p|² (|C|² - R²);
    with A = R / Z, s the centre's normalised coordinates along the direction, g = 1 + |ideal|²
    and G = g - s² - A², that is t = alpha (s A² + A sqrt(s² A² + G g)) / G. Off the optical axis
    a sphere's image is an ellipse stretched away from the image centre, so along a finger
    pointing outwards it reaches farther than alpha R / Z (by ~s² / 2 of it: 0.3-0.5 px on a third
    of the mouse's random poses); on the axis it is alpha R / sqrt(Z² - R²). In Python floats: a
    frame's 3-5 tips cost half the time of the numpy calls."""
    out = []
    ends = axis_ends.tolist()
    for r, w, (x, y), (u0, v0), (u1, v1) in zip(radius, inv_depth.tolist(), ideal.tolist(), ends[0::2], ends[1::2],
                                                strict=True):
        a = r * w
        du, dv = (u1 - u0) * signs[0], (v1 - v0) * signs[1]
        length = math.hypot(du, dv)
        s = (du * x + dv * y) / length if length > 1e-9 else 0.0  # (a link seen end-on: no direction)
        g = 1.0 + x * x + y * y
        a2 = a * a
        big_g = g - s * s - a2
        # (G <= 0 only with the camera inside or at the sphere, or the centre behind it, clamped:
        # such a tip is not in front, so not measured; its projected radius stands.)
        out.append(alpha * (s * a2 + a * math.sqrt(s * s * a2 + big_g * g)) / big_g if big_g > 0 else alpha * a)
    return np.array(out)


def _all_finite(values: np.ndarray) -> bool:
    """Whether every entry is finite: their sum is finite only if they are (one reduction, not
    a test per entry and another of all of them); a sum that overflows takes the entry-wise test."""
    return math.isfinite(np.add.reduce(values, axis=None)) or bool(np.isfinite(values).all())


def _segment_distances(points: np.ndarray, image: np.ndarray, start: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Distances (n, m) of points (n, 2) in images `image` (n,) from the m segments of their
    own image, from `start` along `axis` (end - start), (c, 2, m: x row, y row) per image.
    Written per coordinate: on a frame's few thousand pairs, 2.5x faster than with einsum
    (and each segment's squared length taken once, not once per point)."""
    ax, ay = axis[image, 0], axis[image, 1]
    squared = axis[:, 0] * axis[:, 0]
    squared += axis[:, 1] * axis[:, 1]
    ox, oy = points[:, 0:1] - start[image, 0], points[:, 1:2] - start[image, 1]
    t = ox * ax
    t += oy * ay
    t /= np.maximum(squared, 1e-12)[image]
    np.minimum(np.maximum(t, 0.0, out=t), 1.0, out=t)  # (np.clip, without its overhead)
    ox -= t * ax  # from the nearest point of each segment
    oy -= t * ay
    ox *= ox
    oy *= oy
    ox += oy
    return np.sqrt(ox, out=ox)


def _distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise distances between point arrays (n, 2)."""
    return np.sqrt(np.add.reduce((a - b) ** 2, axis=1))


def _unit(vectors: np.ndarray) -> np.ndarray:
    # The row norms as np.linalg.norm computes them (the root of the summed squares), without its overhead.
    return vectors / np.maximum(np.sqrt(np.add.reduce(vectors * vectors, axis=1, keepdims=True)), 1e-9)
