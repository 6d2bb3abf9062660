"""Kill `doorlog run` at random moments, resume it, and check the results equal a clean run's.

1. simulates a short session (not timed) and runs the default pipeline on it once, cleanly;
2. ``--kills`` times: starts ``doorlog run`` in a subprocess (even rounds into a new folder, odd
   rounds with ``--force`` into the folder of the previous round, so old and new results mix),
   sends SIGKILL or SIGINT (at random) after a random delay within the clean run's wall time, then
   runs the plain command again and compares every Parquet table (timing columns aside) and JSON
   result with the clean run's, checks that no temporary file is left, and that a further run is
   all cached.
Prints one line per round and a summary.
Usage: ``.venv/bin/python bench/kill_resume.py [--kills 20] [--duration 6] [--seed 0]
[--scenario S] [--scene-seed K]``
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

from doorlog.schemas import TIMING_COLUMNS

JSONS = ("info.json", "articulation.json", "trajectory_summary.json")


def doorlog(*args: str, **kw) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "doorlog", *map(str, args)]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, **kw)  # fmt: skip


def finish(*args: str) -> tuple[int, str]:
    p = doorlog(*args)
    _, err = p.communicate(timeout=900)
    return p.returncode, err


def results(out: Path) -> dict[str, object]:
    res: dict[str, object] = {}
    for f in sorted(out.glob("*.parquet")):
        df = pd.read_parquet(f)
        res[f.name] = df.drop(columns=[c for c in TIMING_COLUMNS if c in df.columns])
    for name in JSONS:
        if (out / name).is_file():
            res[name] = json.loads((out / name).read_text())
    return res


def differences(got: dict, want: dict) -> list[str]:
    bad = sorted(set(got) ^ set(want))
    for k in set(got) & set(want):
        if isinstance(want[k], pd.DataFrame):
            try:
                pd.testing.assert_frame_equal(got[k], want[k])
            except AssertionError:
                bad.append(k)
        elif got[k] != want[k]:
            bad.append(k)
    return bad


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--scenario", default="cabinet-left")
    ap.add_argument("--seed", type=int, default=0, help="seed of the kill times and signals")
    ap.add_argument("--scene-seed", type=int, default=1, help="the simulated scene")
    args = ap.parse_args()
    rng = random.Random(args.seed)
    work = Path(tempfile.mkdtemp(prefix="doorlog-kill-"))
    try:
        from doorlog.sim.simulate import SimOptions, simulate

        log = work / "session.mcap"
        simulate(
            SimOptions(args.scenario, seed=1, scene_seed=args.scene_seed, duration=args.duration),
            out=log,
        )
        t0 = time.perf_counter()
        rc, err = finish("run", log, "--out", work / "clean")
        wall = time.perf_counter() - t0
        if rc != 0:
            sys.exit(f"clean run failed: {err[-2000:]}")
        want = results(work / "clean")
        print(
            f"{args.scenario}, {args.duration:.0f} s session: clean run {wall:.1f} s, {len(want)} results compared"
        )
        ok = 0
        out = work / "r0"
        for i in range(args.kills):
            fresh = i % 2 == 0
            if fresh:
                out = work / f"r{i}"
            sig = rng.choice([signal.SIGKILL, signal.SIGINT])
            delay = rng.uniform(0.0, wall)
            p = doorlog("run", log, "--out", out, *([] if fresh else ["--force"]))
            time.sleep(delay)
            finished_first = p.poll() is not None
            if not finished_first:
                os.killpg(p.pid, sig)
            p.communicate(timeout=120)
            rc, err = finish("run", log, "--out", out)
            got = results(out)
            diff = differences(got, want) if rc == 0 else ["(resume failed)"]
            tmp = [str(f.relative_to(out)) for f in out.rglob("*.tmp")]
            rc2, err2 = finish("run", log, "--out", out)
            lines = [ln.split() for ln in err2.splitlines() if ln.startswith("  ")]
            all_cached = rc2 == 0 and all(ln[1] == "cached" for ln in lines)
            good = not diff and not tmp and all_cached
            ok += good
            what = (
                "finished before the signal"
                if finished_first
                else f"{signal.Signals(sig).name} at {delay:5.2f} s"
            )
            print(f"round {i + 1:2d} ({'new folder' if fresh else '--force, used folder'}): {what}: "
                  f"{'equal' if not diff else 'DIFFERS ' + ','.join(diff)}; temporaries {len(tmp)}; "
                  f"then all cached: {all_cached}", flush=True)  # fmt: skip
        print(
            f"{ok} of {args.kills} rounds gave results equal to the clean run, no temporaries, then all cached"
        )
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
