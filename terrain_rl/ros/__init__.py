"""Recorded robot data in: ROS 2 (rosbag2 sqlite3 / mcap) and ROS 1 bags, read through rosbags (the ``ros``
extra), without ROS installed."""

from .bags import (
    BagInfo,
    ScanRead,
    TopicInfo,
    bag_info,
    cloud_points,
    read_point_clouds,
    read_tilting_scans,
    write_scan_bag,
)

__all__ = ["BagInfo", "ScanRead", "TopicInfo", "bag_info", "cloud_points", "read_point_clouds",
           "read_tilting_scans", "write_scan_bag"]
