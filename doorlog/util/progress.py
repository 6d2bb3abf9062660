"""Progress bars that respect ``--quiet`` (env ``DOORLOG_QUIET=1``) and non-interactive output."""

from __future__ import annotations

import os
import sys
from typing import Any

from tqdm import tqdm


def quiet() -> bool:
    return os.environ.get("DOORLOG_QUIET") == "1"


def progress(**kwargs: Any) -> tqdm:
    """A tqdm bar on stderr, disabled when quiet or when stderr is not a terminal."""
    disable = quiet() or not sys.stderr.isatty()
    return tqdm(file=sys.stderr, disable=disable, dynamic_ncols=True, **kwargs)
