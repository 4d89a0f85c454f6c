"""The one JSON fallback for terrain_rl's documents: numpy scalars and arrays, and paths, as plain JSON values.

Pass it as ``json.dumps(document, default=json_default)``; cost-map metadata and the service's replies use it.
"""

from __future__ import annotations

import os

import numpy as np


def json_default(value):
    """A value ``json`` cannot write, as one it can: a numpy scalar → its Python value, an array → nested lists,
    a path → its string. Anything else raises ``TypeError``, as ``json.dumps`` expects of a ``default``."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise TypeError(f"{value!r} ({type(value).__name__}) is not JSON-serialisable")
