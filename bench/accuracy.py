"""Accuracy scoreboard of the default pipeline over many simulated scenes.

For every scenario and N scene seeds, a session is simulated (cached in ``--work``), the default
pipeline is run on it (everything but ``view``; the detector's boxes unless ``--config`` says
``grasp: {boxes: truth}``), and its ``scores.json`` (``doorlog.report.scores``: estimated
handles matched to the true ones by position in odom) is gathered into one scoreboard: per
scenario and overall, detector mAP on the session's frames, handles found / missed / spurious,
the target handle found and its orientation right, extra tracks (spurious plus duplicate: tracks
beyond one per true handle), tracks beyond the true handles in view (a partly seen true handle
counts here, not as extra), grasp position error, trajectory RMS, model right, axis and hinge
errors, unlatch right.

    .venv/bin/python bench/accuracy.py --seeds 3 --first-seed 7100
    .venv/bin/python bench/accuracy.py --scenarios drawer,room-door --seeds 5 --fps 5 \\
        --boxes truth --json board.json      # the ablation: the simulator's truth boxes

Seeds: keep the ones used to build training data (``datasets/make_sim_dataset.py``, 10000 on)
and the ones looked at while developing apart from the ones used to accept.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("DOORLOG_QUIET", "1")


def run_one(job: tuple[str, int, dict[str, Any]]) -> dict[str, Any]:
    """Simulate (or reuse) one session, run the pipeline, return its flat scores."""
    from doorlog.config import load_yaml
    from doorlog.pipeline import load_pipeline, run_pipeline
    from doorlog.pipeline.engine import Pipeline
    from doorlog.sim.simulate import SimOptions, simulate
    from doorlog.sim.truth import truth_paths

    scenario, seed, a = job
    work = Path(a["work"])
    log = work / "logs" / f"{scenario}-{seed}.mcap"
    out = work / a["tag"] / f"{scenario}-{seed}"
    log.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if not (log.is_file() and all(p.is_file() for p in truth_paths(log).values())):
        opts = SimOptions(
            scenario, seed=seed, scene_seed=seed, duration=a["duration"], fps=a["fps"]
        )
        simulate(opts, out=log)
    t_sim = time.perf_counter() - t0
    over = load_yaml(Path(a["config"])) if a["config"] else {}
    if a["boxes"]:
        over.setdefault("grasp", {})["boxes"] = a["boxes"]
    p = load_pipeline("default", over)
    pipe = Pipeline(p.name, tuple(s for s in p.stages if s.spec.name != "view"), p.log_config)
    t0 = time.perf_counter()
    res = run_pipeline(pipe, log, out)
    t_run = time.perf_counter() - t0
    row: dict[str, Any] = {"scenario": scenario, "seed": seed, "sim_s": t_sim, "run_s": t_run}
    bad = [r for r in res.records if r.status in ("failed", "skipped")]
    row["failed"] = ",".join(r.stage for r in bad)
    for r in bad:
        if r.status == "failed":
            print(f"  {scenario}-{seed}: {r.stage} failed: {r.reason}", file=sys.stderr)
    sp = out / "scores.json"
    if sp.is_file():
        sc = json.loads(sp.read_text())
        for stage, vals in sc.items():
            if isinstance(vals, dict):
                for k, v in vals.items():
                    if not isinstance(v, dict):
                        row[f"{stage}.{k}"] = v
    return row


def _frac(s: pd.Series) -> str:
    s = s.dropna().astype(bool)
    return f"{int(s.sum())}/{len(s)}" if len(s) else "-"


def _med_max(s: pd.Series, scale: float = 1.0, fmt: str = "{:.1f}") -> str:
    s = pd.to_numeric(s, errors="coerce").dropna() * scale
    return f"{fmt.format(s.median())} / {fmt.format(s.max())}" if len(s) else "-"


def _both(a: pd.Series, b: pd.Series) -> pd.Series:
    """``a and b`` where both are known (robot sessions), NaN elsewhere."""
    known = a.notna() & b.notna()
    return (a.where(known, False).astype(bool) & b.where(known, False).astype(bool)).where(known)


def _col(df: pd.DataFrame, name: str) -> pd.Series:
    return df[name] if name in df else pd.Series([np.nan] * len(df), index=df.index)


def board(df: pd.DataFrame) -> pd.DataFrame:
    """One row per scenario and one overall: the scoreboard."""
    rows = []
    groups = [(sc, g) for sc, g in df.groupby("scenario", sort=False)] + [("all", df)]
    for sc, g in groups:
        c = lambda n, g=g: _col(g, n)  # noqa: E731
        extra = (c("grasp.spurious") + c("grasp.duplicate")).dropna()
        over = (c("grasp.tracks") - c("grasp.handles_in_view")).dropna()
        rows.append(
            {
                "scenario": sc,
                "n": len(g),
                "mAP mean (min)": f"{c('detection.mAP').mean():.2f} ({c('detection.mAP').min():.2f})",
                "target found": _frac(c("grasp.target_found")),
                "found/in view": f"{int(c('grasp.found').sum())}/{int(c('grasp.handles_in_view').sum())}",
                "spurious": int(c("grasp.spurious").fillna(0).sum()),
                "extra tracks max": int(extra.max()) if len(extra) else "-",
                "tracks - in view max": int(over.max()) if len(over) else "-",
                "grasp err cm med/max": _med_max(c("grasp.median_position_error_m"), 100),
                "target err cm med/max": _med_max(c("grasp.target_median_position_error_m"), 100),
                "target orient": _frac(c("grasp.target_orientation_correct")),
                "traj RMS mm med/max": _med_max(c("trajectory.rms_m"), 1000),
                "model": _frac(c("articulation.model_correct")),
                "axis deg med/max": _med_max(c("articulation.axis_error_deg"), 1, "{:.2f}"),
                "hinge mm med/max": _med_max(c("articulation.hinge_error_m"), 1000),
                "unlatch": _frac(
                    _both(c("unlatch.mechanism_correct"), c("unlatch.direction_correct"))
                ),
                "failed": int((g["failed"] != "").sum()),
            }
        )
    return pd.DataFrame(rows)


def pooled_ap(df: pd.DataFrame, work: Path, tag: str) -> pd.DataFrame:
    """Per-class VOC AP over the frames of all sessions of a scenario (and of all), the scores.json
    definition (IoU 0.5, truth under 30 % visible difficult, boxes at the pipeline's threshold)."""
    from doorlog.report.scores import detection_scores
    from doorlog.sim.truth import read_truth_boxes, truth_paths

    parts: dict[str, list[tuple[pd.DataFrame, pd.DataFrame]]] = {}
    for k, r in enumerate(df.itertuples()):
        name = f"{r.scenario}-{r.seed}"
        det = work / tag / name / "detections.parquet"
        if not det.is_file():
            continue
        shift = k * 10**12  # sessions share their start time: keep their frames apart
        d = pd.read_parquet(det).assign(stamp_ns=lambda x, s=shift: x.stamp_ns + s)
        b = read_truth_boxes(truth_paths(work / "logs" / f"{name}.mcap")["boxes"])
        parts.setdefault(r.scenario, []).append((d, b.assign(stamp_ns=b.stamp_ns + shift)))
    parts["all"] = [p for v in list(parts.values()) for p in v]
    rows = []
    for sc, ps in parts.items():
        if not ps:
            continue
        res = detection_scores(pd.concat([p[0] for p in ps]), pd.concat([p[1] for p in ps]))
        rows.append({"scenario": sc, "frames": res["n_images"], "mAP": round(res["mAP"], 3),
                     **{k: round(v, 3) for k, v in res["ap"].items()}})  # fmt: skip
    return pd.DataFrame(rows)


def main() -> None:
    from doorlog.report.report import markdown_table
    from doorlog.sim.scene import SCENARIOS

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated")
    ap.add_argument("--seeds", type=int, default=3, help="scene seeds per scenario")
    ap.add_argument("--first-seed", type=int, default=7100)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--fps", type=float, default=15.0)
    ap.add_argument("--config", type=Path, help="per-stage YAML (e.g. grasp: {boxes: truth})")
    ap.add_argument("--boxes", choices=("detections", "truth"), help="grasp.boxes override")
    ap.add_argument("--work", type=Path, default=Path("/tmp/doorlog_accuracy"))
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", type=Path, help="also write the per-session rows here")
    a = ap.parse_args()
    scen = [s for s in a.scenarios.split(",") if s]
    bad = [s for s in scen if s not in SCENARIOS]
    if bad:
        sys.exit(f"unknown scenario(s) {', '.join(bad)}; choose from {', '.join(SCENARIOS)}")
    tag = "_".join([a.config.stem if a.config else "default"] + ([a.boxes] if a.boxes else []))
    common = {
        "work": str(a.work),
        "tag": tag,
        "duration": a.duration,
        "fps": a.fps,
        "config": str(a.config) if a.config else None,
        "boxes": a.boxes,
    }
    jobs = [(s, a.first_seed + k, common) for s in scen for k in range(a.seeds)]
    rows = []
    t0 = time.perf_counter()
    if a.workers > 1:
        with ProcessPoolExecutor(a.workers) as ex:
            for r in ex.map(run_one, jobs):
                rows.append(r)
                print(f"  {r['scenario']}-{r['seed']}: {r['run_s']:.0f} s", file=sys.stderr)
    else:
        for j in jobs:
            rows.append(run_one(j))
            r = rows[-1]
            print(f"  {r['scenario']}-{r['seed']}: {r['run_s']:.0f} s", file=sys.stderr)
    df = pd.DataFrame(rows)
    if a.json:
        a.json.write_text(df.to_json(orient="records", indent=1))
    seeds = f"{a.first_seed}-{a.first_seed + a.seeds - 1}"
    print(f"# accuracy: {len(df)} sessions, scene seeds {seeds}, config {tag}, "
          f"{time.perf_counter() - t0:.0f} s")  # fmt: skip
    print(markdown_table(board(df)))
    print("\n# detector AP per class, frames pooled per scenario (scores.json definition)")
    print(markdown_table(pooled_ap(df, a.work, tag).astype(object).fillna("-")))


if __name__ == "__main__":
    main()
