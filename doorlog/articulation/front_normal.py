"""A slide's direction from its track and the perceived front, not the track alone.

A drawer slides along its front's normal and a sliding door within its panel's plane. The
handle track fixes the direction only up to its slowly varying bias over a short travel (a 3 mm
bias over 0.25 m tilts the line by 1-2.5 deg), while the grasp stage measures the front's normal
in every frame before the opening. :func:`refine_slide` combines the two as two Gaussian
estimates of the direction, each with its uncertainty:

* the track's: the line fit's direction with covariance ``s_d^2 I`` (2-D, normal to the line),
  ``s_d = sigma / sqrt(n_eff var_t)``: ``sigma`` the RMS distance to the line per axis,
  ``var_t`` the variance of the positions along it and ``n_eff = n (1 - rho) / (1 + rho)`` the
  effective number of observations of residuals with lag-1 autocorrelation ``rho`` (a
  correlated bias carries less information than independent noise);
* the front's: its normal, with standard deviation ``cfg.front_normal_deg`` (the perception's
  accuracy).

When the track's direction is within 3 combined widths of the normal (a drawer), the refined
direction is their precision-weighted mean; within 3 widths of the panel's plane (a sliding
door), only its part along the normal shrinks by the same weights; otherwise it is left as it
is. The model choice stays the positions' (:mod:`select`).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from doorlog.articulation.config import ArticulationConfig
from doorlog.articulation.models import PrismaticModel, _unit
from doorlog.articulation.select import Selection, fitted_rows

TRUNCATE = 3.0  # widths within which the track's direction counts as along / across the front


def front_normal(
    grasps: pd.DataFrame | None,
    first_point: np.ndarray,
    before_ns: int,
    radius: float = 0.1,
    min_frames: int = 3,
) -> tuple[np.ndarray, int] | None:
    """The median unit normal of the door whose handle the grasp stage saw within ``radius``
    of ``first_point`` in frames before ``before_ns``, and how many frames; None with fewer
    than ``min_frames`` (``grasps.parquet``'s columns, docs/geometry.md)."""
    cols = ["stamp_ns", "handle_x", "handle_y", "handle_z", "normal_x", "normal_y", "normal_z"]
    if grasps is None or not len(grasps) or not set(cols) <= set(grasps.columns):
        return None
    g = grasps[cols].dropna()
    g = g[g.stamp_ns < before_ns]
    hp = g[["handle_x", "handle_y", "handle_z"]].to_numpy(float)
    g = g[np.linalg.norm(hp - np.asarray(first_point, float), axis=1) < radius]
    if len(g) < min_frames:
        return None
    nrm = _unit(g[["normal_x", "normal_y", "normal_z"]].to_numpy(float))
    ref = nrm[0]
    nrm = nrm * np.where(nrm @ ref < 0, -1.0, 1.0)[:, None]  # one sign
    return _unit(np.median(nrm, axis=0)), len(g)


def effective_n(residuals: np.ndarray) -> float:
    """``n (1 - rho) / (1 + rho)`` from the lag-1 autocorrelation of (N, d) residuals taken in
    observation order (``rho`` clipped to [0, 0.99]); in [2, N]."""
    r = np.asarray(residuals, float)
    n = len(r)
    if n < 4:
        return float(n)
    r = r - r.mean(axis=0)
    den = float((r * r).sum())
    rho = float((r[1:] * r[:-1]).sum()) / den if den > 0 else 0.0
    rho = min(max(rho, 0.0), 0.99)
    return float(min(max(n * (1.0 - rho) / (1.0 + rho), 2.0), n))


def refine_slide(
    sel: Selection,
    points: np.ndarray,
    normal: np.ndarray | None,
    cfg: ArticulationConfig,
    frames: int = 0,
) -> Selection:
    """``sel`` with its selected prismatic model's direction refined on the front's ``normal``
    (in place; module docstring). ``points`` are those given to ``fit_all``; rows with a
    non-finite position are dropped and the release trim applied as the fit did."""
    if not cfg.front_normal_refine or sel.best != "prismatic" or normal is None:
        return sel
    fit = sel.fits["prismatic"]
    model = fit.model
    if not isinstance(model, PrismaticModel):
        return sel
    pts = np.asarray(points, float)[fitted_rows(sel, points)]
    w = np.asarray(fit.inliers, bool)
    if len(w) != len(pts):
        return sel
    held = pts[w] if w.sum() >= 5 else pts
    e = _unit(model.direction)
    centre = held.mean(axis=0)
    t = (held - centre) @ e
    perp = (held - centre) - np.outer(t, e)
    var_t = float(t.var())
    if len(held) < 5 or var_t <= 0:
        return sel
    sigma = math.sqrt(float((perp * perp).sum()) / (2 * len(held)))
    n_eff = effective_n(perp)
    s_d = sigma / math.sqrt(n_eff * var_t)  # rad
    s_n = math.radians(cfg.front_normal_deg)
    nrm = _unit(np.asarray(normal, float))
    nrm = nrm if nrm @ e >= 0 else -nrm
    angle = math.acos(min(float(nrm @ e), 1.0))
    gate = TRUNCATE * math.hypot(s_d, s_n)
    k = s_d**2 / (s_d**2 + s_n**2)  # the normal's weight
    if angle < gate:  # a drawer: the direction is the normal's
        new, kind = _unit(e + k * (nrm - e)), "along_normal"
    elif abs(0.5 * math.pi - angle) < gate:  # a sliding door: the direction lies in the panel
        new, kind = _unit(e - k * float(e @ nrm) * nrm), "in_panel"
    else:
        sel.warnings.append(
            f"front normal not used: the slide is {math.degrees(angle):.1f} deg from it, "
            "neither along it nor in the panel"
        )
        return sel
    a = centre + float((model.origin - centre) @ new) * new
    fit.model = PrismaticModel.from_row(np.concatenate([a, new]), pts, w.astype(float))
    fit.row = fit.model.to_row()
    sel.refined = {
        "by": "front_normal",
        "kind": kind,
        "frames": int(frames),
        "track_deg": round(math.degrees(s_d), 4),
        "normal_deg": cfg.front_normal_deg,
        "n_eff": round(n_eff, 1),
        "turned_deg": round(math.degrees(math.acos(min(float(new @ e), 1.0))), 4),
    }
    return sel
