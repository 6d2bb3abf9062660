"""The reader API's base types, shared by :mod:`doorlog.io.reader` and the format readers.

:class:`LogReader` (the base class every format's reader derives from), :class:`LogSummary`,
:class:`TopicSummary`, the bounded :func:`reorder` window, :class:`DuplicateFilter`,
:func:`check_encoding` and the format constants. This module imports neither
:mod:`doorlog.io.reader` nor the format readers (:mod:`doorlog.io.mcap_source`,
:mod:`doorlog.io.rosbag_source`), so they all import it without an import cycle; ``open_log`` and
``detect_format`` stay in :mod:`doorlog.io.reader`, which re-exports these names.
"""

from __future__ import annotations

import contextlib
import hashlib
import heapq
import itertools
import logging
from collections import OrderedDict
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from doorlog.errors import DecodeError, MissingTopicError
from doorlog.io.decode import ros2_type_name, to_record
from doorlog.io.records import Message

# the logger keeps the name it had when this code lived in doorlog.io.reader
log = logging.getLogger("doorlog.io.reader")

MCAP_MAGIC = b"\x89MCAP0\r\n"
ROSBAG1_MAGIC = b"#ROSBAG V2.0"
KNOWN_ENCODINGS = ("cdr", "ros1")
REORDER_WINDOW = 2000  # messages held back to restore log-time order when reading without index
REORDER_BYTES = 64 << 20  # ... and at most this much message payload
DEDUP_STAMPS = 8  # distinct log times whose messages are remembered to recognise duplicates
DEDUP_BYTES = 64 << 20  # payload kept for that; beyond it only digests are kept
_DUP_MARK = "duplicate messages"
_LATE_MARK = "messages out of log-time order"


@dataclass(frozen=True, slots=True)
class TopicSummary:
    type: str
    count: int


@dataclass
class LogSummary:
    """What ``doorlog info`` shows (the figures of ``mcap info`` and ``ros2 bag info``)."""

    path: str
    format: str
    start_ns: int
    end_ns: int
    topics: dict[str, TopicSummary]
    warnings: list[str] = field(default_factory=list)
    size_bytes: int = 0  # the file, or every file of a bag folder
    compression: str = "unknown"  # chunk or file compression: none, zstd, lz4, bz2, ...

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9

    @property
    def messages(self) -> int:
        """Messages of every topic."""
        return sum(t.count for t in self.topics.values())

    def rate_hz(self, topic: str) -> float:
        """Mean message rate of ``topic`` over the log's span (0 when it has no span)."""
        d = self.duration_s
        return self.topics[topic].count / d if d > 0 else 0.0

    def to_json(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "format": self.format,
            "size_bytes": int(self.size_bytes),
            "compression": self.compression,
            "start_ns": int(self.start_ns),
            "end_ns": int(self.end_ns),
            "start_utc": utc(self.start_ns),
            "end_utc": utc(self.end_ns),
            "duration_s": float(self.duration_s),
            "messages": int(self.messages),
            "topics": {
                t: {"type": s.type, "count": int(s.count), "rate_hz": self.rate_hz(t)}
                for t, s in sorted(self.topics.items())
            },
            "warnings": list(self.warnings),
        }


def utc(stamp_ns: int) -> str:
    """ISO 8601 UTC time of a nanosecond stamp, to the microsecond."""
    t = datetime.fromtimestamp(int(stamp_ns) // 1000 / 1e6, tz=UTC)
    return t.isoformat(timespec="microseconds").replace("+00:00", "Z")


def path_size(path: Path) -> int:
    """Bytes of a file, or of every file under a folder."""
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size if path.exists() else 0


class LogReader:
    """Base class: a log that can be summarised and streamed. Use as a context manager."""

    format: str = ""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.warnings: list[str] = []
        self._duplicates: dict[str, int] = {}  # topic -> duplicates dropped (most seen in a pass)
        self._late = 0  # messages still out of log-time order after reordering (most in a pass)
        self._captures: list[list[str]] = []  # see capture_warnings

    def _compression(self) -> str:
        """The log's compression for :class:`LogSummary` (readers override it)."""
        return "unknown"

    def _make_summary(self, start: int, end: int, topics: dict[str, TopicSummary]) -> LogSummary:
        """The summary of this log: the given span and topics, its size and compression."""
        return LogSummary(
            str(self.path),
            self.format,
            start,
            end,
            topics,
            self.warnings,
            path_size(self.path),
            self._compression(),
        )

    @contextlib.contextmanager
    def capture_warnings(self) -> Iterator[list[str]]:
        """Every warning raised inside the block (repeats included), in order."""
        got: list[str] = []
        self._captures.append(got)
        try:
            yield got
        finally:
            self._captures.remove(got)

    def warn(self, text: str) -> None:
        for c in self._captures:
            c.append(text)
        if text not in self.warnings:
            self.warnings.append(text)
            log.warning("%s: %s", self.path.name, text)

    def _update_warning(self, marker: str, text: str) -> None:
        """Replace the warning containing ``marker`` by ``text`` (a count that grew)."""
        for i, w in enumerate(self.warnings):
            if marker in w:
                if w != text:
                    self.warnings[i] = text
                    log.warning("%s: %s", self.path.name, text)
                return
        self.warn(text)

    @property
    def duplicates_dropped(self) -> int:
        """Exact duplicate messages dropped so far (of the topics read)."""
        return sum(self._duplicates.values())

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
        """``(topic, log_time_ns, msgtype, raw bytes)`` in log-time order, without exact duplicates.

        A message with the topic, log time and payload bytes of one already yielded is dropped and
        counted: the count is one warning, ``dropped N duplicate messages (...)``, updated as more
        topics are read. A message that is still out of order (it was further out of place in the
        file than the unindexed reader's reorder window) is yielded late and counted in a warning.
        """
        seen = DuplicateFilter()
        dups: dict[str, int] = {}
        late = 0
        last = None
        try:
            for item in self._source(topics):
                topic, t_ns, _, raw = item
                if seen.seen(topic, t_ns, raw):
                    dups[topic] = dups.get(topic, 0) + 1
                    continue
                if last is not None and t_ns < last:
                    late += 1
                else:
                    last = t_ns
                yield item
        finally:
            self._report_pass(dups, late)

    def _report_pass(self, dups: dict[str, int], late: int) -> None:
        grew = False
        for topic, n in dups.items():
            if n > self._duplicates.get(topic, 0):
                self._duplicates[topic] = n
                grew = True
        if grew:
            self._update_warning(
                _DUP_MARK,
                f"dropped {self.duplicates_dropped} {_DUP_MARK} (same topic, stamp and payload)",
            )
        if late > self._late:
            self._late = late
            self._update_warning(
                _LATE_MARK,
                f"yielded {late} {_LATE_MARK} (further out of place in the file than the reorder "
                "window)",
            )

    def _cacheable_topics(self) -> frozenset[str]:
        """Topics :mod:`doorlog.io.message_cache` may keep: none unless the reader's order is
        total and the same whatever the topic filter (readers override it)."""
        return frozenset()

    def _prepare(self, topics: set[str]) -> None:
        """What :meth:`_raw_messages` does for ``topics`` before decoding (type registration),
        for a pass served from the cache (readers override it)."""

    def _source(self, topics: Sequence[str] | None) -> Iterator[tuple[str, int, str, bytes]]:
        """:meth:`_raw_messages`, or the same messages from :mod:`doorlog.io.message_cache`
        inside a pipeline run: the first pass over the log also reads every small topic, later
        reads of them come from memory."""
        from doorlog.io import message_cache as mc

        if topics is None or not mc.enabled():
            yield from self._raw_messages(topics)
            return
        want = set(topics)
        cached = mc.lookup(self.path)
        if cached is not None and want <= cached.topics:
            self._prepare(want)
            for w in cached.warnings:
                self.warn(w)
            for item in cached:
                if item[0] in want:
                    yield item
            return
        small = self._cacheable_topics()
        if not small or cached is not None:
            yield from self._raw_messages(topics)
            return
        # the small topics come along with this pass (they are a sliver of the bytes)
        kept = mc.CachedTopics(small)
        size = 0
        with self.capture_warnings() as kept.warnings:
            for item in self._raw_messages(sorted(want | small)):
                if item[0] in small:
                    size += len(item[3])
                    if size <= mc.MAX_BYTES:
                        kept.add(item)
                if item[0] in want:
                    yield item
        if size <= mc.MAX_BYTES:
            mc.store(self.path, kept)

    def _raw_messages(
        self, topics: Sequence[str] | None = None
    ) -> Iterator[tuple[str, int, str, bytes]]:
        """The format's ``(topic, log_time_ns, msgtype, raw bytes)`` in log-time order."""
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


class DuplicateFilter:
    """Recognises exact repeats (same topic, log time and payload) in a log-time ordered stream.

    Only the messages of the last ``stamps`` distinct log times are remembered (duplicates share a
    log time), their payloads up to about ``max_bytes`` and beyond that 16-byte digests, so memory
    stays flat however long the log. Payloads are compared only with those of the same topic, log
    time and length, so a stream without duplicates is never hashed.
    """

    def __init__(self, stamps: int = DEDUP_STAMPS, max_bytes: int = DEDUP_BYTES) -> None:
        self._stamps = stamps
        self._max_bytes = max_bytes
        # log time -> (topic, payload length) -> payloads (bytes) or digests (tuples of one)
        self._groups: OrderedDict[int, dict[tuple[str, int], list[Any]]] = OrderedDict()
        self._sizes: dict[int, int] = {}
        self._held = 0

    def seen(self, topic: str, t_ns: int, raw: bytes) -> bool:
        """True when this message repeats one passed before; otherwise remember it."""
        group = self._groups.get(t_ns)
        if group is None:
            group = self._groups[t_ns] = {}
            self._sizes[t_ns] = 0
            while len(self._groups) > self._stamps:
                self._evict()
        else:
            self._groups.move_to_end(t_ns)  # the group in use is never evicted
        key = (topic, len(raw))
        entries = group.get(key)
        if entries is None:
            entries = group[key] = []
        digest = None
        for e in entries:
            if isinstance(e, tuple):
                digest = digest or _digest(raw)
                if e[0] == digest:
                    return True
            elif e == raw:
                return True
        while self._held + len(raw) > self._max_bytes and len(self._groups) > 1:
            self._evict()
        if self._held + len(raw) > self._max_bytes:
            entries.append((digest or _digest(raw),))  # many messages at one log time
        else:
            entries.append(raw)
            self._held += len(raw)
            self._sizes[t_ns] += len(raw)
        return False

    def _evict(self) -> None:
        t, _ = self._groups.popitem(last=False)
        self._held -= self._sizes.pop(t)


def _digest(raw: bytes) -> bytes:
    return hashlib.blake2b(raw, digest_size=16).digest()


def check_encoding(topic: str, encoding: str) -> None:
    if encoding not in KNOWN_ENCODINGS:
        raise DecodeError(
            f"topic {topic}: unknown message encoding {encoding!r} (doorlog reads {', '.join(KNOWN_ENCODINGS)})"
        )


__all__ = [
    "DEDUP_BYTES",
    "DEDUP_STAMPS",
    "KNOWN_ENCODINGS",
    "MCAP_MAGIC",
    "REORDER_BYTES",
    "REORDER_WINDOW",
    "ROSBAG1_MAGIC",
    "DuplicateFilter",
    "LogReader",
    "LogSummary",
    "TopicSummary",
    "check_encoding",
    "reorder",
    "ros2_type_name",
]
