"""The cost map's layer contract: only cost and passable are required, documented layers are checked, any other
name is allowed; a two-layer map goes everywhere a full one does; no producer pads a map with invented layers."""

import numpy as np
import pytest

from terrain_rl import CostMap, FileFormatError, GridSpec, InputError, build_costmap
from terrain_rl.costmap import LAYERS, REQUIRED_LAYERS, VALUE_SETS, layer_spec
from terrain_rl.planning import Inflation, costmap_2d, export_costmap, load_nav2_map, plan_path
from terrain_rl.plotting import paper_panels
from terrain_rl.scenes import office_points

GRID = GridSpec(origin=(0.0, 0.0), resolution=0.5, shape=(4, 6))


def two_layer_map() -> CostMap:
    """cost and passable only: a lethal column with one gap, an unknown corner."""
    cost = np.full(GRID.shape, 0.25)
    passable = np.ones(GRID.shape)
    passable[1:, 3] = 0.0
    cost[1:, 3] = 1.0
    passable[3, 0] = cost[3, 0] = np.nan
    return CostMap(GRID, {"cost": cost, "passable": passable})


def test_only_cost_and_passable_are_required():
    assert REQUIRED_LAYERS == ("cost", "passable")
    cost_map = two_layer_map()
    assert sorted(cost_map.layers) == ["cost", "passable"]
    assert cost_map.summary() == {"cells": 24, "passable": 20, "impassable": 3, "unknown": 1}
    for missing in ("cost", "passable"):
        layers = {"cost": np.zeros(GRID.shape), "passable": np.ones(GRID.shape)}
        del layers[missing]
        with pytest.raises(InputError, match=f"needs the layers {missing}"):
            CostMap(GRID, layers)


def test_a_two_layer_map_saves_loads_plans_and_exports(tmp_path):
    cost_map = two_layer_map()
    cost_map.save(tmp_path / "map.npz")
    loaded = CostMap.load(tmp_path / "map.npz")
    assert sorted(loaded.layers) == ["cost", "passable"] and loaded.grid == GRID
    np.testing.assert_array_equal(loaded.cost, cost_map.cost)
    np.testing.assert_array_equal(loaded.passable, cost_map.passable)
    # through the one gap of the lethal column (row 0): 6 cells in a row, each move 0.5 m at 1 + 5 · 0.25
    result = plan_path(loaded, (0.25, 0.25), (2.75, 0.25))
    assert result.success and result.cells[:, 0].tolist() == [0] * 6
    assert result.cost == pytest.approx(2.5 * (1 + 5 * 0.25))
    assert plan_path(loaded, (0.25, 1.25), (2.75, 1.25), inflation=Inflation(0.5, 10.0, 0.0)).success
    assert costmap_2d(loaded).tolist()[3][0] == 255 and costmap_2d(loaded).tolist()[1][3] == 254
    for fmt in ("nav2", "occupancy", "costmap"):
        assert export_costmap(loaded, tmp_path / fmt, fmt)
    nav2 = load_nav2_map(tmp_path / "nav2" / "map.yaml")
    assert nav2.array.shape == GRID.shape and nav2.array[3, 0] == -1 and nav2.array[1, 3] == 100


def test_undocumented_layers_are_allowed_and_kept(tmp_path):
    cost_map = two_layer_map()
    odd = np.arange(GRID.size, dtype=np.int64).reshape(GRID.shape) - 5  # negative, above 1: no value set
    with_extra = CostMap(GRID, {**cost_map.layers, "my_score": odd, "wheel slip": -odd})
    assert layer_spec("my_score") is None
    assert with_extra["my_score"].dtype == np.float32
    with_extra.save(tmp_path / "extra.npz")
    np.testing.assert_array_equal(CostMap.load(tmp_path / "extra.npz")["my_score"], odd)
    with pytest.raises(InputError, match="shape"):  # one geometry for every layer, documented or not
        CostMap(GRID, {**cost_map.layers, "my_score": np.zeros((4, 5))})


@pytest.mark.parametrize("name, values, message", [
    ("elevation", np.zeros((6, 4)), "shape"),
    ("elevation", np.zeros(GRID.shape, dtype=complex), "real numbers"),
    ("certainty", np.full(GRID.shape, "3"), "real numbers"),
    ("elevation", np.full(GRID.shape, 1e39), "float32's range"),
    ("passable", np.full(GRID.shape, 0.5), "0 or 1"),
    ("filled", np.full(GRID.shape, 2.0), "0 or 1"),
    ("cost", np.full(GRID.shape, 1.5), "0 … 1"),
    ("cost", np.full(GRID.shape, -0.01), "0 … 1"),
    ("p_rock", np.full(GRID.shape, 1.001), "0 … 1"),
    ("certainty", np.full(GRID.shape, -1.0), "≥ 0"),
    ("continuity", np.full(GRID.shape, -0.1), "≥ 0"),
])
def test_documented_layers_are_checked(name, values, message):
    layers = {"cost": np.zeros(GRID.shape), "passable": np.ones(GRID.shape), name: values}
    with pytest.raises(InputError, match=message) as caught:
        CostMap(GRID, layers)
    assert repr(name) in str(caught.value)


def test_documented_layers_take_nan_bool_int_and_their_bounds():
    bounds = {"cost": [0.0, 1.0, np.nan], "passable": [True, False, True], "p_smooth": [0, 1, np.nan],
              "certainty": [0, 7, np.nan], "elevation": [-1e30, 3.5, np.nan], "class": [0, 7, np.nan]}
    grid = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(1, 3))
    cost_map = CostMap(grid, {name: [values] for name, values in bounds.items()})
    assert all(cost_map[name].dtype == np.float32 for name in bounds)
    np.testing.assert_array_equal(cost_map.passable, [[1, 0, 1]])


def test_a_file_breaking_a_documented_layer_is_a_format_error(tmp_path):
    cost_map = two_layer_map()
    cost_map.save(tmp_path / "map.npz")
    with np.load(tmp_path / "map.npz") as data:
        arrays = {k: data[k] for k in data.files}
    arrays["layer:passable"] = np.full(GRID.shape, 0.5, dtype=np.float32)
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(FileFormatError, match="inconsistent cost map.*passable"):
        CostMap.load(tmp_path / "bad.npz")


def test_every_layer_the_pipeline_writes_is_documented():
    cost_map = build_costmap(office_points(seed=1, n_floor=20_000))
    undocumented = [name for name in cost_map.layers if layer_spec(name) is None]
    assert not undocumented
    assert set(spec.values for spec in LAYERS.values()) <= set(VALUE_SETS)
    assert layer_spec("p_vegetation") is LAYERS["p_<class>"] and layer_spec("p_") is None


def test_a_consumer_of_optional_layers_names_the_ones_missing():
    with pytest.raises(InputError, match="the paper's panels needs the cost-map layers elevation, gradient, "
                                         "continuity; this map has cost, passable"):
        paper_panels(two_layer_map())


def test_no_producer_pads_a_map_with_invented_layers():
    from terrain_rl.envs.sensing import SensedMap
    from terrain_rl.envs.world import build_world

    world = build_world(3, size_m=8.0)
    assert sorted(world.truth_map.layers) == ["cost", "elevation", "passable"]
    np.testing.assert_array_equal(world.truth_map["elevation"], world.terrain.height.astype(np.float32))
    sensed = SensedMap(world, rng=np.random.default_rng(0))
    assert sorted(sensed.cost_map().layers) == ["cost", "passable", "visibility"]
    x, y = world.fine.cell_to_world(*world.free_cells[len(world.free_cells) // 2])
    assert sensed.scan(float(x), float(y), 0.0) > 0
    fused = sensed.cost_map()
    assert sorted(fused.layers) == ["cost", "passable", "visibility"] and fused.known.any()
    assert set(np.unique(fused["visibility"])) == {0.0, 1.0, 2.0}  # measured: unseen, swept and seen cells
