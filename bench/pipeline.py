"""Pipeline throughput: `doorlog run` as a whole process on sessions of growing length, and batches.

1. The README main job (`doorlog run --out D`: the default session simulated, then the pipeline),
   wall time.
2. `doorlog run LOG --out D` on the default 30 s session (the one the main job simulated) and on
   longer sessions of the same scenario (`--durations`, seconds): wall time, peak RSS, the
   real-time factor (session seconds per wall second) and each stage's seconds. Detection runs on
   every frame. Linearity: the longest session's wall time against (its length / 30 s) times the
   30 s figure.
3. With ``--baseline REV``: steps 1 and 2 (30 s session only) with the code of git revision REV
   too, in this same run, alternating (``--repeats`` times each), each code's 30 s run on the
   session its own main job simulated, and every table of the two 30 s runs compared (timing
   columns aside).
4. ``doorlog batch`` over ``--logs`` simulated 30 s logs with 1 and 2 local workers and 2 Ray
   workers: logs per minute, the speed-up, and whether every executor gives identical tables.

Targets (issue "Throughput"): the 30 s session in at most 15 s, the main job in at most 40 s, the
5-minute session within 1.2x of 10x the 30 s figure and under 1 GB peak RSS, 2 workers at least
1.7x the throughput of 1.
Usage: ``.venv/bin/python bench/pipeline.py [--durations 30,120,300] [--logs 8] [--skip-batch]
[--only-batch] [--baseline REV] [--repeats N] [--work DIR]`` (a session already in ``--work`` is reused).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

from doorlog.schemas import TIMING_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = "cabinet-left"  # the default session's scenario and seed
BATCH_SCENARIOS = ["cabinet-left", "drawer", "cabinet-right", "refrigerator", "room-door",
                   "human-demo", "cabinet-left", "drawer"]  # fmt: skip


def timed(cmd: list[str], env: dict[str, str]) -> tuple[float, float, float, int]:
    """(wall seconds, CPU seconds (user + system, children included), peak RSS in MB, exit
    status) of one process."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    assert p.stderr is not None
    _, status, usage = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    err = p.stderr.read().decode(errors="replace")
    p.stderr.close()
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode:
        print(f"  exit {p.returncode}: {err.strip().splitlines()[-1:]}", flush=True)
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024, p.returncode


def doorlog(code: Path | None, *args: str | Path) -> tuple[list[str], dict[str, str]]:
    """The command line and environment of ``doorlog ARGS`` with this checkout's code, or the
    code exported to ``code``."""
    env = dict(os.environ, DOORLOG_QUIET="1")
    env.pop("OMP_NUM_THREADS", None)  # a single run may use every core
    if code is not None:
        env["PYTHONPATH"] = str(code)
    return [sys.executable, "-m", "doorlog", *map(str, args)], env


def stage_seconds(out: Path) -> dict[str, float]:
    res = {}
    for f in sorted((out / ".doorlog").glob("*.json")):
        rec = json.loads(f.read_text())
        if "seconds" in rec:
            res[f.stem] = rec["seconds"]
    return res


def _clean(obj):
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items() if k not in TIMING_COLUMNS}
    if isinstance(obj, list):
        return [_clean(v) for v in obj]
    return obj


def differences(a: Path, b: Path) -> list[str]:
    """Output files of run folder ``a`` that differ in ``b``: every Parquet table (timing columns
    aside) and JSON file (timing keys, and the log's path in ``info.json``, aside); the recording
    and plots are not compared."""
    bad = []
    for pa in sorted(a.iterdir()):
        pb = b / pa.name
        if pa.suffix not in (".parquet", ".json") or pa.name.startswith("session."):
            continue
        if not pb.exists():
            bad.append(f"{pa.name} missing")
        elif pa.suffix == ".json":
            x, y = (_clean(json.loads(p.read_text())) for p in (pa, pb))
            if pa.name == "info.json":  # each code read the session its own main job wrote
                x, y = ({k: v for k, v in d.items() if k != "path"} for d in (x, y))
            if x != y:
                bad.append(pa.name)
        else:
            x, y = (pd.read_parquet(p) for p in (pa, pb))
            x, y = (d.drop(columns=[c for c in TIMING_COLUMNS if c in d]) for d in (x, y))
            try:
                pd.testing.assert_frame_equal(x, y, check_exact=True)
            except AssertionError:
                bad.append(pa.name)
    return bad


def single(code: Path | None, log: Path, out: Path, duration: float, label: str) -> float:
    cmd, env = doorlog(code, "run", log, "--out", out)
    wall, cpu, rss, rc = timed(cmd, env)
    stages = stage_seconds(out)
    print(
        f"{label}: {duration:.0f} s session in {wall:.1f} s wall ({cpu:.1f} s CPU), "
        f"peak RSS {rss:.0f} MB, real-time factor {duration / wall:.2f}x (exit {rc})",
        flush=True,
    )
    print("  " + ", ".join(f"{k} {v:.2f}" for k, v in stages.items()), flush=True)
    return wall


def export(rev: str, work: Path) -> Path:
    """The code of git revision ``rev`` in a folder (or ``rev`` itself if it is one)."""
    if Path(rev).is_dir():
        return Path(rev).resolve()
    code = work / f"code-{rev}"
    code.mkdir()
    tar = subprocess.run(["git", "archive", rev], cwd=ROOT, check=True, capture_output=True)
    subprocess.run(["tar", "-x", "-C", str(code)], input=tar.stdout, check=True)
    return code


def batch(work: Path, n: int) -> None:
    os.environ["OMP_NUM_THREADS"] = "1"  # one thread per worker
    from doorlog.pipeline.batch import run_batch
    from doorlog.sim.simulate import SimOptions, simulate

    logs_dir = work / "batch-logs"
    logs_dir.mkdir()
    for i in range(n):
        scenario = BATCH_SCENARIOS[i % len(BATCH_SCENARIOS)]
        simulate(SimOptions(scenario, seed=i), out=logs_dir / f"log{i:02d}.mcap")
    print(f"simulated {n} logs of 30 s for the batch (not timed)", flush=True)
    times = {}
    for name, executor, workers in [("local x1", "local", 1), ("local x2", "local", 2),
                                    ("ray x2", "ray", 2)]:  # fmt: skip
        out = work / f"batch-{executor}-{workers}"
        t0, c0 = time.perf_counter(), _cpu()
        summary = run_batch([logs_dir], out, executor=executor, workers=workers)
        times[name], cpu = time.perf_counter() - t0, _cpu() - c0
        ok = int((summary[summary.stage == "(log)"].status == "ok").sum())
        used = ("" if executor == "ray" else  # Ray's workers are not this process's children
                f", {cpu:.0f} CPU s = {cpu / n:.1f} per log, {cpu / times[name]:.2f} cores busy")  # fmt: skip
        print(f"batch {name}: {times[name]:.1f} s for {n} logs "
              f"({n / times[name] * 60:.1f} logs/min, {ok} ok{used})", flush=True)  # fmt: skip
    print(f"speed-up 2 local workers vs 1: {times['local x1'] / times['local x2']:.2f}x, "
          f"Ray x2 vs local x1: {times['local x1'] / times['ray x2']:.2f}x (target >= 1.7x)")  # fmt: skip
    for other in ("local-2", "ray-2"):
        bad = [p.name for p in sorted((work / "batch-local-1" / "datasets").iterdir())
               if not _same_dataset(p, work / f"batch-{other}" / "datasets" / p.name)]  # fmt: skip
        print(f"batch {other} tables identical to local x1: {not bad} {bad or ''}")


def _median(ws: list[float]) -> float:
    return sorted(ws)[len(ws) // 2]


def _spread(ws: list[float]) -> str:
    return f"over {len(ws)} runs: median {_median(ws):.1f} s, [{min(ws):.1f}, {max(ws):.1f}]"


def _cpu() -> float:
    """CPU seconds (user + system) of this process and its finished children."""
    import resource

    a, b = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def _same_dataset(a: Path, b: Path) -> bool:
    x, y = (pd.read_parquet(p) for p in (a, b))
    x, y = (d.drop(columns=[c for c in TIMING_COLUMNS if c in d]) for d in (x, y))
    key = list(x.columns[:2]) + ["log_id"]
    x, y = (d.astype({"log_id": str}).sort_values(key).reset_index(drop=True) for d in (x, y))
    try:
        pd.testing.assert_frame_equal(x, y)
    except AssertionError:
        return False
    return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", default="30,120,300", help="session lengths, seconds")
    ap.add_argument("--logs", type=int, default=8, help="logs in the batch")
    ap.add_argument("--skip-batch", action="store_true")
    ap.add_argument("--only-batch", action="store_true", help="the batch part alone")
    ap.add_argument("--baseline", help="git revision (or a folder of exported code) to time too")
    ap.add_argument("--repeats", type=int, default=1, help="runs of the 30 s session per code")
    ap.add_argument("--work", type=Path, help="working folder (default: a temporary one)")
    args = ap.parse_args()
    durations = [float(d) for d in args.durations.split(",")]
    work = args.work or Path(tempfile.mkdtemp(prefix="doorlog-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()}", flush=True)
    from doorlog.detect.export import predictor_for

    predictor_for(None)  # the ONNX export of the shipped model is cached once per machine
    try:
        if args.only_batch:
            batch(work, args.logs)
            return
        codes: dict[str, Path | None] = {"head": None}
        base = Path(args.baseline).name if args.baseline else ""
        if args.baseline:
            codes = {base: export(args.baseline, work), **codes}
        walls: dict[tuple[str, float], float] = {}  # the median of the repeats
        seen: dict[tuple[str, float], list[float]] = {}
        mains: dict[str, list[float]] = {}
        for _ in range(args.repeats):
            for label, code in codes.items():  # alternating, so both see the same load
                shutil.rmtree(work / f"main-{label}", ignore_errors=True)
                cmd, env = doorlog(code, "run", "--out", work / f"main-{label}")
                wall, cpu, rss, rc = timed(cmd, env)
                mains.setdefault(label, []).append(wall)
                print(f"{label}: README main job (simulation included) {wall:.1f} s wall "
                      f"({cpu:.1f} s CPU), peak RSS {rss:.0f} MB (exit {rc})", flush=True)  # fmt: skip
        for label, ws in mains.items():
            if len(ws) > 1:
                print(f"{label}: README main job {_spread(ws)}")
        for d in durations:
            if d != 30:
                log = work / f"session-{d:.0f}s.mcap"
                if log.is_file():
                    print(f"a {d:.0f} s session from an earlier run: {log}", flush=True)
                else:
                    cmd, env = doorlog(None, "simulate", "--scenario", SCENARIO, "--duration", d,
                                       "--out", log)  # fmt: skip
                    t_sim = timed(cmd, env)[0]
                    print(f"simulated a {d:.0f} s session in {t_sim:.1f} s", flush=True)
            for _ in range(args.repeats if d == 30 else 1):
                for label, code in codes.items():  # alternating, so both see the same load
                    if code is not None and d != 30:
                        continue
                    out = work / f"run-{label}-{d:.0f}"
                    shutil.rmtree(out, ignore_errors=True)
                    if d == 30:  # each code on the session its own main job wrote
                        log = work / f"main-{label}" / "session.mcap"
                    seen.setdefault((label, d), []).append(single(code, log, out, d, label))
            for (label, dd), ws in seen.items():
                walls[label, dd] = _median(ws)
                if dd == d and len(ws) > 1:
                    print(f"{label}: {d:.0f} s session {_spread(ws)}")
            if d == 30 and base:
                bad = differences(work / f"run-{base}-30", work / "run-head-30")
                print(f"tables of {base} and head equal: {not bad} {bad or ''}")
                print(f"speed-up head vs {base}: "
                      f"{walls[base, 30] / walls['head', 30]:.2f}x", flush=True)  # fmt: skip
        longest = max(durations)
        if 30 in durations and longest > 30:
            ratio = walls["head", longest] / (longest / 30 * walls["head", 30])
            print(f"linearity: {longest:.0f} s session {walls['head', longest]:.1f} s = "
                  f"{ratio:.2f} x ({longest / 30:.0f} x the 30 s figure) (target <= 1.2)")  # fmt: skip
        if not args.skip_batch:
            batch(work, args.logs)
        print(f"load average at the end {os.getloadavg()}")
    finally:
        if args.work is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
