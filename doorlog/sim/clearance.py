"""The simulated robot keeps clear of the scene it works in.

The session script places the base by a palm-only IK (:class:`doorlog.sim.session.PalmIK`) that
knows nothing of the room, so a wide opening can swing the base into a wall, or the approach can
run through the table. A real robot would stop first. :func:`keep_clear` checks the scripted
motion with the robot's collision spheres (:mod:`doorlog.robot.collision`) against the true
geometry of every part (boxes; cylinders and spheres by their bounding boxes), then:

- moves loose furniture (a part ``group``, e.g. the table with its objects) out of the room when
  the robot comes within ``MARGIN_M`` of it;
- otherwise opens the door less, to 0.9 times the opening at that moment (not below
  ``MIN_OPENING``), and scripts the session again.

The check is the one the replanning bench scores against (``bench/replan.py``): the spheres on
the hand (``HOLDING_LINKS``) are left out against the target door and only must not touch the
rest; every other sphere must stay ``MARGIN_M`` clear.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from doorlog.geometry.ik import ARM_JOINTS
from doorlog.robot.collision import sphere_box_distance
from doorlog.robot.hsr import STATE_JOINTS
from doorlog.sim.parts import Part
from doorlog.sim.scene import Door, Scene

log = logging.getLogger(__name__)

MARGIN_M = 0.03  # clearance the simulated robot keeps from everything but the handle it holds
CHECK_EVERY = 5  # ticks between checks (0.05 s at 100 Hz)
MIN_OPENING = {"revolute": 0.1, "prismatic": 0.05}  # rad, m: a session opens at least this
MAX_TRIES = 8


@dataclass(frozen=True)
class SceneBoxes:
    """Every part of a scene as a box: ``poses`` (M, 4, 4) at the centres, full ``sizes`` (M, 3),
    ``target`` (M,) on the door being opened, ``group`` (M,) the part's furniture group."""

    poses: np.ndarray
    sizes: np.ndarray
    target: np.ndarray
    group: np.ndarray


def _box_size(part: Part) -> tuple[float, float, float]:
    if part.shape == "cylinder":
        return (2 * part.size[0], 2 * part.size[0], part.size[1])
    if part.shape == "sphere":
        return (2 * part.size[0],) * 3
    return tuple(part.size)


def scene_boxes(scene: Scene, target_id: str, q: float) -> SceneBoxes:
    """The scene's parts with door ``target_id`` opened by ``q`` (the other doors closed); the
    floor slab is left out (the base stands on it)."""
    poses, sizes, target, group = [], [], [], []
    for p in scene.static:
        if p.role == "floor":
            continue
        poses.append(p.pose)
        sizes.append(_box_size(p))
        target.append(False)
        group.append(p.group)
    for d in scene.doors:
        body = d.panel_tf(q if d.id == target_id else 0.0)
        for p in d.parts + d.handle.parts:
            poses.append(body @ p.pose)
            sizes.append(_box_size(p))
            target.append(d.id == target_id)
            group.append("")
    return SceneBoxes(np.array(poses), np.array(sizes, float), np.array(target), np.array(group))


def sphere_distances(centres: np.ndarray, radii: np.ndarray, boxes: SceneBoxes) -> np.ndarray:
    """(M, N) signed distance of N spheres to M boxes (negative: the depth inside)."""
    return sphere_box_distance(centres, radii, boxes.poses, boxes.sizes)


def slack(spheres, centres: np.ndarray, boxes: SceneBoxes) -> np.ndarray:
    """(M, N) distance beyond what each sphere must keep from each box (negative: too close):
    ``MARGIN_M`` for the body, 0 for the hand against the rest, the hand against its own door
    not at all."""
    d = sphere_distances(centres, spheres.radii, boxes) - np.where(spheres.holding, 0.0, MARGIN_M)
    d[np.ix_(boxes.target, spheres.holding)] = np.inf
    return d


@dataclass(frozen=True)
class Contact:
    """The first tick the robot came too close, what to and how close."""

    tick: int
    group: str  # the part's furniture group ("" for structure and doors)
    distance_m: float  # the sphere's signed distance to the part


def first_contact(spheres, tl, scene: Scene, door: Door) -> Contact | None:
    """The first checked tick of a timeline where a sphere is too close to a part."""
    cols = [STATE_JOINTS.index(n) for n in ARM_JOINTS]
    ticks = np.unique(np.r_[np.arange(0, len(tl.t), CHECK_EVERY), len(tl.t) - 1])
    closed = scene_boxes(scene, door.id, 0.0)
    local = np.array([p.pose for p in door.parts + door.handle.parts])  # the door's, in order
    for k in ticks:
        values = np.concatenate([tl.base[k], tl.joints[k, cols]])
        q = float(tl.door_q[k])
        boxes = closed
        if q != 0.0:  # only the target door moves
            poses = closed.poses.copy()
            poses[closed.target] = door.panel_tf(q) @ local
            boxes = replace(closed, poses=poses)
        s = slack(spheres, spheres.centres(values), boxes)
        m, n = np.unravel_index(int(np.argmin(s)), s.shape)
        if s[m, n] < 0:
            d = float(s[m, n] + (0.0 if spheres.holding[n] else MARGIN_M))
            return Contact(int(k), str(boxes.group[m]), d)
    return None


def _with_door(scene: Scene, door: Door) -> Scene:
    return replace(scene, doors=[door if d.id == door.id else d for d in scene.doors])


def keep_clear(
    scene: Scene, door: Door, script: Callable[[Scene, Door], object], spheres=None
) -> tuple[Scene, Door, object]:
    """Script the session (``script(scene, door)`` returns a timeline), moving furniture and
    opening the door less until the robot keeps clear. Returns the scene, the door (its
    ``opening`` possibly smaller) and the timeline; a session that cannot be made clear is kept
    as scripted last, with a warning."""
    if spheres is None:
        from doorlog.geometry.ik import WholeBodyIK
        from doorlog.robot.collision import RobotSpheres

        spheres = RobotSpheres(WholeBodyIK())
    lowest = MIN_OPENING[door.joint]
    for _ in range(MAX_TRIES):
        tl = script(scene, door)
        hit = first_contact(spheres, tl, scene, door)
        if hit is None:
            return scene, door, tl
        if hit.group:  # loose furniture: out of the room
            log.info(
                "simulated robot: the %s is in its way at tick %d; removed", hit.group, hit.tick
            )
            scene = replace(scene, static=[p for p in scene.static if p.group != hit.group])
            continue
        q_hit = float(tl.door_q[hit.tick])
        opening = min(q_hit, door.opening) * 0.9 if q_hit > 0 else 0.0
        if door.opening <= lowest or opening <= 0.0:
            break
        log.info("simulated robot: %s opens %.3f instead of %.3f", door.id, max(opening, lowest),
                 door.opening)  # fmt: skip
        door = replace(door, opening=max(opening, lowest))
        scene = _with_door(scene, door)
    log.warning(
        "simulated robot: %s comes within %.0f mm of the scene at tick %d (%.3f m); kept",
        door.id, 1000 * MARGIN_M, hit.tick, hit.distance_m,
    )  # fmt: skip
    return scene, door, tl
