"""Scan sources by name: a callable returning points (N, 3) or a :class:`CostMap`, for the cost-map service.

The one room of the library that wires range sources together (the emulators get the simulator as their
scene here), so the service takes a source without importing drivers or sim itself.

``make_source(spec)`` understands:

* ``"synthetic"``: the built-in office scene (:func:`terrain_rl.scenes.office_points`), a fresh seed per scan
  (``seed``, ``seed + 1``, …), so every scan is reproducible and differs from the last;
* ``"emulator"``: the real drivers against the byte-exact LMS200 and tilt-unit emulators
  (:func:`terrain_rl.drivers.emulate.emulated_scan`), points through :func:`terrain_rl.rangeimage.to_points`;
* ``"simulator"``: the simulated tilting LMS200 (``terrain_rl.sim.lidar.SimulatedLidar`` on a
  ``terrain_rl.sim.presets.generate_terrain`` terrain), imported when first used;
* ``"file:PATH"``: a cost map ``.npz`` (served as it is) or a point-cloud file, re-read on every scan.
"""

from __future__ import annotations

import itertools
import threading
from collections.abc import Callable

from .errors import InputError

SOURCE_NAMES = ("synthetic", "emulator", "simulator", "file:PATH")


def synthetic_source(seed: int = 0) -> Callable:
    from .scenes import office_points

    counter = itertools.count(int(seed))
    lock = threading.Lock()

    def scan():
        with lock:
            this_seed = next(counter)
        return office_points(seed=this_seed)

    scan.description = f"synthetic office scene (seed {seed} + scan number)"
    return scan


def emulator_source(seed: int = 0, plan=None) -> Callable:
    from .drivers.emulate import emulated_scan
    from .rangeimage import to_points
    from .sim.lidar import SimulatedLidar
    from .sim.presets import generate_terrain

    def scan():
        scene = SimulatedLidar(generate_terrain(seed, preset="office"), seed=seed)
        return to_points(emulated_scan(plan, scene, seed=seed))

    scan.description = "LMS200 + tilt-unit emulators through the real drivers"
    return scan


def simulator_source(seed: int = 0, preset: str = "office", plan=None) -> Callable:
    try:
        from .sim.lidar import SimulatedLidar
        from .sim.presets import generate_terrain
    except ImportError as exc:
        raise InputError(
            "the 'simulator' source needs terrain_rl.sim.lidar.SimulatedLidar and "
            f"terrain_rl.sim.presets.generate_terrain, which this installation lacks ({exc}); "
            "use --source synthetic or --source emulator"
        ) from exc
    from .rangeimage import ScanPlan, to_points

    lidar = SimulatedLidar(generate_terrain(seed, preset=preset), seed=seed)
    if not hasattr(lidar, "scan"):
        raise InputError("terrain_rl.sim.lidar.SimulatedLidar has no scan(plan) method; the 'simulator' source "
                         "needs the RangeSource interface")
    scan_plan = plan or ScanPlan.paper_default()

    def scan():
        return to_points(lidar.scan(scan_plan))

    scan.description = f"simulated LMS200 on the {preset!r} terrain (seed {seed})"
    return scan


def file_source(path) -> Callable:
    from pathlib import Path

    from .costmap import CostMap

    path = Path(path)
    if not path.is_file():
        raise InputError(f"scan source file {path} does not exist")

    def scan():
        if path.suffix.lower() == ".npz":
            from ._npz import load_npz

            with load_npz(path) as data:
                is_costmap = "__format__" in data.files
            if is_costmap:
                return CostMap.load(path)
        from .io import load_points

        return load_points(path)[0]

    scan.description = f"file {path}"
    return scan


def make_source(spec, *, seed: int = 0, preset: str = "office") -> Callable:
    """A scan source from a name (see the module docstring) or a callable (returned as it is)."""
    if callable(spec):
        return spec
    if not isinstance(spec, str):
        raise InputError(f"a scan source is a name or a callable, got {type(spec).__name__}")
    if spec == "synthetic":
        return synthetic_source(seed)
    if spec == "emulator":
        return emulator_source(seed)
    if spec == "simulator":
        return simulator_source(seed, preset)
    if spec.startswith("file:") and len(spec) > len("file:"):
        return file_source(spec[len("file:"):])
    raise InputError(f"unknown scan source {spec!r}; use one of {', '.join(SOURCE_NAMES)}")
