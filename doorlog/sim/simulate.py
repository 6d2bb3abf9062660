"""``simulate()``: scene + session + rendering + sensor models -> an MCAP log and its truth."""

from __future__ import annotations

import logging
import math
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.errors import ConfigError
from doorlog.robot.hsr import (
    CAMERA_FRAME,
    ODOM_FRAME,
    PALM_FRAME,
    ROOT_LINK,
    STATE_JOINTS,
    WRENCH_FRAME,
    BasePose,
    HSRModel,
)
from doorlog.schemas import TRUTH_BOXES, TRUTH_DOORS, TRUTH_EVENTS, TRUTH_TRAJECTORY, write_table
from doorlog.sim.clearance import keep_clear
from doorlog.sim.config import CameraConfig, SimConfig
from doorlog.sim.render import Renderer, SceneState, intrinsics
from doorlog.sim.scene import SCENARIOS, Door, Scene, build_scene, pick_target
from doorlog.sim.session import (
    Timeline,
    human_parts,
    human_session,
    robot_hand_parts,
    robot_session,
)
from doorlog.sim.truth import box_rows, door_table, quat, truth_paths
from doorlog.sim.wrench import sensor_wrench

log = logging.getLogger(__name__)

TOPIC_RGB = "/hsrb/head_rgbd_sensor/rgb/image_rect_color"
TOPIC_DEPTH = "/hsrb/head_rgbd_sensor/depth_registered/image_rect_raw"
TOPIC_INFO = "/hsrb/head_rgbd_sensor/rgb/camera_info"
TOPIC_JOINTS = "/hsrb/joint_states"
TOPIC_WRENCH = "/hsrb/wrist_wrench/raw"
TOPIC_ODOM = "/hsrb/odom"
TOPIC_TF, TOPIC_TF_STATIC = "/tf", "/tf_static"
TOPIC_DESCRIPTION = "/robot_description"
TOPIC_RGB_COMPRESSED = TOPIC_RGB + "/compressed"
TOPIC_DEPTH_COMPRESSED = TOPIC_DEPTH + "/compressedDepth"
TOPIC_CLOUD = "/hsrb/head_rgbd_sensor/depth_registered/rectified_points"


@dataclass
class SimOptions:
    """What to simulate and which optional streams to add."""

    scenario: str
    seed: int = 0
    scene_seed: int | None = None
    duration: float | None = None
    fps: float | None = None
    width: int | None = None
    height: int | None = None
    compressed: bool = False
    pointcloud: bool = False
    tf: bool = True
    workers: int | None = None  # render processes (None: 2 when there are many frames)
    start_ns: int | None = None  # first stamp (None: :func:`session_start_ns`)
    compression: str = "lz4"  # the log's chunk compression (see COMPRESSIONS)


@dataclass
class SimResult:
    path: Path
    truth: dict[str, Path]
    frames: int
    messages: int
    seconds: float
    render_seconds: float
    target: str

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0


def resolve_config(cfg: SimConfig, opts: SimOptions) -> SimConfig:
    """Apply command-line overrides (duration, fps, image size scaling the intrinsics)."""
    if opts.scenario not in SCENARIOS:
        raise ConfigError(
            f"unknown scenario {opts.scenario!r} (choose from {', '.join(SCENARIOS)})"
        )
    from doorlog.io.writer import COMPRESSIONS

    if opts.compression not in COMPRESSIONS:
        raise ConfigError(
            f"unknown compression {opts.compression!r} (choose from {', '.join(COMPRESSIONS)})"
        )
    cam = cfg.camera
    if opts.width or opts.height:
        w = opts.width or round(cam.width * (opts.height / cam.height))
        h = opts.height or round(cam.height * (opts.width / cam.width))
        if w < 16 or h < 16:
            raise ConfigError(f"image size {w}x{h} is too small (>= 16x16)")
        sx, sy = w / cam.width, h / cam.height
        cam = replace(
            cam,
            width=w,
            height=h,
            fx=cam.fx * sx,
            fy=cam.fy * sy,
            cx=(cam.cx + 0.5) * sx - 0.5,
            cy=(cam.cy + 0.5) * sy - 0.5,
        )
    if opts.fps is not None:
        if not 0 < opts.fps <= 60:
            raise ConfigError(f"--fps must be in (0, 60], got {opts.fps}")
        cam = replace(cam, fps=float(opts.fps))
    sess = cfg.session
    if opts.duration is not None:
        if not 0.5 <= opts.duration <= 600:
            raise ConfigError(f"--duration must be in [0.5, 600] s, got {opts.duration}")
        sess = replace(sess, duration=float(opts.duration))
    return replace(cfg, camera=cam, session=sess)


SECONDS_PER_DAY = 86_400
SEED_DAYS = 5_000  # session seeds wrap after 5000 days (from 2023: before ROS time's 2038 limit)
MAX_STAMP_NS = (2**31 - 1) * 1_000_000_000  # ROS messages carry int32 seconds


def session_start_ns(epoch_ns: int, seed: int, scene_seed: int, scenario: str = "") -> int:
    """The first stamp of a session: ``epoch_ns`` plus ``seed`` days (modulo 5000) plus the
    scenario's index in :data:`SCENARIOS` hours plus ``scene_seed`` seconds (modulo one hour).
    Sessions are in session-seed order in time, and two sessions share a start only when seed,
    scenario and scene seed coincide (modulo those periods)."""
    days = int(seed) % SEED_DAYS
    hours = SCENARIOS.index(scenario) if scenario in SCENARIOS else 0
    secs = hours * 3600 + int(scene_seed) % 3600
    return int(epoch_ns) + (days * SECONDS_PER_DAY + secs) * 1_000_000_000


def _tf_msg(parent: str, child: str, m: np.ndarray, stamp: int, q: np.ndarray | None = None):
    from doorlog.io import msgs

    return msgs.transform(parent, child, m[:3, 3], quat(m[:3, :3]) if q is None else q, stamp)


@dataclass
class ScriptedSession:
    """A simulated session: its scene, target door, timeline and what logging it needs."""

    scene: Scene
    door: Door
    target: str
    tl: Timeline
    model: HSRModel
    rng: np.random.Generator  # session rng, continued by the sensor models


def script_session(opts: SimOptions, cfg: SimConfig) -> ScriptedSession:
    """Build the scene and script the robot's (or the person's) session. The robot keeps clear
    of the scene (:func:`doorlog.sim.clearance.keep_clear`): the session's scene and door are
    the ones it was scripted in (loose furniture in its way removed, the door maybe opened
    less), and they are what the truth tables record."""
    scene_seed = opts.seed if opts.scene_seed is None else opts.scene_seed
    target = pick_target(opts.scenario, opts.seed)
    scene = build_scene(scene_seed, cfg.scene, target)
    door = scene.door(target)
    model = HSRModel()
    if opts.scenario.startswith("human-demo"):
        rng = _session_rng(opts)
        tl = human_session(scene, door, cfg, rng, moving=opts.scenario == "human-demo-moving")
        return ScriptedSession(scene, door, target, tl, model, rng)
    rngs = []

    def script(sc: Scene, d: Door) -> Timeline:  # each try draws the same random numbers
        rngs.append(_session_rng(opts))
        return robot_session(sc, d, cfg, rngs[-1], model)

    drawn = door.opening
    scene, door, tl = keep_clear(scene, door, script)
    if cfg.scene.target_opening is not None and door.opening < drawn:
        log.warning(
            "target_opening %.3f: the robot would hit the scene; it opens %s by %.3f",
            drawn, door.id, door.opening,
        )  # fmt: skip
    return ScriptedSession(scene, door, target, tl, model, rngs[-1])


def _session_rng(opts: SimOptions) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(opts.seed), 1]))


@dataclass
class _Sensors:
    """Logged joints (with noise), joint velocities, link poses per tick and the wrench."""

    logged: np.ndarray
    vel: np.ndarray
    poses: list[dict[str, np.ndarray]]
    wrench: np.ndarray


def _sensor_streams(ses: ScriptedSession, cfg: SimConfig) -> _Sensors:
    """Joint noise, kinematics per tick (every link pose in odom, TF from the logged joints) and
    the wrist wrench sensor."""
    tl, model, rng = ses.tl, ses.model, ses.rng
    n = len(tl.t)
    noise = cfg.session.joint_noise
    logged = tl.joints + (rng.normal(0, noise, tl.joints.shape) if noise > 0 else 0.0)
    vel = np.gradient(tl.joints, 1.0 / cfg.session.control_rate, axis=0)
    poses = [
        model.poses(dict(zip(STATE_JOINTS, logged[k], strict=True)), BasePose(*tl.base[k]))
        for k in range(n)
    ]
    sensor_rot = np.stack([p[WRENCH_FRAME][:3, :3] for p in poses])
    sensor_pos = np.stack([p[WRENCH_FRAME][:3, 3] for p in poses])
    palm_pos = np.stack([p[PALM_FRAME][:3, 3] for p in poses])
    torque = tl.torque + np.cross(palm_pos + 0.0 - sensor_pos, tl.force)
    wc = cfg.wrench
    bias = np.concatenate([rng.normal(0, wc.bias_force, 3), rng.normal(0, wc.bias_torque, 3)])
    wrench = sensor_wrench(tl.force, torque, sensor_rot, bias, wc, rng)
    return _Sensors(logged, vel, poses, wrench)


def _frame_jobs(
    ses: ScriptedSession, poses: list[dict[str, np.ndarray]], frame_ticks: np.ndarray, seed: int
) -> list[tuple]:
    """Render jobs ``(frame index, scene state, camera pose, noise seed)`` per camera frame."""
    tl, door = ses.tl, ses.door
    hand_motor = STATE_JOINTS.index("hand_motor_joint")
    jobs = []
    for fi, k in enumerate(frame_ticks):
        k = int(k)
        pk = poses[k]
        if tl.human is not None:
            extra = human_parts(tl.human[k])
        else:
            extra = robot_hand_parts(
                pk[PALM_FRAME], pk["wrist_roll_link"], float(tl.joints[k, hand_motor])
            )
        state = SceneState({door.id: float(tl.door_q[k])}, {door.id: float(tl.lever[k])}, extra)
        jobs.append((fi, state, pk[CAMERA_FRAME], (int(seed), fi)))
    return jobs


def _write_odom(w, base: np.ndarray, k: int, s: int, q: np.ndarray, rate: float) -> None:
    """Odometry at tick ``k``: pose and body-frame velocity from central differences."""
    from doorlog.io import msgs

    n = len(base)
    x, y, yaw = base[k]
    kn = min(k + 1, n - 1)
    kp = max(k - 1, 0)
    dxy = (base[kn] - base[kp]) * rate / max(kn - kp, 1)
    dyaw = (dxy[2] + math.pi * rate) % (2 * math.pi * rate) - math.pi * rate
    c, sn = math.cos(yaw), math.sin(yaw)
    lin = (c * dxy[0] + sn * dxy[1], -sn * dxy[0] + c * dxy[1], 0.0)
    odom = msgs.odometry((x, y, 0.0), q, s, linear=lin, angular=(0.0, 0.0, dyaw))
    w.write(TOPIC_ODOM, "nav_msgs/msg/Odometry", odom, s)


def _write_frame(
    w, fr: _RenderedFrame, s: int, k_mat: np.ndarray, cam: CameraConfig, opts: SimOptions
) -> None:
    """A camera frame's messages: images, camera info and the optional streams."""
    from doorlog.io import msgs
    from doorlog.sim.messages import compressed_depth, rgb_pointcloud

    rgb, depth = fr.rgb, fr.depth_mm
    w.write(TOPIC_RGB, "sensor_msgs/msg/Image", msgs.image(rgb, s, CAMERA_FRAME, "rgb8"), s)
    w.write(TOPIC_DEPTH, "sensor_msgs/msg/Image", msgs.image(depth, s, CAMERA_FRAME, "16UC1"), s)
    info = msgs.camera_info(k_mat, cam.width, cam.height, s, CAMERA_FRAME)
    w.write(TOPIC_INFO, "sensor_msgs/msg/CameraInfo", info, s)
    if opts.compressed:
        jpeg = msgs.compressed_image(rgb, s, CAMERA_FRAME)
        w.write(TOPIC_RGB_COMPRESSED, "sensor_msgs/msg/CompressedImage", jpeg, s)
        png = compressed_depth(depth, s, CAMERA_FRAME)
        w.write(TOPIC_DEPTH_COMPRESSED, "sensor_msgs/msg/CompressedImage", png, s)
    if opts.pointcloud:
        cloud = rgb_pointcloud(depth_cloud(depth, k_mat), rgb, s, CAMERA_FRAME)
        w.write(TOPIC_CLOUD, "sensor_msgs/msg/PointCloud2", cloud, s)


def simulate(
    opts: SimOptions,
    cfg: SimConfig | None = None,
    out: str | os.PathLike[str] = "",
    progress: bool = False,
) -> SimResult:
    """Simulate a session and write ``out`` (MCAP) and its truth tables atomically."""
    from doorlog.io import msgs
    from doorlog.io.writer import COMPRESSIONS, McapLogWriter

    t_start = time.perf_counter()
    cfg = resolve_config(cfg or SimConfig(), opts)
    out = Path(out)
    ses = script_session(opts, cfg)
    scene, door, tl, model = ses.scene, ses.door, ses.tl, ses.model
    n = len(tl.t)
    rate = cfg.session.control_rate
    t0 = opts.start_ns
    if t0 is None:
        t0 = session_start_ns(cfg.session.start_stamp_ns, opts.seed, ses.scene.seed, opts.scenario)
    if not 0 <= t0 <= MAX_STAMP_NS - int(tl.t[-1] * 1e9) - 1:
        raise ConfigError(
            f"session start {t0} ns: the session must end before 2038-01-19 (ROS time is int32 s)"
        )
    stamps = t0 + np.round(tl.t * 1e9).astype(np.int64)
    sens = _sensor_streams(ses, cfg)
    poses = sens.poses

    cam = cfg.camera
    renderer = Renderer(scene, cam, cfg.depth_noise, cfg.rgb_noise)
    k_mat = intrinsics(cam)
    frame_ticks = np.unique(np.round(np.arange(0.0, tl.t[-1] + 1e-9, 1.0 / cam.fps) * rate)).astype(
        int
    )
    frame_ticks = frame_ticks[frame_ticks < n]
    frame_of = {int(k): i for i, k in enumerate(frame_ticks)}
    odom_every = max(1, int(round(rate / cfg.session.odom_rate)))
    edges_moving = [(p, c) for p, c, _, _, mv in model._tf_edges if mv]
    tf_t, tf_q = _edge_transforms(poses, [(ODOM_FRAME, ROOT_LINK)] + edges_moving)
    tf_names = [(ODOM_FRAME, ROOT_LINK)] + edges_moving
    base_q = tf_q[:, 0]
    edges_static = [(p, c) for p, c, _, _, mv in model._tf_edges if not mv]

    jobs = _frame_jobs(ses, poses, frame_ticks, opts.seed)
    workers = opts.workers if opts.workers is not None else _default_workers(len(jobs))
    box_data: list[dict] = []
    render_s = 0.0
    bar = None
    if progress and not os.environ.get("DOORLOG_QUIET"):
        from tqdm import tqdm

        bar = tqdm(total=len(frame_ticks), unit="frame", desc=f"simulate {opts.scenario}")
    paths = truth_paths(out)
    writer = McapLogWriter(out, compression=COMPRESSIONS[opts.compression])
    with _FrameSource(renderer, jobs, workers) as frames, writer as w:
        w.write(TOPIC_DESCRIPTION, "std_msgs/msg/String", msgs.string(model.urdf), int(stamps[0]))
        if opts.tf:
            p0 = poses[0]
            st = [
                _tf_msg(p, c, np.linalg.inv(p0[p]) @ p0[c], int(stamps[0])) for p, c in edges_static
            ]
            w.write(TOPIC_TF_STATIC, "tf2_msgs/msg/TFMessage", msgs.tf_message(st), int(stamps[0]))
        for k in range(n):
            s = int(stamps[k])
            joint_msg = msgs.joint_state(STATE_JOINTS, sens.logged[k], s, sens.vel[k])
            w.write(TOPIC_JOINTS, "sensor_msgs/msg/JointState", joint_msg, s)
            wrench_msg = msgs.wrench(sens.wrench[k, :3], sens.wrench[k, 3:], s, WRENCH_FRAME)
            w.write(TOPIC_WRENCH, "geometry_msgs/msg/WrenchStamped", wrench_msg, s)
            if opts.tf:
                tfs = [
                    msgs.transform(p, c, tf_t[k, e], tf_q[k, e], s)
                    for e, (p, c) in enumerate(tf_names)
                ]
                w.write(TOPIC_TF, "tf2_msgs/msg/TFMessage", msgs.tf_message(tfs), s)
            if k % odom_every == 0:
                _write_odom(w, tl.base, k, s, base_q[k], rate)
            fi = frame_of.get(k)
            if fi is None:
                continue
            _, state, cam_pose, _ = jobs[fi]
            t_r = time.perf_counter()
            fr = next(frames)
            render_s += time.perf_counter() - t_r
            _write_frame(w, fr, s, k_mat, cam, opts)
            box_data += box_rows(fi, s, fr.boxes, scene, state.door_q, state.lever, cam_pose)
            if bar is not None:
                bar.update(1)
        messages = w.count
        # truth tables are written before the log is renamed into place
        _write_truth(paths, scene, tl, door, stamps, poses, box_data)
    if bar is not None:
        bar.close()
    secs = time.perf_counter() - t_start
    return SimResult(out, paths, len(frame_ticks), messages, secs, render_s, ses.target)


def _default_workers(n_frames: int) -> int:
    env = os.environ.get("DOORLOG_SIM_WORKERS")
    if env:
        return max(1, int(env))
    return min(2, os.cpu_count() or 1) if n_frames >= 40 else 1


_WORKER: dict = {}


def _worker_init(renderer: Renderer) -> None:
    import signal

    # the parent handles interrupts and terminates the pool; workers just stop quietly
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    renderer.threads = 1
    _WORKER["r"] = renderer


def _render_job(job):
    fi, state, cam_pose, seed = job
    fr = _WORKER["r"].render(
        state, cam_pose, np.random.default_rng(np.random.SeedSequence([*seed, 2]))
    )
    return fr.rgb, fr.depth_mm, fr.boxes


def _render_chunk(jobs):
    return [_render_job(j) for j in jobs]


class _FrameSource:
    """Rendered frames in order: in this process, or from a pool of worker processes.

    Workers get runs of ``CHUNK`` consecutive frames (so unchanged views reuse their cast) and at
    most ``AHEAD`` runs are in flight, which bounds the memory held by finished frames.
    """

    CHUNK, AHEAD = 4, 4

    def __init__(self, renderer: Renderer, jobs: list, workers: int) -> None:
        self.renderer, self.jobs, self.workers = renderer, jobs, workers
        self._pool = None

    def __enter__(self):
        if self.workers > 1:
            import collections
            import multiprocessing as mp

            ctx = mp.get_context("fork")
            self._pool = ctx.Pool(self.workers, initializer=_worker_init, initargs=(self.renderer,))
            self._chunks = iter(
                [self.jobs[i : i + self.CHUNK] for i in range(0, len(self.jobs), self.CHUNK)]
            )
            self._pending = collections.deque()
            self._ready: list = []
            for _ in range(self.AHEAD + self.workers):
                self._submit()
        else:
            _WORKER["r"] = self.renderer
            self._it = map(_render_job, self.jobs)
        return self

    def _submit(self) -> None:
        chunk = next(self._chunks, None)
        if chunk is not None:
            self._pending.append(self._pool.apply_async(_render_chunk, (chunk,)))

    def __next__(self):
        if self._pool is None:
            return _RenderedFrame(*next(self._it))
        if not self._ready:
            if not self._pending:
                raise StopIteration
            self._ready = list(reversed(self._pending.popleft().get()))
            self._submit()
        return _RenderedFrame(*self._ready.pop())

    def __exit__(self, *exc) -> None:
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()


@dataclass
class _RenderedFrame:
    rgb: np.ndarray
    depth_mm: np.ndarray
    boxes: list


def _edge_transforms(poses: list[dict[str, np.ndarray]], edges: list[tuple[str, str]]):
    """Translations ``(N, E, 3)`` and quaternions ``(N, E, 4)`` of parent->child per tick."""
    n, e = len(poses), len(edges)
    rel = np.empty((n, e, 4, 4))
    for j, (p, c) in enumerate(edges):
        cm = np.stack([q[c] for q in poses])
        if p == ODOM_FRAME:
            rel[:, j] = cm
            continue
        pm = np.stack([q[p] for q in poses])
        rt = np.transpose(pm[:, :3, :3], (0, 2, 1))
        rel[:, j, :3, :3] = rt @ cm[:, :3, :3]
        rel[:, j, :3, 3] = np.einsum("nij,nj->ni", rt, cm[:, :3, 3] - pm[:, :3, 3])
        rel[:, j, 3] = (0, 0, 0, 1)
    q = quat(rel[:, :, :3, :3].reshape(-1, 3, 3)).reshape(n, e, 4)
    return rel[:, :, :3, 3], q


def depth_cloud(depth_mm: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Organized ``(H, W, 3)`` float32 points (optical frame) of a depth image; NaN where invalid."""
    h, w = depth_mm.shape
    z = depth_mm.astype(np.float32) / 1000.0
    u = (np.arange(w, dtype=np.float32) - k[0, 2]) / k[0, 0]
    v = (np.arange(h, dtype=np.float32) - k[1, 2]) / k[1, 1]
    pts = np.empty((h, w, 3), np.float32)
    pts[..., 0] = u[None, :] * z
    pts[..., 1] = v[:, None] * z
    pts[..., 2] = z
    pts[depth_mm == 0] = np.nan
    return pts


def _write_truth(paths, scene, tl, door, stamps, poses, box_data) -> None:
    n = len(tl.t)
    hfs = np.stack([door.handle_frame(float(tl.door_q[k]), float(tl.lever[k])) for k in range(n)])
    hq = quat(hfs[:, :3, :3])
    palm = np.stack([p[PALM_FRAME] for p in poses])
    pq = quat(palm[:, :3, :3])
    if tl.human is not None:
        contact = tl.human[:, 6] > 0
    else:
        contact = np.isin(tl.phase.astype(str), ["close", "unlatch", "probe", "open"])
    traj = pd.DataFrame(
        {
            "tick": np.arange(n),
            "t": tl.t,
            "stamp_ns": stamps,
            "phase": tl.phase.astype(str),
            "actor": tl.actor,
            "door_id": tl.door_id,
            "door_q": tl.door_q,
            "lever": tl.lever,
            "handle_x": hfs[:, 0, 3],
            "handle_y": hfs[:, 1, 3],
            "handle_z": hfs[:, 2, 3],
            "handle_qx": hq[:, 0],
            "handle_qy": hq[:, 1],
            "handle_qz": hq[:, 2],
            "handle_qw": hq[:, 3],
            "palm_x": palm[:, 0, 3],
            "palm_y": palm[:, 1, 3],
            "palm_z": palm[:, 2, 3],
            "palm_qx": pq[:, 0],
            "palm_qy": pq[:, 1],
            "palm_qz": pq[:, 2],
            "palm_qw": pq[:, 3],
            "base_x": tl.base[:, 0],
            "base_y": tl.base[:, 1],
            "base_yaw": tl.base[:, 2],
            "force_x": tl.force[:, 0],
            "force_y": tl.force[:, 1],
            "force_z": tl.force[:, 2],
            "contact": contact,
        }
    )
    events = pd.DataFrame(
        [
            {
                "tick": e["tick"],
                "stamp_ns": int(stamps[min(e["tick"], n - 1)]),
                "event": e["event"],
                "value": e["value"],
            }
            for e in tl.events
        ],
        columns=TRUTH_EVENTS.names,
    )
    write_table(pd.DataFrame(box_data, columns=TRUTH_BOXES.names), paths["boxes"], TRUTH_BOXES)
    write_table(door_table(scene, door.id, tl.push), paths["doors"], TRUTH_DOORS)
    write_table(traj, paths["trajectory"], TRUTH_TRAJECTORY)
    write_table(events, paths["events"], TRUTH_EVENTS)
