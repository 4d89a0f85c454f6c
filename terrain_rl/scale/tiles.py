"""Survey tile sets mapped on Dask: one task per tile, a tree of merges, the same map as one process.

A mapping team's survey comes as tiles (LAS/LAZ, or any cloud format :func:`terrain_rl.io.read_points` reads), in
one projected world frame. :func:`map_tiles` turns them into one :class:`~terrain_rl.mapping.TerrainMap`:

1. the shared grid, from the tiles' bounds (a LAS header's, without reading the points) or given;
2. one task per tile (:func:`map_tile`): read, keep the wanted classes, fuse the points with
   :meth:`TerrainMap.integrate_survey` into a map on the tile's own window of the shared grid's cells, so a
   worker holds one tile and its window, never the whole survey's grid;
3. a tree reduction of those maps by :func:`~terrain_rl.mapping.merge_windows` (Chan's parallel update: exact
   in any order), then the result laid on the shared grid.

The engine is ``dask.distributed`` (the ``scale`` extra): a ``LocalCluster`` of ``workers`` processes by default,
or an existing cluster by its scheduler's address. Without Dask installed and with neither asked for, the same
tasks run one after another in this process. A worker that dies mid-run costs no result: the scheduler runs its
tasks again elsewhere (its tile maps are recomputed from the files). A tile that cannot be read is not a worker
fault: it comes back as a failure naming the file and the reason, and :func:`map_tiles` raises unless
``allow_missing``.
"""

from __future__ import annotations

import math
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import FileFormatError, InputError
from ..grid import MAX_CELLS, GridSpec, cell_box_kernel, check_grid_size
from ..mapping import TerrainMap, merge_windows

#: How many times the scheduler may lose a tile's task with its worker before it gives up on the run.
WORKER_DEATHS_ALLOWED = 3
#: glibc's mmap threshold in the workers of :func:`local_cluster` (bytes).
MMAP_THRESHOLD = 64 * 1024 * 1024


def describe_failure(path: str, reason: str) -> str:
    """``path: reason``, without naming the file twice when the reason already starts with it."""
    return reason if reason.startswith(path) else f"{path}: {reason}"


def check_engine(workers, scheduler) -> None:
    """Refuse a bad ``workers`` and ``workers`` with ``scheduler``, before any tile is touched."""
    if workers is not None and (int(workers) != workers or workers < 1):
        raise InputError(f"--workers must be a whole number ≥ 1, got {workers!r}")
    if workers is not None and scheduler is not None:
        raise InputError("give --workers (a local cluster) or --scheduler (an existing one), not both")


class MissingTilesError(InputError):
    """Tiles that could not be read, with ``failed`` the (path, reason) of each."""

    def __init__(self, failed):
        self.failed = tuple(failed)
        names = "; ".join(describe_failure(path, reason) for path, reason in self.failed[:5])
        more = f" (and {len(self.failed) - 5} more)" if len(self.failed) > 5 else ""
        super().__init__(f"{len(self.failed)} tile(s) could not be read: {names}{more}; fix or remove them, or "
                         "pass --allow-missing (allow_missing=True) to map the rest and list them")


@dataclass(frozen=True)
class TileBounds:
    """A tile's x-y extent in metres (NaN where it could not be read: ``error`` says why)."""

    path: str
    x_min: float
    x_max: float
    y_min: float
    y_max: float
    error: str = ""


@dataclass
class TileResult:
    """What one tile, or a merge of several, gave: the map on its window (None if no tile could be read), the
    counts, and the tiles that failed."""

    map: TerrainMap | None
    tiles: int = 0
    points: int = 0
    fused: int = 0
    outside: int = 0
    dropped_nonfinite: int = 0
    filtered: int = 0
    failed: tuple = ()
    crs: frozenset = frozenset()  #: the tiles' CRSs (as JSON), to check that they are one


@dataclass
class TileMapping:
    """The result of :func:`map_tiles`."""

    map: TerrainMap
    tiles: int
    points: int
    fused: int
    outside: int
    dropped_nonfinite: int
    filtered: int
    failed: tuple
    engine: str
    crs: dict | None = None  #: the tiles' CRS (cost-map metadata, :meth:`terrain_rl.crs.Units.crs_metadata`)
    dashboard: str | None = None
    seconds: float = 0.0


def _read(path, units, classes):
    """(points, filtered, crs) of a tile, with only the wanted LAS classes."""
    import json

    from ..io import read_points

    cloud = read_points(path, units=units)
    points = cloud.points
    crs = cloud.units.crs_metadata()
    crs = frozenset() if crs is None else frozenset([json.dumps(crs, sort_keys=True)])
    if classes is None:
        return points, 0, crs
    if "classification" not in cloud.fields:
        raise InputError(f"{path}: has no classification field, so classes {list(classes)} cannot be selected; "
                         "map it without a class filter")
    keep = np.isin(cloud.fields["classification"], np.asarray(list(classes)))
    return points[keep], int((~keep).sum()), crs


def tile_bounds(path, units: str | None = None) -> TileBounds:
    """A tile's extent: a LAS/LAZ header's (no points read; converted to metres by its CRS's units), or the
    finite points' for other formats. An unreadable tile gives NaN bounds and the reason."""
    name = str(path)
    try:
        if Path(path).suffix.lower() in (".las", ".laz") and Path(path).is_file():
            import laspy

            from ..crs import las_units, units_option

            with laspy.open(name) as reader:
                header = reader.header
                stated = units_option(units) or las_units(header, name)
                (x0, y0, _), (x1, y1, _) = header.mins, header.maxs
            if reader.header.point_count == 0:
                raise FileFormatError(f"{name}: the LAS header counts no points")
            h = stated.horizontal_m
            return TileBounds(name, x0 * h, x1 * h, y0 * h, y1 * h)
        points, _, _ = _read(path, units, None)
        finite = points[np.isfinite(points).all(axis=1)]
        if not len(finite):
            raise InputError(f"{name}: no finite points")
        (x0, y0), (x1, y1) = finite[:, :2].min(axis=0), finite[:, :2].max(axis=0)
        return TileBounds(name, float(x0), float(x1), float(y0), float(y1))
    except (InputError, OSError, ValueError) as exc:
        return TileBounds(name, math.nan, math.nan, math.nan, math.nan, _reason(exc))


def _reason(exc: Exception) -> str:
    text = str(exc)
    return text if text else type(exc).__name__


def survey_grid(bounds, resolution: float, max_cells: int | None = MAX_CELLS) -> GridSpec:
    """The grid of ``resolution`` m cells over the union of the tiles' bounds (the readable ones)."""
    good = [b for b in bounds if not b.error]
    if not good:
        bad = [b for b in bounds if b.error]
        listed = "; ".join(b.error if b.error.startswith(b.path) else f"{b.path}: {b.error}" for b in bad[:3])
        more = f" (and {len(bad) - 3} more)" if len(bad) > 3 else ""
        raise InputError(f"none of the tiles could be read, so there is no extent to map: {listed}{more}")
    corners = [(b.x_min, b.y_min, 0.0) for b in good] + [(b.x_max, b.y_max, 0.0) for b in good]
    return GridSpec.covering(np.array(corners), cells=None, resolution=resolution, max_cells=max_cells,
                             what="survey map")


def tile_window(grid: GridSpec, points: np.ndarray) -> GridSpec | None:
    """The smallest window of ``grid``'s cells holding the points that fall in ``grid`` (None if none do)."""
    return _finite_and_window(grid, points)[1]


def _finite_and_window(grid: GridSpec, points: np.ndarray) -> tuple[int, GridSpec | None]:
    """(finite points, :func:`tile_window`) in one pass over the points."""
    res = grid.resolution
    finite, r0, r1, c0, c1 = cell_box_kernel(np.ascontiguousarray(points, dtype=np.float64), grid.origin[0],
                                             grid.origin[1], res, grid.rows, grid.cols)
    if r1 < r0:
        return int(finite), None
    return int(finite), GridSpec(origin=(grid.origin[0] + c0 * res, grid.origin[1] + r0 * res), resolution=res,
                                 shape=(r1 - r0 + 1, c1 - c0 + 1))


def map_tile(path, grid: GridSpec, units: str | None = None, classes=None) -> TileResult:
    """One tile's task: read it, keep ``classes``, fuse its points into a map on its window of ``grid``.
    A tile that cannot be read (missing, corrupt, wrong format) comes back in ``failed`` with the reason."""
    name = str(path)
    try:
        points, filtered, crs = _read(path, units, classes)
    except (InputError, OSError, ValueError) as exc:
        return TileResult(None, tiles=0, failed=((name, _reason(exc)),))
    finite, window = _finite_and_window(grid, points) if len(points) else (0, None)
    if window is None:
        return TileResult(None, tiles=1, points=len(points), outside=finite,
                          dropped_nonfinite=len(points) - finite, filtered=filtered, crs=crs)
    tile_map = TerrainMap(window, max_cells=None)
    done = tile_map.integrate_survey(points)
    return TileResult(tile_map, tiles=1, points=len(points), fused=done.fused, outside=done.outside,
                      dropped_nonfinite=done.dropped_nonfinite, filtered=filtered, crs=crs)


def combine(a: TileResult, b: TileResult) -> TileResult:
    """Two tile results as one: their maps merged on the union of their windows, their counts added."""
    if a.map is None or b.map is None:
        merged = a.map if b.map is None else b.map
    else:
        merged = merge_windows(a.map, b.map)
    return TileResult(merged, a.tiles + b.tiles, a.points + b.points, a.fused + b.fused, a.outside + b.outside,
                      a.dropped_nonfinite + b.dropped_nonfinite, a.filtered + b.filtered, a.failed + b.failed,
                      a.crs | b.crs)


def _tree(items, join):
    """Reduce pairwise, level by level: log2(n) levels, every join of a level independent of the others."""
    items = list(items)
    while len(items) > 1:
        items = [join(items[k], items[k + 1]) if k + 1 < len(items) else items[k] for k in range(0, len(items), 2)]
    return items[0]


def local_cluster(workers: int):
    """A ``dask.distributed.LocalCluster`` of ``workers`` single-threaded worker processes, set up for tiles.

    Dask's nanny sets ``MALLOC_TRIM_THRESHOLD_`` in its workers, which also freezes glibc's mmap threshold at
    128 KiB: every tile's arrays are then mapped fresh and page-faulted in, and a tile takes 1.5× as long as in
    this process. A 64 MiB mmap threshold keeps them on the heap (the trim still returns freed memory)."""
    import dask
    from dask.distributed import LocalCluster

    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}) or {})
    environ.setdefault("MALLOC_MMAP_THRESHOLD_", MMAP_THRESHOLD)
    with dask.config.set({"distributed.nanny.pre-spawn-environ": environ,
                          # a tile's worker dies with the tile's memory: its tasks may be rescheduled this often
                          "distributed.scheduler.allowed-failures": WORKER_DEATHS_ALLOWED}):
        return LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True, dashboard_address=":0",
                            silence_logs=40)


def _client(client, workers, scheduler):
    """(client, cluster we made or None, engine description)."""
    if client is not None:
        return client, None, "dask (given client)"
    try:
        from dask.distributed import Client
    except ImportError as exc:
        raise InputError("mapping tiles on workers needs Dask: pip install 'terrain-rl[scale]' (or map them in one "
                         "process: no --workers and no --scheduler)") from exc
    if scheduler is not None:
        if not isinstance(scheduler, str) or "://" not in scheduler:
            raise InputError(f"--scheduler must be a Dask scheduler address such as tcp://HOST:8786, got "
                             f"{scheduler!r}")
        try:
            return Client(scheduler, timeout="10s"), None, f"dask scheduler {scheduler}"
        except OSError as exc:
            raise InputError(f"cannot reach the Dask scheduler at {scheduler} ({exc}); start one with "
                             "`dask scheduler` and workers with `dask worker ADDRESS`, or use --workers N") from exc
    cluster = local_cluster(int(workers))
    return Client(cluster), cluster, f"dask LocalCluster, {int(workers)} worker process(es)"


@contextmanager
def engine(client=None, workers: int | None = None, scheduler: str | None = None, on_dashboard=None):
    """``(client or None, what runs the tasks, the dashboard's address)`` for the tile tasks: a given client,
    an existing cluster by address, a LocalCluster of ``workers`` made (and closed) here, or None (this
    process) when none is asked for."""
    if client is None and workers is None and scheduler is None:
        yield None, "one process", None
        return
    client, cluster, what = _client(client, workers, scheduler)
    from ._dask_wire import TileFramesPlugin

    client.register_plugin(TileFramesPlugin())  # idempotent: every worker, and any that joins or restarts
    dashboard = getattr(client, "dashboard_link", None)
    if on_dashboard is not None and dashboard:
        on_dashboard(dashboard)
    try:
        yield client, what, dashboard
    finally:
        if cluster is not None:
            client.close()
            cluster.close()


def map_tiles(paths, grid: GridSpec | None = None, *, resolution: float | None = None, client=None,
              workers: int | None = None, scheduler: str | None = None, units: str | None = None, classes=None,
              allow_missing: bool = False, progress: bool = False, max_cells: int | None = MAX_CELLS,
              on_dashboard=None) -> TileMapping:
    """Map a set of survey tiles into one TerrainMap on ``grid`` (default: ``resolution`` m cells over the
    tiles' bounds).

    Args:
        paths: tile files (any format :func:`terrain_rl.io.read_points` reads).
        grid: the shared grid; or ``resolution`` to size it from the tiles' bounds.
        client: a ``dask.distributed.Client`` to run on; else ``scheduler`` (an address such as
            ``tcp://HOST:8786``); else ``workers`` processes of a LocalCluster made for this call; with none of
            the three, the tasks run in this process.
        units: ``--units`` for every tile (default: each file's CRS).
        classes: LAS classification codes to keep (default all).
        allow_missing: map the readable tiles and list the others in ``failed``, instead of raising
            :class:`MissingTilesError`.
        progress: show Dask's progress bar of the tile tasks.
        on_dashboard: called with the dashboard's address once the cluster is up.
    """
    start = time.perf_counter()
    paths = [str(p) for p in paths]
    if not paths:
        raise InputError("give at least one tile")
    check_engine(workers, scheduler)
    if grid is None and resolution is None:
        raise InputError("give the grid, or the resolution to size one from the tiles' bounds")
    classes = None if classes is None else tuple(int(c) for c in classes)
    with engine(client, workers, scheduler, on_dashboard) as (client, what, dashboard):
        distributed = client is not None
        early_failures = ()
        if grid is None:
            # LAS headers are read here when the files are (microseconds each, and no round trip to the
            # workers before the tiles can start); a remote cluster's workers read what this machine cannot
            local = all(Path(p).suffix.lower() in (".las", ".laz") and Path(p).is_file() for p in paths)
            if distributed and not local:
                bounds = client.gather(client.map(tile_bounds, paths, units=units, pure=False))
            else:
                bounds = [tile_bounds(p, units) for p in paths]
            early_failures = tuple((b.path, b.error) for b in bounds if b.error)
            grid = survey_grid(bounds, resolution, max_cells)
            readable = [b.path for b in bounds if not b.error]
        else:
            check_grid_size(grid.shape, max_cells=max_cells, what="survey map")
            readable = paths
        if distributed:
            futures = client.map(map_tile, readable, grid=grid, units=units, classes=classes, pure=False)
            final = _tree(futures, lambda a, b: client.submit(combine, a, b, pure=False))
            if progress:
                from dask.distributed import progress as dask_progress

                dask_progress(futures)
            result = final.result()
        else:
            result = _tree((map_tile(p, grid, units, classes) for p in readable), combine)
        failed = early_failures + result.failed
        if failed and not allow_missing:
            raise MissingTilesError(failed)
        if result.map is None:
            raise InputError(f"none of the {len(paths)} tiles put a point on the map's grid {grid.extent}; check "
                             "the tiles' coordinates and the --bounds")
        if len(result.crs) > 1:
            raise InputError(f"the tiles state {len(result.crs)} different CRSs; a survey map needs one frame: "
                             "reproject the tiles to one CRS first")
        import json

        crs = json.loads(next(iter(result.crs))) if result.crs else None
        survey_map = result.map.window(grid) if result.map.grid != grid else result.map
        return TileMapping(survey_map, result.tiles, result.points, result.fused, result.outside,
                           result.dropped_nonfinite, result.filtered, failed, what, crs, dashboard,
                           time.perf_counter() - start)
