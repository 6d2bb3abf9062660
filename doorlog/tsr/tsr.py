"""TSR type: frame ``T0_w``, end-effector offset ``Tw_e``, bounds ``Bw`` (6x2), distance, sampling.

Conventions (``../shared/METHOD.md``): displacement of a pose ``T0_s`` is read off
``Tw_s' = inv(T0_w) @ T0_s @ inv(Tw_e)`` as ``(t_x, t_y, t_z, atan2(R32, R33), -asin(R31),
atan2(R21, R11))`` (roll, pitch, yaw; ``R = Rz(yaw) Ry(pitch) Rx(roll)``); per component the excess
over the bounds; the distance is the (weighted) norm of the excess. Angles are compared modulo
2 pi, so a displacement just across +-pi is near a bound at pi.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

TWO_PI = 2 * np.pi


def rpy_from_matrix(r: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw of ``R = Rz(yaw) Ry(pitch) Rx(roll)`` exactly as METHOD.md reads them."""
    return np.array(
        [
            np.arctan2(r[2, 1], r[2, 2]),
            -np.arcsin(np.clip(r[2, 0], -1.0, 1.0)),
            np.arctan2(r[1, 0], r[0, 0]),
        ]
    )


def matrix_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll),
        np.sin(roll),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def transform_from_xyzrpy(v: Sequence[float]) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = matrix_from_rpy(v[3], v[4], v[5])
    m[:3, 3] = v[:3]
    return m


def inv(t: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = t[:3, :3].T
    out[:3, 3] = -t[:3, :3].T @ t[:3, 3]
    return out


def displacement(t0_w: np.ndarray, tw_e: np.ndarray, t0_s: np.ndarray) -> np.ndarray:
    """The 6-vector displacement ``d_w`` of end-effector pose ``t0_s`` in TSR frame w."""
    tw_s = inv(t0_w) @ t0_s @ inv(tw_e)
    return np.concatenate([tw_s[:3, 3], rpy_from_matrix(tw_s[:3, :3])])


def _excess(d: np.ndarray, bw: np.ndarray) -> np.ndarray:
    lo, hi = bw[:, 0], bw[:, 1]
    dx = np.where(d < lo, d - lo, np.where(d > hi, d - hi, 0.0))
    # rotations: the bound interval repeats every 2 pi; take the nearest copy
    for i in range(3, 6):
        if dx[i] == 0.0 or hi[i] - lo[i] >= TWO_PI:
            dx[i] = 0.0
            continue
        best = dx[i]
        for shift in (-TWO_PI, TWO_PI):
            di = d[i] + shift
            e = di - lo[i] if di < lo[i] else di - hi[i] if di > hi[i] else 0.0
            if abs(e) < abs(best):
                best = e
        dx[i] = best
    return dx


@dataclass
class TSR:
    """A Task Space Region: ``T0_w`` (4x4), ``Tw_e`` (4x4), ``Bw`` (6x2 bounds in w)."""

    T0_w: np.ndarray = field(default_factory=lambda: np.eye(4))
    Tw_e: np.ndarray = field(default_factory=lambda: np.eye(4))
    Bw: np.ndarray = field(default_factory=lambda: np.zeros((6, 2)))

    def __post_init__(self) -> None:
        self.T0_w = np.asarray(self.T0_w, dtype=float)
        self.Tw_e = np.asarray(self.Tw_e, dtype=float)
        self.Bw = np.asarray(self.Bw, dtype=float).reshape(6, 2)
        if np.any(self.Bw[:, 0] > self.Bw[:, 1]):
            raise ValueError("TSR bounds need min <= max in every row")

    def displacement(self, t0_s: np.ndarray) -> np.ndarray:
        return displacement(self.T0_w, self.Tw_e, t0_s)

    def excess(self, t0_s: np.ndarray) -> np.ndarray:
        """Per-component distance ``dx`` outside the bounds (0 inside)."""
        return _excess(self.displacement(t0_s), self.Bw)

    def distance(self, t0_s: np.ndarray, rot_weight: float = 1.0) -> float:
        dx = self.excess(t0_s)
        dx[3:] *= rot_weight
        return float(np.linalg.norm(dx))

    def contains(self, t0_s: np.ndarray, tol: float = 1e-9) -> bool:
        return self.distance(t0_s) <= tol

    def pose_at(self, d: Sequence[float]) -> np.ndarray:
        """End-effector pose for displacement ``d`` in w: ``T0_w @ T(d) @ Tw_e``."""
        return self.T0_w @ transform_from_xyzrpy(d) @ self.Tw_e

    def sample(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """A pose drawn uniformly over the bounds."""
        rng = rng or np.random.default_rng()
        return self.pose_at(rng.uniform(self.Bw[:, 0], self.Bw[:, 1]))

    def project(self, t0_s: np.ndarray) -> np.ndarray:
        """The pose of the TSR nearest to ``t0_s`` in displacement coordinates (clamped)."""
        d = self.displacement(t0_s)
        return self.pose_at(d - _excess(d, self.Bw))


@dataclass
class TSRChain:
    """TSRs composed in sequence: each TSR's ``T0_w`` is relative to the previous TSR's sample.

    The first TSR's ``T0_w`` is in world coordinates. A pose of the chain is
    ``T0_w1 T(d1) Tw_e1 T(d2) Tw_e2 ...`` with each ``d_i`` within its ``Bw_i``.
    """

    tsrs: list[TSR]

    def pose_at(self, ds: Sequence[Sequence[float]]) -> np.ndarray:
        t = np.eye(4)
        for tsr, d in zip(self.tsrs, ds, strict=True):
            t = t @ tsr.T0_w @ transform_from_xyzrpy(d) @ tsr.Tw_e
        return t

    def sample(self, rng: np.random.Generator | None = None) -> np.ndarray:
        rng = rng or np.random.default_rng()
        return self.pose_at([rng.uniform(t.Bw[:, 0], t.Bw[:, 1]) for t in self.tsrs])

    def distance(self, t0_s: np.ndarray, rot_weight: float = 1.0, restarts: int = 4) -> float:
        """Distance to the chain: min over its free displacements of the pose error (numerical)."""
        from scipy.optimize import minimize

        free = [
            (i, j) for i, t in enumerate(self.tsrs) for j in range(6) if t.Bw[j, 1] > t.Bw[j, 0]
        ]

        def pose_err(x: np.ndarray) -> float:
            ds = [t.Bw[:, 0].copy() for t in self.tsrs]
            for (i, j), v in zip(free, x, strict=True):
                ds[i][j] = v
            e = inv(self.pose_at(ds)) @ t0_s
            rot = np.arccos(np.clip((np.trace(e[:3, :3]) - 1) / 2, -1, 1))
            return float(np.hypot(np.linalg.norm(e[:3, 3]), rot_weight * rot))

        if not free:
            return pose_err(np.zeros(0))
        bounds = [(self.tsrs[i].Bw[j, 0], self.tsrs[i].Bw[j, 1]) for i, j in free]
        rng = np.random.default_rng(0)
        best = np.inf
        for _ in range(restarts):
            x0 = np.array([rng.uniform(lo, hi) for lo, hi in bounds])
            res = minimize(pose_err, x0, bounds=bounds, method="L-BFGS-B")
            best = min(best, float(res.fun))
        return best
