"""MLESAC: hypotheses from minimal samples, scored by a Gaussian-uniform mixture likelihood.

Per observation ``p(e) = gamma N(e; 0, sigma^2) + (1 - gamma) / (2 e_max)``; ``gamma`` by EM
(``z_i = gamma p_i / (gamma p_i + (1 - gamma) p_o)``, ``gamma = mean z_i``, from ``gamma_init``).
All hypotheses of a model are scored at once ((H, N) error matrix); the best is refined by
weighted least squares with the EM inlier probabilities as weights, and kept only when the
refined likelihood is higher. The outlier density is used for every error (also beyond
``e_max``) so the likelihood never becomes zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from doorlog.articulation import models as m
from doorlog.articulation import plausibility as plaus
from doorlog.articulation.config import ArticulationConfig


def em_loglik(
    errors: np.ndarray,
    sigma: float,
    e_max: float,
    gamma_init: float = 0.5,
    iterations: int = 3,
    tol: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """EM on the mixture weight for each row of ``errors`` (H, N) (or a 1-D array).

    Returns ``(loglik, gamma, z)``: the mixture log-likelihood with the final ``gamma`` per row,
    the weights and the inlier responsibilities (same shape as ``errors``). Stops early when
    every ``gamma`` changes by less than ``tol``.
    """
    e = np.atleast_2d(np.asarray(errors, float))
    # Densities, not logs, inside the loop: one exp and one log per element in all.
    p_in = np.exp(-0.5 * (e / sigma) ** 2) * (1.0 / (math.sqrt(2.0 * math.pi) * sigma))
    p_out = 1.0 / (2.0 * e_max)
    gamma = np.full((e.shape[0], 1), float(gamma_init))
    for _ in range(max(1, iterations)):
        num = gamma * p_in
        z = num / (num + (1.0 - gamma) * p_out)
        new = np.clip(z.mean(axis=1, keepdims=True), 1e-12, 1.0 - 1e-12)
        delta = float(np.max(np.abs(new - gamma))) if len(new) else 0.0
        gamma = new
        if delta < tol:
            break
    num = gamma * p_in
    den = num + (1.0 - gamma) * p_out
    z = num / den
    loglik = np.log(den).sum(axis=1)
    gamma = gamma[:, 0]
    if np.ndim(errors) == 1:
        return loglik[:1], gamma[:1], z[0]
    return loglik, gamma, z


@dataclass
class FitResult:
    """One model fitted by MLESAC to N observations."""

    name: str
    n: int
    k: int
    model: m.Model | None = None
    loglik: float = -math.inf
    gamma: float = 0.0
    inliers: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    row: np.ndarray | None = None
    warning: str | None = None
    sigma: float = math.nan  # the noise sigma of the likelihood (estimated, or cfg.sigma)
    log_prior: float = 0.0  # plausibility of the parameters (doorlog.articulation.plausibility)
    explained: float = 0.0  # share of observations within 2.5 cfg.sigma of the model

    @property
    def ok(self) -> bool:
        """Whether a model could be fitted at all."""
        return self.model is not None and math.isfinite(self.loglik)


def combined_errors(
    model: m.Model,
    points: np.ndarray,
    orientations: np.ndarray | None,
    cfg: ArticulationConfig,
) -> np.ndarray:
    """Position error, plus the orientation error scaled to metres when orientations are used."""
    e = model.errors(points)
    if orientations is None or model.orientation is None:
        return e
    eo = m.model_orientation_errors(model, points, orientations)
    return np.sqrt(e * e + (cfg.sigma / cfg.sigma_orientation * eo) ** 2)


def mlesac(
    name: str,
    points: np.ndarray,
    cfg: ArticulationConfig,
    rng: np.random.Generator,
    init_row: np.ndarray | None = None,
    iterations: int | None = None,
    orientations: np.ndarray | None = None,
) -> FitResult:
    """Fit the registered model ``name`` (``models.REGISTRY``) to ``points`` (N, 3) by MLESAC.

    ``init_row`` is one or more extra hypotheses (warm start: the previous fit of a growing
    trajectory, or the stored models of a merge); ``iterations`` overrides ``cfg.iterations``. With ``orientations`` (N, 4) the
    likelihood also scores the handle orientation (geometry is still sampled on positions).
    """
    n = len(points)
    model_cls = m.model_class(name)
    need = model_cls.min_samples
    res = FitResult(name, n, model_cls.k, inliers=np.zeros(n, bool))
    if n < need:
        res.warning = f"{name}: {n} observation(s), fewer than the minimal sample of {need}"
        return res
    h = int(iterations or cfg.iterations)
    idx = rng.integers(0, n, size=(h, need))
    r_max = plaus.max_radius(cfg)
    rows, valid = model_cls.hypotheses(points, idx, r_max)
    if init_row is not None:
        extra = np.atleast_2d(np.asarray(init_row, float))
        extra = extra[np.all(np.isfinite(extra), axis=1)]
        rows = np.vstack([rows, extra])
        valid = np.append(valid, np.ones(len(extra), bool))
    rows = rows[valid]
    rows = rows[np.isfinite(plaus.log_prior_rows(name, rows, cfg))]  # implausible: none
    if len(rows) == 0:
        res.warning = (
            f"{name}: no valid minimal sample (observations coincide or are collinear"
            + (
                f", or every circle is larger than {r_max:.2f} m or its axis implausible"
                if model_cls.limited_by_max_radius
                else ""
            )
            + ")"
        )
        return res
    # Score all hypotheses at once, on a random subset when the trajectory is long.
    scored = points
    if n > cfg.score_points:
        scored = points[rng.choice(n, cfg.score_points, replace=False)]
    errs = model_cls.row_errors(rows, scored)
    ll, _, _ = em_loglik(errs, cfg.sigma, cfg.e_max, cfg.gamma_init, cfg.em_iterations)
    lp = plaus.log_prior_rows(name, rows, cfg)
    row = rows[int(np.argmax(ll * (n / len(scored)) + lp))]  # MAP: likelihood and prior
    ll_best, gamma, z, sigma = final_loglik(
        model_cls.row_errors(row[None], points)[0], cfg, name, row, points
    )
    lp_best = plaus.log_prior(name, row, cfg)
    # Refine on an evenly spaced subset of a long trajectory; score on all of it.
    sub = (
        slice(None)
        if n <= cfg.refine_points
        else np.linspace(0, n - 1, cfg.refine_points).astype(int)
    )
    share = min(n, cfg.refine_points) / n  # of the observations the refinement sees
    for _ in range(cfg.refine_rounds):
        prior = plaus.direction_prior(name, row, cfg, sigma, share)
        cand = model_cls.refine(points[sub], z[sub], row, max_radius=r_max, prior=prior)
        if not np.all(np.isfinite(cand)):
            break
        if not model_cls.within_limits(cand, r_max):
            break
        e_c = model_cls.row_errors(cand[None], points)[0]
        ll_c, gamma_c, z_c, sigma_c = final_loglik(e_c, cfg, name, cand, points)
        lp_c = plaus.log_prior(name, cand, cfg)
        if ll_c + lp_c <= ll_best + lp_best + 1e-9:
            break
        row, ll_best, gamma, z, sigma, lp_best = cand, ll_c, gamma_c, z_c, sigma_c, lp_c
    model = m.build_model(name, row, points, z, orientations)
    e_pos = model.errors(points)
    if orientations is not None:
        ll_best, gamma, z, sigma = final_loglik(
            combined_errors(model, points, orientations, cfg), cfg, name, row, points
        )
    res.model, res.loglik, res.gamma, res.row = model, float(ll_best), float(gamma), row
    res.sigma, res.log_prior = float(sigma), float(lp_best)
    res.explained = float(np.mean(e_pos <= 2.5 * cfg.sigma))
    res.inliers = z > cfg.inlier_threshold
    return res


def max_loglik(
    errors: np.ndarray,
    sigma: float,
    e_max: float,
    gamma_init: float = 0.5,
    iterations: int = 50,
    dim: int = 1,
    log_extent: float = 0.0,
    out_dim: int = 1,
) -> tuple[float, float, np.ndarray]:
    """The mixture log-likelihood at its maximum over ``gamma`` (the fixed point of the EM).

    The log-likelihood is concave in ``gamma``, so Newton's method (safeguarded by bisection,
    at most ``iterations`` steps) finds the same point as EM run to convergence, in a few
    steps. Returns ``(loglik, gamma, z)``. The defaults are METHOD's density of the distance
    ``N(e; 0, sigma^2)`` against ``U(-e_max, e_max)``; with ``dim``, ``log_extent`` and
    ``out_dim`` = 3 the densities are of 3-D positions (:func:`position_density`).
    """
    e = np.asarray(errors, float)
    norm = (2.0 * math.pi * sigma * sigma) ** (-0.5 * dim) * math.exp(-log_extent)
    p_in = np.exp(-0.5 * (e / sigma) ** 2) * norm
    p_out = (2.0 * e_max) ** (-out_dim)
    diff = p_in - p_out
    lo, hi, g = 1e-12, 1.0 - 1e-12, float(gamma_init)
    for _ in range(iterations):
        den = p_out + g * diff
        d1 = float(np.sum(diff / den))
        d2 = -float(np.sum((diff / den) ** 2))
        if d1 > 0:
            lo = g
        else:
            hi = g
        step = g - d1 / d2 if d2 < 0 else 0.5 * (lo + hi)
        new = step if lo < step < hi else 0.5 * (lo + hi)
        if abs(new - g) < 1e-10:
            g = new
            break
        g = new
    den = p_out + g * diff
    return float(np.log(den).sum()), g, g * p_in / den


def max_loglik_sigma(
    errors: np.ndarray,
    sigma_max: float,
    sigma_floor: float,
    e_max: float,
    gamma_init: float = 0.5,
    iterations: int = 50,
    dim: int = 1,
    log_extent: float = 0.0,
    rounds: int = 20,
    out_dim: int = 3,
) -> tuple[float, float, np.ndarray, float]:
    """:func:`max_loglik` (of 3-D positions by default: ``out_dim``) with the inlier sigma
    estimated too (EM: ``sigma^2 = sum z e^2 / (dim sum z)``), kept in ``[sigma_floor, sigma_max]``: the noise of the data,
    never below the tracker's bias floor nor above the most the model allows. Returns
    ``(loglik, gamma, z, sigma)``."""
    e = np.asarray(errors, float)
    sigma = float(sigma_max)
    kw = {"dim": dim, "log_extent": log_extent, "out_dim": out_dim}
    ll, g, z = max_loglik(e, sigma, e_max, gamma_init, iterations, **kw)
    for _ in range(rounds):
        zs = float(z.sum())
        if zs <= 0:
            break
        new = min(max(math.sqrt(float(z @ (e * e)) / (dim * zs)), sigma_floor), sigma_max)
        if abs(new - sigma) <= 1e-3 * sigma:
            break
        sigma = new
        ll, g, z = max_loglik(e, sigma, e_max, g, iterations, **kw)
    return ll, g, z, sigma


def position_density(
    name: str, row: np.ndarray, points: np.ndarray, keep: np.ndarray | None = None
) -> tuple[int, float]:
    """``(dim, log_extent)`` of a model's density of 3-D positions: a still handle is a 3-D
    Gaussian about its point; a moving one a 2-D Gaussian about the line or circle
    (``error_dim``) times a uniform density along its travel (``log_extent`` = log of the length
    of :meth:`travel` over the observations ``keep``, those the model explains; at least 1 mm).
    Models whose errors have different dimensions compare on one footing: a line through a still
    handle's noise gains a dimension but pays for the length it spreads over."""
    cls = m.model_class(name)
    if cls.dof == 0:
        return cls.error_dim, 0.0
    q = cls.from_row(np.asarray(row, float), points, np.ones(len(points))).travel(points)
    if keep is not None and np.count_nonzero(keep) >= 2:
        q = q[keep]
    return cls.error_dim, math.log(max(float(np.ptp(q)), 1e-3))


def final_loglik(
    errors: np.ndarray,
    cfg: ArticulationConfig,
    name: str | None = None,
    row: np.ndarray | None = None,
    points: np.ndarray | None = None,
) -> tuple[float, float, np.ndarray, float]:
    """The likelihood a fit is scored with: ``(loglik, gamma, z, sigma)``. With
    ``cfg.estimate_sigma`` the density of positions (:func:`position_density` of model ``name``
    at ``row``) with sigma estimated (:func:`max_loglik_sigma`); else METHOD's, at
    ``cfg.sigma``."""
    if cfg.estimate_sigma and name is not None and row is not None and points is not None:
        keep = np.asarray(errors) <= 2.5 * cfg.sigma
        dim, log_extent = position_density(name, row, points, keep)
        return max_loglik_sigma(
            errors,
            cfg.sigma,
            cfg.sigma_floor,
            cfg.e_max,
            cfg.gamma_init,
            cfg.em_iterations_final,
            dim,
            log_extent,
        )
    ll, g, z = max_loglik(errors, cfg.sigma, cfg.e_max, cfg.gamma_init, cfg.em_iterations_final)
    return ll, g, z, cfg.sigma
