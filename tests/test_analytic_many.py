"""The k > 3 analytic region's shortcuts: what they skip could not have changed the hull."""

from __future__ import annotations

import functools
import itertools

import numpy as np

import solver.analytic_many as many
from solver.analytic import analytic_region
from solver.analytic_roots import all_roots
from solver.polygon import support_difference
from solver.stance import Stance
from tests.test_analytic import random_tame


def _flat_stance(rng: np.random.Generator, k: int, steep: int | None = None) -> Stance:
    """A tame *k*-contact stance whose contacts are quasi-flat, but for contact ``steep``."""
    while True:
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        p = np.stack([np.cos(ang), np.sin(ang), rng.uniform(-0.2, 0.2, k)], 1) * rng.uniform(0.5, 1.0, (k, 1))
        mu = rng.uniform(0.3, 1.0, k)
        tilt = rng.uniform(0, 0.9, k) * np.arctan(mu)  # inside the cone: e in C_i
        if steep is not None:
            tilt[steep] = np.arctan(mu[steep]) + 0.3  # outside: not quasi-flat
        az = rng.uniform(0, 2 * np.pi, k)
        n = np.stack([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)], 1)
        st = Stance(p, n, mu)
        if st.tame:
            return st


def _triangle_gap(st: Stance, idx: list[int]) -> float:
    """Largest support-function gap between a triplet's own analytic region and its triangle, minus its bound."""
    sub = Stance(st.positions[idx], st.normals[idx], st.mu[idx])
    r = analytic_region(sub)
    assert r.status == "bounded"
    tri = st.positions[idx, :2]
    return max(support_difference(tri, r.polygon)[0], support_difference(r.polygon, tri)[0]) - r.hausdorff_bound


def test_three_quasi_flat_contacts_hold_their_whole_triangle() -> None:
    # The shortcut's premise: a tame triplet of quasi-flat contacts has its triangle as region (f_m = lambda_m e).
    rng = np.random.default_rng(5)
    for _ in range(4):
        st = _flat_stance(rng, 3)
        assert st.quasi_flat
        assert _triangle_gap(st, [0, 1, 2]) <= 1e-9 * st.scale
    # A planted violation: one steep contact cuts its corner off, and the same check sees it.
    st = _flat_stance(rng, 3, steep=2)
    assert not st.quasi_flat_contacts[2]
    assert _triangle_gap(st, [0, 1, 2]) > 1e-3 * st.scale


def test_flat_triplets_give_segments_only_and_the_same_region(monkeypatch) -> None:
    # Seeded k > 3 stances, some contacts quasi-flat: the region with the shortcut (no type-2/3
    # curves for flat triplets, the hull seeded by the flat points) is the one without it; the
    # shortcut wrongly applied to a steep contact (a planted violation) loses part of the region.
    import solver.analytic as analytic

    rng = np.random.default_rng(7)
    cases = [_flat_stance(rng, 5, steep=1), _flat_stance(rng, 6, steep=4), _flat_stance(rng, 4)]
    cases += [random_tame(rng, 5) for _ in range(2)]

    def region_with(st: Stance, flat: np.ndarray | None):
        monkeypatch.setattr(analytic, "many_pieces", functools.partial(many.many_pieces, flat=flat))
        return analytic_region(st)

    def distance(a, b) -> float:
        return max(support_difference(a.polygon, b.polygon)[0], support_difference(b.polygon, a.polygon)[0])

    for st in cases:
        fast, slow = region_with(st, None), region_with(st, np.zeros(st.k, bool))
        assert distance(fast, slow) <= fast.hausdorff_bound + slow.hausdorff_bound + 1e-12 * st.scale
        assert fast.converged == slow.converged
        assert len(fast.candidate_points) <= len(slow.candidate_points)
    assert len(region_with(cases[2], None).candidate_points) < len(region_with(cases[2], np.zeros(4, bool)).candidate_points)
    wrong = region_with(cases[0], np.ones(5, bool))
    right = region_with(cases[0], None)
    assert distance(wrong, right) > 100 * (wrong.hausdorff_bound + right.hausdorff_bound)


def test_double_roots_kept_and_spurious_extrema_dropped() -> None:
    # F = (cos phi - c)^2 (+ a small positive bump): a double root at arccos c, then none (a
    # minimum above zero); F = -(...) - bump: a maximum below zero. Only the true double roots come back.
    c = np.linspace(-0.8, 0.8, 8)  # no root on a grid node (c = 0 would put them at pi/2, 3 pi/2)
    base = np.zeros((len(c), 9))
    base[:, 0], base[:, 1], base[:, 3] = 0.5 + c**2, -2 * c, 0.5
    rows, phi = all_roots(base)
    assert np.array_equal(np.bincount(rows, minlength=len(c)), np.full(len(c), 2))
    np.testing.assert_allclose(np.cos(phi), c[rows], atol=1e-6)
    lifted = base.copy()
    lifted[:, 0] += 1e-3
    assert len(all_roots(lifted)[0]) == 0
    assert len(all_roots(-lifted)[0]) == 0
    assert np.array_equal(all_roots(-base)[0], rows)


def _outer(st: Stance, idx: list[int], mu_factor: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A triplet's outer polygon and its analytic region, in the stance's normalised frame."""
    from solver.analytic_curves import type1_candidates
    from solver.analytic_outer import outer_polygon, twist_lines
    from solver.analytic_pieces import frame

    x = (st.positions[idx] - st.centroid) / st.scale
    n, mu = st.normals[idx], st.mu[idx] * mu_factor
    s, t = st.tangents[0][idx], st.tangents[1][idx]
    tips = [(i, j, f) for c in type1_candidates(x, n, mu) for i, j in [[m for m in range(3) if c.states[m] != "lifted"]]
            for f in c.forces]
    poly = outer_polygon(x[:, :2], twist_lines(x, n, s, t, mu, frame(x)[2], tips))
    sub = analytic_region(Stance(st.positions[idx], st.normals[idx], st.mu[idx]))
    return poly, (sub.polygon - st.centroid[:2]) / st.scale if sub.status == "bounded" else np.zeros((0, 2))


def test_psi_bounds_the_cone_and_is_tight() -> None:
    from solver.analytic_outer import psi

    rng = np.random.default_rng(2)
    for _ in range(20):
        st = random_tame(rng, 3)
        x = (st.positions - st.centroid) / st.scale
        from solver.analytic_pieces import frame

        n_o = frame(x)[2]
        s, t = st.tangents
        z = rng.normal(size=(5, 3, 2))
        got = psi(z, st.normals, s, t, st.mu, n_o)
        phi = np.linspace(0, 2 * np.pi, 20001)
        u = (st.mu[:, None, None] * (np.cos(phi)[None, :, None] * s[:, None] + np.sin(phi)[None, :, None] * t[:, None])
             + st.normals[:, None])  # (3, phi, xyz) boundary rays
        ratio = np.einsum("cpk,mck->mcp", u[..., :2], z) / (u @ n_o)[None]
        best = ratio.max(axis=2)
        assert np.all(got >= best)  # an upper bound on every ray (what the outer polygon needs) ...
        assert np.all(got - best <= 1e-6 * (1 + np.abs(best)))  # ... and the maximum, to the grid's step


def test_a_triplets_region_lies_in_its_outer_polygon() -> None:
    from scipy.spatial import ConvexHull

    rng = np.random.default_rng(4)
    seen, tight = 0, 0
    for _ in range(6):
        st = random_tame(rng, 5)
        for idx in itertools.combinations(range(5), 3):
            sub = Stance(st.positions[list(idx)], st.normals[list(idx)], st.mu[list(idx)])
            if sub.base_plane is None or not sub.tame:
                continue
            poly, region = _outer(st, list(idx))
            if len(region) < 3:
                continue
            eq = ConvexHull(poly).equations
            bound = analytic_region(sub).hausdorff_bound / st.scale
            assert np.max(region @ eq[:, :2].T + eq[:, 2]) <= bound + 1e-12
            seen += 1
            tight += support_difference(poly, region)[0] < 0.05
    assert seen >= 20 and tight >= seen // 2  # mostly close to the region, not just the triangle
    # A planted violation: the outer polygon of cones 30% narrower no longer holds the region.
    caught = 0
    for idx in itertools.combinations(range(5), 3):
        sub = Stance(st.positions[list(idx)], st.normals[list(idx)], st.mu[list(idx)])
        if sub.base_plane is None or not sub.tame:
            continue
        poly, region = _outer(st, list(idx), mu_factor=0.7)
        if len(region) >= 3 and len(poly) >= 3:
            eq = ConvexHull(poly).equations
            caught += np.max(region @ eq[:, :2].T + eq[:, 2]) > 1e-6
    assert caught >= 1


def test_unsampled_curves_leave_the_region_unchanged(monkeypatch) -> None:
    # The region with every full triplet's curve sampled (reach -inf) is the pruned one, and the
    # pruning is at work: it samples fewer curves. (Sampling none at all is no longer a planted
    # error the region shows: the refinement walks an unsampled curve from its segments' ends.
    # The outer polygons the rule rests on are checked, with a planted violation, above.)
    rng = np.random.default_rng(11)
    seq = [random_tame(rng, int(rng.integers(3, 7))) for _ in range(14)]  # test_analytic's 40 stances, the first 14
    stances = [seq[i] for i in (3, 4, 8, 13)]  # k = 6, 6, 4, 5
    real = many.sample_many
    sampled = [0]

    def counting(curs, samples):
        sampled[0] += len(curs)
        return real(curs, samples)

    monkeypatch.setattr(many, "sample_many", counting)

    def regions(reach: float) -> tuple[list, int]:
        monkeypatch.setattr(many, "_REACH", reach)
        sampled[0] = 0
        return [analytic_region(st) for st in stances], sampled[0]

    (pruned, n_pruned), (every, n_every) = regions(1e-10), regions(-np.inf)
    for st, a, b in zip(stances, pruned, every, strict=True):
        d = max(support_difference(a.polygon, b.polygon)[0], support_difference(b.polygon, a.polygon)[0])
        assert d <= a.hausdorff_bound + b.hausdorff_bound + 1e-12 * st.scale
        assert a.converged == b.converged
    assert n_pruned < n_every


def test_type2_many_is_type2_candidates_triplet_by_triplet() -> None:
    from solver.analytic_curves import type2_candidates
    from solver.analytic_straight import type2_many

    rng = np.random.default_rng(1)
    seen = 0
    for _ in range(6):
        st = random_tame(rng, 6)
        idx = np.array(list(itertools.combinations(range(6), 3)))
        x = (st.positions[idx] - st.centroid) / st.scale
        n, mu, s, t = st.normals[idx], st.mu[idx], st.tangents[0][idx], st.tangents[1][idx]
        many_ = type2_many(x, n, s, t, mu, [100 * u for u in range(len(idx))])
        for u in range(len(idx)):
            one = type2_candidates(x[u], n[u], s[u], t[u], mu[u], 100 * u)
            assert [(c.curve, c.states) for c in one] == [(c.curve, c.states) for c in many_[u]]
            for a, b in zip(one, many_[u], strict=True):
                np.testing.assert_allclose(b.points, a.points, rtol=0, atol=1e-13)
                np.testing.assert_allclose(b.forces, a.forces, rtol=0, atol=1e-13)
                np.testing.assert_allclose(b.phi, a.phi, rtol=0, atol=1e-12)  # NaN where NaN
                seen += 1
    assert seen > 100


def _curve_outer(st: Stance, mu_factor: float = 1.0, samples: int = 96) -> tuple[np.ndarray, np.ndarray] | None:
    """A 3-contact stance's outer polygon from its twist lines and the twists tight at its curve points (normalised)."""
    from solver.analytic_curves import type1_candidates
    from solver.analytic_outer import clip_lines, curve_lines, twist_lines
    from solver.analytic_pieces import curve_of, frame

    x = (st.positions - st.centroid) / st.scale
    n, mu, (s, t) = st.normals, st.mu * mu_factor, st.tangents
    n_o = frame(x)[2]
    cur = curve_of(Stance(st.positions, st.normals, mu), (0, 1, 2))
    phi = cur.sample(samples)
    pts, _, keep, _, _ = cur.evaluate(phi, tangents=False)
    phi, pts = phi[keep], pts[keep]
    if len(pts) < 3:
        return None
    tips = [(i, j, f) for c in type1_candidates(x, n, mu) for i, j in [[m for m in range(3) if c.states[m] != "lifted"]]
            for f in c.forces]
    m = len(phi)
    lines = np.concatenate([twist_lines(x, n, s, t, mu, n_o, tips),
                            curve_lines(*(np.broadcast_to(a, (m, *a.shape)) for a in (x, n, s, t, mu, n_o)), phi)])
    got = clip_lines(x[:, :2], lines, pts.mean(axis=0))
    return None if got is None else (got[0], pts)


def test_twists_at_curve_points_hold_the_region_and_hug_it() -> None:
    # Every twist's half-plane holds the triplet's region (any twist: the module's proof), so the
    # triangle cut by the twists tight at its curve points holds it: checked against the SOCP
    # support function of the sub-stance, an independent computation. And they are its supporting
    # lines where the points are boundary points: the polygon is close. A planted violation: the
    # lines of cones 30% narrower cut into the true region.
    from solver.socp import SupportSolver

    rng = np.random.default_rng(8)
    dirs = np.stack([np.cos(a := np.linspace(0, 2 * np.pi, 48, endpoint=False)), np.sin(a)], axis=1)
    seen = caught = 0
    for _ in range(8):
        st = random_tame(rng, 3)
        got = _curve_outer(st)
        if got is None:
            continue
        poly, _ = got
        sol = SupportSolver(st)
        h = np.array([(sol.query(d).value - d @ st.centroid[:2]) / st.scale for d in dirs])
        outer = (poly @ dirs.T).max(axis=0)
        assert np.all(h <= outer + 1e-7), np.max(h - outer)
        assert np.max(outer - h) < 0.02  # close to the region, not just its triangle
        seen += 1
        narrow = _curve_outer(st, mu_factor=0.7)
        caught += narrow is not None and bool(np.any(h > (narrow[0] @ dirs.T).max(axis=0) + 1e-6))
    assert seen >= 6 and caught >= seen // 2


def test_clip_lines_is_the_outer_polygon() -> None:
    from solver.analytic_outer import clip_lines, outer_polygon

    rng = np.random.default_rng(3)
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.2, 0.9]])
    inside = tri.mean(axis=0)
    for _ in range(30):
        lines = rng.normal(size=(6, 3))
        lines = lines[lines.sum(axis=1) > 0.5]  # the centroid (lambda = 1/3 each) strictly inside every cut
        got = clip_lines(tri, lines, inside)
        assert got is not None
        want = outer_polygon(tri, lines)
        assert support_difference(got[0], want)[0] < 1e-12 and support_difference(want, got[0])[0] < 1e-12
        # each vertex lies on both of its lines (triangle edges first, then ``lines``)
        rows = np.vstack([np.eye(3), lines]) @ np.linalg.inv(np.vstack([tri.T, np.ones(3)]))
        values = np.einsum("vjk,vk->vj", rows[got[1]][..., :2], got[0]) + rows[got[1]][..., 2]
        assert np.all(np.abs(values) < 1e-9)
    assert clip_lines(tri, np.array([[-1.0, -1.0, -1.0]]), inside) is None  # nothing strictly inside


def test_distance_to_a_convex_polygon_is_euclidean() -> None:
    import shapely

    from solver.analytic_reach import _distance, _edges
    from solver.polygon import canonical_polygon

    rng = np.random.default_rng(12)
    for _ in range(20):
        poly = canonical_polygon(rng.normal(size=(int(rng.integers(3, 30)), 2)))
        q = rng.normal(scale=2.0, size=(200, 2))
        got = _distance(q, _edges(poly))
        shape = shapely.Polygon(poly)
        want = shapely.distance(shape.exterior, shapely.points(q))
        inside = shapely.contains_xy(shape, q[:, 0], q[:, 1])
        np.testing.assert_allclose(got[~inside], want[~inside], rtol=0, atol=1e-12)
        assert np.all(got[inside] <= 1e-12) and np.all(got[inside] >= -want[inside] - 1e-12)


def test_points_beyond_the_polygon_join_it(monkeypatch) -> None:
    # Seed 11 #21 of random_tame (k = 4): an arc of triplet (0, 1, 3) passes outside the ring,
    # between the samples of another triplet's curve. The triplet's outer polygon is refined
    # along that arc and the points found beyond the polygon join it: the region converges, and
    # its bound covers the hull of every tame triplet's region (by SOCP, 96 directions). Without
    # the second pass (the points not taken in), the bound says it stops short. The samples miss
    # the arc with the pairs of roots that share a grid cell left out (analytic_roots._SPLIT_TOL):
    # with them, they meet it and the first pass needs no second.
    import solver.analytic as analytic
    import solver.analytic_roots as roots
    from tests.test_analytic_convergence import _triplet_hull_excess

    monkeypatch.setattr(roots, "_SPLIT_TOL", -1.0)

    rng = np.random.default_rng(11)
    for _ in range(22):
        k = int(rng.integers(3, 7))
        st = random_tame(rng, k)
    assert st.k == 4
    dirs = np.stack([np.cos(a := np.linspace(0, 2 * np.pi, 96, endpoint=False)), np.sin(a)], axis=1)
    r = analytic_region(st)
    assert r.converged and r.hausdorff_bound <= r.tolerance
    assert _triplet_hull_excess(st, r, dirs) <= r.hausdorff_bound + 1e-7 * st.scale
    monkeypatch.setattr(analytic, "_REPASSES", 0)
    short = analytic_region(st)
    assert not short.converged and any("reaches" in w for w in short.warnings)
    assert _triplet_hull_excess(st, short, dirs) <= short.hausdorff_bound + 1e-7 * st.scale


def test_a_bridge_between_two_curves_converges_in_two_hulls(monkeypatch) -> None:
    # examples/uneven4.json: the hull bridges two triplets' type-3 curves (a bitangent). A sample
    # just past where the bridge touches a curve is a hull vertex with no supporting line (its
    # tangent cuts the bridge's other end): each round's points landed closer, but past it again
    # (six hulls). The hull after such a round drops those vertices, the neighbours' lines certify
    # the edge that skips them: two hulls. The bound still covers the hull of every tame triplet's
    # region (by SOCP, 96 directions); refusing the drop (the old rounds) costs hulls, not truth.
    # Those samples come with the pairs of roots that share a grid cell left out
    # (analytic_roots._SPLIT_TOL); with them the first round's points leave no such vertex.
    import json
    from pathlib import Path

    import solver.analytic as analytic
    import solver.analytic_roots as roots
    from solver.stance import Stance
    from tests.test_analytic_convergence import _triplet_hull_excess

    monkeypatch.setattr(roots, "_SPLIT_TOL", -1.0)

    st = Stance.from_dict(json.loads((Path(__file__).parents[1] / "examples" / "uneven4.json").read_text()))
    hulls: list[bool] = []
    real = analytic.hull_ring

    def counted(*args, **kwargs):
        hulls.append(bool(args[2] if len(args) > 2 else kwargs.get("prove", False)))
        return real(*args, **kwargs)

    monkeypatch.setattr(analytic, "hull_ring", counted)
    r = analytic_region(st)
    assert r.converged and r.hausdorff_bound <= r.tolerance
    assert hulls == [False, True]
    dirs = np.stack([np.cos(a := np.linspace(0, 2 * np.pi, 96, endpoint=False)), np.sin(a)], axis=1)
    assert _triplet_hull_excess(st, r, dirs) <= r.hausdorff_bound + 1e-7 * st.scale


def test_project_judges_the_residual_where_the_point_ends() -> None:
    # A guess a few 1e-4 rad off converges quadratically (steps ~1e-4, ~1e-8, < 1e-9: stop).
    # Type3Curve.project accepts a point exactly when (D, G) at the point it returns is at
    # rounding level, whichever step it stopped on; projected() keeps those and gives the guesses
    # whose steps ran out three more.
    from solver.analytic_pieces import curve_of
    from solver.analytic_refine import projected

    rng = np.random.default_rng(3)
    last_step = 0
    for _ in range(6):
        st = random_tame(rng, 3)
        cur = curve_of(st, (0, 1, 2))
        on = cur.sample(24)
        if not len(on):
            continue
        guesses = on + rng.normal(scale=3e-4, size=on.shape)
        phi, ok = cur.project(guesses)
        _, at_end = cur.project(phi, iterations=0)  # the residuals at the returned points themselves
        assert np.array_equal(ok, at_end)
        two, ok2 = cur.project(guesses, iterations=2)
        _, at_two = cur.project(two, iterations=0)
        assert np.array_equal(ok2, at_two)
        # Accepted after a third step while refused after two: judged on the residual before its
        # last step (as project once did), such a guess was refused.
        last_step += int(np.count_nonzero(ok & ~ok2))
        got = projected(cur, guesses)
        assert len(got) >= np.count_nonzero(ok)
        again, ok3 = cur.project(got)
        assert np.all(ok3) and np.allclose(again, got, atol=1e-9)  # on the curve: one more pass stays put
    assert last_step > 0  # the case arises
