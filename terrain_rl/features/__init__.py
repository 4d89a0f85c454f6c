"""Grid binning, eigen features, continuity/step/slope, hole filling."""

from .eigen import eigh3, eigvalsh3, saliencies, slope_from_normal
from .grid import GridStats, bin_points
from .layers import DEFAULT_MIN_POINTS, fill_holes, gradient_magnitude, grid_features, height_steps

__all__ = [
    "DEFAULT_MIN_POINTS",
    "GridStats",
    "bin_points",
    "eigh3",
    "eigvalsh3",
    "fill_holes",
    "gradient_magnitude",
    "grid_features",
    "height_steps",
    "saliencies",
    "slope_from_normal",
]
