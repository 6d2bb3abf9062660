"""One read of a log's small topics per pipeline run, shared by every stage that asks for them.

The stages of a run read the same non-image topics again and again (TF for the frames table, the
grasps and the robot's path; joint states and the wrench for the unlatch analysis and the
recording), and in a chunked MCAP each of those reads decompresses every chunk, images included.
Inside :func:`message_cache` the first pass over a log (whatever topics it asks for) also reads
*all* small topics and keeps their raw bytes; a later read of any of them is served from memory,
message for message what the file would give (same order, duplicates and warnings), so every
output stays the same. The bytes are kept lz4-compressed in blocks of about 1 MB with their
stamps and topics in arrays (a 120 s session's 44 000 small messages: 39 MB as Python objects,
6 MB so; 7 ms to read back), so what a run holds grows slowly with the session's length.

:func:`memo` does the same for what is built from those topics (the TF buffer): built once per
log in a run, its reader warnings replayed on every later use.

Only logs whose reader returns a total log-time order independent of the topic filter take part
(an indexed MCAP: log time, then file position); a pass that stops early, or small topics that
exceed :data:`MAX_BYTES`, leave nothing cached. Outside :func:`message_cache` nothing is kept.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np

T = TypeVar("T")


class _Reader(Protocol):  # doorlog.io.base.LogReader (which imports this module)
    path: Path

    def warn(self, text: str) -> None: ...

    def capture_warnings(self) -> contextlib.AbstractContextManager[list[str]]: ...


# Message types that are never cached: the payload that makes a log big.
BULKY_TYPES = frozenset(
    {
        "sensor_msgs/msg/Image",
        "sensor_msgs/msg/CompressedImage",
        "sensor_msgs/msg/PointCloud2",
        "sensor_msgs/msg/LaserScan",
    }
)
MAX_BYTES = 256 << 20  # small topics beyond this (all of them, one log) are not kept

BLOCK_BYTES = 1 << 20  # raw payload per compressed block

RawItem = tuple[str, int, str, bytes]


@dataclass(frozen=True)
class _Block:
    """Consecutive messages: their payloads concatenated and lz4-compressed, their log times,
    ``(topic, type)`` indices and payload ends in arrays."""

    data: bytes
    times: np.ndarray  # int64 log time, ns
    kinds: np.ndarray  # int32 index into CachedTopics._kinds
    ends: np.ndarray  # int64 end offset of each payload in the decompressed data


@dataclass
class CachedTopics:
    """The raw messages of ``topics`` in the reader's order and the warnings their pass raised.

    :meth:`add` them in order; iterating gives them back, the same tuples (``bytes`` payloads)."""

    topics: frozenset[str]
    warnings: list[str] = field(default_factory=list)
    _kinds: list[tuple[str, str]] = field(default_factory=list)
    _kind_ids: dict[tuple[str, str], int] = field(default_factory=dict)
    _blocks: list[_Block] = field(default_factory=list)
    _pending: list[tuple[int, int, bytes]] = field(default_factory=list)
    _pending_bytes: int = 0

    def add(self, item: RawItem) -> None:
        topic, t, msgtype, raw = item
        kind = self._kind_ids.setdefault((topic, msgtype), len(self._kinds))
        if kind == len(self._kinds):
            self._kinds.append((topic, msgtype))
        self._pending.append((t, kind, bytes(raw)))
        self._pending_bytes += len(raw)
        if self._pending_bytes >= BLOCK_BYTES:
            self.seal()

    def seal(self) -> None:
        """Compress the messages added since the last block (the cache's last one)."""
        if not self._pending:
            return
        import lz4.frame

        times, kinds, raws = zip(*self._pending, strict=True)
        self._blocks.append(
            _Block(
                lz4.frame.compress(b"".join(raws)),
                np.array(times, np.int64),
                np.array(kinds, np.int32),
                np.cumsum([len(r) for r in raws], dtype=np.int64),
            )
        )
        self._pending, self._pending_bytes = [], 0

    def __len__(self) -> int:
        return sum(len(b.times) for b in self._blocks) + len(self._pending)

    def __iter__(self) -> Iterator[RawItem]:
        """The messages in the order they were added; it changes nothing, so the stages that
        run side by side can read them at the same time."""
        import lz4.frame

        for b in list(self._blocks):
            data = lz4.frame.decompress(b.data)
            start = 0
            for t, k, end in zip(b.times.tolist(), b.kinds.tolist(), b.ends.tolist(), strict=True):
                topic, msgtype = self._kinds[k]
                yield topic, t, msgtype, data[start:end]
                start = end
        for t, k, raw in list(self._pending):
            topic, msgtype = self._kinds[k]
            yield topic, t, msgtype, raw

    @property
    def nbytes(self) -> int:
        """Bytes held (compressed payloads and their arrays, pending messages)."""
        arrays = sum(len(b.data) + b.times.nbytes + b.kinds.nbytes + b.ends.nbytes
                     for b in self._blocks)  # fmt: skip
        return arrays + self._pending_bytes


_active: dict[tuple, CachedTopics | None] | None = None
_derived: dict[tuple, tuple[Any, list[str]]] = {}


@contextlib.contextmanager
def message_cache() -> Iterator[None]:
    """Keep the small topics of the logs read inside this block (one pipeline run)."""
    global _active
    outer = _active
    if outer is None:
        _active = {}
    try:
        yield
    finally:
        if outer is None:
            _active = None
            _derived.clear()


def log_key(path: Path) -> tuple:
    """The identity of a log file or bag folder: resolved path, size and modification time."""
    st = path.stat()
    return (str(path.resolve()), st.st_size, st.st_mtime_ns, st.st_ino)


def lookup(path: Path) -> CachedTopics | None:
    """The cached small topics of the log at ``path``; None when not cached."""
    if _active is None:
        return None
    try:
        return _active.get(log_key(path))
    except OSError:
        return None


def enabled() -> bool:
    return _active is not None


def store(path: Path, cached: CachedTopics) -> None:
    if _active is None:
        return
    cached.seal()
    try:
        _active[log_key(path)] = cached
    except OSError:
        pass


def memo(reader: _Reader, key: tuple, build: Callable[[], T]) -> T:
    """``build()`` (which reads ``reader``), once per log and ``key`` inside
    :func:`message_cache`; a later call returns the same object and repeats the warnings the
    build gave ``reader``. Callers must not change what it returns."""
    if _active is None:
        return build()
    try:
        k = (log_key(reader.path), key)
    except OSError:
        return build()
    if k in _derived:
        value, warnings = _derived[k]
        for w in warnings:
            reader.warn(w)
        return value
    with reader.capture_warnings() as warnings:
        value = build()
    _derived[k] = (value, warnings)
    return value
