"""The rover's geometry and limits, used for hazard ground truth, class costs, planning and the envs."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from .errors import InputError


@dataclass(frozen=True)
class RoverProfile:
    """A rover's footprint and mobility limits. The defaults are a NASA K10-like rover (the paper's).

    Args:
        clearance: ground clearance under the chassis, m (belly hazards exceed it).
        max_step: tallest step or deepest drop it drives over, m (the paper's 10 cm continuity threshold).
        max_slope: steepest slope it climbs, radians.
        length, width: footprint, m.
        mass: kg.
        max_speed: m/s. max_turn_rate: rad/s.
        wheel_radius: m.
        height: top of the rover above the ground, m (an overhang lower than this entangles it).
    """

    clearance: float = 0.20
    max_step: float = 0.10
    max_slope: float = math.radians(20.0)
    length: float = 1.2
    width: float = 0.9
    mass: float = 100.0
    max_speed: float = 0.9
    max_turn_rate: float = 1.0
    wheel_radius: float = 0.2
    height: float = 1.05

    def __post_init__(self):
        for name, value in asdict(self).items():
            if not math.isfinite(value):
                raise InputError(f"RoverProfile.{name} must be a finite number, got {value}")
        if self.clearance < 0:
            raise InputError(f"RoverProfile.clearance must be ≥ 0 m, got {self.clearance}")
        for name in ("max_step", "length", "width", "mass", "max_speed", "max_turn_rate", "wheel_radius",
                     "height"):
            if getattr(self, name) <= 0:
                raise InputError(f"RoverProfile.{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.max_slope < math.pi / 2:
            raise InputError(f"RoverProfile.max_slope must be in (0, π/2) radians, got {self.max_slope}")

    @property
    def inscribed_radius(self) -> float:
        return min(self.length, self.width) / 2.0

    @property
    def circumscribed_radius(self) -> float:
        return math.hypot(self.length, self.width) / 2.0

    def to_dict(self) -> dict:
        return asdict(self)


K10 = RoverProfile()
