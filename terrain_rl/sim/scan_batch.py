"""Many rovers' tilting scans in one compiled pass: the batched LIDAR of the rover envs.

:class:`ScanBatch` takes one :class:`~terrain_rl.rangeimage.ScanPlan` and any number of (terrain, pose) pairs
and returns each rover's :class:`~terrain_rl.rangeimage.RangeImage`, the image
:class:`~terrain_rl.sim.lidar.SimulatedLidar` would take there with the same random stream. The plan's
base-frame rays are computed once; a compiled kernel turns them into each rover's world rays, casts them against
that rover's terrain and takes each hit's point, class and echo strength (the surface normal inside the kernel),
working through (rover, tilt line) items on a few threads; the error model (noise, quantisation, dropouts, range
limit) is one more compiled call over every ray of the batch.

Why: a simulated stop used to be about 25 numpy calls and three kernel launches for 3,000 rays, and the vector
env made one stop after another; the Python around each scan cost as much as the cast. Here the calls are per
batch and terrain, on the terrain's own arrays (no copy), and the rovers' casts share the cores.

Random numbers come from the caller's generator(s), per rover in batch order and per pass
(:func:`~terrain_rl.sim.lidar.draw_errors`): a batch draws what the same stops taken one after another would.
The world rays are turned in the kernel rather than by numpy's matrix product, so an exact range can differ
from :class:`SimulatedLidar`'s in its last bit (1e-15 m); quantised to the millimetre, as the LMS200 reports
them, the images are equal (tested) unless a range falls within that of a quantum's boundary.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np

from .._threads import available_threads, check_threads
from ..errors import InputError
from ..rangeimage import Mount, RangeImage, ScanPlan, interlace, sensor_rays
from ._echo_kernel import echo_one
from ._error_kernel import error_kernel
from .lidar import QUANTUM, LidarErrorModel, draw_errors, scan_meta, terrain_pose
from .raycast import _cast_one
from .terrain import Terrain

#: (rover, line) items per thread at least: a batch of one env scan (30 lines) runs on one thread, which in the
#: single env was faster than two (1,039 against 936 steps/s, paired): the hand-over costs what half a scan saves.
MIN_ITEMS_PER_THREAD = 60


@numba.njit(cache=True, nogil=True)
def scan_items_kernel(first, last, lines, base_origins, base_dirs, rovers, rotations, positions, hpos, hsize, zdata,
                      bmax, bmin, blk, ptype, ppos, pmat, psize, bstart, bitems, gitems, height, geo, reflectivity,
                      classes, eptype, eppos, eprot, epsize, eprefl, epclass, dist, target, points, labels, strength):
    """Cast items ``first … last − 1`` of the (rover, line) items of one terrain (item = j · lines + line, for
    rover ``rovers[j]`` of the batch): each line's base-frame rays put in the world by that rover's rotation and
    position, cast against the terrain (the arrays of ``RayCaster.kernel_tables`` and
    ``EchoTables.kernel_tables``), each ray's distance, target, point, label and echo strength written at
    (rover, line · beams + beam).

    The terrain's arrays are arguments, not items of a compiled list: arrays taken from a ``numba.typed.List``
    are reference-counted at every call that passes them on, and two threads casting from one terrain then
    fought over its counts (two threads ran at 0.4 × one)."""
    beams = base_dirs.shape[1]
    x0, y0, res = geo[0], geo[1], geo[2]
    for item in range(first, last):
        j = item // lines
        line = item - j * lines
        r = rovers[j]
        rot = rotations[r]
        pos = positions[r]
        bx, by, bz = base_origins[line, 0], base_origins[line, 1], base_origins[line, 2]
        ox = rot[0, 0] * bx + rot[0, 1] * by + rot[0, 2] * bz + pos[0]
        oy = rot[1, 0] * bx + rot[1, 1] * by + rot[1, 2] * bz + pos[1]
        oz = rot[2, 0] * bx + rot[2, 1] * by + rot[2, 2] * bz + pos[2]
        for b in range(beams):
            ux, uy, uz = base_dirs[line, b, 0], base_dirs[line, b, 1], base_dirs[line, b, 2]
            dx = rot[0, 0] * ux + rot[0, 1] * uy + rot[0, 2] * uz
            dy = rot[1, 0] * ux + rot[1, 1] * uy + rot[1, 2] * uz
            dz = rot[2, 0] * ux + rot[2, 1] * uy + rot[2, 2] * uz
            d, tg = _cast_one(ox, oy, oz, dx, dy, dz, np.inf, hpos, hsize, zdata, bmax, bmin, blk, ptype, ppos,
                              pmat, psize, bstart, bitems, gitems)
            i = line * beams + b
            dist[r, i] = d
            target[r, i] = tg
            px, py, pz, label, s = echo_one(d, tg, ox, oy, oz, dx, dy, dz, height, x0, y0, res, reflectivity,
                                            classes, eptype, eppos, eprot, epsize, eprefl, epclass)
            points[r, i, 0], points[r, i, 1], points[r, i, 2] = px, py, pz
            labels[r, i] = label
            strength[r, i] = s


def _run(calls) -> None:
    for args in calls:
        scan_items_kernel(*args)


class ScanBatch:
    """Tilting scans of one plan for many rovers at once.

    Args:
        plan: the :class:`~terrain_rl.rangeimage.ScanPlan` of every scan (interlaced plans take both passes).
        mount: the scanner mount (default the paper's).
        errors: the :class:`~terrain_rl.sim.lidar.LidarErrorModel` (default the LMS200's).
        threads: threads casting a batch (default: every core this process may use); 1 in processes that
            already share the cores (the sharded env's workers).
    """

    def __init__(self, plan: ScanPlan | None = None, mount: Mount | None = None,
                 errors: LidarErrorModel | None = None, threads: int | None = None):
        self.plan = ScanPlan() if plan is None else plan
        if not isinstance(self.plan, ScanPlan):
            raise InputError(f"ScanBatch needs a ScanPlan, got {type(self.plan).__name__}")
        self.mount = Mount() if mount is None else mount
        self.errors = LidarErrorModel() if errors is None else errors
        check_threads(threads, "threads")
        self.threads = available_threads() if threads is None else int(threads)
        self._beams = np.radians(self.plan.beam_angles_deg())
        passes = (False, True) if self.plan.interlaced else (False,)
        self._tilts = [np.radians(self.plan.tilt_angles_deg(second_pass=second)) for second in passes]
        rays = [sensor_rays(self.mount, self._beams, tilt) for tilt in self._tilts]
        self._origins = np.ascontiguousarray(np.concatenate([o for o, _ in rays]))
        self._dirs = np.ascontiguousarray(np.concatenate([d for _, d in rays]))
        self._pool: ThreadPoolExecutor | None = None
        self._pool_pid = 0

    # --- scanning
    def scan(self, terrains: Sequence[Terrain], poses: Sequence, rng) -> list[RangeImage]:
        """One scan per rover: ``terrains[k]`` seen from ``poses[k]`` (a :class:`~terrain_rl.rangeimage.Pose`,
        (x, y, yaw) on the ground there, or (x, y, z, yaw)). ``rng``: one ``numpy.random.Generator`` for all
        rovers, drawn from in batch order, or a sequence of one per rover. Returns the images in order."""
        terrains, poses = list(terrains), list(poses)
        if len(terrains) != len(poses):
            raise InputError(f"scan needs one pose per terrain, got {len(terrains)} terrains and {len(poses)} poses")
        for k, terrain in enumerate(terrains):
            if not isinstance(terrain, Terrain):
                raise InputError(f"rover {k}: ScanBatch scans a Terrain, got {type(terrain).__name__}")
        rngs = self._generators(rng, len(terrains))
        if not terrains:
            return []
        resolved = [terrain_pose(t, p) for t, p in zip(terrains, poses, strict=True)]
        n = len(terrains)
        rotations = np.ascontiguousarray([p.rotation for p in resolved], dtype=np.float64)
        positions = np.ascontiguousarray([p.position for p in resolved], dtype=np.float64)
        lines, beams = self._dirs.shape[:2]
        rays = lines * beams
        dist = np.full((n, rays), np.nan)  # a ray no thread cast reads as no echo, never as old memory
        target = np.empty((n, rays), np.int32)
        points = np.empty((n, rays, 3))
        labels = np.empty((n, rays), np.int16)
        strength = np.empty((n, rays))
        self._cast(terrains, rotations, positions, (dist, target, points, labels, strength))
        ranges, reasons = self._errors(dist, strength, rngs, rays // len(self._tilts))
        return [self._image(terrains[k], resolved[k], ranges[k], reasons[k], labels[k]) for k in range(n)]

    @staticmethod
    def _generators(rng, n: int) -> list:
        if isinstance(rng, np.random.Generator):
            return [rng] * n
        rngs = list(rng)
        if len(rngs) != n or not all(isinstance(g, np.random.Generator) for g in rngs):
            raise InputError(f"rng must be one numpy.random.Generator or one per rover ({n}), got {rng!r}")
        return rngs

    def _cast(self, terrains, rotations, positions, out) -> None:
        """Every rover's rays, one kernel call per terrain and range of (rover, line) items, the items split over
        the threads."""
        lines = self._dirs.shape[0]
        groups: dict[int, tuple] = {}
        for r, terrain in enumerate(terrains):
            groups.setdefault(id(terrain), (terrain, []))[1].append(r)
        calls = []
        for terrain, rovers in groups.values():
            tables = terrain.caster.kernel_tables() + terrain.echo_tables.kernel_tables()
            calls.append((np.array(rovers, dtype=np.int64), tables))
        items = sum(len(rovers) for rovers, _ in calls) * lines
        threads = max(1, min(self.threads, items // MIN_ITEMS_PER_THREAD))
        # thread k casts items [k · items / threads, (k + 1) · items / threads) of the calls laid end to end
        bounds = [items * k // threads for k in range(threads + 1)]
        work: list[list] = [[] for _ in range(threads)]
        start = 0
        for rovers, tables in calls:
            stop = start + len(rovers) * lines
            for k in range(threads):
                lo, hi = max(start, bounds[k]), min(stop, bounds[k + 1])
                if lo < hi:
                    work[k].append((lo - start, hi - start, lines, self._origins, self._dirs, rovers, rotations,
                                    positions, *tables, *out))
            start = stop
        if threads == 1:
            _run(work[0])
            return
        if self._pool is None or self._pool_pid != os.getpid():
            # a forked child inherits the pool but not its threads: work submitted there would never run
            self._pool = ThreadPoolExecutor(self.threads, thread_name_prefix="terrain_rl_scan_batch")
            self._pool_pid = os.getpid()
        for future in [self._pool.submit(_run, calls_k) for calls_k in work]:
            future.result()

    def _errors(self, dist, strength, rngs, per_pass: int):
        """The error model over every ray of the batch, its draws rover by rover and pass by pass."""
        model, units = self.errors, self.plan.units
        n, rays = dist.shape
        noise = np.empty((n, rays)) if model.noise_sigma > 0 else np.empty((n, 0))
        jitters = []
        for k in range(n):
            for start in range(0, rays, per_pass):
                chunk = slice(start, start + per_pass)
                hits = int(np.count_nonzero(np.isfinite(dist[k, chunk])))
                pass_noise, jitter = draw_errors(model, rngs[k], per_pass, hits)
                if noise.shape[1]:
                    noise[k, chunk] = pass_noise
                jitters.append(jitter)
        ranges = np.empty((n, rays))
        reasons = np.empty((n, rays), np.uint8)
        error_kernel(dist.reshape(-1), strength.reshape(-1), noise.reshape(-1), np.concatenate(jitters),
                     QUANTUM[units] if model.quantize else 0.0, model.dropouts, model.range_at_10_percent,
                     model.threshold_jitter, model.limit(units), ranges.reshape(-1), reasons.reshape(-1))
        return ranges, reasons

    def _image(self, terrain, pose, ranges, reasons, labels) -> RangeImage:
        plan = self.plan
        lines, beams = plan.lines, self._beams.size
        meta = scan_meta(terrain, plan, self.errors, None)
        images = []
        for p, tilt in enumerate(self._tilts):
            rows = slice(p * lines * beams, (p + 1) * lines * beams)
            timestamps = p * lines * plan.line_period_s + plan.line_period_s * np.arange(lines)
            images.append(RangeImage(ranges=ranges[rows].reshape(lines, beams),
                                     reasons=reasons[rows].reshape(lines, beams), beam_angles=self._beams,
                                     tilt_angles=tilt, timestamps=timestamps, mount=self.mount,
                                     labels=labels[rows].reshape(lines, beams), meta=dict(meta), pose=pose))
        if len(images) == 1:
            return images[0]
        merged = interlace(*images)
        merged.meta.update(meta)
        merged.meta["passes"] = 2
        return merged

    def close(self) -> None:
        """Stop the casting threads (they also stop when the batch is collected)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def __del__(self):
        pool = getattr(self, "_pool", None)
        if pool is not None:
            pool.shutdown(wait=False)


__all__ = ["ScanBatch"]
