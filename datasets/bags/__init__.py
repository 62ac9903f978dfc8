"""ROS 2 (MCAP, sqlite3) and ROS 1 bags through `rosbags`, and the topic contract.

- `contract`: `TOPICS` (topic -> ROS type, record class), the sunsync_msgs typestore;
- `convert`: record <-> ROS message for every record type;
- `profiles`: recording profiles (`PROFILES["mission" | "full" | "minimal"]`);
- `io`: `BagWriter` (zstd-compressed, atomic), `read_records`, and `read_messages`
  (decoded messages of an opened reader, for callers that map topics themselves);
- `info`: `bag_info` / `format_bag_info`, like `ros2 bag info`.
"""

from sunsync.datasets.bags.contract import TOPICS, TopicSpec, make_typestore
from sunsync.datasets.bags.convert import from_ros, quat_from_rpy, rpy_from_quat, to_ros
from sunsync.datasets.bags.info import BagInfo, TopicInfo, bag_info, format_bag_info
from sunsync.datasets.bags.io import BagWriter, Storage, read_records
from sunsync.datasets.bags.profiles import PROFILES, RecordingProfile, TopicRate

__all__ = [
    "PROFILES",
    "TOPICS",
    "BagInfo",
    "BagWriter",
    "RecordingProfile",
    "Storage",
    "TopicInfo",
    "TopicRate",
    "TopicSpec",
    "bag_info",
    "format_bag_info",
    "from_ros",
    "make_typestore",
    "quat_from_rpy",
    "read_records",
    "rpy_from_quat",
    "to_ros",
]
