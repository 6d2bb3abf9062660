"""Session scripts: what the robot (or a person) does over time, sampled at the control rate.

Robot session (the thesis' sequence): look at the handle, approach, reach the grasp pose (gripper
7 cm before the handle along the handle frame's z, rolled 90 deg for a horizontal handle), close the
hand, unlatch (wrist turn; the wrong way is blocked and retried the other way), probe by pulling
(a push door blocks: the force rises, the robot pushes instead), open along the door's true motion
with a compliance error, release and retract. Human sessions: a person opens the door while the
robot watches (standing, or driving and panning its head for ``human-demo-moving``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from doorlog.robot.hsr import STATE_JOINTS, WHEEL_RADIUS, WHEEL_TREAD, BasePose, HSRModel, make_tf
from doorlog.robot.hsr import rpy_matrix as rpy
from doorlog.sim.config import SimConfig, WrenchConfig
from doorlog.sim.parts import Part
from doorlog.sim.scene import Door, Scene
from doorlog.sim.wrench import handle_force, lever_torque

GRASP_OFFSET = 0.07  # m before the handle along its z
PREGRASP_OFFSET = 0.17
J = {name: i for i, name in enumerate(STATE_JOINTS)}
GO_POSE = {
    "arm_lift_joint": 0.0,
    "arm_flex_joint": 0.0,
    "arm_roll_joint": -math.pi / 2,
    "wrist_flex_joint": -math.pi / 2,
    "wrist_roll_joint": 0.0,
    "hand_motor_joint": 0.0,
    "head_tilt_joint": -0.3,
}
HAND_OPEN, HAND_CLOSED = 1.0, 0.25
R0 = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])  # palm in base, wrist roll 0


@dataclass
class Timeline:
    """A session sampled at the control rate (``N`` ticks)."""

    t: np.ndarray  # (N,) s from the start
    base: np.ndarray  # (N, 3) x, y, yaw of base_footprint in odom
    joints: np.ndarray  # (N, len(STATE_JOINTS))
    door_id: str
    door_q: np.ndarray  # (N,) opening of the target door (rad or m)
    lever: np.ndarray  # (N,) lever/knob angle about the handle z (rad)
    phase: np.ndarray  # (N,) phase names
    force: np.ndarray  # (N, 3) contact force on the hand, odom (N)
    torque: np.ndarray  # (N, 3) contact torque on the hand, odom (Nm)
    actor: str  # robot | human
    push: bool
    events: list[dict] = field(default_factory=list)
    human: np.ndarray | None = None  # (N, 7): body x, y, yaw, hand x, y, z, contact

    def joint_dict(self, k: int) -> dict[str, float]:
        return dict(zip(STATE_JOINTS, self.joints[k].tolist(), strict=True))


def min_jerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s * s)


def grasp_pose(door: Door, q: float = 0.0, lever: float = 0.0) -> np.ndarray:
    """Gripper goal: handle frame, -0.07 m along z, rolled 90 deg when the handle is horizontal.

    The grasp turns with the lever (about the spindle) and moves with the door.
    """
    g0 = door.handle_frame(0.0, 0.0) @ make_tf(None, (0.0, 0.0, -GRASP_OFFSET))
    if door.handle.orientation == "horizontal":
        g0 = g0 @ make_tf(rpy(0.0, 0.0, math.pi / 2))
    if q == 0.0 and lever == 0.0:
        return g0
    m = door.panel_tf(q) @ door.lever_tf(lever) @ np.linalg.inv(door.panel_tf(0.0))
    return m @ g0


class PalmIK:
    """Whole-body IK for a horizontal approach: base x, y, yaw and arm lift place the palm; arm
    flex is fixed per session, wrist flex keeps the hand level, wrist roll sets the roll."""

    def __init__(self, model: HSRModel, height: float) -> None:
        self.model = model
        lo, hi = model.limits("arm_lift_joint")
        best = None
        for th in np.linspace(-2.4, -0.2, 45):
            p = self._palm0(th, 0.0)
            lift = height - p[2, 3]
            wf = -math.pi / 2 - th
            if 0.03 <= lift <= hi - 0.03 and -1.9 < wf < 1.2:
                if best is None or p[0, 3] > best[1]:
                    best = (th, p[0, 3])
        self.theta = float(best[0]) if best else -math.pi / 2
        self._cache: dict[float, np.ndarray] = {}

    def _palm0(self, theta: float, roll: float) -> np.ndarray:
        js = {
            "arm_flex_joint": theta,
            "wrist_flex_joint": -math.pi / 2 - theta,
            "wrist_roll_joint": roll,
        }
        return self.model.frame_pose(js, "hand_palm_link")

    def solve(self, goal: np.ndarray) -> tuple[np.ndarray, dict[str, float]]:
        """Base (x, y, yaw) and joints that put the palm at ``goal`` (z horizontal)."""
        a = goal[:3, 2]
        yaw = math.atan2(a[1], a[0])
        rz = rpy(0.0, 0.0, yaw)
        m = R0.T @ rz.T @ goal[:3, :3]
        roll = math.atan2(m[1, 0], m[0, 0])
        if roll < -1.9:
            roll += 2 * math.pi
        key = round(roll, 5)
        p0 = self._cache.get(key)
        if p0 is None:
            p0 = self._palm0(self.theta, roll)
            if len(self._cache) < 4096:
                self._cache[key] = p0
        lift = goal[2, 3] - p0[2, 3]
        xy = goal[:2, 3] - rz[:2, :2] @ p0[:2, 3]
        joints = {
            "arm_lift_joint": lift,
            "arm_flex_joint": self.theta,
            "arm_roll_joint": 0.0,
            "wrist_flex_joint": -math.pi / 2 - self.theta,
            "wrist_roll_joint": roll,
        }
        return np.array([xy[0], xy[1], yaw]), joints


def look_at(base: np.ndarray, lift: float, target: np.ndarray) -> tuple[float, float]:
    """Head pan and tilt that put ``target`` (odom) on the camera's optical axis (approximately)."""
    x, y, yaw = base
    c, s = math.cos(yaw), math.sin(yaw)
    d = target - np.array([x, y, 0.752 + 0.5 * lift])
    bx, by = c * d[0] + s * d[1], -s * d[0] + c * d[1]
    pan = math.atan2(by, bx)
    dx, dz = math.hypot(bx, by) - 0.02, d[2]
    rho = math.hypot(dx, dz)
    tilt = math.atan2(dz, dx) + math.asin(max(-1.0, min(1.0, -0.215 / max(rho, 0.22))))
    return float(np.clip(pan, -3.8, 1.7)), float(np.clip(tilt, -1.55, 0.5))


def _unwrap_interp(a: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
    d = b - a
    d[2] = (d[2] + math.pi) % (2 * math.pi) - math.pi
    return a[None, :] + s[:, None] * d[None, :]


def _phases(n: int, fractions: dict[str, float]) -> dict[str, tuple[int, int]]:
    cum = np.cumsum([0.0] + list(fractions.values()))
    idx = np.round(cum / cum[-1] * n).astype(int)
    return {k: (int(idx[i]), int(idx[i + 1])) for i, k in enumerate(fractions)}


def smooth_noise(rng: np.random.Generator, n: int, sigma: float, width: int) -> np.ndarray:
    """(n, 3) Gaussian-filtered white noise, standard deviation ``sigma`` per axis, kernel
    standard deviation ``width`` samples: the grasp's slowly varying drift."""
    raw = rng.normal(0, 1, (n + 4 * width, 3))
    ker = np.exp(-0.5 * (np.arange(-2 * width, 2 * width + 1) / width) ** 2)
    ker /= np.sqrt((ker**2).sum())
    out = np.stack([np.convolve(raw[:, i], ker, mode="same") for i in range(3)], 1)
    return sigma * out[2 * width : 2 * width + n]


def _start_pose(door: Door, rng: np.random.Generator, dist: tuple[float, float], side: float = 0.0):
    h = door.handle_frame()
    a = h[:3, 2]
    lat = np.array([-a[1], a[0], 0.0])
    d = float(rng.uniform(*dist))
    p = h[:3, 3] - a * d + lat * (side + rng.normal(0, 0.08))
    yaw = math.atan2(a[1], a[0]) + rng.normal(0, 0.05)
    return np.array([p[0], p[1], yaw])


def _wheels(base: np.ndarray, joints: np.ndarray) -> None:
    d = np.diff(base, axis=0, prepend=base[:1])
    dyaw = (d[:, 2] + math.pi) % (2 * math.pi) - math.pi
    fwd = np.cos(base[:, 2]) * d[:, 0] + np.sin(base[:, 2]) * d[:, 1]
    joints[:, J["base_l_drive_wheel_joint"]] = (
        np.cumsum(fwd - dyaw * WHEEL_TREAD / 2) / WHEEL_RADIUS
    )
    joints[:, J["base_r_drive_wheel_joint"]] = (
        np.cumsum(fwd + dyaw * WHEEL_TREAD / 2) / WHEEL_RADIUS
    )


def _fill_head(tl: Timeline, door: Door, pan_extra: np.ndarray | None = None) -> None:
    for k in range(len(tl.t)):
        target = door.handle_frame(float(tl.door_q[k]), float(tl.lever[k]))[:3, 3]
        pan, tilt = look_at(tl.base[k], tl.joints[k, J["arm_lift_joint"]], target)
        if pan_extra is not None:
            pan += float(pan_extra[k])
        tl.joints[k, J["head_pan_joint"]] = pan
        tl.joints[k, J["head_tilt_joint"]] = tilt


ROBOT_PHASES = {
    "look": 0.08,
    "approach": 0.22,
    "reach": 0.12,
    "close": 0.05,
    "unlatch": 0.13,
    "probe": 0.06,
    "open": 0.26,
    "release": 0.08,
}
ARM_JOINTS = (
    "arm_lift_joint",
    "arm_flex_joint",
    "arm_roll_joint",
    "wrist_flex_joint",
    "wrist_roll_joint",
)


def _phase_names(n: int, ph: dict[str, tuple[int, int]], last: str) -> np.ndarray:
    """Phase name per tick; the last tick belongs to phase ``last``."""
    phase = np.empty(n, dtype=object)
    for name, (a, b) in ph.items():
        phase[a:b] = name
    phase[n - 1] = last
    return phase


def _go_pose_joints(n: int) -> np.ndarray:
    """Joint positions (N, len(STATE_JOINTS)), all ticks in the go pose."""
    joints = np.zeros((n, len(STATE_JOINTS)))
    for name, v in GO_POSE.items():
        if name in J:
            joints[:, J[name]] = v
    return joints


@dataclass
class _RobotTrack:
    """The arrays a robot session fills, phase by phase, and the IK that drives the palm."""

    ph: dict[str, tuple[int, int]]
    ik: PalmIK
    g0: np.ndarray  # grasp pose with the door closed
    base: np.ndarray
    joints: np.ndarray
    door_q: np.ndarray
    lever: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    events: list[dict] = field(default_factory=list)

    @classmethod
    def at_rest(
        cls, ph: dict[str, tuple[int, int]], ik: PalmIK, g0: np.ndarray, n: int
    ) -> _RobotTrack:
        """``n`` ticks at the origin in the go pose, the door closed, no contact."""
        base, force, torque = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        door_q, lever = np.zeros(n), np.zeros(n)
        return cls(ph, ik, g0, base, _go_pose_joints(n), door_q, lever, force, torque)

    @property
    def n(self) -> int:
        return len(self.base)

    def put(self, k: int, b: np.ndarray, js: dict[str, float]) -> None:
        """Set base and (some) joints at tick ``k``."""
        self.base[k] = b
        for name, v in js.items():
            self.joints[k, J[name]] = v

    def event(self, tick: int, event: str, value: str = "") -> None:
        self.events.append({"tick": tick, "event": event, "value": value})


def _look_and_approach(tr: _RobotTrack, start: np.ndarray) -> None:
    """Look from the start pose, then drive to the pre-grasp stand pose; the arm unfolds in the
    second half of the approach and the hand opens."""
    base, joints = tr.base, tr.joints
    pre = tr.g0 @ make_tf(None, (0.0, 0.0, -(PREGRASP_OFFSET - GRASP_OFFSET)))
    b_pre, j_pre = tr.ik.solve(pre)
    a, b = tr.ph["look"]
    base[a:b] = start
    a, b = tr.ph["approach"]
    s = min_jerk((np.arange(a, b) - a) / max(b - a - 1, 1))
    base[a:b] = _unwrap_interp(start, b_pre, s)
    s2 = min_jerk((np.arange(a, b) - a - 0.4 * (b - a)) / max(0.6 * (b - a) - 1, 1))
    for name in ARM_JOINTS:
        v0 = GO_POSE.get(name, 0.0)
        joints[a:b, J[name]] = v0 + s2 * (j_pre[name] - v0)
    joints[a:b, J["hand_motor_joint"]] = HAND_OPEN * s2
    joints[b:, J["hand_motor_joint"]] = HAND_OPEN
    tr.event(a, "approach")


def _reach_and_close(tr: _RobotTrack) -> None:
    """Move the palm from pre-grasp to grasp along the handle z, then close the hand."""
    g0, joints = tr.g0, tr.joints
    a, b = tr.ph["reach"]
    for k in range(a, b):
        s = float(min_jerk(np.array((k - a) / max(b - a - 1, 1))))
        goal = g0 @ make_tf(None, (0.0, 0.0, -(PREGRASP_OFFSET - GRASP_OFFSET) * (1 - s)))
        tr.put(k, *tr.ik.solve(goal))
    b_grasp, j_grasp = tr.ik.solve(g0)
    tr.event(b, "grasp_pose")
    a, b = tr.ph["close"]
    for k in range(a, tr.n):
        tr.put(k, b_grasp, j_grasp)
    s = min_jerk((np.arange(a, b) - a) / max(b - a - 1, 1))
    joints[a:b, J["hand_motor_joint"]] = HAND_OPEN + s * (HAND_CLOSED - HAND_OPEN)
    joints[b:, J["hand_motor_joint"]] = HAND_CLOSED
    tr.event(b, "grasped")


def _unlatch_command(
    tr: _RobotTrack, door: Door, rng: np.random.Generator, wc: WrenchConfig
) -> tuple[np.ndarray, np.ndarray, int]:
    """Commanded wrist turn and blocked flags over the unlatch phase, and the turn's sign.

    A lever turned the wrong way first is blocked: the wrist turns until the torque exceeds the
    threshold, back, then the right way."""
    a, b = tr.ph["unlatch"]
    u_max = 0.7 if door.latch == "lever" else 0.9
    first = int(rng.choice([-1, 1]))
    blocked_first = door.latch == "lever" and first != door.unlatch_dir
    cmd = np.zeros(b - a)
    blocked = np.zeros(b - a, bool)
    m = b - a
    d, k0 = first, 0
    if blocked_first:
        tau_th = wc.torque_threshold
        a_block = (tau_th * 1.15 - wc.lever_preload) / wc.blocked_stiffness
        k1, k2 = int(0.25 * m), int(0.4 * m)
        cmd[:k1] = first * a_block * min_jerk(np.arange(k1) / max(k1 - 1, 1))
        cmd[k1:k2] = first * a_block * (1 - min_jerk((np.arange(k2 - k1)) / max(k2 - k1 - 1, 1)))
        blocked[:k2] = True
        tr.event(a + k1, "unlatch_blocked", str(first))
        d, k0 = -first, k2
    k3 = k0 + int(0.75 * (m - k0))
    cmd[k0:k3] = d * u_max * min_jerk(np.arange(k3 - k0) / max(k3 - k0 - 1, 1))
    cmd[k3:] = d * u_max
    tr.event(a + k3, "unlatched", str(d))
    return cmd, blocked, d


def _unlatch(tr: _RobotTrack, door: Door, rng: np.random.Generator, wc: WrenchConfig) -> float:
    """Turn the lever or knob (if the door has one); returns the lever angle held afterwards."""
    a, b = tr.ph["unlatch"]
    if door.latch not in ("lever", "knob"):
        tr.event(a, "no_latch_mechanism", door.latch)
        return 0.0
    lever = tr.lever
    cmd, blocked, d = _unlatch_command(tr, door, rng, wc)
    hold = d * (0.7 if door.latch == "lever" else 0.9)
    lever[a:b] = np.where(blocked, 0.0, cmd)
    lever[b:] = hold
    tq = -lever_torque(cmd, blocked, wc)
    for k in range(a, b):
        tr.put(k, *tr.ik.solve(grasp_pose(door, 0.0, float(lever[k]))))
        # wrist roll carries the commanded turn also when the lever is blocked
        tr.joints[k, J["wrist_roll_joint"]] += cmd[k - a] - lever[k]
        tr.torque[k] = tq[k - a] * tr.g0[:3, 2]
    b_hold, j_hold = tr.ik.solve(grasp_pose(door, 0.0, hold))
    for k in range(b, tr.n):
        tr.put(k, b_hold, j_hold)
    return hold


def _probe(tr: _RobotTrack, door: Door, wc: WrenchConfig) -> int:
    """Pull; a push door blocks (the force rises and falls). Returns the tick the door starts
    opening from (the probe's start, or the open phase's for a push door)."""
    a, b = tr.ph["probe"]
    if not door.push:
        tr.event(a, "pull", "pull")
        return a
    pull_dir = -tr.g0[:3, 2]  # towards the robot
    m = b - a
    k1 = int(0.7 * m)
    f = np.zeros(m)
    f[:k1] = wc.force_threshold * 1.1 * np.arange(k1) / max(k1 - 1, 1)
    f[k1:] = wc.force_threshold * 1.1 * (1 - np.arange(m - k1) / max(m - k1 - 1, 1))
    tr.force[a:b] = -f[:, None] * pull_dir  # the stop holds the hand back
    tr.event(a + k1, "pull_blocked", "push")
    return tr.ph["open"][0]


def _door_motion(tr: _RobotTrack, door: Door, m0: int, hold: float, wc: WrenchConfig) -> int:
    """Opening profile of the door from tick ``m0`` (after a magnet break-away) and the lever's
    return to rest; returns the break-away length in ticks."""
    n, lever = tr.n, tr.lever
    m1 = tr.ph["open"][1]
    span = m1 - m0
    q = np.zeros(span)
    brk = int(0.12 * span) if door.latch == "magnet" else 0
    q[brk:] = door.opening * min_jerk(np.arange(span - brk) / max(span - brk - 1, 1))
    tr.door_q[m0:m1] = q
    tr.door_q[m1:] = door.opening
    if hold:
        # once the latch bolt is clear the wrist turns back and the lever returns to rest
        r0 = m0 + brk + int(0.1 * span)
        r1 = r0 + max(int(0.1 * span), 1)
        lever[r0:r1] = hold * (1 - min_jerk(np.arange(r1 - r0) / max(r1 - r0 - 1, 1)))
        lever[r1:] = 0.0
        ub = tr.ph["unlatch"][1]
        tq = -lever_torque(lever[ub:], np.zeros(n - ub, bool), wc)
        tr.torque[ub:] = tq[:, None] * tr.g0[:3, 2]
    return brk


def _handle_force_mag(
    tr: _RobotTrack, door: Door, m0: int, brk: int, dt: float, wc: WrenchConfig
) -> np.ndarray:
    """Magnitude of the force on the handle: none before the door moves, the magnet's
    break-away force first."""
    n, m1 = tr.n, tr.ph["open"][1]
    qdot = np.gradient(tr.door_q, dt)
    f_mag = handle_force(door, tr.door_q, qdot, wc)
    moving = (np.arange(n) >= m0) & (np.arange(n) < m1)
    f_mag = np.where(moving | (np.arange(n) >= m1), f_mag, 0.0)
    if brk:
        f_mag[m0 : m0 + brk] = wc.magnet_force * min_jerk(np.arange(brk) / max(brk - 1, 1))
        tr.event(m0 + brk, "magnet_released")
    tr.event(m0 + brk, "door_moving")
    return f_mag


def _follow_door(
    tr: _RobotTrack, door: Door, m0: int, f_mag: np.ndarray, drift: np.ndarray, wc: WrenchConfig
) -> None:
    """From tick ``m0`` the palm follows the handle with a compliance error, then releases the
    handle and retracts; before ``m0`` (a blocked probe) it yields a little under the force."""
    force, lever = tr.force, tr.lever
    m1 = tr.ph["open"][1]
    rel_a, rel_b = tr.ph["release"]
    for k in range(m0, tr.n):
        qk = float(tr.door_q[k])
        g = grasp_pose(door, qk, float(lever[k]))
        # motion direction of the handle at k
        g2 = grasp_pose(door, qk + (1e-3 if door.joint == "revolute" else 1e-4), float(lever[k]))
        tan = g2[:3, 3] - g[:3, 3]
        tan /= np.linalg.norm(tan)
        if k < rel_a or k < m1:
            force[k] = -f_mag[k] * tan
        e = force[k] / wc.compliance + drift[k]
        g = g.copy()
        g[:3, 3] += e
        if k >= rel_a:
            s = float((k - rel_a) / max(rel_b - rel_a - 1, 1))
            if s > 0.35:
                lever[k] = 0.0
                tr.torque[k] = 0.0
                force[k] = 0.0
                back = 0.12 * float(min_jerk(np.array((s - 0.35) / 0.65)))
                g = grasp_pose(door, qk, 0.0) @ make_tf(None, (0.0, 0.0, -back))
            opened = min(s / 0.35, 1.0)
            tr.joints[k, J["hand_motor_joint"]] = HAND_CLOSED + opened * (HAND_OPEN - HAND_CLOSED)
        tr.put(k, *tr.ik.solve(g))
    for k in range(tr.ph["probe"][0], m0):  # blocked probe: the palm yields a little
        g = grasp_pose(door, 0.0, float(lever[k])).copy()
        g[:3, 3] += force[k] / wc.compliance * 0.3 + drift[k]
        tr.put(k, *tr.ik.solve(g))
    tr.event(rel_a, "release")


def robot_session(
    scene: Scene, door: Door, cfg: SimConfig, rng: np.random.Generator, model: HSRModel
) -> Timeline:
    """The robot opens ``door``."""
    sc, wc = cfg.session, cfg.wrench
    n = int(round(sc.duration * sc.control_rate)) + 1
    t = np.arange(n) / sc.control_rate
    ph = _phases(n, ROBOT_PHASES)
    phase = _phase_names(n, ph, "release")
    g0 = grasp_pose(door)
    ik = PalmIK(model, g0[2, 3])
    tr = _RobotTrack.at_rest(ph, ik, g0, n)
    # the random draws happen in this order: start pose, unlatch direction, drift
    start = _start_pose(door, rng, sc.start_distance)
    _look_and_approach(tr, start)
    _reach_and_close(tr)
    hold = _unlatch(tr, door, rng, wc)
    m0 = _probe(tr, door, wc)
    brk = _door_motion(tr, door, m0, hold, wc)
    f_mag = _handle_force_mag(tr, door, m0, brk, 1.0 / sc.control_rate, wc)
    drift = smooth_noise(rng, n, wc.drift, int(sc.control_rate * 0.5))
    _follow_door(tr, door, m0, f_mag, drift, wc)
    _wheels(tr.base, tr.joints)
    tl = Timeline(
        t,
        tr.base,
        tr.joints,
        door.id,
        tr.door_q,
        tr.lever,
        phase,
        tr.force,
        tr.torque,
        "robot",
        door.push,
        tr.events,
    )
    _fill_head(tl, door)
    return tl


def human_session(
    scene: Scene, door: Door, cfg: SimConfig, rng: np.random.Generator, moving: bool
) -> Timeline:
    """A person opens ``door``; the robot watches (and drives/pans when ``moving``)."""
    sc = cfg.session
    n = int(round(sc.duration * sc.control_rate)) + 1
    t = np.arange(n) / sc.control_rate
    ph = _phases(
        n, {"idle": 0.1, "reach": 0.12, "unlatch": 0.1, "open": 0.45, "release": 0.13, "leave": 0.1}
    )
    phase = _phase_names(n, ph, "leave")
    free = 1.0 if door.hinge in ("left", None) else -1.0
    start = _start_pose(
        door, rng, (sc.start_distance[0] + 0.5, sc.start_distance[1] + 0.7), side=0.35 * free
    )
    base = np.repeat(start[None, :], n, 0)
    pan_extra = None
    if moving:
        c, s = math.cos(start[2]), math.sin(start[2])
        w = 2 * math.pi / max(sc.duration, 1e-3)
        lat = 0.35 * np.sin(w * t)
        fwd = 0.15 * np.sin(2 * w * t)
        base[:, 0] += c * fwd - s * lat
        base[:, 1] += s * fwd + c * lat
        base[:, 2] += 0.15 * np.sin(1.5 * w * t)
        pan_extra = 0.25 * np.sin(3 * w * t)
    joints = _go_pose_joints(n)
    door_q, lever = np.zeros(n), np.zeros(n)
    events: list[dict] = []
    a, b = ph["unlatch"]
    if door.latch in ("lever", "knob"):
        d = door.unlatch_dir or int(rng.choice([-1, 1]))
        u = (0.7 if door.latch == "lever" else 0.9) * d
        lever[a:b] = u * min_jerk((np.arange(a, b) - a) / max(0.6 * (b - a), 1))
        lever[b:] = u
        events.append({"tick": a, "event": "unlatch", "value": str(d)})
    oa, ob = ph["open"]
    door_q[oa:ob] = door.opening * min_jerk((np.arange(oa, ob) - oa) / max(ob - oa - 1, 1))
    door_q[ob:] = door.opening
    ra, rb = ph["release"]
    r0 = oa + int(0.12 * (ob - oa))
    r1 = r0 + max(int(0.1 * (ob - oa)), 1)
    lever[r0:r1] = lever[r0 - 1] * (1 - min_jerk(np.arange(r1 - r0) / max(r1 - r0 - 1, 1)))
    lever[r1:] = 0.0
    events.append({"tick": oa, "event": "door_moving", "value": "push" if door.push else "pull"})
    events.append({"tick": ra, "event": "release", "value": ""})
    # the person: stands beside the handle on the free-edge side, follows the door
    human = np.zeros((n, 7))
    for k in range(n):
        hf = door.handle_frame(float(door_q[k]), float(lever[k]))
        hp, a_in = hf[:3, 3], hf[:3, 2]
        side = door.panel_tf(float(door_q[k]))[:3, 1] * free  # from the hinge to the free edge
        side[2] = 0.0
        body = hp - a_in * 0.45 + side * 0.3
        rest = body + side * 0.05 - a_in * 0.05
        rest[2] = 0.85
        ka, kb = ph["reach"]
        if k < ka or k >= ph["leave"][0]:
            w_ = 0.0
        elif k < kb:
            w_ = float(min_jerk(np.array((k - ka) / max(kb - ka, 1))))
        elif k >= ra:
            w_ = 1.0 - float(min_jerk(np.array((k - ra) / max(rb - ra, 1))))
        else:
            w_ = 1.0
        hand = rest + w_ * (hp - a_in * 0.02 - rest)
        yaw = math.atan2(a_in[1], a_in[0])
        human[k] = (body[0], body[1], yaw, *hand, 1.0 if w_ > 0.99 else 0.0)
    tl = Timeline(
        t,
        base,
        joints,
        door.id,
        door_q,
        lever,
        phase,
        np.zeros((n, 3)),
        np.zeros((n, 3)),
        "human",
        door.push,
        events,
        human,
    )
    _fill_head(tl, door, pan_extra)
    return tl


def human_parts(h: np.ndarray) -> list[tuple[Part, np.ndarray]]:
    """Boxes and a sphere for a person at ``h`` (a row of :attr:`Timeline.human`), world poses."""
    bx, by, yaw, hx, hy, hz, _ = h
    rot = rpy(0.0, 0.0, yaw)
    skin, shirt, trousers = (0.8, 0.62, 0.5), (0.2, 0.35, 0.6), (0.15, 0.15, 0.2)
    out = [
        (
            Part("box", (0.22, 0.4, 0.6), np.eye(4), shirt, texture="fabric"),
            make_tf(rot, (bx, by, 1.15)),
        ),
        (Part("sphere", (0.11,), np.eye(4), skin), make_tf(rot, (bx, by, 1.58))),
    ]
    for s in (-1, 1):
        leg = np.array([bx, by, 0.43]) + rot @ np.array([0.0, s * 0.1, 0.0])
        out.append((Part("box", (0.14, 0.14, 0.86), np.eye(4), trousers), make_tf(rot, leg)))
    # arm from the shoulder nearest the hand to the hand
    shoulders = [np.array([bx, by, 1.4]) + rot @ np.array([0.0, s * 0.24, 0.0]) for s in (-1, 1)]
    hand = np.array([hx, hy, hz])
    sh = min(shoulders, key=lambda p: np.linalg.norm(p - hand))
    v = hand - sh
    ln = float(np.linalg.norm(v))
    z = v / max(ln, 1e-6)
    x = np.cross([0.0, 0.0, 1.0], z)
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-6 else np.array([1.0, 0.0, 0.0])
    r = np.column_stack([x, np.cross(z, x), z])
    out.append(
        (
            Part("box", (0.08, 0.08, max(ln - 0.05, 0.05)), np.eye(4), shirt),
            make_tf(r, sh + v * 0.45),
        )
    )
    out.append((Part("box", (0.05, 0.09, 0.1), np.eye(4), skin), make_tf(r, hand - z * 0.03)))
    return out


def robot_hand_parts(palm: np.ndarray, wrist: np.ndarray, hand_motor: float):
    """A coarse gripper (palm block and two fingers) and forearm at the palm pose (world)."""
    grey, dark = (0.75, 0.75, 0.78), (0.15, 0.15, 0.15)
    out = [(Part("box", (0.07, 0.1, 0.05), np.eye(4), grey), palm @ make_tf(None, (0, 0, -0.04)))]
    spread = 0.02 + 0.04 * max(min(hand_motor, 1.2), 0.0)
    for s in (-1, 1):
        out.append(
            (
                Part("box", (0.02, 0.018, 0.07), np.eye(4), dark),
                palm @ make_tf(None, (0.0, s * spread, 0.03)),
            )
        )
    out.append(
        (Part("box", (0.07, 0.07, 0.08), np.eye(4), grey), wrist @ make_tf(None, (0, 0, -0.03)))
    )
    return out


def base_pose(tl: Timeline, k: int) -> BasePose:
    return BasePose(*map(float, tl.base[k]))
