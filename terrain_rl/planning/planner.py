"""Minimum-cost paths on a :class:`~terrain_rl.costmap.CostMap`.

The graph is 8-connected: a move between neighbouring cell centres a → b of length ℓ (the resolution, or √2 ×
it diagonally) costs ``ℓ · (c_a + c_b) / 2`` with the per-metre cost ``c = 1 + weight · cost``, so a path's cost
is its length in metres weighted by the cost it crosses, and a free path costs exactly its length. Impassable
cells have ``c = ∞``:

* lethal cells (``passable == 0``);
* with :class:`~terrain_rl.planning.inflation.Inflation`, cells within the inscribed radius of a lethal cell
  (Nav2 cost ≥ 253); outside it, within the inflation radius, the cell's cost becomes
  ``max(cost, exp(−cost_scaling_factor · (d − inscribed_radius)))`` (:meth:`Inflation.inflate` on the float
  cost; the costmap_2d export writes the same decay as Nav2's ``⌊252 · decay⌋``);
* unknown cells (``passable`` or ``cost`` NaN) when ``unknown="lethal"``. ``unknown="free"`` gives them cost 0
  and a number in [0, 1] that fixed cost, like Nav2's ``allow_unknown`` and traversability_estimation's
  default value for unknown cells.

Diagonal moves may pass between two impassable cells that touch at a corner (as in Nav2's NavFn); inflate to
keep the footprint off such gaps. Paths are the centres of the cells crossed, from the start's cell to the
goal's.

Two searches, same graph, same optimal cost:

* ``backend="astar"`` (default): a numba-compiled A* (:mod:`terrain_rl.planning._astar`) with the octile
  distance × the map's smallest per-metre cost as heuristic (admissible and consistent, so optimal).
* ``backend="mcp"``: ``skimage.graph.MCP_Geometric`` (compiled Dijkstra), whose edge cost is the one above.

Why a hand-written search although skimage has one: MCP_Geometric is Dijkstra and explores almost the whole map,
and measured against the plain heapq A* of ``benchmarks/planning.py`` (same process) it was only 9.2–14× faster
at 1000 × 1000, missing the ≥ 10× target in some runs (9.7–11.2× again in the recorded runs). The compiled A*
costs less per expanded cell (a 4-ary heap in preallocated arrays, a cost field padded with ``inf`` so there are
no bounds checks) and, where most cells are cheap, expands fewer of them. On the benchmark's 1000 × 1000 map
it plans in about 0.2 s against MCP_Geometric's 0.33 s, 15–18× faster than the reference over every run, with
equal path costs (docs/results/planning_benchmark.md; 2 shared, busy CPU cores). There the heuristic is weak
(the cheapest cell costs 1 per metre, a typical one about 3.5), so A* expands 892,581 cells, as many as Dijkstra
(h = 0) does: the gain is the cost per cell, not fewer cells.

The first plan in a fresh install compiles the search (a few seconds); numba caches it on disk after that.

:class:`Planner` prepares the cost field once and plans many times on it (the environments' baseline);
:func:`plan_path` is the one-shot form.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from scipy import ndimage
from skimage.graph import MCP_Geometric

from ..costmap import CostMap
from ..errors import InputError
from ._astar import astar, pad_costs
from ._shortcut import shortcut
from .inflation import Inflation

#: The default weight ``w`` of the per-metre cost ``1 + w · cost``: the one value of it. The envs' path cost and
#: reward, the planner baselines, the service and the ``plan`` command read it from here, so all measure alike.
PATH_COST_WEIGHT = 5.0

UNKNOWN_POLICIES = ("lethal", "free")
BACKENDS = ("astar", "mcp")
# The A* indexes cells of the padded field with int32.
_MAX_ASTAR_CELLS = 2**31 - 1


class PlanStatus(str, Enum):
    """Why a plan succeeded or failed."""

    OK = "ok"
    START_OFF_MAP = "start_off_map"
    GOAL_OFF_MAP = "goal_off_map"
    START_BLOCKED = "start_blocked"
    GOAL_BLOCKED = "goal_blocked"
    NO_PATH = "no_path"


@dataclass(frozen=True)
class PlanResult:
    """The outcome of one plan.

    Attributes:
        status: :class:`PlanStatus`; ``success`` is ``status is PlanStatus.OK``.
        path: (K, 2) x, y in metres of the cell centres from start to goal; (0, 2) on failure.
        cells: (K, 2) row, col of the same cells.
        cost: the path's cost in weighted metres (see the module docstring); ``inf`` on failure.
        length: the path's length in metres; ``inf`` on failure.
        seconds: planning time (search and traceback; not the cost-field preparation).
        message: what happened, in words.
        corners: (M, 2) x, y in metres of the path's corners: with ``smooth``, the ends of its straight legs
            (``path`` samples them); else ``path`` itself.
    """

    status: PlanStatus
    path: np.ndarray = field(repr=False)
    cells: np.ndarray = field(repr=False)
    cost: float
    length: float
    seconds: float
    message: str
    corners: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        if self.corners is None:
            object.__setattr__(self, "corners", self.path)

    @property
    def success(self) -> bool:
        return self.status is PlanStatus.OK

    def to_dict(self) -> dict:
        """JSON-ready form (``cost``/``length`` are ``None`` on failure)."""
        return {
            "success": self.success,
            "status": self.status.value,
            "message": self.message,
            "cost": self.cost if self.success else None,
            "length": self.length if self.success else None,
            "seconds": self.seconds,
            "path": self.path.tolist(),
            "corners": self.corners.tolist(),
        }


def _check_weight(weight) -> float:
    try:
        value = float(weight)
    except (TypeError, ValueError):
        raise InputError(f"weight must be a number ≥ 0, got {weight!r}") from None
    if not math.isfinite(value) or value < 0:
        raise InputError(f"weight must be a finite number ≥ 0, got {weight!r}")
    return value


def _unknown_cost(unknown) -> float:
    """The cost of an unknown cell (0 … 1) or ``inf`` for the ``"lethal"`` policy."""
    if isinstance(unknown, str):
        if unknown == "lethal":
            return math.inf
        if unknown == "free":
            return 0.0
        raise InputError(f"unknown must be 'lethal', 'free' or a cost in [0, 1], got {unknown!r}")
    if isinstance(unknown, bool):
        raise InputError(f"unknown must be 'lethal', 'free' or a cost in [0, 1], got {unknown!r}")
    try:
        value = float(unknown)
    except (TypeError, ValueError):
        raise InputError(f"unknown must be 'lethal', 'free' or a cost in [0, 1], got {unknown!r}") from None
    if not 0.0 <= value <= 1.0:
        raise InputError(f"a fixed cost for unknown cells must be in [0, 1], got {unknown!r}")
    return value


def traversal_cost(cost_map: CostMap, *, weight: float = PATH_COST_WEIGHT, unknown="lethal",
                   inflation: Inflation | None = None) -> np.ndarray:
    """Per-metre cost of every cell, ``1 + weight · cost``, ``inf`` where impassable (float64, grid shape).

    See the module docstring for lethal, inflated and unknown cells.
    """
    if not isinstance(cost_map, CostMap):
        raise InputError(f"expected a CostMap, got {type(cost_map).__name__}")
    weight = _check_weight(weight)
    unknown_cost = _unknown_cost(unknown)
    if inflation is not None and not isinstance(inflation, Inflation):
        raise InputError(f"inflation must be an Inflation or None, got {type(inflation).__name__}")
    cost = cost_map.cost.astype(np.float64)
    passable = cost_map.passable
    with np.errstate(invalid="ignore"):
        known = (passable == 1) & np.isfinite(cost)
    lethal = passable == 0
    unknown_cells = ~known & ~lethal
    effective = np.where(known, np.clip(cost, 0.0, 1.0), 0.0)
    effective[unknown_cells] = 0.0 if math.isinf(unknown_cost) else unknown_cost
    blocked = lethal.copy()
    if math.isinf(unknown_cost):
        blocked |= unknown_cells
    if inflation is not None:
        effective, inscribed = inflation.inflate(effective, lethal, cost_map.grid.resolution, unknown=unknown_cells)
        blocked |= inscribed
    out = 1.0 + weight * effective
    out[blocked] = np.inf
    return out


def _as_xy(value, name: str) -> tuple[float, float]:
    try:
        array = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be two numbers x, y in metres, got {value!r}") from None
    if array.shape != (2,) or not np.isfinite(array).all():
        raise InputError(f"{name} must be two finite numbers x, y in metres, got {value!r}")
    return float(array[0]), float(array[1])


class Planner:
    """Plans minimum-cost paths on one cost map; prepare once, call :meth:`plan` many times.

    Args:
        cost_map: the :class:`CostMap`.
        weight: ``w`` in the per-metre cost ``1 + w · cost`` (default :data:`PATH_COST_WEIGHT`, 5; 0 plans the
            shortest path through passable cells).
        unknown: ``"lethal"`` (default: unknown cells are impassable), ``"free"`` or a fixed cost in [0, 1].
        inflation: an :class:`Inflation` (Nav2 inflation layer) or ``None`` for a point robot.
        backend: ``"astar"`` (default, the compiled A*) or ``"mcp"`` (skimage's MCP_Geometric); both return an
            optimal path of the same cost (see the module docstring).
    """

    def __init__(self, cost_map: CostMap, *, weight: float = PATH_COST_WEIGHT, unknown="lethal",
                 inflation: Inflation | None = None, backend: str = "astar"):
        if backend not in BACKENDS:
            raise InputError(f"backend must be one of {', '.join(map(repr, BACKENDS))}, got {backend!r}")
        self.costs = traversal_cost(cost_map, weight=weight, unknown=unknown, inflation=inflation)
        self.grid = cost_map.grid
        self._passable = cost_map.passable
        self._cost = cost_map.cost
        self.weight = float(weight)
        self.unknown = unknown
        self.inflation = inflation
        self.backend = backend
        self._clear = None  # the cells a smoothed leg may cross, made on the first smoothed plan
        if backend == "mcp":
            self._mcp = MCP_Geometric(self.costs, fully_connected=True)
        else:
            rows, cols = self.costs.shape
            if (rows + 2) * (cols + 2) > _MAX_ASTAR_CELLS:
                raise InputError(f"a {rows} × {cols} map is too large for backend='astar' (at most "
                                 f"{_MAX_ASTAR_CELLS} cells with its border); use backend='mcp'")
            self._padded = pad_costs(self.costs)
            finite = self.costs[np.isfinite(self.costs)]
            # Every passable cell costs ≥ 1 per metre, so 1 is a safe bound for a map without any.
            self._h_scale = float(finite.min()) if finite.size else 1.0

    def _cell(self, xy, name: str):
        x, y = _as_xy(xy, name)
        row, col, inside = self.grid.world_to_cell(x, y)
        return (int(row), int(col)) if bool(inside) else None

    def _blocked_reason(self, cell) -> str:
        passable = self._passable[cell]
        if passable == 0:
            return "lethal"
        unknown = not np.isfinite(passable) or not np.isfinite(self._cost[cell])
        if unknown and math.isinf(_unknown_cost(self.unknown)):
            return "unknown and unknown='lethal'"
        return ("unknown, and " if unknown else "") + "within the inscribed radius of a lethal cell (inflation)"

    def plan(self, start_xy, goal_xy, *, smooth: bool = False, goal_tolerance: float = 0.0) -> PlanResult:
        """Plan from ``start_xy`` to ``goal_xy`` (world metres). Failures come back as a :class:`PlanResult`
        with ``success`` false and a status; malformed coordinates raise :class:`InputError`.

        ``goal_tolerance`` (m, as Nav2's planners' ``tolerance``): when the goal's cell is impassable (lethal,
        or within the inflation's inscribed radius of a lethal cell: a goal beside a rock) or no path reaches
        it, the plan ends instead at the reachable cell whose centre lies nearest the goal within that distance
        (ties: the cheaper cell); the message says so. 0 (the default) plans to the goal's cell or fails.

        ``smooth=True`` shortcuts the 8-connected path (:mod:`terrain_rl.planning._shortcut`): straight
        segments wherever one crosses only passable cells at no higher cost than the path's run it replaces,
        so its ``cost`` (the exact integral along the segments) is never above the grid path's, and ``path``
        is the segments sampled at most one cell apart (``cells`` the cells of those points)."""
        began = time.perf_counter()
        start = self._cell(start_xy, "start")
        goal = self._cell(goal_xy, "goal")
        extent = self.grid.extent
        bounds = f"x {extent[0]:g} … {extent[1]:g}, y {extent[2]:g} … {extent[3]:g}"
        if start is None:
            return self._fail(PlanStatus.START_OFF_MAP, f"the start {tuple(start_xy)} is off the map ({bounds})",
                              began)
        tolerance = _check_tolerance(goal_tolerance)
        if goal is None and tolerance == 0.0:
            return self._fail(PlanStatus.GOAL_OFF_MAP, f"the goal {tuple(goal_xy)} is off the map ({bounds})", began)
        if not np.isfinite(self.costs[start]):
            return self._fail(PlanStatus.START_BLOCKED, f"the start cell is {self._blocked_reason(start)}", began)
        goal_blocked = goal is not None and not np.isfinite(self.costs[goal])
        if goal_blocked and tolerance == 0.0:
            return self._fail(PlanStatus.GOAL_BLOCKED, f"the goal cell is {self._blocked_reason(goal)}", began)
        total, cells = (math.inf, None) if goal is None or goal_blocked else self._search(start, goal)
        note = ""
        if not np.isfinite(total) and tolerance > 0.0:
            for cell, distance in self._near_goal(goal_xy, tolerance, exclude=goal):
                total, cells = self._search(start, cell)
                if np.isfinite(total):
                    note = f", ending {distance:.2f} m from the goal (within the tolerance of {tolerance:g} m)"
                    break
        if not np.isfinite(total):
            if goal is None:
                return self._fail(PlanStatus.GOAL_OFF_MAP, f"the goal {tuple(goal_xy)} is off the map ({bounds}) "
                                  f"and no cell within {tolerance:g} m of it can be reached", began)
            if goal_blocked:
                return self._fail(PlanStatus.GOAL_BLOCKED, f"the goal cell is {self._blocked_reason(goal)} and no "
                                  f"cell within {tolerance:g} m of it can be reached", began)
            return self._fail(PlanStatus.NO_PATH, "no path joins the start and the goal through passable cells"
                              + (f", nor any cell within {tolerance:g} m of the goal" if tolerance else ""), began)
        res = self.grid.resolution
        if smooth and len(cells) > 2:
            return self._shortcut(cells, began, note)
        x, y = self.grid.cell_to_world(cells[:, 0], cells[:, 1])
        path = np.column_stack([x, y])
        steps = np.diff(cells, axis=0)
        length = float(np.hypot(steps[:, 0], steps[:, 1]).sum() * res)
        return PlanResult(PlanStatus.OK, path, cells, total * res, length, time.perf_counter() - began,
                          f"path of {len(cells)} cells, {length:.3f} m{note}")

    def _near_goal(self, goal_xy, tolerance: float, exclude):
        """The passable cells whose centres lie within ``tolerance`` of the goal, nearest first: (cell, metres)."""
        gx, gy = _as_xy(goal_xy, "goal")
        g = self.grid
        reach = int(math.ceil(tolerance / g.resolution)) + 1
        col0 = int(math.floor((gx - g.origin[0]) / g.resolution))
        row0 = int(math.floor((gy - g.origin[1]) / g.resolution))
        rows = np.arange(max(row0 - reach, 0), min(row0 + reach + 1, g.rows))
        cols = np.arange(max(col0 - reach, 0), min(col0 + reach + 1, g.cols))
        if rows.size == 0 or cols.size == 0:
            return []
        rr, cc = np.meshgrid(rows, cols, indexing="ij")
        x, y = g.cell_to_world(rr, cc)
        distance = np.hypot(x - gx, y - gy)
        keep = (distance <= tolerance) & np.isfinite(self.costs[rr, cc])
        if exclude is not None:
            keep &= ~((rr == exclude[0]) & (cc == exclude[1]))
        order = np.lexsort((self.costs[rr, cc][keep], distance[keep]))
        cells = np.column_stack([rr[keep], cc[keep]])[order]
        return [((int(r), int(c)), float(d)) for (r, c), d in zip(cells, distance[keep][order], strict=True)]

    def _shortcut(self, cells: np.ndarray, began: float, note: str = "") -> PlanResult:
        if self._clear is None:
            # a cell a leg may cross: it and its 8 neighbours passable; beyond the map's edge is no obstacle (the
            # search cannot leave the map, nor so a leg between its cells). Kept: it depends on the costs only
            self._clear = ndimage.minimum_filter(np.isfinite(self.costs), size=3, mode="nearest")
        keep, total = shortcut(np.ascontiguousarray(self.costs), self._clear,
                               np.ascontiguousarray(cells, dtype=np.int64))
        kept = cells[keep]
        corners = np.column_stack(self.grid.cell_to_world(kept[:, 0], kept[:, 1]))
        spans = np.hypot(*np.diff(kept, axis=0).T)  # each leg's length in cells
        points = [corners[:1]]
        for a, b, span in zip(corners[:-1], corners[1:], spans, strict=True):
            steps = max(int(math.ceil(span)), 1)
            points.append(a + (b - a) * (np.arange(1, steps + 1)[:, None] / steps))
        path = np.concatenate(points)
        rows, cols, _ = self.grid.world_to_cell(path[:, 0], path[:, 1])
        res = self.grid.resolution
        length = float(spans.sum() * res)
        return PlanResult(PlanStatus.OK, path, np.column_stack([rows, cols]), float(total) * res, length,
                          time.perf_counter() - began,
                          f"path of {len(keep) - 1} straight legs, {length:.3f} m{note}", corners)

    def _search(self, start, goal) -> tuple[float, np.ndarray | None]:
        """The optimal cost in cell units (``inf`` if none) and the (K, 2) cells of the path."""
        if self.backend == "mcp":
            cumulative, _ = self._mcp.find_costs([start], [goal])
            total = float(cumulative[goal])
            if not np.isfinite(total):
                return math.inf, None
            return total, np.asarray(self._mcp.traceback(goal), dtype=np.intp).reshape(-1, 2)
        total, cells, _ = astar(self._padded, start[0], start[1], goal[0], goal[1], self._h_scale)
        return float(total), cells.astype(np.intp, copy=False)

    def _fail(self, status: PlanStatus, message: str, began: float) -> PlanResult:
        empty = np.zeros((0, 2))
        return PlanResult(status, empty, empty.astype(np.intp), math.inf, math.inf,
                          time.perf_counter() - began, message)


def plan_path(cost_map: CostMap, start_xy, goal_xy, *, weight: float = PATH_COST_WEIGHT, unknown="lethal",
              inflation: Inflation | None = None, backend: str = "astar", goal_tolerance: float = 0.0) -> PlanResult:
    """Minimum-cost path from ``start_xy`` to ``goal_xy`` (world metres) on ``cost_map``.

    See :class:`Planner` for the arguments (and :meth:`Planner.plan` for ``goal_tolerance``) and the module
    docstring for the cost model. For many plans on one map build a :class:`Planner` once.
    """
    return Planner(cost_map, weight=weight, unknown=unknown, inflation=inflation,
                   backend=backend).plan(start_xy, goal_xy, goal_tolerance=goal_tolerance)


def _check_tolerance(value) -> float:
    try:
        tolerance = float(value)
    except (TypeError, ValueError):
        tolerance = math.nan
    if not math.isfinite(tolerance) or tolerance < 0:
        raise InputError(f"goal_tolerance must be a distance in metres ≥ 0, got {value!r}")
    return tolerance
