"""Model selection by BIC and posteriors, for whole or growing trajectories."""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from doorlog.articulation.config import ArticulationConfig
from doorlog.articulation.mlesac import FitResult, mlesac
from doorlog.articulation.models import MODEL_NAMES, Model
from doorlog.errors import DoorlogError

log = logging.getLogger(__name__)


def bic(loglik: float, k: int, n: int) -> float:
    """Bayesian information criterion ``-2 log L + k log N`` (``inf`` for an unfitted model)."""
    if not math.isfinite(loglik) or n < 1:
        return math.inf
    return -2.0 * loglik + k * math.log(n)


def posteriors(bics: Sequence[float]) -> np.ndarray:
    """``exp(-dBIC/2)`` normalised, ``dBIC = BIC - min BIC``; unfitted (inf) models get 0."""
    b = np.asarray(bics, float)
    finite = np.isfinite(b)
    if not finite.any():
        return np.zeros_like(b)
    w = np.where(finite, np.exp(-0.5 * (np.where(finite, b, 0.0) - b[finite].min())), 0.0)
    return w / w.sum()


@dataclass
class Selection:
    """All candidate models fitted to one trajectory, with BIC and posterior of each."""

    fits: dict[str, FitResult]
    bic: dict[str, float]
    posterior: dict[str, float]
    n: int
    warnings: list[str] = field(default_factory=list)
    status: str = "ok"  # or why no model fits (too little of the track explained)
    trimmed: tuple[int, int] = (0, 0)  # observations dropped at the start and the end
    refined: dict[str, Any] = field(default_factory=dict)  # by hand_turn or front_normal
    turn_loglik: dict[str, float] = field(default_factory=dict)  # hand_turn.turn_evidence

    def terms(self) -> dict[str, dict[str, float | None]]:
        """Per model, what makes up its score ``bic = -2 (loglik + log_prior [+ turn_loglik])
        + penalty`` (``turn_loglik`` after ``hand_turn.turn_evidence``)."""
        out: dict[str, dict[str, float | None]] = {}
        for name, f in self.fits.items():
            if not f.ok:
                continue
            out[name] = {
                "loglik": float(f.loglik),
                "log_prior": float(f.log_prior),
                "penalty": f.k * math.log(self.n),
                "sigma": float(f.sigma),
                "explained": float(f.explained),
            }
            if name in self.turn_loglik:
                out[name]["turn_loglik"] = float(self.turn_loglik[name])
        return out

    @property
    def decided_by(self) -> str | None:
        """The term that most separates the selected model from the runner-up: ``fit`` (the
        likelihood), ``prior`` (plausibility of the parameters), ``complexity`` (BIC's
        parameter penalty) or ``hand_turn`` (the hand's turn, ``hand_turn.turn_evidence``);
        None with a single fitted model."""
        t = self.terms()
        best = self.best
        rest = [k for k in t if k != best]
        if best not in t or not rest:
            return None
        other = min(rest, key=lambda k: self.bic[k])
        a, b = t[best], t[other]
        parts = {
            "fit": -2.0 * (b["loglik"] - a["loglik"]),
            "prior": -2.0 * (b["log_prior"] - a["log_prior"]),
            "complexity": b["penalty"] - a["penalty"],
        }
        if "turn_loglik" in a and "turn_loglik" in b:
            parts["hand_turn"] = -2.0 * (b["turn_loglik"] - a["turn_loglik"])
        return max(parts, key=lambda k: parts[k])

    @property
    def best(self) -> str:
        """Name of the model with the lowest BIC."""
        return min(self.bic, key=lambda k: (self.bic[k], MODEL_NAMES.index(k)))

    @property
    def model(self) -> Model:
        """The selected model."""
        model = self.fits[self.best].model
        assert model is not None
        return model

    @property
    def best_bic(self) -> float:
        """BIC of the selected model."""
        return self.bic[self.best]

    def to_dict(self, file: str | None = None) -> dict[str, Any]:
        """JSON-friendly summary (``bic`` of an unfitted model is ``None``)."""
        out: dict[str, Any] = {} if file is None else {"file": file}
        out.update(
            {
                "status": self.status,
                "n": self.n,
                "model": self.best,
                "posterior": {k: float(v) for k, v in self.posterior.items()},
                "bic": {k: (float(v) if math.isfinite(v) else None) for k, v in self.bic.items()},
                "params": self.model.params(),
                "terms": self.terms(),
                "decided_by": self.decided_by,
                "trimmed": list(self.trimmed),
                "refined": dict(self.refined),
            }
        )
        return out


def clean_points(points: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Drop rows with a NaN or infinite coordinate; a warning says how many."""
    pts = np.asarray(points, float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise DoorlogError(f"expected an (N, 3) array of positions, got shape {pts.shape}")
    ok = np.all(np.isfinite(pts), axis=1)
    warnings = []
    if not ok.all():
        warnings.append(f"dropped {int((~ok).sum())} observation(s) with NaN or inf coordinates")
    return pts[ok], warnings


def fit_all(
    points: np.ndarray,
    cfg: ArticulationConfig | None = None,
    orientations: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
    init: dict[str, np.ndarray] | None = None,
    iterations: int | None = None,
    models: Sequence[str] = MODEL_NAMES,
    trim: bool | None = None,
) -> Selection:
    """Fit every candidate model by MLESAC and compare them by BIC (with the parameters'
    log prior, :mod:`doorlog.articulation.plausibility`).

    With ``trim`` (default ``cfg.trim_release``) leading and trailing runs of observations the
    selected model does not explain (the hand letting go: a release hook) are dropped and the
    models refitted on the held part (``Selection.trimmed``). ``Selection.status`` says when the
    selected model explains less than ``cfg.min_explained`` of the observations.

    Bad input never raises past this point except when no finite observation is left
    (``DoorlogError``): too few points for a model leave it unfitted (posterior 0) with a
    warning; identical points give ``rigid``. ``orientations`` are used only when
    ``cfg.use_orientation`` is set. ``init`` maps model names to warm-start parameter rows.
    """
    cfg = cfg or ArticulationConfig()
    pts = np.asarray(points, float)
    ori = None
    if orientations is not None and cfg.use_orientation:
        ori = np.asarray(orientations, float)
        if ori.shape != (len(pts), 4):
            raise DoorlogError(f"orientations must be (N, 4) quaternions, got {ori.shape}")
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise DoorlogError(f"expected an (N, 3) array of positions, got shape {pts.shape}")
    ok = np.all(np.isfinite(pts), axis=1)
    if ori is not None:
        ok &= np.all(np.isfinite(ori), axis=1) & (np.linalg.norm(ori, axis=1) > 1e-6)
        ori = ori[ok]
    warnings = []
    if not ok.all():
        warnings.append(f"dropped {int((~ok).sum())} observation(s) with NaN or inf values")
    pts = pts[ok]
    if len(pts) == 0:
        raise DoorlogError("no valid observations (empty trajectory or only NaN rows)")
    rng = rng if rng is not None else np.random.default_rng(cfg.seed)
    sel = _select(pts, ori, cfg, rng, init, iterations, models, warnings)
    if cfg.trim_release if trim is None else trim:
        head, tail = release_runs(sel)
        if head or tail:
            keep = slice(head, len(pts) - tail)
            warm = {k: f.row for k, f in sel.fits.items() if f.row is not None}
            msg = f"dropped {head} leading and {tail} trailing observation(s) off the model"
            sel = _select(
                pts[keep],
                None if ori is None else ori[keep],
                cfg,
                rng,
                warm,
                iterations,
                models,
                [*warnings, msg],
            )
            sel.trimmed = (head, tail)
    sel.status = fit_status(sel, cfg)
    return sel


def fitted_rows(sel: Selection, points: np.ndarray) -> np.ndarray:
    """Indices of the rows of ``points`` (as given to :func:`fit_all`) that ``sel`` was fitted
    on: those with finite positions, less the release trim (``sel.trimmed``)."""
    ok = np.all(np.isfinite(np.asarray(points, float)), axis=1)
    head, tail = sel.trimmed
    return np.flatnonzero(ok)[head : int(ok.sum()) - tail]


def fit_status(sel: Selection, cfg: ArticulationConfig) -> str:
    """``ok``, or ``no model fits: ...`` when the selected moving model explains less than
    ``cfg.min_explained`` of the observations."""
    best = sel.fits[sel.best]
    if sel.best != "rigid" and best.explained < cfg.min_explained:
        return (
            f"no model fits: the best ({sel.best}) explains {best.explained:.0%} of the "
            f"observations within {2.5 * cfg.sigma * 100:.1f} cm (needs {cfg.min_explained:.0%})"
        )
    return "ok"


def release_runs(sel: Selection, min_run: int = 3, max_share: float = 0.25) -> tuple[int, int]:
    """Observations before the first and after the last run of ``min_run`` inliers of the
    selected model, each counted when at least ``max(min_run, 2 %)`` of the track, both
    together at most ``max_share`` of it (a release hook; more is a track the model misses)."""
    f = sel.fits[sel.best]
    z = np.asarray(f.inliers, bool)
    n = len(z)
    if sel.best == "rigid" or n < 4 * min_run:
        return 0, 0
    runs = np.convolve(z.astype(int), np.ones(min_run, int), "valid") == min_run
    if not runs.any():
        return 0, 0
    first = int(np.argmax(runs))
    last = int(len(runs) - 1 - np.argmax(runs[::-1])) + min_run  # exclusive end
    need = max(min_run, int(0.02 * n))
    head = first if first >= need else 0
    tail = n - last if n - last >= need else 0
    if head + tail > max_share * n:  # not a release hook: the model misses a large part
        return 0, 0
    return head, tail


def _select(
    pts: np.ndarray,
    ori: np.ndarray | None,
    cfg: ArticulationConfig,
    rng: np.random.Generator,
    init: dict[str, np.ndarray] | None,
    iterations: int | None,
    models: Sequence[str],
    warnings: list[str],
) -> Selection:
    """Every model fitted to ``pts``; BIC with the log prior; posteriors."""
    warnings = list(warnings)
    fits: dict[str, FitResult] = {}
    for name in models:
        fits[name] = mlesac(
            name,
            pts,
            cfg,
            rng,
            init_row=None if init is None else init.get(name),
            iterations=iterations,
            orientations=ori,
        )
        if fits[name].warning:
            warnings.append(fits[name].warning)
    n = len(pts)
    bics = {name: bic(f.loglik + f.log_prior, f.k, n) for name, f in fits.items()}
    post = posteriors(list(bics.values()))
    if not any(math.isfinite(b) for b in bics.values()):
        raise DoorlogError("no articulation model could be fitted to the observations")
    sel = Selection(fits, bics, dict(zip(bics, post.tolist(), strict=True)), n, warnings)
    if len(pts) > 1 and np.ptp(pts, axis=0).max() < 1e-9:
        sel.warnings.append("all observations are identical: the handle did not move")
    return sel


@dataclass
class IncrementalResult:
    """Model selection on the first ``n`` observations, for each ``n`` in ``ns``."""

    ns: np.ndarray
    posterior: dict[str, np.ndarray]  # model -> (len(ns),)
    best: list[str]
    selections: list[Selection]

    def param_series(self, model: str, key: str) -> np.ndarray:
        """A parameter of ``model`` vs n (NaN where that model was not fitted)."""
        out = []
        for sel in self.selections:
            fit = sel.fits.get(model)
            val = np.nan if fit is None or fit.model is None else fit.model.params().get(key)
            out.append(np.nan if val is None else val)
        return np.asarray(out, dtype=float)


def incremental(
    points: np.ndarray,
    ns: Sequence[int] | None = None,
    cfg: ArticulationConfig | None = None,
    rng: np.random.Generator | None = None,
) -> IncrementalResult:
    """Posterior and parameters as the trajectory grows, cheaply.

    Each prefix is warm-started from the previous prefix's models (their parameter rows are
    extra MLESAC hypotheses) with only ``cfg.incremental_iterations`` fresh hypotheses.
    """
    cfg = cfg or ArticulationConfig()
    pts, _ = clean_points(points)
    if ns is None:
        ns = default_steps(len(pts), cfg.incremental_min_n)
    rng = rng if rng is not None else np.random.default_rng(cfg.seed)
    sels = list(prefix_fits(pts, ns, cfg, rng))
    post = {k: np.array([s.posterior[k] for s in sels]) for k in MODEL_NAMES}
    return IncrementalResult(np.asarray(ns), post, [s.best for s in sels], sels)


def prefix_fits(
    pts: np.ndarray, ns: Sequence[int], cfg: ArticulationConfig, rng: np.random.Generator
) -> Iterator[Selection]:
    """:func:`fit_all` on each prefix ``pts[:n]``, warm-started from the previous prefix's
    models with ``cfg.incremental_iterations`` fresh hypotheses after the first."""
    init: dict[str, np.ndarray] | None = None
    for i, n in enumerate(ns):
        sel = fit_all(
            pts[:n],
            cfg,
            rng=rng,
            init=init,
            iterations=cfg.iterations if i == 0 else cfg.incremental_iterations,
            trim=False,  # a growing track's end is its newest motion, not a release
        )
        init = {k: f.row for k, f in sel.fits.items() if f.row is not None}
        yield sel


def default_steps(n: int, start: int = 5, count: int = 20) -> list[int]:
    """About ``count`` prefix lengths from ``start`` to ``n`` (denser at the beginning)."""
    if n <= start:
        return [n]
    grid = np.unique(np.round(np.geomspace(start, n, count)).astype(int))
    return [int(v) for v in grid]
