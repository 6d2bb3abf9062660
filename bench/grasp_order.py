"""Filter order evidence: the strided order (used) against the thesis' literal order, paired.

On simulated logs with truth boxes (every ``--every``-th frame), runs the stage with both orders
and prints per scenario: handle rows ok in each, the median distance between the two handle
positions of the same box, the median angle between the two door normals of the same box, and
the median errors against the truth of each, plus the time per frame of each.

    .venv/bin/python bench/grasp_order.py /tmp/gsim/*.mcap --every 4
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
from doorlog.geometry.config import GraspConfig
from doorlog.geometry.detections import load_truth_boxes, table_source, truth_path
from doorlog.geometry.stage import run_stage

XYZ = ["handle_x", "handle_y", "handle_z"]
NRM = ["normal_odom_x", "normal_odom_y", "normal_odom_z"]


def run(log: Path, cfg: GraspConfig, every: int):
    boxes = load_truth_boxes(truth_path(log))
    keep = set(sorted(boxes)[::every])
    t0 = time.perf_counter()
    res = run_stage(
        log, table_source({s: b for s, b in boxes.items() if s in keep}), cfg, solve_ik=False
    )
    return res, time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("logs", nargs="+", type=Path)
    ap.add_argument("--every", type=int, default=4)
    a = ap.parse_args()
    strided = GraspConfig()
    literal = dataclasses.replace(
        strided, filters=dataclasses.replace(strided.filters, order="literal")
    )
    rows = []
    for log in a.logs:
        t = pd.read_parquet(truth_path(log)).set_index(["stamp_ns", "object_id"])
        (rs, _), (rl, _) = run(log, strided, a.every), run(log, literal, a.every)
        key = ["stamp_ns", "object_id"]
        g = rs.grasps.merge(rl.grasps, on=key, suffixes=("_s", "_l")).join(
            t[["cx", "cy", "cz"]], on=key
        )
        both = g[(g.status_s == "ok") & (g.status_l == "ok")]
        dpos = np.linalg.norm(
            both[[c + "_s" for c in XYZ]].to_numpy(float)
            - both[[c + "_l" for c in XYZ]].to_numpy(float),
            axis=1,
        )
        err = {
            o: np.linalg.norm(
                both[[c + o for c in XYZ]].to_numpy(float)
                - both[["cx", "cy", "cz"]].to_numpy(float),
                axis=1,
            )
            for o in ("_s", "_l")
        }
        f = rs.features.merge(rl.features, on=key, suffixes=("_s", "_l")).join(
            t[["nx", "ny", "nz"]], on=key
        )
        f = f[f.class_s.isin(DOOR_CLASSES) & (f.status_s == "ok") & (f.status_l == "ok")]
        ns, nl = (
            f[[c + "_s" for c in NRM]].to_numpy(float),
            f[[c + "_l" for c in NRM]].to_numpy(float),
        )
        nt = f[["nx", "ny", "nz"]].to_numpy(float)
        ang = lambda u, v: np.degrees(np.arccos(np.clip(np.sum(u * v, 1), -1, 1)))  # noqa: E731
        rows.append({
            "scenario": log.stem.rsplit("_", 1)[0], "ok_s": int((rs.grasps.status == "ok").sum()),
            "ok_l": int((rl.grasps.status == "ok").sum()), "dpos": dpos, "err_s": err["_s"], "err_l": err["_l"],
            "dn": ang(ns, nl), "nerr_s": ang(ns, nt), "nerr_l": ang(nl, nt), "frames": rs.frames,
            "t_s": rs.geometry_seconds, "t_l": rl.geometry_seconds,
        })  # fmt: skip
    df = pd.DataFrame(rows)
    print(
        f"{'scenario':<19}{'ok s/l':>9}{'|dpos| mm':>10}{'err s/l cm':>12}{'dn deg':>8}{'nerr s/l deg':>14}{'ms/frame s/l':>15}"
    )
    for scn, g in list(df.groupby("scenario", sort=False)) + [("all", df)]:
        cat = lambda c, g=g: np.concatenate(g[c].to_list())  # noqa: E731
        fr = g.frames.sum()
        print(f"{scn:<19}{g.ok_s.sum():>4}/{g.ok_l.sum():<4}{np.median(cat('dpos')) * 1e3:>10.2f}"
              f"{np.median(cat('err_s')) * 100:>6.2f}/{np.median(cat('err_l')) * 100:<5.2f}"
              f"{np.median(cat('dn')):>8.2f}{np.median(cat('nerr_s')):>7.2f}/{np.median(cat('nerr_l')):<6.2f}"
              f"{g.t_s.sum() / fr * 1e3:>7.1f}/{g.t_l.sum() / fr * 1e3:<7.0f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
