"""A type-3 curve's sampling finds every curve point: two roots that share a grid cell are both found.

With one angle fixed, the curve's points are the roots of a degree-4 trigonometric polynomial
(:func:`solver.analytic_roots.all_roots`), bracketed on a grid of 64 cells. Where two roots lie in
one cell the polynomial has one sign at both its ends; the cell's extremum lies past zero between
them, and each half of the cell brackets one root. Such pairs were taken for a double root only
when the extremum was within rounding of zero, else dropped: on one random tame stance 48 of the 178
points of a triplet's type-3 curve sampled at 12 angles each way (seed 21 of ``random_tame``, k = 6), and on
two random stances at the default tolerance whole arcs, which the refinement then
never reached.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import solver.analytic_roots as roots
from solver import Stance
from solver.analytic import analytic_region
from solver.analytic_pieces import frame
from solver.analytic_roots import _GRID, all_roots
from solver.analytic_type3 import Type3Curve
from solver.crosscheck import crosscheck
from solver.refine import support_region
from solver.socp import SupportSolver
from tests.test_analytic import random_tame

CASES = Path(__file__).parent / "cases"


def _pairs(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Rows of :math:`F = \\cos(\\phi - \\phi_0) - \\cos\\delta` (roots :math:`\\phi_0 \\pm \\delta`) times a factor without roots."""
    h = 2 * np.pi / _GRID
    phi0 = (rng.integers(0, _GRID, n) + rng.uniform(0.3, 0.7, n)) * h
    delta = rng.uniform(1e-2, 0.25, n) * h  # closer, the extremum is within rounding of zero: a double root
    # (cos(phi - phi0) - cos(delta)) (2 + cos 3 phi): product-to-sum into the degree-4 basis
    coef = np.zeros((n, 9))
    a, b, c = np.cos(phi0), np.sin(phi0), -np.cos(delta)
    coef[:, 0] = 2 * c
    coef[:, 1], coef[:, 2] = 2 * a, 2 * b
    coef[:, 5] = c  # c cos 3phi
    # (a cos + b sin) cos 3phi = a/2 (cos 4 + cos 2) + b/2 (sin 4 - sin 2)
    coef[:, 3] += a / 2
    coef[:, 4] -= b / 2
    coef[:, 7] += a / 2
    coef[:, 8] += b / 2
    return coef, np.stack([phi0 - delta, phi0 + delta], axis=1)


@pytest.mark.parametrize("n", [40, 400])  # the plain loop and the trimmed one (all_roots' _FEW rows)
def test_two_roots_in_one_grid_cell_are_both_found(n: int) -> None:
    coef, want = _pairs(n, np.random.default_rng(n))
    rows, phi = all_roots(coef)
    assert np.array_equal(np.bincount(rows, minlength=n), np.full(n, 2))
    got = np.sort(phi.reshape(-1)[np.argsort(rows, kind="stable")].reshape(n, 2) % (2 * np.pi), axis=1)
    np.testing.assert_allclose(got, np.sort(want % (2 * np.pi), axis=1), rtol=0, atol=1e-12)


def test_without_the_pairs_a_grid_cell_s_two_roots_are_lost(monkeypatch) -> None:
    monkeypatch.setattr(roots, "_SPLIT_TOL", -1.0)
    coef, _ = _pairs(40, np.random.default_rng(1))
    rows, _ = all_roots(coef)
    assert len(rows) == 0


def _curve_points(st: Stance, count: int) -> tuple[Type3Curve, np.ndarray]:
    """The stance's type-3 curve and its points where the SOCP's support points have all three contacts sliding."""
    x = (st.positions - st.centroid) / st.scale
    s, t = st.tangents
    cur = Type3Curve(x, st.normals, s, t, st.mu, frame(x))
    solver = SupportSolver(st)
    phi = []
    for a in np.linspace(0, 2 * np.pi, count, endpoint=False):
        q = solver.query(np.array([math.cos(a), math.sin(a)]))
        if q.point is not None and all(v.value == "sliding" for v in q.states):
            f = q.forces
            phi.append([math.atan2(f[c] @ t[c], f[c] @ s[c]) for c in range(3)])
    if not phi:
        return cur, np.zeros((0, 3))
    on, ok = cur.project(np.array(phi))
    _, _, feasible = cur.forces(on)
    return cur, on[ok & feasible]


def _missed(cur: Type3Curve, points: np.ndarray) -> tuple[int, int]:
    """How many (point, angle) pairs :meth:`Type3Curve.sample_at` misses (the point, with that angle fixed), and points it misses with every angle."""
    pairs = whole = 0
    for p in points:
        missed = 0
        for a in range(3):
            values = [np.zeros(0), np.zeros(0), np.zeros(0)]
            values[a] = p[a:a + 1]
            got = cur.sample_at(values)
            off = np.abs((got - p + np.pi) % (2 * np.pi) - np.pi).max(axis=1) if len(got) else np.array([np.inf])
            missed += not off.min() < 1e-7
        pairs += missed
        whole += missed == 3
    return pairs, whole


def test_a_curve_point_is_found_with_one_of_its_angles_fixed(monkeypatch) -> None:
    # Random tame stances: the SOCP's all-sliding support points, projected onto the curve (Newton
    # on (3) and (7)), are curve points. Fixing one of their three angles, the sampling returns
    # them: for each point with at least one, for nearly every (point, angle) pair. (An angle nearly
    # constant along a stretch of the curve leaves its polynomial nearly zero over a range: the
    # other two angles find those points.) With the pairs of a grid cell left out, 15% of the pairs
    # are missed and some points with every angle.
    rng = np.random.default_rng(8)
    found = [_curve_points(random_tame(rng, 3), 96) for _ in range(12)]
    n = sum(len(p) for _, p in found)
    assert n > 300
    per_pair, per_point = zip(*(_missed(cur, p) for cur, p in found), strict=True)
    assert sum(per_point) == 0 and sum(per_pair) < 0.02 * 3 * n, (sum(per_point), sum(per_pair), n)
    monkeypatch.setattr(roots, "_SPLIT_TOL", -1.0)
    per_pair, per_point = zip(*(_missed(cur, p) for cur, p in found), strict=True)
    assert sum(per_point) > 0 and sum(per_pair) > 0.1 * 3 * n, (sum(per_point), sum(per_pair), n)


@pytest.mark.parametrize("case", ["two_roots_in_a_cell", "two_roots_in_a_cell_empty"])
def test_arcs_between_two_roots_of_a_cell_are_in_the_region(case: str, monkeypatch) -> None:
    # Random tame stances at the default tolerance. Seed 283 number 121: a type-3 arc 9 cm long
    # whose points were each one of two roots of a grid cell, for every angle fixed; the analytic
    # polygon lay 18.6 mm (95 tolerances) inside R~ (area 9.9% short) with a bound of 0.76
    # tolerances. Seed 249 number 797: the curve's only feasible points were such roots, and the
    # analytic region was empty where the SOCP's is bounded.
    data = json.loads((CASES / f"{case}.json").read_text())
    st = Stance.from_dict(data["stance"])
    tol = data["relative_tolerance"] * st.diameter
    socp = support_region(st, tolerance=tol)
    r = analytic_region(st, tolerance=tol)
    assert r.status == socp.status == "bounded"
    c = crosscheck(socp, r)
    assert c.agree and c.hausdorff <= c.allowed
    monkeypatch.setattr(roots, "_SPLIT_TOL", -1.0)
    blind = analytic_region(st, tolerance=tol)
    assert not crosscheck(socp, blind).agree
