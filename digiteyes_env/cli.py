"""Argument types and the output folder shared by the command lines in scripts/.

A value argparse can check is checked while parsing, so a typo ends in one line naming the
valid choices (exit status 2) instead of a traceback after minutes of setup, and before any
output folder exists:

    parser.add_argument("--env", type=env_id, default="DigitEyes/Pointing-v0", help=...)
    parser.add_argument("--out", type=out_dir, required=True, help=...)
    parser.add_argument("--mappings", type=comma_separated(mapping_preset), default=["plain"], help=...)
    args = parser.parse_args()
    with output_folder(args.out) as out:   # created here; removed again if the run fails empty
        ...
"""

from __future__ import annotations

import argparse
import ast
import ctypes
import dataclasses
import difflib
import inspect
import math
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from digiteyes_env import ENV_IDS


def choice(value: str, choices: Sequence[str], what: str) -> str:
    """`value` if it is one of `choices`, else an argparse error naming them (and the nearest one).

    For values checked inside a type function (each item of a comma-separated list, say); a
    plain option can use argparse's own ``choices=``.
    """
    if value in choices:
        return value
    near = difflib.get_close_matches(value, choices, n=1)
    hint = f" (did you mean {near[0]}?)" if near else ""
    raise argparse.ArgumentTypeError(f"unknown {what} {value!r}{hint}; choose from {', '.join(choices)}")


def env_id(value: str) -> str:
    """argparse type: the gymnasium id of a DigitEyes env (`digiteyes_env.ENV_IDS`)."""
    return choice(value, ENV_IDS, "env id")


def rig_name(value: str) -> str:
    """argparse type: the name of a camera rig (`digiteyes_env.RIG_NAMES`)."""
    from digiteyes_env import RIG_NAMES

    return choice(value, RIG_NAMES, "rig")


def mapping_preset(value: str) -> str:
    """argparse type: the name of an interface mapping preset (`digiteyes_env.interface.MAPPING_PRESETS`)."""
    from digiteyes_env.interface import MAPPING_PRESETS

    return choice(value, tuple(MAPPING_PRESETS), "mapping")


def hand_shape(value: str) -> str:
    """argparse type: a named user hand of the envs' ``hand_shape`` (`digiteyes_env.envs.HAND_SHAPES`:
    "nominal", the preset hand; "population", a new ANSUR II hand every episode, calibrated at reset)."""
    from digiteyes_env.envs import HAND_SHAPES

    return choice(value, HAND_SHAPES, "hand shape")


def comma_separated(item: Callable[[str], object]) -> Callable[[str], list]:
    """argparse type of a comma-separated list whose every item is checked by the type `item`:
    ``type=comma_separated(mapping_preset)`` turns "plain,one_euro" into ["plain", "one_euro"]."""

    def parse(value: str) -> list:
        items = [part.strip() for part in value.split(",") if part.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"expected a comma-separated list, got {value!r}")
        return [item(part) for part in items]

    parse.__name__ = f"comma-separated {getattr(item, '__name__', 'value')}"  # argparse's error names it
    return parse


def rng_seed(value: str) -> int:
    """argparse type: a seed, an integer >= 0 (what numpy and gymnasium take)."""
    try:
        number = int(value)
    except ValueError:
        number = -1
    if number < 0:
        raise argparse.ArgumentTypeError(f"expected a seed, an integer >= 0, got {value!r}")
    return number


def non_negative(value: str) -> float:
    """argparse type: a finite number >= 0 (a noise level, a delay)."""
    return _finite(value, lambda x: x >= 0, "a finite number >= 0")


def positive(value: str) -> float:
    """argparse type: a finite number > 0 (a rate, a duration)."""
    return _finite(value, lambda x: x > 0, "a finite number > 0")


def _finite(value: str, allowed: Callable[[float], bool], expected: str) -> float:
    try:
        number = float(value)
    except ValueError:
        number = math.nan
    if not (math.isfinite(number) and allowed(number)):
        raise argparse.ArgumentTypeError(f"expected {expected}, got {value!r}")
    return number


def out_dir(value: str) -> Path:
    """argparse type: a folder to write results in; it may exist already, but nothing on the
    way to it may be a file. Nothing is created here (see `output_folder`)."""
    path = Path(value)
    for p in (path, *path.parents):
        if p.exists() and not p.is_dir():
            where = "" if p == path else f" (in its path, {str(p)!r})"
            raise argparse.ArgumentTypeError(
                f"{value!r}{where} is an existing file, not a folder: give a folder for the results")
    return path


@contextmanager
def output_folder(path: Path) -> Iterator[Path]:
    """Create `path` (and its parents) for a run's results; if the run raises and nothing was
    written, the folders this call created are removed again, so a failed run leaves no empty
    output folder behind. What a run did write stays (results survive an interrupted run)."""
    path = Path(path)
    created = [p for p in (path, *path.parents) if not p.exists()]
    path.mkdir(parents=True, exist_ok=True)
    try:
        yield path
    except BaseException:
        if created:
            _remove_if_empty(path, created)
        raise


@contextmanager
def exit_on_interrupt() -> Iterator[None]:
    """Around a script's entry point: Ctrl-C ends it with exit status 130 and one line instead
    of a traceback (what the run wrote under --out stays, `output_folder`)."""
    try:
        yield
    except (KeyboardInterrupt, ctypes.ArgumentError) as error:
        if not is_interrupt(error):
            raise
        print("interrupted: the results written so far stay under --out", file=sys.stderr)
        raise SystemExit(130) from None


def is_interrupt(error: BaseException) -> bool:
    """Whether `error` is Ctrl-C: a KeyboardInterrupt, or the ctypes.ArgumentError a ctypes call
    raises in its place when Ctrl-C lands while it converts its arguments (the GL context's
    `eglMakeCurrent` on every rendered frame: "argument 2: KeyboardInterrupt: ")."""
    return isinstance(error, KeyboardInterrupt) or (
        isinstance(error, ctypes.ArgumentError) and "KeyboardInterrupt" in str(error))


def _remove_if_empty(path: Path, created: list[Path]) -> None:
    """Remove `path` if it holds no file (empty subfolders go with it), then each of the
    `created` parents that is left empty, deepest first."""
    if any(p.is_file() or p.is_symlink() for p in path.rglob("*")):
        return
    for folder in sorted((p for p in path.rglob("*") if p.is_dir()), key=lambda p: len(p.parts), reverse=True):
        folder.rmdir()
    for folder in created:
        try:
            folder.rmdir()
        except OSError:  # not empty: something else lives there
            return


def format_ms(seconds: float) -> str:
    """A duration in whole milliseconds for progress bars and summaries: "12 ms"; "n/a" for NaN.

    A measured latency near zero comes out slightly negative (the sub-sample peak refinement of
    `tasks.metrics.latency_from_signals`, noise): it rounds to "0 ms", never "-0 ms".
    """
    if not math.isfinite(seconds):
        return "n/a"
    return f"{round(1000 * seconds)} ms"  # round gives an int, which has no negative zero


def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of a dataclass (its source parsed with ast), whitespace
    joined: the help text of a command line built from the dataclass. Raises ValueError naming
    the fields without one, so such a command line cannot leave an option unexplained."""
    tree = ast.parse(inspect.getsource(cls))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs = {}
    for node, after in zip(body, [*body[1:], None], strict=True):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(after, ast.Expr):
            if isinstance(after.value, ast.Constant) and isinstance(after.value.value, str):
                docs[node.target.id] = " ".join(after.value.value.split())
    missing = [f.name for f in dataclasses.fields(cls) if f.name not in docs]
    if missing:
        raise ValueError(f"{cls.__name__}: fields without a docstring under them: {', '.join(missing)}")
    return docs
