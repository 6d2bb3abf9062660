"""RGB-D rendering of a scene from the head camera with open3d's ``RaycastingScene`` (CPU).

Per frame the parts are placed (doors at their opening, levers turned, extra bodies such as the
person or the robot's hand), merged into one triangle mesh and ray cast from the camera. Colour is
Lambert plus a specular lobe over procedural textures; depth goes through a structured-light model
(axial noise growing with distance, disparity quantisation, dropouts at edges, at grazing angles, on
dark and on specular surfaces, out of range).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from doorlog.sim.config import CameraConfig, DepthNoiseConfig, RGBNoiseConfig
from doorlog.sim.geometry import part_mesh
from doorlog.sim.parts import LEVER_ROLES
from doorlog.sim.scene import Part, Scene

STATIC, EXTRA = -1, -2
_MATERIAL = {"matte": 0, "dark": 1, "specular": 2}
_TEXTURE = {"plain": 0, "wood": 1, "tile": 2, "checker": 3, "fabric": 4}


@dataclass
class SceneState:
    """Moving parts at one instant: door openings, lever angles, extra bodies (world poses)."""

    door_q: dict[str, float] = field(default_factory=dict)
    lever: dict[str, float] = field(default_factory=dict)
    extra: list[tuple[Part, np.ndarray]] = field(default_factory=list)


@dataclass
class Box2D:
    """Truth box of one object in one frame (pixels, x right, y down; inclusive-exclusive)."""

    object_id: str
    door_id: str
    cls: str
    x0: float
    y0: float
    x1: float
    y1: float
    vx0: int
    vy0: int
    vx1: int
    vy1: int
    visible_px: int
    truncated: bool
    projected_px: float = 0.0  # area of the convex hull of the projected mesh (not clipped)

    @property
    def visible_fraction(self) -> float:
        """Visible pixels over the projected area (approximate: the hull of the mesh), 0..1."""
        return min(1.0, self.visible_px / self.projected_px) if self.projected_px > 0 else 0.0


@dataclass
class Frame:
    """One rendered frame."""

    rgb: np.ndarray  # (H, W, 3) uint8
    depth_mm: np.ndarray  # (H, W) uint16, 0 = invalid
    depth_true: np.ndarray  # (H, W) float32 metres, inf = no hit
    labels: np.ndarray  # (H, W) int16: object index, -1 static, -2 extra, -3 no hit
    boxes: list[Box2D]


def intrinsics(cam: CameraConfig) -> np.ndarray:
    return np.array([[cam.fx, 0.0, cam.cx], [0.0, cam.fy, cam.cy], [0.0, 0.0, 1.0]])


class Renderer:
    """Renders :class:`Frame` s of ``scene`` for camera poses (``odom -> optical frame``)."""

    def __init__(
        self,
        scene: Scene,
        camera: CameraConfig,
        depth_noise: DepthNoiseConfig,
        rgb_noise: RGBNoiseConfig,
    ) -> None:
        self.scene, self.cam, self.dn, self.rn = scene, camera, depth_noise, rgb_noise
        # objects: per door its panel (class of the door) and its handle
        self.objects: list[tuple[str, str, str]] = []
        for d in scene.doors:
            self.objects.append((d.id, d.id, d.cls))
            self.objects.append((d.handle.id, d.id, "handle"))
        self._static = self._pack([(p, np.eye(4), STATIC) for p in scene.static])
        w, h = camera.width, camera.height
        u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
        # pixel centres at (u + 0.5, v + 0.5) in the image-plane convention where (cx, cy) is the
        # principal point of pixel indices: direction of pixel (i, j) is ((i - cx)/fx, (j - cy)/fy)
        d = np.stack(
            [(u - 0.5 - camera.cx) / camera.fx, (v - 0.5 - camera.cy) / camera.fy, np.ones_like(u)],
            -1,
        ).reshape(-1, 3)
        self._dz = (1.0 / np.linalg.norm(d, axis=1)).astype(np.float32)  # z of the unit ray
        self._dirs_t = np.ascontiguousarray((d * self._dz[:, None]).astype(np.float32).T)
        self._pools: dict[str, np.ndarray] = {}
        self._door_cache: dict[tuple, tuple] = {}
        self.threads = 0  # ray-casting threads (0: all)
        self._rays = np.empty((w * h, 6), np.float32)
        self._rays_t = None
        self._last: tuple | None = None  # (key, cast results) of the last frame
        self.adaptive = True  # sparse samples + exact plane distances (see _adaptive_cast)
        xs, ys = np.arange(0, w, 2), np.arange(0, h, 2)
        self._lo_shape = (len(ys), len(xs))
        self._lo_idx = (ys[:, None] * w + xs[None, :]).reshape(-1)
        x, y = np.arange(w), np.arange(h)
        self._lo_nb = (
            x // 2,
            np.minimum((x + 1) // 2, len(xs) - 1),
            y // 2,
            np.minimum((y + 1) // 2, len(ys) - 1),
        )
        rr = ((u - camera.cx) / (w / 2)) ** 2 + ((v - camera.cy) / (h / 2)) ** 2
        self._vignette = (1.0 - rgb_noise.vignette * 0.5 * rr).astype(np.float32).reshape(1, -1)

    # -- geometry ----------------------------------------------------------------------------
    def _pack(self, items):
        verts, tris, part_of, parts = [], [], [], []
        n = 0
        for part, pose, label in items:
            v, t = part_mesh(part)
            v = v @ pose[:3, :3].T + pose[:3, 3]
            verts.append(v)
            tris.append(t + n)
            part_of.append(np.full(len(t), len(parts), np.int32))
            parts.append((part, label, pose))
            n += len(v)
        return verts, tris, part_of, parts

    def _door_pack(self, i: int, q: float, lever: float):
        """Cached world geometry of door ``i`` at opening ``q`` and lever angle ``lever``."""
        key = (i, round(q, 7), round(lever, 7))
        hit = self._door_cache.get(key)
        if hit is not None:
            return hit
        d = self.scene.doors[i]
        panel = d.panel_tf(q)
        lev = panel @ d.lever_tf(lever)
        items = [(p, panel, 2 * i if p.role == "panel" else STATIC) for p in d.parts]
        items += [(p, lev if p.role in LEVER_ROLES else panel, 2 * i + 1) for p in d.handle.parts]
        pack = self._pack(items)
        verts = pack[0]
        panel_v = np.concatenate(
            [v for v, (p, _, _) in zip(verts, pack[3], strict=True) if p.role == "panel"]
        )
        handle_v = np.concatenate(verts[len(d.parts) :])
        entry = (pack, panel_v, handle_v)
        if len(self._door_cache) > 256:
            self._door_cache.clear()
        self._door_cache[key] = entry
        return entry

    def geometry(self, state: SceneState):
        """Merged world vertices, triangles and per-triangle part table of a state."""
        packs = [self._static]
        for i, d in enumerate(self.scene.doors):
            packs.append(
                self._door_pack(i, state.door_q.get(d.id, 0.0), state.lever.get(d.id, 0.0))[0]
            )
        packs.append(self._pack([(p, pose, EXTRA) for p, pose in state.extra]))
        verts, tris, part_of, parts = [], [], [], []
        nv = 0
        for v, t, po, pa in packs:
            if not pa:
                continue
            verts += v
            tris += [x + nv for x in t]
            part_of += [x + len(parts) for x in po]
            parts += pa
            nv += sum(len(x) for x in v)
        return (
            np.concatenate(verts).astype(np.float32),
            np.concatenate(tris).astype(np.uint32),
            np.concatenate(part_of),
            parts,
        )

    # -- rendering ---------------------------------------------------------------------------
    def __getstate__(self):
        state = self.__dict__.copy()
        state["_rays_t"] = None
        state["_last"] = None
        return state

    def _pool(self, name: str, n: int, rng: np.random.Generator) -> np.ndarray:
        """A random window of a cached noise pool (standard normal or uniform, float32)."""
        pool = self._pools.get(name)
        if pool is None or len(pool) < n + 65536:
            # the pools come from a fixed seed so that a frame's noise depends only on its rng
            size = n + 65536
            g = np.random.default_rng(sum(map(ord, name)) * 7919)
            pool = (
                g.standard_normal(size, dtype=np.float32)
                if name.startswith("n")
                else g.random(size, dtype=np.float32)
            )
            self._pools[name] = pool
        o = int(rng.integers(0, len(pool) - n))
        return pool[o : o + n]

    def cast(self, state: SceneState, cam_pose: np.ndarray):
        """Ray cast from the camera.

        Returns ``(t_hit, hit, part index, normals (3, N), unit dirs (3, N), parts)``; normals
        and directions are in odom.
        """
        import open3d as o3d

        key = (
            cam_pose.tobytes(),
            tuple(sorted(state.door_q.items())),
            tuple(sorted(state.lever.items())),
            tuple((p.shape, p.size, pose.tobytes()) for p, pose in state.extra),
        )
        if self._last is not None and self._last[0] == key:
            t_hit, hit, pidx, normals, dirs, parts = self._last[1]
            return t_hit, hit, pidx, normals.copy(), dirs, parts
        verts, tris, part_of, parts = self.geometry(state)
        if self._rays_t is None:
            self._rays_t = o3d.core.Tensor.from_numpy(self._rays)
        r = cam_pose[:3, :3].astype(np.float32)
        d0, d1, d2 = self._dirs_t
        # world-frame rays (axis-aligned walls keep the BVH tight); explicit 3x3 product
        rays = self._rays
        rays[:, :3] = cam_pose[:3, 3]
        dirs = np.empty((3, len(d0)), np.float32)
        for i in range(3):
            np.multiply(r[i, 0], d0, out=dirs[i])
            dirs[i] += r[i, 1] * d1
            dirs[i] += r[i, 2] * d2
            rays[:, 3 + i] = dirs[i]
        rs = o3d.t.geometry.RaycastingScene()
        rs.add_triangles(o3d.core.Tensor(verts), o3d.core.Tensor(tris))
        if self.adaptive:
            t_hit, hit, pidx, normals = self._adaptive_cast(
                rs, verts, tris, part_of, cam_pose, dirs
            )
            out = (t_hit, hit, pidx, normals, dirs, parts)
            self._last = (key, out)
            return out[:3] + (normals.copy(),) + out[4:]
        res = rs.cast_rays(self._rays_t, nthreads=self.threads)
        t_hit = res["t_hit"].numpy()
        hit = np.isfinite(t_hit)
        prim = res["primitive_ids"].numpy().astype(np.int64)
        prim[~hit] = 0
        normals = np.ascontiguousarray(res["primitive_normals"].numpy().T)
        out = (t_hit, hit, part_of[prim], normals, dirs, parts)
        self._last = (key, out)
        return out[:3] + (normals.copy(),) + out[4:]

    def _adaptive_cast(self, rs, verts, tris, part_of, cam_pose, dirs):
        """Cast every other pixel of every other row; a pixel whose (up to four) surrounding
        samples hit one plane of one part gets its exact distance from that plane, the others
        (edges, small parts) are cast. Exact except for parts thinner than two pixels."""
        import open3d as o3d

        a, b, c = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
        nrm = np.cross(b - a, c - a)
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
        off = (nrm * a).sum(1)
        key = np.column_stack([part_of, np.round(nrm * 1e4), np.round(off * 1e4)])
        _, plane = np.unique(key, axis=0, return_inverse=True)
        plane = plane.reshape(-1).astype(np.int32)
        n_planes = int(plane.max()) + 1
        pl_n = np.zeros((n_planes, 3), np.float32)
        pl_d = np.zeros(n_planes, np.float32)
        pl_part = np.zeros(n_planes, np.int32)
        pl_n[plane], pl_d[plane], pl_part[plane] = nrm, off, part_of
        lo = self._lo_idx
        res = rs.cast_rays(o3d.core.Tensor(self._rays[lo]), nthreads=self.threads)
        hit_lo = np.isfinite(res["t_hit"].numpy())
        prim_lo = res["primitive_ids"].numpy().astype(np.int64)
        pl_lo = np.where(hit_lo, plane[np.where(hit_lo, prim_lo, 0)], -1).reshape(self._lo_shape)
        xs0, xs1, ys0, ys1 = self._lo_nb
        r0, r1 = pl_lo[ys0], pl_lo[ys1]
        p00 = r0[:, xs0]
        same = (p00 == r0[:, xs1]) & (p00 == r1[:, xs0]) & (p00 == r1[:, xs1])
        pl_px = np.where(same, p00, -2).reshape(-1)
        unc = np.flatnonzero(pl_px == -2)
        if len(unc):
            res = rs.cast_rays(o3d.core.Tensor(self._rays[unc]), nthreads=self.threads)
            hu = np.isfinite(res["t_hit"].numpy())
            pu = res["primitive_ids"].numpy().astype(np.int64)
            pl_px[unc] = np.where(hu, plane[np.where(hu, pu, 0)], -1)
        hit = pl_px >= 0
        pp = np.where(hit, pl_px, 0)
        nx, ny, nz = (np.ascontiguousarray(pl_n[:, i])[pp] for i in range(3))
        o = cam_pose[:3, 3].astype(np.float32)
        den = nx * dirs[0]
        den += ny * dirs[1]
        den += nz * dirs[2]
        num = pl_d[pp] - (nx * o[0] + ny * o[1] + nz * o[2])
        with np.errstate(divide="ignore", invalid="ignore"):
            t_hit = num / den
        hit &= t_hit > 0
        t_hit[~hit] = np.inf
        return t_hit, hit, pl_part[pp], np.stack([nx, ny, nz])

    def render(
        self, state: SceneState, cam_pose: np.ndarray, rng: np.random.Generator | None
    ) -> Frame:
        """Render a frame from ``cam_pose`` (4x4, camera optical frame in odom).

        ``rng=None`` renders noise-free (true depth rounded to mm, no dropouts, no colour noise).
        """
        h, w = self.cam.height, self.cam.width
        t_hit, hit, pidx, n, dirs, parts = self.cast(state, cam_pose)
        albedo = np.array([p.color for p, _, _ in parts], np.float32).T
        material = np.array([_MATERIAL[p.material] for p, _, _ in parts], np.int8)
        texture = np.array([_TEXTURE[p.texture] for p, _, _ in parts], np.int8)
        label = np.array([lb for _, lb, _ in parts], np.int16)
        lab = label[pidx]
        lab[~hit] = -3
        t = np.where(hit, t_hit, 0.0).astype(np.float32)
        z_true = t * self._dz
        z_true[~hit] = np.inf
        pts = dirs * t
        pts += cam_pose[:3, 3].astype(np.float32)[:, None]

        # shading: Lambert + specular lobe on metal, procedural texture, vignetting
        dn_ = n[0] * dirs[0] + n[1] * dirs[1] + n[2] * dirs[2]
        cos_v = np.abs(dn_)
        n *= np.where(dn_ > 0, -1.0, 1.0).astype(np.float32)
        to_l = self.scene.light.astype(np.float32)[:, None] - pts
        dist2 = to_l[0] ** 2 + to_l[1] ** 2 + to_l[2] ** 2 + 1e-6
        to_l /= np.sqrt(dist2)
        ndl = n[0] * to_l[0] + n[1] * to_l[1] + n[2] * to_l[2]
        lam = np.clip(ndl, 0.0, 1.0)
        shade = 0.35 + 0.85 * lam / (1.0 + 0.08 * dist2)
        shade *= self._texture(texture[pidx], pts)
        mat = material[pidx]
        col = albedo[:, pidx] * shade
        spec = np.flatnonzero(mat == 2)
        if len(spec):
            refl = to_l[:, spec] - 2 * ndl[spec] * n[:, spec]
            s = np.clip((refl * dirs[:, spec]).sum(0), 0.0, 1.0) ** 24
            col[:, spec] += 0.8 * s
        col[:, ~hit] = 0.05
        col *= self._vignette
        col *= 255.0
        if rng is not None:
            col += self.rn.sigma * self._pool("n_rgb", col.size, rng).reshape(col.shape)
        rgb8 = np.clip(col, 0, 255).astype(np.uint8).T.reshape(h, w, 3)
        luma = albedo.T @ np.array([0.299, 0.587, 0.114], np.float32)
        depth = self._depth(z_true, cos_v, luma[pidx], mat, hit, rng)
        labels = lab.reshape(h, w)
        boxes = self._boxes(labels, cam_pose, state)
        return Frame(rgb8, depth, z_true.reshape(h, w), labels, boxes)

    @staticmethod
    def _texture(kind: np.ndarray, p: np.ndarray) -> np.ndarray:
        out = np.ones(kind.shape, np.float32)
        for k in (0, 1, 2, 3):
            idx = np.flatnonzero(kind == k)
            if not len(idx):
                continue
            x, y, z = p[0, idx], p[1, idx], p[2, idx]
            if k == 1:  # wood grain
                g = np.sin(
                    110.0 * (z + 0.025 * np.sin(7.0 * (x + y)) + 0.004 * np.sin(41.0 * (x - y)))
                )
                out[idx] = 0.92 + 0.08 * g
            elif k == 2:  # floor tiles with grout lines
                f = (np.abs(((x / 0.4) % 1.0) - 0.5) > 0.47) | (
                    np.abs(((y / 0.4) % 1.0) - 0.5) > 0.47
                )
                out[idx] = np.where(f, 0.65, 1.0) * (0.95 + 0.05 * np.sin(37 * x) * np.sin(23 * y))
            elif k == 3:  # checker (pictures)
                c = (np.floor(x * 12) + np.floor(y * 12) + np.floor(z * 12)) % 2
                out[idx] = 0.55 + 0.45 * c
            else:  # slight mottling
                out[idx] = 0.97 + 0.03 * np.sin(13 * x + 7 * y) * np.sin(11 * z)
        return out

    def _depth(self, z, cos_v, luma, mat, hit, rng) -> np.ndarray:
        cam, dn, h, w = self.cam, self.dn, self.cam.height, self.cam.width
        valid = hit & (z >= cam.min_range) & (z <= cam.max_range)
        zz = np.where(valid, z, 1.0).astype(np.float32)
        if rng is not None:
            sigma = dn.sigma_a + dn.sigma_b * (zz - 0.4) ** 2
            zz += self._pool("n_depth", zz.size, rng) * sigma
            fb = np.float32(cam.fx * dn.baseline / dn.disparity_step)
            zz = fb / np.maximum(np.round(fb / zz), 1.0)
            u = self._pool("u_depth", zz.size, rng)
            drop = u < dn.p_random
            drop |= cos_v < dn.grazing_cos
            drop |= (luma < dn.dark_luma) & (u < dn.p_dark)
            drop |= (mat == 2) & (cos_v > dn.specular_cos) & (u < dn.p_specular)
            zi = np.where(hit, z, 50.0).reshape(h, w)
            edge = np.zeros((h, w), bool)
            jx = np.abs(np.diff(zi, axis=1)) > dn.edge_jump * np.minimum(zi[:, 1:], zi[:, :-1])
            jy = np.abs(np.diff(zi, axis=0)) > dn.edge_jump * np.minimum(zi[1:], zi[:-1])
            edge[:, 1:] |= jx
            edge[:, :-1] |= jx
            edge[1:] |= jy
            edge[:-1] |= jy
            drop |= edge.reshape(-1) & (u < dn.p_edge)
            valid &= ~drop
        mm = np.round(zz * 1000.0)
        mm[~valid] = 0
        return np.clip(mm, 0, 65535).astype(np.uint16).reshape(h, w)

    def _boxes(self, labels: np.ndarray, cam_pose: np.ndarray, state: SceneState) -> list[Box2D]:
        cam, h, w = self.cam, self.cam.height, self.cam.width
        inv = np.linalg.inv(cam_pose)
        out = []
        for i, d in enumerate(self.scene.doors):
            _, pverts, hverts = self._door_pack(
                i, state.door_q.get(d.id, 0.0), state.lever.get(d.id, 0.0)
            )
            for k, (verts, lab_ids) in enumerate(
                ((np.concatenate([pverts, hverts]), (2 * i, 2 * i + 1)), (hverts, (2 * i + 1,)))
            ):
                pc = verts @ inv[:3, :3].T + inv[:3, 3]
                front = pc[:, 2] > 0.05
                if not front.any():
                    continue
                uu = cam.fx * pc[front, 0] / pc[front, 2] + cam.cx + 0.5
                vv = cam.fy * pc[front, 1] / pc[front, 2] + cam.cy + 0.5
                hull = cv2.convexHull(np.column_stack([uu, vv]).astype(np.float32))
                area = float(cv2.contourArea(hull))
                x0, x1, y0, y1 = uu.min(), uu.max(), vv.min(), vv.max()
                if x1 < 0 or y1 < 0 or x0 > w or y0 > h:
                    continue
                truncated = bool(x0 < 0 or y0 < 0 or x1 > w or y1 > h or not front.all())
                cx0, cy0 = max(int(np.floor(x0)), 0), max(int(np.floor(y0)), 0)
                sub = labels[cy0 : min(int(np.ceil(y1)), h), cx0 : min(int(np.ceil(x1)), w)]
                mask = (sub >> 1) == i if len(lab_ids) > 1 else sub == lab_ids[0]
                npx = int(mask.sum())
                if npx:
                    rows = np.flatnonzero(mask.any(1))
                    cols = np.flatnonzero(mask.any(0))
                    vb = (
                        cx0 + int(cols[0]),
                        cy0 + int(rows[0]),
                        cx0 + int(cols[-1]) + 1,
                        cy0 + int(rows[-1]) + 1,
                    )
                else:
                    vb = (0, 0, 0, 0)
                oid, did, cls = self.objects[2 * i + k]
                out.append(
                    Box2D(
                        oid,
                        did,
                        cls,
                        float(max(x0, 0)),
                        float(max(y0, 0)),
                        float(min(x1, w)),
                        float(min(y1, h)),
                        *vb,
                        npx,
                        truncated,
                        area,
                    )
                )
        return out
