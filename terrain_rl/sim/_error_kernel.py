"""The LMS200 error model applied to exact ranges, compiled: noise, quantisation, dropouts and the range limit.

The random numbers are drawn by the caller (:func:`terrain_rl.sim.lidar.draw_errors`), so a scan takes the same
draws, in the same order, whether one rover scans or many scan in one batch; the arithmetic is numpy's, step for
step (``np.round`` is ``rint``), so the ranges are those of the numpy version to the bit.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..rangeimage import Reason

OK = int(Reason.OK)
NO_ECHO = int(Reason.NO_ECHO)
OUT_OF_RANGE = int(Reason.OUT_OF_RANGE)


@numba.njit(cache=True, nogil=True)
def error_kernel(dist, strength, noise, jitter, quantum, dropouts, reach_at_10, jitter_scale, limit, ranges,
                 reasons):
    """Per ray ``i`` of ``dist`` (exact ranges, inf for no hit): ``ranges[i]`` (NaN unless OK) and ``reasons[i]``.

    ``noise`` holds one Gaussian range error per ray (or is empty: no noise); ``jitter`` one standard normal per
    hit, in ray order, scaling the detection threshold by ``1 + jitter_scale · z`` (or is empty: no jitter).
    ``quantum`` 0 keeps the ranges unrounded; ``dropouts`` drops a hit beyond ``reach_at_10 · sqrt(strength)``.
    """
    noisy = noise.shape[0] > 0
    jittered = jitter.shape[0] > 0
    k = 0
    for i in range(dist.shape[0]):
        d = dist[i]
        hit = math.isfinite(d)
        measured = d + noise[i] if noisy else d
        if quantum > 0:
            measured = np.rint(measured / quantum) * quantum
        measured = max(measured, 0.0)
        detected = hit
        if dropouts and hit:
            reach = reach_at_10 * math.sqrt(max(strength[i], 0.0))
            if jittered:
                reach = reach * (1.0 + jitter_scale * jitter[k])
                k += 1
            if d > reach:
                detected = False
        if detected and measured <= limit:
            ranges[i] = measured
            reasons[i] = OK
        else:
            ranges[i] = np.nan
            reasons[i] = OUT_OF_RANGE if detected else NO_ECHO
