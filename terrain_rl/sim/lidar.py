"""A simulated tilting SICK LMS200: the same :class:`~terrain_rl.rangeimage.RangeSource` as the hardware.

``SimulatedLidar(terrain).scan(plan)`` returns a :class:`~terrain_rl.rangeimage.RangeImage` exactly like the
acquisition sequence of the drivers: one row per tilt line, beams of the LMS200 variant, per-line tilt angles
and timestamps, ``Reason`` codes, plus per-sample ground-truth class labels. ``measure_line`` is a
:class:`~terrain_rl.rangeimage.LineSource`; ``measure_rays`` answers the range along any ray of the base frame,
the scene protocol of the LMS200 device emulator (``terrain_rl.drivers.emulate.scene.Scene``), so the caller
hands the emulator this world without either package importing the other.

Frames. Rays come from :func:`terrain_rl.rangeimage.sensor_rays` in the REP-103 base frame (origin on the
ground below the front mounting face), so ``rangeimage.to_points`` inverts them exactly and the image's
points are in the **base frame**, as with hardware. The base frame's pose in the world — a
:class:`~terrain_rl.rangeimage.Pose`, the base level on the ground — travels in ``image.pose``;
:func:`terrain_rl.rangeimage.world_points` applies it.

Error model (``LidarErrorModel``), from the LMS200 technical description:

* range noise: Gaussian, σ = 5 mm (the datasheet's statistical error, 1 σ, mm mode, ≤ 8 m);
* quantisation: the range unit, 1 mm or 1 cm (``plan.units``);
* maximum range: 8.182 m in mm mode (8183 mm and up are error codes), 80 m in cm mode; echoes beyond it are
  ``OUT_OF_RANGE``;
* dropouts: a diffuse target of reflectivity ρ at incidence α returns enough light up to about
  ``R10 · sqrt((ρ / 0.1) · cos α)`` with R10 = 30 m (the datasheet's range at 10 % reflectivity); beyond
  that (with a 5 % jitter of the threshold) the sample is ``NO_ECHO``. Dark cloth, and regolith seen at grazing
  incidence far away, drop out; rays that leave the map or hit nothing are ``NO_ECHO`` too;
* timing: one mirror turn is 13.32 ms; a line takes ``plan.line_period_s`` (1, 2 or 4 turns at 1°, 0.5°,
  0.25°), lines are stamped at their start; the second interlaced pass follows the first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..rangeimage import (
    TILT_MAX_DEG,
    TILT_MIN_DEG,
    Mount,
    Pose,
    RangeImage,
    ScanPlan,
    interlace,
    sensor_rays,
    validate_tilt,
)
from ._error_kernel import error_kernel
from .terrain import Terrain

#: Datasheet figures of the LMS200.
SIGMA_MM_MODE = 0.005
MAX_RANGE = {"mm": 8.182, "cm": 80.0}
QUANTUM = {"mm": 0.001, "cm": 0.01}
RANGE_AT_10_PERCENT = 30.0


@dataclass(frozen=True)
class LidarErrorModel:
    """The simulated scanner's imperfections; ``LidarErrorModel.exact()`` turns all of them off.

    Args:
        noise_sigma: Gaussian range noise, m (≥ 0).
        quantize: round ranges to the unit of the plan (1 mm or 1 cm).
        max_range: metres, or None for the LMS200's limit in the plan's unit (8.182 m in mm, 80 m in cm).
        dropouts: drop weak echoes (low reflectivity, grazing incidence, long range) as NO_ECHO.
        range_at_10_percent: m, detection range of a 10 % diffuse target at normal incidence.
        threshold_jitter: relative spread of the detection threshold.
    """

    noise_sigma: float = SIGMA_MM_MODE
    quantize: bool = True
    max_range: float | None = None
    dropouts: bool = True
    range_at_10_percent: float = RANGE_AT_10_PERCENT
    threshold_jitter: float = 0.05

    def __post_init__(self):
        if not math.isfinite(self.noise_sigma) or self.noise_sigma < 0:
            raise InputError(f"noise_sigma must be a non-negative number of metres, got {self.noise_sigma}")
        if self.max_range is not None and (not math.isfinite(self.max_range) or self.max_range <= 0):
            raise InputError(f"max_range must be a positive number of metres, got {self.max_range}")
        if not math.isfinite(self.range_at_10_percent) or self.range_at_10_percent <= 0:
            raise InputError("range_at_10_percent must be a positive number of metres")
        if not 0 <= self.threshold_jitter < 1:
            raise InputError(f"threshold_jitter must be in [0, 1), got {self.threshold_jitter}")

    @classmethod
    def exact(cls) -> LidarErrorModel:
        return cls(noise_sigma=0.0, quantize=False, max_range=1e9, dropouts=False)

    def limit(self, units: str) -> float:
        return MAX_RANGE[units] if self.max_range is None else self.max_range

    def to_dict(self) -> dict:
        return {"noise_sigma": self.noise_sigma, "quantize": self.quantize, "max_range": self.max_range,
                "dropouts": self.dropouts, "range_at_10_percent": self.range_at_10_percent,
                "threshold_jitter": self.threshold_jitter}


def draw_errors(model: LidarErrorModel, rng: np.random.Generator, rays: int, hits: int):
    """The random numbers of one pass of ``rays`` rays of which ``hits`` hit something, in the scanner's order:
    ``(noise, jitter)``, one Gaussian range error per ray and one threshold jitter per hit (empty arrays where
    the model has none)."""
    noise = rng.normal(0.0, model.noise_sigma, size=rays) if model.noise_sigma > 0 else np.empty(0)
    draws_jitter = model.dropouts and hits > 0 and model.threshold_jitter > 0
    jitter = rng.standard_normal(hits) if draws_jitter else np.empty(0)
    return noise, jitter


def apply_errors(model: LidarErrorModel, units: str, dist: np.ndarray, strength: np.ndarray,
                 rng: np.random.Generator):
    """Exact ranges (inf for no hit) and echo strengths of one pass → ``(ranges, reasons)`` with the error model,
    its random numbers drawn from ``rng`` (:func:`draw_errors`)."""
    noise, jitter = draw_errors(model, rng, dist.shape[0], int(np.count_nonzero(np.isfinite(dist))))
    ranges = np.empty(dist.shape)
    reasons = np.empty(dist.shape, dtype=np.uint8)
    error_kernel(dist, strength, noise, jitter, QUANTUM[units] if model.quantize else 0.0, model.dropouts,
                 model.range_at_10_percent, model.threshold_jitter, model.limit(units), ranges, reasons)
    return ranges, reasons


def terrain_pose(terrain: Terrain, pose) -> Pose:
    """The base frame's :class:`~terrain_rl.rangeimage.Pose` on ``terrain``: a Pose as it is, or (x, y, yaw) on the
    ground there (level), or (x, y, z, yaw); raises :class:`InputError` off the terrain or for non-finite values."""
    if isinstance(pose, Pose):  # a full pose, roll and pitch included: a chassis tilted by the ground
        return pose
    values = tuple(float(v) for v in pose)
    if len(values) == 3:
        x, y, yaw = values
        z = terrain.echo_tables.height_at(x, y)
    elif len(values) == 4:
        x, y, z, yaw = values
    else:
        raise InputError(f"pose must be (x, y, yaw) or (x, y, z, yaw), got {pose!r}")
    if not all(math.isfinite(v) for v in (x, y, yaw)) or not math.isfinite(z):
        raise InputError(f"the pose ({x:g}, {y:g}) is outside the terrain or not finite; the terrain covers "
                         f"x {terrain.grid.extent[0]:g} … {terrain.grid.extent[1]:g}, "
                         f"y {terrain.grid.extent[2]:g} … {terrain.grid.extent[3]:g}")
    return Pose(x, y, z, yaw=yaw)


def scan_meta(terrain: Terrain, plan: ScanPlan, errors: LidarErrorModel, seed) -> dict:
    """The metadata a simulated scan carries: its source, terrain, plan, error model and seed."""
    return {
        "source": "simulator", "device": "LMS200 (simulated)", "frame": "base",
        "terrain": {"preset": terrain.preset, "seed": terrain.seed, "grid": terrain.grid.to_dict()},
        "plan": plan.to_dict(), "errors": errors.to_dict(), "seed": seed,
        "line_period_s": plan.line_period_s, "units": plan.units,
    }


class SimulatedLidar:
    """A tilting LMS200 on a rover standing on a :class:`Terrain`.

    Args:
        terrain: the world.
        mount: the scanner mount (default the paper's: 1 m top, tilt pivot 4.0 in below, 8.3 in forward).
        pose: (x, y, yaw) or (x, y, z, yaw) of the base frame in the world; z defaults to the ground height at
            (x, y) (the base frame sits on the ground, level); or a :class:`~terrain_rl.rangeimage.Pose`, roll
            and pitch included (a chassis tilted by the ground under its wheels: the MuJoCo env's).
            Default ``terrain.start``. Kept as
            :attr:`pose`, a :class:`~terrain_rl.rangeimage.Pose`, which every scan carries.
        errors: the :class:`LidarErrorModel` (default: the LMS200's).
        units: range unit for ``measure_line`` ("mm" or "cm"); ``scan`` uses the plan's.
        seed: seed or ``numpy.random.Generator`` of the noise and dropouts.
    """

    def __init__(self, terrain: Terrain, mount: Mount | None = None, pose=None,
                 errors: LidarErrorModel | None = None, units: str = "mm", seed=None):
        if not isinstance(terrain, Terrain):
            raise InputError(f"SimulatedLidar needs a Terrain, got {type(terrain).__name__}")
        if units not in QUANTUM:
            raise InputError(f"units must be 'mm' or 'cm', got {units!r}")
        self.terrain = terrain
        self.mount = Mount() if mount is None else mount
        self.errors = LidarErrorModel() if errors is None else errors
        self.units = units
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self.seed = seed if isinstance(seed, (int, np.integer)) else None
        self.pose = terrain_pose(terrain, terrain.start if pose is None else pose)
        self._rotation = self.pose.rotation

    # --- geometry
    def world_rays(self, tilt_rad, beam_angles_rad):
        """World-frame ray origins (lines, 3) and unit directions (lines, beams, 3)."""
        origins, directions = sensor_rays(self.mount, beam_angles_rad, np.atleast_1d(tilt_rad))
        origins = self.pose.to_world(origins)
        directions = directions @ self._rotation.T
        return origins, directions

    def exact_ranges(self, tilt_rad, beam_angles_rad):
        """Noise-free ranges (lines, beams) (inf where nothing is hit) and targets (see ``RayCaster.cast``)."""
        origins, directions = self.world_rays(tilt_rad, beam_angles_rad)
        lines, beams = directions.shape[:2]
        per_ray = np.repeat(origins, beams, axis=0)
        dist, target = self.terrain.cast_rays(per_ray, directions.reshape(-1, 3))
        return dist.reshape(lines, beams), target.reshape(lines, beams)

    # --- the error model
    def _measure(self, tilt_rad: np.ndarray, beam_angles_rad: np.ndarray, units: str):
        """(lines, beams) ranges, reasons and labels: each line's base-frame rays through :meth:`_measure_rays`,
        the path the emulator's rays take too, so both agree to the bit."""
        origins, directions = sensor_rays(self.mount, beam_angles_rad, np.atleast_1d(tilt_rad))
        lines, beams = directions.shape[:2]
        ranges, reasons, labels = self._measure_rays(np.repeat(origins, beams, axis=0), directions.reshape(-1, 3),
                                                     units)
        return ranges.reshape(lines, beams), reasons.reshape(lines, beams), labels.reshape(lines, beams)

    def _measure_rays(self, origins: np.ndarray, directions: np.ndarray, units: str):
        """Base-frame rays (N, 3) → (ranges, reasons, labels) of shape (N,), with the error model."""
        per_ray = self.pose.to_world(origins)
        dirs = directions @ self._rotation.T
        dist, target = self.terrain.cast_rays(per_ray, dirs)
        _, labels, strength = self.terrain.echo_tables.echoes(dist, target, per_ray, dirs)
        ranges, reasons = apply_errors(self.errors, units, dist, strength, self.rng)
        return ranges, reasons, labels

    # --- LineSource and RangeSource
    def measure_line(self, tilt_rad: float, beam_angles_rad, units: str | None = None):
        """One planar scan at tilt ``tilt_rad``: ``(ranges, reasons, labels)``, each of shape (beams,).

        The error model applies (in ``units``, default the scanner's). Raises :class:`InputError` for a tilt
        outside the mount's −75° … +15°.
        """
        units = self._units(units)
        tilt = float(tilt_rad)
        validate_tilt(math.degrees(tilt))
        beams = np.atleast_1d(np.asarray(beam_angles_rad, dtype=float))
        if beams.ndim != 1 or beams.size == 0 or not np.all(np.isfinite(beams)):
            raise InputError("beam_angles_rad must be a non-empty 1-D array of finite angles in radians")
        ranges, reasons, labels = self._measure(np.array([tilt]), beams, units)
        return ranges[0], reasons[0], labels[0]

    def measure_rays(self, origins, directions, units: str | None = None):
        """The range along each ray: ``(ranges, reasons, labels)``, each of shape (N,).

        ``origins`` (N, 3, metres) and unit ``directions`` (N, 3) are in the base frame, which :attr:`pose` puts
        in the world; :attr:`mount` plays no part (the rays say where the scanner is). The error model applies in
        ``units`` (default the scanner's): ranges in metres, NaN and ``NO_ECHO`` where the ray hits nothing,
        leaves the map or its echo is too weak, ``OUT_OF_RANGE`` beyond the unit's maximum range; labels are
        the hit's class, −1 where nothing is hit. This is the LMS200 emulator's scene protocol
        (``terrain_rl.drivers.emulate.scene.Scene``).
        """
        units = self._units(units)
        origins = np.asarray(origins, dtype=float)
        directions = np.asarray(directions, dtype=float)
        if origins.ndim != 2 or origins.shape[1:] != (3,) or directions.shape != origins.shape:
            raise InputError(f"origins and directions must both be (N, 3) arrays, got {origins.shape} and "
                             f"{directions.shape}")
        if not (np.all(np.isfinite(origins)) and np.allclose(np.linalg.norm(directions, axis=1), 1.0, atol=1e-9)):
            raise InputError("ray origins must be finite metres and directions finite unit vectors")
        return self._measure_rays(origins, directions, units)

    def _units(self, units: str | None) -> str:
        units = self.units if units is None else units
        if units not in QUANTUM:
            raise InputError(f"units must be 'mm' or 'cm', got {units!r}")
        return units

    def scan(self, plan: ScanPlan | None = None) -> RangeImage:
        """A whole tilting scan; with ``plan.interlaced`` two passes merged by ``rangeimage.interlace``."""
        plan = ScanPlan() if plan is None else plan
        if not isinstance(plan, ScanPlan):
            raise InputError(f"scan needs a ScanPlan, got {type(plan).__name__}")
        first = self._pass(plan, second=False, t0=0.0)
        if not plan.interlaced:
            return first
        second = self._pass(plan, second=True, t0=plan.lines * plan.line_period_s)
        merged = interlace(first, second)
        merged.meta.update(scan_meta(self.terrain, plan, self.errors, self.seed))
        merged.meta["passes"] = 2
        return merged

    def _pass(self, plan: ScanPlan, second: bool, t0: float) -> RangeImage:
        tilt = np.radians(plan.tilt_angles_deg(second_pass=second))
        beams = np.radians(plan.beam_angles_deg())
        ranges, reasons, labels = self._measure(tilt, beams, plan.units)
        timestamps = t0 + plan.line_period_s * np.arange(plan.lines)
        return RangeImage(ranges=ranges, reasons=reasons, beam_angles=beams, tilt_angles=tilt,
                          timestamps=timestamps, mount=self.mount, labels=labels,
                          meta=scan_meta(self.terrain, plan, self.errors, self.seed),
                          pose=self.pose)


def cast_rays(terrain: Terrain, origins, directions, cutoff: float = np.inf):
    """The exact, noise-free caster in the world frame: ``(distance, target)``; the hits' points, class labels and
    echo strengths come from ``terrain.echo_tables.echoes(distance, target, origins, directions)``."""
    return terrain.cast_rays(origins, directions, cutoff)


__all__ = ["LidarErrorModel", "SimulatedLidar", "cast_rays", "TILT_MIN_DEG", "TILT_MAX_DEG"]
