"""How well the sensed map sees what the rover meets: hazard recall at decision time and the false-lethal rate.

* **Hazard recall at decision time**: of the ground-truth lethal map cells that come within ``near`` (1.5 m) of
  the rover's footprint during an episode, the fraction the sensed map marked lethal while the rover was still
  at least ``decide`` (1.0 m) away from them; a hazard first marked when the rover is already upon it came too
  late to plan around. A hazard the episode *starts* within ``near`` of (the rover is placed beside it, often
  with it behind, where the forward-looking scanner has never looked) did not come within reach: no map could
  have marked one that starts within ``decide`` in time. Those are counted apart (``hazards_at_start``) and left
  out of the rate, which is about the ground the rover drives up to.
* **False-lethal rate**: of the seen cells (points landed in them, passability decided) that are free in the
  ground truth, the share the map marked lethal, at the episode's end.

Cells are the map grid's; a map cell is lethal in the ground truth when any terrain cell under it is (the
truth pooled as the envs pool it), and the footprint is the disc of the inscribed radius, whose entering a
lethal cell is a crash. Counts add up over episodes, so rates over many episodes weigh every cell alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Metres from the footprint within which a lethal cell counts as met, and beyond which its marking was in time.
NEAR_M, DECIDE_M = 1.5, 1.0


@dataclass
class PerceptionCounts:
    """Cell counts behind the two rates; ``add`` sums episodes."""

    hazards_met: int = 0
    hazards_marked_in_time: int = 0
    seen_free: int = 0
    seen_free_marked_lethal: int = 0
    hazards_at_start: int = 0  #: lethal cells within ``near`` of the footprint at the episode's start (not in the rate)

    def add(self, other: PerceptionCounts) -> PerceptionCounts:
        return PerceptionCounts(*(a + b for a, b in zip(self.as_tuple(), other.as_tuple(), strict=True)))

    def as_tuple(self) -> tuple[int, int, int, int, int]:
        return (self.hazards_met, self.hazards_marked_in_time, self.seen_free, self.seen_free_marked_lethal,
                self.hazards_at_start)

    @property
    def hazard_recall(self) -> float:
        return self.hazards_marked_in_time / self.hazards_met if self.hazards_met else float("nan")

    @property
    def false_lethal_rate(self) -> float:
        return self.seen_free_marked_lethal / self.seen_free if self.seen_free else float("nan")


def truth_lethal_on_map_grid(world) -> np.ndarray:
    """The ground-truth lethal cells pooled onto the map grid (any lethal terrain cell under a map cell)."""
    _, lethal = world.terrain.hazards(world.profile)
    k = int(round(world.map_grid.resolution / world.fine.resolution))
    rows, cols = world.map_grid.shape
    return lethal[:rows * k, :cols * k].reshape(rows, k, cols, k).any(axis=(1, 3))


class PerceptionTracker:
    """Follows one episode: call :meth:`update` after every observation with the rover's position."""

    def __init__(self, world, sensed, near: float = NEAR_M, decide: float = DECIDE_M):
        self.sensed = sensed
        self.truth = truth_lethal_on_map_grid(world)
        self.near, self.decide = float(near), float(decide)
        self.radius = world.profile.inscribed_radius
        x, y = world.map_grid.cell_centers()
        rows, cols = np.nonzero(self.truth)
        self.cells = (rows, cols)
        self.cx, self.cy = x[cols], y[rows]
        self.met = np.zeros(rows.size, bool)
        self.marked = np.zeros(rows.size, bool)
        self.closed = np.zeros(rows.size, bool)  # the rover has been within ``decide``: too late from then on
        self.at_start: np.ndarray | None = None  # within ``near`` at the first update: not met, counted apart

    def update(self, x: float, y: float) -> None:
        distance = np.hypot(self.cx - x, self.cy - y) - self.radius
        if self.at_start is None:
            self.at_start = distance <= self.near
        lethal_now = self.sensed.passable[self.cells] == 0
        self.marked |= lethal_now & ~self.closed & (distance >= self.decide)
        self.closed |= distance < self.decide
        self.met |= (distance <= self.near) & ~self.at_start

    def counts(self) -> PerceptionCounts:
        passable = self.sensed.passable
        # seen: points landed in the cell (an unseen cell the map calls lethal, a shadow or an obstacle's hidden
        # side, is a guess about ground it has not seen, not a misreading of ground it has)
        seen_free = (self.sensed.visibility == 2) & np.isfinite(passable) & ~self.truth
        return PerceptionCounts(hazards_met=int(self.met.sum()),
                                hazards_marked_in_time=int((self.met & self.marked).sum()),
                                seen_free=int(seen_free.sum()),
                                seen_free_marked_lethal=int(np.count_nonzero(seen_free & (passable == 0))),
                                hazards_at_start=0 if self.at_start is None else int(self.at_start.sum()))
