"""A TF buffer over a whole log: "pose of frame A in frame B at time t".

Dynamic transforms are interpolated between the two samples that bracket ``t`` (linear translation,
spherical-linear rotation); static transforms hold at any time. A lookup that would need
extrapolation past the samples, a gap longer than ``max_gap_ns`` or an unknown or disconnected frame
raises :class:`~doorlog.errors.TFLookupError` saying which: failures are reported, never guessed.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from doorlog.errors import TFLookupError
from doorlog.io.records import Message, Transform
from doorlog.util.geometry import matrix_from_pose, quat_to_matrix, slerp

CHUNK = 4096  # samples of an edge kept as Python objects before they are packed into arrays


@dataclass
class _Edge:
    """One frame's samples relative to its parent, in the order they came: the latest few as
    lists, the rest packed in arrays (about 60 bytes a sample instead of 400: a 5-minute log has
    half a million)."""

    parent: str
    stamps: list[int]
    t: list[np.ndarray]
    q: list[np.ndarray]
    _arrays: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    _packed: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)

    def append(self, stamp_ns: int, t: np.ndarray, q: np.ndarray) -> None:
        self.stamps.append(stamp_ns)
        self.t.append(t)
        self.q.append(q)
        self._arrays = None
        if len(self.stamps) >= CHUNK:
            self._pack()

    def _pack(self) -> None:
        if self.stamps:
            self._packed.append(
                (np.asarray(self.stamps, np.int64), np.asarray(self.t), np.asarray(self.q))
            )
            self.stamps, self.t, self.q = [], [], []

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(stamps, translations, quaternions)`` in stamp order, the first of duplicated stamps
        kept. They replace the samples' chunks (held once, not twice): the samples added later
        come after them, as they came after what the chunks held."""
        if self._arrays is None:
            self._pack()
            if self._packed:
                s, t, q = (np.concatenate(c) for c in zip(*self._packed, strict=True))
            else:
                s, t, q = np.asarray([], np.int64), np.asarray([]), np.asarray([])
            order = np.argsort(s, kind="stable")
            s = s[order]
            t = t[order]
            q = q[order]
            keep = np.ones(len(s), bool)
            keep[1:] = s[1:] != s[:-1]  # duplicated stamps: keep the first
            self._arrays = (s[keep], t[keep], q[keep])
            if self._packed:
                self._packed = [self._arrays]
        return self._arrays


class TFBuffer:
    """Collects ``/tf`` and ``/tf_static`` transforms and answers lookups at any time in range."""

    def __init__(self, max_gap_ns: int = 1_000_000_000, tolerance_ns: int = 0) -> None:
        self.max_gap_ns = max_gap_ns
        self.tolerance_ns = tolerance_ns
        self._dynamic: dict[str, _Edge] = {}
        self._static: dict[str, tuple[str, np.ndarray]] = {}
        self.warnings: list[str] = []
        self._frames: set[str] | None = None  # cache of every frame name
        # single-stamp edge poses of the latest stamps: the lookups of one frame (camera, arm)
        # share most edges; cleared on every add
        self._memo: dict[tuple[str, int], np.ndarray] = {}

    # -- filling -------------------------------------------------------------------------------
    def add(self, tr: Transform, static: bool = False) -> None:
        child, parent = tr.child_frame_id.lstrip("/"), tr.header.frame_id.lstrip("/")
        if not child or not parent or child == parent:
            return
        self._memo.clear()
        if static:
            self._static[child] = (parent, matrix_from_pose(tr.translation, tr.rotation))
            self._frames = None
            return
        edge = self._dynamic.get(child)
        if edge is None:
            edge = self._dynamic[child] = _Edge(parent, [], [], [])
            self._frames = None
        elif edge.parent != parent:
            msg = f"frame {child} changed parent from {edge.parent} to {parent}; kept {edge.parent}"
            if msg not in self.warnings:
                self.warnings.append(msg)
            return
        q = np.asarray(tr.rotation, dtype=float)
        n = np.linalg.norm(q)
        if not np.isfinite(n) or n < 1e-9 or not np.all(np.isfinite(tr.translation)):
            return
        edge.append(tr.header.stamp_ns, np.asarray(tr.translation, dtype=float), q / n)

    def clear_cache(self) -> None:
        """Forget the memoised single-stamp edge poses (they are also dropped on every add)."""
        self._memo.clear()

    def add_message(self, msg: Message) -> None:
        static = msg.topic.endswith("tf_static")
        for tr in msg.data.transforms:
            self.add(tr, static=static)

    @classmethod
    def from_messages(cls, messages: Iterable[Message], **kwargs: int) -> TFBuffer:
        buf = cls(**kwargs)
        for m in messages:
            buf.add_message(m)
        return buf

    # -- queries -------------------------------------------------------------------------------
    @property
    def frames(self) -> set[str]:
        if self._frames is None:
            out = set(self._dynamic) | set(self._static)
            out |= {e.parent for e in self._dynamic.values()} | {
                p for p, _ in self._static.values()
            }
            self._frames = out
        return self._frames

    def _parent(self, frame: str) -> str | None:
        if frame in self._static:
            return self._static[frame][0]
        if frame in self._dynamic:
            return self._dynamic[frame].parent
        return None

    def _chain(self, frame: str) -> list[str]:
        chain = [frame]
        while (p := self._parent(chain[-1])) is not None:
            if p in chain:
                raise TFLookupError(f"TF loop through {p}")
            chain.append(p)
        return chain

    def _edge_matrices(self, child: str, stamps: np.ndarray) -> np.ndarray:
        """``(N, 4, 4)`` poses of ``child`` in its parent at ``stamps``."""
        if child in self._static:
            return np.broadcast_to(self._static[child][1], (len(stamps), 4, 4))
        if len(stamps) == 1:
            key = (child, int(stamps[0]))
            m = self._memo.get(key)
            if m is None:
                if len(self._memo) > 512:
                    self._memo.clear()
                m = self._memo[key] = self._interpolate_one(child, key[1])
            return m
        return self._interpolate(child, stamps)

    def _interpolate_one(self, child: str, stamp: int) -> np.ndarray:
        """:meth:`_interpolate` for one stamp without the array machinery (same numbers)."""
        edge = self._dynamic[child]
        s, t, q = edge.arrays()
        if len(s) < 2 or not (s[0] - self.tolerance_ns <= stamp <= s[-1] + self.tolerance_ns):
            return self._interpolate(child, np.array([stamp], dtype=np.int64))  # errors, 1 sample
        i1 = min(max(int(np.searchsorted(s, stamp, side="right")), 1), len(s) - 1)
        i0 = i1 - 1
        s0, s1 = int(s[i0]), int(s[i1])
        gap = s1 - s0
        if gap > self.max_gap_ns and stamp not in (s0, s1):
            return self._interpolate(child, np.array([stamp], dtype=np.int64))  # the gap error
        a = min(max((stamp - s0) / max(gap, 1), 0.0), 1.0)
        q0, q1 = q[i0], q[i1]
        dot = float(q0 @ q1)
        if dot < 0:
            q1, dot = -q1, -dot
        theta = math.acos(min(dot, 1.0))
        sin = math.sin(theta)
        if sin < 1e-8:
            r = (1 - a) * q0 + a * q1
        else:
            r = (math.sin((1 - a) * theta) / sin) * q0 + (math.sin(a * theta) / sin) * q1
        out = np.eye(4)[None]
        out[0, :3, :3] = quat_to_matrix(r / np.linalg.norm(r))
        out[0, :3, 3] = t[i0] + a * (t[i1] - t[i0])
        return out

    def _interpolate(self, child: str, stamps: np.ndarray) -> np.ndarray:
        edge = self._dynamic[child]
        s, t, q = edge.arrays()
        lo, hi = s[0] - self.tolerance_ns, s[-1] + self.tolerance_ns
        bad = (stamps < lo) | (stamps > hi)
        if bad.any():
            when = int(stamps[bad][0])
            side = "before the first" if when < lo else "after the last"
            raise TFLookupError(
                f"{edge.parent} -> {child}: time {when} is {side} sample ({s[0]}..{s[-1]}): would extrapolate"
            )
        idx = np.clip(np.searchsorted(s, stamps, side="right"), 1, max(1, len(s) - 1))
        if len(s) == 1:
            out = np.broadcast_to(matrix_from_pose(t[0], q[0]), (len(stamps), 4, 4)).copy()
            return out
        i0, i1 = idx - 1, idx
        gap = s[i1] - s[i0]
        exact = (stamps == s[i0]) | (stamps == s[i1])
        too_long = (gap > self.max_gap_ns) & ~exact
        if too_long.any():
            k = int(np.argmax(too_long))
            raise TFLookupError(
                f"{edge.parent} -> {child}: TF gap of {gap[k] / 1e9:.3f} s around time {int(stamps[k])}"
            )
        a = np.clip((stamps - s[i0]) / np.maximum(gap, 1), 0.0, 1.0)
        trans = t[i0] + a[:, None] * (t[i1] - t[i0])
        rot = slerp(q[i0], q[i1], a)
        out = np.zeros((len(stamps), 4, 4))
        out[:, :3, :3] = quat_to_matrix(rot)
        out[:, :3, 3] = trans
        out[:, 3, 3] = 1.0
        return out

    def lookup_many(self, target: str, source: str, stamps: Iterable[int]) -> np.ndarray:
        """``(N, 4, 4)`` poses of frame ``source`` in frame ``target`` (``T_target_source``)."""
        st = np.asarray(
            list(stamps) if not isinstance(stamps, np.ndarray) else stamps, dtype=np.int64
        )
        target, source = target.lstrip("/"), source.lstrip("/")
        for f in (target, source):
            if f not in self.frames:
                known = ", ".join(sorted(self.frames)) or "none"
                raise TFLookupError(f"unknown frame {f!r} (known: {known})")
        up_s, up_t = self._chain(source), self._chain(target)
        common = next((f for f in up_s if f in up_t), None)
        if common is None:
            raise TFLookupError(
                f"frames {source} and {target} are not connected (roots {up_s[-1]}, {up_t[-1]})"
            )
        n = len(st)

        def to_common(chain: list[str]) -> np.ndarray:
            m = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
            for child in chain[: chain.index(common)]:
                m = self._edge_matrices(child, st) @ m
            return m

        t_c_s = to_common(up_s)
        t_c_t = to_common(up_t)
        return np.linalg.inv(t_c_t) @ t_c_s

    def lookup(self, target: str, source: str, stamp_ns: int) -> np.ndarray:
        """4x4 pose of frame ``source`` in frame ``target`` at ``stamp_ns``."""
        return self.lookup_many(target, source, np.array([stamp_ns], dtype=np.int64))[0]

    def can_transform(self, target: str, source: str, stamp_ns: int) -> bool:
        try:
            self.lookup(target, source, stamp_ns)
        except TFLookupError:
            return False
        return True
