"""Fusing a tilting scan into a world map line by line, as the drivers deliver it.

:class:`LineFuser` is the ``on_line`` callback of :meth:`terrain_rl.drivers.acquisition.TiltingScanner.scan` (and of
the emulated scan): each line's echoes and no-echo beams go into the :class:`TerrainMap` while the tilt unit
moves to the next line, so the map is up to date within one line's fusing (well under a millisecond for 201
beams) of the last line's arrival.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import InputError
from ..rangeimage import Mount, Pose, Reason, sensor_rays
from .terrain_map import TerrainMap


class LineFuser:
    """Fuse scan lines into ``terrain_map`` as they arrive.

    Args:
        terrain_map: the :class:`TerrainMap` to fuse into.
        mount: the scanner's mount geometry (its rays, as ``sensor_rays`` gives them).
        beam_angles: the beams' angles in radians (the plan's ``beam_angles_deg`` in radians).
        pose: where the rover stands in the world while it scans.

    Attributes: ``lines`` fused, ``points`` fused, ``last_seconds`` (the time the last line took to fuse) and
    ``finished_at`` (``time.perf_counter()`` when the last line was fused).
    """

    def __init__(self, terrain_map: TerrainMap, mount: Mount, beam_angles, pose: Pose):
        if not isinstance(terrain_map, TerrainMap):
            raise InputError(f"LineFuser needs a TerrainMap, got {type(terrain_map).__name__}")
        if not isinstance(pose, Pose):
            raise InputError(f"LineFuser needs the scan's world Pose, got {type(pose).__name__}; a line cannot be "
                             "placed in the world map without it")
        self.terrain_map = terrain_map
        self.mount = mount
        self.beam_angles = np.asarray(beam_angles, dtype=float)
        self.pose = pose
        self.lines = 0
        self.points = 0
        self.last_seconds = 0.0
        self.finished_at = None

    def __call__(self, line) -> None:
        start = time.perf_counter()
        ranges = np.asarray(line.ranges, dtype=float)
        reasons = np.asarray(line.reasons)
        if ranges.shape != self.beam_angles.shape or reasons.shape != ranges.shape:
            raise InputError(f"a scan line has {ranges.size} ranges for {self.beam_angles.size} beams; the "
                             "fuser must be built with the plan's beam angles")
        origins, directions = sensor_rays(self.mount, self.beam_angles, np.array([line.tilt_rad]))
        ok = (reasons == Reason.OK) & np.isfinite(ranges)
        miss = reasons == Reason.NO_ECHO
        base = np.concatenate([origins[0] + ranges[ok][:, None] * directions[0, ok],
                               origins[0] + self.terrain_map.max_range * directions[0, miss], origins])
        world = self.pose.to_world(base)
        n = int(ok.sum())
        if n or miss.any():
            self.terrain_map.integrate(world[:n], world[-1], misses=world[n:-1] if miss.any() else None)
        self.lines += 1
        self.points += n
        self.finished_at = time.perf_counter()
        self.last_seconds = self.finished_at - start
