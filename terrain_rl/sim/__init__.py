"""Simulation: procedural terrains with ground truth, a MuJoCo scene, and a simulated tilting LMS200.

``primitives``, ``terrain``, ``presets`` and ``lidar`` import no MuJoCo; ``scene`` imports it when a scene is built.
"""

from .presets import PRESETS, flat_terrain, generate_terrain
from .primitives import Primitive
from .terrain import Terrain

__all__ = ["PRESETS", "Primitive", "Terrain", "flat_terrain", "generate_terrain"]
