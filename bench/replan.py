"""Replanning: planning time on hand-built doors, and clearance on simulated sessions vs the truth.

Part 1, planning time (target under 2 s each): a 90 deg pull door whose panel sweeps towards the
base, a 40 cm drawer, and a 90 deg pull door with a wall 1.35 m from the door, behind the robot (the projection
planner's base backs into the wall, so OMPL's constrained planner runs).

Part 2 (``--seeds N``): robot sessions of every robot scenario, simulated and run through
``doorlog run``; per session the planned path's TSR error (against the fitted TSR and against the
true handle path), joint-limit margin, and minimum clearance of the planned and the executed motion,
against the perceived map and against the simulator's true geometry: every part of the scene the
session was scripted in (``doorlog.sim.simulate.script_session``) as a box, the target door at its
true opening, the floor left out. The body (every sphere but the hand's) must be 2 cm clear; the
hand holding the handle is reported apart, against everything but its own door.
Usage: ``.venv/bin/python bench/replan.py [--repeat 3] [--seeds 3 --first-seed 93000 --work W]``
"""

from __future__ import annotations

import argparse
import math
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.geometry.ik import VARIABLES, WholeBodyIK
from doorlog.manip.clearance import CollisionChecker
from doorlog.manip.panel import DoorPanel
from doorlog.manip.replan import door_tsr_from_model, replan_clear
from doorlog.manip.scene_map import SceneMap
from doorlog.robot.collision import RobotSpheres
from doorlog.sim.clearance import SceneBoxes, scene_boxes, sphere_distances

ROBOT_SCENARIOS = ("drawer", "cabinet-left", "cabinet-right", "refrigerator", "room-door")


def grasp(handle: list[float], horizontal: bool) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = np.array([[0, 0, 1], [0, -1, 0], [1, 0, 0]])  # door normal +x
    if horizontal:
        t[:3, :3] = t[:3, :3] @ np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    t[:3, 3] = handle
    t[:3, 3] -= 0.07 * t[:3, 2]
    return t


def _panel(centre, size) -> DoorPanel:
    pose = np.eye(4)
    pose[:3, :3] = np.diag([-1.0, -1.0, 1.0])  # x out of the door (towards -x), z up
    pose[:3, 3] = centre
    return DoorPanel(pose, np.asarray(size, float), "hand-built")


def _wall(x: float) -> SceneMap:
    ys, zs = np.meshgrid(np.arange(-1.5, 2.5, 0.02), np.arange(0.0, 2.0, 0.02))
    pts = np.column_stack([np.full(ys.size, x), ys.ravel(), zs.ravel()])
    return SceneMap(pts, 0.02, 0)


def hand_built_cases():
    """(name, door TSR, panel, scene) of the three timing cases (door plane x = 2 m)."""
    hinged = door_tsr_from_model(
        "revolute",
        {"center": [2.0, 0.8, 1.0], "axis": [0, 0, 1]},
        grasp([1.94, 0, 1.0], False),
        0.07,
        math.pi / 2,
    )
    door_panel = _panel([2.015, 0.37, 1.0], [0.03, 0.86, 2.0])
    drawer = door_tsr_from_model(
        "prismatic", {"direction": [-1, 0, 0]}, grasp([1.94, 0.0, 0.6], True), 0.07, 0.40
    )
    front = _panel([2.015, 0.0, 0.6], [0.03, 0.5, 0.25])
    return [
        ("pull door 90 deg", hinged, door_panel, None),
        ("drawer 40 cm", drawer, front, None),
        ("door next to a wall", hinged, door_panel, _wall(0.65)),
    ]


def timing(repeat: int) -> None:
    ik = WholeBodyIK()
    spheres = RobotSpheres(ik)
    for name, door, panel, scene in hand_built_cases():
        start = ik.solve(door.pose_at(0.0))
        times, summ = [], {}
        for _ in range(repeat):
            checker = CollisionChecker(spheres, door, panel, scene, 0.03)
            t0 = time.perf_counter()
            _, summ = replan_clear(door, ik, start.values, checker)
            times.append(time.perf_counter() - t0)
        print(
            f"{name:<22} median {statistics.median(times):.2f} s  max {max(times):.2f} s  "
            f"planner {summ['planner']:<10} status {summ['status']}; "
            f"projection path clearance {summ['projection_min_clearance_m']:+.3f} m, "
            f"planned {summ.get('min_clearance_m', float('nan')):+.3f} m; "
            f"max TSR error {summ['max_tsr_position_m'] * 1000:.3f} mm / "
            f"{summ['max_tsr_rotation_deg']:.3f} deg  (target < 2 s)"
        )


# -- part 2: simulated sessions against the truth -------------------------------------------------


def true_clearance(
    spheres: RobotSpheres, values: np.ndarray, boxes: SceneBoxes
) -> tuple[float, float]:
    """The robot's distance to the true scene: the body (every sphere but the hand's), and the
    hand holding the handle to everything but its own door."""
    d = sphere_distances(spheres.centres(values), spheres.radii, boxes)
    hand = d[~boxes.target][:, spheres.holding]
    return float(d[:, ~spheres.holding].min()), float(hand.min()) if hand.size else math.inf


def true_q(door, handle: np.ndarray) -> tuple[float, float]:
    """The true opening nearest to a handle position, and that distance."""
    hi = door.opening * 1.3 + 0.05
    qs = np.linspace(-0.05, hi, 400)
    d = [np.linalg.norm(door.handle_frame(float(q))[:3, 3] - handle) for q in qs]
    i = int(np.argmin(d))
    return float(qs[i]), float(d[i])


def _session(work: Path, scenario: str, seed: int, replan: bool = False) -> Path | None:
    log = work / f"{scenario}-{seed}.mcap"
    out = work / f"{scenario}-{seed}"
    if not log.is_file():
        subprocess.run(
            [sys.executable, "-m", "doorlog", "simulate", "-s", scenario, "--seed", str(seed),
             "--scene-seed", str(seed), "-o", str(log)], check=True, capture_output=True,
        )  # fmt: skip
    if not (out / "replan_summary.parquet").is_file():
        subprocess.run(
            [sys.executable, "-m", "doorlog", "run", str(log), "--out", str(out)],
            check=False, capture_output=True,
        )  # fmt: skip
    elif replan:  # the replan stage again on the run's folder (this checkout's code)
        subprocess.run(
            [sys.executable, "-m", "doorlog", "replan", str(out)], check=False, capture_output=True
        )
    return out if (out / "replan_summary.parquet").is_file() else None


def evaluate(out: Path, log: Path, scenario: str, seed: int, ik, spheres) -> dict:
    from doorlog.io import open_log
    from doorlog.manip.collision_scene import configurations
    from doorlog.manip.signals import read_signals
    from doorlog.sim.config import load_config
    from doorlog.sim.simulate import SimOptions, script_session

    ses = script_session(SimOptions(scenario, seed, seed), load_config())
    scene, target, door = ses.scene, ses.target, ses.door
    s = pd.read_parquet(out / "replan_summary.parquet").iloc[0]
    path = pd.read_parquet(out / "replan.parquet")
    row = {"scenario": scenario, "seed": seed, "status": s.status[:40], "planner": s.planner}
    if pd.notna(s.panel_width_m):  # the perceived panel against the true door
        row.update(
            panel_dw_cm=100 * (float(s.panel_width_m) - door.width),
            panel_dh_cm=100 * (float(s.panel_height_m) - door.height),
        )
    if s.planner not in ("projection", "ompl") or not len(path):
        return row
    tc, off = [], []
    for v in path[list(VARIABLES)].to_numpy():
        palm = ik.fk(v)
        q, d = true_q(door, palm[:3, 3] + 0.07 * palm[:3, 2])
        off.append(d)
        tc.append(true_clearance(spheres, v, scene_boxes(scene, target, q)))
    tc = np.array(tc)
    lim = (path[list(VARIABLES)].to_numpy()[:, 3:] - ik.lower[3:] >= -1e-9) & (
        ik.upper[3:] - path[list(VARIABLES)].to_numpy()[:, 3:] >= -1e-9
    )
    truth = pd.read_parquet(str(log).removesuffix(".mcap") + ".truth.trajectory.parquet")
    traj = pd.read_parquet(out / "trajectory.parquet")
    t = traj.stamp_ns.to_numpy()[:: max(1, len(traj) // 60)]
    with open_log(log) as reader:
        vals = configurations(read_signals(reader), t)
    k = np.clip(np.searchsorted(truth.stamp_ns.to_numpy(), t), 0, len(truth) - 1)
    ex = [
        true_clearance(spheres, v, scene_boxes(scene, target, float(truth.door_q.iloc[i])))
        for v, i in zip(vals, k, strict=True)
    ]
    ex = np.array(ex)
    row.update(
        tsr_mm=1000 * float(path.tsr_position_m.max()),
        tsr_deg=float(path.tsr_rotation_deg.max()),
        true_path_cm=100 * float(np.max(off)),
        in_limits=bool(lim.all()),
        planned_map_cm=100 * float(s.planned_min_clearance_m),
        planned_true_cm=100 * float(tc[:, 0].min()),
        planned_hand_true_cm=100 * float(tc[:, 1].min()),
        executed_map_cm=100 * float(s.executed_min_clearance_m),
        executed_true_cm=100 * float(ex[:, 0].min()),
        executed_hand_true_cm=100 * float(ex[:, 1].min()),
        projection_map_cm=100 * float(s.planned_projection_min_clearance_m),
        planning_s=float(s.planned_planning_s),
    )
    return row


def sessions(work: Path, seeds: list[int], replan: bool = False) -> None:
    ik = WholeBodyIK()
    spheres = RobotSpheres(ik)
    rows = []
    for scenario in ROBOT_SCENARIOS:
        for seed in seeds:
            out = _session(work, scenario, seed, replan)
            if out is None:
                rows.append({"scenario": scenario, "seed": seed, "status": "run failed"})
                continue
            rows.append(
                evaluate(out, work / f"{scenario}-{seed}.mcap", scenario, seed, ik, spheres)
            )
            print(pd.DataFrame(rows[-1:]).to_string(index=False, header=False), flush=True)
    df = pd.DataFrame(rows)
    with pd.option_context("display.width", 250, "display.max_columns", 30):
        print(df.round(2).to_string(index=False))
    for label, sel in (
        ("verified (status ok)", df.status == "ok"),
        ("unverified (base off the seen floor)", df.status.str.startswith("unverified")),
        ("with a path", df.planner.isin(["projection", "ompl"])),
    ):
        ok = df[sel]
        if not len(ok):
            print(f"{label}: 0/{len(df)}")
            continue
        good = ok[
            (ok.tsr_mm <= 10)
            & (ok.tsr_deg <= 2)
            & ok.in_limits
            & (ok.planned_true_cm >= 2)
            & (ok.planned_hand_true_cm >= 0)
        ]
        print(
            f"{label}: {len(ok)}/{len(df)}; of them {len(good)} within 1 cm / 2 deg of the TSR, "
            f"inside the joint limits, the body >= 2 cm clear of the true scene and the hand clear of "
            f"all but its door; planned true body "
            f"clearance median {ok.planned_true_cm.median():.1f} cm "
            f"[{ok.planned_true_cm.min():.1f}, {ok.planned_true_cm.max():.1f}], executed "
            f"{ok.executed_true_cm.median():.1f} cm [{ok.executed_true_cm.min():.1f}, "
            f"{ok.executed_true_cm.max():.1f}]"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=0, help="sessions per robot scenario (0: none)")
    ap.add_argument("--first-seed", type=int, default=93000)
    ap.add_argument("--work", type=Path, default=Path("/tmp/doorlog-bench-replan"))
    ap.add_argument(
        "--replan", action="store_true", help="re-run the replan stage on --work's runs"
    )
    args = ap.parse_args()
    timing(args.repeat)
    if args.seeds:
        args.work.mkdir(parents=True, exist_ok=True)
        seeds = list(range(args.first_seed, args.first_seed + args.seeds))
        sessions(args.work, seeds, args.replan)


if __name__ == "__main__":
    main()
