"""Survey tiles classified on Dask: one task per tile, each writing its own labels file (``terrain-rl classify
TILES... -o FOLDER --workers N``), on the same clusters as :func:`terrain_rl.scale.map_tiles`.

A task loads the model itself (a shipped name or a model ``.npz`` on a path the workers can read: models are
never pickled to them), reads its tile, labels every point (:func:`terrain_rl.classify.labelling.label_points`)
and writes ``FOLDER/<tile name>.labels.npz`` atomically; only the counts travel back. A tile that cannot be read
is named, as for maps.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError
from .tiles import MissingTilesError, _reason, check_engine, engine


@dataclass
class TileLabels:
    written: list
    points: int
    counts: dict
    failed: tuple
    engine: str
    dashboard: str | None = None
    seconds: float = 0.0


def labels_path(folder, tile) -> Path:
    return Path(folder) / f"{Path(tile).stem}.labels.npz"


@functools.lru_cache(maxsize=4)
def _cached_model(model: str, stamp):
    from ..classify.persistence import load_model

    return load_model(model)


def loaded_model(model: str):
    """The fitted model ``model`` names, loaded once per process (a worker labels many tiles with it); a model
    file that changes on disk is loaded again."""
    path = Path(model)
    return _cached_model(str(model), path.stat().st_mtime_ns if path.is_file() else None)


def classify_tile(path, model: str, folder, units: str | None = None) -> dict:
    """One tile's task: its labels file written; returns the points, the class counts and the file (or the
    failure)."""
    from ..classify.labelling import class_counts, label_points, save_labels
    from ..io import load_cloud

    name = str(path)
    try:
        cloud, _ = load_cloud(path, units=units)
    except (InputError, OSError, ValueError) as exc:
        return {"failed": (name, _reason(exc))}
    fitted = loaded_model(model)
    labels, proba = label_points(fitted, cloud.points)
    out = labels_path(folder, path)
    save_labels(out, fitted, cloud.points, labels, proba)
    return {"written": str(out), "points": len(cloud), "counts": class_counts(labels)}


def classify_tiles(paths, model: str, folder, *, client=None, workers: int | None = None,
                   scheduler: str | None = None, units: str | None = None, allow_missing: bool = False,
                   on_dashboard=None) -> TileLabels:
    """Label every tile into ``folder`` (see the module docstring); engines as :func:`map_tiles`."""
    start = time.perf_counter()
    paths = [str(p) for p in paths]
    if not paths:
        raise InputError("give at least one tile")
    stems = {}
    for p in paths:
        stems.setdefault(Path(p).stem, []).append(p)
    clash = [v for v in stems.values() if len(v) > 1]
    if clash:
        raise InputError(f"tiles {', '.join(clash[0])} would write the same labels file "
                         f"{labels_path(folder, clash[0][0]).name}; give tiles with different names")
    check_engine(workers, scheduler)
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{folder} is a file; several tiles write their labels into a folder (-o FOLDER)")
    loaded_model(model)  # a wrong model name fails here, not in every task
    folder.mkdir(parents=True, exist_ok=True)
    with engine(client, workers, scheduler, on_dashboard) as (client, what, dashboard):
        if client is not None:
            results = client.gather(client.map(classify_tile, paths, model=str(model), folder=str(folder),
                                               units=units, pure=False))
        else:
            results = [classify_tile(p, str(model), folder, units) for p in paths]
    failed = tuple(r["failed"] for r in results if "failed" in r)
    if failed and not allow_missing:
        raise MissingTilesError(failed)
    done = [r for r in results if "written" in r]
    counts: dict = {}
    for r in done:
        for name, count in r["counts"].items():
            counts[name] = counts.get(name, 0) + count
    return TileLabels([r["written"] for r in done], sum(r["points"] for r in done), counts, failed, what,
                      dashboard, time.perf_counter() - start)
