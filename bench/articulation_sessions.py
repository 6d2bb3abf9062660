"""Articulation on simulated robot sessions: the pipeline's fit scored against the truth.

For each robot scenario of ``doorlog.sim.scene.SCENARIOS`` (the ``human-demo*`` ones are left
out) and each scene seed, a session is simulated into a temporary folder, the pipeline is run
up to and including ``articulation`` (ingest, detect, grasp, unlatch, trajectories,
articulation; grasp uses the detector's boxes, as the default pipeline does) and
``articulation.json`` is scored against the target door of the truth doors table with
``doorlog.report.scores.articulation_scores``.

Run: ``.venv/bin/python bench/articulation_sessions.py [--scenarios drawer,room-door]
[--scene-seeds 101,102,103] [--articulation-config configs/articulation.yaml] [--json out.json]``.
Progress goes to stderr, the tables to stdout.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from doorlog.articulation.config import load_config
from doorlog.config import load_yaml
from doorlog.outputs import ArticulationResult
from doorlog.pipeline import load_pipeline, run_pipeline
from doorlog.pipeline.engine import Pipeline
from doorlog.report.scores import articulation_scores
from doorlog.sim.scene import SCENARIOS
from doorlog.sim.simulate import SimOptions, simulate
from doorlog.sim.truth import truth_paths

STAGES = {"ingest", "detect", "grasp", "unlatch", "trajectories", "articulation"}
ROBOT_SCENARIOS = tuple(s for s in SCENARIOS if not s.startswith("human-demo"))


def build_pipeline(args: argparse.Namespace) -> Pipeline:
    """The pipeline cut after ``articulation``, with the configuration overrides applied."""
    p = load_pipeline(args.pipeline, load_yaml(args.config))
    stages = tuple(s for s in p.stages if s.spec.name in STAGES)
    if args.articulation_config is not None:
        cfg = load_config(args.articulation_config)
        stages = tuple(
            dataclasses.replace(s, params=dataclasses.replace(s.params, config=cfg))
            if s.spec.name == "articulation"
            else s
            for s in stages
        )
    return Pipeline(p.name, stages, p.log_config)


def run_session(
    scenario: str, scene_seed: int, pipe: Pipeline, args: argparse.Namespace, root: Path
) -> dict[str, Any]:
    """Simulate one session, run the cut pipeline and score its articulation."""
    seed = scene_seed if args.session_seed is None else args.session_seed
    log = root / f"{scenario}-{scene_seed}.mcap"
    out = root / f"{scenario}-{scene_seed}"
    t0 = time.perf_counter()
    sim = simulate(
        SimOptions(
            scenario,
            seed=seed,
            scene_seed=scene_seed,
            duration=args.duration,
            fps=args.fps,
            width=args.width,
            height=args.height,
        ),
        out=log,
    )
    t_sim = time.perf_counter() - t0
    res = run_pipeline(pipe, log, out)
    t_run = time.perf_counter() - t0 - t_sim
    doors = pd.read_parquet(truth_paths(log)["doors"])
    door = doors[doors.is_target].iloc[0]
    row: dict[str, Any] = {
        "scenario": scenario,
        "scene_seed": scene_seed,
        "session_seed": seed,
        "target": sim.target,
        "true_model": str(door.joint),
        "model": "none",
        "posterior": None,
        "status": "",
        "n": 0,
        "model_correct": False,
        "sim_s": t_sim,
        "pipeline_s": t_run,
    }
    failed = [
        f"{r.stage}: {r.status} {r.reason}".strip()
        for r in res.records
        if r.status not in ("done", "cached")
    ]
    art = ArticulationResult.load_or_none(out)
    if art is None:
        row["status"] = "; ".join(failed) or "no articulation.json"
        return row
    row.update(
        model=art.model,
        posterior=art.posterior.get(art.model),
        status=art.status,
        n=art.n,
    )
    row.update(articulation_scores(art, door))
    if failed:
        row["failed"] = failed
    return row


def _f(v: Any, fmt: str) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def print_rows(rows: list[dict[str, Any]]) -> None:
    print(
        f"{'scenario':14s} {'seed':>5s} {'target':14s} {'true':>9s} {'fitted':>9s} {'post':>6s} "
        f"{'axis deg':>8s} {'radius m':>8s} {'hinge m':>8s} {'n':>5s}  status"
    )
    for r in rows:
        print(
            f"{r['scenario']:14s} {r['scene_seed']:5d} {r['target']:14s} {r['true_model']:>9s} "
            f"{r['model']:>9s} {_f(r['posterior'], '6.3f'):>6s} "
            f"{_f(r.get('axis_error_deg'), '8.2f'):>8s} {_f(r.get('radius_error_m'), '8.4f'):>8s} "
            f"{_f(r.get('hinge_error_m'), '8.4f'):>8s} {r['n']:5d}  {r['status']}"
        )


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Model right count; median/max axis and hinge errors over the right fits."""
    right = [r for r in rows if r.get("model_correct")]
    out: dict[str, Any] = {"model_right": len(right), "sessions": len(rows)}
    print(f"\nmodel right: {len(right)}/{len(rows)}")
    print(f"{'error (right fits)':32s} {'median':>8s} {'max':>8s}   n")
    for label, key in (
        ("revolute", "axis_error_deg"),
        ("prismatic", "axis_error_deg"),
        ("revolute", "radius_error_m"),
        ("revolute", "hinge_error_m"),
    ):
        vals = [float(r[key]) for r in right if r["true_model"] == label and key in r]
        name = f"{label} {key}"
        if vals:
            med, mx = float(np.median(vals)), float(max(vals))
            out[f"{label}_{key}"] = {"median": med, "max": mx, "n": len(vals)}
            print(f"{name:32s} {med:8.4f} {mx:8.4f} {len(vals):3d}")
        else:
            print(f"{name:32s} {'-':>8s} {'-':>8s}   0")
    secs = [r["sim_s"] + r["pipeline_s"] for r in rows]
    if secs:
        out["session_s"] = {"median": float(np.median(secs)), "max": float(max(secs))}
        print(f"session time: median {np.median(secs):.1f} s, max {max(secs):.1f} s")
    return out


def _csv_ints(text: str) -> list[int]:
    return [int(v) for v in text.split(",") if v.strip()]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        description="Score the pipeline's articulation stage on simulated robot sessions."
    )
    ap.add_argument(
        "--scenarios",
        default=",".join(ROBOT_SCENARIOS),
        help=f"Comma-separated scenarios (default: {','.join(ROBOT_SCENARIOS)}).",
    )
    ap.add_argument("--scene-seeds", default="101,102,103", help="Comma-separated scene seeds.")
    ap.add_argument(
        "--session-seed",
        type=int,
        help="Session seed (robot start, noise, target choice); default: the scene seed.",
    )
    ap.add_argument("--width", type=int, default=320, help="Image width (320).")
    ap.add_argument("--height", type=int, default=240, help="Image height (240).")
    ap.add_argument("--fps", type=float, default=5.0, help="RGB-D frame rate (5).")
    ap.add_argument("--duration", type=float, help="Session seconds (default: the simulator's).")
    ap.add_argument("--pipeline", default="default", help="Pipeline name or YAML (default).")
    ap.add_argument("--config", type=Path, help="YAML of per-stage parameters, keyed by stage.")
    ap.add_argument(
        "--articulation-config", type=Path, help="YAML of ArticulationConfig overrides."
    )
    ap.add_argument("--keep", type=Path, help="Keep logs and outputs in this folder.")
    ap.add_argument("--json", type=Path, help="Also write the results to this JSON file.")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    scenarios = [s for s in args.scenarios.split(",") if s.strip()]
    bad = [s for s in scenarios if s not in SCENARIOS]
    if bad:
        print(f"unknown scenario(s) {', '.join(bad)} (choose from {', '.join(SCENARIOS)})")
        return 2
    seeds = _csv_ints(args.scene_seeds)
    pipe = build_pipeline(args)
    jobs = [(s, seed) for s in scenarios for seed in seeds]
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    root = Path(tempfile.mkdtemp(prefix="artsessions-")) if args.keep is None else args.keep
    root.mkdir(parents=True, exist_ok=True)
    try:
        for i, (scenario, seed) in enumerate(jobs, 1):
            print(f"[{i}/{len(jobs)}] {scenario} scene seed {seed} ...", file=sys.stderr)
            row = run_session(scenario, seed, pipe, args, root)
            rows.append(row)
            print(
                f"[{i}/{len(jobs)}] {scenario} {seed}: {row['true_model']} -> {row['model']} "
                f"(sim {row['sim_s']:.1f} s, pipeline {row['pipeline_s']:.1f} s)",
                file=sys.stderr,
            )
    finally:
        if args.keep is None:
            shutil.rmtree(root, ignore_errors=True)
    print_rows(rows)
    summary = summarize(rows)
    wall = time.perf_counter() - t0
    print(f"total {wall:.1f} s")
    if args.json:
        result = {"rows": rows, "summary": summary, "seconds": wall, "args": vars(args)}
        args.json.write_text(json.dumps(result, indent=1, default=str))
        print(f"wrote {args.json}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
