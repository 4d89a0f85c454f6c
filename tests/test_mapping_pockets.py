"""Pockets: ground shut in by lethal cells and no longer than the rover is the obstacle's own (a boulder's crown)."""

import numpy as np
from scipy import ndimage

from terrain_rl.grid import GridSpec
from terrain_rl.mapping import TerrainMap, map_cost_method
from terrain_rl.mapping.terrain_map import fill_pockets, pocket_cells
from terrain_rl.rover import K10


def ring(lethal, r0, r1, c0, c1):
    """Make the border of rows r0..r1, cols c0..c1 (inclusive) lethal."""
    lethal[r0, c0:c1 + 1] = lethal[r1, c0:c1 + 1] = True
    lethal[r0:r1 + 1, c0] = lethal[r0:r1 + 1, c1] = True


def test_a_small_group_shut_in_on_every_side_is_a_pocket_and_nothing_else_is():
    lethal = np.zeros((20, 20), bool)
    ring(lethal, 1, 4, 1, 4)  # shuts in 2 × 2 cells
    ring(lethal, 1, 7, 8, 14)  # shuts in 5 × 5 cells: longer than size 4
    ring(lethal, 10, 13, 1, 4)
    lethal[11, 4] = False  # a gap in the wall: the inside is open to the outside
    lethal[16:20, 10] = lethal[16:20, 14] = True
    lethal[16, 10:15] = True  # with the array's edge it shuts in cells 17..19 × 11..13, which may open beyond it
    ring(lethal, 10, 13, 10, 13)
    lethal[13, 13] = False
    lethal[14, 14] = True  # a corner of the ring open only diagonally: a rover cannot slip between corners
    pocket = fill_pockets(lethal, 4)
    expected = np.zeros_like(pocket)
    expected[2:4, 2:4] = True
    expected[11:13, 11:13] = True
    assert np.array_equal(pocket, expected)
    assert not (pocket & lethal).any()
    assert fill_pockets(lethal, 5)[2:7, 9:14].all()  # the 5 × 5 group is one once size allows it


def test_a_pocket_level_with_its_ring_is_ground_that_false_alarms_shut_in():
    lethal = np.zeros((8, 8), bool)
    ring(lethal, 1, 4, 1, 4)
    elevation = np.zeros((8, 8))
    inside = (slice(2, 4), slice(2, 4))
    assert not fill_pockets(lethal, 4, elevation, 0.05).any()
    assert fill_pockets(lethal, 4).sum() == 4  # without heights, every shut-in group
    for offset in (0.06, -0.06):  # a crown above its flanks, a floor below its walls
        elevation[inside] = offset
        assert fill_pockets(lethal, 4, elevation, 0.05)[inside].all(), offset
    elevation[inside] = 0.04
    assert not fill_pockets(lethal, 4, elevation, 0.05).any()
    elevation[inside] = np.nan  # never seen: shut in all the same
    assert fill_pockets(lethal, 4, elevation, 0.05)[inside].all()
    # medians, not means: one raised cell of four does not lift the group, nor one sunk ring cell of twelve it
    elevation[inside] = [[0.0, 0.0], [0.0, 0.2]]
    assert not fill_pockets(lethal, 4, elevation, 0.04).any()
    elevation[inside] = 0.0
    elevation[1, 2] = -0.6
    assert not fill_pockets(lethal, 4, elevation, 0.04).any()
    elevation[inside] = [[0.1, 0.1], [0.1, np.nan]]  # unknown heights inside do not count
    assert fill_pockets(lethal, 4, elevation, 0.04)[inside].all()


def test_the_first_group_found_is_judged_by_its_heights_like_every_other():
    """Groups are numbered in row-major order of their first cell; with the top row lethal, the first is inland."""
    lethal = np.ones((6, 9), bool)
    lethal[1:3, 1:3] = False  # group 0: a 2 x 2 pocket level with its ring
    lethal[1:3, 5:7] = False  # group 1: the same
    lethal[4, 1:8] = False  # a long row, too long to be a pocket
    elevation = np.zeros(lethal.shape)
    assert not fill_pockets(lethal, 4, elevation, 0.05).any()
    elevation[1:3, 1:3] = elevation[1:3, 5:7] = 0.1  # both crowns: both marked
    pocket = fill_pockets(lethal, 4, elevation, 0.05)
    assert pocket[1:3, 1:3].all() and pocket[1:3, 5:7].all() and pocket.sum() == 8


def boulder_map():
    rng = np.random.default_rng(0)
    grid = GridSpec(origin=(-2.0, -2.0), resolution=0.25, shape=(16, 16))
    n = grid.size * 40
    x, y = rng.uniform(-2, 2, n), rng.uniform(-2, 2, n)
    radius, height = 0.7, 0.5
    r = np.hypot(x, y)
    z = np.where(r < radius, height * np.sqrt(np.clip(1 - (r / radius) ** 2, 0, None)), 0.0) + rng.normal(0, 0.003, n)
    terrain_map = TerrainMap(grid)
    terrain_map.integrate_survey(np.column_stack([x, y, z]))
    return terrain_map


def test_a_boulders_rounded_crown_between_its_steep_flanks_is_lethal_as_the_rest_of_it():
    terrain_map = boulder_map()
    layers, _ = terrain_map.decision_layers(map_cost_method())
    crown = (slice(7, 9), slice(7, 9))  # the four cells around the top (x, y in ±0.25 m)
    assert (layers["pocket"][crown] == 1).all()
    assert (layers["passable"][crown] == 0).all()
    assert layers["pocket"].sum() == 4
    # the ground around it is not a pocket, and stays passable
    assert (layers["passable"][0:3, :] == 1).all()


def test_pockets_decided_in_windows_equal_the_whole_maps():
    terrain_map = boulder_map()
    method = map_cost_method()
    whole, _ = terrain_map.decision_layers(method)
    for r in range(4, 12):
        for c in range(4, 12):
            part, _ = terrain_map.decision_layers(method, rows=slice(r, r + 1), cols=slice(c, c + 1))
            assert part["pocket"][0, 0] == whole["pocket"][r, c], (r, c)
            assert part["passable"][0, 0] == whole["passable"][r, c], (r, c)


def test_the_largest_pocket_is_no_longer_than_the_rover():
    assert pocket_cells(K10, 0.25) == 4  # the K10 is 1.2 m long
    assert pocket_cells(K10, 0.1) == 12
    assert pocket_cells(K10, 3.6) == 1


def _pockets_by_definition(lethal, size, elevation, rise):
    """fill_pockets' docstring, group by group: scipy's 4-connected labels, each group's box, np.median of its
    finite heights and of its lethal 4-neighbours'."""
    labels, count = ndimage.label(~lethal)
    out = np.zeros(lethal.shape, bool)
    rows, cols = lethal.shape
    for group in range(1, count + 1):
        cells = np.argwhere(labels == group)
        (r0, c0), (r1, c1) = cells.min(axis=0), cells.max(axis=0)
        if not (r1 - r0 < size and c1 - c0 < size and r0 > 0 and c0 > 0 and r1 < rows - 1 and c1 < cols - 1):
            continue
        if elevation is not None:
            ring = {(r + dr, c + dc) for r, c in cells for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1))
                    if lethal[r + dr, c + dc]}
            own = elevation[labels == group]
            around = np.array([elevation[cell] for cell in sorted(ring)])
            own, around = own[np.isfinite(own)], around[np.isfinite(around)]
            if own.size and around.size and abs(np.median(own) - np.median(around)) <= rise:
                continue
        out[labels == group] = True
    return out


def test_the_pockets_are_those_of_their_definition_on_random_maps():
    rng = np.random.default_rng(4)
    found = 0
    for k in range(150):
        shape = (int(rng.integers(3, 30)), int(rng.integers(3, 30)))
        lethal = rng.random(shape) < rng.uniform(0.3, 0.7)
        elevation = np.round(rng.normal(0.0, 0.1, shape), 1 if k % 2 else 3)  # ties and even counts in medians
        elevation[rng.random(shape) < 0.2] = np.nan
        size, rise = int(rng.integers(1, 6)), float(rng.choice([0.0, 0.05, 0.1]))
        for heights in (elevation, None):
            want = _pockets_by_definition(lethal, size, heights, rise)
            np.testing.assert_array_equal(fill_pockets(lethal, size, heights, rise), want, err_msg=f"map {k}")
            found += int(want.sum())
    assert found > 500
