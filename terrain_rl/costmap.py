"""The cost map, the paper's threshold decision (the baseline), and ``build_costmap``.

A :class:`CostMap` is a :class:`~terrain_rl.grid.GridSpec`, named float32 layers of the grid's shape
(NaN = unknown) and metadata. Every producer (the threshold baseline, the saliency classifier) fills the same
type, so planners, exporters, environments and evaluations take either.
"""

from __future__ import annotations

import json
import time
import warnings
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ._npz import read_versioned_npz
from .errors import FileFormatError, InputError
from .features.grid import bin_points
from .features.layers import DEFAULT_MIN_POINTS, grid_features
from .grid import GridSpec, as_points

COSTMAP_FORMAT = "terrain_rl.costmap"
COSTMAP_VERSION = 1

#: Layers every cost map has.
REQUIRED_LAYERS = ("elevation", "roughness", "continuity", "certainty", "cost", "passable")


class CostMap:
    """Named float32 layers on a grid, plus metadata.

    Args:
        grid: the :class:`GridSpec`.
        layers: name → array of the grid's shape; stored as float32, NaN = unknown. Must include
            ``elevation``, ``roughness``, ``continuity``, ``certainty``, ``cost`` (0 free … 1 worst) and
            ``passable`` (1 passable, 0 lethal, NaN unknown).
        metadata: JSON-serialisable dict (method, parameters, source, timing, point counts …).
    """

    def __init__(self, grid: GridSpec, layers: dict, metadata: dict | None = None):
        if not isinstance(grid, GridSpec):
            raise InputError(f"grid must be a GridSpec, got {type(grid).__name__}")
        self.grid = grid
        self.layers: dict[str, np.ndarray] = {}
        for name, values in layers.items():
            array = np.asarray(values, dtype=np.float32)
            if array.shape != grid.shape:
                raise InputError(f"layer {name!r} has shape {array.shape}, the grid is {grid.shape}")
            self.layers[str(name)] = array
        missing = [name for name in REQUIRED_LAYERS if name not in self.layers]
        if missing:
            raise InputError(f"a cost map needs the layers {', '.join(missing)}")
        self.metadata = dict(metadata or {})
        self.metadata.setdefault("format_version", COSTMAP_VERSION)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.layers[name]
        except KeyError:
            raise KeyError(f"no layer {name!r}; this map has {sorted(self.layers)}") from None

    def __contains__(self, name: str) -> bool:
        return name in self.layers

    @property
    def cost(self) -> np.ndarray:
        return self.layers["cost"]

    @property
    def passable(self) -> np.ndarray:
        return self.layers["passable"]

    @property
    def known(self) -> np.ndarray:
        """Cells whose passability is known."""
        return np.isfinite(self.layers["passable"])

    @property
    def lethal(self) -> np.ndarray:
        return self.layers["passable"] == 0

    def summary(self) -> dict:
        """Cell counts: passable, impassable (lethal), unknown; plus the metadata's point counts."""
        passable = self.layers["passable"]
        out = {
            "cells": int(passable.size),
            "passable": int(np.count_nonzero(passable == 1)),
            "impassable": int(np.count_nonzero(passable == 0)),
            "unknown": int(np.count_nonzero(~np.isfinite(passable))),
        }
        for key in ("points_used", "points_dropped_nonfinite", "points_outside", "seconds"):
            if key in self.metadata:
                out[key] = self.metadata[key]
        return out

    def save(self, path) -> None:
        """Write the map as ``.npz`` without pickle: layers as arrays, grid and metadata as JSON."""
        arrays = {
            "__format__": np.array(COSTMAP_FORMAT),
            "__version__": np.array(COSTMAP_VERSION),
            "__grid__": np.array(json.dumps(self.grid.to_dict())),
            "__metadata__": np.array(json.dumps(self.metadata, default=_json_default)),
        }
        for name, values in self.layers.items():
            arrays[f"layer:{name}"] = values
        np.savez_compressed(path, **arrays)

    @classmethod
    def load(cls, path) -> CostMap:
        """Read a map written by :meth:`save`. Wrong or corrupt files raise :class:`FileFormatError`."""
        with read_versioned_npz(path, format_key="__format__", version_key="__version__",
                                expected_format=COSTMAP_FORMAT, max_version=COSTMAP_VERSION, kind="cost map",
                                writer="CostMap.save") as data:
            grid = GridSpec.from_dict(json.loads(str(data["__grid__"])))
            metadata = json.loads(str(data["__metadata__"]))
            layers = {name[len("layer:"):]: data[name] for name in data.files if name.startswith("layer:")}
        try:
            return cls(grid, layers, metadata)
        except InputError as exc:
            raise FileFormatError(f"{path}: inconsistent cost map ({exc})") from exc


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"metadata value {value!r} is not JSON-serialisable")


@runtime_checkable
class CostMethod(Protocol):
    """Turns feature layers into decision layers. Implemented by :class:`ThresholdBaseline` and the
    classifiers of :mod:`terrain_rl.classify`.

    ``decide`` receives the float64 feature layers of :func:`~terrain_rl.features.layers.grid_features` and
    returns at least ``cost`` and ``passable`` (plus any extra layers, e.g. class probabilities).
    """

    def decide(self, features: dict[str, np.ndarray]) -> dict[str, np.ndarray]: ...

    def describe(self) -> dict: ...


NORMALIZATIONS = ("minmax", "rank", "fixed")


@dataclass
class ThresholdBaseline:
    """The paper's decision: continuity over 10 cm is impassable; normalised roughness over 0.5 is a hazard.

    Args:
        continuity_threshold: metres; a cell whose largest height step to a neighbour exceeds it is lethal.
        roughness_threshold: on the normalised roughness (0 … 1); above it the cell is a hazard.
        normalization: how raw roughness (λmin, m²) becomes 0 … 1, over the cells that pass continuity:
            ``"minmax"`` (default): (λ − min) / (max − min), the paper's "relative roughness";
            ``"rank"``: the fraction of those cells that are smoother, so 0.5 is literally the paper's
            "easiest 50 %";
            ``"fixed"``: λ / ``roughness_scale`` clipped to 1, the same meaning in every scan (for deployment).
        roughness_scale: m², the roughness that maps to 1 with ``"fixed"``.
        min_points: the fewest points for PCA; cells with fewer have unknown roughness and passability.

    Decision layers: ``roughness_normalized``; ``hazard_continuity`` and ``hazard_roughness`` (1/0);
    ``passable`` (1 passes both, 0 lethal, NaN unknown); ``cost`` (the normalised roughness of passable
    cells, 1 for lethal ones, NaN unknown). A cell is unknown when it has too few points for PCA or no known
    neighbour for continuity; a continuity failure is lethal even where roughness is unknown.
    """

    continuity_threshold: float = 0.10
    roughness_threshold: float = 0.5
    normalization: str = "minmax"
    roughness_scale: float = 1e-3
    min_points: int = DEFAULT_MIN_POINTS

    def __post_init__(self):
        if not np.isfinite(self.continuity_threshold) or self.continuity_threshold <= 0:
            raise InputError(f"continuity_threshold must be a positive number of metres, "
                             f"got {self.continuity_threshold}")
        if not 0 <= self.roughness_threshold <= 1:
            raise InputError(f"roughness_threshold is on normalised roughness and must be in [0, 1], "
                             f"got {self.roughness_threshold}")
        if self.normalization not in NORMALIZATIONS:
            raise InputError(f"normalization must be one of {NORMALIZATIONS}, got {self.normalization!r}")
        if not np.isfinite(self.roughness_scale) or self.roughness_scale <= 0:
            raise InputError(f"roughness_scale must be a positive number of m², got {self.roughness_scale}")

    def describe(self) -> dict:
        return {
            "method": "ThresholdBaseline",
            "continuity_threshold": self.continuity_threshold,
            "roughness_threshold": self.roughness_threshold,
            "normalization": self.normalization,
            "roughness_scale": self.roughness_scale,
            "min_points": self.min_points,
        }

    def normalize_roughness(self, roughness: np.ndarray, candidates: np.ndarray) -> np.ndarray:
        """Normalised roughness (0 … 1) of ``candidates`` cells, NaN elsewhere."""
        out = np.full(roughness.shape, np.nan)
        values = roughness[candidates]
        if values.size == 0:
            return out
        if self.normalization == "fixed":
            out[candidates] = np.clip(values / self.roughness_scale, 0.0, 1.0)
        elif self.normalization == "rank":
            order = np.argsort(np.argsort(values, kind="stable"), kind="stable")
            out[candidates] = order / max(values.size - 1, 1)
        else:
            lo, hi = float(values.min()), float(values.max())
            out[candidates] = (values - lo) / (hi - lo) if hi > lo else 0.0
        return out

    def decide(self, features: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        continuity = features["continuity"]
        roughness = features["roughness"]
        with np.errstate(invalid="ignore"):
            steep = continuity > self.continuity_threshold
            continuity_ok = continuity <= self.continuity_threshold
        candidates = continuity_ok & np.isfinite(roughness)
        normalized = self.normalize_roughness(roughness, candidates)
        with np.errstate(invalid="ignore"):
            rough = normalized > self.roughness_threshold
        passable = np.full(roughness.shape, np.nan)
        passable[candidates] = 1.0
        passable[candidates & rough] = 0.0
        passable[steep] = 0.0
        cost = np.where(passable == 1.0, normalized, np.nan)
        cost[passable == 0.0] = 1.0
        return {
            "roughness_normalized": normalized,
            "hazard_continuity": np.where(np.isfinite(continuity), steep, np.nan),
            "hazard_roughness": np.where(candidates, rough, np.nan),
            "passable": passable,
            "cost": cost,
        }


def build_costmap(points, grid: GridSpec | None = None, method: CostMethod | None = None, *,
                  cells: int = 100, resolution: float | None = None, fill_holes: bool = True,
                  source: str | None = None) -> CostMap:
    """Points → grid statistics → feature layers → decision → :class:`CostMap`.

    Args:
        points: (N, 3) x, y, z in metres (base frame). Rows with NaN/inf are dropped with a warning.
        grid: the grid; default ``GridSpec.covering(points, cells, resolution)``.
        method: a :class:`CostMethod`; default ``ThresholdBaseline()``.
        cells / resolution: for the default grid (the paper's 100 × 100, or a fixed cell size).
        fill_holes: fill the elevation layer bilinearly (the paper); filled cells keep certainty 0 and unknown
            passability.
        source: free text recorded in the metadata (a file name, "emulator", …).
    """
    start = time.perf_counter()
    method = ThresholdBaseline() if method is None else method
    if not hasattr(method, "decide"):
        raise InputError(
            f"method must be a cost method with a decide(features) method, e.g. ThresholdBaseline(); "
            f"got {type(method).__name__}"
        )
    array = as_points(points)
    if array.shape[0] == 0:
        raise InputError("the point cloud is empty: a cost map needs at least one point")
    if grid is None:
        grid = GridSpec.covering(array, cells=cells, resolution=resolution)
    stats = bin_points(array, grid)
    if stats.points_dropped_nonfinite:
        warnings.warn(
            f"dropped {stats.points_dropped_nonfinite} of {array.shape[0]} points with NaN or infinite "
            "coordinates", stacklevel=2,
        )
    min_points = getattr(method, "min_points", DEFAULT_MIN_POINTS)
    features = grid_features(stats, min_points=min_points, fill=fill_holes)
    decision = method.decide(features)
    layers = {**features, **decision}
    metadata = {
        "format_version": COSTMAP_VERSION,
        "method": method.describe(),
        "source": source or "points",
        "points_total": int(array.shape[0]),
        "points_used": stats.points_used,
        "points_dropped_nonfinite": stats.points_dropped_nonfinite,
        "points_outside": stats.points_outside,
        "fill_holes": bool(fill_holes),
        "seconds": time.perf_counter() - start,
    }
    return CostMap(grid, layers, metadata)
