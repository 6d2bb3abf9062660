"""An occupancy map in odom from the session's depth frames, for collision checking.

Every ``map_frame_stride``-th depth image is back-projected (every ``map_pixel_stride``-th pixel)
with the camera pose of ``frames.parquet``. Points on the floor, beyond ``map_max_range_m``, on the
robot itself (within ``self_filter_m`` of its collision spheres at that moment) and on the door
panel anywhere along its opening (modelled separately, :mod:`doorlog.manip.panel`) are dropped.
The rest vote into a voxel grid (``map_voxel_m``). A voxel is occupied when it was hit in
``map_min_hits`` frames or more and in at least as many frames as rays passed through it (a
person walking by leaves hits where later views see through: free-space evidence).

What the camera never saw is not free: the floor cells it saw (points below ``floor_m``) and the
cells the robot's base drove over are the *seen floor*; the base must keep its clearance from every
other cell (:meth:`SceneMap.unseen_distance`), so a plan cannot drive into furniture out of view.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from doorlog.io.frame_table import frame_cameras
from doorlog.io.frames import depth_to_metres

HALF_DIAGONAL = math.sqrt(3.0) / 2  # of a unit cube


@dataclass
class SceneMap:
    """Occupied voxel centres (odom) and their size. A distance is to the nearest voxel centre
    less its half diagonal: a lower bound of the distance to anything inside the voxel."""

    points: np.ndarray
    voxel_m: float
    n_frames: int
    unseen: np.ndarray | None = None  # (M, 2) centres of floor cells not seen, near the seen ones
    seen: np.ndarray | None = None  # (K, 2) centres of the seen floor cells
    _tree: object = field(default=None, repr=False)
    _unseen_tree: object = field(default=None, repr=False)

    def unseen_distance(self, xy: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """Clearance of discs on the floor to the nearest floor cell never seen (inf if none)."""
        if self.unseen is None or not len(self.unseen):
            return np.full(len(radii), np.inf)
        if self._unseen_tree is None:
            from scipy.spatial import cKDTree

            self._unseen_tree = cKDTree(self.unseen)
        d, _ = self._unseen_tree.query(xy, k=1)
        return d - radii - self.voxel_m * math.sqrt(0.5)  # the cell's half diagonal

    def distance(self, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """Clearance of spheres to the nearest occupied voxel (inf for an empty map)."""
        if not len(self.points):
            return np.full(len(radii), np.inf)
        if self._tree is None:
            from scipy.spatial import cKDTree

            self._tree = cKDTree(self.points)
        d, _ = self._tree.query(centres, k=1)
        return d - radii - self.voxel_m * HALF_DIAGONAL


@dataclass(frozen=True)
class _View:
    depth: np.ndarray  # subsampled depth, m
    k: np.ndarray  # fx, fy, cx, cy
    cam: np.ndarray  # 4x4 camera in odom
    stride: int


def _points(view: _View) -> np.ndarray:
    h, w = view.depth.shape
    fx, fy, cx, cy = view.k
    u = np.arange(w) * view.stride
    v = np.arange(h) * view.stride
    z = view.depth
    x = (u[None, :] - cx) / fx * z
    y = (v[:, None] - cy) / fy * z
    p = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    p = p[np.isfinite(p[:, 2])]
    return p @ view.cam[:3, :3].T + view.cam[:3, 3]


def _through(view: _View, centres: np.ndarray, voxel: float) -> np.ndarray:
    """Voxels the view's rays passed through (measured depth beyond them)."""
    pc = (centres - view.cam[:3, 3]) @ view.cam[:3, :3]
    fx, fy, cx, cy = view.k
    z = pc[:, 2]
    ok = z > 0.1
    u = np.full(len(z), -1)
    v = np.full(len(z), -1)
    u[ok] = np.rint((fx * pc[ok, 0] / z[ok] + cx) / view.stride).astype(int)
    v[ok] = np.rint((fy * pc[ok, 1] / z[ok] + cy) / view.stride).astype(int)
    h, w = view.depth.shape
    ok &= (u >= 0) & (u < w) & (v >= 0) & (v < h)
    out = np.zeros(len(z), bool)
    d = view.depth[v[ok], u[ok]]
    out[ok] = np.isfinite(d) & (d > z[ok] + voxel)
    return out


_BITS = 21  # voxel indices within +-2^20 (42 km at 4 cm) packed in one int64
_OFF = 1 << (_BITS - 1)
_MASK = (1 << _BITS) - 1


def _key(cells: np.ndarray) -> np.ndarray:
    c = np.clip(cells + _OFF, 0, _MASK)
    return (c[:, 0] << (2 * _BITS)) | (c[:, 1] << _BITS) | c[:, 2]


def _cell(keys: np.ndarray) -> np.ndarray:
    return (
        np.stack([(keys >> (2 * _BITS)) & _MASK, (keys >> _BITS) & _MASK, keys & _MASK], 1) - _OFF
    )


UNSEEN_PAD_M = 1.5  # unseen cells are listed this far beyond the seen floor
CLOSE_M = 0.1  # gaps this wide between seen cells are closed (far floor: sparse image rows)


def floor_cells(seen: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """Centres of the seen floor cells (2-D indices ``seen``, small gaps closed) and of the
    unseen cells within their padded bounding box."""
    if not len(seen):
        return np.zeros((0, 2)), np.zeros((0, 2))
    from scipy.ndimage import binary_closing

    pad = int(math.ceil(UNSEEN_PAD_M / voxel))
    lo, hi = seen.min(0) - pad, seen.max(0) + pad
    grid = np.zeros(hi - lo + 1, bool)
    grid[seen[:, 0] - lo[0], seen[:, 1] - lo[1]] = True
    r = max(1, int(round(CLOSE_M / voxel / 2)))
    grid = binary_closing(grid, structure=np.ones((2 * r + 1, 2 * r + 1), bool))
    return (np.argwhere(grid) + lo + 0.5) * voxel, (np.argwhere(~grid) + lo + 0.5) * voxel


def _disc_cells(xy: np.ndarray, radius: float, voxel: float) -> np.ndarray:
    """Floor cells covered by discs of ``radius`` at ``xy``."""
    r = int(math.ceil(radius / voxel))
    di, dj = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1))
    off = np.column_stack([di.ravel(), dj.ravel()])
    off = off[np.linalg.norm(off * voxel, axis=1) <= radius + voxel]
    base = np.floor(np.asarray(xy, float) / voxel).astype(np.int64)
    return np.unique((base[:, None, :] + off[None, :, :]).reshape(-1, 2), axis=0)


def camera_views(frames: pd.DataFrame) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Per depth stamp: intrinsics (fx, fy, cx, cy) and the camera pose (4x4, odom)."""
    views = frame_cameras(frames, "depth_stamp_ns")
    return {t: v for t, v in views.items() if np.isfinite(v[0]).all()}


def build_scene_map(
    depth_images,
    frames: pd.DataFrame,
    cfg,
    robot_at: Callable[[int], tuple[np.ndarray, np.ndarray]] | None = None,
    on_door: Callable[[np.ndarray], np.ndarray] | None = None,
    visited: tuple[np.ndarray, float] | None = None,
) -> SceneMap:
    """The map from ``depth_images`` (depth image records). ``robot_at(stamp_ns)`` gives the
    robot's sphere centres and radii then; ``on_door(points)`` marks points on the door's swept
    panel; ``visited`` (base positions ``(N, 2)``, base radius) is floor the robot stood on."""
    views = camera_views(frames)
    ps, voxel = cfg.map_pixel_stride, cfg.map_voxel_m
    keys, used, floor = [], [], []
    for img in depth_images:
        kc = views.get(int(img.header.stamp_ns))
        if kc is None:
            continue
        depth = depth_to_metres(img, 0.0, cfg.map_max_range_m)[::ps, ::ps]
        view = _View(np.ascontiguousarray(depth), kc[0], kc[1], ps)
        p = _points(view)
        low = p[:, 2] <= cfg.floor_m
        floor.append(np.unique(np.floor(p[low, :2] / voxel).astype(np.int64), axis=0))
        p = p[~low]
        if robot_at is not None and len(p):
            c, r = robot_at(int(img.header.stamp_ns))
            d2 = (p * p).sum(1)[:, None] - 2 * p @ c.T + (c * c).sum(1)[None, :]
            p = p[np.all(d2 > (r + cfg.self_filter_m)[None, :] ** 2, axis=1)]
        if on_door is not None and len(p):
            p = p[~on_door(p)]
        used.append(view)
        if len(p):
            keys.append(np.unique(_key(np.floor(p / voxel).astype(np.int64))))
    seen = [f for f in floor if len(f)]
    if visited is not None and len(visited[0]):
        seen.append(_disc_cells(visited[0], visited[1], voxel))
    seen = np.unique(np.concatenate(seen), axis=0) if seen else np.zeros((0, 2), np.int64)
    seen_xy, unseen = floor_cells(seen, voxel) if len(used) else (None, None)
    if not keys:
        return SceneMap(np.zeros((0, 3)), voxel, len(used), unseen, seen_xy)
    cells, hits = np.unique(np.concatenate(keys), return_counts=True)
    cand = hits >= cfg.map_min_hits
    cells, hits = cells[cand], hits[cand]
    centres = (_cell(cells) + 0.5) * voxel
    free = np.zeros(len(cells), int)
    for view in used:
        free += _through(view, centres, voxel)
    return SceneMap(centres[hits >= free], voxel, len(used), unseen, seen_xy)
