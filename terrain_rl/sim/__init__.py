"""Simulation: procedural terrains with ground truth, a MuJoCo scene, and a simulated tilting LMS200.

``terrain`` and ``lidar`` import no MuJoCo; ``scene`` imports it when a scene is built.
"""

from .terrain import PRESETS, Primitive, Terrain, flat_terrain, generate_terrain

__all__ = ["PRESETS", "Primitive", "Terrain", "flat_terrain", "generate_terrain"]
