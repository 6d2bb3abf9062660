"""TF buffer against hand-computed transforms."""

from __future__ import annotations

import numpy as np
import pytest

from doorlog.errors import TFLookupError
from doorlog.io.records import Header, Transform
from doorlog.io.tf import TFBuffer

S = 1_000_000_000


def tr(parent, child, t_ns, xyz, yaw):
    q = (0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2))
    return Transform(Header(t_ns, parent), child, np.array(xyz, float), np.array(q))


def rz(yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@pytest.fixture
def buf():
    b = TFBuffer(max_gap_ns=2 * S)
    b.add(tr("odom", "base", 0, [0, 0, 0], 0.0))
    b.add(tr("odom", "base", 1 * S, [2, 0, 0], np.pi / 2))
    b.add(tr("base", "cam", 0, [0.5, 0, 1.0], 0.0), static=True)
    b.add(tr("odom", "door", 0, [3, 1, 0], np.pi), static=True)
    return b


def test_interpolates_translation_and_rotation(buf):
    m = buf.lookup("odom", "base", S // 2)
    np.testing.assert_allclose(m[:3, 3], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(m[:3, :3], rz(np.pi / 4), atol=1e-12)
    m = buf.lookup("odom", "base", S // 4)
    np.testing.assert_allclose(m[:3, 3], [0.5, 0, 0], atol=1e-12)
    np.testing.assert_allclose(m[:3, :3], rz(np.pi / 8), atol=1e-12)


def test_chain_with_static_and_inverse(buf):
    # cam in odom at t=1 s: base at (2,0,0) turned 90 deg, cam 0.5 ahead of base, 1 m up
    m = buf.lookup("odom", "cam", S)
    np.testing.assert_allclose(m[:3, 3], [2, 0.5, 1.0], atol=1e-12)
    np.testing.assert_allclose(m[:3, :3], rz(np.pi / 2), atol=1e-12)
    inv = buf.lookup("cam", "odom", S)
    np.testing.assert_allclose(inv @ m, np.eye(4), atol=1e-12)
    # sibling lookup through the common parent: door in cam
    d = buf.lookup("cam", "door", S)
    expected = np.linalg.inv(m) @ buf.lookup("odom", "door", S)
    np.testing.assert_allclose(d, expected, atol=1e-12)
    # the door in cam frame by hand: door at (3,1,0) yaw pi; cam at (2,0.5,1) yaw pi/2
    p = rz(np.pi / 2).T @ (np.array([3, 1, 0]) - [2, 0.5, 1.0])
    np.testing.assert_allclose(d[:3, 3], p, atol=1e-12)


def test_exact_sample_and_many(buf):
    ms = buf.lookup_many("odom", "base", np.array([0, S // 2, S]))
    np.testing.assert_allclose(ms[2][:3, 3], [2, 0, 0])
    np.testing.assert_allclose(ms[1][:3, 3], [1, 0, 0])


def test_shortest_rotation_path_across_pi():
    b = TFBuffer()
    b.add(tr("a", "b", 0, [0, 0, 0], np.pi - 0.1))
    b.add(tr("a", "b", S, [0, 0, 0], -np.pi + 0.1))  # 0.2 rad apart across +-pi
    m = b.lookup("a", "b", S // 2)
    np.testing.assert_allclose(m[:3, :3], rz(np.pi), atol=1e-12)


@pytest.mark.parametrize("t", [-1, S + 1])
def test_no_extrapolation(buf, t):
    with pytest.raises(TFLookupError, match="extrapolate"):
        buf.lookup("odom", "base", t)


def test_unknown_and_disconnected(buf):
    buf.add(tr("map", "other", 0, [0, 0, 0], 0), static=True)
    with pytest.raises(TFLookupError, match="unknown frame"):
        buf.lookup("odom", "nope", 0)
    with pytest.raises(TFLookupError, match="not connected"):
        buf.lookup("odom", "other", 0)


def test_gap_is_a_failure():
    b = TFBuffer(max_gap_ns=S)
    b.add(tr("odom", "base", 0, [0, 0, 0], 0))
    b.add(tr("odom", "base", 5 * S, [1, 0, 0], 0))
    with pytest.raises(TFLookupError, match="gap"):
        b.lookup("odom", "base", 2 * S)
    assert b.can_transform("odom", "base", 5 * S)


def test_out_of_order_and_duplicate_samples():
    b = TFBuffer()
    b.add(tr("odom", "base", S, [2, 0, 0], 0))
    b.add(tr("odom", "base", 0, [0, 0, 0], 0))
    b.add(tr("odom", "base", 0, [9, 9, 9], 0))  # duplicate stamp: first kept
    np.testing.assert_allclose(b.lookup("odom", "base", S // 2)[:3, 3], [1, 0, 0])


def test_a_long_edge_packed_in_chunks_gives_the_same_lookups(monkeypatch):
    """Samples beyond a chunk are packed into arrays: lookups are those of one flat list."""
    import doorlog.io.tf as tfmod

    rng = np.random.default_rng(0)
    stamps = rng.permutation(np.arange(50) * 10_000_000)  # out of order, as a bag may hold
    samples = [
        Transform(Header(int(s), "odom"), "base", rng.normal(size=3), rng.normal(size=4))
        for s in stamps
    ]
    bufs = []
    for chunk in (10_000, 7):
        monkeypatch.setattr(tfmod, "CHUNK", chunk)
        b = tfmod.TFBuffer()
        for tr in samples:
            b.add(tr)
        bufs.append(b)
    at = np.arange(5, 480, 3) * 1_000_000
    np.testing.assert_array_equal(
        bufs[0].lookup_many("odom", "base", at), bufs[1].lookup_many("odom", "base", at)
    )
    assert bufs[1]._dynamic["base"]._packed  # the second did pack


def test_samples_added_after_a_lookup_join_the_sorted_ones_as_if_added_at_once(monkeypatch):
    """A lookup sorts an edge's samples into the arrays that then replace its chunks; samples
    added afterwards (out of order, some duplicating a stamp) give what one buffer of them all
    gives, the first of a duplicated stamp kept."""
    import doorlog.io.tf as tfmod

    monkeypatch.setattr(tfmod, "CHUNK", 6)
    rng = np.random.default_rng(4)
    stamps = list(rng.permutation(np.arange(40) * 10_000_000)) + [50_000_000, 120_000_000] * 2
    samples = [
        Transform(Header(int(s), "odom"), "base", rng.normal(size=3), rng.normal(size=4))
        for s in stamps
    ]
    at = np.arange(5, 390, 3) * 1_000_000
    whole, step = tfmod.TFBuffer(), tfmod.TFBuffer()
    for tr in samples:
        whole.add(tr)
    for i, tr in enumerate(samples):
        step.add(tr)
        if i % 9 == 8:
            step._dynamic["base"].arrays()  # what a lookup builds: the chunks are replaced
    assert len(step._dynamic["base"]._packed) <= 2  # held once, not chunk by chunk
    for a, b in zip(whole._dynamic["base"].arrays(), step._dynamic["base"].arrays(), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(
        whole.lookup_many("odom", "base", at), step.lookup_many("odom", "base", at)
    )
