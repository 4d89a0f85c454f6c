"""A safety shield for arc policies: no arc that brings the rover nearer to a lethal cell of its own map.

Why: a learned policy follows the route hint closely and cuts corners past lethal cells it has seen, which the
planner agent's plans keep a margin from (docs/results/ppo_rovergrid_v1_route.md). A field rover puts a
collision check between its controller and its wheels (Nav2's collision monitor); the shield is that check for
the envs' discrete arcs. Before an arc is driven it is swept over the step, pose by pose as the env's dynamics
move the rover (``dynamics.step_kernel``'s substeps); it is unsafe if the rover's centre comes within the
inscribed radius plus ``margin`` of the centre of a lethal cell of the sensed map **and** nearer than it is now
(a rover already inside the margin may turn on the spot or draw away). An unsafe arc is replaced by the safe arc
nearest in turn rate, arcs that move before turns on the spot; a turn on the spot never comes nearer, so one
is always safe. It reads only the map the rover has built: ground no scan has decided is not lethal to it.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..grid import GridSpec
from ..rover import RoverProfile
from .dynamics import STRAIGHT_TURN_RATE, SUBSTEPS
from .sensing import _window

#: Metres over the inscribed radius an arc keeps from a lethal cell's centre (measured on the 100 held-out v1
#: episodes with the route-guided policy: 0, 0.05, 0.1 and 0.15 m; design notes, "The arc shield").
SHIELD_MARGIN = 0.05


def check_shieldable(action_type: str, sensing: str) -> None:
    """Refuse an env the shield cannot act in: it chooses among arcs, on the rover's sensed map."""
    if action_type != "arcs":
        raise InputError(f"the shield chooses among the env's arcs; action_type is {action_type!r}: make the env "
                         "with action_type='arcs'")
    if sensing != "lidar":
        raise InputError("the shield reads the rover's sensed map; with sensing='oracle' there is none: make the env "
                         "with sensing='lidar'")


class ArcShield:
    """The shield of one rover: which arcs are safe on its map, and what to drive instead of an unsafe one.

    Args:
        profile: the rover (its inscribed radius and speed).
        arcs: the env's arc table, (n, 2) of (v, ω).
        dt: the env's step (s).
        margin: metres over the inscribed radius (≥ 0).
    """

    def __init__(self, profile: RoverProfile, arcs, dt: float, margin: float = SHIELD_MARGIN):
        margin = float(margin)
        if not math.isfinite(margin) or margin < 0:
            raise InputError(f"the shield's margin is metres ≥ 0 over the rover's inscribed radius, got {margin!r}")
        arcs = np.asarray(arcs, dtype=float)
        if arcs.ndim != 2 or arcs.shape[1] != 2 or not len(arcs):
            raise InputError(f"the shield needs the env's arc table, (n, 2) of (v, ω); got shape {arcs.shape}")
        self.profile, self.arcs, self.dt, self.margin = profile, arcs, float(dt), margin
        self.clearance = profile.inscribed_radius + margin
        self.overrides = 0

    @classmethod
    def for_env(cls, env, margin: float = SHIELD_MARGIN) -> ArcShield:
        """The shield of a grid env's rover (arcs, a sensed map)."""
        env = getattr(env, "unwrapped", env)
        if not all(hasattr(env, name) for name in ("cfg", "arcs", "sensed")):
            raise InputError(f"the shield drives a rover env's arcs on its sensed map; {type(env).__name__} has no "
                             "rover, arcs or map: use a TerrainRL grid env")
        check_shieldable(env.cfg.action_type, env.cfg.sensing)
        return cls(env.cfg.profile, env.arcs, env.cfg.dt, margin)

    def poses(self, arc: int, x: float, y: float, yaw: float) -> np.ndarray:
        """The (SUBSTEPS, 2) centres an arc passes through over one step, as the env's dynamics place them."""
        return self.all_poses(x, y, yaw)[arc]

    def all_poses(self, x: float, y: float, yaw: float) -> np.ndarray:
        """(arcs, SUBSTEPS, 2): the centres every arc passes through over one step, as the dynamics place them."""
        v, w = self.arcs[:, 0:1], self.arcs[:, 1:2]
        t = self.dt / SUBSTEPS * np.arange(1, SUBSTEPS + 1)
        turning = np.abs(w) > STRAIGHT_TURN_RATE
        w_safe = np.where(turning, w, 1.0)  # the straight arcs' v / ω is not used; this keeps it finite
        th = yaw + w_safe * t
        px = np.where(turning, x + v / w_safe * (np.sin(th) - math.sin(yaw)), x + v * t * math.cos(yaw))
        py = np.where(turning, y - v / w_safe * (np.cos(th) - math.cos(yaw)), y + v * t * math.sin(yaw))
        return np.stack([px, py], axis=-1)

    def _lethal_near(self, passable: np.ndarray, grid: GridSpec, x: float, y: float) -> np.ndarray:
        """(k, 2) centres of the lethal cells an arc of this step could come within the clearance of."""
        reach = float(np.max(np.abs(self.arcs[:, 0]))) * self.dt + self.clearance + grid.resolution
        rows, cols = _window(grid, x, y, reach)
        r, c = np.nonzero(passable[rows, cols] == 0)
        return np.column_stack(grid.cell_to_world(r + rows.start, c + cols.start))

    def safe_arcs(self, passable: np.ndarray, grid: GridSpec, x: float, y: float, yaw: float) -> np.ndarray:
        """(n,) bool: which arcs keep the clearance (or come no nearer than now) on ``passable`` (0 lethal)."""
        lethal = self._lethal_near(passable, grid, x, y)
        if not len(lethal):
            return np.ones(len(self.arcs), dtype=bool)
        now = float(np.min(np.hypot(lethal[:, 0] - x, lethal[:, 1] - y)))
        p = self.all_poses(x, y, yaw).reshape(-1, 1, 2)
        nearest = np.min(np.hypot(p[:, :, 0] - lethal[None, :, 0], p[:, :, 1] - lethal[None, :, 1]), axis=1)
        nearest = nearest.reshape(len(self.arcs), SUBSTEPS).min(axis=1)
        return (nearest >= self.clearance) | (nearest >= now)

    def filter(self, action, passable: np.ndarray, grid: GridSpec, x: float, y: float, yaw: float) -> int:
        """``action`` if it is safe, else the safe arc nearest to it in turn rate (moving arcs first)."""
        asked = int(np.asarray(action).reshape(-1)[0])
        if not 0 <= asked < len(self.arcs):
            raise InputError(f"arc index must be in 0 … {len(self.arcs) - 1}, got {asked}")
        safe = self.safe_arcs(passable, grid, x, y, yaw)
        if safe[asked]:
            return asked
        w = self.arcs[asked, 1]
        order = sorted(np.nonzero(safe)[0].tolist(),
                       key=lambda a: (self.arcs[a, 0] == 0.0, abs(self.arcs[a, 1] - w), a))
        if not order:  # nothing is safe (a map that walls the rover in): it does as asked
            return asked
        self.overrides += 1
        return int(order[0])

    def filter_env(self, env, action) -> int:
        """:meth:`filter` on a grid env's rover and its sensed map."""
        env = getattr(env, "unwrapped", env)
        if env.sensed is None:
            raise InputError("the rover has no map yet: reset the env before shielding its actions")
        asked = int(np.asarray(action).reshape(-1)[0])
        if asked == getattr(env, "scan_action", None):
            return asked  # a learned stop stands still: safe as it is
        return self.filter(asked, env.sensed.passable, env.sensed.grid, env.x, env.y, env.yaw)
