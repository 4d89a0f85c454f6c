"""The cost map: named float32 layers on one grid, plus metadata, and its ``.npz`` file format.

A :class:`CostMap` is a :class:`~terrain_rl.grid.GridSpec`, named float32 layers of the grid's shape
(NaN = unknown) and metadata. Every producer (the threshold baseline, the saliency classifier, through
:func:`terrain_rl.decision.build_costmap`) fills the same type, so planners, exporters, environments and
evaluations take either.
"""

from __future__ import annotations

import json

import numpy as np

from ._json import json_default
from ._npz import read_versioned_npz
from .errors import FileFormatError, InputError
from .grid import GridSpec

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
            "__metadata__": np.array(json.dumps(self.metadata, default=json_default)),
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

