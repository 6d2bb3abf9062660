"""Articulation benchmark: ms per fit (all three models) and the 1000-trajectory merge.

Run: ``.venv/bin/python bench/articulation.py [--repeats 20] [--json]``. Single-threaded numpy
is recommended for stable figures (``OMP_NUM_THREADS=1``, set below when unset). Targets (issue
6): under 20 ms per fit at 500 observations; under 2 s to merge a new trajectory against 1000
stored ones. Issue 18: the semantic map's association of a batch of 1000 logs under 1 s; the
prior store built from 1000 trajectories by Algorithm 6.2 (``PriorStore.add``). Also timed: the
hinged door's refinement on the hand's orientations (``hand_turn.refine_selection``, the
pipeline's robot sessions only), against ``fit_all`` on the same arcs.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from doorlog.articulation import simulate as sim  # noqa: E402
from doorlog.articulation.config import ArticulationConfig  # noqa: E402
from doorlog.articulation.hand_turn import refine_selection  # noqa: E402
from doorlog.articulation.prior import PriorEntry, PriorStore  # noqa: E402
from doorlog.articulation.select import default_steps, fit_all, incremental  # noqa: E402


def bench_fit(n: int, repeats: int, cfg: ArticulationConfig) -> dict[str, float]:
    """Median and 90th-percentile wall ms (and median CPU ms) of ``fit_all`` on an arc and a
    line with 10 % outliers (CPU time is less disturbed by other processes on a shared machine)."""
    rng = np.random.default_rng(n)
    out: dict[str, float] = {}
    for kind in ("revolute", "prismatic"):
        times, cpu = [], []
        for i in range(repeats):
            if kind == "revolute":
                pts = sim.revolute(n, 0.6, 1.4, 0.005, 0.1, rng=rng).positions
            else:
                pts = sim.prismatic(n, 0.4, 0.005, 0.1, rng=rng).positions
            t0, c0 = time.perf_counter(), time.process_time()
            fit_all(pts, cfg, rng=np.random.default_rng(i))
            times.append((time.perf_counter() - t0) * 1e3)
            cpu.append((time.process_time() - c0) * 1e3)
        out[f"{kind}_median_ms"] = float(np.median(times))
        out[f"{kind}_p90_ms"] = float(np.percentile(times, 90))
        out[f"{kind}_cpu_median_ms"] = float(np.median(cpu))
    return out


def bench_turn(n: int, repeats: int, cfg: ArticulationConfig) -> dict[str, float]:
    """Median wall ms of ``fit_all`` and of ``refine_selection`` after it, on arcs whose
    orientations turn with the door (0.1 deg noise), 5 % outliers."""
    rng = np.random.default_rng(n + 1)
    fit_ms, turn_ms, refined = [], [], 0
    for i in range(repeats):
        arc = sim.revolute(n, 0.7, 1.2, 0.004, 0.05, orientation_noise=0.002, rng=rng)
        t0 = time.perf_counter()
        sel = fit_all(arc.positions, cfg, rng=np.random.default_rng(i))
        t1 = time.perf_counter()
        sel = refine_selection(sel, arc.positions, arc.orientations, cfg)
        t2 = time.perf_counter()
        fit_ms.append((t1 - t0) * 1e3)
        turn_ms.append((t2 - t1) * 1e3)
        refined += bool(sel.refined)
    return {
        "fit_median_ms": float(np.median(fit_ms)),
        "turn_median_ms": float(np.median(turn_ms)),
        "turn_p90_ms": float(np.percentile(turn_ms, 90)),
        "refined_share": refined / repeats,
    }


def bench_incremental(n: int, cfg: ArticulationConfig) -> dict[str, float]:
    """Incremental selection over ~20 prefixes of an n-observation door vs fresh fits."""
    pts = sim.door_in_handle_frame(n, 0.6, 1.5, 0.005, rng=np.random.default_rng(1)).positions
    steps = default_steps(n, cfg.incremental_min_n)
    t0 = time.perf_counter()
    incremental(pts, steps, cfg)
    inc = time.perf_counter() - t0
    t0 = time.perf_counter()
    for k in steps:
        fit_all(pts[:k], cfg)
    fresh = time.perf_counter() - t0
    return {"steps": float(len(steps)), "incremental_ms": inc * 1e3, "fresh_ms": fresh * 1e3}


def make_store(size: int, cfg: ArticulationConfig, n_obs: int = 60) -> PriorStore:
    """``size`` distinct stored trajectories of class ``door`` (doors and drawers)."""
    rng = np.random.default_rng(42)
    store = PriorStore(cfg)
    for i in range(size):
        if i % 3 == 2:
            pts = sim.drawer_in_handle_frame(
                n_obs, rng.uniform(0.2, 0.6), 0.004, rng, tilt_deg=rng.uniform(-60, 60)
            ).positions
        else:
            pts = sim.door_in_handle_frame(
                n_obs, rng.uniform(0.3, 1.2), rng.uniform(0.8, 1.6), 0.004, bool(i % 2), rng
            ).positions
        sel = fit_all(pts, store.cfg, rng=rng, iterations=40)  # the fits the store merges
        store.entries["door"].append(PriorEntry.from_selection(i, "door", pts, sel, [f"t{i}"]))
    store._next_id = size
    return store


def bench_merge(store: PriorStore, cfg: ArticulationConfig, repeats: int = 5) -> dict[str, float]:
    """Seconds for Algorithm 6.2 (evaluate + add) of a new 100-observation door."""
    rng = np.random.default_rng(7)
    times, cpu, refits, merged = [], [], [], []
    for _ in range(repeats):
        new = sim.door_in_handle_frame(100, rng.uniform(0.3, 1.2), 1.2, 0.004, True, rng).positions
        t0, c0 = time.perf_counter(), time.process_time()
        res = store.evaluate(new, "door", rng=np.random.default_rng(0))
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        refits.append(res.refits)
        merged.append(res.merged)
    return {
        "stored": float(len(store.entries["door"])),
        "merge_median_s": float(np.median(times)),
        "merge_max_s": float(np.max(times)),
        "merge_cpu_median_s": float(np.median(cpu)),
        "joint_refits": float(np.mean(refits)),
        "merged_fraction": float(np.mean(merged)),
    }


def make_signatures(size: int, rng: np.random.Generator) -> list:
    """``size`` door signatures of simulated scenes' doors (truth), with observation noise."""
    from dataclasses import replace

    from doorlog.sim.scene import build_scene
    from doorlog.sim.truth import door_signature, door_table

    sigs = []
    seed = 700_000
    while len(sigs) < size:
        for d in door_table(build_scene(seed), "", False).itertuples():
            sig = door_signature(d)
            sigs.append(replace(sig, handle=sig.handle + rng.normal(0, 0.005, 3)))
        seed += 1
    return sigs[:size]


def bench_map_lookup(size: int, cfg: ArticulationConfig) -> dict[str, float]:
    """A batch of ``size`` logs associated against a map of ``size`` doors: seconds for all
    lookups (``SemanticMap.associate``), and for the same lookups interleaved with adding each
    door (the batch's pattern: the signature table is rebuilt after every add)."""
    from doorlog.articulation.semantic_map import DoorRecord, SemanticMap

    rng = np.random.default_rng(11)
    stored, queries = make_signatures(size, rng), make_signatures(size, rng)
    smap = SemanticMap(cfg)
    traj = np.zeros((2, 3))
    for i, s in enumerate(stored):
        smap.doors[f"d{i}"] = DoorRecord(f"d{i}", s.door_class, s.handle, None, s.model, 1.0, {},
                                         traj, signature=s)  # fmt: skip
    smap._table = None
    t0 = time.perf_counter()
    found = sum(smap.associate(q)[0] is not None for q in queries)
    lookup_s = time.perf_counter() - t0
    grow = SemanticMap(cfg)
    t0 = time.perf_counter()
    for i, q in enumerate(queries):
        grow.associate(q)
        grow.doors[f"d{i}"] = DoorRecord(f"d{i}", q.door_class, q.handle, None, q.model, 1.0, {},
                                         traj, signature=q)  # fmt: skip
        grow._table = None  # what ``add`` does
    batch_s = time.perf_counter() - t0
    return {"doors": float(size), "lookup_s": lookup_s, "batch_s": batch_s,
            "matched": float(found)}  # fmt: skip


def bench_store_build(size: int, cfg: ArticulationConfig, n_obs: int = 60) -> dict[str, float]:
    """Algorithm 6.2 over ``size`` trajectories (``PriorStore.add``: own fit, pruning, joint
    refits), the way a batch builds its store."""
    rng = np.random.default_rng(13)
    trajs = []
    for i in range(size):
        if i % 3 == 2:
            tilt = rng.uniform(-60, 60)
            pts = sim.drawer_in_handle_frame(
                n_obs, rng.uniform(0.2, 0.6), 0.004, rng, tilt_deg=tilt
            )
        else:
            radius, angle = rng.uniform(0.3, 1.2), rng.uniform(0.8, 1.6)
            pts = sim.door_in_handle_frame(n_obs, radius, angle, 0.004, bool(i % 2), rng)
        trajs.append(pts.positions)
    store = PriorStore(cfg)
    t0 = time.perf_counter()
    merged = sum(store.add(p, "door", source=f"t{i}").merged for i, p in enumerate(trajs))
    return {"trajectories": float(size), "build_s": time.perf_counter() - t0,
            "entries": float(len(store)), "merged": float(merged)}  # fmt: skip


def main() -> None:
    """Print the figures (a table, or JSON with --json)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--store-size", type=int, default=1000)
    ap.add_argument("--build-size", type=int, default=1000, help="Trajectories added by 6.2.")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    cfg = ArticulationConfig()
    load0 = " ".join(f"{v:.2f}" for v in os.getloadavg())
    fit_all(sim.revolute(50, rng=np.random.default_rng(0)).positions, cfg)  # warm up imports
    fits = {n: bench_fit(n, args.repeats, cfg) for n in (100, 500, 2000)}
    turn = {n: bench_turn(n, max(3, args.repeats // 4), cfg) for n in (100, 500)}
    inc = bench_incremental(500, cfg)
    t0 = time.perf_counter()
    store = make_store(args.store_size, cfg)
    build_s = time.perf_counter() - t0
    merge = bench_merge(store, cfg)
    lookup = bench_map_lookup(args.store_size, cfg)
    built = bench_store_build(args.build_size, cfg)
    if args.json:
        print(
            json.dumps(
                {
                    "fit": fits,
                    "store_build_s": build_s,
                    "merge": merge,
                    "incremental": inc,
                    "turn": turn,
                    "map_lookup": lookup,
                    "store_add": built,
                    "load": load0,
                }
            )
        )
        return
    print("fit_all (rigid + prismatic + revolute), 10 % outliers, ms per trajectory")
    print(f"load average before: {load0}")
    print(
        f"{'n':>6s} {'arc median':>11s} {'arc p90':>8s} {'arc cpu':>8s} "
        f"{'line median':>12s} {'line p90':>9s} {'line cpu':>9s}"
    )
    for n, f in fits.items():
        print(
            f"{n:6d} {f['revolute_median_ms']:11.1f} {f['revolute_p90_ms']:8.1f} "
            f"{f['revolute_cpu_median_ms']:8.1f} {f['prismatic_median_ms']:12.1f} "
            f"{f['prismatic_p90_ms']:9.1f} {f['prismatic_cpu_median_ms']:9.1f}"
        )
    for n, t in turn.items():
        print(
            f"hand-turn refinement, {n} observations: median {t['turn_median_ms']:.0f} ms "
            f"(p90 {t['turn_p90_ms']:.0f} ms) after fit_all's {t['fit_median_ms']:.1f} ms "
            f"(ratio {t['turn_median_ms'] / t['fit_median_ms']:.0f}x), "
            f"refined {t['refined_share']:.0%}"
        )
    print(
        f"incremental, {int(inc['steps'])} prefixes of 500 observations: "
        f"{inc['incremental_ms']:.0f} ms warm-started vs {inc['fresh_ms']:.0f} ms fresh fits"
    )
    print(
        f"merge against {int(merge['stored'])} stored trajectories: median "
        f"{merge['merge_median_s']:.3f} s (cpu {merge['merge_cpu_median_s']:.3f} s), "
        f"max {merge['merge_max_s']:.3f} s, "
        f"{merge['joint_refits']:.1f} joint refits, merged {merge['merged_fraction']:.0%} "
        f"(store built in {build_s:.1f} s)"
    )
    print(
        f"map association, {int(lookup['doors'])} logs against {int(lookup['doors'])} doors: "
        f"{lookup['lookup_s']:.3f} s ({int(lookup['matched'])} matched); with an add after each "
        f"lookup (a batch): {lookup['batch_s']:.3f} s"
    )
    print(
        f"prior store by Algorithm 6.2 from {int(built['trajectories'])} trajectories: "
        f"{built['build_s']:.1f} s ({int(built['entries'])} entries, {int(built['merged'])} "
        f"merged)"
    )


if __name__ == "__main__":
    main()
