"""One reader API for MCAP (ROS 2 CDR or ROS 1 messages), ROS 1 bags and ROS 2 bag folders.

``open_log(path)`` detects the format and returns a :class:`LogReader`. ``messages(topics)``
streams decoded :class:`~doorlog.io.records.Message` in log-time order without loading the whole
log; ``summary()`` gives format, time span and per-topic type and count.
"""

from __future__ import annotations

import heapq
import itertools
import logging
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from doorlog.errors import DecodeError, LogFormatError, MissingTopicError
from doorlog.io.decode import ros2_type_name, to_record
from doorlog.io.records import Message

log = logging.getLogger(__name__)

MCAP_MAGIC = b"\x89MCAP0\r\n"
ROSBAG1_MAGIC = b"#ROSBAG V2.0"
KNOWN_ENCODINGS = ("cdr", "ros1")
REORDER_WINDOW = 2000  # messages held back to restore log-time order when reading without index
REORDER_BYTES = 64 << 20  # ... and at most this much message payload


@dataclass(frozen=True, slots=True)
class TopicSummary:
    type: str
    count: int


@dataclass
class LogSummary:
    path: str
    format: str
    start_ns: int
    end_ns: int
    topics: dict[str, TopicSummary]
    warnings: list[str] = field(default_factory=list)

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9

    def to_json(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "format": self.format,
            "start_ns": int(self.start_ns),
            "end_ns": int(self.end_ns),
            "duration_s": float(self.duration_s),
            "topics": {
                t: {"type": s.type, "count": int(s.count)} for t, s in sorted(self.topics.items())
            },
            "warnings": list(self.warnings),
        }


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


class LogReader:
    """Base class: a log that can be summarised and streamed. Use as a context manager."""

    format: str = ""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.warnings: list[str] = []

    def warn(self, text: str) -> None:
        if text not in self.warnings:
            self.warnings.append(text)
            log.warning("%s: %s", self.path.name, text)

    def summary(self) -> LogSummary:
        raise NotImplementedError

    def topic_types(self) -> dict[str, str]:
        """Topic -> ROS 2 message type, without counting messages."""
        return {t: s.type for t, s in self.summary().topics.items()}

    def check_topics(self, topics: Iterable[str]) -> None:
        """Raise :class:`MissingTopicError` naming the first requested topic absent from the log."""
        have = self.topic_types()
        for t in topics:
            if t not in have:
                raise MissingTopicError(
                    f"{self.path}: topic {t} not in log (has: {', '.join(sorted(have)) or 'none'})"
                )

    def raw_messages(
        self, topics: Sequence[str] | None = None
    ) -> Iterator[tuple[str, int, str, bytes]]:
        """``(topic, log_time_ns, msgtype, raw bytes)`` in log-time order."""
        raise NotImplementedError

    def decode(self, topic: str, msgtype: str, raw: bytes) -> Any:
        raise NotImplementedError

    def messages(
        self, topics: Sequence[str] | None = None, *, strict: bool = True, skip_corrupt: bool = True
    ) -> Iterator[Message]:
        """Decoded messages of ``topics`` (all when None) in log-time order.

        ``strict``: a requested topic missing from the log raises :class:`MissingTopicError`;
        otherwise it is reported as a warning. ``skip_corrupt``: a message that fails to decode is
        skipped with a warning instead of raising :class:`DecodeError`.
        """
        if topics is not None:
            have = self.topic_types()
            missing = [t for t in topics if t not in have]
            if missing and strict:
                self.check_topics(missing)
            for t in missing:
                self.warn(f"topic {t} not in log")
            topics = [t for t in topics if t in have]
            if not topics:
                return
        n_bad = 0
        for topic, t_ns, msgtype, raw in self.raw_messages(topics):
            try:
                data = to_record(msgtype, self.decode(topic, msgtype, raw))
            except DecodeError as exc:
                if not skip_corrupt:
                    raise
                n_bad += 1
                if n_bad <= 3:
                    self.warn(f"skipped corrupt message on {topic} at {t_ns}: {exc}")
                continue
            yield Message(topic, t_ns, msgtype, data)
        if n_bad > 3:
            self.warn(f"skipped {n_bad} corrupt messages in all")

    def close(self) -> None:  # noqa: B027 - optional hook
        pass

    def __enter__(self) -> LogReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_log(path: str | Path) -> LogReader:
    """Open a log of any supported format."""
    p = Path(path)
    fmt = detect_format(p)
    if fmt == "mcap":
        from doorlog.io.mcap_source import McapReader

        return McapReader(p)
    from doorlog.io.rosbag_source import RosbagReader

    return RosbagReader(p, fmt)


def reorder(
    items: Iterator[tuple[int, Any]],
    window: int = REORDER_WINDOW,
    max_bytes: int = REORDER_BYTES,
) -> Iterator[tuple[int, Any]]:
    """Restore key order of a nearly sorted stream with a bounded heap.

    At most ``window`` items and about ``max_bytes`` of payload (``len`` of the item's last field)
    are held back, so memory stays bounded even for image streams.
    """
    heap: list[tuple[int, int, Any, int]] = []
    counter = itertools.count()
    held = 0
    for key, item in items:
        size = len(item[-1]) if isinstance(item, tuple) and hasattr(item[-1], "__len__") else 0
        heapq.heappush(heap, (key, next(counter), item, size))
        held += size
        while len(heap) > window or (held > max_bytes and len(heap) > 1):
            k, _, it, sz = heapq.heappop(heap)
            held -= sz
            yield k, it
    while heap:
        k, _, it, _ = heapq.heappop(heap)
        yield k, it


def check_encoding(topic: str, encoding: str) -> None:
    if encoding not in KNOWN_ENCODINGS:
        raise DecodeError(
            f"topic {topic}: unknown message encoding {encoding!r} (doorlog reads {', '.join(KNOWN_ENCODINGS)})"
        )


__all__ = ["LogReader", "LogSummary", "TopicSummary", "detect_format", "open_log", "ros2_type_name"]
