"""Accuracy of the geometry stage on simulated logs with ground-truth boxes.

Per log (scenario): median / 90th percentile handle position error (grasps table vs the truth's
handle centroid) and door normal error (features table door rows vs the truth's inward normal),
with truth boxes as detections. ``--order literal`` runs the thesis' literal filter order (full-
resolution ROI through outlier removal): compare the two tables to see the strided order loses
nothing. Logs come from ``doorlog simulate`` (or ``--simulate DIR`` writes short ones first).

    .venv/bin/python bench/grasp_accuracy.py --simulate /tmp/gsim            # all scenarios
    .venv/bin/python bench/grasp_accuracy.py /tmp/gsim/*.mcap --order literal --every 4
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.detect.classes import DOOR_CLASSES
from doorlog.geometry.config import GraspConfig, load_grasp_config
from doorlog.geometry.detections import load_truth_boxes, table_source, truth_path
from doorlog.geometry.stage import run_stage


def simulate_all(folder: Path, seeds: tuple[int, ...], duration: float, fps: float) -> list[Path]:
    from doorlog.sim.scene import SCENARIOS
    from doorlog.sim.simulate import SimOptions, simulate

    out = []
    for sc in SCENARIOS:
        for seed in seeds:
            p = folder / f"{sc}_{seed}.mcap"
            if not p.exists():
                simulate(SimOptions(sc, seed=seed, duration=duration, fps=fps), out=p)
            out.append(p)
    return out


CONTACT_PHASES = frozenset({"reach", "close", "unlatch", "probe", "open", "release"})


def _contact(log: Path, g: pd.DataFrame) -> np.ndarray:
    """Rows whose handle is the manipulated one while a hand is at it (reach to release)."""
    paths = {k: truth_path(log).with_name(truth_path(log).name.replace(".truth.", f".truth.{k}."))
             for k in ("doors", "trajectory")}  # fmt: skip
    doors = pd.read_parquet(paths["doors"])
    traj = pd.read_parquet(paths["trajectory"])
    target = set(doors.loc[doors.is_target, "handle_id"])
    i = np.clip(np.searchsorted(traj.stamp_ns.to_numpy(), g.stamp_ns.to_numpy()), 0, len(traj) - 1)
    phase = traj.phase.to_numpy()[i]
    return g.object_id.isin(target).to_numpy() & np.isin(phase, list(CONTACT_PHASES))


def handle_types(log: Path) -> dict[str, str]:
    doors = pd.read_parquet(
        truth_path(log).with_name(truth_path(log).name.replace(".truth.", ".truth.doors."))
    )
    return dict(zip(doors.handle_id, doors.handle_type, strict=True))


def evaluate(log: Path, cfg: GraspConfig, every: int = 1) -> dict[str, pd.DataFrame | float]:
    """Per-row handle and normal errors of one log (truth boxes as detections)."""
    truth = pd.read_parquet(truth_path(log))
    boxes = load_truth_boxes(truth_path(log))
    keep = set(sorted(boxes)[::every])
    boxes = {s: b for s, b in boxes.items() if s in keep}
    res = run_stage(log, table_source(boxes), cfg, solve_ik=False)
    t = truth.set_index(["stamp_ns", "object_id"])
    g = res.grasps
    g = g[g.status == "ok"].join(t[["cx", "cy", "cz"]], on=["stamp_ns", "object_id"])
    contact = _contact(log, g)
    herr = np.linalg.norm(
        g[["handle_x", "handle_y", "handle_z"]].to_numpy(float)
        - g[["cx", "cy", "cz"]].to_numpy(float),
        axis=1,
    )
    f = res.features
    f = f[f["class"].isin(DOOR_CLASSES) & (f.status == "ok")]
    f = f.join(t[["nx", "ny", "nz"]], on=["stamp_ns", "object_id"])
    cos = np.sum(f[[f"normal_odom_{a}" for a in "xyz"]].to_numpy(float)
                 * f[["nx", "ny", "nz"]].to_numpy(float), axis=1)  # fmt: skip
    nerr = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    n_handles = int((res.features["class"] == "handle").sum())
    per = res.grasps.groupby("stamp_ns").status.agg(n="size", ok=lambda x: int((x == "ok").sum()))
    multi = per[per.n >= 2]
    return {
        "handle_err": pd.Series(herr), "free": pd.Series(~contact),
        "htype": g.object_id.map(handle_types(log)).reset_index(drop=True), "normal_err": pd.Series(nerr),
        "handles_ok": len(g) / max(n_handles, 1), "doors_ok": len(f) / max(
            int(res.features["class"].isin(DOOR_CLASSES).sum()), 1),
        "fps": res.frames / max(res.geometry_seconds, 1e-9), "grasps": res.grasps,
        "multi": (len(multi), int(multi.n.sum()), int(multi.ok.sum()), int((multi.ok >= 2).sum())),
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("logs", nargs="*", type=Path)
    ap.add_argument(
        "--simulate", type=Path, help="write (or reuse) short logs of every scenario here"
    )
    ap.add_argument("--seeds", default="1,2")
    ap.add_argument("--config", type=Path)
    ap.add_argument("--order", choices=["strided", "literal"])
    ap.add_argument("--segmentation", choices=["door_plane", "roi"])
    ap.add_argument("--every", type=int, default=1, help="use every n-th frame")
    a = ap.parse_args(argv)
    cfg = load_grasp_config(a.config)
    if a.order:
        cfg = dataclasses.replace(cfg, filters=dataclasses.replace(cfg.filters, order=a.order))
    if a.segmentation:
        cfg = dataclasses.replace(
            cfg, handle=dataclasses.replace(cfg.handle, segmentation=a.segmentation)
        )
    logs = list(a.logs)
    if a.simulate:
        a.simulate.mkdir(parents=True, exist_ok=True)
        logs += simulate_all(a.simulate, tuple(int(s) for s in a.seeds.split(",")), 4.0, 5.0)
    if not logs:
        ap.error("no logs (give paths or --simulate DIR)")
    by_scn: dict[str, list] = {}
    t0 = time.perf_counter()
    for log in logs:
        scn = log.stem.rsplit("_", 1)[0]
        by_scn.setdefault(scn, []).append(evaluate(log, cfg, a.every))
    print(f"order={cfg.filters.order} segmentation={cfg.handle.segmentation} every={a.every} "
          f"({time.perf_counter() - t0:.0f} s)")  # fmt: skip
    print(f"{'scenario':<20}{'handles':>8}{'med cm':>8}{'p90 cm':>8}{'free':>6}{'med cm':>8}{'doors':>7}"
          f"{'med deg':>8}{'p90 deg':>8}{'ok h/d':>12}{'fps':>7}")  # fmt: skip
    all_h, all_n, all_f, all_t = [], [], [], []
    for scn, rs in by_scn.items():
        h = pd.concat([r["handle_err"] for r in rs]) * 100
        fr = pd.concat([r["free"] for r in rs]).to_numpy()
        all_f.append(fr)
        all_t.append(pd.concat([r["htype"] for r in rs]))
        n = pd.concat([r["normal_err"] for r in rs])
        all_h.append(h)
        all_n.append(n)
        okh = np.mean([r["handles_ok"] for r in rs])
        okd = np.mean([r["doors_ok"] for r in rs])
        fps = np.mean([r["fps"] for r in rs])
        print(f"{scn:<20}{len(h):>8}{h.median():>8.2f}{h.quantile(0.9):>8.2f}{fr.sum():>6}"
              f"{h[fr].median():>8.2f}{len(n):>7}"
              f"{n.median():>8.2f}{n.quantile(0.9):>8.2f}{okh:>6.2f}/{okd:.2f}{fps:>7.0f}")  # fmt: skip
    h, n, fr = pd.concat(all_h), pd.concat(all_n), np.concatenate(all_f)
    print(f"{'all':<20}{len(h):>8}{h.median():>8.2f}{h.quantile(0.9):>8.2f}{fr.sum():>6}"
          f"{h[fr].median():>8.2f}{len(n):>7}{n.median():>8.2f}{n.quantile(0.9):>8.2f}")  # fmt: skip
    m = np.sum([r["multi"] for rs in by_scn.values() for r in rs], axis=0)
    print(f"frames with >= 2 handle boxes: {m[0]}, their handle rows {m[1]} ({m[2]} ok, one grasp "
          f"pose each); frames with >= 2 ok grasp poses: {m[3]}")  # fmt: skip
    ty = pd.concat(all_t).to_numpy()
    print("handle error by handle type (free rows): " + ", ".join(
        f"{t} {h[fr & (ty == t)].median():.2f} cm (n={int((fr & (ty == t)).sum())})"
        for t in sorted(set(ty), key=str)))  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
