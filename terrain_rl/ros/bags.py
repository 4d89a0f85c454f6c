"""ROS 2 and ROS 1 recordings in, without ROS installed, through ``rosbags`` (the ``ros`` extra).

Formats: rosbag2 folders with sqlite3 or mcap storage, a plain ``.mcap`` file, and ROS 1 ``.bag`` files (rosbags'
``AnyReader``). What is read:

* **Tilting LIDAR scans**: ``sensor_msgs/LaserScan`` on ``scan_topic``, each message one tilt line, with the tilt
  angle from ``tilt_topic``, interpolated in time to each scan's header stamp:

  - ``sensor_msgs/JointState``: the position of joint ``tilt_joint`` (or its only joint), in **radians**;
  - ``std_msgs/Float32``, ``Float64`` or ``Int32``: a number in **degrees** after ``tilt_scale`` (e.g. servo
    counts to degrees), stamped by the recording's receive time (these messages have no header);

  then ``tilt = value · tilt_scale + tilt_offset_deg`` (radians for a joint, degrees for a number), positive
  up. A hobby servo that reports degrees with 90 = level is ``tilt_offset_deg=-90``. A scan outside the tilt
  topic's time span is dropped and counted. Lines are cut into sweeps where the tilt turns round, one
  :class:`~terrain_rl.rangeimage.RangeImage` per sweep (beam angles π/2 + the scan's angles: 0 ahead is π/2
  in the LMS200's frame, counter-clockwise positive; +inf ranges are no echo, NaN and values outside
  ``[range_min, range_max]`` are missing and out of range).
* **Poses** (optional): ``tf2_msgs/TFMessage`` on ``/tf`` and ``/tf_static``; with ``tf_frames=(world,
  base)`` each sweep gets the pose of ``base`` in ``world`` at its middle line's stamp (the chain of transforms
  between them composed, each interpolated in time: linear in translation, slerp in rotation). The rover is
  taken to stand still while it scans (the paper's stop-scan-go); a sweep whose pose moves more than
  :data:`MOVING_M` or :data:`MOVING_RAD` over its lines is counted in ``moving_sweeps``.
* **Point clouds**: ``sensor_msgs/PointCloud2``, x/y/z of any offsets and numeric types, plus ``intensity``
  where present, in the cloud's frame.
* :func:`bag_info`: every topic's type, message count and time span.

Errors name the file and the topic: a missing topic lists the topics there are, a topic of the wrong type says
its type and the types that would do, an empty or torn recording says so.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import FileFormatError, InputError
from ..rangeimage import Mount, Pose, RangeImage, Reason

SCAN_TYPE = "sensor_msgs/msg/LaserScan"
CLOUD_TYPE = "sensor_msgs/msg/PointCloud2"
JOINT_TYPE = "sensor_msgs/msg/JointState"
NUMBER_TYPES = ("std_msgs/msg/Float32", "std_msgs/msg/Float64", "std_msgs/msg/Int32")
TILT_TYPES = (JOINT_TYPE, *NUMBER_TYPES)
TF_TYPE = "tf2_msgs/msg/TFMessage"
TF_TOPICS = ("/tf", "/tf_static")
#: What a bag file's name ends with (a rosbag2 bag's folder aside).
BAG_SUFFIXES = (".mcap", ".db3", ".bag")
#: PointField datatypes (sensor_msgs/PointField) as numpy types.
POINT_FIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


def _anyreader():
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:
        raise InputError("reading ROS bags needs rosbags: pip install 'terrain-rl[ros]'") from exc
    return AnyReader, get_typestore(Stores.ROS2_HUMBLE)


@contextmanager
def open_bag(path):
    """rosbags' ``AnyReader`` on a rosbag2 folder, a ``.mcap`` or ``.db3`` file (its folder is the bag), or a
    ROS 1 ``.bag``; a missing, empty or torn recording is a :class:`FileFormatError` naming it."""
    any_reader, store = _anyreader()
    path = Path(path)
    if not path.exists():
        raise FileFormatError(f"{path}: no such bag (a rosbag2 folder, a .mcap or .db3 file, or a ROS 1 .bag)")
    kinds = "a bag is a rosbag2 folder (with its metadata.yaml), a .mcap or .db3 file, or a ROS 1 .bag"
    if path.is_file() and path.suffix.lower() not in BAG_SUFFIXES:
        raise FileFormatError(f"{path}: not a ROS bag ({kinds}); `terrain-rl costmap` and `map` read point clouds "
                              "and range images")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        recorded = sorted(p.name for p in path.iterdir() if p.suffix.lower() in (".mcap", ".db3"))
        raise FileFormatError(f"{path}: a folder without metadata.yaml, so not a rosbag2 bag ({kinds})" + (
            f"; it holds {', '.join(recorded)}: `ros2 bag reindex` rebuilds a lost metadata.yaml, or pass the "
            ".mcap file itself" if recorded else ""))
    if path.is_file() and path.suffix.lower() == ".db3":
        path = path.parent  # a sqlite3 bag is its folder, with metadata.yaml
    try:
        reader = any_reader([path], default_typestore=store)
        reader.open()
    except Exception as exc:  # rosbags raises its own error per format; name the file instead
        raise FileFormatError(f"{path}: not a readable ROS bag ({type(exc).__name__}: {exc}); a torn or "
                              "unfinished recording can be repaired with `ros2 bag reindex` or re-recorded") from exc
    try:
        yield reader
    finally:
        reader.close()


@dataclass(frozen=True)
class TopicInfo:
    topic: str
    msgtype: str
    count: int
    start_ns: int | None
    end_ns: int | None


@dataclass(frozen=True)
class BagInfo:
    path: str
    topics: tuple[TopicInfo, ...]
    start_ns: int | None
    end_ns: int | None

    @property
    def messages(self) -> int:
        return sum(t.count for t in self.topics)


def bag_info(path) -> BagInfo:
    """Every topic of a recording: type, message count and the time span of its messages (read from the
    messages' receive times)."""
    with open_bag(path) as reader:
        spans: dict[str, list] = {}
        for connection, stamp, _ in _messages(reader, reader.connections, path):
            span = spans.setdefault(connection.topic, [stamp, stamp, 0])
            span[0], span[1], span[2] = min(span[0], stamp), max(span[1], stamp), span[2] + 1
        topics = []
        for topic in sorted({c.topic for c in reader.connections}):
            types = sorted({c.msgtype for c in reader.connections if c.topic == topic})
            first, last, count = spans.get(topic, (None, None, 0))
            topics.append(TopicInfo(topic, ", ".join(types), count, first, last))
        starts = [t.start_ns for t in topics if t.start_ns is not None]
        ends = [t.end_ns for t in topics if t.end_ns is not None]
        return BagInfo(str(path), tuple(topics), min(starts) if starts else None, max(ends) if ends else None)


def _messages(reader, connections, path):
    try:
        yield from reader.messages(connections=connections)
    except Exception as exc:
        raise FileFormatError(f"{path}: the recording breaks off or is corrupt while reading it "
                              f"({type(exc).__name__}: {exc}); re-record it, or `ros2 bag reindex` a rosbag2 "
                              "folder") from exc


def _connections(reader, path, topic: str, types, role: str):
    found = [c for c in reader.connections if c.topic == topic]
    if not found:
        there = ", ".join(sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections})) or "none"
        raise InputError(f"{path}: no topic {topic!r} for the {role}; the bag has: {there}")
    wrong = sorted({c.msgtype for c in found if c.msgtype not in types})
    if wrong:
        raise InputError(f"{path}: topic {topic} is {', '.join(wrong)}, not a {role} ({' or '.join(types)})")
    return found


def _stamp_ns(message, received: int) -> int:
    header = getattr(message, "header", None)
    if header is None:
        return int(received)
    ns = int(header.stamp.sec) * 10**9 + int(header.stamp.nanosec)
    return ns if ns > 0 else int(received)  # an unstamped header (0) falls back to the receive time


def read_tilt(reader, path, topic: str, joint: str | None = None, scale: float = 1.0,
              offset_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(times in ns, tilt angles in radians) of the tilt topic, sorted by time."""
    connections = _connections(reader, path, topic, TILT_TYPES, "tilt angle")
    times, angles = [], []
    for connection, received, raw in _messages(reader, connections, path):
        message = reader.deserialize(raw, connection.msgtype)
        if connection.msgtype == JOINT_TYPE:
            names = list(message.name)
            if joint is None:
                if len(names) != 1:
                    raise InputError(f"{path}: {topic} carries joints {names}; name the tilt joint with "
                                     "--tilt-joint NAME")
                index = 0
            elif joint in names:
                index = names.index(joint)
            else:
                continue  # a JointState of other joints (publishers split them)
            angle = float(message.position[index]) * scale + math.radians(offset_deg)
        else:
            angle = math.radians(float(message.data) * scale + offset_deg)
        times.append(_stamp_ns(message, received))
        angles.append(angle)
    if not times:
        what = f"joint {joint!r}" if joint else "messages"
        raise InputError(f"{path}: the tilt topic {topic} has no {what}; the scans cannot be given a tilt")
    order = np.argsort(np.asarray(times), kind="stable")
    return np.asarray(times, dtype=np.int64)[order], np.asarray(angles, dtype=np.float64)[order]


@dataclass
class ScanRead:
    """What :func:`read_tilting_scans` found: one RangeImage per sweep and the counts behind it."""

    images: list = field(default_factory=list)
    scans: int = 0
    dropped_outside_tilt: int = 0
    moving_sweeps: int = 0
    seconds: float = 0.0


def _lines(ranges: np.ndarray, range_min: np.ndarray, range_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ranges NaN where not OK, reasons) of stacked LaserScan lines (float32 ranges, each line's limits)."""
    ranges = ranges.astype(np.float64)
    reasons = np.full(ranges.shape, Reason.OK, dtype=np.uint8)
    reasons[np.isnan(ranges)] = Reason.MISSING
    reasons[np.isposinf(ranges)] = Reason.NO_ECHO
    with np.errstate(invalid="ignore"):
        # a range of 0 or less is no distance (drivers publish 0 for no return even where range_min is 0)
        outside = np.isfinite(ranges) & ((ranges < range_min[:, None]) | (ranges > range_max[:, None])
                                         | (ranges <= 0.0))
    reasons[outside] = Reason.OUT_OF_RANGE
    ranges[reasons != Reason.OK] = np.nan
    return ranges, reasons


def sweeps(tilts: np.ndarray) -> list[slice]:
    """The runs of lines between turns of the tilt: a sweep starts at the line from which the tilt moves the
    new way (lines that do not move it stay with the sweep before)."""
    direction = np.sign(np.diff(np.asarray(tilts, dtype=float)))
    starts, current = [0], 0.0
    for k, d in enumerate(direction):
        if d == 0:
            continue
        if current and d != current:
            starts.append(k)
        current = d
    starts.append(len(tilts))
    return [slice(a, b) for a, b in zip(starts[:-1], starts[1:], strict=True) if b > a]


def read_tilting_scans(path, scan_topic: str, tilt_topic: str, *, tilt_joint: str | None = None,
                       tilt_scale: float = 1.0, tilt_offset_deg: float = 0.0, mount: Mount | None = None,
                       split: bool = True, tf_frames: tuple[str, str] | None = None) -> ScanRead:
    """The bag's tilting scans as RangeImages, one per sweep (``split``) or one for all lines; with
    ``tf_frames=(world, base)`` each with its pose from the bag's transforms."""
    import time

    for name, value in (("tilt_scale", tilt_scale), ("tilt_offset_deg", tilt_offset_deg)):
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise InputError(f"{name} must be a finite number, got {value!r}")
    began = time.perf_counter()
    with open_bag(path) as reader:
        connections = _connections(reader, path, scan_topic, (SCAN_TYPE,), "LaserScan scan line")
        tilt_times, tilt_angles = read_tilt(reader, path, tilt_topic, tilt_joint, tilt_scale, tilt_offset_deg)
        transforms = read_transforms(reader, path) if tf_frames is not None else None
        stamps, lines, limits, geometry = [], [], [], None
        count = 0
        for connection, received, raw in _messages(reader, connections, path):
            message = reader.deserialize(raw, connection.msgtype)
            count += 1
            these = (len(message.ranges), float(message.angle_min), float(message.angle_increment))
            if geometry is None:
                geometry = these
            elif these != geometry:
                raise InputError(f"{path}: scan {count} on {scan_topic} has {these[0]} beams from "
                                 f"{math.degrees(these[1]):.3f}° by {math.degrees(these[2]):.4f}°, the first had "
                                 f"{geometry[0]} from {math.degrees(geometry[1]):.3f}° by "
                                 f"{math.degrees(geometry[2]):.4f}°: a tilting image needs one beam layout")
            stamps.append(_stamp_ns(message, received))
            lines.append(message.ranges)
            limits.append((message.range_min, message.range_max))
    if not count:
        raise InputError(f"{path}: the scan topic {scan_topic} has no messages")
    stamps = np.asarray(stamps, dtype=np.int64)
    order = np.argsort(stamps, kind="stable")
    stamps = stamps[order]
    inside = (stamps >= tilt_times[0]) & (stamps <= tilt_times[-1])
    read = ScanRead(scans=count, dropped_outside_tilt=int((~inside).sum()))
    if not inside.any():
        raise InputError(f"{path}: none of the {count} scans on {scan_topic} lies within the tilt topic "
                         f"{tilt_topic}'s time span; check that both were recorded together")
    keep = order[inside]
    stamps = stamps[inside]
    limits = np.asarray(limits, dtype=np.float64)[keep]
    ranges, why = _lines(np.stack([np.asarray(lines[k], dtype=np.float32) for k in keep]), limits[:, 0],
                         limits[:, 1])
    # interpolated in time relative to the first tilt message, in float64 seconds (ns would lose nothing either)
    tilt = np.interp((stamps - tilt_times[0]) / 1e9, (tilt_times - tilt_times[0]) / 1e9, tilt_angles)
    beams, angle_min, increment = geometry
    beam_angles = math.pi / 2.0 + (np.float32(angle_min) + np.arange(beams, dtype=np.float32)
                                    * np.float32(increment)).astype(np.float64)
    for run in (sweeps(tilt) if split else [slice(0, len(tilt))]):
        t0 = int(stamps[run][0])
        pose = None
        if transforms is not None:
            lines_ns = stamps[run]
            pose = Pose.from_matrix(*transforms.lookup(*tf_frames, int(lines_ns[len(lines_ns) // 2])))
            first = Pose.from_matrix(*transforms.lookup(*tf_frames, int(lines_ns[0])))
            last = Pose.from_matrix(*transforms.lookup(*tf_frames, int(lines_ns[-1])))
            turned = abs(math.remainder(last.yaw - first.yaw, 2 * math.pi))
            if np.linalg.norm(last.position - first.position) > MOVING_M or turned > MOVING_RAD:
                read.moving_sweeps += 1
        read.images.append(RangeImage(ranges=ranges[run], reasons=why[run], beam_angles=beam_angles, pose=pose,
                                      tilt_angles=tilt[run], timestamps=(stamps[run] - t0) / 1e9,
                                      mount=mount or Mount(),
                                      meta={"source": f"ros bag {Path(path).name}", "scan_topic": scan_topic,
                                            "tilt_topic": tilt_topic, "start_ns": t0}))
    read.seconds = time.perf_counter() - began
    return read


# ------------------------------------------------------------------------------------------------ TF
#: How far (m, rad) a sweep's pose may move over its lines before it counts as scanned on the move.
MOVING_M, MOVING_RAD = 0.05, math.radians(2.0)


def _quaternion_matrix(q) -> np.ndarray:
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _slerp(q0, q1, u: float) -> np.ndarray:
    q0, q1 = q0 / np.linalg.norm(q0), q1 / np.linalg.norm(q1)
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = q0 + u * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = math.acos(dot)
    return (math.sin((1 - u) * theta) * q0 + math.sin(u * theta) * q1) / math.sin(theta)


class TransformBuffer:
    """The recording's transforms, by (parent, child) edge: times (ns), translations, quaternions (x, y, z, w);
    static ones hold at every time."""

    def __init__(self):
        self.edges: dict = {}
        self.static: set = set()
        self._sorted: dict = {}  # edge → (its times sorted, their order): sorted once, looked up per sweep

    def add(self, parent: str, child: str, stamp_ns: int, translation, quaternion, static: bool) -> None:
        self._sorted.pop((parent.lstrip("/"), child.lstrip("/")), None)
        entry = self.edges.setdefault((parent.lstrip("/"), child.lstrip("/")), ([], [], []))
        entry[0].append(int(stamp_ns))
        entry[1].append(np.asarray(translation, float))
        entry[2].append(np.asarray(quaternion, float))
        if static:
            self.static.add((parent.lstrip("/"), child.lstrip("/")))

    def _edge(self, parent, child, t_ns):
        times, translations, quaternions = self.edges[(parent, child)]
        if (parent, child) in self.static or len(times) == 1:
            return translations[-1], _quaternion_matrix(quaternions[-1])
        if (parent, child) not in self._sorted:
            order = np.argsort(times, kind="stable")
            self._sorted[(parent, child)] = (np.asarray(times)[order], order)
        times, order = self._sorted[(parent, child)]
        if t_ns < times[0] or t_ns > times[-1]:
            raise InputError(f"the transform {parent} → {child} is known from {times[0] / 1e9:.3f} s to "
                             f"{times[-1] / 1e9:.3f} s, not at {t_ns / 1e9:.3f} s")
        k = int(np.searchsorted(times, t_ns, side="right")) - 1
        k = min(max(k, 0), len(times) - 2)
        span = times[k + 1] - times[k]
        u = 0.0 if span == 0 else (t_ns - times[k]) / span
        a, b = order[k], order[k + 1]
        translation = (1 - u) * translations[a] + u * translations[b]
        return translation, _quaternion_matrix(_slerp(quaternions[a], quaternions[b], u))

    def chain(self, world: str, base: str) -> list:
        """The edges from ``world`` down to ``base`` (each (parent, child), maybe walked backwards)."""
        world, base = world.lstrip("/"), base.lstrip("/")
        links: dict = {}
        for parent, child in self.edges:
            links.setdefault(parent, []).append((child, (parent, child), False))
            links.setdefault(child, []).append((parent, (parent, child), True))
        queue, seen = [(world, [])], {world}
        while queue:
            frame, path = queue.pop(0)
            if frame == base:
                return path
            for nxt, edge, backwards in links.get(frame, []):
                if nxt not in seen:
                    seen.add(nxt)
                    queue.append((nxt, path + [(edge, backwards)]))
        frames = sorted({f for e in self.edges for f in e})
        raise InputError(f"no chain of transforms from {world} to {base} in /tf and /tf_static; the frames there "
                         f"are {', '.join(frames) or 'none'}")

    def lookup(self, world: str, base: str, t_ns: int) -> tuple[np.ndarray, np.ndarray]:
        """(R, t): a point p of ``base`` lies at R p + t in ``world`` at time ``t_ns``."""
        rotation, translation = np.eye(3), np.zeros(3)
        for (parent, child), backwards in self.chain(world, base):
            t, r = self._edge(parent, child, t_ns)
            if backwards:
                r, t = r.T, -r.T @ t
            translation = rotation @ t + translation
            rotation = rotation @ r
        return rotation, translation


def read_transforms(reader, path) -> TransformBuffer:
    """Every transform on /tf and /tf_static of an open bag."""
    buffer = TransformBuffer()
    connections = [c for c in reader.connections if c.topic in TF_TOPICS and c.msgtype == TF_TYPE]
    for connection, received, raw in _messages(reader, connections, path):
        message = reader.deserialize(raw, connection.msgtype)
        for transform in message.transforms:
            t, q = transform.transform.translation, transform.transform.rotation
            buffer.add(transform.header.frame_id, transform.child_frame_id, _stamp_ns(transform, received),
                       (t.x, t.y, t.z), (q.x, q.y, q.z, q.w), connection.topic == "/tf_static")
    return buffer


def cloud_points(message) -> tuple[np.ndarray, np.ndarray | None]:
    """(N, 3) float64 x, y, z (finite or not, as sent) and the intensity (or None) of a PointCloud2."""
    fields = {f.name: f for f in message.fields}
    missing = [n for n in ("x", "y", "z") if n not in fields]
    if missing:
        raise InputError(f"a PointCloud2 needs x, y and z fields; this one has {sorted(fields)}")
    order = ">" if message.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for name in ("x", "y", "z", "intensity"):
        if name not in fields:
            continue
        f = fields[name]
        if f.datatype not in POINT_FIELD_TYPES:
            raise InputError(f"PointCloud2 field {name} has datatype {f.datatype}, not one of sensor_msgs/PointField's "
                             "1 … 8")
        names.append(name)
        formats.append(order + POINT_FIELD_TYPES[f.datatype])
        offsets.append(int(f.offset))
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": int(message.point_step)})
    height, width = int(message.height), int(message.width)
    data = np.asarray(message.data, dtype=np.uint8)
    need = height * int(message.row_step)
    if data.size < need or int(message.row_step) < width * int(message.point_step):
        raise InputError(f"a PointCloud2 of {height} × {width} points of {message.point_step} bytes (rows of "
                         f"{message.row_step}) has only {data.size} bytes of data")
    rows = data[:need].reshape(height, int(message.row_step))[:, :width * int(message.point_step)]
    records = np.ascontiguousarray(rows).view(dtype).reshape(-1)
    points = np.stack([records[n].astype(np.float64) for n in ("x", "y", "z")], axis=1)
    intensity = records["intensity"].astype(np.float64) if "intensity" in names else None
    return points, intensity


def read_point_clouds(path, topic: str) -> list[tuple[int, np.ndarray, np.ndarray | None]]:
    """[(stamp ns, points, intensity or None)] of every PointCloud2 on ``topic``."""
    out = []
    with open_bag(path) as reader:
        connections = _connections(reader, path, topic, (CLOUD_TYPE,), "point cloud")
        for connection, received, raw in _messages(reader, connections, path):
            message = reader.deserialize(raw, connection.msgtype)
            points, intensity = cloud_points(message)
            out.append((_stamp_ns(message, received), points, intensity))
    if not out:
        raise InputError(f"{path}: the point-cloud topic {topic} has no messages")
    return out


# ------------------------------------------------------------------------------------------------ writing
BAG_STORAGES = ("sqlite3", "mcap", "ros1")
LMS200_RANGE_MAX = 8.183


def write_scan_bag(images, path, *, storage: str = "sqlite3", scan_topic: str = "/scan",
                   tilt_topic: str = "/tilt/joint_states", joint: str = "tilt", frame_id: str = "laser",
                   start_ns: int = 1_700_000_000_000_000_000, tf_frames: tuple[str, str] = ("odom", "base_link"),
                   ) -> Path:
    """Record RangeImages as a bag the way a rover's drivers would publish them: each tilt line a
    ``sensor_msgs/LaserScan`` (no echo as +inf, out of range beyond ``range_max`` — the image's longest
    range —, other invalid samples NaN), and its tilt a ``JointState``
    of ``joint`` on the same stamp. ``storage``: rosbag2 ``sqlite3`` or ``mcap`` (a new folder), or ``ros1`` (a
    ``.bag`` file). Lines follow each other by the images' own timestamps, images one after another. An image
    with a pose also gets it on ``/tf`` at every line, as ``tf_frames`` (world, base)."""
    if storage not in BAG_STORAGES:
        raise InputError(f"storage must be one of {', '.join(BAG_STORAGES)}, got {storage!r}")
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if path.exists():
        raise InputError(f"{path} exists; a bag is written as a new folder or file")
    path.parent.mkdir(parents=True, exist_ok=True)
    ros1 = storage == "ros1"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if TF_TYPE not in store.fielddefs:  # rosbags' ROS 1 store leaves tf2_msgs out
        from rosbags.typesys import get_types_from_msg

        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF_TYPE))
    t = store.types
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr

    def header(ns, seq):
        stamp = t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        if ros1:
            return t["std_msgs/msg/Header"](seq=seq, stamp=stamp, frame_id=frame_id)
        return t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)

    if ros1:
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP if storage == "mcap" else
                        StoragePlugin.SQLITE3)
    clock = int(start_ns)
    with writer:
        scans = writer.add_connection(scan_topic, SCAN_TYPE, typestore=store)
        tilts = writer.add_connection(tilt_topic, JOINT_TYPE, typestore=store)
        tf = writer.add_connection("/tf", TF_TYPE, typestore=store) if any(i.pose is not None for i in images) \
            else None
        seq = 0
        for image in images:
            angles = np.asarray(image.beam_angles) - math.pi / 2.0
            increment = float(angles[1] - angles[0]) if len(angles) > 1 else 0.0
            base = clock
            range_max = float(np.nanmax(image.ranges)) if image.valid.any() else LMS200_RANGE_MAX
            for k in range(image.shape[0]):
                ns = base + int(round(float(image.timestamps[k]) * 1e9))
                ranges = image.ranges[k].astype(np.float32)
                ranges[image.reasons[k] == Reason.NO_ECHO] = np.inf
                ranges[image.reasons[k] == Reason.OUT_OF_RANGE] = 2.0 * range_max + 1.0
                scan = t[SCAN_TYPE](header=header(ns, seq), angle_min=float(angles[0]), angle_max=float(angles[-1]),
                                    angle_increment=increment, time_increment=0.0, scan_time=0.0, range_min=0.0,
                                    range_max=range_max, ranges=ranges, intensities=np.zeros(0, np.float32))
                joint_state = t[JOINT_TYPE](header=header(ns, seq), name=[joint],
                                            position=np.array([image.tilt_angles[k]], dtype=np.float64),
                                            velocity=np.zeros(0), effort=np.zeros(0))
                writer.write(scans, ns, serialize(scan, SCAN_TYPE))
                writer.write(tilts, ns, serialize(joint_state, JOINT_TYPE))
                if tf is not None and image.pose is not None:
                    writer.write(tf, ns, serialize(_tf_message(t, header(ns, seq), tf_frames, image.pose), TF_TYPE))
                seq += 1
                clock = ns + 1
    return path


def _tf_message(types, header, frames, pose: Pose):
    """A TFMessage of one transform ``frames[0]`` → ``frames[1]`` at ``pose`` (header restamped to the parent)."""
    cr, sr = math.cos(pose.roll / 2), math.sin(pose.roll / 2)
    cp, sp = math.cos(pose.pitch / 2), math.sin(pose.pitch / 2)
    cy, sy = math.cos(pose.yaw / 2), math.sin(pose.yaw / 2)
    quaternion = types["geometry_msgs/msg/Quaternion"](x=sr * cp * cy - cr * sp * sy, y=cr * sp * cy + sr * cp * sy,
                                                       z=cr * cp * sy - sr * sp * cy, w=cr * cp * cy + sr * sp * sy)
    fields = {name: getattr(header, name) for name in ("seq", "stamp") if hasattr(header, name)}
    parent = types["std_msgs/msg/Header"](**fields, frame_id=frames[0])
    transform = types["geometry_msgs/msg/TransformStamped"](
        header=parent, child_frame_id=frames[1],
        transform=types["geometry_msgs/msg/Transform"](
            translation=types["geometry_msgs/msg/Vector3"](x=pose.x, y=pose.y, z=pose.z), rotation=quaternion))
    return types[TF_TYPE](transforms=[transform])
