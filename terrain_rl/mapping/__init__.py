"""The world map: scans fused into one 2.5-D terrain map with what the sensor saw, swept and never reached."""

from .terrain_map import (
    LMS200_MAX_RANGE,
    Integration,
    ScanOutsideMapError,
    TerrainMap,
    lattice_offset,
    map_cost_method,
    merge_windows,
)

__all__ = ["LMS200_MAX_RANGE", "Integration", "ScanOutsideMapError", "TerrainMap", "lattice_offset",
           "map_cost_method", "merge_windows"]
