"""Timing and progress helpers shared by the studies and benchmarks."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TypeVar

__all__ = ["best_time", "progress", "progress_count"]

T = TypeVar("T")


def best_time(fn: Callable[[], T], repeats: int) -> tuple[float, T]:
    """Minimum wall time [s] over ``repeats`` (≥ 1) calls of ``fn``, and the last return value.

    The minimum is the least noisy estimator on a shared machine.
    """
    start = time.perf_counter()
    value = fn()
    best = time.perf_counter() - start
    for _ in range(max(1, repeats) - 1):
        start = time.perf_counter()
        value = fn()
        best = min(best, time.perf_counter() - start)
    return best, value


def progress(label: str, message: str) -> None:
    """One progress line ``[label] message`` on standard error."""
    print(f"[{label}] {message}", file=sys.stderr, flush=True)


def progress_count(label: str, done: int, total: int) -> None:
    """An in-place counter ``[label] done/total`` on standard error (newline when finished)."""
    end = "" if done < total else "\n"
    print(f"\r[{label}] {done}/{total}", end=end, file=sys.stderr, flush=True)
