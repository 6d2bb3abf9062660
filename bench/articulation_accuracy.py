"""Articulation accuracy: model choice and parameter errors on real and generated tracks.

Two parts (issue "Articulation that holds on real tracks"):

* real tracks from ``../shared/datasets/articulation`` beside the repository, each with an
  expected label (drawers and sliding cabinets prismatic, doors and the dishwasher revolute,
  ``cosine-synth``/``window-synth`` "neither": right when the fit is *not* confident, i.e. the
  best model's posterior is below 0.9 or ``status`` is not ``ok``);
* a seeded stress set of horizontal handle tracks (hinge axes vertical) in random rigid
  frames, 2-5 mm observation spacing, 1-3 mm Gaussian noise: straight and slightly bent
  drawers, short and normal arcs, release hooks at the end and uniform outliers.

Run: ``.venv/bin/python bench/articulation_accuracy.py [--quick] [--seed 0] [--n-per-kind 50]
[--config configs/articulation.yaml] [--json out.json]``. Single-threaded numpy is used for
stable timings (``OMP_NUM_THREADS=1`` etc., set below when unset).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import asdict, dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from doorlog.articulation import ArticulationConfig, fit_all  # noqa: E402
from doorlog.articulation.config import load_config  # noqa: E402
from doorlog.articulation.trajectory_io import read_trajectory  # noqa: E402
from doorlog.errors import DoorlogError  # noqa: E402

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "articulation"
CONFIDENT = 0.9  # posterior above which a fit counts as confident ("neither" tracks)
NEITHER = "neither"
KINDS = ("straight", "bent", "short_arc", "arc", "release_hook", "outliers")


# --------------------------------------------------------------------------------------------
# Fitting one track


@dataclass
class Fit:
    """The outcome of ``fit_all`` on one track."""

    best: str
    posterior: float
    status: str
    ms: float
    params: dict[str, Any] = field(default_factory=dict)


def fit_track(points: np.ndarray, cfg: ArticulationConfig) -> Fit:
    """Fit all models and time it; a ``DoorlogError`` gives ``best = "error"``."""
    t0 = time.perf_counter()
    try:
        sel = fit_all(points, cfg)
    except DoorlogError as exc:
        return Fit("error", 0.0, f"error: {exc}", (time.perf_counter() - t0) * 1e3)
    ms = (time.perf_counter() - t0) * 1e3
    best = sel.best
    model = sel.fits[best].model
    params = model.params() if model is not None else {}
    status = str(getattr(sel, "status", "ok"))
    return Fit(best, float(sel.posterior.get(best, 0.0)), status, ms, params)


def confident(fit: Fit) -> bool:
    """The fit is confident: status ``ok`` and the best model's posterior at least 0.9."""
    return fit.status == "ok" and fit.posterior >= CONFIDENT


def angle_deg(a: Any, b: Any) -> float:
    """Angle between two lines (sign-free) [deg]."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    c = abs(float(a @ b)) / max(float(np.linalg.norm(a) * np.linalg.norm(b)), 1e-12)
    return math.degrees(math.acos(min(1.0, c)))


# --------------------------------------------------------------------------------------------
# Part a: real tracks


def expected_label(rel: str) -> str | None:
    """The expected label of a track by its path relative to the data folder (None: skip)."""
    parts = rel.split("/")
    if rel == "getting_started.log":
        return "revolute"
    if parts[0] in ("cosine-synth", "window-synth"):
        return NEITHER
    if parts[0] == "sliding_cabinet":
        return "prismatic"
    if parts[0] == "mechanisms_iros_2010" and len(parts) > 2:
        return {
            "drawer": "prismatic",
            "left_door": "revolute",
            "right_door": "revolute",
            "dishwasher": "revolute",
        }.get(parts[1])
    return None


def real_tracks(cfg: ArticulationConfig, root: Path) -> list[dict[str, Any]]:
    """One row per labelled track file under ``root``."""
    rows: list[dict[str, Any]] = []
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        rel = path.relative_to(root).as_posix()
        label = expected_label(rel)
        if label is None:
            continue
        folder = rel.rsplit("/", 1)[0] if "/" in rel else "(top)"
        try:
            pts = read_trajectory(path).positions
        except DoorlogError as exc:
            rows.append(_row(rel, folder, 0, label, Fit("error", 0.0, f"error: {exc}", 0.0)))
            continue
        rows.append(_row(rel, folder, len(pts), label, fit_track(pts, cfg)))
    return rows


def _row(rel: str, folder: str, n: int, label: str, fit: Fit) -> dict[str, Any]:
    right = not confident(fit) if label == NEITHER else fit.best == label
    radius = fit.params.get("radius") if fit.best == "revolute" else None
    return {
        "file": rel,
        "folder": folder,
        "n": n,
        "expected": label,
        "got": fit.best,
        "posterior": fit.posterior,
        "status": fit.status,
        "radius": radius,
        "ms": fit.ms,
        "right": bool(right),
    }


def print_real(rows: list[dict[str, Any]]) -> dict[str, list[int]]:
    """The per-file table and the per-folder summary; returns folder -> [right, total]."""
    print("== real tracks ==")
    head = (
        f"{'file':40s} {'n':>5s} {'expected':>9s} {'got':>9s} {'post':>6s} "
        f"{'radius':>7s} {'ms':>7s} ok  status"
    )
    print(head)
    for r in rows:
        radius = f"{r['radius']:.3f}" if r["radius"] is not None else "-"
        print(
            f"{r['file']:40s} {r['n']:5d} {r['expected']:>9s} {r['got']:>9s} "
            f"{r['posterior']:6.3f} {radius:>7s} {r['ms']:7.1f} {'Y' if r['right'] else 'n':3s} "
            f"{r['status']}"
        )
    summary: dict[str, list[int]] = {}
    for r in rows:
        s = summary.setdefault(r["folder"], [0, 0])
        s[0] += int(r["right"])
        s[1] += 1
    print()
    print(f"{'folder':32s} {'expected':>9s} {'right':>7s}")
    for folder, (ok, total) in summary.items():
        label = next(r["expected"] for r in rows if r["folder"] == folder)
        print(f"{folder:32s} {label:>9s} {ok:3d}/{total:<3d}")
    ok = sum(v[0] for v in summary.values())
    total = sum(v[1] for v in summary.values())
    print(f"{'all':32s} {'':>9s} {ok:3d}/{total:<3d}")
    return summary


# --------------------------------------------------------------------------------------------
# Part b: the generated stress set
#
# Tracks are made in a local frame (z up, motion in the x-y plane) and then moved by a random
# yaw about z and a random translation. Truth: the label and the generating line or hinge.


@dataclass
class Case:
    """One generated track with its truth (local parameters already in the world frame)."""

    kind: str
    label: str
    points: np.ndarray
    truth: dict[str, Any]


def _steps(rng: np.random.Generator, length: float) -> np.ndarray:
    """Path positions [m] from 0 to ``length`` with 2-5 mm spacing."""
    s = np.cumsum(rng.uniform(0.002, 0.005, int(length / 0.002) + 2))
    return np.concatenate([[0.0], s[s < length]])


def _line(rng: np.random.Generator, lo: float, hi: float, bend: float = 0.0) -> Case:
    """A drawer along +x with an optional lateral (y) bow of maximum ``bend`` [m]."""
    length = float(rng.uniform(lo, hi))
    s = _steps(rng, length)
    u = s / length
    shape = np.sin(np.pi * u) if rng.random() < 0.5 else 4.0 * u * (1.0 - u)
    y = bend * shape * (1.0 if rng.random() < 0.5 else -1.0)
    pts = np.column_stack([s, y, np.zeros_like(s)])
    truth = {"direction": np.array([1.0, 0.0, 0.0]), "travel": length, "bend": bend}
    return Case("", "prismatic", pts, truth)


def _arc(rng: np.random.Generator, r_lo: float, r_hi: float, a_lo: float, a_hi: float) -> Case:
    """A handle on a vertical hinge at the origin, radius and opening [deg] drawn uniformly."""
    radius = float(rng.uniform(r_lo, r_hi))
    opening = math.radians(float(rng.uniform(a_lo, a_hi)))
    q = _steps(rng, radius * opening) / radius
    q = q * (1.0 if rng.random() < 0.5 else -1.0) + float(rng.uniform(-np.pi, np.pi))
    pts = np.column_stack([radius * np.cos(q), radius * np.sin(q), np.zeros_like(q)])
    truth = {
        "center": np.zeros(3),
        "axis": np.array([0.0, 0.0, 1.0]),
        "radius": radius,
        "opening_deg": math.degrees(opening),
    }
    return Case("", "revolute", pts, truth)


def _straight(rng: np.random.Generator) -> Case:
    return _line(rng, 0.2, 0.6)


def _bent(rng: np.random.Generator) -> Case:
    return _line(rng, 0.36, 0.6, bend=float(rng.uniform(0.003, 0.008)))


def _short_arc(rng: np.random.Generator) -> Case:
    return _arc(rng, 0.3, 0.6, 20.0, 40.0)


def _normal_arc(rng: np.random.Generator) -> Case:
    return _arc(rng, 0.3, 0.9, 45.0, 100.0)


def _release_hook(rng: np.random.Generator) -> Case:
    """A drawer or an arc whose last 10-20 % of points turn sideways by 3-6 cm: the hand lets
    go and swings off the track over a short distance (a smooth quarter turn)."""
    case = _straight(rng) if rng.random() < 0.5 else _normal_arc(rng)
    pts = case.points
    frac = float(rng.uniform(0.10, 0.20))
    m = max(3, int(round(frac / (1.0 - frac) * len(pts))))
    tangent = pts[-1] - pts[-2]
    tangent /= np.linalg.norm(tangent)
    side = np.cross([0.0, 0.0, 1.0], tangent) * (1.0 if rng.random() < 0.5 else -1.0)
    off = float(rng.uniform(0.03, 0.06))
    ahead = off * float(rng.uniform(0.5, 1.5))
    u = np.linspace(0.0, 1.0, m + 1)[1:, None]
    hook = pts[-1] + ahead * np.sin(0.5 * np.pi * u) * tangent
    hook = hook + off * (1.0 - np.cos(0.5 * np.pi * u)) * side
    case.points = np.vstack([pts, hook])
    case.truth = {**case.truth, "hook_m": off, "hook_fraction": m / len(case.points)}
    return case


def _with_outliers(rng: np.random.Generator) -> Case:
    """A drawer, short arc or normal arc; the outliers replace points after the noise."""
    make = (_straight, _short_arc, _normal_arc)[int(rng.integers(3))]
    case = make(rng)
    case.truth = {**case.truth, "outlier_fraction": float(rng.uniform(0.05, 0.15))}
    return case


MAKERS: dict[str, Callable[[np.random.Generator], Case]] = {
    "straight": _straight,
    "bent": _bent,
    "short_arc": _short_arc,
    "arc": _normal_arc,
    "release_hook": _release_hook,
    "outliers": _with_outliers,
}


def make_case(kind: str, rng: np.random.Generator) -> Case:
    """A stress case of ``kind`` in a random frame (yaw about z, translation), with noise."""
    case = MAKERS[kind](rng)
    case.kind = kind
    pts = case.points
    sigma = float(rng.uniform(0.001, 0.003))
    noisy = pts + rng.normal(0.0, sigma, pts.shape)
    frac = case.truth.get("outlier_fraction", 0.0)
    if frac > 0:
        k = max(1, int(round(frac * len(pts))))
        idx = rng.choice(len(pts), k, replace=False)
        near = pts[rng.integers(len(pts), size=k)]
        d = rng.normal(size=(k, 3))
        d *= (0.1 * rng.random(k) ** (1 / 3) / np.linalg.norm(d, axis=1))[:, None]
        noisy[idx] = near + d  # uniform in a 10 cm ball about a track point
    yaw = float(rng.uniform(-np.pi, np.pi))
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    shift = rng.uniform([-2.0, -2.0, 0.3], [2.0, 2.0, 1.2])
    case.points = noisy @ rot.T + shift
    t = dict(case.truth)
    for key in ("direction", "axis"):
        if key in t:
            t[key] = rot @ t[key]
    if "center" in t:
        t["center"] = rot @ t["center"] + shift
    t["sigma"] = sigma
    case.truth = t
    return case


def score_case(case: Case, fit: Fit) -> dict[str, Any]:
    """Right or wrong, and the parameter errors of a right fit."""
    out: dict[str, Any] = {
        "kind": case.kind,
        "label": case.label,
        "n": len(case.points),
        "got": fit.best,
        "posterior": fit.posterior,
        "status": fit.status,
        "ms": fit.ms,
        "right": fit.best == case.label,
    }
    if not out["right"]:
        return out
    p, t = fit.params, case.truth
    if case.label == "revolute":
        out["radius_error_m"] = abs(float(p["radius"]) - float(t["radius"]))
        out["axis_error_deg"] = angle_deg(p["axis"], t["axis"])
        d = np.asarray(p["center"], float) - t["center"]
        out["hinge_error_m"] = float(np.linalg.norm(d - (d @ t["axis"]) * t["axis"]))
    else:
        out["direction_error_deg"] = angle_deg(p["direction"], t["direction"])
    return out


def stress(cfg: ArticulationConfig, seed: int, n_per_kind: int) -> list[dict[str, Any]]:
    """Generate and fit the stress set. Each kind has its own generator (seeded by ``seed``
    and the kind), so a smaller ``n_per_kind`` gives the first cases of a larger one."""
    rows = []
    for i, kind in enumerate(KINDS):
        rng = np.random.default_rng([seed, i])
        for _ in range(n_per_kind):
            case = make_case(kind, rng)
            rows.append(score_case(case, fit_track(case.points, cfg)))
    return rows


def _stat(vals: list[float]) -> str:
    if not vals:
        return f"{'-':>8s} {'-':>8s}"
    return f"{np.median(vals):8.4f} {np.percentile(vals, 90):8.4f}"


def print_stress(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per-kind right/total, error medians and 90th percentiles, timings; returns them."""
    print("== generated stress set ==")
    print(
        f"{'kind':13s} {'label':>18s} {'right':>8s} {'ms med':>7s} {'ms max':>7s}  wrong as "
        "(model: count)"
    )
    summary: dict[str, Any] = {}
    for kind in KINDS:
        rs = [r for r in rows if r["kind"] == kind]
        if not rs:
            continue
        ok = sum(r["right"] for r in rs)
        wrong: dict[str, int] = {}
        for r in rs:
            if not r["right"]:
                wrong[r["got"]] = wrong.get(r["got"], 0) + 1
        ms = [r["ms"] for r in rs]
        labels = sorted({r["label"] for r in rs})
        summary[kind] = {"right": ok, "total": len(rs), "wrong_as": wrong}
        print(
            f"{kind:13s} {'/'.join(labels):>18s} {ok:3d}/{len(rs):<4d} {np.median(ms):7.1f} "
            f"{max(ms):7.1f}  {', '.join(f'{k}: {v}' for k, v in sorted(wrong.items())) or '-'}"
        )
    ok = sum(r["right"] for r in rows)
    pct = 100.0 * ok / max(len(rows), 1)
    print(f"{'overall':13s} {'':>18s} {ok:3d}/{len(rows):<4d} ({pct:.1f} %)")
    summary["overall"] = {"right": ok, "total": len(rows), "percent": pct}

    print()
    print(f"errors of right fits{'':24s} {'median':>8s} {'p90':>8s}   n")
    errors: dict[str, Any] = {}
    for label, key, unit in (
        ("revolute", "radius_error_m", "m"),
        ("revolute", "axis_error_deg", "deg"),
        ("revolute", "hinge_error_m", "m"),
        ("prismatic", "direction_error_deg", "deg"),
    ):
        vals = [r[key] for r in rows if r["right"] and r["label"] == label and key in r]
        name = f"{label} |{key.removesuffix('_m').removesuffix('_deg')}| [{unit}]"
        print(f"{name:44s} {_stat(vals)} {len(vals):3d}")
        if vals:
            errors[f"{label}_{key}"] = {
                "median": float(np.median(vals)),
                "p90": float(np.percentile(vals, 90)),
                "n": len(vals),
            }
    summary["errors"] = errors
    ms = [r["ms"] for r in rows]
    summary["fit_ms"] = {"median": float(np.median(ms)), "max": float(max(ms))}
    print()
    print(f"fit time over the set: median {np.median(ms):.1f} ms, max {max(ms):.1f} ms")
    return summary


# --------------------------------------------------------------------------------------------


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        description="Articulation accuracy on the real tracks and a generated stress set."
    )
    ap.add_argument("--config", type=Path, help="YAML of ArticulationConfig overrides.")
    ap.add_argument("--seed", type=int, default=0, help="Seed of the stress set (default 0).")
    ap.add_argument("--n-per-kind", type=int, default=50, help="Stress cases per kind (50).")
    ap.add_argument("--quick", action="store_true", help="10 stress cases per kind.")
    ap.add_argument("--data", type=Path, default=DATA, help=f"Real tracks (default {DATA}).")
    ap.add_argument("--no-real", action="store_true", help="Skip the real tracks.")
    ap.add_argument("--no-stress", action="store_true", help="Skip the stress set.")
    ap.add_argument("--json", type=Path, help="Also write the results to this JSON file.")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    cfg = load_config(args.config)
    n_per_kind = 10 if args.quick else args.n_per_kind
    t0 = time.perf_counter()
    result: dict[str, Any] = {"config": asdict(cfg), "seed": args.seed, "n_per_kind": n_per_kind}
    if not args.no_real:
        if args.data.is_dir():
            rows = real_tracks(cfg, args.data)
            summary = print_real(rows)
            result["real"] = {"rows": rows, "summary": summary}
        else:
            print(f"real tracks: {args.data} not found, skipped")
        print()
    if not args.no_stress:
        rows = stress(cfg, args.seed, n_per_kind)
        result["stress"] = {"rows": rows, "summary": print_stress(rows)}
    wall = time.perf_counter() - t0
    result["seconds"] = wall
    print(f"\ntotal {wall:.1f} s")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1, default=float))
        print(f"wrote {args.json}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
