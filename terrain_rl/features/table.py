"""The feature table: a feature matrix with its column names, which point and cell features both fill."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError


@dataclass
class FeatureTable:
    """A feature matrix with its column names: what the classifiers are fitted on and predict from.

    ``numpy.asarray(table)`` gives the (N, F) float64 values, so any scikit-learn estimator takes it; the
    terrain_rl classifiers also record ``names`` and refuse a table with a different feature set.

    Attributes:
        values: (N, F) float64; NaN where a feature is undefined (too few neighbours).
        names: F column names.
        neighbors: (N, S) neighbour counts per scale (point features only), else None.
    """

    values: np.ndarray
    names: tuple[str, ...]
    neighbors: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        self.values = np.asarray(self.values, dtype=np.float64)
        self.names = tuple(str(n) for n in self.names)
        if self.values.ndim != 2 or self.values.shape[1] != len(self.names):
            raise InputError(f"a feature table needs (N, {len(self.names)}) values for its {len(self.names)} "
                             f"names, got shape {self.values.shape}")

    def __array__(self, dtype=None, copy=None):
        return self.values if dtype is None else self.values.astype(dtype)

    def __len__(self) -> int:
        return self.values.shape[0]

    @property
    def shape(self) -> tuple[int, int]:
        return self.values.shape

    @property
    def feature_names(self) -> tuple[str, ...]:
        return self.names

    @property
    def valid(self) -> np.ndarray:
        """Rows whose features are all finite."""
        return np.isfinite(self.values).all(axis=1)

    def column(self, name: str) -> np.ndarray:
        try:
            return self.values[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"no feature {name!r}; this table has {list(self.names)}") from None

    def select(self, rows) -> FeatureTable:
        """The table restricted to ``rows`` (mask or indices)."""
        neighbors = None if self.neighbors is None else self.neighbors[rows]
        return FeatureTable(self.values[rows], self.names, neighbors, dict(self.info))

    def join(self, other: FeatureTable) -> FeatureTable:
        """Columns of both tables side by side (same rows)."""
        if len(other) != len(self):
            raise InputError(f"cannot join feature tables of {len(self)} and {len(other)} rows")
        clash = set(self.names) & set(other.names)
        if clash:
            raise InputError(f"feature tables share the columns {sorted(clash)}")
        return FeatureTable(np.hstack([self.values, other.values]), self.names + other.names,
                            self.neighbors if self.neighbors is not None else other.neighbors,
                            {**other.info, **self.info})
