"""Semantic map: a Parquet store of doors with their learned articulation models.

One row per door (:data:`doorlog.schemas.SEMANTIC_MAP`, documented in ``docs/articulation.md``).
An opening is associated with a stored door by its :class:`~doorlog.articulation.signature.
DoorSignature` (class, kind, model, hinge side, hinge line or opening direction, handle position,
orientation and length, door width: :func:`~doorlog.articulation.signature.compare`); a position
query finds the nearest handle; the stored model gives an open-loop trajectory for the next
opening, shifted to the query handle position.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from doorlog.articulation import models as m
from doorlog.articulation.config import ArticulationConfig
from doorlog.articulation.prior import DOOR_CLASSES, check_class
from doorlog.articulation.select import fit_all
from doorlog.articulation.signature import (
    DOOR_KINDS,
    DoorSignature,
    MatchTolerance,
    SignatureTable,
    compare,
    model_fields,
)
from doorlog.errors import DoorlogError
from doorlog.schemas import SEMANTIC_MAP, SchemaError, read_table, write_table


@dataclass
class DoorRecord:
    """One door of the map."""

    door_id: str
    door_class: str
    handle_position: np.ndarray
    handle_orientation: np.ndarray | None
    model: str
    posterior: float
    params: dict[str, Any]
    trajectory: np.ndarray
    visits: int = 1
    updated_ns: int = 0
    signature: DoorSignature | None = None

    @property
    def kind(self) -> str:
        """``drawer`` for a prismatic cabinet door, else the class."""
        return self.signature.kind if self.signature is not None else self.door_class

    def articulation(self) -> m.Model:
        """The stored model object."""
        return m.model_from_params(self.model, self.params)


@dataclass
class Plan:
    """An open-loop trajectory for opening a stored door."""

    door_id: str
    model: str
    positions: np.ndarray
    orientations: np.ndarray | None
    configurations: np.ndarray
    offset: np.ndarray  # query handle position minus stored handle position


class SemanticMap:
    """Doors, their handle poses and articulation models, stored as one Parquet table."""

    def __init__(self, cfg: ArticulationConfig | None = None) -> None:
        self.cfg = cfg or ArticulationConfig()
        self.doors: dict[str, DoorRecord] = {}
        self._table: SignatureTable | None = None  # the doors' signatures, for associate
        self._ids: list[str] = []

    def __len__(self) -> int:
        return len(self.doors)

    # ---------------------------------------------------------------------------------------
    def add(
        self,
        trajectory: np.ndarray,
        door_class: str,
        door_id: str | None = None,
        handle_position: np.ndarray | None = None,
        handle_orientation: np.ndarray | None = None,
        signature: DoorSignature | None = None,
    ) -> DoorRecord:
        """Record an opening: fit the trajectory and add or update the door.

        Without ``door_id`` the stored door that :meth:`associate` matches with the opening's
        signature is a revisit (``signature``, else one made from the fit, the handle position,
        default the first observation, and the orientation's z axis as the door normal);
        otherwise a new id ``<class>_<k>`` is made. A revisit increments ``visits`` and replaces
        the model and signature by the latest opening's.
        """
        check_class(door_class)
        traj = np.asarray(trajectory, float)
        sel = fit_all(traj, self.cfg)
        handle = traj[0] if handle_position is None else np.asarray(handle_position, float)
        if signature is None:
            signature = fitted_signature(
                door_class, sel.best, sel.model, handle, handle_orientation
            )
        if door_id is None:
            near, _, _ = self.associate(signature)
            door_id = near.door_id if near is not None else self._new_id(door_class)
        previous = self.doors.get(door_id)
        if previous is not None and previous.door_class != door_class:
            raise DoorlogError(f"door {door_id!r} is a {previous.door_class}, not a {door_class}")
        rec = DoorRecord(
            door_id,
            door_class,
            handle,
            None if handle_orientation is None else np.asarray(handle_orientation, float),
            sel.best,
            float(sel.posterior[sel.best]),
            sel.model.params(),
            traj,
            (previous.visits + 1) if previous is not None else 1,
            time.time_ns(),
            signature,
        )
        self.doors[door_id] = rec
        self._table = None
        return rec

    def associate(
        self, signature: DoorSignature, tol: MatchTolerance | None = None
    ) -> tuple[DoorRecord | None, float, str]:
        """The stored door ``signature`` matches best (:func:`compare`), its distance and, when
        none matches, why the nearest stored door of the class did not (``""`` if none)."""
        tol = tol or self.cfg.match_tolerance()
        if self._table is None:
            self._ids = [k for k, d in self.doors.items() if d.signature is not None]
            self._table = SignatureTable([self.doors[k].signature for k in self._ids])
        if not self._ids:
            return None, math.inf, ""
        dist = self._table.distances(signature, tol)
        i = int(np.argmin(dist))
        if math.isfinite(dist[i]):
            return self.doors[self._ids[i]], float(dist[i]), ""
        same = np.flatnonzero(self._table.text["door_class"] == signature.door_class)
        if not same.size:
            return None, math.inf, ""
        gaps = np.linalg.norm(self._table.vec["handle"][same] - signature.handle, axis=1)
        near = self.doors[self._ids[int(same[int(np.argmin(gaps))])]]
        assert near.signature is not None
        return None, math.inf, f"{near.door_id}: {compare(signature, near.signature, tol)[1]}"

    def _new_id(self, door_class: str) -> str:
        k = 0
        while f"{door_class}_{k}" in self.doors:
            k += 1
        return f"{door_class}_{k}"

    def lookup(
        self,
        position: np.ndarray,
        door_class: str | None = None,
        max_distance: float | None = None,
    ) -> DoorRecord | None:
        """The stored door whose handle is nearest to ``position`` (optionally of a class)."""
        cands = [d for d in self.doors.values() if door_class is None or d.door_class == door_class]
        if not cands:
            return None
        pos = np.asarray(position, float)
        dist = np.array([np.linalg.norm(d.handle_position - pos) for d in cands])
        i = int(np.argmin(dist))
        if max_distance is not None and dist[i] > max_distance:
            return None
        return cands[i]

    def plan(
        self,
        position: np.ndarray,
        door_class: str | None = None,
        steps: int | None = None,
        target: float | None = None,
        max_distance: float | None = None,
    ) -> Plan:
        """Open-loop trajectory from the handle at ``position`` using the nearest stored door.

        The stored model is translated by the query-minus-stored handle offset; configurations
        go from the stored handle's configuration to ``target`` (rad for revolute, m for
        prismatic; default the largest configuration observed when it was stored).
        """
        door = self.lookup(position, door_class, max_distance)
        if door is None:
            where = "" if door_class is None else f" of class {door_class}"
            raise DoorlogError(f"no stored door{where} near {np.round(position, 3).tolist()}")
        model = door.articulation()
        if isinstance(model, m.RigidModel):
            raise DoorlogError(f"door {door.door_id!r} was learned as rigid: nothing to plan")
        steps = steps or self.cfg.plan_steps
        q0 = float(model.configuration(door.handle_position[None])[0])
        q1 = float(model.q_range[1]) if target is None else float(target)
        q = np.linspace(q0, q1, steps)
        offset = np.asarray(position, float) - door.handle_position
        pos = model.predict(q) + offset
        ori = model.predict_orientation(q)
        return Plan(door.door_id, door.model, pos, ori, q, offset)

    # ---------------------------------------------------------------------------------------
    def to_frame(self) -> pd.DataFrame:
        """The Parquet layout: one row per door."""
        rows = []
        for d in self.doors.values():
            q = d.handle_orientation if d.handle_orientation is not None else np.full(4, np.nan)
            rows.append(
                {
                    "door_id": d.door_id,
                    "door_class": d.door_class,
                    "handle_x": float(d.handle_position[0]),
                    "handle_y": float(d.handle_position[1]),
                    "handle_z": float(d.handle_position[2]),
                    "handle_qx": float(q[0]),
                    "handle_qy": float(q[1]),
                    "handle_qz": float(q[2]),
                    "handle_qw": float(q[3]),
                    **signature_columns(
                        d.signature
                        or fitted_signature(
                            d.door_class,
                            d.model,
                            d.articulation(),
                            d.handle_position,
                            d.handle_orientation,
                        )
                    ),
                    "model": d.model,
                    "posterior": d.posterior,
                    "params": json.dumps(d.params),
                    "n": len(d.trajectory),
                    "trajectory_x": d.trajectory[:, 0].tolist(),
                    "trajectory_y": d.trajectory[:, 1].tolist(),
                    "trajectory_z": d.trajectory[:, 2].tolist(),
                    "visits": int(d.visits),
                    "updated_ns": int(d.updated_ns),
                }
            )
        return pd.DataFrame(rows, columns=SEMANTIC_MAP.names)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the map as Parquet (atomically)."""
        return write_table(self.to_frame(), path, SEMANTIC_MAP)

    @classmethod
    def load(
        cls, path: str | os.PathLike[str], cfg: ArticulationConfig | None = None
    ) -> SemanticMap:
        """Read a map written by ``save``; a missing file gives an empty map."""
        smap = cls(cfg)
        p = Path(path)
        if not p.exists():
            return smap
        try:
            df = read_table(p, SEMANTIC_MAP)
        except SchemaError as exc:
            raise DoorlogError(f"not a semantic map: {exc}") from None
        for r in df.itertuples(index=False):
            quat = np.array([r.handle_qx, r.handle_qy, r.handle_qz, r.handle_qw], float)
            if r.door_class not in DOOR_CLASSES:
                raise DoorlogError(f"{p}: door {r.door_id!r} has unknown class {r.door_class!r}")
            smap.doors[str(r.door_id)] = DoorRecord(
                str(r.door_id),
                str(r.door_class),
                np.array([r.handle_x, r.handle_y, r.handle_z], float),
                None if np.any(np.isnan(quat)) else quat,
                str(r.model),
                float(r.posterior),
                json.loads(r.params),
                np.column_stack([r.trajectory_x, r.trajectory_y, r.trajectory_z]).astype(float),
                int(r.visits),
                int(r.updated_ns),
                signature_from_row(r),
            )
        return smap


def fitted_signature(
    door_class: str,
    model_name: str,
    model: m.Model,
    handle: np.ndarray,
    handle_orientation: np.ndarray | None = None,
) -> DoorSignature:
    """A signature from a fit alone: the class, the model, the handle and (from the handle
    orientation's z axis, when given) the door normal."""
    normal = np.full(3, np.nan)
    if handle_orientation is not None:
        from doorlog.util.geometry import quat_to_matrix

        q = np.asarray(handle_orientation, float)
        z = quat_to_matrix(q / np.linalg.norm(q))[:, 2].copy()
        z[2] = 0.0
        if np.linalg.norm(z) > 1e-6:
            normal = z / np.linalg.norm(z)
    handle = np.asarray(handle, float)
    return DoorSignature(
        door_class, model_name, handle, normal, **model_fields(model, handle, normal)
    )


def signature_columns(sig: DoorSignature) -> dict[str, Any]:
    """The map's signature columns of one door."""
    row: dict[str, Any] = {"kind": sig.kind, "frame": sig.frame, "hinge_side": sig.hinge_side}
    for name in ("normal", "hinge", "direction"):
        for c, v in zip("xyz", getattr(sig, name), strict=True):
            row[f"{name}_{c}"] = float(v)
    for name in ("radius", "width", "height", "handle_length"):
        row[name] = float(getattr(sig, name))
    row["handle_orientation"] = sig.handle_orientation
    return row


def signature_from_row(r) -> DoorSignature:
    """The signature of a map row (``itertuples``)."""
    if r.kind not in DOOR_KINDS:
        raise DoorlogError(f"door {r.door_id!r} has unknown kind {r.kind!r}")

    def vec(name: str) -> np.ndarray:
        return np.array([getattr(r, f"{name}_{c}") for c in "xyz"], float)

    return DoorSignature(
        str(r.door_class),
        str(r.model),
        np.array([r.handle_x, r.handle_y, r.handle_z], float),
        vec("normal"),
        str(r.hinge_side),
        vec("hinge"),
        float(r.radius),
        vec("direction"),
        float(r.width),
        float(r.height),
        str(r.handle_orientation),
        float(r.handle_length),
        str(r.frame),
    )


def parse_pose(text: str) -> tuple[np.ndarray, np.ndarray | None]:
    """``"x,y,z"`` or ``"x,y,z,qx,qy,qz,qw"`` -> position, quaternion (or ``None``)."""
    try:
        vals = [float(v) for v in text.replace(" ", ",").split(",") if v]
    except ValueError as exc:
        raise DoorlogError(f"bad pose {text!r}: expected x,y,z[,qx,qy,qz,qw]") from exc
    if len(vals) not in (3, 7) or not all(math.isfinite(v) for v in vals):
        raise DoorlogError(f"bad pose {text!r}: expected 3 or 7 finite numbers")
    quat = None
    if len(vals) == 7:
        quat = np.asarray(vals[3:], float)
        norm = np.linalg.norm(quat)
        if norm < 1e-9:
            raise DoorlogError(f"bad pose {text!r}: zero quaternion")
        quat = quat / norm
    return np.asarray(vals[:3], float), quat
