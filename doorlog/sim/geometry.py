"""Triangle meshes of scene parts (open3d primitives) and their area-weighted centroids."""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from doorlog.sim.parts import Part


@lru_cache(maxsize=512)
def _unit_mesh(shape: str, size: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    import open3d as o3d

    if shape == "box":
        m = o3d.geometry.TriangleMesh.create_box(*size)
        m.translate(-np.asarray(size) / 2)
    elif shape == "cylinder":
        m = o3d.geometry.TriangleMesh.create_cylinder(
            radius=size[0], height=size[1], resolution=16, split=1
        )
    elif shape == "sphere":
        m = o3d.geometry.TriangleMesh.create_sphere(radius=size[0], resolution=8)
    else:
        raise ValueError(f"unknown shape {shape!r}")
    v = np.asarray(m.vertices, dtype=np.float64)
    t = np.asarray(m.triangles, dtype=np.int32)
    v.setflags(write=False)
    t.setflags(write=False)
    return v, t


def part_mesh(part: Part) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (in the part's body frame) and triangles of a part."""
    v, t = _unit_mesh(part.shape, tuple(part.size))
    return v @ part.pose[:3, :3].T + part.pose[:3, 3], t


def parts_centroid(parts: Sequence[Part]) -> np.ndarray:
    """Area-weighted centroid of the surfaces of ``parts`` (body frame)."""
    total, acc = 0.0, np.zeros(3)
    for p in parts:
        v, t = part_mesh(p)
        a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
        area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
        acc += (area[:, None] * (a + b + c) / 3).sum(0)
        total += area.sum()
    return acc / total
