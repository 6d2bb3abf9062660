"""``doorlog.util.memory.trim``: freed heap memory goes back to the OS between stages (glibc)."""

from __future__ import annotations

import ctypes
import platform
import threading

import numpy as np
import psutil
import pytest

from doorlog.util import memory


def _rss() -> int:
    return psutil.Process().memory_info().rss


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="malloc_trim is glibc's")
def test_trim_gives_back_what_threads_freed():
    # blocks of many sizes under the mmap threshold, allocated in a thread (its own arena, as the
    # decoding threads do) and freed: glibc keeps them until trimmed
    def churn(keep: list) -> None:
        keep.extend(np.ones(n, np.uint8) for n in range(20_000, 120_000, 50) for _ in range(2))

    memory.trim()
    base = _rss()
    keep: list = []
    t = threading.Thread(target=churn, args=(keep,))
    t.start()
    t.join()
    grown = _rss() - base
    del keep[:]
    held = _rss() - base
    assert memory.trim() is True
    after = _rss() - base
    assert grown > 200 << 20  # about 280 MB of blocks was allocated
    assert after < held and after < 0.2 * grown


def test_trim_without_glibc_does_nothing(monkeypatch):
    def no_libc(*_a, **_k):
        raise OSError("no libc here")

    memory._malloc_trim.cache_clear()
    monkeypatch.setattr(ctypes, "CDLL", no_libc)
    try:
        assert memory.trim() is False
    finally:
        memory._malloc_trim.cache_clear()
