"""A bag's summary, like `ros2 bag info`: topics, types, counts, rates, span.

Counts come from the bag's own index (ROS 2 metadata.yaml, MCAP statistics,
sqlite3 topic counts, ROS 1 chunk and connection index) when it has one, so
`bag_info` does not read messages; a bag whose index holds no counts is
counted by iterating its (undecoded) messages.
"""

from __future__ import annotations

import os
from contextlib import closing
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from sunsync.datasets.bags.io import open_reader

_NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class TopicInfo:
    """One topic: `rate_hz` is (count - 1) over the bag's span, the mean rate
    of a topic published throughout (None with fewer than 2 messages or a
    zero span)."""

    name: str
    type: str
    count: int
    rate_hz: float | None


@dataclass(frozen=True)
class BagInfo:
    """Summary of a bag; `start_ns` and `end_ns` are its first and last stamps."""

    path: str
    ros_version: int
    storage: str  # "mcap", "sqlite3" or "rosbag1"
    start_ns: int
    end_ns: int
    duration_s: float
    message_count: int
    topics: tuple[TopicInfo, ...]

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: times as ISO 8601 UTC strings."""
        return {
            "path": self.path,
            "ros_version": self.ros_version,
            "storage": self.storage,
            "start": iso_utc(self.start_ns),
            "end": iso_utc(self.end_ns),
            "duration_s": self.duration_s,
            "message_count": self.message_count,
            "topics": [
                {"name": t.name, "type": t.type, "count": t.count, "rate_hz": t.rate_hz}
                for t in self.topics
            ],
        }


def iso_utc(t_ns: int) -> str:
    """ISO 8601 UTC string of a stamp, to the microsecond ("...Z")."""
    seconds, ns = divmod(int(t_ns), _NS_PER_S)
    stamp = datetime.fromtimestamp(seconds, tz=UTC).replace(microsecond=ns // 1000)
    return stamp.isoformat().replace("+00:00", "Z")


def _storage_name(reader: Any) -> str:
    if not reader.is2:
        return "rosbag1"
    path = reader.paths[0]
    if path.suffix == ".mcap":
        return "mcap"
    if path.suffix == ".db3":
        return "sqlite3"
    for file in sorted(path.iterdir()):
        for suffix, name in ((".mcap", "mcap"), (".db3", "sqlite3")):
            if file.name.endswith(suffix) or file.name.endswith(f"{suffix}.zstd"):
                return name
    return "unknown"


def _rate(count: int, span_ns: int) -> float | None:
    return (count - 1) * _NS_PER_S / span_ns if count >= 2 and span_ns > 0 else None


def bag_info(path: str | os.PathLike[str]) -> BagInfo:
    """Summary of the bag at `path` (ROS 1 or ROS 2); BagFormatError if it is not one."""
    with closing(open_reader(path)) as reader:
        topics = reader.topics
        counts = {name: info.msgcount for name, info in topics.items()}
        total = reader.message_count
        if total > 0:
            start_ns, end_ns = reader.start_time, reader.end_time - 1  # end is last + 1 ns
        else:
            start_ns = end_ns = 0
        if sum(counts.values()) != total or (total == 0 and topics):
            # No usable index: count by iterating the raw messages (no decoding).
            counts = dict.fromkeys(topics, 0)
            stamps = []
            for conn, stamp, _ in reader.messages():
                counts[conn.topic] += 1
                stamps.append(stamp)
            total = len(stamps)
            start_ns, end_ns = (min(stamps), max(stamps)) if stamps else (0, 0)
        span_ns = end_ns - start_ns
        infos = tuple(
            TopicInfo(
                name=name,
                type=info.msgtype or "(mixed types)",
                count=counts[name],
                rate_hz=_rate(counts[name], span_ns),
            )
            for name, info in sorted(topics.items())
        )
        return BagInfo(
            path=str(reader.paths[0]),
            ros_version=2 if reader.is2 else 1,
            storage=_storage_name(reader),
            start_ns=start_ns,
            end_ns=end_ns,
            duration_s=span_ns / _NS_PER_S,
            message_count=total,
            topics=infos,
        )


def format_bag_info(info: BagInfo) -> str:
    """Human-readable summary in the layout of `ros2 bag info`."""
    width = max((len(t.name) for t in info.topics), default=0)
    type_width = max((len(t.type) for t in info.topics), default=0)
    lines = [
        f"Files:             {info.path}",
        f"Storage id:        {info.storage} (ROS {info.ros_version})",
        f"Duration:          {info.duration_s:.3f} s",
        f"Start:             {iso_utc(info.start_ns)} ({info.start_ns} ns)",
        f"End:               {iso_utc(info.end_ns)} ({info.end_ns} ns)",
        f"Messages:          {info.message_count}",
        f"Topic information: {len(info.topics)} topics",
    ]
    for t in info.topics:
        rate = "    -   " if t.rate_hz is None else f"{t.rate_hz:8.3f}"
        lines.append(f"  {t.name:<{width}}  {t.type:<{type_width}}  {t.count:>8} msgs  {rate} Hz")
    return "\n".join(lines)
