"""The analytic boundary (solver.analytic): closed forms, feasibility in numpy, and its own certificate."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from solver.analytic import FLOOR, analytic_region
from solver.analytic_type3 import Type3Curve
from solver.boundary import boundary_type
from solver.polygon import support, support_difference
from solver.refine import support_region
from solver.socp import SupportSolver
from solver.stance import Stance

ROOT = Path(__file__).parent.parent
PAPER = json.loads((ROOT / "examples" / "paper_stance.json").read_text())


def paper(mu: float) -> Stance:
    return Stance.from_dict({**PAPER, "mu": mu})


def random_tame(rng: np.random.Generator, k: int = 3) -> Stance:
    while True:
        size = 10 ** rng.uniform(-1, 1)
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        rad = size * rng.uniform(0.3, 1, k)
        p = np.stack([rad * np.cos(ang), rad * np.sin(ang), size * rng.uniform(-0.3, 0.3, k)], 1)
        p += rng.uniform(-5, 5, 3)
        tilt, az = np.radians(rng.uniform(0, 40, k)), rng.uniform(0, 2 * np.pi, k)
        n = np.stack([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)], 1)
        st = Stance(p, n, rng.uniform(0.1, 1.0, k), weight=rng.uniform(0.5, 50))
        if (k > 3 or st.base_plane is not None) and st.tame:
            return st


def check_forces(st: Stance, points: np.ndarray, forces: np.ndarray) -> None:
    """Pure numpy: sum f = (0,0,w), sum x x f = w (x_y, -x_x, 0), each f in its cone."""
    w = st.weight
    total = forces.sum(axis=1)
    np.testing.assert_allclose(total, np.broadcast_to([0, 0, w], total.shape), atol=1e-9 * w)
    tau = np.cross(st.positions[None], forces).sum(axis=1)
    want = w * np.stack([points[:, 1], -points[:, 0], np.zeros(len(points))], axis=1)
    np.testing.assert_allclose(tau, want, atol=1e-9 * w * max(1.0, np.abs(st.positions).max()))
    fn = np.einsum("nkj,kj->nk", forces, st.normals)
    ft = np.linalg.norm(forces - fn[..., None] * st.normals[None], axis=2)
    assert np.all(st.mu[None] * fn - ft >= -1e-9 * np.maximum(np.linalg.norm(forces, axis=2), 1e-12))


@pytest.mark.parametrize("mu", [0.26, 0.26 * (1 - 0.132), 0.26 * (1 + 0.132)])
def test_paper_experiment(mu: float) -> None:
    st = paper(mu)
    r = analytic_region(st)
    assert r.status == "bounded" and r.converged and r.hausdorff_bound <= r.tolerance
    assert {p.type for p in r.boundary} == {1, 2, 3}
    x1, x2 = st.positions[0, :2], st.positions[1, :2]
    t1 = [p for p in r.boundary if p.type == 1]
    assert any({tuple(np.round(p.points[0], 12)), tuple(np.round(p.points[-1], 12))}
               == {tuple(np.round(x1, 12)), tuple(np.round(x2, 12))} for p in t1), "edge x1-x2 must be one type-1 piece"
    tri = st.support_polygon  # Theorem 1: inside the support triangle
    d = np.stack([np.cos(np.linspace(0, 2 * np.pi, 720)), np.sin(np.linspace(0, 2 * np.pi, 720))], 1)
    assert np.all(support(r.polygon, d) <= support(tri, d) + 1e-12)
    e1, e2 = tri[1] - tri[0], tri[2] - tri[0]
    assert r.area < 0.95 * 0.5 * abs(e1[0] * e2[1] - e1[1] * e2[0])  # x3 is not quasi-flat


def test_fig2_trend_nested() -> None:
    regions = [analytic_region(paper(mu)) for mu in (0.5, 0.4, 0.3)]
    for big, small in zip(regions, regions[1:], strict=False):
        hi = support_difference(small.polygon, big.polygon)[0]  # max_d h_small - h_big
        assert hi <= big.hausdorff_bound + small.hausdorff_bound + 1e-12
        assert small.area < big.area - 1e-6


@pytest.mark.parametrize("offset", [(0, 0, 0), (1e3, -2e3, 40.0)])
def test_flat_ground_is_the_triangle(offset: tuple[float, float, float]) -> None:
    p = np.array([[0, 0, 0], [2.0, 0.3, 0], [0.7, 1.5, 0]]) + offset
    st = Stance(p, [[0, 0, 1]] * 3, 0.3)
    r = analytic_region(st)
    assert {q.type for q in r.boundary} == {1} and all(q.exact for q in r.boundary)
    assert support_difference(r.polygon, st.support_polygon)[0] <= 1e-9 * np.abs(p).max()
    assert abs(support_difference(r.polygon, st.support_polygon)[2]) <= 1e-9 * np.abs(p).max()
    assert r.hausdorff_bound <= 1e-9 * np.abs(p).max()


def test_type2_straight_and_feasible() -> None:
    rng = np.random.default_rng(7)
    seen = 0
    for _ in range(40):
        st = random_tame(rng)
        r = analytic_region(st)
        for piece in r.boundary:
            if piece.type != 2:
                continue
            seen += 1
            ends = [piece.points[0], piece.points[-1]]
            rows = [int(np.argmin(np.linalg.norm(r.candidate_points - e, axis=1))) for e in ends]
            f0, f1 = r.candidate_forces[rows[0]], r.candidate_forces[rows[1]]
            s = np.linspace(0, 1, 7)[:, None, None]
            forces = (1 - s) * f0 + s * f1  # forces are affine along the segment
            tau = np.cross(st.positions[None], forces).sum(axis=1)
            pts = np.stack([-tau[:, 1], tau[:, 0]], axis=1) / st.weight
            check_forces(st, pts, forces)
            d = ends[1] - ends[0]
            cross = d[0] * (pts[:, 1] - ends[0][1]) - d[1] * (pts[:, 0] - ends[0][0])
            assert np.all(np.abs(cross) <= 1e-12 * np.dot(d, d) + 1e-15)
    assert seen >= 5


def test_candidates_feasible_numpy() -> None:
    rng = np.random.default_rng(3)
    for st in [paper(0.26), paper(0.4)] + [random_tame(rng) for _ in range(30)]:
        r = analytic_region(st)
        if r.candidate_points.size:
            check_forces(st, r.candidate_points, r.candidate_forces)


def test_type3_normals_are_the_curve_normals() -> None:
    """Each type-3 vertex's normal is perpendicular to the chord to a nearby point of the same curve."""
    st = paper(0.3)
    x = (st.positions - st.centroid) / st.scale
    from solver.analytic_pieces import frame as _frame

    cur = Type3Curve(x, st.normals, *st.tangents, st.mu, _frame(x))
    phi = cur.sample(48)
    pts, _, keep = cur.forces(phi)
    phi, pts = phi[keep], pts[keep]
    tphi, dx = cur.tangents(phi)
    step = 1e-6 / np.linalg.norm(dx, axis=1)  # move the COM by about 1e-6 stance scales
    for sign in (1.0, -1.0):
        guess = phi + sign * step[:, None] * tphi
        near, ok = cur.project(guess)
        ok &= np.linalg.norm(near - guess, axis=1) < np.linalg.norm(step[:, None] * tphi, axis=1)  # same branch
        moved, _, feasible = cur.forces(near)
        ok &= feasible  # forces() zeroes the forces of infeasible points
        chord = moved[ok] - pts[ok]
        t = dx[ok] / np.linalg.norm(dx[ok], axis=1)[:, None]
        sine = np.abs(chord[:, 0] * t[:, 1] - chord[:, 1] * t[:, 0]) / np.linalg.norm(chord, axis=1)
        assert ok.sum() >= 10 and np.max(sine) < 1e-3  # first order in h: the tangent is right


def test_sign_convention_single_vertical_force() -> None:
    st = Stance([[0.3, -0.2, 0.1], [1.3, -0.2, 0.1], [0.3, 0.8, 0.1]], [[0, 0, 1]] * 3, 0.2, weight=3.0)
    r = analytic_region(st)
    assert np.min(np.linalg.norm(r.polygon - [0.3, -0.2], axis=1)) < 1e-12


def test_the_bound_is_a_certificate_against_a_dense_socp() -> None:
    """The analytic polygon is within its own bound of R~ (a dense SOCP region pins R~ to ~1e-7)."""
    rng = np.random.default_rng(2024)
    checked = 0
    for st in [paper(0.26), paper(0.5)] + [random_tame(rng) for _ in range(12)]:
        an = analytic_region(st)
        if an.status != "bounded":
            continue
        dense = support_region(st, tolerance=1e-7 * st.diameter)
        haus = max(support_difference(an.polygon, dense.polygon)[0], -support_difference(an.polygon, dense.polygon)[2])
        assert an.converged and an.hausdorff_bound <= an.tolerance
        assert haus <= an.hausdorff_bound + dense.hausdorff_bound + 1e-9 * st.scale, (st.to_dict(), haus)
        checked += 1
    assert checked >= 10


def test_exact_segments_are_faces_of_the_socp() -> None:
    """Along an exact type-1/2 piece's normal the SOCP touches it, with the same boundary type."""
    rng = np.random.default_rng(5)
    seen = 0
    for st in [paper(0.26)] + [random_tame(rng) for _ in range(20)]:
        r = analytic_region(st)
        solver = SupportSolver(st)
        for piece in r.boundary:
            a, b = piece.points[0], piece.points[-1]
            length = float(np.linalg.norm(b - a))
            if piece.type not in (1, 2) or length < 1e-3 * st.diameter:
                continue
            nrm = np.array([b[1] - a[1], a[0] - b[0]]) / length
            res = solver.query(nrm)
            assert abs(res.value - nrm @ a) <= 1e-6 * st.diameter, (st.to_dict(), piece)
            assert boundary_type(res.states) == piece.type, (st.to_dict(), piece, res.states)
            seen += 1
    assert seen >= 10


@pytest.mark.parametrize("tolerance", [1e-10, 1e-12, 1e-300])
def test_tolerance_below_the_floor_says_so(tolerance: float) -> None:
    # The floor here is 2 FLOOR scale = 1.9e-10 m: each of these tolerances lies below it.
    r = analytic_region(paper(0.26), tolerance=tolerance)
    assert r.status == "bounded" and not r.converged and r.warnings
    assert any(w in r.warnings[0] for w in ("below what this method can certify", "stopped at the budget"))
    assert f"the bound reached is {r.hausdorff_bound:.3g} m" in r.warnings[0]
    assert np.isfinite(r.hausdorff_bound) and r.hausdorff_bound < 1e-7


def test_a_tolerance_just_above_the_floor_is_reached() -> None:
    # 1e-9 m is five times the floor: the refinement reaches it within the point budget (its
    # projections kept once converged, analytic_refine.projected), and says so honestly.
    r = analytic_region(paper(0.26), tolerance=1e-9)
    assert r.status == "bounded" and r.converged and not r.warnings
    assert 2 * FLOOR * r.scale < r.hausdorff_bound <= 1e-9


def test_k4_inner_bound() -> None:
    rng = np.random.default_rng(11)
    for _ in range(5):
        st = random_tame(rng, k=4)
        r = analytic_region(st)
        assert r.inner_bound_only and r.status == "bounded"
        check_forces(st, r.candidate_points, r.candidate_forces)
        socp = support_region(st)  # an inner bound: no analytic point beyond the SOCP's outer polygon
        assert support_difference(r.polygon, socp.outer_polygon)[0] <= r.hausdorff_bound + 1e-9 * st.scale


def test_not_applicable() -> None:
    two = Stance([[0, 0, 0], [1, 0, 0]], [[0, 0, 1]] * 2, 0.5)
    assert analytic_region(two).to_dict() == {"status": "not_applicable", "reason": "needs at least 3 contacts (got 2)"}
    wild = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[1, 0, 0.05], [0, 1, 0.05], [-1, -1, 0.05]], 0.1)
    assert not wild.tame
    r = analytic_region(wild)
    assert r.status == "not_applicable" and "tame" in r.reason
    line = Stance([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 0, 1]] * 3, 0.5)
    assert analytic_region(line).status == "not_applicable"


def test_near_pairs_matches_dense() -> None:
    """The sort-based coincident-point search equals the dense distance test."""
    from solver.analytic_near import near_pairs as _near_pairs

    rng = np.random.default_rng(3)
    pts = rng.uniform(-1, 1, (200, 2))
    pts[100:140] = pts[:40] + rng.uniform(-6e-10, 6e-10, (40, 2))  # near-duplicates, some beyond eps
    pts[140:150, 0] = pts[0, 0]  # same x, different y
    verts = np.array(sorted(rng.choice(200, 60, replace=False)))
    eps = 1e-9
    d = pts[verts][:, None, :] - pts[None, :, :]
    want = set(zip(*np.nonzero(d[..., 0] ** 2 + d[..., 1] ** 2 <= eps * eps), strict=True))
    vi, ci = _near_pairs(pts, verts, eps)
    assert set(zip(vi.tolist(), ci.tolist(), strict=True)) == {(int(a), int(c)) for a, c in want}
    assert len(vi) == len(want)


def test_the_triplets_tameness_at_once_is_the_stances():
    # tame_triplets (one vectorised pass for a k > 3 stance) answers what Stance.tame does for each sub-stance.
    import itertools

    from solver.analytic_many import tame_triplets

    rng = np.random.default_rng(11)
    seen = set()
    for _ in range(60):
        k = int(rng.integers(4, 8))
        tilt, az = np.radians(rng.uniform(0, 60, k)), rng.uniform(0, 2 * np.pi, k)
        n = np.stack([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)], 1)
        p = np.column_stack([rng.uniform(-1, 1, (k, 2)), rng.uniform(-0.3, 0.3, k)])
        p[-1] = 0.5 * (p[0] + p[1])  # one collinear triplet
        st = Stance(p, n, rng.uniform(0.1, 1.0, k))
        trips = np.array(list(itertools.combinations(range(k), 3)))
        for t, got in zip(trips.tolist(), tame_triplets(st, trips).tolist(), strict=True):
            sub = Stance(st.positions[t], st.normals[t], st.mu[t])
            assert got == (sub.base_plane is not None and sub.tame), t
            seen.add(got)
    assert seen == {True, False}


def test_many_triplets_at_once_are_each_triplet_alone():
    # sample_many / evaluate_many (one vectorised pass over a k > 3 stance's triplets) give what
    # Type3Curve.sample / evaluate give curve by curve; with_tangents keeps every hull vertex.
    import itertools

    from solver.analytic_batch import evaluate_many, sample_many
    from solver.analytic_pieces import frame, triplet_pieces, with_tangents

    rng = np.random.default_rng(21)
    st = random_tame(rng, 6)
    curs = []
    for idx in itertools.combinations(range(st.k), 3):
        sel = list(idx)
        x = (st.positions[sel] - st.centroid) / st.scale
        curs.append(Type3Curve(x, st.normals[sel], st.tangents[0][sel], st.tangents[1][sel], st.mu[sel], frame(x)))
    phis = sample_many(curs, 12)
    for cur, phi, ev in zip(curs, phis, evaluate_many(curs, phis), strict=True):
        np.testing.assert_allclose(phi, cur.sample(12), rtol=0, atol=1e-12)
        for got, want in zip(ev, cur.evaluate(phi), strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    curves: list = []
    pieces = triplet_pieces(paper(0.3), (0, 1, 2), 24, 0, curves)
    kept = with_tangents(pieces, curves, 3)
    everything = np.concatenate([q.points for q in pieces])
    some = np.concatenate([q.points for q in kept])
    assert len(some) < len(everything)
    from scipy.spatial import ConvexHull

    hull_all, hull_kept = (p[ConvexHull(p).vertices] for p in (everything, some))  # CCW
    assert abs(support_difference(hull_all, hull_kept)[0]) <= 1e-12
    assert all(np.all(np.isfinite(q.normals)) for q in kept if q.kind == 3)


def test_trigonometric_roots_are_roots_even_on_the_grid() -> None:
    """Every root all_roots returns has a residual at rounding level, also where a root sits on a grid node.

    Newton once stopped short of roots on a grid node or at a bracket's end (an open bracket threw
    the converged step away for a bisection): cos 2 phi came back at 0.2510 pi, random rows with
    residuals up to 8e-2.
    """
    from solver.analytic_roots import all_roots

    def value(c: np.ndarray, phi: np.ndarray) -> np.ndarray:
        k = np.arange(1, 5)
        return np.asarray(c[:, 0] + (c[:, 1::2] * np.cos(phi[:, None] * k)).sum(1)
                          + (c[:, 2::2] * np.sin(phi[:, None] * k)).sum(1))

    rows, phi = all_roots(np.array([[0, 0, 0, 1.0, 0, 0, 0, 0, 0]]))
    np.testing.assert_allclose(np.sort(phi), np.pi * np.array([0.25, 0.75, 1.25, 1.75]), atol=1e-12)
    rng = np.random.default_rng(0)
    coef = rng.normal(size=(2000, 9))
    nodes = 2 * np.pi * rng.integers(0, 64, 2000) / 64
    coef[1000:, 0] -= value(coef[1000:], nodes[1000:])  # half of them with a root on a grid node
    rows, phi = all_roots(coef)
    assert len(rows) > 3000
    residual = np.abs(value(coef[rows], phi)) / np.abs(coef[rows]).max(axis=1)
    assert residual.max() < 1e-10


def test_random_stances_converge_with_finite_bounds() -> None:
    """40 seeded random tame stances (k = 3..6) reach the tolerance, and every bound is finite.

    11 of them once stopped short: a k = 3 stance at 25x the tolerance (a short feasible type-3
    arc between a type-2 end and a type-1 end that no parametrisation's coarse sampling met) and
    k > 3 stances with infinite bounds (hull vertices none of whose normals supports the hull,
    bridges between triplets whose tangency points lie on tight turns, tiny edges whose normals
    came in reverse order, type-1 corners where the curve leaves the segment).
    """
    rng = np.random.default_rng(11)
    short = []
    for i in range(40):
        k = int(rng.integers(3, 7))
        st = random_tame(rng, k)
        r = analytic_region(st)
        assert r.status == "bounded" and np.isfinite(r.hausdorff_bound), (i, r.warnings)
        assert r.inner_bound_only == (k > 3)
        check_forces(st, r.candidate_points, r.candidate_forces)
        if not r.converged:
            short.append(i)
            assert k > 3 and any("reaches" in w for w in r.warnings), (i, r.warnings)
    # #21 (k = 4) once stopped at 2.4 tolerances: one triplet's region reaches past the polygon,
    # between the samples of another triplet's curve. The bound covers every triplet's region, and
    # the curve points found out there join the polygon (solver.analytic_reach).
    assert short == [], short
