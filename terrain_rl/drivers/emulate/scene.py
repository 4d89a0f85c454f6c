"""Scenes the emulated LMS200 measures."""

from __future__ import annotations

import numpy as np

from ...rangeimage import Mount, Reason, sensor_rays


class FlatGround:
    """A minimal analytic scene: flat ground at z = 0 seen from ``mount``; beams that miss it give no echo."""

    def __init__(self, mount: Mount | None = None, max_range: float = 8.0):
        self.mount = mount or Mount()
        self.max_range = float(max_range)

    def measure_line(self, tilt_rad, beam_angles_rad):
        origins, directions = sensor_rays(self.mount, beam_angles_rad, [tilt_rad])
        down = -directions[0, :, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            ranges = np.where(down > 1e-9, origins[0, 2] / down, np.nan)
        ranges[ranges > self.max_range] = np.nan
        reasons = np.where(np.isfinite(ranges), Reason.OK, Reason.NO_ECHO).astype(np.uint8)
        return ranges, reasons, np.full(ranges.shape, -1, dtype=np.int16)
