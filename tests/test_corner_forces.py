"""Balancing forces blended from the corners of a certified polygon (solver.corner_forces), re-checked in numpy."""

from __future__ import annotations

import json

import numpy as np
import pytest

from solver import Stance, compute_region
from solver.contact_state import contact_states
from solver.corner_forces import CornerForces
from solver.socp import SupportSolver, SupportStatus
from tests.stances import CHIMNEY, PAPER, ROOT, check_certificate, random_stance


def _inside(poly: np.ndarray, rng: np.random.Generator, n: int) -> np.ndarray:
    """Random points inside a convex polygon (random convex combinations of its corners)."""
    lam = rng.dirichlet(np.full(len(poly), 0.3), size=n)
    return lam @ poly


def _stances() -> list[dict]:
    rng = np.random.default_rng(41)
    out = [{**PAPER, "weight": 700.0}, json.loads((ROOT / "examples" / "uneven6.json").read_text()), CHIMNEY]
    out += [random_stance(rng, k=int(rng.integers(3, 8))) for _ in range(12)]
    return out


@pytest.mark.parametrize("i", range(15))
def test_blended_forces_balance_inside_the_polygon(i):
    """Inside the polygon: forces in equilibrium at that COM and in the cones (numpy), states as contact_states says."""
    d = _stances()[i]
    reg = compute_region(d, method="socp", tolerance=2e-3)
    st = reg.stance
    table = CornerForces.of(reg.socp, st)
    assert table is not None, reg.status
    rng = np.random.default_rng(i)
    pts = np.vstack((_inside(reg.socp.polygon, rng, 40), reg.socp.polygon))  # corners too: the fan's edges
    for x, y in pts.tolist():
        held = table.at(x, y)
        assert held is not None, (x, y)
        forces, states = held
        check_certificate(st, [x, y], forces, tol=1e-6)
        assert states == [s.value for s in contact_states(forces / st.weight, st.normals, st.mu)]


def test_outside_the_polygon_there_is_no_blend():
    reg = compute_region(PAPER, method="socp")
    table = CornerForces.of(reg.socp, reg.stance)
    assert table is not None
    poly = reg.socp.polygon
    centre = poly.mean(axis=0)
    for p in poly[::5]:  # just beyond each of a few corners, along the ray from the centre
        q = centre + (p - centre) * (1 + 1e-6)
        assert table.at(*q.tolist()) is None
    assert table.at(0.3, 0.3) is None and table.at(-0.3, -0.3) is None


def test_blended_and_solved_answers_agree_on_holding():
    """Where the blend holds the body, the conic solve finds it feasible too (and the blend covers the polygon)."""
    reg = compute_region(PAPER, method="socp")
    st = reg.stance
    table = CornerForces.of(reg.socp, st)
    assert table is not None
    solver = SupportSolver(st, com=reg.socp.polygon.mean(axis=0))
    rng = np.random.default_rng(3)
    for x, y in _inside(reg.socp.polygon, rng, 30).tolist():
        assert table.at(x, y) is not None
        assert solver.hold(np.array([x, y])).status is SupportStatus.OPTIMAL


def test_a_planted_force_error_is_refused():
    """A corner whose forces do not balance (or leave a cone) makes the table refuse to exist."""
    reg = compute_region(PAPER, method="socp")
    st = reg.stance
    ring = reg.socp.ring
    assert CornerForces.of(reg.socp, st) is not None
    j = int(np.flatnonzero((ring.points == reg.socp.polygon[3]).all(axis=1))[0])
    for planted in ("balance", "cone"):
        f = ring.forces.copy()
        if planted == "balance":
            f[j, 0, 2] *= 1.001  # 0.1% more load on one contact: no longer in equilibrium
        else:  # an internal pull along the line of two contacts: equilibrium kept exactly, cones left
            e = st.positions[1] - st.positions[0]
            e *= 2.0 * st.weight / np.linalg.norm(e)
            f[j, 0] -= e
            f[j, 1] += e
        bad = type(ring)(ring.points, ring.normals, ring.values, f, ring.states, ring.edge_type,
                         ring.edge_states, ring.edge_exact)
        reg.socp.ring = bad
        try:
            assert CornerForces.of(reg.socp, st) is None, planted
        finally:
            reg.socp.ring = ring


def test_no_table_without_interior():
    st = Stance([[0, 0, 0], [1, 0, 0]], [[0, 0, 1]] * 2, 0.5)  # two contacts: a segment
    reg = compute_region(st, method="socp")
    assert reg.status == "degenerate" and CornerForces.of(reg.socp, st) is None


#: Found by bench/fuzz.py (seed 11, over HTTP): two contacts 1.7 km apart, mu = 1e-3. The region is a
#: sliver 3e-7 m wide, and the barycentric weights of its fan's triangles are rounding: the blend
#: held the body 1.4 m from the COM asked for, and /v1/equilibrium answered with those forces.
SLIVER = {"contacts": [{"position": [594.0172305944149, 705.5995608889089, 29.529888468991295], "normal": [0.0, 0.0, 0.001]},
                       {"position": [-100.09855568455272, -806.6269745455544, 651.3369653242386], "normal": [0.0, 0.0, 0.001]}],
          "mu": 0.001, "weight": 0.001}


@pytest.mark.parametrize("planted", [False, True])
def test_a_sliver_blend_holds_at_the_com_or_is_refused(planted, monkeypatch):
    import solver.corner_forces as cf

    reg = compute_region({**SLIVER, "tolerance": 4.4e-52}, method="socp")  # as the request had it
    st = reg.stance
    if planted:  # accept every blend: the check that refuses inaccurate weights is gone
        monkeypatch.setattr(cf, "CHECK_TOL", 1e300)
    table = CornerForces.of(reg.socp, st)
    assert table is not None
    rng = np.random.default_rng(5)
    pts = np.vstack((st.centroid[:2], _inside(reg.socp.polygon, rng, 40)))
    wrong = 0
    for x, y in pts.tolist():
        held = table.at(x, y)
        if held is not None:
            try:
                check_certificate(st, [x, y], held[0], tol=1e-6)
            except AssertionError:
                wrong += 1
    assert (wrong > 0) == planted, wrong
