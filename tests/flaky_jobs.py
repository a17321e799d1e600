"""Job functions for the engine tests (importable by the workers: tests/ is on their path)."""

from __future__ import annotations

from pathlib import Path


def fail_once(marker: str, value: int) -> dict:
    """Raises the first time it is called for `marker` (a file path it then creates), then succeeds."""
    path = Path(marker)
    if not path.exists():
        path.write_text("failed once")
        raise RuntimeError(f"first attempt fails on purpose ({marker})")
    return {"row": {"value": value}}


def always_fail(value: int) -> dict:
    raise RuntimeError(f"this job always fails (value {value})")


def mark_later(marker: str, seconds: float, value: int) -> dict:
    """Sleeps `seconds`, then creates the file `marker`: a job still running when its worker is stopped leaves none."""
    import time

    time.sleep(seconds)
    Path(marker).write_text("finished")
    return {"row": {"value": value}}
