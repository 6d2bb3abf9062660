"""A hinged door's axis from its leaf, not its handle: for when a hand hides the handle.

While a person opens a door, the hand and arm cover the handle for most of the motion, but the
leaf stays in view, and the grasp stage segments its plane in every frame (``features.parquet``
door rows: the plane's normal and centroid in odom). Every plane of a leaf turning about a
vertical hinge passes through the hinge line, and the closed leaf's plane holds the closed
handle's foot ``p0`` (the handle ``h0`` moved ``standoff`` onto the front along its inward
normal ``n0``). With the horizontal tangent ``t = z x n0`` the hinge is ``g = p0 + s t`` for
one unknown ``s``, and each turned plane ``(n_i, c_i)`` gives
``s_i = n_i . (c_i - p0) / (n_i . t)``. Planes of other doors facing the same way are not
turned and give no estimate; a static plane facing elsewhere (a wall, another door) agrees with
one ``s`` in every frame but at one angle, so the consensus counts the leaf angles an ``s`` is
agreed on at, not rows. :func:`leaf_hinge` refines that ``s`` by least squares over its planes
and returns the hinge, the radius (closed handle to axis), the axis (oriented so that the
opening turns positively) and the leaf's angle at each agreeing frame.

The articulation stage uses it for human demonstrations (:func:`door_leaf`, :func:`leaf_result`):
when the leaf's planes agree on a hinge, the door is revolute about it, whatever the (often
short, hand-covered) handle track alone suggested. ``bench/leaf.py`` measures it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

from doorlog.detect.classes import HANDLE
from doorlog.schemas import FEATURES, GRASPS, read_table

ANGLE_BIN_DEG = 2.0
MIN_MONOTONIC = 0.5  # rank correlation of the leaf's angle with time
EARLY_NS = 500_000_000  # the handle track's first half second: the closed front
LEAD_NS = 2_000_000_000  # leaf planes from this long before the opening's first point
NEAR_M = 0.05  # grasp rows this close to the closed handle are its own
NORMAL = ["normal_odom_x", "normal_odom_y", "normal_odom_z"]
CENTROID = ["centroid_odom_x", "centroid_odom_y", "centroid_odom_z"]


@dataclass
class LeafFit:
    """The hinge found from the leaf's planes (``status`` says why not when not ``ok``)."""

    status: str
    hinge: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))  # at h0's height
    axis: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    radius: float = math.nan
    stamp_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    angle: np.ndarray = field(default_factory=lambda: np.zeros(0))  # rad, opening positive
    rms_m: float = math.nan  # distance of the hinge line from the agreeing planes

    def agrees(self, fitted: dict, within: float) -> bool:
        """Whether a fit (``articulation.json`` fields) is revolute with its hinge (horizontal)
        within ``within`` of this one's."""
        if fitted.get("model") != "revolute" or self.status != "ok":
            return False
        centre = np.asarray(fitted["params"]["center"], float)
        return bool(np.linalg.norm(centre[:2] - self.hinge[:2]) <= within)


def leaf_hinge(
    doors: pd.DataFrame,
    handle0: np.ndarray,
    normal0: np.ndarray,
    min_angle_deg: float = 8.0,
    tol: float = 0.03,
    radius_range: tuple[float, float] = (0.15, 1.5),
    min_rows: int = 8,
    min_span_deg: float = 15.0,
    standoff: float = 0.0,
) -> LeafFit:
    """The hinge of the door whose closed handle is ``handle0``, ``standoff`` in front of a
    front with inward normal ``normal0``, from door-plane rows (``stamp_ns``,
    ``normal_odom_*``, ``centroid_odom_*``)."""
    h0 = np.asarray(handle0, float)
    n0 = np.array([normal0[0], normal0[1], 0.0], float)
    if not np.all(np.isfinite(n0)) or np.linalg.norm(n0) < 1e-6 or not len(doors):
        return LeafFit("no closed front or no door planes")
    n0 /= np.linalg.norm(n0)
    t = np.cross([0.0, 0.0, 1.0], n0)
    n = doors[NORMAL].to_numpy(float).copy()
    n[:, 2] = 0.0
    norm = np.linalg.norm(n, axis=1)
    ok = np.isfinite(norm) & (norm > 0.5)
    n[ok] /= norm[ok, None]
    c = doors[CENTROID].to_numpy(float)
    sin = np.cross(n0, n)[:, 2]
    turned = ok & np.all(np.isfinite(c), axis=1)
    turned &= np.abs(sin) >= math.sin(math.radians(min_angle_deg))
    if turned.sum() < min_rows:
        return LeafFit(f"the leaf was seen turned in {int(turned.sum())} frames (< {min_rows})")
    p0 = h0 + standoff * n0  # the closed handle's foot on the front
    a = np.einsum("ij,ij->i", n[turned], c[turned] - p0)  # s_i * b_i
    b = n[turned] @ t
    s_i = a / b
    plausible = (np.abs(s_i) >= radius_range[0]) & (np.abs(s_i) <= radius_range[1])
    theta = np.degrees(np.arctan2(sin[turned], n[turned] @ n0))
    support, spread = _consensus(a, b, s_i[plausible], np.sign(sin[turned]), theta, tol)
    if spread * ANGLE_BIN_DEG < min_span_deg:
        return LeafFit(f"no hinge line that turned leaf planes agree on over {min_span_deg} deg")
    s0 = float(np.sum(a[support] * b[support]) / np.sum(b[support] ** 2))
    stamps = doors.stamp_ns.to_numpy()[turned]
    support = _one_per_frame(stamps, np.abs(a - s0 * b), support)
    if support.sum() < min_rows:
        return LeafFit(f"no hinge line that {min_rows} turned leaf planes agree on")
    rho = float(spearmanr(stamps[support], np.abs(theta[support])).statistic)
    if not rho >= MIN_MONOTONIC:  # a leaf opens: its angle grows with time
        return LeafFit(f"the agreeing planes' angles do not grow with time (rank corr {rho:.2f})")
    # least squares over the agreeing planes. The axis really lies half the leaf's thickness
    # behind the face (a_i = s b_i + d (cos_i - 1)), but over angles below 90 deg that term is
    # too small to tell from the planes' noise (fitted, d came out -7 to +17 cm): d = 0
    rows = np.flatnonzero(turned)[support]
    cos = n[rows] @ n0
    s = float(np.sum(a[support] * b[support]) / np.sum(b[support] ** 2))
    resid = a[support] - s * b[support]
    hinge = p0 + s * t
    radius = float(np.linalg.norm((h0 - hinge)[:2]))
    if not radius_range[0] <= radius <= radius_range[1]:
        return LeafFit(f"hinge {radius:.2f} m from the handle (outside {radius_range})")
    direction = float(np.sign(np.median(sin[turned][support])))
    angle = direction * np.arctan2(np.cross(n0, n[rows])[:, 2], cos)
    order = np.argsort(doors.stamp_ns.to_numpy()[rows], kind="stable")
    return LeafFit(
        "ok",
        hinge,
        np.array([0.0, 0.0, direction]),
        radius,
        doors.stamp_ns.to_numpy()[rows][order],
        angle[order],
        float(np.sqrt(np.mean(resid**2))),
    )


def _consensus(
    a: np.ndarray,
    b: np.ndarray,
    candidates: np.ndarray,
    side: np.ndarray,
    theta: np.ndarray,
    tol: float,
) -> tuple[np.ndarray, int]:
    """The planes that agree (within ``tol``, turned one way) on the candidate hinge offset they
    agree on over the most ``ANGLE_BIN_DEG`` bins of leaf angle, and that number of bins: a
    static plane (a wall, another door) agrees with itself in every frame but at one angle."""
    support, spread = np.zeros(len(a), bool), 0
    for s in candidates:
        agree = np.abs(a - s * b) < tol  # distance of the line g(s) from each plane
        agree &= side == np.sign(np.median(side[agree]))  # the leaf turns one way
        bins = np.unique(np.round(theta[agree] / ANGLE_BIN_DEG)).size
        if bins > spread:
            support, spread = agree, bins
    return support, spread


def _one_per_frame(stamps: np.ndarray, dist: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Of the ``keep`` rows, per stamp the one nearest the hinge line (a frame sees one leaf)."""
    idx = np.flatnonzero(keep)
    order = idx[np.lexsort((dist[idx], stamps[idx]))]
    _, first = np.unique(stamps[order], return_index=True)
    out = np.zeros(len(keep), bool)
    out[order[first]] = True
    return out


def closed_front(
    grasps: pd.DataFrame, handle0: np.ndarray, start_ns: int, held: np.ndarray | None
) -> tuple[np.ndarray, float]:
    """The opened handle's front (inward normal) and its height in front of it, from the ok
    grasp rows within ``NEAR_M`` of the closed handle in the opening's first half second; the
    normal is ``held`` (the grasp stage's before the motion) when given. ``(NaN, 0)`` when
    unknown."""
    ok = grasps[(grasps.status == "ok") & (grasps.stamp_ns <= start_ns + EARLY_NS)]
    pos = ok[["handle_x", "handle_y", "handle_z"]].to_numpy(float)
    early = ok[np.linalg.norm(pos - np.asarray(handle0, float), axis=1) < NEAR_M]
    height = early.handle_height_m.to_numpy(float)
    height = height[np.isfinite(height)]
    standoff = float(np.median(height)) if height.size else 0.0
    normal = held
    if normal is None and len(early):
        normal = np.median(early[["normal_x", "normal_y", "normal_z"]].to_numpy(float), axis=0)
    if normal is None or not np.all(np.isfinite(normal)):
        return np.full(3, np.nan), 0.0
    return np.asarray(normal, float), standoff


def door_leaf(
    folder: Path, pts: np.ndarray, start_ns: int, held: np.ndarray | None = None
) -> LeafFit:
    """:func:`leaf_hinge` on a run folder: the closed handle is the opening's first point (at
    ``start_ns``) on :func:`closed_front`, the leaf's planes the ok door rows of
    ``features.parquet`` from ``LEAD_NS`` before the opening on."""
    path, gpath = folder / FEATURES.file, folder / GRASPS.file
    if not len(pts) or not path.is_file() or not gpath.is_file():
        return LeafFit("no door planes or grasps (features.parquet, grasps.parquet)")
    normal, standoff = closed_front(read_table(gpath, GRASPS), pts[0], start_ns, held)
    feats = read_table(path, FEATURES)
    start = int(start_ns)
    planes = feats[(feats["class"] != HANDLE) & (feats.status == "ok")]
    planes = planes[planes.stamp_ns >= start - LEAD_NS]
    return leaf_hinge(planes, pts[0], normal, standoff=standoff)


def leaf_result(fit: LeafFit, handle0: np.ndarray, base: dict) -> dict:
    """``articulation.json``'s fields for the revolute model the leaf gives: ``base`` (the
    handle track's fit, ``Selection.to_dict``) with the model, its parameters and the decision
    replaced; the BIC terms stay the track's."""
    from doorlog.articulation.models import RevoluteModel

    centre = np.array([fit.hinge[0], fit.hinge[1], float(handle0[2])])
    ref = np.array([handle0[0] - centre[0], handle0[1] - centre[1], 0.0])
    model = RevoluteModel(
        centre, fit.axis.copy(), fit.radius, ref / np.linalg.norm(ref),
        (0.0, float(fit.angle.max())),
    )  # fmt: skip
    span = float(np.degrees(fit.angle.max() - fit.angle.min()))
    note = (f"model from the door leaf's planes: {len(fit.angle)} frames over {span:.0f} deg agree "
            f"on a hinge {fit.radius:.2f} m from the handle (the track alone chose "
            f"{base['model']})")  # fmt: skip
    return {
        **base,
        "model": "revolute",
        "posterior": {"rigid": 0.0, "prismatic": 0.0, "revolute": 1.0},
        "params": model.params(),
        "decided_by": "leaf",
        "refined": {"leaf": {"frames": len(fit.angle), "span_deg": span, "rms_m": fit.rms_m}},
        "warnings": [*base.get("warnings", []), note],
    }
