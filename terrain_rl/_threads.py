"""How many cores this process may run on: the default thread count of the compiled kernels' thread pools."""

from __future__ import annotations

import os


def available_threads() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1
