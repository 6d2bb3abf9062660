"""BIC arithmetic, posteriors, EM and model selection on lines, arcs and still handles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from doorlog.articulation import simulate as sim
from doorlog.articulation.config import ArticulationConfig
from doorlog.articulation.mlesac import em_loglik
from doorlog.articulation.select import bic, fit_all, incremental, posteriors

CFG = ArticulationConfig()
# METHOD's literal selection: fixed sigma, BIC alone, no trimming
THESIS = ArticulationConfig(estimate_sigma=False, priors=False, trim_release=False)


def test_bic_formula():
    assert bic(-10.0, 6, 100) == pytest.approx(20.0 + 6 * math.log(100))
    assert bic(5.0, 7, 1) == pytest.approx(-10.0)
    assert bic(-math.inf, 3, 10) == math.inf


def test_posteriors_are_normalised_exp_of_delta_bic():
    b = [100.0, 96.0, 103.0]
    p = posteriors(b)
    w = np.exp(-0.5 * (np.array(b) - 96.0))
    assert np.allclose(p, w / w.sum())
    assert p.sum() == pytest.approx(1.0)
    # Shifting every BIC by a constant changes nothing; unfitted models get 0.
    assert np.allclose(posteriors(np.array(b) + 1e4), p)
    assert np.allclose(posteriors([1.0, math.inf, 1.0]), [0.5, 0.0, 0.5])
    # Large differences do not overflow.
    assert np.allclose(posteriors([0.0, 5000.0, 1e6]), [1.0, 0.0, 0.0])


def test_em_matches_independent_mixture():
    rng = np.random.default_rng(0)
    sigma, e_max = 0.01, 0.5
    e = np.concatenate([np.abs(rng.normal(0, sigma, 700)), rng.uniform(0, e_max, 300)])
    ll, gamma, z = em_loglik(e, sigma, e_max, 0.5, 200, tol=1e-12)
    # Independent: maximise the mixture likelihood over gamma on a fine grid.
    pi = np.exp(-0.5 * (e / sigma) ** 2) / (math.sqrt(2 * math.pi) * sigma)
    po = 1 / (2 * e_max)
    grid = np.linspace(0.001, 0.999, 9981)
    lls = np.array([np.log(g * pi + (1 - g) * po).sum() for g in grid])
    assert gamma[0] == pytest.approx(grid[np.argmax(lls)], abs=2e-3)
    assert ll[0] == pytest.approx(lls.max(), abs=1e-3)
    assert np.allclose(z, gamma[0] * pi / (gamma[0] * pi + (1 - gamma[0]) * po))
    # Fixed point of EM: gamma equals the mean responsibility.
    assert gamma[0] == pytest.approx(z.mean(), abs=1e-6)


def test_selection_bic_equals_minus_two_loglik_plus_k_log_n():
    s = sim.revolute(80, 0.5, 1.2, 0.004, rng=np.random.default_rng(1))
    sel = fit_all(s.positions, THESIS)
    for name, fit in sel.fits.items():
        # Recompute the mixture likelihood of the reported model independently.
        e = fit.model.errors(s.positions)
        pi = np.exp(-0.5 * (e / THESIS.sigma) ** 2) / (math.sqrt(2 * math.pi) * THESIS.sigma)
        ll = np.log(fit.gamma * pi + (1 - fit.gamma) / (2 * THESIS.e_max)).sum()
        assert fit.loglik == pytest.approx(ll, rel=1e-9)
        assert sel.bic[name] == pytest.approx(-2 * ll + fit.k * math.log(80))
    # The default: a density of 3-D positions with sigma estimated, and the log prior in BIC.
    sel = fit_all(s.positions, CFG)
    for name, fit in sel.fits.items():
        e = fit.model.errors(s.positions)
        if name == "rigid":
            dim, length = 3, 1.0
        else:
            q = fit.model.configuration(s.positions) * (
                fit.model.radius if name == "revolute" else 1
            )
            dim, length = 2, np.ptp(q[e <= 2.5 * CFG.sigma])  # the travel it explains
        sg = fit.sigma
        assert CFG.sigma_floor <= sg <= CFG.sigma
        pin = np.exp(-0.5 * (e / sg) ** 2) / (2 * math.pi * sg * sg) ** (dim / 2) / length
        ll = np.log(fit.gamma * pin + (1 - fit.gamma) / (2 * CFG.e_max) ** 3).sum()
        assert fit.loglik == pytest.approx(ll, rel=1e-6)
        assert sel.bic[name] == pytest.approx(-2 * (ll + fit.log_prior) + fit.k * math.log(80))
    assert (sel.fits["rigid"].k, sel.fits["prismatic"].k, sel.fits["revolute"].k) == (3, 6, 7)
    assert sum(sel.posterior.values()) == pytest.approx(1.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_selects_the_true_model(seed):
    rng = np.random.default_rng(seed)
    arc = sim.revolute(100, 0.6, 1.2, 0.005, 0.1, rng=rng)
    line = sim.prismatic(100, 0.4, 0.005, 0.1, rng=rng)
    still = np.array([0.2, 0.1, 0.8]) + rng.normal(0, 0.003, (60, 3))
    s_arc, s_line, s_still = fit_all(arc.positions), fit_all(line.positions), fit_all(still)
    assert s_arc.best == "revolute" and s_arc.posterior["revolute"] > 0.99
    assert s_line.best == "prismatic" and s_line.posterior["prismatic"] > 0.5
    assert s_still.best == "rigid"
    d = s_arc.to_dict("x")
    assert {"file", "n", "model", "posterior", "bic", "params", "terms", "decided_by"} <= set(d)
    assert d["status"] == "ok" and d["decided_by"] in ("fit", "prior", "complexity")
    assert {"center", "axis", "radius"} <= set(d["params"])
    assert {"origin", "direction"} <= set(s_line.to_dict()["params"])


def test_same_seed_same_result():
    s = sim.revolute(60, 0.5, 1.0, 0.005, 0.2, rng=np.random.default_rng(3))
    a, b = fit_all(s.positions, CFG), fit_all(s.positions, CFG)
    assert a.bic == b.bic


def test_incremental_converges_to_the_true_model():
    s = sim.door_in_handle_frame(120, 0.6, np.pi / 2, 0.005, rng=np.random.default_rng(4))
    ns = [5, 10, 20, 40, 80, 120]
    inc = incremental(s.positions, ns)
    assert list(inc.ns) == ns and len(inc.best) == len(ns)
    assert inc.best[-1] == "revolute" and inc.posterior["revolute"][-1] > 0.99
    radius = inc.param_series("revolute", "radius")
    assert abs(radius[-1] - 0.6) < 0.01
    early = radius[np.isfinite(radius)][0]  # a short arc may have no plausible circle yet
    assert abs(radius[-1] - 0.6) < abs(early - 0.6)
    for k in ("rigid", "prismatic", "revolute"):
        assert inc.posterior[k].shape == (len(ns),)
    # Same answer at full length as a fresh fit (within the noise of the estimator).
    fresh = fit_all(s.positions)
    assert abs(fresh.fits["revolute"].model.radius - radius[-1]) < 0.005
