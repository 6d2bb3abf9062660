"""The one articulation model interface and its registry (and the viewer drawing through it)."""

from __future__ import annotations

import inspect
import json

import numpy as np
import pytest

from doorlog.articulation import models as m
from doorlog.articulation import simulate as sim
from doorlog.articulation.config import ArticulationConfig
from doorlog.articulation.mlesac import mlesac
from doorlog.report.view import model_polyline

INTERFACE = (
    "hypotheses",
    "row_errors",
    "refine",
    "within_limits",
    "from_row",
    "from_params",
    "to_row",
    "errors",
    "configuration",
    "predict",
    "predict_orientation",
    "predict_next",
    "params",
)


def _fitted(name: str, orientation: bool = False) -> m.ArticulationModel:
    """``name`` fitted by MLESAC to a noisy arc (every model fits an arc, more or less well)."""
    s = sim.revolute(n=60, angle=1.2, orientation_noise=0.01, rng=np.random.default_rng(3))
    cfg = ArticulationConfig()
    ori = s.orientations if orientation else None
    res = mlesac(name, s.positions, cfg, np.random.default_rng(0), orientations=ori)
    assert res.model is not None
    return res.model


def test_registry_is_the_source_of_the_derived_names():
    assert m.MODEL_NAMES == tuple(m.REGISTRY) == ("rigid", "prismatic", "revolute")
    assert m.MODEL_CLASSES is m.REGISTRY
    for name, cls in m.REGISTRY.items():
        assert cls.name == name and m.model_class(name) is cls
    with pytest.raises(ValueError, match="unknown articulation model"):
        m.model_class("helical")
    with pytest.raises(ValueError, match="unknown articulation model"):
        m.model_from_params("helical", {})
    with pytest.raises(ValueError, match="registered twice"):
        m.register(m.RigidModel)


@pytest.mark.parametrize("name", m.MODEL_NAMES)
def test_every_registered_model_satisfies_the_interface(name):
    cls = m.REGISTRY[name]
    assert issubclass(cls, m.ArticulationModel)
    assert not inspect.isabstract(cls)
    for attr in INTERFACE:
        assert callable(getattr(cls, attr)), attr
    assert isinstance(cls.k, int) and isinstance(cls.min_samples, int)
    assert isinstance(cls.dof, int) and cls.dof in (0, 1)
    # hypotheses -> rows whose errors, refinement and model agree in shape and value
    pts = sim.revolute(n=30, angle=1.0, rng=np.random.default_rng(1)).positions
    idx = np.random.default_rng(2).integers(0, len(pts), size=(16, cls.min_samples))
    rows, valid = cls.hypotheses(pts, idx, np.inf)
    assert rows.shape[0] == len(valid) == 16 and valid.dtype == bool
    errs = cls.row_errors(rows, pts)
    assert errs.shape == (16, len(pts)) and np.all(errs[valid] >= 0)
    row = rows[np.flatnonzero(valid)[0]]
    refined = cls.refine(pts, np.ones(len(pts)), row, max_radius=np.inf)
    assert refined.shape == row.shape and cls.within_limits(refined, np.inf)
    model = cls.from_row(refined, pts, np.ones(len(pts)))
    assert isinstance(model, cls) and model.name == name
    np.testing.assert_allclose(model.errors(pts), cls.row_errors(model.to_row()[None], pts)[0])
    q = model.configuration(pts)
    assert q.shape == (len(pts),)
    assert model.predict(q).shape == (len(pts), 3)
    assert model.predict_next(pts, 3).shape == (3, 3)
    assert model.predict_orientation(q) is None
    json.dumps(model.params())


@pytest.mark.parametrize("orientation", [False, True])
@pytest.mark.parametrize("name", m.MODEL_NAMES)
def test_predict_of_a_model_rebuilt_from_params_equals_the_original(name, orientation):
    model = _fitted(name, orientation)
    again = m.model_from_params(name, json.loads(json.dumps(model.params())))
    assert type(again) is type(model)
    assert again.params() == model.params()
    q = np.linspace(-0.5, 1.5, 41)
    np.testing.assert_array_equal(again.predict(q), model.predict(q))
    po, pa = model.predict_orientation(q), again.predict_orientation(q)
    assert (po is None) == (pa is None) == (not orientation)
    if po is not None:
        np.testing.assert_array_equal(pa, po)


@pytest.mark.parametrize("name", m.MODEL_NAMES)
def test_model_polyline_is_predict_over_the_q_range(name):
    model = _fitted(name)
    params = json.loads(json.dumps(model.params()))
    pts, axis = model_polyline(name, params, n=50)
    if m.REGISTRY[name].dof == 0:
        assert pts.shape == (0, 3) and axis is None
        return
    lo, hi = params["q_range"]
    assert lo < hi
    np.testing.assert_allclose(pts, model.predict(np.linspace(lo, hi, 50)), rtol=0, atol=1e-12)
    if isinstance(model, m.RevoluteModel):
        assert axis is not None
        np.testing.assert_allclose(axis.mean(axis=0), model.center)
        np.testing.assert_allclose(axis[1] - axis[0], model.axis)
    else:
        assert axis is None


def test_model_polyline_of_an_unknown_model_is_empty():
    pts, axis = model_polyline("none", {})
    assert pts.shape == (0, 3) and axis is None
