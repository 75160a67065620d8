"""The certified bounds hold against R~'s support function, on seeded random stances of 3 to 8 contacts.

For a convex region the Hausdorff distance to a polygon is the largest difference of the two support
functions. R~'s support function at a direction is one support query (one conic solve, with no
adaptive loop behind it), so at 720 fixed directions every polygon a region reports is checked:

* the SOCP polygon (inner) and the 3-contact analytic polygon within their bounds of R~, both ways;
* the SOCP outer polygon contains R~;
* the k > 3 triplet hull inside R~ (section VI makes it an inner bound only), and wherever it falls
  short by more than both bounds, the cross-check says ``agree: false``.

The same check on a polygon with one vertex moved outward by three tolerances must fail.
"""

import numpy as np
import pytest

from solver import Stance, compute_region
from solver.polygon import support
from solver.socp import SupportSolver
from tests.stances import random_stance

_M = 720
_DIRECTIONS = np.stack([np.cos(np.arange(_M) * 2 * np.pi / _M), np.sin(np.arange(_M) * 2 * np.pi / _M)], axis=1)
#: The reference queries' own accuracy (interior point: a few 1e-8 of the stance scale, measured <= 5e-8).
_REFERENCE = 1e-7


def _support_of_region(st: Stance) -> np.ndarray:
    solver = SupportSolver(st)
    return np.array([solver.query(d).value for d in _DIRECTIONS])


def _stances() -> list[dict]:
    """Seeded random tame stances whose boundary has a curved (type-3) piece: the bounds have work to do."""
    rng = np.random.default_rng(31)
    out = []
    for k in (3, 3, 3, 3, 4, 4, 5, 6, 8):
        while True:
            data = random_stance(rng, k=k, max_tilt_deg=float(rng.uniform(10, 40)), mu=(0.1, 0.6))
            if not Stance.from_dict(data).tame:
                continue
            reg = compute_region(data, method="socp")
            if reg.status == "bounded" and any(p.type == 3 for p in reg.socp.boundary):
                out.append(data)
                break
    return out


_CASES = _stances()


@pytest.mark.parametrize("index", range(len(_CASES)))
def test_every_reported_polygon_is_within_its_bound_of_the_region(index: int) -> None:
    data = _CASES[index]
    st = Stance.from_dict(data)
    reg = compute_region(data)
    if reg.status != "bounded":
        pytest.skip(f"status {reg.status}: no polygon to check (random stance {index})")
    h = _support_of_region(st)
    eps = _REFERENCE * st.scale
    s = reg.socp
    hp = support(s.polygon, _DIRECTIONS)
    assert s.converged and s.hausdorff_bound <= s.tolerance
    assert np.max(hp - h) <= eps  # inner: its points are feasible
    assert np.max(h - hp) <= s.hausdorff_bound + eps
    assert np.min(support(s.outer_polygon, _DIRECTIONS) - h) >= -eps
    a = reg.analytic
    ha = support(a.polygon, _DIRECTIONS)
    if st.k == 3:
        assert a.converged and np.max(np.abs(ha - h)) <= a.hausdorff_bound + eps
        assert reg.crosscheck.agree
    else:
        assert np.max(ha - h) <= a.hausdorff_bound + eps  # the triplet hull lies in R~
        if np.max(h - ha) > a.hausdorff_bound + s.hausdorff_bound + 2 * eps:
            assert not reg.crosscheck.agree  # section VI's claim fails here, and the answer says so


def test_the_check_sees_a_vertex_moved_by_three_tolerances() -> None:
    data = _CASES[0]
    st = Stance.from_dict(data)
    reg = compute_region(data, method="socp")
    h = _support_of_region(st)
    poly = np.array(reg.socp.polygon)
    centre = poly.mean(axis=0)
    out = (poly[0] - centre) / np.linalg.norm(poly[0] - centre)
    poly[0] += 3 * reg.socp.tolerance * out
    assert np.max(support(poly, _DIRECTIONS) - h) > reg.socp.hausdorff_bound + _REFERENCE * st.scale


def test_answers_that_lie_beyond_one_another_s_lines_widen_the_bound(monkeypatch) -> None:
    # A random tame stance (random_tame, seed 135 number 629) at 3e-7 of the diameter, whose region is
    # one contact's own point: the default solve along -y returned a point 7.3e-6 m to the side (its
    # forces in their cones to 4e-9), beyond the line of the query along +x, and the SOCP's segment
    # lay that far from R~ with a bound of 1.9e-6 m. The certificate reads consecutive lines only;
    # every point is now checked against every line (certified._inconsistency), and what is seen
    # off joins the bound, with a warning. R~'s support function here is from precise solves.
    import json
    from pathlib import Path

    import solver.certified as certified

    data = json.loads((Path(__file__).parent / "cases" / "scattered_point_answers.json").read_text())
    st = Stance.from_dict(data["stance"])
    tol = data["relative_tolerance"] * st.diameter
    solver = SupportSolver(st)
    dirs = _DIRECTIONS[::30]
    rows = [solver.precise_row(float(np.arctan2(d[1], d[0]))) for d in dirs]
    assert all(r is not None for r in rows)
    true_h = np.array([r[2] for r in rows])  # type: ignore[index]

    def off(region):  # the largest difference of the two support functions over the directions
        return float(np.max(np.abs(support(region.polygon, dirs) - true_h)))

    reg = compute_region(data["stance"], tolerance=tol, method="socp").socp
    assert reg is not None and not reg.converged
    assert any("beyond one another's supporting lines" in w for w in reg.warnings)
    assert off(reg) <= reg.hausdorff_bound
    monkeypatch.setattr(certified, "_inconsistency", lambda ring: 0.0)
    blind = compute_region(data["stance"], tolerance=tol, method="socp").socp
    assert blind is not None and off(blind) > 3 * blind.hausdorff_bound


def test_the_hull_s_support_function_finds_the_same_inconsistency_as_every_pair() -> None:
    # certified._inconsistency compares every point with every line up to _DENSE pairs, and past
    # that reads each line's point of largest value off the points' convex hull: the two agree,
    # a point planted beyond its neighbours' lines included.
    from solver.certified import _DENSE, BoundaryRing, _inconsistency

    rng = np.random.default_rng(12)
    for n, planted in ((600, 0.0), (600, 3e-3), (2000, 1e-6)):
        t = np.sort(rng.uniform(0, 2 * np.pi, n))
        radius, slope = 1.0 + 0.05 * np.cos(3 * t), -0.15 * np.sin(3 * t)  # a convex curve, r and dr/dt
        p = np.stack([radius * np.cos(t), radius * np.sin(t)], axis=1)
        tangent = np.stack([slope * np.cos(t) - radius * np.sin(t), slope * np.sin(t) + radius * np.cos(t)], axis=1)
        d = np.stack([tangent[:, 1], -tangent[:, 0]], axis=1) / np.hypot(tangent[:, 0], tangent[:, 1])[:, None]
        h = np.einsum("ij,ij->i", d, p) + rng.uniform(0, 1e-9, n)  # lines at their points, a little loose
        p[n // 3] += planted * d[n // 3 + 5]
        ring = BoundaryRing(p, d, h, np.zeros((n, 1, 3)), np.zeros((n, 1), np.int8), np.zeros(n, np.int8),
                            np.zeros((n, 1), np.int8), np.zeros(n, bool))
        every = max(float(np.max(p @ d.T - h)), 0.0)
        assert n * n > _DENSE
        assert abs(_inconsistency(ring) - every) <= 1e-12
        assert (every > 0.5 * planted) if planted else every < 1e-8
