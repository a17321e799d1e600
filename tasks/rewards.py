"""The bounded shaping primitive shared by the tasks (after dm_control's ``rewards.tolerance``)."""

from __future__ import annotations

import numpy as np

SIGMOIDS = ("gaussian", "linear", "long_tail")


def _sigmoid(x: np.ndarray, value_at_1: float, kind: str) -> np.ndarray:
    """A decreasing map of scaled distance x >= 0 with value 1 at x = 0 and ``value_at_1`` at x = 1."""
    if kind == "gaussian":
        scale = np.sqrt(-2.0 * np.log(value_at_1))
        return np.exp(-0.5 * (x * scale) ** 2)
    if kind == "linear":
        scaled = x * (1.0 - value_at_1)
        return np.where(scaled < 1.0, 1.0 - scaled, 0.0)
    if kind == "long_tail":
        scale = np.sqrt(1.0 / value_at_1 - 1.0)
        return 1.0 / ((x * scale) ** 2 + 1.0)
    raise ValueError(f"sigmoid must be one of {SIGMOIDS}, got {kind!r}")


def tolerance(
    x: float | np.ndarray,
    bounds: tuple[float, float] = (0.0, 0.0),
    margin: float = 0.0,
    sigmoid: str = "gaussian",
    value_at_margin: float = 0.1,
) -> float | np.ndarray:
    """1 when ``x`` lies in ``bounds``, decaying smoothly to 0 outside; values in [0, 1].

    With d the distance from x to the interval [lower, upper] (0 inside):

    - ``margin == 0``: 1 inside, 0 outside (an indicator);
    - ``margin > 0``: ``s(d / margin)`` where s(0) = 1 and s(1) = ``value_at_margin``:
      "gaussian" ``exp(-½ (u·k)²)`` with ``k = sqrt(-2 ln v)``; "linear" ``max(0, 1 - u (1 - v))``
      (reaches 0 at ``u = 1 / (1 - v)``); "long_tail" ``1 / ((u·k)² + 1)`` with ``k = sqrt(1/v - 1)``.

    x: scalar (float back) or array (array of the same shape back). Units of x, bounds and margin
    agree (metres for distances).
    """
    lower, upper = bounds
    if lower > upper:
        raise ValueError(f"bounds must be (lower, upper) with lower <= upper, got {bounds!r}")
    if margin < 0:
        raise ValueError(f"margin must be >= 0, got {margin}")
    if not 0.0 < value_at_margin < 1.0:
        raise ValueError(f"value_at_margin must lie in (0, 1), got {value_at_margin}")
    if sigmoid not in SIGMOIDS:
        raise ValueError(f"sigmoid must be one of {SIGMOIDS}, got {sigmoid!r}")
    x_arr = np.asarray(x, dtype=float)
    in_bounds = (x_arr >= lower) & (x_arr <= upper)
    if margin == 0.0:
        value = np.where(in_bounds, 1.0, 0.0)
    else:
        d = np.where(x_arr < lower, lower - x_arr, x_arr - upper) / margin
        value = np.where(in_bounds, 1.0, _sigmoid(np.maximum(d, 0.0), value_at_margin, sigmoid))
    return float(value) if value.ndim == 0 else value
