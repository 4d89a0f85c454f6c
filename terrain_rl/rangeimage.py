"""The range image: what a tilting 2-D LIDAR delivers, from hardware, the emulator or the ray caster.

A :class:`RangeImage` holds one row per tilt line and one column per beam. It is the one type every range
source produces (``drivers.acquisition``, ``sim.lidar``) and every consumer reads, so nothing downstream can
tell simulation from hardware. Its geometry lives here too: :func:`sensor_rays` (the rays of every sample),
:func:`to_points` (range image → base-frame points, the inverse of those rays), :func:`interlace` (two images
→ one) and :func:`paper_points` (the paper's per-line formula, the reference ``to_points`` is tested against).
The mount is configurable (:class:`Mount`: height of the top, pivot below the top and forward of the mounting
face, scan-centre offset); the paper's 1 m / 4.0 in / 8.3 in are its defaults.

Frames (see DESIGN.md):

* **Sensor scan plane.** The LMS200 measures range ρ at beam angle θ, 0° at the scanner's right, 90° straight
  ahead, 180° at its left. Before tilting, a sample lies at forward = ρ sin θ, left = −ρ cos θ.
* **Tilt.** The paper rotates each planar scan about the lateral (tilt) axis by φ with
  ``[[1, 0, 0], [0, cos φ, −sin φ], [0, sin φ, cos φ]]`` in its (lateral, forward, up) frame: positive φ tilts
  the scan plane up, negative φ looks down at the ground (the mount allows −75° … +15°).
* **Base frame.** ROS REP-103 (x forward, y left, z up), origin on the ground below the front mounting face.

The paper maps each planar scan (ρ, θ, 0) to Cartesian coordinates with a rotation through the tilt angle φ
about the scanner's lateral axis, not a spherical transform (pitch and beam angle are dependent axes).
"""

from __future__ import annotations

import json
import math
from dataclasses import astuple, dataclass, field
from enum import IntEnum
from typing import Protocol

import numpy as np

from ._atomic import save_npz_atomic
from ._npz import read_versioned_npz
from .errors import InputError

INCH = 0.0254

#: Tilt limits of the paper's mount, degrees.
TILT_MIN_DEG = -75.0
TILT_MAX_DEG = 15.0

#: One mirror turn of the LMS200, seconds (75 Hz).
MIRROR_TURN_S = 0.01332

#: (field of view in degrees, resolution in degrees) pairs the LMS200 supports.
LMS200_VARIANTS = ((180, 1.0), (180, 0.5), (100, 1.0), (100, 0.5), (100, 0.25))

RANGE_IMAGE_FORMAT = "terrain_rl.range_image"
#: 2: the world pose is a typed field (``pose``); version 1 kept it in ``meta["pose"]`` and still loads.
RANGE_IMAGE_VERSION = 2


class Reason(IntEnum):
    """Why a sample holds the value it does. ``OK`` samples have a finite range; all others are NaN."""

    OK = 0
    NO_ECHO = 1  # 1FFF: nothing came back (low reflectivity, open sky)
    DAZZLE = 2  # 1FFE or the dazzle bit: the receiver was blinded
    OVERFLOW = 3  # 1FFD: operation overflow
    LOW_SNR = 4  # 1FFB: signal-to-noise ratio too small
    READ_ERROR = 5  # 1FFA
    OUT_OF_RANGE = 6  # 1FF7 or beyond the configured maximum range
    MISSING = 7  # the line or sample was never received


def validate_variant(fov_deg: float, resolution_deg: float) -> None:
    """Raise :class:`InputError` unless (FOV, resolution) is one the LMS200 supports."""
    if (int(round(fov_deg)), float(resolution_deg)) not in LMS200_VARIANTS or abs(
        fov_deg - round(fov_deg)
    ) > 1e-9:
        allowed = ", ".join(f"{f}°/{r:g}°" for f, r in LMS200_VARIANTS)
        raise InputError(
            f"the LMS200 has no {fov_deg:g}° field of view at {resolution_deg:g}° resolution; "
            f"allowed pairs are {allowed}"
        )


def validate_tilt(tilt_deg) -> None:
    """Raise :class:`InputError` if any tilt angle (degrees) lies outside the mount's −75° … +15°."""
    tilt = np.atleast_1d(np.asarray(tilt_deg, dtype=float))
    if not np.all(np.isfinite(tilt)):
        raise InputError("tilt angles must be finite numbers of degrees within -75 … +15")
    bad = tilt[(tilt < TILT_MIN_DEG - 1e-9) | (tilt > TILT_MAX_DEG + 1e-9)]
    if bad.size:
        raise InputError(
            f"tilt angle {bad[0]:g}° is outside the mount's range {TILT_MIN_DEG:g}° … {TILT_MAX_DEG:g}°"
        )


def beam_angles_deg(fov_deg: float, resolution_deg: float) -> np.ndarray:
    """Beam angles in degrees of the scanner frame (90° ahead) for an LMS200 variant."""
    validate_variant(fov_deg, resolution_deg)
    start = 90.0 - fov_deg / 2.0
    count = int(round(fov_deg / resolution_deg)) + 1
    return start + resolution_deg * np.arange(count)


@dataclass(frozen=True)
class Mount:
    """Where the scanner sits on the rover, in metres of the REP-103 base frame.

    The paper's mount (defaults): the assembly's top is 1 m above the ground, the tilt pivot is 4.0 in below
    the top and 8.3 in forward of the mounting face. ``scan_offset`` is the scan centre relative to the pivot
    in the untilted sensor frame (lateral, forward, up); it rotates with the tilt. The paper places the pivot
    near the scanner's optical centre, so it defaults to zero.
    """

    top_height: float = 1.0
    pivot_below_top: float = 4.0 * INCH
    pivot_forward: float = 8.3 * INCH
    scan_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        values = (self.top_height, self.pivot_below_top, self.pivot_forward, *self.scan_offset)
        if not all(np.isfinite(v) for v in values):
            raise InputError("mount dimensions must be finite numbers of metres")
        if self.top_height - self.pivot_below_top <= 0:
            raise InputError("the tilt pivot must be above the ground: top_height must exceed pivot_below_top")

    @property
    def pivot(self) -> np.ndarray:
        """Tilt pivot in the base frame (x forward, y left, z up)."""
        return np.array([self.pivot_forward, 0.0, self.top_height - self.pivot_below_top])

    def to_dict(self) -> dict:
        return {
            "top_height": self.top_height,
            "pivot_below_top": self.pivot_below_top,
            "pivot_forward": self.pivot_forward,
            "scan_offset": list(self.scan_offset),
        }

    @classmethod
    def from_dict(cls, data: dict) -> Mount:
        return cls(
            top_height=float(data["top_height"]),
            pivot_below_top=float(data["pivot_below_top"]),
            pivot_forward=float(data["pivot_forward"]),
            scan_offset=tuple(float(v) for v in data["scan_offset"]),
        )


def sensor_rays(mount: Mount, beam_angles_rad, tilt_angles_rad):
    """Ray origins and unit directions in the base frame for every (tilt line, beam).

    Returns ``origins`` of shape (lines, 3) and ``directions`` of shape (lines, beams, 3). A sample of range ρ
    lies at ``origins[i] + ρ * directions[i, j]``. This is the paper's rotation about the tilt axis, written
    in REP-103 axes; the simulator casts these rays and :func:`to_points` turns ranges into points with
    them, so both agree by construction.
    """
    theta = np.asarray(beam_angles_rad, dtype=float)
    phi = np.asarray(tilt_angles_rad, dtype=float)
    cos_p, sin_p = np.cos(phi)[:, None], np.sin(phi)[:, None]
    # Untilted plane (lateral, forward, up) = (cos θ, sin θ, 0); rotate about lateral by φ.
    lateral = np.broadcast_to(np.cos(theta)[None, :], (phi.size, theta.size))
    forward = np.sin(theta)[None, :] * cos_p
    up = np.sin(theta)[None, :] * sin_p
    directions = np.stack([forward, -lateral, up], axis=-1)
    ox, oy, oz = mount.scan_offset  # lateral, forward, up
    offset_forward = oy * cos_p[:, 0] - oz * sin_p[:, 0]
    offset_up = oy * sin_p[:, 0] + oz * cos_p[:, 0]
    origins = mount.pivot[None, :] + np.stack(
        [offset_forward, np.full(phi.size, -ox), offset_up], axis=-1
    )
    return origins, directions


@dataclass(frozen=True)
class Pose:
    """Where the base frame stands in the world: position in metres, orientation in radians.

    The orientation is ROS's roll-pitch-yaw (REP-103): roll about x, then pitch about y, then yaw about z, all
    about the world's fixed axes, so a base-frame point p lies in the world at ``R @ p + (x, y, z)`` with
    ``R = Rz(yaw) · Ry(pitch) · Rx(roll)``. RoverGrid's rover stands level (roll = pitch = 0); the MuJoCo rover's
    chassis tilts with the ground.
    """

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0

    def __post_init__(self):
        for name in ("x", "y", "z", "roll", "pitch", "yaw"):
            value = getattr(self, name)
            try:
                number = float(value)
            except (TypeError, ValueError):
                number = math.nan
            if isinstance(value, bool) or not math.isfinite(number):
                raise InputError(f"pose {name} must be a finite number (metres or radians), got {value!r}")
            object.__setattr__(self, name, number)

    @property
    def rotation(self) -> np.ndarray:
        """The 3 × 3 rotation base frame → world, ``Rz(yaw) · Ry(pitch) · Rx(roll)``."""
        cr, sr = math.cos(self.roll), math.sin(self.roll)
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        cy, sy = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ])

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z])

    @classmethod
    def from_matrix(cls, rotation, translation) -> Pose:
        """The pose of a rotation matrix (base frame → world, ``Rz · Ry · Rx``) and a translation: a MuJoCo
        body's ``xmat`` and ``xpos``, or a composed ROS transform."""
        r = np.asarray(rotation, dtype=float).reshape(3, 3)
        pitch = math.asin(max(-1.0, min(1.0, -float(r[2, 0]))))
        roll = math.atan2(float(r[2, 1]), float(r[2, 2]))
        yaw = math.atan2(float(r[1, 0]), float(r[0, 0]))
        t = np.asarray(translation, dtype=float).reshape(3)
        return cls(float(t[0]), float(t[1]), float(t[2]), roll, pitch, yaw)

    def to_world(self, points) -> np.ndarray:
        """Points (N, 3) of the base frame → the world frame."""
        return np.asarray(points, dtype=float) @ self.rotation.T + self.position

    def to_list(self) -> list[float]:
        """[x, y, z, roll, pitch, yaw]."""
        return list(astuple(self))


@dataclass
class RangeImage:
    """Ranges of a tilting scan: one row per tilt line, one column per beam.

    Attributes:
        ranges: (lines, beams) float64 metres, NaN where there is no valid echo.
        reasons: (lines, beams) uint8 :class:`Reason` codes; ``OK`` exactly where ``ranges`` is finite.
        beam_angles: (beams,) radians in the scanner frame, π/2 straight ahead.
        tilt_angles: (lines,) radians about the lateral axis, positive up; the encoder's angle per line.
        timestamps: (lines,) seconds since the scan started, one per line.
        mount: the :class:`Mount` geometry.
        labels: optional (lines, beams) int ground-truth class per sample (simulation only), −1 = none.
        meta: free-form JSON-serialisable metadata (source, device, units, timing …).
        pose: the :class:`Pose` of the base frame in the world when the scan was taken, or None where it is
            not known (a hardware scan without localisation); :func:`world_points` needs it.
    """

    ranges: np.ndarray
    reasons: np.ndarray
    beam_angles: np.ndarray
    tilt_angles: np.ndarray
    timestamps: np.ndarray
    mount: Mount = field(default_factory=Mount)
    labels: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    pose: Pose | None = None

    def __post_init__(self):
        if self.pose is not None and not isinstance(self.pose, Pose):
            raise InputError(f"pose must be a Pose (x, y, z, roll, pitch, yaw in the world frame) or None, "
                             f"got {type(self.pose).__name__}")
        self.ranges = np.asarray(self.ranges, dtype=np.float64)
        self.reasons = np.asarray(self.reasons, dtype=np.uint8)
        self.beam_angles = np.asarray(self.beam_angles, dtype=np.float64)
        self.tilt_angles = np.asarray(self.tilt_angles, dtype=np.float64)
        self.timestamps = np.asarray(self.timestamps, dtype=np.float64)
        if self.ranges.ndim != 2:
            raise InputError(f"ranges must be a (lines, beams) array, got shape {self.ranges.shape}")
        lines, beams = self.ranges.shape
        if self.reasons.shape != self.ranges.shape:
            raise InputError(f"reasons has shape {self.reasons.shape}, ranges {self.ranges.shape}")
        if self.beam_angles.shape != (beams,):
            raise InputError(f"beam_angles must have shape ({beams},), got {self.beam_angles.shape}")
        if self.tilt_angles.shape != (lines,) or self.timestamps.shape != (lines,):
            raise InputError(f"tilt_angles and timestamps must have shape ({lines},)")
        if self.labels is not None:
            self.labels = np.asarray(self.labels, dtype=np.int16)
            if self.labels.shape != self.ranges.shape:
                raise InputError(f"labels has shape {self.labels.shape}, ranges {self.ranges.shape}")
        finite = np.isfinite(self.ranges)
        if np.any(finite != (self.reasons == Reason.OK)):
            raise InputError("reasons must be OK exactly where ranges are finite (NaN marks no echo)")
        # (zero stays: the LMS2xx can send a value of 0, a point at its mirror)
        negative = self.ranges < 0  # NaN compares false: no copy of the finite ranges on every image (a stop's)
        if negative.any():
            raise InputError(f"{int(negative.sum())} ranges are negative (e.g. {float(np.nanmin(self.ranges)):g} "
                             "m); a range is a distance in metres, NaN where there is no echo")
        if not np.all(np.isfinite(self.beam_angles)):
            raise InputError("beam_angles must be finite (radians in the scanner frame)")
        echoed = finite.any(axis=1)  # a line never captured (a resumed scan's gap) has no angle or time yet
        if not np.all(np.isfinite(self.tilt_angles[echoed])):
            raise InputError("tilt_angles must be finite (radians) on every line with an echo")

    @property
    def shape(self) -> tuple[int, int]:
        return self.ranges.shape

    @property
    def valid(self) -> np.ndarray:
        return self.reasons == Reason.OK

    def save(self, path) -> None:
        """Write the image as ``.npz`` (no pickle)."""
        arrays = {
            "format": np.array(RANGE_IMAGE_FORMAT),
            "version": np.array(RANGE_IMAGE_VERSION),
            "ranges": self.ranges,
            "reasons": self.reasons,
            "beam_angles": self.beam_angles,
            "tilt_angles": self.tilt_angles,
            "timestamps": self.timestamps,
            "mount": np.array(json.dumps(self.mount.to_dict())),
            "meta": np.array(json.dumps(self.meta)),
        }
        if self.labels is not None:
            arrays["labels"] = self.labels
        if self.pose is not None:
            arrays["pose"] = np.array(self.pose.to_list())
        save_npz_atomic(path, arrays)

    @classmethod
    def load(cls, path) -> RangeImage:
        """Read an image written by :meth:`save`; a wrong or corrupt file raises :class:`FileFormatError`.

        Version 1 files kept a simulated scan's pose in ``meta["pose"]`` as (x, y, z, yaw); it becomes the
        ``pose`` field and leaves the metadata.
        """
        with read_versioned_npz(path, format_key="format", version_key="version",
                                expected_format=RANGE_IMAGE_FORMAT, max_version=RANGE_IMAGE_VERSION,
                                kind="range image", writer="RangeImage.save") as data:
            meta = json.loads(str(data["meta"]))
            if int(data["version"]) >= 2:
                pose = Pose(*data["pose"].tolist()) if "pose" in data else None
            else:
                pose = _pose_from_v1_meta(meta)
            return cls(
                ranges=data["ranges"],
                reasons=data["reasons"],
                beam_angles=data["beam_angles"],
                tilt_angles=data["tilt_angles"],
                timestamps=data["timestamps"],
                mount=Mount.from_dict(json.loads(str(data["mount"]))),
                labels=data["labels"] if "labels" in data else None,
                meta=meta,
                pose=pose,
            )


def _pose_from_v1_meta(meta: dict) -> Pose | None:
    """The pose a version-1 file kept in its metadata (an interlaced image's in its first pass), removed
    from it: ``meta["pose"]`` = [x, y, z, yaw] with ``meta["pose_fields"]`` naming them."""
    passes = [meta, *(meta.get("interlaced") or [])]
    found = None
    for part in passes:
        values, names = part.pop("pose", None), part.pop("pose_fields", ["x", "y", "z", "yaw"])
        if values is not None and found is None:
            found = Pose(**dict(zip(names, values, strict=True)))
    return found


# ------------------------------------------------------------------------------- range image → points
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
    if first.pose != second.pose:
        raise InputError(f"interlaced range images must be taken from the same pose, got {first.pose} and "
                         f"{second.pose}")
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
        pose=first.pose,
    )


def world_points(image: RangeImage, mount: Mount | None = None, *, return_labels: bool = False):
    """The valid samples as world-frame points: :func:`to_points` moved by the image's :class:`Pose`.

    Raises :class:`InputError` for an image without a pose (a hardware scan that no localisation placed).
    """
    if not isinstance(image, RangeImage):
        raise InputError(f"world_points needs a RangeImage, got {type(image).__name__}")
    if image.pose is None:
        raise InputError("this range image has no pose, so its points are in the base frame only; simulated "
                         "scans carry one, and a hardware scan needs RangeImage.pose set from localisation")
    out = to_points(image, mount, return_labels=return_labels)
    if return_labels:
        return image.pose.to_world(out[0]), out[1]
    return image.pose.to_world(out)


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


@dataclass(frozen=True)
class ScanPlan:
    """What a tilting scan covers: the shared request of every range source.

    Args:
        lines: tilt lines per image (the paper: 90 at 1°, or two interlaced images of 180).
        tilt_start_deg, tilt_end_deg: first and last tilt angle, degrees within −75 … +15 (inclusive ends).
        fov_deg, resolution_deg: an LMS200 variant (180/1, 180/0.5, 100/1, 100/0.5, 100/0.25).
        interlaced: take a second image offset by half a tilt step and merge the two.
        units: "mm" or "cm", the LMS200's range unit (quantisation).
    """

    lines: int = 90
    tilt_start_deg: float = TILT_MIN_DEG
    tilt_end_deg: float = TILT_MAX_DEG
    fov_deg: float = 100.0
    resolution_deg: float = 1.0
    interlaced: bool = False
    units: str = "mm"

    def __post_init__(self):
        if int(self.lines) != self.lines or self.lines < 1:
            raise InputError(f"a scan needs a positive whole number of lines, got {self.lines}")
        validate_tilt([self.tilt_start_deg, self.tilt_end_deg])
        validate_variant(self.fov_deg, self.resolution_deg)
        if self.units not in ("mm", "cm"):
            raise InputError(f"units must be 'mm' or 'cm', got {self.units!r}")

    @classmethod
    def paper_default(cls) -> ScanPlan:
        """90 lines over −75° … +15°, 100° at 1° (a 90 × 101 image)."""
        return cls()

    @classmethod
    def paper_interlaced(cls) -> ScanPlan:
        """The paper's main configuration: two interlaced 180-line images at 0.5° (180° field)."""
        return cls(lines=180, fov_deg=180.0, resolution_deg=0.5, interlaced=True)

    @property
    def tilt_step_deg(self) -> float:
        return 0.0 if self.lines == 1 else (self.tilt_end_deg - self.tilt_start_deg) / (self.lines - 1)

    def tilt_angles_deg(self, second_pass: bool = False) -> np.ndarray:
        """Tilt angle of each line; the interlaced second pass is offset by half a step (kept in range)."""
        angles = np.linspace(self.tilt_start_deg, self.tilt_end_deg, int(self.lines))
        if second_pass:
            angles = angles + self.tilt_step_deg / 2.0
            angles = np.clip(angles, TILT_MIN_DEG, TILT_MAX_DEG)
        return angles

    def beam_angles_deg(self) -> np.ndarray:
        return beam_angles_deg(self.fov_deg, self.resolution_deg)

    @property
    def line_period_s(self) -> float:
        """Mirror turns per line: 1 at 1°, 2 at 0.5°, 4 at 0.25° (the LMS200 interlaces its mirror turns)."""
        return MIRROR_TURN_S * {1.0: 1, 0.5: 2, 0.25: 4}[float(self.resolution_deg)]

    def to_dict(self) -> dict:
        return {
            "lines": int(self.lines), "tilt_start_deg": self.tilt_start_deg, "tilt_end_deg": self.tilt_end_deg,
            "fov_deg": self.fov_deg, "resolution_deg": self.resolution_deg, "interlaced": self.interlaced,
            "units": self.units,
        }


class LineSource(Protocol):
    """Something that measures one planar scan at a tilt angle: the simulator's ray caster, or what the
    LMS200 emulator answers with.

    ``measure_line`` returns ``(ranges, reasons, labels)``: ranges in metres (NaN where no echo), uint8
    :class:`Reason` codes, and int16 ground-truth class labels (−1 where unknown), each of shape (beams,).
    """

    def measure_line(self, tilt_rad: float, beam_angles_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                                   np.ndarray]: ...


class RangeSource(Protocol):
    """Anything that delivers a whole :class:`RangeImage` for a :class:`ScanPlan`: the hardware acquisition
    (``drivers.acquisition``), the emulated acquisition, or the simulator (``sim.lidar``)."""

    def scan(self, plan: ScanPlan) -> RangeImage: ...
