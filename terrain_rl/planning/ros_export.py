"""A cost map out to the robot's tools: MCAP (Foxglove, ``ros2 bag play``) and rosbag2 (sqlite3) recordings.

What is written, on one timestamp, in the ``frame_id`` frame (default ``map``):

* ``/map`` — ``nav_msgs/msg/OccupancyGrid`` with Nav2's values (the same table as ``export --format occupancy``:
  −1 unknown, 0 … 100), row-major from cell (0, 0) at the grid's origin;
* ``/grid_map`` — ``grid_map_msgs/msg/GridMap`` (ROS 2) with every layer of the cost map (or ``layers``), NaN
  unknown. grid_map's convention: the map's pose is its centre, index (0, 0) is the cell of largest x and y, the
  matrix's rows run along −x and its columns along −y, and each layer is a column-major ``Float32MultiArray``
  (dims ``column_index``, ``row_index``);
* ``/plan`` — ``nav_msgs/msg/Path`` when a path is given (e.g. the rover's plan or track).

Messages are CDR, serialised by rosbags' ROS 2 Humble typestore with the GridMap definitions registered; the MCAP
file embeds every message definition (``ros2msg`` schemas) so Foxglove decodes it without ROS installed. The
MCAP file is written with the ``mcap`` library's writer; the rosbag2 folder with rosbags' writer. Both are the
``ros`` extra. Writes are atomic (a staged file or folder, renamed).
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .._atomic import atomic_file
from ..costmap import CostMap
from ..errors import InputError
from .costvalues import costmap_to_occupancy

ROS_FORMATS = ("mcap", "rosbag2")
TOPICS = {"occupancy": "/map", "grid_map": "/grid_map", "path": "/plan"}
OCCUPANCY_TYPE = "nav_msgs/msg/OccupancyGrid"
GRID_MAP_TYPE = "grid_map_msgs/msg/GridMap"
PATH_TYPE = "nav_msgs/msg/Path"

# grid_map_msgs (ROS 2, ANYbotics/grid_map): the definitions Foxglove and rosbag2 need, registered with rosbags
GRID_MAP_MSG = """std_msgs/Header header
grid_map_msgs/GridMapInfo info
string[] layers
string[] basic_layers
std_msgs/Float32MultiArray[] data
uint16 outer_start_index
uint16 inner_start_index
"""
GRID_MAP_INFO_MSG = """float64 resolution
float64 length_x
float64 length_y
geometry_msgs/Pose pose
"""


def _rosbags():
    try:
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    except ImportError as exc:
        raise InputError("MCAP and rosbag2 export need rosbags and mcap: pip install 'terrain-rl[ros]'") from exc
    return Stores, get_types_from_msg, get_typestore


def typestore():
    """rosbags' ROS 2 Humble typestore with grid_map_msgs registered."""
    stores, get_types_from_msg, get_typestore = _rosbags()
    store = get_typestore(stores.ROS2_HUMBLE)
    types = {}
    types.update(get_types_from_msg(GRID_MAP_INFO_MSG, "grid_map_msgs/msg/GridMapInfo"))
    types.update(get_types_from_msg(GRID_MAP_MSG, GRID_MAP_TYPE))
    store.register(types)
    return store


def _header(store, stamp_ns: int, frame_id: str):
    t = store.types
    return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=int(stamp_ns // 10**9),
                                                                          nanosec=int(stamp_ns % 10**9)),
                                    frame_id=frame_id)


def _pose(store, x: float, y: float, z: float = 0.0, yaw: float = 0.0):
    t = store.types
    return t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z)),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0)))


def occupancy_message(store, cost_map: CostMap, stamp_ns: int, frame_id: str = "map", inflation=None):
    """``nav_msgs/msg/OccupancyGrid`` of the cost map (Nav2's costmap → occupancy values)."""
    from .export import costmap_2d

    t = store.types
    g = cost_map.grid
    occupancy = costmap_to_occupancy(costmap_2d(cost_map, inflation)).astype(np.int8).reshape(-1)
    stamp = _header(store, stamp_ns, frame_id).stamp
    info = t["nav_msgs/msg/MapMetaData"](map_load_time=stamp, resolution=float(g.resolution), width=g.cols,
                                         height=g.rows, origin=_pose(store, g.origin[0], g.origin[1]))
    return t[OCCUPANCY_TYPE](header=_header(store, stamp_ns, frame_id), info=info, data=occupancy)


def grid_map_layer(values: np.ndarray) -> np.ndarray:
    """One layer in grid_map's order: its (x, y) matrix flipped on both axes (index (0, 0) at the largest x and
    y), column-major, which is our (rows = y, cols = x) array reversed on both axes and read row by row."""
    return np.ascontiguousarray(np.asarray(values, dtype=np.float32)[::-1, ::-1]).reshape(-1)


def grid_map_message(store, cost_map: CostMap, stamp_ns: int, frame_id: str = "map", layers=None):
    """``grid_map_msgs/msg/GridMap`` with the cost map's layers (all by default)."""
    t = store.types
    g = cost_map.grid
    names = list(cost_map.layers) if layers is None else list(layers)
    missing = [n for n in names if n not in cost_map.layers]
    if not names or missing:
        raise InputError(f"unknown layer(s) {missing or '(none given)'}; the map has {', '.join(cost_map.layers)}")
    length_x, length_y = g.cols * g.resolution, g.rows * g.resolution
    centre = (g.origin[0] + length_x / 2.0, g.origin[1] + length_y / 2.0)
    info = t["grid_map_msgs/msg/GridMapInfo"](resolution=float(g.resolution), length_x=length_x, length_y=length_y,
                                              pose=_pose(store, *centre))
    dim = t["std_msgs/msg/MultiArrayDimension"]
    # grid_map's matrix is (size_x, size_y) = (cols, rows), stored column-major
    layout = t["std_msgs/msg/MultiArrayLayout"](
        dim=[dim(label="column_index", size=g.rows, stride=g.rows * g.cols),
             dim(label="row_index", size=g.cols, stride=g.cols)], data_offset=0)
    data = [t["std_msgs/msg/Float32MultiArray"](layout=layout, data=grid_map_layer(cost_map[n])) for n in names]
    return t[GRID_MAP_TYPE](header=_header(store, stamp_ns, frame_id), info=info, layers=names, basic_layers=[],
                            data=data, outer_start_index=0, inner_start_index=0)


def path_message(store, path_xy, stamp_ns: int, frame_id: str = "map"):
    """``nav_msgs/msg/Path`` through the (N, 2) points, each pose facing the next point."""
    t = store.types
    xy = np.asarray(path_xy, dtype=float).reshape(-1, 2)
    if not len(xy) or not np.isfinite(xy).all():
        raise InputError("a path needs at least one finite (x, y) point")
    heading = np.arctan2(np.diff(xy[:, 1], append=xy[-1, 1]), np.diff(xy[:, 0], append=xy[-1, 0]))
    if len(xy) > 1:
        heading[-1] = heading[-2]
    poses = [t["geometry_msgs/msg/PoseStamped"](header=_header(store, stamp_ns, frame_id),
                                                pose=_pose(store, x, y, 0.0, yaw))
             for (x, y), yaw in zip(xy, heading, strict=True)]
    return t[PATH_TYPE](header=_header(store, stamp_ns, frame_id), poses=poses)


def map_messages(cost_map: CostMap, *, path_xy=None, frame_id: str = "map", stamp_ns: int = 0, layers=None,
                 inflation=None):
    """[(topic, type, message)] of one export, and the typestore that serialises them."""
    store = typestore()
    messages = [(TOPICS["occupancy"], OCCUPANCY_TYPE, occupancy_message(store, cost_map, stamp_ns, frame_id,
                                                                         inflation)),
                (TOPICS["grid_map"], GRID_MAP_TYPE, grid_map_message(store, cost_map, stamp_ns, frame_id, layers))]
    if path_xy is not None:
        messages.append((TOPICS["path"], PATH_TYPE, path_message(store, path_xy, stamp_ns, frame_id)))
    return messages, store


def save_ros_bag(cost_map: CostMap, path, fmt: str = "mcap", *, path_xy=None, frame_id: str = "map",
                 stamp_ns: int = 0, layers=None, inflation=None) -> Path:
    """Write the map (and ``path_xy``) as an MCAP file (``fmt="mcap"``, ``path`` ends in ``.mcap``) or a rosbag2
    sqlite3 folder (``fmt="rosbag2"``, ``path`` a new folder). Returns the path written."""
    if fmt not in ROS_FORMATS:
        raise InputError(f"ROS format must be one of {', '.join(ROS_FORMATS)}, got {fmt!r}")
    if not isinstance(frame_id, str) or not frame_id:
        raise InputError(f"frame_id must be a non-empty string, got {frame_id!r}")
    if int(stamp_ns) != stamp_ns or stamp_ns < 0:
        raise InputError(f"the stamp is whole nanoseconds ≥ 0, got {stamp_ns!r}")
    path = Path(path)
    if fmt == "mcap" and path.suffix.lower() != ".mcap":
        raise InputError(f"{path}: an MCAP recording is written as .mcap; name it …/{path.stem or 'map'}.mcap")
    if fmt == "rosbag2" and path.exists():
        raise InputError(f"{path} exists; a rosbag2 recording is a new folder (rosbag2 refuses to write into an "
                         "existing one): remove it or name another")
    messages, store = map_messages(cost_map, path_xy=path_xy, frame_id=frame_id, stamp_ns=int(stamp_ns),
                                   layers=layers, inflation=inflation)
    if fmt == "mcap":
        _write_mcap(path, messages, store, int(stamp_ns))
    else:
        _write_rosbag2(path, messages, store, int(stamp_ns))
    return path


def _write_mcap(path: Path, messages, store, stamp_ns: int) -> None:
    from mcap.writer import Writer

    with atomic_file(path) as handle:
        writer = Writer(handle)
        writer.start(profile="ros2", library="terrain_rl")
        schemas = {}
        for topic, msgtype, message in messages:
            if msgtype not in schemas:
                text, _ = store.generate_msgdef(msgtype, ros_version=2)
                schemas[msgtype] = writer.register_schema(name=msgtype, encoding="ros2msg", data=text.encode())
            channel = writer.register_channel(topic=topic, message_encoding="cdr", schema_id=schemas[msgtype])
            writer.add_message(channel, log_time=stamp_ns, data=bytes(store.serialize_cdr(message, msgtype)),
                               publish_time=stamp_ns)
        writer.finish()


def _write_rosbag2(path: Path, messages, store, stamp_ns: int) -> None:
    from rosbags.rosbag2 import Writer

    path.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}."))
    bag = staging / path.name
    try:
        with Writer(bag, version=9) as writer:
            for topic, msgtype, message in messages:
                connection = writer.add_connection(topic, msgtype, typestore=store)
                writer.write(connection, stamp_ns, store.serialize_cdr(message, msgtype))
        os.replace(bag, path)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
