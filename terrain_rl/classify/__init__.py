"""Terrain classification: the EM/Bayesian saliency classifier, the paper's threshold rule as an estimator,
class → cost tables, persistence without pickle, label mappings and the evaluation."""

from .costs import ClassifierCostMethod, CostTable, class_name
from .gmm import SaliencyGMMClassifier
from .labels import ASPRS_DEFAULT, LabelMapping
from .persistence import load_model, save_model
from .threshold import ThresholdClassifier

__all__ = [
    "ASPRS_DEFAULT",
    "ClassifierCostMethod",
    "CostTable",
    "LabelMapping",
    "SaliencyGMMClassifier",
    "ThresholdClassifier",
    "class_name",
    "load_model",
    "save_model",
]
