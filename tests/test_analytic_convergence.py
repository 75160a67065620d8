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
Seed 11 #4 (k = 6) likewise: a bridge's tiny edge (2e-5 stance scales) whose start had only normals
6e-6 rad past the edge's own, valid to EPS, and none within ``_SIDE`` (an infinite gap once the
refinement below reached it).

Two stances of ``random_stance(rng, k=3, max_tilt_deg=U(0, 40), mu=(0.1, 1.0))`` (seed 606, #65 and
#180 of its bounded tame stances; saved in ``tests/cases/tipping_end_*.json``) stopped at 15.4 and 1.76
times the tolerance: a type-3 arc that ends at a tipping segment's end, where the lifted contact's
angle was unknown. The sliding contacts' angles parametrise the arc badly there (fixing one, the
other's root comes in a pair 2e-3 rad apart that the root grid misses) and the arc turns sharply in
angle space, so tangent walks overshot; the end now carries the angle where the curve meets it
(``Type3Curve.lifted_angles``).

Corner normals are now proved by duality (``solver.analytic_corner``), checked here against the SOCP
support function.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from solver.analytic import analytic_region
from solver.analytic_corner import dual_support
from solver.analytic_pieces import triplet_pieces
from solver.crosscheck import crosscheck
from solver.refine import support_region
from solver.socp import SupportSolver
from solver.stance import Stance
from tests.test_analytic import random_tame

FIXED = {11: (4, 35, 142, 156), 5: (13, 16, 122, 170), 3: (130,)}
TIPPING = ("tipping_end_a", "tipping_end_b")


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


def tipping_stance(name: str) -> Stance:
    return Stance.from_dict(json.loads((Path(__file__).parent / "cases" / f"{name}.json").read_text()))


@pytest.mark.parametrize("name", TIPPING)
def test_arc_into_a_tipping_end_converges(name: str) -> None:
    st = tipping_stance(name)
    r = analytic_region(st)
    assert r.converged and r.hausdorff_bound <= r.tolerance, (r.hausdorff_bound / r.tolerance, r.warnings)
    assert crosscheck(support_region(st), r).agree


@pytest.mark.parametrize("name", TIPPING)
def test_lifted_angles_are_where_the_curve_meets_a_tipping_end(name: str) -> None:
    """At a tipping segment's end D = 0 for every angle of the lifted contact; the roots of G are curve points."""
    st = tipping_stance(name)
    curves: list = []
    pieces = triplet_pieces(st, (0, 1, 2), 24, 0, curves)
    cur = curves[0][0]
    ends = [phi for q in pieces if q.kind == 1 and q.phi is not None for phi in q.phi
            if np.count_nonzero(np.isnan(phi)) == 1]
    assert ends
    met = 0
    for phi in ends:
        lifted = int(np.flatnonzero(np.isnan(phi))[0])
        circle = np.tile(phi, (16, 1))
        circle[:, lifted] = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
        cols = [cur.k_mat[i] @ np.stack([np.cos(circle[:, i]), np.sin(circle[:, i]), np.ones(16)]) for i in range(3)]
        assert np.abs(np.linalg.det(np.stack(cols, axis=1).transpose(2, 0, 1))).max() < 1e-12
        roots = cur.lifted_angles(phi, lifted)
        on = np.tile(phi, (len(roots), 1))
        on[:, lifted] = roots
        _, ok = cur.project(on, iterations=0)  # the residuals of (3) and (7) at the points themselves
        assert np.all(ok)
        met += len(roots)
    assert met >= 2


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


def _triplet_hull_excess(st, region, dirs):
    """max_d (h of the hull of every tame triplet's region, by SOCP) - h_analytic(d), over ``dirs``."""
    import itertools

    from solver.analytic_many import tame_triplets
    from solver.socp import SupportSolver

    trips = np.array(list(itertools.combinations(range(st.k), 3)))
    hull = (region.candidate_points[region.candidate_types <= 1] @ dirs.T).max(axis=0)  # segments, own points
    for t, ok in zip(trips, tame_triplets(st, trips), strict=True):
        if ok:
            sol = SupportSolver(Stance(st.positions[t], st.normals[t], st.mu[t], weight=st.weight))
            hull = np.fmax(hull, [sol.query(d).value for d in dirs])
    return float(np.max(hull - (region.polygon @ dirs.T).max(axis=0)))


@pytest.mark.parametrize("index", [43, 93])
def test_k_gt_3_bound_covers_every_triplets_region(index, monkeypatch):
    # Seed 11 of random_tame, 6 contacts: an arc of one triplet passes between the samples of
    # another's curve, outside the ring's lines. The bound covers it (each triplet's outer polygon,
    # tight at its curve points, is held within it: solver.analytic_reach); without that check it claimed 4-5x less
    # than the distance to the hull of the triplets' regions (SOCP, 96 directions). The samples
    # miss those arcs with the pairs of roots that share a grid cell left out (analytic_roots._SPLIT_TOL).
    import solver.analytic as analytic
    import solver.analytic_roots as roots

    monkeypatch.setattr(roots, "_SPLIT_TOL", -1.0)
    rng = np.random.default_rng(11)
    for _ in range(index + 1):
        k = int(rng.integers(3, 7))
        st = random_tame(rng, k)
    assert st.k == 6
    dirs = np.stack([np.cos(a := np.linspace(0, 2 * np.pi, 96, endpoint=False)), np.sin(a)], axis=1)
    r = analytic_region(st)
    excess = _triplet_hull_excess(st, r, dirs)
    assert excess <= r.hausdorff_bound + 1e-7 * st.scale, (excess, r.hausdorff_bound)
    monkeypatch.setattr(analytic, "_triplet_reach", lambda *a: None)
    blind = analytic_region(st)
    assert _triplet_hull_excess(st, blind, dirs) > 2 * blind.hausdorff_bound


def _case_with_shortfall(name: str):
    """A saved case's stance and tolerance, and how far R~ reaches beyond a region's polygon.

    R~'s support function comes from the SOCP at 240 directions.
    """
    data = json.loads((Path(__file__).parent / "cases" / f"{name}.json").read_text())
    st = Stance.from_dict(data["stance"])
    solver = SupportSolver(st)
    dirs = np.stack([np.cos(a := np.linspace(0, 2 * np.pi, 240, endpoint=False)), np.sin(a)], axis=1)
    true_h = np.array([solver.query(d).value for d in dirs])

    def shortfall(r):  # how far R~ reaches beyond the region's polygon, over the directions
        return float(np.max(true_h - (dirs @ r.polygon.T).max(axis=1)))

    return st, data["relative_tolerance"] * st.diameter, shortfall


def test_an_arc_whose_end_lines_do_not_support_the_region_is_split_all_the_same(monkeypatch):
    # A random tame stance (random_tame, seed 80 number 217) at 1e-2 of the diameter: the first
    # samples of its type-3 curve held a point inside R~, on a branch the boundary does not follow,
    # and missed the boundary's branch between it and the next hull vertex, 0.28 m away. The two
    # points' tangent lines gave that arc a gap under the target, so it was never split, and the
    # analytic polygon lay 0.034 m (1.8 tolerances) inside R~ with a bound of 0.011 m; the cross-check
    # said agree: false. Every arc of the first hull is now split once all the same
    # (analytic._arcs_to_verify): the point between tests the lines, and the boundary's branch is found.
    # The first samples miss it with the pairs of roots that share a grid cell left out
    # (analytic_roots._SPLIT_TOL); with them they meet it.
    import solver.analytic as analytic
    import solver.analytic_roots as roots

    monkeypatch.setattr(roots, "_SPLIT_TOL", -1.0)
    st, tol, shortfall = _case_with_shortfall("missed_branch")
    r = analytic_region(st, tolerance=tol)
    assert shortfall(r) <= r.hausdorff_bound + 1e-7 * st.scale, (shortfall(r), r.hausdorff_bound)
    assert crosscheck(support_region(st, tolerance=tol), r).agree
    monkeypatch.setattr(analytic, "_arcs_to_verify", lambda hull, *a: np.zeros(len(hull.edge_gap), bool))
    blind = analytic_region(st, tolerance=tol)
    assert shortfall(blind) > 2 * blind.hausdorff_bound
    assert not crosscheck(support_region(st, tolerance=tol), blind).agree


@pytest.mark.parametrize("case", ["few_feasible_samples", "few_feasible_twice"])
def test_a_curve_with_few_feasible_first_samples_is_sampled_again_finer(case, monkeypatch):
    # Random tame stances. Seed 153 number 506, at 3e-3 of the diameter: 5 of its type-3 curve's 72
    # first samples were feasible, none on a boundary arc 7 mm long between a type-2 face's end and
    # a tipping segment's; the nearest curve point found lay on a branch inside R~, whose tangent
    # line crossed the face's just past the chord, and the analytic polygon lay 5.9 mm (10
    # tolerances) inside R~ with a bound of 0.45 tolerances. Seed 178 number 694, at 3e-5: 4 of 72,
    # then 6 of 288, and the polygon 3.1 mm (29 tolerances) inside R~. A curve with fewer than
    # analytic_pieces.FEW_FEASIBLE feasible samples is sampled again, FINER times as densely. Those
    # counts are without the pairs of roots that share a grid cell (analytic_roots._SPLIT_TOL); with
    # them the first samples meet the arc.
    import solver.analytic_pieces as pieces
    import solver.analytic_roots as roots

    monkeypatch.setattr(roots, "_SPLIT_TOL", -1.0)
    st, tol, shortfall = _case_with_shortfall(case)
    r = analytic_region(st, tolerance=tol)
    assert shortfall(r) <= r.hausdorff_bound + 1e-7 * st.scale, (shortfall(r), r.hausdorff_bound)
    assert crosscheck(support_region(st, tolerance=tol), r).agree
    monkeypatch.setattr(pieces, "FEW_FEASIBLE", 0)
    blind = analytic_region(st, tolerance=tol)
    assert shortfall(blind) > 5 * blind.hausdorff_bound
    assert not crosscheck(support_region(st, tolerance=tol), blind).agree
