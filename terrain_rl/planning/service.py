"""A cost-map service for a planner in another process: it scans, stores every map, and plans on them.

In the paper the robot requests a cost map and waits for it; :meth:`CostMapService.request_scan` is that
request. :mod:`terrain_rl.planning.http` serves it over HTTP/JSON (``terrain-rl serve``); this module knows
nothing of HTTP.

**Concurrency.** One scan at a time: a scan requested while a scan runs waits for that scan and gets its
result; one requested after it finished starts the next. No request is dropped: each gets the map, or the
scan's error (:class:`ScanFailed`), or a timeout while the scan goes on. A failed scan leaves the latest map as
it was.

**Persistence.** Every map is written to ``maps_dir`` as ``costmap-<UTC timestamp>-<id>.npz`` (atomically:
a temporary file, then a rename) before any client sees it, so a crash loses no served map. Earlier maps are
re-read from there by their id. A service started on a folder that already holds maps serves them again (the
newest is the latest map) and numbers its own maps on from the highest id there, so an id names one map across
restarts. With ``keep``, only the newest ``keep`` maps stay on disk. Their Nav2 YAML and images come from
:mod:`terrain_rl.planning.export`'s writers, the same as ``terrain-rl export`` writes.
"""

from __future__ import annotations

import io
import math
import re
import tempfile
import threading
import time
import warnings
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from ..costmap import CostMap
from ..decision import build_costmap
from ..errors import FileFormatError, InputError
from ..sources import make_source
from .export import nav2_map_yaml, write_nav2_image
from .inflation import Inflation
from .planner import PATH_COST_WEIGHT, Planner, _check_weight, _unknown_cost

DEFAULT_SCAN_TIMEOUT = 300.0
#: A served map's file name: ``costmap-<UTC timestamp>-<six-digit id>.npz``.
MAP_FILE = re.compile(r"costmap-(\d{8}T\d{6}\.\d{6}Z)-(\d{6,})\.npz")


class ScanFailed(Exception):
    """The scan source or the cost-map build raised; carries the original error's text."""


@dataclass
class MapRecord:
    """One served map."""

    map_id: int
    timestamp: str
    path: Path
    cost_map: CostMap = field(repr=False)
    scan_seconds: float
    source: str

    def describe(self) -> dict:
        grid = self.cost_map.grid
        return {
            "map_id": self.map_id,
            "timestamp": self.timestamp,
            "file": self.path.name,  # the name only: a client has no business with the server's folders
            "source": self.source,
            "scan_seconds": self.scan_seconds,
            "grid": grid.to_dict(),
            "extent": list(grid.extent),
            "summary": self.cost_map.summary(),
            "layers": sorted(self.cost_map.layers),
        }


class CostMapService:
    """Scans, stores and plans; the HTTP layer (:class:`~terrain_rl.planning.http.CostMapServer`) only
    translates requests.

    Args:
        source: a scan source name or callable (see :mod:`terrain_rl.sources`); it returns points
            (N, 3) or a :class:`CostMap`.
        maps_dir: where every map is written; a fresh temporary folder if ``None``.
        costmap_kwargs: passed to :func:`~terrain_rl.decision.build_costmap` when the source returns points.
        inflation: the default inflation for ``/plan`` (Nav2 inflation layer; ``None`` for a point robot).
        seed: for named sources.
        keep: keep only the newest ``keep`` maps on disk (``None``: all).
    """

    def __init__(self, source="synthetic", *, maps_dir=None, costmap_kwargs: dict | None = None,
                 inflation: Inflation | None = None, seed: int = 0, keep: int | None = None):
        if keep is not None and (isinstance(keep, bool) or not isinstance(keep, int) or keep < 1):
            raise InputError(f"keep must be a whole number of maps ≥ 1 (or None for all), got {keep!r}")
        self.source = make_source(source, seed=seed)
        self.source_name = getattr(self.source, "description", source if isinstance(source, str) else
                                   getattr(self.source, "__name__", type(self.source).__name__))
        self.maps_dir = Path(maps_dir) if maps_dir is not None else Path(tempfile.mkdtemp(prefix="terrain_rl_maps_"))
        self.maps_dir.mkdir(parents=True, exist_ok=True)
        self.costmap_kwargs = dict(costmap_kwargs or {})
        self.inflation = inflation
        self._lock = threading.Lock()
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="terrain_rl_scan")
        self._inflight: Future | None = None
        self._records: dict[int, Path] = {}
        self._latest: MapRecord | None = None
        self._next_id = 1
        self.keep = keep
        self._restore()
        self._planner_key = None
        self._planner: Planner | None = None
        self.scans_started = 0
        self.waiting = 0

    # -- scanning ---------------------------------------------------------------------------------------------

    @property
    def scanning(self) -> bool:
        with self._lock:
            return self._inflight is not None and not self._inflight.done()

    def request_scan(self, timeout: float = DEFAULT_SCAN_TIMEOUT) -> MapRecord:
        """Join the scan in progress, or start one; wait up to ``timeout`` s for its map.

        Raises :class:`ScanFailed` if the scan failed and ``TimeoutError`` if it is still running.
        """
        with self._lock:
            if self._inflight is None or self._inflight.done():
                self._inflight = self._executor.submit(self._scan)
                self.scans_started += 1
            future = self._inflight
            self.waiting += 1
        try:
            return future.result(timeout=timeout)
        except FutureTimeout:
            raise TimeoutError(f"the scan is still running after {timeout:g} s; request again to wait for it")\
                from None
        finally:
            with self._lock:
                self.waiting -= 1

    def _scan(self) -> MapRecord:
        began = time.perf_counter()
        try:
            result = self.source()
            cost_map = result if isinstance(result, CostMap) else build_costmap(
                result, source=str(self.source_name), **self.costmap_kwargs)
        except Exception as exc:  # noqa: BLE001 - any source failure is reported to every waiting client
            raise ScanFailed(f"{type(exc).__name__}: {exc}") from exc
        seconds = time.perf_counter() - began
        with self._lock:
            map_id = self._next_id
            self._next_id += 1
        now = datetime.now(timezone.utc)
        stamp = now.strftime("%Y%m%dT%H%M%S.%fZ")
        cost_map.metadata.update({"map_id": map_id, "served_at": now.isoformat(), "scan_seconds": seconds})
        path = self.maps_dir / f"costmap-{stamp}-{map_id:06d}.npz"
        cost_map.save(path)  # atomic: a temporary file in maps_dir, fsync'd, renamed
        record = MapRecord(map_id, now.isoformat(), path, cost_map, seconds, str(self.source_name))
        with self._lock:
            self._records[map_id] = path
            self._latest = record
            expired = sorted(self._records)[:-self.keep] if self.keep is not None else []
            paths = [self._records.pop(old) for old in expired]
        for old in paths:
            old.unlink(missing_ok=True)
        return record

    def _restore(self) -> None:
        """Register the maps a previous run left in ``maps_dir``; the newest becomes the latest map."""
        found = {}
        for path in self.maps_dir.iterdir():
            match = MAP_FILE.fullmatch(path.name)
            if match:
                found[int(match.group(2))] = path
        if not found:
            return
        self._records = dict(sorted(found.items()))
        self._next_id = max(found) + 1
        for map_id in sorted(found, reverse=True):
            try:
                self._latest = self._load_record(map_id, found[map_id])
                break
            except FileFormatError as exc:
                warnings.warn(f"skipping an unreadable served map: {exc}", stacklevel=3)
                del self._records[map_id]

    # -- maps ---------------------------------------------------------------------------------------------------

    @property
    def map_count(self) -> int:
        with self._lock:
            return len(self._records)

    def get_map(self, map_id: int | None = None) -> MapRecord | None:
        """The latest map, or map ``map_id`` (re-read from disk); ``None`` when there is none."""
        with self._lock:
            latest = self._latest
            path = self._records.get(map_id) if map_id is not None else None
        if map_id is None or (latest is not None and latest.map_id == map_id):
            return latest
        if path is None:
            return None
        try:
            return self._load_record(map_id, path)
        except FileFormatError:
            return None  # deleted or damaged since it was served (e.g. by --keep): as if it never was

    @staticmethod
    def _load_record(map_id: int, path: Path) -> MapRecord:
        cost_map = CostMap.load(path)
        meta = cost_map.metadata
        return MapRecord(map_id, meta.get("served_at", ""), path, cost_map, meta.get("scan_seconds", math.nan),
                         str(meta.get("source", "")))

    def plan(self, record: MapRecord, start, goal, *, weight: float = PATH_COST_WEIGHT, unknown="lethal",
             inflation: Inflation | None | str = "default", smooth: bool = False, goal_tolerance: float = 0.0):
        inflation = self.inflation if isinstance(inflation, str) and inflation == "default" else inflation
        weight = _check_weight(weight)
        _unknown_cost(unknown)  # an InputError naming the value, before it goes into the cache key
        key = (record.map_id, weight, unknown if isinstance(unknown, str) else float(unknown),
               None if inflation is None else tuple(sorted(inflation.to_dict().items())))
        with self._lock:
            planner = self._planner if self._planner_key == key else None
        if planner is None:
            planner = Planner(record.cost_map, weight=weight, unknown=unknown, inflation=inflation)
            with self._lock:
                self._planner_key, self._planner = key, planner
        return planner.plan(start, goal, smooth=smooth, goal_tolerance=goal_tolerance)

    def map_yaml(self, record: MapRecord, mode: str = "trinary") -> bytes:
        """Nav2 map_server YAML of a map; its ``image`` is ``map.png`` in scale mode, else ``map.pgm``."""
        image = "map.png" if mode == "scale" else "map.pgm"
        return nav2_map_yaml(record.cost_map, image, mode=mode).encode()

    def map_image(self, record: MapRecord, image_format: str, mode: str) -> bytes:
        """The map_server image (``"pgm"`` or ``"png"``) of a map in ``mode``; :class:`InputError` for scale
        mode as PGM (its unknown cells need alpha)."""
        buffer = io.BytesIO()
        write_nav2_image(buffer, record.cost_map, mode=mode, image_format=image_format)
        return buffer.getvalue()

    def close(self) -> None:
        self._executor.shutdown(wait=False, cancel_futures=True)
