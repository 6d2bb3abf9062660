"""Generate reports/articulation/report.md and its PNG plots.

Run from the repository root: ``.venv/bin/python reports/articulation/make_report.py
[--trials 10] [--bench]``. The real-data table needs ``../shared`` (skipped with a note when
absent). Everything is seeded: rerunning gives the same numbers (timings aside).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from doorlog.articulation import evaluation as ev  # noqa: E402
from doorlog.articulation import plots  # noqa: E402
from doorlog.articulation.config import ArticulationConfig  # noqa: E402
from doorlog.util.atomic import atomic_path  # noqa: E402

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
SHARED = REPO.parent / "shared"
MECH = SHARED / "datasets" / "articulation" / "mechanisms_iros_2010"
TABLE_NS = (6, 10, 20, 50, 100)


def _f(v: float, spec: str = ".3f") -> str:
    return "-" if v is None or not np.isfinite(v) else format(v, spec)


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in text.lower()).strip("_").replace("__", "_")


def real_section(cfg: ArticulationConfig) -> list[str]:
    lines = ["## Real mechanisms (`../shared/datasets/articulation/mechanisms_iros_2010`)", ""]
    if not MECH.is_dir():
        return [*lines, f"Skipped: {MECH} not found.", ""]
    rows = ev.evaluate_real(MECH, cfg)
    ok = sum(r.model == r.expected for r in rows)
    lines += [
        f"Default settings (sigma = {cfg.sigma} m, e_max = {cfg.e_max} m, max_radius = "
        f"{cfg.max_radius} m, {cfg.iterations} hypotheses, seed {cfg.seed}). "
        f"**{ok} of {len(rows)}** selected as expected (drawers prismatic, doors and dishwasher "
        "revolute).",
        "",
        "| file | n | expected | model | posterior | radius [m] |",
        "|---|---:|---|---|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r.file} | {r.n} | {r.expected} | {r.model} | {r.posterior:.4f} | {_f(r.radius)} |"
        )
    # Sensitivity to the radius bound (honesty: the drawers are slightly curved).
    loose = cfg.replace(max_radius=10.0)
    rows10 = ev.evaluate_real(MECH, loose)
    wrong10 = [r for r in rows10 if r.model != r.expected]
    lines += [
        "",
        f"With `max_radius = 10 m` instead: {len(rows10) - len(wrong10)} of {len(rows10)} "
        "as expected; "
        + (
            "misclassified: "
            + ", ".join(
                f"{r.file} ({r.model}, p={r.posterior:.2f}, r={_f(r.radius, '.1f')} m)"
                for r in wrong10
            )
            if wrong10
            else "none misclassified"
        )
        + ". The recorded drawers bend by a few millimetres over 45 cm (a circle of 4-9 m fits "
        "them slightly better than a line); the 2 m bound on a hinge radius is what keeps them "
        "prismatic.",
        "",
    ]
    return lines


def real_prior_section(cfg: ArticulationConfig) -> list[str]:
    """Algorithm 6.2 on the real mechanisms: store from past openings, replay held-out ones."""
    from doorlog.articulation.prior import PriorStore, incremental_with_prior, to_handle_frame
    from doorlog.articulation.select import default_steps
    from doorlog.articulation.trajectory_io import read_trajectory

    lines = ["## Real mechanisms with a prior store", ""]
    if not MECH.is_dir():
        return [*lines, f"Skipped: {MECH} not found.", ""]
    past = sorted(
        [*MECH.glob("left_door/00[1-6].log"), *MECH.glob("right_door/00[1-6].log")]
    ) + sorted(MECH.glob("drawer/00[1-7].log"))
    held_out = [MECH / "left_door/007.log", MECH / "right_door/008.log", MECH / "drawer/008.log"]
    store = PriorStore(cfg)
    rng = np.random.default_rng(cfg.seed)
    merges = []
    for f in past:
        res = store.add(to_handle_frame(read_trajectory(f).positions), "cabinet_door", str(f), rng)
        merges.append(res.merged)
    entries = store.entries["cabinet_door"]
    lines += [
        f"Store of class `cabinet_door` built by Algorithm 6.2 from {len(past)} openings "
        "(left_door 001-006, right_door 001-006, drawer 001-007, each in its initial handle "
        f"frame): {sum(merges)} merged, {len(entries)} entries "
        "("
        + "; ".join(
            f"{e.model} n={e.n}: "
            + "+".join(Path(x).parent.name + "/" + Path(x).stem for x in e.sources)
            for e in entries
        )
        + "). Held-out openings replayed as "
        "growing prefixes, alone and with the store (unchanged). Radius: of the revolute fit "
        "used (joint when merged); the last row of each file is the full trajectory.",
        "",
        "| file | n | alone: model (p) | with prior: model (p) | merged | radius alone / prior [m] |",
        "|---|---:|---|---|---|---:|",
    ]
    for f in held_out:
        pts = to_handle_frame(read_trajectory(f).positions)
        ns = default_steps(len(pts), cfg.incremental_min_n, 12)
        a = incremental_with_prior(pts, "cabinet_door", None, ns, cfg)
        b = incremental_with_prior(pts, "cabinet_door", store, ns, cfg)
        for i, n in enumerate(ns):
            lines.append(
                f"| {f.relative_to(MECH)} | {n} | {a.best[i]} ({a.posterior[a.best[i]][i]:.3f}) | "
                f"{b.best[i]} ({b.posterior[b.best[i]][i]:.3f}) | {'yes' if b.merged[i] else 'no'} | "
                f"{_f(a.radius[i])} / {_f(b.radius[i])} |"
            )
    lines += [
        "",
        "The first ~30 observations of each recording are the handle held still (hence `rigid` "
        "alone). Most openings of the same real door do not merge with each other under "
        "sigma = 1 cm: their grasp radii differ by up to 4 cm (0.33-0.37 m for the left door) and "
        "their axes by up to ~7 deg, more than the noise model allows. Short held-out prefixes "
        "merge with a stored door (revolute early, a good radius for the doors, a wrong model for "
        "the drawer until ~80 observations); a right-door prefix of 119 observations merges with "
        "the drawer entry (wrong) before the merge is dropped at 177.",
        "",
    ]
    return lines


def sweep_section(cfg: ArticulationConfig, trials: int) -> list[str]:
    aggs = ev.evaluate_without_prior(trials=trials, cfg=cfg)
    # sigma matched to the noise: the 20 mm case again with sigma = 20 mm.
    aggs += ev.evaluate_without_prior(noises=(0.02,), trials=trials, cfg=cfg.replace(sigma=0.02))
    plots.plot_noise_sweep(aggs, HERE / "noise_sweep.png")
    lines = [
        "## Simulated truth, no prior: accuracy, radius and axis errors vs n and noise",
        "",
        f"{trials} trials per cell; door: radius {ev.DOOR_RADIUS} m opened "
        f"{np.degrees(ev.DOOR_ANGLE):.0f} deg; drawer: {ev.DRAWER_LENGTH} m pull; n "
        "observations evenly spaced over the whole motion (prefixes of the trajectory, as when "
        "the door is being opened). Axis error: angle of the revolute axis / prismatic direction "
        "when the true model is selected. The likelihood's sigma is the default 10 mm unless "
        "stated. Plot: `noise_sweep.png`.",
        "",
        "| truth, noise | n | accuracy | mean abs radius error [m] | axis error [deg] |",
        "|---|---:|---:|---:|---:|",
    ]
    for a in aggs:
        for n in TABLE_NS:
            i = int(np.searchsorted(a.ns, n))
            if i >= len(a.ns) or a.ns[i] != n:
                continue
            lines.append(
                f"| {a.name} | {n} | {a.accuracy[i]:.2f} | {_f(a.radius_err_mean[i], '.4f')} | "
                f"{_f(a.axis_err_mean[i], '.2f')} |"
            )
    lines.append("")
    return lines


def prior_section(cfg: ArticulationConfig, trials: int) -> list[str]:
    aggs = ev.evaluate_with_priors(trials=trials, cfg=cfg)
    lines = [
        "## Simulated truth with priors from experience (Algorithm 6.2)",
        "",
        f"{trials} trials per cell, noise 5 mm. Stores of 10 past openings of class `door` "
        "(doors r = 0.6 +- 0.01 m, drawers 0.4 +- 0.02 m, tilt +- 1 deg) merged by Algorithm 6.2: "
        "balanced 5+5, revolute-heavy 8+2, prismatic-heavy 2+8, and a wrong prior (8 doors of "
        "r = 0.9 m + 2 drawers) for the bias-variance check. p(true) = mean posterior of the true "
        "model; merged = fraction of trials where the prefix merged with a stored trajectory. "
        "Axis error: as above, of the selection used (joint when merged). The last rows repeat "
        "no prior / balanced with test noise 2, 10 and 20 mm (stores still built at 5 mm). "
        "Plots: `prior_<scenario>_<truth>.png` (mean and two standard deviations).",
        "",
        "| prior | truth | n | p(true) | accuracy | mean abs radius error [m] | axis error [deg] "
        "| merged |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    noisy = {"no prior": ev.PRIOR_SCENARIOS["no prior"], "balanced": ev.PRIOR_SCENARIOS["balanced"]}
    for noise in (0.002, 0.01, 0.02):
        aggs += ev.evaluate_with_priors(trials, noise, cfg=cfg, scenarios=noisy, label_noise=True)
    for a in aggs:
        if "noise=" not in a.name:
            plots.plot_aggregate(
                a,
                HERE / f"prior_{_slug(a.name.split(' (')[0])}_{a.truth}.png",
                f"prior: {a.name}; true model: {a.truth}",
            )
        for n in TABLE_NS:
            i = int(np.searchsorted(a.ns, n))
            if i >= len(a.ns) or a.ns[i] != n:
                continue
            lines.append(
                f"| {a.name} | {a.truth} | {n} | {a.posterior_mean[a.truth][i]:.3f} | "
                f"{a.accuracy[i]:.2f} | {_f(a.radius_err_mean[i], '.4f')} | "
                f"{_f(a.axis_err_mean[i], '.2f')} | {a.merged[i]:.2f} |"
            )
    lines.append("")
    return lines


def bench_section() -> list[str]:
    out = subprocess.run(
        [sys.executable, str(REPO / "bench" / "articulation.py")],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return ["## Speed (`bench/articulation.py`)", "", "```", out.rstrip(), "```", ""]


def main() -> None:
    """Write report.md and the PNGs beside this script."""
    ap = argparse.ArgumentParser(description="Articulation report")
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--bench", action="store_true", help="Also run bench/articulation.py.")
    args = ap.parse_args()
    cfg = ArticulationConfig()
    t0 = time.perf_counter()
    lines = [
        "# Articulation learning: results",
        "",
        "Generated by `reports/articulation/make_report.py`; do not edit by hand.",
        "",
    ]
    lines += real_section(cfg)
    lines += real_prior_section(cfg)
    lines += sweep_section(cfg, args.trials)
    lines += prior_section(cfg, args.trials)
    if args.bench:
        lines += bench_section()
    lines.append(f"_Generated in {time.perf_counter() - t0:.0f} s._")
    with atomic_path(HERE / "report.md") as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    print(f"wrote {HERE / 'report.md'}")


if __name__ == "__main__":
    main()
