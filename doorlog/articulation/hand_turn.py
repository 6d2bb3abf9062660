"""A hinged door's parameters from the held handle's pose, not its position alone.

While the robot holds the handle of a hinged door, its hand turns with the leaf: the hand's
orientation ``R_i = R(n, q_i) R_0`` is the orientation at angle 0 turned about the hinge axis by
the opening angle. Positions alone fix the radius only through the arc's curvature (a 3 mm bias
of a 0.8 m door's track over 50 deg moves the fitted hinge by centimetres) and leave the axis's
lean towards the arc poorly conditioned; the hand's turn measures the opening angle and the axis
directly, so the radius follows from arc length over angle. Two uses:

* :func:`turn_evidence`: the hand's twist about the fitted hinge axis joins every model's score
  (a hinge predicts the arc's angle, a slide or a still handle a constant), so a short slide
  bowed by the grasp's bias is not called an arc;
* :func:`refine_revolute` (through :func:`refine_selection`): the selected hinge's parameters.

:func:`refine_revolute` is a joint weighted least-squares fit over the centre, the axis, the
radius, ``R_0`` and one angle per observation:

* position residual ``(p_i - c - r (cos q_i e1 + sin q_i e2)) / sigma`` (``sigma`` the position
  fit's noise, weights its inlier set);
* orientation residual ``log((R(n, q_i) R_0)^-1 R_i) / sigma_turn``.

``sigma_turn`` and each observation's orientation weight come from the residuals by EM (a
Gaussian on the rotation vector plus a uniform outlier density on the ball of radius pi), with
``sigma_turn`` floored at ``cfg.turn_sigma_floor_deg``. An observation whose hand turns relative
to the leaf (a lever turning back after the latch, a regrasp, a slip) is an orientation outlier
and keeps only its position. The model choice (BIC) stays the positions' (:mod:`select`); only
the selected revolute model's parameters are refined, and only when enough of the track is
held rigidly (``cfg.turn_min_rigid``). A slipping grasp raises ``sigma_turn`` and the fit falls
back towards the position fit by itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import csr_matrix
from scipy.spatial.transform import Rotation

from doorlog.articulation import plausibility as plaus
from doorlog.articulation.config import ArticulationConfig
from doorlog.articulation.mlesac import FitResult, final_loglik, max_loglik_sigma
from doorlog.articulation.models import RevoluteModel, _orthonormal, _unit
from doorlog.articulation.select import Selection, bic, fit_status, fitted_rows, posteriors

_N_GLOBAL = 9  # centre (3), axis tilt (2), radius (1), R_0 perturbation (3)


@dataclass(frozen=True)
class TurnRefinement:
    """The refined revolute model and what the hand's orientation contributed."""

    model: RevoluteModel
    sigma_turn_deg: float  # noise of the hand's orientation about the leaf (EM estimate)
    rigid_share: float  # mean orientation inlier weight: the hand held rigidly to the leaf
    n: int  # observations used

    def summary(self) -> dict[str, float | int | str]:
        """JSON-friendly figures (``articulation.json``'s ``refined``)."""
        return {
            "by": "hand_orientation",
            "sigma_turn_deg": round(self.sigma_turn_deg, 4),
            "rigid_share": round(self.rigid_share, 4),
            "n": self.n,
        }


def valid_quaternions(quats: np.ndarray | None, n: int) -> np.ndarray | None:
    """``quats`` as an (n, 4) array when every row is a finite non-zero quaternion, else None."""
    if quats is None:
        return None
    q = np.asarray(quats, float)
    if q.shape != (n, 4) or not np.all(np.isfinite(q)) or np.any(np.linalg.norm(q, axis=1) < 1e-6):
        return None
    return q


def _orientation_weights(
    e: np.ndarray, sigma: float, floor: float, iterations: int = 10
) -> tuple[np.ndarray, float]:
    """EM on orientation residual magnitudes ``e`` [rad]: inlier responsibilities and sigma.

    Inliers: an isotropic 3-D Gaussian on the rotation vector; outliers: uniform on the ball of
    radius pi. Sigma is re-estimated from the weighted residuals, never below ``floor``.
    """
    p_out = 1.0 / (4.0 / 3.0 * math.pi**4)
    gamma = 0.8
    z = np.ones_like(e)
    for _ in range(iterations):
        p_in = np.exp(-0.5 * (e / sigma) ** 2) / (2.0 * math.pi * sigma**2) ** 1.5
        num = gamma * p_in
        z = num / (num + (1.0 - gamma) * p_out)
        gamma = float(np.clip(z.mean(), 1e-6, 1.0 - 1e-6))
        if z.sum() > 0:
            sigma = max(float(np.sqrt((z * e * e).sum() / (3.0 * z.sum()))), floor)
    return z, sigma


def refine_revolute(
    model: RevoluteModel,
    points: np.ndarray,
    quats: np.ndarray,
    weights: np.ndarray,
    sigma: float,
    cfg: ArticulationConfig,
) -> TurnRefinement | None:
    """The revolute ``model`` refined on positions and hand orientations (module docstring).

    ``weights`` are the position fit's inlier weights (0..1); ``sigma`` its noise [m]. Returns
    None when fewer than ``cfg.turn_min_rigid`` of the observations are held rigidly or the
    least-squares fit fails.
    """
    pts = np.asarray(points, float)
    n_obs = len(pts)
    rot = Rotation.from_quat(quats)
    w_pos = np.clip(np.asarray(weights, float), 0.0, 1.0)
    if n_obs < 5 or w_pos.sum() < 3:
        return None
    n0 = _unit(model.axis)
    b1, b2 = _orthonormal(n0)
    e1_0 = _unit(model.ref - (model.ref @ n0) * n0)
    c0, r0 = model.center.copy(), float(model.radius)
    q0 = model.configuration(pts)
    # R_0 from the observations turned back by their position angles
    r_start = Rotation.from_rotvec(-q0[:, None] * n0) * rot
    rot0 = r_start.mean()
    floor = math.radians(cfg.turn_sigma_floor_deg)
    res0 = (Rotation.from_rotvec(q0[:, None] * n0) * rot0).inv() * rot
    w_ori, sig_o = _orientation_weights(res0.magnitude(), math.radians(5.0), floor)

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, Rotation, np.ndarray]:
        mvec = n0 + x[3] * b1 + x[4] * b2
        n = mvec / np.linalg.norm(mvec)
        return c0 + x[:3], n, float(x[5]), Rotation.from_rotvec(x[6:9]) * rot0, x[_N_GLOBAL:]

    def frame(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        e1 = _unit(e1_0 - (e1_0 @ n) * n)
        return e1, np.cross(n, e1)

    # every residual depends on the global parameters, an observation's six on its own angle
    rows = np.arange(6 * n_obs)
    sparsity = csr_matrix(
        (
            np.ones(6 * n_obs * (_N_GLOBAL + 1), int),
            (
                np.repeat(rows, _N_GLOBAL + 1),
                np.column_stack(
                    [np.tile(np.arange(_N_GLOBAL), (6 * n_obs, 1)), _N_GLOBAL + rows // 6]
                ).ravel(),
            ),
        ),
        shape=(6 * n_obs, _N_GLOBAL + n_obs),
    )

    x = np.concatenate([np.zeros(5), [r0], np.zeros(3), q0])
    for _ in range(3):
        # a hand turning relative to the leaf holds no point fixed on it: its position goes too
        sp = np.sqrt(w_pos * w_ori)[:, None] / sigma
        so = np.sqrt(w_ori)[:, None] / sig_o

        def residuals(x: np.ndarray, sp: np.ndarray = sp, so: np.ndarray = so) -> np.ndarray:
            c, n, r, r_0, q = unpack(x)
            e1, e2 = frame(n)
            pred = c + r * (np.cos(q)[:, None] * e1 + np.sin(q)[:, None] * e2)
            turn = Rotation.from_rotvec(q[:, None] * n) * r_0
            ori = (turn.inv() * rot).as_rotvec()
            return np.hstack([(pts - pred) * sp, ori * so]).ravel()

        try:
            sol = least_squares(
                residuals, x, jac_sparsity=sparsity, method="trf", x_scale="jac", max_nfev=50
            )
        except (ValueError, np.linalg.LinAlgError):
            return None
        if not np.all(np.isfinite(sol.x)):
            return None
        x = sol.x
        c, n, r, r_0, q = unpack(x)
        ori_e = ((Rotation.from_rotvec(q[:, None] * n) * r_0).inv() * rot).magnitude()
        w_ori, sig_o = _orientation_weights(ori_e, sig_o, floor)
    rigid = float(w_ori.mean())
    if rigid < cfg.turn_min_rigid or not 0.0 < r < np.inf:
        return None
    out = RevoluteModel.from_row(np.concatenate([c, n, [r]]), pts, w_pos)
    # the hand's orientation at the refined model's angle 0
    qm = out.configuration(pts)
    held = w_ori > 0.5
    if held.sum() >= 1:
        at0 = Rotation.from_rotvec(-qm[held, None] * out.axis) * rot[held]
        out.orientation = at0.mean().as_quat()
    return TurnRefinement(out, math.degrees(sig_o), rigid, n_obs)


def aligned(
    sel: Selection, points: np.ndarray, quats: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray] | None:
    """The observations ``sel`` was fitted on and their hand orientations: rows with a
    non-finite position dropped and the release trim applied as ``fit_all`` did; None unless
    every such orientation is a valid quaternion (a warning when the shapes disagree)."""
    if quats is None:
        return None
    pts = np.asarray(points, float)
    quats = np.asarray(quats, float)
    if quats.shape != (len(pts), 4):
        sel.warnings.append(
            f"hand orientation not used: {quats.shape} quaternions for {len(pts)} observations"
        )
        return None
    keep = fitted_rows(sel, pts)
    q = valid_quaternions(quats[keep], len(keep))
    if q is None or len(keep) != sel.n:
        return None
    return pts[keep], q


def hand_twist(quats: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """The hand's turn about ``axis`` since the first observation [rad], unwrapped: the twist
    of the swing-twist decomposition, exact whatever the hand turns about axes normal to
    ``axis`` (a lever's spindle)."""
    rel = (Rotation.from_quat(quats) * Rotation.from_quat(quats[0]).inv()).as_quat()
    return np.unwrap(2.0 * np.arctan2(rel[:, :3] @ _unit(axis), rel[:, 3]))


def twist_loglik(residuals: np.ndarray, floor: float) -> float:
    """Log-likelihood of twist residuals [rad]: a Gaussian (sigma by EM, at least ``floor``)
    plus outliers uniform on [-pi, pi], the mixture weight at its maximum
    (:func:`~doorlog.articulation.mlesac.max_loglik_sigma` in one dimension)."""
    e = np.asarray(residuals, float)
    return max_loglik_sigma(e, math.pi, floor, math.pi, dim=1, out_dim=1)[0]


def turn_angles(
    quats: np.ndarray, min_turn_deg: float
) -> tuple[np.ndarray, np.ndarray, int] | None:
    """(axis, angles, start) of orientations that turn: the axis is the main direction of the
    rotation vectors since the first one (centred: the first one's own error is a constant
    offset), oriented so the angles (their components along it) grow; ``start`` the last
    observation still within ``min_turn_deg / 2`` of the first ones before the turn got
    farthest (on a running median of 5: one noisy orientation does not start it). None when
    they turn less than ``min_turn_deg`` in all."""
    q4 = np.asarray(quats, float)
    if len(q4) < 5:
        return None
    rv = (Rotation.from_quat(q4) * Rotation.from_quat(q4[0]).inv()).as_rotvec()
    n = np.linalg.svd(rv - np.median(rv, axis=0), full_matrices=False)[2][0]
    q = rv @ n
    if math.degrees(float(np.ptp(q))) < min_turn_deg:
        return None
    if q[-1] < q[0]:
        n, q = -n, -q
    qs = np.median(np.lib.stride_tricks.sliding_window_view(np.pad(q, 2, mode="edge"), 5), 1)
    d = np.abs(qs - np.median(qs[:5]))
    still = np.flatnonzero(d[: int(np.argmax(d))] <= math.radians(min_turn_deg) / 2)
    return n, q, int(still[-1]) if len(still) else 0


def turn_seed(
    points: np.ndarray, quats: np.ndarray, min_turn_deg: float, since_turn: bool = True
) -> tuple[np.ndarray, int] | None:
    """A revolute row ``[c, n, r]`` from the orientations' turn, not the arc's curvature, and
    the first observation it used.

    With the axis ``n`` and angles ``q_i`` of :func:`turn_angles`, centre and radius solve
    ``p_i = c + R(n, q_i) u`` by least squares (robustly reweighted; ``c`` on the plane
    through the observations' mean normal to ``n``) over the observations since the leaf
    turned (``since_turn``, else all): once the angle is known every observation, however
    short the arc, says where the hinge is, and a bias that moves with the leaf changes ``u``
    only; what the track did before the leaf turned (a hand arriving over the handle) says
    nothing about the hinge.
    None when the orientations turn less than ``min_turn_deg`` or fewer than 5 observations
    are left.
    """
    pts = np.asarray(points, float)
    turn = turn_angles(quats, min_turn_deg)
    if len(pts) < 5 or turn is None:
        return None
    n, q, start = turn
    start = start if since_turn else 0
    pts, q = pts[start:], q[start:]
    m = len(pts)
    if m < 5:
        return None
    a = np.zeros((3 * m + 1, 6))
    a[: 3 * m, :3] = np.tile(np.eye(3), (m, 1))
    a[: 3 * m, 3:] = Rotation.from_rotvec(q[:, None] * n).as_matrix().reshape(-1, 3)
    a[-1, :3] = n
    b = np.append(pts.ravel(), n @ pts.mean(axis=0))
    w = np.ones(m)
    for _ in range(5):  # reweighted: observations off by more than 2.5 sigma count less
        sw = np.sqrt(np.append(np.repeat(w, 3), 1.0))
        x = np.linalg.lstsq(a * sw[:, None], b * sw, rcond=None)[0]
        res = np.linalg.norm((a[: 3 * m] @ x - b[: 3 * m]).reshape(m, 3), axis=1)
        s = 1.4826 * float(np.median(res)) + 1e-4
        w = np.minimum(1.0, 2.5 * s / np.maximum(res, 1e-12))
    u = x[3:]
    r = float(np.linalg.norm(u - (u @ n) * n))
    if not (np.isfinite(r) and r > 0):
        return None
    return np.concatenate([x[:3], n, [r]]), start


def _twist_score(model: RevoluteModel, pts: np.ndarray, tw: np.ndarray, floor: float) -> float:
    """Twist log-likelihood of a revolute model: the hand turns by the model's angle."""
    arc = model.configuration(pts)
    d = tw - (arc - arc[0])
    return twist_loglik(d - np.median(d), floor)


def seed_from_turn(
    sel: Selection, pts: np.ndarray, q: np.ndarray, cfg: ArticulationConfig, since_turn: bool
) -> None:
    """The revolute fit replaced by the turn's (:func:`turn_seed`) when that one scores better
    on positions and turn together, both over the observations :func:`turn_seed` used (in
    place): a short or biased arc fits a wrong circle on positions alone, whose axis the turn
    then contradicts."""
    rev = sel.fits["revolute"]
    found = turn_seed(pts, q, cfg.turn_seed_min_deg, since_turn)
    if found is None or rev.row is None or rev.model is None:
        return
    row, start = found
    lp = plaus.log_prior("revolute", row, cfg)
    if not math.isfinite(lp):
        return
    floor = math.radians(cfg.turn_sigma_floor_deg)
    p, qq = pts[start:], q[start:]

    def score(r: np.ndarray, model: RevoluteModel, prior: float) -> float:
        e = RevoluteModel.row_errors(r[None], p)[0]
        ll = final_loglik(e, cfg, "revolute", r, p)[0]
        return ll + prior + _twist_score(model, p, hand_twist(qq, model.axis), floor)

    seed = RevoluteModel.from_row(row, p, np.ones(len(p)))
    if score(row, seed, lp) <= score(rev.row, rev.model, rev.log_prior):
        return
    e = RevoluteModel.row_errors(row[None], pts)[0]
    ll, gamma, z, sigma = final_loglik(e, cfg, "revolute", row, pts)
    sel.fits["revolute"] = FitResult(
        "revolute",
        rev.n,
        rev.k,
        RevoluteModel.from_row(row, pts, z),
        float(ll),
        float(gamma),
        z > cfg.inlier_threshold,
        row,
        sigma=float(sigma),
        log_prior=float(lp),
        explained=float(np.mean(e <= 2.5 * cfg.sigma)),
    )
    sel.bic["revolute"] = bic(ll + lp, rev.k, sel.n)
    sel.warnings.append(f"revolute fit from the turn of the orientations (observation {start} on)")


def turn_evidence(
    sel: Selection,
    points: np.ndarray,
    quats: np.ndarray | None,
    cfg: ArticulationConfig,
    since_turn: bool = False,
) -> Selection:
    """``sel`` re-scored with the hand's turn about the fitted hinge axis (in place).

    A hinge turns the held hand with the leaf: its twist about the axis follows the arc's angle
    (``twist_i = q_i + const``); a slide or a still handle leaves it constant. Each model's
    twist log-likelihood (:func:`twist_loglik`, noise floored at ``cfg.turn_sigma_floor_deg``)
    joins its score, ``BIC = -2 (log L + log prior + log L_turn) + k log N``, and the posteriors
    are recomputed (``terms``' ``turn_loglik``; ``decided_by`` may say ``hand_turn``). A short
    slide whose bias bows it like an arc, which positions alone call revolute, keeps the hand
    still and is a slide. Nothing changes unless ``cfg.turn_evidence`` is set, the revolute
    model was fitted and every orientation is valid. With ``cfg.turn_seed`` the revolute fit
    may first come from the turn itself (:func:`seed_from_turn`; ``since_turn``: on what the
    track did since the leaf turned).
    """
    rev = sel.fits.get("revolute")
    if not cfg.turn_evidence or rev is None or not rev.ok:
        return sel
    data = aligned(sel, points, quats)
    if data is None:
        return sel
    pts, q = data
    if cfg.turn_seed:
        seed_from_turn(sel, pts, q, cfg, since_turn)
        rev = sel.fits["revolute"]
    model = rev.model
    assert model is not None
    tw = hand_twist(q, model.axis)
    floor = math.radians(cfg.turn_sigma_floor_deg)
    turn: dict[str, float] = {}
    for name, f in sel.fits.items():
        if not f.ok:
            continue
        if name == "revolute":
            turn[name] = _twist_score(model, pts, tw, floor)
        else:  # a slide or a still handle: the twist stays constant
            turn[name] = twist_loglik(tw - np.median(tw), floor)
    sel.turn_loglik = turn
    for name, f in sel.fits.items():
        if name in turn:
            sel.bic[name] = bic(f.loglik + f.log_prior + turn[name], f.k, sel.n)
    post = posteriors(list(sel.bic.values()))
    sel.posterior = dict(zip(sel.bic, post.tolist(), strict=True))
    sel.status = fit_status(sel, cfg)
    return sel


def refine_selection(
    sel: Selection,
    points: np.ndarray,
    quats: np.ndarray | None,
    cfg: ArticulationConfig,
    since_turn: bool = False,
) -> Selection:
    """``sel`` with its selected revolute model refined on the hand's orientations (in place).

    ``points`` are the observations given to :func:`~doorlog.articulation.select.fit_all` and
    ``quats`` their hand orientations (x, y, z, w) (:func:`aligned`). Nothing changes unless
    ``cfg.turn_refine`` is set, the selected model is revolute and every orientation is valid;
    ``sel.refined`` then says what the orientations contributed, or a warning why they were not
    used. ``since_turn``: refined on the observations since the leaf turned
    (:func:`turn_angles`; a perceived front, whose handle a hand arrived over before).
    """
    if not cfg.turn_refine or sel.best != "revolute":
        return sel
    data = aligned(sel, points, quats)
    fit = sel.fits["revolute"]
    if data is None or fit.model is None:
        return sel
    pts, q = data
    w = np.asarray(fit.inliers, float)
    if len(w) != len(pts) or w.sum() < 3:
        w = np.ones(len(pts))
    turn = turn_angles(q, cfg.turn_seed_min_deg) if since_turn else None
    k = turn[2] if turn is not None and len(pts) - turn[2] >= 5 else 0
    ref = refine_revolute(fit.model, pts[k:], q[k:], w[k:], fit.sigma, cfg)
    if ref is None:
        sel.warnings.append(
            "hand orientation not used: the hand did not turn rigidly with the door "
            f"(under {cfg.turn_min_rigid:.0%} of the track) or the joint fit failed"
        )
        return sel
    fit.model = ref.model
    fit.row = ref.model.to_row()
    sel.refined = ref.summary()
    return sel


def use_hand(
    sel: Selection,
    points: np.ndarray,
    quats: np.ndarray | None,
    cfg: ArticulationConfig,
    since_turn: bool = False,
) -> Selection:
    """:func:`turn_evidence`, then :func:`refine_selection`: what the articulation stage and
    ``doorlog fit`` do with the hand's (or a marker's, or a perceived front's: ``since_turn``)
    orientations."""
    sel = turn_evidence(sel, points, quats, cfg, since_turn)
    return refine_selection(sel, points, quats, cfg, since_turn)
