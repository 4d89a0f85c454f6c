"""A progress checker and a recovery for learned rover policies: when the rover stops making progress, the
planner agent drives for a while.

Why: the route-guided policy with the arc shield reaches its goal in 93 % of the held-out v1 episodes; most of
the rest time out with the rover standing in one place, turning back and forth (asking for an arc the shield
refuses, then for one that undoes the turn), sometimes 1.4 m from its goal. A field stack does not leave a
controller stuck: Nav2's controller server runs a progress checker (the robot must move ``required_movement_radius``,
0.5 m, within ``movement_time_allowance``, 10 s) and, when it fails, the behaviour tree runs recovery behaviours.
:class:`ProgressRecovery` is that pair for the envs: a rover whose centre stayed within ``radius`` of where it
was ``window`` steps ago is handed to a :class:`~terrain_rl.envs.baselines.PlannerAgent` on its own sensed map
(planned afresh from where it stands) for ``recovery_steps`` steps, and then back to the policy, with the
checker's window started again.
"""

from __future__ import annotations

import math
from collections import deque

from ..errors import InputError
from .baselines import PlannerAgent

#: Nav2's progress checker defaults: 0.5 m within 10 s (20 steps of the envs' 0.5 s).
PROGRESS_RADIUS, PROGRESS_WINDOW = 0.5, 20
#: Steps the planner agent drives once the checker has failed (5 s: up to 4.5 m at the K10's speed).
RECOVERY_STEPS = 10
#: The shield's margin (m over the inscribed radius) for a policy with the recovery: wider than the shield's own
#: default, since the timeouts a wider margin makes are what the recovery mends. On 300 validation episodes of
#: the shipped route policy: 0.05 m 94.7 % success, 8 crashes, 8 timeouts; 0.1 m 94.3 %, 5, 12; 0.15 m 93.7 %,
#: 7, 12 (design notes, "The progress check and recovery").
RECOVERY_SHIELD_MARGIN = 0.1


class ProgressRecovery:
    """The progress checker and planner recovery of one rover env's episode.

    Args:
        env: the (unwrapped) rover env, with a sensed map (``sensing="lidar"``).
        radius: metres the rover must move within ``window`` steps (> 0).
        window: steps, ≥ 1.
        recovery_steps: steps the planner agent drives when the check fails, ≥ 1.
    """

    def __init__(self, env, radius: float = PROGRESS_RADIUS, window: int = PROGRESS_WINDOW,
                 recovery_steps: int = RECOVERY_STEPS):
        env = getattr(env, "unwrapped", env)
        radius = float(radius)
        if not math.isfinite(radius) or radius <= 0:
            raise InputError(f"the progress radius is metres > 0, got {radius!r}")
        for name, value in (("window", window), ("recovery_steps", recovery_steps)):
            if int(value) != value or value < 1:
                raise InputError(f"{name} must be a whole number of steps ≥ 1, got {value!r}")
        if not all(hasattr(env, name) for name in ("cfg", "sensed", "arcs")):
            raise InputError(f"the recovery drives a rover env's planner agent; {type(env).__name__} is not one: "
                             "use a TerrainRL grid or MuJoCo env")
        if env.cfg.sensing != "lidar":
            raise InputError("the recovery plans on the rover's sensed map; with sensing='oracle' there is none: "
                             "make the env with sensing='lidar'")
        self.env, self.radius, self.window, self.recovery_steps = env, radius, int(window), int(recovery_steps)
        self.planner = PlannerAgent(env, "sensed")
        self.recoveries = 0
        self.reset()

    def reset(self) -> None:
        """A new episode: no history, the policy drives."""
        self.planner.reset()
        self._poses: deque = deque(maxlen=self.window + 1)
        self._left = 0
        self.driven = 0  # steps of this episode the planner agent drove

    @property
    def recovering(self) -> bool:
        """Whether the planner agent is driving now."""
        return self._left > 0

    def act(self, policy_action):
        """The action to drive this step: ``policy_action``, or the planner agent's while it recovers."""
        env = self.env
        if env.sensed is None:
            raise InputError("the rover has no map yet: reset the env before asking the recovery for an action")
        if not self._left:
            self._poses.append((float(env.x), float(env.y)))
            if len(self._poses) > self.window:
                x0, y0 = self._poses[0]
                if math.hypot(env.x - x0, env.y - y0) < self.radius:
                    self._left = self.recovery_steps
                    self.recoveries += 1
                    self.planner.path = None  # planned afresh from here, not from the last stop
        if not self._left:
            return policy_action
        self._left -= 1
        self.driven += 1
        if not self._left:
            self._poses.clear()  # the policy gets a whole window before the next check
        return self.planner.act()
