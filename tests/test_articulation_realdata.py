"""The real mechanisms of ../shared/datasets/articulation (skipped when ../shared is absent)."""

from __future__ import annotations

from pathlib import Path

import pytest

from doorlog.articulation.evaluation import evaluate_real

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
MECH = SHARED / "datasets" / "articulation" / "mechanisms_iros_2010"

pytestmark = pytest.mark.skipif(
    not MECH.is_dir(), reason=f"shared articulation data not found at {MECH}"
)


def test_drawers_prismatic_doors_revolute():
    rows = evaluate_real(MECH)
    assert len(rows) >= 20
    wrong = [(r.file, r.model) for r in rows if r.model != r.expected]
    assert not wrong
    for r in rows:
        assert r.posterior > 0.5
        if r.model == "revolute":
            # Cabinet doors and the dishwasher door: handle-to-hinge radius of a piece of furniture.
            assert 0.2 < r.radius < 1.0, r
