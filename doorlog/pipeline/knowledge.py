"""Knowledge across the logs of a batch: the semantic map and the priors, updated in time order.

Logs are taken by their start time. For each opened door: its class (from the grasp stage's
track nearest the handle's first position), the map's stored door near that handle (a revisit)
or else the class's prior store; the number of observations the model selection needed without
and with that knowledge (the first prefix after which the final model keeps a posterior of at
least 0.9); then the map and the store are updated with the new trajectory (Algorithm 6.2).

Writes ``DIR/map.parquet``, ``DIR/priors.parquet`` and ``DIR/knowledge.parquet``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.detect.classes import DOOR_CLASSES
from doorlog.outputs import ArticulationResult, LogInfo
from doorlog.schemas import IK, KNOWLEDGE, read_table, write_table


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


def _door_class(folder: Path, start: np.ndarray) -> str:
    ik = folder / "ik.parquet"
    if ik.is_file():
        t = read_table(ik, IK)
        if len(t):
            d = np.linalg.norm(
                t[["handle_x", "handle_y", "handle_z"]].to_numpy(float) - start, axis=1
            )
            if d.min() < 0.2 and t.door_class.iloc[int(np.argmin(d))] in DOOR_CLASSES:
                return str(t.door_class.iloc[int(np.argmin(d))])
    return "door"


def update_knowledge(out: Path, log_ids: list[str], cfg=None) -> pd.DataFrame:
    """The map, the priors and the knowledge table of the logs ``log_ids`` of batch ``out``.

    Each door's model is its articulation stage's (``articulation.json``); ``cfg`` (the
    pipeline's ``ArticulationConfig``) drives the prefix series and the priors."""
    from doorlog.articulation import ArticulationConfig
    from doorlog.articulation.prior import PriorStore, incremental_with_prior, to_handle_frame
    from doorlog.articulation.select import default_steps
    from doorlog.articulation.semantic_map import SemanticMap
    from doorlog.pipeline.stages import opening_points

    cfg = cfg or ArticulationConfig()
    smap, store = SemanticMap(cfg), PriorStore(cfg)
    items = []
    for lid in log_ids:
        folder = out / "logs" / lid
        info, art = LogInfo.load_or_none(folder), ArticulationResult.load_or_none(folder)
        if info is None or art is None or not (folder / "trajectory.parquet").is_file():
            continue
        if art.moves:
            items.append((info.start_ns, lid, folder, art.model))
    rows = []
    for start_ns, lid, folder, final in sorted(items):
        pts, _ = opening_points(folder)
        if len(pts) < 10:
            continue
        cls = _door_class(folder, pts[0])
        ns = default_steps(len(pts), cfg.incremental_min_n)
        alone = incremental_with_prior(pts, cls, None, ns, cfg)
        stored = smap.lookup(pts[0], cls, max_distance=cfg.map_match_radius)
        if stored is not None:  # a revisit: the door's own stored trajectory is the prior
            own = PriorStore(cfg)
            own.add(stored.trajectory, cls, source=stored.door_id)
            helped, prior = incremental_with_prior(pts, cls, own, ns, cfg), "map"
        elif len(store.entries[cls]):
            helped, prior = (
                incremental_with_prior(to_handle_frame(pts), cls, store, ns, cfg),
                "class",
            )
        else:
            helped, prior = alone, "none"
        rec = smap.add(pts, cls, door_id=stored.door_id if stored is not None else None)
        store.add(to_handle_frame(pts), cls, source=lid)
        rows.append(
            {
                "log_id": lid,
                "start_ns": int(start_ns),
                "door_id": rec.door_id,
                "door_class": cls,
                "revisit": stored is not None,
                "prior": prior,
                "model": final,
                "n_observations": len(pts),
                "n_needed_without": needed(alone, final),
                "n_needed_with": needed(helped, final),
            }
        )
    smap.save(out / "map.parquet")
    store.save(out / "priors.parquet")
    df = KNOWLEDGE.conform(pd.DataFrame(rows, columns=KNOWLEDGE.names))
    write_table(df, out / KNOWLEDGE.file, KNOWLEDGE)
    return df
