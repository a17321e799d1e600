"""Cursor space: the paper's 3D display (section 5).

A ground plane y = 0 (y up) and a 3D cursor drawn as a pole whose base moves on the ground,
with the cursor at its top. The cursor lives in an axis-aligned box, in display metres; the
default box is x in [-0.20, 0.20], y in [0.0, 0.30], z in [-0.20, 0.20].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Workspace:
    """The axis-aligned box the cursor moves in (display metres, world frame, y up)."""

    low: tuple[float, float, float] = (-0.20, 0.0, -0.20)
    """Lower corner (x, y, z). Its y is the ground plane the pole stands on."""
    high: tuple[float, float, float] = (0.20, 0.30, 0.20)
    """Upper corner (x, y, z). Its y is the highest cursor (top of the tallest pole)."""

    def __post_init__(self) -> None:
        low = np.asarray(self.low, dtype=float)
        high = np.asarray(self.high, dtype=float)
        if low.shape != (3,) or high.shape != (3,):
            raise ValueError(f"low and high must have 3 coordinates (x, y, z), got {self.low!r} and {self.high!r}")
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(low < high)):
            raise ValueError(f"need finite low < high on every axis, got low={self.low!r}, high={self.high!r}")
        object.__setattr__(self, "low", tuple(float(v) for v in low))
        object.__setattr__(self, "high", tuple(float(v) for v in high))

    # ------------------------------------------------------------------ derived quantities
    @property
    def ground_y(self) -> float:
        """Height of the ground plane (m): the lowest cursor height."""
        return self.low[1]

    @property
    def centre(self) -> np.ndarray:
        """Centre of the box, shape (3,)."""
        return (np.asarray(self.low) + np.asarray(self.high)) / 2.0

    @property
    def size(self) -> np.ndarray:
        """Edge lengths (x, y, z) of the box (m), shape (3,)."""
        return np.asarray(self.high) - np.asarray(self.low)

    def bounds(self, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Corners (low, high), each shape (3,), of the box shrunk by ``margin`` on every side.

        A sphere of radius ``margin`` lies inside the workspace exactly when its centre lies
        in the shrunk box. Raises ``ValueError`` when the margin leaves no box.
        """
        low = np.asarray(self.low) + margin
        high = np.asarray(self.high) - margin
        if np.any(low > high):
            raise ValueError(f"margin {margin} m leaves no room in a workspace of size {self.size.tolist()} m")
        return low, high

    # ------------------------------------------------------------------ operations
    def clip(self, p: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Clamp points into the box (shrunk by ``margin``). p: shape (3,) or (n, 3); same shape back."""
        low, high = self.bounds(margin)
        return np.clip(np.asarray(p, dtype=float), low, high)

    def contains(self, p: np.ndarray, margin: float = 0.0) -> bool | np.ndarray:
        """Whether points lie in the box shrunk by ``margin`` (boundary included).

        p: shape (3,) -> bool; shape (n, 3) -> bool array (n,). With ``margin = r`` this says
        whether a sphere of radius r centred at p lies wholly inside the workspace.
        """
        low, high = self.bounds(margin)
        p = np.asarray(p, dtype=float)
        inside = np.all((p >= low) & (p <= high), axis=-1)
        return bool(inside) if inside.ndim == 0 else inside

    def sample(self, rng: np.random.Generator, margin: float = 0.0) -> np.ndarray:
        """A point drawn uniformly from the box shrunk by ``margin``, shape (3,)."""
        low, high = self.bounds(margin)
        return rng.uniform(low, high)

    def pole_base(self, p: np.ndarray) -> np.ndarray:
        """Foot of the cursor's pole on the ground plane: (x, ground_y, z). p: (3,) or (n, 3)."""
        base = np.array(p, dtype=float)
        base[..., 1] = self.ground_y
        return base


DEFAULT_WORKSPACE = Workspace()
"""The 3D-mouse display's cursor box: x, z in [-0.20, 0.20] m, y in [0, 0.30] m."""
