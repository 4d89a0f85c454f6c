"""How many cores this process may run on: the default thread count of the compiled kernels' thread pools, and
the check of a thread count a caller gives."""

from __future__ import annotations

import os

from .errors import InputError


def available_threads() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def check_threads(value, name: str) -> None:
    """A thread count argument (``n_jobs`` of an estimator, ``threads`` of a pool): None (every core) or a
    positive whole number."""
    if value is not None and (isinstance(value, bool) or int(value) != value or value < 1):
        raise InputError(f"{name} must be a positive whole number or None (every core), got {value!r}")
