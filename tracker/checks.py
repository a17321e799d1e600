"""Checks of the public API's arguments: a ValueError that names the argument and says what
was expected, before a bad value turns into a NaN, a hang or a deep traceback later."""

from __future__ import annotations

import math
import numbers

import numpy as np


def number(what: str, value: object, *, minimum: float | None = None, positive: bool = False,
           unit: str = "", infinite_ok: bool = False) -> float:
    """`value` as a float when it is a finite real number (not a bool; > 0 when `positive`,
    >= `minimum` when given; +inf too when `infinite_ok`, for settings where it means "never"),
    else ValueError: "camera_hz must be a finite number > 0 Hz, got nan"."""
    bound = " > 0" if positive else f" >= {minimum:g}" if minimum is not None else ""
    expected = f"a {'' if infinite_ok else 'finite '}number{bound}{' ' + unit if unit else ''}"
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or math.isnan(value) or (
            math.isinf(value) and not (infinite_ok and value > 0)):
        raise ValueError(f"{what} must be {expected}, got {value!r}")
    if (positive and not value > 0) or (minimum is not None and not value >= minimum):
        raise ValueError(f"{what} must be {expected}, got {value!r}")
    return float(value)


def integer(what: str, value: object, *, minimum: int) -> int:
    """`value` as an int when it is an integer (not a bool) >= `minimum`, else ValueError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{what} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def seed(what: str, value: object) -> int | None:
    """A seed: None (fresh entropy) or an integer >= 0, as numpy takes them; else ValueError."""
    return None if value is None else integer(what, value, minimum=0)


def generator(what: str, value: object) -> np.random.Generator:
    """`value` when it is a numpy Generator, else ValueError saying how to make one."""
    if not isinstance(value, np.random.Generator):
        raise ValueError(f"{what} must be a numpy.random.Generator (np.random.default_rng(seed)), "
                         f"got {type(value).__name__}")
    return value
