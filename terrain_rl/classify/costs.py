"""From class posteriors to a cost map: the class → cost table and the cost method ``build_costmap`` calls.

The default table, for a rover given as a :class:`~terrain_rl.rover.RoverProfile` (K10 by default):

=============  =======  ==========================================================================
class          cost     why
=============  =======  ==========================================================================
smooth         0.0      free driving
rough          0.35     traversable, slower and harder on the wheels
rock           1.0      positive obstacle: lethal
ditch          1.0      negative obstacle: lethal
slope          1.0      steeper than ``max_slope``: lethal
vegetation     0.6      grass and shrubs: passable with care if ``clearance`` ≥ 0.15 m, else lethal
linear         1.0      wires and branches entangle: lethal
unknown        1.0      unfamiliar terrain (rejected by the classifier) is never called safe
=============  =======  ==========================================================================

A class with cost 1 is *lethal*. A cell is impassable when the posterior mass of the lethal classes reaches
``hazard_probability`` (0.5), when the classifier rejects it as unknown, or — whatever the classifier says —
when it is the upper side of a height step to a neighbour over the rover's ``max_step`` (the paper's 10 cm): every
such step keeps one lethal cell. With a ``geometry`` (a threshold method, e.g. the world map's), its step test and
slope limit take that place: the rover's physical limits always hold, the classifier adds the terrain types.
The cost of a passable cell is its expected class cost Σ P(c | x) cost(c).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..classes import CLASS_NAMES, TerrainClass
from ..errors import InputError
from ..features.cells import CELL_FEATURES, CONTEXT_REACH_CELLS, cell_feature_table
from ..features.layers import DEFAULT_MIN_POINTS
from ..rover import K10, RoverProfile

#: Cell size (m) of the cost maps the classifiers are trained and evaluated on; per-cell features (continuity,
#: point counts) depend on it, so a trained classifier expects grids of this resolution.
CELL_RESOLUTION = 0.15

#: Clearance (m) above which vegetation is passable at a cost rather than lethal.
VEGETATION_CLEARANCE = 0.15


def class_name(label) -> str:
    """The name of a class label: ``TerrainClass`` codes become their lower-case names, others ``str()``."""
    value = label.item() if isinstance(label, np.generic) else label
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool) and 0 <= int(value) < len(CLASS_NAMES):
        return CLASS_NAMES[int(value)]
    return str(value)


@dataclass(frozen=True)
class CostTable:
    """Cost (0 free … 1 lethal) of each class, keyed by class name (see :func:`class_name`)."""

    costs: dict

    def __post_init__(self):
        for name, cost in self.costs.items():
            if not (np.isfinite(cost) and 0.0 <= cost <= 1.0):
                raise InputError(f"the cost of class {name!r} must be in [0, 1], got {cost}")

    @classmethod
    def for_rover(cls, rover: RoverProfile = K10) -> CostTable:
        """The documented default table (module docstring) for ``rover``."""
        vegetation = 0.6 if rover.clearance >= VEGETATION_CLEARANCE else 1.0
        return cls({
            "smooth": 0.0, "rough": 0.35, "rock": 1.0, "ditch": 1.0, "slope": 1.0,
            "vegetation": vegetation, "linear": 1.0, "unknown": 1.0,
        })

    def cost(self, label) -> float:
        name = class_name(label)
        if name not in self.costs:
            raise InputError(f"the cost table has no cost for class {name!r}; it covers {sorted(self.costs)}")
        return float(self.costs[name])

    def lethal(self, label) -> bool:
        return self.cost(label) >= 1.0

    def to_dict(self) -> dict:
        return dict(self.costs)


class ClassifierCostMethod:
    """A fitted per-cell classifier as a :class:`~terrain_rl.decision.CostMethod` for ``build_costmap``.

    Args:
        classifier: fitted on :func:`~terrain_rl.features.cells.cell_feature_table` rows, with
            ``predict_proba``; one with ``predict_with_rejection`` (a
            :class:`~terrain_rl.classify.SaliencyGMMClassifier`) also gives rejections and familiarity.
        cost_table: default ``CostTable.for_rover(rover)``.
        rover: its ``max_step`` is the continuity limit that stays lethal whatever the classifier says.
        hazard_probability: posterior mass of lethal classes from which a cell is impassable.
        min_points: the fewest points per cell for PCA (cells with fewer are unknown unless a step is lethal).
        geometry: a :class:`~terrain_rl.decision.ThresholdBaseline` whose geometric hazards (its step test and
            slope limit, not its roughness) stay lethal whatever the classifier says, e.g. the world map's
            ``mapping.map_cost_method(rover)`` (plane-removed steps, the highest point over the ground, the
            rover's steepest climb); None: the paper's continuity, the upper side of a step over ``max_step``.

    Layers added: ``p_<class>`` per class of the classifier, ``class`` (label code; ``unknown`` = 7 for
    rejected cells; NaN where features are missing), ``familiarity`` (best class log-likelihood when the
    classifier has ``score_samples``), ``hazard_class`` (1/0/NaN), ``hazard_continuity`` (1/0/NaN: the upper
    side of a step over ``max_step``, or the geometry's step), ``hazard_slope`` (with a geometry that has a
    slope limit), ``cost`` and ``passable``.
    """

    def __init__(self, classifier, cost_table: CostTable | None = None, rover: RoverProfile = K10,
                 hazard_probability: float = 0.5, min_points: int = DEFAULT_MIN_POINTS, geometry=None):
        if not hasattr(classifier, "predict_proba") or not hasattr(classifier, "classes_"):
            raise InputError("ClassifierCostMethod needs a fitted classifier with predict_proba and classes_")
        if not 0.0 < hazard_probability <= 1.0:
            raise InputError(f"hazard_probability must be in (0, 1], got {hazard_probability}")
        self.classifier = classifier
        self.rover = rover
        self.cost_table = CostTable.for_rover(rover) if cost_table is None else cost_table
        self.hazard_probability = float(hazard_probability)
        self.min_points = int(min_points)
        if geometry is not None and not hasattr(geometry, "geometric_hazards"):
            raise InputError(f"geometry must be a ThresholdBaseline (its step and slope limits), got "
                             f"{type(geometry).__name__}")
        self.geometry = geometry
        names = getattr(classifier, "feature_set_", None)
        if names is not None and tuple(names) != CELL_FEATURES:
            raise InputError(f"a cost map classifies cells, so the classifier must be trained on the cell feature "
                             f"set {list(CELL_FEATURES)}; this one was trained on {list(names)}")
        classes = list(classifier.classes_)
        self._costs = np.array([self.cost_table.cost(c) for c in classes])
        self._lethal = self._costs >= 1.0

    def describe(self) -> dict:
        clf = self.classifier
        params = {k: v for k, v in clf.get_params().items() if isinstance(v, (int, float, str, bool, type(None)))}
        return {
            "method": type(clf).__name__,
            "params": params,
            "classes": [class_name(c) for c in clf.classes_],
            "feature_set": list(CELL_FEATURES),
            "cost_table": self.cost_table.to_dict(),
            "max_step": self.rover.max_step,
            "hazard_probability": self.hazard_probability,
            "geometry": None if self.geometry is None else self.geometry.describe(),
        }

    def reach_cells(self) -> int | None:
        """Cells either side of a cell whose features its decision reads: its context features' reach (each row
        is classified on its own), so a world map decides only around what a scan changed; None when the
        geometry rescales over the whole map."""
        if self.geometry is None:
            return CONTEXT_REACH_CELLS
        reach = self.geometry.reach_cells()
        return None if reach is None else max(CONTEXT_REACH_CELLS, int(reach))

    def decide(self, features: dict) -> dict:
        shape = np.shape(features["continuity"])
        table = cell_feature_table(features)
        valid = table.valid & (np.asarray(features["certainty"]).ravel() >= self.min_points)
        classes = self.classifier.classes_
        n = table.values.shape[0]
        proba = np.full((n, classes.size), np.nan)
        rejected = np.zeros(n, dtype=bool)
        label_code = np.full(n, np.nan)
        familiarity = np.full(n, np.nan)
        if valid.any():
            rows = table.select(valid)
            if hasattr(self.classifier, "predict_with_rejection"):
                labels, p, rej, familiarity[valid] = self.classifier.predict_with_rejection(rows)
            else:
                p = self.classifier.predict_proba(rows)
                labels, rej = classes[np.argmax(p, axis=1)], np.zeros(p.shape[0], dtype=bool)
            proba[valid] = p
            rejected[valid] = rej
            # one code per distinct label, not per cell: a world map decides thousands of cells a stop
            distinct, which = np.unique(np.asarray(labels), return_inverse=True)
            label_code[valid] = np.array([_label_code(v) for v in distinct], dtype=float)[which.ravel()]
        p_lethal = proba[:, self._lethal].sum(axis=1) if self._lethal.any() else np.where(valid, 0.0, np.nan)
        expected = proba @ self._costs
        hazard_class = np.where(valid, (p_lethal >= self.hazard_probability) | rejected, np.nan)
        extra = {}
        if self.geometry is None:
            # Every step over max_step has one lethal cell: the upper one (the rock's top, the ditch's brink),
            # whose drop to a neighbour exceeds the limit. Marking the lower one too, as the symmetric continuity
            # does, blocks the free ground at the foot of every obstacle without blocking any step more.
            continuity = np.asarray(features["continuity"], dtype=float).ravel()
            drop = np.asarray(features["drop"], dtype=float).ravel()
            with np.errstate(invalid="ignore"):
                step = drop > self.rover.max_step
            lethal = step
        else:
            height, steep, tilted = self.geometry.geometric_hazards(features)
            continuity, step = np.asarray(height, dtype=float).ravel(), np.asarray(steep).ravel()
            lethal = step | np.asarray(tilted).ravel()
            extra = self.geometry.slope_layers(features, tilted)
        passable = np.full(n, np.nan)
        passable[valid] = np.where(hazard_class[valid] == 1, 0.0, 1.0)
        passable[lethal] = 0.0
        cost = np.where(passable == 1.0, np.minimum(expected, 1.0), np.nan)
        cost[passable == 0.0] = 1.0
        out = {f"p_{class_name(c)}": proba[:, i].reshape(shape) for i, c in enumerate(classes)}
        out.update({
            "class": label_code.reshape(shape),
            "familiarity": familiarity.reshape(shape),
            "hazard_class": hazard_class.reshape(shape),
            "hazard_continuity": np.where(np.isfinite(continuity), step, np.nan).reshape(shape),
            "passable": passable.reshape(shape),
            "cost": cost.reshape(shape),
            **extra,
        })
        return out


def _label_code(label) -> float:
    """A label as a float for the ``class`` layer: TerrainClass codes as they are, names via TerrainClass."""
    value = label.item() if isinstance(label, np.generic) else label
    if isinstance(value, (int, np.integer)):
        return float(value)
    try:
        return float(TerrainClass[str(value).upper()])
    except KeyError:
        return float(TerrainClass.UNKNOWN)
