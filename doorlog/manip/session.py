"""One robot session analysed: phases, unlatching, and the handle trajectory while grasped.

Tables (columns in ``docs/manip.md``): ``phases.parquet``, ``unlatch.parquet`` (one row),
``unlatch_attempts.parquet``, ``trajectory.parquet`` (the handle in odom while held: palm by FK
of the logged joints and odometry, plus the grasp offset along the palm z; compared with the TF the
log carries).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from doorlog.config import LogConfig
from doorlog.errors import TFLookupError
from doorlog.io.frame_table import load_tf
from doorlog.io.reader import LogReader
from doorlog.manip.config import ManipConfig
from doorlog.manip.kinematics import PoseSeries, palm_poses
from doorlog.manip.phases import Phases, find_phases, opening_start
from doorlog.manip.signals import JointSeries, WrenchSeries, read_signals
from doorlog.manip.unlatch import find_attempts, mechanism_of, push_or_pull
from doorlog.robot.hsr import HSRModel
from doorlog.schemas import ROBOT_TRAJECTORY, UNLATCH, UNLATCH_ATTEMPTS, WRENCH
from doorlog.util.geometry import matrix_to_quat


@dataclass
class SessionAnalysis:
    phases: pd.DataFrame
    unlatch: pd.DataFrame
    attempts: pd.DataFrame
    trajectory: pd.DataFrame
    warnings: list[str] = field(default_factory=list)
    wrench: pd.DataFrame = field(default_factory=lambda: WRENCH.empty())


def _nearest(src_t: np.ndarray, t: np.ndarray) -> np.ndarray:
    i = np.clip(np.searchsorted(src_t, t), 1, len(src_t) - 1)
    return np.where(np.abs(src_t[i - 1] - t) <= np.abs(src_t[i] - t), i - 1, i)


def _empty_unlatch(status: str) -> pd.DataFrame:
    row = dict.fromkeys(UNLATCH.names, np.nan)
    row.update(mechanism="unknown", direction="unknown", n_attempts=0, n_blocked=0, status=status)
    return pd.DataFrame([row], columns=UNLATCH.names)


@dataclass(frozen=True)
class _PalmWrench:
    """The wrist wrench in the palm frame (+z into the door), bias from just before the grasp."""

    t_ns: np.ndarray
    force: np.ndarray  # (N, 3), bias removed
    torque: np.ndarray  # (N, 3), bias removed
    pose_index: np.ndarray  # (N,) index of the palm pose nearest each wrench sample

    def table(self) -> pd.DataFrame:
        df = pd.DataFrame(np.column_stack([self.force, self.torque]), columns=WRENCH.names[1:])
        df.insert(0, "stamp_ns", self.t_ns)
        return df


def _hand_signal(js: JointSeries, cfg: ManipConfig) -> np.ndarray:
    """The hand joint's positions (NaN when the log lacks the joint)."""
    if cfg.phases.hand_joint in js.names:
        return js.col(cfg.phases.hand_joint)
    return np.full(len(js), np.nan)


def _palm_wrench(
    w: WrenchSeries, poses: PoseSeries, g0: int, cfg: ManipConfig, warnings: list[str]
) -> _PalmWrench:
    """``w`` (the logged wrench) rotated into the palm frame, minus its mean before ``g0``."""
    k = _nearest(poses.t_ns, w.t_ns)
    rot = poses.sensor_in_palm[k]
    f = np.einsum("nij,nj->ni", rot, w.force)
    tau = np.einsum("nij,nj->ni", rot, w.torque)
    pre = (w.t_ns >= g0 - int(cfg.unlatch.bias_window_s * 1e9)) & (w.t_ns < g0)
    if not pre.any():
        warnings.append("no wrench before the grasp: bias not compensated")
    bias = np.concatenate([f[pre].mean(0), tau[pre].mean(0)]) if pre.any() else np.zeros(6)
    return _PalmWrench(w.t_ns, f - bias[:3], tau - bias[3:], k)


def _unlatch(
    wr: _PalmWrench, poses: PoseSeries, phases: Phases, release: int, cfg: ManipConfig
) -> tuple[pd.DataFrame, pd.DataFrame, tuple[int, int] | None, int | None]:
    """Unlatch table, attempts, unlatch window (None without attempts) and opening start."""
    _, g1 = phases.grasp
    t, tau = wr.t_ns, wr.torque
    attempts = find_attempts(
        t, poses.palm[wr.pose_index, :3, :3], tau[:, 2], g1, release, cfg.unlatch
    )
    unlatch_end = int(attempts.end_ns.max()) if len(attempts) else g1
    unlatch_win = (int(attempts.start_ns.min()), unlatch_end) if len(attempts) else None
    open_ns = opening_start(poses.t_ns, poses.palm[:, :3, 3], unlatch_end, release, cfg.phases)
    direction, probe, mean_open = push_or_pull(
        t, wr.force[:, 2], unlatch_end, open_ns, release, cfg.unlatch
    )
    mechanism = mechanism_of(attempts)
    unlatch_df = pd.DataFrame(
        [
            {
                "mechanism": mechanism,
                "direction": direction,
                "n_attempts": len(attempts),
                "n_blocked": int(attempts.blocked.sum()) if len(attempts) else 0,
                "peak_abs_torque_nm": float(
                    np.abs(tau[(t >= g1) & (t < release), 2]).max(initial=0.0)
                ),
                "pull_probe_peak_n": probe,
                "open_force_mean_n": mean_open,
                "grasp_ns": g1,
                "open_ns": open_ns,
                "release_ns": phases.release_ns,
                "status": "ok" if mechanism != "unknown" else "every turn was blocked",
            }
        ],
        columns=UNLATCH.names,
    )
    return unlatch_df, attempts, unlatch_win, open_ns


def _held_trajectory(
    poses: PoseSeries, wr: _PalmWrench | None, g1: int, release: int, cfg: ManipConfig
) -> pd.DataFrame:
    """The handle while held (grasp end to release), without the TF comparison columns."""
    held = (poses.t_ns >= g1) & (poses.t_ns <= release)
    palm = poses.palm[held]
    handle = palm[:, :3, 3] + cfg.trajectory.grasp_offset_m * palm[:, :3, 2]
    k_hand = cfg.trajectory.hand_stiffness_n_per_m
    f_odom = np.full((len(palm), 3), np.nan)
    if wr is not None and len(palm):
        iw = _nearest(wr.t_ns, poses.t_ns[held])
        f_odom = np.einsum("nij,nj->ni", palm[:, :3, :3], wr.force[iw])
        if k_hand > 0:
            # the palm yields by F / k under the force F the door applies: the handle is at palm - F/k
            handle = handle - f_odom / k_hand
    q = matrix_to_quat(palm[:, :3, :3]) if len(palm) else np.zeros((0, 4))
    return pd.DataFrame(
        {
            "stamp_ns": poses.t_ns[held],
            "x": handle[:, 0],
            "y": handle[:, 1],
            "z": handle[:, 2],
            "palm_x": palm[:, 0, 3],
            "palm_y": palm[:, 1, 3],
            "palm_z": palm[:, 2, 3],
            "palm_qx": q[:, 0],
            "palm_qy": q[:, 1],
            "palm_qz": q[:, 2],
            "palm_qw": q[:, 3],
            "force_x": f_odom[:, 0],
            "force_y": f_odom[:, 1],
            "force_z": f_odom[:, 2],
        }
    )


def _compare_with_tf(
    traj: pd.DataFrame, reader: LogReader, log_cfg: LogConfig, cfg: ManipConfig, warnings: list[str]
) -> None:
    """Add the logged TF palm position and its distance to the FK palm to ``traj`` (in place)."""
    tf = load_tf(reader, log_cfg) if len(traj) else None
    tf_xyz = np.full((len(traj), 3), np.nan)
    if tf is not None:
        try:
            m = tf.lookup_many(
                cfg.trajectory.odom_frame, cfg.trajectory.palm_frame, traj.stamp_ns.to_numpy()
            )
            tf_xyz = m[:, :3, 3]
        except TFLookupError as exc:
            warnings.append(f"palm TF not comparable: {exc}")
    traj["tf_palm_x"], traj["tf_palm_y"], traj["tf_palm_z"] = tf_xyz.T
    traj["fk_tf_error_m"] = np.linalg.norm(
        traj[["palm_x", "palm_y", "palm_z"]].to_numpy() - tf_xyz, axis=1
    )
    traj["source"] = "robot_fk"


def analyse_session(
    reader: LogReader,
    log_cfg: LogConfig | None = None,
    cfg: ManipConfig | None = None,
    model: HSRModel | None = None,
) -> SessionAnalysis:
    log_cfg = log_cfg or LogConfig()
    cfg = cfg or ManipConfig()
    sig = read_signals(reader, log_cfg.topics)
    warnings = list(reader.warnings)
    empty_traj = ROBOT_TRAJECTORY.empty()
    empty_att = UNLATCH_ATTEMPTS.empty()
    if sig.joints is None or len(sig.joints) < 3:
        ph = pd.DataFrame(columns=["phase", "start_ns", "end_ns", "duration_s", "status"])
        return SessionAnalysis(
            ph, _empty_unlatch("no joint states"), empty_att, empty_traj, warnings
        )
    if model is None:  # the log's own URDF, else doorlog's HSR model
        from doorlog.robot.description import resolve

        model = resolve(reader, log_cfg.topics.robot_description, warn=warnings.append).model()
    poses = palm_poses(sig, model)
    phases = find_phases(sig.joints.t_ns, _hand_signal(sig.joints, cfg), cfg.phases)
    if phases.grasp is None:
        return SessionAnalysis(
            phases.table(), _empty_unlatch(phases.status), empty_att, empty_traj, warnings
        )
    g0, g1 = phases.grasp
    release = phases.release_ns if phases.release_ns is not None else phases.end_ns
    wr = _palm_wrench(sig.wrench, poses, g0, cfg, warnings) if sig.wrench is not None else None
    if wr is None:
        unlatch_df, attempts, unlatch_win = _empty_unlatch("no wrench topic"), empty_att, None
        open_ns = opening_start(poses.t_ns, poses.palm[:, :3, 3], g1, release, cfg.phases)
    else:
        unlatch_df, attempts, unlatch_win, open_ns = _unlatch(wr, poses, phases, release, cfg)
    if open_ns is None:
        warnings.append("the door never moved while grasped")
    phases = replace(phases, open_ns=open_ns)
    traj = _held_trajectory(poses, wr, g1, release, cfg)
    _compare_with_tf(traj, reader, log_cfg, cfg, warnings)
    out = SessionAnalysis(
        phases.table(unlatch_win), unlatch_df, attempts, ROBOT_TRAJECTORY.complete(traj), warnings
    )
    if wr is not None:
        out.wrench = wr.table()
    return out
