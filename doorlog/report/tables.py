"""Reading a processed log's output folder: each Parquet table checked against its schema."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from doorlog.schemas import read_table, schema_of


def table_or_none(folder: Path, name: str) -> pd.DataFrame | None:
    """``folder/name`` (checked against its schema), or None when the stage did not write it."""
    p = Path(folder) / name
    return read_table(p, schema_of(name)) if p.is_file() else None
