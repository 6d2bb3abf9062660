"""Whole-body inverse kinematics of the HSR with Pinocchio.

Variables: the planar base (x, y, yaw in odom), ``arm_lift_joint`` (``torso_lift_joint`` follows
it, x 0.5 as its URDF mimic says), ``arm_flex_joint``, ``arm_roll_joint``, ``wrist_flex_joint``,
``wrist_roll_joint``. The model is the project's own (:class:`doorlog.robot.HSRModel`) or one from
a user URDF, reduced to these joints (the rest locked at zero). The solver is Levenberg-Marquardt
on the frame Jacobian (``log6`` error, damping growing with the error), projected onto the joint
limits with an active set; it runs from a few seeds (the first: base behind the goal, facing its
approach axis) and stops at the first within tolerance. A goal is *reachable* when the residual is
within ``position_tolerance`` and ``orientation_tolerance_deg``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from doorlog.errors import DoorlogError
from doorlog.geometry.config import IKConfig
from doorlog.robot.description import RobotDescription
from doorlog.util.geometry import rotation_deg

ARM_JOINTS: tuple[str, ...] = (
    "arm_lift_joint",
    "arm_flex_joint",
    "arm_roll_joint",
    "wrist_flex_joint",
    "wrist_roll_joint",
)
VARIABLES: tuple[str, ...] = ("base_x", "base_y", "base_yaw", *ARM_JOINTS)
TORSO = "torso_lift_joint"


@dataclass(frozen=True)
class IKResult:
    """Solution (``VARIABLES`` order; ``torso_lift_joint`` in ``joints``), residuals, verdict."""

    values: np.ndarray
    joints: dict[str, float]
    position_error: float  # m
    orientation_error_deg: float
    reachable: bool
    iterations: int
    seeds_tried: int
    seconds: float
    achieved: np.ndarray = field(repr=False)  # 4x4 frame pose of the solution


class WholeBodyIK:
    """IK for a frame of the HSR (default ``hand_palm_link``) over base and arm joints."""

    def __init__(
        self, urdf: str | Path | RobotDescription | None = None, config: IKConfig | None = None
    ) -> None:
        """``urdf``: a URDF file, a :class:`RobotDescription` (e.g. the log's), or None for
        doorlog's HSR model."""
        import pinocchio as pin

        from doorlog.robot import HSRModel

        self.pin = pin
        self.cfg = config or IKConfig()
        try:
            hsr = urdf.model() if isinstance(urdf, RobotDescription) else HSRModel(urdf)
        except (OSError, ValueError, RuntimeError) as exc:
            where = urdf.where if isinstance(urdf, RobotDescription) else urdf
            raise DoorlogError(f"cannot build a robot model from {where}: {exc}") from None
        full = hsr.model
        missing = [j for j in ARM_JOINTS if not full.existJointName(j)]
        if missing:
            raise DoorlogError(f"robot model lacks joint(s) {', '.join(missing)}")
        if not full.existFrame(self.cfg.frame):
            raise DoorlogError(f"robot model has no frame {self.cfg.frame!r}")
        keep = {"root_joint", *ARM_JOINTS, TORSO}
        lock = [i for i in range(1, full.njoints) if full.names[i] not in keep]
        self.model = pin.buildReducedModel(full, lock, pin.neutral(full))
        self.data = self.model.createData()
        self.fid = self.model.getFrameId(self.cfg.frame)
        m = self.model
        self._iq = [m.joints[m.getJointId(j)].idx_q for j in ARM_JOINTS]
        self._iv = [m.joints[m.getJointId(j)].idx_v for j in ARM_JOINTS]
        self._base_q = m.joints[m.getJointId("root_joint")].idx_q
        self._base_v = m.joints[m.getJointId("root_joint")].idx_v
        mim = hsr.mimic.get(TORSO)
        if m.existJointName(TORSO):
            jt = m.joints[m.getJointId(TORSO)]
            self._torso = (jt.idx_q, jt.idx_v)
            if mim is None or mim[0] != "arm_lift_joint":
                mim = ("arm_lift_joint", 0.5, 0.0)
            self._torso_mult, self._torso_off = float(mim[1]), float(mim[2])
        else:
            self._torso = None
            self._torso_mult, self._torso_off = 0.0, 0.0
        lo = np.array([m.lowerPositionLimit[i] for i in self._iq])
        hi = np.array([m.upperPositionLimit[i] for i in self._iq])
        self.lower = np.concatenate([[-np.inf, -np.inf, -np.inf], lo])
        self.upper = np.concatenate([[np.inf, np.inf, np.inf], hi])
        self._rng = np.random.default_rng(self.cfg.seed)

    # -- kinematics -------------------------------------------------------------------------
    def q_of(self, values: np.ndarray) -> np.ndarray:
        """Pinocchio configuration of a variable vector (``VARIABLES`` order)."""
        q = self.pin.neutral(self.model)
        b = self._base_q
        q[b : b + 4] = (values[0], values[1], math.cos(values[2]), math.sin(values[2]))
        for k, i in enumerate(self._iq):
            q[i] = values[3 + k]
        if self._torso is not None:
            q[self._torso[0]] = self._torso_mult * values[3] + self._torso_off
        return q

    def joints_of(self, values: np.ndarray) -> dict[str, float]:
        out = dict(zip(VARIABLES, map(float, values), strict=True))
        if self._torso is not None:
            out[TORSO] = self._torso_mult * float(values[3]) + self._torso_off
        return out

    def fk(self, values: np.ndarray) -> np.ndarray:
        """4x4 pose in odom of the IK frame."""
        pin = self.pin
        pin.forwardKinematics(self.model, self.data, self.q_of(values))
        return pin.updateFramePlacement(self.model, self.data, self.fid).homogeneous.copy()

    def _jacobian(self, values: np.ndarray, q: np.ndarray) -> np.ndarray:
        """6 x 8 local-frame Jacobian of the IK frame w.r.t. the variables."""
        pin = self.pin
        j = pin.computeFrameJacobian(self.model, self.data, q, self.fid, pin.LOCAL)
        c, s = math.cos(values[2]), math.sin(values[2])
        bv = self._base_v
        out = np.empty((6, 8))
        out[:, 0] = c * j[:, bv] - s * j[:, bv + 1]  # d/d x_odom (planar velocity is local)
        out[:, 1] = s * j[:, bv] + c * j[:, bv + 1]
        out[:, 2] = j[:, bv + 2]
        for k, i in enumerate(self._iv):
            out[:, 3 + k] = j[:, i]
        if self._torso is not None:
            out[:, 3] += self._torso_mult * j[:, self._torso[1]]
        return out

    # -- solving ----------------------------------------------------------------------------
    def seeds(self, goal: np.ndarray) -> list[np.ndarray]:
        """Start points: base behind the goal facing its approach axis, arm stretched forward."""
        cfg = self.cfg
        z = goal[:3, 2].copy()
        z[2] = 0.0
        if np.linalg.norm(z) < 1e-6:
            z = goal[:3, 0].copy()
            z[2] = 0.0
        z = z / max(np.linalg.norm(z), 1e-9)
        yaw = math.atan2(z[1], z[0])
        left = np.array([-z[1], z[0], 0.0])
        lift = float(np.clip(goal[2, 3] - 0.75, self.lower[3], self.upper[3]))
        out = []
        arms = [(-math.pi / 2, 0.0, -math.pi / 2 * 0.0), (-1.0, 0.0, -0.5), (-2.0, 0.0, 0.4)]
        for flex, roll, wflex in arms:
            base = goal[:3, 3] - cfg.base_standoff * z - 0.08 * left
            out.append(np.array([base[0], base[1], yaw, lift, flex, roll, wflex, 0.0]))
        while len(out) < cfg.n_seeds:
            r = self._rng
            base = goal[:3, 3] - r.uniform(0.4, 0.9) * z + r.uniform(-0.2, 0.2) * left
            arm = r.uniform(self.lower[3:], self.upper[3:])
            out.append(np.array([base[0], base[1], yaw + r.uniform(-0.6, 0.6), *arm]))
        return out[: max(cfg.n_seeds, 1)]

    def _errors(self, cur: np.ndarray, goal: np.ndarray) -> tuple[float, float]:
        dp = float(np.linalg.norm(cur[:3, 3] - goal[:3, 3]))
        return dp, rotation_deg(cur[:3, :3].T @ goal[:3, :3])

    def _solve_from(self, goal_se3, x: np.ndarray) -> tuple[np.ndarray, int]:
        pin, cfg = self.pin, self.cfg
        lo, hi = self.lower, self.upper
        x = np.clip(x, lo, hi)
        tol_p, tol_r = cfg.position_tolerance, math.radians(cfg.orientation_tolerance_deg)
        it, best, stale = 0, math.inf, 0
        while it < cfg.max_iterations:
            it += 1
            q = self.q_of(x)
            pin.forwardKinematics(self.model, self.data, q)
            cur = pin.updateFramePlacement(self.model, self.data, self.fid)
            i_m_d = cur.actInv(goal_se3)
            err = pin.log6(i_m_d).vector
            if np.linalg.norm(err[:3]) < 0.2 * tol_p and np.linalg.norm(err[3:]) < 0.2 * tol_r:
                break
            e2 = float(err @ err)
            stale = stale + 1 if e2 > 0.98 * best else 0
            best = min(best, e2)
            if stale >= 10:  # stuck (limits or out of reach): next seed
                break
            jac = pin.Jlog6(i_m_d.inverse()) @ self._jacobian(x, q)
            lam = cfg.damping + 0.05 * e2
            free = np.ones(8, bool)
            for _ in range(2):  # active set: joints at a limit pushed outwards are held
                jf = jac[:, free]
                step = np.zeros(8)
                step[free] = np.linalg.solve(jf.T @ jf + lam * np.eye(int(free.sum())), jf.T @ err)
                out = ((x <= lo + 1e-9) & (step < 0)) | ((x >= hi - 1e-9) & (step > 0))
                if not (out & free).any():
                    break
                free &= ~out
            big = np.max(np.abs(step))
            if big > cfg.step_limit:
                step *= cfg.step_limit / big
            x = np.clip(x + step, lo, hi)
        return x, it

    def solve(self, goal: np.ndarray, seeds: list[np.ndarray] | None = None) -> IKResult:
        """Solve for the 4x4 goal pose (odom) of the IK frame."""
        pin, cfg = self.pin, self.cfg
        t0 = time.perf_counter()
        goal = np.asarray(goal, float)
        goal_se3 = pin.SE3(goal[:3, :3], goal[:3, 3])
        best = None
        total = 0
        seeds = seeds if seeds is not None else self.seeds(goal)
        for n, s in enumerate(seeds, 1):
            x, it = self._solve_from(goal_se3, np.asarray(s, float))
            total += it
            cur = self.fk(x)
            dp, dr = self._errors(cur, goal)
            ok = dp <= cfg.position_tolerance and dr <= cfg.orientation_tolerance_deg
            score = dp / cfg.position_tolerance + dr / cfg.orientation_tolerance_deg
            if best is None or score < best[0]:
                best = (score, x, cur, dp, dr, ok, n)
            if ok:
                break
        _, x, cur, dp, dr, ok, n = best  # type: ignore[misc]
        x = x.copy()
        x[2] = math.atan2(math.sin(x[2]), math.cos(x[2]))
        return IKResult(x, self.joints_of(x), dp, dr, ok, total, n, time.perf_counter() - t0, cur)
