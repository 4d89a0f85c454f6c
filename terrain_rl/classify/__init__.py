"""Terrain classification: the EM/Bayesian saliency classifier, the paper's threshold rule as an estimator,
boosted trees and the two-stage contextual point model, class → cost tables, persistence without pickle, label
mappings and the evaluation."""

from .boosted import BoostedTerrainClassifier
from .contextual import ContextualPointClassifier
from .costs import CELL_RESOLUTION, ClassifierCostMethod, CostTable, class_name
from .gmm import PredictionWithRejection, SaliencyGMMClassifier
from .labels import ASPRS_DEFAULT, LabelMapping
from .persistence import load_model, save_model
from .threshold import ThresholdClassifier

#: The per-cell classifier trained by experiments/classifier_vs_threshold.py on the synthetic training seeds.
DEFAULT_MODEL = __import__("pathlib").Path(__file__).parent / "models" / "saliency_cells.npz"
#: Cell size (m) the shipped classifier was trained at; its features (continuity, counts) depend on it.
DEFAULT_MODEL_RESOLUTION = CELL_RESOLUTION


def default_model(rover=None, geometry=None) -> ClassifierCostMethod:
    """The shipped saliency classifier as a cost method for ``build_costmap`` (use a grid of
    ``DEFAULT_MODEL_RESOLUTION`` cells, the size it was trained at); ``geometry`` as for
    :class:`ClassifierCostMethod` (the world map passes its own step and slope limits)."""
    from ..rover import K10

    return ClassifierCostMethod(load_model(DEFAULT_MODEL), rover=rover or K10, geometry=geometry)

__all__ = [
    "ASPRS_DEFAULT",
    "BoostedTerrainClassifier",
    "ClassifierCostMethod",
    "ContextualPointClassifier",
    "DEFAULT_MODEL",
    "DEFAULT_MODEL_RESOLUTION",
    "CostTable",
    "LabelMapping",
    "PredictionWithRejection",
    "SaliencyGMMClassifier",
    "ThresholdClassifier",
    "class_name",
    "default_model",
    "load_model",
    "save_model",
]
