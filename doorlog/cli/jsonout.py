"""``--json`` on every command: exactly one JSON document on stdout, messages on stderr.

With ``--json`` a command prints one JSON document (an object with the figures its text output
shows and the files it wrote; ``fit`` and ``map show`` an array, one object per item) and nothing
else on stdout, so ``doorlog X --json | jq`` works; progress bars, warnings and the
human-readable lines go to stderr. Non-finite numbers become ``null``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any

import typer

HELP = "Print one JSON document on stdout (messages go to stderr)."
JsonOpt = Annotated[bool, typer.Option("--json", help=HELP)]


def jsonable(o: Any) -> Any:
    """``o`` with numpy values as Python ones, paths as strings and NaN/inf as None."""
    if isinstance(o, dict):
        return {str(k): jsonable(v) for k, v in o.items()}
    if isinstance(o, list | tuple | set | frozenset):
        return [jsonable(v) for v in o]
    if hasattr(o, "tolist"):  # numpy arrays and scalars
        return jsonable(o.tolist())
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, Path):
        return str(o)
    if o is None or isinstance(o, bool | int | str):
        return o
    return str(o)


def emit(obj: Any) -> None:
    """Print ``obj`` as one line of strict JSON on stdout."""
    typer.echo(json.dumps(jsonable(obj), allow_nan=False))
