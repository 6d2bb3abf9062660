"""Hinged doors from the hand's turn (doorlog.articulation.hand_turn): against generated
tracks whose hinge is known, with the slowly varying position bias of a held handle."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from tracks import slide

from doorlog.articulation import ArticulationConfig, fit_all
from doorlog.articulation.hand_turn import refine_selection, use_hand
from doorlog.sim.session import smooth_noise

CFG = ArticulationConfig()


def _door(seed: int, lever_share: float = 0.0):
    """A held handle on a vertical hinge: positions with a 3 mm slow bias, exact hand turns.

    With ``lever_share`` the first part of the track has the hand turned 40 deg about the
    handle's spindle (a lever held down) and the tracked point 3 cm off the leaf's.
    """
    rng = np.random.default_rng(seed)
    hinge = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), 0.0])
    radius = rng.uniform(0.35, 0.85)
    sign = rng.choice([-1.0, 1.0])
    axis = np.array([0.0, 0.0, sign])
    phi0 = rng.uniform(0, 2 * np.pi)
    n = 150
    q = np.linspace(0.0, rng.uniform(0.9, 1.4), n)
    turn = Rotation.from_rotvec(q[:, None] * axis)
    u0 = radius * np.array([np.cos(phi0), np.sin(phi0), 0.0])
    height = rng.uniform(0.4, 1.1)
    pts = hinge + np.array([0, 0, height]) + turn.apply(u0)
    hand0 = Rotation.from_euler("xyz", rng.uniform(-np.pi, np.pi, 3))
    hand = turn * hand0
    k = int(lever_share * n)
    if k:
        spindle = np.cross(axis, u0) / radius  # horizontal, tangent to the arc
        lever = Rotation.from_rotvec(np.radians(40) * np.outer(np.ones(k), spindle))
        hand = Rotation.concatenate([turn[:k] * lever * hand0, hand[k:]])
        pts[:k] += turn[:k].apply(np.array([0.0, 0.0, 0.03]))
    pts = pts + smooth_noise(rng, n, 0.003, 12)
    return pts, hand.as_quat(), hinge, axis


def _errors(sel, hinge, axis):
    p = sel.model.params()
    n = np.asarray(p["axis"])
    ang = np.degrees(np.arccos(min(abs(n @ axis), 1.0)))
    d = np.asarray(p["center"]) - hinge
    return ang, float(np.linalg.norm(d - (d @ axis) * axis))


@pytest.mark.parametrize(("lever_share", "hinge_tol"), [(0.0, 0.01), (0.15, 0.015)])
def test_the_hand_turn_pins_hinge_and_axis(lever_share, hinge_tol):
    """Over 8 generated doors the refined hinge is within 1 cm (1.5 cm when the first 15 % of
    the track, the lever held down, cannot be used) and the axis within 0.5 deg; the position
    fit alone misses by more (its worst hinge error is over twice as large)."""
    before, after, axes = [], [], []
    for seed in range(8):
        pts, quats, hinge, axis = _door(seed, lever_share)
        sel = fit_all(pts, CFG)
        assert sel.best == "revolute"
        before.append(_errors(sel, hinge, axis)[1])
        sel = refine_selection(sel, pts, quats, CFG)
        assert sel.refined["by"] == "hand_orientation"
        assert sel.refined["rigid_share"] == pytest.approx(1.0 - lever_share, abs=0.05)
        ang, err = _errors(sel, hinge, axis)
        after.append(err)
        axes.append(ang)
        assert sel.to_dict()["refined"] == sel.refined
    assert max(after) < hinge_tol, after
    assert max(axes) < 0.5, axes
    assert max(before) > 2 * max(after), (before, after)


def test_orientations_of_a_hand_that_does_not_turn_with_the_door_are_not_used():
    pts, _, hinge, axis = _door(3)
    rng = np.random.default_rng(0)
    junk = Rotation.random(len(pts), random_state=rng).as_quat()
    sel = fit_all(pts, CFG)
    params = sel.model.params()
    sel = refine_selection(sel, pts, junk, CFG)
    assert sel.refined == {}
    assert sel.model.params() == params
    assert any("hand orientation not used" in w for w in sel.warnings)


def test_nothing_changes_without_valid_orientations_or_a_hinge():
    pts, quats, _, _ = _door(1)
    for q in (None, np.full_like(quats, np.nan), quats[:-1]):
        sel = fit_all(pts, CFG)
        params = sel.model.params()
        assert refine_selection(sel, pts, q, CFG).refined == {}
        assert sel.model.params() == params
    off = ArticulationConfig(turn_refine=False)
    assert refine_selection(fit_all(pts, off), pts, quats, off).refined == {}
    line = np.c_[np.linspace(0, 0.3, 60), np.zeros(60), np.zeros(60)]
    line += np.random.default_rng(2).normal(0, 0.001, line.shape)
    still = np.tile(Rotation.identity().as_quat(), (60, 1))
    sel = refine_selection(fit_all(line, CFG), line, still, CFG)
    assert sel.best == "prismatic" and sel.refined == {}


def test_rows_dropped_by_the_fit_are_dropped_for_the_orientations_too():
    """NaN positions and the release trim keep positions and orientations aligned."""
    pts, quats, hinge, axis = _door(5)
    pts = pts.copy()
    pts[[10, 40]] = np.nan
    sel = refine_selection(fit_all(pts, CFG), pts, quats, CFG)
    assert sel.refined["n"] == len(pts) - 2 - sum(sel.trimmed)
    assert _errors(sel, hinge, axis)[1] < 0.01


def _bowed_slide(seed: int):
    """A generated slide (``tracks.slide``; positions alone call some of these arcs); the hand
    does not turn (0.1 deg noise)."""
    pts, _, rng = slide(seed)
    hand = Rotation.from_euler("xyz", rng.uniform(-np.pi, np.pi, 3))
    wobble = Rotation.from_rotvec(rng.normal(0, np.radians(0.1), (len(pts), 3)))
    return pts, (wobble * hand).as_quat()


def test_a_still_hand_makes_a_bowed_slide_a_slide():
    """Of 30 generated slides, positions alone call several arcs; with the hand's turn every
    one is prismatic, and the hinged doors of the first test stay revolute."""
    alone = with_hand = 0
    for seed in range(30):
        pts, quats = _bowed_slide(seed)
        sel = fit_all(pts, CFG)
        alone += sel.best == "prismatic"
        sel = use_hand(sel, pts, quats, CFG)
        with_hand += sel.best == "prismatic"
        assert set(sel.turn_loglik) == {"rigid", "prismatic", "revolute"}
        assert sel.refined == {} and sel.status == "ok"
        assert abs(sum(sel.posterior.values()) - 1) < 1e-9
        if sel.best == "prismatic":
            assert "turn_loglik" in sel.to_dict()["terms"]["prismatic"]
    assert alone <= 25 and with_hand == 30, (alone, with_hand)
    for seed in range(4):
        pts, quats, _, _ = _door(seed, 0.15)
        sel = use_hand(fit_all(pts, CFG), pts, quats, CFG)
        assert sel.best == "revolute" and sel.posterior["revolute"] > 0.99
        assert sel.refined["by"] == "hand_orientation"
    off = ArticulationConfig(turn_evidence=False)
    pts, quats = _bowed_slide(0)
    assert use_hand(fit_all(pts, off), pts, quats, off).turn_loglik == {}


def _short_arc(seed: int, arc: float = 0.4, step: float = 0.03):
    """A person's short opening seen by the camera: the perceived front turns with the leaf
    (0.5 deg noise, about the vertical: the grasp stage's handle frame lies on the floor
    plane), the handle's positions (2 mm noise) jump by ``step`` along the leaf while it is
    still (the hand arrives and covers part of the handle) and keep that bias as it turns."""
    rng = np.random.default_rng(seed)
    hinge = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), 0.0])
    radius = rng.uniform(0.35, 0.85)
    axis = np.array([0.0, 0.0, rng.choice([-1.0, 1.0])])
    phi0 = rng.uniform(0, 2 * np.pi)
    n = 60
    q = np.concatenate([np.zeros(n // 3), np.linspace(0.0, arc, n - n // 3)])
    turn = Rotation.from_rotvec(q[:, None] * axis)
    u0 = radius * np.array([np.cos(phi0), np.sin(phi0), 0.0])
    pts = hinge + np.array([0, 0, 0.9]) + turn.apply(u0)
    along = np.cross(axis, u0) / radius  # tangent to the arc at angle 0
    pts[n // 4 :] += turn[n // 4 :].apply(step * along)
    pts = pts + rng.normal(0, 0.002, pts.shape)
    noise = Rotation.from_rotvec(np.outer(rng.normal(0, np.radians(0.5), n), [0.0, 0.0, 1.0]))
    front = noise * turn * Rotation.from_euler("z", rng.uniform(-np.pi, np.pi))
    return pts, front.as_quat(), hinge, axis


def test_a_short_biased_arc_gets_its_hinge_from_the_turn():
    """Over 8 short openings (23 deg) whose positions jump by 3 cm when the hand arrives, the
    hinge from the perceived front's turn (:func:`turn_seed`, then the joint refinement since
    the leaf turned) is within 2 cm and the axis within 1 deg; positions alone miss the hinge
    by more than twice as much (medians)."""
    from doorlog.articulation.hand_turn import turn_seed

    before, after, axes = [], [], []
    for seed in range(8):
        pts, quats, hinge, axis = _short_arc(seed)
        assert turn_seed(pts, quats, CFG.turn_seed_min_deg) is not None
        sel = fit_all(pts, CFG)
        before.append(_errors(sel, hinge, axis)[1] if sel.best == "revolute" else np.inf)
        sel = use_hand(fit_all(pts, CFG), pts, quats, CFG, since_turn=True)
        assert sel.best == "revolute", sel.bic
        ang, err = _errors(sel, hinge, axis)
        after.append(err)
        axes.append(ang)
    assert max(after) < 0.02, after
    assert max(axes) < 1.0, axes
    assert np.median(before) > 2 * np.median(after), (before, after)


def test_a_front_that_does_not_turn_seeds_nothing_and_a_slide_stays_a_slide():
    """A drawer's perceived front keeps its orientation (1 deg noise): no turn seed, and the
    selection stays prismatic with the front's orientations."""
    from doorlog.articulation.hand_turn import turn_seed

    pts, _, rng = slide(5, 80)
    noise = np.outer(rng.normal(0, np.radians(1.0), 80), [0.0, 0.0, 1.0])
    front = Rotation.from_rotvec(noise) * Rotation.from_euler("z", 0.7)
    assert turn_seed(pts, front.as_quat(), CFG.turn_seed_min_deg) is None
    sel = use_hand(fit_all(pts, CFG), pts, front.as_quat(), CFG, since_turn=True)
    assert sel.best == "prismatic", sel.bic
