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

The trajectories stage uses it for human demonstrations (:func:`leaf_trajectory`): the closed
handle (:func:`doorlog.manip.human.closed_handle`) turned with the leaf is the trajectory, the
hinge refined by the handle seen at rest once the person let go (:func:`chord_hinge`) or else by
the handle seen while the leaf turned (:func:`depth_hinge`: the axis's depth behind the front), reaching
back to the closed leaf when the handle was first seen with the door open
(:func:`earlier_leaf`), a drawer's front instead when no leaf turns
(:mod:`doorlog.manip.slide`); :func:`follows_leaf` tells the moving handle. The articulation
stage turns the leaf into the model (:func:`leaf_result`). ``bench/leaf.py`` measures it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

from doorlog.detect.classes import HANDLE
from doorlog.geometry.grasp import rot_z
from doorlog.manip.opening import CENTROID, MIN_MONOTONIC, MONOTONE_DEG, NORMAL, monotone

ANGLE_BIN_DEG = 2.0
NEAR_M = 0.05  # grasp rows this close to the closed handle are its own
EARLIER_MIN_DEG = 5.0  # earlier_leaf: a handle first seen this far open was not seen closed
EARLIER_RANGE_DEG = 120.0  # ... and planes up to this much less open can be the leaf
EARLIER_GATE_M = 0.1  # ... holding the hinge line this nearly
CHORD_GATE_M = 0.06  # the opened handle: ok grasp rows this near the leaf's prediction
CHORD_AGREE_M = 0.03  # ... whose hinge lies this near an axis the planes allow
PLANES_AGREE_M = 0.05  # a hinge from the planes and the turning handle: this near the planes' one
# ... turned at least this far: the chord's hinge is off by about the handles' error (~5 mm) over
# sin(angle / 2), under the planes' 1-2 cm from about 30 deg on
MIN_CHORD_DEG = 30.0
DEPTH_RANGE_M = (0.0, 0.05)  # depth_hinge: the axis behind the front (a leaf up to 10 cm thick)
MAX_TRIMS = 4  # ... fits, each without the planes the last one left farther than its tol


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
    # the closed front, then the agreeing planes at ``stamp_ns``: (N + 1, 4) rows of horizontal
    # inward normal and a point on the plane (x, y)
    planes: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))

    def summary(self, closed: np.ndarray) -> dict:
        """``trajectory_summary.json``'s ``leaf`` (an ok fit, ``closed`` its closed handle)."""
        return {
            "status": self.status,
            "hinge": self.hinge.tolist(),
            "axis": self.axis.tolist(),
            "radius_m": float(self.radius),
            "rms_m": float(self.rms_m),
            "leaf_frames": int(len(self.angle)),
            "span_deg": float(np.degrees(self.angle.max() - self.angle.min())),
            "max_angle_deg": float(np.degrees(self.angle.max())),
            "closed": np.asarray(closed, float).tolist(),
            "kind": "hinge",
        }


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
    support = monotone(stamps, np.abs(theta), support)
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
        np.vstack([np.r_[n0[:2], p0[:2]], np.column_stack([n[rows, :2], c[rows, :2]])[order]]),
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
    grasps: pd.DataFrame, handle0: np.ndarray, window: tuple[int, int], held: np.ndarray | None
) -> tuple[np.ndarray, float]:
    """The closed handle's front (inward normal) and its height in front of it, from the ok
    grasp rows within ``NEAR_M`` of ``handle0`` in the frames ``window`` (first, last stamp)
    it was found in; the normal is ``held`` (the grasp stage's before the motion) when given.
    ``(NaN, 0)`` when unknown."""
    stamp = grasps.stamp_ns.to_numpy()
    ok = grasps[(grasps.status == "ok") & (stamp >= window[0]) & (stamp <= window[1])]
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
    grasps: pd.DataFrame,
    features: pd.DataFrame,
    closed: dict,
    from_ns: int,
    held: np.ndarray | None = None,
) -> LeafFit:
    """:func:`leaf_hinge` for a demonstration: the closed handle ``closed`` (``x, y, z`` and
    the ``stamp_ns``/``until_ns`` of its frames, :func:`doorlog.manip.human.closed_handle`) on
    :func:`closed_front`, the leaf's planes the ok door rows of ``features`` (the grasp
    stage's ``features.parquet``) from ``from_ns`` on."""
    h0 = _xyz(closed)
    window = (int(closed["stamp_ns"]), int(closed["until_ns"]))
    normal, standoff = closed_front(grasps, h0, window, held)
    planes = features[(features["class"] != HANDLE) & (features.status == "ok")]
    planes = planes[planes.stamp_ns >= int(from_ns)]
    return leaf_hinge(planes, h0, normal, standoff=standoff)


def leaf_positions(fit: LeafFit, handle0: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(N, 3) handle positions with the leaf turned by ``angle`` (rad, opening positive) about
    the fitted hinge from the closed handle ``handle0``: the handle keeps its height."""
    h0 = np.asarray(handle0, float)
    th = np.asarray(angle, float) * fit.axis[2]
    v = h0[:2] - fit.hinge[:2]
    c, s = np.cos(th), np.sin(th)
    return np.column_stack(
        [fit.hinge[0] + c * v[0] - s * v[1], fit.hinge[1] + s * v[0] + c * v[1],
         np.full(len(th), h0[2])]
    )  # fmt: skip


def leaf_offset(fit: LeafFit, h0: np.ndarray, angle: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """(N,) distance of each of ``pos`` (N, 3) from the closed handle ``h0`` turned by its
    ``angle`` about the fitted hinge or about the nearest axis the leaf's planes allow
    (``DEPTH_RANGE_M`` behind its front, :func:`_family`): the fitted hinge lies on the front's
    line, centimetres beside a thick leaf's axis, and more so the wider the door opened."""
    g0, v = _family(fit.planes)
    hinges = [fit.hinge] + [np.r_[g0 + d * v, fit.hinge[2]] for d in np.linspace(*DEPTH_RANGE_M, 6)]
    pos = np.asarray(pos, float)
    return np.min([np.linalg.norm(pos - leaf_positions(replace(fit, hinge=h), h0, angle), axis=1)
                   for h in hinges], axis=0)  # fmt: skip


def chord_hinge(h0: np.ndarray, h1: np.ndarray, angle: float) -> np.ndarray:
    """The vertical axis (x, y) about which a turn by ``angle`` (rad, about +z) takes the
    point ``h0`` to ``h1`` (horizontal parts): on the chord's bisector, ``cot(angle/2)/2``
    chords from its middle."""
    a, b = np.asarray(h0, float)[:2], np.asarray(h1, float)[:2]
    c = b - a
    return (a + b) / 2 + np.array([-c[1], c[0]]) / (2 * math.tan(angle / 2))


def bisector_hinge(
    h0: np.ndarray, h1: np.ndarray, planes: np.ndarray
) -> tuple[np.ndarray, float] | None:
    """(x, y, depth) of the axis on the chord's bisector (as far from the closed handle ``h0``
    as from the opened one ``h1``, horizontal parts) that passes the same distance, its depth,
    from every one of the leaf's ``planes`` (:func:`_family`); None when the two lines do not
    cross. Unlike :func:`chord_hinge` it needs no angle: the leaf's angle at rest, seen
    edge-on, comes out 2-3 deg short at 65-85 deg in some sessions."""
    g0, v = _family(planes)
    a, b = np.asarray(h0, float)[:2], np.asarray(h1, float)[:2]
    c = b - a
    m = np.column_stack([v, -np.array([-c[1], c[0]])])
    if abs(np.linalg.det(m)) < 1e-12:
        return None
    depth, _ = np.linalg.solve(m, (a + b) / 2 - g0)
    return g0 + depth * v, float(depth)


def rest_angle(angle: np.ndarray, frames: int) -> float:
    """The leaf's angle at rest (``angle`` in time order, rad): the median of its angles since
    it first came within ``MONOTONE_DEG`` / 2 of its last ``3 * frames`` frames' median. A leaf
    opened far is seen nearly edge-on, a narrow strip whose plane tilts a few degrees in some
    frames (mostly one way); the last few frames alone can be those. A leaf still opening
    there (those angles' rank correlation with time ``MIN_MONOTONIC`` or more: it was not seen
    at rest) keeps its last ``frames`` frames' median."""
    last = float(np.median(angle[-3 * frames :]))
    since = int(np.argmax(np.abs(angle - last) <= math.radians(MONOTONE_DEG / 2)))
    rest = angle[since:]
    if np.ptp(rest) == 0:  # one plane seen again and again (no rank correlation to take)
        return float(rest[0])
    if len(rest) < 3 or spearmanr(np.arange(len(rest)), rest).statistic >= MIN_MONOTONIC:
        return float(np.median(angle[-frames:]))
    return float(np.median(rest))


def opened_handle(
    grasps: pd.DataFrame, fit: LeafFit, h0: np.ndarray, frames: int, gate: float
) -> tuple[np.ndarray, float] | None:
    """The handle where the leaf came to rest, and the leaf's angle there
    (:func:`rest_angle`): the last ``frames`` frames
    (:func:`doorlog.manip.human.steady_position`) of ok grasp rows within ``gate`` of the closed
    handle turned to that angle, after the leaf got within ``MONOTONE_DEG`` / 5 of it (the
    person lets go and leaves; a hand on the handle covers it). None with fewer frames."""
    final = rest_angle(fit.angle, frames)
    rest = fit.stamp_ns[np.abs(fit.angle - final) <= math.radians(MONOTONE_DEG / 5)]
    from doorlog.manip.human import grasp_positions, steady_position

    rows = grasp_positions(
        grasps[(grasps.status == "ok") & (grasps.stamp_ns.to_numpy() >= rest.min())]
    )
    at = np.full(len(rows), final)
    rows = rows[leaf_offset(fit, h0, at, rows[["x", "y", "z"]].to_numpy()) <= gate]
    if rows.stamp_ns.nunique() < frames:
        return None
    return steady_position(rows, frames, first=False)[0], final


def leaf_agrees(leaf: dict, fitted: dict, within: float) -> bool:
    """Whether a fit (``articulation.json`` fields) is revolute with its hinge (horizontal)
    within ``within`` of the leaf's (``trajectory_summary.json`` ``leaf``)."""
    if fitted.get("model") != "revolute" or leaf.get("status") != "ok":
        return False
    centre = np.asarray(fitted["params"]["center"], float)
    return bool(np.linalg.norm(centre[:2] - np.asarray(leaf["hinge"], float)[:2]) <= within)


def leaf_result(leaf: dict, handle0: np.ndarray, base: dict) -> dict:
    """``articulation.json``'s fields for the revolute model the leaf gives (``leaf``, as
    :func:`leaf_trajectory` summarises it; ``handle0`` the closed handle): ``base`` (the
    handle track's fit, ``Selection.to_dict``) with the model, its parameters and the decision
    replaced; the BIC terms stay the track's."""
    from doorlog.articulation.models import RevoluteModel

    hinge = np.asarray(leaf["hinge"], float)
    centre = np.array([hinge[0], hinge[1], float(handle0[2])])
    ref = np.array([handle0[0] - centre[0], handle0[1] - centre[1], 0.0])
    model = RevoluteModel(
        centre, np.asarray(leaf["axis"], float), float(leaf["radius_m"]),
        ref / np.linalg.norm(ref), (0.0, math.radians(float(leaf["max_angle_deg"]))),
    )  # fmt: skip
    frames, span = int(leaf["leaf_frames"]), float(leaf["span_deg"])
    note = (f"model from the door leaf's planes: {frames} frames over {span:.0f} deg agree "
            f"on a hinge {float(leaf['radius_m']):.2f} m from the handle (the track alone chose "
            f"{base['model']})")  # fmt: skip
    return {
        **base,
        "model": "revolute",
        "posterior": {"rigid": 0.0, "prismatic": 0.0, "revolute": 1.0},
        "params": model.params(),
        "decided_by": "leaf",
        "refined": {"leaf": {"frames": frames, "span_deg": span, "rms_m": leaf["rms_m"]}},
        "warnings": [*base.get("warnings", []), note],
    }


def _family(planes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(g0, v)``: the vertical axes ``g(d) = g0 + d v`` (x, y) that pass ``d`` from every one
    of ``planes`` (rows of inward normal and point, x y): ``n_i . g = n_i . c_i + d`` by least
    squares."""
    nn, cc = planes[:, :2], planes[:, 2:]
    pinv = np.linalg.pinv(nn)
    return pinv @ np.einsum("ij,ij->i", nn, cc), pinv @ np.ones(len(nn))


def depth_hinge(
    fit: LeafFit, grasps: pd.DataFrame, h0: np.ndarray, frames: int, tol: float = 0.03
) -> tuple[np.ndarray, float | None, np.ndarray]:
    """The hinge (x, y), its depth behind the leaf's front and which of ``fit.planes`` agree
    with it, from the leaf's planes and the handle seen turning with it; with such rows in
    fewer than ``frames`` frames the depth is None and the hinge the planes' meeting point.

    An axis ``d`` behind the front passes ``d`` from every plane of the leaf
    (:func:`_family`: ``g(d) = g0 + d v``). An ok grasp row within ``CHORD_GATE_M`` of the
    planes' prediction while the leaf is ``MIN_CHORD_DEG`` or more open is the closed handle
    ``h0`` turned about ``g(d)``: ``x - R h0 = (I - R) g(d)`` gives one ``d`` per row by least
    squares. Their median, within ``DEPTH_RANGE_M``, places the hinge; planes farther than
    ``tol`` from that axis (less ``d``: a wall or the leaf's edge seen side-on near 90 deg) are
    dropped and the axis found again, until none is (their angles are off too: 5-10 deg
    measured)."""
    stamp = grasps.stamp_ns.to_numpy()
    ok = grasps[(grasps.status == "ok") & (stamp >= fit.stamp_ns[0]) & (stamp <= fit.stamp_ns[-1])]
    th = np.interp(ok.stamp_ns.to_numpy(), fit.stamp_ns, fit.angle)
    pos = ok[["handle_x", "handle_y", "handle_z"]].to_numpy(float)
    near = leaf_offset(fit, h0, th, pos) <= CHORD_GATE_M
    near &= np.abs(th) >= math.radians(MIN_CHORD_DEG)
    seen = np.unique(ok.stamp_ns.to_numpy()[near]).size >= frames
    th = th[near] * fit.axis[2]

    def turn(w: np.ndarray) -> np.ndarray:  # w (2,) turned by each row's angle: (N, 2)
        return np.column_stack([np.cos(th) * w[0] - np.sin(th) * w[1],
                                np.sin(th) * w[0] + np.cos(th) * w[1]])  # fmt: skip

    nn, cc = fit.planes[:, :2], fit.planes[:, 2:]
    keep = np.ones(len(nn), bool)
    for _ in range(MAX_TRIMS):
        g0, v = _family(fit.planes[keep])
        d = 0.0
        if seen:
            u = v - turn(v)
            r = pos[near, :2] - turn(np.asarray(h0, float)[:2]) - (g0 - turn(g0))
            d = float(np.clip(np.median(np.sum(u * r, axis=1) / np.sum(u * u, axis=1)),
                              *DEPTH_RANGE_M))  # fmt: skip
        agree = np.abs(np.einsum("ij,ij->i", nn, g0 + d * v - cc) - d) <= tol
        if (agree == keep).all() or agree.sum() < 3:
            break
        keep = agree
    return g0 + d * v, d if seen else None, keep


def off_family(hinge: np.ndarray, planes: np.ndarray) -> float:
    """How far the axis ``hinge`` (x, y) lies from every axis the leaf's ``planes`` allow: those
    ``DEPTH_RANGE_M`` behind its front (:func:`_family`), m."""
    g0, v = _family(planes)
    h = np.asarray(hinge, float)[:2]
    d = np.clip((h - g0) @ v / (v @ v), *DEPTH_RANGE_M)
    return float(np.linalg.norm(h - (g0 + d * v)))


def _refined(fit: LeafFit, grasps: pd.DataFrame, h0: np.ndarray, frames: int) -> tuple:
    """``fit`` with the hinge that turns the closed handle onto the opened one (where both were
    seen, and within ``CHORD_AGREE_M`` of an axis the leaf's planes allow), and where the hinge
    came from.

    The planes alone place the hinge on the closed front's line, but a leaf turns about an axis
    inside it, so the turned front meets that line beside the hinge (half the thickness times
    ``tan(angle/2)``: 1-2 cm too far from the handle); the handle seen at rest after the person
    let go, with the leaf's angle there, pins the axis. That axis must pass the same distance
    (the depth, ``DEPTH_RANGE_M``) from every plane of the leaf (:func:`off_family`): a far one
    is an opened handle seen partly or a neighbour. The axis is then the middle of that one and
    the one the chord's bisector crosses the planes' axes at (:func:`bisector_hinge`), when
    that lies in ``DEPTH_RANGE_M``: one errs with the angle at rest, the other with the planes.
    Without the opened handle, the handle seen while the leaf turned gives the axis's depth
    behind the front (:func:`depth_hinge`), and without that the planes' least-squares meeting
    point is the hinge."""
    opened = opened_handle(grasps, fit, h0, frames, CHORD_GATE_M)
    deep = depth_hinge(fit, grasps, h0, frames)
    rejected = ""
    if opened is not None and abs(opened[1]) >= math.radians(MIN_CHORD_DEG):
        hinge = chord_hinge(h0, opened[0], opened[1] * fit.axis[2])
        agreeing = fit.planes[deep[2]]
        off = off_family(hinge, agreeing)
        if off <= CHORD_AGREE_M:
            # two places on the chord's bisector, from the angle at rest and from the planes'
            # depth: their middle (errors of either kind halved)
            met = bisector_hinge(h0, opened[0], agreeing)
            if met is not None and DEPTH_RANGE_M[0] <= met[1] <= DEPTH_RANGE_M[1]:
                hinge = (hinge + met[0]) / 2
            centre = np.array([hinge[0], hinge[1], fit.hinge[2]])
            radius = float(np.linalg.norm(h0[:2] - hinge))
            return replace(fit, hinge=centre, radius=radius), "the closed and the opened handle"
        rejected = f"; the opened handle's hinge is {off:.3f} m off the planes' axes"
    hinge, leaf = deep[0], deep[2][1:]  # and the frames whose planes agree with that axis
    why = (f"leaf planes, the axis {deep[1]:.3f} m behind (the handle turning)"
           if deep[1] is not None else "leaf planes' meeting point (the handle not seen "
           "turned or at rest)")  # fmt: skip
    if np.linalg.norm(hinge - fit.hinge[:2]) > PLANES_AGREE_M:
        what = "turning handle's" if deep[1] is not None else "planes' meeting point's"
        return fit, (f"leaf planes (the {what} hinge is "
                     f"{np.linalg.norm(hinge - fit.hinge[:2]):.3f} m from theirs{rejected})")  # fmt: skip
    centre = np.array([hinge[0], hinge[1], fit.hinge[2]])
    radius = float(np.linalg.norm(h0[:2] - hinge))
    fit = replace(fit, stamp_ns=fit.stamp_ns[leaf], angle=fit.angle[leaf],
                  planes=fit.planes[np.r_[True, leaf]])  # fmt: skip
    return replace(fit, hinge=centre, radius=radius), why + rejected


def earlier_leaf(
    fit: LeafFit, features: pd.DataFrame, normal: np.ndarray, frames: int
) -> tuple[LeafFit, float]:
    """``fit`` reaching back to the closed leaf when the handle was first seen with the door
    already open (a person in front of the closed handle), and the angle it was first seen at.

    The door planes from before the fit's first frame that hold its hinge line (within
    ``EARLIER_GATE_M``: a hinge from a short span of angles is centimetres off) give the leaf's
    angle from the first-seen front ``normal`` (negative: less open); per frame the most open
    one (a wall in the closed leaf's plane holds the line too, at the closed angle), then those
    that keep the angles non-decreasing with the fit's. When the median of the first ``frames``
    of them is ``EARLIER_MIN_DEG`` or more below zero, that is the closed leaf: the hinge becomes
    the least-squares meeting point of all those planes and the fit's (now over the whole
    opening), and the angles are returned from the closed leaf, with the first-seen angle;
    otherwise ``fit`` and 0."""
    rows = features[(features["class"] != HANDLE) & (features.status == "ok")]
    rows = rows[rows.stamp_ns.to_numpy() < fit.stamp_ns[0]]
    n = rows[NORMAL].to_numpy(float)[:, :2].copy()
    length = np.linalg.norm(n, axis=1)
    ok = length > 0.5
    n, rows = n[ok] / length[ok, None], rows[ok]
    c = rows[CENTROID].to_numpy(float)[:, :2]
    n0 = np.asarray(normal, float)[:2] / np.linalg.norm(np.asarray(normal, float)[:2])
    phi = fit.axis[2] * np.arctan2(n0[0] * n[:, 1] - n0[1] * n[:, 0], n @ n0)
    keep = np.abs(np.einsum("ij,ij->i", n, c - fit.hinge[:2])) < EARLIER_GATE_M
    keep &= (phi >= -math.radians(EARLIER_RANGE_DEG)) & (phi <= fit.angle[0])
    if keep.sum() < frames:
        return fit, 0.0
    early = pd.DataFrame({"stamp_ns": rows.stamp_ns.to_numpy()[keep], "angle": phi[keep],
                          "nx": n[keep, 0], "ny": n[keep, 1], "cx": c[keep, 0], "cy": c[keep, 1]})  # fmt: skip
    early = early.sort_values("angle").groupby("stamp_ns", as_index=False).last()
    stamps = np.concatenate([early.stamp_ns.to_numpy(), fit.stamp_ns])
    angles = np.concatenate([early.angle.to_numpy(), fit.angle])
    kept = monotone(stamps, np.degrees(angles), np.ones(len(stamps), bool))
    ek = kept[: len(early)]
    first = early.angle.to_numpy()[ek][:frames]
    if len(first) < frames or np.median(first) > -math.radians(EARLIER_MIN_DEG):
        return fit, 0.0
    closed = float(np.median(first))
    # the hinge over the whole opening: where the earlier planes and the fit's turned ones meet
    fit_n = _turned(n0, fit.angle * fit.axis[2])
    fit_c = np.repeat(fit.hinge[None, :2], len(fit_n), 0)  # the fit's planes hold its hinge
    nn = np.vstack([early[["nx", "ny"]].to_numpy()[ek], fit_n[kept[len(early) :]]])
    cc = np.vstack([early[["cx", "cy"]].to_numpy()[ek], fit_c[kept[len(early) :]]])
    hinge = np.linalg.lstsq(nn, np.einsum("ij,ij->i", nn, cc), rcond=None)[0]
    order = np.argsort(stamps[kept], kind="stable")
    return replace(
        fit,
        hinge=np.array([hinge[0], hinge[1], fit.hinge[2]]),
        stamp_ns=stamps[kept][order],
        angle=angles[kept][order] - closed,
    ), -closed


def _closed_leaf(
    grasps: pd.DataFrame, features: pd.DataFrame, closed: dict, from_ns: int
) -> tuple[LeafFit, np.ndarray | None]:
    """:func:`door_leaf` for the closed handle ``closed``, with the grasp stage's normal of its
    front before ``closed["until_ns"]`` (returned too; None without one)."""
    from doorlog.articulation.front_normal import front_normal

    h0 = _xyz(closed)
    held = front_normal(grasps, h0, int(closed["until_ns"]) + 1)
    normal = None if held is None else held[0]
    return door_leaf(grasps, features, closed, from_ns, normal), normal


class LeafFits:
    """The door leaf of each closed view (:func:`_closed_leaf`) from each start, fitted once per
    session and shared by :func:`follows_leaf` and :func:`turned_leaf`; where no leaf turned,
    the closed front's slide (a drawer, :func:`doorlog.manip.slide.front_slide`) for
    :meth:`motion`."""

    def __init__(self, grasps: pd.DataFrame, features: pd.DataFrame) -> None:
        self.grasps = grasps
        self.features = features[(features["class"] != HANDLE) & (features.status == "ok")]
        self._leaves: dict[tuple, tuple[LeafFit, np.ndarray | None]] = {}
        self._motions: dict[tuple, Any] = {}

    @staticmethod
    def _key(closed: dict, start: int) -> tuple:
        return (*_xyz(closed), int(closed["stamp_ns"]), int(closed["until_ns"]), int(start))

    def leaf(self, closed: dict, start: int) -> tuple[LeafFit, np.ndarray | None]:
        """:func:`_closed_leaf`: the leaf and the closed front's normal (None without one)."""
        key = self._key(closed, start)
        if key not in self._leaves:
            self._leaves[key] = _closed_leaf(self.grasps, self.features, closed, start)
        return self._leaves[key]

    def motion(self, closed: dict, start: int):
        """The leaf when it turned, else the front's slide when it slid, else the leaf (its
        status says why not)."""
        from doorlog.manip.slide import front_slide

        key = self._key(closed, start)
        if key not in self._motions:
            fit, held = self.leaf(closed, start)
            if fit.status != "ok" and held is not None:  # no leaf turned: a drawer's front?
                window = (int(closed["stamp_ns"]), int(closed["until_ns"]))
                slid = front_slide(self.features, _xyz(closed), held, window, start)
                fit = slid if slid.status == "ok" else fit
            self._motions[key] = fit
        return self._motions[key]


def follows_leaf(
    grasps: pd.DataFrame, features: pd.DataFrame, fits: LeafFits | None = None
) -> Callable[[pd.DataFrame, tuple[int, int], dict], tuple[float, int] | None]:
    """For :func:`doorlog.manip.human.moving_handle`: how closely a track's rows (not covered
    by a hand) follow the closed handle turned with the door leaf its closed front finds
    (:func:`door_leaf` from the span's start), or, where no leaf turned, moved with its front's
    slide (a drawer, :func:`doorlog.manip.slide.front_slide`): the median distance, m, and the
    frames, over the leaf's (or slide's) frames; None without either or rows then. ``fits``:
    the session's :class:`LeafFits`, shared with :func:`turned_leaf`."""
    from doorlog.manip.slide import SlideFit

    fits = fits or LeafFits(grasps, features)

    def follows(rows: pd.DataFrame, span: tuple[int, int], closed: dict):
        fit = fits.motion(closed, span[0])
        if fit.status != "ok":
            return None
        from doorlog.manip.human import uncovered

        seen = uncovered(rows)
        stamp = seen.stamp_ns.to_numpy()
        seen = seen[(stamp >= fit.stamp_ns[0]) & (stamp <= fit.stamp_ns[-1])]
        if not len(seen):
            return None
        h0 = _xyz(closed)
        if isinstance(fit, SlideFit):
            at = h0 + np.interp(seen.stamp_ns, fit.stamp_ns, fit.slide)[:, None] * fit.direction
        else:
            at = leaf_positions(fit, h0, np.interp(seen.stamp_ns, fit.stamp_ns, fit.angle))
        off = np.linalg.norm(seen[["x", "y", "z"]].to_numpy(float) - at, axis=1)
        return float(np.median(off)), int(seen.stamp_ns.nunique())

    return follows


class Turn(NamedTuple):
    """How far a closed handle's door leaf turned (:func:`turned_leaf`)."""

    angle: float  # rad, the span of the leaf's angles
    frames: int  # the leaf's frames
    radius: float  # m, the closed handle from the hinge
    end_ns: int  # the leaf's last frame


def turned_leaf(
    grasps: pd.DataFrame, features: pd.DataFrame, fits: LeafFits | None = None
) -> Callable[[tuple[int, int], dict], Turn | None]:
    """For :func:`doorlog.manip.human.moving_handle`: the :class:`Turn` of the door leaf that
    the closed handle ``closed`` (a view, :func:`doorlog.manip.human.closed_handle`) is on,
    from the span's start on (:func:`door_leaf`); None where no leaf turned about one hinge
    (a slide is no turn: a drawer's handle is seen moving, its front is not a leaf).
    ``fits``: the session's :class:`LeafFits`, shared with :func:`follows_leaf`."""
    fits = fits or LeafFits(grasps, features)

    def turned(span: tuple[int, int], closed: dict) -> Turn | None:
        fit, _ = fits.leaf(closed, span[0])
        if fit.status != "ok":
            return None
        return Turn(float(np.ptp(fit.angle)), len(fit.angle), fit.radius, int(fit.stamp_ns[-1]))

    return turned


def _slid(
    traj: pd.DataFrame,
    closed: dict,
    features: pd.DataFrame,
    held: np.ndarray | None,
    from_ns: int,
    no_leaf: str,
) -> tuple[pd.DataFrame, dict]:
    """:func:`leaf_trajectory` for a drawer: the closed handle moved with its front's slide
    (:func:`doorlog.manip.slide.front_slide`); ``traj`` and ``{"status": no_leaf and why no
    slide}`` without one."""
    from doorlog.manip.slide import front_slide

    h0 = _xyz(closed)
    if held is None:
        return traj, {"status": no_leaf}
    window = (int(closed["stamp_ns"]), int(closed["until_ns"]))
    fit = front_slide(features, h0, held, window, from_ns)
    if fit.status != "ok":
        return traj, {"status": f"{no_leaf}; {fit.status}"}
    slide = np.concatenate([[0.0], fit.slide])
    out = pd.DataFrame({"stamp_ns": np.concatenate([[window[1]], fit.stamp_ns]).astype(np.int64)})
    out[["x", "y", "z"]] = h0 + slide[:, None] * fit.direction
    q = _handle_quats(np.repeat(np.asarray(held, float)[None], len(out), 0))
    out[["handle_qx", "handle_qy", "handle_qz", "handle_qw"]] = q
    return _with_observed(out, traj), fit.summary(h0)


def _xyz(closed: dict) -> np.ndarray:
    """The position of a closed-handle dict (:func:`doorlog.manip.human.closed_handle`)."""
    return np.array([closed["x"], closed["y"], closed["z"]], float)


def _turned(n0: np.ndarray, th: np.ndarray) -> np.ndarray:
    """(N, 2): the horizontal direction ``n0`` turned by ``th`` (rad, about +z)."""
    c, s = np.cos(th), np.sin(th)
    return np.column_stack([c * n0[0] - s * n0[1], s * n0[0] + c * n0[1]])


def _with_observed(out: pd.DataFrame, traj: pd.DataFrame) -> pd.DataFrame:
    """``out`` in time order with the track's perceived positions at its stamps
    (``observed_*``, null where the track has none)."""
    obs = traj.drop_duplicates("stamp_ns").set_index("stamp_ns")[["x", "y", "z"]]
    seen = obs.reindex(out.stamp_ns.to_numpy()).to_numpy()
    out[["observed_x", "observed_y", "observed_z"]] = seen
    return out.sort_values("stamp_ns", kind="stable").reset_index(drop=True)


def _handle_quats(normals: np.ndarray) -> np.ndarray:
    """Handle frame quaternions (METHOD.md: z the inward normal on the floor, x up)."""
    from doorlog.geometry.grasp import handle_rotation
    from doorlog.util.geometry import matrix_to_quat

    return matrix_to_quat(np.stack([handle_rotation(n) for n in normals]))


def leaf_trajectory(
    traj: pd.DataFrame,
    summary: dict,
    grasps: pd.DataFrame,
    features: pd.DataFrame,
    frames: int = 5,
) -> tuple[pd.DataFrame, dict]:
    """A demonstration's trajectory from its door leaf: the moving handle's rows (``traj``,
    :func:`doorlog.manip.human.moving_handle`) and its ``summary`` (span, closed handle), the
    grasp stage's ``grasps`` and ``features``.

    When the leaf's planes agree on a hinge (:func:`door_leaf`), the trajectory is the closed
    handle (at its last closed frame), then the closed handle turned with the leaf at every
    frame the leaf was seen turned (by its angle there). The perceived positions, which the
    hand's points pull off the handle, stay in ``observed_*`` (null where only the leaf was
    seen). ``frames``: the opened handle's frames (:func:`_refined`) and the first-seen
    front's (:func:`earlier_leaf`). Returns the trajectory (``traj`` unchanged when the leaf
    gives none) and ``{"status", ...}``: the hinge, axis, radius, frames and span of angles
    the positions came from."""
    closed = summary.get("closed")
    if not closed or not (len(traj) or summary.get("unseen")):
        return traj, {"status": "no closed handle"}
    h0 = _xyz(closed)
    s0, s1 = int(summary["span_start_ns"]), int(summary["span_end_ns"])
    fit, held = _closed_leaf(grasps, features, closed, s0)
    if fit.status != "ok":
        return _slid(traj, closed, features, held, s0, fit.status)
    fit, hinge_from = _refined(fit, grasps, h0, frames)
    seen_at = 0.0  # the leaf's angle where the handle was first seen
    if held is not None:
        fit, seen_at = earlier_leaf(fit, features, held, frames)
        h0 = leaf_positions(fit, h0, np.array([-seen_at]))[0]  # the closed handle
        held = rot_z(-seen_at * fit.axis[2]) @ np.asarray(held, float)
    stamp = np.concatenate([[int(closed["until_ns"])], fit.stamp_ns])
    angle = np.concatenate([[seen_at], fit.angle])
    out = pd.DataFrame({"stamp_ns": stamp.astype(np.int64)})
    out[["x", "y", "z"]] = leaf_positions(fit, h0, angle)
    n0 = np.array([held[0], held[1], 0.0]) if held is not None else None
    if n0 is not None and np.linalg.norm(n0) > 1e-6:
        normals = np.column_stack([_turned(n0, angle * fit.axis[2]), np.zeros(len(angle))])
        out[["handle_qx", "handle_qy", "handle_qz", "handle_qw"]] = _handle_quats(normals)
    return _with_observed(out, traj), {
        **fit.summary(h0),
        "hinge_from": hinge_from,
        "first_seen_deg": float(np.degrees(seen_at)),
        "end_ns": int(max(s1, fit.stamp_ns[-1])),
    }
