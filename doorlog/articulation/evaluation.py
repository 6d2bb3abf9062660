"""Evaluation against known truth (simulated doors and drawers) and on real trajectories.

Used by ``doorlog prior eval`` and ``reports/articulation/make_report.py``.
"""

from __future__ import annotations

import glob
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from doorlog.articulation import models as m
from doorlog.articulation import simulate as sim
from doorlog.articulation.config import ArticulationConfig
from doorlog.articulation.prior import PriorSeries, PriorStore, incremental_with_prior
from doorlog.articulation.select import fit_all
from doorlog.articulation.trajectory_io import read_trajectory

DEFAULT_NS: tuple[int, ...] = (4, 6, 8, 10, 13, 16, 20, 25, 30, 40, 50, 65, 80, 100)

# Nominal test objects (handle frame): a hinged door and a drawer.
DOOR_RADIUS = 0.6
DOOR_ANGLE = np.pi / 2
DRAWER_LENGTH = 0.4


@dataclass
class Aggregate:
    """Per-n statistics over trials of one scenario."""

    name: str
    truth: str
    ns: np.ndarray
    posterior_mean: dict[str, np.ndarray]
    posterior_std: dict[str, np.ndarray]
    accuracy: np.ndarray  # fraction of trials whose selected model is the truth
    radius_err_mean: np.ndarray  # |r - r_true| of the revolute fit (revolute truth only)
    radius_err_std: np.ndarray
    axis_err_mean: np.ndarray  # axis/direction angle error [deg] of the true model's fit
    axis_err_std: np.ndarray
    merged: np.ndarray = field(default_factory=lambda: np.zeros(0))  # fraction merged


def _aggregate(
    name: str,
    truth: str,
    ns: np.ndarray,
    series: list[PriorSeries],
    true_axis: np.ndarray,
    r_true: float | None,
) -> Aggregate:
    post = {k: np.vstack([s.posterior[k] for s in series]) for k in m.MODEL_NAMES}
    acc = np.mean(np.vstack([[b == truth for b in s.best] for s in series]), axis=0)
    rad = np.vstack([np.abs(s.radius - r_true) for s in series]) if r_true else None
    ang = []
    for s in series:
        row = []
        for j, b in enumerate(s.best):
            row.append(
                np.degrees(sim.axis_angle_error(s.axis[j], true_axis))
                if b == truth and np.all(np.isfinite(s.axis[j]))
                else np.nan
            )
        ang.append(row)
    ang_arr = np.asarray(ang, float)
    nan = np.full(len(ns), np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns (no such fit yet)
        return Aggregate(
            name,
            truth,
            ns,
            {k: v.mean(axis=0) for k, v in post.items()},
            {k: v.std(axis=0) for k, v in post.items()},
            acc,
            nan if rad is None else np.nanmean(rad, axis=0),
            nan if rad is None else np.nanstd(rad, axis=0),
            np.nanmean(ang_arr, axis=0),
            np.nanstd(ang_arr, axis=0),
            np.mean(np.vstack([s.merged for s in series]), axis=0),
        )


def _test_object(truth: str, noise: float, rng: np.random.Generator, n: int) -> sim.Synthetic:
    if truth == "revolute":
        return sim.door_in_handle_frame(n, DOOR_RADIUS, DOOR_ANGLE, noise, True, rng)
    return sim.drawer_in_handle_frame(n, DRAWER_LENGTH, noise, rng)


def _true_axis(truth: str) -> np.ndarray:
    return np.array([0.0, 0.0, 1.0]) if truth == "revolute" else np.array([-1.0, 0.0, 0.0])


def evaluate_without_prior(
    noises: tuple[float, ...] = (0.002, 0.005, 0.01, 0.02),
    trials: int = 10,
    ns: tuple[int, ...] = DEFAULT_NS,
    cfg: ArticulationConfig | None = None,
    seed: int = 1,
) -> list[Aggregate]:
    """Model accuracy, radius and axis errors vs n for a door and a drawer at each noise."""
    cfg = cfg or ArticulationConfig()
    out = []
    for truth in ("revolute", "prismatic"):
        for noise in noises:
            rng = np.random.default_rng(seed)
            series = []
            for _ in range(trials):
                obj = _test_object(truth, noise, rng, max(ns))
                series.append(
                    incremental_with_prior(obj.positions, "door", None, list(ns), cfg, rng)
                )
            r_true = DOOR_RADIUS if truth == "revolute" else None
            out.append(
                _aggregate(
                    f"{truth} noise={noise * 1e3:g}mm sigma={cfg.sigma * 1e3:g}mm",
                    truth,
                    np.asarray(ns),
                    series,
                    _true_axis(truth),
                    r_true,
                )
            )
    return out


def build_prior_store(
    n_revolute: int,
    n_prismatic: int,
    cfg: ArticulationConfig | None = None,
    noise: float = 0.005,
    radius: float = DOOR_RADIUS,
    seed: int = 7,
) -> PriorStore:
    """A ``door``-class store from past openings: doors (radius ~ ``radius`` +- 1 cm) and
    drawers (direction within ~2 deg), merged by Algorithm 6.2."""
    rng = np.random.default_rng(seed)
    store = PriorStore(cfg)
    kinds = ["revolute"] * n_revolute + ["prismatic"] * n_prismatic
    rng.shuffle(kinds)
    for i, kind in enumerate(kinds):
        if kind == "revolute":
            obj = sim.door_in_handle_frame(
                100, radius + rng.normal(0, 0.01), DOOR_ANGLE, noise, True, rng
            )
        else:
            obj = sim.drawer_in_handle_frame(
                100, DRAWER_LENGTH + rng.normal(0, 0.02), noise, rng, tilt_deg=rng.normal(0, 1)
            )
        store.add(obj.positions, "door", source=f"{kind}{i}", rng=rng)
    return store


PRIOR_SCENARIOS: dict[str, tuple[int, int, float]] = {
    # name: (revolute trajectories, prismatic trajectories, radius of the stored doors)
    "no prior": (0, 0, DOOR_RADIUS),
    "balanced": (5, 5, DOOR_RADIUS),
    "revolute-heavy": (8, 2, DOOR_RADIUS),
    "prismatic-heavy": (2, 8, DOOR_RADIUS),
    "wrong radius (stored doors r=0.9 m)": (8, 2, 0.9),
}


def evaluate_with_priors(
    trials: int = 10,
    noise: float = 0.005,
    ns: tuple[int, ...] = DEFAULT_NS,
    cfg: ArticulationConfig | None = None,
    scenarios: dict[str, tuple[int, int, float]] | None = None,
    seed: int = 3,
    label_noise: bool = False,
) -> list[Aggregate]:
    """Posterior, accuracy and radius error vs n for a door and a drawer under each prior.

    The stores are built at 5 mm noise; ``noise`` is that of the test trajectories.
    """
    cfg = cfg or ArticulationConfig()
    scenarios = scenarios or PRIOR_SCENARIOS
    out = []
    for name, (n_rev, n_pri, radius) in scenarios.items():
        store = None if n_rev + n_pri == 0 else build_prior_store(n_rev, n_pri, cfg, radius=radius)
        for truth in ("revolute", "prismatic"):
            rng = np.random.default_rng(seed)
            series = []
            for _ in range(trials):
                obj = _test_object(truth, noise, rng, max(ns))
                series.append(
                    incremental_with_prior(obj.positions, "door", store, list(ns), cfg, rng)
                )
            r_true = DOOR_RADIUS if truth == "revolute" else None
            label = f"{name}, noise={noise * 1e3:g}mm" if label_noise else name
            out.append(_aggregate(label, truth, np.asarray(ns), series, _true_axis(truth), r_true))
    return out


@dataclass
class RealRow:
    """One real trajectory's selection."""

    file: str
    expected: str
    n: int
    model: str
    posterior: float
    radius: float | None


def evaluate_real(
    root: str | os.PathLike[str], cfg: ArticulationConfig | None = None
) -> list[RealRow]:
    """Fit every ``*/*.log`` under ``mechanisms_iros_2010``; drawers are expected prismatic."""
    cfg = cfg or ArticulationConfig()
    rows = []
    for f in sorted(glob.glob(str(Path(root) / "*" / "*.log"))):
        traj = read_trajectory(f)
        sel = fit_all(traj.positions, cfg)
        rel = str(Path(f).relative_to(root))
        expected = "prismatic" if rel.startswith("drawer") else "revolute"
        radius = sel.model.radius if isinstance(sel.model, m.RevoluteModel) else None
        rows.append(RealRow(rel, expected, sel.n, sel.best, sel.posterior[sel.best], radius))
    return rows
