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

Not yet used by the pipeline: ``bench/leaf.py`` measures it on human demonstrations (issue 16).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

ANGLE_BIN_DEG = 2.0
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
    support, spread = np.zeros(len(s_i), bool), 0
    for s in s_i[plausible]:
        agree = np.abs(a - s * b) < tol  # distance of the line g(s) from each plane
        side = np.sign(np.median(sin[turned][agree]))  # the leaf turns one way
        agree &= np.sign(sin[turned]) == side
        # a static plane (a wall, another door) agrees with itself in every frame, at one
        # angle; the turning leaf agrees at many: count the angles, not the rows
        bins = np.unique(np.round(theta[agree] / ANGLE_BIN_DEG)).size
        if bins > spread:
            support, spread = agree, bins
    if spread * ANGLE_BIN_DEG < min_span_deg:
        return LeafFit(f"no hinge line that turned leaf planes agree on over {min_span_deg} deg")
    if support.sum() < min_rows:
        return LeafFit(f"no hinge line that {min_rows} turned leaf planes agree on")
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
