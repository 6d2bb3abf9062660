"""How hard the robot fought the door: the hand force along the opening decomposed into the door's
radial and tangential directions from the fitted model (revolute: about the axis; prismatic: the
tangential direction is the slide, the radial part is the rest)."""

from __future__ import annotations

import numpy as np
import pandas as pd


def decompose(points: np.ndarray, forces: np.ndarray, kind: str, params: dict) -> pd.DataFrame:
    """Per sample: tangential (signed) and radial (signed, + away from the axis) force, N."""
    if kind == "revolute":
        c = np.asarray(params["center"], float)
        n = np.asarray(params["axis"], float)
        n = n / np.linalg.norm(n)
        r = points - c
        r = r - (r @ n)[:, None] * n
        radial = r / np.maximum(np.linalg.norm(r, axis=1, keepdims=True), 1e-9)
        tangent = np.cross(n, radial)
    elif kind == "prismatic":
        e = np.asarray(params["direction"], float)
        tangent = np.broadcast_to(e / np.linalg.norm(e), points.shape)
        perp = forces - (forces * tangent).sum(1, keepdims=True) * tangent
        radial = perp / np.maximum(np.linalg.norm(perp, axis=1, keepdims=True), 1e-9)
    else:
        raise ValueError(f"no decomposition for a {kind} model")
    return pd.DataFrame(
        {
            "tangential_n": (forces * tangent).sum(1),
            "radial_n": (forces * radial).sum(1),
            "magnitude_n": np.linalg.norm(forces, axis=1),
        }
    )


def summary(df: pd.DataFrame) -> dict:
    if not len(df):
        return {"peak_radial_n": np.nan, "mean_radial_n": np.nan, "mean_abs_tangential_n": np.nan}
    return {
        "peak_radial_n": float(df.radial_n.abs().max()),
        "mean_radial_n": float(df.radial_n.abs().mean()),
        "mean_abs_tangential_n": float(df.tangential_n.abs().mean()),
    }
