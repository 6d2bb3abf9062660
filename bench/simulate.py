"""Benchmark of ``doorlog simulate``: RGB-D frames simulated per second, end to end.

Default: a 30 s room-door session at 15 fps, 640x480 (450 frames), written to a temporary MCAP
(target: under 60 s on a 2-core machine). ``--quick`` runs 6 s instead.

    .venv/bin/python bench/simulate.py [--scenario room-door] [--duration 30] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="room-door")
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--fps", type=float, default=15.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="6 s session")
    ap.add_argument("--compressed", action="store_true")
    ap.add_argument("--pointcloud", action="store_true")
    args = ap.parse_args()
    os.environ.setdefault("DOORLOG_QUIET", "1")

    import resource

    from doorlog.sim.simulate import SimOptions, simulate

    def cpu() -> float:
        a, b = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
        return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime

    duration = 6.0 if args.quick else args.duration
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.mcap"
        t0, c0 = time.perf_counter(), cpu()
        res = simulate(SimOptions(args.scenario, seed=args.seed, duration=duration, fps=args.fps,
                                  compressed=args.compressed, pointcloud=args.pointcloud),
                       None, out)  # fmt: skip
        wall = time.perf_counter() - t0
        cpu_s = cpu() - c0
        size = out.stat().st_size
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    fig = {
        "scenario": args.scenario, "duration_s": duration, "fps": args.fps,
        "frames": res.frames, "messages": res.messages, "wall_s": round(wall, 2),
        "frames_per_s": round(res.frames / wall, 2),
        "cpu_s": round(cpu_s, 1),
        "cpu_ms_per_frame": round(1000 * cpu_s / max(res.frames, 1), 1),
        "wait_for_frames_s": round(res.render_seconds, 2),
        "mcap_mb": round(size / 1e6, 1), "cpus": os.cpu_count(), "load_avg_1min": round(load, 2),
        "target_met": wall < 60.0 * duration / 30.0,
    }  # fmt: skip
    print(f"simulated {fig['frames']} RGB-D frames ({duration:g} s at {args.fps:g} fps, "
          f"{args.scenario}) in {wall:.1f} s: {fig['frames_per_s']} frames/s; CPU "
          f"{fig['cpu_ms_per_frame']} ms/frame; log {fig['mcap_mb']} MB; load {fig['load_avg_1min']}")  # fmt: skip
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
