"""What one run observed of the door it opened: the keys the semantic map associates doors by.

A :class:`DoorSignature` holds the door's class and kind, the fitted model with its hinge side and
hinge line (revolute) or opening direction (prismatic), the closed handle's position and the door's
inward normal, the front's width and height, and the handle's orientation and length, all in the
map frame of the log (``odom`` unless the log has a ``map`` frame; see ``docs/articulation.md``).

:func:`compare` tells whether two signatures can be the same door: every field both know must
agree within :class:`MatchTolerance`; the distance of a pair is the largest of the normalised
differences, so the best match is the one whose worst field agrees best.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from doorlog.articulation import models as m
from doorlog.articulation.config import MatchTolerance
from doorlog.detect.classes import DOOR_CLASSES

DRAWER = "drawer"
DOOR_KINDS: tuple[str, ...] = (*DOOR_CLASSES, DRAWER)  # what the priors and the map keep apart
NAN3 = (math.nan, math.nan, math.nan)


def door_kind(door_class: str, model: str) -> str:
    """The kind of a door: ``drawer`` for a prismatic cabinet door, else its class."""
    return DRAWER if door_class == "cabinet_door" and model == "prismatic" else door_class


def front_kind(door_class: str, width: float, height: float) -> str:
    """The kind expected before the motion is known: a cabinet door whose front is wider than
    tall is a drawer (the prior's guess; the data overrule it)."""
    if door_class == "cabinet_door" and width > height:  # False when either is NaN
        return DRAWER
    return door_class


def _vec(v) -> np.ndarray:
    return np.asarray(v, float).reshape(3)


@dataclass(frozen=True)
class DoorSignature:
    """One observed door; NaN (or an empty string) where the run could not tell."""

    door_class: str
    model: str
    handle: np.ndarray  # closed handle centroid, m
    normal: np.ndarray = field(default_factory=lambda: np.array(NAN3))  # inward, horizontal unit
    hinge_side: str = ""  # revolute: `left` or `right` seen from the front
    hinge: np.ndarray = field(default_factory=lambda: np.array(NAN3))  # axis point, handle height
    radius: float = math.nan  # revolute: handle to hinge axis, m
    direction: np.ndarray = field(default_factory=lambda: np.array(NAN3))  # prismatic: opening
    width: float = math.nan  # door front, m
    height: float = math.nan
    handle_orientation: str = ""  # `horizontal` or `vertical`
    handle_length: float = math.nan  # visible length of a grown handle, m
    frame: str = "odom"

    @property
    def kind(self) -> str:
        """``drawer`` for a prismatic cabinet door, else the class."""
        return door_kind(self.door_class, self.model)

    def transformed(self, t: np.ndarray, frame: str) -> DoorSignature:
        """The signature in another frame, ``t`` mapping this frame's points into it (4x4)."""
        rot, off = t[:3, :3], t[:3, 3]
        return replace(
            self,
            handle=rot @ self.handle + off,
            normal=rot @ self.normal,
            hinge=rot @ self.hinge + off,
            direction=rot @ self.direction,
            frame=frame,
        )


def model_fields(model: m.Model, handle: np.ndarray, normal: np.ndarray) -> dict:
    """Hinge side, hinge point and radius (revolute) or direction (prismatic) of a fitted model,
    for a closed handle at ``handle`` on a door with inward normal ``normal``."""
    if isinstance(model, m.RevoluteModel):
        axis = model.axis / np.linalg.norm(model.axis)
        hinge = model.center + axis * float(axis @ (handle - model.center))
        side = ""
        if np.all(np.isfinite(normal)):
            right = np.cross(normal, [0.0, 0.0, 1.0])  # a viewer facing the door's front
            side = "right" if float(right @ (hinge - handle)) > 0 else "left"
        return {"hinge": hinge, "radius": float(model.radius), "hinge_side": side}
    if isinstance(model, m.PrismaticModel):
        return {"direction": model.direction / np.linalg.norm(model.direction)}
    return {}


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


def compare(a: DoorSignature, b: DoorSignature, tol: MatchTolerance) -> tuple[float, str]:
    """``(distance, "")`` when ``a`` and ``b`` can be one door (distance: the worst field's
    difference over its tolerance, at most 1), else ``(inf, why not)``."""
    if a.frame != b.frame:
        return math.inf, f"frames differ ({a.frame}, {b.frame})"
    for name in ("door_class", "kind", "model", "hinge_side", "handle_orientation"):
        va, vb = getattr(a, name), getattr(b, name)
        if va and vb and va != vb:
            return math.inf, f"{name} differs ({va}, {vb})"
    ratios = {"position": float(np.linalg.norm(a.handle - b.handle)) / tol.position}
    if np.all(np.isfinite(a.hinge)) and np.all(np.isfinite(b.hinge)):
        ratios["hinge"] = float(np.linalg.norm((a.hinge - b.hinge)[:2])) / tol.hinge
    for name, scale in (
        ("radius", tol.radius),
        ("width", tol.width),  # not the height: the views of an approach cut or cover it
        ("handle_length", tol.handle_length),
    ):
        d = abs(getattr(a, name) - getattr(b, name))
        if math.isfinite(d):
            ratios[name] = d / scale
    for name in ("normal", "direction"):
        va, vb = getattr(a, name), getattr(b, name)
        if np.all(np.isfinite(va)) and np.all(np.isfinite(vb)):
            ratios[name] = _angle_deg(va, vb) / tol.angle_deg
    worst = max(ratios, key=lambda k: ratios[k])
    if ratios[worst] > 1.0:
        return math.inf, f"{worst} differs ({ratios[worst]:.1f} x tolerance)"
    return ratios[worst], ""


_TEXT = ("door_class", "kind", "model", "hinge_side", "handle_orientation", "frame")


class SignatureTable:
    """Many signatures as arrays, for :meth:`distances` to one signature at once (the semantic
    map's association over a batch of logs)."""

    def __init__(self, sigs: list[DoorSignature]) -> None:
        self.size = len(sigs)
        self.text = {k: np.array([getattr(s, k) for s in sigs], dtype=object) for k in _TEXT}
        self.vec = {
            k: np.array([getattr(s, k) for s in sigs], float).reshape(-1, 3)
            for k in ("handle", "hinge", "normal", "direction")
        }
        self.num = {
            k: np.array([getattr(s, k) for s in sigs], float)
            for k in ("radius", "width", "handle_length")
        }

    def distances(self, sig: DoorSignature, tol: MatchTolerance) -> np.ndarray:
        """:func:`compare`'s distance from ``sig`` to every row (``inf``: not the same door)."""
        n = self.size
        bad = self.text["frame"] != sig.frame
        for k in _TEXT[:-1]:
            v, col = getattr(sig, k), self.text[k]
            if v:
                bad |= (col != "") & (col != v)
        worst = np.linalg.norm(self.vec["handle"] - sig.handle, axis=1) / tol.position
        with np.errstate(invalid="ignore"):
            parts = [np.linalg.norm((self.vec["hinge"] - sig.hinge)[:, :2], axis=1) / tol.hinge]
            for k, scale in (
                ("radius", tol.radius),
                ("width", tol.width),
                ("handle_length", tol.handle_length),
            ):
                parts.append(np.abs(self.num[k] - getattr(sig, k)) / scale)
            for k in ("normal", "direction"):
                col, v = self.vec[k], getattr(sig, k)
                cos = (col @ v) / (np.linalg.norm(col, axis=1) * np.linalg.norm(v))
                parts.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))) / tol.angle_deg)
        for p in parts:
            worst = np.fmax(worst, p)  # NaN (unknown on either side) does not count
        out = np.where(bad | (worst > 1.0), np.inf, worst)
        return out if n else np.zeros(0)
