"""What the emulated LMS200 looks at: the :class:`Scene` protocol, and :class:`FlatGround`.

The emulators know nothing of the world they sit in. The caller hands the LMS200 emulator a scene that
answers one question, "how far along this ray is the first echo?", and fills it from wherever the world
lives: the simulator (``terrain_rl.sim.lidar.SimulatedLidar`` is a scene), a test's analytic geometry, a
recording. So nothing under ``terrain_rl.drivers`` imports the simulator.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from ...rangeimage import Reason


class Scene(Protocol):
    """The world an emulated LMS200 measures: the range along each ray.

    ``measure_rays(origins, directions, units=...)`` → ``(ranges, reasons, labels)``.

    Frames and units:
        ``origins`` (N, 3) and ``directions`` (N, 3) are in metres and unit vectors of the rover's REP-103 base
        frame (x forward, y left, z up; origin on the ground below the front mounting face), the frame of
        :func:`terrain_rl.rangeimage.sensor_rays` and :func:`~terrain_rl.rangeimage.to_points`. The emulator
        asks for the rays of one scan line: one origin (the scan centre at the current tilt, repeated) and the
        direction of each beam. Where that base frame stands in the scene's world is the scene's own business
        (the simulator's ``pose``).

        ``units`` is the range unit the LMS200 is configured to, ``"mm"`` or ``"cm"``. A scene may quantise to
        it (the simulator adds its noise first, then rounds, as the device does); the emulator rounds every
        range to the unit again (half to even), so a scene may as well answer exact distances.

    Returns, each of shape (N,):
        ``ranges``: float metres from the ray's origin to its first echo, NaN wherever the reason is not OK.
        ``reasons``: uint8 :class:`~terrain_rl.rangeimage.Reason` codes. ``NO_ECHO`` means no light came back:
        the ray hits nothing, leaves the world, or its echo is too weak to detect; the emulator sends the
        LMS200's no-echo code 1FFF. ``OUT_OF_RANGE`` (1FF7), ``DAZZLE`` (1FFE) and the other reasons go out as
        their own codes, and an ``OK`` range that rounds to the unit's maximum or beyond (8183 mm, 8001 cm)
        goes out as 1FF7.
        ``labels``: int16 ground-truth class of each hit (:class:`~terrain_rl.classes.TerrainClass`), −1 where
        unknown or nothing was hit; the emulated acquisition attaches them to its image.

    The emulator asks once per pose (tilt angle and variant) and repeats that answer to a resent request, so a
    scene may draw random numbers (noise, dropouts) without a retry changing the image.
    """

    def measure_rays(self, origins: np.ndarray, directions: np.ndarray, *, units: str
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


class FlatGround:
    """A minimal analytic scene: flat ground at z = 0 of the base frame, as far as ``max_range`` metres along
    each ray; rays that do not reach it give no echo. No labels (all −1); ``units`` changes nothing."""

    def __init__(self, max_range: float = 8.0):
        self.max_range = float(max_range)

    def measure_rays(self, origins, directions, *, units: str = "mm"):
        origins = np.asarray(origins, dtype=float)
        down = -np.asarray(directions, dtype=float)[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            ranges = np.where(down > 1e-9, origins[:, 2] / down, np.nan)
        ranges[ranges > self.max_range] = np.nan
        reasons = np.where(np.isfinite(ranges), Reason.OK, Reason.NO_ECHO).astype(np.uint8)
        return ranges, reasons, np.full(ranges.shape, -1, dtype=np.int16)
