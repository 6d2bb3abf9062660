"""Per-detection 3-D features of doors and handles, and the handle-door assignment.

Per box (``METHOD.md`` 3-D features): ROI points straight from the depth slice, statistical
outlier removal (k = 50, std 1), voxel grid (15 mm); doors: RANSAC plane (normal, inlier
centroid, inlier ratio); handles: the points off the plane are the handle, their centroid its
position, the box aspect its orientation. Order ``strided`` takes every ``s``-th pixel of the ROI
(``s`` so that at most ``roi.max_points`` pixels remain) before the filters; ``literal`` takes all
of them (about 100x slower on a door box, same accuracy: see ``docs/grasp.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from doorlog.detect.classes import DOOR_CLASSES
from doorlog.geometry.cloud import pixel_box, roi_points, stride_for
from doorlog.geometry.config import GraspConfig
from doorlog.geometry.detections import Detection
from doorlog.geometry.fallbacks import fuse_proposals, grown_handle, handle_proposals, ring_plane
from doorlog.geometry.filters import sor_k, statistical_outlier_mask, voxel_grid
from doorlog.geometry.grasp import inward_normal_cam, orientation_from_box
from doorlog.geometry.plane import PlaneFit, plane_of

OK = "ok"
_COS_10 = float(np.cos(np.radians(10.0)))
_NAN3 = np.full(3, np.nan)


@dataclass
class Feature:
    """What one detection box gives (camera frame). ``status`` is ``ok`` or why not."""

    det: Detection
    status: str = OK
    stride: int = 1
    n_roi: int = 0  # pixels looked at (after the stride)
    n_finite: int = 0  # with valid depth
    n_sor: int = 0  # after statistical outlier removal
    n_voxel: int = 0  # after the voxel grid
    plane: PlaneFit | None = None
    normal_cam: np.ndarray = field(default_factory=lambda: _NAN3.copy())  # away from the camera
    centroid_cam: np.ndarray = field(default_factory=lambda: _NAN3.copy())  # plane inliers
    points: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))  # filtered cloud
    # handles only
    orientation: str = ""
    door: int = -1  # index of the assigned door feature in the frame
    handle_plane: str = ""  # the plane the handle was segmented against: door | roi | ring
    n_handle: int = 0
    grown: bool = False  # the handle points were grown beyond the box (fallbacks.grown_handle)
    axis_cam: np.ndarray = field(default_factory=lambda: _NAN3.copy())  # grown: its long axis
    length: float = float("nan")  # grown: visible extent along ``axis_cam``, m
    occluded_ends: int = 0  # grown: ends a hand (something nearer) hides
    touched: bool = False  # grown: something nearer than the handle lies close to it (a hand)
    height: float = float("nan")  # the handle points' mean height in front of the door plane, m
    position_cam: np.ndarray = field(default_factory=lambda: _NAN3.copy())

    @property
    def is_door(self) -> bool:
        return self.det.cls in DOOR_CLASSES

    @property
    def inlier_ratio(self) -> float:
        return self.plane.inlier_ratio if self.plane is not None else float("nan")


def _filtered(feat: Feature, depth: np.ndarray, k: np.ndarray, cfg: GraspConfig) -> bool:
    """ROI, outlier removal and voxel grid into ``feat``; False (status set) on failure."""
    d = feat.det
    h, w = depth.shape
    box = pixel_box(d.x1, d.y1, d.x2, d.y2, w, h)
    if box is None:
        feat.status = "box outside image"
        return False
    if (
        not feat.is_door
        and cfg.handle.reject_cut
        and (box.x0 == 0 or box.y0 == 0 or box.x1 == w - 1 or box.y1 == h - 1)
    ):
        feat.status = "handle cut by the image border"
        return False
    f = cfg.filters
    budget = cfg.roi.max_points if feat.is_door else cfg.roi.handle_max_points
    feat.stride = 1 if f.order == "literal" else stride_for(box, budget)
    pts, feat.n_roi = roi_points(depth, k, box, feat.stride)
    feat.n_finite = len(pts)
    if len(pts) == 0:
        feat.status = "no valid depth in box"
        return False
    if len(pts) < cfg.roi.min_points:
        feat.status = f"too few points in box ({len(pts)} < {cfg.roi.min_points})"
        return False
    pts = pts[
        statistical_outlier_mask(pts, sor_k(f.sor_k, f.sor_min_k, feat.stride), f.sor_std_ratio)
    ]
    feat.n_sor = len(pts)
    pts = voxel_grid(pts, f.voxel_size)
    feat.n_voxel = len(pts)
    feat.points = pts
    if len(pts) < 3:
        feat.status = f"empty after filtering ({len(pts)} points)"
        return False
    return True


def tilt_deg(normal: np.ndarray, up_cam: np.ndarray) -> float:
    """Angle of a plane with unit ``normal`` from vertical, given the up direction (camera frame)."""
    return float(np.degrees(np.arcsin(min(1.0, abs(float(normal @ up_cam))))))


def _plane(
    feat: Feature, cfg: GraspConfig, rng: np.random.Generator, up_cam: np.ndarray | None = None
) -> bool:
    """RANSAC plane of the feature's points; with ``up_cam`` (door boxes) it must be upright."""
    pc = cfg.plane
    fit = plane_of(feat.points, feat.stride, cfg.plane, rng)
    if fit is None or int(fit.inliers.sum()) < pc.min_inliers:
        n = 0 if fit is None else int(fit.inliers.sum())
        feat.status = f"too few points for a plane ({n} inliers < {pc.min_inliers})"
        return False
    if up_cam is not None and (t := tilt_deg(fit.normal, up_cam)) > pc.max_tilt_deg:
        feat.plane = fit  # kept for the tables; the box is no door
        feat.status = f"plane not upright ({t:.0f} deg from vertical > {pc.max_tilt_deg:g})"
        return False
    feat.plane = fit
    feat.normal_cam = inward_normal_cam(fit.normal, fit.centroid)
    feat.centroid_cam = fit.centroid
    return True


def _handle_points(
    feat: Feature,
    plane_n: np.ndarray,
    plane_d: float,
    cfg: GraspConfig,
    image: tuple[np.ndarray, np.ndarray] | None = None,
) -> None:
    """Handle = filtered points between ``min_height`` and ``max_height`` in front of the plane
    (towards the camera; ``plane_n`` points away from it); with ``image`` (depth, K) and
    ``handle.grow`` the whole handle around them when it ends near the box
    (:func:`doorlog.geometry.fallbacks.grown_handle`)."""
    hc = cfg.handle
    height = plane_d - feat.points @ plane_n  # > 0 in front of the plane
    sel = (height >= hc.min_height) & (height <= hc.max_height)
    feat.n_handle = int(sel.sum())
    pts = feat.points[sel]
    # the whole handle from every pixel, also where the voxel grid kept too few of a small or
    # far one (a knob's few voxels average with the panel's behind it)
    whole = grown_handle(feat.det, plane_n, plane_d, *image, cfg) if hc.grow and image else None
    if whole is None and feat.n_handle < hc.min_points:
        feat.status = f"no handle points off the door plane ({feat.n_handle} < {hc.min_points})"
        feat.position_cam = _NAN3.copy()
        return
    if whole is not None:
        if whole.cut and hc.reject_cut:
            feat.status = "handle cut by the image border (its points run to the border)"
        pts, feat.grown, feat.n_handle = whole.points, True, len(whole.points)
        feat.axis_cam, feat.length = whole.axis, whole.length
        feat.occluded_ends, feat.touched = whole.occluded_ends, whole.touched
    c = pts.mean(axis=0)
    feat.height = float(plane_d - c @ plane_n)
    # the camera sees the front of the grip only: its centroid lies behind the visible points
    feat.position_cam = c + hc.depth_offset * c / np.linalg.norm(c)


def _oriented(fit: PlaneFit) -> tuple[np.ndarray, float]:
    """Normal and offset with the normal pointing away from the camera (``d > 0``)."""
    return (-fit.normal, -fit.d) if fit.d < 0 else (fit.normal, fit.d)


def assign_doors(feats: list[Feature], cfg: GraspConfig) -> None:
    """Each handle to the door box containing its box centre (nearest plane among several), else
    to the nearest door plane within ``handle.max_door_distance``."""
    doors = [i for i, f in enumerate(feats) if f.is_door and f.status == OK]
    for hf in feats:
        if hf.is_door or not len(hf.points):
            continue
        d = hf.det
        cx, cy = 0.5 * (d.x1 + d.x2), 0.5 * (d.y1 + d.y2)
        ref = hf.points.mean(axis=0)

        def dist(i: int, ref: np.ndarray = ref) -> float:
            return float(abs(feats[i].plane.distances(ref[None])[0]))  # type: ignore[union-attr]

        def lateral(i: int, ref: np.ndarray = ref) -> float:
            """Distance from ``ref`` projected on door i's plane to its nearest inlier."""
            pl = feats[i].plane
            foot = ref - pl.distances(ref[None])[0] * pl.normal  # type: ignore[union-attr]
            inl = feats[i].points[pl.inliers]  # type: ignore[union-attr]
            return float(np.min(np.linalg.norm(inl - foot, axis=1)))

        inside = [
            i
            for i in doors
            if feats[i].det.x1 <= cx <= feats[i].det.x2 and feats[i].det.y1 <= cy <= feats[i].det.y2
        ]
        if len(inside) == 1:
            hf.door = inside[0]
        elif inside:  # overlapping door boxes: the door whose panel lies behind the handle
            hf.door = min(inside, key=lambda i: (lateral(i), dist(i)))
        elif doors:
            j = min(doors, key=dist)
            if dist(j) <= cfg.handle.max_door_distance:
                hf.door = j


def _proposals(
    feats: list[Feature], depth: np.ndarray, k: np.ndarray, cfg: GraspConfig
) -> list[Feature]:
    """Features of the geometric handle proposals of every door with a plane (those that pass
    the ROI filters), none overlapping a detected handle box or each other."""
    cands = []
    for f in feats:
        if (
            f.is_door
            and f.status == OK
            and f.plane is not None
            and f.plane.inlier_ratio >= cfg.fallbacks.proposal_min_inlier_ratio
        ):
            cands += handle_proposals(f.det, *_oriented(f.plane), depth, k, cfg)
    out = []
    for det in fuse_proposals(cands, [f.det for f in feats if not f.is_door]):
        o = orientation_from_box(det.x1, det.y1, det.x2, det.y2, cfg.handle.horizontal_aspect)
        pf = Feature(det, orientation=o)
        if _filtered(pf, depth, k, cfg):
            out.append(pf)
    return out


def _ring(
    f: Feature,
    depth: np.ndarray,
    k: np.ndarray,
    cfg: GraspConfig,
    rng: np.random.Generator,
    up_cam: np.ndarray | None = None,
) -> bool:
    """A handle without a door: segment it against the plane of the depth ring around its box
    (:func:`doorlog.geometry.fallbacks.ring_plane`); False when the ring gives no plane (or,
    with ``up_cam``, no upright one)."""
    fit = ring_plane(f.det, depth, k, cfg, rng)
    if fit is None or (
        up_cam is not None and tilt_deg(fit.normal, up_cam) > cfg.plane.max_tilt_deg
    ):
        return False
    f.plane, f.handle_plane = fit, "ring"
    n, dd = _oriented(fit)
    _handle_points(f, n, dd, cfg, (depth, k))
    f.normal_cam = inward_normal_cam(fit.normal, fit.centroid)
    return True


def frame_features(
    dets: list[Detection],
    depth: np.ndarray,
    k: np.ndarray,
    cfg: GraspConfig,
    rng: np.random.Generator | None = None,
    up_cam: np.ndarray | None = None,
) -> list[Feature]:
    """Features of all detections of one RGB-D frame (depth in metres, NaN invalid), with the
    geometric handle proposals of ``fallbacks.proposals`` appended after them. ``up_cam``: the
    world's up direction in the camera frame (from TF); door planes must then be upright
    (``plane.max_tilt_deg``)."""
    rng = rng or np.random.default_rng(cfg.plane.seed)
    feats = [Feature(d) for d in dets]
    for f in feats:
        if not f.is_door:
            d = f.det
            f.orientation = orientation_from_box(
                d.x1, d.y1, d.x2, d.y2, cfg.handle.horizontal_aspect
            )
        if _filtered(f, depth, k, cfg) and f.is_door:
            _plane(f, cfg, rng, up_cam)
    if cfg.fallbacks.proposals:
        feats += _proposals(feats, depth, k, cfg)
    assign_doors(feats, cfg)
    for f in feats:
        if f.is_door or f.status != OK:
            continue
        if f.door < 0 and cfg.fallbacks.ring and _ring(f, depth, k, cfg, rng, up_cam):
            continue
        own = f.door < 0 or cfg.handle.segmentation == "roi"
        if not own:
            n, dd = _oriented(feats[f.door].plane)  # type: ignore[arg-type]
            behind = float(np.mean(dd - f.points @ n < -cfg.plane.distance_threshold))
            own = behind > cfg.handle.max_behind  # that plane is not behind this handle
            if not own:
                f.handle_plane = "door"
                _handle_points(f, n, dd, cfg, (depth, k))
        if own:  # RANSAC plane of the handle ROI, its outliers in front are the handle (thesis)
            if _plane(f, cfg, rng):
                f.handle_plane = "roi"
                n, dd = _oriented(f.plane)  # type: ignore[arg-type]
                _handle_points(f, n, dd, cfg, (depth, k))
        if f.door < 0:  # the position (if any) comes from the handle box's own plane
            f.status = "no door for handle"
            continue
        dn = feats[f.door].normal_cam
        if f.handle_plane == "roi" and f.plane is not None and f.normal_cam @ dn < _COS_10:
            continue  # the door's plane is another surface: keep the handle box's own normal
        f.normal_cam = dn
    _reject_edge_on(feats, cfg)
    return feats


def _reject_edge_on(feats: list[Feature], cfg: GraspConfig) -> None:
    """Handles whose plane is seen nearly edge-on (its normal more than
    ``handle.max_incidence_deg`` from the viewing ray) get ``plane seen edge-on``: the depth of
    such a plane is degenerate and what lies in front of it runs across the view (a
    refrigerator's handle at the image border, its front seen at a grazing angle)."""
    for f in feats:
        if f.is_door or f.status != OK or not np.all(np.isfinite(f.position_cam)):
            continue
        ray = f.position_cam / np.linalg.norm(f.position_cam)
        a = float(np.degrees(np.arccos(min(1.0, abs(float(f.normal_cam @ ray))))))
        if a > (lim := cfg.handle.max_incidence_deg):
            f.status = f"plane seen edge-on ({a:.0f} deg from the view ray > {lim:g})"
