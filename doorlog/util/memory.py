"""Hand freed heap memory back to the operating system (glibc's ``malloc_trim``).

A run frees most of what a stage allocated (decoded images, point clouds, tables) when the stage
ends, but glibc keeps freed blocks in its arenas, so the process's RSS only ever grows and the
next stage starts from the last one's high-water mark. The engine calls :func:`trim` after each
stage. On a 120 s session the memory carried into the last stage went from 698 to 544 MB; the
run's peak, reached inside a stage, moved less (742 to 688 MB in one run, 724 to 718 MB in
another). The outputs are the same. Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from functools import cache
from typing import Any


@cache
def _malloc_trim() -> Any | None:
    try:
        fn = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
    except (OSError, AttributeError):  # not glibc (musl, macOS, Windows)
        return None
    fn.argtypes = [ctypes.c_size_t]
    fn.restype = ctypes.c_int
    return fn


def trim() -> bool:
    """Return freed heap memory to the OS; True when glibc released some, False otherwise."""
    fn = _malloc_trim()
    return bool(fn(0)) if fn is not None else False
