"""Knowledge across logs: revisits found and observations saved, scored against the simulator.

A batch over several scenes (``--scene-seeds``), each visited 2 or 3 times by robot sessions with
other session seeds and scenarios: the second visit of a scene opens the same door as the first,
a third opens the same door again or another door of the same scene (for some scenes the first
two visits open different doors). The visits of all scenes are interleaved in time (session
seeds in increasing order, and the simulator starts a session ``--seed`` days after its epoch).
Truth: a log is a revisit when an earlier log has the same scene seed and opened the same door.

The logs are simulated into ``WORK/logs`` (kept: a second run reuses them), then
``doorlog batch WORK/logs --out WORK/batch`` runs the pipeline up to ``articulation`` and the
knowledge step; ``WORK/batch/knowledge.parquet`` is scored:

- revisits: precision and recall of ``revisit``, and pairs of different doors given one
  ``door_id`` (merges) or one door given two ids (splits);
- observations needed (``n_needed_without`` / ``n_needed_with``): medians over the logs that had a
  prior, per prior (``map``, ``class``), and their ratio;
- the final model with the prior against the true joint.

Run: ``.venv/bin/python bench/knowledge.py --work /tmp/kb1 --scene-seeds 52000-52007``
(``--workers 2``; ``--json F`` writes the figures). Progress goes to stderr, tables to stdout.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from doorlog.articulation.signature import MatchTolerance, compare
from doorlog.sim.scene import TARGETS, pick_target
from doorlog.sim.simulate import SimOptions, simulate
from doorlog.sim.truth import door_signature, truth_paths

ROBOT_SCENARIOS = ("drawer", "cabinet-left", "cabinet-right", "refrigerator", "room-door")
STAGES = ("ingest", "detect", "grasp", "unlatch", "trajectories", "articulation")


def parse_seeds(text: str) -> list[int]:
    """``"52000-52007"`` or ``"1,5,9"``."""
    if "-" in text and "," not in text:
        a, b = (int(v) for v in text.split("-"))
        return list(range(a, b + 1))
    return [int(v) for v in text.split(",") if v]


def door_scenario(door: str) -> str:
    """The robot scenario that opens ``door``."""
    return next(s for s in ROBOT_SCENARIOS if door in TARGETS[s])


def plan_visits(scene_seeds: list[int], plan_seed: int) -> list[dict[str, Any]]:
    """Per scene 2-3 visits (door ids), interleaved in time, each with its own session seed."""
    rng = np.random.default_rng(plan_seed)
    doors = [d for s in ROBOT_SCENARIOS for d in TARGETS[s]]
    siblings = [("cabinet_left", "cabinet_right"), TARGETS["drawer"]]
    visits = []
    for i, scene in enumerate(scene_seeds):
        a = str(rng.choice(TARGETS[ROBOT_SCENARIOS[int(rng.integers(len(ROBOT_SCENARIOS)))]]))
        near = next((g for g in siblings if a in g), doors)  # the hardest other door
        b = str(rng.choice([d for d in near if d != a]))
        pattern = ([a, a], [a, a, b], [a, b, a], [a, a, a])[i % 4]
        visits += [{"scene_seed": scene, "door": d} for d in pattern]
    order = rng.permutation(len(visits))
    seed = 1000 + plan_seed * 10_000
    out = []
    for k in order:
        v = dict(visits[int(k)])
        scenario = door_scenario(v["door"])
        while pick_target(scenario, seed) != v["door"]:
            seed += 1
        v.update(scenario=scenario, session_seed=seed, name=f"s{seed}-{scenario}-{v['scene_seed']}")
        out.append(v)
        seed += 1
    seen: set[tuple[int, str]] = set()
    for v in out:  # in time order (session seed)
        key = (v["scene_seed"], v["door"])
        v["true_revisit"] = key in seen
        seen.add(key)
    return out


def simulate_logs(visits: list[dict[str, Any]], logs: Path, duration: float | None) -> None:
    """Simulate the visits that have no log yet."""
    logs.mkdir(parents=True, exist_ok=True)
    for i, v in enumerate(visits):
        path = logs / f"{v['name']}.mcap"
        if path.is_file():
            continue
        t0 = time.perf_counter()
        opts = SimOptions(
            v["scenario"], seed=v["session_seed"], scene_seed=v["scene_seed"], duration=duration
        )
        res = simulate(opts, out=path)
        print(
            f"[{i + 1}/{len(visits)}] {path.name}: target {res.target} "
            f"({time.perf_counter() - t0:.0f} s)",
            file=sys.stderr,
        )


def run_batch(work: Path, workers: int, config: Path | None) -> float:
    """``doorlog batch`` over ``WORK/logs`` with the pipeline cut after articulation."""
    pipe = work / "pipeline.yaml"
    pipe.write_text(
        "name: knowledge-bench\nstages:\n" + "".join(f"  - name: {s}\n" for s in STAGES)
    )
    cmd = [sys.executable, "-m", "doorlog", "batch", str(work / "logs"), "--out"]
    cmd += [str(work / "batch"), "--pipeline", str(pipe), "--workers", str(workers)]
    if config is not None:
        cmd += ["--config", str(config)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, stdout=subprocess.DEVNULL)
    if proc.returncode not in (0, 4):
        raise SystemExit(f"doorlog batch failed with exit {proc.returncode}")
    return time.perf_counter() - t0


def score(visits: list[dict[str, Any]], work: Path) -> tuple[pd.DataFrame, dict[str, Any]]:
    """The knowledge table joined with the plan's truth, and the figures."""
    know = pd.read_parquet(work / "batch" / "knowledge.parquet")
    plan = pd.DataFrame(visits)
    summary = pd.read_parquet(work / "batch" / "summary.parquet")
    ids = summary[summary.stage == "(log)"][["log_id", "log"]]
    ids = ids.assign(name=[Path(p).stem for p in ids.log])
    plan = plan.merge(ids[["name", "log_id"]], on="name", how="left")
    truth_joint = {}
    for v in visits:
        doors = pd.read_parquet(truth_paths(work / "logs" / f"{v['name']}.mcap")["doors"])
        truth_joint[v["name"]] = str(doors[doors.is_target].joint.iloc[0])
    plan["true_joint"] = plan.name.map(truth_joint)
    t = plan.merge(know, on="log_id", how="left")
    t["learned"] = t.door_id.notna()
    rows = t[t.learned]
    tp = int((rows.revisit.astype(bool) & rows.true_revisit).sum())
    fp = int((rows.revisit.astype(bool) & ~rows.true_revisit).sum())
    fn = int((~rows.revisit.astype(bool) & rows.true_revisit).sum())
    merges = splits = 0
    keyed = list(zip(rows.scene_seed, rows.door, rows.door_id, strict=True))
    for i, (sa, da, ia) in enumerate(keyed):
        for sb, db, ib in keyed[i + 1 :]:
            same = sa == sb and da == db
            merges += int(ia == ib and not same)
            splits += int(ia != ib and same)
    figures: dict[str, Any] = {
        "logs": len(t),
        "learned": int(t.learned.sum()),
        "true_revisits": int(rows.true_revisit.sum()),
        "revisit_precision": tp / (tp + fp) if tp + fp else float("nan"),
        "revisit_recall": tp / (tp + fn) if tp + fn else float("nan"),
        "merged_pairs_of_different_doors": merges,
        "split_pairs_of_one_door": splits,
        "wrong_final_model": int((rows.model != rows.true_joint).sum()),
    }
    figures["wrong_model_with_prior"] = int((rows.model_with != rows.true_joint).sum())
    figures["model_changed_by_prior"] = int((rows.model_with != rows.model_without).sum())
    figures["made_wrong_by_prior"] = int(
        ((rows.model_without == rows.true_joint) & (rows.model_with != rows.true_joint)).sum()
    )
    for prior in ("map", "class"):
        sub = rows[rows.prior == prior]
        figures[f"{prior}_logs"] = len(sub)
        if not len(sub):
            continue
        # a model never settled counts as needing every observation of the opening
        without = np.where(sub.n_needed_without > 0, sub.n_needed_without, sub.n_observations)
        with_ = np.where(sub.n_needed_with > 0, sub.n_needed_with, sub.n_observations)
        figures[f"{prior}_never_settled_without"] = int((sub.n_needed_without < 0).sum())
        figures[f"{prior}_never_settled_with"] = int((sub.n_needed_with < 0).sum())
        figures[f"{prior}_median_needed_without"] = float(np.median(without))
        figures[f"{prior}_median_needed_with"] = float(np.median(with_))
        figures[f"{prior}_ratio"] = float(np.median(with_) / np.median(without))
    return t, figures


def coincidences(n_scenes: int, first: int, tol: MatchTolerance) -> dict[str, Any]:
    """Pairs of different doors (scenes ``first``.. ``first + n_scenes - 1``, every door) whose
    true signatures match within ``tol``: how often the scene distribution itself would make a
    revisit of a door never seen."""
    from doorlog.sim.scene import build_scene
    from doorlog.sim.truth import door_table

    sigs = []
    for seed in range(first, first + n_scenes):
        table = door_table(build_scene(seed), "", False)
        sigs += [(seed, str(r.door_id), door_signature(r)) for r in table.itertuples()]
    same_scene = other_scene = pairs = 0
    for i, (sa, _da, a) in enumerate(sigs):
        for sb, _db, b in sigs[i + 1 :]:
            if a.door_class != b.door_class:
                continue
            pairs += 1
            if compare(a, b, tol)[0] <= 1.0:
                same_scene += int(sa == sb)
                other_scene += int(sa != sb)
    return {
        "scenes": n_scenes,
        "pairs_of_one_class": pairs,
        "matched_in_one_scene": same_scene,
        "matched_across_scenes": other_scene,
        "rate_across_scenes": other_scene / max(pairs, 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, required=True, help="Folder for logs and the batch.")
    ap.add_argument("--scene-seeds", default="52000-52007")
    ap.add_argument("--plan-seed", type=int, default=0, help="Draws the doors and the order.")
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--config", type=Path, default=None, help="Per-stage YAML for the batch.")
    ap.add_argument(
        "--score-only", action="store_true", help="Only the knowledge step, on the batch's results."
    )
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument(
        "--coincidences", type=int, default=0, help="Also check N scenes' true doors (no logs)."
    )
    args = ap.parse_args()
    if args.coincidences:
        from doorlog.articulation import ArticulationConfig

        tol = ArticulationConfig().match_tolerance()
        found = coincidences(args.coincidences, 900_000, tol)
        print(json.dumps(found, indent=1))
    visits = plan_visits(parse_seeds(args.scene_seeds), args.plan_seed)
    args.work.mkdir(parents=True, exist_ok=True)
    (args.work / "plan.json").write_text(json.dumps(visits, indent=1))
    timing = {}
    if args.score_only:  # the knowledge step again on the batch's per-log results
        from doorlog.pipeline.knowledge import update_knowledge

        summary = pd.read_parquet(args.work / "batch" / "summary.parquet")
        ids = sorted(summary[summary.stage == "(log)"].log_id)
        t0 = time.perf_counter()
        update_knowledge(args.work / "batch", ids)
        timing["knowledge_s"] = time.perf_counter() - t0
    else:
        t0 = time.perf_counter()
        simulate_logs(visits, args.work / "logs", args.duration)
        timing["simulate_s"] = time.perf_counter() - t0
        timing["batch_s"] = run_batch(args.work, args.workers, args.config)
    table, figures = score(visits, args.work)
    cols = ["name", "scene_seed", "door", "true_revisit", "revisit", "door_id", "prior"]
    cols += ["kind", "model", "model_without", "model_with", "true_joint"]
    cols += ["n_observations", "n_needed_without", "n_needed_with"]
    with pd.option_context("display.width", 250, "display.max_columns", 30):
        print(table[cols].to_string(index=False))
    figures.update(timing)
    for k, v in figures.items():
        print(f"{k:36s} {v:.3f}" if isinstance(v, float) else f"{k:36s} {v}")
    if args.json is not None:
        args.json.write_text(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
