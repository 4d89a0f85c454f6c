"""Tile results on Dask's wire: a map's statistics travel as one flat frame each.

Pickled whole, a tile map took three times as long to reach the next worker or the client as its arrays laid out
as frames (45 against 14 ms for a survey's 80,000 cells, measured worker to client). Importing this module
registers the layout with Dask's serialization (its ``dask_serialize`` / ``dask_deserialize`` dispatch) in this
process; :class:`TileFramesPlugin` imports it on every worker of a cluster, including workers that join or are
restarted later. Only Dask's processes ever read these frames: nothing here loads a file.
"""

from __future__ import annotations

import pickle

import numpy as np
from distributed.diagnostics.plugin import WorkerPlugin
from distributed.protocol import dask_deserialize, dask_serialize

from ..mapping import TerrainMap
from ..mapping.terrain_map import STATISTICS
from .tiles import TileResult


@dask_serialize.register(TileResult)
def tile_result_frames(result: TileResult):
    """(header, frames): the map's statistics as frames, everything else pickled into the header."""
    fields = dict(result.__dict__)
    tile_map = fields.pop("map")
    arrays = []
    if tile_map is not None:
        state = tile_map.__getstate__()
        arrays = [np.ascontiguousarray(state.pop(name)) for name in STATISTICS]
        fields["map_state"] = state
    header = {"fields": pickle.dumps(fields), "arrays": [(a.dtype.str, a.shape) for a in arrays]}
    return header, [memoryview(a).cast("B") if a.size else b"" for a in arrays]


@dask_deserialize.register(TileResult)
def tile_result_from_frames(header, frames) -> TileResult:
    fields = pickle.loads(header["fields"])  # written by tile_result_frames in another of Dask's processes
    state = fields.pop("map_state", None)
    tile_map = None
    if state is not None:
        for name, (dtype, shape), frame in zip(STATISTICS, header["arrays"], frames, strict=True):
            view = memoryview(frame)
            buffer = bytearray(view) if view.readonly else view  # a received map stays one that can be fused into
            state[name] = np.frombuffer(buffer, dtype=np.dtype(dtype)).reshape(shape)
        tile_map = object.__new__(TerrainMap)
        tile_map.__setstate__(state)
    return TileResult(tile_map, **fields)


class TileFramesPlugin(WorkerPlugin):
    """Registers the frame layout on each worker as it starts, and on those already running when it is
    registered (:func:`~terrain_rl.scale.tiles.engine` does, for every run on Dask)."""

    name = "terrain_rl-tile-frames"
    idempotent = True

    def setup(self, worker) -> None:
        from . import _dask_wire  # noqa: F401  (importing registers)
