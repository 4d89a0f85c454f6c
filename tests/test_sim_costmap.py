"""Each hazard class of the ground truth shows up in the cost map built from a simulated scan."""

import numpy as np
import pytest

from terrain_rl import build_costmap
from terrain_rl.classes import HazardKind
from terrain_rl.rangeimage import ScanPlan, world_points
from terrain_rl.sim.lidar import SimulatedLidar
from terrain_rl.sim.presets import generate_terrain


def _scan_and_map(preset, seed=3):
    terrain = generate_terrain(seed, preset=preset)
    image = SimulatedLidar(terrain, seed=1).scan(ScanPlan(lines=180, resolution_deg=0.5, units="cm"))
    cost = build_costmap(world_points(image), resolution=0.1)
    kind, _ = terrain.hazards()
    xs, ys = cost.grid.cell_centers()
    X, Y = np.meshgrid(xs, ys)
    row, col, inside = terrain.grid.world_to_cell(X, Y)
    truth = np.where(inside, kind[row, col], -1)
    return cost, truth


@pytest.fixture(scope="module")
def maps():
    return {preset: _scan_and_map(preset) for preset in ("lunar", "field", "office")}


@pytest.mark.parametrize("preset, kind", [
    ("lunar", HazardKind.STEP), ("lunar", HazardKind.DITCH), ("lunar", HazardKind.SLOPE),
    ("field", HazardKind.STEP), ("field", HazardKind.DITCH), ("field", HazardKind.BELLY),
    ("field", HazardKind.SLOPE), ("field", HazardKind.ENTANGLE), ("office", HazardKind.STEP),
])
def test_hazard_class_is_lethal_in_the_cost_map(maps, preset, kind):
    cost, truth = maps[preset]
    known = np.isfinite(cost.passable)
    cells = known & (truth == kind)
    free = known & (truth == HazardKind.NONE)
    assert cells.sum() >= 10, f"too few observed {kind.name} cells"
    lethal_rate = np.mean(cost.passable[cells] == 0)
    false_rate = np.mean(cost.passable[free] == 0)
    assert lethal_rate > 0.6
    assert lethal_rate > 2.5 * false_rate
