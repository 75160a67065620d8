"""A hull vertex carries the rows at its point and the straight pieces' ends on its line (:mod:`solver.analytic_near`)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import solver.analytic_hull as hull_module
from solver import Stance
from solver.analytic import analytic_region
from solver.analytic_curves import type2_candidates
from solver.analytic_near import JOIN, near_pairs, vertex_rows
from solver.crosscheck import crosscheck
from solver.refine import support_region


def test_a_straight_end_joins_the_vertex_on_its_line_only() -> None:
    # A type-2 row at the origin on the line y = 0 (its normal (0, 1)); vertices along the line,
    # off it and too far; a type-3 row as near is not carried.
    eps = 1e-9
    pts = np.array([[0.0, 0.0], [5.0, 5.0], [0.5 * JOIN, 0.0], [0.5 * JOIN, 10 * eps], [2 * JOIN, 0.0], [0.0, 0.0]])
    normals = np.array([[0.0, 1.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0], [0.0, 1.0], [0.0, 1.0]])
    for straight in (2, 3):
        kind = np.array([straight, 3, 3, 3, 3, 3])
        for vertex, joins in ((2, straight == 2), (3, False), (4, False)):
            vi, ci = vertex_rows(pts, normals, kind, np.array([1, vertex]), eps)
            assert (0 in ci[vi == 1].tolist()) is joins, (straight, vertex)
            assert set(ci[vi == 1].tolist()) - {0} == {vertex}  # its own row, and no other
            assert np.all(np.diff(vi) >= 0)
    # at a vertex's own point every row is carried, as near_pairs finds them
    kind = np.array([2, 3, 3, 3, 3, 3])
    vi, ci = vertex_rows(pts, normals, kind, np.array([0, 1]), eps)
    assert list(zip(vi.tolist(), ci.tolist(), strict=True)) == list(zip(*near_pairs(pts, np.array([0, 1]), eps), strict=True))


def test_a_face_whose_end_a_curve_point_displaces_keeps_its_label(monkeypatch) -> None:
    # Random tame stance (seed 237 number 860) at the default tolerance: a type-2 face 11.5 mm long,
    # contact 2 rolling, between two stretches of one type-3 curve. The curve's point next to the
    # face's far end came 9e-9 stance scales beyond it along the face's line and took the hull
    # vertex; the hull edge along the face held the face's row at one end only and was labelled as
    # the curve (whose samples lie up to 1.7 um inside the face), against the SOCP's face.
    data = json.loads((Path(__file__).parent / "cases" / "face_end_past_a_curve_point.json").read_text())
    st = Stance.from_dict(data["stance"])
    tol = data["relative_tolerance"] * st.diameter
    x = (st.positions - st.centroid) / st.scale
    s, t = st.tangents
    short = [st.centroid[:2] + st.scale * c.points[[0, -1]] for c in type2_candidates(x, st.normals, s, t, st.mu)
             if c.states == ("sliding", "sliding", "sticking") and st.scale * np.hypot(*np.ptp(c.points, axis=0)) < 0.02]
    assert len(short) == 1
    face = short[0]
    assert 0.011 < np.hypot(*(face[1] - face[0])) < 0.012

    def on_face(region) -> bool:
        """Whether a type-2 piece of the region runs from one end of the face to the other."""
        for p in region.boundary:
            ends = np.asarray(p.points)[[0, -1]]
            if p.type == 2 and min(np.hypot(*(ends - face).T).max(), np.hypot(*(ends[::-1] - face).T).max()) < 1e-3 * tol:
                return True
        return False

    socp = support_region(st, tolerance=tol)
    r = analytic_region(st, tolerance=tol)
    assert on_face(r)
    assert crosscheck(socp, r).agree
    monkeypatch.setattr(hull_module, "vertex_rows", lambda pts, normals, kind, verts, eps: near_pairs(pts, verts, eps))
    blind = analytic_region(st, tolerance=tol)
    assert not on_face(blind)
    c = crosscheck(socp, blind)
    assert not c.labels_agree and not c.agree


def test_edges_between_curve_points_on_a_face_s_line_take_their_own_normals(monkeypatch) -> None:
    # Random tame stance (seed 312 number 998) at the default tolerance: a type-3 curve leaves a
    # type-2 face tangentially, and four curve points 3e-8 stance scales apart past the face's end
    # each carry the face's end row (on its line, within JOIN). The edges between them were taken
    # as along the face, whose normal supports none of their ends: no normal, an infinite bound.
    data = json.loads((Path(__file__).parent / "cases" / "tangent_face_end_edges.json").read_text())
    st = Stance.from_dict(data["stance"])
    tol = data["relative_tolerance"] * st.diameter
    r = analytic_region(st, tolerance=tol)
    assert r.status == "bounded" and r.converged and r.hausdorff_bound <= tol
    assert np.all(np.isfinite(r.ring.normals))
    c = crosscheck(support_region(st, tolerance=tol), r)
    assert c.agree and np.isfinite(c.allowed)
    monkeypatch.setattr(hull_module, "_on_piece", lambda sh_a, pair_ok, sa, sb: sh_a >= 0)
    blind = analytic_region(st, tolerance=tol)
    assert not blind.converged and not np.isfinite(blind.hausdorff_bound)
