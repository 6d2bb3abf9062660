"""Decode ahead: a stream produced in a background thread while the caller works on it.

Decompressing and decoding a log's images is a fixed cost of every pass; with a second core it
overlaps the stage's own work (zstd, numpy and onnxruntime release the GIL). At most ``depth``
items wait, so memory stays bounded however long the log. The items and their order are those of
the stream; an exception in it is raised in the caller at the same point.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")
_END = object()


def prefetch(items: Iterable[T], depth: int = 4) -> Iterator[T]:
    """``items``, produced up to ``depth`` ahead in a thread. Closing the returned generator early
    stops the thread."""
    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(x: object) -> bool:
        while not stop.is_set():
            try:
                q.put(x, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    it = iter(items)

    def work() -> None:
        try:
            for x in it:
                if not put((x, None)):
                    return
        except BaseException as exc:  # noqa: BLE001 - handed to the caller
            put((_END, exc))
            return
        finally:
            close = getattr(it, "close", None)
            if close is not None:
                close()  # the stream's own clean-up runs in the thread that ran it
        put((_END, None))

    t = threading.Thread(target=work, name="doorlog-prefetch", daemon=True)
    t.start()
    try:
        while True:
            x, exc = q.get()
            if x is _END:
                if exc is not None:
                    raise exc
                return
            yield x
    finally:
        stop.set()
        t.join()
