"""Exports that planners load as they are: Nav2 map_server YAML + image, nav_msgs/OccupancyGrid, costmap_2d.

**Nav2 map_server** (checked against ``nav2_map_server/src/map_io.cpp``). A map is a YAML file with the keys
``image`` (a path, relative to the YAML's directory unless it starts with ``/``), ``mode`` (``trinary``,
``scale`` or ``raw``; optional, default trinary; compared in lower case), ``resolution`` (m/pixel),
``origin`` ([x, y, yaw] of the lower-left pixel, exactly three numbers), ``negate`` (an int, else a bool),
``occupied_thresh`` and ``free_thresh`` (all but ``mode`` required). The image's row 0 is the top of the map
(largest y), so OccupancyGrid cell (row r, col c) is image pixel (height − 1 − r, c). Loading a pixel
(GraphicsMagick, Q16 quanta ``q = 257 · v`` for 8-bit ``v``):

* ``shade`` = mean of R, G, B quanta / 65535 — in trinary mode, when the image has an alpha channel, the alpha
  (255 opaque) is averaged in as a fourth channel; ``p = 1 − shade``, or ``p = shade`` when ``negate``;
* trinary: ``p > occupied_thresh`` → 100, ``p < free_thresh`` → 0, otherwise −1;
* scale: any transparency (alpha < 255) → −1, ``p > occupied_thresh`` → 100, ``p < free_thresh`` → 0,
  otherwise ``rint((p − free_thresh) / (occupied_thresh − free_thresh) · 100)``. (Nav2's code scales by
  100; the ROS 1 map_server wiki and older docs say 99 — this module follows the code.);
* raw: ``round(shade · 255)`` if it is 0 … 100, else −1; ``negate`` and the thresholds do not apply.

Nav2's map_saver writes trinary as 0 (occupied), 254 (free), 205 (unknown), scale as grey
``(100 − occ) / 100`` with unknown transparent (an RGBA PNG), raw as the value itself with unknown 255.

**What this module writes.** The cost map's occupancy is Nav2's translation of its costmap_2d values
(:mod:`terrain_rl.planning.costvalues`): 0 … 98 for passable cells by cost, 99 for inscribed-inflated cells
(only with inflation), 100 lethal, −1 unknown. Then per mode:

* trinary: lethal → 0, unknown → 205, every other cell → 254 (the cost gradient is dropped; use scale or raw);
* scale: for every occupancy value the grey level closest to the linear ramp that Nav2's loader maps back to
  exactly that value under the YAML's thresholds (so the round trip is exact), unknown transparent;
* raw: the occupancy value as the grey level, unknown 255.

The thresholds default to ``occupied_thresh = 0.65`` and ``free_thresh = 0.196``, the values in Nav2's
example maps; 0.196 keeps map_saver's 205 (p = 0.19608) unknown, which map_saver's own default of 0.25 does
not. Thresholds under which a mode cannot round-trip raise :class:`InputError`.

**nav_msgs/OccupancyGrid**: an int8 array, row-major from cell (0, 0) (the lower-left, x fastest), with the
``info`` metadata (resolution, width, height, origin pose). **costmap_2d**: a uint8 array of the same layout.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from .._atomic import atomic_file, atomic_path, save_npz_atomic, write_bytes_atomic, write_text_atomic
from .._npz import CORRUPT_FILE_ERRORS, load_npz
from ..costmap import CostMap
from ..errors import FileFormatError, InputError
from .costvalues import costmap_to_occupancy, costmap_values
from .inflation import Inflation

MAP_MODES = ("trinary", "scale", "raw")
IMAGE_FORMATS = ("pgm", "png")
DEFAULT_OCCUPIED_THRESH = 0.65
DEFAULT_FREE_THRESH = 0.196

OCCUPANCY_FORMAT = "terrain_rl.occupancy_grid"
COSTMAP2D_FORMAT = "terrain_rl.costmap_2d"
EXPORT_VERSION = 1

_Q16_MAX = 65535.0


# --------------------------------------------------------------------------------------------------------------
# OccupancyGrid


@dataclass
class OccupancyGrid:
    """nav_msgs/OccupancyGrid: ``data`` int8 (height · width,), row-major from cell (0, 0), plus ``info``.

    ``origin`` is (x, y, yaw) of the lower-left corner of cell (0, 0), in metres and radians.
    """

    data: np.ndarray
    width: int
    height: int
    resolution: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frame_id: str = "map"

    def __post_init__(self):
        self.data = np.asarray(self.data, dtype=np.int8).reshape(-1)
        self.width, self.height = int(self.width), int(self.height)
        if self.data.size != self.width * self.height:
            raise InputError(f"occupancy data has {self.data.size} cells, width × height is "
                             f"{self.width} × {self.height}")
        self.origin = tuple(float(v) for v in self.origin)

    @property
    def array(self) -> np.ndarray:
        """(height, width) view; row 0 is the lowest y."""
        return self.data.reshape(self.height, self.width)

    def info(self) -> dict:
        """nav_msgs/MapMetaData as a dict (orientation as a quaternion about z)."""
        x, y, yaw = self.origin
        return {
            "resolution": self.resolution,
            "width": self.width,
            "height": self.height,
            "origin": {
                "position": {"x": x, "y": y, "z": 0.0},
                "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2.0), "w": math.cos(yaw / 2.0)},
            },
        }

    def save(self, path) -> Path:
        """Write ``data`` and ``info`` (plus ``frame_id``) as a pickle-free ``.npz``."""
        path = Path(path)
        meta = {"info": self.info(), "yaw": self.origin[2], "frame_id": self.frame_id}
        return save_npz_atomic(path, {"__format__": np.array(OCCUPANCY_FORMAT),
                                      "__version__": np.array(EXPORT_VERSION), "info": np.array(json.dumps(meta)),
                                      "data": self.data})

    @classmethod
    def load(cls, path) -> OccupancyGrid:
        data, meta = _load_export(path, OCCUPANCY_FORMAT)
        info = meta["info"]
        origin = (info["origin"]["position"]["x"], info["origin"]["position"]["y"], meta.get("yaw", 0.0))
        return cls(data, info["width"], info["height"], info["resolution"], origin, meta.get("frame_id", "map"))


def _load_export(path, expected: str):
    try:
        with load_npz(path) as archive:
            if "__format__" not in archive.files or str(archive["__format__"]) != expected:
                raise FileFormatError(f"{path}: not a {expected} file written by terrain_rl")
            if int(archive["__version__"]) > EXPORT_VERSION:
                raise FileFormatError(f"{path}: format version {int(archive['__version__'])} is newer than this "
                                      "terrain_rl reads; upgrade terrain_rl")
            return archive["data"], json.loads(str(archive["info"]))
    except FileFormatError:
        raise
    except FileNotFoundError as exc:
        raise FileFormatError(f"{path}: no such file") from exc
    except CORRUPT_FILE_ERRORS as exc:
        raise FileFormatError(f"{path}: corrupt or unreadable ({exc})") from exc


def costmap_2d(cost_map: CostMap, inflation: Inflation | None = None) -> np.ndarray:
    """The Nav2 costmap_2d uint8 array (grid shape, row 0 = lowest y), optionally inflated."""
    values = costmap_values(cost_map)
    if inflation is not None:
        if not isinstance(inflation, Inflation):
            raise InputError(f"inflation must be an Inflation or None, got {type(inflation).__name__}")
        values = inflation.apply(values, cost_map.grid.resolution)
    return values


def to_occupancy_grid(cost_map: CostMap, inflation: Inflation | None = None, frame_id: str = "map") -> OccupancyGrid:
    """The cost map as a nav_msgs/OccupancyGrid, through Nav2's costmap → occupancy table."""
    occupancy = costmap_to_occupancy(costmap_2d(cost_map, inflation))
    grid = cost_map.grid
    return OccupancyGrid(occupancy.reshape(-1), grid.cols, grid.rows, grid.resolution,
                         (grid.origin[0], grid.origin[1], 0.0), frame_id)


def save_costmap_2d(cost_map: CostMap, path, inflation: Inflation | None = None) -> Path:
    """Write the costmap_2d array (``data``, uint8, rows × cols) and its metadata as ``.npz``."""
    values = costmap_2d(cost_map, inflation)
    grid = cost_map.grid
    meta = {"grid": grid.to_dict(), "size_x": grid.cols, "size_y": grid.rows, "resolution": grid.resolution,
            "origin_x": grid.origin[0], "origin_y": grid.origin[1],
            "inflation": inflation.to_dict() if inflation is not None else None,
            "values": {"free": 0, "max_non_obstacle": 252, "inscribed": 253, "lethal": 254, "unknown": 255}}
    path = Path(path)
    return save_npz_atomic(path, {"__format__": np.array(COSTMAP2D_FORMAT), "__version__": np.array(EXPORT_VERSION),
                                  "info": np.array(json.dumps(meta)), "data": values})


def load_costmap_2d(path) -> tuple[np.ndarray, dict]:
    """Read :func:`save_costmap_2d`'s file: (uint8 array, metadata)."""
    data, meta = _load_export(path, COSTMAP2D_FORMAT)
    return np.asarray(data, dtype=np.uint8), meta


# --------------------------------------------------------------------------------------------------------------
# Nav2 map_server: the pixel rules


def _check_mode(mode) -> str:
    if not isinstance(mode, str) or mode.lower() not in MAP_MODES:
        raise InputError(f"map mode must be one of {', '.join(MAP_MODES)}, got {mode!r}")
    return mode.lower()


def nav2_pixel_values(rgb, alpha=None, *, mode: str = "trinary", negate: bool = False,
                      occupied_thresh: float = DEFAULT_OCCUPIED_THRESH,
                      free_thresh: float = DEFAULT_FREE_THRESH) -> np.ndarray:
    """Occupancy (int8) of image pixels by Nav2 map_server's rules, in image layout (row 0 = top).

    Args:
        rgb: (H, W, 3) or (H, W) 8-bit values (grey is replicated to R = G = B).
        alpha: (H, W) 8-bit alpha (255 opaque) when the image has an alpha channel, else ``None``.
    """
    mode = _check_mode(mode)
    quanta = np.asarray(rgb, dtype=np.float64) * 257.0  # 8-bit → GraphicsMagick Q16 quanta
    if quanta.ndim == 2:
        quanta = np.repeat(quanta[..., None], 3, axis=2)
    channels = [quanta[..., 0], quanta[..., 1], quanta[..., 2]]
    alpha_q = None if alpha is None else np.asarray(alpha, dtype=np.float64) * 257.0
    if mode == "trinary" and alpha_q is not None:
        channels.append(alpha_q)
    total = channels[0].copy()
    for channel in channels[1:]:
        total = total + channel
    shade = (total / len(channels)) / _Q16_MAX
    occ = shade if negate else 1.0 - shade
    out = np.empty(shade.shape, dtype=np.int8)
    if mode == "raw":
        level = np.floor(shade * 255 + 0.5)  # std::round, half away from zero, on non-negative values
        inside = (level >= 0) & (level <= 100)
        out[:] = -1
        out[inside] = level[inside].astype(np.int8)
        return out
    occupied = occupied_thresh < occ
    free = ~occupied & (occ < free_thresh)
    if mode == "trinary":
        out[:] = -1
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            ramp = np.rint((occ - free_thresh) / (occupied_thresh - free_thresh) * 100.0)
        # int8 conversion of out-of-range doubles is undefined in C++; the ramp stays in 0 … 100 whenever
        # free_thresh < occupied_thresh, and is clipped here otherwise.
        out[:] = np.clip(np.nan_to_num(ramp, nan=-1), -128, 127).astype(np.int8)
    out[occupied] = 100
    out[free] = 0
    if mode == "scale" and alpha_q is not None:
        out[alpha_q != 255 * 257.0] = -1
    return out


def _grey_table(mode, negate, occupied_thresh, free_thresh, with_alpha):
    """Occupancy of each opaque grey level 0 … 255 under the given rules."""
    levels = np.arange(256, dtype=np.float64).reshape(1, 256)
    alpha = np.full(levels.shape, 255.0) if with_alpha else None
    return nav2_pixel_values(levels, alpha, mode=mode, negate=negate, occupied_thresh=occupied_thresh,
                             free_thresh=free_thresh)[0]


def _grey_for_occupancy(mode, negate, occupied_thresh, free_thresh) -> np.ndarray:
    """For scale mode: the grey level for each occupancy 0 … 100 that Nav2 decodes back to it."""
    table = _grey_table(mode, negate, occupied_thresh, free_thresh, with_alpha=True).astype(np.int64)
    levels = np.arange(256)
    greys = np.empty(101, dtype=np.uint8)
    for value in range(101):
        candidates = levels[table == value]
        if candidates.size == 0:
            raise InputError(
                f"with occupied_thresh={occupied_thresh} and free_thresh={free_thresh} no 8-bit grey level "
                f"loads as occupancy {value} in scale mode; widen the thresholds (their gap must be ≥ 0.4)"
            )
        p = free_thresh + value / 100.0 * (occupied_thresh - free_thresh)
        ideal = 255.0 * (p if negate else 1.0 - p)
        greys[value] = candidates[np.argmin(np.abs(candidates - ideal))]
    return greys


def _check_thresholds(occupied_thresh, free_thresh):
    for name, value in (("occupied_thresh", occupied_thresh), ("free_thresh", free_thresh)):
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not 0.0 <= value <= 1.0:
            raise InputError(f"{name} must be a number in [0, 1], got {value!r}")
    if not free_thresh < occupied_thresh:
        raise InputError(f"free_thresh ({free_thresh}) must be below occupied_thresh ({occupied_thresh})")


def nav2_image(occupancy: np.ndarray, mode: str = "trinary", *, negate: bool = False,
               occupied_thresh: float = DEFAULT_OCCUPIED_THRESH,
               free_thresh: float = DEFAULT_FREE_THRESH) -> tuple[np.ndarray, np.ndarray | None]:
    """Image pixels for an occupancy array (rows = y upwards): (grey (H, W) uint8, alpha or ``None``), row 0
    at the top. See the module docstring for what each mode writes."""
    mode = _check_mode(mode)
    _check_thresholds(occupied_thresh, free_thresh)
    occ = np.asarray(occupancy, dtype=np.int16)[::-1]
    unknown = (occ < 0) | (occ > 100)
    alpha = None
    if mode == "trinary":
        table = _grey_table(mode, negate, occupied_thresh, free_thresh, with_alpha=False)
        occupied, free, unknown_grey = (255, 1, 50) if negate else (0, 254, 205)
        if table[occupied] != 100 or table[free] != 0 or table[unknown_grey] != -1:
            raise InputError(
                f"with occupied_thresh={occupied_thresh} and free_thresh={free_thresh} map_server would not read "
                "the trinary levels 0/254/205 back as occupied/free/unknown; use e.g. 0.65 and 0.196"
            )
        grey = np.full(occ.shape, free, dtype=np.uint8)
        grey[occ == 100] = occupied
        grey[unknown] = unknown_grey
    elif mode == "scale":
        greys = _grey_for_occupancy(mode, negate, occupied_thresh, free_thresh)
        grey = greys[np.clip(occ, 0, 100)]
        grey[unknown] = 128
        alpha = np.where(unknown, 0, 255).astype(np.uint8)
    else:
        grey = np.where(unknown, 255, np.clip(occ, 0, 100)).astype(np.uint8)
    return grey, alpha


def expected_occupancy(occupancy: np.ndarray, mode: str) -> np.ndarray:
    """What a Nav2 map of this module's export in ``mode`` holds: the occupancy itself for scale and raw,
    100 / 0 / −1 (lethal / other / unknown) for trinary."""
    mode = _check_mode(mode)
    occ = np.asarray(occupancy, dtype=np.int8)
    if mode != "trinary":
        return occ.copy()
    return np.where(occ == 100, 100, np.where(occ == -1, -1, 0)).astype(np.int8)


# --------------------------------------------------------------------------------------------------------------
# Image files


def write_pgm(path, grey: np.ndarray) -> None:
    """Binary 8-bit PGM (P5) to a path or a binary file object."""
    grey = np.ascontiguousarray(grey, dtype=np.uint8)
    height, width = grey.shape
    payload = f"P5\n{width} {height}\n255\n".encode("ascii") + grey.tobytes()
    if hasattr(path, "write"):
        path.write(payload)
        return
    write_bytes_atomic(path, payload)


def write_png(path, grey: np.ndarray, alpha: np.ndarray | None) -> None:
    """8-bit PNG to a path or a binary file object: grey, or RGBA with ``alpha`` (255 opaque)."""
    from PIL import Image

    if alpha is None:
        image = Image.fromarray(grey, mode="L")
    else:
        # RGBA, as map_saver does: GraphicsMagick may drop the alpha of a grey+alpha PNG.
        image = Image.fromarray(np.stack([grey, grey, grey, alpha], axis=-1), mode="RGBA")
    if hasattr(path, "write"):
        image.save(path, format="PNG")
        return
    with atomic_file(path) as handle:
        image.save(handle, format="PNG")


def read_image(path) -> tuple[np.ndarray, np.ndarray | None]:
    """(RGB (H, W, 3) 8-bit as float64, alpha (H, W) or ``None``) of a PGM/PNG/BMP image."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as image:
            image.load()
            mode = image.mode
            if mode in ("I;16", "I;16B", "I;16L", "I"):
                wide = np.asarray(image, dtype=np.float64)
                rgb = np.repeat((wide / 257.0)[..., None], 3, axis=2)
                return rgb, None
            has_alpha = mode in ("LA", "RGBA", "PA") or (mode == "P" and "transparency" in image.info)
            converted = image.convert("RGBA" if has_alpha else "RGB")
            array = np.asarray(converted, dtype=np.float64)
    except FileNotFoundError as exc:
        raise FileFormatError(f"{path}: no such image file") from exc
    except (UnidentifiedImageError, OSError, ValueError) as exc:
        raise FileFormatError(f"{path}: not a readable image ({exc})") from exc
    if has_alpha:
        return array[..., :3], array[..., 3]
    return array, None


# --------------------------------------------------------------------------------------------------------------
# Nav2 map_server: YAML


@dataclass(frozen=True)
class Nav2MapFiles:
    yaml_path: Path
    image_path: Path


@dataclass(frozen=True)
class MapYaml:
    """The parsed map_server YAML (``image`` resolved against the YAML's directory)."""

    image: str
    mode: str
    resolution: float
    origin: tuple[float, float, float]
    negate: bool
    occupied_thresh: float
    free_thresh: float


def save_nav2_map(cost_map: CostMap, path, *, mode: str = "trinary", image_format: str | None = None,
                  occupied_thresh: float = DEFAULT_OCCUPIED_THRESH, free_thresh: float = DEFAULT_FREE_THRESH,
                  negate: bool = False, inflation: Inflation | None = None) -> Nav2MapFiles:
    """Write ``path`` (``.yaml`` added if missing) and its image beside it, for Nav2's map_server.

    ``image_format`` defaults to PNG in scale mode (its unknown cells need alpha) and PGM otherwise.
    """
    mode = _check_mode(mode)
    image_format = _image_format(mode, image_format)
    yaml_path = Path(path)
    if yaml_path.suffix not in (".yaml", ".yml"):
        yaml_path = yaml_path.with_name(yaml_path.name + ".yaml")
    image_path = yaml_path.with_suffix("." + image_format)
    write_nav2_image(image_path, cost_map, mode=mode, image_format=image_format, negate=negate,
                     occupied_thresh=occupied_thresh, free_thresh=free_thresh, inflation=inflation)
    write_text_atomic(yaml_path, nav2_map_yaml(cost_map, image_path.name, mode=mode, negate=negate,
                                       occupied_thresh=occupied_thresh, free_thresh=free_thresh))
    return Nav2MapFiles(yaml_path, image_path)


def _image_format(mode: str, image_format: str | None) -> str:
    """The image format for a map mode: PNG by default in scale mode (its unknown cells need alpha), else PGM."""
    image_format = (image_format or ("png" if mode == "scale" else "pgm")).lower()
    if image_format not in IMAGE_FORMATS:
        raise InputError(f"image format must be one of {', '.join(IMAGE_FORMATS)}, got {image_format!r}")
    if mode == "scale" and image_format == "pgm":
        raise InputError("scale mode marks unknown cells with alpha, which PGM cannot hold; use png")
    return image_format


def write_nav2_image(file, cost_map: CostMap, *, mode: str = "trinary", image_format: str | None = None,
                     negate: bool = False, occupied_thresh: float = DEFAULT_OCCUPIED_THRESH,
                     free_thresh: float = DEFAULT_FREE_THRESH, inflation: Inflation | None = None) -> str:
    """Write the map_server image of ``cost_map`` to a path or a binary file object; returns its format
    (``image_format``, by default PNG in scale mode and PGM otherwise)."""
    mode = _check_mode(mode)
    image_format = _image_format(mode, image_format)
    occupancy = to_occupancy_grid(cost_map, inflation).array
    grey, alpha = nav2_image(occupancy, mode, negate=negate, occupied_thresh=occupied_thresh,
                             free_thresh=free_thresh)
    if image_format == "pgm":
        write_pgm(file, grey)
    else:
        write_png(file, grey, alpha)
    return image_format


def nav2_map_yaml(cost_map: CostMap, image: str, *, mode: str = "trinary", negate: bool = False,
                  occupied_thresh: float = DEFAULT_OCCUPIED_THRESH, free_thresh: float = DEFAULT_FREE_THRESH) -> str:
    """The map_server YAML of ``cost_map`` whose image is at ``image`` (relative to the YAML's folder)."""
    mode = _check_mode(mode)
    _check_thresholds(occupied_thresh, free_thresh)
    grid = cost_map.grid
    document = {
        "image": image,
        "mode": mode,
        "resolution": float(grid.resolution),
        "origin": [float(grid.origin[0]), float(grid.origin[1]), 0.0],
        "negate": int(bool(negate)),
        "occupied_thresh": float(occupied_thresh),
        "free_thresh": float(free_thresh),
    }
    return yaml.safe_dump(document, sort_keys=False, default_flow_style=None)


def _yaml_number(doc, key, path) -> float:
    if key not in doc:
        raise FileFormatError(f"{path}: the map YAML has no '{key}' (Nav2 requires it)")
    value = doc[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise FileFormatError(f"{path}: '{key}' must be a number, got {value!r}")
    return float(value)


def read_map_yaml(path) -> MapYaml:
    """Parse a map_server YAML with Nav2's rules (see the module docstring)."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except FileNotFoundError as exc:
        raise FileFormatError(f"{path}: no such map YAML") from exc
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise FileFormatError(f"{path}: not a readable YAML file ({exc})") from exc
    if not isinstance(doc, dict):
        raise FileFormatError(f"{path}: a map YAML must be a mapping of keys, got {type(doc).__name__}")
    image = doc.get("image")
    if image is None or isinstance(image, (list, dict)) or str(image) == "":
        raise FileFormatError(f"{path}: the map YAML needs a non-empty 'image'")
    image = str(image)
    if not image.startswith("/"):
        image = os.path.join(os.path.dirname(str(path)) or ".", image)
    resolution = _yaml_number(doc, "resolution", path)
    origin = doc.get("origin")
    if not isinstance(origin, list):
        raise FileFormatError(f"{path}: 'origin' must be a list [x, y, yaw], got {origin!r}")
    if len(origin) != 3:
        raise FileFormatError(f"{path}: value of the 'origin' tag should have 3 elements, not {len(origin)}")
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in origin):
        raise FileFormatError(f"{path}: 'origin' must hold three numbers, got {origin!r}")
    free_thresh = _yaml_number(doc, "free_thresh", path)
    occupied_thresh = _yaml_number(doc, "occupied_thresh", path)
    mode = doc.get("mode", "trinary")
    if not isinstance(mode, str) or mode.lower() not in MAP_MODES:
        raise FileFormatError(f"{path}: invalid map mode {mode!r}; Nav2 reads trinary, scale or raw")
    if "negate" not in doc:
        raise FileFormatError(f"{path}: the map YAML has no 'negate' (Nav2 requires it)")
    negate = doc["negate"]
    if not isinstance(negate, (int, bool)):  # yaml-cpp: as<int>, else as<bool>
        raise FileFormatError(f"{path}: 'negate' must be an integer or a boolean, got {negate!r}")
    return MapYaml(image, mode.lower(), resolution, tuple(float(v) for v in origin), bool(negate),
                   occupied_thresh, free_thresh)


def load_nav2_map(path) -> OccupancyGrid:
    """Load a map_server YAML and its image into an :class:`OccupancyGrid` exactly as Nav2's map_server."""
    meta = read_map_yaml(path)
    rgb, alpha = read_image(meta.image)
    values = nav2_pixel_values(rgb, alpha, mode=meta.mode, negate=meta.negate,
                               occupied_thresh=meta.occupied_thresh, free_thresh=meta.free_thresh)
    height, width = values.shape
    # Image row 0 is the top of the map; the grid's row 0 is the bottom.
    return OccupancyGrid(values[::-1].reshape(-1), width, height, meta.resolution, meta.origin)


# --------------------------------------------------------------------------------------------------------------
# One call per export format (the command line)

EXPORT_FORMATS = ("nav2", "occupancy", "costmap", "geotiff", "mcap", "rosbag2")


def check_export_name(name) -> str:
    """A file-name stem that stays inside the export folder: no separators, no ``..``, no leading dot."""
    if not isinstance(name, str) or not name.strip():
        raise InputError(f"the export name must be a non-empty file-name stem, got {name!r}")
    if "/" in name or "\\" in name or "\0" in name or name.startswith(".") or ".." in name:
        raise InputError(f"the export name {name!r} must be a plain file-name stem (no '/', '\\', '..' or leading "
                         "'.'): it names files inside the output folder; choose the folder with -o")
    return name


def export_costmap(cost_map: CostMap, directory, fmt: str, *, name: str = "map", mode: str = "trinary",
                   image_format: str | None = None, inflation: Inflation | None = None,
                   occupied_thresh: float = DEFAULT_OCCUPIED_THRESH,
                   free_thresh: float = DEFAULT_FREE_THRESH, cog: bool = False, layers=None, path_xy=None,
                   frame_id: str = "map") -> list[Path]:
    """Write one export format into ``directory`` (created if missing); returns the files written. For
    ``"geotiff"`` (:func:`save_geotiff`, with ``cog`` and ``layers``) ``directory`` may also name the ``.tif``
    file itself; for ``"mcap"`` the ``.mcap`` file, and for ``"rosbag2"`` it is the new bag folder
    (:func:`~terrain_rl.planning.ros_export.save_ros_bag`, with ``layers``, ``path_xy`` and ``frame_id``).

    Every option is checked before anything is created, so a refused export leaves no folder or file behind.
    ``name`` is a file-name stem: path separators, ``..`` and a leading dot are refused (it must not reach
    outside ``directory``).
    """
    if fmt not in EXPORT_FORMATS:
        raise InputError(f"export format must be one of {', '.join(EXPORT_FORMATS)}, got {fmt!r}")
    check_export_name(name)
    if fmt == "nav2":
        _image_format(_check_mode(mode), image_format)
        _check_thresholds(occupied_thresh, free_thresh)
    if inflation is not None and not isinstance(inflation, Inflation):
        raise InputError(f"inflation must be an Inflation or None, got {type(inflation).__name__}")
    directory = Path(directory)
    if fmt in ("mcap", "rosbag2"):
        from .ros_export import save_ros_bag

        target = directory / f"{name}.mcap" if fmt == "mcap" and directory.suffix.lower() != ".mcap" else directory
        return [save_ros_bag(cost_map, target, fmt, path_xy=path_xy, frame_id=frame_id, layers=layers,
                             inflation=inflation)]
    if fmt == "geotiff":
        if inflation is not None:
            raise InputError("a GeoTIFF carries the map's own layers; inflation applies to the planner formats")
        target = directory if directory.suffix.lower() in GEOTIFF_SUFFIXES else directory / f"{name}.tif"
        return [save_geotiff(cost_map, target, layers=layers, cog=cog)]
    if directory.exists() and not directory.is_dir():
        raise InputError(f"{directory} is a file; export writes into a folder (give a folder path with -o)")
    directory.mkdir(parents=True, exist_ok=True)
    if fmt == "nav2":
        files = save_nav2_map(cost_map, directory / f"{name}.yaml", mode=mode, image_format=image_format,
                              occupied_thresh=occupied_thresh, free_thresh=free_thresh, inflation=inflation)
        return [files.yaml_path, files.image_path]
    if fmt == "occupancy":
        grid = to_occupancy_grid(cost_map, inflation, frame_id=frame_id)
        npz = grid.save(directory / f"{name}_occupancy.npz")
        side = directory / f"{name}_occupancy.json"
        write_text_atomic(side, json.dumps({"info": grid.info(), "frame_id": grid.frame_id,
                                    "layout": "int8, row-major from cell (0, 0), x fastest; -1 unknown, 0..100",
                                    "data_file": npz.name}, indent=2))
        return [npz, side]
    npz = save_costmap_2d(cost_map, directory / f"{name}_costmap.npz", inflation)
    return [npz]


# ------------------------------------------------------------------------------------------------- GeoTIFF
GEOTIFF_SUFFIXES = (".tif", ".tiff")


def save_geotiff(cost_map: CostMap, path, *, layers=None, cog: bool = False) -> Path:
    """Write the cost map as a GeoTIFF through rasterio (the ``geo`` extra): one float32 band per layer, named
    by the layer (band descriptions), nodata NaN, north up (the grid's rows flipped), georeferenced in the CRS
    the map's input stated (``metadata["crs"]``: its WKT, else its EPSG code), in that CRS's own units; a map
    whose input named no CRS gets none. With ``cog``, a Cloud-Optimized GeoTIFF (GDAL's COG driver: tiled,
    with overviews). Written atomically."""
    try:
        import rasterio
        from rasterio import Affine
        from rasterio.crs import CRS
    except ImportError as exc:
        raise InputError("GeoTIFF export needs rasterio: pip install 'terrain-rl[geo]'") from exc
    path = Path(path)
    if path.suffix.lower() not in GEOTIFF_SUFFIXES:
        raise InputError(f"{path}: a GeoTIFF is written as .tif or .tiff; name it …/{path.stem or 'map'}.tif")
    names = list(cost_map.layers) if layers is None else list(layers)
    missing = [n for n in names if n not in cost_map.layers]
    if not names or missing:
        raise InputError(f"unknown layer(s) {missing or '(none given)'}; the map has {', '.join(cost_map.layers)}")
    crs_meta = cost_map.metadata.get("crs") or None
    crs, unit_m = None, 1.0
    if crs_meta:
        unit_m = float(crs_meta.get("horizontal_m") or 1.0)
        try:
            crs = CRS.from_wkt(crs_meta["wkt"]) if crs_meta.get("wkt") else CRS.from_epsg(int(crs_meta["epsg"]))
        except Exception as exc:  # rasterio's CRSError, from the map's own metadata
            raise InputError(f"the map's CRS metadata cannot be read by rasterio ({exc}); re-make the map from "
                             "its LAS input") from exc
    g = cost_map.grid
    x0, _, _, y1 = g.extent
    step = g.resolution / unit_m
    transform = Affine(step, 0.0, x0 / unit_m, 0.0, -step, y1 / unit_m)
    bands = np.stack([np.asarray(cost_map[n], dtype=np.float32)[::-1] for n in names])
    profile = {"driver": "GTiff", "width": g.cols, "height": g.rows, "count": len(names), "dtype": "float32",
               "nodata": float("nan"), "transform": transform, "crs": crs}
    with atomic_path(path) as temporary:
        target = temporary.with_name(temporary.stem + ".plain.tif") if cog else temporary
        try:
            with rasterio.open(target, "w", **profile) as dst:
                dst.write(bands)
                for k, name in enumerate(names, start=1):
                    dst.set_band_description(k, name)
                    dst.update_tags(k, layer=name, units=LAYER_UNITS.get(name, ""))
                dst.update_tags(source="terrain_rl", grid_origin=f"{g.origin[0]!r},{g.origin[1]!r}",
                                resolution_m=repr(g.resolution))
            if cog:
                from rasterio.shutil import copy as raster_copy

                raster_copy(target, temporary, driver="COG", overview_resampling="nearest")
        finally:
            if cog:
                target.unlink(missing_ok=True)
    return path


#: The units of the layers a GeoTIFF band is tagged with (the rest are unitless or classes).
LAYER_UNITS = {"elevation": "m", "elevation_std": "m", "max_height": "m", "upper_bound": "m", "continuity": "m",
               "step_plane": "m", "max_rise": "m", "roughness": "m^2", "surface_slope": "rad", "certainty": "points"}
