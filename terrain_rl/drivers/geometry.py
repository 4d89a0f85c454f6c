"""Range image → points in the REP-103 base frame, and interlacing of two images.

The mount is configurable (:class:`~terrain_rl.rangeimage.Mount`: height of the top, pivot below the top and
forward of the mounting face, scan-centre offset); the paper's 1 m / 4.0 in / 8.3 in are its defaults.

The paper maps each planar scan (ρ, θ, 0) to Cartesian coordinates with a rotation through the tilt angle φ
about the scanner's lateral axis, not a spherical transform (pitch and beam angle are dependent axes). The
rotation and the mount offsets live in :func:`terrain_rl.rangeimage.sensor_rays`, shared with the ray caster.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..rangeimage import Mount, RangeImage, sensor_rays


def to_points(image: RangeImage, mount: Mount | None = None, *, return_index: bool = False,
              return_labels: bool = False):
    """Points (N, 3) of every valid sample, row-major over (line, beam).

    Args:
        image: the range image; samples whose reason is not OK are skipped.
        mount: override the image's own mount geometry.
        return_index: also return the (line, beam) index of each point, shape (N, 2).
        return_labels: also return the image's per-sample ground-truth labels (simulation), shape (N,).
    """
    if not isinstance(image, RangeImage):
        raise InputError(f"to_points needs a RangeImage, got {type(image).__name__}")
    mount = image.mount if mount is None else mount
    origins, directions = sensor_rays(mount, image.beam_angles, image.tilt_angles)
    valid = image.valid
    lines, beams = np.nonzero(valid)
    rho = image.ranges[lines, beams]
    points = origins[lines] + rho[:, None] * directions[lines, beams]
    out = [points]
    if return_index:
        out.append(np.stack([lines, beams], axis=1))
    if return_labels:
        if image.labels is None:
            raise InputError("this range image has no ground-truth labels (only simulated scans do)")
        out.append(image.labels[lines, beams])
    return out[0] if len(out) == 1 else tuple(out)


def interlace(first: RangeImage, second: RangeImage) -> RangeImage:
    """Merge two range images of the same beams into one, lines ordered by tilt angle.

    The paper's main configuration is two interlaced 180-line images: the second offset by half a tilt step.
    Both must share beam angles and mount; timestamps keep their own scan's clock.
    """
    if first.ranges.shape[1] != second.ranges.shape[1] or not np.allclose(
        first.beam_angles, second.beam_angles
    ):
        raise InputError("interlaced range images must have the same beam angles (FOV and resolution)")
    if first.mount != second.mount:
        raise InputError("interlaced range images must come from the same mount")
    tilt = np.concatenate([first.tilt_angles, second.tilt_angles])
    order = np.argsort(tilt, kind="stable")

    def merged(a, b):
        return np.concatenate([a, b])[order]

    labels = None
    if first.labels is not None and second.labels is not None:
        labels = merged(first.labels, second.labels)
    return RangeImage(
        ranges=merged(first.ranges, second.ranges),
        reasons=merged(first.reasons, second.reasons),
        beam_angles=first.beam_angles,
        tilt_angles=tilt[order],
        timestamps=merged(first.timestamps, second.timestamps),
        mount=first.mount,
        labels=labels,
        meta={"interlaced": [first.meta, second.meta]},
    )


def tilt_rotation(tilt_rad: float) -> np.ndarray:
    """The paper's rotation by φ about the sensor's lateral axis, in its (lateral, forward, up) frame:
    ``[[1, 0, 0], [0, cos φ, −sin φ], [0, sin φ, cos φ]]``."""
    c, s = np.cos(tilt_rad), np.sin(tilt_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def paper_points(image: RangeImage, mount: Mount | None = None) -> np.ndarray:
    """Points written literally as the paper does it, line by line: the planar sample (ρ cos θ, ρ sin θ, 0)
    plus the scan offset, rotated by :func:`tilt_rotation`, moved to the pivot and re-axed to REP-103.

    The reference that :func:`to_points` (vectorised through ``sensor_rays``) is tested against."""
    if not isinstance(image, RangeImage):
        raise InputError(f"paper_points needs a RangeImage, got {type(image).__name__}")
    mount = image.mount if mount is None else mount
    # (lateral, forward, up) → REP-103 (x forward, y left, z up); lateral points to the scanner's right (θ = 0).
    to_base = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    offset = np.asarray(mount.scan_offset, dtype=float)
    out = []
    for line, phi in enumerate(image.tilt_angles):
        ok = image.valid[line]
        rho, theta = image.ranges[line, ok], image.beam_angles[ok]
        planar = np.stack([rho * np.cos(theta), rho * np.sin(theta), np.zeros_like(rho)], axis=1) + offset
        sensor = planar @ tilt_rotation(phi).T
        out.append(mount.pivot + sensor @ to_base.T)
    return np.concatenate(out) if out else np.empty((0, 3))
