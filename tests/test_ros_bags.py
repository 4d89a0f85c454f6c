"""ROS bags in (terrain_rl.ros), without ROS: a simulated tilting scan recorded with rosbags' writers in every
storage and read back equal to the RangeImage, tilt from a numeric servo topic interpolated in time,
PointCloud2 layouts, the commands, and bad recordings named.

The bags are real files written by rosbags (rosbag2 sqlite3 and mcap, ROS 1); the reference is the simulated
RangeImage itself (its ranges rounded to LaserScan's float32), never what the reader returned before.
"""

import math
import shutil
import subprocess
import sys

import numpy as np
import pytest

from terrain_rl.decision import build_costmap
from terrain_rl.errors import FileFormatError, InputError
from terrain_rl.rangeimage import RangeImage, Reason, ScanPlan, to_points
from terrain_rl.ros import bag_info, read_point_clouds, read_tilting_scans, write_scan_bag
from terrain_rl.ros.bags import sweeps
from terrain_rl.sim.lidar import SimulatedLidar
from terrain_rl.sim.presets import generate_terrain

PLAN = ScanPlan(lines=24, tilt_start_deg=-45.0, tilt_end_deg=0.0, fov_deg=100.0, resolution_deg=1.0)
SCAN, TILT = "/scan", "/tilt/joint_states"


@pytest.fixture(scope="module")
def image():
    terrain = generate_terrain(3, size_m=16.0, preset="lunar")
    scanned = SimulatedLidar(terrain, pose=(0.0, 0.0, 0.0), seed=1).scan(PLAN)
    assert {Reason.OK, Reason.NO_ECHO} <= set(np.unique(scanned.reasons).tolist())
    return scanned


def as_float32(image) -> np.ndarray:
    return np.where(image.valid, image.ranges.astype(np.float32).astype(np.float64), np.nan)


@pytest.mark.parametrize("storage, name", [("sqlite3", "bag"), ("mcap", "bag"), ("ros1", "scan.bag")])
def test_a_recorded_tilting_scan_reads_back_as_its_range_image(tmp_path, image, storage, name):
    path = write_scan_bag([image], tmp_path / name, storage=storage)
    read = read_tilting_scans(path, SCAN, TILT)
    assert (read.scans, read.dropped_outside_tilt, len(read.images)) == (PLAN.lines, 0, 1)
    got = read.images[0]
    np.testing.assert_array_equal(got.ranges, as_float32(image))  # exactly LaserScan's float32 ranges
    np.testing.assert_array_equal(got.reasons, image.reasons)
    np.testing.assert_array_equal(got.tilt_angles, image.tilt_angles)
    np.testing.assert_allclose(got.beam_angles, image.beam_angles, rtol=0, atol=2e-7)  # float32 angle_min/step
    np.testing.assert_allclose(got.timestamps, image.timestamps, rtol=0, atol=1e-9)
    reference = RangeImage(as_float32(image), image.reasons, got.beam_angles, image.tilt_angles, image.timestamps)
    a = build_costmap(to_points(got), resolution=0.25)
    b = build_costmap(to_points(reference), resolution=0.25)
    np.testing.assert_array_equal(a.passable, b.passable)
    np.testing.assert_array_equal(a.cost, b.cost)


def test_sweeps_are_cut_where_the_tilt_turns(tmp_path, image):
    import dataclasses

    down = dataclasses.replace(image, ranges=image.ranges[::-1], reasons=image.reasons[::-1],
                               tilt_angles=image.tilt_angles[::-1], timestamps=image.timestamps)
    path = write_scan_bag([image, down], tmp_path / "bag")
    read = read_tilting_scans(path, SCAN, TILT)
    assert [im.shape[0] for im in read.images] == [PLAN.lines, PLAN.lines]
    np.testing.assert_array_equal(read.images[1].tilt_angles, image.tilt_angles[::-1])
    one = read_tilting_scans(path, SCAN, TILT, split=False)
    assert len(one.images) == 1 and one.images[0].shape[0] == 2 * PLAN.lines
    assert [(s.start, s.stop) for s in sweeps(np.array([0.0, 1, 2, 3, 2, 1, 0, 1]))] == [(0, 3), (3, 6), (6, 8)]


def _servo_bag(path, scans_ns, servo_ns, servo_deg, *, msgtype="std_msgs/msg/Float64"):
    """LaserScans at ``scans_ns`` and a numeric servo topic at its own times (no header: receive time)."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    t = store.types
    with Writer(path, version=9) as writer:
        scan_c = writer.add_connection(SCAN, "sensor_msgs/msg/LaserScan", typestore=store)
        servo_c = writer.add_connection("/servo", msgtype, typestore=store)
        for ns, value in zip(servo_ns, servo_deg, strict=True):
            cls = t[msgtype]
            writer.write(servo_c, int(ns), store.serialize_cdr(cls(data=int(value) if "Int" in msgtype else value),
                                                               msgtype))
        for k, ns in enumerate(scans_ns):
            header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=int(ns) // 10**9,
                                                                                    nanosec=int(ns) % 10**9),
                                              frame_id="laser")
            scan = t["sensor_msgs/msg/LaserScan"](header=header, angle_min=-0.5, angle_max=0.5, angle_increment=0.25,
                                                  time_increment=0.0, scan_time=0.0, range_min=0.1, range_max=8.0,
                                                  ranges=np.array([1.0, 2.0, np.inf, np.nan, 9.0], np.float32) + k,
                                                  intensities=np.zeros(0, np.float32))
            # received 7 ms after its stamp, as over a real link: the tilt belongs to the stamp
            writer.write(scan_c, int(ns) + 7_000_000, store.serialize_cdr(scan, "sensor_msgs/msg/LaserScan"))
    return path


def test_a_servo_in_degrees_is_interpolated_in_time_and_scans_outside_it_dropped(tmp_path):
    """A hobby servo reporting degrees with 90 = level, every 40 ms; scans every 30 ms, the first and the last
    two outside the servo's span. The servo sweeps linearly, so the interpolated tilt is known exactly."""
    t0 = 1_000_000_000_000
    servo_ns = t0 + np.arange(0, 11) * 40_000_000
    servo_deg = 90.0 - 3.0 * np.arange(0, 11)  # 90° … 60°: level, then 30° down
    scans_ns = t0 - 10_000_000 + np.arange(0, 16) * 30_000_000  # −10 ms … 440 ms
    path = _servo_bag(tmp_path / "bag", scans_ns, servo_ns, servo_deg)
    read = read_tilting_scans(path, SCAN, "/servo", tilt_offset_deg=-90.0)
    inside = (scans_ns >= servo_ns[0]) & (scans_ns <= servo_ns[-1])
    assert read.dropped_outside_tilt == int((~inside).sum()) == 3
    image = read.images[0]
    expected_deg = -3.0 * (scans_ns[inside] - t0) / 40_000_000
    np.testing.assert_allclose(np.degrees(image.tilt_angles), expected_deg, rtol=0, atol=1e-9)
    # the beams: 0 ahead → π/2; +inf no echo, NaN missing, beyond range_max out of range
    np.testing.assert_allclose(image.beam_angles, math.pi / 2 + np.array([-0.5, -0.25, 0.0, 0.25, 0.5]))
    assert image.reasons[0].tolist() == [Reason.OK, Reason.OK, Reason.NO_ECHO, Reason.MISSING, Reason.OUT_OF_RANGE]
    # Int32 counts with a scale: 10 counts a degree
    path = _servo_bag(tmp_path / "int", scans_ns, servo_ns, servo_deg * 10, msgtype="std_msgs/msg/Int32")
    scaled = read_tilting_scans(path, SCAN, "/servo", tilt_scale=0.1, tilt_offset_deg=-90.0).images[0]
    np.testing.assert_allclose(np.degrees(scaled.tilt_angles), expected_deg, rtol=0, atol=1e-9)


def test_a_range_of_zero_is_no_distance_even_where_range_min_is_zero():
    """Drivers publish 0 for no return; as a range it would put a point at the scanner (and a RangeImage refuses
    negative ranges)."""
    from terrain_rl.ros.bags import _lines

    ranges, reasons = _lines(np.array([[0.0, 1.0, -1.0, 8.5]], np.float32), np.array([0.0]), np.array([8.0]))
    assert reasons[0].tolist() == [Reason.OUT_OF_RANGE, Reason.OK, Reason.OUT_OF_RANGE, Reason.OUT_OF_RANGE]
    assert ranges[0, 1] == 1.0 and np.isnan(ranges[0, [0, 2, 3]]).all()


def _cloud_message(t, points, *, dtype="<f4", intensity=None, pad=0, height=1, row_pad=0, bigendian=False):
    field_type = {"<f4": 7, ">f4": 7, "<f8": 8, ">f8": 8, "<i2": 3}[dtype]
    size = np.dtype(dtype).itemsize
    fields = [t["sensor_msgs/msg/PointField"](name=n, offset=k * size, datatype=field_type, count=1)
              for k, n in enumerate("xyz")]
    names, formats, offsets = ["x", "y", "z"], [dtype] * 3, [0, size, 2 * size]
    step = 3 * size
    if intensity is not None:
        fields.append(t["sensor_msgs/msg/PointField"](name="intensity", offset=step + pad, datatype=7, count=1))
        names.append("intensity")
        formats.append(dtype[0] + "f4")
        offsets.append(step + pad)
        step += pad + 4
    step += pad
    record = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": step})
    width = len(points) // height
    rows = []
    for r in range(height):
        chunk = np.zeros(width, record)
        for k, n in enumerate("xyz"):
            chunk[n] = points[r * width:(r + 1) * width, k]
        if intensity is not None:
            chunk["intensity"] = intensity[r * width:(r + 1) * width]
        rows.append(chunk.tobytes() + b"\0" * row_pad)
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=5, nanosec=0), frame_id="lidar")
    return t["sensor_msgs/msg/PointCloud2"](header=header, height=height, width=width, fields=fields,
                                            is_bigendian=bigendian, point_step=step, row_step=width * step + row_pad,
                                            data=np.frombuffer(b"".join(rows), np.uint8), is_dense=True)


def test_point_clouds_of_any_layout_read_back(tmp_path):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    rng = np.random.default_rng(4)
    points = np.round(rng.uniform(-5, 5, (60, 3)), 3)
    intensity = rng.uniform(0, 100, 60).astype(np.float32)
    layouts = [dict(dtype="<f4", intensity=intensity), dict(dtype="<f8", pad=4, height=3, row_pad=8),
               dict(dtype=">f4", intensity=intensity, bigendian=True, pad=2)]
    with Writer(tmp_path / "bag", version=9) as writer:
        c = writer.add_connection("/points", "sensor_msgs/msg/PointCloud2", typestore=store)
        for k, layout in enumerate(layouts):
            writer.write(c, k + 1, store.serialize_cdr(_cloud_message(store.types, points, **layout),
                                                       "sensor_msgs/msg/PointCloud2"))
    clouds = read_point_clouds(tmp_path / "bag", "/points")
    assert len(clouds) == 3
    for (stamp, got, got_intensity), layout in zip(clouds, layouts, strict=True):
        assert stamp == 5 * 10**9
        np.testing.assert_array_equal(got, points.astype(np.dtype(layout["dtype"]).newbyteorder("=")))
        if layout.get("intensity") is None:
            assert got_intensity is None
        else:
            np.testing.assert_array_equal(got_intensity, intensity)


def test_bag_info_lists_topics_types_counts_and_spans(tmp_path, image):
    path = write_scan_bag([image], tmp_path / "bag", storage="mcap", start_ns=2 * 10**9)
    info = bag_info(path)
    by_topic = {t.topic: t for t in info.topics}
    assert by_topic[SCAN].msgtype == "sensor_msgs/msg/LaserScan" and by_topic[SCAN].count == PLAN.lines
    assert by_topic[TILT].msgtype == "sensor_msgs/msg/JointState"
    assert by_topic[SCAN].start_ns == 2 * 10**9
    assert by_topic[SCAN].end_ns == 2 * 10**9 + round(image.timestamps[-1] * 1e9)
    done = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "bag-info", str(path)], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0 and f"{SCAN}" in done.stdout and "sensor_msgs/msg/JointState" in done.stdout


def test_costmap_and_map_commands_read_a_bag(tmp_path, image):
    from terrain_rl.costmap import CostMap

    path = write_scan_bag([image], tmp_path / "bag")
    cli = [sys.executable, "-m", "terrain_rl.cli"]
    done = subprocess.run(cli + ["costmap", str(path), "--scan-topic", SCAN, "--tilt-topic", TILT, "-o",
                                 str(tmp_path / "c.npz"), "--resolution", "0.25", "--full-extent"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"{PLAN.lines} scans on {SCAN}" in done.stdout
    built = CostMap.load(tmp_path / "c.npz")
    assert built["certainty"].sum() == image.valid.sum()
    done = subprocess.run(cli + ["map", str(path), "--scan-topic", SCAN, "--tilt-topic", TILT, "--pose", "2,1,0,90",
                                 "-o", str(tmp_path / "w.npz"), "--resolution", "0.25"], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    world = CostMap.load(tmp_path / "w.npz")
    assert world["certainty"].sum() == image.valid.sum()
    done = subprocess.run(cli + ["map", str(path), "--scan-topic", SCAN, "--tilt-topic", TILT, "-o",
                                 str(tmp_path / "w2.npz")], capture_output=True, text=True, timeout=300)
    assert done.returncode == 2 and "--pose" in done.stderr


# ------------------------------------------------------------------------------ bad recordings
def test_a_missing_topic_lists_the_topics_and_a_wrong_type_names_its_type(tmp_path, image):
    path = write_scan_bag([image], tmp_path / "bag")
    with pytest.raises(InputError, match=r"no topic '/laser'.*/scan \(sensor_msgs/msg/LaserScan\)"):
        read_tilting_scans(path, "/laser", TILT)
    with pytest.raises(InputError, match=r"topic /scan is sensor_msgs/msg/LaserScan, not a tilt angle"):
        read_tilting_scans(path, SCAN, SCAN)
    with pytest.raises(InputError, match=r"no joint 'pan'"):
        read_tilting_scans(path, SCAN, TILT, tilt_joint="pan")
    with pytest.raises(InputError, match="not a point cloud"):
        read_point_clouds(path, SCAN)


def test_an_empty_bag_is_named(tmp_path):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    with Writer(tmp_path / "bag", version=9) as writer:
        writer.add_connection(SCAN, "sensor_msgs/msg/LaserScan", typestore=store)
        writer.add_connection(TILT, "sensor_msgs/msg/JointState", typestore=store)
    with pytest.raises(InputError, match="has no messages"):
        read_tilting_scans(tmp_path / "bag", SCAN, TILT)
    assert bag_info(tmp_path / "bag").messages == 0


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_a_torn_recording_is_named(tmp_path, image, storage):
    path = write_scan_bag([image], tmp_path / "bag", storage=storage)
    data = next(p for p in path.iterdir() if p.suffix in (".db3", ".mcap"))
    blob = data.read_bytes()
    data.write_bytes(blob[:len(blob) // 3])
    with pytest.raises(FileFormatError, match=str(path.name)):
        read_tilting_scans(path, SCAN, TILT)
    torn = tmp_path / "torn.mcap"
    if storage == "mcap":
        shutil.copy(data, torn)
        with pytest.raises(FileFormatError, match="torn.mcap"):
            bag_info(torn)


def test_a_path_that_is_not_a_bag_is_named(tmp_path):
    with pytest.raises(FileFormatError, match="no such bag"):
        bag_info(tmp_path / "missing")
    (tmp_path / "notes.bag").write_text("not a bag")
    with pytest.raises(FileFormatError, match="notes.bag"):
        bag_info(tmp_path / "notes.bag")
    # a file of another kind, a folder of other files: named as no bag, not as a torn recording to reindex
    (tmp_path / "scan.npz").write_bytes(b"PK\x05\x06" + bytes(18))
    with pytest.raises(FileFormatError, match=r"scan.npz: not a ROS bag \(a bag is a rosbag2 folder") as error:
        bag_info(tmp_path / "scan.npz")
    assert "reindex" not in str(error.value)
    (tmp_path / "folder").mkdir()
    (tmp_path / "folder" / "notes.txt").write_text("")
    with pytest.raises(FileFormatError, match="folder without metadata.yaml") as error:
        bag_info(tmp_path / "folder")
    assert "reindex" not in str(error.value)
    (tmp_path / "folder" / "run_0.mcap").write_bytes(b"")  # a recording whose metadata.yaml was lost
    with pytest.raises(FileFormatError, match=r"holds run_0.mcap: `ros2 bag reindex` rebuilds"):
        bag_info(tmp_path / "folder")


# ------------------------------------------------------------------------------ poses from /tf
def test_a_sweep_is_placed_by_the_bags_transforms(tmp_path):
    """The simulated scan's own pose goes into /tf; the sweep read back carries it, and `map BAG --tf-frames`
    fuses it where a map of the (float32) image at its true pose puts it."""
    from terrain_rl.costmap import CostMap
    from terrain_rl.mapping import TerrainMap

    terrain = generate_terrain(3, size_m=16.0, preset="lunar")
    posed = SimulatedLidar(terrain, pose=(2.0, -1.0, math.radians(30.0)), seed=1).scan(PLAN)
    for storage, name in (("sqlite3", "bag"), ("ros1", "scan.bag")):
        path = write_scan_bag([posed], tmp_path / storage / name, storage=storage)
        got = read_tilting_scans(path, SCAN, TILT, tf_frames=("odom", "base_link")).images[0].pose
        np.testing.assert_allclose(got.to_list(), posed.pose.to_list(), rtol=0, atol=1e-12)
    done = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "map", str(tmp_path / "sqlite3" / "bag"),
                           "--scan-topic", SCAN, "--tilt-topic", TILT, "--tf-frames", "odom,base_link",
                           "--bounds=-6,-8,10,8", "--resolution", "0.25", "-o", str(tmp_path / "w.npz")],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    world = CostMap.load(tmp_path / "w.npz")
    reference = TerrainMap(world.grid)
    reference.integrate_image(RangeImage(as_float32(posed), posed.reasons, posed.beam_angles.astype(np.float32)
                                         .astype(np.float64), posed.tilt_angles, posed.timestamps, pose=posed.pose))
    np.testing.assert_array_equal(world["certainty"], reference.count.reshape(world.grid.shape))


def _tf(t, parent, child, ns, xyz, yaw):
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                                      frame_id=parent)
    q = t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    v = t["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2])
    return t["tf2_msgs/msg/TFMessage"](transforms=[t["geometry_msgs/msg/TransformStamped"](
        header=header, child_frame_id=child, transform=t["geometry_msgs/msg/Transform"](translation=v, rotation=q))])


def test_a_chain_of_transforms_is_composed_and_interpolated(tmp_path, image):
    """map → odom static (10, 5) turned 90°; odom → base_link moving 1 m/s along x while turning 0 → 90° over
    1 s, published every 0.25 s. The sweep's pose at its middle line is the composition, known in closed form."""
    import dataclasses

    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    t = store.types
    path = write_scan_bag([dataclasses.replace(image, pose=None)], tmp_path / "scans", start_ns=10**9)
    # the transforms alone, in a bag of their own
    with Writer(tmp_path / "tf", version=9) as writer:
        static = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=store)
        moving = writer.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=store)
        writer.write(static, 1, store.serialize_cdr(_tf(t, "map", "odom", 1, (10.0, 5.0, 0.0), math.pi / 2),
                                                    "tf2_msgs/msg/TFMessage"))
        for k in range(5):
            ns = 10**9 + k * 250_000_000
            writer.write(moving, ns, store.serialize_cdr(_tf(t, "odom", "base_link", ns, (0.25 * k, 0.0, 0.0),
                                                             k * math.pi / 8), "tf2_msgs/msg/TFMessage"))
    from terrain_rl.rangeimage import Pose
    from terrain_rl.ros.bags import open_bag, read_transforms

    with open_bag(tmp_path / "tf") as reader:
        buffer = read_transforms(reader, tmp_path / "tf")
    for s in (0.1, 0.5, 0.8):
        pose = Pose.from_matrix(*buffer.lookup("map", "base_link", 10**9 + int(s * 1e9)))
        # odom frame: (s, 0) turned by s·90°; map frame: odom turned 90° → (−0, s) + (10, 5)
        assert pose.x == pytest.approx(10.0, abs=1e-9) and pose.y == pytest.approx(5.0 + s, abs=1e-9)
        assert pose.yaw == pytest.approx(math.pi / 2 + s * math.pi / 2, abs=1e-9)
    back = Pose.from_matrix(*buffer.lookup("base_link", "map", 10**9 + 500_000_000))  # walked backwards
    assert back.yaw == pytest.approx(-(math.pi / 2 + math.pi / 4), abs=1e-9)
    with pytest.raises(InputError, match="no chain of transforms from map to laser"):
        buffer.lookup("map", "laser", 10**9)
    with pytest.raises(InputError, match="known from"):
        buffer.lookup("map", "base_link", 3 * 10**9)
    read = read_tilting_scans(path, SCAN, TILT)
    assert read.images[0].pose is None and path.is_dir()
