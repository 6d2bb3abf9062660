"""Small logs for tests, written with rosbags and the plain mcap writer (not doorlog's writer).

A session of ``n_frames`` RGB (rgb8) and depth (16UC1 mm, 3 ms after the RGB) images at 10 Hz,
camera info, joint states and wrench at 50 Hz, and TF: ``odom -> base_footprint`` moving along x
at 0.5 m/s while turning at 0.2 rad/s (sampled at 20 Hz), and static
``base_footprint -> head_rgbd_sensor_rgb_frame``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.writer import Writer as McapWriter
from rosbags.rosbag1 import Writer as Bag1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Bag2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

T0 = 1_700_000_000_000_000_000
W, H = 64, 48
K = [50.0, 0, 32.0, 0, 50.0, 24.0, 0, 0, 1]
CAM_T = (0.1, 0.0, 1.2)
CAM_Q = (-0.5, 0.5, -0.5, 0.5)  # optical frame: z forward along base x


@dataclass
class Expect:
    counts: dict[str, int]
    types: dict[str, str]


def base_pose(t_s: float) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    yaw = 0.2 * t_s
    return (0.5 * t_s, 0.0, 0.0), (0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2)))


def rgb_pixels(i: int) -> np.ndarray:
    img = np.zeros((H, W, 3), np.uint8)
    img[..., 0] = i
    img[..., 1] = np.arange(W, dtype=np.uint8)[None, :]
    img[..., 2] = 200
    return img


def depth_mm(i: int) -> np.ndarray:
    d = np.full((H, W), 1000 + 10 * i, np.uint16)
    d[:4, :] = 0  # invalid rows
    return d


def _stamp(ts, t_ns: int):
    Time = ts.types["builtin_interfaces/msg/Time"]
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def _header(ts, t_ns: int, frame: str, ros1: bool):
    Hd = ts.types["std_msgs/msg/Header"]
    if ros1:
        return Hd(seq=0, stamp=_stamp(ts, t_ns), frame_id=frame)
    return Hd(stamp=_stamp(ts, t_ns), frame_id=frame)


def session(
    ts,
    ros1: bool,
    n_frames: int = 10,
    rgb_topic: str = "/hsrb/head_rgbd_sensor/rgb/image_rect_color",
):
    """``[(topic, msgtype, t_ns, msg)]`` in time order, built with typestore ``ts``."""
    ty = ts.types
    out = []
    cam = "head_rgbd_sensor_rgb_frame"
    for i in range(n_frames):
        t = T0 + i * 100_000_000
        rgb = rgb_pixels(i)
        out.append(
            (
                rgb_topic,
                "sensor_msgs/msg/Image",
                t,
                ty["sensor_msgs/msg/Image"](
                    header=_header(ts, t, cam, ros1),
                    height=H,
                    width=W,
                    encoding="rgb8",
                    is_bigendian=0,
                    step=W * 3,
                    data=rgb.reshape(-1),
                ),
            )
        )
        td = t + 3_000_000
        d = depth_mm(i)
        out.append(
            (
                "/hsrb/head_rgbd_sensor/depth_registered/image_rect_raw",
                "sensor_msgs/msg/Image",
                td,
                ty["sensor_msgs/msg/Image"](
                    header=_header(ts, td, cam, ros1),
                    height=H,
                    width=W,
                    encoding="16UC1",
                    is_bigendian=0,
                    step=W * 2,
                    data=d.reshape(-1).view(np.uint8),
                ),
            )
        )
        roi = ty["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        kw = dict(
            header=_header(ts, t, cam, ros1),
            height=H,
            width=W,
            distortion_model="plumb_bob",
            binning_x=0,
            binning_y=0,
            roi=roi,
        )
        mats = dict(
            d=np.zeros(5),
            k=np.array(K),
            r=np.eye(3).ravel(),
            p=np.array(K[:3] + [0] + K[3:6] + [0] + K[6:] + [0]),
        )
        kw.update({(k.upper() if ros1 else k): v for k, v in mats.items()})
        out.append(
            (
                "/hsrb/head_rgbd_sensor/rgb/camera_info",
                "sensor_msgs/msg/CameraInfo",
                t,
                ty["sensor_msgs/msg/CameraInfo"](**kw),
            )
        )
    dur = n_frames * 100_000_000
    V3, Q = ty["geometry_msgs/msg/Vector3"], ty["geometry_msgs/msg/Quaternion"]
    for j in range(0, dur // 20_000_000 + 1):
        t = T0 + j * 20_000_000
        out.append(
            (
                "/hsrb/joint_states",
                "sensor_msgs/msg/JointState",
                t,
                ty["sensor_msgs/msg/JointState"](
                    header=_header(ts, t, "", ros1),
                    name=["arm_lift_joint", "wrist_roll_joint"],
                    position=np.array([0.1 * j, -0.01 * j]),
                    velocity=np.zeros(2),
                    effort=np.zeros(2),
                ),
            )
        )
        out.append(
            (
                "/hsrb/wrist_wrench/raw",
                "geometry_msgs/msg/WrenchStamped",
                t,
                ty["geometry_msgs/msg/WrenchStamped"](
                    header=_header(ts, t, "hand_palm_link", ros1),
                    wrench=ty["geometry_msgs/msg/Wrench"](
                        force=V3(x=1.0, y=2.0, z=float(j)), torque=V3(x=0.0, y=0.0, z=-0.5)
                    ),
                ),
            )
        )
    TS, Tr = ty["geometry_msgs/msg/TransformStamped"], ty["geometry_msgs/msg/Transform"]
    TF = ty["tf2_msgs/msg/TFMessage"]

    def tstamped(t, parent, child, xyz, q):
        return TS(
            header=_header(ts, t, parent, ros1),
            child_frame_id=child,
            transform=Tr(
                translation=V3(x=xyz[0], y=xyz[1], z=xyz[2]),
                rotation=Q(x=q[0], y=q[1], z=q[2], w=q[3]),
            ),
        )

    out.append(
        (
            "/tf_static",
            "tf2_msgs/msg/TFMessage",
            T0,
            TF(transforms=[tstamped(T0, "base_footprint", cam, CAM_T, CAM_Q)]),
        )
    )
    for j in range(0, dur // 50_000_000 + 1):
        t = T0 + j * 50_000_000
        p, q = base_pose(j * 0.05)
        out.append(
            (
                "/tf",
                "tf2_msgs/msg/TFMessage",
                t,
                TF(transforms=[tstamped(t, "odom", "base_footprint", p, q)]),
            )
        )
    out.sort(key=lambda m: m[2])
    return out


def expect(msgs) -> Expect:
    counts: dict[str, int] = {}
    types: dict[str, str] = {}
    for topic, msgtype, _, _ in msgs:
        counts[topic] = counts.get(topic, 0) + 1
        types[topic] = msgtype
    return Expect(counts, types)


def ros1_store():
    """Noetic types plus tf2_msgs/TFMessage, which the stock store lacks."""
    ts = get_typestore(Stores.ROS1_NOETIC)
    if "tf2_msgs/msg/TFMessage" not in ts.types:
        ts.register(
            get_types_from_msg(
                "geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"
            )
        )
    return ts


def write_ros1_bag(path: Path, **kw) -> Expect:
    ts = ros1_store()
    msgs = session(ts, ros1=True, **kw)
    with Bag1Writer(path) as w:
        conns = {}
        for topic, msgtype, t, msg in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], t, ts.serialize_ros1(msg, msgtype))
    return expect(msgs)


def write_ros2_bag(path: Path, storage: StoragePlugin = StoragePlugin.MCAP, **kw) -> Expect:
    """A ROS 2 bag folder; with MCAP storage its ``.mcap`` file is a plain ROS 2 MCAP."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    msgs = session(ts, ros1=False, **kw)
    with Bag2Writer(path, version=9, storage_plugin=storage) as w:
        conns = {}
        for topic, msgtype, t, msg in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], t, ts.serialize_cdr(msg, msgtype))
    return expect(msgs)


def write_ros1_mcap(path: Path, **kw) -> Expect:
    """An MCAP file with ROS 1 messages and ros1msg schemas (plain mcap writer)."""
    ts = ros1_store()
    msgs = session(ts, ros1=True, **kw)
    with path.open("wb") as f:
        w = McapWriter(f)
        w.start(profile="ros1", library="tests")
        chans, schemas = {}, {}
        for topic, msgtype, t, msg in msgs:
            if topic not in chans:
                ros1_name = msgtype.replace("/msg/", "/")
                if msgtype not in schemas:
                    text, _ = ts.generate_msgdef(msgtype, ros_version=1)
                    schemas[msgtype] = w.register_schema(ros1_name, "ros1msg", text.encode())
                chans[topic] = w.register_channel(topic, "ros1", schemas[msgtype])
            w.add_message(chans[topic], t, bytes(ts.serialize_ros1(msg, msgtype)), t)
        w.finish()
    return expect(msgs)


def mcap_in(folder: Path) -> Path:
    return next(folder.glob("*.mcap"))


def rewrite_mcap(src: Path, dst: Path, edit=None, chunk_size: int = 1 << 20, permute=None) -> None:
    """Copy an MCAP message by message with the plain mcap writer.

    ``edit(topic, log_time, data)`` returns the list of ``(log_time, data)`` to write instead (empty
    drops the message); ``permute(items)`` may reorder the ``(channel, log_time, data)`` list.
    """
    from mcap.reader import make_reader

    with open(src, "rb") as f, open(dst, "wb") as g:
        r = make_reader(f)
        summ = r.get_summary()
        w = McapWriter(g, chunk_size=chunk_size)
        w.start(profile="ros2")
        sid = {i: w.register_schema(s.name, s.encoding, s.data) for i, s in summ.schemas.items()}
        cid = {
            i: w.register_channel(c.topic, c.message_encoding, sid[c.schema_id])
            for i, c in summ.channels.items()
        }
        items = []
        for _, ch, m in r.iter_messages(log_time_order=True):
            for t, data in edit(ch.topic, m.log_time, m.data) if edit else [(m.log_time, m.data)]:
                items.append((cid[ch.id], t, data))
        for c, t, data in permute(items) if permute else items:
            w.add_message(c, t, data, t)
        w.finish()
