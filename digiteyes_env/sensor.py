"""The hand sensor of the interface loop: the real DigitEyes tracker on rendered images, or an
ideal sensor (true state plus noise), both with a camera rate and a processing delay.

Timeline: the camera captures at exactly ``t0 + k / camera_hz`` (the hand as it is at that
instant, not at the surrounding control steps); the estimate from a capture becomes available
exactly ``processing_delay`` seconds later. `Sensor.advance` returns every estimate that became
available in a span of time, each stamped with its availability time, so the interface can use
it at that instant whatever the control (display) rate. The tracker only ever sees the images.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from digiteyes_env.rigs import Rig
from tracker import FrameReport, HandModel, Tracker, TrackerConfig, checks

SENSOR_MODES = ("tracker", "ideal")


@dataclass(frozen=True)
class SensorConfig:
    """How the hand is sensed."""

    mode: str = "tracker"
    """"tracker": render the camera image and track it (the paper's loop); "ideal": the true
    state plus Gaussian noise, no rendering (fast, for pre-training users)."""
    camera_hz: float = 10.0
    """Camera frame rate (Hz); the paper sampled every 100 ms."""
    processing_delay: float = 0.0
    """Extra latency from a capture to its estimate being available (s)."""
    image_noise: float = 2.0
    """Sensor noise of the camera images (grey levels, Gaussian)."""
    ideal_noise_translation: float = 0.0
    """Ideal mode: noise std added to palm translation states (m)."""
    ideal_noise_angle: float = 0.0
    """Ideal mode: noise std added to angle states (rad)."""
    tracker: TrackerConfig | None = None
    """Settings of the tracker (mode "tracker"); None: the rig's recommended settings."""

    def __post_init__(self) -> None:
        if self.mode not in SENSOR_MODES:
            raise ValueError(f"sensor mode must be one of {SENSOR_MODES}, got {self.mode!r}")
        checks.number("camera_hz", self.camera_hz, positive=True, unit="Hz")
        checks.number("processing_delay", self.processing_delay, minimum=0, unit="s")
        checks.number("image_noise", self.image_noise, minimum=0, unit="grey levels")
        checks.number("ideal_noise_translation", self.ideal_noise_translation, minimum=0, unit="m")
        checks.number("ideal_noise_angle", self.ideal_noise_angle, minimum=0, unit="rad")


@dataclass
class Reading:
    """What the sensor reports at one moment."""

    hand_est: np.ndarray
    """The latest available estimate of the hand state."""
    capture_time: float
    """When the frame behind `hand_est` was captured (s)."""
    fresh: bool
    """A new estimate became available at this moment."""
    diagnostics: dict
    """The tracker's report of that frame (`tracker.FrameReport.as_dict`; without a tracker:
    `FrameReport.untracked`)."""
    hand_captured: np.ndarray
    """The true state of the hand at `capture_time`: what `hand_est` estimates (for measuring
    the sensor; nothing in the loop reads it). Between captures `hand_est` is older than the
    hand, so its error against the current hand includes the hand's motion since."""
    available_time: float = 0.0
    """When `hand_est` became available: capture_time + processing_delay (s)."""


class Sensor:
    """Camera clock, optional tracker, and the delay line between capture and use."""

    def __init__(self, rig: Rig, config: SensorConfig | None = None, model: HandModel | None = None) -> None:
        self.rig = rig
        self.model = model or rig.model
        """The hand the tracker fits (default: the rig's, the true one; a calibrated model)."""
        self.config = config or SensorConfig()
        self.tracker: Tracker | None = None
        if self.config.mode == "tracker":
            self.tracker = Tracker(self.model, rig.cameras, self.model.start_state(),
                                   self.config.tracker or rig.tracker_config)
        is_translation = np.array([n in ("palm_x", "palm_y", "palm_z") for n in self.model.state_names])
        self._ideal_sigma = np.where(is_translation, self.config.ideal_noise_translation,
                                     self.config.ideal_noise_angle)
        self.last_images: list[np.ndarray] | None = None
        self._pending: deque[Reading] = deque()
        self._current: Reading | None = None
        self._stale: Reading | None = None  # `stale()` of the current reading, made once
        self._t0 = 0.0
        self._captures = 0  # frames captured since reset; capture k is at t0 + k / camera_hz
        self._rng = np.random.default_rng()

    def reset(self, q0: np.ndarray, t0: float, rng: np.random.Generator) -> Reading:
        """Start at the known state q0 (the paper: tracking starts from a known pose)."""
        self._rng = rng
        self._pending.clear()
        if self.tracker is not None:
            self.tracker.reset(q0)
            self.rig.renderer.reseed(int(rng.integers(2**63)))
        self.last_images = None
        self._t0 = float(t0)
        self._captures = 0
        self._current = Reading(hand_est=self.model.clip(q0), capture_time=t0, fresh=True,
                                diagnostics=FrameReport.untracked().as_dict(), available_time=t0,
                                hand_captured=np.array(q0, dtype=float))
        self._stale = None
        return self.observe(q0, t0)

    def next_capture_time(self) -> float:
        """When the camera captures next (s)."""
        return self._t0 + self._captures / self.config.camera_hz

    def advance(self, path: Callable[[float], np.ndarray], t: float) -> list[Reading]:
        """Capture every frame due by time t, the hand at capture time s being ``path(s)``, and
        return the estimates that became available since the previous call, up to t, in order
        (each with ``fresh`` True and its ``available_time``)."""
        eps = 1e-9
        while (captured := self.next_capture_time()) <= t + eps:
            q_true = np.array(path(captured), dtype=float)
            estimate, diagnostics = self._capture(q_true)
            self._pending.append(Reading(hand_est=estimate, capture_time=captured, fresh=True,
                                         diagnostics=diagnostics,
                                         available_time=captured + self.config.processing_delay,
                                         hand_captured=q_true))
            self._captures += 1
        ready = []
        while self._pending and self._pending[0].available_time <= t + eps:
            ready.append(self._pending.popleft())
        if ready:
            self._current, self._stale = ready[-1], None
        return ready

    def observe(self, q_true: np.ndarray, t: float) -> Reading:
        """Capture if the camera is due (the hand held at q_true), then report the latest
        estimate available at t (``fresh`` when one became available since the last call)."""
        ready = self.advance(lambda _s: q_true, t)
        assert self._current is not None, "Sensor.observe before reset"
        return self._current if ready else self.stale()

    def stale(self) -> Reading:
        """The latest available estimate, marked not fresh."""
        assert self._current is not None, "Sensor used before reset"
        if self._stale is None:
            self._stale = replace(self._current, fresh=False)
        return self._stale

    def _capture(self, q_true: np.ndarray) -> tuple[np.ndarray, dict]:
        if self.tracker is None:
            if not self._ideal_sigma.any():
                return q_true.copy(), FrameReport.untracked().as_dict()
            noisy = q_true + self._ideal_sigma * self._rng.standard_normal(len(q_true))
            return self.model.clip(noisy), FrameReport.untracked().as_dict()
        self.last_images = self.rig.render(q_true)
        estimate = self.tracker.update(self.last_images)
        report = self.tracker.report
        assert report is not None
        return estimate, report.as_dict()

