"""Input hygiene: duplicated and reordered messages (MCAP and rosbags), depth without any valid
pixel, and log suffixes in any case for ``doorlog batch``."""

from __future__ import annotations

import struct
from pathlib import Path

import logfactory as lf
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer as McapWriter
from rosbags.rosbag1 import Writer as Bag1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Bag2Writer
from rosbags.typesys import Stores, get_typestore

from doorlog.config import LogConfig
from doorlog.io import msgs, open_log
from doorlog.io.frame_table import frame_table
from doorlog.io.reader import DuplicateFilter, LogReader
from doorlog.io.writer import TYPESTORE

RGB = "/hsrb/head_rgbd_sensor/rgb/image_rect_color"
DEPTH = "/hsrb/head_rgbd_sensor/depth_registered/image_rect_raw"
FRAME_TOPICS = {"/tf", "/tf_static", RGB, DEPTH, "/hsrb/head_rgbd_sensor/rgb/camera_info"}
DUP_WARNING = "dropped {} duplicate messages (same topic, stamp and payload)"


@pytest.fixture(scope="module")
def clean(sim_log):
    """A 3 s simulated session (16 RGB-D frames, about 1100 messages)."""
    return sim_log("cabinet-left", 1, duration=3.0, fps=5.0, width=80, height=60)


def _dup_every_10th():
    """An ``edit`` that writes every 10th message twice; ``.count[topic]`` says how many."""
    state = {"i": 0}
    count: dict[str, int] = {}

    def edit(topic, t, data):
        state["i"] += 1
        if state["i"] % 10 == 0:
            count[topic] = count.get(topic, 0) + 1
            return [(t, data), (t, data)]
        return [(t, data)]

    edit.count = count
    return edit


def _shuffle(items):
    """Out of order in the file: every 7th pair swapped, every 40th message moved 25 on (with
    small chunks, across chunk boundaries)."""
    for i in range(0, len(items) - 1, 7):
        items[i], items[i + 1] = items[i + 1], items[i]
    for i in range(len(items) - 26, 0, -40):
        items.insert(i + 25, items.pop(i))
    return items


def _copy_mcap(src, dst, edit, permute, **writer_kw):
    """Like ``logfactory.rewrite_mcap`` with ``mcap.writer.Writer`` options (e.g. unchunked)."""
    with open(src, "rb") as f, open(dst, "wb") as g:
        r = make_reader(f)
        summ = r.get_summary()
        w = McapWriter(g, **writer_kw)
        w.start(profile="ros2")
        sid = {i: w.register_schema(s.name, s.encoding, s.data) for i, s in summ.schemas.items()}
        cid = {
            i: w.register_channel(c.topic, c.message_encoding, sid[c.schema_id])
            for i, c in summ.channels.items()
        }
        items = [
            (cid[ch.id], t, data)
            for _, ch, m in r.iter_messages(log_time_order=True)
            for t, data in edit(ch.topic, m.log_time, m.data)
        ]
        for c, t, data in permute(items):
            w.add_message(c, t, data, t)
        w.finish()


def _all_raw(path):
    with open_log(path) as r:
        items = list(r.raw_messages())
        return items, list(r.warnings)


def _frames(path):
    with open_log(path) as r:
        df = frame_table(r, LogConfig())
        return df, list(r.warnings)


def _dup_warnings(warnings):
    return [w for w in warnings if "duplicate" in w]


def _check_clean_copy(path, clean_path, n_injected, n_injected_frame_topics):
    items, warnings = _all_raw(path)
    ref, _ = _all_raw(clean_path)
    stamps = [t for _, t, _, _ in items]
    assert stamps == sorted(stamps), "messages not in log-time order"
    assert len(items) == len(ref)
    assert sorted((t, tp, bytes(b)) for tp, t, _, b in items) == sorted(
        (t, tp, bytes(b)) for tp, t, _, b in ref
    )
    assert _dup_warnings(warnings) == [DUP_WARNING.format(n_injected)]

    df, warnings = _frames(path)
    ref_df, _ = _frames(clean_path)
    assert len(df) == len(ref_df) > 10
    assert df.stamp_ns.is_monotonic_increasing
    assert (df.stamp_ns.to_numpy() == ref_df.stamp_ns.to_numpy()).all()
    # frame_table reads only TF and camera topics: their duplicates are the ones counted
    assert _dup_warnings(warnings) == [DUP_WARNING.format(n_injected_frame_topics)]


def _injected(edit):
    return sum(edit.count.values()), sum(n for t, n in edit.count.items() if t in FRAME_TOPICS)


def test_mcap_duplicates_and_disorder_across_chunks(clean, tmp_path):
    edit = _dup_every_10th()
    dst = tmp_path / "dup.mcap"
    lf.rewrite_mcap(clean, dst, edit, chunk_size=8_000, permute=_shuffle)
    with open(dst, "rb") as f:
        assert len(make_reader(f).get_summary().chunk_indexes) > 20  # disorder crosses chunks
    n, n_frames = _injected(edit)
    assert n > 100 and n_frames > 30
    _check_clean_copy(dst, clean, n, n_frames)


def test_mcap_without_summary_duplicates_and_disorder(clean, tmp_path):
    """The record-by-record path (recording not closed: no footer, no summary)."""
    edit = _dup_every_10th()
    full = tmp_path / "full.mcap"
    lf.rewrite_mcap(clean, full, edit, chunk_size=8_000, permute=_shuffle)
    data = full.read_bytes()
    # the footer (29 bytes before the closing magic) says where the summary starts: keep the data
    # section (chunks, message indexes, DataEnd) and cut the summary and footer off
    (summary_start,) = struct.unpack_from("<Q", data, len(data) - 8 - 29 + 9)
    assert 0 < summary_start < len(data) - 37
    dst = tmp_path / "open.mcap"
    dst.write_bytes(data[:summary_start])
    with open_log(dst) as r:
        assert any("no summary" in w for w in r.warnings)
    _check_clean_copy(dst, clean, *_injected(edit))


def test_unchunked_mcap_streams_with_bounded_reorder(clean, tmp_path):
    """An unchunked MCAP has a summary but no chunk index: walked in file order and reordered
    (mcap's own reader would sort the whole log in memory)."""
    edit = _dup_every_10th()
    dst = tmp_path / "flat.mcap"
    _copy_mcap(clean, dst, edit, _shuffle, use_chunking=False)
    with open(dst, "rb") as f:
        summ = make_reader(f).get_summary()
        assert summ is not None and not summ.chunk_indexes
    _check_clean_copy(dst, clean, *_injected(edit))


def _write_bag(path, kind, dup_every=5, n_frames=20):
    """A logfactory session as a ROS 1 bag or ROS 2 bag, every ``dup_every``-th message twice."""
    ros1 = kind == "rosbag1"
    ts = lf.ros1_store() if ros1 else get_typestore(Stores.ROS2_HUMBLE)
    session = lf.session(ts, ros1=ros1, n_frames=n_frames)
    if ros1:
        w = Bag1Writer(path)
    else:
        plugin = StoragePlugin.SQLITE3 if kind == "sqlite3" else StoragePlugin.MCAP
        w = Bag2Writer(path, version=9, storage_plugin=plugin)
    injected: dict[str, int] = {}
    with w:
        conns = {}
        for i, (topic, msgtype, t, msg) in enumerate(session):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            raw = ts.serialize_ros1(msg, msgtype) if ros1 else ts.serialize_cdr(msg, msgtype)
            w.write(conns[topic], t, raw)
            if dup_every and i % dup_every == 0:
                w.write(conns[topic], t, raw)
                injected[topic] = injected.get(topic, 0) + 1
    return injected


@pytest.mark.parametrize("kind", ["rosbag1", "mcap", "sqlite3"])
def test_rosbag_duplicates(tmp_path, kind):
    clean_path, dup_path = tmp_path / "clean", tmp_path / "dup"
    if kind == "rosbag1":
        clean_path, dup_path = clean_path.with_suffix(".bag"), dup_path.with_suffix(".bag")
    _write_bag(clean_path, kind, dup_every=0)
    injected = _write_bag(dup_path, kind)
    with open_log(dup_path) as r:
        assert r.format == ("rosbag1" if kind == "rosbag1" else "rosbag2")
        assert r.summary().topics[RGB].count == 20 + injected.get(RGB, 0)  # the file's count
    n = sum(injected.values())
    n_frames = sum(v for t, v in injected.items() if t in FRAME_TOPICS)
    assert n > 20 and n_frames > 10
    _check_clean_copy(dup_path, clean_path, n, n_frames)


class _Stream(LogReader):
    """A reader over a fixed raw stream (as a format's backend would yield it)."""

    def __init__(self, items):
        super().__init__(Path("stream"))
        self._items = items

    def _raw_messages(self, topics=None):
        yield from self._items


def test_duplicate_count_grows_with_topics_read_and_late_messages_are_reported():
    items = [
        ("/a", 1, "T", b"x"),
        ("/a", 1, "T", b"x"),  # duplicate
        ("/b", 1, "T", b"x"),  # another topic: kept
        ("/a", 1, "T", b"y"),  # another payload: kept
        ("/a", 2, "T", b"x"),  # another stamp: kept
        ("/b", 3, "T", b"z"),
        ("/b", 3, "T", b"z"),  # duplicate
        ("/a", 2, "T", b"x"),  # late duplicate (within the remembered stamps)
        ("/a", 0, "T", b"w"),  # late: out of order
    ]
    r = _Stream(items)
    out = list(r.raw_messages())
    assert len(out) == 6
    assert r.duplicates_dropped == 3
    assert DUP_WARNING.format(3) in r.warnings
    assert any("1 messages out of log-time order" in w for w in r.warnings)
    # a second pass over part of the log does not add to the count, and the warning stays one line
    r._items = [it for it in items if it[0] == "/b"]
    assert len(list(r.raw_messages())) == 2
    assert _dup_warnings(r.warnings) == [DUP_WARNING.format(3)]


def test_duplicate_filter_memory_is_bounded():
    f = DuplicateFilter(stamps=4, max_bytes=1000)
    for t in range(10_000):
        assert not f.seen("/img", t, bytes([t % 256]) * 600)
        assert f.seen("/img", t, bytes([t % 256]) * 600)
    assert len(f._groups) <= 4 and f._held <= 1000
    # many messages at one log time: beyond the byte budget only digests are kept
    for i in range(50):
        assert not f.seen("/img", -1, i.to_bytes(2, "little") * 300)
    for i in range(50):
        assert f.seen("/img", -1, i.to_bytes(2, "little") * 300)
    assert f._held <= 1000


def _edit_depth(fn):
    def edit(topic, t, data):
        if topic != DEPTH:
            return [(t, data)]
        img = TYPESTORE.deserialize_cdr(data, "sensor_msgs/msg/Image")
        stamp = img.header.stamp.sec * 10**9 + img.header.stamp.nanosec
        px = fn(stamp, img)
        msg = msgs.image(px, stamp, img.header.frame_id)
        return [(t, bytes(TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/Image")))]

    return edit


def _depth_warnings(warnings):
    return [w for w in warnings if w.startswith("depth ")]


def test_all_nan_depth_warns(clean, tmp_path, cli):
    dst = tmp_path / "nan_depth.mcap"
    lf.rewrite_mcap(
        clean, dst, _edit_depth(lambda _, img: np.full((img.height, img.width), np.nan, np.float32))
    )
    df, warnings = _frames(dst)
    n = len(df)
    assert n > 10 and (df.depth_valid_ratio == 0).all()
    assert _depth_warnings(warnings) == [
        f"depth has no valid pixels in {n} of {n} frames (all NaN, zero or out of range)"
    ]
    # the frames command (as ingest) reports it through the reader's warnings
    code, out, err = cli("frames", dst, "--out", tmp_path / "f.parquet")
    assert code == 0
    assert err.count("depth has no valid pixels") == 1


def test_all_zero_and_mostly_empty_16uc1_depth_warns(clean, tmp_path):
    dst = tmp_path / "zero_depth.mcap"
    lf.rewrite_mcap(
        clean, dst, _edit_depth(lambda _, img: np.zeros((img.height, img.width), np.uint16))
    )
    df, warnings = _frames(dst)
    n = len(df)
    assert (df.depth_encoding == "16UC1").all()
    assert _depth_warnings(warnings) == [
        f"depth has no valid pixels in {n} of {n} frames (all NaN, zero or out of range)"
    ]

    # the later 60 % of the depth images empty: a count, not all
    ref, ref_warnings = _frames(clean)
    assert not _depth_warnings(ref_warnings)
    cut = int(ref.stamp_ns.quantile(0.4))

    def late_empty(stamp, img):
        px = np.frombuffer(img.data, np.uint16).reshape(img.height, img.width)
        return np.zeros_like(px) if stamp > cut + 10_000_000 else px.copy()

    part = tmp_path / "part_depth.mcap"
    lf.rewrite_mcap(clean, part, _edit_depth(late_empty))
    df, warnings = _frames(part)
    k = int((df.depth_valid_ratio == 0).sum())
    assert len(df) / 2 < k < len(df)
    assert _depth_warnings(warnings) == [
        f"depth has no valid pixels in {k} of {len(df)} frames (all NaN, zero or out of range)"
    ]


def test_mostly_invalid_depth_pixels_warn(clean, tmp_path):
    def top_two_thirds_invalid(_, img):
        px = np.frombuffer(img.data, np.uint16).reshape(img.height, img.width).copy()
        px[: img.height * 2 // 3] = 0
        return px

    dst = tmp_path / "sparse_depth.mcap"
    lf.rewrite_mcap(clean, dst, _edit_depth(top_two_thirds_invalid))
    df, warnings = _frames(dst)
    assert df.depth_valid_ratio.mean() < 0.5
    (w,) = _depth_warnings(warnings)
    assert w.startswith("depth is mostly invalid: ") and f"over {len(df)} frames" in w


def test_discover_matches_suffixes_in_any_case(tmp_path):
    from doorlog.pipeline.batch import discover

    root = tmp_path / "logs"
    (root / "sub").mkdir(parents=True)
    for name in ("a.mcap", "B.MCAP", "sub/c.Mcap", "d.bag", "E.BAG", "sub/f.Bag", "notes.txt"):
        (root / name).write_bytes(b"x")
    (root / ".hidden.MCAP").write_bytes(b"x")
    bag2 = root / "ros2bag"
    bag2.mkdir()
    (bag2 / "metadata.yaml").write_text("x")
    (bag2 / "ros2bag_0.MCAP").write_bytes(b"x")  # part of the bag folder, not a log of its own
    found = {str(p.relative_to(root)) for p in discover([root])}
    assert found == {"a.mcap", "B.MCAP", "sub/c.Mcap", "d.bag", "E.BAG", "sub/f.Bag", "ros2bag"}
