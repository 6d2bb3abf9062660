"""Model choice beyond BIC alone: noise from the data, plausibility priors, the release hook
trimmed, "no model fits" (docs/articulation.md). Against the recorded tracks' known mechanisms
and generated tracks whose truth is known."""

from __future__ import annotations

import numpy as np
import pytest

from doorlog.articulation import ArticulationConfig, fit_all
from doorlog.articulation.plausibility import log_prior

THESIS = ArticulationConfig(estimate_sigma=False, priors=False, trim_release=False)
KNOWN = {
    "mechanisms_iros_2010/drawer": "prismatic",
    "mechanisms_iros_2010/left_door": "revolute",
    "mechanisms_iros_2010/right_door": "revolute",
    "mechanisms_iros_2010/dishwasher": "revolute",
    "sliding_cabinet": "prismatic",
}


def _load(path):
    d = np.loadtxt(path)[:, :3]
    return d[np.isfinite(d).all(axis=1)]


def test_recorded_tracks_get_their_mechanism_and_odd_curves_are_not_confident(shared):
    root = shared / "datasets" / "articulation"
    for folder, want in KNOWN.items():
        for f in sorted((root / folder).glob("*.log")):
            sel = fit_all(_load(f))
            assert sel.best == want and sel.status == "ok", (f.name, sel.best, sel.status)
    assert fit_all(_load(root / "getting_started.log")).best == "revolute"
    for f in sorted(root.glob("*-synth/*.log")):
        sel = fit_all(_load(f))
        assert sel.status.startswith("no model fits") or sel.posterior[sel.best] < 0.9, f.name
    # BIC alone calls the bent sliding door an arc: the new terms decide it
    assert fit_all(_load(root / "sliding_cabinet" / "001.log"), THESIS).best == "revolute"


def _frame(rng):
    """A random rotation about the vertical and an offset: tracks stay horizontal."""
    a = rng.uniform(0, 2 * np.pi)
    rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    return rot, rng.uniform(-1, 1, 3)


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_generated_tracks(seed):
    rng = np.random.default_rng(seed)
    rot, off = _frame(rng)
    noise = lambda n: rng.normal(0, 0.002, (n, 3))  # noqa: E731
    # a slide whose track bows 6 mm over 0.5 m: prismatic
    s = np.linspace(0, 0.5, 150)
    bent = np.c_[s, 0.006 * np.sin(np.pi * s / 0.5), np.zeros_like(s)] @ rot.T + off + noise(150)
    sel = fit_all(bent)
    assert sel.best == "prismatic", sel.terms()
    # a short arc (30 deg at 0.45 m): revolute, radius within 3 cm
    t = np.linspace(0, np.radians(30), 80)
    arc = np.c_[0.45 * np.cos(t), 0.45 * np.sin(t), np.zeros_like(t)] @ rot.T + off + noise(80)
    sel = fit_all(arc)
    assert sel.best == "revolute" and abs(sel.model.radius - 0.45) < 0.03
    assert sel.decided_by in ("fit", "prior", "complexity")
    # a still handle's noise (3 mm): rigid, not a line or a tiny circle
    still = off + rng.normal(0, 0.003, (60, 3))
    assert fit_all(still).best == "rigid"
    # a drawer with a release hook (the last 15 % turn away by 5 cm): trimmed, prismatic
    s = np.linspace(0, 0.4, 120)
    hook = np.zeros((20, 3))
    hook[:, 0] = 0.4 + np.linspace(0, 0.02, 20)
    hook[:, 1] = np.linspace(0, 0.05, 20) ** 1.5 / 0.05**0.5
    track = np.vstack([np.c_[s, np.zeros((120, 2))], hook]) @ rot.T + off + noise(140)
    sel = fit_all(track)
    assert sel.best == "prismatic" and sel.trimmed[1] >= 10, (sel.trimmed, sel.terms())


def test_priors_are_relative_log_densities():
    cfg = ArticulationConfig()
    vertical = np.r_[0, 0, 0, 0, 0, 1, 0.5]
    tilted = np.r_[0, 0, 0, np.sin(0.1), 0, np.cos(0.1), 0.5]
    assert log_prior("revolute", vertical, cfg) == pytest.approx(0.0)
    # Gaussian in the angle with sigma = direction_prior_deg
    assert log_prior("revolute", tilted, cfg) == pytest.approx(-0.5 * (np.degrees(0.1) / 5) ** 2)
    horizontal = np.r_[0, 0, 0, 1, 0, 0, 0.5]  # a dishwasher: allowed, less likely
    assert log_prior("revolute", horizontal, cfg) == pytest.approx(np.log(0.2 / 0.8), abs=1e-6)
    oblique = np.r_[0, 0, 0, 1, 0, 1, 0.5]  # 45 deg: beyond 3 widths of both
    assert log_prior("revolute", oblique, cfg) == -np.inf
    assert log_prior("revolute", np.r_[vertical[:6], 0.05], cfg) == -np.inf  # too close a hinge
    assert log_prior("revolute", np.r_[vertical[:6], 1.3], cfg) == pytest.approx(-2.0)
    assert log_prior("revolute", tilted, ArticulationConfig(gravity=None)) == 0.0


def test_bad_tracks_give_a_status_not_a_traceback():
    rng = np.random.default_rng(0)
    pts = np.c_[np.linspace(0, 0.3, 40), np.zeros((40, 2))] + rng.normal(0, 0.002, (40, 3))
    pts[::7] = np.nan
    sel = fit_all(pts)
    assert sel.best == "prismatic" and any("dropped" in w for w in sel.warnings)
    two = fit_all(pts[1:3])
    assert not two.fits["revolute"].ok and two.posterior["revolute"] == 0
    same = fit_all(np.ones((20, 3)))
    assert same.best == "rigid" and any("identical" in w for w in same.warnings)
