"""The cost map: named float32 layers on one grid, plus metadata, and its ``.npz`` file format.

A :class:`CostMap` is a :class:`~terrain_rl.grid.GridSpec`, named float32 layers of the grid's shape
(NaN = unknown) and metadata: grid_map's idea, many layers on one geometry. Only ``cost`` and ``passable`` are
required; a producer adds the layers it has (a scan's feature layers, a classifier's posteriors) and none
invents the ones it lacks. Every producer (the threshold baseline, the saliency classifier, through
:func:`terrain_rl.decision.build_costmap`; the environments' sensed and ground-truth maps) fills the same type,
so planners, exporters, environments and evaluations take any of them.

:data:`LAYERS` documents the known layer names, their meaning, units and values. A documented layer is
checked when a map is built; any other name is allowed (free-form extra layers), checked only for the grid's
shape.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from ._atomic import save_npz_atomic
from ._json import json_default
from ._npz import read_versioned_npz
from .errors import FileFormatError, InputError
from .grid import GridSpec

COSTMAP_FORMAT = "terrain_rl.costmap"
COSTMAP_VERSION = 1

#: Layers every cost map has; all others are optional.
REQUIRED_LAYERS = ("cost", "passable")

#: The value sets a documented layer may hold (NaN, unknown, is always allowed).
VALUE_SETS = {
    "real": "any float32 number",
    "non-negative": "≥ 0",
    "unit": "0 … 1",
    "binary": "0 or 1",
    "visibility": "0 (unseen), 1 (swept) or 2 (seen)",
}


@dataclass(frozen=True)
class LayerSpec:
    """What a documented layer holds: its meaning, units ("1" for a pure number) and value set
    (a key of :data:`VALUE_SETS`)."""

    meaning: str
    units: str
    values: str = "real"


#: The known layer names. Every layer is a float32 array of the grid's shape, NaN where unknown.
#: ``p_<class>`` stands for one layer per class of a classifier (``p_smooth``, ``p_rock`` …).
LAYERS: dict[str, LayerSpec] = {
    # decision layers: every map has these two
    "cost": LayerSpec("traversal cost, 0 free … 1 worst (1 on lethal cells)", "1", "unit"),
    "passable": LayerSpec("1 passable, 0 lethal (impassable)", "1", "binary"),
    # feature layers (terrain_rl.features.layers.grid_features)
    "elevation": LayerSpec("mean height of the cell's points; holes filled bilinearly where filled is 1", "m"),
    "measured_elevation": LayerSpec("mean height of the cell's points, unfilled", "m"),
    "filled": LayerSpec("1 where elevation was interpolated (hole filling), 0 measured", "1", "binary"),
    "z_min": LayerSpec("lowest point of the cell", "m"),
    "z_max": LayerSpec("highest point of the cell", "m"),
    "certainty": LayerSpec("points in the cell (the paper's certainty)", "points", "non-negative"),
    "lambda0": LayerSpec("largest eigenvalue of the cell's point covariance", "m²", "non-negative"),
    "lambda1": LayerSpec("middle eigenvalue of the cell's point covariance", "m²", "non-negative"),
    "lambda2": LayerSpec("smallest eigenvalue of the cell's point covariance", "m²", "non-negative"),
    "roughness": LayerSpec("the paper's roughness, λ2", "m²", "non-negative"),
    "scatter": LayerSpec("Vandapel's scatter saliency, λ2", "m²", "non-negative"),
    "linear": LayerSpec("Vandapel's linear saliency, λ0 − λ1", "m²", "non-negative"),
    "surface": LayerSpec("Vandapel's surface saliency, λ1 − λ2", "m²", "non-negative"),
    "normal_x": LayerSpec("x of the unit surface normal (the λ2 eigenvector)", "1"),
    "normal_y": LayerSpec("y of the unit surface normal", "1"),
    "normal_z": LayerSpec("z of the unit surface normal", "1"),
    "slope": LayerSpec("angle of the surface normal from vertical", "rad", "non-negative"),
    "continuity": LayerSpec("largest absolute height step to a known neighbour (the paper's continuity)", "m",
                            "non-negative"),
    "step_up": LayerSpec("largest rise to a known neighbour", "m", "non-negative"),
    "drop": LayerSpec("largest fall to a known neighbour", "m", "non-negative"),
    "gradient": LayerSpec("|∇h| of the elevation", "m/m", "non-negative"),
    "surface_slope": LayerSpec("tilt of the surface: the gentler of the cell's plane and the heights' gradient",
                               "rad", "non-negative"),
    "hazard_slope": LayerSpec("1 where the surface is steeper than the rover climbs", "1", "binary"),
    "step_plane": LayerSpec("largest height step to a known neighbour after removing the local plane", "m",
                            "non-negative"),
    "max_rise": LayerSpec("rise of the cell's highest point over the ground its neighbours predict", "m",
                          "non-negative"),
    # world-map layers (terrain_rl.mapping.TerrainMap)
    "elevation_std": LayerSpec("standard deviation of the cell's surface point heights", "m", "non-negative"),
    "max_height": LayerSpec("highest surface point of the cell (overhangs left out)", "m"),
    "upper_bound": LayerSpec("lowest height a sensor ray passed over the cell at: the surface lies below it",
                             "m"),
    "visibility": LayerSpec("0 no ray came near, 1 rays only passed over, 2 points landed in the cell", "1",
                            "visibility"),
    "negative_obstacle": LayerSpec("1 where an unseen shadow lies deeper below the ground than the rover steps",
                                   "1", "binary"),
    "hidden_obstacle": LayerSpec("1 where an unseen cell lies right behind a seen lethal one (its hidden far side)",
                                 "1", "binary"),
    "pocket": LayerSpec("1 where ground no longer than the rover is shut in by lethal cells (an obstacle's top)",
                        "1", "binary"),
    "depression": LayerSpec("depth below the lower of the highest ground either side (a bowl or trench)", "m",
                            "non-negative"),
    "basin": LayerSpec("depth below the level water would stand at before it spilled over the seen ground "
                       "(a crater of any width)", "m", "non-negative"),
    "overhead": LayerSpec("points above the rover's clearance and below its height over the ground (entangle)",
                          "points", "non-negative"),
    "overhang": LayerSpec("points above max_obstacle_height over the ground, kept out of the surface", "points",
                          "non-negative"),
    # decision layers of the threshold baseline and the classifier's cost method
    "roughness_normalized": LayerSpec("roughness on the baseline's 0 … 1 scale", "1", "unit"),
    "hazard_continuity": LayerSpec("1 where a height step makes the cell lethal", "1", "binary"),
    "hazard_roughness": LayerSpec("1 where normalised roughness makes the cell a hazard", "1", "binary"),
    "hazard_class": LayerSpec("1 where the classifier's lethal classes (or a rejection) make the cell a hazard",
                              "1", "binary"),
    "class": LayerSpec("the classifier's label, a TerrainClass code (7 unknown)", "code", "non-negative"),
    "familiarity": LayerSpec("the classifier's best class log-likelihood", "log-likelihood"),
    "p_<class>": LayerSpec("posterior probability of the class", "1", "unit"),
}


def layer_spec(name: str) -> LayerSpec | None:
    """The :data:`LAYERS` entry of a layer name (``p_rock`` → ``p_<class>``), or None for an undocumented name."""
    spec = LAYERS.get(name)
    if spec is None and name.startswith("p_") and len(name) > 2:
        spec = LAYERS["p_<class>"]
    return spec


def _check_layer(name: str, raw: np.ndarray, array: np.ndarray, spec: LayerSpec) -> None:
    """Refuse a documented layer that overflows float32 or leaves its value set (``array`` is ``raw`` as float32)."""
    if raw.dtype.kind == "f" and raw.dtype.itemsize > 4 and np.isinf(array).any() \
            and np.count_nonzero(np.isinf(array)) != np.count_nonzero(np.isinf(raw)):
        raise InputError(f"layer {name!r} has values beyond float32's range (±3.4e38)")
    with np.errstate(invalid="ignore"):
        if spec.values == "non-negative":
            bad = array < 0
        elif spec.values == "unit":
            bad = (array < 0) | (array > 1)
        elif spec.values == "binary":
            bad = (array != 0) & (array != 1) & ~np.isnan(array)
        elif spec.values == "visibility":
            bad = (array != 0) & (array != 1) & (array != 2) & ~np.isnan(array)
        else:
            return
    if bad.any():
        raise InputError(f"layer {name!r} ({spec.meaning}) must be {VALUE_SETS[spec.values]} or NaN; "
                         f"{int(np.count_nonzero(bad))} cells are not (e.g. {float(array[bad][0]):g})")


def _as_layer(name: str, values, shape: tuple[int, int]) -> np.ndarray:
    """One layer as float32 of the grid's shape, a documented one checked against :data:`LAYERS`."""
    spec = layer_spec(name)
    raw = np.asarray(values)
    if spec is not None and raw.dtype.kind not in "biuf":
        raise InputError(f"layer {name!r} ({spec.meaning}) must hold real numbers (bool, int or float), "
                         f"got dtype {raw.dtype}")
    try:
        with np.errstate(over="ignore" if spec is not None else "warn"):  # _check_layer names an overflow
            array = np.asarray(raw, dtype=np.float32)
    except (TypeError, ValueError) as exc:
        raise InputError(f"layer {name!r} cannot be stored as float32 ({exc})") from None
    if array.shape != shape:
        raise InputError(f"layer {name!r} has shape {array.shape}, the grid is {shape}")
    if spec is not None:
        _check_layer(name, raw, array, spec)
    return array


class CostMap:
    """Named float32 layers on a grid, plus metadata.

    Args:
        grid: the :class:`GridSpec`.
        layers: name → array of the grid's shape; stored as float32, NaN = unknown. Must include ``cost``
            (0 free … 1 worst) and ``passable`` (1 passable, 0 lethal, NaN unknown); any other layer is
            optional. A name in :data:`LAYERS` must hold real numbers within float32's range and in its
            documented value set; other names are free-form and checked only for the grid's shape.
        metadata: JSON-serialisable dict (method, parameters, source, timing, point counts …).
    """

    def __init__(self, grid: GridSpec, layers: dict, metadata: dict | None = None):
        if not isinstance(grid, GridSpec):
            raise InputError(f"grid must be a GridSpec, got {type(grid).__name__}")
        self.grid = grid
        self.layers: dict[str, np.ndarray] = {}
        for name, values in layers.items():
            self.layers[str(name)] = _as_layer(str(name), values, grid.shape)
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

    def require(self, *names: str, purpose: str = "this") -> None:
        """Raise :class:`InputError` unless the map has every layer in ``names`` (optional layers a consumer
        needs, e.g. the paper's panels need ``elevation``, ``gradient`` and ``continuity``)."""
        missing = [name for name in names if name not in self.layers]
        if missing:
            raise InputError(f"{purpose} needs the cost-map layers {', '.join(missing)}; this map has "
                             f"{', '.join(sorted(self.layers))}")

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
            "__metadata__": np.array(json.dumps(self.metadata, default=json_default)),
        }
        for name, values in self.layers.items():
            arrays[f"layer:{name}"] = values
        save_npz_atomic(path, arrays)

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

