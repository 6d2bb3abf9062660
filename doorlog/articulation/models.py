"""Candidate articulation models on 3-D handle positions (orientations optional).

Every model is a dataclass implementing :class:`ArticulationModel`, the one model interface,
and is registered by name in :data:`REGISTRY`; everything else (``MODEL_NAMES``, MLESAC,
``build_model``, ``model_from_params``, the prior store, the viewer) is derived from it. The
interface has two halves:

* class level, on stacked parameter rows (one row per hypothesis, so MLESAC scores many at
  once): ``hypotheses`` (from minimal samples of ``min_samples`` points), ``row_errors``,
  ``refine`` (weighted least squares), ``within_limits``, and the constructors ``from_row``
  (a row canonicalised on the observations) and ``from_params`` (the inverse of ``params``);
  ``k`` is the number of parameters in the BIC, ``dof`` the configuration's dimension;
* per model: ``to_row``, ``errors`` (distance of each observation to the model),
  ``configuration`` (position along the line, angle on the arc), ``predict`` (positions at
  given configurations), ``predict_orientation``, ``predict_next`` and ``params``.

Parameter rows: rigid ``[p(3)]``; prismatic ``[a(3), e(3)]``; revolute ``[c(3), n(3), r]``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar, TypeVar

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from doorlog.articulation.plausibility import DirectionPrior

_EPS = 1e-9


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > _EPS, n, 1.0)


def _orthonormal(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing ``n`` to a right-handed orthonormal basis."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = _unit(np.cross(n, helper))
    return u, np.cross(n, u)


def orientation_errors(predicted: Rotation, observed: np.ndarray) -> np.ndarray:
    """Rotation angle [rad] between predicted rotations and observed quaternions (x, y, z, w)."""
    return (predicted.inv() * Rotation.from_quat(observed)).magnitude()


def _mean_rotation(rotations: Rotation, weights: np.ndarray | None = None) -> Rotation:
    if weights is not None and float(np.sum(weights)) <= 0:
        weights = None
    return rotations.mean(weights=weights)


# --------------------------------------------------------------------------------------------
# The model interface


class ArticulationModel(ABC):
    """The interface every articulation model implements (see the module docstring)."""

    name: ClassVar[str]
    k: ClassVar[int]  # free parameters (BIC)
    min_samples: ClassVar[int]  # points of a minimal sample (one hypothesis)
    dof: ClassVar[int]  # dimension of the configuration q (0: it cannot move)
    error_dim: ClassVar[int] = 2  # dimension of an observation's residual (line, circle: 2)
    limited_by_max_radius: ClassVar[bool] = False  # hypotheses/refits bounded by max_radius
    orientation: np.ndarray | None  # quaternion (x, y, z, w) at q = 0, when orientations are used

    # -- vectorised, on parameter rows (H, p); points (N, 3) ---------------------------------
    @staticmethod
    @abstractmethod
    def hypotheses(
        points: np.ndarray, idx: np.ndarray, max_radius: float = np.inf
    ) -> tuple[np.ndarray, np.ndarray]:
        """Rows from the minimal samples ``idx`` (H, min_samples) and which are valid."""

    @staticmethod
    @abstractmethod
    def row_errors(rows: np.ndarray, points: np.ndarray) -> np.ndarray:
        """(H, N) distances of the points to each row's model."""

    @staticmethod
    @abstractmethod
    def refine(
        points: np.ndarray,
        w: np.ndarray,
        row: np.ndarray,
        max_radius: float = np.inf,
        prior: DirectionPrior | None = None,
    ) -> np.ndarray:
        """Weighted least-squares refinement of ``row`` (weights: EM inlier probabilities),
        the axis or direction under ``prior`` when given."""

    @classmethod
    def within_limits(cls, row: np.ndarray, max_radius: float) -> bool:
        """Whether a refined row is admissible (only circles have a limit: ``max_radius``)."""
        return True

    # -- construction --------------------------------------------------------------------------
    @classmethod
    @abstractmethod
    def from_row(cls: type[_M], row: np.ndarray, points: np.ndarray, weights: np.ndarray) -> _M:
        """The model of a parameter row, canonicalised on the observations (no orientation)."""

    @classmethod
    @abstractmethod
    def from_params(cls: type[_M], params: dict[str, Any]) -> _M:
        """Rebuild a model from :meth:`params` output."""

    # -- one model -----------------------------------------------------------------------------
    @abstractmethod
    def to_row(self) -> np.ndarray:
        """The packed parameter row."""

    @abstractmethod
    def configuration(self, points: np.ndarray) -> np.ndarray:
        """The configuration q of each observation."""

    def travel(self, points: np.ndarray) -> np.ndarray:
        """Each observation's position along the motion, in metres (the configuration)."""
        return self.configuration(points)

    @abstractmethod
    def predict(self, q: np.ndarray) -> np.ndarray:
        """Positions at configurations ``q``."""

    @abstractmethod
    def params(self) -> dict[str, Any]:
        """JSON-friendly parameters."""

    def errors(self, points: np.ndarray) -> np.ndarray:
        """Distance of each observation to the model."""
        return self.row_errors(self.to_row()[None], points)[0]

    def predict_orientation(self, q: np.ndarray) -> np.ndarray | None:
        """The constant orientation (quaternions), or ``None`` when unknown."""
        if self.orientation is None:
            return None
        return np.repeat(self.orientation[None], len(np.atleast_1d(q)), axis=0)

    def predict_next(self, points: np.ndarray, n_steps: int = 1) -> np.ndarray:
        """Continue the motion with the mean step of the observed configurations."""
        return self.predict(_next_configs(self.configuration(points), n_steps))

    def _with_orientation(self, out: dict[str, Any]) -> dict[str, Any]:
        if self.orientation is not None:
            out["orientation"] = self.orientation.tolist()
        return out


_M = TypeVar("_M", bound=ArticulationModel)
Model = ArticulationModel  # the type of a fitted model (kept for importers)

REGISTRY: dict[str, type[ArticulationModel]] = {}
"""Model name -> model class, in the order the models are compared (ties go to the first)."""


def register(cls: type[_M]) -> type[_M]:
    """Class decorator: add a model class to :data:`REGISTRY` under its ``name``."""
    if cls.name in REGISTRY:
        raise ValueError(f"articulation model {cls.name!r} registered twice")
    REGISTRY[cls.name] = cls
    return cls


def model_class(name: str) -> type[ArticulationModel]:
    """The registered class of model ``name``, or ``ValueError``."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown articulation model {name!r}") from None


def _orientation_param(params: dict[str, Any]) -> np.ndarray | None:
    ori = params.get("orientation")
    return None if ori is None else np.asarray(ori, float)


# --------------------------------------------------------------------------------------------
# Model dataclasses


@register
@dataclass
class RigidModel(ArticulationModel):
    """A handle that does not move: a fixed position (k = 3)."""

    position: np.ndarray
    orientation: np.ndarray | None = None  # quaternion (x, y, z, w) when orientations are used
    name: ClassVar[str] = "rigid"
    k: ClassVar[int] = 3
    min_samples: ClassVar[int] = 1
    dof: ClassVar[int] = 0
    error_dim: ClassVar[int] = 3  # the residual to a point is 3-D

    @staticmethod
    def hypotheses(
        points: np.ndarray, idx: np.ndarray, max_radius: float = np.inf
    ) -> tuple[np.ndarray, np.ndarray]:
        """See :func:`rigid_hypotheses`."""
        return rigid_hypotheses(points, idx)

    @staticmethod
    def row_errors(rows: np.ndarray, points: np.ndarray) -> np.ndarray:
        """See :func:`rigid_errors`."""
        return rigid_errors(rows, points)

    @staticmethod
    def refine(
        points: np.ndarray,
        w: np.ndarray,
        row: np.ndarray,
        max_radius: float = np.inf,
        prior: DirectionPrior | None = None,
    ) -> np.ndarray:
        """See :func:`rigid_refine`."""
        return rigid_refine(points, w, row)

    @classmethod
    def from_row(cls, row: np.ndarray, points: np.ndarray, weights: np.ndarray) -> RigidModel:
        """The fixed position ``row[:3]``."""
        return cls(np.asarray(row[:3], float))

    @classmethod
    def from_params(cls, params: dict[str, Any]) -> RigidModel:
        """Rebuild from ``params()``."""
        return cls(np.asarray(params["position"], float), _orientation_param(params))

    def to_row(self) -> np.ndarray:
        """``[p]``."""
        return self.position

    def configuration(self, points: np.ndarray) -> np.ndarray:
        """Always 0: a rigid link has no degree of freedom."""
        return np.zeros(len(points))

    def predict(self, q: np.ndarray) -> np.ndarray:
        """The fixed position, once per configuration."""
        return np.repeat(self.position[None], len(np.atleast_1d(q)), axis=0)

    def predict_next(self, points: np.ndarray, n_steps: int = 1) -> np.ndarray:
        """The next ``n_steps`` positions: the same point."""
        return self.predict(np.zeros(n_steps))

    def params(self) -> dict[str, Any]:
        """JSON-friendly parameters."""
        return self._with_orientation({"position": self.position.tolist()})


@register
@dataclass
class PrismaticModel(ArticulationModel):
    """Translation along a unit direction ``e`` from the origin ``a`` (k = 6)."""

    origin: np.ndarray
    direction: np.ndarray
    q_range: tuple[float, float] = (0.0, 0.0)
    orientation: np.ndarray | None = None
    name: ClassVar[str] = "prismatic"
    k: ClassVar[int] = 6
    min_samples: ClassVar[int] = 2
    dof: ClassVar[int] = 1

    @staticmethod
    def hypotheses(
        points: np.ndarray, idx: np.ndarray, max_radius: float = np.inf
    ) -> tuple[np.ndarray, np.ndarray]:
        """See :func:`prismatic_hypotheses`."""
        return prismatic_hypotheses(points, idx)

    @staticmethod
    def row_errors(rows: np.ndarray, points: np.ndarray) -> np.ndarray:
        """See :func:`prismatic_errors`."""
        return prismatic_errors(rows, points)

    @staticmethod
    def refine(
        points: np.ndarray,
        w: np.ndarray,
        row: np.ndarray,
        max_radius: float = np.inf,
        prior: DirectionPrior | None = None,
    ) -> np.ndarray:
        """See :func:`prismatic_refine`."""
        return prismatic_refine(points, w, row, prior=prior)

    @classmethod
    def from_row(cls, row: np.ndarray, points: np.ndarray, weights: np.ndarray) -> PrismaticModel:
        """Origin at the first observation's projection, direction along the motion."""
        a, e = np.asarray(row[:3], float), _unit(np.asarray(row[3:6], float))
        t = (points - a) @ e
        if len(t) > 1 and t[-1] < t[0]:
            e, t = -e, -t
        a = a + t[0] * e if len(t) else a
        q = (points - a) @ e
        return cls(a, e, _q_range(q, weights))

    @classmethod
    def from_params(cls, params: dict[str, Any]) -> PrismaticModel:
        """Rebuild from ``params()``."""
        return cls(
            np.asarray(params["origin"], float),
            np.asarray(params["direction"], float),
            tuple(params.get("q_range", (0.0, 0.0))),
            _orientation_param(params),
        )

    def to_row(self) -> np.ndarray:
        """``[a, e]``."""
        return np.concatenate([self.origin, self.direction])

    def configuration(self, points: np.ndarray) -> np.ndarray:
        """Signed distance along the line from the origin [m]."""
        return (np.asarray(points) - self.origin) @ self.direction

    def predict(self, q: np.ndarray) -> np.ndarray:
        """Positions at configurations ``q`` [m]."""
        return self.origin + np.atleast_1d(q)[:, None] * self.direction

    def params(self) -> dict[str, Any]:
        """JSON-friendly parameters."""
        return self._with_orientation(
            {
                "origin": self.origin.tolist(),
                "direction": self.direction.tolist(),
                "q_range": list(self.q_range),
            }
        )


@register
@dataclass
class RevoluteModel(ArticulationModel):
    """Rotation about the axis ``n`` through the centre ``c`` at radius ``r`` (k = 7).

    ``ref`` is the unit vector in the plane of motion at angle 0 (towards the first observed
    handle position); the angle grows right-handedly about ``axis``, which is oriented so that
    the observed motion has increasing angle. ``orientation`` is the handle orientation at
    angle 0 when orientations are used.
    """

    center: np.ndarray
    axis: np.ndarray
    radius: float
    ref: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    q_range: tuple[float, float] = (0.0, 0.0)
    orientation: np.ndarray | None = None
    name: ClassVar[str] = "revolute"
    k: ClassVar[int] = 7
    min_samples: ClassVar[int] = 3
    dof: ClassVar[int] = 1
    limited_by_max_radius: ClassVar[bool] = True

    @staticmethod
    def hypotheses(
        points: np.ndarray, idx: np.ndarray, max_radius: float = np.inf
    ) -> tuple[np.ndarray, np.ndarray]:
        """See :func:`revolute_hypotheses`."""
        return revolute_hypotheses(points, idx, max_radius)

    @staticmethod
    def row_errors(rows: np.ndarray, points: np.ndarray) -> np.ndarray:
        """See :func:`revolute_errors`."""
        return revolute_errors(rows, points)

    @staticmethod
    def refine(
        points: np.ndarray,
        w: np.ndarray,
        row: np.ndarray,
        max_radius: float = np.inf,
        prior: DirectionPrior | None = None,
    ) -> np.ndarray:
        """See :func:`revolute_refine`."""
        return revolute_refine(points, w, row, max_radius=max_radius, prior=prior)

    @classmethod
    def within_limits(cls, row: np.ndarray, max_radius: float) -> bool:
        """The radius is below ``max_radius`` (up to rounding)."""
        return bool(row[6] < max_radius * (1 + 1e-9))

    @classmethod
    def from_row(cls, row: np.ndarray, points: np.ndarray, weights: np.ndarray) -> RevoluteModel:
        """``ref`` towards the first observation, axis oriented so the angle grows."""
        c, n, r = np.asarray(row[:3], float), _unit(np.asarray(row[3:6], float)), float(row[6])
        v0 = points[0] - c
        ref = v0 - (v0 @ n) * n
        ref = _unit(ref) if np.linalg.norm(ref) > _EPS else _orthonormal(n)[0]
        model = cls(c, n, r, ref)
        q = model.configuration(points)
        if len(q) > 1 and q[-1] < q[0]:
            model = cls(c, -n, r, ref)
            q = model.configuration(points)
        model.q_range = _q_range(q, weights)
        return model

    @classmethod
    def from_params(cls, params: dict[str, Any]) -> RevoluteModel:
        """Rebuild from ``params()`` (``ref`` defaults to a vector normal to the axis)."""
        return cls(
            np.asarray(params["center"], float),
            np.asarray(params["axis"], float),
            float(params["radius"]),
            np.asarray(params.get("ref", _orthonormal(np.asarray(params["axis"], float))[0])),
            tuple(params.get("q_range", (0.0, 0.0))),
            _orientation_param(params),
        )

    def to_row(self) -> np.ndarray:
        """``[c, n, r]``."""
        return np.concatenate([self.center, self.axis, [self.radius]])

    def configuration(self, points: np.ndarray) -> np.ndarray:
        """Angle on the arc [rad], unwrapped along the observation order."""
        v = np.asarray(points) - self.center
        w = v - np.outer(v @ self.axis, self.axis)
        other = np.cross(self.axis, self.ref)
        return np.unwrap(np.arctan2(w @ other, w @ self.ref))

    def travel(self, points: np.ndarray) -> np.ndarray:
        """Arc length along the circle [m]."""
        return self.configuration(points) * self.radius

    def predict(self, q: np.ndarray) -> np.ndarray:
        """Positions at angles ``q`` [rad]."""
        q = np.atleast_1d(q)[:, None]
        other = np.cross(self.axis, self.ref)
        return self.center + self.radius * (np.cos(q) * self.ref + np.sin(q) * other)

    def predict_orientation(self, q: np.ndarray) -> np.ndarray | None:
        """The orientation at angle 0 turned about the axis by ``q``, or ``None``."""
        if self.orientation is None:
            return None
        turn = Rotation.from_rotvec(np.atleast_1d(q)[:, None] * self.axis)
        return (turn * Rotation.from_quat(self.orientation)).as_quat()

    def params(self) -> dict[str, Any]:
        """JSON-friendly parameters."""
        return self._with_orientation(
            {
                "center": self.center.tolist(),
                "axis": self.axis.tolist(),
                "radius": float(self.radius),
                "ref": self.ref.tolist(),
                "q_range": list(self.q_range),
            }
        )


# Derived from the registry (kept for importers).
MODEL_NAMES: tuple[str, ...] = tuple(REGISTRY)
MODEL_CLASSES: dict[str, type[ArticulationModel]] = REGISTRY


def model_from_params(name: str, params: dict[str, Any]) -> Model:
    """Rebuild a model from ``params()`` output (the semantic map and prior store use this)."""
    return model_class(name).from_params(params)


def _next_configs(q: np.ndarray, n_steps: int) -> np.ndarray:
    if len(q) < 2:
        step = 0.0
    else:
        step = (q[-1] - q[0]) / (len(q) - 1)
    last = q[-1] if len(q) else 0.0
    return last + step * np.arange(1, n_steps + 1)


# --------------------------------------------------------------------------------------------
# Vectorised hypotheses and errors: rows of parameters, (H, p); points (N, 3); errors (H, N)


def rigid_hypotheses(points: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``[p]`` from one sampled point each; ``idx`` is (H, 1). All are valid."""
    return points[idx[:, 0]], np.ones(len(idx), bool)


def rigid_errors(rows: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(H, N) distances of the points to each hypothesis position."""
    diff = points[None, :, :] - rows[:, None, :3]
    return np.sqrt(np.einsum("hnk,hnk->hn", diff, diff))


def prismatic_hypotheses(points: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``[a, e]`` through two sampled points; invalid where the points coincide."""
    p1, p2 = points[idx[:, 0]], points[idx[:, 1]]
    d = p2 - p1
    length = np.linalg.norm(d, axis=1)
    valid = length > 1e-6
    return np.hstack([p1, _unit(d)]), valid


def prismatic_errors(rows: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(H, N) distances of the points to each hypothesis line."""
    v = points[None, :, :] - rows[:, None, :3]
    t = np.einsum("hnk,hk->hn", v, rows[:, 3:6])
    sq = np.einsum("hnk,hnk->hn", v, v) - t * t
    return np.sqrt(np.maximum(sq, 0.0))


def revolute_hypotheses(
    points: np.ndarray, idx: np.ndarray, max_radius: float = np.inf
) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``[c, n, r]``: the circle through three sampled points (circumcircle).

    Invalid where the points are (nearly) collinear or the radius exceeds ``max_radius``.
    """
    p1, p2, p3 = points[idx[:, 0]], points[idx[:, 1]], points[idx[:, 2]]
    a, b = p1 - p3, p2 - p3
    axb = np.cross(a, b)
    s = np.einsum("hk,hk->h", axb, axb)
    safe = np.where(s > 1e-18, s, 1.0)
    aa = np.einsum("hk,hk->h", a, a)[:, None]
    bb = np.einsum("hk,hk->h", b, b)[:, None]
    center = p3 + np.cross(aa * b - bb * a, axb) / (2.0 * safe[:, None])
    radius = np.linalg.norm(p1 - center, axis=1)
    valid = (s > 1e-18) & np.isfinite(radius) & (radius < max_radius)
    return np.hstack([center, _unit(axb), radius[:, None]]), valid


def revolute_errors(rows: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(H, N) distances of the points to each hypothesis circle."""
    v = points[None, :, :] - rows[:, None, :3]
    h = np.einsum("hnk,hk->hn", v, rows[:, 3:6])
    rho = np.sqrt(np.maximum(np.einsum("hnk,hnk->hn", v, v) - h * h, 0.0))
    return np.sqrt(h * h + (rho - rows[:, 6:7]) ** 2)


# --------------------------------------------------------------------------------------------
# Weighted least-squares refinement (weights are the EM inlier probabilities z_i)


def _weighted_mean_cov(points: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    w = w / w.sum()
    mean = w @ points
    centred = points - mean
    return mean, (centred * w[:, None]).T @ centred


def rigid_refine(points: np.ndarray, w: np.ndarray, row: np.ndarray, **_: Any) -> np.ndarray:
    """Weighted mean: the least-squares fixed point."""
    if w.sum() <= 0:
        return row
    return _weighted_mean_cov(points, w)[0]


def prismatic_refine(
    points: np.ndarray,
    w: np.ndarray,
    row: np.ndarray,
    prior: DirectionPrior | None = None,
    **_: Any,
) -> np.ndarray:
    """Weighted total least squares line (principal direction of the weighted covariance).

    Under a direction prior the direction maximises ``e' S e -/+ s^2 (e.g)^2`` (``S`` the weighted
    scatter, ``s`` the prior's scale): the squared residuals plus the prior's angular penalty,
    still one eigenvector."""
    if w.sum() <= 0 or np.count_nonzero(w > 1e-6) < 2:
        return row
    mean, cov = _weighted_mean_cov(points, w)
    if prior is not None:
        gg = np.outer(prior.g, prior.g) * prior.scale**2 / float(w.sum())
        cov = cov - gg if prior.target == "horizontal" else cov + gg
    vals, vecs = np.linalg.eigh(cov)
    if vals[-1] <= 1e-18:
        return row
    e = vecs[:, -1]
    if e @ row[3:6] < 0:
        e = -e
    return np.concatenate([mean, e])


def revolute_init(points: np.ndarray, w: np.ndarray) -> np.ndarray | None:
    """Closed-form start: weighted plane (PCA) then algebraic (Kasa) circle in that plane."""
    if np.count_nonzero(w > 1e-6) < 3:
        return None
    mean, cov = _weighted_mean_cov(points, w)
    vecs = np.linalg.eigh(cov)[1]
    n, u, v = vecs[:, 0], vecs[:, 2], vecs[:, 1]
    x, y = (points - mean) @ u, (points - mean) @ v
    a_mat = np.column_stack([2 * x, 2 * y, np.ones_like(x)]) * np.sqrt(w)[:, None]
    rhs = (x * x + y * y) * np.sqrt(w)
    try:
        sol = np.linalg.lstsq(a_mat, rhs, rcond=None)[0]
    except np.linalg.LinAlgError:
        return None
    r2 = sol[2] + sol[0] ** 2 + sol[1] ** 2
    if not np.isfinite(r2) or r2 <= 0:
        return None
    center = mean + sol[0] * u + sol[1] * v
    return np.concatenate([center, n, [np.sqrt(r2)]])


def revolute_refine(
    points: np.ndarray,
    w: np.ndarray,
    row: np.ndarray,
    max_radius: float = np.inf,
    prior: DirectionPrior | None = None,
    **_: Any,
) -> np.ndarray:
    """Weighted geometric circle fit (``scipy.optimize.least_squares``) from ``row``.

    Parameters: centre (3), a 2-D tilt of the axis in its tangent plane, radius (bounded by
    ``max_radius``). Residuals are the out-of-plane and radial parts, scaled by ``sqrt(w)``;
    under a direction prior also the axis's deviation from its target (vertical: the axis's part
    normal to ``g``; horizontal: its part along ``g``), scaled by the prior's ``scale``.
    """
    keep = w > 1e-3
    if np.count_nonzero(keep) < 3:
        return row
    pts, sw = points[keep], np.sqrt(w[keep])
    n0 = _unit(row[3:6])
    b1, b2 = _orthonormal(n0)
    # Anchor the centre near the data: least_squares is better conditioned in local offsets.
    anchor = pts.mean(axis=0)

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        mvec = n0 + x[3] * b1 + x[4] * b2
        norm = float(np.linalg.norm(mvec))
        return anchor + x[:3], mvec / norm, x[5], norm

    def parts(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        c, n, r, norm = unpack(x)
        v = pts - c
        h = v @ n
        w_vec = v - np.outer(h, n)
        rho = np.maximum(np.linalg.norm(w_vec, axis=1), 1e-12)
        return h, w_vec, rho, n, norm

    if prior is not None:
        proj = (
            np.eye(3) - np.outer(prior.g, prior.g)
            if prior.target == "vertical"
            else prior.g[None, :]
        )

    def residuals(x: np.ndarray) -> np.ndarray:
        h, _, rho, n, _ = parts(x)
        out = [h * sw, (rho - x[5]) * sw]
        if prior is not None:
            out.append(prior.scale * (proj @ n))
        return np.concatenate(out)

    def jacobian(x: np.ndarray) -> np.ndarray:
        # h = (p - c).n, rho = |w|, w = (p - c) - h n; n = m/|m|, m = n0 + t1 b1 + t2 b2.
        h, w_vec, rho, n, norm = parts(x)
        dh_dt = np.column_stack([w_vec @ b1, w_vec @ b2]) / norm
        jac = np.zeros((2 * len(pts) + (len(proj) if prior is not None else 0), 6))
        jac[: len(pts), :3] = -n[None, :] * sw[:, None]
        jac[: len(pts), 3:5] = dh_dt * sw[:, None]
        jac[len(pts) : 2 * len(pts), :3] = -(w_vec / rho[:, None]) * sw[:, None]
        jac[len(pts) : 2 * len(pts), 3:5] = -(h / rho)[:, None] * dh_dt * sw[:, None]
        jac[len(pts) : 2 * len(pts), 5] = -sw
        if prior is not None:  # d n / d t_i = (b_i - n (n . b_i)) / |m|
            dn = np.column_stack([b1 - n * (n @ b1), b2 - n * (n @ b2)]) / norm
            jac[2 * len(pts) :, 3:5] = prior.scale * (proj @ dn)
        return jac

    x0 = np.concatenate([row[:3] - anchor, [0.0, 0.0, float(row[6])]])
    w_keep = w[keep]
    start_row = revolute_init(pts, w_keep)
    try:
        if start_row is not None and np.isfinite(max_radius) and start_row[6] > max_radius:
            # A nearly straight motion: the best circle is larger than allowed.
            return _boundary_circle(pts, w_keep, max_radius, row)
        # Unconstrained Levenberg-Marquardt with the analytic Jacobian, in two legs so that a
        # radius running away (a nearly straight motion) is caught early ...
        sol = least_squares(residuals, x0, jac=jacobian, method="lm", max_nfev=8)
        x = sol.x
        if sol.status == 0 and x[5] <= max_radius:
            x = least_squares(residuals, x, jac=jacobian, method="lm", max_nfev=20).x
        if np.isfinite(max_radius) and not x[5] <= max_radius:
            # ... and the constrained optimum on the boundary r = max_radius if it grew too large.
            return _boundary_circle(pts, w_keep, max_radius, row)
    except (ValueError, np.linalg.LinAlgError):
        return row
    if not np.all(np.isfinite(x)) or x[5] <= 0:
        return row
    c, n, r, _ = unpack(x)
    return np.concatenate([c, n, [r]])


def _boundary_circle(
    pts: np.ndarray, w: np.ndarray, radius: float, fallback: np.ndarray
) -> np.ndarray:
    """Best circle of the fixed ``radius`` in the weighted principal plane of ``pts``.

    For a nearly straight motion the plane of a large circle is ill-determined (any plane
    containing the line fits), so it is fixed to the principal plane and only the centre in
    that plane is fitted (2 parameters, Levenberg-Marquardt).
    """
    mean, cov = _weighted_mean_cov(pts, w)
    vecs = np.linalg.eigh(cov)[1]
    n, u, v = vecs[:, 0], vecs[:, 2], vecs[:, 1]
    x, y = (pts - mean) @ u, (pts - mean) @ v
    sw = np.sqrt(w)
    # Start on the concave side of a fitted parabola y = a x^2 + b x + c.
    a = np.polyfit(x, y, 2, w=sw)[0] if len(x) >= 3 else 0.0
    c0 = np.array([0.0, radius if a >= 0 else -radius])

    def res(cxy: np.ndarray) -> np.ndarray:
        return (np.hypot(x - cxy[0], y - cxy[1]) - radius) * sw

    def jac(cxy: np.ndarray) -> np.ndarray:
        d = np.maximum(np.hypot(x - cxy[0], y - cxy[1]), 1e-12)
        return np.column_stack([-(x - cxy[0]) / d, -(y - cxy[1]) / d]) * sw[:, None]

    sol = least_squares(res, c0, jac=jac, method="lm", max_nfev=30)
    if not np.all(np.isfinite(sol.x)):
        return fallback
    center = mean + sol.x[0] * u + sol.x[1] * v
    return np.concatenate([center, n, [radius]])


# --------------------------------------------------------------------------------------------
# From a parameter row to a model dataclass in canonical form


def build_model(
    name: str,
    row: np.ndarray,
    points: np.ndarray,
    weights: np.ndarray | None = None,
    orientations: np.ndarray | None = None,
) -> Model:
    """Turn a parameter row into a model, canonicalised on the observations.

    Prismatic: origin at the first observation's projection, direction pointing along the
    motion. Revolute: ``ref`` towards the first observation, axis oriented so that the angle
    grows along the motion. With ``orientations`` the constant (rigid, prismatic) or angle-0
    (revolute) handle orientation is estimated as a weighted rotation mean.
    """
    w = np.ones(len(points)) if weights is None else weights
    model = model_class(name).from_row(np.asarray(row), points, w)
    if orientations is not None:
        model.orientation = estimate_orientation(model, points, orientations, w)
    return model


def _q_range(q: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    sel = q[w > 0.5] if np.any(w > 0.5) else q
    if len(sel) == 0:
        return (0.0, 0.0)
    return (float(sel.min()), float(sel.max()))


def estimate_orientation(
    model: Model, points: np.ndarray, orientations: np.ndarray, w: np.ndarray
) -> np.ndarray:
    """Orientation at configuration 0 (quaternion): weighted mean of de-rotated observations."""
    rots = Rotation.from_quat(orientations)
    if isinstance(model, RevoluteModel):
        q = model.configuration(points)
        rots = Rotation.from_rotvec(-q[:, None] * model.axis) * rots
    return _mean_rotation(rots, w).as_quat()


def model_orientation_errors(
    model: Model, points: np.ndarray, orientations: np.ndarray
) -> np.ndarray:
    """Angle between the model's predicted and the observed orientations [rad]."""
    pred = model.predict_orientation(model.configuration(points))
    if pred is None:
        return np.zeros(len(points))
    return orientation_errors(Rotation.from_quat(pred), orientations)
