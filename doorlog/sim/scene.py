"""Scene description: a room corner with walls, furniture, doors, frames and handles.

Every scene holds the same set of doors (a room door in the front wall, a double cabinet with a
left- and a right-hinged door, a column of drawers, a refrigerator on the left wall), drawn from the
*scene seed* only, so two sessions with the same scene seed revisit the same room whatever their
scenario. Poses are in ``odom`` (x forward from the robot's boot pose, z up).

Door frame ``D`` (closed): origin at the bottom centre of the panel's front face, ``x`` the outward
normal (towards the side the handle is approached from), ``z`` up, ``y = z x x``. Seen from the
front, a *left* hinge is at ``y = -w/2`` and a *right* hinge at ``y = +w/2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from doorlog.robot.hsr import axis_angle_matrix, make_tf, rpy_matrix
from doorlog.sim.config import SceneConfig

SCENARIOS: tuple[str, ...] = (
    "drawer",
    "cabinet-left",
    "cabinet-right",
    "refrigerator",
    "room-door",
    "human-demo",
    "human-demo-moving",
)
CLASSES: tuple[str, ...] = ("door", "handle", "cabinet_door", "refrigerator_door")


@dataclass
class Part:
    """A primitive: ``box`` (size = sx, sy, sz), ``cylinder`` (radius, length along local z) or
    ``sphere`` (radius). ``pose`` places it in its body frame. ``role``: static, panel (door front,
    in the door's box), body (moves with the door, not in its box), handle, grip (the handle part
    that is grasped; defines the handle centroid), lever (grip that turns when unlatching)."""

    shape: str
    size: tuple[float, ...]
    pose: np.ndarray
    color: tuple[float, float, float]
    material: str = "matte"  # matte | dark | specular
    texture: str = "plain"  # plain | wood | tile | checker | fabric
    role: str = "static"


@dataclass
class Handle:
    """A handle on a door panel; ``y``, ``z`` of its spindle in the door frame."""

    id: str
    type: str  # lever | knob | bar
    orientation: str  # horizontal | vertical
    y: float
    z: float
    length: float
    standoff: float
    dark: bool
    parts: list[Part] = field(default_factory=list)


@dataclass
class Door:
    """A door, drawer front or refrigerator door and its true articulation."""

    id: str
    cls: str  # door | cabinet_door | refrigerator_door
    joint: str  # revolute | prismatic
    frame: np.ndarray  # 4x4 odom pose of the closed door frame D
    width: float
    height: float
    thickness: float
    hinge: str | None  # left | right (revolute)
    push: bool
    opening: float  # rad (revolute) or m (prismatic) that a session opens it by
    latch: str  # lever | knob | magnet | none
    unlatch_dir: int  # sign of the unlatching turn about the handle z (into the door); 0: either
    handle: Handle
    parts: list[Part] = field(default_factory=list)

    @property
    def open_sign(self) -> float:
        """Sign of the rotation about +z_D that opens a revolute door."""
        left = self.hinge == "left"
        pull = not self.push
        return -1.0 if left == pull else 1.0

    def hinge_point_local(self) -> np.ndarray:
        y = -self.width / 2 if self.hinge == "left" else self.width / 2
        return np.array([-self.thickness / 2, y, 0.0])

    def panel_tf(self, q: float) -> np.ndarray:
        """Pose in odom of the panel frame at opening ``q`` (rad or m)."""
        if self.joint == "prismatic":
            return self.frame @ make_tf(None, (q, 0.0, 0.0))
        h = self.hinge_point_local()
        rot = make_tf(rpy_matrix(0.0, 0.0, self.open_sign * q))
        return self.frame @ make_tf(None, h) @ rot @ make_tf(None, -h)

    def lever_tf(self, lever: float) -> np.ndarray:
        """Rotation of the lever parts (panel frame) by ``lever`` rad about the handle z."""
        c = np.array([0.0, self.handle.y, self.handle.z])
        r = make_tf(axis_angle_matrix((-1.0, 0.0, 0.0), lever))
        return make_tf(None, c) @ r @ make_tf(None, -c)

    def grip_centroid_local(self, lever: float = 0.0) -> np.ndarray:
        """Area-weighted centroid of the grip parts in the panel frame."""
        from doorlog.sim.geometry import parts_centroid

        grips = [p for p in self.handle.parts if p.role in ("grip", "lever")]
        c = self.__dict__.get("_grip_c")
        if c is None:
            c = self.__dict__["_grip_c"] = parts_centroid(grips)
        if lever != 0.0 and any(p.role == "lever" for p in grips):
            c = (self.lever_tf(lever) @ np.append(c, 1.0))[:3]
        return c

    def handle_frame(self, q: float = 0.0, lever: float = 0.0) -> np.ndarray:
        """METHOD's handle frame in odom: origin the grip centroid, z into the door, x up."""
        panel = self.panel_tf(q)
        origin = (panel @ np.append(self.grip_centroid_local(lever), 1.0))[:3]
        a = -panel[:3, 0].copy()
        a[2] = 0.0
        a /= np.linalg.norm(a)
        rot = np.array([[0.0, a[1], a[0]], [0.0, -a[0], a[1]], [1.0, 0.0, 0.0]])
        return make_tf(rot, origin)

    def axis_world(self) -> np.ndarray:
        """Unit axis: hinge axis (opening = positive rotation) or prismatic opening direction."""
        if self.joint == "prismatic":
            return self.frame[:3, 0].copy()
        return self.open_sign * self.frame[:3, 2]

    def hinge_world(self) -> np.ndarray:
        """Point on the hinge axis at the handle's height (the circle centre)."""
        p = (self.frame @ np.append(self.hinge_point_local(), 1.0))[:3]
        p[2] = self.handle_frame()[2, 3]
        return p

    def radius(self) -> float:
        if self.joint == "prismatic":
            return 0.0
        h = self.handle_frame()[:3, 3]
        c = self.hinge_world()
        return float(np.linalg.norm((h - c)[:2]))


@dataclass
class Scene:
    """Static parts, doors, light position and the room's extents."""

    seed: int
    static: list[Part]
    doors: list[Door]
    light: np.ndarray
    front_wall_x: float
    left_wall_y: float

    def door(self, door_id: str) -> Door:
        for d in self.doors:
            if d.id == door_id:
                return d
        raise KeyError(door_id)


# ---------------------------------------------------------------------------------------------
# Building blocks


def _box(center, size, color, material="matte", texture="plain", role="static", rot=None) -> Part:
    return Part("box", tuple(float(s) for s in size), make_tf(rot, center), tuple(color), material,
                texture, role)  # fmt: skip


def _frame_rot(x_axis: np.ndarray) -> np.ndarray:
    x = np.asarray(x_axis, float)
    z = np.array([0.0, 0.0, 1.0])
    return np.column_stack([x, np.cross(z, x), z])


def _handle_parts(h: Handle, color, material) -> None:
    """Fill ``h.parts`` (panel-frame coordinates; panel front face at x = 0)."""
    y, z, so = h.y, h.z, h.standoff
    cyl_x = rpy_matrix(0.0, math.pi / 2, 0.0)  # local z -> x
    cyl_y = rpy_matrix(-math.pi / 2, 0.0, 0.0)  # local z -> y
    if h.type == "lever":
        h.parts.append(Part("cylinder", (0.028, 0.012), make_tf(cyl_x, (0.006, y, z)), color, material,
                            role="handle"))  # fmt: skip
        h.parts.append(Part("cylinder", (0.009, so), make_tf(cyl_x, (so / 2, y, z)), color, material,
                            role="lever"))  # fmt: skip
        sgn = -1.0 if h.length < 0 else 1.0
        ln = abs(h.length)
        h.parts.append(Part("box", (0.02, ln, 0.018), make_tf(None, (so, y + sgn * ln / 2, z)),
                            color, material, role="lever"))  # fmt: skip
    elif h.type == "knob":
        h.parts.append(Part("cylinder", (0.03, 0.012), make_tf(cyl_x, (0.006, y, z)), color, material,
                            role="handle"))  # fmt: skip
        h.parts.append(Part("cylinder", (0.01, so - 0.02), make_tf(cyl_x, ((so - 0.02) / 2, y, z)),
                            color, material, role="handle"))  # fmt: skip
        h.parts.append(
            Part("sphere", (0.03,), make_tf(None, (so, y, z)), color, material, role="grip")
        )
    else:  # bar
        ln = h.length
        if h.orientation == "vertical":
            bar_rot, off = None, np.array([0.0, 0.0, 1.0])
        else:
            bar_rot, off = cyl_y, np.array([0.0, 1.0, 0.0])
        h.parts.append(Part("cylinder", (0.011, ln), make_tf(bar_rot, (so, y, z)), color, material,
                            role="grip"))  # fmt: skip
        for s in (-1, 1):
            c = np.array([so / 2, y, z]) + s * (ln / 2 - 0.02) * off
            h.parts.append(Part("cylinder", (0.007, so), make_tf(cyl_x, c), color, material,
                                role="handle"))  # fmt: skip


def _handle_style(rng: np.random.Generator, cfg: SceneConfig):
    dark = bool(rng.random() < cfg.dark_handle_prob)
    if dark:
        return dark, (0.04, 0.04, 0.045), "dark"
    g = float(rng.uniform(0.6, 0.8))
    return dark, (g, g, g * 1.02), "specular"


def _door_panel_parts(d: Door, color, texture: str) -> None:
    w, hgt, t = d.width, d.height, d.thickness
    d.parts.append(_box((-t / 2, 0.0, hgt / 2), (t, w, hgt), color, texture=texture, role="panel"))


def _drawer_body(d: Door, depth: float, color) -> None:
    w, hgt, t = d.width, d.height, d.thickness
    inner_w, inner_h = w - 0.04, hgt - 0.05
    x0 = -t - depth / 2
    for s in (-1, 1):
        d.parts.append(_box((x0, s * (inner_w / 2 - 0.006), 0.025 + inner_h / 2),
                            (depth, 0.012, inner_h), color, role="body"))  # fmt: skip
    d.parts.append(_box((x0, 0.0, 0.03), (depth, inner_w, 0.012), color, role="body"))
    d.parts.append(_box((-t - depth + 0.006, 0.0, 0.025 + inner_h / 2), (0.012, inner_w, inner_h),
                        color, role="body"))  # fmt: skip


def _choose(rng: np.random.Generator, options, fixed=None):
    return fixed if fixed is not None else options[int(rng.integers(len(options)))]


def build_scene(
    scene_seed: int, cfg: SceneConfig | None = None, target: str | None = None
) -> Scene:
    """Draw a room from ``scene_seed``. ``cfg.target_*`` overrides apply to door ``target``."""
    cfg = cfg or SceneConfig()
    rng = np.random.default_rng(np.random.SeedSequence([int(scene_seed), 7]))
    static: list[Part] = []
    doors: list[Door] = []

    X0 = float(rng.uniform(2.5, 3.0))  # front wall inner face
    YL = float(rng.uniform(1.9, 2.4))  # left wall inner face
    YR = float(rng.uniform(2.2, 2.8))  # right wall inner face (at -YR)
    H = 2.5
    wall_c = tuple(rng.uniform(0.72, 0.9, 3))
    floor_c = tuple(rng.uniform(0.35, 0.55) * np.array([1.0, 0.85, 0.7]))
    wood_c = tuple(rng.uniform(0.45, 0.7) * np.array([1.0, 0.72, 0.48]))
    white = (0.9, 0.9, 0.88)

    # floor and walls (the room door opening cut out of the front wall)
    static.append(_box((0.5, 0.0, -0.05), (9.0, 8.0, 0.1), floor_c, texture="tile"))
    wt = 0.12
    rd_w = float(rng.uniform(*cfg.room_door_width))
    rd_y = float(rng.uniform(-1.4, -0.9))
    rd_h = 2.02
    gap0, gap1 = rd_y - rd_w / 2 - 0.01, rd_y + rd_w / 2 + 0.01
    static.append(_box((X0 + wt / 2, (gap0 - YR) / 2, H / 2), (wt, gap0 + YR, H), wall_c))
    static.append(_box((X0 + wt / 2, (gap1 + YL) / 2, H / 2), (wt, YL - gap1, H), wall_c))
    static.append(_box((X0 + wt / 2, rd_y, (rd_h + H) / 2 + 0.005), (wt, gap1 - gap0, H - rd_h),
                       wall_c))  # fmt: skip
    static.append(_box((X0 - 3.5 + 0.0, YL + wt / 2, H / 2), (7.0 + 2 * wt, wt, H), wall_c))
    static.append(_box((X0 - 3.5, -YR - wt / 2, H / 2), (7.0 + 2 * wt, wt, H), wall_c))
    static.append(_box((X0 + 2.2, rd_y, H / 2), (0.1, 3.0, H), (0.6, 0.62, 0.66)))  # corridor
    static.append(_box((X0 + 1.1, rd_y - 1.2, H / 2), (2.2, 0.1, H), (0.6, 0.62, 0.66)))
    # door frame (casing) around the opening
    fc = white
    for y in (gap0 - 0.03, gap1 + 0.03):
        static.append(_box((X0 - 0.01, y, rd_h / 2), (0.03, 0.06, rd_h + 0.06), fc))
    static.append(_box((X0 - 0.01, rd_y, rd_h + 0.03), (0.03, gap1 - gap0 + 0.12, 0.06), fc))
    # pictures on the walls (visual texture)
    for _ in range(3):
        y = float(rng.uniform(-YR + 0.4, YL - 0.4))
        if abs(y - rd_y) < rd_w / 2 + 0.5:
            continue
        sz = rng.uniform(0.3, 0.7, 2)
        static.append(_box((X0 - 0.01, y, float(rng.uniform(1.4, 1.8))), (0.02, sz[0], sz[1]),
                           tuple(rng.uniform(0.1, 0.9, 3)), texture="checker"))  # fmt: skip
    x = float(rng.uniform(0.0, 1.2))
    sz = rng.uniform(0.4, 0.8, 2)
    static.append(_box((x, YL - 0.01, 1.6), (sz[0], 0.02, sz[1]), tuple(rng.uniform(0.1, 0.9, 3)),
                       texture="checker"))  # fmt: skip

    def overrides(door_id: str) -> dict:
        return {} if door_id != target else {
            "hinge": cfg.target_hinge, "handle": cfg.target_handle,
            "height": cfg.target_handle_height, "opening": cfg.target_opening,
            "push": cfg.target_push}  # fmt: skip

    # ---- room door
    ov = overrides("room_door")
    frame = make_tf(_frame_rot(np.array([-1.0, 0.0, 0.0])), (X0, rd_y, 0.0))
    hinge = _choose(rng, ["left", "right"], ov.get("hinge"))
    push = bool(rng.random() < cfg.p_push) if ov.get("push") is None else bool(ov["push"])
    htype = _choose(rng, ["lever", "knob"], ov.get("handle"))
    hz = float(rng.uniform(*cfg.room_handle_height)) if ov.get("height") is None else ov["height"]
    free = 1.0 if hinge == "left" else -1.0
    r_lo, r_hi = cfg.revolute_radius
    offset = min(max(0.065, rd_w - r_hi), rd_w - r_lo)
    hy = free * (rd_w / 2 - offset)
    opening = math.radians(rng.uniform(*cfg.room_opening_deg))
    if push:
        opening = min(opening, math.radians(60.0))
    if ov.get("opening") is not None:
        opening = float(ov["opening"])
    dark, hc, hm = _handle_style(rng, cfg)
    length = -free * 0.12 if htype == "lever" else 0.0  # lever points towards the hinge
    h = Handle("room_door/handle", htype, "horizontal" if htype == "lever" else "vertical", hy, hz,
               length, 0.065 if htype == "lever" else 0.06, dark)  # fmt: skip
    _handle_parts(h, hc, hm)
    unlatch_dir = (1 if free < 0 else -1) if htype == "lever" else 0
    d = Door("room_door", "door", "revolute", frame, rd_w, rd_h - 0.01, 0.04, hinge, push, opening,
             htype, unlatch_dir, h)  # fmt: skip
    panel_c = white if rng.random() < 0.5 else wood_c
    _door_panel_parts(d, panel_c, "wood" if panel_c == wood_c else "plain")
    doors.append(d)

    # ---- cabinet (two doors) and drawer column on the front wall
    cab_w = float(rng.uniform(*cfg.cabinet_door_width))
    cab_h = float(rng.uniform(0.7, 0.85))
    cab_d = float(rng.uniform(0.42, 0.52))
    plinth = 0.08
    cab_y0 = float(rng.uniform(0.15, 0.45))  # left edge of the unit (low y is viewer's left)
    body_c = wood_c if rng.random() < 0.6 else white
    front_x = X0 - cab_d
    rot_front = _frame_rot(np.array([-1.0, 0.0, 0.0]))
    # y_D points to -y_world for fronts facing -x: viewer's left is +y_world... keep world spans:
    ya, yb = cab_y0, cab_y0 + 2 * cab_w + 0.02
    bt = 0.018
    zc = plinth + cab_h / 2
    static.append(_box((X0 - cab_d / 2, (ya + yb) / 2, plinth / 2), (cab_d - 0.05, yb - ya, plinth),
                       (0.15, 0.15, 0.15)))  # fmt: skip
    static.append(_box((X0 - cab_d / 2, (ya + yb) / 2, plinth + cab_h - bt / 2),
                       (cab_d, yb - ya + 2 * bt, bt), body_c, texture="wood"))  # fmt: skip
    static.append(_box((X0 - cab_d / 2, (ya + yb) / 2, plinth + bt / 2), (cab_d, yb - ya, bt),
                       body_c, texture="wood"))  # fmt: skip
    for y in (ya - bt / 2, yb + bt / 2, (ya + yb) / 2):
        static.append(_box((X0 - cab_d / 2, y, zc), (cab_d, bt, cab_h), body_c, texture="wood"))
    static.append(_box((X0 - 0.01, (ya + yb) / 2, zc), (0.02, yb - ya, cab_h), body_c))
    static.append(_box((X0 - cab_d / 2, (ya + yb) / 2, plinth + cab_h * 0.5), (cab_d - 0.04,
                       yb - ya - 0.02, bt), body_c, texture="wood"))  # fmt: skip
    # objects on top of the cabinet (3-D structure)
    for _ in range(int(rng.integers(1, 4))):
        s = rng.uniform(0.08, 0.25, 3)
        static.append(_box((X0 - cab_d / 2 + rng.uniform(-0.1, 0.1), rng.uniform(ya + 0.15, yb - 0.15),
                            plinth + cab_h + s[2] / 2), s, tuple(rng.uniform(0.1, 0.9, 3))))  # fmt: skip
    for side, y_center in (
        ("cabinet_left", yb - cab_w / 2 - 0.005),
        ("cabinet_right", ya + cab_w / 2 + 0.005),
    ):
        # seen from the robot (looking +x), viewer's left is +y world: the door at high y is
        # the left one with its hinge on the left, the other one is hinged on the right.
        ov = overrides(side)
        hinge = "left" if side == "cabinet_left" else "right"
        frame = make_tf(rot_front, (front_x, y_center, plinth + 0.005))
        htype = _choose(
            rng, ["bar", "bar", "knob"], ov.get("handle") if ov.get("handle") != "lever" else None
        )
        free = 1.0 if hinge == "left" else -1.0
        hy = free * (cab_w / 2 - 0.045)
        hz = cab_h - 0.12 if ov.get("height") is None else ov["height"] - frame[2, 3]
        dark, hc, hm = _handle_style(rng, cfg)
        h = Handle(
            f"{side}/handle",
            htype,
            "vertical",
            hy,
            float(hz),
            float(rng.uniform(0.1, 0.18)),
            0.035 if htype == "bar" else 0.04,
            dark,
        )
        _handle_parts(h, hc, hm)
        opening = math.radians(rng.uniform(*cfg.cabinet_opening_deg))
        if ov.get("opening") is not None:
            opening = float(ov["opening"])
        d = Door(side, "cabinet_door", "revolute", frame, cab_w - 0.004, cab_h - 0.01, 0.019, hinge,
                 False, opening, "magnet", 0, h)  # fmt: skip
        _door_panel_parts(d, body_c, "wood")
        doors.append(d)
    # drawer column to the right of the cabinet (lower y)
    dr_w = float(rng.uniform(0.38, 0.5))
    n_dr = 3
    dya, dyb = ya - 2 * bt - dr_w, ya - 2 * bt
    static.append(
        _box(
            (X0 - cab_d / 2 - 0.01, (dya + dyb) / 2, plinth + cab_h / 2),
            (cab_d - 0.02, dyb - dya, cab_h),
            body_c,
            texture="wood",
        )
    )  # carcass
    static.append(_box((X0 - cab_d / 2, (dya + dyb) / 2, plinth / 2), (cab_d - 0.05, dyb - dya, plinth),
                       (0.15, 0.15, 0.15)))  # fmt: skip
    dh = cab_h / n_dr
    for i in range(n_dr):
        did = f"drawer_{i}"
        ov = overrides(did)
        frame = make_tf(rot_front, (front_x - 0.02, (dya + dyb) / 2, plinth + i * dh + 0.003))
        htype = _choose(
            rng, ["bar", "bar", "knob"], ov.get("handle") if ov.get("handle") != "lever" else None
        )
        dark, hc, hm = _handle_style(rng, cfg)
        h = Handle(
            f"{did}/handle",
            htype,
            "horizontal" if htype == "bar" else "vertical",
            0.0,
            dh / 2,
            float(rng.uniform(0.12, 0.25)),
            0.035 if htype == "bar" else 0.04,
            dark,
        )
        _handle_parts(h, hc, hm)
        opening = float(rng.uniform(*cfg.drawer_opening))
        if ov.get("opening") is not None:
            opening = float(ov["opening"])
        d = Door(did, "cabinet_door", "prismatic", frame, dr_w - 0.006, dh - 0.006, 0.019, None,
                 False, opening, "none", 0, h)  # fmt: skip
        _door_panel_parts(d, body_c, "wood")
        _drawer_body(d, cab_d - 0.1, body_c)
        doors.append(d)

    # ---- refrigerator on the left wall, facing -y
    ov = overrides("refrigerator")
    f_w = float(rng.uniform(*cfg.fridge_width))
    f_d = 0.65
    f_h = float(rng.uniform(1.65, 1.85))
    f_x = float(rng.uniform(0.9, X0 - f_w / 2 - 0.25))
    f_c = white if rng.random() < 0.7 else (0.75, 0.76, 0.78)
    static.append(_box((f_x, YL - f_d / 2, f_h / 2), (f_w, f_d - 0.05, f_h), f_c))
    frame = make_tf(_frame_rot(np.array([0.0, -1.0, 0.0])), (f_x, YL - f_d, 0.03))
    hinge = _choose(rng, ["left", "right"], ov.get("hinge"))
    free = 1.0 if hinge == "left" else -1.0
    dark, hc, hm = _handle_style(rng, cfg)
    hz = float(rng.uniform(1.0, 1.2)) if ov.get("height") is None else ov["height"]
    h = Handle(
        "refrigerator/handle",
        "bar",
        "vertical",
        free * (f_w / 2 - 0.05),
        hz,
        float(rng.uniform(0.3, 0.45)),
        0.045,
        dark,
    )
    _handle_parts(h, hc, hm)
    opening = math.radians(rng.uniform(*cfg.fridge_opening_deg))
    if ov.get("opening") is not None:
        opening = float(ov["opening"])
    d = Door("refrigerator", "refrigerator_door", "revolute", frame, f_w - 0.01, f_h - 0.05, 0.05,
             hinge, False, opening, "magnet", 0, h)  # fmt: skip
    _door_panel_parts(d, f_c, "plain")
    doors.append(d)

    # ---- other furniture on the right: table with objects, a shelf
    tx, ty = float(rng.uniform(0.8, 1.8)), -YR + float(rng.uniform(0.5, 0.8))
    top = (float(rng.uniform(0.7, 1.2)), float(rng.uniform(0.6, 0.8)))
    th = float(rng.uniform(0.7, 0.76))
    static.append(_box((tx, ty, th - 0.015), (top[0], top[1], 0.03), wood_c, texture="wood"))
    for sx in (-1, 1):
        for sy in (-1, 1):
            static.append(_box((tx + sx * (top[0] / 2 - 0.04), ty + sy * (top[1] / 2 - 0.04),
                                (th - 0.03) / 2), (0.04, 0.04, th - 0.03), (0.2, 0.2, 0.2)))  # fmt: skip
    for _ in range(int(rng.integers(2, 5))):
        s = rng.uniform(0.06, 0.22, 3)
        static.append(_box((tx + rng.uniform(-0.3, 0.3) * top[0], ty + rng.uniform(-0.3, 0.3) * top[1],
                            th + s[2] / 2), s, tuple(rng.uniform(0.05, 0.95, 3))))  # fmt: skip
    sh_x = float(rng.uniform(-0.6, 0.2))
    for k in range(4):
        static.append(_box((sh_x, -YR + 0.18, 0.3 + 0.45 * k), (0.8, 0.35, 0.025), wood_c,
                           texture="wood"))  # fmt: skip
    for s in (-1, 1):
        static.append(_box((sh_x + s * 0.41, -YR + 0.18, 0.85), (0.02, 0.35, 1.7), wood_c))

    light = np.array([1.0, 0.2, 2.4]) + rng.uniform(-0.4, 0.4, 3) * np.array([1, 1, 0])
    return Scene(int(scene_seed), static, doors, light, X0, YL)


TARGETS: dict[str, tuple[str, ...]] = {
    "drawer": ("drawer_0", "drawer_1", "drawer_2"),
    "cabinet-left": ("cabinet_left",),
    "cabinet-right": ("cabinet_right",),
    "refrigerator": ("refrigerator",),
    "room-door": ("room_door",),
    "human-demo": ("room_door", "cabinet_left", "cabinet_right", "refrigerator", "drawer_1"),
    "human-demo-moving": ("room_door", "cabinet_left", "cabinet_right", "refrigerator"),
}


def pick_target(scenario: str, session_seed: int) -> str:
    """The id of the door a scenario opens (drawn from the session seed among its candidates)."""
    opts = TARGETS[scenario]
    rng = np.random.default_rng(np.random.SeedSequence([int(session_seed), 11]))
    return opts[int(rng.integers(len(opts)))]
