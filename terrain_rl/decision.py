"""The decision step: feature layers → decision layers, and ``build_costmap``, the pipeline that ends in it.

:class:`CostMethod` is the protocol of every decision: ``decide(features)`` takes the feature layers of
:func:`~terrain_rl.features.layers.grid_features` and returns at least ``cost`` and ``passable``.
:class:`ThresholdBaseline` is the paper's (continuity over 10 cm is lethal, normalised roughness over 0.5 a
hazard); the saliency classifier's ``ClassifierCostMethod`` (:mod:`terrain_rl.classify`) is the other.
:func:`build_costmap` runs points → :func:`~terrain_rl.features.grid.bin_points` → feature layers → a cost method
→ :class:`~terrain_rl.costmap.CostMap`; :func:`grid_layers` is its stages before the decision, for callers that
decide later (the classifier's evaluation).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .costmap import COSTMAP_VERSION, CostMap
from .errors import InputError
from .features.grid import GridStats, bin_points
from .features.layers import DEFAULT_MIN_POINTS, grid_features
from .grid import MAX_CELLS, GridSpec, as_points, check_grid_size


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
#: How the step test measures a height step: the paper's raw neighbour difference, or with the plane removed.
STEP_TESTS = ("paper", "plane")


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
        step: which height step is held against ``continuity_threshold``. ``"paper"`` (the default here, and
            what the paper's reproduction figures use) is its continuity, the largest raw height difference to
            a neighbour, so every slope steeper than threshold / cell size is lethal. ``"plane"`` (the default
            of the world map, the envs and the command line) takes ``step_plane``, the step with the local
            plane removed, and ``max_rise``, the rise of a cell's highest point over its ground, so a smooth
            ramp passes at any cell size while a step on it, or a small rock sharing a cell with ground, is
            still lethal.
        slope_threshold: radians, or None (the paper's rule has none); a cell whose ``surface_slope`` is steeper
            is lethal (``hazard_slope``). The plane-removed step passes any smooth surface, so the world map
            sets it to the rover's steepest climb: a rock's flank is smooth, but too steep.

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
    step: str = "paper"
    slope_threshold: float | None = None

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
        if self.slope_threshold is not None and not (
                isinstance(self.slope_threshold, (int, float)) and 0 < self.slope_threshold < np.pi / 2):
            raise InputError(f"slope_threshold must be an angle in (0, π/2) radians, or None, got "
                             f"{self.slope_threshold!r}")
        if self.step not in STEP_TESTS:
            raise InputError(f"step must be one of {STEP_TESTS} (the paper's continuity, or the step with the "
                             f"local plane removed), got {self.step!r}")

    def describe(self) -> dict:
        return {
            "method": "ThresholdBaseline",
            "continuity_threshold": self.continuity_threshold,
            "roughness_threshold": self.roughness_threshold,
            "normalization": self.normalization,
            "roughness_scale": self.roughness_scale,
            "min_points": self.min_points,
            "step": self.step,
            "slope_threshold": self.slope_threshold,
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

    def reach_cells(self) -> int | None:
        """How many cells either side of a cell its decision reads features from: 0 with ``"fixed"``
        normalisation; None with ``"minmax"`` or ``"rank"``, which rescale over every candidate cell, so a cell's
        decision depends on the whole map (callers that decide a window of the map must decide all of it)."""
        return 0 if self.normalization == "fixed" else None

    def step_height(self, features: dict[str, np.ndarray]) -> np.ndarray:
        """The height step each cell's step test compares with ``continuity_threshold`` (NaN unknown)."""
        if self.step == "paper":
            return features["continuity"]
        missing = [name for name in ("step_plane", "max_rise") if name not in features]
        if missing:
            raise InputError(f"step='plane' needs the feature layers {', '.join(missing)}; build the features "
                             "with grid_features, or use step='paper'")
        step_plane, rise = features["step_plane"], features["max_rise"]
        return np.where(np.isnan(step_plane), rise, np.where(np.isnan(rise), step_plane,
                                                             np.maximum(step_plane, rise)))

    def geometric_hazards(self, features: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(step height, steep, tilted): the step each cell's test compares (NaN unknown), the cells whose step
        exceeds ``continuity_threshold``, and those steeper than ``slope_threshold`` (none without one). These are
        the rover's physical limits, which hold whatever a cell's roughness or a classifier says."""
        continuity = self.step_height(features)
        with np.errstate(invalid="ignore"):
            steep = continuity > self.continuity_threshold
            tilted = np.zeros(continuity.shape, bool)
            if self.slope_threshold is not None:
                if "surface_slope" not in features:
                    raise InputError("slope_threshold needs the feature layer surface_slope; build the features "
                                     "with grid_features")
                tilted = features["surface_slope"] > self.slope_threshold
        return continuity, steep, tilted

    def slope_layers(self, features: dict[str, np.ndarray], tilted: np.ndarray) -> dict[str, np.ndarray]:
        """``{"hazard_slope": …}`` (1/0, NaN where the slope is unknown) for a method with a slope limit, else
        ``{}``: the decision layer of ``tilted`` from :meth:`geometric_hazards`."""
        if self.slope_threshold is None:
            return {}
        return {"hazard_slope": np.where(np.isfinite(features["surface_slope"]), tilted, np.nan)}

    def decide(self, features: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        continuity, steep, tilted = self.geometric_hazards(features)
        roughness = features["roughness"]
        with np.errstate(invalid="ignore"):
            continuity_ok = (continuity <= self.continuity_threshold) & ~tilted
        candidates = continuity_ok & np.isfinite(roughness)
        normalized = self.normalize_roughness(roughness, candidates)
        with np.errstate(invalid="ignore"):
            rough = normalized > self.roughness_threshold
        passable = np.full(roughness.shape, np.nan)
        passable[candidates] = 1.0
        passable[candidates & rough] = 0.0
        passable[steep | tilted] = 0.0
        cost = np.where(passable == 1.0, normalized, np.nan)
        cost[passable == 0.0] = 1.0
        return {**self.slope_layers(features, tilted),
            "roughness_normalized": normalized,
            "hazard_continuity": np.where(np.isfinite(continuity), steep, np.nan),
            "hazard_roughness": np.where(candidates, rough, np.nan),
            "passable": passable,
            "cost": cost,
        }


def build_costmap(points, grid: GridSpec | None = None, method: CostMethod | None = None, *,
                  cells: int = 100, resolution: float | None = None, fill_holes: bool = True,
                  source: str | None = None, max_cells: int | None = MAX_CELLS) -> CostMap:
    """Points → grid statistics → feature layers → decision → :class:`CostMap`.

    Args:
        points: (N, 3) x, y, z in metres (base frame). Rows with NaN/inf are dropped with a warning.
        grid: the grid; default ``GridSpec.covering(points, cells, resolution)``.
        method: a :class:`CostMethod`; default ``ThresholdBaseline()``.
        cells / resolution: for the default grid (the paper's 100 × 100, or a fixed cell size).
        fill_holes: fill the elevation layer bilinearly (the paper); filled cells keep certainty 0 and unknown
            passability.
        source: free text recorded in the metadata (a file name, "emulator", …).
        max_cells: refuse a grid of more cells (:data:`~terrain_rl.grid.MAX_CELLS` by default) before
            allocating it; ``None`` for no limit.
    """
    start = time.perf_counter()
    method = ThresholdBaseline() if method is None else method
    if not hasattr(method, "decide"):
        raise InputError(
            f"method must be a cost method with a decide(features) method, e.g. ThresholdBaseline(); "
            f"got {type(method).__name__}"
        )
    min_points = getattr(method, "min_points", DEFAULT_MIN_POINTS)
    stats, features = grid_layers(points, grid, cells=cells, resolution=resolution, min_points=min_points,
                                  fill_holes=fill_holes, max_cells=max_cells)
    total = stats.points_used + stats.points_dropped_nonfinite + stats.points_outside
    if stats.points_dropped_nonfinite:
        warnings.warn(
            f"dropped {stats.points_dropped_nonfinite} of {total} points with NaN or infinite "
            "coordinates", stacklevel=2,
        )
    decision = method.decide(features)
    layers = {**features, **decision}
    metadata = {
        "format_version": COSTMAP_VERSION,
        "method": method.describe(),
        "source": source or "points",
        "points_total": int(total),
        "points_used": stats.points_used,
        "points_dropped_nonfinite": stats.points_dropped_nonfinite,
        "points_outside": stats.points_outside,
        "fill_holes": bool(fill_holes),
        "seconds": time.perf_counter() - start,
    }
    return CostMap(stats.grid, layers, metadata)


def grid_layers(points, grid: GridSpec | None = None, *, cells: int = 100, resolution: float | None = None,
                min_points: int = DEFAULT_MIN_POINTS, fill_holes: bool = True,
                max_cells: int | None = MAX_CELLS) -> tuple[GridStats, dict]:
    """The pipeline's stages before the decision, as :func:`build_costmap` runs them: points →
    :func:`~terrain_rl.features.grid.bin_points` → :func:`~terrain_rl.features.layers.grid_features`.

    Returns the grid statistics (each point's cell, the counts) and the feature layers; arguments as for
    :func:`build_costmap` (``min_points`` is the cost method's).
    """
    array = as_points(points)
    if array.shape[0] == 0:
        raise InputError("the point cloud is empty: a cost map needs at least one point")
    if grid is None:
        grid = GridSpec.covering(array, cells=cells, resolution=resolution, max_cells=max_cells)
    check_grid_size(grid.shape, max_cells=max_cells)
    stats = bin_points(array, grid)
    return stats, grid_features(stats, min_points=min_points, fill=fill_holes)
