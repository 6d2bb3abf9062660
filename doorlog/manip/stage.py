"""The manipulation stages on a log or an output folder, writing documented Parquet tables."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.config import LogConfig
from doorlog.errors import DoorlogError
from doorlog.io import open_log
from doorlog.manip.config import ManipConfig
from doorlog.manip.egomotion import STILL, EgoMotion, camera_motion
from doorlog.manip.human import grasp_positions, moving_handle
from doorlog.manip.session import analyse_session
from doorlog.outputs import HUMAN_DEMO_ICP, ArticulationResult, TrajectorySummary, write_output
from doorlog.schemas import (
    COMPLIANCE,
    FEATURES,
    GRASPS,
    PHASES,
    REPLAN,
    REPLAN_SUMMARY,
    ROBOT_TRAJECTORY,
    TRAJECTORY,
    UNLATCH,
    UNLATCH_ATTEMPTS,
    WRENCH,
    read_table,
    write_table,
)

NOTHING_MOVED = "no grasp, nothing moved"  # trajectory status: no robot grasp, no handle moved


@dataclass
class StageOutput:
    files: list[Path] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    summary: dict = field(default_factory=dict)


def _robot(reader, log_cfg: LogConfig | None, urdf: str | Path | None, warnings: list[str]):
    """The robot model of FK: ``urdf``, else the log's ``/robot_description``, else doorlog's."""
    from doorlog.robot.description import resolve

    topic = (log_cfg or LogConfig()).topics.robot_description
    return resolve(reader, topic, urdf, warnings.append)


def run_unlatch(
    log: Path,
    out: Path,
    log_cfg: LogConfig | None = None,
    cfg: ManipConfig | None = None,
    urdf: str | Path | None = None,
) -> StageOutput:
    """``phases.parquet``, ``unlatch.parquet``, ``unlatch_attempts.parquet`` and ``wrench.parquet``
    (bias-compensated, palm frame). FK uses ``urdf``, else the log's URDF, else doorlog's."""
    warnings: list[str] = []
    with open_log(log) as reader:
        robot = _robot(reader, log_cfg, urdf, warnings)
        a = analyse_session(reader, log_cfg, cfg, robot.model())
    res = StageOutput(warnings=warnings + a.warnings)
    for schema, df in (
        (PHASES, a.phases),
        (UNLATCH, a.unlatch),
        (UNLATCH_ATTEMPTS, a.attempts),
        (WRENCH, a.wrench),
        (ROBOT_TRAJECTORY, a.trajectory),
    ):
        res.files.append(write_table(df, out / schema.file, schema))
    res.summary = {**a.unlatch.iloc[0].to_dict(), "robot": robot.to_json()}
    return res


HANDLE_Q = ["handle_qx", "handle_qy", "handle_qz", "handle_qw"]
OK, COVERED = "ok", "covered by a hand"  # grasps.parquet statuses


def handle_observations(grasps: Path) -> pd.DataFrame:
    """Per-frame handle centroids in odom from the grasp stage's ``grasps.parquet``, with their
    track (``handle_id``) and handle frame orientation (``handle_q*``: it turns with the leaf);
    rows a hand covers (``covered``: the hand's points, on the track of the handle it holds)
    too, for the motion only; ``touched``: something nearer lay by the handle (a hand)."""
    if not grasps.is_file():
        raise DoorlogError(
            f"{grasps}: no grasp-stage output (run `doorlog grasp LOG --out DIR` first)"
        )
    g = read_table(grasps, GRASPS)
    g = g[g.status.isin([OK, COVERED])]
    return grasp_positions(g).assign(
        track=g.handle_id.fillna(-1).to_numpy(np.int64),
        **{c: g[c].to_numpy(float) for c in HANDLE_Q},
        covered=g.status.eq(COVERED).to_numpy(bool),
    )


def camera_observations(features: Path) -> pd.DataFrame:
    """Handle centroids in the camera frame (``handle_cam_*``) of the grasp stage's features:
    what is left of a human demo when the log has no TF."""
    if not features.is_file():
        return pd.DataFrame(columns=["stamp_ns", "x", "y", "z"])
    f = read_table(features, FEATURES)
    cols = ["handle_cam_x", "handle_cam_y", "handle_cam_z"]
    f = f[(f["class"] == "handle") & np.isfinite(f[cols].to_numpy(float)).all(axis=1)]
    f = f[f.status.astype(str).eq("ok") | f.status.astype(str).str.startswith("no tf")]
    return pd.DataFrame(
        {
            "stamp_ns": f.stamp_ns.to_numpy(np.int64),
            "x": f[cols[0]].to_numpy(float),
            "y": f[cols[1]].to_numpy(float),
            "z": f[cols[2]].to_numpy(float),
        }
    )


def in_first_camera_frame(
    log: Path,
    obs: pd.DataFrame,
    cfg: ManipConfig,
    log_cfg: LogConfig | None = None,
) -> tuple[pd.DataFrame, EgoMotion]:
    """Camera-frame observations moved into the first camera frame with the camera's
    ego-motion (which says where it degenerated: :attr:`EgoMotion.degenerate`)."""
    from doorlog.io import iter_rgbd_frames

    log_cfg = log_cfg or LogConfig()
    with open_log(log) as reader:
        frames = iter_rgbd_frames(reader, log_cfg.topics, log_cfg.frames)
        em = camera_motion(frames, cfg.egomotion)
    if not len(em.t_ns):
        raise DoorlogError("no frames with intrinsics for the camera ego-motion")
    i = np.clip(np.searchsorted(em.t_ns, obs.stamp_ns.to_numpy()), 0, len(em.t_ns) - 1)
    p = np.column_stack([obs[["x", "y", "z"]].to_numpy(float), np.ones(len(obs))])
    world = np.einsum("nij,nj->ni", em.poses[i], p)[:, :3]
    return obs.assign(x=world[:, 0], y=world[:, 1], z=world[:, 2]), em


def trajectory_from(
    robot: pd.DataFrame,
    grasps: Path,
    cfg: ManipConfig,
    log: Path | None = None,
    features: Path | None = None,
    log_cfg: LogConfig | None = None,
) -> tuple[pd.DataFrame, dict, list[str]]:
    """The robot's held-handle trajectory if it grasped, else the human demo's moving handle:
    in odom from the grasp stage, or (no TF in the log) in the first camera frame by KISS-ICP.

    Without a robot grasp the session is a human demonstration only if a handle was seen moving
    (:func:`doorlog.manip.human.moving_handle`); otherwise (e.g. a robot log that ends before the
    hand closed) the trajectory is empty, with status ``NOTHING_MOVED`` and source ``none``."""
    if len(robot):
        return robot, {"source": "robot_fk", "status": "ok", "n_points": len(robot)}, []
    # nobody held the handle with the robot's hand: a human demonstration if a handle moved
    obs, source, frame = handle_observations(grasps), "human_demo", "odom"
    warnings: list[str] = []
    egomotion: dict | None = None
    if not len(obs) and log is not None and features is not None:
        cam = camera_observations(features)
        if len(cam):
            obs, em = in_first_camera_frame(log, cam, cfg, log_cfg)
            source, frame = HUMAN_DEMO_ICP, "first camera frame (KISS-ICP)"
            warnings.append(
                f"no TF: handle positions in the first camera frame by KISS-ICP on "
                f"{len(em.t_ns)} depth frames"
            )
            warnings += [
                f"ego-motion degenerated at {d}" for d in em.degenerate if d.reason != STILL
            ]
            egomotion = em.summary()
    use_leaf = source == "human_demo" and cfg.human.leaf and features is not None
    use_leaf = use_leaf and features.is_file() and grasps.is_file()
    tables = (read_table(grasps, GRASPS), read_table(features, FEATURES)) if use_leaf else None
    follows = turned = None
    if tables is not None:
        from doorlog.manip.leaf import LeafFits, follows_leaf, leaf_trajectory, turned_leaf

        fits = LeafFits(*tables)  # one fit per closed view and start, for both
        follows, turned = follows_leaf(*tables, fits), turned_leaf(*tables, fits)
    traj, summary = moving_handle(obs, cfg.human, follows, turned)
    if egomotion is not None:
        summary["egomotion"] = egomotion
    if not summary["moved"]:
        summary = {
            "source": "none",
            "status": NOTHING_MOVED,
            "reason": summary.pop("status"),
            "frame": frame,
            **summary,
        }
        warnings.append(
            f"no robot grasp and no handle seen moving ({summary['reason']}): not a human "
            "demonstration, no handle trajectory"
        )
        return empty_trajectory(), summary, warnings
    summary.update(source=source, frame=frame)
    if tables is not None:
        traj, found = leaf_trajectory(traj, summary, *tables, cfg.human.closed_frames)
        summary.update(leaf=found, n_points=int(len(traj)))
        positions = {"hinge": "leaf", "slide": "front"}.get(found.get("kind", ""), "track")
        summary["positions"] = positions if found["status"] == "ok" else "track"
    return traj.assign(source=source), summary, warnings


def empty_trajectory() -> pd.DataFrame:
    """A ``trajectory.parquet`` without rows."""
    return TRAJECTORY.empty()


def write_trajectory(out: Path, traj: pd.DataFrame, summary: dict) -> list[Path]:
    """``trajectory.parquet`` (a human demonstration's rows have no palm columns: left null) and
    ``trajectory_summary.json``."""
    return [
        write_table(TRAJECTORY.complete(traj), out / TRAJECTORY.file, TRAJECTORY),
        write_output(out, TrajectorySummary.of(summary)),
    ]


def run_trajectories(
    log: Path,
    out: Path,
    grasps: Path | None = None,
    log_cfg: LogConfig | None = None,
    cfg: ManipConfig | None = None,
    urdf: str | Path | None = None,
) -> StageOutput:
    """``trajectory.parquet`` (the handle while the robot held it, or the human demo's moving
    handle), ``trajectory_summary.json`` and ``phases.parquet``."""
    cfg = cfg or ManipConfig()
    robot_warnings: list[str] = []
    with open_log(log) as reader:
        robot = _robot(reader, log_cfg, urdf, robot_warnings)
        a = analyse_session(reader, log_cfg, cfg, robot.model())
    res = StageOutput(warnings=robot_warnings + list(a.warnings))
    res.files.append(write_table(a.phases, out / PHASES.file, PHASES))
    traj, summary, warnings = trajectory_from(
        a.trajectory,
        grasps or out / "grasps.parquet",
        cfg,
        log,
        (grasps or out / "grasps.parquet").with_name("features.parquet"),
        log_cfg,
    )

    res.warnings += warnings
    res.files += write_trajectory(out, traj, summary)
    res.summary = summary
    return res


def _palm_matrices(traj: pd.DataFrame) -> np.ndarray:
    from doorlog.util.geometry import quat_to_matrix

    m = np.tile(np.eye(4), (len(traj), 1, 1))
    m[:, :3, :3] = quat_to_matrix(traj[["palm_qx", "palm_qy", "palm_qz", "palm_qw"]].to_numpy())
    m[:, :3, 3] = traj[["palm_x", "palm_y", "palm_z"]].to_numpy()
    return m


def _articulation(folder: Path) -> ArticulationResult:
    """The articulation stage's result (``articulation.json``)."""
    if not (folder / ArticulationResult.FILE).is_file():
        raise DoorlogError(
            f"{folder / ArticulationResult.FILE}: missing (run the articulation stage first: "
            "doorlog run)"
        )
    return ArticulationResult.load(folder)


def _replan_robot(
    folder: Path, log: Path | None, urdf: Path | None, log_cfg: LogConfig | None, res: StageOutput
):
    """The IK's robot: ``urdf``, else the URDF of the log (given, or the one ``info.json``
    names), else doorlog's."""
    from doorlog.robot.description import builtin, from_file

    if urdf is not None:
        return from_file(urdf)
    log = _log_path(folder, log)
    if log is None:
        return builtin()
    with open_log(log) as reader:
        return _robot(reader, log_cfg, None, res.warnings)


def _log_path(folder: Path, log: Path | None) -> Path | None:
    """The log: ``log``, else the one ``info.json`` names (when it still exists)."""
    from doorlog.outputs import LogInfo

    if log is None and (info := LogInfo.load_or_none(folder)) is not None:
        log = Path(info.path) if Path(info.path).exists() else None
    return log


def _plan_with_scene(
    folder: Path,
    log: Path | None,
    log_cfg: LogConfig | None,
    cfg: ManipConfig,
    robot,
    door,
    palm0: np.ndarray,
    grasp_t: int,
    opening: pd.DataFrame,
    qs: np.ndarray,
    open_ns: int | None,
) -> dict:
    """Plan the opening on the perceived scene and score the executed motion's clearance; the
    planned waypoints are under ``_path``. With the joint states, the plan starts from the IK
    solution of the grasp nearest the configuration the robot grasped in (at ``grasp_t``)."""
    from doorlog.geometry.ik import WholeBodyIK
    from doorlog.manip.collision_scene import configurations, perceived_scene
    from doorlog.manip.replan import executed_clearance, replan_clear
    from doorlog.manip.signals import read_signals

    rc = cfg.replan
    ik = WholeBodyIK(robot, None)
    start = ik.solve(palm0)
    out: dict = {}
    checker = None
    log = _log_path(folder, log)
    if rc.collisions and log is None:
        out["collision_status"] = "no log to map the scene from"
    elif rc.collisions:
        log_cfg = log_cfg or LogConfig()
        handle = palm0[:3, 3] + cfg.trajectory.grasp_offset_m * palm0[:3, 2]
        with open_log(log) as reader:
            sig = read_signals(reader, log_cfg.topics)
            scene = perceived_scene(folder, reader, log_cfg, sig, door, ik, handle, open_ns, rc)
        checker = scene.checker
        out["collision_status"] = scene.status
        if sig.joints is not None:
            grasped = configurations(sig, np.array([grasp_t]))[0]
            near = ik.solve(palm0, seeds=[grasped])
            start = near if near.reachable else start
        if scene.panel is not None:
            out.update(
                panel_source=scene.panel.source,
                panel_views=scene.panel.n_views,
                panel_thickness_m=float(scene.panel.size[0]),
                panel_width_m=float(scene.panel.size[1]),
                panel_height_m=float(scene.panel.size[2]),
            )
        if scene.scene is not None:
            out.update(map_frames=scene.scene.n_frames, map_voxels=len(scene.scene.points))
        if checker is not None and sig.joints is not None:
            t = opening.stamp_ns.to_numpy()
            frac = np.clip(np.abs(qs - qs[0]) / max(abs(qs.max() - qs.min()), 1e-9), 0.0, 1.0)
            out.update(executed_clearance(checker, configurations(sig, t), frac, t))
    else:
        out["collision_status"] = "collision checking off (replan.collisions: false)"
    path, summ = replan_clear(door, ik, start.values if start.reachable else None, checker, rc)
    out.update(
        {
            f"planned_{k}" if k not in ("kind", "amount", "status", "planner") else k: v
            for k, v in summ.items()
        }
    )
    if checker is None and rc.collisions and summ["status"] == "ok":
        out["status"] = f"unchecked for collisions: {out['collision_status']}"
    out["_path"] = path
    return out


def run_replan(
    folder: Path,
    urdf: Path | None = None,
    cfg: ManipConfig | None = None,
    log: Path | None = None,
    log_cfg: LogConfig | None = None,
) -> StageOutput:
    """Replan the executed opening under the door's TSR: ``replan.parquet`` (joint path),
    ``replan_summary.parquet`` (planned vs executed, compliance) and ``compliance.parquet``.

    The door's model is the articulation stage's fit (``articulation.json``): one fit per door.
    The IK's robot is ``urdf``, else the log's URDF, else doorlog's HSR model."""
    from doorlog.articulation.models import model_from_params
    from doorlog.manip import compliance
    from doorlog.manip.replan import door_tsr_from_model, score_executed

    cfg = cfg or ManipConfig()
    res = StageOutput()
    tpath = folder / "trajectory.parquet"
    if not tpath.is_file():
        raise DoorlogError(
            f"{tpath}: missing (run `doorlog trajectories LOG --out {folder}` first)"
        )
    traj = read_table(tpath, TRAJECTORY)
    row: dict = {"status": "ok"}
    path = REPLAN.empty()
    comp = COMPLIANCE.empty()
    unl = folder / "unlatch.parquet"
    open_ns = grasp_ns = None
    push = False
    if unl.is_file():
        u = read_table(unl, UNLATCH).iloc[0]
        push = u.direction == "push"
        open_ns = int(u.open_ns) if pd.notna(u.open_ns) else None
        grasp_ns = int(u.grasp_ns) if pd.notna(u.grasp_ns) else None
    if not len(traj) or traj.source.iloc[0] != "robot_fk":
        row["status"] = "no robot opening to replan (no grasp, or a human demonstration)"
    else:
        opening = traj[traj.stamp_ns >= open_ns] if open_ns is not None else traj
        if len(opening) < 10:
            row["status"] = "the handle track ends before the door moved (gripper slip?)"
        else:
            art = _articulation(folder)
            model, params = art.model, art.params
            if art.fitted:
                fitted = model_from_params(model, params)
                row.update(model=model, posterior=art.posterior[model])
            if not art.fitted:
                row["status"] = f"no door model to replan on (articulation: {art.status})"
            elif model == "rigid":
                row["status"] = "the door did not move"
            else:
                # the whole executed opening, in the model's configuration (its q_range spans
                # only the points the articulation stage fitted, one per 5 mm of motion)
                qs = fitted.configuration(opening[["x", "y", "z"]].to_numpy())
                amount = float(qs.max() - qs.min())
                palms = _palm_matrices(opening)
                # the TSR holds the hand as it grasped the closed door (before any lever turn)
                at_grasp = traj[traj.stamp_ns >= grasp_ns] if grasp_ns is not None else traj
                palm0 = _palm_matrices(at_grasp.iloc[:1])[0]
                door = door_tsr_from_model(
                    model, params, palm0, cfg.trajectory.grasp_offset_m, amount, push
                )
                robot = _replan_robot(folder, log, urdf, log_cfg, res)
                row["robot"] = robot.source
                moving = np.abs(qs - qs[0]) > 0.02 * abs(amount)
                t_grasp = int(at_grasp.stamp_ns.iloc[0])
                scene = (folder, log, log_cfg, cfg, robot, door)
                row.update(_plan_with_scene(*scene, palm0, t_grasp, opening, qs, open_ns))
                # score the executed motion once the door moves (the lever may still be turning back
                # when the palm starts to move)
                row.update(score_executed(door, palms[moving], opening.stamp_ns.to_numpy()[moving]))
                path = row.pop("_path")
                if opening[["force_x", "force_y", "force_z"]].notna().any(axis=None):
                    comp = compliance.decompose(
                        opening[["x", "y", "z"]].to_numpy(),
                        opening[["force_x", "force_y", "force_z"]].to_numpy(),
                        model,
                        params,
                    )
                    comp.insert(0, "stamp_ns", opening.stamp_ns.to_numpy())
                    row.update(compliance.summary(comp))
    res.files += [
        write_table(REPLAN.complete(path), folder / REPLAN.file, REPLAN),
        write_table(REPLAN_SUMMARY.complete([row]), folder / REPLAN_SUMMARY.file, REPLAN_SUMMARY),
        write_table(comp, folder / COMPLIANCE.file, COMPLIANCE),
    ]
    res.summary = row
    return res
