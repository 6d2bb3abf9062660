"""Slides from the track and the perceived front (doorlog.articulation.front_normal): against
generated drawer and sliding-door tracks whose direction is known, with the slowly varying
position bias of a held handle."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from tracks import slide

from doorlog.articulation import ArticulationConfig, fit_all
from doorlog.articulation.front_normal import effective_n, front_normal, refine_slide

CFG = ArticulationConfig()
# The direction refinement is tested on the line fit: a short slide whose bias bows it can be
# called an arc by positions alone (the hand's turn decides those: test_articulation_hand_turn).
LINE = ("rigid", "prismatic")


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(min(abs(a @ b) / np.linalg.norm(a) / np.linalg.norm(b), 1))))


def _tilted(v: np.ndarray, deg: float, rng: np.random.Generator) -> np.ndarray:
    """``v`` turned by ``deg`` about a random axis normal to it."""
    side = np.cross(v, rng.normal(size=3))
    side /= np.linalg.norm(side)
    t = np.radians(deg)
    return np.cos(t) * v + np.sin(t) * side


def _slide(seed: int, along_normal: bool = True):
    """A generated slide (``tracks.slide``) and its front's normal."""
    pts, e, rng = slide(seed)
    normal = e if along_normal else np.array([-e[1], e[0], 0.0])
    return pts, e, normal, rng


def test_effective_n_of_white_and_correlated_residuals():
    rng = np.random.default_rng(0)
    white = rng.normal(size=(2000, 2))
    assert effective_n(white) == pytest.approx(2000, rel=0.1)
    ar = np.zeros((2000, 2))
    for i in range(1, 2000):  # AR(1), rho = 0.9: n (1 - rho) / (1 + rho) = 105
        ar[i] = 0.9 * ar[i - 1] + rng.normal(size=2)
    assert effective_n(ar) == pytest.approx(2000 * 0.1 / 1.9, rel=0.25)
    assert effective_n(np.zeros((3, 2))) == 3


def test_a_drawer_direction_comes_from_track_and_front():
    """Over 12 generated drawers, with a front normal 0.5 deg off: the refined direction's
    median error is under 60 % of the track's own (1.5 deg), and its worst below the track's."""
    before, after = [], []
    for seed in range(12):
        pts, e, normal, rng = _slide(seed)
        sel = fit_all(pts, CFG, models=LINE)
        assert sel.best == "prismatic"
        before.append(_angle(sel.model.direction, e))
        sel = refine_slide(sel, pts, _tilted(normal, 0.5, rng), CFG, frames=30)
        assert sel.refined["by"] == "front_normal" and sel.refined["kind"] == "along_normal"
        assert sel.refined["frames"] == 30
        after.append(_angle(sel.model.direction, e))
        # the refined line still runs through the track
        assert np.median(sel.model.errors(pts)) < 0.01
    assert np.median(after) < 0.6 * np.median(before), (before, after)
    assert max(after) < max(before), (before, after)


def test_a_sliding_door_keeps_its_direction_in_the_panel():
    pts, e, normal, rng = _slide(4, along_normal=False)
    sel = fit_all(pts, CFG, models=LINE)
    before = abs(float(sel.model.direction @ normal))
    sel = refine_slide(sel, pts, normal, CFG)
    assert sel.refined["kind"] == "in_panel"
    assert abs(float(sel.model.direction @ normal)) < before


def test_an_unrelated_normal_or_no_slide_changes_nothing():
    pts, e, normal, rng = _slide(2)
    sel = fit_all(pts, CFG, models=LINE)
    params = sel.model.params()
    sel = refine_slide(sel, pts, _tilted(normal, 45.0, rng), CFG)
    assert sel.refined == {} and sel.model.params() == params
    assert any("front normal not used" in w for w in sel.warnings)
    assert refine_slide(fit_all(pts, CFG, models=LINE), pts, None, CFG).refined == {}
    off = ArticulationConfig(front_normal_refine=False)
    assert refine_slide(fit_all(pts, off, models=LINE), pts, normal, off).refined == {}
    t = np.linspace(0, 1.2, 80)
    arc = np.c_[0.5 * np.cos(t), 0.5 * np.sin(t), np.zeros_like(t)]
    sel = fit_all(arc, CFG)
    assert sel.best == "revolute"
    assert refine_slide(sel, arc, np.array([1.0, 0.0, 0.0]), CFG).refined == {}


def test_front_normal_of_the_held_handle_before_the_opening():
    rng = np.random.default_rng(0)
    rows = []
    true = np.array([1.0, 0.0, 0.0])
    for k in range(8):  # the held handle, its normal's sign flipping between frames
        n = _tilted(true, 0.3, rng) * (-1 if k % 2 else 1)
        rows.append((k, 1.0, 0.0, 0.8, *n))
    rows.append((3, 1.0, 0.5, 0.8, 0.0, 1.0, 0.0))  # another handle, 0.5 m away
    rows.append((20, 1.0, 0.0, 0.8, 0.0, 1.0, 0.0))  # after the opening began
    rows.append((4, 1.0, 0.0, 0.8, np.nan, np.nan, np.nan))  # no plane in that frame
    cols = ["stamp_ns", "handle_x", "handle_y", "handle_z", "normal_x", "normal_y", "normal_z"]
    g = pd.DataFrame(rows, columns=cols)
    normal, frames = front_normal(g, np.array([1.02, 0.0, 0.8]), before_ns=10)
    assert frames == 8
    assert _angle(normal, true) < 0.3
    assert front_normal(g.iloc[:2], np.array([1.0, 0.0, 0.8]), before_ns=10) is None
    assert front_normal(None, np.zeros(3), 0) is None
    assert front_normal(g.drop(columns=["normal_x"]), np.zeros(3), 0) is None
