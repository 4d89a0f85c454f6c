"""Work beyond one process on existing engines: survey tiles mapped and classified on Dask, training sweeps on
Ray Tune (the ``scale`` extra)."""

from .labels import TileLabels, classify_tiles
from .tiles import MissingTilesError, TileMapping, map_tile, map_tiles, survey_grid, tile_bounds

__all__ = ["MissingTilesError", "TileLabels", "TileMapping", "classify_tiles", "map_tile", "map_tiles",
           "survey_grid", "tile_bounds"]
