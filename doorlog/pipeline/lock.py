"""One writer per output folder: an advisory lock on ``DIR/.doorlog/lock``.

The lock is an ``flock`` on an open file, so the kernel releases it when its holder exits, even on
SIGKILL: there is never a stale lock to clean up. The file names the holder (pid, host, command,
start time) so a second run can say who has the folder. Re-entrant within one process.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from doorlog.errors import DoorlogError

STATE_DIR = ".doorlog"
_held: dict[str, tuple[int, int]] = {}  # resolved folder -> (fd, depth)


def lock_path(out: Path) -> Path:
    return out / STATE_DIR / "lock"


def _holder(path: Path) -> str:
    try:
        h = json.loads(path.read_text() or "{}")
    except (OSError, ValueError):
        return "another process"
    since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(h.get("since", 0)))
    return f"pid {h.get('pid', '?')} on {h.get('host', '?')} ({h.get('what', 'doorlog')}, since {since})"


@contextlib.contextmanager
def folder_lock(out: Path, what: str = "") -> Iterator[None]:
    """Hold ``out``'s lock for the block, or raise :class:`DoorlogError` naming the holder."""
    if out.exists() and not out.is_dir():
        raise DoorlogError(f"--out {out}: exists and is not a folder")
    key = str(out.resolve())
    if key in _held:
        fd, depth = _held[key]
        _held[key] = (fd, depth + 1)
        try:
            yield
        finally:
            _held[key] = (fd, _held[key][1] - 1)
        return
    path = lock_path(out)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise DoorlogError(f"--out {out}: cannot create its lock file ({exc.strerror})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise DoorlogError(
            f"{out} is in use by {_holder(path)}: wait for it to finish or choose another --out"
        ) from None
    info = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "since": time.time(),
        "what": what or " ".join(["doorlog", *sys.argv[1:]])[:300],
    }
    os.ftruncate(fd, 0)
    os.write(fd, json.dumps(info).encode())
    _held[key] = (fd, 1)
    try:
        yield
    finally:
        del _held[key]
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
        os.close(fd)  # closing the descriptor releases the flock
