"""Each model against hand-made lines and arcs with outliers (ground truth known)."""

from __future__ import annotations

import numpy as np
import pytest

from doorlog.articulation import models as m
from doorlog.articulation import simulate as sim
from doorlog.articulation.config import ArticulationConfig
from doorlog.articulation.mlesac import mlesac

CFG = ArticulationConfig(gravity=None)  # random directions: no up direction to prefer


def _line_with_outliers(rng, n=200, ratio=0.25):
    d = np.array([0.6, -0.3, 0.2])
    d /= np.linalg.norm(d)
    a = np.array([0.4, 1.0, -0.2])
    t = np.linspace(0, 0.5, n)
    clean = a + t[:, None] * d
    pts = clean + rng.normal(0, 0.003, clean.shape)
    out = rng.random(n) < ratio
    pts[out] += rng.uniform(-0.3, 0.3, (out.sum(), 3))
    return pts, out, a, d


def _arc_with_outliers(rng, n=200, ratio=0.25, radius=0.55):
    axis = np.array([0.1, 0.2, 1.0])
    axis /= np.linalg.norm(axis)
    s = sim.revolute(n, radius, 1.3, 0.003, ratio, 0.3, axis, np.array([1.0, -2.0, 0.5]), rng=rng)
    return s


def test_prismatic_recovers_line_and_outliers():
    rng = np.random.default_rng(1)
    pts, out, a, d = _line_with_outliers(rng)
    res = mlesac("prismatic", pts, CFG, np.random.default_rng(0))
    model = res.model
    assert isinstance(model, m.PrismaticModel)
    assert np.degrees(sim.axis_angle_error(model.direction, d)) < 1.0
    # The fitted line passes through the true one: distance of the true origin to it.
    assert model.errors(a[None])[0] < 0.003
    # Gross outliers (moved by more than 5 cm off the line) are not inliers.
    gross = out & (model.errors(pts) > 0.05)
    assert not np.any(res.inliers[gross])
    assert res.inliers[~out].mean() > 0.97
    # Configuration: distance along the line from the first observation's projection.
    q = model.configuration(pts[~out])
    t_true = (pts[~out] - pts[0]) @ d
    assert np.allclose(q - q[0], t_true - t_true[0], atol=0.01)
    assert model.direction @ (pts[-1] - pts[0]) > 0  # points along the motion


def test_revolute_recovers_arc_with_outliers():
    rng = np.random.default_rng(2)
    s = _arc_with_outliers(rng)
    res = mlesac("revolute", s.positions, CFG, np.random.default_rng(0))
    model = res.model
    assert isinstance(model, m.RevoluteModel)
    assert abs(model.radius - s.truth.radius) < 0.01
    assert np.linalg.norm(model.center - s.truth.center) < 0.015
    assert np.degrees(sim.axis_angle_error(model.axis, s.truth.axis)) < 2.0
    # The angle on the arc grows by the true opening angle (1.3 rad) over the motion.
    q = model.configuration(s.clean)
    assert abs((q[-1] - q[0]) - 1.3) < 0.03
    # Inlier probability: outliers far from the circle are not inliers.
    far = s.outliers & (model.errors(s.positions) > 0.05)
    assert far.any() and not np.any(res.inliers[far])


def test_rigid_fits_still_handle_with_outliers():
    rng = np.random.default_rng(3)
    p0 = np.array([0.3, 0.2, 0.9])
    pts = p0 + rng.normal(0, 0.002, (100, 3))
    pts[:20] += rng.uniform(-0.5, 0.5, (20, 3))
    res = mlesac("rigid", pts, CFG, np.random.default_rng(0))
    assert np.linalg.norm(res.model.position - p0) < 0.002
    assert 0.75 < res.gamma < 0.85


def test_vectorised_errors_match_independent_geometry():
    rng = np.random.default_rng(4)
    pts = rng.normal(0, 0.5, (30, 3))
    c = np.array([0.1, -0.2, 0.3])
    n = np.array([0.3, -0.4, 0.8])
    n /= np.linalg.norm(n)
    r = 0.7
    # Independent: distance to a densely sampled circle.
    u = np.cross(n, [1.0, 0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    th = np.linspace(0, 2 * np.pi, 200001)
    circle = c + r * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * v)
    brute = np.array([np.min(np.linalg.norm(circle - p, axis=1)) for p in pts])
    got = m.revolute_errors(np.concatenate([c, n, [r]])[None], pts)[0]
    assert np.allclose(got, brute, atol=1e-4)
    # Line: distance via the cross product formula.
    a, d = np.array([0.2, 0.1, 0.0]), n
    cross = np.linalg.norm(np.cross(pts - a, d), axis=1)
    assert np.allclose(m.prismatic_errors(np.concatenate([a, d])[None], pts)[0], cross)


def test_circumcircle_hypothesis_is_exact():
    c, r = np.array([0.5, 0.5, 0.2]), 0.4
    ang = np.array([0.1, 1.0, 2.5])
    pts = c + r * np.column_stack([np.cos(ang), np.sin(ang), np.zeros(3)])
    rows, valid = m.revolute_hypotheses(pts, np.array([[0, 1, 2]]))
    assert valid[0]
    assert np.allclose(rows[0, :3], c) and np.isclose(rows[0, 6], r)
    assert np.isclose(abs(rows[0, 5]), 1.0)
    # Collinear points are not a circle.
    line = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0]])
    assert not m.revolute_hypotheses(line, np.array([[0, 1, 2]]))[1][0]


def test_predict_and_predict_next_follow_the_model():
    s = sim.revolute(50, 0.5, 1.0, 0.0, rng=np.random.default_rng(0))
    model = m.build_model("revolute", np.r_[s.truth.center, s.truth.axis, 0.5], s.clean)
    q = model.configuration(s.clean)
    assert np.allclose(model.predict(q), s.clean, atol=1e-9)
    step = q[1] - q[0]
    nxt = model.predict_next(s.clean, 3)
    expected = model.predict(q[-1] + step * np.arange(1, 4))
    assert np.allclose(nxt, expected)
    assert np.allclose(np.linalg.norm(nxt - s.truth.center, axis=1), 0.5)
    line = sim.prismatic(20, 0.3, 0.0, rng=np.random.default_rng(0))
    pm = m.build_model("prismatic", np.r_[line.clean[0], line.truth.direction], line.clean)
    assert np.allclose(
        pm.predict_next(line.clean, 1)[0], line.clean[-1] + (0.3 / 19) * line.truth.direction
    )


@pytest.mark.parametrize("name", ["rigid", "prismatic", "revolute"])
def test_params_round_trip(name):
    s = sim.revolute(40, 0.5, 1.0, 0.002, rng=np.random.default_rng(5))
    res = mlesac(name, s.positions, CFG, np.random.default_rng(0))
    again = m.model_from_params(name, res.model.params())
    assert np.allclose(again.errors(s.positions), res.model.errors(s.positions))
    assert np.allclose(again.configuration(s.positions), res.model.configuration(s.positions))


def test_orientation_option_scores_the_turning_handle():
    # A door whose handle turns with it: with orientations, a prismatic model (constant
    # orientation) is penalised; the revolute model predicts the turn.
    from doorlog.articulation.select import fit_all

    s = sim.revolute(60, 0.5, 0.3, 0.003, orientation_noise=0.02, rng=np.random.default_rng(6))
    cfg = CFG.replace(use_orientation=True)
    with_o = fit_all(s.positions, cfg, orientations=s.orientations)
    without = fit_all(s.positions, CFG, orientations=s.orientations)
    assert with_o.best == "revolute"
    rev = with_o.fits["revolute"].model
    pred = rev.predict_orientation(rev.configuration(s.positions))
    err = m.orientation_errors(m.Rotation.from_quat(pred), s.orientations)
    assert np.median(err) < 0.05
    d_with = with_o.bic["prismatic"] - with_o.bic["revolute"]
    d_without = without.bic["prismatic"] - without.bic["revolute"]
    assert d_with > d_without
