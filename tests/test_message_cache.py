"""One read of the small topics per pipeline run (doorlog.io.message_cache), decode-ahead
(doorlog.io.prefetch), and the other throughput changes that must not change a result."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from logfactory import mcap_in, rewrite_mcap, write_ros1_bag, write_ros1_mcap, write_ros2_bag

from doorlog.io import message_cache as mc
from doorlog.io import open_log
from doorlog.io.mcap_source import McapReader
from doorlog.io.message_cache import CachedTopics, memo, message_cache
from doorlog.io.prefetch import prefetch

RGB = "/hsrb/head_rgbd_sensor/rgb/image_rect_color"
DEPTH = "/hsrb/head_rgbd_sensor/depth_registered/image_rect_raw"
READS = [[RGB, DEPTH], ["/tf", "/tf_static"], ["/hsrb/joint_states"], [RGB], ["/tf"],
         ["/hsrb/wrist_wrench/raw", "/hsrb/joint_states"]]  # fmt: skip


def _logs(tmp_path):
    """An indexed ROS 2 MCAP, a ROS 1 MCAP, one with duplicates and messages out of order
    across small chunks, and a ROS 1 bag (not cached: a different reader)."""
    write_ros2_bag(tmp_path / "r2")
    ros2 = mcap_in(tmp_path / "r2")
    write_ros1_mcap(tmp_path / "r1.mcap")
    messy = tmp_path / "messy.mcap"

    def twice(topic, t, data):  # every /tf and joint message twice: duplicates to drop
        return [(t, data)] * (2 if topic in ("/tf", "/hsrb/joint_states") else 1)

    rewrite_mcap(ros2, messy, edit=twice, chunk_size=4096, permute=lambda items: items[::-1])
    write_ros1_bag(tmp_path / "r1.bag")
    return [ros2, tmp_path / "r1.mcap", messy, tmp_path / "r1.bag"]


def _passes(path):
    """Every read of READS with a fresh reader each (as the stages do): raw items, decoded
    stamps and the reader's warnings."""
    out = []
    for topics in READS:
        with open_log(path) as r:
            raw = list(r.raw_messages(topics))
        with open_log(path) as r:
            dec = [(m.topic, m.log_time_ns, type(m.data).__name__) for m in r.messages(topics)]
            out.append((raw, dec, list(r.warnings)))
    return out


def test_cached_reads_are_what_the_file_gives(tmp_path, monkeypatch):
    calls = []
    orig = McapReader._raw_messages

    def counting(self, topics=None):
        calls.append(sorted(topics or []))
        return orig(self, topics)

    monkeypatch.setattr(McapReader, "_raw_messages", counting)
    for path in _logs(tmp_path):
        direct = _passes(path)
        calls.clear()
        with message_cache():
            cached = _passes(path)
        assert cached == direct, path.name
        assert any(w for _, _, w in direct) or path.name != "messy.mcap"  # it has duplicates
        if path.suffix == ".mcap":
            # the image passes read the file; every small-topic read after the first pass
            # came from memory
            image_passes = 2 * sum(1 for t in READS if RGB in t)
            assert len(calls) == image_passes, (path.name, calls)
            assert all(RGB in c for c in calls)
        # nothing stays cached once the run is over
        calls.clear()
        _passes(path)
        assert len(calls) == (2 * len(READS) if path.suffix == ".mcap" else 0)


def test_cached_reads_across_many_compressed_blocks(tmp_path, monkeypatch):
    monkeypatch.setattr(mc, "BLOCK_BYTES", 300)  # a block every few messages
    for path in _logs(tmp_path)[:3]:
        direct = _passes(path)
        with message_cache():
            cached = _passes(path)
            (kept,) = [c for c in mc._active.values() if c is not None]
            assert len(kept._blocks) > 3, path.name
        assert cached == direct, path.name


def test_cached_topics_give_back_what_they_were_given_in_less_memory(monkeypatch):
    monkeypatch.setattr(mc, "BLOCK_BYTES", 4096)
    rng = np.random.default_rng(3)
    kinds = [
        ("/tf", "tf2_msgs/msg/TFMessage"),
        ("/hsrb/joint_states", "sensor_msgs/msg/JointState"),
    ]
    frame = b"base_link\x00odom\x00" * 8  # what TF messages repeat: frame names, headers
    noise = rng.integers(0, 4, (5010, 40), dtype=np.uint8)
    items = [
        (kinds[i % 2][0], 10**18 + 7 * i, kinds[i % 2][1], frame + noise[i].tobytes())
        for i in range(5010)
    ]
    kept = CachedTopics(frozenset(k for k, _ in kinds))
    for it in items:
        kept.add(it)
    assert len(kept) == len(items)
    blocks, pending = len(kept._blocks), len(kept._pending)
    assert pending  # the last messages wait for their block
    assert list(kept) == items and list(kept) == items  # twice: iterating does not consume
    assert (len(kept._blocks), len(kept._pending)) == (blocks, pending)  # nor change anything
    kept.seal()
    assert not kept._pending and list(kept) == items
    assert all(type(x[3]) is bytes and type(x[1]) is int for x in kept)
    assert kept.nbytes < 0.5 * sum(len(x[3]) for x in items)
    assert list(CachedTopics(frozenset())) == []


def test_a_pass_stopped_early_caches_nothing(tmp_path, monkeypatch):
    write_ros2_bag(tmp_path / "r2")
    path = mcap_in(tmp_path / "r2")
    calls = []
    orig = McapReader._raw_messages
    monkeypatch.setattr(
        McapReader, "_raw_messages", lambda self, t=None: calls.append(t) or orig(self, t)
    )
    with message_cache():
        with open_log(path) as r:
            next(iter(r.raw_messages(["/tf"])))  # abandoned after one message
        with open_log(path) as r:
            got = list(r.raw_messages(["/tf"]))
        with open_log(path) as r:
            again = list(r.raw_messages(["/tf"]))
    assert len(calls) == 2 and got == again and len(got) > 1


def test_memo_builds_once_per_run_and_repeats_its_warnings(tmp_path):
    write_ros2_bag(tmp_path / "r2")
    path = mcap_in(tmp_path / "r2")
    built = []

    def build(r):
        built.append(1)
        r.warn("something about TF")
        return object()

    with message_cache():
        with open_log(path) as r1, open_log(path) as r2:
            a = memo(r1, ("k",), lambda: build(r1))
            b = memo(r2, ("k",), lambda: build(r2))
            c = memo(r2, ("other",), lambda: build(r2))
        assert a is b and c is not a and len(built) == 2
        assert r2.warnings == ["something about TF"]
    with open_log(path) as r:
        memo(r, ("k",), lambda: build(r))
    assert len(built) == 3  # outside a run nothing is kept


def test_frames_table_and_tf_the_same_inside_a_run(tmp_path):
    from doorlog.config import LogConfig
    from doorlog.io.frame_table import frame_table

    write_ros2_bag(tmp_path / "r2")
    path = mcap_in(tmp_path / "r2")
    with open_log(path) as r:
        want = frame_table(r, LogConfig())
    with message_cache():
        for _ in range(2):
            with open_log(path) as r:
                got = frame_table(r, LogConfig())
            assert got.equals(want)
    assert np.isfinite(want.cam_x).all()


def test_prefetch_keeps_order_and_raises_where_the_stream_did():
    assert list(prefetch(iter(range(100)), depth=3)) == list(range(100))

    def broken():
        yield from range(5)
        raise ValueError("corrupt frame 5")

    got = []
    with pytest.raises(ValueError, match="corrupt frame 5"):
        for x in prefetch(broken()):
            got.append(x)
    assert got == list(range(5))


def test_prefetch_closed_early_stops_its_thread_and_the_stream():
    closed = []

    def stream():
        try:
            yield from range(10_000)
        finally:
            closed.append(True)

    before = threading.active_count()
    it = prefetch(stream(), depth=2)
    assert [next(it) for _ in range(3)] == [0, 1, 2]
    it.close()
    assert closed == [True] and threading.active_count() == before


def test_anchor_grid_without_torch_equals_torch_s_arithmetic():
    """The numpy grid equals the grid built with torch (as the model built it before)."""
    import math

    import torch

    from doorlog.detect.anchors import anchor_grid
    from doorlog.detect.model import make_anchors

    for h, w in ((96, 96), (416, 416), (333, 333), (64, 128)):
        pts, strs = [], []
        for s in (8, 16, 32):
            ny, nx = math.ceil(h / s), math.ceil(w / s)
            ys, xs = torch.meshgrid(torch.arange(ny), torch.arange(nx), indexing="ij")
            pts.append(torch.stack(((xs.flatten() + 0.5) * s, (ys.flatten() + 0.5) * s), 1))
            strs.append(torch.full((ny * nx,), float(s)))
        want_p, want_s = torch.cat(pts).float().numpy(), torch.cat(strs).numpy()
        got_p, got_s = anchor_grid(h, w, [8, 16, 32])
        assert got_p.dtype == want_p.dtype and np.array_equal(got_p, want_p)
        assert got_s.dtype == want_s.dtype and np.array_equal(got_s, want_s)
        model_p, model_s = make_anchors(h, w, [8, 16, 32])
        assert np.array_equal(model_p.numpy(), want_p) and np.array_equal(model_s.numpy(), want_s)


def test_source_segments_equal_ast_s():
    import ast
    from pathlib import Path

    from doorlog.pipeline.codehash import segment, split_lines

    for src in ["a\r\nb\rc\n", "x = 1", "", "a\n\nb", "é = 'ü'\nq = 1\n", "a\fb\n"]:
        assert "".join(split_lines(src)) == src
    for f in sorted(Path("doorlog/pipeline").glob("*.py")):
        src = f.read_text()
        lines = split_lines(src)
        for node in ast.walk(ast.parse(src)):
            if hasattr(node, "end_lineno"):
                assert segment(lines, node) == (ast.get_source_segment(src, node) or "")


def test_detection_scores_equal_a_frame_by_frame_computation():
    import pandas as pd

    from doorlog.detect.classes import CLASS_NAMES
    from doorlog.detect.evaluate import ImageBoxes, evaluate
    from doorlog.report.scores import DIFFICULT_BELOW, detection_scores

    rng = np.random.default_rng(3)
    stamps = np.arange(30) * 1000
    n = 200
    xy = rng.uniform(0, 400, (n, 2))
    boxes = pd.DataFrame({"stamp_ns": rng.choice(stamps, n), "cls": rng.choice(CLASS_NAMES, n),
                          "vx0": xy[:, 0], "vy0": xy[:, 1], "vx1": xy[:, 0] + 40,
                          "vy1": xy[:, 1] + 60, "visible_px": rng.integers(0, 3, n) * 100,
                          "visible_fraction": rng.uniform(0, 1, n)})  # fmt: skip
    d = boxes.sample(150, random_state=1)
    jitter = rng.normal(0, 8, (150, 4))
    dets = pd.DataFrame({"stamp_ns": d.stamp_ns.to_numpy(), "class": d.cls.to_numpy(),
                         "score": rng.uniform(0.25, 1, 150),
                         "x1": d.vx0.to_numpy() + jitter[:, 0], "y1": d.vy0.to_numpy() + jitter[:, 1],
                         "x2": d.vx1.to_numpy() + jitter[:, 2],
                         "y2": d.vy1.to_numpy() + jitter[:, 3]})  # fmt: skip
    got = detection_scores(dets, boxes)
    cid = {c: i for i, c in enumerate(CLASS_NAMES)}
    vis = boxes[boxes.visible_px > 0]
    gts, ds = [], []
    for t in sorted(set(boxes.stamp_ns)):
        g, e = vis[vis.stamp_ns == t], dets[dets.stamp_ns == t]
        gts.append(ImageBoxes(g[["vx0", "vy0", "vx1", "vy1"]].to_numpy(float),
                              g.cls.map(cid).to_numpy(int),
                              difficult=(g.visible_fraction < DIFFICULT_BELOW).to_numpy()))  # fmt: skip
        ds.append(ImageBoxes(e[["x1", "y1", "x2", "y2"]].to_numpy(float),
                             e["class"].map(cid).to_numpy(int), e.score.to_numpy(float)))  # fmt: skip
    want = evaluate(gts, ds, CLASS_NAMES, 0.5, coco=False)
    assert got["mAP"] == want.mAP and 0 < got["mAP"] < 1
    assert got["ap"] == {k: v.ap for k, v in want.classes.items()}
