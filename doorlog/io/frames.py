"""RGB-D frame assembly: each RGB image paired with the nearest depth image, with intrinsics."""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from doorlog.config import FrameConfig, TopicConfig
from doorlog.errors import DecodeError, MissingTopicError
from doorlog.io.reader import LogReader
from doorlog.io.records import CameraInfo, Image

log = logging.getLogger(__name__)
_SLACK_NS = 500_000_000
MAX_PENDING = 64  # RGB images held while waiting for a nearer depth image


@dataclass(frozen=True, slots=True)
class RGBDFrame:
    """An RGB image with its nearest depth image (metres, NaN where invalid) and intrinsics."""

    stamp_ns: int  # RGB header stamp
    depth_stamp_ns: int
    frame_id: str  # RGB optical frame
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres
    depth_encoding: str
    info: CameraInfo | None

    @property
    def valid_ratio(self) -> float:
        return float(np.isfinite(self.depth).mean()) if self.depth.size else 0.0


def depth_to_metres(img: Image, min_m: float = 0.0, max_m: float = np.inf) -> np.ndarray:
    """Depth in metres as float32, NaN where invalid (0, NaN, out of range).

    ``16UC1``/``mono16`` are millimetres, ``32FC1`` metres.
    """
    if img.encoding in ("16UC1", "mono16"):
        d = img.data.astype(np.float32) * 0.001
    elif img.encoding == "32FC1":
        d = img.data.astype(np.float32, copy=True)
    else:
        raise DecodeError(f"unsupported depth encoding {img.encoding!r} (expected 16UC1 or 32FC1)")
    bad = ~np.isfinite(d) | (d <= max(min_m, 0.0)) | (d > max_m)
    d[bad] = np.nan
    return d


def rgb_of(img: Image) -> np.ndarray:
    """``(H, W, 3)`` uint8 RGB pixels of a colour (or grey) image record.

    Handles every encoding :mod:`doorlog.io.decode` produces: ``rgb8``/``8UC3`` (as is),
    ``rgba8`` (alpha dropped), ``mono8``/``8UC1`` (grey repeated), ``mono16``/``16UC1`` (top 8
    bits) and decompressed JPEG/PNG (decoded to ``rgb8``/``mono8``). The decoder already turns
    ``bgr8``/``bgra8`` into RGB order (and renames them), but records built elsewhere may still
    carry them: their channels are reversed here.
    """
    enc, data = img.encoding, img.data
    if enc in ("rgb8", "8UC3"):
        return data
    if enc == "rgba8":
        return np.ascontiguousarray(data[..., :3])
    if enc in ("bgr8", "bgra8"):
        return np.ascontiguousarray(data[..., 2::-1])
    if enc in ("mono8", "8UC1"):
        return np.repeat(data[..., None], 3, axis=2)
    if enc in ("mono16", "16UC1"):
        grey = (data >> 8).astype(np.uint8)
        return np.repeat(grey[..., None], 3, axis=2)
    raise DecodeError(f"unsupported colour encoding {enc!r}")


def pick_topic(
    reader: LogReader, candidates: list[str], what: str, required: bool = True
) -> str | None:
    """The first candidate topic present in the log."""
    have = reader.topic_types()
    for t in candidates:
        if t in have:
            return t
    if required:
        raise MissingTopicError(
            f"{reader.path}: no {what} topic in log (looked for {', '.join(candidates)}; "
            f"has {', '.join(sorted(have)) or 'none'})"
        )
    return None


def iter_rgbd_frames(
    reader: LogReader,
    topics: TopicConfig | None = None,
    config: FrameConfig | None = None,
    stats: dict[str, int] | None = None,
) -> Iterator[RGBDFrame]:
    """Stream RGB-D frames in time order. ``stats`` (if given) receives counts of what was dropped."""
    topics = topics or TopicConfig()
    config = config or FrameConfig()
    rgb_t = pick_topic(reader, topics.rgb, "RGB image")
    depth_t = pick_topic(reader, topics.depth, "depth image")
    info_t = pick_topic(reader, topics.camera_info, "camera info", required=False)
    if info_t is None:
        reader.warn("no camera info topic: frames have no intrinsics")
    tol = int(config.pair_tolerance_s * 1e9)
    counts = stats if stats is not None else {}
    for k in ("rgb", "depth", "paired", "unpaired_rgb"):
        counts.setdefault(k, 0)

    pending: deque[Image] = deque()  # RGB waiting for a possibly nearer depth
    depths: deque[Image] = deque()
    info: CameraInfo | None = None

    def resolve(img: Image) -> RGBDFrame | None:
        t = img.header.stamp_ns
        best = min(depths, key=lambda d: abs(d.header.stamp_ns - t), default=None)
        if best is None or abs(best.header.stamp_ns - t) > tol:
            counts["unpaired_rgb"] += 1
            return None
        counts["paired"] += 1
        return RGBDFrame(
            t,
            best.header.stamp_ns,
            img.header.frame_id,
            rgb_of(img),
            depth_to_metres(best, config.depth_min_m, config.depth_max_m),
            best.encoding,
            info,
        )

    wanted = [t for t in (rgb_t, depth_t, info_t) if t]
    for msg in reader.messages(wanted):
        if msg.topic == info_t:
            info = msg.data
            continue
        if msg.topic == rgb_t:
            counts["rgb"] += 1
            pending.append(msg.data)
        else:
            counts["depth"] += 1
            depths.append(msg.data)
            latest = msg.data.header.stamp_ns
            while pending and pending[0].header.stamp_ns + tol < latest:
                frame = resolve(pending.popleft())
                if frame is not None:
                    yield frame
            # keep depth images a little behind the oldest waiting RGB: RGB may be logged late
            horizon = (pending[0].header.stamp_ns if pending else latest) - tol - _SLACK_NS
            while len(depths) > 1 and depths[1].header.stamp_ns <= horizon:
                depths.popleft()
        if len(pending) > MAX_PENDING:  # depth stream stalled: do not hold RGB images without bound
            frame = resolve(pending.popleft())
            if frame is not None:
                yield frame
    while pending:
        frame = resolve(pending.popleft())
        if frame is not None:
            yield frame
    if counts["unpaired_rgb"]:
        reader.warn(
            f"{counts['unpaired_rgb']} of {counts['rgb']} RGB images had no depth within "
            f"{config.pair_tolerance_s * 1e3:.0f} ms"
        )
