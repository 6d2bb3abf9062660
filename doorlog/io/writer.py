"""Write ROS 2 MCAP logs (CDR messages, ``ros2msg`` schemas, QoS metadata), atomically.

Messages are rosbags message objects of the ROS 2 Humble typestore (see :mod:`doorlog.io.msgs`
for builders). The file is written under a temporary name and renamed on a clean close, so a killed
writer never leaves a valid-looking half log.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Any

import yaml
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_typestore

from doorlog.util.atomic import temp_beside

TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)

#: Topics whose publishers latch (``transient_local``): a replay must hand their last message to
#: late subscribers, as ``tf2_ros.StaticTransformBroadcaster`` and ``robot_state_publisher`` do.
LATCHED_TOPICS: frozenset[str] = frozenset({"/tf_static", "/robot_description"})

_INFINITE = {"sec": 2147483647, "nsec": 4294967295}  # rmw's "infinite" duration


def offered_qos_profiles(topic: str) -> str:
    """The ``offered_qos_profiles`` channel metadata rosbag2 (Humble) records for ``topic``.

    A YAML list with one profile (rmw enum values): reliable, ``transient_local`` for
    :data:`LATCHED_TOPICS`, else volatile; history unknown and depth 0, as rosbag2 stores a
    publisher's offered profile. ``ros2 bag play`` republishes each topic with it.
    """
    profile = {
        "history": 3,  # unknown: rosbag2 does not see a publisher's history
        "depth": 0,
        "reliability": 1,  # reliable
        "durability": 1 if topic in LATCHED_TOPICS else 2,  # transient_local / volatile
        "deadline": dict(_INFINITE),
        "lifespan": dict(_INFINITE),
        "liveliness": 1,  # automatic
        "liveliness_lease_duration": dict(_INFINITE),
        "avoid_ros_namespace_conventions": False,
    }
    return yaml.safe_dump([profile], sort_keys=False).strip()


# chunk compressions by name; on the default 30 s session lz4 writes 4x and reads 2.2x as fast as
# zstd (level 3, mcap's) for a 1.4x larger file (538 against 384 MB)
COMPRESSIONS = {
    "lz4": CompressionType.LZ4,
    "zstd": CompressionType.ZSTD,
    "none": CompressionType.NONE,
}


class McapLogWriter:
    """``with McapLogWriter(path) as w: w.write(topic, msgtype, msg, stamp_ns)``."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        typestore: Any = TYPESTORE,
        compression: CompressionType = CompressionType.ZSTD,
        chunk_size: int = 4 * 1024 * 1024,
    ) -> None:
        self.path = Path(path)
        self.typestore = typestore
        self._compression = compression
        self._chunk_size = chunk_size
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._tmp: Path | None = None
        self._file: Any = None
        self._writer: Writer | None = None
        self.count = 0

    def open(self) -> McapLogWriter:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = temp_beside(self.path)
        self._file = self._tmp.open("wb")
        self._writer = Writer(
            self._file, chunk_size=self._chunk_size, compression=self._compression
        )
        self._writer.start(profile="ros2", library="doorlog")
        return self

    def _channel(self, topic: str, msgtype: str) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            assert self._writer is not None
            sid = self._schemas.get(msgtype)
            if sid is None:
                # ROS 2 syntax (rosbags defaults to ROS 1's, e.g. `time stamp`)
                text, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)

                sid = self._writer.register_schema(msgtype, "ros2msg", text.encode())
                self._schemas[msgtype] = sid
            cid = self._writer.register_channel(
                topic, "cdr", sid, metadata={"offered_qos_profiles": offered_qos_profiles(topic)}
            )
            self._channels[topic] = cid
        return cid

    def write(self, topic: str, msgtype: str, msg: Any, stamp_ns: int) -> None:
        """Serialise ``msg`` (a typestore object of ``msgtype``) on ``topic`` at log time ``stamp_ns``."""
        self.write_raw(topic, msgtype, bytes(self.typestore.serialize_cdr(msg, msgtype)), stamp_ns)

    def write_raw(self, topic: str, msgtype: str, data: bytes, stamp_ns: int) -> None:
        assert self._writer is not None, "writer is not open"
        self._writer.add_message(self._channel(topic, msgtype), int(stamp_ns), data, int(stamp_ns))
        self.count += 1

    def close(self, ok: bool = True) -> None:
        if self._writer is None:
            return
        try:
            if ok:
                self._writer.finish()
            self._file.close()
            if ok:
                os.replace(self._tmp, self.path)
        finally:
            if self._tmp is not None and self._tmp.exists():
                with contextlib.suppress(FileNotFoundError):
                    self._tmp.unlink()
            self._writer = None

    def __enter__(self) -> McapLogWriter:
        return self.open()

    def __exit__(self, exc_type: object, *_: object) -> None:
        self.close(ok=exc_type is None)
