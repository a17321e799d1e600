"""3D pointing after ISO 9241-411 (multi-directional, serial trials), extended to 3D.

Each trial shows one spherical target at a condition's distance from where the cursor is
when the trial starts, in a random 3D direction, wholly inside the workspace. The trial ends
with a selection (rising edge of the select button): a hit when the cursor is inside the
target sphere, else a miss; or with a timeout after ``max_trial_time`` (logged as a timeout,
counted as a miss). The next trial starts at once from the current cursor. The trial records
hold what a Fitts analysis needs (`tasks.metrics.fitts_analysis`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tasks.base import SELECT, TaskStep, as_buttons, as_cursor, check_time
from tasks.workspace import DEFAULT_WORKSPACE, Workspace

CONDITION_ORDERS = ("balanced", "random")

TRIAL_FIELDS = (
    "index",
    "condition",
    "distance",
    "radius",
    "start",
    "target",
    "target_distance",
    "target_clipped",
    "selection",
    "movement_time",
    "hit",
    "timeout",
    "t_start",
    "t_end",
)
"""Keys of a pointing trial record, in order:

index (int), condition ((distance, radius) nominal, m), distance (nominal D, m), radius (m),
start (cursor at trial start, (3,)), target (target centre, (3,)), target_distance
(|target - start|, m; equals D unless target_clipped), target_clipped (bool, see
`PointingTask`), selection (cursor at the selection or timeout, (3,)), movement_time
(t_end - t_start, s), hit (bool), timeout (bool), t_start and t_end (s).
"""


@dataclass(frozen=True)
class PointingConfig:
    """Settings of the 3D pointing task (metres, seconds)."""

    distances: tuple[float, ...] = (0.06, 0.12, 0.24)
    """Nominal target distances D (m), from the trial's start cursor to the target centre."""
    radii: tuple[float, ...] = (0.01, 0.02, 0.04)
    """Target sphere radii (m); the nominal width of Fitts' law is W = 2 · radius."""
    trials_per_episode: int = 18
    """Trials in one episode; the episode is done after the last one."""
    condition_order: str = "balanced"
    """"balanced": conditions (every distance × radius) in shuffled blocks, each condition once
    per block; "random": each trial's condition drawn uniformly and independently."""
    max_trial_time: float = 5.0
    """A trial without a selection ends as a timeout after this long (s)."""
    workspace: Workspace = DEFAULT_WORKSPACE
    """The cursor box; every target sphere lies inside it."""
    progress_weight: float = 10.0
    """Reward per metre of decrease of the cursor-to-target-centre distance ("progress")."""
    hit_weight: float = 1.0
    """Reward for a hit ("hit")."""
    miss_weight: float = 1.0
    """Penalty for a miss, and for a timeout unless `timeout_weight` is set ("miss" is minus this)."""
    timeout_weight: float | None = None
    """Penalty for a timeout ("miss" is minus this; None: `miss_weight`). Dearer than a miss,
    it keeps a learner that cannot yet hit from waiting for the timeout: discounted, a
    penalty later costs less than one now."""
    time_weight: float = 0.1
    """Penalty per second ("time" is minus this times the time since the previous step, for
    every step of an unfinished episode: the same cost per second at any control rate)."""
    closing_weight: float = 0.0
    """Reward per e-fold decrease of the distance to the target centre ("closing"; 0: none):
    progress on the target's own scale, so homing in from 2 to 1 cm earns as much as closing
    from 24 to 12 cm, where the metric "progress" gives the last centimetres almost nothing.
    Over a trial (without `progress_across_trials`) it sums to closing_weight ·
    ln(max(D, f) / max(final distance, f)), f = `closing_floor` radii: a graded reward for
    ending near the centre. A shaping for learned users (`agents.learned.LEARNING_TASK`); it
    names no movement time."""
    closing_floor: float = 0.5
    """Distance, in target radii, below which "closing" pays no more (a finite reward, and
    no reward for trembling about the centre)."""
    progress_across_trials: bool = False
    """Measure "progress" and "closing" as the change of one potential (minus the weighted
    distance, and its log) over the whole episode: the first step of a trial pays for the
    jump from the last trial's final distance to the new target's. Over an episode they then
    sum to the change between its first and last distances, so no trial earns anything but its
    hit or miss and its time (Ng, Harada & Russell 1999, ICML: potential-based shaping keeps
    the best policy), and ending trials sooner, hit or not, is not paid for with the next
    target's progress. False: each trial's progress counts from its own start."""
    direction_samples: int = 1024
    """Random directions tried, at once, when placing a target (see `PointingTask`)."""

    def __post_init__(self) -> None:
        if not self.distances or any(not 0 < d < np.inf for d in self.distances):
            raise ValueError(f"distances must be a non-empty tuple of positive metres, got {self.distances!r}")
        if not self.radii or any(not 0 < r < np.inf for r in self.radii):
            raise ValueError(f"radii must be a non-empty tuple of positive metres, got {self.radii!r}")
        if 2 * max(self.radii) > float(np.min(self.workspace.size)):
            raise ValueError(f"a target of radius {max(self.radii)} m does not fit the workspace {self.workspace}")
        if self.trials_per_episode < 1:
            raise ValueError(f"trials_per_episode must be >= 1, got {self.trials_per_episode}")
        if self.condition_order not in CONDITION_ORDERS:
            raise ValueError(f"condition_order must be one of {CONDITION_ORDERS}, got {self.condition_order!r}")
        if not self.max_trial_time > 0:
            raise ValueError(f"max_trial_time must be > 0 s, got {self.max_trial_time}")
        if self.timeout_weight is not None and self.timeout_weight < 0:
            raise ValueError(f"timeout_weight must be >= 0 or None, got {self.timeout_weight}")
        if self.closing_weight < 0 or not self.closing_floor > 0:
            raise ValueError(f"closing_weight must be >= 0 and closing_floor > 0, got {self.closing_weight}, "
                             f"{self.closing_floor}")
        if self.direction_samples < 1:
            raise ValueError(f"direction_samples must be >= 1, got {self.direction_samples}")

    @property
    def conditions(self) -> tuple[tuple[float, float], ...]:
        """Every (distance, radius) pair, distances outer."""
        return tuple((float(d), float(r)) for d in self.distances for r in self.radii)


@dataclass
class _Trial:
    """The running trial."""

    index: int
    distance: float
    radius: float
    start: np.ndarray
    target: np.ndarray
    clipped: bool
    t_start: float
    previous_distance: float = field(default=0.0)
    previous_floor: float = field(default=1.0)
    """The "closing" floor (m) of the target `previous_distance` was measured to."""


class PointingTask:
    """ISO 9241-411 style 3D pointing: serial trials, each ended by a selection or a timeout.

    Targets: a trial of condition (D, r) starting at cursor s gets the centre c = s + D·u, u
    drawn uniformly on the unit sphere among ``direction_samples`` candidates, the first one
    whose sphere (c, r) lies wholly inside the workspace. Fallback when no candidate fits
    (only when no such sphere exists, e.g. the cursor outside the workspace or in one of its
    corners): the candidate nearest the allowed region, clamped into it (``target_clipped``
    is then True and ``target_distance`` differs from D).

    Selections: the rising edge of the select button (button 0 pressed now, not at the
    previous step; at ``reset`` the buttons count as released unless given). A selection at
    the same step as the time limit wins over the timeout. A press begun before the running
    trial started (``press_onset`` earlier than the trial's start, e.g. the lagged press of a
    click meant for a trial that timed out) never selects: it has to be released and pressed
    again.

    Reward terms (every step, same keys): "progress" = progress_weight · (distance to the
    target centre at the previous step - distance now), measured to the trial's own target
    (so over a trial it sums to progress_weight · (target_distance - final distance));
    "closing" = closing_weight · ln(max(previous distance, f) / max(distance now, f)), f =
    closing_floor · radius (0 by default; with `progress_across_trials` both count from the
    previous step's distance and floor, the last trial's at a trial's first step);
    "hit" = +hit_weight on a hit; "miss" = -miss_weight on a miss, -timeout_weight (default
    miss_weight) on a timeout;
    "time" = -time_weight · (t - previous t). After the episode is done, steps return all terms
    0 and done=True.
    """

    observation_names: tuple[str, ...] = ("target_x", "target_y", "target_z", "target_radius", "trial_time")
    """Names of the `observation` entries: target centre (m), target radius (m), time in trial (s)."""

    def __init__(self, config: PointingConfig | None = None) -> None:
        self.config = config if config is not None else PointingConfig()
        self._rng: np.random.Generator | None = None
        self._conditions: list[tuple[float, float]] = []
        self._trial: _Trial | None = None
        self._records: list[dict[str, Any]] = []
        self._buttons = np.zeros(2, dtype=bool)
        self._t = 0.0
        self._done = False

    # ------------------------------------------------------------------ episode
    def reset(
        self, cursor: np.ndarray, rng: np.random.Generator, t: float = 0.0, *, buttons: np.ndarray | None = None
    ) -> None:
        """Start a new episode and its trial 0 from ``cursor`` (3,) at time ``t`` (s).

        ``rng`` is kept and drawn from for the condition order now and each trial's target.
        ``buttons`` (2,): the button states at reset (default all released).
        """
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator (np.random.default_rng(seed)), got {type(rng)}")
        cursor = as_cursor(cursor)
        self._rng = rng
        self._t = check_time(t, -np.inf)
        self._buttons = as_buttons(buttons)
        self._conditions = self._draw_conditions(rng)
        self._records = []
        self._done = False
        self._start_trial(0, cursor, self._t)

    def step(self, cursor: np.ndarray, buttons: np.ndarray, t: float, press_onset: float | None = None) -> TaskStep:
        """Advance to time t (s): cursor (3,), buttons bool (2,); ``press_onset``: when the
        press now shown on the select button began (s; None: at t)."""
        if self._trial is None:
            raise RuntimeError("call reset(cursor, rng) before step()")
        cursor = as_cursor(cursor)
        pressed = as_buttons(buttons)
        t = check_time(t, self._t)
        onset = t if press_onset is None else float(press_onset)
        selected = bool(pressed[SELECT] and not self._buttons[SELECT]) and onset >= self._trial.t_start
        self._buttons = pressed
        elapsed, self._t = t - self._t, t
        terms = {"progress": 0.0, "closing": 0.0, "hit": 0.0, "miss": 0.0, "time": 0.0}
        if self._done:
            return TaskStep(reward_terms=terms, trial=None, done=True)

        trial = self._trial
        offset = cursor - trial.target
        distance = math.sqrt(offset @ offset)  # math.sqrt and np.sqrt both round exactly
        terms["progress"] = self.config.progress_weight * (trial.previous_distance - distance)
        floor = self.config.closing_floor * trial.radius
        if self.config.closing_weight > 0:
            before = np.log(max(trial.previous_distance, trial.previous_floor) / trial.previous_floor)
            terms["closing"] = self.config.closing_weight * float(before - np.log(max(distance, floor) / floor))
        trial.previous_distance, trial.previous_floor = distance, floor
        terms["time"] = -self.config.time_weight * elapsed

        timeout = not selected and t - trial.t_start >= self.config.max_trial_time
        record = None
        if selected or timeout:
            hit = selected and distance <= trial.radius
            if hit:
                terms["hit"] = self.config.hit_weight
            else:
                late = timeout and self.config.timeout_weight is not None
                terms["miss"] = -(self.config.timeout_weight if late else self.config.miss_weight)
            record = self._record(trial, cursor, t, hit=hit, timeout=timeout)
            self._records.append(record)
            if trial.index + 1 >= self.config.trials_per_episode:
                self._done = True
            else:
                self._start_trial(trial.index + 1, cursor, t)
        return TaskStep(reward_terms=terms, trial=record, done=self._done)

    # ------------------------------------------------------------------ what the env reads
    def observation(self) -> np.ndarray:
        """[target centre (3,), target radius, time in trial] (m, m, s); shape (5,)."""
        if self._trial is None:
            raise RuntimeError("call reset(cursor, rng) before observation()")
        trial = self._trial
        return np.concatenate([trial.target, [trial.radius, self._t - trial.t_start]])

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lowest and highest values of `observation()`, each shape (5,)."""
        ws = self.config.workspace
        low = np.array([*ws.low, 0.0, 0.0])
        high = np.array([*ws.high, max(self.config.radii), self.config.max_trial_time])
        return low, high

    def view(self) -> dict[str, Any]:
        """What the display draws: the active target (none once the episode is done)."""
        if self._trial is None:
            return {"targets": []}
        targets = []
        if not self._done:
            targets.append(
                {"name": "target", "centre": self._trial.target.copy(), "radius": self._trial.radius, "state": "active"}
            )
        return {"targets": targets, "trial": self._trial.index, "n_trials": self.config.trials_per_episode}

    @property
    def trials(self) -> list[dict[str, Any]]:
        """Records (see `TRIAL_FIELDS`) of the trials finished in this episode, in order."""
        return list(self._records)

    @property
    def done(self) -> bool:
        """Whether every trial of the episode has finished."""
        return self._done

    @property
    def trial_index(self) -> int:
        """Index of the running trial (of the last one once done)."""
        return -1 if self._trial is None else self._trial.index

    @property
    def target(self) -> np.ndarray:
        """Centre (3,) of the running trial's target."""
        if self._trial is None:
            raise RuntimeError("call reset(cursor, rng) first")
        return self._trial.target.copy()

    # ------------------------------------------------------------------ internals
    def _draw_conditions(self, rng: np.random.Generator) -> list[tuple[float, float]]:
        conditions = self.config.conditions
        n = self.config.trials_per_episode
        if self.config.condition_order == "random":
            return [conditions[i] for i in rng.integers(len(conditions), size=n)]
        order: list[tuple[float, float]] = []
        while len(order) < n:
            order.extend(conditions[i] for i in rng.permutation(len(conditions)))
        return order[:n]

    def _start_trial(self, index: int, cursor: np.ndarray, t: float) -> None:
        distance, radius = self._conditions[index]
        target, clipped = self._place_target(cursor, distance, radius)
        last = self._trial if index > 0 and self.config.progress_across_trials else None
        self._trial = _Trial(
            index=index,
            distance=distance,
            radius=radius,
            start=cursor.copy(),
            target=target,
            clipped=clipped,
            t_start=t,
            previous_distance=float(np.linalg.norm(target - cursor)) if last is None else last.previous_distance,
            previous_floor=self.config.closing_floor * radius if last is None else last.previous_floor,
        )

    def _place_target(self, start: np.ndarray, distance: float, radius: float) -> tuple[np.ndarray, bool]:
        assert self._rng is not None
        ws = self.config.workspace
        u = self._rng.standard_normal((self.config.direction_samples, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        centres = start + distance * u
        fits = ws.contains(centres, margin=radius)
        if np.any(fits):
            return centres[int(np.argmax(fits))], False
        clamped = ws.clip(centres, margin=radius)
        nearest = int(np.argmin(np.linalg.norm(centres - clamped, axis=1)))
        return clamped[nearest], True

    @staticmethod
    def _record(trial: _Trial, cursor: np.ndarray, t: float, *, hit: bool, timeout: bool) -> dict[str, Any]:
        return {
            "index": trial.index,
            "condition": (trial.distance, trial.radius),
            "distance": trial.distance,
            "radius": trial.radius,
            "start": trial.start.copy(),
            "target": trial.target.copy(),
            "target_distance": float(np.linalg.norm(trial.target - trial.start)),
            "target_clipped": trial.clipped,
            "selection": cursor.copy(),
            "movement_time": t - trial.t_start,
            "hit": bool(hit),
            "timeout": bool(timeout),
            "t_start": trial.t_start,
            "t_end": t,
        }
