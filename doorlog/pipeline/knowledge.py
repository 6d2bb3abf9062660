"""Knowledge across the logs of a batch: the semantic map and the priors, updated in time order.

Logs are taken by their start stamps (a log with the start stamp of an earlier one is a
duplicate, not learned). For each opened door: its signature (``observed_door``: class, kind,
model, hinge, handle and front, in the log's map frame when it has one), the map's stored door
it matches (a revisit, whose stored opening is the prior) or else the prior store of the kind
its front suggests; the number of observations the model selection needed without and with
that prior (the first prefix after which the final model keeps a posterior of at least 0.9);
then the map and the store are updated with the new opening (Algorithm 6.2).

Writes ``DIR/map.parquet``, ``DIR/priors.parquet`` and ``DIR/knowledge.parquet``
(``docs/articulation.md``, Priors in a batch).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.articulation.signature import DoorSignature, front_kind
from doorlog.outputs import ArticulationResult, LogInfo
from doorlog.schemas import KNOWLEDGE, write_table


def needed(series, final: str, level: float = 0.9) -> int:
    """Observations after which ``final`` stays the best model with posterior >= ``level``."""
    ok = np.array(
        [
            b == final and p >= level
            for b, p in zip(series.best, series.posterior[final], strict=True)
        ]
    )
    if not ok[-1]:
        return -1
    bad = np.nonzero(~ok)[0]
    return int(series.ns[bad[-1] + 1] if bad.size else series.ns[0])


def series_config(cfg):
    """The selections the observation counts are read from: the articulation stage's
    settings (its parameter priors) at the store's fixed ``sigma``, so that a prefix's own
    fit and its fit merged with a stored opening are scored alike."""
    return cfg.replace(estimate_sigma=False)


def handle_quat(normal: np.ndarray) -> np.ndarray | None:
    """METHOD's handle frame of a door with inward normal ``normal`` (z into the door, x up,
    ``geometry.grasp.handle_rotation``) as a quaternion; None when the normal is unknown."""
    from doorlog.geometry.grasp import handle_rotation
    from doorlog.util.geometry import matrix_to_quat

    if not np.all(np.isfinite(normal)):
        return None
    return matrix_to_quat(handle_rotation(normal))


def to_map_frame(info: LogInfo, stamp_ns: int) -> np.ndarray | None:
    """odom -> map at ``stamp_ns`` (the nearest of ``info.map_from_odom``), None without one."""
    from doorlog.util.geometry import matrix_from_pose

    if not info.map_from_odom:
        return None
    samples = np.asarray(info.map_from_odom, float)
    r = samples[int(np.argmin(np.abs(samples[:, 0] - stamp_ns)))]
    return matrix_from_pose(r[1:4], r[4:8])


@dataclass
class _Log:
    """A learned log: its opening (map frame) and the signature of its door."""

    start_ns: int
    log_id: str
    model: str
    points: np.ndarray
    signature: DoorSignature
    duplicate_of: str = ""


def _learned_logs(out: Path, log_ids: list[str]) -> list[_Log]:
    """The logs whose door moved, in start-time order, with their signatures."""
    from doorlog.pipeline.observed_door import observe_door
    from doorlog.pipeline.stages import opening_points

    logs = []
    for lid in log_ids:
        folder = out / "logs" / lid
        info, art = LogInfo.load_or_none(folder), ArticulationResult.load_or_none(folder)
        if info is None or art is None or not art.moves:
            continue
        if not (folder / "trajectory.parquet").is_file():
            continue
        pts, traj = opening_points(folder)
        if len(pts) < 10:
            continue
        sig = observe_door(folder, pts, int(traj.stamp_ns.iloc[0]), art)
        t = to_map_frame(info, int(traj.stamp_ns.iloc[0]))
        if t is not None:
            sig, pts = sig.transformed(t, "map"), pts @ t[:3, :3].T + t[:3, 3]
        logs.append(_Log(info.start_ns, lid, art.model, pts, sig))
    logs.sort(key=lambda g: (g.start_ns, g.log_id))
    for a, b in zip(logs, logs[1:], strict=False):
        if b.start_ns == a.start_ns:
            b.duplicate_of = a.duplicate_of or a.log_id
    return logs


def update_knowledge(out: Path, log_ids: list[str], cfg=None) -> pd.DataFrame:
    """The map, the priors and the knowledge table of the logs ``log_ids`` of batch ``out``.

    Each door's model is its articulation stage's (``articulation.json``); ``cfg`` (the
    pipeline's ``ArticulationConfig``) drives the prefix series, the priors and the map's
    association tolerances."""
    from doorlog.articulation import ArticulationConfig
    from doorlog.articulation.prior import PriorStore
    from doorlog.articulation.semantic_map import SemanticMap

    cfg = cfg or ArticulationConfig()
    smap, store = SemanticMap(cfg), PriorStore(cfg)
    rows = [_learn(g, smap, store, cfg) for g in _learned_logs(out, log_ids)]
    smap.save(out / "map.parquet")
    store.save(out / "priors.parquet")
    df = KNOWLEDGE.conform(pd.DataFrame(rows, columns=KNOWLEDGE.names))
    write_table(df, out / KNOWLEDGE.file, KNOWLEDGE)
    return df


def _learn(g: _Log, smap, store, cfg) -> dict:
    """One log against the map and the store (then added to both): its knowledge row."""
    from doorlog.articulation.prior import PriorStore, incremental_with_prior, to_handle_frame
    from doorlog.articulation.select import default_steps

    sig, pts = g.signature, g.points
    cls = sig.door_class
    row = {"log_id": g.log_id, "start_ns": int(g.start_ns), "door_class": cls, "kind": sig.kind,
           "model": g.model, "n_observations": len(pts), "match_distance": np.nan}  # fmt: skip
    skip = {"door_id": "", "revisit": False, "prior": "none", "prior_kind": "",
            "model_without": "", "model_with": "",
            "n_needed_without": -1, "n_needed_with": -1}  # fmt: skip
    if g.duplicate_of:
        return {**row, **skip, "status": f"same start stamp as {g.duplicate_of}: not learned"}
    if not cls:
        why = "door class unknown (no door box on the opened handle's track): not learned"
        return {**row, **skip, "kind": "", "status": why}
    ns = default_steps(len(pts), cfg.incremental_min_n)
    rcfg = series_config(cfg)
    alone = incremental_with_prior(pts, cls, None, ns, cfg, report_cfg=rcfg)
    stored, dist, why = smap.associate(sig)
    quat = handle_quat(sig.normal)
    guess = front_kind(cls, sig.width, sig.height)
    if stored is not None:  # a revisit: the door's own stored opening is the prior
        own = PriorStore(cfg)
        own.add(stored.trajectory, cls, source=stored.door_id, kind=stored.kind)
        helped = incremental_with_prior(pts, cls, own, ns, cfg, kind=stored.kind, report_cfg=rcfg)
        prior, row["match_distance"] = "map", dist
    elif len(store.entries[guess]):
        local = to_handle_frame(pts, quat)
        helped = incremental_with_prior(local, cls, store, ns, cfg, kind=guess, report_cfg=rcfg)
        prior = "class"
    else:
        helped, prior = alone, "none"
    rec = smap.add(pts, cls, door_id=stored.door_id if stored is not None else None,
                   handle_position=sig.handle, handle_orientation=quat, signature=sig)  # fmt: skip
    store.add(to_handle_frame(pts, quat), cls, source=g.log_id, kind=sig.kind)
    return {**row, "door_id": rec.door_id, "revisit": stored is not None, "prior": prior,
            "prior_kind": stored.kind if stored is not None else guess if prior == "class" else "",
            "model_without": alone.best[-1], "model_with": helped.best[-1],
            "n_needed_without": needed(alone, g.model),
            "n_needed_with": needed(helped, g.model),
            "status": "ok" if stored is not None else f"new door ({why})" if why else "new door",
            }  # fmt: skip
