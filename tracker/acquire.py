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
but not that well, becomes the estimate while the frame stays lost.
Generic over hand models and cameras; on the full hand (27 DOF) the finger grid is skipped
and the search is weaker (README).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from tracker.camera import Camera
from tracker.hand_model import HandModel
from tracker.rotations import matrix_from_quaternion, quaternion_from_matrix, rot_y
from tracker.verify import Verification

Refine = Callable[[np.ndarray, float | None], tuple[np.ndarray, Verification | None]]
"""`Acquirer.search`'s refinement: (start state, confidence enough to stop, or None: refined
to convergence) -> (refined state, its verification or None)."""

RECENT_SILHOUETTES = 8
"""Silhouettes kept by `Acquirer.silhouettes` for states asked for again (and posed hands
kept in the palm frame per finger state, `Acquirer._draw_all`)."""


@dataclass(frozen=True)
class AcquireConfig:
    """Settings of the global search (pixels of the full-resolution image unless stated)."""

    min_contrast: float = 40.0
    """The two Otsu classes must differ by at least this (grey levels) for an image to hold a hand."""
    area_range: tuple[float, float] = (0.25, 4.0)
    """The blob's area must be within these multiples of the start state's predicted
    silhouette area (a speck or a flood is no hand)."""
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
    that overlaps the blob, and which mostly loses such frames by a pixel or two (README,
    "Confidence and re-acquisition"); off for the mouse, whose finger grid finds better
    states after fast motion (random actions at 30 Hz: 8 more frames > 5 mm off unflagged
    with it on)."""

    def __post_init__(self) -> None:
        if self.hypotheses < 1 or self.refine_passes < 1 or self.finger_grid < 2 or self.palm_iterations < 1:
            raise ValueError(f"AcquireConfig needs hypotheses, refine_passes, palm_iterations >= 1 and "
                             f"finger_grid >= 2, got {self}")
        if not (0.0 <= self.accept_above <= 1.0 and 0.0 <= self.start_overlap <= 1.0):
            raise ValueError(f"accept_above and start_overlap must be in [0, 1], got {self}")


@dataclass
class Blob:
    """The hand's blob in one image (half resolution)."""

    mask: np.ndarray
    """uint8 (h, w) 0/1 at half resolution."""
    moments: np.ndarray
    """Centroid u, v (full-resolution pixels), principal angle (rad), area (full-resolution pixels²)."""
    area: int
    """Pixels of `mask` (half resolution)."""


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
        self.polarity = polarity
        self._palm_corners = model.palm_box
        self._buffers = [np.zeros(((c.height + 1) // 2, (c.width + 1) // 2), np.uint8) for c in self.cameras]
        # Per camera: rotation (transposed) and translation to the camera frame, focal scales,
        # principal point, and each link's radius in half-scale pixels at unit depth (a
        # perspective camera's is divided by the link's depth).
        self._projection = [(c.cam_from_world[:3, :3].T.copy(), c.cam_from_world[:3, 3].copy(),
                             np.array([c.alpha_u, c.alpha_v]), np.array([c.u0, c.v0]),
                             model.link_radius * c.alpha_u * (0.5 if c.is_perspective else 1.0))
                            for c in self.cameras]
        self._recent: dict[bytes, list[np.ndarray]] = {}
        self._n_palm = 3 if model.palm == "table" else 7  # the palm's states come first
        self._in_palm: dict[bytes, np.ndarray] = {}
        self._start_area = [float(sil.sum()) * 4 for sil in self.silhouettes(model.start_state())]
        self._finger_values = self._finger_grid()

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

    def _draw(self, points: np.ndarray, camera: int) -> np.ndarray:
        """The silhouette of posed world points (link ends, then palm corners) in a camera."""
        n, cam = self.model.n_links, self.cameras[camera]
        rot_t, trans, scale, centre, radius = self._projection[camera]
        in_cam = points @ rot_t + trans
        mask = np.zeros_like(self._buffers[camera])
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
        thickness = np.maximum(np.round(radius), 1).astype(int)  # half the diameter at half scale
        # One cv2.line per link: the same pixels as a two-point open polyline, with less
        # conversion work per call (plain Python ints).
        for (u0, v0, u1, v1), t in zip(fixed[: 2 * n].reshape(n, 4).tolist(), thickness.tolist(), strict=True):
            cv2.line(mask, (u0, v0), (u1, v1), 1, t, cv2.LINE_8, 3)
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
            largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
            mask = (labels == largest).astype(np.uint8)
            mom = moments_of(mask)
            lo, hi = self.config.area_range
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
            idx = np.array([model.state_index(f"{chain.name}_{j.name}") for j in chain.joints if j.actuated])
            if len(idx) == 0 or len(idx) > cfg.max_finger_states:
                continue
            axes = []
            for s in idx:
                lo, hi = model.lower[s], model.upper[s]
                axes.append(np.linspace(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo), cfg.finger_grid))
            grid.append((idx, [np.array(v) for v in itertools.product(*axes)]))
        return grid

    def _iou(self, q: np.ndarray, blobs: list[Blob]) -> float:
        inter = union = 0
        for sil, blob in zip(self.silhouettes(q), blobs, strict=True):
            both = int(np.count_nonzero(sil & blob.mask))
            inter += both
            union += int(np.count_nonzero(sil)) + blob.area - both
        return inter / union if union else 0.0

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

    def hypotheses(self, blobs: list[Blob]) -> Iterator[tuple[float, np.ndarray]]:
        """(silhouette IoU, state) hypotheses from the blobs, lazily, most promising first: the
        palm placed on the blob's centroid from each palm turn, ranked by overlap; for the best
        `hypotheses` of those in turn, the fingers searched, the palm matched again (turn
        included) and everything polished. Lazily, so that a search that accepts an early
        hypothesis pays nothing for the later ones."""
        cfg = self.config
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

    # ------------------------------------------------------------------ search
    def search(self, frames: Sequence[np.ndarray], refine: Refine, verify: Callable[[np.ndarray], Verification],
               start: np.ndarray | None = None, start_enough: float | None = None
               ) -> tuple[np.ndarray, Verification] | None:
        """The first refined state whose verified confidence reaches `accept_above`, else the
        most confident one tried, with its verification; None when the images hold no hand.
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
        model's start state, rarely beat a fit that overlaps the blob)."""
        best: tuple[np.ndarray, Verification] | None = None
        if start is not None and start_enough is not None:
            best = self._refined(start, start_enough, refine, verify)
            if best[1].confidence >= start_enough:
                return best
        blobs = self.segment(frames)
        if blobs is None:
            return None
        first, last = [], []
        if start is not None and best is None:  # near the blob: tried first; far from it (the hand jumped): last
            (first if self._iou(start, blobs) >= self.config.start_overlap else last).append(start)
        for q in itertools.chain(first, (q for _, q in self.hypotheses(blobs)), last):
            found = self._refined(q, None, refine, verify)
            if best is None or found[1].confidence > best[1].confidence:
                best = found
            if best[1].confidence >= self.config.accept_above:
                break
        return best

    @staticmethod
    def _refined(q: np.ndarray, enough: float | None, refine: Refine,
                 verify: Callable[[np.ndarray], Verification]) -> tuple[np.ndarray, Verification]:
        """q refined (`search`'s `refine`) and its verification, asked for only where the
        refinement did not end on one."""
        refined, evidence = refine(q, enough)
        return refined, evidence if evidence is not None else verify(refined)
