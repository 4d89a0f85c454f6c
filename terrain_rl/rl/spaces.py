"""Spaces described as JSON (no torch): what a policy file records to tell whether it fits an env."""

from __future__ import annotations

import numpy as np


def describe_space(space) -> dict:
    """A JSON description of a gymnasium space, enough to tell whether a policy fits an env."""
    from gymnasium import spaces

    if isinstance(space, spaces.Dict):
        return {"type": "Dict", "spaces": {k: describe_space(s) for k, s in space.spaces.items()}}
    if isinstance(space, spaces.Box):
        return {"type": "Box", "shape": list(space.shape), "dtype": str(space.dtype),
                "low": np.asarray(space.low, dtype=float).ravel().tolist()[:8],
                "high": np.asarray(space.high, dtype=float).ravel().tolist()[:8]}
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    return {"type": type(space).__name__, "repr": repr(space)}
