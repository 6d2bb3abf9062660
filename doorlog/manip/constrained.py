"""Collision-aware TSR-constrained planning of an opening with OMPL (a projected state space).

The state is the whole-body configuration (``VARIABLES``: base x, y, yaw and the five arm joints)
plus the opening's fraction ``s`` (0: closed, 1: open). The constraint holds the palm on the door's
TSR at ``s``: ``log6(T_tsr(s)^-1 T_palm(q)) = 0`` (six equations, so a 3-D manifold in 9-D); its
Jacobian is Pinocchio's frame Jacobian through ``Jlog6`` for ``q`` and a central difference for
``s``. Joint limits and ``s`` in [0, 1] are the space's bounds; a state is valid when the robot
clears the door panel at ``s`` and the scene map by the margin, its base on seen floor
(:mod:`doorlog.manip.clearance`). OMPL's RRT-Connect plans from the grasp (``s = 0``; a colliding
start is moved to the nearest collision-free grasp configuration) to collision-free IK solutions
of the open door (``s = 1``, from the IK's fixed seeds and bases on seen floor within reach); the
path is shortcut, then interpolated on the manifold. Planning runs in a forked process, so the
same inputs give the same path.
"""

from __future__ import annotations

import gc
import math
import time
from dataclasses import dataclass

import numpy as np

from doorlog.geometry.ik import WholeBodyIK
from doorlog.manip.clearance import Clearance, CollisionChecker
from doorlog.tsr import DoorTSR

_SEEDED = False
BASE_SPAN = (0.5, 0.5, 1.0)  # m, m, rad beyond the start's and the goals' base poses
DELTA = 0.05  # the manifold traversal's step


@dataclass(frozen=True)
class ConstrainedPlan:
    """The planned states (``(N, 9)``: ``VARIABLES`` then ``s``), or none with the reason."""

    states: np.ndarray
    status: str
    seconds: float
    start_moved_m: float = 0.0  # base shift from the given start (it collided) to the planned one


def _ompl():
    global _SEEDED
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    if not _SEEDED:
        ou.RNG.setSeed(1)  # reproducible plans; OMPL allows this once per process
        _SEEDED = True
    return ob, og


def _constraint(ob, door: DoorTSR, ik: WholeBodyIK):
    pin = ik.pin

    def target(s: float):
        t = door.pose_at(float(min(max(s, 0.0), 1.0)))
        return pin.SE3(t[:3, :3], t[:3, 3])

    class OnTSR(ob.Constraint):
        def __init__(self) -> None:
            super().__init__(9, 6, 1e-5)

        def _error(self, x) -> tuple[object, np.ndarray]:
            cur = pin.SE3(ik.fk(x[:8]))
            m = target(x[8]).actInv(cur)
            return m, pin.log6(m).vector

        def function(self, x, out) -> None:
            out[:] = self._error(np.asarray(x))[1]

        def jacobian(self, x, out) -> None:
            x = np.asarray(x, float)
            m, _ = self._error(x)
            out[:, :8] = pin.Jlog6(m) @ ik._jacobian(x[:8], ik.q_of(x[:8]))
            h = 1e-4
            xp, xm = x.copy(), x.copy()
            xp[8] += h
            xm[8] -= h
            out[:, 8] = (self._error(xp)[1] - self._error(xm)[1]) / (2 * h)

    return OnTSR()


FLOOR_SEEDS = 12  # IK seeds with the base on seen floor within reach of the palm
DETERMINISTIC_SEEDS = 3  # the IK's first seeds (its later ones are random draws)
REACH_M = (0.35, 0.85)


def floor_seeds(checker: CollisionChecker, pose: np.ndarray, ik: WholeBodyIK) -> list[np.ndarray]:
    """IK seeds with the base on seen floor cells within reach of ``pose``, facing it."""
    scene = checker.scene
    if scene is None or scene.seen is None or not len(scene.seen):
        return []
    d = np.linalg.norm(scene.seen - pose[:2, 3], axis=1)
    cells = scene.seen[(d >= REACH_M[0]) & (d <= REACH_M[1])]
    if not len(cells):
        return []
    pick = np.random.default_rng(0).choice(len(cells), min(FLOOR_SEEDS, len(cells)), replace=False)
    lift = float(np.clip(pose[2, 3] - 0.75, ik.lower[3], ik.upper[3]))
    out = []
    for x, y in cells[np.sort(pick)]:
        yaw = math.atan2(pose[1, 3] - y, pose[0, 3] - x)
        out.append(np.array([x, y, yaw, lift, -1.0, 0.0, -0.5, 0.0]))
    return out


def _clear_solutions(
    door: DoorTSR, ik: WholeBodyIK, checker: CollisionChecker, fraction: float, seeds: list
) -> tuple[list[np.ndarray], Clearance | None]:
    """Distinct collision-free IK solutions of the palm at ``fraction`` of the opening (one
    per seed), and the clearance of the best solution found (None: none reachable)."""
    pose = door.pose_at(fraction)
    found, best = [], None
    for s in seeds:
        res = ik.solve(pose, seeds=[s])
        if not res.reachable:
            continue
        c = checker.at(res.values, fraction)
        if best is None or checker.blocking(c) > checker.blocking(best):
            best = c
        clear = checker.blocking(c) >= checker.margin_m
        if clear and all(np.abs(res.values - f).max() > 1e-3 for f in found):
            found.append(res.values)
    return found, best


def blocked_by(c: Clearance, checker: CollisionChecker) -> str:
    """What decides a clearance (:meth:`CollisionChecker.blocking`), in words."""
    parts = {
        f"the door panel ({c.link}, {c.panel_m:.3f} m)": c.panel_m,
        f"the scene ({c.link}, {c.scene_m:.3f} m)": c.scene_m,
        f"the scene at the hand ({c.hand_m:.3f} m)": c.hand_m + checker.margin_m,
    }
    if checker.unseen:
        parts[f"the base needs floor the camera never saw ({c.unseen_m:.3f} m)"] = c.unseen_m
    return min(parts, key=parts.get)


def _start(door, ik, checker, start: np.ndarray) -> tuple[np.ndarray | None, str]:
    """``start`` when it is collision-free, else the collision-free grasp configuration nearest
    to it (the robot repositions while it holds the closed door), else None and why."""
    if checker.valid(start, 0.0):
        return start, ""
    why = f"the start state is blocked by {blocked_by(checker.at(start, 0.0), checker)}"
    pose = door.pose_at(0.0)
    seeds = [start] + ik.seeds(pose)[:DETERMINISTIC_SEEDS] + floor_seeds(checker, pose, ik)
    found, _ = _clear_solutions(door, ik, checker, 0.0, seeds)
    if not found:
        return None, why + " and no grasp configuration is collision-free"
    return min(found, key=lambda f: float(np.abs(f - start).sum())), why


def plan_constrained(
    door: DoorTSR,
    ik: WholeBodyIK,
    checker: CollisionChecker,
    start: np.ndarray,
    time_s: float = 5.0,
    hint: np.ndarray | None = None,
    n_states: int = 50,
) -> ConstrainedPlan:
    """Plan from ``start`` (the grasp configuration, ``s = 0``) to the open door."""
    t0 = time.perf_counter()
    given = start
    start, why = _start(door, ik, checker, start)
    if start is None:
        return ConstrainedPlan(np.zeros((0, 9)), why, time.perf_counter() - t0)
    moved = float(np.linalg.norm(start[:2] - given[:2]))
    end = door.pose_at(1.0)
    seeds = [start] + ([hint] if hint is not None else []) + ik.seeds(end)[:DETERMINISTIC_SEEDS]
    goals, best = _clear_solutions(door, ik, checker, 1.0, seeds + floor_seeds(checker, end, ik))
    if not goals:
        why = (
            "no reachable open-door configuration"
            if best is None
            else f"every open-door configuration is blocked; the best by {blocked_by(best, checker)}"
        )
        return ConstrainedPlan(np.zeros((0, 9)), why, time.perf_counter() - t0)
    states = _solve_isolated(door, ik, checker, start, goals, time_s, n_states)
    status = "ok" if len(states) else f"OMPL found no path in {time_s:.1f} s"
    return ConstrainedPlan(states, status, time.perf_counter() - t0, moved)


def _solve_isolated(door, ik, checker, start, goals, time_s, n_states) -> np.ndarray:
    """:func:`_solve` in a forked child process: OMPL's random seeds then start from the same
    state for every plan (OMPL seeds its generators once per process, so plans in one process
    depend on the plans before them), and a crash or a hang of the planner cannot take the run
    down. Without ``fork`` (Windows) it runs here."""
    import multiprocessing as mp

    if "fork" not in mp.get_all_start_methods():
        try:
            return _solve(door, ik, checker, start, goals, time_s, n_states)
        finally:
            gc.collect()  # release OMPL's Python-side objects before the interpreter exits
    ctx = mp.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    child = ctx.Process(
        target=_child, args=(send, door, ik, checker, start, goals, time_s, n_states), daemon=True
    )
    child.start()
    send.close()
    try:
        states = recv.recv() if recv.poll(time_s + CHILD_GRACE_S) else None
    except EOFError:  # the child died
        states = None
    finally:
        recv.close()
        child.join(1.0)
        if child.is_alive():
            child.kill()
            child.join()
    return states if states is not None else np.zeros((0, 9))


CHILD_GRACE_S = 60.0  # beyond the planning time: shortcutting and interpolation


def _child(send, door, ik, checker, start, goals, time_s, n_states) -> None:
    import os

    try:
        send.send(_solve(door, ik, checker, start, goals, time_s, n_states))
    except Exception:  # noqa: BLE001 - the parent reports "no path"
        send.send(None)
    finally:
        send.close()
        os._exit(0)  # no interpreter teardown in the fork (nanobind's leak report, atexit)


def _solve(door, ik, checker, start, goals, time_s, n_states) -> np.ndarray:
    ob, og = _ompl()
    lo = np.concatenate([ik.lower, [0.0]])
    hi = np.concatenate([ik.upper, [1.0]])
    ends = np.array([start, *goals])
    for i in range(3):  # the base: near the start and the goals (a projection from far fails)
        lo[i] = ends[:, i].min() - BASE_SPAN[i]
        hi[i] = ends[:, i].max() + BASE_SPAN[i]
    space = ob.RealVectorStateSpace(9)
    bounds = ob.RealVectorBounds(9)
    for i in range(9):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    constraint = _constraint(ob, door, ik)
    css = ob.ProjectedStateSpace(space, constraint)
    csi = ob.ConstrainedSpaceInformation(css)
    ss = og.SimpleSetup(csi)

    def valid(state) -> bool:
        x = np.array([state[i] for i in range(9)])
        return bool(np.all(x >= lo) and np.all(x <= hi)) and checker.valid(x[:8], x[8])

    ss.setStateValidityChecker(valid)
    csi.setStateValidityCheckingResolution(0.002)
    css.setDelta(DELTA)
    ends = []
    for values, s in [(start, 0.0), *((g, 1.0) for g in goals)]:
        x = np.array([*values, s], float)  # IK meets 1 mm; the manifold's tolerance is tighter
        if constraint.project(x) and abs(x[8] - s) < 1e-3 and checker.valid(x[:8], s):
            x[8] = s
            ends.append(x)
    if not len(ends) or ends[0][8] != 0.0 or len(ends) < 2:
        return np.zeros((0, 9))
    a = css.allocState()
    a.copy(list(ends[0]))
    ss.setStartState(a)
    targets = ob.GoalStates(csi)
    for x in ends[1:]:
        b = css.allocState()
        b.copy(list(x))
        targets.addState(b)
    ss.setGoal(targets)
    ss.setPlanner(og.RRTConnect(csi))
    ss.setup()
    if not ss.solve(float(time_s)) or not ss.haveExactSolutionPath():
        return np.zeros((0, 9))
    ss.simplifySolution()  # shortcutting to completion (a duration would be spent in full)
    path = ss.getSolutionPath()
    path.interpolate(n_states)
    return np.array([[path.getState(k)[i] for i in range(9)] for k in range(path.getStateCount())])
