"""The merge rule of Algorithm 6.2, the store and its pruning."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from doorlog.articulation import simulate as sim
from doorlog.articulation.config import ArticulationConfig
from doorlog.articulation.prior import (
    PriorStore,
    incremental_with_prior,
    merge_config,
    to_handle_frame,
)
from doorlog.articulation.select import fit_all
from doorlog.errors import DoorlogError

CFG = ArticulationConfig()


def _door(rng, radius=0.6, n=80, left=True):
    return sim.door_in_handle_frame(n, radius, np.pi / 2, 0.004, left, rng).positions


def _drawer(rng, n=80):
    return sim.drawer_in_handle_frame(n, 0.4, 0.004, rng).positions


def test_merge_rule_matches_independent_bics():
    rng = np.random.default_rng(0)
    a, b, c = _door(rng), _door(rng), _drawer(rng)
    store = PriorStore(CFG)
    first = store.add(a, "door", "a")
    assert not first.merged and first.entry_id == 0
    # Same door again: independently, BIC(joint) < BIC(a) + BIC(b) -> must merge.
    mc = merge_config(CFG)  # the fits the merge rule compares: METHOD's literal BIC
    sa, sb, sj = fit_all(a, mc), fit_all(b, mc), fit_all(np.vstack([a, b]), mc)
    assert sj.best_bic < sa.best_bic + sb.best_bic
    res = store.add(b, "door", "b")
    assert res.merged and res.entry_id == 0 and res.model == "revolute"
    assert res.gain == pytest.approx(res.own.best_bic + sa.best_bic - res.selection.best_bic)
    assert res.gain > 0
    # A drawer does not fit the door's model: independently the joint BIC is worse.
    sc = fit_all(c, mc)
    sjc = fit_all(np.vstack([a, b, c]), mc)
    assert not sjc.best_bic < sc.best_bic + store.entries["door"][0].bic
    res = store.add(c, "door", "c")
    assert not res.merged and res.entry_id == 1
    entries = store.entries["door"]
    assert [e.n for e in entries] == [160, 80]
    assert [e.model for e in entries] == ["revolute", "prismatic"]
    assert entries[0].sources == ["a", "b"]


def test_classes_are_separate_and_checked():
    rng = np.random.default_rng(1)
    store = PriorStore(CFG)
    store.add(_door(rng), "cabinet_door")
    res = store.add(_door(rng), "refrigerator_door")
    assert not res.merged and res.candidates == 0
    with pytest.raises(DoorlogError, match="unknown door class"):
        store.add(_door(rng), "drawer")


def test_different_doors_do_not_merge():
    rng = np.random.default_rng(2)
    store = PriorStore(CFG)
    store.add(_door(rng, 0.5), "door")
    assert not store.add(_door(rng, 0.5, left=False), "door").merged  # other hinge side
    assert not store.add(_door(rng, 0.9), "door").merged  # other radius
    assert len(store.entries["door"]) == 3


def test_pruning_finds_the_matching_entry_among_many():
    rng = np.random.default_rng(3)
    cfg = CFG.replace(merge_top_k=2)
    store = PriorStore(cfg)
    for r in np.linspace(0.3, 1.2, 12):
        store.add(_door(rng, float(r), n=40), "door")
    for _ in range(3):
        store.add(_drawer(rng, n=40), "door")
    n_before = len(store.entries["door"])
    new = _door(rng, 0.3 + 0.9 * 5 / 11, n=60)  # the 6th radius
    res = store.evaluate(new, "door")
    assert res.refits <= 2 and res.candidates == n_before
    assert res.merged
    merged_with = next(e for e in store.entries["door"] if e.entry_id == res.entry_id)
    assert abs(merged_with.params["radius"] - (0.3 + 0.9 * 5 / 11)) < 0.02
    assert len(store.entries["door"]) == n_before  # evaluate does not change the store


def test_store_round_trip(tmp_path):
    rng = np.random.default_rng(4)
    store = PriorStore(CFG)
    store.add(_door(rng), "door", "a")
    store.add(_drawer(rng), "cabinet_door", "b")
    p = store.save(tmp_path / "prior.parquet")
    back = PriorStore.load(p, CFG)
    assert len(back) == 2
    # a prismatic cabinet door is kept with the drawers
    assert back.entries["cabinet_door"] == [] and len(back.entries["drawer"]) == 1
    e0, e1 = back.entries["door"][0], back.entries["drawer"][0]
    assert np.allclose(e0.points, store.entries["door"][0].points)
    assert e0.model == "revolute" and e1.model == "prismatic" and e1.sources == ["b"]
    assert (e1.door_class, e1.kind) == ("cabinet_door", "drawer")
    assert e0.bic == store.entries["door"][0].bic
    # The loaded store merges like the original.
    new = _door(rng)
    assert back.evaluate(new, "door").merged == store.evaluate(new, "door").merged
    with pytest.raises(DoorlogError):
        PriorStore.load(tmp_path / "missing.parquet")
    # a store written before kinds existed is refused with a one-line reason
    pd.read_parquet(p).drop(columns="kind").to_parquet(tmp_path / "old.parquet")
    with pytest.raises(DoorlogError, match="not a prior store.*kind"):
        PriorStore.load(tmp_path / "old.parquet", CFG)


def test_drawers_and_hinged_cabinet_doors_do_not_share_priors():
    rng = np.random.default_rng(7)
    store = PriorStore(CFG)
    store.add(_door(rng, 0.4), "cabinet_door", "hinged")
    store.add(_drawer(rng), "cabinet_door", "drawer")
    assert [len(store.entries[k]) for k in ("cabinet_door", "drawer")] == [1, 1]
    drawer = _drawer(rng)
    assert store.evaluate(drawer, "cabinet_door", kind="drawer").merged
    res = store.evaluate(drawer, "cabinet_door", kind="cabinet_door")
    assert not res.merged and res.candidates == 1  # only the hinged door was compared
    with pytest.raises(DoorlogError, match="unknown door kind"):
        store.evaluate(drawer, "cabinet_door", kind="sliding")


def test_handle_frame_and_prior_helps_early_radius():
    rng = np.random.default_rng(5)
    world = _door(rng) + np.array([2.0, -1.0, 0.8])
    local = to_handle_frame(world)
    assert np.allclose(local[0], 0) and np.allclose(local - local[0], world - world[0])
    store = PriorStore(CFG)
    for _ in range(3):
        store.add(_door(rng), "door")
    test = _door(rng, n=100)
    ns = [8, 12, 100]
    with_p = incremental_with_prior(test, "door", store, ns, CFG)
    alone = incremental_with_prior(test, "door", None, ns, CFG)
    assert with_p.merged.all() and not alone.merged.any()
    err_p, err_a = np.abs(with_p.radius - 0.6), np.abs(alone.radius - 0.6)
    assert err_p[0] < 0.02 and err_p[0] < err_a[0]
    assert with_p.best[-1] == alone.best[-1] == "revolute"


def test_wrong_prior_is_overcome():
    # A store of drawers only: an opening door merges early, then stops fitting it.
    rng = np.random.default_rng(6)
    store = PriorStore(CFG)
    for _ in range(3):
        store.add(_drawer(rng), "door")
    test = _door(rng, n=100)
    series = incremental_with_prior(test, "door", store, [6, 10, 100], CFG)
    assert series.best[0] == "prismatic" and series.merged[0]
    assert series.best[-1] == "revolute" and not series.merged[-1]
