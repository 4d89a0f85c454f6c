"""``terrain-rl bag-info BAG``: the topics of a ROS 2 / ROS 1 recording, with types, counts and time spans."""

from __future__ import annotations


def add_parser(subparsers):
    p = subparsers.add_parser(
        "bag-info", help="list a ROS bag's topics, types, message counts and time spans",
        description="List the topics of a rosbag2 folder (sqlite3 or mcap), a .mcap file or a ROS 1 .bag: type, "
                    "message count and the time span of each, read without ROS (rosbags; pip install "
                    "'terrain-rl[ros]').",
    )
    p.add_argument("bag", help="rosbag2 folder, .mcap, .db3 or ROS 1 .bag")
    p.set_defaults(func=run)


def _time(ns):
    return "–" if ns is None else f"{ns / 1e9:.3f}"


def run(args) -> int:
    from ..ros import bag_info

    info = bag_info(args.bag)
    span = (info.end_ns - info.start_ns) / 1e9 if info.start_ns is not None else 0.0
    print(f"bag         {info.path}: {len(info.topics)} topics, {info.messages} messages, {span:.3f} s")
    width = max([len(t.topic) for t in info.topics] + [5])
    print(f"{'topic'.ljust(width)}  {'type':<34} {'messages':>9}  {'first (s)':>16}  {'last (s)':>16}")
    for t in info.topics:
        print(f"{t.topic.ljust(width)}  {t.msgtype:<34} {t.count:>9}  {_time(t.start_ns):>16}  {_time(t.end_ns):>16}")
    return 0
