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

from doorlog.detect.classes import CLASS_NAMES
from doorlog.robot.hsr import axis_angle_matrix, make_tf, rpy_matrix
from doorlog.sim.config import SceneConfig
from doorlog.sim.geometry import parts_centroid
from doorlog.sim.parts import Part  # re-exported: ``from doorlog.sim.scene import Part`` works

SCENARIOS: tuple[str, ...] = (
    "drawer",
    "cabinet-left",
    "cabinet-right",
    "refrigerator",
    "room-door",
    "human-demo",
    "human-demo-moving",
)
CLASSES: tuple[str, ...] = CLASS_NAMES  # the one class list (doorlog.detect.classes)
FRIDGE_CLEAR_M = 0.45  # floor between the refrigerator's side and the cabinet's front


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
    return Part(
        "box",
        tuple(float(s) for s in size),
        make_tf(rot, center),
        tuple(color),
        material,
        texture,
        role,
    )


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
        h.parts.append(
            Part(
                "cylinder",
                (0.028, 0.012),
                make_tf(cyl_x, (0.006, y, z)),
                color,
                material,
                role="handle",
            )
        )
        h.parts.append(
            Part(
                "cylinder",
                (0.009, so),
                make_tf(cyl_x, (so / 2, y, z)),
                color,
                material,
                role="lever_neck",
            )
        )
        sgn = -1.0 if h.length < 0 else 1.0
        ln = abs(h.length)
        h.parts.append(
            Part(
                "box",
                (0.02, ln, 0.018),
                make_tf(None, (so, y + sgn * ln / 2, z)),
                color,
                material,
                role="lever",
            )
        )
    elif h.type == "knob":
        h.parts.append(
            Part(
                "cylinder",
                (0.03, 0.012),
                make_tf(cyl_x, (0.006, y, z)),
                color,
                material,
                role="handle",
            )
        )
        h.parts.append(
            Part(
                "cylinder",
                (0.01, so - 0.02),
                make_tf(cyl_x, ((so - 0.02) / 2, y, z)),
                color,
                material,
                role="handle",
            )
        )
        h.parts.append(
            Part("sphere", (0.03,), make_tf(None, (so, y, z)), color, material, role="grip")
        )
    else:  # bar
        ln = h.length
        if h.orientation == "vertical":
            bar_rot, off = None, np.array([0.0, 0.0, 1.0])
        else:
            bar_rot, off = cyl_y, np.array([0.0, 1.0, 0.0])
        h.parts.append(
            Part(
                "cylinder", (0.011, ln), make_tf(bar_rot, (so, y, z)), color, material, role="grip"
            )
        )
        for s in (-1, 1):
            c = np.array([so / 2, y, z]) + s * (ln / 2 - 0.02) * off
            h.parts.append(
                Part("cylinder", (0.007, so), make_tf(cyl_x, c), color, material, role="handle")
            )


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
        d.parts.append(
            _box(
                (x0, s * (inner_w / 2 - 0.006), 0.025 + inner_h / 2),
                (depth, 0.012, inner_h),
                color,
                role="body",
            )
        )
    d.parts.append(_box((x0, 0.0, 0.03), (depth, inner_w, 0.012), color, role="body"))
    d.parts.append(
        _box(
            (-t - depth + 0.006, 0.0, 0.025 + inner_h / 2),
            (0.012, inner_w, inner_h),
            color,
            role="body",
        )
    )


def _choose(rng: np.random.Generator, options, fixed=None):
    return fixed if fixed is not None else options[int(rng.integers(len(options)))]


Color = tuple[float, ...]


@dataclass
class _Room:
    """The room's extents, palette and the room door opening cut out of the front wall."""

    x0: float  # front wall inner face
    yl: float  # left wall inner face
    yr: float  # right wall inner face (at -yr)
    height: float
    wall_c: Color
    floor_c: Color
    wood_c: Color
    white: Color
    rd_w: float  # room door opening: width, centre y, height
    rd_y: float
    rd_h: float

    @property
    def gaps(self) -> tuple[float, float]:
        """The y extent of the wall gap around the room door."""
        return self.rd_y - self.rd_w / 2 - 0.01, self.rd_y + self.rd_w / 2 + 0.01


@dataclass
class _Cabinet:
    """The cabinet unit on the front wall; the drawer column stands beside it."""

    cab_w: float
    cab_h: float
    cab_d: float
    plinth: float
    ya: float  # y span of the unit (low y is viewer's left)
    yb: float
    bt: float  # board thickness
    body_c: Color
    front_x: float
    rot_front: np.ndarray


def _overrides(cfg: SceneConfig, target: str | None, door_id: str) -> dict:
    """The ``cfg.target_*`` overrides when ``door_id`` is the target, else none."""
    if door_id != target:
        return {}
    return {
        "hinge": cfg.target_hinge,
        "handle": cfg.target_handle,
        "height": cfg.target_handle_height,
        "opening": cfg.target_opening,
        "push": cfg.target_push,
    }


def _draw_room(rng: np.random.Generator, cfg: SceneConfig) -> _Room:
    """Draw the room's extents, colours and the room door opening."""
    X0 = float(rng.uniform(2.5, 3.0))
    YL = float(rng.uniform(1.9, 2.4))
    YR = float(rng.uniform(2.2, 2.8))
    wall_c = tuple(rng.uniform(0.72, 0.9, 3))
    floor_c = tuple(rng.uniform(0.35, 0.55) * np.array([1.0, 0.85, 0.7]))
    wood_c = tuple(rng.uniform(0.45, 0.7) * np.array([1.0, 0.72, 0.48]))
    white = (0.9, 0.9, 0.88)
    rd_w = float(rng.uniform(*cfg.room_door_width))
    rd_y = float(rng.uniform(-1.4, -0.9))
    return _Room(X0, YL, YR, 2.5, wall_c, floor_c, wood_c, white, rd_w, rd_y, 2.02)


def _room_shell(room: _Room) -> list[Part]:
    """Floor, walls (the room door opening cut out of the front wall), corridor, door casing."""
    X0, YL, YR, H = room.x0, room.yl, room.yr, room.height
    rd_y, rd_h, wall_c = room.rd_y, room.rd_h, room.wall_c
    gap0, gap1 = room.gaps
    wt = 0.12
    grey = (0.6, 0.62, 0.66)
    static = [_box((0.5, 0.0, -0.05), (9.0, 8.0, 0.1), room.floor_c, texture="tile", role="floor")]
    static.append(_box((X0 + wt / 2, (gap0 - YR) / 2, H / 2), (wt, gap0 + YR, H), wall_c))
    static.append(_box((X0 + wt / 2, (gap1 + YL) / 2, H / 2), (wt, YL - gap1, H), wall_c))
    static.append(
        _box((X0 + wt / 2, rd_y, (rd_h + H) / 2 + 0.005), (wt, gap1 - gap0, H - rd_h), wall_c)
    )
    static.append(_box((X0 - 3.5 + 0.0, YL + wt / 2, H / 2), (7.0 + 2 * wt, wt, H), wall_c))
    static.append(_box((X0 - 3.5, -YR - wt / 2, H / 2), (7.0 + 2 * wt, wt, H), wall_c))
    static.append(_box((X0 + 2.2, rd_y, H / 2), (0.1, 3.0, H), grey))  # corridor
    static.append(_box((X0 + 1.1, rd_y - 1.2, H / 2), (2.2, 0.1, H), grey))
    # door frame (casing) around the opening
    fc = room.white
    for y in (gap0 - 0.03, gap1 + 0.03):
        static.append(_box((X0 - 0.01, y, rd_h / 2), (0.03, 0.06, rd_h + 0.06), fc))
    static.append(_box((X0 - 0.01, rd_y, rd_h + 0.03), (0.03, gap1 - gap0 + 0.12, 0.06), fc))
    return static


def _pictures(rng: np.random.Generator, room: _Room) -> list[Part]:
    """Pictures on the front and left walls (visual texture)."""
    X0, YL, YR = room.x0, room.yl, room.yr
    static: list[Part] = []
    for _ in range(3):
        y = float(rng.uniform(-YR + 0.4, YL - 0.4))
        if abs(y - room.rd_y) < room.rd_w / 2 + 0.5:
            continue
        sz = rng.uniform(0.3, 0.7, 2)
        center = (X0 - 0.01, y, float(rng.uniform(1.4, 1.8)))
        static.append(
            _box(center, (0.02, sz[0], sz[1]), tuple(rng.uniform(0.1, 0.9, 3)), texture="checker")
        )
    x = float(rng.uniform(0.0, 1.2))
    sz = rng.uniform(0.4, 0.8, 2)
    color = tuple(rng.uniform(0.1, 0.9, 3))
    static.append(_box((x, YL - 0.01, 1.6), (sz[0], 0.02, sz[1]), color, texture="checker"))
    return static


def _room_door(rng: np.random.Generator, cfg: SceneConfig, target: str | None, room: _Room) -> Door:
    """The room door in the front wall's opening."""
    ov = _overrides(cfg, target, "room_door")
    rd_w = room.rd_w
    frame = make_tf(_frame_rot(np.array([-1.0, 0.0, 0.0])), (room.x0, room.rd_y, 0.0))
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
    lever = htype == "lever"
    length = -free * 0.12 if lever else 0.0  # lever points towards the hinge
    orientation = "horizontal" if lever else "vertical"
    standoff = 0.065 if lever else 0.06
    h = Handle("room_door/handle", htype, orientation, hy, hz, length, standoff, dark)
    _handle_parts(h, hc, hm)
    unlatch_dir = (1 if free < 0 else -1) if lever else 0
    d = Door(
        "room_door",
        "door",
        "revolute",
        frame,
        rd_w,
        room.rd_h - 0.01,
        0.04,
        hinge,
        push,
        opening,
        htype,
        unlatch_dir,
        h,
    )
    wood_c = room.wood_c
    panel_c = room.white if rng.random() < 0.5 else wood_c
    _door_panel_parts(d, panel_c, "wood" if panel_c == wood_c else "plain")
    return d


def _draw_cabinet(rng: np.random.Generator, cfg: SceneConfig, room: _Room) -> _Cabinet:
    """Draw the cabinet unit's size, place and colour."""
    cab_w = float(rng.uniform(*cfg.cabinet_door_width))
    cab_h = float(rng.uniform(0.7, 0.85))
    cab_d = float(rng.uniform(0.42, 0.52))
    cab_y0 = float(rng.uniform(0.15, 0.45))  # left edge of the unit (low y is viewer's left)
    body_c = room.wood_c if rng.random() < 0.6 else room.white
    # y_D points to -y_world for fronts facing -x: viewer's left is +y world... keep world spans:
    ya, yb = cab_y0, cab_y0 + 2 * cab_w + 0.02
    rot_front = _frame_rot(np.array([-1.0, 0.0, 0.0]))
    return _Cabinet(cab_w, cab_h, cab_d, 0.08, ya, yb, 0.018, body_c, room.x0 - cab_d, rot_front)


def _cabinet_carcass(rng: np.random.Generator, room: _Room, cab: _Cabinet) -> list[Part]:
    """Plinth, boards, back and shelf of the cabinet, and objects on top of it."""
    X0, cab_d, cab_h, plinth = room.x0, cab.cab_d, cab.cab_h, cab.plinth
    ya, yb, bt, body_c = cab.ya, cab.yb, cab.bt, cab.body_c
    xc, yc = X0 - cab_d / 2, (ya + yb) / 2
    zc = plinth + cab_h / 2
    static = [_box((xc, yc, plinth / 2), (cab_d - 0.05, yb - ya, plinth), (0.15, 0.15, 0.15))]
    static.append(
        _box(
            (xc, yc, plinth + cab_h - bt / 2), (cab_d, yb - ya + 2 * bt, bt), body_c, texture="wood"
        )
    )
    static.append(_box((xc, yc, plinth + bt / 2), (cab_d, yb - ya, bt), body_c, texture="wood"))
    for y in (ya - bt / 2, yb + bt / 2, (ya + yb) / 2):
        static.append(_box((xc, y, zc), (cab_d, bt, cab_h), body_c, texture="wood"))
    static.append(_box((X0 - 0.01, yc, zc), (0.02, yb - ya, cab_h), body_c))
    shelf = (cab_d - 0.04, yb - ya - 0.02, bt)
    static.append(_box((xc, yc, plinth + cab_h * 0.5), shelf, body_c, texture="wood"))
    # objects on top of the cabinet (3-D structure)
    for _ in range(int(rng.integers(1, 4))):
        s = rng.uniform(0.08, 0.25, 3)
        center = (
            xc + rng.uniform(-0.1, 0.1),
            rng.uniform(ya + 0.15, yb - 0.15),
            plinth + cab_h + s[2] / 2,
        )
        static.append(_box(center, s, tuple(rng.uniform(0.1, 0.9, 3))))
    return static


def _bar_or_knob(rng: np.random.Generator, ov: dict) -> str:
    """A cabinet or drawer handle type (a ``lever`` override does not apply)."""
    return _choose(
        rng, ["bar", "bar", "knob"], ov.get("handle") if ov.get("handle") != "lever" else None
    )


def _cabinet_doors(
    rng: np.random.Generator, cfg: SceneConfig, target: str | None, cab: _Cabinet
) -> list[Door]:
    """The cabinet's left- and right-hinged doors."""
    cab_w, cab_h, plinth = cab.cab_w, cab.cab_h, cab.plinth
    doors: list[Door] = []
    for side, y_center in (
        ("cabinet_left", cab.yb - cab_w / 2 - 0.005),
        ("cabinet_right", cab.ya + cab_w / 2 + 0.005),
    ):
        # seen from the robot (looking +x), viewer's left is +y world: the door at high y is
        # the left one with its hinge on the left, the other one is hinged on the right.
        ov = _overrides(cfg, target, side)
        hinge = "left" if side == "cabinet_left" else "right"
        frame = make_tf(cab.rot_front, (cab.front_x, y_center, plinth + 0.005))
        htype = _bar_or_knob(rng, ov)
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
        d = Door(
            side,
            "cabinet_door",
            "revolute",
            frame,
            cab_w - 0.004,
            cab_h - 0.01,
            0.019,
            hinge,
            False,
            opening,
            "magnet",
            0,
            h,
        )
        _door_panel_parts(d, cab.body_c, "wood")
        doors.append(d)
    return doors


def _drawer_column(
    rng: np.random.Generator, cfg: SceneConfig, target: str | None, room: _Room, cab: _Cabinet
) -> tuple[list[Part], list[Door]]:
    """The carcass and drawers of the drawer column to the right of the cabinet (lower y)."""
    X0, cab_d, cab_h, plinth, body_c = room.x0, cab.cab_d, cab.cab_h, cab.plinth, cab.body_c
    dr_w = float(rng.uniform(0.38, 0.5))
    n_dr = 3
    dya, dyb = cab.ya - 2 * cab.bt - dr_w, cab.ya - 2 * cab.bt
    yc = (dya + dyb) / 2
    carcass = _box(
        (X0 - cab_d / 2 - 0.01, yc, plinth + cab_h / 2),
        (cab_d - 0.02, dyb - dya, cab_h),
        body_c,
        texture="wood",
    )
    static = [carcass]
    static.append(
        _box(
            (X0 - cab_d / 2, yc, plinth / 2), (cab_d - 0.05, dyb - dya, plinth), (0.15, 0.15, 0.15)
        )
    )
    dh = cab_h / n_dr
    doors: list[Door] = []
    for i in range(n_dr):
        did = f"drawer_{i}"
        ov = _overrides(cfg, target, did)
        frame = make_tf(cab.rot_front, (cab.front_x - 0.02, yc, plinth + i * dh + 0.003))
        htype = _bar_or_knob(rng, ov)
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
        d = Door(
            did,
            "cabinet_door",
            "prismatic",
            frame,
            dr_w - 0.006,
            dh - 0.006,
            0.019,
            None,
            False,
            opening,
            "none",
            0,
            h,
        )
        _door_panel_parts(d, body_c, "wood")
        _drawer_body(d, cab_d - 0.1, body_c)
        doors.append(d)
    return static, doors


def _refrigerator(
    rng: np.random.Generator, cfg: SceneConfig, target: str | None, room: _Room, cab: _Cabinet
) -> tuple[Part, Door]:
    """The refrigerator on the left wall, facing -y: its body and its door. It keeps
    ``FRIDGE_CLEAR_M`` from the cabinet's front, so that a robot fits in front of it."""
    ov = _overrides(cfg, target, "refrigerator")
    YL = room.yl
    f_w = float(rng.uniform(*cfg.fridge_width))
    f_d = 0.65
    f_h = float(rng.uniform(1.65, 1.85))
    f_x = float(rng.uniform(0.9, room.x0 - f_w / 2 - 0.25))
    f_x = min(f_x, max(0.9, cab.front_x - FRIDGE_CLEAR_M - f_w / 2))
    f_c = room.white if rng.random() < 0.7 else (0.75, 0.76, 0.78)
    body = _box((f_x, YL - f_d / 2, f_h / 2), (f_w, f_d - 0.05, f_h), f_c)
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
    d = Door(
        "refrigerator",
        "refrigerator_door",
        "revolute",
        frame,
        f_w - 0.01,
        f_h - 0.05,
        0.05,
        hinge,
        False,
        opening,
        "magnet",
        0,
        h,
    )
    _door_panel_parts(d, f_c, "plain")
    return body, d


def _furniture(rng: np.random.Generator, room: _Room) -> list[Part]:
    """Other furniture on the right: a table with objects, a shelf."""
    YR, wood_c = room.yr, room.wood_c
    tx, ty = float(rng.uniform(0.8, 1.8)), -YR + float(rng.uniform(0.5, 0.8))
    top = (float(rng.uniform(0.7, 1.2)), float(rng.uniform(0.6, 0.8)))
    th = float(rng.uniform(0.7, 0.76))
    static = [_box((tx, ty, th - 0.015), (top[0], top[1], 0.03), wood_c, texture="wood")]
    for sx in (-1, 1):
        for sy in (-1, 1):
            leg = (tx + sx * (top[0] / 2 - 0.04), ty + sy * (top[1] / 2 - 0.04), (th - 0.03) / 2)
            static.append(_box(leg, (0.04, 0.04, th - 0.03), (0.2, 0.2, 0.2)))
    for _ in range(int(rng.integers(2, 5))):
        s = rng.uniform(0.06, 0.22, 3)
        center = (
            tx + rng.uniform(-0.3, 0.3) * top[0],
            ty + rng.uniform(-0.3, 0.3) * top[1],
            th + s[2] / 2,
        )
        static.append(_box(center, s, tuple(rng.uniform(0.05, 0.95, 3))))
    for p in static:
        p.group = "table"
    n_table = len(static)
    sh_x = float(rng.uniform(-0.6, 0.2))
    for k in range(4):
        static.append(
            _box((sh_x, -YR + 0.18, 0.3 + 0.45 * k), (0.8, 0.35, 0.025), wood_c, texture="wood")
        )
    for s in (-1, 1):
        static.append(_box((sh_x + s * 0.41, -YR + 0.18, 0.85), (0.02, 0.35, 1.7), wood_c))
    for p in static[n_table:]:
        p.group = "shelf"
    return static


def build_scene(
    scene_seed: int, cfg: SceneConfig | None = None, target: str | None = None
) -> Scene:
    """Draw a room from ``scene_seed``. ``cfg.target_*`` overrides apply to door ``target``."""
    cfg = cfg or SceneConfig()
    rng = np.random.default_rng(np.random.SeedSequence([int(scene_seed), 7]))
    # the draws happen in this order: changing it changes every scene
    room = _draw_room(rng, cfg)
    static = _room_shell(room)
    static += _pictures(rng, room)
    doors = [_room_door(rng, cfg, target, room)]
    cab = _draw_cabinet(rng, cfg, room)
    static += _cabinet_carcass(rng, room, cab)
    doors += _cabinet_doors(rng, cfg, target, cab)
    drawer_static, drawers = _drawer_column(rng, cfg, target, room, cab)
    static += drawer_static
    doors += drawers
    fridge_body, fridge = _refrigerator(rng, cfg, target, room, cab)
    static.append(fridge_body)
    doors.append(fridge)
    static += _furniture(rng, room)
    light = np.array([1.0, 0.2, 2.4]) + rng.uniform(-0.4, 0.4, 3) * np.array([1, 1, 0])
    return Scene(int(scene_seed), static, doors, light, room.x0, room.yl)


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
