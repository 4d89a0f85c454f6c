"""Reading tilting scans from a ROS bag: LaserScan messages per second, against rosbags' own read loop.

The bag: 20,000 ``sensor_msgs/LaserScan`` lines of 181 beams (the LMS200's 180° at 1°) with a ``JointState`` tilt
on every line, written by ``terrain_rl.ros.write_scan_bag`` (rosbags' writer) as a rosbag2 sqlite3 folder and as
an mcap one, from 100 simulated 200-line sweeps. Timed:

* ``read_tilting_scans`` (everything ``terrain-rl costmap BAG --scan-topic … --tilt-topic …`` reads: the tilt
  topic, the scans, their ranges and reasons, the interpolation, the sweeps as RangeImages);
* the reference, in the same run: rosbags' ``AnyReader`` deserialising the same LaserScan messages and nothing
  else, the floor of any reader built on rosbags.

Reported: LaserScan messages/s of each (median of ``--repeats``) and the ratio; target ≥ 20,000 messages/s for
``read_tilting_scans``. Run: ``python benchmarks/bags.py [--repeats 3] [--write]``; ``--write`` puts the table
into the generated block ``bags-benchmark`` of docs/results/bags_benchmark.md and the README. Exits 1 if the target
is missed.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import shlex
import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results" / "bags_benchmark.md"
README = ROOT / "README.md"
BLOCK = "bags-benchmark"
SWEEPS, LINES, BEAMS = 100, 200, 181
TARGET = 20_000.0
SCAN, TILT = "/scan", "/tilt/joint_states"


def sweeps_of_scans():
    from terrain_rl.rangeimage import ScanPlan
    from terrain_rl.sim.lidar import SimulatedLidar
    from terrain_rl.sim.presets import generate_terrain

    terrain = generate_terrain(5, size_m=20.0, preset="lunar")
    up = SimulatedLidar(terrain, pose=(0.0, 0.0, 0.0), seed=2).scan(
        ScanPlan(lines=LINES, tilt_start_deg=-60.0, tilt_end_deg=10.0, fov_deg=180.0, resolution_deg=1.0))
    down = dataclasses.replace(up, ranges=up.ranges[::-1], reasons=up.reasons[::-1], tilt_angles=up.tilt_angles[::-1])
    return [up if k % 2 == 0 else down for k in range(SWEEPS)]


def main(argv=None) -> int:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from terrain_rl.results import Target, check_targets, parse_results_args, write_generated
    from terrain_rl.ros import read_tilting_scans, write_scan_bag

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="reads per bag and reader (default 3)")
    args, argv = parse_results_args(parser, argv, (RESULTS, README), BLOCK)
    images = sweeps_of_scans()
    messages = SWEEPS * LINES
    store = get_typestore(Stores.ROS2_HUMBLE)
    rows, ours_min = [], float("inf")
    with tempfile.TemporaryDirectory() as tmp:
        for storage in ("sqlite3", "mcap"):
            bag = write_scan_bag(images, Path(tmp) / storage, storage=storage)

            def ours(bag=bag):
                read = read_tilting_scans(bag, SCAN, TILT)
                assert len(read.images) == SWEEPS and read.scans == messages

            def reference(bag=bag):
                with AnyReader([bag], default_typestore=store) as reader:
                    connections = [c for c in reader.connections if c.topic == SCAN]
                    n = sum(1 for c, _, raw in reader.messages(connections=connections)
                            if reader.deserialize(raw, c.msgtype) is not None)
                assert n == messages

            times = {}
            for name, fn in (("ours", ours), ("reference", reference)):
                fn()  # warm: imports, the typestore's generated code
                runs = []
                for _ in range(args.repeats):
                    began = time.perf_counter()
                    fn()
                    runs.append(time.perf_counter() - began)
                times[name] = statistics.median(runs)
            rate, ref_rate = messages / times["ours"], messages / times["reference"]
            ours_min = min(ours_min, rate)
            rows.append(f"| rosbag2 {storage} | {rate:,.0f} | {ref_rate:,.0f} | {rate / ref_rate:.2f} |")
    command = shlex.join(["python", "benchmarks/bags.py", *argv])
    text = (f"`{command}` on {platform.machine()}, {os.cpu_count()} cores: {messages:,} LaserScan lines of {BEAMS} "
            f"beams ({SWEEPS} sweeps of {LINES} lines) with a JointState tilt on each, median of {args.repeats} "
            "reads.\n\n| bag | read_tilting_scans (LaserScan msgs/s) | rosbags' AnyReader, deserialise only "
            "(msgs/s) | ratio |\n|---|---|---|---|\n" + "\n".join(rows) + "\n\n"
            "read_tilting_scans also reads the tilt topic (as many JointState messages again), interpolates, and "
            "builds the RangeImages; the reference deserialises the LaserScans alone.\n")
    print(text)
    if args.write:
        for path in (RESULTS, README):
            write_generated(path, BLOCK, text)
    return check_targets([Target("LaserScan messages read per second", ours_min, ">=", TARGET, " msgs/s")])


if __name__ == "__main__":
    raise SystemExit(main())
