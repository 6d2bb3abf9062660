"""Trajectory files and the bad inputs of issue 6: never a crash, a clear message or rigid."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from doorlog.articulation import simulate as sim
from doorlog.articulation.select import fit_all
from doorlog.articulation.trajectory_io import Trajectory, read_trajectory, write_trajectory
from doorlog.errors import DoorlogError


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_text_formats(tmp_path):
    rng = np.random.default_rng(0)
    xyz = rng.normal(size=(5, 3))
    quat = rng.normal(size=(5, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    wh = rng.uniform(10, 20, (5, 2))
    p3 = _write(tmp_path, "a.log", "\n".join(" ".join(map(str, r)) for r in xyz) + "\n\n")
    p5 = _write(tmp_path, "b.dat", "\n".join(" ".join(map(str, r)) for r in np.hstack([xyz, wh])))
    p9 = _write(
        tmp_path,
        "c",
        "# comment\n" + "\n".join("  ".join(map(str, r)) for r in np.hstack([xyz, quat, wh])),
    )
    t3, t5, t9 = read_trajectory(p3), read_trajectory(p5), read_trajectory(p9)
    for t in (t3, t5, t9):
        assert np.allclose(t.positions, xyz)
    assert t3.orientations is None and t5.orientations is None
    assert np.allclose(t9.orientations, quat)


def test_parquet_round_trip_and_any_suffix(tmp_path):
    rng = np.random.default_rng(1)
    quat = rng.normal(size=(4, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    traj = Trajectory(rng.normal(size=(4, 3)), quat, np.arange(4) * 10**8)
    p = write_trajectory(traj, tmp_path / "t.parquet")
    odd = tmp_path / "t.traj"
    odd.write_bytes(p.read_bytes())
    for path in (p, odd):
        back = read_trajectory(path)
        assert np.allclose(back.positions, traj.positions)
        assert np.allclose(back.orientations, quat)
        assert list(back.stamps_ns) == list(traj.stamps_ns)
    pd.DataFrame({"x": [1.0], "y": [2.0]}).to_parquet(tmp_path / "bad.parquet")
    with pytest.raises(DoorlogError, match="lacks column"):
        read_trajectory(tmp_path / "bad.parquet")


@pytest.mark.parametrize(
    "text, match",
    [
        ("1 2\n3 4\n", "expected at least 3"),
        ("0 0 0\n1 2\n", r":2: 2 column"),
        ("1 a 3\n", "non-numeric"),
        ("", "empty"),
        ("nan nan nan\nnan 1 2\n", "all rows NaN"),
    ],
)
def test_bad_files_give_clear_messages(tmp_path, text, match):
    with pytest.raises(DoorlogError, match=match):
        read_trajectory(_write(tmp_path, "bad.txt", text))


def test_binary_and_missing_files(tmp_path):
    p = tmp_path / "bin.txt"
    p.write_bytes(b"\xff\xfe\x00\x81garbage")
    with pytest.raises(DoorlogError):
        read_trajectory(p)
    with pytest.raises(DoorlogError, match="no such file"):
        read_trajectory(tmp_path / "none.txt")


def test_nan_rows_are_dropped_with_a_warning(tmp_path):
    s = sim.prismatic(30, 0.3, 0.002, rng=np.random.default_rng(2))
    lines = [" ".join(map(str, r)) for r in s.positions]
    lines[5] = "nan 0 0"
    lines[9] = "0 inf 0"
    t = read_trajectory(_write(tmp_path, "n.txt", "\n".join(lines)))
    assert len(t) == 28 and t.warnings
    sel = fit_all(t.positions)
    assert sel.best == "prismatic"
    # fit_all drops them too when given raw arrays.
    raw = s.positions.copy()
    raw[3] = np.nan
    sel2 = fit_all(raw)
    assert sel2.n == 29 and any("NaN" in w for w in sel2.warnings)


@pytest.mark.parametrize("n", [1, 2])
def test_fewer_points_than_a_minimal_sample(n):
    pts = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])[:n]
    sel = fit_all(pts)
    assert sel.posterior["revolute"] == 0.0
    assert any("minimal sample" in w for w in sel.warnings)
    if n == 1:
        assert sel.best == "rigid"
    assert sel.to_dict()["bic"]["revolute"] is None


def test_identical_points_are_rigid_with_a_warning():
    sel = fit_all(np.tile([0.5, 0.2, 0.9], (20, 1)))
    assert sel.best == "rigid" and sel.posterior["rigid"] == 1.0
    assert any("identical" in w for w in sel.warnings)
    assert np.allclose(sel.model.position, [0.5, 0.2, 0.9])


def test_empty_or_malformed_arrays():
    with pytest.raises(DoorlogError):
        fit_all(np.full((4, 3), np.nan))
    with pytest.raises(DoorlogError):
        fit_all(np.zeros((0, 3)))
    with pytest.raises(DoorlogError, match="shape"):
        fit_all(np.zeros((5, 2)))
