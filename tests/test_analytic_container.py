"""For k > 3 the analytic outer polygon and half-planes hold every tame triplet's region (the triplet hull).

The ring's lines support only the regions of the triplets whose pieces they carry; on the two
random stances below another triplet's region crossed them (by 0.48 and 0.046 of the tolerance,
measured against each triplet's own SOCP support function), so the outer polygon was not an outer
bound of what the analytic method computes. The reference is independent: the SOCP support value
of each tame triplet's sub-stance at 240 directions (accurate to a few 1e-8 stance scales).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import solver.analytic as analytic
from solver.analytic import analytic_region
from solver.analytic_many import tame_triplets
from solver.polygon import support_difference
from solver.socp import SupportSolver
from solver.stance import Stance
from tests.test_analytic import random_tame

ANGLES = np.arange(240) * 2 * math.pi / 240
DIRS = np.stack([np.cos(ANGLES), np.sin(ANGLES)], axis=1)
#: The SOCP reference's accuracy, in stance scales.
REFERENCE = 1e-7


def _seeded(seed: int, index: int) -> Stance:
    """The ``index``-th stance of the scan that found the fault (4-6 contacts, ``random_tame``)."""
    rng = np.random.default_rng(seed)
    for i in range(index + 1):
        k = int(rng.integers(4, 7))
        st = random_tame(rng, k)
        if i == index:
            return st
    raise AssertionError("unreachable")


def _triplet_support(st: Stance, dirs: np.ndarray) -> list[np.ndarray]:
    """Each tame triplet's SOCP support values at ``dirs`` (bounded triplets only)."""
    trips = np.array(list(itertools.combinations(range(st.k), 3)), dtype=np.intp)
    out = []
    for t in trips[tame_triplets(st, trips)]:
        sub = SupportSolver(Stance(st.positions[t], st.normals[t], st.mu[t], weight=st.weight))
        h = np.array([sub.query(d).value for d in dirs])
        if np.all(np.isfinite(h)):
            out.append(h)
    return out


def _excess(st: Stance) -> tuple[float, float, float]:
    """How far a triplet's region reaches past the outer polygon and past a half-plane (tolerances), and O past P (bounds)."""
    reg = analytic_region(st)
    assert reg.status == "bounded"
    outer = reg.outer_polygon
    h_outer = (DIRS @ outer.T).max(axis=1)
    lines = np.array(reg.to_dict()["halfplanes"])
    past_outer = max(float((h - h_outer).max()) for h in _triplet_support(st, DIRS))
    past_line = max(float((h - lines[:, 2]).max()) for h in _triplet_support(st, lines[:, :2]))
    beyond = support_difference(outer, reg.polygon)[0]
    slack = REFERENCE * st.scale
    return (past_outer - slack) / reg.tolerance, (past_line - slack) / reg.tolerance, beyond / reg.hausdorff_bound


@pytest.mark.parametrize("index", [24, 30])
def test_the_outer_polygon_and_halfplanes_hold_every_triplet_region(index: int) -> None:
    st = _seeded(5, index)
    past_outer, past_line, beyond = _excess(st)
    assert past_outer <= 0.0, f"a triplet's region reaches {past_outer:.3g} tolerances past the outer polygon"
    assert past_line <= 0.0, f"a triplet's region reaches {past_line:.3g} tolerances past a half-plane"
    assert beyond <= 1 + 1e-9, f"the outer polygon lies {beyond:.3g} bounds beyond the inner polygon"


def test_without_the_triplets_polygons_the_check_fails(monkeypatch: pytest.MonkeyPatch) -> None:
    """The planted fault: the outer polygon left as the ring's lines (what it was) is caught."""
    monkeypatch.setattr(analytic, "_contain", lambda region, containers: None)
    past_outer, past_line, _ = _excess(_seeded(5, 24))
    assert past_outer > 0.1 and past_line > 0.1
