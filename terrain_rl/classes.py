"""Terrain classes and hazard kinds shared by the simulator's ground truth, the classifiers and the envs."""

from __future__ import annotations

from enum import IntEnum


class TerrainClass(IntEnum):
    """Terrain types (the classifier's class set; the simulator's ground truth per cell and per point).

    Vandapel's saliencies separate scatter (vegetation), linear (wires, branches) and surface; the surfaces
    are split further by the paper's geometric hazards (Henriksen & Krotkov: step, ditch, belly).
    """

    SMOOTH = 0  # smooth, traversable ground
    ROUGH = 1  # rough but traversable ground (regolith, gravel, rumpled cloth)
    ROCK = 2  # rock / step: positive obstacles, boulders, walls, people, furniture
    DITCH = 3  # ditch edge: negative obstacles, crater rims falling inward, cliffs
    SLOPE = 4  # slope steeper than the rover can climb
    VEGETATION = 5  # scatter volumes: grass, shrubs
    LINEAR = 6  # thin linear structures: wires, branches
    UNKNOWN = 7  # no data, or a terrain the classifier does not recognise


CLASS_NAMES = tuple(c.name.lower() for c in TerrainClass)


class HazardKind(IntEnum):
    """Why a cell is lethal for a rover (Henriksen & Krotkov's classes, plus slope and entanglement)."""

    NONE = 0
    STEP = 1  # positive obstacle taller than the rover's maximum step
    DITCH = 2  # negative obstacle deeper than the maximum step
    BELLY = 3  # continuous terrain higher than the ground clearance under the footprint
    SLOPE = 4  # steeper than the maximum slope
    ENTANGLE = 5  # wires and branches the rover cannot drive through
