"""The compiled k-nearest-neighbour search (features._knn) is exact: the same neighbours, in the same order, as a
brute-force distance matrix with the same rule (the point itself first, then by squared distance, equal
distances by smaller index), on every kind of cloud where a grid search can slip; and point_features(k=...) is
unchanged from the k-d tree it replaces."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

import terrain_rl.features.points as points_module
from terrain_rl import InputError
from terrain_rl.features._knn import knn_cell_order, knn_index
from terrain_rl.features.points import point_features


def brute_force(points, k):
    """Row i: i, then the others by (dx² + dy² + dz², index), the first min(k, m) in all."""
    m = points.shape[0]
    width = min(k, m)
    out = np.empty((m, width), dtype=np.int64)
    others = np.arange(m)
    for i in range(m):
        d = points - points[i]
        d2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]  # the kernel's order of the sum
        d2[i] = -1.0  # the point itself first, ahead of any duplicate
        out[i] = np.lexsort((others, d2))[:width]
    return out


def _surface(rng, n=3000, side=6.0):
    xy = rng.uniform(0, side, (n, 2))
    z = 0.3 * np.sin(xy[:, 0] / 0.8) + 0.2 * np.cos(xy[:, 1] / 0.6) + rng.normal(0, 0.01, n)
    return np.column_stack([xy, z])


def _clouds():
    rng = np.random.default_rng(7)
    lattice = np.stack(np.meshgrid(np.arange(7.0), np.arange(6.0), np.arange(4.0), indexing="ij"), -1)
    direction = np.array([0.3, -0.5, 0.8])
    return {
        "uniform-3d": rng.uniform(0, 1, (1500, 3)),
        "surface": _surface(rng),
        # dense blobs 1000 m apart: most of the bounding box is empty, each blob sits in a few coarse cells
        "clusters": np.vstack([c + rng.normal(0, 0.05, (400, 3)) for c in ([0, 0, 0], [1000, 3, 2], [4, 1000, -1])]),
        "duplicates": np.repeat(rng.uniform(0, 1, (60, 3)), 7, axis=0)[rng.permutation(420)],
        "line": np.outer(rng.uniform(0, 20, 500), direction),
        "vertical-line": np.column_stack([np.full(400, 2.0), np.full(400, -1.0), rng.uniform(0, 30, 400)]),
        "lattice": lattice.reshape(-1, 3)[rng.permutation(lattice.size // 3)],
        # a heap of copies: more candidates at distance 0 than the bucket sort takes (the merge-sort path)
        "identical": np.full((300, 3), 3.25),
        "heap-and-scatter": np.vstack([np.full((200, 3), 0.5), rng.uniform(0, 1, (200, 3))])[rng.permutation(400)],
        "fewer-than-k": rng.uniform(0, 1, (7, 3)),
        "single": np.zeros((1, 3)),
        # a huge extent with few points (coarse cells, capped), and 10^6 m offsets left in
        "sparse-huge": rng.uniform(-1e6, 1e6, (60, 3)),
        "offset": _surface(rng, n=800) + np.array([2.4e6, 6.0e5, 1.4e3]),
        "wall-and-ground": np.vstack([np.column_stack([rng.uniform(0, 10, 600), np.full(600, 5.0),
                                                       rng.uniform(0, 8, 600)]),
                                      np.column_stack([rng.uniform(0, 10, (600, 2)), rng.normal(0, 0.02, 600)])]),
    }


CLOUDS = _clouds()


@pytest.mark.parametrize("name", list(CLOUDS))
@pytest.mark.parametrize("k", [1, 2, 9, 20])
def test_neighbours_are_exactly_the_brute_force_ones(name, k):
    points = CLOUDS[name]
    found = knn_index(points, k)
    expected = brute_force(points, k)
    assert found.shape == expected.shape == (len(points), min(k, len(points)))
    np.testing.assert_array_equal(found, expected)
    # (the same sets, in the same order: the point itself first, then by distance, ties by index)
    assert np.array_equal(found[:, 0], np.arange(len(points)))


def test_ties_go_to_the_smaller_index_in_a_lattice():
    # a point inside a lattice has 6 neighbours at distance 1, 12 at √2, 8 at √3: k = 1 + 6 + 5 cuts the √2 shell
    points = CLOUDS["lattice"]
    found = knn_index(points, 12)
    inner = np.flatnonzero(np.all((points > 0) & (points < [6, 5, 3]), axis=1))
    for i in inner:
        d2 = ((points[found[i]] - points[i]) ** 2).sum(axis=1)
        assert d2.tolist() == [0] + [1] * 6 + [2] * 5
        shell = np.flatnonzero(((points - points[i]) ** 2).sum(axis=1) == 2)
        np.testing.assert_array_equal(found[i, 7:], np.sort(shell)[:5])


def test_duplicates_put_the_point_itself_first_then_its_copies_by_index():
    points = np.repeat(np.array([[0.0, 0, 0], [5.0, 0, 0]]), 6, axis=0)  # two stacks of 6 copies
    found = knn_index(points, 4)
    np.testing.assert_array_equal(found[0], [0, 1, 2, 3])
    np.testing.assert_array_equal(found[4], [4, 0, 1, 2])
    np.testing.assert_array_equal(found[11], [11, 6, 7, 8])


def test_fewer_points_than_k_gives_every_point_all_the_others():
    points = CLOUDS["fewer-than-k"]
    found = knn_index(points, 20)
    assert found.shape == (7, 7)
    assert all(sorted(row) == list(range(7)) for row in found)


def test_distances_agree_with_ckdtree(rng):
    points = rng.normal(0, 1, (4000, 3)) * [3.0, 2.0, 0.5]
    found = knn_index(points, 16)
    ours = np.sort(np.sqrt(((points[found] - points[:, None, :]) ** 2).sum(axis=2)), axis=1)
    theirs, _ = cKDTree(points).query(points, k=16)
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12)


def test_cell_order_rows_are_the_same_neighbours_in_the_search_order(rng):
    points = _surface(rng, n=2000)
    order, index = knn_cell_order(points, 10)
    assert sorted(order) == list(range(2000))
    np.testing.assert_array_equal(index[:, 0], np.arange(2000))
    by_point = np.empty_like(index)
    by_point[order] = order[index]
    np.testing.assert_array_equal(by_point, brute_force(points, 10))


def test_invalid_input_is_refused():
    with pytest.raises(InputError, match="finite"):
        knn_index(np.array([[0.0, 0, 0], [np.nan, 1, 1]]), 2)
    with pytest.raises(InputError, match=r"\(m, 3\)"):
        knn_index(np.zeros((5, 2)), 2)
    with pytest.raises(InputError, match="positive integer"):
        knn_index(np.zeros((5, 3)), 0)
    assert knn_index(np.zeros((0, 3)), 5).shape == (0, 0)


def _ckdtree_cell_order(points, k):
    """The previous implementation's neighbours: a k-d tree query, in the points' own order."""
    _, found = cKDTree(points).query(points, k=k)
    return np.arange(len(points)), found.reshape(len(points), k).astype(np.int64)


@pytest.mark.parametrize("k", [12, (6, 20)], ids=["k12", "k6+20"])
def test_point_features_equal_those_from_ckdtree_neighbours(rng, monkeypatch, k):
    points = _surface(rng, n=3000)
    points[::10, 2] += rng.normal(0, 0.2, 300)  # some scatter, so every feature varies
    points[[5, 77, 1234]] = np.nan  # NaN rows: NaN features, and no one's neighbour
    ours = point_features(points, k=k, warn=False)
    with monkeypatch.context() as patch:
        patch.setattr(points_module, "knn_cell_order", _ckdtree_cell_order)
        reference = point_features(points, k=k, warn=False)
    assert ours.names == reference.names
    np.testing.assert_array_equal(ours.neighbors, reference.neighbors)
    np.testing.assert_allclose(ours.values, reference.values, rtol=1e-9, atol=1e-12, equal_nan=True)
    assert np.isnan(ours.values[[5, 77, 1234]]).all() and not np.isnan(np.delete(ours.values, [5, 77, 1234], 0)).any()
    assert ours.info == reference.info
