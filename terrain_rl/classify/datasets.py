"""The classifier's evaluation data: simulated scans reduced to labelled cells, and labelled real point clouds.

* **Synthetic**: terrains of the simulator's presets (:data:`terrain_rl.sim.presets.PRESETS`) scanned by the
  simulated LMS200 (the paper's two interlaced 180-line images at 0.5°), binned and reduced to feature layers
  by the cost map's own stages (:func:`terrain_rl.decision.grid_layers`). Cells of a fixed-resolution grid over
  each scan carry the majority ground-truth class of their points and the simulator's hazard truth for the
  rover. Training and held-out seeds are disjoint and fixed here (:data:`CLASSIFIER_TRAIN_SEEDS`,
  :data:`CLASSIFIER_HELDOUT_SEEDS`).
* **Real labelled LAS**: per-point classes from ASPRS codes through a label mapping, and the per-point
  feature set of that benchmark (:func:`las_features`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from ..classes import TerrainClass
from ..decision import grid_layers
from ..errors import InputError
from ..features.cells import cell_feature_table
from ..features.layers import DEFAULT_MIN_POINTS
from ..features.points import DEFAULT_K, DEFAULT_SCALES, point_features
from ..features.table import FeatureTable
from ..grid import GridSpec
from ..rover import K10, RoverProfile
from ..sim.presets import PRESETS, generate_terrain
from .costs import CELL_RESOLUTION
from .labels import LabelMapping

#: The classifier's terrain seeds, for training and for the held-out test; disjoint, fixed so results are
#: reproducible. (The envs' seeds for driving policies are ``envs.world.POLICY_*_SEEDS``.)
CLASSIFIER_TRAIN_SEEDS = tuple(range(1000, 1010))
CLASSIFIER_HELDOUT_SEEDS = tuple(range(5000, 5006))

#: Quick mode's seeds (CI-sized): still disjoint.
QUICK_CLASSIFIER_TRAIN_SEEDS = CLASSIFIER_TRAIN_SEEDS[:2]
QUICK_CLASSIFIER_HELDOUT_SEEDS = CLASSIFIER_HELDOUT_SEEDS[:1]

#: Classes whose cells are hazards for the rover in the default cost table.
HAZARD_CLASSES = (TerrainClass.ROCK, TerrainClass.DITCH, TerrainClass.SLOPE, TerrainClass.LINEAR)

#: Per-point features of the real-data benchmark: radii in metres (airborne point spacing is ~0.4–1 m) and
#: the ground window for height above ground (wider than the buildings).
LAS_SCALES = (1.0, 2.0, 4.0)
LAS_GROUND_WINDOW = 100.0
LAS_GROUND_CELL = 2.0


# ---------------------------------------------------------------------------------------- synthetic data
@dataclass
class SyntheticScan:
    """One simulated scan reduced to evaluation cells.

    Attributes:
        preset, seed: the terrain.
        layers: the ``grid_features`` layers of the scan's grid.
        cells: boolean grid mask of the evaluated cells (enough points for PCA and a labelled majority).
        table: :data:`~terrain_rl.features.cells.CELL_FEATURES` rows of those cells.
        truth: TerrainClass codes of those cells: the majority of their points' labels, except that a
            rock/ditch/slope/linear cell that is not a hazard for the rover counts as rough.
        hazard: 1 where the simulator's hazard truth for the rover is lethal in the cell.
    """

    preset: str
    seed: int
    layers: dict
    cells: np.ndarray
    table: FeatureTable
    truth: np.ndarray
    hazard: np.ndarray
    points: int = 0
    info: dict = field(default_factory=dict)


def synthetic_scan(seed: int, preset: str, rover: RoverProfile = K10, resolution: float = CELL_RESOLUTION,
                   min_points: int = DEFAULT_MIN_POINTS) -> SyntheticScan:
    """Generate a terrain, scan it with the paper's interlaced LMS200 plan, and reduce it to labelled cells."""
    from ..rangeimage import ScanPlan, world_points
    from ..sim.lidar import SimulatedLidar

    terrain = generate_terrain(seed, preset=preset)
    image = SimulatedLidar(terrain, seed=seed).scan(ScanPlan.paper_interlaced())
    points, labels = world_points(image, return_labels=True)
    # The cost map's own stages, so the evaluated cells are the cells a cost map of this scan has.
    stats, layers = grid_layers(points, GridSpec.covering(points, resolution=resolution), min_points=min_points)
    grid = stats.grid
    # Majority label of each cell's points (UNKNOWN points do not vote).
    n_classes = len(TerrainClass)
    voting = (stats.cell_index >= 0) & (labels >= 0) & (labels != TerrainClass.UNKNOWN)
    votes = np.zeros((grid.size, n_classes), dtype=np.int64)
    np.add.at(votes, (stats.cell_index[voting], labels[voting].astype(np.int64)), 1)
    truth_grid = np.where(votes.sum(axis=1) > 0, votes.argmax(axis=1), -1)
    # Hazard truth: the simulator's lethal mask, the majority of its cells inside each evaluation cell.
    _, lethal = terrain.hazards(rover)
    xc, yc = terrain.grid.cell_centers()
    xx, yy = np.meshgrid(xc, yc)
    row, col, inside = grid.world_to_cell(xx.ravel(), yy.ravel())
    flat = (row * grid.cols + col)[inside]
    lethal_share = np.bincount(flat, weights=lethal.ravel()[inside].astype(float), minlength=grid.size)
    area = np.bincount(flat, minlength=grid.size)
    with np.errstate(invalid="ignore", divide="ignore"):
        hazard_grid = lethal_share / area >= 0.5
    # Hazard-consistent truth: a rock, ditch, slope or wire cell the rover can drive over (a pebble, a
    # 3 cm dip) is, for this rover, rough ground; the simulator's class masks are wider than its hazards.
    drivable = np.isin(truth_grid, [int(c) for c in HAZARD_CLASSES]) & ~hazard_grid
    truth_grid = np.where(drivable, int(TerrainClass.ROUGH), truth_grid)
    table = cell_feature_table(layers)
    cells = (table.valid & (stats.count.ravel() >= min_points) & (truth_grid >= 0) & (area > 0))
    return SyntheticScan(preset=preset, seed=int(seed), layers=layers, cells=cells.reshape(grid.shape),
                         table=table.select(cells), truth=truth_grid[cells].astype(int),
                         hazard=hazard_grid[cells].astype(int), points=int(points.shape[0]))


def synthetic_scans(seeds, presets=PRESETS, rover: RoverProfile = K10) -> list[SyntheticScan]:
    """:func:`synthetic_scan` of every preset and seed (presets outermost)."""
    return [synthetic_scan(seed, preset, rover) for preset in presets for seed in seeds]


def stack_scans(scans):
    """The scans' cell rows stacked: (feature table, class truth, hazard truth)."""
    return (FeatureTable(np.vstack([s.table.values for s in scans]), scans[0].table.names),
            np.concatenate([s.truth for s in scans]), np.concatenate([s.hazard for s in scans]))


# --------------------------------------------------------------------------------------------- real data
def _point_table(points, scales, k=()) -> FeatureTable:
    """``point_features`` at the radii ``scales`` and the nearest-neighbour counts ``k`` with height above ground,
    its too-few-neighbours warning silenced (the points it leaves without features are predicted unknown, and
    the evaluations count them)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return point_features(points, scales=tuple(scales), k=tuple(k) or None, ground_window=LAS_GROUND_WINDOW,
                              ground_cell=LAS_GROUND_CELL)


def las_features(points, scales=LAS_SCALES) -> FeatureTable:
    """The per-point feature set of the real-data benchmark.

    Scale-free saliencies at ``scales`` (metres; default :data:`LAS_SCALES`), with scatter on a log scale
    (ground, roofs and vegetation differ by orders of magnitude in λ2/λ0, which a Gaussian fits only in logs) and
    the log of height above ground.
    """
    table = _point_table(points, scales)
    columns, names = [], []
    for scale in table.info["scales"]:
        columns.append(np.log10(table.column(f"scatter@{scale}") + 1e-4))
        names.append(f"log_scatter@{scale}")
    columns.append(np.log1p(np.maximum(table.column("height_above_ground"), 0.0)))
    names.append("log1p_height_above_ground")
    return FeatureTable(np.column_stack(columns), tuple(names), table.neighbors, dict(table.info))


def saliency_features(points, scales=LAS_SCALES, k=()) -> FeatureTable:
    """Every per-point feature at the radii ``scales`` and the nearest-neighbour counts ``k`` (linear, surface and
    scatter saliencies, verticality and the neighbourhood's height spread), scatter and the height spread on log
    scales, and the log of height above ground: the richer set of the Oakland experiments, where wires (linear)
    and poles (vertical) matter."""
    table = _point_table(points, scales, k)
    columns, names = [], []
    for scale in table.info["scales"]:
        for name in ("linear", "surface", "verticality", "z_range", "z_above_min"):
            columns.append(table.column(f"{name}@{scale}"))
            names.append(f"{name}@{scale}")
        columns.append(np.log10(table.column(f"scatter@{scale}") + 1e-4))
        names.append(f"log_scatter@{scale}")
        columns.append(np.log10(table.column(f"z_std@{scale}") + 1e-3))
        names.append(f"log_z_std@{scale}")
    columns.append(np.log1p(np.maximum(table.column("height_above_ground"), 0.0)))
    names.append("log1p_height_above_ground")
    return FeatureTable(np.column_stack(columns), tuple(names), table.neighbors, dict(table.info))


#: The radii (m) and nearest-neighbour counts of :func:`multiscale_features`: ``point_features``' defaults.
MULTISCALE_RADII = DEFAULT_SCALES
MULTISCALE_K = DEFAULT_K


def multiscale_features(points, scales=MULTISCALE_RADII, k=MULTISCALE_K) -> FeatureTable:
    """The Oakland point models' features: :func:`saliency_features` at the radii ``scales`` and at the ``k``
    nearest neighbours, and per radius the point's density and its growth:

    * ``log1p_neighbors@<r>``: log(1 + the points within r). A wire or a lone branch holds a few where a road
      holds hundreds; the trees read it together with height, which is what the density also depends on.
    * ``dimension@<r>`` (each radius but the smallest): as in :func:`context_features`, about 1 along a line, 2
      on a surface, 3 in a volume.

    The x-y column features of :func:`context_features` are left out: leave one file out, in one subsample draw
    each (docs/results/oakland.md), they lowered the three-class macro-F1, the trees learning each site's
    buildings.
    """
    table = saliency_features(points, scales, k)
    radii = [label for label in table.info["scales"] if not label.startswith("k")]
    counts = table.neighbors[:, :len(radii)].astype(np.float64)
    columns, names = [table.values], list(table.names)
    for i, label in enumerate(radii):
        columns.append(np.log1p(counts[:, i])[:, None])
        names.append(f"log1p_neighbors@{label}")
    columns.append(_dimension_columns(counts, [float(r) for r in radii]))
    names += [f"dimension@{label}" for label in radii[1:]]
    return FeatureTable(np.hstack(columns), tuple(names), table.neighbors, dict(table.info))


#: The feature functions that take nearest-neighbour counts (``k``) beside their radii; the others take radii only.
NEIGHBOUR_COUNT_FEATURES = (saliency_features, multiscale_features)


def _dimension_columns(counts, radii) -> np.ndarray:
    """log(n_r / n_prev) / log(r / r_prev) per radius but the smallest, NaN where undefined."""
    out = np.full((counts.shape[0], max(len(radii) - 1, 0)), np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        for i in range(1, len(radii)):
            growth = np.log(counts[:, i] / counts[:, i - 1]) / np.log(radii[i] / radii[i - 1])
            out[:, i - 1] = np.where((counts[:, i - 1] > 0) & np.isfinite(growth), growth, np.nan)
    return out


#: Side (m) of the x-y columns whose vertical extent is a contextual feature: a pole or a facade fills a tall
#: column, a wire or a canopy sits high in one over the ground, a road fills a flat one.
COLUMN_CELL = 1.0
#: The contextual features :func:`context_features` adds (besides ``dimension@<radius>``, one per radius but the
#: smallest); the classify command knows a model needs them from these names.
CONTEXT_COLUMNS = ("log1p_column_extent", "column_position")


def context_features(points, scales=LAS_SCALES) -> FeatureTable:
    """:func:`saliency_features` and the context of each point:

    * ``dimension@<r>``: how the neighbour count grows from the previous radius to ``r``, log(n_r / n_prev) /
      log(r / r_prev): about 1 along a wire, 2 on a surface, 3 in a crown. A density measure without the range to
      the sensor in it (that sets the absolute density, not its growth), so near and far points compare.
    * ``log1p_column_extent``: the vertical extent (m, log1p) of the :data:`COLUMN_CELL` x-y column the point
      is in, over all the cloud's points: poles, trunks and facades fill tall columns.
    * ``column_position``: the point's height in that column, 0 at its lowest point and 1 at its highest: wires
      and canopies sit near the top, ground at the bottom.
    """
    table = saliency_features(points, scales)
    array = np.asarray(points, dtype=np.float64)
    n = len(array)
    radii = [float(s) for s in table.info["scales"]]
    counts = table.neighbors.astype(np.float64)
    columns, names = [table.values, _dimension_columns(counts, radii)], list(table.names)
    names += [f"dimension@{label}" for label in table.info["scales"][1:]]
    extent = np.full(n, np.nan)
    position = np.full(n, np.nan)
    finite = np.isfinite(array).all(axis=1)
    if finite.any():
        xyz = array[finite]
        keys = np.floor(xyz[:, :2] / COLUMN_CELL).astype(np.int64)
        _, column = np.unique(keys, axis=0, return_inverse=True)
        column = column.ravel()
        low = np.full(column.max() + 1, np.inf)
        high = np.full(column.max() + 1, -np.inf)
        np.minimum.at(low, column, xyz[:, 2])
        np.maximum.at(high, column, xyz[:, 2])
        span = high[column] - low[column]
        extent[finite] = np.log1p(span)
        position[finite] = np.where(span > 1e-3, (xyz[:, 2] - low[column]) / np.maximum(span, 1e-3), 0.0)
    columns += [extent[:, None], position[:, None]]
    names += list(CONTEXT_COLUMNS)
    return FeatureTable(np.hstack(columns), tuple(names), table.neighbors, dict(table.info))


def read_labelled(path, mapping: LabelMapping):
    """(points, class names, mapped mask) of a labelled point cloud."""
    from ..io import read_points

    cloud = read_points(path)
    if "classification" not in cloud.fields:
        raise InputError(f"{path}: has no per-point classification to evaluate against")
    names, mapped = mapping.apply(cloud.fields["classification"], source=str(path))
    return cloud.points, names, mapped
