"""ROS 1 bags and ROS 2 bag folders (sqlite3 or mcap storage) through rosbags' AnyReader."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader

from doorlog.errors import DecodeError, LogFormatError
from doorlog.io.base import LogReader, LogSummary, TopicSummary
from doorlog.io.records import Message  # noqa: F401 - re-exported for type users


class RosbagReader(LogReader):
    def __init__(self, path: Path, fmt: str) -> None:
        super().__init__(path)
        self.format = fmt
        self._reader = AnyReader([path])
        try:
            self._reader.open()
        except Exception as exc:  # noqa: BLE001 - rosbags raises several error types
            hint = (
                " (an unindexed ROS 1 bag needs 'rosbag reindex')"
                if "index" in str(exc).lower()
                else ""
            )
            raise LogFormatError(f"{path}: cannot open {fmt}: {exc}{hint}") from None
        self._by_topic: dict[str, list[Any]] = {}
        for conn in self._reader.connections:
            self._by_topic.setdefault(conn.topic, []).append(conn)

    def topic_types(self) -> dict[str, str]:
        return {t: conns[0].msgtype for t, conns in self._by_topic.items()}

    def summary(self) -> LogSummary:
        topics = {
            t: TopicSummary(conns[0].msgtype, sum(c.msgcount for c in conns))
            for t, conns in self._by_topic.items()
        }
        total = sum(s.count for s in topics.values())
        start = int(self._reader.start_time) if total else 0
        end = int(self._reader.end_time) if total else 0
        if total and end > start:
            end -= 1  # rosbags reports the end as exclusive (last stamp + 1)
        if not total:
            self.warn("log holds no messages")
        return self._make_summary(start, end, topics)

    def _compression(self) -> str:
        """A ROS 2 bag's ``compression_format`` (per file or message), ``none``; ``unknown``
        for ROS 1 bags (rosbags keeps each chunk's compression to itself)."""
        reader = self._reader.readers[0] if self._reader.readers else None
        fmt = getattr(reader, "compression_format", None)
        if self.format != "rosbag2":
            return "unknown"
        if not fmt:
            return "none"
        mode = getattr(reader, "compression_mode", None)
        return f"{fmt} ({mode.lower()})" if mode else str(fmt)

    def _raw_messages(
        self, topics: Sequence[str] | None = None
    ) -> Iterator[tuple[str, int, str, bytes]]:
        """rosbags yields log-time order (it merges sorted indexes, chunks or an ``ORDER BY``)."""
        if topics is None:
            conns = list(self._reader.connections)
        else:
            conns = [c for t in topics for c in self._by_topic.get(t, [])]
            if not conns:
                return  # rosbags reads every connection when given none
        try:
            for conn, t_ns, raw in self._reader.messages(connections=conns):
                yield conn.topic, int(t_ns), conn.msgtype, raw
        except Exception as exc:  # noqa: BLE001 - damaged bag data
            self.warn(f"stopped reading at a damaged part of the bag: {exc}")

    def decode(self, topic: str, msgtype: str, raw: bytes) -> Any:
        try:
            return self._reader.deserialize(raw, msgtype)
        except Exception as exc:  # noqa: BLE001
            raise DecodeError(f"corrupt {msgtype} message ({len(raw)} bytes): {exc}") from exc

    def close(self) -> None:
        self._reader.close()
