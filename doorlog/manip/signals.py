"""Time series a manipulation analysis needs, read once from a log: joints, wrench, base odometry."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from doorlog.config import TopicConfig
from doorlog.io.frames import pick_topic
from doorlog.io.reader import LogReader


@dataclass(frozen=True)
class JointSeries:
    """Joint positions over time: ``q[i, j]`` of joint ``names[j]`` at ``t_ns[i]`` (NaN if absent)."""

    t_ns: np.ndarray
    names: tuple[str, ...]
    q: np.ndarray

    def __len__(self) -> int:
        return len(self.t_ns)

    def col(self, name: str) -> np.ndarray:
        if name not in self.names:
            raise KeyError(f"joint {name} not in joint states")
        return self.q[:, self.names.index(name)]

    def at(self, i: int) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.names, self.q[i], strict=True) if np.isfinite(v)}


@dataclass(frozen=True)
class WrenchSeries:
    t_ns: np.ndarray
    force: np.ndarray  # (N, 3) in frame_id
    torque: np.ndarray  # (N, 3)
    frame_id: str
    topic: str


@dataclass(frozen=True)
class BaseSeries:
    """Base pose in odom from ``/hsrb/odom``: x, y, yaw."""

    t_ns: np.ndarray
    xy_yaw: np.ndarray  # (N, 3)

    def at(self, t_ns: np.ndarray) -> np.ndarray:
        """Interpolated (x, y, yaw) at ``t_ns`` (yaw unwrapped before interpolation)."""
        yaw = np.unwrap(self.xy_yaw[:, 2])
        return np.stack(
            [
                np.interp(t_ns, self.t_ns, self.xy_yaw[:, 0]),
                np.interp(t_ns, self.t_ns, self.xy_yaw[:, 1]),
                np.interp(t_ns, self.t_ns, yaw),
            ],
            axis=1,
        )


@dataclass(frozen=True)
class Signals:
    joints: JointSeries | None
    wrench: WrenchSeries | None
    base: BaseSeries | None


def read_signals(reader: LogReader, topics: TopicConfig | None = None) -> Signals:
    """Joint states, wrist wrench and odometry of a log; a missing stream is None (and a warning;
    a stream whose topic list in ``topics`` is empty is not read, without a warning)."""
    topics = topics or TopicConfig()
    js_t = pick_topic(reader, topics.joint_states, "joint states", required=False)
    wr_t = pick_topic(reader, topics.wrench, "wrist wrench", required=False)
    od_t = pick_topic(reader, topics.odom, "odometry", required=False)
    asked = (
        ("joint states", js_t, topics.joint_states),
        ("wrist wrench", wr_t, topics.wrench),
        ("odometry", od_t, topics.odom),
    )
    for name, t, candidates in asked:
        if t is None and candidates:  # an empty list of candidates: not wanted (not missing)
            reader.warn(f"no {name} topic in log")
    wanted = [t for t in (js_t, wr_t, od_t) if t]
    js_rows: list[tuple[int, dict[str, float]]] = []
    wr_rows: list[tuple[int, np.ndarray, np.ndarray]] = []
    od_rows: list[tuple[int, float, float, float]] = []
    wr_frame = ""
    for m in reader.messages(wanted) if wanted else []:
        d = m.data
        if m.topic == js_t:
            js_rows.append(
                (d.header.stamp_ns, dict(zip(d.name, d.position.tolist(), strict=False)))
            )
        elif m.topic == wr_t:
            wr_rows.append((d.header.stamp_ns, d.force, d.torque))
            wr_frame = wr_frame or d.header.frame_id
        else:
            x, y, z, w = d.orientation
            od_rows.append(
                (
                    d.header.stamp_ns,
                    d.position[0],
                    d.position[1],
                    float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))),
                )
            )
    joints = wrench = base = None
    if js_rows:
        js_rows.sort(key=lambda r: r[0])
        names = tuple(sorted({n for _, row in js_rows for n in row}))
        q = np.full((len(js_rows), len(names)), np.nan)
        for i, (_, row) in enumerate(js_rows):
            for j, n in enumerate(names):
                if n in row:
                    q[i, j] = row[n]
        joints = JointSeries(np.array([r[0] for r in js_rows], np.int64), names, q)
    if wr_rows:
        wr_rows.sort(key=lambda r: r[0])
        wrench = WrenchSeries(
            np.array([r[0] for r in wr_rows], np.int64),
            np.array([r[1] for r in wr_rows]),
            np.array([r[2] for r in wr_rows]),
            wr_frame,
            wr_t or "",
        )
    if od_rows:
        od_rows.sort(key=lambda r: r[0])
        arr = np.array(od_rows, dtype=float)
        base = BaseSeries(np.array([r[0] for r in od_rows], np.int64), arr[:, 1:])
    return Signals(joints, wrench, base)
