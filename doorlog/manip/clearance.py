"""Clearance of the robot to the moving door panel and to the mapped scene along an opening."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from doorlog.manip.panel import DoorPanel
from doorlog.manip.scene_map import SceneMap
from doorlog.robot.collision import RobotSpheres, sphere_box_distance
from doorlog.tsr import DoorTSR


@dataclass(frozen=True)
class Clearance:
    panel_m: float  # robot (less the hand on the handle) to the door panel; inf without a panel
    scene_m: float  # robot (less the hand) to the occupancy map; inf without a map
    link: str  # the link nearest to any of them
    unseen_m: float = float("inf")  # the base to floor the camera never saw
    hand_m: float = float("inf")  # the hand on the handle to the occupancy map

    @property
    def min_m(self) -> float:
        return min(self.panel_m, self.scene_m, self.unseen_m, self.hand_m)


class CollisionChecker:
    """Clearance of a configuration (``VARIABLES`` order) at a fraction of the opening."""

    def __init__(
        self,
        spheres: RobotSpheres,
        door: DoorTSR,
        panel: DoorPanel | None,
        scene: SceneMap | None,
        margin_m: float,
        unseen: bool = True,
    ) -> None:
        self.spheres, self.door, self.panel, self.scene = spheres, door, panel, scene
        self.margin_m = margin_m
        self.unseen = unseen  # the base must keep clear of unseen floor too

    def relaxed(self) -> CollisionChecker:
        """The same check, with unseen floor taken as free (reported, not enforced)."""
        return CollisionChecker(
            self.spheres, self.door, self.panel, self.scene, self.margin_m, False
        )

    def blocking(self, c: Clearance) -> float:
        """The clearance that decides validity (against the margin). The hand must be at the
        handle, so next to whatever surrounds it: it only has to be out of the map's voxels."""
        free = min(c.panel_m, c.scene_m, c.hand_m + self.margin_m)
        return min(free, c.unseen_m) if self.unseen else free

    def at(self, values: np.ndarray, fraction: float) -> Clearance:
        sp = self.spheres
        c = sp.centres(values)
        dp = np.full(len(c), np.inf)
        ds = np.full(len(c), np.inf)
        if self.panel is not None:
            body = ~sp.holding
            dp[body] = sphere_box_distance(
                c[body], sp.radii[body], self.panel.at(self.door, fraction), self.panel.size
            )
        du = np.full(len(c), np.inf)
        if self.scene is not None:
            ds = self.scene.distance(c, sp.radii)
            fp = sp.footprint
            du[fp] = self.scene.unseen_distance(c[fp, :2], sp.radii[fp])
        d = np.minimum(np.minimum(dp, ds), du)
        i = int(np.argmin(d))
        hand = sp.holding
        return Clearance(
            float(dp.min()),
            float(ds[~hand].min()),
            str(sp.links[i]),
            float(du.min()),
            float(ds[hand].min()) if hand.any() else float("inf"),
        )

    def valid(self, values: np.ndarray, fraction: float) -> bool:
        return self.blocking(self.at(values, fraction)) >= self.margin_m
