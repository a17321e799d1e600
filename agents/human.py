"""A human motor model of pointing with the 3D mouse: intermittent, overlapping minimum-jerk
submovements whose durations trade speed against accuracy, planned from a delayed view of
the cursor; clicks as brief thumb strokes. Movement time is not put in: it emerges.

The model, after the optimised-submovement model (Meyer, Abrams, Kornblum, Wright & Smith
1988, Psychol. Rev. 95:340) run as an intermittent controller (Gawthrop, Loram, Lakie &
Gollee 2011, Biol. Cybern. 104:31; for mouse pointing Álvarez Martín, Gollee, Müller &
Murray-Smith 2021, ACM TOCHI 28:35; point-and-click: Do, Chang & Lee 2021, CHI):

- **Body and eyes** (`agents.motor.HumanBody`, through `agents.motor.human_env`): the hand's
  velocity carries signal-dependent noise and tremor; the display reaches the user
  ``visual_delay`` late. The user never reads ``info``.
- **Belief** (a Smith predictor of the own visual delay, as people compensate their own
  feedback delays; Miall, Weir, Wolpert & Stein 1993, J. Motor Behav. 25:203): where the cursor
  will end = the cursor seen (``visual_delay`` old) + the cursor displacement the user commanded
  since that moment, not yet seen. The user knows its own delay, not the system's: a
  processing delay makes the seen cursor lag the belief, and the user corrects for errors
  that are not there (overshoot, extra submovements), as people do under lag (MacKenzie &
  Ware 1993, CHI). How old the seen cursor is, is an interval the user times, and interval
  timing obeys Weber's law (scalar timing: the error's spread is proportional to the
  interval; Gibbon 1977, Psychol. Rev. 84:279): for each trial the user's reckoning of its
  feedback delay, a sample of the remembered interval (one per trial, as scalar expectancy
  theory's reference-memory sample; Gibbon, Church & Meck 1984, Ann. N. Y. Acad. Sci.
  423:52), errs by a fraction ``timing_weber`` of it, so a moving cursor is dated, and
  the belief placed, wrong by its speed times that error; the user knows this spread and
  counts it in its confidence. The longer the delay (the interface's lag on top of its own),
  the larger the error, and the more it matters for a small target.
- **Decisions**, every ``decision_interval`` (the Model Human Processor's cognitive plus
  motor cycles, 70 + 70 ms; Card, Moran & Newell 1983), and ``decision_interval`` after a new
  target is seen: if the believed end point is outside the target, a new submovement is
  added for the remaining error. It superposes on any still running (submovements overlap;
  Flash & Henis 1991, J. Cogn. Neurosci. 3:220). Its duration T minimises the expected time
  ``T + P(miss | T)·(cost of a correction)`` (Meyer et al.'s optimisation), with P(miss) from
  the body's own end-point spread for that T (`HumanBody.endpoint_spread`, a faster movement
  spreads more) and the target's radius, and the cost of a correction reckoned over the user's
  own loop (visual delay, decision, shortest submovement): a practised strategy that an
  interface's lag does not re-plan; T is at least ``min_submovement`` and within the
  env's speed ceilings. Fitts-like movement times follow from this trade-off and from the
  number of corrections a small target needs (Crossman & Goodeve 1983; Meyer et al. 1988).
- **Click**: once the believed end point is inside the target, the thumb starts a stroke timed
  to press as the planned movement ends: a minimum-jerk abduction past the select button's
  threshold in ``click_press_time``, and back in ``click_release_time`` (the keystroke-level
  model's button press and release, 0.1 s each; Card, Moran & Newell 1980, CACM 23:396) as
  soon as the user sees the press take effect (the button shown down, or a new target): a
  brief stroke on a fast interface, held longer on a slow camera. The palm is not stopped
  for it. One click per target; if the display shows neither ``click_retry`` s after a click
  (the interface missed it), the thumb comes back and the user decides again.
- **Sphere** (DigitEyes/SphereManipulation-v0, the paper's task; the same body, belief and
  planner): the target is first the free sphere (its radius); once the belief is inside, the
  thumb presses as for a click and holds (grab). When the display shows the sphere held, the
  target becomes the point that puts the sphere's centre on the goal's (the goal less the
  grab offset seen, within the goal's tolerance), and once the belief is there the thumb
  comes back (release). A grab the display does not show within ``click_retry`` is let go and
  tried again; a dropped sphere is reached for again.

Units: cursor metres on the display, hand metres and radians, seconds.

    env = human_env("DigitEyes/Pointing-v0", sensor="ideal")   # or DigitEyes/SphereManipulation-v0
    result = rollout(env, HumanUser(env, seed=0), seeds=range(3))
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.special import erfc

from agents.motor import HumanBody, VisualDelay
from agents.scripted import ObservationReader
from digiteyes_env.envs import affordances
from digiteyes_env.motion import minimum_jerk
from tasks import SphereConfig

MINIMUM_JERK_PEAK = 1.875
"""Peak speed of a minimum-jerk movement of length L in time T is 1.875·L/T."""


@dataclass(frozen=True)
class HumanUserConfig:
    """The simulated person's decision making (seconds, radians); the body is `HumanBody`."""

    body: HumanBody = field(default_factory=HumanBody)
    """The body the user has and knows (its visual delay and its noise): the same one the env
    is made with (`agents.motor.human_env`)."""
    decision_interval: float = 0.14
    """Time between two decisions, and from seeing a new target to the first (s): the Model
    Human Processor's cognitive + motor cycles, 70 + 70 ms (Card, Moran & Newell 1983)."""
    min_submovement: float = 0.1
    """Shortest submovement (s): the fastest finger and hand movements last ~100 ms (Darling,
    Cole & Abbs 1988, Exp. Brain Res. 73:225)."""
    max_submovement: float = 1.5
    """Longest submovement the optimisation considers (s)."""
    click_press_time: float = 0.1
    """Thumb stroke from rest to the click angle (s): the keystroke-level model's button press
    (Card, Moran & Newell 1980)."""
    click_release_time: float = 0.1
    """And back to rest (s): the model's button release."""
    click_overshoot: float = 0.15
    """How far past the select button's press threshold the thumb abducts (rad): a press is
    made to be felt, not to graze the threshold. A setting of the simulation, not a measured
    human parameter (we found no study of thumb-abduction clicks): with the preset's 0.45 rad
    threshold the stroke goes to 0.6 rad, and 0.15 rad is about one standard deviation of
    that stroke's end point in the 0.1 s press (`HumanBody.endpoint_spread(0.1)`: 25% of the
    0.6 rad)."""
    thumb_hold_time: float = 0.1
    """Time constant (s) of holding the thumb at rest between clicks by proprioception: the
    long-latency stretch reflex acts within 50-100 ms (Matthews 1991, Trends Neurosci. 14:87)."""
    click_retry: float = 1.0
    """If no new target appears this long after a click, the user decides again (s). A setting
    of the simulation, not a measured human parameter: about twice the longest a registered
    click takes to show in the validity study (the 0.1 s press, a 10 Hz camera's 0.1 s, the
    0.225 s interface delay and the 0.1 s visual delay), so such a click is not retried."""
    max_adapted_delay: float = 0.5
    """Longest interface delay the user's forward model can adapt to (s): the range its delay
    estimate searches. People adapt to constant feedback delays of 200-300 ms (Foulkes &
    Miall 2000, Exp. Brain Res. 131:101: 200 and 300 ms in manual tracking; Cunningham,
    Billock & Tsou 2001, Psychol. Sci. 12:532: 235 ms; Rohde, van Dam & Ernst 2014, J. Vis.
    14(3):4: 200 ms); we found no published ceiling. 0.5 s is a setting of the simulation, above
    those and above the validity study's largest interface delay (0.225 s, plus up to a 10 Hz
    camera's 0.1 s), so it does not bind there."""
    adaptation_rate: float = 0.5
    """Weight of each trial's delay estimate in the adapted delay (the rest is the old one). A
    setting of the simulation, not a measured human parameter: the studies of delay
    adaptation report it over minutes of exposure (the references of `max_adapted_delay`),
    not as a weight per trial. At 0.5 the first estimate's weight is 3% after five trials, so
    the model adapts within a few trials (seconds), faster than those studies report."""
    click_confidence: float = 0.96
    """The user clicks once it believes the cursor ends inside the target with at least this
    probability, given the spread of the movement it has not seen yet: people aim at ~4%
    errors (the 96% hits behind the ISO 9241-9 effective width; MacKenzie 1992, HCI 7:91;
    Soukoreff & MacKenzie 2004, IJHCS 61:751)."""

    def __post_init__(self) -> None:
        for name in ("decision_interval", "min_submovement", "click_press_time", "click_release_time",
                     "click_overshoot", "click_retry", "thumb_hold_time", "seen_speed_window"):
            if not getattr(self, name) > 0:
                raise ValueError(f"HumanUserConfig.{name} must be > 0, got {getattr(self, name)}")
        if not isinstance(self.body, HumanBody):
            raise ValueError(f"HumanUserConfig.body must be an agents.motor.HumanBody, got {self.body!r}")
        if not 0 <= self.adaptation_rate <= 1:
            raise ValueError(f"HumanUserConfig.adaptation_rate must be in [0, 1], got {self.adaptation_rate}")
        if not self.max_adapted_delay >= 0:
            raise ValueError(f"HumanUserConfig.max_adapted_delay must be >= 0, got {self.max_adapted_delay}")
        if not self.timing_weber >= 0:
            raise ValueError(f"HumanUserConfig.timing_weber must be >= 0, got {self.timing_weber}")
        if not 0 < self.click_confidence < 1:
            raise ValueError(f"HumanUserConfig.click_confidence must be in (0, 1), got {self.click_confidence}")
        if not self.max_submovement > self.min_submovement:
            raise ValueError("HumanUserConfig.max_submovement must exceed min_submovement")

    timing_weber: float = 0.15
    """Weber fraction of the user's timing of its feedback delay: the standard deviation of
    each reckoning as a fraction of the delay. Interval timing is scalar, with Weber fractions
    (coefficients of variation) of ~0.1-0.2 in people timing sub-second to second intervals
    (Gibbon 1977, Psychol. Rev. 84:279; Rakitin, Gibbon, Penney, Malapani, Hinton & Meck 1998,
    J. Exp. Psychol. Anim. Behav. Process. 24:15; review: Grondin 2010, Atten. Percept.
    Psychophys. 72:561); the middle of that range."""
    seen_speed_window: float = 0.1
    """Time over which the user judges how the seen cursor moves (s): the visual system
    integrates motion over ~100 ms (Burr 1981, Proc. R. Soc. B 211:321)."""


@dataclass
class _Stroke:
    """A minimum-jerk displacement of the hand, ``dq`` (moving the cursor by ``dc``), from t0 over T."""

    t0: float
    duration: float
    dq: np.ndarray
    dc: np.ndarray

    def progress(self, t: float) -> float:
        # `minimum_jerk` in scalar arithmetic: this runs for every stroke at every step.
        u = (t - self.t0) / self.duration
        return 0.0 if u <= 0.0 else 1.0 if u >= 1.0 else u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)

    def rate(self, t: float) -> float:
        """d progress / dt at t (1/s)."""
        u = (t - self.t0) / self.duration
        return 30.0 * u * u * (1.0 - u) ** 2 / self.duration if 0.0 < u < 1.0 else 0.0

    def velocity(self, t: float) -> np.ndarray:
        return self.dq * self.rate(t)

    def end(self) -> float:
        return self.t0 + self.duration


class HumanUser:
    """The human motor model (module docstring) for DigitEyes/Pointing-v0 and
    DigitEyes/SphereManipulation-v0.

    env: the env it acts in, made by `agents.motor.human_env` with the same body (a
    `VisualDelay` must be in its wrappers: the user's eyes); read once for the observation's
    layout, the interface's mapping and button, the hand model, the speed ceilings and the
    time step. Per step it reads only the (delayed) observation.
    seed: seeds the user's timing errors (`HumanUserConfig.timing_weber`); the rest of its
    variability is the body's.

    `submovements` (for the current target) and `clicks` are counted for the records.
    """

    def __init__(self, env, config: HumanUserConfig | None = None, seed: int | None = None) -> None:
        offer = affordances(env)
        if offer.observation_mode != "vector" or offer.task_name not in ("pointing", "sphere"):
            raise ValueError("HumanUser points and moves the sphere: make DigitEyes/Pointing-v0 or "
                             "DigitEyes/SphereManipulation-v0 with observation='vector'")
        self.task = offer.task_name
        if self.task == "sphere":
            assert isinstance(offer.task_config, SphereConfig)
            self.sphere_radius = float(offer.task_config.sphere_radius)
            self.goal_tolerance = float(offer.task_config.goal_tolerance)
        self.config = config or HumanUserConfig()
        delay = _visual_delay(env)
        if delay is None or abs(delay - self.config.body.visual_delay) > 1e-9:
            raise ValueError("HumanUser needs its eyes: make the env with agents.motor.human_env(..., body=) "
                             f"for the same body (visual delay {self.config.body.visual_delay} s, env: {delay})")
        self.seed = seed
        self._rng = np.random.default_rng(seed)
        self.model = offer.model
        self.dt = offer.dt
        self.max_speed = np.asarray(offer.max_speed, dtype=float)
        self.mapping = offer.mapping
        self.reader = ObservationReader(env)
        thumb = self.mapping.config.thumb
        self.i_thumb = self.model.state_index(thumb.state)
        self.rest_thumb = float(self.model.start_state()[self.i_thumb])
        self.click_angle = thumb.press + thumb.direction * self.config.click_overshoot
        self._durations = np.arange(self.config.min_submovement, self.config.max_submovement + 1e-9, 0.01)
        self._spread = np.array([self.config.body.endpoint_spread(T) for T in self._durations])
        self.adapted_delay = 0.0
        """The interface delay the user has adapted to (s), learnt trial by trial (`_adapt`)."""
        self.reset_state()

    # ------------------------------------------------------------------ User protocol
    def reset_state(self) -> None:
        self.t = 0.0
        self._strokes: list[_Stroke] = []
        self._thumb: list[_Stroke] = []
        self._target_key: tuple | None = None
        self._trial_time = np.inf
        self._next_decision = np.inf
        self._clicked_at: float | None = None
        self._thumb_down = False  # pressed (or pressing) and not yet released
        self._steps = 0
        self._done_path = np.zeros(3)  # commanded cursor displacement of the strokes dropped
        self._history: list[tuple[float, np.ndarray]] = []  # (t, seen) whenever the seen cursor changed
        self._delay_estimate = self.feedback_delay  # reckoned anew for each trial (`act`)
        self.submovements = 0
        self.clicks = 0

    def reset(self, obs: np.ndarray, info: dict | None = None) -> None:
        """Start an episode at its first observation (info is not read). The adapted delay
        is kept: the same person goes on with the same interface."""
        self.reset_state()

    @property
    def feedback_delay(self) -> float:
        """How old the user takes the cursor it sees to be (s): its own visual delay plus the
        interface delay it has adapted to."""
        return self.config.body.visual_delay + self.adapted_delay

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        """The action (float32 (8,), in [-1, 1]) for this observation (info is not read)."""
        obs = np.asarray(obs, dtype=float)
        t = self.t = self._steps * self.dt
        self._steps += 1
        r = self.reader
        seen = r.cursor(obs)
        target, radius, trial_time, key = self._aim(obs, seen)
        q = self.reader.hand(obs)
        if not self._history or np.any(seen != self._history[-1][1]):
            self._history.append((t, seen))  # the display showed a new cursor
            del self._history[:-round(2.0 / self.dt)]
        new_target = key != self._target_key or trial_time < self._trial_time - 1e-9
        if new_target:
            if self._target_key is not None:
                self._adapt()
            # How old the seen cursor is, reckoned once per trial from the remembered delay
            # (scalar timing; `HumanUserConfig.timing_weber`).
            self._delay_estimate = max(0.0, self.feedback_delay * (1.0 + self.config.timing_weber
                                                                    * float(self._rng.standard_normal())))
            self._target_key = key
            self._next_decision = t + self.config.decision_interval
            self._clicked_at = None
            self.submovements = 0
        self._trial_time = trial_time
        missed = self._clicked_at is not None and t - self._clicked_at > self.config.click_retry
        # A click is released once the display shows it; a grab is held until the release decision.
        shown = new_target or r.select(obs) if self.task == "pointing" else False
        if self._thumb_down and (shown or missed):
            self._release(t, q)
        if missed:
            self._clicked_at = None  # the click did not register: look again
        if self._clicked_at is None and t >= self._next_decision - 1e-9:
            self._decide(t, seen, target, radius, q)
        # Strokes stay while the history may still show them.
        horizon = min(t, self._history[0][0] if self._history else t) - self.config.max_adapted_delay - 1.0
        for stroke in [s for s in self._strokes if s.end() <= horizon]:
            self._done_path = self._done_path + stroke.dc
        self._strokes = [s for s in self._strokes if s.end() > horizon]
        self._thumb = [s for s in self._thumb if s.end() > t or (self._thumb_down and s is self._thumb[-1])]
        velocity = np.zeros(self.model.n_states)
        for stroke in self._strokes + self._thumb:
            velocity += stroke.velocity(t + 0.5 * self.dt)  # the step's mean velocity
        if not self._thumb:
            # Between clicks the thumb is held at rest by feel (proprioception), against drift.
            velocity[self.i_thumb] = (self.rest_thumb - q[self.i_thumb]) / self.config.thumb_hold_time
        return np.clip(velocity / self.max_speed, -1.0, 1.0).astype(np.float32)

    def _aim(self, obs: np.ndarray, seen: np.ndarray) -> tuple[np.ndarray, float, float, tuple]:
        """What the display asks for now: (target point for the cursor, its radius, the trial's
        time (pointing; inf for the sphere), a key that changes with the target)."""
        r = self.reader
        if self.task == "pointing":
            target = r.get(obs, "task_target_x", "task_target_y", "task_target_z")
            radius = float(obs[r.index["task_target_radius"]])
            return target, radius, float(obs[r.index["task_trial_time"]]), (*np.round(target, 6), round(radius, 6))
        sphere = r.get(obs, "task_sphere_x", "task_sphere_y", "task_sphere_z")
        if obs[r.index["task_held"]] > 0.5:
            goal = r.get(obs, "task_goal_x", "task_goal_y", "task_goal_z")
            # The sphere keeps the offset it had from the cursor at the grab.
            return goal - (sphere - seen), self.goal_tolerance, np.inf, ("carry", *np.round(goal, 6))
        return sphere, self.sphere_radius, np.inf, ("reach", *np.round(sphere, 6))

    # ------------------------------------------------------------------ the forward model
    def commanded_path(self, t: float) -> np.ndarray:
        """The cursor displacement the user has commanded since the episode began, as of t."""
        return self._done_path + sum((s.dc * s.progress(t) for s in self._strokes), np.zeros(3))

    def _commanded_paths(self, times: np.ndarray) -> np.ndarray:
        """`commanded_path` at many times at once, (n, 3)."""
        out = np.tile(self._done_path, (len(times), 1))
        for s in self._strokes:
            out += np.outer(minimum_jerk(np.clip((times - s.t0) / s.duration, 0.0, 1.0)), s.dc)
        return out

    def _shown_at(self) -> float:
        """When the hand was where the cursor now seen shows it, as the user reckons: the last
        time the seen cursor changed, minus the feedback delay (a display that updates in
        jumps shows each jump's moment, so the user dates what it sees by the jumps)."""
        return (self._history[-1][0] if self._history else 0.0) - self._delay_estimate

    def _seen_drift(self) -> np.ndarray:
        """Seen cursor velocity the user did not command, over at least `seen_speed_window`
        between two display updates (the velocity error its noise left, still dying away),
        display m/s."""
        if len(self._history) < 2:
            return np.zeros(3)
        t2, seen2 = self._history[-1]
        earlier = [h for h in self._history[:-1] if h[0] <= t2 - self.config.seen_speed_window + 1e-9]
        t1, seen1 = earlier[-1] if earlier else self._history[0]
        delay = self._delay_estimate
        commanded = self.commanded_path(t2 - delay) - self.commanded_path(t1 - delay)
        return (seen2 - seen1 - commanded) / max(t2 - t1, 1e-9)

    def believed_end(self, t: float, seen: np.ndarray) -> np.ndarray:
        """Where the user believes the cursor will come to rest: the seen cursor, plus what it
        has commanded since the moment it shows, plus the rest of the seen uncommanded drift
        (which dies away with the body's decay time)."""
        then = self._shown_at()
        unseen = sum((s.dc * (1.0 - s.progress(then)) for s in self._strokes if s.end() > then), np.zeros(3))
        return seen + unseen + self._seen_drift() * self.config.body.force_noise_decay

    def unseen_spread(self, t: float) -> float:
        """Standard deviation (display m) of the believed end point: the body's spread for the
        part of each submovement the user has not seen yet, half the drift still to come, and
        the commanded cursor speed at the moment seen times the spread of the user's timing of
        that moment (`HumanUserConfig.timing_weber`)."""
        then = self._shown_at()
        variance = (0.5 * float(np.linalg.norm(self._seen_drift())) * self.config.body.force_noise_decay) ** 2
        speed = float(np.linalg.norm(sum((s.dc * s.rate(then) for s in self._strokes), np.zeros(3))))
        variance += (speed * self.config.timing_weber * self.feedback_delay) ** 2
        for s in self._strokes:
            unseen = 1.0 - s.progress(then)
            if unseen > 0:
                spread = self.config.body.endpoint_spread(s.duration) * float(np.linalg.norm(s.dc))
                variance += (spread * unseen) ** 2
        return float(np.sqrt(variance))

    def _adapt(self) -> None:
        """Re-estimate the interface delay from the last seconds: the extra lag that best lines
        the cursor seen at each display update up with the commanded path (people adapt their
        forward model to a constant feedback delay within minutes; Cunningham, Billock & Tsou
        2001, Psychol. Sci. 12:532)."""
        if len(self._history) < 10:
            return
        times = np.array([h[0] for h in self._history])
        seen = np.array([h[1] for h in self._history])
        lags = np.arange(0.0, self.config.max_adapted_delay + 1e-9, self.dt)
        errors = []
        for lag in lags:
            ref = self._commanded_paths(times - self.config.body.visual_delay - lag)
            if np.ptp(ref, axis=0).max() < 1e-3:
                errors.append(np.inf)
                continue
            diff = seen - ref
            errors.append(float(((diff - diff.mean(axis=0)) ** 2).sum()))
        if np.isfinite(errors).any():
            best = float(lags[int(np.argmin(errors))])
            a = self.config.adaptation_rate
            self.adapted_delay = (1 - a) * self.adapted_delay + a * best

    # ------------------------------------------------------------------ deciding
    def _decide(self, t: float, seen: np.ndarray, target: np.ndarray, radius: float, q: np.ndarray) -> None:
        error = target - self.believed_end(t, seen)
        distance = float(np.linalg.norm(error))
        remaining = max((s.end() - t for s in self._strokes), default=0.0)
        if distance > radius:
            if float(np.linalg.norm(self._seen_drift())) * self.config.body.force_noise_decay > 0.5 * radius:
                # The cursor does something the user did not command: see where it goes first.
                self._next_decision = t + self.dt
                return
            self._plan(t, error, radius, q)
            self._next_decision = t + self.config.decision_interval
            return
        spread = self.unseen_spread(t)
        inside = 1.0 if spread < 1e-9 else 0.5 * float(erfc((distance - radius) / (spread * np.sqrt(2.0)))
                                                      - erfc((distance + radius) / (spread * np.sqrt(2.0))))
        if inside >= self.config.click_confidence and remaining <= self.config.click_press_time + 1e-9:
            if self.task == "sphere" and self._target_key[0] == "carry":
                self._release(t, q)  # the sphere is where it should be: let go
                self._clicked_at = t
            else:
                self._click(t, q)  # a click, or the grab
        else:
            self._next_decision = t + self.dt  # on target: wait until sure, time the press to the end

    def _plan(self, t: float, error: np.ndarray, radius: float, q: np.ndarray) -> None:
        """Add a submovement moving the cursor by ``error``, of the optimal duration."""
        q_end = q + sum((s.dq * (1.0 - s.progress(t)) for s in self._strokes), np.zeros(self.model.n_states))
        goal = self.mapping.goal_state(q_end, error)
        dq = goal - q_end
        dq[self.i_thumb] = 0.0
        distance = float(np.linalg.norm(error))
        # P(miss | T): the end point's spread along the movement against the target's radius.
        sd = np.maximum(self._spread * distance, 1e-12)
        p_miss = erfc(radius / (sd * np.sqrt(2.0)))
        # A miss costs seeing it, deciding and a short correction, as the user's practised
        # strategy reckons it: over its own loop (visual delay), not the interface's lag, which
        # enters its belief instead (people under lag make more errors and corrections, not
        # only slower moves; MacKenzie & Ware 1993).
        correction = self.config.body.visual_delay + self.config.decision_interval + self.config.min_submovement
        cost = self._durations + p_miss * correction
        fastest = MINIMUM_JERK_PEAK * float(np.max(np.abs(dq) / self.max_speed))
        cost[self._durations < fastest] = np.inf
        duration = float(self._durations[int(np.argmin(cost))]) if np.isfinite(cost).any() else max(
            fastest, self.config.max_submovement)
        self._strokes.append(_Stroke(t0=t, duration=duration, dq=dq, dc=error.copy()))
        self.submovements += 1

    def _click(self, t: float, q: np.ndarray) -> None:
        press = np.zeros(self.model.n_states)
        press[self.i_thumb] = self.click_angle - q[self.i_thumb]
        self._thumb = [_Stroke(t, self.config.click_press_time, press, np.zeros(3))]
        self._thumb_down = True
        self._clicked_at = t
        self.clicks += 1

    def _release(self, t: float, q: np.ndarray) -> None:
        """Bring the thumb back to rest from where the press stroke will have taken it."""
        pressed_at = max((s.end() for s in self._thumb), default=t)
        angle = q[self.i_thumb] + sum((s.dq[self.i_thumb] * (1.0 - s.progress(t)) for s in self._thumb), 0.0)
        back = np.zeros(self.model.n_states)
        back[self.i_thumb] = self.rest_thumb - angle
        self._thumb = [*self._thumb, _Stroke(max(t, pressed_at), self.config.click_release_time, back, np.zeros(3))]
        self._thumb_down = False


def _visual_delay(env) -> float | None:
    """The delay of the `VisualDelay` wrapper among env's wrappers (None if there is none)."""
    while env is not None:
        if isinstance(env, VisualDelay):
            return env.delay
        env = getattr(env, "env", None)
    return None
