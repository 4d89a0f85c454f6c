"""Work beyond one process on existing engines: survey tile sets mapped on Dask (the ``scale`` extra)."""

from .tiles import MissingTilesError, TileMapping, map_tile, map_tiles, survey_grid, tile_bounds

__all__ = ["MissingTilesError", "TileMapping", "map_tile", "map_tiles", "survey_grid", "tile_bounds"]
