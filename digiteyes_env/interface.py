"""Interface mappings of the 3D mouse: hand state -> cursor position and two buttons.

The paper's mapping (section 5): the palm's position on the table moves the pole's base,
the index fingertip's height above the table sets the cursor's height, and the thumb and
little finger, abducting in the plane of the table, are two buttons. "For simplicity, the
mouse state is generated from the hand state by a simple scaling and coordinate change,
which tends to amplify sensor noise" — hence the pluggable filters here.

A mapping is an object with ``reset()`` and ``__call__(q, t, lost=False, unverified=())
-> (cursor (3,), buttons (2,))`` working on the 8-state mouse hand.

The hold rule (`ScalingConfig.hold_when_lost`, on by default): while the sensor is lost
(``lost``: the tracker's estimate is not verified by the image) the cursor stays where it
last was and no button changes; a button whose finger is ``unverified`` (that finger's
confidence is low) keeps its state. So a lost
track never drags the cursor or clicks; when the hand is found again the cursor moves to it.

Cursor space is the display's (tasks.Workspace): the ground y = 0, y up, the box x, z in
[-0.2, 0.2], y in [0, 0.3] (display metres).
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass, field, replace

import numpy as np

from tasks.workspace import DEFAULT_WORKSPACE, Workspace
from tracker import HandModel, checks


@dataclass(frozen=True)
class ButtonConfig:
    """Thresholds with hysteresis turning an abduction angle into a button (radians)."""

    state: str
    """Hand state read (``"thumb_abd"`` or ``"little_abd"``)."""
    press: float
    """The button goes down when the state crosses this value in `direction`."""
    release: float
    """It comes up again only when the state is back beyond this value."""
    direction: float = 1.0
    """+1: pressed by increasing the state; -1: by decreasing it."""

    def __post_init__(self) -> None:
        if not isinstance(self.state, str):
            raise ValueError(f"state must be the name of a hand state (\"thumb_abd\"), got {self.state!r}")
        checks.number("press", self.press)
        checks.number("release", self.release)
        if self.direction not in (1.0, -1.0):
            raise ValueError(f"direction must be +1 or -1, got {self.direction!r}")
        if not self.direction * self.release < self.direction * self.press:  # else the button chatters
            raise ValueError(f"release {self.release} must lie before press {self.press} in direction "
                             f"{self.direction:+g} (the hysteresis band)")


THUMB_BUTTON = ButtonConfig("thumb_abd", press=0.45, release=0.30, direction=1.0)
"""Button 0 ("select"): the thumb abducted away from the hand (start state 0)."""
LITTLE_BUTTON = ButtonConfig("little_abd", press=-0.40, release=-0.28, direction=-1.0)
"""Button 1: the little finger abducted away from the hand (start state -0.1)."""


@dataclass(frozen=True)
class ScalingConfig:
    """The paper's mapping: a scaling and a coordinate change, hand metres -> display metres."""

    palm_centre: tuple[float, float] = (0.0, 0.0)
    """Palm (x, z) on the table that puts the pole base at the workspace centre (m)."""
    palm_gain: tuple[float, float] = (4.0, 5.0)
    """Display metres per hand metre for the pole base (x, z): the palm's ±5 cm × ±4 cm
    range covers the ±20 cm workspace."""
    height_zero: float = 0.010
    """Index fingertip-centre height (m) that puts the cursor on the ground (a finger
    resting on the table has its tip centre one radius, ~8 mm, up)."""
    height_gain: float = 5.0
    """Display metres of cursor height per metre of fingertip height."""
    gain: float = 1.0
    """Overall gain multiplying both (the "gain setting" of mapping comparisons)."""
    coupling: tuple[tuple[float, float, float], ...] = ()
    """Optional extra linear coupling (3 × 3, cursor += C @ (base_x, height, base_z) before
    clipping; empty: none). For testing decoupling measurements with a known answer."""
    hold_when_lost: bool = True
    """The hold rule (module docstring): while the sensor is lost the cursor and buttons
    hold, and a button whose finger is unverified holds. False: the estimate goes through
    whatever the confidence (the ideal sensor's behaviour; a study of raw tracking)."""
    thumb: ButtonConfig = THUMB_BUTTON
    """Button 0 ("select"): the thumb's abduction (`THUMB_BUTTON`)."""
    little: ButtonConfig = LITTLE_BUTTON
    """Button 1: the little finger's abduction (`LITTLE_BUTTON`)."""
    workspace: Workspace = DEFAULT_WORKSPACE
    """Cursor space; the cursor is clipped to it."""

    def __post_init__(self) -> None:
        for name in ("palm_centre", "palm_gain"):
            pair = getattr(self, name)
            if not (isinstance(pair, tuple | list) and len(pair) == 2):
                raise ValueError(f"{name} must be an (x, z) pair, got {pair!r}")
            for value in pair:
                checks.number(name, value)
        checks.number("height_zero", self.height_zero, unit="m")
        checks.number("gain", self.gain, positive=True)
        if 0 in self.palm_gain or checks.number("height_gain", self.height_gain) == 0:  # the inverse divides by them
            raise ValueError(f"palm_gain and height_gain must be nonzero, got {self.palm_gain}, {self.height_gain}")
        for name, kind in (("thumb", ButtonConfig), ("little", ButtonConfig), ("workspace", Workspace)):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"{name} must be a {kind.__name__}, got {type(getattr(self, name)).__name__}")
        if not isinstance(self.hold_when_lost, bool | np.bool_):  # "no" would have been true
            raise ValueError(f"hold_when_lost must be True or False, got {self.hold_when_lost!r}")
        if self.coupling:
            try:
                coupling = np.asarray(self.coupling, dtype=float)
            except (TypeError, ValueError) as err:
                raise ValueError(f"coupling must be 3 × 3 numbers, got {self.coupling!r}") from err
            if coupling.shape != (3, 3) or not np.isfinite(coupling).all():
                raise ValueError(f"coupling must be 3 × 3 finite numbers, got {self.coupling!r}")
            # The inverse mapping undoes it through (I + C)⁻¹: a singular one has no inverse.
            if np.linalg.cond(np.eye(3) + coupling) > 1e12:
                raise ValueError(f"coupling C must leave I + C invertible (the inverse mapping), got {self.coupling!r}")


class Hysteresis:
    """A button from a scalar with two thresholds, so noise near one cannot make it chatter."""

    def __init__(self, config: ButtonConfig) -> None:
        self.config = config
        self.pressed = False

    def reset(self) -> None:
        self.pressed = False

    def __call__(self, value: float) -> bool:
        c = self.config
        signed = c.direction * value
        if self.pressed and signed < c.direction * c.release:
            self.pressed = False
        elif not self.pressed and signed > c.direction * c.press:
            self.pressed = True
        return self.pressed


class ScalingMapping:
    """The paper's plain mapping: palm (x, z) -> pole base, index tip height -> cursor height."""

    def __init__(self, model: HandModel, config: ScalingConfig | None = None) -> None:
        if not isinstance(model, HandModel):
            raise ValueError(f"model must be a tracker.HandModel (HandModel.mouse()), got {type(model).__name__}")
        if config is not None and not isinstance(config, ScalingConfig):
            raise ValueError(f"config must be a ScalingConfig or None, got {type(config).__name__}")
        if model.palm != "table":
            raise ValueError(f"the 3D-mouse mapping needs the table-palm 'mouse' hand model, got {model.name!r}")
        self.model = model
        self.config = config or ScalingConfig()
        c = self.config
        self._x, self._z = model.state_index("palm_x"), model.state_index("palm_z")
        self._index_chain = model.chain_names.index("index")
        self._index_tip_frame = int(model.tip_frame[self._index_chain])
        self._buttons = (Hysteresis(c.thumb), Hysteresis(c.little))
        self._button_states = (model.state_index(c.thumb.state), model.state_index(c.little.state))
        self._low, self._high = (np.asarray(b) for b in c.workspace.bounds())
        self._centre = c.workspace.centre
        self._coupling = np.asarray(c.coupling, dtype=float) if c.coupling else None  # checked by ScalingConfig
        coupling = np.zeros((3, 3)) if self._coupling is None else self._coupling
        self._uncouple = np.linalg.inv(np.eye(3) + coupling)
        self._mcp, self._pip, self._dip = (model.state_index(n) for n in ("index_mcp", "index_pip", "index_dip"))
        self._mcp_grid = np.linspace(model.lower[self._mcp], model.upper[self._mcp], 81)
        self._table_key: bytes | None = None
        self._heights = np.zeros_like(self._mcp_grid)
        self._button_fingers = tuple(b.state.split("_")[0] for b in (c.thumb, c.little))
        self._button_parts = tuple(zip(range(2), self._buttons, self._button_states, self._button_fingers, strict=True))
        self._last: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def base(self) -> ScalingMapping:
        """The scaling itself (a `FilteredMapping` answers its inner scaling): the one unwrap."""
        return self

    def uncoupled(self) -> ScalingMapping:
        """This mapping without its extra coupling: the cursor each DOF is meant to move."""
        return self if self._coupling is None else ScalingMapping(self.model, replace(self.config, coupling=()))

    def reset(self) -> None:
        for b in self._buttons:
            b.reset()
        self._last: tuple[np.ndarray, np.ndarray] | None = None

    def index_tip_height(self, q: np.ndarray) -> float:
        # The tip's y read straight from the frames: `model.tips` would gather every chain's.
        return float(self.model.forward(q).frames[self._index_chain, self._index_tip_frame, 1, 3])

    # ------------------------------------------------------------------ the inverse
    # What a practised user knows of the interface, and what the measuring apparatus drives
    # the hand by: the cursor's x, z are linear in the palm's; its height is the index
    # fingertip's, reached by index_mcp alone (pip and dip held), inverted through the
    # model's forward kinematics.
    @property
    def gains(self) -> np.ndarray:
        """Display metres per hand metre of (palm x, index tip height, palm z) -> cursor (x, y, z)."""
        c = self.config
        return c.gain * np.array([c.palm_gain[0], c.height_gain, c.palm_gain[1]])

    def hand_displacement(self, d_cursor: np.ndarray) -> np.ndarray:
        """(d palm_x, d tip height, d palm_z) in hand metres that move the (unclipped) cursor
        by d_cursor (3,): through (I + C)⁻¹ and the gains."""
        d_cursor = np.asarray(d_cursor, dtype=float)
        if d_cursor.shape != (3,):
            raise ValueError(f"a cursor displacement must have shape (3,) (x, y, z), got {d_cursor.shape}")
        return (self._uncouple @ d_cursor) / self.gains

    def mcp_for_height(self, q: np.ndarray, height: float) -> float:
        """The index_mcp that puts the fingertip at `height` (m), the other states as in q;
        clamped to the joint's range when the height is out of reach."""
        checks.number("height", height, unit="m")  # np.interp turned NaN into a NaN joint angle
        grid, heights = self._height_table(q)
        # np.interp needs increasing abscissae: read the table backwards.
        return float(np.interp(height, heights[::-1], grid[::-1]))

    def goal_state(self, q: np.ndarray, d_cursor: np.ndarray) -> np.ndarray:
        """Hand state that moves the unclipped cursor by d_cursor (3,) from hand state q: palm
        x, z and index_mcp changed, everything else held; within the joint limits."""
        dx, dh, dz = self.hand_displacement(d_cursor)
        goal = np.array(q, dtype=float)
        goal[self._x] += dx
        goal[self._z] += dz
        goal[self._mcp] = self.mcp_for_height(q, self.index_tip_height(q) + dh)
        return self.model.clip(goal)

    def state_for(self, cursor: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
        """A hand state whose unclipped cursor is `cursor` (3,): q (default: the start
        state) with palm x, z and index_mcp changed."""
        q = self.model.start_state() if q is None else np.asarray(q, dtype=float)
        return self.goal_state(q, np.asarray(cursor, dtype=float) - self.raw_cursor(q))

    def reach(self, q: np.ndarray | None = None) -> np.ndarray:
        """(3, 2) low and high of the unclipped cursor the hand can reach within its joint
        limits (x, z: the palm's range; y: index_mcp's, the other states as in q)."""
        if self._coupling is not None:
            raise ValueError("reach() is the uncoupled mapping's: call mapping.uncoupled().reach()")
        m = self.model
        q = m.start_state() if q is None else np.asarray(q, dtype=float)
        box = np.array([self.raw_cursor(m.clip(np.where(np.arange(m.n_states) == i, bound, q)))
                        for i, bound in ((self._x, m.lower[self._x]), (self._x, m.upper[self._x]),
                                         (self._z, m.lower[self._z]), (self._z, m.upper[self._z]))])
        _, heights = self._height_table(q)
        low = [box[:2, 0].min(), self.gains[1] * (heights.min() - self.config.height_zero), box[2:, 2].min()]
        high = [box[:2, 0].max(), self.gains[1] * (heights.max() - self.config.height_zero), box[2:, 2].max()]
        return np.stack([low, high], axis=1)

    def _height_table(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """index_mcp grid over its range and the fingertip heights there (monotone: falling
        along the grid), for the pip and dip of q; cached while they stay."""
        key = np.round(np.asarray(q)[[self._pip, self._dip]], 3).tobytes()
        if key != self._table_key:
            probe = np.array(q, dtype=float)
            heights = np.empty_like(self._mcp_grid)
            for i, mcp in enumerate(self._mcp_grid):
                probe[self._mcp] = mcp
                heights[i] = self.index_tip_height(probe)
            # Hyperextending (more negative mcp) lifts the tip: heights fall along the grid.
            self._heights = np.minimum.accumulate(heights)
            self._table_key = key
        return self._mcp_grid, self._heights

    def raw_cursor(self, q: np.ndarray) -> np.ndarray:
        """Cursor before clipping (display metres)."""
        c = self.config
        cursor = np.array([
            c.gain * c.palm_gain[0] * (q[self._x] - c.palm_centre[0]),
            c.gain * c.height_gain * (self.index_tip_height(q) - c.height_zero),
            c.gain * c.palm_gain[1] * (q[self._z] - c.palm_centre[1]),
        ])
        cursor[0] += self._centre[0]
        cursor[2] += self._centre[2]
        if self._coupling is not None:
            cursor = cursor + self._coupling @ cursor
        return cursor

    def __call__(self, q: np.ndarray, t: float, lost: bool = False, unverified: Collection[str] = ()
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Cursor and buttons of hand state q at time t, under the hold rule (module
        docstring): `lost` holds both, a finger in `unverified` holds its button."""
        if not self.config.hold_when_lost:
            lost, unverified = False, ()
        last = self._last
        if lost and last is not None:
            return last[0].copy(), last[1].copy()
        cursor = np.minimum(np.maximum(self.raw_cursor(q), self._low), self._high)
        buttons = np.array([bool(last[1][i]) if (last is not None and finger in unverified) else button(q[state])
                            for i, button, state, finger in self._button_parts])
        self._last = (cursor.copy(), buttons.copy())
        return cursor, buttons


@dataclass(frozen=True)
class OneEuroConfig:
    """The 1€ filter (Casiez, Roussel & Vogel, CHI 2012): a low-pass filter whose cutoff
    rises with speed, trading jitter at rest against lag in motion."""

    min_cutoff: float = 1.0
    """Cutoff frequency at rest (Hz): lower removes more jitter."""
    beta: float = 0.5
    """Speed coefficient (1/(display metre)): higher reduces lag in fast motion."""
    d_cutoff: float = 1.0
    """Cutoff of the speed estimate (Hz)."""

    def __post_init__(self) -> None:
        # NaN passed the filter's old `<= 0` tests and made every cursor NaN; so did an
        # infinite beta at rest (inf × 0).
        checks.number("min_cutoff", self.min_cutoff, positive=True, unit="Hz")
        checks.number("beta", self.beta, minimum=0)
        checks.number("d_cutoff", self.d_cutoff, positive=True, unit="Hz")


class OneEuroFilter:
    """1€ filter over a vector signal sampled at arbitrary times."""

    def __init__(self, config: OneEuroConfig | None = None) -> None:
        if config is not None and not isinstance(config, OneEuroConfig):
            raise ValueError(f"config must be a OneEuroConfig or None, got {type(config).__name__}")
        self.config = config or OneEuroConfig()  # its settings checked by OneEuroConfig
        self.reset()

    def reset(self) -> None:
        self._x: np.ndarray | None = None
        self._dx: np.ndarray | None = None
        self._t = 0.0

    @staticmethod
    def _alpha(cutoff: np.ndarray | float, dt: float) -> np.ndarray | float:
        tau = 1.0 / (2 * np.pi * cutoff)
        return 1.0 / (1.0 + tau / dt)

    def __call__(self, x: np.ndarray, t: float) -> np.ndarray:
        if not math.isfinite(t):  # a NaN time step would make this and every later output NaN
            raise ValueError(f"the 1€ filter needs a finite time t (s), got {t!r}")
        x = np.asarray(x, dtype=float)
        if self._x is None or self._dx is None or t <= self._t:
            if self._x is None or self._dx is None:
                self._x, self._dx, self._t = x.copy(), np.zeros_like(x), t
            return self._x.copy()
        c = self.config
        dt = t - self._t
        dx = (x - self._x) / dt
        self._dx = self._dx + self._alpha(c.d_cutoff, dt) * (dx - self._dx)
        cutoff = c.min_cutoff + c.beta * np.abs(self._dx)
        self._x = self._x + self._alpha(cutoff, dt) * (x - self._x)
        self._t = t
        return self._x.copy()


class FilteredMapping:
    """A mapping whose cursor passes through a filter (buttons are not filtered: their
    hysteresis already rejects noise, and filtering them would add click latency)."""

    def __init__(self, mapping: ScalingMapping, cursor_filter: OneEuroFilter) -> None:
        self.mapping = mapping
        self.filter = cursor_filter
        self._last: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def model(self) -> HandModel:
        return self.mapping.model

    @property
    def base(self) -> ScalingMapping:
        """The scaling under the filter: what the cursor is before filtering."""
        return self.mapping

    def reset(self) -> None:
        self.mapping.reset()
        self.filter.reset()
        self._last: tuple[np.ndarray, np.ndarray] | None = None

    def __call__(self, q: np.ndarray, t: float, lost: bool = False, unverified: Collection[str] = ()
                 ) -> tuple[np.ndarray, np.ndarray]:
        """The scaling's cursor filtered, under the same hold rule: while lost the filter is
        not fed, so the held cursor is the last filtered one."""
        if lost and self._last is not None and self.mapping.config.hold_when_lost:
            return self._last[0].copy(), self._last[1].copy()
        cursor, buttons = self.mapping(q, t, lost, unverified)
        cursor = self.mapping.config.workspace.clip(self.filter(cursor, t))
        self._last = (cursor.copy(), buttons.copy())
        return cursor, buttons


@dataclass(frozen=True)
class MappingConfig:
    """A named interface mapping: the paper's scaling, optionally 1€-filtered."""

    scaling: ScalingConfig = field(default_factory=ScalingConfig)
    """Scaling, gain and buttons."""
    one_euro: OneEuroConfig | None = None
    """None: the paper's plain mapping; else the cursor is 1€-filtered."""

    def __post_init__(self) -> None:
        if not isinstance(self.scaling, ScalingConfig):
            raise ValueError(f"scaling must be a ScalingConfig, got {type(self.scaling).__name__}")
        if self.one_euro is not None and not isinstance(self.one_euro, OneEuroConfig):
            raise ValueError(f"one_euro must be a OneEuroConfig or None, got {type(self.one_euro).__name__}")


def make_mapping(model: HandModel, config: MappingConfig | str | None = None) -> ScalingMapping | FilteredMapping:
    """A fresh mapping object from a config or a preset name (see MAPPING_PRESETS)."""
    if isinstance(config, str):
        if config not in MAPPING_PRESETS:
            raise ValueError(f"unknown mapping {config!r}; presets are {sorted(MAPPING_PRESETS)}")
        config = MAPPING_PRESETS[config]
    if config is not None and not isinstance(config, MappingConfig):  # {} was taken for "plain"
        raise ValueError(f"mapping must be a preset name {sorted(MAPPING_PRESETS)}, a MappingConfig or None, "
                         f"got {type(config).__name__}")
    config = config or MappingConfig()
    base = ScalingMapping(model, config.scaling)
    return base if config.one_euro is None else FilteredMapping(base, OneEuroFilter(config.one_euro))


MAPPING_PRESETS: dict[str, MappingConfig] = {
    "plain": MappingConfig(),
    "one_euro": MappingConfig(one_euro=OneEuroConfig()),
    "gain_0.5": MappingConfig(scaling=ScalingConfig(gain=0.5)),
    "gain_2": MappingConfig(scaling=ScalingConfig(gain=2.0)),
}
"""Mappings compared by scripts/evaluate_mappings.py."""
