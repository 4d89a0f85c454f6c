import warnings

import numpy as np
import pytest

from terrain_rl import CostMap, FileFormatError, GridSpec, InputError, ThresholdBaseline, build_costmap
from terrain_rl.decision import grid_layers
from terrain_rl.scenes import office_points


@pytest.fixture(scope="module")
def office_map():
    return build_costmap(office_points(seed=1, n_floor=120_000))


def _cell(cost_map, x, y):
    r, c, inside = cost_map.grid.world_to_cell(x, y)
    assert inside
    return int(r), int(c)


def test_layers_and_metadata(office_map):
    for name in ("elevation", "roughness", "continuity", "certainty", "cost", "passable", "filled", "step_up"):
        assert office_map[name].dtype == np.float32 and office_map[name].shape == (100, 100)
    assert office_map.metadata["method"]["continuity_threshold"] == 0.10
    assert office_map.metadata["points_used"] == office_map["certainty"].sum()
    assert office_map.metadata["format_version"] == 1


def test_paper_decision_on_the_office_scene(office_map):
    floor = _cell(office_map, 6.5, -2.0)
    person = _cell(office_map, 4.70, 1.0)  # just outside the person's box: a 1.7 m step
    ditch_edge = _cell(office_map, 1.97, 0.0)
    cloth = _cell(office_map, 3.7, -1.5)
    assert office_map["passable"][floor] == 1 and office_map["cost"][floor] < 0.2
    assert office_map["passable"][person] == 0 and office_map["cost"][person] == 1
    assert office_map["continuity"][ditch_edge] > 0.10 and office_map["passable"][ditch_edge] == 0
    (r0, c0), (r1, c1) = _cell(office_map, 3.2, -2.3), _cell(office_map, 4.3, -0.7)
    cloth_cells = office_map["roughness"][r0:r1, c0:c1]
    (r0, c0), (r1, c1) = _cell(office_map, 5.8, -2.5), _cell(office_map, 6.8, 2.5)
    floor_cells = office_map["roughness"][r0:r1, c0:c1]
    assert np.nanmedian(cloth_cells) > 5 * np.nanmedian(floor_cells)
    assert office_map["roughness_normalized"][cloth] > office_map["roughness_normalized"][floor]


def test_threshold_rules_on_handmade_layers():
    shape = (1, 5)
    features = {
        "continuity": np.array([[0.05, 0.2, 0.05, nan := np.nan, 0.05]]),
        "roughness": np.array([[0.0, 0.0, 1.0, 0.5, nan]]),
    }
    out = ThresholdBaseline().decide(features)
    # candidates are cells 0 and 2 (continuity ok, roughness known): min-max → 0 and 1
    np.testing.assert_array_equal(out["passable"], [[1, 0, 0, nan, nan]])
    np.testing.assert_array_equal(out["cost"], [[0, 1, 1, nan, nan]])
    assert out["passable"].shape == shape
    rank = ThresholdBaseline(normalization="rank").decide(
        {"continuity": np.zeros((1, 4)), "roughness": np.array([[4.0, 1.0, 3.0, 2.0]])})
    np.testing.assert_allclose(rank["roughness_normalized"], [[1, 0, 2 / 3, 1 / 3]])
    np.testing.assert_array_equal(rank["passable"], [[0, 1, 0, 1]])  # the easiest 50 %
    fixed = ThresholdBaseline(normalization="fixed", roughness_scale=2.0).decide(
        {"continuity": np.zeros((1, 2)), "roughness": np.array([[0.5, 4.0]])})
    np.testing.assert_allclose(fixed["roughness_normalized"], [[0.25, 1.0]])


@pytest.mark.parametrize("kwargs", [dict(continuity_threshold=0), dict(roughness_threshold=2),
                                    dict(normalization="zscore"), dict(roughness_scale=-1)])
def test_baseline_rejects_bad_parameters(kwargs):
    with pytest.raises(InputError):
        ThresholdBaseline(**kwargs)


def test_save_load_roundtrip(tmp_path, office_map):
    path = tmp_path / "map.npz"
    office_map.save(path)
    loaded = CostMap.load(path)
    assert loaded.grid == office_map.grid and loaded.metadata == office_map.metadata
    for name, values in office_map.layers.items():
        np.testing.assert_array_equal(loaded[name], values)
    with np.load(path, allow_pickle=False) as data:  # loads with pickle disabled
        assert "__format__" in data.files


def test_load_rejects_wrong_and_corrupt_files(tmp_path, office_map):
    np.savez(tmp_path / "other.npz", points=np.zeros((3, 3)))
    with pytest.raises(FileFormatError, match="not a terrain_rl cost map"):
        CostMap.load(tmp_path / "other.npz")
    good = tmp_path / "good.npz"
    office_map.save(good)
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(good.read_bytes()[:2000])
    with pytest.raises(FileFormatError, match="corrupt"):
        CostMap.load(corrupt)
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(FileFormatError):
        CostMap.load(tmp_path / "text.npz")
    with pytest.raises(FileFormatError, match="no such file"):
        CostMap.load(tmp_path / "missing.npz")
    np.save(tmp_path / "cloud.npy", np.zeros((3, 3)))  # a point cloud handed to `plan`
    with pytest.raises(FileFormatError, match=r"cloud.npy: a single array, not a terrain_rl cost map"):
        CostMap.load(tmp_path / "cloud.npy")


def test_build_costmap_bad_input(rng):
    with pytest.raises(ValueError, match="empty"):
        build_costmap(np.empty((0, 3)))
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        build_costmap(np.ones((10, 2)))
    with pytest.raises(ValueError, match="none of the"):
        build_costmap(rng.uniform(0, 1, (50, 3)), grid=GridSpec((10, 10), 0.1, (5, 5)))
    with pytest.raises(ValueError, match="positive integer"):
        build_costmap(rng.uniform(0, 1, (50, 3)), cells=0)
    with pytest.raises(ValueError, match="resolution"):
        build_costmap(rng.uniform(0, 1, (50, 3)), cells=None, resolution=0.0)
    with pytest.raises(ValueError, match="decide"):
        build_costmap(rng.uniform(0, 1, (50, 3)), method="threshold")


def test_nan_points_are_dropped_with_a_warning(rng):
    points = rng.uniform(0, 2, (2000, 3)) * [1, 1, 0.01]
    points[:10, 1] = np.nan
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cost_map = build_costmap(points, cells=10)
    assert any("dropped 10" in str(w.message) for w in caught)
    assert cost_map.summary()["points_dropped_nonfinite"] == 10 and cost_map.metadata["points_used"] == 1990


def test_grid_layers_are_the_stages_of_build_costmap_before_the_decision(rng):
    points = rng.uniform(0, 2, (3000, 3)) * [1, 1, 0.05]
    points[:5, 0] = np.nan
    points[5:8] += 50.0  # outside the grid
    grid = GridSpec((0.0, 0.0), 0.2, (10, 10))
    stats, layers = grid_layers(points, grid)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cost_map = build_costmap(points, grid)
    assert stats.grid == grid and (stats.points_dropped_nonfinite, stats.points_outside) == (5, 3)
    assert cost_map.metadata["points_total"] == 3000 and cost_map.metadata["points_used"] == 2992
    for name, layer in layers.items():
        np.testing.assert_array_equal(cost_map[name], np.asarray(layer, dtype=np.float32), err_msg=name)
