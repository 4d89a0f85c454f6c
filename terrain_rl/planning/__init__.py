"""Planning on cost maps: minimum-cost paths, Nav2 inflation, exports planners load, and a cost-map service.

    from terrain_rl.planning import plan_path, Inflation
    result = plan_path(cost_map, (0.5, 0.0), (8.0, 2.0), inflation=Inflation.from_rover())
    result.success, result.path, result.cost, result.length
"""

from .costvalues import (
    FREE_SPACE,
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    MAX_NON_OBSTACLE,
    NO_INFORMATION,
    costmap_to_occupancy,
    costmap_values,
    occupancy_to_costmap,
)
from .export import (
    OccupancyGrid,
    costmap_2d,
    export_costmap,
    load_nav2_map,
    save_costmap_2d,
    save_nav2_map,
    to_occupancy_grid,
)
from .inflation import Inflation
from .planner import PATH_COST_WEIGHT, Planner, PlanResult, PlanStatus, plan_path, traversal_cost

__all__ = [
    "FREE_SPACE",
    "INSCRIBED_INFLATED_OBSTACLE",
    "LETHAL_OBSTACLE",
    "MAX_NON_OBSTACLE",
    "NO_INFORMATION",
    "PATH_COST_WEIGHT",
    "Inflation",
    "OccupancyGrid",
    "PlanResult",
    "PlanStatus",
    "Planner",
    "costmap_2d",
    "costmap_to_occupancy",
    "costmap_values",
    "export_costmap",
    "load_nav2_map",
    "occupancy_to_costmap",
    "plan_path",
    "save_costmap_2d",
    "save_nav2_map",
    "to_occupancy_grid",
    "traversal_cost",
]
