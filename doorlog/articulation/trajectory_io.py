"""Reading and writing handle trajectories.

Text (any suffix): one observation a line, whitespace-separated ``x y z [qx qy qz qw] [...]``;
blank lines and ``#`` comments are skipped; extra columns (e.g. ``width height`` of a tracked
marker) are ignored. Columns 4-7 are taken as a quaternion only when every row has at least
7 columns and they have unit norm. Parquet: columns ``x, y, z`` and optionally ``qx, qy, qz,
qw`` and ``stamp_ns``.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.errors import DoorlogError
from doorlog.util.atomic import atomic_path, write_parquet

log = logging.getLogger(__name__)

PARQUET_MAGIC = b"PAR1"


@dataclass
class Trajectory:
    """Handle positions (N, 3) [m], optional quaternions (N, 4) (x, y, z, w) and stamps [ns]."""

    positions: np.ndarray
    orientations: np.ndarray | None = None
    stamps_ns: np.ndarray | None = None
    source: str = ""
    warnings: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.positions)

    def head(self, n: int) -> Trajectory:
        """The first ``n`` observations."""
        return Trajectory(
            self.positions[:n],
            None if self.orientations is None else self.orientations[:n],
            None if self.stamps_ns is None else self.stamps_ns[:n],
            self.source,
        )


def read_trajectory(path: str | os.PathLike[str]) -> Trajectory:
    """Read a text or Parquet trajectory; bad input raises ``DoorlogError`` with the reason.

    Rows with NaN/inf values are dropped with a warning (kept in ``Trajectory.warnings``).
    """
    p = Path(path)
    if not p.exists():
        raise DoorlogError(f"{p}: no such file")
    if p.is_dir():
        raise DoorlogError(f"{p}: is a directory, expected a trajectory file")
    with open(p, "rb") as fh:
        magic = fh.read(4)
    traj = _read_parquet(p) if magic == PARQUET_MAGIC else _read_text(p)
    return _drop_nonfinite(traj)


def _read_text(p: Path) -> Trajectory:
    try:
        text = p.read_text()
    except UnicodeDecodeError as exc:
        raise DoorlogError(f"{p}: not a text trajectory (binary content)") from exc
    rows: list[list[float]] = []
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 3:
            raise DoorlogError(
                f"{p}:{lineno}: {len(parts)} column(s), expected at least 3 (x y z [qx qy qz qw])"
            )
        try:
            rows.append([float(v) for v in parts])
        except ValueError as exc:
            raise DoorlogError(f"{p}:{lineno}: non-numeric value in {line!r}") from exc
    if not rows:
        raise DoorlogError(f"{p}: no observations (empty file)")
    ncols = min(len(r) for r in rows)
    data = np.array([r[: max(3, min(ncols, 7))] for r in rows], float)
    positions = data[:, :3]
    orientations = None
    if ncols >= 7:
        quat = data[:, 3:7]
        norms = np.linalg.norm(quat, axis=1)
        finite = np.isfinite(norms)
        if finite.any() and np.all(np.abs(norms[finite] - 1.0) < 1e-2):
            orientations = quat
    return Trajectory(positions, orientations, None, str(p))


def _read_parquet(p: Path) -> Trajectory:
    try:
        df = pd.read_parquet(p)
    except Exception as exc:  # noqa: BLE001 - pyarrow raises many types for corrupt files
        raise DoorlogError(f"{p}: unreadable Parquet file: {exc}") from exc
    missing = [c for c in ("x", "y", "z") if c not in df.columns]
    if missing:
        raise DoorlogError(
            f"{p}: Parquet trajectory lacks column(s) {', '.join(missing)} "
            f"(has {', '.join(map(str, df.columns))})"
        )
    if len(df) == 0:
        raise DoorlogError(f"{p}: no observations (empty table)")
    try:
        positions = df[["x", "y", "z"]].to_numpy(float)
        quat_cols = ["qx", "qy", "qz", "qw"]
        orientations = (
            df[quat_cols].to_numpy(float) if all(c in df.columns for c in quat_cols) else None
        )
    except (TypeError, ValueError) as exc:
        raise DoorlogError(f"{p}: non-numeric trajectory columns: {exc}") from exc
    stamps = df["stamp_ns"].to_numpy("int64") if "stamp_ns" in df.columns else None
    return Trajectory(positions, orientations, stamps, str(p))


def _drop_nonfinite(traj: Trajectory) -> Trajectory:
    ok = np.all(np.isfinite(traj.positions), axis=1)
    if traj.orientations is not None:
        ok &= np.all(np.isfinite(traj.orientations), axis=1)
    if not ok.all():
        msg = f"{traj.source}: dropped {int((~ok).sum())} row(s) with NaN or inf values"
        log.debug(msg)
        traj.warnings.append(msg)
        traj.positions = traj.positions[ok]
        if traj.orientations is not None:
            traj.orientations = traj.orientations[ok]
        if traj.stamps_ns is not None:
            traj.stamps_ns = traj.stamps_ns[ok]
    if len(traj.positions) == 0:
        raise DoorlogError(f"{traj.source}: no valid observations (all rows NaN)")
    return traj


def trajectory_frame(traj: Trajectory) -> pd.DataFrame:
    """The Parquet layout of a trajectory: x, y, z[, qx, qy, qz, qw][, stamp_ns]."""
    df = pd.DataFrame(traj.positions, columns=["x", "y", "z"])
    if traj.orientations is not None:
        for i, c in enumerate(("qx", "qy", "qz", "qw")):
            df[c] = traj.orientations[:, i]
    if traj.stamps_ns is not None:
        df["stamp_ns"] = np.asarray(traj.stamps_ns, "int64")
    return df


def write_trajectory(traj: Trajectory, path: str | os.PathLike[str]) -> Path:
    """Write Parquet when ``path`` ends in ``.parquet``, else the whitespace text format."""
    p = Path(path)
    if p.suffix == ".parquet":
        return write_parquet(trajectory_frame(traj), p)
    cols = (
        traj.positions
        if traj.orientations is None
        else np.hstack([traj.positions, traj.orientations])
    )
    with atomic_path(p) as tmp:
        np.savetxt(tmp, cols, fmt="%.9f")
    return p
