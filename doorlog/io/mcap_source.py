"""MCAP logs with ROS 2 (CDR) or ROS 1 messages.

With an intact summary the indexed reader streams chunk by chunk in log-time order. Without one
(a recording killed mid-write) the file is walked record by record as far as it is intact, including
the complete messages at the start of a chunk cut in the middle, with a warning; an unchunked file
is walked the same way. :class:`~doorlog.io.reader.LogReader` drops exact duplicates of either.
"""

from __future__ import annotations

import io
import os
import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Schema
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from doorlog.errors import DecodeError, LogFormatError
from doorlog.io.base import (
    KNOWN_ENCODINGS,
    MCAP_MAGIC,
    LogReader,
    LogSummary,
    TopicSummary,
    check_encoding,
    reorder,
    ros2_type_name,
)

_PREFIX = struct.Struct("<BQ")


@dataclass(slots=True)
class _ChannelInfo:
    topic: str
    msgtype: str
    encoding: str
    schema_id: int


class McapReader(LogReader):
    format = "mcap"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self._summary: Any = None
        self._channels: dict[int, _ChannelInfo] = {}
        self._schemas: dict[int, Schema] = {}
        self._stores: dict[str, Any] = {}
        self._registered: set[tuple[str, str]] = set()
        self._cached_summary: LogSummary | None = None
        try:
            with path.open("rb") as f:
                self._summary = make_reader(f).get_summary()
        except Exception:  # noqa: BLE001 - any failure means: no usable summary
            self._summary = None
        if self._summary is None:
            self.warn(
                "no summary section (recording not closed or truncated?): reading sequentially"
            )
        else:
            self._schemas.update(self._summary.schemas)
            for ch in self._summary.channels.values():
                self._add_channel(ch)

    # -- schema and channel bookkeeping -------------------------------------------------------
    def _add_channel(self, ch: Channel) -> None:
        schema = self._schemas.get(ch.schema_id)
        name = ros2_type_name(schema.name) if schema is not None else ""
        self._channels[ch.id] = _ChannelInfo(ch.topic, name, ch.message_encoding, ch.schema_id)

    def _store(self, encoding: str) -> Any:
        if encoding not in self._stores:
            base = Stores.ROS1_NOETIC if encoding == "ros1" else Stores.ROS2_HUMBLE
            self._stores[encoding] = get_typestore(base)
        return self._stores[encoding]

    def _ensure_type(self, info: _ChannelInfo, schema: Schema | None) -> Any:
        store = self._store(info.encoding)
        key = (info.encoding, info.msgtype)
        if key in self._registered or schema is None:
            return store
        self._registered.add(key)
        if info.msgtype in store.types and info.encoding == "cdr":
            return store
        text = schema.data.decode("utf-8", "replace")
        try:
            if schema.encoding == "ros2idl":
                types = get_types_from_idl(text)
            else:
                types = get_types_from_msg(text, info.msgtype)
            store.register(
                {k: v for k, v in types.items() if k not in store.types or k == info.msgtype}
            )
        except Exception as exc:  # noqa: BLE001
            if info.msgtype not in store.types:
                raise DecodeError(f"cannot parse schema of {info.msgtype}: {exc}") from exc
        return store

    def decode(self, topic: str, msgtype: str, raw: bytes) -> Any:
        enc = self._topic_encoding[topic]
        store = self._store(enc)
        try:
            if enc == "ros1":
                return store.deserialize_ros1(raw, msgtype)
            return store.deserialize_cdr(raw, msgtype)
        except Exception as exc:  # noqa: BLE001 - corrupt bytes surface as many error types
            raise DecodeError(f"corrupt {msgtype} message ({len(raw)} bytes): {exc}") from exc

    @property
    def _topic_encoding(self) -> dict[str, str]:
        return {c.topic: c.encoding for c in self._channels.values()}

    # -- record walking ------------------------------------------------------------------------
    def _records(self) -> Iterator[Any]:
        """Schema, Channel and Message records in file order, as far as the file is intact."""
        with self.path.open("rb") as f:
            size = os.fstat(f.fileno()).st_size
            if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise LogFormatError(f"{self.path}: not an MCAP file")
            offset = len(MCAP_MAGIC)
            while True:
                prefix = f.read(_PREFIX.size)
                if not prefix:
                    self.warn(f"file ends at byte {offset} without a footer: truncated")
                    return
                if len(prefix) < _PREFIX.size:
                    self.warn(f"truncated record header at byte {offset}")
                    return
                opcode, length = _PREFIX.unpack(prefix)
                # a corrupt length can claim more than the file holds: read only what is there
                body = f.read(min(length, size - offset - _PREFIX.size))
                if opcode == Opcode.FOOTER:
                    return
                if len(body) < length:
                    if opcode == Opcode.CHUNK:
                        n = 0
                        for rec in _partial_chunk(body):
                            n += isinstance(rec, Message)
                            yield rec
                        self.warn(
                            f"truncated in a chunk at byte {offset}: recovered {n} complete messages of it"
                        )
                    else:
                        self.warn(f"truncated record at byte {offset}")
                    return
                offset += _PREFIX.size + length
                if opcode == Opcode.DATA_END:
                    return
                try:
                    yield from _parse(opcode, body)
                except Exception as exc:  # noqa: BLE001
                    self.warn(f"corrupt record at byte {offset - length}: {exc}; stopped there")
                    return

    def _walk(self, topics: set[str] | None) -> Iterator[tuple[int, tuple[str, int, str, bytes]]]:
        for rec in self._records():
            if isinstance(rec, Schema):
                self._schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                self._add_channel(rec)
            elif isinstance(rec, Message):
                info = self._channels.get(rec.channel_id)
                if info is None or (topics is not None and info.topic not in topics):
                    continue
                yield rec.log_time, (info.topic, rec.log_time, info.msgtype, rec.data)

    def _walk_checked(self, topics: set[str] | None) -> Iterator[tuple[int, Any]]:
        """Like :meth:`_walk`, checking encodings and registering types as channels appear."""
        ready: set[str] = set()
        for key, item in self._walk(topics):
            topic = item[0]
            if topic not in ready:
                info = next(c for c in self._channels.values() if c.topic == topic)
                check_encoding(topic, info.encoding)
                self._ensure_type(info, self._schemas.get(info.schema_id))
                ready.add(topic)
            yield key, item

    def _cacheable_topics(self) -> frozenset[str]:
        """With chunk indexes the order is log time, then file position, whatever the filter:
        the small topics of known encoding may be cached."""
        from doorlog.io.message_cache import BULKY_TYPES

        if self._summary is None or not self._summary.chunk_indexes:
            return frozenset()
        return frozenset(
            c.topic
            for c in self._channels.values()
            if c.msgtype not in BULKY_TYPES and c.encoding in KNOWN_ENCODINGS
        )

    def _prepare(self, topics: set[str]) -> None:
        for info in self._channels.values():
            if info.topic in topics:
                check_encoding(info.topic, info.encoding)
                self._ensure_type(info, self._schemas.get(info.schema_id))

    def _raw_messages(
        self, topics: Sequence[str] | None = None
    ) -> Iterator[tuple[str, int, str, bytes]]:
        """In log-time order: the indexed reader merges the chunks by their time ranges and sorts
        each chunk's messages, so disorder within and across chunks is undone; without chunk indexes
        (no summary, or an unchunked file) the records are walked in file order and restored to
        log-time order with the bounded :func:`~doorlog.io.reader.reorder` window (mcap's own
        reader would sort the whole log in memory there)."""
        wanted = set(topics) if topics is not None else None
        for info in self._channels.values():
            if wanted is None or info.topic in wanted:
                check_encoding(info.topic, info.encoding)
        if self._summary is None or not self._summary.chunk_indexes:
            for _, item in reorder(self._walk_checked(wanted)):
                yield item
            return
        with self.path.open("rb") as f:
            it = make_reader(f).iter_messages(
                topics=list(wanted) if wanted is not None else None, log_time_order=True
            )
            while True:
                try:
                    schema, channel, msg = next(it)
                except StopIteration:
                    return
                except Exception as exc:  # noqa: BLE001 - corrupt chunk
                    self.warn(f"corrupt chunk, stopped reading: {exc}")
                    return
                info = self._channels[channel.id]
                self._ensure_type(info, schema)
                yield info.topic, msg.log_time, info.msgtype, msg.data

    # -- summary -------------------------------------------------------------------------------
    def summary(self) -> LogSummary:
        if self._cached_summary is not None:
            return self._cached_summary
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        start = end = 0
        stats = self._summary.statistics if self._summary is not None else None
        if stats is not None:
            for cid, info in self._channels.items():
                types[info.topic] = info.msgtype
                counts[info.topic] = counts.get(info.topic, 0) + stats.channel_message_counts.get(
                    cid, 0
                )
            start, end = stats.message_start_time, stats.message_end_time
        else:
            first = True
            for t, (topic, _, _msgtype, _) in self._walk(None):
                counts[topic] = counts.get(topic, 0) + 1
                start = t if first else min(start, t)
                end = t if first else max(end, t)
                first = False
            for info in self._channels.values():
                types[info.topic] = info.msgtype
                counts.setdefault(info.topic, 0)
        for info in self._channels.values():
            check_encoding(info.topic, info.encoding)
        topics = {t: TopicSummary(types[t], counts.get(t, 0)) for t in types}
        if not any(counts.values()):
            self.warn("log holds no messages")
        self._cached_summary = self._make_summary(start, end, topics)
        return self._cached_summary

    def _compression(self) -> str:
        """The chunks' compression (``none`` when uncompressed, several joined by ``+``), or
        ``unknown`` without a summary section."""
        if self._summary is None:
            return "unknown"
        kinds = sorted({c.compression or "none" for c in self._summary.chunk_indexes})
        return "+".join(kinds) if kinds else "none"

    def topic_types(self) -> dict[str, str]:
        if self._summary is None and not self._channels:
            self.summary()
        return {c.topic: c.msgtype for c in self._channels.values()}


def _parse(opcode: int, body: bytes) -> Iterator[Any]:
    stream = ReadDataStream(io.BytesIO(body))
    if opcode == Opcode.SCHEMA:
        yield Schema.read(stream)
    elif opcode == Opcode.CHANNEL:
        yield Channel.read(stream)
    elif opcode == Opcode.MESSAGE:
        yield Message.read(stream, len(body))
    elif opcode == Opcode.CHUNK:
        chunk = Chunk.read(stream)
        yield from _chunk_records(
            _decompress(chunk.compression, chunk.data, chunk.uncompressed_size)
        )


def _decompress(
    compression: str, data: bytes, size: int | None = None, partial: bool = False
) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        d = zstandard.ZstdDecompressor()
        if partial:
            return d.decompressobj().decompress(data)
        return d.decompress(data, max_output_size=size or 0)
    if compression == "lz4":
        import lz4.frame

        if partial:
            return lz4.frame.LZ4FrameDecompressor().decompress(data)
        return lz4.frame.decompress(data)
    raise DecodeError(f"unknown chunk compression {compression!r}")


def _chunk_records(data: bytes) -> Iterator[Any]:
    """Schema, Channel and Message records of an uncompressed chunk; stops at the first incomplete one."""
    pos, n = 0, len(data)
    while pos + _PREFIX.size <= n:
        opcode, length = _PREFIX.unpack_from(data, pos)
        pos += _PREFIX.size
        if pos + length > n:
            return
        body = data[pos : pos + length]
        pos += length
        if opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
            yield from _parse(opcode, body)


def _partial_chunk(body: bytes) -> Iterator[Any]:
    """Complete records at the start of a chunk record cut short."""
    try:
        head = struct.Struct("<QQQI")
        pos = head.size
        (clen,) = struct.unpack_from("<I", body, pos)
        pos += 4
        compression = body[pos : pos + clen].decode()
        pos += clen + 8  # records length
        data = _decompress(compression, body[pos:], partial=True)
    except Exception:  # noqa: BLE001 - too little of the chunk survived
        return
    yield from _chunk_records(data)
