"""Faces whose sticking contact stays as close to sliding as the state rule resolves (:data:`solver.crosscheck.RESOLVED`).

Each method measures, on each of its type-2 pieces, how far the sticking contact's force gets from
sliding along it (:func:`solver.face_mechanics.face_margins`, forces affine along a face). A face that
never gets farther than the rule resolves is labelled either way by forces that accurate, so the
cross-check does not judge it; every other face it judges as before.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import solver.crosscheck as xc
from solver import Stance, compute_region
from solver.contact_state import SLIDE_TOL, STICKING, cone_margins
from solver.face_mechanics import face_margins
from tests.test_analytic import random_tame

CASES = Path(__file__).parent / "cases"


def _case(name: str) -> tuple[Stance, float]:
    data = json.loads((CASES / f"{name}.json").read_text())
    st = Stance.from_dict(data["stance"])
    return st, data["relative_tolerance"] * st.diameter


def test_face_margins_closed_form():
    # Contact 0 (mu 0.5) goes from one edge of its cone, (0.5, 0, 1), to the opposite one: halfway
    # its force is (0, 0, 1), a margin of mu = 0.5 of itself; the ends have none.
    n, mu = np.array([[0, 0, 1.0]] * 3), np.full(3, 0.5)
    f = np.zeros((3, 3, 3))
    f[:, 1:] = [0.5, 0, 1]
    f[0, 0], f[1, 0], f[2, 0] = [0.5, 0, 1], [-0.5, 0, 1], [0.25, 0, 1]
    types = np.array([2, 2, 3], np.int8)
    states = np.array([[2, 1, 1], [2, 2, 1], [1, 1, 1]], np.int8)  # one sticking, two sticking, a curve
    m = face_margins(f, types, states, n, mu)
    assert m[0] == pytest.approx(0.5, abs=1e-12)
    assert np.isnan(m[1]) and np.isnan(m[2])
    # scaled forces (newtons instead of weights) have the same relative margins
    np.testing.assert_allclose(face_margins(700 * f, types, states, n, mu), m, rtol=1e-12)


def _rows(ring, points: np.ndarray) -> list[int]:
    return [int(np.flatnonzero(np.all(ring.points == q, axis=1))[0]) for q in points]


@pytest.mark.parametrize("seed", [3, 4])
def test_a_face_margin_is_that_of_forces_that_hold_the_body(seed):
    # Re-checked in numpy: midway along every type-2 edge of either method the mean of its ends'
    # forces balances the body at the mean of its ends and lies in the cones, and its sticking
    # contact's margin there is at most the piece's.
    rng = np.random.default_rng(seed)
    checked = 0
    for _ in range(30):
        st = random_tame(rng, 3)
        reg = compute_region(st)
        if reg.status != "bounded":
            continue
        w = st.weight
        for r in (reg.socp, reg.analytic):
            ring = r.ring
            for p in r.boundary:
                if p.type != 2:
                    continue
                stick = p.contact_states.index("sticking")
                rows = _rows(ring, p.points)
                assert math.isfinite(p.margin)
                for a, b in zip(rows[:-1], rows[1:], strict=True):
                    x = 0.5 * (ring.points[a] + ring.points[b])
                    f = 0.5 * (ring.forces[a] + ring.forces[b])  # (k, 3), newtons
                    np.testing.assert_allclose(f.sum(axis=0), [0, 0, w], atol=1e-6 * w)
                    torque = np.cross(st.positions, f).sum(axis=0)
                    np.testing.assert_allclose(torque, [w * x[1], -w * x[0], 0], atol=1e-6 * w * st.scale)
                    margin, _, norm = cone_margins(f[None], st.normals, st.mu)
                    assert np.all(margin[0] >= -1e-6 * w)
                    assert margin[0, stick] / norm[0, stick] <= p.margin + 1e-9
                    checked += 1
    assert checked > 50


def test_faces_left_unjudged_are_few():
    # The rule leaves out only faces at the state rule's resolution: a handful in a thousand faces
    # (were the margins lost, every face would be left out and this would fail).
    rng = np.random.default_rng(8)
    faces = unresolved = 0
    for _ in range(150):
        reg = compute_region(random_tame(rng, 3))
        if reg.status != "bounded":
            continue
        faces += sum(p.type == 2 for r in (reg.socp, reg.analytic) for p in r.boundary)
        unresolved += reg.crosscheck.unresolved_faces
    assert faces > 150
    assert unresolved <= 0.03 * faces


@pytest.mark.parametrize("case, method", [("weak_face_analytic", "analytic"), ("weak_face_socp", "socp")])
def test_a_face_at_the_resolution_is_not_judged(case, method, monkeypatch):
    # 243#657: the analytic region's face of 81 tolerances, whose sticking contact gets to 3.0e-4 of
    # its force from sliding; the SOCP's answer inside it, its direction 6e-6 rad off the face's
    # normal, reads that contact sliding by its cone multiplier. 270#15: an SOCP face of 37
    # tolerances (1.7e-4) where the analytic boundary is a curve. Judged, each is a disagreement.
    st, tol = _case(case)
    reg = compute_region(st, tolerance=tol)
    region = getattr(reg, method)
    weak = [p for p in region.boundary if p.type == 2 and p.margin < xc.RESOLVED]
    assert len(weak) == 1 and SLIDE_TOL < weak[0].margin < xc.RESOLVED
    assert all(p.margin >= xc.RESOLVED for r in (reg.socp, reg.analytic) for p in r.boundary
               if p.type == 2 and p is not weak[0])
    c = reg.crosscheck
    assert c.agree and c.labels_agree and c.unresolved_faces == 1
    assert c.to_dict()["unresolved_faces"] == 1
    monkeypatch.setattr(xc, "RESOLVED", 0.0)  # the rule planted out
    judged = xc.crosscheck(reg.socp, reg.analytic)
    assert not judged.agree and judged.unresolved_faces == 0
    assert any({m["type"], m["other"]} == {2, 3} for m in judged.label_mismatches)
    assert judged.labels_compared > c.labels_compared


def test_sticking_states_name_the_margin_s_contact():
    # the contact measured is the one the piece's states call sticking
    st, tol = _case("weak_face_analytic")
    reg = compute_region(st, tolerance=tol)
    ring = reg.analytic.ring
    m = face_margins(ring.forces, ring.edge_type, ring.edge_states, st.normals, st.mu)
    np.testing.assert_array_equal(np.isnan(m), ~((ring.edge_type == 2) & ((ring.edge_states == STICKING).sum(axis=1) == 1)))
    np.testing.assert_array_equal(m, ring.edge_margin)
