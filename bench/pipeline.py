"""Pipeline speed: `doorlog run` on a simulated 30 s, 15 fps session, and batches of 8 logs.

1. simulates the sessions (not timed), 2. times the default pipeline on one log (detection on
every frame unless the config's stride says otherwise), 3. times `doorlog batch` over N logs with
1 and 2 local workers (one thread each) and with the Ray executor, and checks that every
executor and worker count gives identical tables. Targets: the single run under 60 s;
2 workers at least 1.6x the throughput of 1.
Usage: ``.venv/bin/python bench/pipeline.py [--duration 30] [--fps 15] [--logs 8] [--skip-batch]``
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import pandas as pd

os.environ.setdefault("OMP_NUM_THREADS", "1")


def simulate(out: Path, n: int, duration: float, fps: float) -> list[Path]:
    from doorlog.sim.simulate import SimOptions, simulate

    scenarios = [
        "cabinet-left",
        "drawer",
        "cabinet-right",
        "refrigerator",
        "room-door",
        "human-demo",
        "cabinet-left",
        "drawer",
    ]
    paths = []
    for i in range(n):
        p = out / f"log{i:02d}.mcap"
        t0 = time.perf_counter()
        simulate(
            SimOptions(scenarios[i % len(scenarios)], seed=i, duration=duration, fps=fps), out=p
        )
        print(
            f"  simulated {p.name} ({scenarios[i % len(scenarios)]}) in {time.perf_counter() - t0:.1f} s",
            flush=True,
        )
        paths.append(p)
    return paths


TIMING_COLUMNS = ("ik_ms", "planning_s", "planned_planning_s", "seconds")


def tables(out: Path) -> dict[str, pd.DataFrame]:
    """Every gathered table, sorted, without the columns that measure time."""
    res = {}
    for d in sorted((out / "datasets").iterdir()):
        df = pd.read_parquet(d)
        df = df.drop(columns=[c for c in TIMING_COLUMNS if c in df.columns])
        df["log_id"] = df["log_id"].astype(str)
        res[d.name] = df.sort_values(list(df.columns[:2]) + ["log_id"]).reset_index(drop=True)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--fps", type=float, default=15.0)
    ap.add_argument("--logs", type=int, default=8)
    ap.add_argument("--skip-batch", action="store_true")
    ap.add_argument(
        "--detect-stride", type=int, default=1, help="detect on every n-th frame (1: all)"
    )
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    from doorlog.pipeline import load_pipeline, run_pipeline
    from doorlog.pipeline.batch import run_batch

    work = Path(tempfile.mkdtemp(prefix="doorlog-bench-"))
    try:
        logs_dir = work / "logs"
        logs_dir.mkdir()
        print(
            f"simulating {1 if args.skip_batch else args.logs} session(s) of {args.duration:.0f} s at {args.fps:.0f} fps (not timed)"
        )
        logs = simulate(logs_dir, 1 if args.skip_batch else args.logs, args.duration, args.fps)
        from doorlog.detect.infer import default_weights

        # the same model for every run, even if the shipped one changes
        weights = work / "weights.pt"
        shutil.copy(default_weights(), weights)
        overrides = {"detect": {"stride": args.detect_stride, "weights": str(weights)}}

        pipe = load_pipeline("default", overrides)
        print(f"detection on every {args.detect_stride}. frame")
        t0 = time.perf_counter()
        res = run_pipeline(pipe, logs[0], work / "single")
        wall = time.perf_counter() - t0
        print(
            f"single run: {wall:.1f} s for a {args.duration:.0f} s session (target < 60 s; faster than real time: {wall < args.duration})"
        )
        for r in res.records:
            print(f"  {r.stage:<14} {r.status:<7} {r.seconds:6.2f} s {r.reason}")
        if args.skip_batch:
            return
        times = {}
        for name, executor, workers in [
            ("local x1", "local", 1),
            ("local x2", "local", 2),
            ("ray x2", "ray", 2),
        ]:
            out = work / f"batch-{executor}-{workers}"
            t0 = time.perf_counter()
            summary = run_batch(
                [logs_dir], out, overrides=overrides, executor=executor, workers=workers
            )
            times[name] = time.perf_counter() - t0
            ok = int((summary[summary.stage == "(log)"].status == "ok").sum())
            print(
                f"batch {name}: {times[name]:.1f} s for {len(logs)} logs ({len(logs) / times[name] * 60:.1f} logs/min, {ok} ok)",
                flush=True,
            )
        print(
            f"speed-up 2 local workers vs 1: {times['local x1'] / times['local x2']:.2f}x (target >= 1.6x)"
        )
        ref = tables(work / "batch-local-1")
        for other in ("batch-local-2", "batch-ray-2"):
            got = tables(work / other)
            same = got.keys() == ref.keys()
            for k in ref:
                try:
                    pd.testing.assert_frame_equal(got[k], ref[k])
                except AssertionError:
                    same = False
                    print(f"  {other}: table {k} differs")
            print(f"{other} results identical to local x1: {same}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
