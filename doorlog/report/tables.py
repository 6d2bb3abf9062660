"""Reading a processed log's output folder."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd


def read_table(folder: Path, name: str) -> pd.DataFrame | None:
    """``folder/name`` as a DataFrame, or None when the stage did not write it."""
    p = Path(folder) / name
    return pd.read_parquet(p) if p.is_file() else None


def read_json(folder: Path, name: str) -> dict:
    """``folder/name`` as a dict, or {} when absent."""
    p = Path(folder) / name
    return json.loads(p.read_text()) if p.is_file() else {}
