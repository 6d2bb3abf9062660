"""Priors from experience: the thesis's Algorithm 6.2 (``../shared/METHOD.md``).

Per door kind (the class, or ``drawer``) a store of trajectories ``D_c = {D_s}``, each expressed
in the frame of its initial handle pose (translated to start at the origin; rotated too when a
handle orientation is given). For a new trajectory, ``M_new = fit(D_new)``; for each stored
``D_s``, ``M_joint = fit(D_new u D_s)``; merging is better when ``BIC(M_joint) < BIC(M_new) +
BIC(M_s)`` (n = n_new + n_s for the joint term). The stored trajectory with the largest gain
``BIC(M_new) + BIC(M_s) - BIC(M_joint)`` (the largest increase of the posterior) is replaced by
``D_new u D_s``; if none gains, ``D_new`` becomes a new entry.

Pruning before any joint refit (so a store of 1000 trajectories merges in well under a second):
only the same kind is compared; when there are more than ``merge_top_k`` entries, stored models
of the same type as ``M_new`` whose axis or direction, radius or centre differ too much are
dropped (a short prefix's own fit is too uncertain to prune a handful by); the rest are ranked
by a cheap lower bound of the joint likelihood, ``L(D_s | M_s) + L(D_new | M_s)`` (the stored
model evaluated on the new data for all stored models at once), and only the ``merge_top_k``
best are refitted.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from doorlog.articulation import models as m
from doorlog.articulation.config import ArticulationConfig
from doorlog.articulation.mlesac import em_loglik
from doorlog.articulation.select import Selection, bic, clean_points, fit_all, prefix_fits
from doorlog.articulation.signature import DOOR_KINDS, door_kind
from doorlog.detect.classes import DOOR_CLASSES
from doorlog.errors import DoorlogError
from doorlog.schemas import PRIORS, SchemaError, read_table, write_table


def to_handle_frame(
    points: np.ndarray, handle_quat: np.ndarray | None = None, origin: np.ndarray | None = None
) -> np.ndarray:
    """Express ``points`` in the initial handle frame (origin: first point unless given)."""
    pts = np.asarray(points, float)
    o = pts[0] if origin is None else np.asarray(origin, float)
    local = pts - o
    if handle_quat is not None:
        local = Rotation.from_quat(handle_quat).inv().apply(local)
    return local


def check_kind(kind: str) -> str:
    """A prior store's kind (a door class, or ``drawer``), or ``DoorlogError``."""
    if kind not in DOOR_KINDS:
        raise DoorlogError(f"unknown door kind {kind!r} (expected one of {', '.join(DOOR_KINDS)})")
    return kind


def check_class(door_class: str) -> str:
    """The canonical door class, or ``DoorlogError``."""
    if door_class not in DOOR_CLASSES:
        raise DoorlogError(
            f"unknown door class {door_class!r} (expected one of {', '.join(DOOR_CLASSES)})"
        )
    return door_class


@dataclass
class PriorEntry:
    """One stored (possibly merged) trajectory and its selected model."""

    entry_id: int
    door_class: str
    points: np.ndarray
    model: str
    bic: float
    loglik: float
    row: np.ndarray
    params: dict[str, Any]
    sources: list[str] = field(default_factory=list)
    kind: str = ""  # the store it is kept in: the class, or `drawer` for a prismatic cabinet door

    def __post_init__(self) -> None:
        self.kind = self.kind or self.door_class

    @property
    def n(self) -> int:
        """Number of observations."""
        return len(self.points)

    @classmethod
    def from_selection(
        cls,
        entry_id: int,
        door_class: str,
        points: np.ndarray,
        sel: Selection,
        sources: list[str],
        kind: str = "",
    ) -> PriorEntry:
        """An entry from a fitted trajectory."""
        fit = sel.fits[sel.best]
        assert fit.row is not None
        return cls(
            entry_id,
            door_class,
            points,
            sel.best,
            sel.best_bic,
            fit.loglik,
            np.asarray(fit.row, float),
            sel.model.params(),
            list(sources),
            kind or door_class,
        )


@dataclass
class MergeResult:
    """Outcome of Algorithm 6.2 for one new trajectory."""

    merged: bool
    entry_id: int | None  # the stored entry merged with (or the new entry's id after ``add``)
    selection: Selection  # joint selection when merged, else the new trajectory's own
    own: Selection  # the new trajectory alone
    gain: (
        float  # BIC(M_new) + BIC(M_s) - BIC(M_joint): the chosen entry, or the best (<= 0) if none
    )
    candidates: int  # stored entries of the class
    refits: int  # joint refits actually run

    @property
    def model(self) -> str:
        """The selected model (of the merged data when merged)."""
        return self.selection.best


def merge_config(cfg: ArticulationConfig) -> ArticulationConfig:
    """The fits Algorithm 6.2 compares: METHOD's literal likelihood (fixed ``sigma``, BIC alone,
    no trimming). Its merge rule weighs a joint fit against two separate ones, which the
    estimated noise and the priors of a single door's selection would bias (each separate fit
    gets its own, smaller sigma)."""
    return cfg.replace(estimate_sigma=False, priors=False, trim_release=False)


class PriorStore:
    """Trajectories per door kind, merged by Algorithm 6.2 (on :func:`merge_config` fits).

    The kinds are the door classes and ``drawer``: a cabinet door whose fitted model is
    prismatic is kept with the drawers, so drawers and hinged cabinet doors never share a prior.
    """

    def __init__(self, cfg: ArticulationConfig | None = None) -> None:
        self.cfg = merge_config(cfg or ArticulationConfig())
        self.entries: dict[str, list[PriorEntry]] = {c: [] for c in DOOR_KINDS}
        self._next_id = 0

    def __len__(self) -> int:
        return sum(len(v) for v in self.entries.values())

    # ---------------------------------------------------------------------------------------
    def evaluate(
        self,
        points: np.ndarray,
        door_class: str,
        own: Selection | None = None,
        rng: np.random.Generator | None = None,
        kind: str | None = None,
    ) -> MergeResult:
        """Algorithm 6.2 without changing the store: the best merge for ``points``, if any,
        among the entries of ``kind`` (default: the class).

        ``points`` must already be in the handle frame (see ``to_handle_frame``).
        """
        check_class(door_class)
        cfg = self.cfg
        rng = rng if rng is not None else np.random.default_rng(cfg.seed)
        pts, _ = clean_points(points)
        own = own if own is not None else fit_all(pts, cfg, rng=rng)
        stored = self.entries[check_kind(kind or door_class)]
        if not stored:
            return MergeResult(False, None, own, own, -math.inf, 0, 0)
        candidates = self._prune(pts, own, stored)
        best: tuple[float, PriorEntry | None, Selection | None] = (0.0, None, None)
        top = -math.inf  # the largest gain, reported even when no merge wins
        own_rows = {k: f.row for k, f in own.fits.items() if f.row is not None}
        for entry in candidates:
            init = dict(own_rows)
            prev = init.get(entry.model)
            init[entry.model] = entry.row if prev is None else np.vstack([prev, entry.row])
            joint = fit_all(
                np.vstack([entry.points, pts]),
                cfg,
                rng=rng,
                init=init,
                iterations=cfg.incremental_iterations,
            )
            gain = own.best_bic + entry.bic - joint.best_bic
            top = max(top, gain)
            if gain > best[0]:
                best = (gain, entry, joint)
        gain, entry, joint = best
        if entry is None or joint is None:
            return MergeResult(False, None, own, own, top, len(stored), len(candidates))
        return MergeResult(True, entry.entry_id, joint, own, gain, len(stored), len(candidates))

    def add(
        self,
        points: np.ndarray,
        door_class: str,
        source: str = "",
        rng: np.random.Generator | None = None,
        kind: str | None = None,
    ) -> MergeResult:
        """Algorithm 6.2: merge ``points`` (handle frame) into the store or add a new entry.

        The entry's kind is ``kind``, else the class, ``drawer`` for a cabinet door whose own
        fit is prismatic."""
        check_class(door_class)
        cfg = self.cfg
        rng = rng if rng is not None else np.random.default_rng(cfg.seed)
        pts, _ = clean_points(points)
        own = fit_all(pts, cfg, rng=rng)
        kind = check_kind(kind or door_kind(door_class, own.best))
        res = self.evaluate(pts, door_class, own=own, rng=rng, kind=kind)
        stored = self.entries[kind]
        if res.merged:
            i = next(j for j, e in enumerate(stored) if e.entry_id == res.entry_id)
            old = stored[i]
            stored[i] = PriorEntry.from_selection(
                old.entry_id,
                door_class,
                np.vstack([old.points, pts]),
                res.selection,
                [*old.sources, source],
                kind,
            )
        else:
            entry = PriorEntry.from_selection(
                self._next_id, door_class, pts, res.own, [source], kind
            )
            self._next_id += 1
            stored.append(entry)
            res.entry_id = entry.entry_id
        return res

    # ---------------------------------------------------------------------------------------
    def _prune(self, pts: np.ndarray, own: Selection, stored: list[PriorEntry]) -> list[PriorEntry]:
        """Cheap candidate selection before any joint refit (see the module docstring)."""
        cfg = self.cfg
        n_new = len(pts)
        new_model = own.fits[own.best].model
        max_cos = math.cos(math.radians(cfg.merge_max_angle_deg))
        score = np.full(len(stored), -np.inf)
        scored = pts
        if n_new > cfg.score_points:
            scored = pts[np.linspace(0, n_new - 1, cfg.score_points).astype(int)]
        by_type: dict[str, list[int]] = {}
        for i, e in enumerate(stored):
            by_type.setdefault(e.model, []).append(i)
        few = len(stored) <= cfg.merge_top_k  # all are refitted: no geometric pruning needed
        for name, idx in by_type.items():
            rows = np.vstack([stored[i].row for i in idx])
            keep = np.ones(len(idx), bool)
            if name == own.best and name != "rigid" and not few:
                if name == "prismatic" and isinstance(new_model, m.PrismaticModel):
                    keep &= np.abs(rows[:, 3:6] @ new_model.direction) >= max_cos
                elif name == "revolute" and isinstance(new_model, m.RevoluteModel):
                    keep &= np.abs(rows[:, 3:6] @ new_model.axis) >= max_cos
                    ratio = rows[:, 6] / max(new_model.radius, 1e-9)
                    keep &= (ratio <= cfg.merge_max_radius_ratio) & (
                        ratio >= 1.0 / cfg.merge_max_radius_ratio
                    )
                    dist = np.linalg.norm(rows[:, :3] - new_model.center, axis=1)
                    keep &= dist <= cfg.merge_max_center_dist
            errs = m.model_class(name).row_errors(rows, scored)
            # the new observations under each stored model (the store's fits: fixed sigma)
            ll, _, _ = em_loglik(errs, cfg.sigma, cfg.e_max, cfg.gamma_init, cfg.em_iterations)
            ll = ll * (n_new / len(scored))
            lls = np.array([stored[i].loglik for i in idx])
            ns = np.array([stored[i].n for i in idx])
            bic_bound = -2.0 * (lls + ll) + m.model_class(name).k * np.log(ns + n_new)
            bics = np.array([stored[i].bic for i in idx])
            gain = own.best_bic + bics - bic_bound
            score[idx] = np.where(keep, gain, -np.inf)
        order = np.argsort(-score)
        order = [i for i in order if np.isfinite(score[i])][: cfg.merge_top_k]
        return [stored[i] for i in order]

    # ---------------------------------------------------------------------------------------
    def to_frame(self) -> pd.DataFrame:
        """The Parquet layout (one row per stored entry)."""
        rows = []
        for entries in self.entries.values():
            for e in entries:
                rows.append(
                    {
                        "entry_id": e.entry_id,
                        "door_class": e.door_class,
                        "kind": e.kind,
                        "n": e.n,
                        "model": e.model,
                        "bic": e.bic,
                        "loglik": e.loglik,
                        "params": json.dumps(e.params),
                        "row": e.row.tolist(),
                        "trajectory_x": e.points[:, 0].tolist(),
                        "trajectory_y": e.points[:, 1].tolist(),
                        "trajectory_z": e.points[:, 2].tolist(),
                        "sources": list(e.sources),
                    }
                )
        return pd.DataFrame(rows, columns=PRIORS.names)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the store as Parquet (atomically)."""
        return write_table(self.to_frame(), path, PRIORS)

    @classmethod
    def load(
        cls, path: str | os.PathLike[str], cfg: ArticulationConfig | None = None
    ) -> PriorStore:
        """Read a store written by ``save``."""
        p = Path(path)
        store = cls(cfg)
        if not p.exists():
            raise DoorlogError(f"{p}: no such prior store")
        try:
            df = read_table(p, PRIORS)
        except SchemaError as exc:
            raise DoorlogError(f"not a prior store: {exc}") from None
        for r in df.itertuples(index=False):
            pts = np.column_stack([r.trajectory_x, r.trajectory_y, r.trajectory_z]).astype(float)
            entry = PriorEntry(
                int(r.entry_id),
                check_class(str(r.door_class)),
                pts,
                str(r.model),
                float(r.bic),
                float(r.loglik),
                np.asarray(r.row, float),
                json.loads(r.params),
                [str(s) for s in r.sources],
                check_kind(str(r.kind)),
            )
            store.entries[entry.kind].append(entry)
            store._next_id = max(store._next_id, entry.entry_id + 1)
        return store


@dataclass
class PriorSeries:
    """Selection vs number of observations of a growing trajectory, with a prior store."""

    ns: np.ndarray
    posterior: dict[str, np.ndarray]
    best: list[str]
    merged: np.ndarray
    radius: np.ndarray  # revolute radius of the selection used (joint when merged), NaN if none
    axis: np.ndarray  # (len(ns), 3) revolute axis or prismatic direction of the best model


def incremental_with_prior(
    points: np.ndarray,
    door_class: str,
    store: PriorStore | None,
    ns: list[int],
    cfg: ArticulationConfig | None = None,
    rng: np.random.Generator | None = None,
    kind: str | None = None,
    report_cfg: ArticulationConfig | None = None,
) -> PriorSeries:
    """For each prefix length, Algorithm 6.2 against ``store`` (unchanged); no store: no prior.

    The selection used is the joint one when the prefix merges with a stored trajectory of
    ``kind`` (the prior), else the prefix's own. The merge rule always compares
    :func:`merge_config` fits; with ``report_cfg`` (e.g. the articulation stage's settings)
    the selections reported are fitted with it instead (the joint data refitted when merged).
    """
    cfg = merge_config(cfg or (store.cfg if store is not None else ArticulationConfig()))
    rng = rng if rng is not None else np.random.default_rng(cfg.seed)
    pts = np.asarray(points, float)
    post = {k: [] for k in m.MODEL_NAMES}
    best, merged, radius, axis = [], [], [], []
    reported = None
    if report_cfg is not None:
        reported = prefix_fits(pts, ns, report_cfg, np.random.default_rng(report_cfg.seed))
    rule = prefix_fits(pts, ns, cfg, rng) if store is not None or reported is None else None
    for n in ns:
        own = next(rule) if rule is not None else None
        mine = next(reported) if reported is not None else own
        assert mine is not None
        sel, was_merged = mine, False
        if store is not None:
            res = store.evaluate(pts[:n], door_class, own=own, rng=rng, kind=kind)
            was_merged = res.merged
            if was_merged:
                sel = res.selection
                if report_cfg is not None:
                    sel = _refit_joint(store, res, pts[:n], kind or door_class, report_cfg)
        for k in m.MODEL_NAMES:
            post[k].append(sel.posterior[k])
        best.append(sel.best)
        merged.append(was_merged)
        rev = sel.fits["revolute"].model
        radius.append(rev.radius if isinstance(rev, m.RevoluteModel) else np.nan)
        mod = sel.model
        if isinstance(mod, m.RevoluteModel):
            axis.append(mod.axis)
        elif isinstance(mod, m.PrismaticModel):
            axis.append(mod.direction)
        else:
            axis.append(np.full(3, np.nan))
    return PriorSeries(
        np.asarray(ns),
        {k: np.asarray(v) for k, v in post.items()},
        best,
        np.asarray(merged),
        np.asarray(radius),
        np.asarray(axis),
    )


def _refit_joint(
    store: PriorStore, res: MergeResult, pts: np.ndarray, kind: str, cfg: ArticulationConfig
) -> Selection:
    """The merged data (stored entry + ``pts``) fitted with ``cfg``, warm-started from the
    merge rule's joint fits."""
    entry = next(e for e in store.entries[kind] if e.entry_id == res.entry_id)
    init = {k: f.row for k, f in res.selection.fits.items() if f.row is not None}
    return fit_all(
        np.vstack([entry.points, clean_points(pts)[0]]),
        cfg,
        rng=np.random.default_rng(cfg.seed),
        init=init,
        iterations=cfg.incremental_iterations,
        trim=False,
    )


def joint_bic_terms(sel_new: Selection, sel_s: Selection, sel_joint: Selection) -> dict[str, float]:
    """The three BIC terms of the merge rule and whether merging wins (for reports/tests)."""
    return {
        "bic_new": sel_new.best_bic,
        "bic_stored": sel_s.best_bic,
        "bic_joint": sel_joint.best_bic,
        "merge": float(sel_joint.best_bic < sel_new.best_bic + sel_s.best_bic),
    }


__all__ = [
    "DOOR_CLASSES",
    "MergeResult",
    "PriorEntry",
    "PriorSeries",
    "PriorStore",
    "bic",
    "incremental_with_prior",
    "joint_bic_terms",
    "to_handle_frame",
]
