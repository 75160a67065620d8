"""The analytic certificate reaches the tolerance on the seeded random stances that used to stop short.

Each stance is regenerated from the seeded generator of ``tests/test_analytic.py`` (stance ``i`` of
``default_rng(seed)``, ``k = rng.integers(3, 7)``). What had stopped them, all at a corner of the region
(a tipping segment's end or a contact that holds the body alone) whose supporting lines were not known:

- seed 11 #142, #156, seed 5 #13: a bridge from a segment's end; the corner's normals were computed
  only when some gap was infinite, so finite but large gaps stayed open;
- seed 5 #16: the end of a two-contact segment in no tame triplet, with no normal at all;
- seed 5 #122: a corner the curve reaches within 1e-7 of a hull vertex that is not a vertex itself;
- seed 5 #170: the triplet whose curve leaves a corner outside the bridge was not the one refined;
- seed 3 #130: an arc from a corner that its angles parametrise unevenly (a retry split it no finer),
  and a bridge to a curve that turns tightly where the bridge touches it (halving steps stop short).

Seed 11 #35 converged before, but an aimed step put a curve's normal within rounding of a proved one,
in reverse order (an infinite gap until the proved line was dropped for the row's): kept as a guard.

Corner normals are now proved by duality (``solver.analytic_corner``), checked here against the SOCP
support function.
"""

from __future__ import annotations

import numpy as np
import pytest

from solver.analytic import analytic_region
from solver.analytic_corner import dual_support
from solver.crosscheck import crosscheck
from solver.refine import support_region
from solver.socp import SupportSolver
from solver.stance import Stance
from tests.test_analytic import random_tame

FIXED = {11: (35, 142, 156), 5: (13, 16, 122, 170), 3: (130,)}


def seeded(seed: int, wanted: tuple[int, ...]) -> dict[int, Stance]:
    rng = np.random.default_rng(seed)
    out = {}
    for i in range(max(wanted) + 1):
        k = int(rng.integers(3, 7))
        st = random_tame(rng, k)
        if i in wanted:
            out[i] = st
    return out


STANCES = [(seed, i, st) for seed, wanted in FIXED.items() for i, st in seeded(seed, wanted).items()]


@pytest.mark.parametrize(("seed", "i", "st"), STANCES, ids=[f"seed{s}-{i}" for s, i, _ in STANCES])
def test_converges(seed: int, i: int, st: Stance) -> None:
    r = analytic_region(st)
    assert r.status == "bounded"
    assert r.converged and r.hausdorff_bound <= r.tolerance, (seed, i, r.hausdorff_bound / r.tolerance, r.warnings)
    c = crosscheck(support_region(st), r)
    if st.k == 3:
        assert c.agree
    else:
        # Section VI's hull of the triplets' regions is an inner bound: it may fall short of the SOCP
        # region, but must not reach past it by more than the two certificates allow.
        assert c.analytic_excess <= c.allowed, (c.analytic_excess, c.allowed)


def test_dual_lines_are_the_support_function() -> None:
    """Wherever a corner's forces prove a direction, the line is the SOCP's support line there."""
    rng = np.random.default_rng(3)
    proved = 0
    for _ in range(4):
        st = random_tame(rng, 3)
        r = analytic_region(st)
        x = (st.positions - st.centroid) / st.scale
        solver = SupportSolver(st)
        rows = np.flatnonzero(r.candidate_types <= 1)[:6]
        for j in rows:
            for ang in np.linspace(0.0, 2 * np.pi, 12, endpoint=False):
                d = np.array([np.cos(ang), np.sin(ang)])
                h = dual_support(x, st.normals, st.mu, r.candidate_forces[j] / st.weight, d)
                if np.isnan(h):
                    continue
                proved += 1
                want = (solver.query(d).value - d @ st.centroid[:2]) / st.scale
                point = (r.candidate_points[j] - st.centroid[:2]) / st.scale
                assert abs(h - want) <= 1e-6 and abs(h - d @ point) <= 1e-9
    assert proved >= 10
