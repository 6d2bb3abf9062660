"""Geometry that does not depend on one box.

- :func:`ring_plane`: a handle box without a door box. The door plane is fitted on a ring of depth
  around the handle box (``fallbacks.ring_margin`` wide at the handle's depth, the box itself left
  out), with the stage's filters and RANSAC.
- :func:`handle_proposals`: a door box without (all of) its handle boxes. The door box's pixels
  (every ``s``-th, ``s`` keeping about ``fallbacks.proposal_max_points``) that lie 2-10 cm in front
  of the door plane are grouped into 8-connected components of the organized image; a component
  is a handle proposal when its extent along the plane is handle-sized (3-45 cm long, at most
  8 cm across), it does not touch the door box's border, and most of the pixels around it lie on
  the door plane (it is mounted on the panel, unlike a door edge or frame).
- :func:`grown_handle`: a handle box that holds only part of its handle (a detector's box on a
  long bar is loose at the ends). The pixels in front of the door plane are grouped into
  components as for proposals, over the box grown by ``handle.grow_margin``; the components
  that reach into the box are the handle, whole, if they end inside the grown box.
- :func:`fuse_proposals`: proposals overlapping a detector's handle box are dropped (the detector's
  box is kept), and proposals of one handle (seen from two door boxes) become one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from doorlog.geometry.cloud import PixelBox, pixel_box, stride_for
from doorlog.geometry.config import GraspConfig
from doorlog.geometry.detections import Detection
from doorlog.geometry.filters import sor_k, statistical_outlier_mask, voxel_grid
from doorlog.geometry.plane import PlaneFit, plane_of
from doorlog.geometry.tracks import pieces_of_one_bar

PROPOSAL = "proposal"


def _grid(depth: np.ndarray, k: np.ndarray, box: PixelBox, s: int) -> np.ndarray:
    """``(h, w, 3)`` camera-frame points of the box's pixels every ``s`` pixels (NaN invalid)."""
    sl = depth[box.y0 : box.y1 + 1 : s, box.x0 : box.x1 + 1 : s].astype(np.float64)
    fx, fy, cx, cy = float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2])
    xs = (np.arange(sl.shape[1]) * s + box.x0 - cx) / fx
    ys = (np.arange(sl.shape[0]) * s + box.y0 - cy) / fy
    return np.stack([xs[None, :] * sl, ys[:, None] * sl, sl], axis=-1)


@dataclass(frozen=True)
class _Around:
    """A handle box grown by a margin in metres at the box's depth, as a strided grid."""

    inner: PixelBox  # the box
    outer: PixelBox  # the grown box (clipped to the image)
    stride: int
    grid: np.ndarray  # (h, w, 3) camera-frame points of ``outer`` every ``stride`` pixels
    in_box: np.ndarray  # (h, w) grid pixels inside ``inner``
    depth_m: float  # median valid depth in the box


def _around(
    det: Detection, depth: np.ndarray, k: np.ndarray, margin_m: float, max_points: int
) -> _Around | None:
    """The grid around ``det`` (None: box outside the image or without valid depth)."""
    h, w = depth.shape
    inner = pixel_box(det.x1, det.y1, det.x2, det.y2, w, h)
    if inner is None:
        return None
    z = depth[inner.y0 : inner.y1 + 1, inner.x0 : inner.x1 + 1]
    z = z[np.isfinite(z)]
    if not len(z):
        return None
    zm = float(np.median(z))
    m = float(k[0, 0]) * margin_m / zm
    outer = pixel_box(det.x1 - m, det.y1 - m, det.x2 + m, det.y2 + m, w, h)
    if outer is None:
        return None
    s = stride_for(outer, max_points)
    g = _grid(depth, k, outer, s)
    cols = np.arange(g.shape[1]) * s + outer.x0
    rows = np.arange(g.shape[0]) * s + outer.y0
    in_box = ((rows >= inner.y0) & (rows <= inner.y1))[:, None] & (
        (cols >= inner.x0) & (cols <= inner.x1)
    )[None, :]
    return _Around(inner, outer, s, g, in_box, zm)


def ring_plane(
    det: Detection, depth: np.ndarray, k: np.ndarray, cfg: GraspConfig, rng: np.random.Generator
) -> PlaneFit | None:
    """RANSAC plane of the depth ring around a handle box (None: too few points or no plane)."""
    fc = cfg.fallbacks
    a = _around(det, depth, k, fc.ring_margin, fc.ring_max_points)
    if a is None:
        return None
    s = a.stride
    pts = a.grid[~a.in_box]
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) < cfg.roi.min_points:
        return None
    f, pc = cfg.filters, cfg.plane
    keep = statistical_outlier_mask(pts, sor_k(f.sor_k, f.sor_min_k, s), f.sor_std_ratio)
    pts = voxel_grid(pts[keep], f.voxel_size)
    if len(pts) < pc.min_inliers:
        return None
    fit = plane_of(pts, s, cfg.plane, rng)
    if fit is None or int(fit.inliers.sum()) < pc.min_inliers:
        return None
    return fit


def _band(height: np.ndarray, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """(mask, closed): grid pixels ``lo``-``hi`` in front of the plane, and the mask after a 3x3
    closing that bridges one-pixel gaps (dropouts along a bar: one handle, one component)."""
    with np.errstate(invalid="ignore"):
        mask = (height >= lo) & (height <= hi)
    closed = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    return mask, closed & np.isfinite(height).astype(np.uint8)


@dataclass(frozen=True)
class GrownHandle:
    """The whole handle around a handle box (:func:`grown_handle`), camera frame."""

    points: np.ndarray  # (n, 3)
    cut: bool  # its pixels run to the image border
    axis: np.ndarray  # unit long axis; towards the occluded end when one end is
    length: float  # visible extent along ``axis``, m
    occluded_ends: int  # ends beyond which something nearer than the handle lies (0, 1, 2; -1
    # not elongated: no ends)
    touched: bool  # something nearer than the handle (a hand) lies within 4.5 cm of it


def _occluded_ends(
    seg: np.ndarray, near: np.ndarray, grid: np.ndarray, reach: int
) -> tuple[np.ndarray, float, int]:
    """(axis, length, occluded ends) of the handle pixels ``seg`` of a grid: the 3-D long axis
    (principal direction) and extent along it, and at how many of its two ends the grid pixels
    up to ``reach`` steps beyond the end along the axis (in the image) show something nearer
    than the handle (``near``): a hand holding it, hiding the rest. ``axis`` points towards the
    occluded end when exactly one is. A handle not twice as long as wide has no ends (-1)."""
    pts = grid[seg]
    c = pts.mean(axis=0)
    _, sv, vt = np.linalg.svd(pts - c, full_matrices=False)
    axis = vt[0]
    proj = (pts - c) @ axis
    lo, hi = np.percentile(proj, [1, 99])  # a stray pixel does not make an end
    length = float(hi - lo)
    width = float(np.subtract(*np.percentile((pts - c) @ vt[1], [99, 1]))) if len(sv) > 1 else 0.0
    if length < 2 * width:
        return axis, length, -1
    rc = np.argwhere(seg).astype(float)
    ends = (rc[proj <= lo].mean(axis=0), rc[proj >= hi].mean(axis=0))
    d2 = ends[1] - ends[0]  # the axis in the grid, low end to high end
    d2 /= max(float(np.linalg.norm(d2)), 1e-9)
    h, w = seg.shape
    hits = []
    for end, sign in ((ends[0], -1.0), (ends[1], 1.0)):
        steps = end + sign * np.outer(np.arange(1, reach + 1), d2)
        ij = np.round(steps).astype(int)
        ij = ij[(ij[:, 0] >= 0) & (ij[:, 0] < h) & (ij[:, 1] >= 0) & (ij[:, 1] < w)]
        hits.append(bool(len(ij)) and bool(near[ij[:, 0], ij[:, 1]].any()))
    if hits == [True, False]:
        axis = -axis
    return axis, length, int(sum(hits))


MIN_INSIDE = 0.5  # a component (not the box's main one) with less of itself in the box only
# grazes it: a neighbouring knob 4 cm away whose edge a loose box takes in


def surface_floor(height: np.ndarray, sigmas: float, band: float = 0.05) -> float:
    """Height above the door plane below which its own depth noise lies, from ``height`` (the
    grown box's pixels around a handle box): their median plus ``sigmas`` robust standard
    deviations (1.4826 x the median absolute deviation: gaps, edges and the handle's own ends
    around a near box are no noise), over those within ``band`` of the plane (what stands
    farther out is no door surface).
    A far panel's depth is quantised in steps of centimetres (``z^2 / (f b)`` of a disparity
    step), so its pixels reach past a fixed ``handle.min_height`` and, grouped, run over the
    whole panel. 0 when ``sigmas`` is 0 or too few pixels lie in the band."""
    h = height[np.isfinite(height)]
    h = h[np.abs(h) <= band]
    if sigmas <= 0 or len(h) < 20:
        return 0.0
    med = float(np.median(h))
    return med + sigmas * 1.4826 * float(np.median(np.abs(h - med)))


def grown_handle(
    det: Detection,
    plane_n: np.ndarray,
    plane_d: float,
    depth: np.ndarray,
    k: np.ndarray,
    cfg: GraspConfig,
) -> GrownHandle | None:
    """The whole handle whose box is ``det``, on a door plane ``n . p = d`` (``n`` away from the
    camera). The pixels ``handle.min_height``-``max_height`` in front of the plane, and at most
    ``handle.max_above`` in front of the handle itself (the lowest fifth of the box's band
    pixels' heights: what lies farther out is a hand or an arm over it), over the box grown by
    ``handle.grow_margin`` on every side, are grouped into components (a closing about 3 cm wide
    bridges depth dropouts, as on a dark bar); the components that reach into the box are the
    handle: the one with most pixels in it, and others with at least ``MIN_INSIDE`` of their
    pixels in it (not a neighbour's edge that a loose box takes in). Every pixel (up to
    ``handle.grow_max_points``), not a voxel grid: a dark bar keeps a fifth of its depth, and
    the centroid of a few voxels jumps along it. None (keep the box's points) when no component
    reaches into the box, when they run to a side of the grown box inside the image (the handle
    goes on, or they are an open drawer, a door edge) or are longer than
    ``fallbacks.proposal_max_length``. The ends a hand hides are counted
    (:func:`_occluded_ends`). The components are grouped from the pixels above the panel's own
    depth noise around the box where that reaches above ``min_height`` (:func:`surface_floor`,
    ``handle.noise_sigmas``: a far panel's quantised depth, whose pixels the closing would join
    over the whole panel and between neighbouring handles); the handle is then their pixels
    above ``min_height`` within the closing's reach (the bases of a bar)."""
    hc = cfg.handle
    a = _around(det, depth, k, hc.grow_margin, hc.grow_max_points)
    if a is None:
        return None
    with np.errstate(invalid="ignore"):
        height = plane_d - a.grid @ plane_n
        band = (height >= hc.min_height) & (height <= hc.max_height)
        low = max(hc.min_height, surface_floor(height[~a.in_box], hc.noise_sigmas))
        mask = band & (height >= low)
        near = np.zeros(mask.shape, bool)
        if hc.max_above > 0 and (a.in_box & mask).any():
            near = height > float(np.percentile(height[a.in_box & mask], 20)) + hc.max_above
    px = float(k[0, 0]) / (a.depth_m * a.stride)  # grid pixels per metre at the box's depth
    if near.any():  # a hand over the handle (not a flying pixel), and the fingers around it
        near = cv2.morphologyEx(near.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        kn = np.ones((2 * max(1, round(px * 0.015)) + 1,) * 2, np.uint8)
        hand = cv2.dilate(near, kn).astype(bool)
        mask &= ~hand
        band &= ~hand
        near = near.astype(bool)
    kw = np.ones((2 * max(2, round(px * 0.015)) + 1,) * 2, np.uint8)
    closed = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE, kw)
    lab = cv2.connectedComponents(closed, connectivity=8)[1]
    ids, inside_px = np.unique(lab[a.in_box & mask], return_counts=True)
    inside_px, ids = inside_px[ids > 0], ids[ids > 0]
    if not len(ids):
        return None
    share = inside_px / np.bincount(lab[mask])[ids]  # of each component's pixels, in the box
    ids = ids[(inside_px == inside_px.max()) | (share >= MIN_INSIDE)]
    seg = np.isin(lab, ids)
    # the grown box's sides: inside the image a segment there goes on beyond it; at the image
    # border the handle is cut by it (its visible part's centroid is not the handle's)
    h, w = depth.shape
    o = a.outer
    inside = (o.y0 > 0, o.y1 < h - 1, o.x0 > 0, o.x1 < w - 1)  # top, bottom, left, right
    sides = (seg[0, :].any(), seg[-1, :].any(), seg[:, 0].any(), seg[:, -1].any())
    if any(s and i for s, i in zip(sides, inside, strict=True)):
        return None
    if low > hc.min_height:  # the handle's pixels nearer the panel, by the grouped ones
        seg = cv2.dilate(seg.astype(np.uint8), kw).astype(bool) & band
    else:
        seg &= mask
    p = a.grid[seg]
    if len(p) < hc.min_points:
        return None
    if float(np.linalg.norm(np.ptp(p, axis=0))) > cfg.fallbacks.proposal_max_length:
        return None
    reach = max(2, round(px * 0.045))
    axis, length, occluded = _occluded_ends(seg, near, a.grid, reach)
    around = cv2.dilate(seg.astype(np.uint8), np.ones((2 * reach + 1,) * 2, np.uint8))
    touched = bool((around.astype(bool) & near).any())
    return GrownHandle(p, any(sides), axis, length, occluded, touched)


def _overlaps(a: Detection, b: Detection, margin: float = 0.0) -> bool:
    ix = min(a.x2, b.x2) - max(a.x1, b.x1) + margin
    iy = min(a.y2, b.y2) - max(a.y1, b.y1) + margin
    return ix > 0 and iy > 0


def _xyxy(d: Detection) -> tuple[float, float, float, float]:
    return (d.x1, d.y1, d.x2, d.y2)


def fuse_proposals(
    candidates: list[Detection], handles: list[Detection], margin: float = 4.0
) -> list[Detection]:
    """Proposals fused with the detector's ``handles`` and with each other: one overlapping a
    detected handle box is dropped (the detector's box is kept); proposals that overlap or touch
    (within ``margin`` pixels: one handle seen from two door boxes), or are pieces of one bar
    in line, become one, their union box."""
    out: list[Detection] = []
    for c in candidates:
        if any(_overlaps(c, h) for h in handles):
            continue
        for i, o in enumerate(out):
            if _overlaps(c, o, margin) or pieces_of_one_bar(_xyxy(c), _xyxy(o)):
                out[i] = Detection(
                    o.stamp_ns, o.cls, o.score, min(o.x1, c.x1), min(o.y1, c.y1),
                    max(o.x2, c.x2), max(o.y2, c.y2), source=PROPOSAL,
                )  # fmt: skip
                break
        else:
            out.append(c)
    return out


def handle_proposals(
    door: Detection,
    plane_n: np.ndarray,
    plane_d: float,
    depth: np.ndarray,
    k: np.ndarray,
    cfg: GraspConfig,
) -> list[Detection]:
    """Handle boxes found geometrically in a door box whose plane is ``n . p = d`` (``n`` away
    from the camera, ``d > 0``); :func:`fuse_proposals` fuses them with the detector's."""
    fc = cfg.fallbacks
    h, w = depth.shape
    box = pixel_box(door.x1, door.y1, door.x2, door.y2, w, h)
    if box is None:
        return []
    s = stride_for(box, fc.proposal_max_points)
    g = _grid(depth, k, box, s)
    height = plane_d - g @ plane_n
    mask, closed = _band(height, fc.proposal_min_height, fc.proposal_max_height)
    n_lab, lab, stats, _ = cv2.connectedComponentsWithStats(closed, connectivity=8)
    # two in-plane axes to measure a component's extent along the door
    a = np.cross(plane_n, [0.0, 1.0, 0.0] if abs(plane_n[1]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(plane_n, a)
    gh, gw = mask.shape
    out = []
    for i in range(1, n_lab):
        x, y, bw, bh, area = (int(v) for v in stats[i])
        if area < fc.proposal_min_points or x == 0 or y == 0 or x + bw >= gw or y + bh >= gh:
            continue
        sl = np.s_[y : y + bh, x : x + bw]
        p = g[sl][(lab[sl] == i) & mask[sl]]
        uv = np.column_stack([p @ a, p @ b])
        uv -= uv.mean(axis=0)
        _, evec = np.linalg.eigh(uv.T @ uv)
        proj = uv @ evec[:, ::-1]  # longest axis first
        length, width = np.ptp(proj, axis=0) + s * float(np.median(p[:, 2])) / float(k[0, 0])
        if not (fc.proposal_min_length <= length <= fc.proposal_max_length):
            continue
        if width > fc.proposal_max_width:
            continue
        # a handle is mounted on the panel: the pixels around it lie on the door plane (a door
        # edge, a frame or the next cabinet has a depth jump on one side)
        y0, y1, x0, x1 = max(y - 2, 0), min(y + bh + 2, gh), max(x - 2, 0), min(x + bw + 2, gw)
        comp = (lab[y0:y1, x0:x1] == i).astype(np.uint8)
        ring = cv2.dilate(comp, np.ones((5, 5), np.uint8)).astype(bool) & ~comp.astype(bool)
        hr = height[y0:y1, x0:x1][ring]
        hr = hr[np.isfinite(hr)]
        if not len(hr) or np.mean(np.abs(hr) <= fc.proposal_support_tol) < fc.proposal_min_support:
            continue
        pb = (
            box.x0 + x * s - 0.5 * s + 0.5,
            box.y0 + y * s - 0.5 * s + 0.5,
            box.x0 + (x + bw - 1) * s + 0.5 * s + 0.5,
            box.y0 + (y + bh - 1) * s + 0.5 * s + 0.5,
        )
        pb = (max(pb[0], 0.0), max(pb[1], 0.0), min(pb[2], float(w)), min(pb[3], float(h)))
        if not all(map(math.isfinite, pb)):
            continue
        out.append(Detection(door.stamp_ns, "handle", fc.proposal_score, *pb, source=PROPOSAL))
    return out
