"""Atomic file output: write to a temporary name in the same folder, then rename."""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pandas as pd


def temp_beside(final: Path) -> Path:
    """A new empty temporary file beside ``final``, with the permissions a plain open would give."""
    fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    return Path(tmp)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is renamed to ``path``.

    On any exception the temporary file is removed, so a killed or failed writer never leaves a
    valid-looking half-written output.
    """
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp_path = temp_beside(final)
    try:
        yield tmp_path
        _stall("before", final)
        os.replace(tmp_path, final)
        _stall("after", final)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


STALL_ENV = "DOORLOG_TEST_STALL"


def _stall(when: str, final: Path) -> None:
    """Fault injection for the kill tests: with ``DOORLOG_TEST_STALL=before:NAME`` (or
    ``after:NAME``) the process announces on stderr that it is about to rename (or has renamed)
    the output ``NAME`` and waits there, so a test can kill it at that exact point."""
    spec = os.environ.get(STALL_ENV)
    if spec and spec == f"{when}:{final.name}":
        print(f"doorlog-test-stall {when} {final}", file=sys.stderr, flush=True)
        time.sleep(float(os.environ.get("DOORLOG_TEST_STALL_S", "120")))


def write_parquet(df: pd.DataFrame, path: str | os.PathLike[str]) -> Path:
    """Write ``df`` to ``path`` as Parquet atomically and return the path."""
    with atomic_path(path) as tmp:
        df.to_parquet(tmp, index=False)
    return Path(path)
