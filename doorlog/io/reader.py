"""One reader API for MCAP (ROS 2 CDR or ROS 1 messages), ROS 1 bags and ROS 2 bag folders.

``open_log(path)`` detects the format and returns a :class:`LogReader`. ``messages(topics)``
streams decoded :class:`~doorlog.io.records.Message` in log-time order without loading the whole
log; ``summary()`` gives format, time span and per-topic type and count.

Every format's stream goes through :meth:`LogReader.raw_messages`, which drops exact duplicates
(same topic, log time and payload bytes, as a recorder that wrote a message twice leaves them) and
reports them in the reader's warnings; ``summary()`` counts the messages stored in the file,
duplicates included.
"""

from __future__ import annotations

from pathlib import Path

from doorlog.errors import LogFormatError

# The base types live in the leaf module doorlog.io.base (imported by the format readers too, so
# that they need not import this module); re-exported here for the code that imports them from it.
from doorlog.io.base import DEDUP_BYTES as DEDUP_BYTES
from doorlog.io.base import DEDUP_STAMPS as DEDUP_STAMPS
from doorlog.io.base import KNOWN_ENCODINGS as KNOWN_ENCODINGS
from doorlog.io.base import MCAP_MAGIC as MCAP_MAGIC
from doorlog.io.base import REORDER_BYTES as REORDER_BYTES
from doorlog.io.base import REORDER_WINDOW as REORDER_WINDOW
from doorlog.io.base import ROSBAG1_MAGIC as ROSBAG1_MAGIC
from doorlog.io.base import DuplicateFilter as DuplicateFilter
from doorlog.io.base import LogReader, LogSummary, TopicSummary, ros2_type_name
from doorlog.io.base import check_encoding as check_encoding
from doorlog.io.base import reorder as reorder


def detect_format(path: Path) -> str:
    """``mcap``, ``rosbag1`` or ``rosbag2``; raises :class:`LogFormatError` otherwise."""
    if not path.exists():
        raise LogFormatError(f"{path}: no such file or directory")
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "rosbag2"
        raise LogFormatError(f"{path}: a directory without metadata.yaml is not a ROS 2 bag")
    with path.open("rb") as f:
        head = f.read(len(ROSBAG1_MAGIC))
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(ROSBAG1_MAGIC):
        return "rosbag1"
    if not head:
        raise LogFormatError(f"{path}: empty file, not a log")
    raise LogFormatError(f"{path}: not a log (expected MCAP, ROS 1 bag or ROS 2 bag folder)")


def open_log(path: str | Path) -> LogReader:
    """Open a log of any supported format."""
    p = Path(path)
    fmt = detect_format(p)
    if fmt == "mcap":
        from doorlog.io.mcap_source import McapReader

        return McapReader(p)
    from doorlog.io.rosbag_source import RosbagReader

    return RosbagReader(p, fmt)


__all__ = ["LogReader", "LogSummary", "TopicSummary", "detect_format", "open_log", "ros2_type_name"]
