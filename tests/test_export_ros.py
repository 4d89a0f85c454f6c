"""MCAP and rosbag2 export (``terrain-rl export --format mcap|rosbag2``), read back by independent readers: the
``mcap`` reader with the ``mcap_ros2`` decoder, rosbags' CDR decoder, and rosbags' bag reader.

The map's cells all hold different values, so a transposed or flipped layer cannot pass; the GridMap layers are
checked by position (each cell's centre looked up in grid_map's own index convention), not by repeating the
writer's flips.
"""

import subprocess
import sys

import numpy as np
import pytest

from terrain_rl.costmap import CostMap
from terrain_rl.errors import InputError
from terrain_rl.grid import GridSpec
from terrain_rl.planning.export import to_occupancy_grid
from terrain_rl.planning.ros_export import save_ros_bag, typestore

GRID = GridSpec(origin=(512000.25, 4100000.5), resolution=0.5, shape=(6, 9))  # rows ≠ cols: a transpose shows


def distinct_map() -> CostMap:
    rows, cols = GRID.shape
    elevation = (np.arange(rows * cols, dtype=np.float32).reshape(rows, cols) * 0.01).astype(np.float32)
    cost = np.linspace(0, 1, rows * cols, dtype=np.float32).reshape(rows, cols)
    passable = np.ones((rows, cols), np.float32)
    passable[1, 7] = 0.0
    cost[1, 7] = 1.0
    passable[4, 2] = np.nan
    cost[4, 2] = np.nan
    elevation[4, 2] = np.nan
    return CostMap(GRID, {"elevation": elevation, "cost": cost, "passable": passable}, {"method": "test"})


def mcap_messages(path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = {}
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            out[channel.topic] = (schema.name, schema.encoding, message, decoded)
    return out


def grid_map_value(message, layer: str, x: float, y: float) -> float:
    """The value grid_map's convention puts at (x, y): index (0, 0) at the largest x and y, i along −x, j along
    −y, column-major storage (element (i, j) at i + j · size_x)."""
    info = message.info
    res = info.resolution
    size_x, size_y = round(info.length_x / res), round(info.length_y / res)
    top_x = info.pose.position.x + info.length_x / 2.0
    top_y = info.pose.position.y + info.length_y / 2.0
    i, j = int((top_x - x) // res), int((top_y - y) // res)
    assert 0 <= i < size_x and 0 <= j < size_y
    k = message.layers.index(layer)
    return float(message.data[k].data[i + j * size_x])


def check_grid_map(message, cost_map):
    assert list(message.layers) == list(cost_map.layers)
    assert message.info.resolution == GRID.resolution
    assert (message.info.length_x, message.info.length_y) == (GRID.cols * 0.5, GRID.rows * 0.5)
    dims = message.data[0].layout.dim
    assert [d.label for d in dims] == ["column_index", "row_index"]
    xs, ys = GRID.cell_centers()
    for name in cost_map.layers:
        for r in range(GRID.rows):
            for c in range(GRID.cols):
                want = float(cost_map[name][r, c])
                got = grid_map_value(message, name, xs[c], ys[r])
                assert got == want or (np.isnan(got) and np.isnan(want)), (name, r, c, got, want)


def check_occupancy(message, cost_map):
    assert (message.info.width, message.info.height) == (GRID.cols, GRID.rows)
    assert message.info.resolution == pytest.approx(GRID.resolution)
    assert (message.info.origin.position.x, message.info.origin.position.y) == GRID.origin
    np.testing.assert_array_equal(np.asarray(message.data, dtype=np.int8), to_occupancy_grid(cost_map).data)
    grid = np.asarray(message.data, dtype=np.int8).reshape(GRID.rows, GRID.cols)
    assert grid[1, 7] == 100 and grid[4, 2] == -1 and grid[0, 0] == 0  # row-major from cell (0, 0)


def test_mcap_reads_back_with_the_mcap_ros2_decoder(tmp_path):
    cost_map = distinct_map()
    path_xy = np.array([[GRID.origin[0] + 0.3, GRID.origin[1] + 0.3], [GRID.origin[0] + 2.0, GRID.origin[1] + 1.0]])
    save_ros_bag(cost_map, tmp_path / "map.mcap", path_xy=path_xy, stamp_ns=1_700_000_000_123_456_789)
    messages = mcap_messages(tmp_path / "map.mcap")
    assert {t: m[0] for t, m in messages.items()} == {"/map": "nav_msgs/msg/OccupancyGrid",
                                                       "/grid_map": "grid_map_msgs/msg/GridMap",
                                                       "/plan": "nav_msgs/msg/Path"}
    assert all(m[1] == "ros2msg" for m in messages.values())  # definitions embedded: Foxglove decodes them
    check_occupancy(messages["/map"][3], cost_map)
    check_grid_map(messages["/grid_map"][3], cost_map)
    plan = messages["/plan"][3]
    got = np.array([[p.pose.position.x, p.pose.position.y] for p in plan.poses])
    np.testing.assert_array_equal(got, path_xy)
    stamp = messages["/map"][3].header.stamp
    assert (stamp.sec, stamp.nanosec) == (1_700_000_000, 123_456_789)
    assert messages["/map"][2].log_time == 1_700_000_000_123_456_789


def test_mcap_payloads_decode_with_rosbags_too(tmp_path):
    from mcap.reader import make_reader

    cost_map = distinct_map()
    save_ros_bag(cost_map, tmp_path / "map.mcap")
    store = typestore()
    with open(tmp_path / "map.mcap", "rb") as handle:
        for schema, _, message in make_reader(handle).iter_messages():
            decoded = store.deserialize_cdr(message.data, schema.name)
            if schema.name.endswith("GridMap"):
                check_grid_map(decoded, cost_map)
            else:
                check_occupancy(decoded, cost_map)


def test_rosbag2_sqlite_reads_back_with_rosbags(tmp_path):
    from rosbags.highlevel import AnyReader

    cost_map = distinct_map()
    bag = save_ros_bag(cost_map, tmp_path / "bag", "rosbag2", frame_id="odom")
    assert (bag / "metadata.yaml").is_file() and list(bag.glob("*.db3"))
    with AnyReader([bag], default_typestore=typestore()) as reader:
        seen = {}
        for connection, _, raw in reader.messages():
            seen[connection.topic] = reader.deserialize(raw, connection.msgtype)
    assert set(seen) == {"/map", "/grid_map"}
    check_occupancy(seen["/map"], cost_map)
    check_grid_map(seen["/grid_map"], cost_map)
    assert seen["/map"].header.frame_id == "odom"


def test_the_command_adds_the_planned_path(tmp_path):
    rng = np.random.default_rng(0)
    cloud = np.column_stack([rng.uniform(0, 6, (6000, 2)), rng.normal(0, 0.005, 6000)])
    np.save(tmp_path / "flat.npy", cloud)
    cli = [sys.executable, "-m", "terrain_rl.cli"]
    assert subprocess.run(cli + ["costmap", str(tmp_path / "flat.npy"), "-o", str(tmp_path / "m.npz"), "--resolution",
                                 "0.5", "--normalization", "fixed"],
                          capture_output=True).returncode == 0
    done = subprocess.run(cli + ["export", str(tmp_path / "m.npz"), "--format", "mcap", "-o", str(tmp_path / "o.mcap"),
                                 "--start", "1,1", "--goal", "5,5", "--layers", "elevation,cost"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    messages = mcap_messages(tmp_path / "o.mcap")
    poses = messages["/plan"][3].poses
    half_diagonal = 0.5 * np.sqrt(0.5) + 1e-9  # the path runs from the start's cell centre to the goal's
    assert np.hypot(poses[0].pose.position.x - 1, poses[0].pose.position.y - 1) <= half_diagonal
    assert np.hypot(poses[-1].pose.position.x - 5, poses[-1].pose.position.y - 5) <= half_diagonal
    assert list(messages["/grid_map"][3].layers) == ["elevation", "cost"]
    # off the diagonal the grid path is a diagonal leg and a straight one; --smooth makes it the line
    for flags, straight in (([], False), (["--smooth"], True)):
        done = subprocess.run(cli + ["export", str(tmp_path / "m.npz"), "--format", "mcap", "-o",
                                     str(tmp_path / "s.mcap"), "--start", "1,1", "--goal", "5,2.6", *flags],
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        poses = mcap_messages(tmp_path / "s.mcap")["/plan"][3].poses
        xy = np.array([(q.pose.position.x, q.pose.position.y) for q in poses])
        along = (xy[-1] - xy[0]) / np.hypot(*(xy[-1] - xy[0]))
        off_line = np.abs((xy - xy[0]) @ np.array([-along[1], along[0]]))
        assert (off_line.max() < 1e-9) == straight, off_line.max()


@pytest.mark.parametrize("extra, message", [
    (["--format", "mcap", "--cog"], "--cog"),
    (["--format", "nav2", "--start", "1,1", "--goal", "2,2"], "--start"),
    (["--format", "mcap", "--start", "1,1"], "both"),
    (["--format", "mcap", "--smooth"], "--smooth shapes the planned path"),
])
def test_the_command_refuses_options_that_do_not_apply(tmp_path, extra, message):
    distinct_map().save(tmp_path / "m.npz")
    done = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "export", str(tmp_path / "m.npz"), "-o",
                           str(tmp_path / "out"), *extra], capture_output=True, text=True, timeout=300)
    assert done.returncode == 2 and message in done.stderr
    assert not (tmp_path / "out").exists()


def test_bad_requests_leave_nothing_behind(tmp_path, monkeypatch):
    cost_map = distinct_map()
    with pytest.raises(InputError, match=r"\.mcap"):
        save_ros_bag(cost_map, tmp_path / "map.bag")
    (tmp_path / "bag").mkdir()
    with pytest.raises(InputError, match="new folder"):
        save_ros_bag(cost_map, tmp_path / "bag", "rosbag2")
    with pytest.raises(InputError, match="unknown layer"):
        save_ros_bag(cost_map, tmp_path / "m.mcap", layers=["slope"])
    # a failure while writing leaves neither a partial MCAP file nor a staged bag folder
    from rosbags.typesys.store import Typestore

    def broken(self, message, typename):
        raise OSError("disk full")

    monkeypatch.setattr(Typestore, "serialize_cdr", broken)
    with pytest.raises(OSError):
        save_ros_bag(cost_map, tmp_path / "m.mcap")
    with pytest.raises(OSError):
        save_ros_bag(cost_map, tmp_path / "new_bag", "rosbag2")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]


def test_the_ros_extra_is_named_when_missing(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_rosbags(name, *args, **kwargs):
        if name.startswith("rosbags"):
            raise ImportError(name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_rosbags)
    with pytest.raises(InputError, match=r"terrain-rl\[ros\]"):
        typestore()



def test_the_rosbag2_database_decodes_without_rosbags(tmp_path):
    """A second, independent reader: Python's sqlite3 for the bag's tables and mcap_ros2's CDR decoder with the
    message definitions the bag embeds (rosbag2 format 9's message_definitions table)."""
    import sqlite3

    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    cost_map = distinct_map()
    bag = save_ros_bag(cost_map, tmp_path / "bag", "rosbag2")
    database = next(bag.glob("*.db3"))
    with sqlite3.connect(database) as db:
        topics = {tid: (name, msgtype) for tid, name, msgtype in db.execute("select id, name, type from topics")}
        definitions = {name: (encoding, text) for name, encoding, text in
                       db.execute("select topic_type, encoding, encoded_message_definition from message_definitions")}
        rows = db.execute("select topic_id, data from messages").fetchall()
    factory = DecoderFactory()
    decoded = {}
    for topic_id, data in rows:
        name, msgtype = topics[topic_id]
        encoding, text = definitions[msgtype]
        decoder = factory.decoder_for("cdr", Schema(id=topic_id, name=msgtype, encoding=encoding,
                                                    data=text.encode()))
        decoded[name] = decoder(bytes(data))
    check_occupancy(decoded["/map"], cost_map)
    check_grid_map(decoded["/grid_map"], cost_map)
