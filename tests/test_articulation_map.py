"""Semantic map: add, revisit, nearest lookup, open-loop plan, Parquet round trip."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from doorlog.articulation import simulate as sim
from doorlog.articulation.semantic_map import SemanticMap, parse_pose
from doorlog.errors import DoorlogError
from doorlog.schemas import SEMANTIC_MAP


def _world_door(rng, offset, radius=0.5):
    s = sim.door_in_handle_frame(80, radius, np.pi / 2, 0.003, True, rng)
    return s.positions + offset, s.truth.center + offset


def test_add_lookup_plan_and_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    smap = SemanticMap()
    door, _ = _world_door(rng, np.array([2.0, 1.0, 0.9]))
    drawer = sim.drawer_in_handle_frame(60, 0.35, 0.003, rng).positions + [0.0, -1.5, 0.6]
    a = smap.add(door, "door")
    b = smap.add(drawer, "cabinet_door")
    assert (a.model, b.model) == ("revolute", "prismatic")
    assert a.door_id != b.door_id and len(smap) == 2
    # Revisit of the same door (handle within map_match_radius): same id, visits 2.
    again, hinge = _world_door(rng, np.array([2.02, 1.0, 0.9]))
    c = smap.add(again, "door")
    assert c.door_id == a.door_id and c.visits == 2 and len(smap) == 2
    # Nearest lookup, class filter and distance limit.
    assert smap.lookup([1.9, 1.1, 0.9]).door_id == a.door_id
    assert smap.lookup([1.9, 1.1, 0.9], door_class="cabinet_door").door_id == b.door_id
    assert smap.lookup([9.0, 9.0, 9.0], max_distance=0.5) is None
    # Plan from a slightly displaced handle: on the latest stored circle shifted by the offset.
    query = np.array([2.03, 0.99, 0.9])
    plan = smap.plan(query, steps=15)
    assert plan.positions.shape == (15, 3)
    assert np.allclose(plan.positions[0], query, atol=0.01)
    shifted_hinge = hinge + plan.offset
    radii = np.linalg.norm((plan.positions - shifted_hinge)[:, :2], axis=1)
    assert np.allclose(radii, 0.5, atol=0.01)
    assert abs(plan.configurations[-1] - plan.configurations[0] - np.pi / 2) < 0.05
    drawer_plan = smap.plan(drawer[0], door_class="cabinet_door", steps=5)
    assert np.linalg.norm(drawer_plan.positions[-1] - drawer[-1]) < 0.01
    # Parquet round trip.
    p = smap.save(tmp_path / "map.parquet")
    df = pd.read_parquet(p)
    assert list(df.columns) == SEMANTIC_MAP.names
    back = SemanticMap.load(p)
    assert set(back.doors) == set(smap.doors)
    assert back.doors[a.door_id].visits == 2
    assert np.allclose(back.plan(query, steps=15).positions, plan.positions)


def test_map_errors(tmp_path):
    smap = SemanticMap()
    with pytest.raises(DoorlogError):
        smap.plan([0.0, 0.0, 0.0])
    still = np.tile([1.0, 1.0, 1.0], (10, 1))
    smap.add(still, "door", door_id="stuck")
    with pytest.raises(DoorlogError, match="rigid"):
        smap.plan([1.0, 1.0, 1.0])
    with pytest.raises(DoorlogError, match="class"):
        smap.add(still, "garage")
    bad = tmp_path / "x.parquet"
    pd.DataFrame({"a": [1]}).to_parquet(bad)
    with pytest.raises(DoorlogError, match="not a semantic map"):
        SemanticMap.load(bad)


def test_parse_pose():
    p, q = parse_pose("1,2,3")
    assert np.allclose(p, [1, 2, 3]) and q is None
    p, q = parse_pose("1,2,3,0,0,0,2")
    assert np.allclose(q, [0, 0, 0, 1])
    for bad in ("1,2", "a,b,c", "1,2,3,0,0,0,0", "nan,1,2"):
        with pytest.raises(DoorlogError):
            parse_pose(bad)
