"""Camera rigs of the paper: the 3D-mouse camera and the full hand seen by one or two cameras.

A rig is a hand model, its calibrated cameras and a renderer that draws it through them:
``rig = digiteyes_env.rig("mouse"); images = rig.render(q)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from tracker import AcquireConfig, Camera, FeatureConfig, HandModel, TrackerConfig, VerifyConfig, checks
from tracker.calibration import CalibrationConfig
from tracker.occlusion import OcclusionConfig

RIG_NAMES = ("mouse", "full-mono", "full-stereo")


def orbit_eye(target: np.ndarray, distance: float, elevation: float, azimuth: float) -> np.ndarray:
    """A camera position `distance` from `target`, `elevation` above the table and `azimuth`
    about the vertical, measured from the +x axis towards -z (radians)."""
    target = np.asarray(target, dtype=float)
    ground = np.array([np.cos(azimuth), 0.0, -np.sin(azimuth)])
    return target + distance * (np.cos(elevation) * ground + np.array([0.0, np.sin(elevation), 0.0]))


def _mouse_cameras(width: int, height: int) -> list[Camera]:
    # About 60 degrees to the table (the paper used ~45), in front of the hand on the thumb
    # side. From there a lifted index finger turns across the view, the palm hides no finger
    # base, and thumb, index and little finger stay apart. The camera is framed on the
    # whole workspace: every state within the limits stays in view. Chosen by tracking
    # accuracy over several motions (RESULTS.md, "Choosing the mouse camera").
    target = np.array([0.05, 0.02, -0.05])
    eye = orbit_eye(target, 0.33, np.radians(60), np.radians(70))
    return [Camera.look_at("mouse_cam", eye, target, width=width, height=height, fovy=np.radians(42))]


def _full_mono_cameras(width: int, height: int) -> list[Camera]:
    # High above the fingertips (elevation 80 degrees, a little to the thumb side of the
    # fingers' direction). No single view sees the flexion planes face-on without making the
    # fingers overlap, so flexion shows here as foreshortening and depth; from above the
    # fingers stay apart, the palm hides no finger base and the perspective is strong. The
    # target and distance frame the hand over its test motions with a 30 px border at
    # 640x480. Chosen from 60+ poses, tracking up to 24 motions from each (RESULTS.md,
    # "Choosing the full-hand cameras").
    target = np.array([0.055, 0.10, -0.035])
    eye = orbit_eye(target, 0.375, np.radians(80), np.radians(10))
    return [Camera.look_at("mono_cam", eye, target, width=width, height=height, fovy=np.radians(45))]


def _full_stereo_cameras(width: int, height: int) -> list[Camera]:
    # Two orthographic cameras, as in the paper's earlier two-camera result: one above the
    # back of the hand, one low in front of the fingertips, so flexion shows in at least one view and
    # the fingers stay apart in both.
    target = np.array([0.05, 0.10, -0.03])  # the centre of the hand over its test motions
    view = 0.28
    top = orbit_eye(target, 0.6, np.radians(80), np.radians(-150))
    side = orbit_eye(target, 0.6, np.radians(35), np.radians(-10))
    return [
        Camera.look_at("top_cam", top, target, width=width, height=height,
                       projection="orthographic", view_height=view),
        Camera.look_at("side_cam", side, target, width=width, height=height,
                       projection="orthographic", view_height=view),
    ]


# The mouse rig drives a real-time interface: coarser profiles (8 normals a link, 31 samples
# each) run 20% faster at the same accuracy there, while the full hand's short, edge-on links
# need the finer defaults (README, "Tracker settings per rig"). The 3D mouse reads its cursor
# from the palm and the index finger: those decide `lost` (below confidence 0.7); the thumb's and little finger's
# confidence is reported per finger (the buttons read it). A frame whose index verifies below 0.95 is polished by
# more passes (random actions at 30 Hz: 82.4% -> 87.0% of steps within 2 mm, RESULTS.md). Its users move fast (people's
# pointing peaks at 0.5-1.5 m/s), so its search widens with the predicted image motion and
# takes the edge-pair test there and where links overlap (RESULTS.md, "Fast motion"); the full
# hand's fingers lie side by side about a finger's width apart, where a widened search takes
# the neighbour's edges, so the full-hand rigs keep the default fixed search.
# Its palm lies on the table and the camera looks at it from the fingers' side, so the palm
# hides no finger (none but the proximal links in 3,000 random mouse states): the full hand's
# test for links behind the palm (`OcclusionConfig.behind_palm`) is off, it cost 5% of a frame.
# The mask of interpenetrating fingers (`OcclusionConfig.interpenetrating`), with that of bent
# fingers (`neighbours`, off on every rig) changed none of six smooth motions' errors by more
# than 0.01 mm or 0.04 deg and cost 9-12% of its fit: off (its real-time loop misses its frame
# rate target already).
# The search's silhouettes hardly tell the index's distal flexion and the edge fit does not
# move it far: a search that has not fully verified a hand never found (`q0=None`), or that
# found nothing accepted for a lost estimate, tries the index's flexions at their limits; one
# for a hand never found and not accepted then nudges the index (`AcquireConfig.limit_fingers`,
# `nudge_fingers`; RESULTS.md, "The mouse rig's bars"). Clean frames cost the same.
# Its tips are stepped back one measured radius from their boundaries, not the model's
# (`FeatureConfig.tip_measured_radius`): the shading bias of a tip's single edge is what the one
# view traded against the index's flexions; (c) then holds 19 on every one of 62 pose sets (on 7
# held-out sets 137 of 140 poses against 140: search noise, the fit from the truth gains there).
# Their boundaries are expected where the tips' spheres' images end, stretched off the camera's
# axis, not one projected radius out (`FeatureConfig.tip_sphere_extent`): a tip near the image's
# side measured long was traded against the palm's turn (seed 226's return held 2 mm off).
# Where the index crosses the little finger, a link with one boundary hidden, or against the
# finger it crosses, is measured from its other boundary (`FeatureConfig.one_sided_links`), half
# the link's measured width inward (`one_sided_measured_width`: a shaded link's edges lie inside
# its silhouette; one return in view was held 2.7 mm off from the truth without it). No edge pair
# where a boundary lies in the joined link's image (`joined_union`) mends another such return but
# held a calibrated large hand's return 3.5 mm off, verified, so it is off (RESULTS.md, "The
# mouse rig's bars").
# The index's rounded tip is judged on its own (`VerifyConfig.min_cap_samples`): under a small
# object over the fingertip the fit ends the finger short and lifts its tip 10-24 mm, while the
# distal link's sides stay supported (RESULTS.md, "A covered fingertip, session 21").
MOUSE_ACQUIRE = AcquireConfig(limit_fingers=("index",), nudge_fingers=("index",))
MOUSE_TRACKER = TrackerConfig(features=FeatureConfig(samples_per_link=8, profile_points=31, motion_margin=2.5,
                                                     pairs_where_overlapping=True, tip_measured_radius=True,
                                                     tip_sphere_extent=True, one_sided_links=True,
                                                     one_sided_measured_width=True),
                              verify=VerifyConfig(decisive_fingers=("index",), lost_below=0.7, min_cap_samples=3),
                              polish_below=0.95,
                              # The found frame fitted on until settled: the search's refinements stop
                              # while the index tip's height, which the camera sees weakly, is still
                              # 2-3 mm off (RESULTS.md, "A found hand fitted on until settled").
                              settle_passes=16,
                              # Random actions hold the hand against its limits: a step pushed past
                              # one moves nothing, however far it was proposed (RESULTS.md).
                              stop_on_step_taken=True,
                              # A found index extrapolated from the frozen lost estimate to the
                              # found one overshot 6-8 mm, verified (RESULTS.md).
                              extrapolate_from_lost=False,
                              occlusion=OcclusionConfig(behind_palm=False, interpenetrating=False),
                              acquire=MOUSE_ACQUIRE,
                              # The buttons' fingers: one the fit lost is looked for near its wrong
                              # prediction and never found again (a thumb 0.41 rad off for good after
                              # 20 blank frames), so its button could not be used (RESULTS.md,
                              # "Per-finger confidence, and fingers searched again").
                              refind_fingers=("thumb", "little"),
                              # An index over its little finger has neither its distal link nor its
                              # tip measured: its distal flexion, unobserved, is searched when the
                              # index verifies below the polish (RESULTS.md, "The mouse rig's bars").
                              search_unobserved=True,
                              # A step the index's thin features carry off what the image verified:
                              # the fit lost gives way to its verified prediction (RESULTS.md).
                              keep_verified_prediction=True,
                              # A step after fast motion stopped once it moved no feature by 3 px
                              # was still moving: the index's flexions or the palm turn traded,
                              # 5-11 mm off and verified 0.9-1.0. A refined frame is measured again
                              # until its step moves no feature by 0.5 px, at most 6 extra passes
                              # (slow frames take none; RESULTS.md, "The mouse on fresh seeds").
                              max_refinements=6, refine_settled=0.5)

# The full hand's free palm may be turned any way: its search tries orientations over all 3-D
# rotations, the fingers' curls on a grid, fits the predicted contour to the blob's outline and
# ranks by overlap; from the next frame on, its best result so far has its fingers chosen by the
# image's edges, 3 other flexions and abductions of each finger; an unaccepted best result has
# each finger grafted from the verified state of its palm that supports it best, then its
# index (the finger the interface reads) nudged by 0.2 rad in each state; and the next
# two searches of a run that never found the hand build the next 4 orientations each, ranked
# with the fingers curled to 0.4 and then 0.8 of their range; a result still not accepted has
# each poorly supported finger set to the fingertips the two views agree on (`tip_search`)
# (`tracker.acquire`; RESULTS.md, "Confidence and re-acquisition").
# The hand back in view away from the lost estimate is searched from every round's ranking at
# once (`far_every_ranking`): the lost estimate tells nothing of its orientation. Alone it
# flagged 5.1% of the pools' good frames (bar 5%): a recovered pool case has a thumb the per-frame
# fit pulls 4-20 mm off even from the true state, which `keep_verified_last` below mends.
# A hand never found whose search leaves a finger poorly supported has that finger searched on
# its own, the palm held, coarse to fine (`support_search`): a grid by the silhouette's contour,
# that finger's contour fit, a climb of its verified support (the edge fit cannot move a finger
# whose features it does not find).
FULL_ACQUIRE = AcquireConfig(rotation_directions=30, rotation_rolls=10, rotation_candidates=4, hypotheses=2,
                             curl_grid=4, fine_grid=5, contour_steps=30, rank_by_overlap=True, finger_choices=3,
                             choice_abductions=3, graft_fingers=True, explore_rounds=3,
                             explore_curls=(0.4, 0.8), nudge_fingers=("index",), tip_search=True,
                             far_every_ranking=True, support_search=True)

# The full hand's palm box is seen against the table with no forearm: its silhouette edges are
# occluding edges, fitted as line features beside the links' (`TrackerConfig.palm_edge_weight`;
# the fingers' bases alone left a pixel of feature error moving the palm 0.5-3.7 mm). The weights
# (1 for the two views, 2 for the one) held the most random static poses from the truth and
# tracked the smooth motions best (RESULTS.md, "The palm's outline in the fit"). The mouse's palm
# lies on the table under its fingers, which pin it already (palm RMS <= 0.56 mm): it keeps the
# paper's features.
STEREO_PALM_EDGES = 1.0
MONO_PALM_EDGES = 2.0

# Two views hold the fit's fingertip under an object of the hand's grey over it, so there the
# fingertip's outline that the object covers is not asked for (`VerifyConfig.covered_distal_excused`;
# RESULTS.md, "Confidence and re-acquisition"); one view's fit can follow the object's edge, and
# the one-camera rigs keep asking for it. A thumb seen by one line in one view, that line tilted
# by its own distal link's outline, is carried 8-12 mm off by one step even from the true state:
# a fit verified lost gives way to the last estimate where the image still verifies that
# (`TrackerConfig.keep_verified_last`; one view verifies estimates far off in depth, so not on
# full-mono; RESULTS.md, "The full-hand rigs' bars").
STEREO_TRACKER = TrackerConfig(acquire=FULL_ACQUIRE, verify=VerifyConfig(covered_distal_excused=True),
                               palm_edge_weight=STEREO_PALM_EDGES, keep_verified_last=True)

# The one full-hand view sees flexion mostly as foreshortening and depth: the change of each
# link's image width along it (its slope in depth, under perspective) is measured too
# (`TrackerConfig.width_weight`; RESULTS.md, "Tracker accuracy"). Its fit falls under the lost
# threshold on some clean frames by a pixel or two, which more passes of the same fit mend:
# the search keeps the continued fit once it verifies (`AcquireConfig.keep_verified_start`).
# The whole-rotation search does not help the one view: with the palm's outline in the fit,
# which holds 13 of 20 random poses from the truth on each of pose seeds 2024 and 7, it finds 0
# and 1 of them from no start state (30 orientations' fingers searched: 1 and 2), against 0 and
# 0, at 15x (40x) the CPU of a searched frame. Its one silhouette of a hand with flat fingers
# does not tell the palm's rotation (the true one ranks 4th-84th of 301 orientations by overlap,
# RESULTS.md), so it keeps the original search.
# The mask of interpenetrating fingers (`OcclusionConfig.interpenetrating`) is off in the one
# view: its fit is limited by what one view cannot see (depth, flexion as foreshortening), not
# by those lines. Measured with it and the mask of bent fingers (`neighbours`): 62 rather than 59 of
# 100 random static poses held from the truth (pose seeds 2024, 7, 101, 202, 303), within the
# noise of the draws; smooth and wider motions unchanged (joints within 0.01 deg); 4% more
# CPU per fit; and after 20 blank frames (bad-frame seed 0) the search took 9 frames rather
# than 6 to find the hand.
# The tips stay one model radius back from their boundaries (the mouse's measured radius,
# `FeatureConfig.tip_measured_radius`, is off here): this view's measured widths do not show
# the shading's shortfall (at the true pose, its median per finger -0.12 to +0.09 px, against
# +0.15 to +0.24 on the mouse, spread over ~0.8 px), so stepping back by them adds noise, not a
# correction. Measured with it: after 20 blank frames 8, 0, 9, 0 frames to recover (seeds 0-3)
# rather than 6, 4, 3, 0; the smooth motion's mean tip error 1.32 rather than 1.12 mm.
MONO_TRACKER = TrackerConfig(width_weight=1.0, acquire=AcquireConfig(keep_verified_start=True),
                             palm_edge_weight=MONO_PALM_EDGES,
                             occlusion=OcclusionConfig(interpenetrating=False))

# Native image sizes: the mouse rig's real-time loop renders 320x240; the full hand's
# fingers are only ~12 px wide there, and at 640x480 both full-hand rigs track more
# accurately (stereo 1.5x; RESULTS.md, "Choosing the full-hand cameras").
RigSpec = tuple[Callable[[], HandModel], Callable[[int, int], list[Camera]], TrackerConfig, tuple[int, int],
                CalibrationConfig]
# Calibration per rig: the mouse camera sees the index finger's bends, so each of its links
# is fitted (the little finger and thumb never bend: each is one rigid group). The full-hand
# cameras see the fingers' flexion planes nearly edge-on (RESULTS.md, "Choosing the full-hand
# cameras"): a finger's links look collinear, where one ends and the next begins is hardly
# measured and the sub-pixel biases of the features decide it (per-link fits of the nominal
# hand came out 2-8% RMS off), so each finger's length is fitted as one, split in the
# proportional model's ratios (README, "Hands of real sizes").
_FULL_CALIBRATION = CalibrationConfig(groups="fingers")
_RIGS: dict[str, RigSpec] = {
    "mouse": (HandModel.mouse, _mouse_cameras, MOUSE_TRACKER, (320, 240), CalibrationConfig(tracker=MOUSE_TRACKER)),
    "full-mono": (HandModel.full, _full_mono_cameras, MONO_TRACKER, (640, 480), _FULL_CALIBRATION),
    "full-stereo": (HandModel.full, _full_stereo_cameras, STEREO_TRACKER, (640, 480), _FULL_CALIBRATION),
}


@dataclass
class Rig:
    """A hand model, its cameras, and a headless renderer of grey images."""

    name: str
    """One of RIG_NAMES."""
    model: HandModel
    """The hand model the cameras see."""
    cameras: list[Camera]
    """Calibrated cameras; `render` returns one image per camera, in this order."""
    tracker_config: TrackerConfig = field(default_factory=TrackerConfig)
    """The tracker settings recommended for this rig (`Tracker(..., rig.tracker_config)`)."""
    calibration_config: CalibrationConfig = field(default_factory=CalibrationConfig)
    """The calibration settings recommended for this rig (`calibrate(..., rig.calibration_config)`)."""
    noise_sigma: float = 0.0
    """Gaussian sensor noise (grey levels)."""
    seed: int | None = None
    """Seed of the sensor noise."""
    _renderer: object | None = field(default=None, repr=False)

    @property
    def renderer(self):  # -> HandRenderer; imported lazily so the tracker-only path needs no GL
        if self._renderer is None:
            from digiteyes_env.render import HandRenderer

            self._renderer = HandRenderer(self.model, self.cameras, noise_sigma=self.noise_sigma, seed=self.seed)
        return self._renderer

    def render(self, q: np.ndarray) -> list[np.ndarray]:
        """Grey uint8 images (height, width), one per camera, of the hand at state q.

        q is validated (ValueError for a wrong length or NaN) and clipped to the limits."""
        return self.renderer.render(q)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()


def native_size(name: str) -> tuple[int, int]:
    """The image size (width, height) rig `name` renders by default: 320x240 for "mouse",
    640x480 for the full-hand rigs."""
    if not isinstance(name, str) or name not in _RIGS:  # a list raised "unhashable type"
        raise ValueError(f"unknown rig {name!r}; choose one of {RIG_NAMES}")
    return _RIGS[name][3]  # (width, height)


def rig(name: str, *, width: int | None = None, height: int | None = None, noise_sigma: float = 0.0,
        seed: int | None = None, model: HandModel | None = None) -> Rig:
    """The rig `name` ("mouse", "full-mono" or "full-stereo"), rendering images of
    `width` x `height` pixels (give both, or neither for the rig's `native_size`).

    model : the hand the rig renders (its MJCF is generated from it), e.g.
        ``HandModel.mouse(shape=HandShape(hand_length=0.2))``; the cameras stay the rig's.
        It must be the rig's kind of hand (the mouse hand for "mouse", the full hand
        otherwise). Default: the preset of nominal shape."""
    native = native_size(name)
    if (width is None) != (height is None):
        raise ValueError(f"image size: give both width and height, or neither for the native {native[0]}x{native[1]}; "
                         f"got width={width!r}, height={height!r}")
    if width is None:
        width, height = native
    if not (isinstance(width, int | np.integer) and isinstance(height, int | np.integer)) or width < 16 or height < 16:
        raise ValueError(f"image size must be integers of at least 16x16 pixels, got {width!r}x{height!r}")
    make_model, make_cameras, tracker_config, _, calibration_config = _RIGS[name]
    if model is None:
        model = make_model()
    elif not isinstance(model, HandModel) or model.palm != make_model().palm:
        kind = "the mouse hand (HandModel.mouse)" if name == "mouse" else "the full hand (HandModel.full)"
        raise ValueError(f"rig {name!r} renders {kind}; got "
                         f"{model.name if isinstance(model, HandModel) else type(model).__name__!r}")
    return Rig(name=name, model=model, cameras=make_cameras(int(width), int(height)),
               tracker_config=tracker_config, calibration_config=calibration_config,
               noise_sigma=checks.number("noise_sigma", noise_sigma, minimum=0, unit="grey levels"),
               seed=checks.seed("seed", seed))


def asset_path(name: str) -> str:
    """Path of the shipped MJCF scene of rig `name` (cameras of its native size), for
    MuJoCo's viewer."""
    from importlib.resources import files

    if name not in _RIGS:
        raise ValueError(f"unknown rig {name!r}; choose one of {RIG_NAMES}")
    return str(files("digiteyes_env") / "assets" / f"{name}.xml")


def write_assets() -> list[str]:
    """Regenerate the shipped MJCF scenes from the hand models and the rigs' cameras (run after a change
    to either; `tests/test_mjcf_render.py` checks they are current)."""
    from digiteyes_env.mjcf import hand_mjcf

    paths = []
    for name in RIG_NAMES:
        r = rig(name)
        path = asset_path(name)
        with open(path, "w") as f:
            f.write(hand_mjcf(r.model, r.cameras))
        paths.append(path)
    return paths
