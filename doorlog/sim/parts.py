"""Scene primitives shared by the scene description and the mesh builder (a leaf module)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Part:
    """A primitive: ``box`` (size = sx, sy, sz), ``cylinder`` (radius, length along local z) or
    ``sphere`` (radius). ``pose`` places it in its body frame. ``role``: static, floor, panel (door front,
    in the door's box), body (moves with the door, not in its box), handle, grip (the handle part
    that is grasped; defines the handle centroid), lever (grip that turns when unlatching),
    lever_neck (turns with the lever, hidden behind it, not part of the grip: the spindle).
    ``group`` names loose furniture (the parts that move together, e.g. a table and its objects);
    empty for the room's structure and the doors."""

    shape: str
    size: tuple[float, ...]
    pose: np.ndarray
    color: tuple[float, float, float]
    material: str = "matte"  # matte | dark | specular
    texture: str = "plain"  # plain | wood | tile | checker | fabric
    role: str = "static"
    group: str = ""


LEVER_ROLES = ("lever", "lever_neck")  # parts turned by the lever angle
