"""Generated terrains kept on disk, so that every process and every run shares the terrains one of them made.

A 32 m terrain takes about 0.2 s to generate and a few milliseconds to load. A training run's rovers meet
hundreds of terrain seeds, in every worker process and again in every run of a sweep or of several seeds, so
the envs (``envs.world.build_world``) ask :func:`cached_terrain`, which loads the terrain saved by whichever
process made it first, or generates it and saves it.

Files: ``<folder>/<preset>-<size>m-<resolution>m-<seed>-<generator>.npz``, plain arrays (loaded with
``allow_pickle=False``), written atomically, so processes racing to save one terrain both leave a whole file.
``<generator>`` is a hash of the generator's source files: a change to the presets makes new files rather than
loading terrains the code would no longer make. A file that cannot be read (torn, foreign) is replaced by a
fresh generation, with a warning; the cache never fails a run.

The folder is ``$TERRAIN_RL_TERRAIN_CACHE``, else ``$XDG_CACHE_HOME/terrain_rl/terrains`` (``~/.cache/…``);
``TERRAIN_RL_TERRAIN_CACHE=off`` turns the cache off.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from functools import lru_cache
from pathlib import Path

import numpy as np

from .._atomic import save_npz_atomic
from .._npz import CORRUPT_FILE_ERRORS, load_npz
from ..grid import GridSpec
from .presets import generate_terrain
from .primitives import Primitive
from .raycast import HeightfieldGeometry
from .terrain import Terrain

FORMAT, VERSION = "terrain_rl.terrain", 1
CACHE_ENV = "TERRAIN_RL_TERRAIN_CACHE"
_SOURCES = ("presets.py", "primitives.py", "terrain.py", "raycast.py")
_PRIMITIVE_TEXT = ("shape", "name")
_PRIMITIVE_NUMBERS = ("terrain_class", "hazard", "reflectivity")


@lru_cache(maxsize=1)
def generator_version() -> str:
    """A short hash of the terrain generator's source files."""
    digest = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in _SOURCES:
        digest.update((here / name).read_bytes())
    return digest.hexdigest()[:12]


def cache_folder() -> Path | None:
    """The cache folder (see the module docstring), or None when the cache is off."""
    value = os.environ.get(CACHE_ENV)
    if value is not None:
        return None if value.strip().lower() in ("", "off", "0", "none") else Path(value).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "terrain_rl" / "terrains"


def save_terrain(terrain: Terrain, path) -> Path:
    """Write ``terrain`` as plain arrays (atomically); :func:`load_terrain` gives it back equal."""
    prims = terrain.primitives
    header = {"grid": terrain.grid.to_dict(), "start": list(terrain.start), "preset": terrain.preset,
              "seed": terrain.seed, "heightfield": {"pos": list(terrain.heightfield.pos),
                                                     "size": list(terrain.heightfield.size)},
              "layers": sorted(terrain.layers),
              "primitives": [{name: getattr(p, name) for name in _PRIMITIVE_TEXT + _PRIMITIVE_NUMBERS}
                             for p in prims]}
    arrays = {"format": np.array(FORMAT), "version": np.array(VERSION), "header": np.array(json.dumps(header)),
              "height": terrain.height, "classes": terrain.classes, "surface_classes": terrain.surface_classes,
              "reflectivity": terrain.reflectivity, "heightfield_data": terrain.heightfield.data,
              "primitive_pos": np.array([p.pos for p in prims], float).reshape(-1, 3),
              "primitive_size": np.array([p.size for p in prims], float).reshape(-1, 3),
              "primitive_mat": np.array([p.mat for p in prims], float).reshape(-1, 9)}
    arrays.update({f"layer_{name}": value for name, value in terrain.layers.items()})
    return save_npz_atomic(path, arrays, compressed=False)


def load_terrain(path) -> Terrain:
    """A terrain saved by :func:`save_terrain`; raises one of ``CORRUPT_FILE_ERRORS`` (or ValueError for a
    foreign file) when the file cannot be read."""
    with load_npz(path) as data:
        if str(data["format"]) != FORMAT or int(data["version"]) > VERSION:
            raise ValueError(f"{path}: not a terrain_rl terrain of version ≤ {VERSION}")
        header = json.loads(str(data["header"]))
        grid = header["grid"]
        prims = [Primitive(shape=p["shape"], pos=tuple(pos.tolist()), size=tuple(size.tolist()),
                           mat=tuple(mat.tolist()), terrain_class=int(p["terrain_class"]), hazard=int(p["hazard"]),
                           reflectivity=float(p["reflectivity"]), name=p["name"])
                 for p, pos, size, mat in zip(header["primitives"], data["primitive_pos"], data["primitive_size"],
                                              data["primitive_mat"], strict=True)]
        return Terrain(grid=GridSpec(origin=tuple(grid["origin"]), resolution=float(grid["resolution"]),
                                     shape=tuple(grid["shape"])),
                       height=data["height"], classes=data["classes"], surface_classes=data["surface_classes"],
                       primitives=prims, reflectivity=data["reflectivity"],
                       heightfield=HeightfieldGeometry(pos=tuple(header["heightfield"]["pos"]),
                                                       size=tuple(header["heightfield"]["size"]),
                                                       data=data["heightfield_data"]),
                       start=tuple(header["start"]), preset=header["preset"], seed=header["seed"],
                       layers={name: data[f"layer_{name}"] for name in header["layers"]})


def cached_terrain(seed: int, size_m: float, resolution: float, preset: str, folder: Path | None = None) -> Terrain:
    """``generate_terrain(seed, size_m, resolution, preset)``, loaded from the cache folder when a process saved
    it there before (see the module docstring)."""
    folder = cache_folder() if folder is None else folder
    if folder is None:
        return generate_terrain(seed, size_m=size_m, resolution=resolution, preset=preset)
    path = Path(folder) / f"{preset}-{size_m:g}m-{resolution:g}m-{int(seed)}-{generator_version()}.npz"
    if path.is_file():
        try:
            return load_terrain(path)
        except CORRUPT_FILE_ERRORS as exc:
            warnings.warn(f"{path} could not be read ({type(exc).__name__}: {exc}); generating the terrain again",
                          stacklevel=2)
    terrain = generate_terrain(seed, size_m=size_m, resolution=resolution, preset=preset)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        save_terrain(terrain, path)
    except OSError as exc:  # a read-only or full disk: the run goes on without the cache
        warnings.warn(f"could not save the terrain to {path} ({exc}); set {CACHE_ENV}=off or to a writable "
                      "folder", stacklevel=2)
    return terrain
