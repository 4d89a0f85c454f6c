"""The options and loaders that let ``costmap`` and ``map`` read a ROS bag (``terrain_rl.ros``)."""

from __future__ import annotations


def add_bag_arguments(p) -> None:
    group = p.add_argument_group("ROS bags (rosbag2 sqlite3/mcap folder, .mcap, ROS 1 .bag; pip install "
                                 "'terrain-rl[ros]')")
    group.add_argument("--scan-topic", metavar="TOPIC", help="sensor_msgs/LaserScan tilt lines, e.g. /scan")
    group.add_argument("--tilt-topic", metavar="TOPIC",
                       help="the tilt: sensor_msgs/JointState (radians) or std_msgs Float32/Float64/Int32 (degrees)")
    group.add_argument("--tilt-joint", metavar="NAME", help="the tilt joint's name in the JointState")
    group.add_argument("--tilt-scale", type=float, default=1.0,
                       help="multiplies the tilt value (e.g. servo counts to degrees; -1 flips its sign)")
    group.add_argument("--tilt-offset-deg", type=float, default=0.0,
                       help="added to the tilt after the scale, degrees (a servo with 90 = level: -90)")
    group.add_argument("--cloud-topic", metavar="TOPIC", help="sensor_msgs/PointCloud2 instead of scans")
    group.add_argument("--tf-frames", metavar="WORLD,BASE",
                       help="map: place every sweep by the bag's /tf and /tf_static (BASE in WORLD at the sweep's "
                            "middle line) instead of a --pose")


def is_bag_request(args) -> bool:
    from ..errors import InputError

    scans = bool(getattr(args, "scan_topic", None) or getattr(args, "tilt_topic", None))
    cloud = bool(getattr(args, "cloud_topic", None))
    if scans and cloud:
        raise InputError("read either tilting scans (--scan-topic, --tilt-topic) or point clouds (--cloud-topic) "
                         "from a bag, not both")
    if scans and not (args.scan_topic and args.tilt_topic):
        raise InputError("tilting scans from a bag need both --scan-topic and --tilt-topic")
    return scans or cloud


def bag_images(path, args):
    """The bag's sweeps as RangeImages (posed by the bag's transforms with --tf-frames, else without a pose),
    and a line describing them."""
    from ..ros import read_tilting_scans

    frames = tf_frames(args)
    read = read_tilting_scans(path, args.scan_topic, args.tilt_topic, tilt_joint=args.tilt_joint,
                              tilt_scale=args.tilt_scale, tilt_offset_deg=args.tilt_offset_deg, tf_frames=frames)
    lines = sum(image.shape[0] for image in read.images)
    dropped = (f", {read.dropped_outside_tilt} outside the tilt topic's time span dropped"
               if read.dropped_outside_tilt else "")
    moving = f", {read.moving_sweeps} sweep(s) scanned on the move" if read.moving_sweeps else ""
    return read.images, (f"ros bag {path}: {read.scans} scans on {args.scan_topic} → {len(read.images)} sweep(s), "
                         f"{lines} lines{dropped}{moving}")


def tf_frames(args):
    """(world, base) of --tf-frames, or None."""
    from ..errors import InputError

    text = getattr(args, "tf_frames", None)
    if not text:
        return None
    frames = [f.strip() for f in text.split(",")]
    if len(frames) != 2 or not all(frames):
        raise InputError(f"--tf-frames must be WORLD,BASE (e.g. odom,base_link), got {text!r}")
    return frames[0], frames[1]


def bag_points(path, args):
    """All the bag's points in the sensor's base frame (N, 3), and a line describing them."""
    import numpy as np

    from ..rangeimage import to_points
    from ..ros import read_point_clouds

    if args.cloud_topic:
        clouds = read_point_clouds(path, args.cloud_topic)
        points = np.concatenate([p for _, p, _ in clouds])
        return points, f"ros bag {path}: {len(clouds)} PointCloud2 on {args.cloud_topic}, {len(points)} points"
    images, description = bag_images(path, args)
    return np.concatenate([to_points(image) for image in images]), description
