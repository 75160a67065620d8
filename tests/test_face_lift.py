"""A face whose sliding contact lets go along it is split where its force crosses the lift level (:mod:`solver.face_lift`)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import solver.analytic_hull as hull_module
import solver.labelled_ring as labelled_module
from solver import Stance
from solver.analytic import analytic_region
from solver.contact_state import LIFT_TOL, LIFTED
from solver.crosscheck import crosscheck
from solver.face_lift import split_at_lift
from solver.refine import support_region

CASES = Path(__file__).parent / "cases"


def _case(name: str) -> tuple[Stance, float]:
    data = json.loads((CASES / f"{name}.json").read_text())
    st = Stance.from_dict(data["stance"])
    return st, data["relative_tolerance"] * st.diameter


def _junctions(region, st: Stance) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """Ring points inside an exact edge pair where a type-1 stretch meets a type-2 one on one line."""
    ring = region.ring
    n = len(ring)
    out = []
    for i in range(n):
        before, after = (i - 1) % n, i
        types = {int(ring.edge_type[before]), int(ring.edge_type[after])}
        if not (ring.edge_exact[before] and ring.edge_exact[after] and types == {1, 2}):
            continue
        a, b = ring.points[before] - ring.points[i], ring.points[(i + 1) % n] - ring.points[i]
        if abs(a[0] * b[1] - a[1] * b[0]) > 1e-9 * st.scale * np.hypot(*(a - b)) or a @ b >= 0:
            continue  # a corner between two pieces, not a split of one face
        lifted = np.flatnonzero(ring.edge_states[before if ring.edge_type[before] == 1 else after] == LIFTED)
        # the junction's supporting line is the face's: through it and through both ends
        for q in (before, i, (i + 1) % n):
            assert abs(ring.normals[i] @ ring.points[q] - ring.values[i]) <= 1e-7 * st.scale
        out.append((ring.points[i], ring.forces[i], int(lifted[0])))
    return out


def _check_forces(st: Stance, point: np.ndarray, forces: np.ndarray) -> None:
    """Pure numpy: the forces balance the body at the point, each in its cone to the solver's accuracy.

    A convex combination of two valid force systems is valid, to the accuracy of the two: 1e-7 of
    the weight, absolute (the contact near the lift level carries 1e-5 of it, so a relative test
    on its cone would ask more of the solver than it gives).
    """
    w = st.weight
    np.testing.assert_allclose(forces.sum(axis=0), [0, 0, w], atol=1e-9 * w)
    tau = np.cross(st.positions, forces).sum(axis=0)
    np.testing.assert_allclose(tau, w * np.array([point[1], -point[0], 0.0]),
                               atol=1e-9 * w * max(1.0, np.abs(st.positions).max()))
    fn = np.einsum("kj,kj->k", forces, st.normals)
    ft = np.linalg.norm(forces - fn[:, None] * st.normals, axis=1)
    assert np.all(st.mu * fn - ft >= -1e-7 * w)


@pytest.mark.parametrize("name", ["lift_level_face", "lift_level_face_long"])
def test_both_methods_split_the_face_where_its_contact_reaches_the_lift_level(name: str) -> None:
    # Random tame stances (seed 338 number 777, seed 273 number 102) at the default tolerance: a
    # type-2 face runs from a contact's own point, and its third contact's force grows from zero to
    # 1.4e-5 (4e-5) of the weight along it. Both methods labelled it whole, the SOCP from a face point
    # where that force read 7.8e-6 (lifted) 190 tolerances short of where it reaches 1e-5; the analytic
    # method from its ends (lifted at one only). Now each splits it where its own forces cross the level.
    st, tol = _case(name)
    socp, ana = support_region(st, tolerance=tol), analytic_region(st, tolerance=tol)
    js, ja = _junctions(socp, st), _junctions(ana, st)
    assert len(js) == len(ja) == 1
    (ps, fs, cs), (pa, fa, ca) = js[0], ja[0]
    assert cs == ca
    assert np.hypot(*(ps - pa)) < 3 * tol  # within the margin the cross-check leaves labels unjudged
    for point, forces, c in ((ps, fs, cs), (pa, fa, ca)):
        assert np.linalg.norm(forces[c]) == pytest.approx(LIFT_TOL * st.weight, rel=2e-6)
        _check_forces(st, point, forces)  # the interpolated forces hold the body there
    c = crosscheck(socp, ana)
    assert c.agree and c.labels_agree


@pytest.mark.parametrize("planted", ["socp", "analytic"])
def test_either_method_without_the_split_disagrees(planted: str, monkeypatch) -> None:
    st, tol = _case("lift_level_face")
    module = labelled_module if planted == "socp" else hull_module
    monkeypatch.setattr(module, "split_at_lift", lambda ring, level, shortest: (ring, np.zeros(0, np.intp)))
    c = crosscheck(support_region(st, tolerance=tol), analytic_region(st, tolerance=tol))
    assert not c.labels_agree and not c.agree
    assert any({m["type"], m["other"]} == {1, 2} for m in c.label_mismatches)


def test_a_force_low_at_both_ends_lifts_the_whole_face_and_short_stretches_stay_whole() -> None:
    f = np.zeros((2, 3, 3))
    f[:, 0] = [0, 0, 0.6]
    f[:, 1] = [0, 0, 0.4]
    f[0, 2], f[1, 2] = [0, 0, 2e-6], [0, 0, 9e-6]
    ring = (np.array([[0.0, 0], [1, 0]]), np.array([[0.0, -1], [0, -1]]), np.zeros(2), f,
            np.array([[2, 1, 0], [2, 1, 0]], np.int8), np.array([2, 0], np.int8),
            np.array([[2, 1, 1], [-1, -1, -1]], np.int8), np.array([True, False]))
    (p, _, _, _, _, et, es, _), _ = split_at_lift(ring, 1e-5, 1e-9)
    assert len(p) == 2 and et.tolist() == [1, 0] and es[0].tolist() == [2, 1, 0]
    f[1, 2] = [0, 0, 1.1e-5]  # crosses the level 0.1/0.11 of the way from the far end
    (p, _, _, _, _, et, _, _), _ = split_at_lift(ring, 1e-5, 1e-9)
    assert len(p) == 3 and et.tolist() == [1, 2, 0]
    assert p[1, 0] == pytest.approx((1e-5 - 2e-6) / (1.1e-5 - 2e-6), rel=1e-5)
    (p, _, _, _, _, et, _, _), _ = split_at_lift(ring, 1e-5, 0.2)  # nearer its end than shortest: no split
    assert len(p) == 2 and et.tolist() == [1, 0]
