"""The paper's threshold rule as a scikit-learn style classifier, so it and the learned one meet on one data set.

Wong's decision: a cell whose continuity (largest height step to a neighbour) exceeds 10 cm is impassable;
of the rest, normalised roughness (λ2) over 0.5 is a hazard. The rule knows passable vs hazard only, so its
classes are assigned as the rule's own reasons allow: a continuity failure is a ``rock`` (the cell rises to a
neighbour at least as much as it falls) or a ``ditch`` (it mostly falls); a roughness failure is a ``rock``
(rubble); everything else is ``smooth``; cells without features are ``unknown``. Nothing is learned:
``fit`` only records the label set. Normalisation is over the rows of one ``predict`` call, so pass one scan
(one map's cells) at a time to reproduce the paper.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.validation import check_is_fitted

from ..classes import TerrainClass
from ..decision import ThresholdBaseline
from ..errors import InputError
from ..features.cells import CELL_FEATURES, LOG_FLOOR

_COLUMNS = ("cell:continuity", "cell:step_up", "cell:drop", "cell:log_roughness")


class ThresholdClassifier(ClassifierMixin, BaseEstimator):
    """The paper's rule (10 cm continuity, 0.5 normalised roughness) on :data:`CELL_FEATURES` rows.

    Args: as :class:`~terrain_rl.decision.ThresholdBaseline`.
    """

    def __init__(self, continuity_threshold=0.10, roughness_threshold=0.5, normalization="minmax",
                 roughness_scale=1e-3):
        self.continuity_threshold = continuity_threshold
        self.roughness_threshold = roughness_threshold
        self.normalization = normalization
        self.roughness_scale = roughness_scale

    def _baseline(self) -> ThresholdBaseline:
        return ThresholdBaseline(continuity_threshold=self.continuity_threshold,
                                 roughness_threshold=self.roughness_threshold, normalization=self.normalization,
                                 roughness_scale=self.roughness_scale)

    def fit(self, X, y=None):
        """Record the classes (nothing is learned); validates the thresholds and the feature set."""
        self._baseline()
        self._columns(X)
        self.classes_ = np.array([int(c) for c in TerrainClass])
        self.n_features_in_ = len(CELL_FEATURES)
        self.feature_set_ = CELL_FEATURES
        return self

    @staticmethod
    def _columns(X):
        names = getattr(X, "feature_names", None)
        values = np.asarray(X, dtype=np.float64)
        if values.ndim != 2:
            raise InputError(f"ThresholdClassifier needs a 2-D feature table, got shape {values.shape}")
        if names is None:
            if values.shape[1] != len(CELL_FEATURES):
                raise InputError(f"ThresholdClassifier reads the cell feature set {list(CELL_FEATURES)}; "
                                 f"got {values.shape[1]} unnamed columns")
            names = CELL_FEATURES
        names = tuple(names)
        missing = [c for c in _COLUMNS if c not in names]
        if missing:
            raise InputError(f"ThresholdClassifier needs the cell features {missing}; build the rows with "
                             "terrain_rl.features.cells.cell_feature_table")
        return [values[:, names.index(c)] for c in _COLUMNS]

    def decide_rows(self, X) -> dict:
        """The baseline's decision per row: ``hazard`` (1/0/NaN) and the class codes."""
        continuity, step_up, drop, log_roughness = self._columns(X)
        roughness = np.power(10.0, log_roughness) - LOG_FLOOR
        decision = self._baseline().decide({"continuity": continuity, "roughness": roughness})
        passable = decision["passable"]
        with np.errstate(invalid="ignore"):
            steep = continuity > self.continuity_threshold
        labels = np.full(continuity.shape, int(TerrainClass.UNKNOWN))
        labels[passable == 1] = int(TerrainClass.SMOOTH)
        labels[(passable == 0) & ~steep] = int(TerrainClass.ROCK)
        rises = step_up >= drop
        labels[steep & rises] = int(TerrainClass.ROCK)
        labels[steep & ~rises] = int(TerrainClass.DITCH)
        hazard = np.where(np.isfinite(passable), 1.0 - passable, np.nan)
        return {"hazard": hazard, "labels": labels, "passable": passable}

    def predict(self, X):
        check_is_fitted(self, "classes_")
        return self.decide_rows(X)["labels"]

    def predict_hazard(self, X):
        """1 where the rule calls the cell impassable, 0 passable, NaN unknown."""
        check_is_fitted(self, "classes_")
        return self.decide_rows(X)["hazard"]
