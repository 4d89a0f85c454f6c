"""terrain_rl: tilting 2-D LIDAR terrain analysis, from the scanner's bytes to cost maps, plans and policies.

The public API of the paper's pipeline::

    from terrain_rl import build_costmap
    cost_map = build_costmap(points)          # (N, 3) metres, REP-103 base frame
    cost_map.layers["cost"], cost_map.layers["passable"]
"""

from .costmap import CostMap
from .decision import CostMethod, ThresholdBaseline, build_costmap
from .errors import DeviceError, DeviceTimeout, FileFormatError, InputError, TerrainRLError
from .features.grid import GridStats, bin_points
from .grid import GridSpec
from .rangeimage import Mount, Pose, RangeImage, Reason

__version__ = "0.1.0"

__all__ = [
    "CostMap",
    "CostMethod",
    "DeviceError",
    "DeviceTimeout",
    "FileFormatError",
    "GridSpec",
    "GridStats",
    "InputError",
    "Mount",
    "Pose",
    "RangeImage",
    "Reason",
    "TerrainRLError",
    "ThresholdBaseline",
    "__version__",
    "bin_points",
    "build_costmap",
]
