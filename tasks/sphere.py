"""The paper's sphere manipulation (section 5, Fig. 3): grab a sphere, carry it into a goal.

A sphere and a goal region (a larger sphere) are placed in the workspace. The user brings
the cursor into the sphere and presses the select button (rising edge while inside) to grab
it; while the button is held the sphere follows the cursor, keeping the offset it had at the
grab. Releasing the button with the sphere in the goal is a success and ends the episode;
releasing it elsewhere drops the sphere, which simply stays where it was released (no
gravity), ready to be grabbed again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from tasks.base import SELECT, TaskStep, as_buttons, as_cursor, check_time
from tasks.rewards import tolerance
from tasks.workspace import DEFAULT_WORKSPACE, Workspace


@dataclass(frozen=True)
class SphereConfig:
    """Settings of the sphere manipulation task (metres, seconds)."""

    sphere_radius: float = 0.03
    """Radius of the sphere to move (m)."""
    goal_radius: float = 0.05
    """Radius of the spherical goal region (m)."""
    whole_sphere_in_goal: bool = False
    """False: success needs the sphere's centre in the goal; True: the whole sphere."""
    workspace: Workspace = DEFAULT_WORKSPACE
    """The cursor box; the sphere (always) and the goal (at placement) lie wholly inside it."""
    min_separation: float = 0.12
    """Smallest distance between the sphere's and the goal's centres at placement (m)."""
    min_cursor_distance: float = 0.06
    """Smallest distance from the cursor at reset to the sphere's centre at placement (m)."""
    placement_samples: int = 1024
    """Random placements tried, at once, at reset (see `SphereTask`)."""
    reach_weight: float = 1.0
    """Weight of "reach": change of closeness of the cursor to the free sphere."""
    reach_margin: float = 0.2
    """Distance (m) beyond the sphere's surface where the reach closeness has fallen to 0.1."""
    carry_weight: float = 1.0
    """Weight of "carry": change of closeness of the sphere to the goal."""
    carry_margin: float = 0.2
    """Distance (m) beyond the goal region where the carry closeness has fallen to 0.1."""
    grab_weight: float = 0.5
    """Reward for each grab ("grab")."""
    drop_weight: float = 0.5
    """Penalty for each release outside the goal ("drop" is minus this; equal to grab_weight,
    a grab-and-drop cycle earns nothing)."""
    success_weight: float = 5.0
    """Reward for releasing the sphere in the goal ("success")."""
    time_weight: float = 0.1
    """Penalty per second ("time" is minus this times the time since the previous step, on
    every step of an unfinished episode: the same cost per second at any control rate)."""

    def __post_init__(self) -> None:
        if not (self.sphere_radius > 0 and self.goal_radius > 0):
            raise ValueError(f"radii must be > 0 m, got sphere {self.sphere_radius}, goal {self.goal_radius}")
        if self.whole_sphere_in_goal and self.goal_radius < self.sphere_radius:
            raise ValueError("whole_sphere_in_goal needs goal_radius >= sphere_radius")
        if 2 * max(self.sphere_radius, self.goal_radius) > float(np.min(self.workspace.size)):
            raise ValueError(f"the sphere or the goal does not fit the workspace {self.workspace}")
        if self.placement_samples < 1:
            raise ValueError(f"placement_samples must be >= 1, got {self.placement_samples}")
        if self.reach_margin <= 0 or self.carry_margin <= 0:
            raise ValueError("reach_margin and carry_margin must be > 0 m")

    @property
    def goal_tolerance(self) -> float:
        """Largest sphere-centre-to-goal-centre distance (m) that counts as in the goal."""
        return self.goal_radius - self.sphere_radius if self.whole_sphere_in_goal else self.goal_radius


class SphereTask:
    """Grab the sphere, carry it into the goal, release it there.

    Placement at ``reset``: ``placement_samples`` (sphere, goal) pairs drawn uniformly, each
    wholly inside the workspace; the first one with the centres at least ``min_separation``
    apart and the sphere at least ``min_cursor_distance`` from the cursor is taken. Fallback
    when none qualifies: the pair that violates those two distances least.

    Each step, in order: a held sphere follows the cursor while the select button stays down
    (centre = cursor + grab offset, clamped so the sphere stays inside the workspace); a held
    sphere whose button is up is released (success in the goal, else a drop); a free sphere is
    grabbed on the select button's rising edge with the cursor inside it (|cursor - centre| <=
    sphere_radius). The little-finger button is not used.

    Reward terms (every step, same keys), shaped as potential differences so that no cycle
    earns reward: with ``tol`` = `tasks.rewards.tolerance` (gaussian, 0.1 at the margin),
    "reach" = reach_weight · Δ tol(|cursor - sphere|, (0, sphere_radius), reach_margin) on
    steps that begin with the sphere free; "carry" = carry_weight · Δ tol(|sphere - goal|,
    (0, goal_tolerance), carry_margin) (non-zero only while the sphere moves, i.e. is held);
    "grab" = +grab_weight per grab; "drop" = -drop_weight per release outside the goal;
    "success" = +success_weight; "time" = -time_weight · (t - previous t). Δ is "this step minus the previous
    step". After success, steps return all terms 0 and done=True.
    """

    observation_names: tuple[str, ...] = ("sphere_x", "sphere_y", "sphere_z", "goal_x", "goal_y", "goal_z", "held")
    """Names of the `observation` entries: sphere centre (m), goal centre (m), held (0 or 1)."""

    def __init__(self, config: SphereConfig | None = None) -> None:
        self.config = config if config is not None else SphereConfig()
        self._ready = False
        self._sphere = np.zeros(3)
        self._goal = np.zeros(3)
        self._offset = np.zeros(3)
        self._held = False
        self._done = False
        self._buttons = np.zeros(2, dtype=bool)
        self._t = 0.0
        self._t_start = 0.0
        self._grabs = 0
        self._drops = 0
        self._reach = 0.0
        self._carry = 0.0
        self._start_sphere = np.zeros(3)

    # ------------------------------------------------------------------ episode
    def reset(
        self, cursor: np.ndarray, rng: np.random.Generator, t: float = 0.0, *, buttons: np.ndarray | None = None
    ) -> None:
        """Place the sphere and the goal for a new episode; cursor (3,) at time ``t`` (s).

        ``buttons`` (2,): the button states at reset (default all released).
        """
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator (np.random.default_rng(seed)), got {type(rng)}")
        cursor = as_cursor(cursor)
        self._t = self._t_start = check_time(t, -np.inf)
        self._buttons = as_buttons(buttons)
        self._sphere, self._goal = self._place(cursor, rng)
        self._start_sphere = self._sphere.copy()
        self._offset = np.zeros(3)
        self._held = False
        self._done = False
        self._grabs = self._drops = 0
        self._reach = self._reach_closeness(cursor)
        self._carry = self._carry_closeness()
        self._ready = True

    def step(self, cursor: np.ndarray, buttons: np.ndarray, t: float, press_onset: float | None = None) -> TaskStep:
        """Advance to time t (s): cursor (3,), buttons bool (2,); ``press_onset`` (when the
        shown press began) is accepted for the common task interface and not needed here."""
        if not self._ready:
            raise RuntimeError("call reset(cursor, rng) before step()")
        cursor = as_cursor(cursor)
        pressed = as_buttons(buttons)
        t = check_time(t, self._t)
        cfg = self.config
        rising = bool(pressed[SELECT] and not self._buttons[SELECT])
        self._buttons = pressed
        elapsed, self._t = t - self._t, t
        terms = {"reach": 0.0, "carry": 0.0, "grab": 0.0, "drop": 0.0, "success": 0.0, "time": 0.0}
        if self._done:
            return TaskStep(reward_terms=terms, trial=None, done=True)

        was_free = not self._held
        record = None
        if self._held and pressed[SELECT]:
            self._sphere = cfg.workspace.clip(cursor + self._offset, margin=cfg.sphere_radius)
        elif self._held:
            self._held = False
            if self.in_goal:
                terms["success"] = cfg.success_weight
                self._done = True
                record = self.summary()
            else:
                terms["drop"] = -cfg.drop_weight
                self._drops += 1
        elif rising and _distance(cursor, self._sphere) <= cfg.sphere_radius:
            self._held = True
            self._offset = self._sphere - cursor
            self._grabs += 1
            terms["grab"] = cfg.grab_weight

        reach, carry = self._reach_closeness(cursor), self._carry_closeness()
        if was_free:
            terms["reach"] = cfg.reach_weight * (reach - self._reach)
        terms["carry"] = cfg.carry_weight * (carry - self._carry)
        self._reach, self._carry = reach, carry
        terms["time"] = -cfg.time_weight * elapsed
        return TaskStep(reward_terms=terms, trial=record, done=self._done)

    # ------------------------------------------------------------------ what the env reads
    def observation(self) -> np.ndarray:
        """[sphere centre (3,), goal centre (3,), held (1.0 or 0.0)]; shape (7,)."""
        if not self._ready:
            raise RuntimeError("call reset(cursor, rng) before observation()")
        return np.concatenate([self._sphere, self._goal, [float(self._held)]])

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lowest and highest values of `observation()`, each shape (7,)."""
        ws = self.config.workspace
        return np.array([*ws.low, *ws.low, 0.0]), np.array([*ws.high, *ws.high, 1.0])

    def view(self) -> dict[str, Any]:
        """What the display draws: the sphere ("free", "held" or "placed") and the goal."""
        if not self._ready:
            return {"objects": [], "goals": []}
        state = "placed" if self._done else ("held" if self._held else "free")
        return {
            "objects": [
                {"name": "sphere", "centre": self._sphere.copy(), "radius": self.config.sphere_radius, "state": state}
            ],
            "goals": [
                {
                    "name": "goal",
                    "centre": self._goal.copy(),
                    "radius": self.config.goal_radius,
                    "state": "reached" if self._done else "active",
                }
            ],
        }

    def summary(self) -> dict[str, Any]:
        """Record of the episode so far: success, time (s), grabs, drops, sphere and goal centres.

        Returned as ``TaskStep.trial`` at success; call it to log an episode cut short.
        """
        return {
            "success": self._done,
            "time": self._t - self._t_start,
            "grabs": self._grabs,
            "drops": self._drops,
            "sphere_start": self._start_sphere.copy(),
            "sphere": self._sphere.copy(),
            "goal": self._goal.copy(),
            "t_start": self._t_start,
            "t_end": self._t,
        }

    @property
    def sphere_centre(self) -> np.ndarray:
        """Centre (3,) of the sphere now."""
        return self._sphere.copy()

    @property
    def goal_centre(self) -> np.ndarray:
        """Centre (3,) of the goal region."""
        return self._goal.copy()

    @property
    def held(self) -> bool:
        """Whether the sphere is grabbed."""
        return self._held

    @property
    def in_goal(self) -> bool:
        """Whether the sphere lies in the goal (see `SphereConfig.whole_sphere_in_goal`)."""
        return _distance(self._sphere, self._goal) <= self.config.goal_tolerance

    @property
    def done(self) -> bool:
        """Whether the sphere was released in the goal."""
        return self._done

    # ------------------------------------------------------------------ internals
    def _reach_closeness(self, cursor: np.ndarray) -> float:
        d = _distance(cursor, self._sphere)
        return float(tolerance(d, (0.0, self.config.sphere_radius), self.config.reach_margin))

    def _carry_closeness(self) -> float:
        d = _distance(self._sphere, self._goal)
        return float(tolerance(d, (0.0, self.config.goal_tolerance), self.config.carry_margin))

    def _place(self, cursor: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        cfg = self.config
        n = cfg.placement_samples
        s_low, s_high = cfg.workspace.bounds(cfg.sphere_radius)
        g_low, g_high = cfg.workspace.bounds(cfg.goal_radius)
        spheres = rng.uniform(s_low, s_high, size=(n, 3))
        goals = rng.uniform(g_low, g_high, size=(n, 3))
        shortfall = np.maximum(cfg.min_separation - np.linalg.norm(goals - spheres, axis=1), 0.0) + np.maximum(
            cfg.min_cursor_distance - np.linalg.norm(spheres - cursor, axis=1), 0.0
        )
        ok = shortfall <= 0.0
        best = int(np.argmax(ok)) if np.any(ok) else int(np.argmin(shortfall))
        return spheres[best], goals[best]


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    """|a - b|, as np.linalg.norm computes it (the square root of the offset's dot product
    with itself), without its dispatch: half the cost per step."""
    d = a - b
    return math.sqrt(d.dot(d))
