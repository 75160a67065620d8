"""The SOCP region: closed forms, invariances, monotonicity, Theorem 1, certificates, statuses."""

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
from shapely.geometry import Point, Polygon

import solver.face_ends
from solver import Stance, compute_region, support_region
from solver.boundary import boundary_type
from solver.socp import LIFT_TOL, SLIDE_ABS, SLIDE_TOL, SupportSolver, SupportStatus
from tests.stances import FAR_WALLS, PAPER, check_certificate, missing_box_solver, random_stance


def poly(points):
    p = np.asarray(points, dtype=float)
    return Polygon(p) if len(p) >= 3 else shapely.geometry.LineString(p) if len(p) == 2 else Point(p[0])


def region(data, **kw):
    return compute_region(data, method="socp", **kw)


def flat_triangle(offset=(0.0, 0.0), height=0.0, mu=0.5):
    tri = np.array([[0.0, 0.0], [0.4, 0.05], [0.1, 0.3]]) + np.asarray(offset)
    return {"contacts": [{"position": [x, y, height], "normal": [0, 0, 1]} for x, y in tri], "mu": mu}, tri


# ---------------------------------------------------------------- closed forms
@pytest.mark.parametrize("offset, height", [((0, 0), 0.0), ((1000.0, -2500.0), 30.0), ((-3.2, 7.7), -1.5)])
def test_flat_ground_region_is_the_triangle(offset, height):
    data, tri = flat_triangle(offset, height)
    reg = region(data)
    assert reg.status == "bounded" and reg.dimension == 2
    got = poly(reg.polygon)
    truth = Polygon(tri)
    bound = reg.socp.hausdorff_bound
    assert shapely.hausdorff_distance(got, truth) <= bound + 1e-7
    assert got.area == pytest.approx(truth.area, rel=1e-6)
    # The reported vertices are the contacts, in canonical order from the smallest.
    np.testing.assert_allclose(reg.polygon, tri[[0, 1, 2]], atol=1e-6)
    # Only type 1 on flat ground: every edge is tipping about two contacts.
    types = {p["type"] for p in reg.to_dict()["socp"]["boundary"]}
    assert types == {1}


def test_com_mapping_sign_off_origin():
    # One vertical contact far from the origin: R~ is exactly its projection, not its mirror.
    reg = region({"contacts": [{"position": [3.0, -2.0, 1.0], "normal": [0, 0, 1]}]})
    assert reg.status == "degenerate" and reg.dimension == 0
    np.testing.assert_allclose(reg.polygon, [[3.0, -2.0]], atol=1e-7)
    r = SupportSolver(Stance.from_dict({"contacts": [{"position": [3.0, -2.0, 1.0], "normal": [0, 0, 1]}]})).query(
        np.array([1.0, 0.0])
    )
    np.testing.assert_allclose(r.forces, [[0, 0, 1.0]], atol=1e-7)


def test_two_contacts_give_the_segment():
    data = {"contacts": [{"position": [1, 1, 0], "normal": [0, 0, 1]}, {"position": [3, 2, 0.5], "normal": [0, 0, 1]}]}
    reg = region(data)
    assert reg.status == "degenerate" and reg.dimension == 1
    np.testing.assert_allclose(reg.polygon, [[1, 1], [3, 2]], atol=1e-6)


def test_corner_foot_two_normals_at_one_point():
    data = {"contacts": [{"position": [0.2, 0.1, 0], "normal": [1, 0, 1]}, {"position": [0.2, 0.1, 0], "normal": [-1, 0, 1]}],
            "mu": 0.05}
    reg = region(data)
    assert reg.status == "degenerate" and reg.dimension == 0
    np.testing.assert_allclose(reg.polygon, [[0.2, 0.1]], atol=1e-6)


def test_single_steep_contact_is_empty():
    reg = region({"contacts": [{"position": [0, 0, 0], "normal": [1, 0, 0.5]}], "mu": 0.3})
    assert reg.status == "empty" and reg.dimension is None
    out = reg.to_dict()
    assert out["socp"]["status"] == "empty" and "polygon" not in out["socp"]


def test_tame_stance_can_be_empty():
    # Every cone leans towards +x: no combination of the forces is vertical.
    data = {"contacts": [{"position": p, "normal": [1, 0, 0.3]} for p in ([0, 0, 0], [1, 0, 0], [0.5, 1, 0])], "mu": 0.1}
    assert Stance.from_dict(data).tame
    assert region(data).status == "empty"


def test_frictionless_flat_ground_is_still_the_triangle():
    data, tri = flat_triangle(mu=0.0)
    reg = region(data)
    assert reg.status == "bounded"
    assert shapely.hausdorff_distance(poly(reg.polygon), Polygon(tri)) <= reg.socp.hausdorff_bound + 1e-7
    for v in reg.to_dict()["socp"]["vertices"]:
        assert all(s in ("lifted", "sliding") for s in v["contact_states"])  # mu = 0: no sticking


def test_frictionless_tilted_contacts():
    # With mu = 0 each force is along its normal; the cvxpy model must agree on the answer.
    from solver.reference import support_reference

    data = {"contacts": [{"position": p, "normal": n} for p, n in
                         [([0, 0, 0], [0.1, 0, 1]), ([1, 0, 0], [-0.1, 0, 1]), ([0, 1, 0], [0, -0.1, 1])]], "mu": 0.0}
    st = Stance.from_dict(data)
    solver = SupportSolver(st)
    for th in np.linspace(0, 2 * np.pi, 7, endpoint=False):
        d = np.array([np.cos(th), np.sin(th)])
        a, b = solver.query(d), support_reference(st, d)
        assert a.status is SupportStatus.OPTIMAL and b["status"] == "optimal"
        assert a.value == pytest.approx(b["value"], abs=1e-6)


def chimney():
    return {"contacts": [
        {"position": [-0.5, -0.3, 0.0], "normal": [1, 0, 0]}, {"position": [-0.5, 0.3, 0.0], "normal": [1, 0, 0]},
        {"position": [0.5, -0.3, 0.4], "normal": [-1, 0, 0]}, {"position": [0.5, 0.3, 0.4], "normal": [-1, 0, 0]},
    ], "mu": 1.0}


def test_chimney_is_unbounded_with_recession_rays_and_clip_edges():
    reg = region(chimney())
    out = reg.to_dict()
    assert out["status"] == "unbounded" and reg.dimension == 2
    s = out["socp"]
    assert s["recession_directions"]
    xmin, ymin, xmax, ymax = s["clip_box"]
    st = Stance.from_dict(chimney())
    assert xmax - xmin == pytest.approx(20 * st.diameter)
    assert any(p["type"] == "clip" for p in s["boundary"])
    # A recession ray r is a certificate: from any feasible COM, COM + t r is feasible.
    base = np.asarray(s["vertices"][0]["point"])
    for r in s["recession_directions"][:3]:
        far = base + 5.0 * np.asarray(r)
        hold = SupportSolver(st, com=far).hold()
        assert hold.status is SupportStatus.OPTIMAL
        check_certificate(st, far, hold.forces)


@pytest.mark.parametrize("directions", [None, 64])
def test_a_region_wholly_outside_the_clip_box_is_clipped_not_missed(directions):
    # The box of 10 diameters round the contacts missed R~: every box query was infeasible, and the
    # empty ring crashed the loop (max of no gaps) or the JSON (IndexError), a 500 over HTTP.
    st = Stance.from_dict(FAR_WALLS)
    reg = region(FAR_WALLS, directions=directions)
    out = reg.to_dict()
    s = out["socp"]
    assert out["status"] == "unbounded" and reg.dimension == 2 and s["recession_directions"]
    assert len(s["polygon"]) >= 3 and not any("does not meet" in w for w in s.get("warnings", []))
    far = max(np.abs(np.asarray(s["polygon"]) - st.centroid[:2]).max(axis=1))
    assert far > 10 * st.diameter  # the region lies beyond the old box
    xmin, ymin, xmax, ymax = s["clip_box"]
    pts = np.asarray(s["polygon"])
    assert np.all((pts >= [xmin, ymin]) & (pts <= [xmax, ymax]))
    for v in s["vertices"]:
        check_certificate(st, v["point"], v["forces"])


def test_a_clip_box_that_misses_the_region_says_so(monkeypatch):
    import solver.refine as refine

    monkeypatch.setattr(refine, "SupportSolver", missing_box_solver())  # the box never meets R~
    reg = region(FAR_WALLS)
    s = reg.to_dict()["socp"]
    assert reg.status == "unbounded" and reg.dimension is None
    assert s["polygon"] == [] and s["vertices"] == [] and s["recession_directions"]
    assert any("does not meet the clip box" in w for w in s["warnings"])
    assert s["solves"] == 4 * (2 + refine.BOX_GROWTH)  # the first pass, then each box tried


#: A steep random stance (tests.stances.random_stance, seed 2) whose R~ is one point, shrunk to 1.6 mm
#: and moved 1.8 m off the origin.
POINT_REGION = {"contacts": [
    {"position": [-1.3043449137628325, -1.2566340603053798, -0.9382384827661673],
     "normal": [0.3201942835758212, -0.20917758617302698, 0.9239698903147182], "mu": 0.6695861050500159},
    {"position": [-1.3036001344621535, -1.256630916301032, -0.9383562815461183],
     "normal": [-0.08830886716365473, -0.3686787662243153, 0.9253526415997247], "mu": 0.30398887864183655},
    {"position": [-1.3042660410804148, -1.2549886844489058, -0.9385330114070304],
     "normal": [0.32636959362077994, -0.17012854485324294, 0.9298059833029281], "mu": 0.30555599003585354}]}


def test_a_point_region_off_the_origin_is_degenerate():
    # Four copies of one point, 7e-12 m apart, had an area of 4.4e-16 m^2 from the shoelace's rounding
    # at absolute coordinates: "bounded", dimension 2, where the same stance at the origin is a point.
    reg = region(POINT_REGION)
    assert reg.status == "degenerate" and reg.dimension == 0 and len(reg.polygon) == 1
    from solver.polygon import area

    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]]) * 1e-9 + [1000.0, -2000.0]
    assert area(square) == pytest.approx(1e-18, rel=1e-6)


def test_ceiling_contact_clamps_and_region_is_unbounded():
    data = {"contacts": [{"position": [0, 0, 0], "normal": [0, 0, 1]}, {"position": [1, 0, 0], "normal": [0, 0, 1]},
                         {"position": [0, 1, 0], "normal": [0, 0, 1]}, {"position": [0.3, 0.3, 1.0], "normal": [0, 0, -1]}],
            "mu": 0.5}
    reg = region(data)
    assert reg.status == "unbounded"


def test_thin_region_is_two_dimensional_not_degenerate():
    # Nearly collinear contacts: the decision comes from the region's width, not the layout.
    data = {"contacts": [{"position": p, "normal": [0, 0, 1]} for p in ([0, 0, 0], [1, 0, 0], [0.5, 2e-3, 0])], "mu": 0.5}
    reg = region(data)
    assert reg.status == "bounded" and reg.dimension == 2
    assert reg.socp.area == pytest.approx(1e-3, rel=1e-4)
    coarse = region(data, tolerance=1e-2)  # thinner than the tolerance: no interior at that resolution
    assert coarse.status == "degenerate" and coarse.dimension == 1


def test_a_degenerate_answer_is_within_its_bound_of_the_region():
    # The segment that stands for a thin region was the chord from one vertex to the farthest, and
    # the bound the polygon's: on this random stance (a 3.3 m by 15 mm sliver at a 33 mm tolerance)
    # the segment lay 15 mm from R~ with a bound of 0.14 mm. Now it is the centre line of the
    # narrowest strip and the bound grows by its exact distance from the polygon, for both methods.
    from solver.polygon import hausdorff
    from tests.test_analytic import random_tame

    rng = np.random.default_rng(23)
    for _ in range(130):
        st = random_tame(rng, 3)
    tol = 1e-2 * st.diameter
    reg = compute_region(st, tolerance=tol)
    tight = compute_region(st, tolerance=1e-7 * st.diameter, method="socp").socp
    for block in (reg.socp, reg.analytic):
        assert block.status == "degenerate" and len(block.polygon) == 2 and block.converged
        assert hausdorff(block.polygon, tight.polygon)[0] <= block.hausdorff_bound + tight.hausdorff_bound
    assert reg.crosscheck.agree
    thin = {"contacts": [{"position": p, "normal": [0, 0, 1]} for p in ([0, 0, 0], [1, 0, 0], [0.5, 2e-3, 0])],
            "mu": 0.5}
    coarse = region(thin, tolerance=1e-2).socp
    segment = np.array([[0.0, 1e-3], [1.0, 1e-3]])  # the triangle's centre line, 1 mm from its farthest points
    assert np.allclose(coarse.polygon, segment, atol=1e-6) and coarse.hausdorff_bound >= 1e-3


# ---------------------------------------------------------------- certificates
def test_every_vertex_force_is_a_certificate():
    rng = np.random.default_rng(7)
    for _ in range(15):
        data = random_stance(rng, k=int(rng.integers(3, 7)))
        reg = region(data)
        if reg.status in ("empty", "unbounded"):
            continue
        st = Stance.from_dict(data)
        for v in reg.to_dict()["socp"]["vertices"]:
            check_certificate(st, v["point"], v["forces"], tol=1e-6)


def test_paper_forces_and_states():
    reg = region(PAPER)
    st = Stance.from_dict(PAPER)
    out = reg.to_dict()
    for v in out["socp"]["vertices"]:
        check_certificate(st, v["point"], v["forces"])
        f = np.asarray(v["forces"])
        for state, fi, n, mu in zip(v["contact_states"], f, st.normals, st.mu, strict=False):
            fn = fi @ n
            ft = np.linalg.norm(fi - fn * n)
            if state == "lifted":
                assert np.linalg.norm(fi) <= LIFT_TOL
            elif state == "sliding":
                assert mu * fn - ft <= max(SLIDE_TOL * np.linalg.norm(fi), SLIDE_ABS)
            else:
                assert mu * fn - ft > max(SLIDE_TOL * np.linalg.norm(fi), SLIDE_ABS)
    types = {p["type"] for p in out["socp"]["boundary"]}
    assert {1, 2, 3} <= types
    assert reg.socp.hausdorff_bound <= 1e-4 * st.diameter


# ---------------------------------------------------------------- invariances
def _transform(data, angle, shift):
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    out = json.loads(json.dumps(data))
    for ct in out["contacts"]:
        ct["position"] = (rot @ np.asarray(ct["position"]) + np.asarray(shift)).tolist()
        ct["normal"] = (rot @ np.asarray(ct["normal"])).tolist()
    return out, rot[:2, :2], np.asarray(shift[:2])


@pytest.mark.parametrize("seed", range(6))
def test_translation_and_yaw_move_the_region_the_same_way(seed):
    rng = np.random.default_rng(100 + seed)
    data = random_stance(rng, k=3 + seed % 3, max_tilt_deg=30)
    base = region(data)
    if base.status != "bounded":
        pytest.skip(f"seed {seed} gives a {base.status} region; the invariance is tested on bounded ones")
    angle = rng.uniform(0, 2 * np.pi)
    shift = [rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-3, 3)]
    moved_data, rot2, t2 = _transform(data, angle, shift)
    moved = region(moved_data)
    assert moved.status == "bounded"
    expected = base.polygon @ rot2.T + t2
    tol = base.socp.hausdorff_bound + moved.socp.hausdorff_bound + 1e-6
    assert shapely.hausdorff_distance(poly(moved.polygon), poly(expected)) <= tol


# ---------------------------------------------------------------- monotonicity
@pytest.mark.parametrize("seed", range(8))
def test_larger_mu_never_shrinks_the_region(seed):
    rng = np.random.default_rng(200 + seed)
    data = random_stance(rng, k=3 + seed % 2, max_tilt_deg=35, mu=(0.1, 0.6))
    lo = region(data)
    i = int(rng.integers(len(data["contacts"])))
    data_hi = json.loads(json.dumps(data))
    data_hi["contacts"][i]["mu"] *= 1.5
    hi = region(data_hi)
    if lo.status == "empty":
        return
    assert hi.status != "empty"
    if lo.status == "bounded" and hi.status == "bounded":
        outer = Polygon(hi.socp.outer_polygon).buffer(1e-7)
        assert outer.contains(poly(lo.polygon))
        slack = lo.socp.hausdorff_bound * 4 * st_diameter(data) + 1e-7 * lo.socp.area
        assert hi.socp.area >= lo.socp.area - slack


def st_diameter(data):
    return Stance.from_dict(data).diameter


# ---------------------------------------------------------------- Theorem 1
def test_theorem_1_on_random_three_contact_stances():
    rng = np.random.default_rng(11)
    quasi_flat_checked = tame_checked = 0
    for _ in range(60):
        data = random_stance(rng, k=3, max_tilt_deg=45, mu=(0.1, 1.0))
        st = Stance.from_dict(data)
        reg = region(data)
        sp = Polygon(st.support_polygon)
        if st.quasi_flat:  # Pi inside R: each projected contact is within the bound of the inner polygon
            assert reg.status == "bounded"
            inner = Polygon(reg.polygon)
            for p in st.support_polygon:
                assert inner.distance(Point(p)) <= reg.socp.hausdorff_bound + 1e-7
            quasi_flat_checked += 1
        if st.tame and reg.status in ("bounded", "degenerate"):  # R inside Pi
            assert sp.buffer(1e-7).contains(poly(reg.polygon))
            tame_checked += 1
        if st.tame:
            assert reg.status != "unbounded"
    assert quasi_flat_checked >= 5 and tame_checked >= 20


def test_theorem_1_generalised_to_k_contacts():
    rng = np.random.default_rng(12)
    checked = 0
    for _ in range(60):
        data = random_stance(rng, k=int(rng.integers(4, 7)), max_tilt_deg=20)
        st = Stance.from_dict(data)
        if not st.tame:
            continue
        reg = region(data)
        assert reg.status in ("bounded", "empty", "degenerate")
        if reg.status != "empty":
            assert Polygon(st.support_polygon).buffer(1e-7).contains(poly(reg.polygon))
            checked += 1
    assert checked >= 10


# ---------------------------------------------------------------- certified bound
def test_adaptive_bound_is_certified_against_a_dense_sampling():
    reg = region(PAPER)
    dense = support_region(Stance.from_dict(PAPER), directions=2000)
    # The dense inner polygon is (almost) the true region: the adaptive one is within its bound.
    d = shapely.hausdorff_distance(poly(reg.polygon), poly(dense.polygon))
    assert d <= reg.socp.hausdorff_bound + dense.hausdorff_bound + 1e-9
    assert Polygon(reg.socp.outer_polygon).buffer(1e-7).contains(poly(dense.polygon))


def test_tolerance_option_is_respected():
    tight = region(PAPER, tolerance=1e-6)
    loose = region(PAPER, tolerance=1e-3)
    assert tight.socp.hausdorff_bound <= 1e-6 and loose.socp.hausdorff_bound <= 1e-3
    assert tight.socp.solves > loose.socp.solves


def test_fixed_directions_are_reproducible():
    a = region(PAPER, directions=48).to_dict()
    b = region(PAPER, directions=48).to_dict()
    for out in (a, b):
        out.pop("seconds")
        out["socp"].pop("seconds")
    assert a == b
    assert a["socp"]["solves"] == 48


def test_boundary_type_counts_for_many_contacts():
    from solver.socp import ContactState as C

    assert boundary_type([C.SLIDING] * 4) is None
    assert boundary_type([C.LIFTED, C.LIFTED, C.STICKING, C.SLIDING]) == 1
    assert boundary_type([C.LIFTED, C.SLIDING, C.SLIDING, C.SLIDING]) == 3


def test_dict_input_options_and_bad_options():
    from solver import StanceError

    reg = compute_region(dict(PAPER, method="socp", directions=12))
    assert reg.socp.solves == 12
    for bad in ({"method": "magic"}, {"tolerance": -1.0}, {"directions": 2}, {"directions": 2.5}):
        with pytest.raises(StanceError):
            compute_region(dict(PAPER, **bad))


# ---------------------------------------------------------------- properties (hypothesis)
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as hs  # noqa: E402


@settings(max_examples=15, deadline=None)
@given(dx=hs.floats(-1e3, 1e3), dy=hs.floats(-1e3, 1e3), dz=hs.floats(-10, 10), yaw=hs.floats(0, 2 * math.pi))
def test_paper_region_moves_with_the_stance(dx, dy, dz, yaw):
    base = region(PAPER)
    moved_data, rot2, t2 = _transform(PAPER, yaw, [dx, dy, dz])
    moved = region(moved_data)
    assert moved.status == "bounded"
    expected = base.polygon @ rot2.T + t2
    tol = base.socp.hausdorff_bound + moved.socp.hausdorff_bound + 1e-6
    assert shapely.hausdorff_distance(poly(moved.polygon), poly(expected)) <= tol
    assert moved.socp.area == pytest.approx(base.socp.area, rel=1e-3)


@settings(max_examples=10, deadline=None)
@given(mu=hs.floats(0.15, 0.6), factor=hs.floats(1.01, 2.0))
def test_paper_region_grows_with_mu(mu, factor):
    lo = region(dict(PAPER, mu=mu))
    hi = region(dict(PAPER, mu=mu * factor))
    assert Polygon(hi.socp.outer_polygon).buffer(1e-7).contains(poly(lo.polygon))


def test_nearly_parallel_supporting_lines_do_not_stall_refinement():
    # Found by a random sweep: solver noise divided by a tiny angle between two supporting lines
    # once made the gap look infinite and the loop spent its whole budget on one corner.
    from pathlib import Path

    data = json.loads((Path(__file__).parent / "cases" / "runaway_unbounded.json").read_text())
    reg = region(data)
    assert reg.status == "unbounded"
    assert reg.socp.converged and reg.socp.hausdorff_bound <= reg.socp.tolerance
    assert reg.socp.solves < 1000


def test_polygon_is_the_hull_of_the_support_points():
    # The reported polygon drops repeated and collinear support points, never a vertex: a
    # stance with collinear runs on two adjacent edges once lost a corner (and 90% of its area).
    from pathlib import Path

    from shapely.geometry import MultiPoint

    cases = [json.loads((Path(__file__).parent / "cases" / "collinear_runs.json").read_text())]
    rng = np.random.default_rng(21)
    cases += [random_stance(rng, k=int(rng.integers(3, 7)), max_tilt_deg=30) for _ in range(25)]
    checked = 0
    for data in cases:
        reg = region(data)
        if reg.status != "bounded":
            continue
        hull = MultiPoint(reg.socp.ring.points.tolist()).convex_hull
        assert Polygon(reg.polygon).area == pytest.approx(hull.area, rel=1e-6, abs=1e-15)
        assert shapely.hausdorff_distance(Polygon(reg.polygon), hull) <= 1e-6 * st_diameter(data)
        checked += 1
    assert checked >= 10


def test_a_query_budget_is_spent_on_the_widest_gaps():
    # A round that would overrun the budget is cut to the widest gaps, not dropped: the budget
    # is used to the last query and the bound is no worse than one round earlier.
    st = Stance.from_dict(PAPER)
    free = support_region(st, tolerance=1e-7)
    assert free.solves > 120
    for cap in (40, 80, 120):
        reg = support_region(st, tolerance=1e-7, max_solves=cap)
        assert reg.solves == cap and not reg.converged
        assert any(f"cap of {cap}" in w for w in reg.warnings)
        assert reg.hausdorff_bound >= free.hausdorff_bound
    bounds = [support_region(st, tolerance=1e-7, max_solves=cap).hausdorff_bound for cap in (40, 80, 120)]
    assert bounds[0] >= bounds[1] >= bounds[2]


def test_transitions_are_placed_to_a_few_tolerances():
    # Label settling places each change of contact states to within a few tolerances: no untyped
    # stretch of the paper stance's boundary (a transition) is longer than SETTLE_LENGTH tolerances.
    from solver.query_plan import SETTLE_LENGTH

    for mu in (0.26, 0.3, 0.4, 0.5):
        reg = region(dict(PAPER, mu=mu))
        tol = reg.socp.tolerance
        for piece in reg.socp.boundary:
            if piece.type is None:
                length = float(np.sum(np.hypot(*np.diff(piece.points, axis=0).T)))
                assert length <= SETTLE_LENGTH * tol, (mu, length / tol)


@pytest.mark.parametrize("mu", [0.26, 0.4])
def test_a_mirrored_stance_gives_the_mirrored_region_for_the_same_queries(mu):
    # x -> -x maps the region to its mirror image; the first directions are mirror-symmetric, so
    # the adaptive loop asks the mirrored questions (to within a threshold decision or two).
    data = dict(PAPER, mu=mu)
    flip = np.array([-1.0, 1.0, 1.0])
    mirror = dict(data, contacts=[{**c, "position": (np.array(c["position"]) * flip).tolist(),
                                   "normal": (np.array(c["normal"]) * flip).tolist()} for c in data["contacts"]])
    a, b = region(data).socp, region(mirror).socp
    assert abs(a.solves - b.solves) <= 2
    d = shapely.hausdorff_distance(poly(a.polygon * flip[:2]), poly(b.polygon))
    assert d <= a.hausdorff_bound + b.hausdorff_bound


def test_a_type2_face_ends_where_its_affine_sticking_force_reaches_the_cone():
    # On a type-2 face every force is affine in the position along it; the sticking contact's
    # force t(x) = (0.3 + 0.2 x, 0, 1) under mu = 0.5 reaches its cone at x = 1, between the curve
    # point C = (1.5, 0) and the face point F = (0, 0); G = (-2, 0) is the face's far point.
    from solver.face_mechanics import face_end

    normals, mu = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]), np.array([0.5, 0.5])

    def forces(x):
        return np.array([[0.3 + 0.2 * x, 0.0, 1.0], [0.0, 0.0, 0.0]])

    states = np.array([2, 0], np.int8)  # sticking, lifted
    x, f = face_end(np.zeros(2), np.array([-2.0, 0.0]), forces(0.0), forces(-2.0), np.array([1.5, 0.0]),
                    normals, mu, states)
    np.testing.assert_allclose(x, [1.0, 0.0], atol=1e-14)
    np.testing.assert_allclose(f, forces(1.0), atol=1e-14)
    # no root between F and C, or one beyond the reach of the two points: nothing placed
    assert face_end(np.zeros(2), np.array([-2.0, 0.0]), forces(0.0), forces(-2.0), np.array([0.5, 0.0]),
                    normals, mu, states) is None
    assert face_end(np.zeros(2), np.array([-0.2, 0.0]), forces(0.0), forces(-0.2), np.array([1.5, 0.0]),
                    normals, mu, states) is None


def test_a_smooth_junction_on_a_straight_stretch_of_curve_is_placed_from_the_face(monkeypatch):
    # A random tame stance (seed 101 of random_stance): the type-3 curve is straight to 1e-8 over
    # millimetres before it meets a type-2 face, so support queries put the junction 7 mm off; the
    # face's affine forces put it within a millimetre of the analytic one and the labels agree.
    import solver.labelled_ring as ring

    data = json.loads((Path(__file__).parent / "cases" / "smooth_junction.json").read_text())
    reg = compute_region(data)
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree, reg.crosscheck.to_dict()
    face = [p for p in reg.socp.boundary if p.type == 2]
    assert len(face) == 1
    # the placed junction is a ring point whose forces balance the body there, inside the cones
    st, r = reg.stance, reg.socp.ring
    i = int(np.argmin(np.linalg.norm(r.points - face[0].points[0], axis=1)))
    f, x = r.forces[i] / st.weight, r.points[i]
    np.testing.assert_allclose(f.sum(axis=0), [0, 0, 1], atol=1e-7)
    np.testing.assert_allclose(np.cross(st.positions, f).sum(axis=0), [x[1], -x[0], 0], atol=1e-7 * st.scale)
    fn = (f * st.normals).sum(axis=1)
    assert np.all(st.mu * fn - np.sqrt(np.maximum((f * f).sum(axis=1) - fn**2, 0)) >= -SLIDE_TOL)
    assert abs(float(r.normals[i] @ x) - r.values[i]) <= 1e-7 * st.scale  # on its supporting line
    monkeypatch.setattr(ring, "place_junctions", lambda arrays, *a: arrays)
    blind = compute_region(data)
    assert not blind.crosscheck.labels_agree


def test_a_face_with_one_support_point_ends_where_its_own_mechanics_say(monkeypatch):
    # A random tame stance (seed 22, draw 98 of ``bench/audit.py agree``) at 1e-6 of its diameter:
    # the SOCP's ring has one point F on a 16 mm type-2 face, and curve points beside it. Its
    # affine forces extrapolated through the curve point past the face's other end (not the face's
    # forces) put both junctions 0.7-0.9 mm short; the face's own equilibrium with F's sliding
    # directions puts them within 0.12 mm of the analytic ends (queries 1e-5 rad off the face's
    # normal land 0.05-0.1 mm beyond them, still converging), and the labels agree.
    import solver.junction as junction

    data = json.loads((Path(__file__).parent / "cases" / "one_face_point.json").read_text())
    tol = 1e-6 * Stance.from_dict(data).diameter

    def face_ends(reg):
        faces = [p for p in reg.socp.boundary if p.type == 2]
        assert len(faces) == 1
        (want,) = [p for p in reg.analytic.boundary if p.type == 2]
        return max(float(np.linalg.norm(faces[0].points[0] - want.points[0])),
                   float(np.linalg.norm(faces[0].points[-1] - want.points[-1])))

    reg = compute_region(data, tolerance=tol)
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree
    assert face_ends(reg) < 2e-4
    r, st = reg.socp.ring, reg.stance
    for end in [p for p in reg.socp.boundary if p.type == 2][0].points[[0, -1]]:
        i = int(np.argmin(np.linalg.norm(r.points - end, axis=1)))
        check_certificate(st, r.points[i], r.forces[i])  # the placed junction balances, inside the cones
    monkeypatch.setattr(junction, "face_model", lambda *a, **k: None)  # the old rule: through G only
    old = compute_region(data, tolerance=tol)
    assert not old.crosscheck.labels_agree and face_ends(old) > 5e-4


def test_face_points_past_a_flat_junction_give_way_to_the_junction_of_the_face(monkeypatch):
    # A random tame stance (seed 26, draw 296 of ``bench/audit.py agree``): past a type-2 face the
    # curve's radius of curvature is about 1 km. The face's last support point lies 7.9 mm past the
    # analytic junction with the face's states, its sticking contact 1.5e-4 of the weight inside its
    # cone (a point that near so flat a boundary has such forces, to the solver's accuracy), and
    # the junction extrapolated through it lay 11.5 mm past. The face's own equilibrium from the
    # point that answers the face's normal puts it 0.2 mm from the analytic one; the points between
    # give way to it.
    import solver.junction as junction

    data = json.loads((Path(__file__).parent / "cases" / "flat_junction.json").read_text())

    def end_error(reg):  # the SOCP's face end against the analytic one, along the face
        (want,) = [p for p in reg.analytic.boundary if p.type == 2]
        u = (want.points[-1] - want.points[0]) / np.linalg.norm(want.points[-1] - want.points[0])
        return max(abs(float((p.points[-1] - want.points[-1]) @ u)) for p in reg.socp.boundary
                   if p.type == 2 and p.contact_states == want.contact_states)

    reg = compute_region(data)
    tol = reg.socp.tolerance
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree, reg.crosscheck.to_dict()
    assert end_error(reg) < 0.5 * tol
    assert reg.socp.converged and reg.socp.hausdorff_bound <= tol
    r, st = reg.socp.ring, reg.stance
    (face,) = [p for p in reg.socp.boundary if p.type == 2]
    i = int(np.argmin(np.linalg.norm(r.points - face.points[-1], axis=1)))
    check_certificate(st, r.points[i], r.forces[i])  # the junction balances, inside the cones
    f = r.forces[i] / st.weight
    fn = (f * st.normals).sum(axis=1)
    margin = st.mu * fn - np.sqrt(np.maximum((f * f).sum(axis=1) - fn**2, 0))
    assert np.all(np.abs(margin) <= SLIDE_TOL)  # every contact slides there: the face's end
    turns = np.diff(np.unwrap(np.arctan2(r.normals[:, 1], r.normals[:, 0])))
    assert np.all(turns >= -1e-12)  # the ring's normals still turn one way round
    monkeypatch.setattr(junction, "_before", lambda *a, **k: None)  # through the face's last point
    old = compute_region(data)
    assert not old.crosscheck.labels_agree and end_error(old) > 10 * tol


def _face_end_errors(reg, states: tuple[str, ...] | None = None) -> tuple[float, float]:
    """How far the SOCP's type-2 pieces of the analytic face's states start and end from the analytic face's ends (m).

    Along the analytic face (the one of ``states`` when given), the nearest SOCP start and end.
    """
    (want,) = [p for p in reg.analytic.boundary if p.type == 2 and states in (None, p.contact_states)]
    u = (want.points[-1] - want.points[0]) / np.linalg.norm(want.points[-1] - want.points[0])
    got = [p for p in reg.socp.boundary if p.type == 2 and p.contact_states == want.contact_states]
    return (min(abs(float((p.points[0] - want.points[0]) @ u)) for p in got),
            min(abs(float((p.points[-1] - want.points[-1]) @ u)) for p in got))


def test_a_face_point_misread_beside_a_transition_gives_way_to_the_junction_of_the_face(monkeypatch):
    # A random tame stance (random_tame, seed 63 number 155) at the default tolerance: beside the
    # smooth junction of a 3.3 m type-2 face and a curve, the SOCP's first face point lies 12 mm
    # (22 tolerances) before the analytic junction, read with the face's states (its sticking
    # contact 6.9e-5 of the weight inside its cone, where Clarabel at 1e-12 finds every contact on
    # its cone), and its edge to the curve point is a transition, not exact. The face's model from
    # its deepest point puts it past the face's end: it gives way to the model's junction. The
    # face's other junction, placed from a point that stays, lands within a tolerance of the
    # analytic one too.
    import solver.junction as junction

    data = json.loads((Path(__file__).parent / "cases" / "misread_face_point.json").read_text())

    def end_errors(reg):  # both SOCP face ends against the analytic ones, along the face
        return _face_end_errors(reg, ("sliding", "sliding", "sticking"))

    reg = compute_region(data)
    tol = reg.socp.tolerance
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree, reg.crosscheck.to_dict()
    assert max(end_errors(reg)) < tol
    r, st = reg.socp.ring, reg.stance
    for p in [q for q in reg.socp.boundary if q.contact_states == ("sliding", "sliding", "sticking")]:
        for end in p.points[[0, -1]]:
            i = int(np.argmin(np.linalg.norm(r.points - end, axis=1)))
            check_certificate(st, r.points[i], r.forces[i])  # the junctions balance, inside the cones
    turns = np.diff(np.unwrap(np.arctan2(r.normals[:, 1], r.normals[:, 0])))
    assert np.all(turns >= -1e-12)  # the ring's normals still turn one way round
    monkeypatch.setattr(junction, "_misread", lambda *a, **k: [])  # no replacement beside a transition
    old = compute_region(data)
    assert not old.crosscheck.labels_agree and max(end_errors(old)) > 10 * tol


def test_a_curve_point_short_of_the_face_s_end_gives_way_to_the_junction_past_it(monkeypatch):
    # A random tame stance (random_tame, seed 66 number 128) at 1e-6 of the diameter: the SOCP's
    # first curve point after a 4.9 m type-2 face lies on the face's line 4.9 mm (390 tolerances)
    # short of the analytic junction, every force read sliding (the sticking one within the state
    # rule's resolution of its cone). Clarabel at 1e-13, 1e-7 rad past the face's normal, lands
    # 7 um past the analytic junction. The face's model from its face point has its root past that
    # curve point, 0.15 mm from the analytic junction: the junction goes there (junction._after),
    # and the curve point joins the face.
    import solver.junction as junction

    data = json.loads((Path(__file__).parent / "cases" / "curve_point_on_face.json").read_text())
    st = Stance.from_dict(data["stance"])
    tol = data["relative_tolerance"] * st.diameter

    def end_error(reg):  # the SOCP face's end against the analytic one's, along the face
        return _face_end_errors(reg)[1]

    reg = compute_region(data["stance"], tolerance=tol)
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree, reg.crosscheck.to_dict()
    assert end_error(reg) < 20 * tol
    assert reg.socp.hausdorff_bound <= tol
    r = reg.socp.ring
    (face,) = [q for q in reg.socp.boundary if q.type == 2]
    i = int(np.argmin(np.linalg.norm(r.points - face.points[-1], axis=1)))
    check_certificate(reg.stance, r.points[i], r.forces[i])  # the junction balances, inside the cones
    turns = np.diff(np.unwrap(np.arctan2(r.normals[:, 1], r.normals[:, 0])))
    assert np.all(turns >= -1e-12)  # the ring's normals still turn one way round
    monkeypatch.setattr(junction, "_after", lambda *a: None)
    old = compute_region(data["stance"], tolerance=tol)
    assert not old.crosscheck.labels_agree and end_error(old) > 300 * tol


def test_a_junction_at_a_fine_tolerance_is_placed_from_a_precise_face_point(monkeypatch):
    # A random tame stance (random_tame, seed 58 number 92) at 1e-6 of the diameter: the junction
    # of a type-2 face with a curve is the root of the face's model, built from the face's one
    # support point 0.28 m away. From that point's default-accuracy forces the root lay 0.6 mm
    # (600 tolerances) short of the analytic junction, and the SOCP labelled that stretch as the
    # curve. Below refine.PRECISE_BELOW the face's normal is asked again to Clarabel's tolerances of
    # 1e-11 (SupportSolver.precise_row), and the root lands within a few micrometres of it.
    import solver.refine as refine

    data = json.loads((Path(__file__).parent / "cases" / "precise_junction.json").read_text())
    st = Stance.from_dict(data["stance"])
    tol = data["relative_tolerance"] * st.diameter
    assert tol < refine.PRECISE_BELOW * st.scale

    def end_error(reg):  # the SOCP face's junction against the analytic one, along the face
        return _face_end_errors(reg, ("sliding", "sticking", "sliding"))[0]

    reg = compute_region(data["stance"], tolerance=tol)
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree, reg.crosscheck.to_dict()
    assert end_error(reg) < 20 * tol
    r = reg.socp.ring
    for q in [q for q in reg.socp.boundary if q.type == 2]:
        i = int(np.argmin(np.linalg.norm(r.points - q.points[0], axis=1)))
        check_certificate(reg.stance, r.points[i], r.forces[i])  # the junction balances, inside the cones
    monkeypatch.setattr(refine, "PRECISE_BELOW", 0.0)  # the model from the default answer,
    monkeypatch.setattr(refine, "SPREAD", math.inf)  # ... however uncertain its junction
    old = compute_region(data["stance"], tolerance=tol)
    assert not old.crosscheck.labels_agree and end_error(old) > 300 * tol


def _no_tilts(junction, monkeypatch):
    monkeypatch.setattr(solver.face_ends, "END_TILTS", ())


def _one_tilt(junction, monkeypatch):
    monkeypatch.setattr(solver.face_ends, "END_TILTS", (1e-8,))


def _default_before(junction, monkeypatch):
    beyond = junction._beyond

    def default_point(ring, *args):  # _before's model from the default face point, as it was
        return beyond(ring, *args[:-1], lambda at: (ring[0][at], ring[3][at], False))

    monkeypatch.setattr(junction, "_beyond", default_point)


def _no_precise_point(junction, monkeypatch):
    monkeypatch.setattr(solver.face_ends, "face_point", lambda ring, face, etol, precise: (ring[0][face], ring[3][face], False))


@pytest.mark.parametrize("case, plant, before", [
    # seed 124 number 69 at 1e-6 of the diameter: the precise answer along a 0.12 m face's normal
    # lands at the face's end (its sticking contact 3.6e-6 of the weight inside its cone, read
    # sliding), so it was not used, and the default answer's model put both ends 1.0 and 1.4 mm
    # (310 and 430 tolerances) inside the face. Tilted 1e-8 rad either way, the precise answers are
    # the face's two ends; the model starts from their mean.
    ("precise_face_ends", _no_tilts, 300),
    # seed 128 number 235 at 3e-5: along that face's normal, and 1e-8 rad either way, the precise
    # solves do not converge; at 1e-7 they do (the ends 100 tolerances off with the default model).
    ("precise_face_tilts", _one_tilt, 100),
    # seed 125 number 936 at 3e-7: the face's far points lie past its end; the model from its deepest
    # point that replaces them (junction._before) now starts from the precise face point too (its
    # junction was 0.29 mm, 1290 tolerances, off).
    ("precise_face_beyond", _default_before, 1000),
    # seed 128 number 694 at 3e-5: the face's far point G has the face's states, and the junction was
    # interpolated between two default answers, 12 tolerances off; a precise face point now comes first.
    ("precise_face_two_points", _no_precise_point, 10),
])
def test_a_face_s_junctions_at_fine_tolerances_come_from_precise_answers_at_its_ends(case, plant, before,
                                                                                       monkeypatch):
    # Random tame stances at fine tolerances (below refine.PRECISE_BELOW) whose SOCP face ends lay
    # far from the analytic ones, the labels disagreeing: each is planted back as it was.
    import solver.junction as junction
    import solver.refine as refine

    data = json.loads((Path(__file__).parent / "cases" / f"{case}.json").read_text())
    st = Stance.from_dict(data["stance"])
    tol = data["relative_tolerance"] * st.diameter
    assert tol < refine.PRECISE_BELOW * st.scale

    def worst(reg):  # the farthest SOCP face end from its analytic one, along the face, in tolerances
        return max(max(_face_end_errors(reg, q.contact_states)) for q in reg.analytic.boundary if q.type == 2) / tol

    reg = compute_region(data["stance"], tolerance=tol)
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree, reg.crosscheck.to_dict()
    assert worst(reg) < 10
    r = reg.socp.ring
    for q in [q for q in reg.socp.boundary if q.type == 2]:
        for end in q.points[[0, -1]]:
            i = int(np.argmin(np.linalg.norm(r.points - end, axis=1)))
            check_certificate(reg.stance, r.points[i], r.forces[i])  # the junctions balance, inside the cones
    plant(junction, monkeypatch)
    old = compute_region(data["stance"], tolerance=tol)
    assert not old.crosscheck.labels_agree and worst(old) > before


@pytest.mark.parametrize(("case", "off"), [("uncertain_junction_a", 6.8), ("uncertain_junction_b", 9.4)])
def test_at_the_default_tolerance_an_uncertain_junction_comes_from_precise_answers(case, off, monkeypatch):
    # Random tame stances at the default tolerance (seed 246 number 129, seed 249 number 306), above
    # refine.PRECISE_BELOW: a smooth type-2/type-3 junction placed from a face point's default
    # answer, whose root moves by 4 and 8 tolerances for a force error of 1e-4 of the sticking force
    # (face_mechanics.end_spread), lay 6.8 and 9.5 tolerances from the analytic junction, and the
    # labels disagreed. Where that spread passes refine.SPREAD tolerances the face's ends are asked
    # precisely, as below PRECISE_BELOW for every face: the junction lands within a tolerance.
    import solver.refine as refine

    data = json.loads((Path(__file__).parent / "cases" / f"{case}.json").read_text())
    st = Stance.from_dict(data["stance"])
    tol = data["relative_tolerance"] * st.diameter
    assert tol >= refine.PRECISE_BELOW * st.scale

    def ends(reg) -> list[float]:  # each analytic face's two ends: the SOCP's distance along it, in tolerances
        return [e / tol for q in reg.analytic.boundary if q.type == 2 for e in _face_end_errors(reg, q.contact_states)]

    reg = compute_region(data["stance"], tolerance=tol)
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree, reg.crosscheck.to_dict()
    monkeypatch.setattr(refine, "SPREAD", math.inf)
    old = compute_region(data["stance"], tolerance=tol)
    assert not old.crosscheck.labels_agree
    moved = [(a, b) for a, b in zip(ends(old), ends(reg), strict=True) if abs(a - b) > 1e-3]
    assert len(moved) == 1 and moved[0][0] > off and moved[0][1] < 1, moved


def test_a_junction_on_a_micrometre_stance_high_above_the_origin_balances_in_the_stance_s_frame(monkeypatch):
    # Found by bench/fuzz.py (seed 81): 16 quasi-flat contacts within 1 um of (1, 1, 1) m, weight
    # 1e-3 N. A face's junction, interpolated on it, balanced the body to 1e-7 of the metre-sized
    # arms that the contacts' height above the origin gives, and only to 1.5e-5 of the stance's own
    # size: its vertex failed the certificate in the stance's frame. Junctions now balance about
    # the COM's vertical line at the contacts' mean height (face_mechanics.balances), and that one is
    # not placed.
    import solver.junction as junction
    from tests.contract import check_vertices

    data = json.loads((Path(__file__).parent / "cases" / "micro_high_stance.json").read_text())
    st = Stance.from_dict({k: data[k] for k in ("contacts", "mu", "weight")})
    region = compute_region(data).to_dict()
    assert region["status"] == "bounded"
    assert check_vertices(st, region) > 0
    monkeypatch.setattr(junction, "balances", lambda *a: True)
    with pytest.raises(AssertionError, match="moment balance"):
        check_vertices(st, compute_region(data).to_dict())


def test_an_edge_between_two_contacts_own_points_is_their_tipping_segment(monkeypatch):
    # A random tame stance (random_tame, seed 57 number 57), three quasi-flat contacts: the region's
    # edge from contact 1's own point (it holds the body alone) to contact 2's is held by
    # lambda e at 1 and (1 - lambda) e at 2, contact 0 lifted (type 1, the analytic label), and
    # also by the forces the solver returned at its face point (contact 0 carrying 7e-5 of the
    # weight, contact 1 sliding: type 2). The SOCP labels such a run as the tipping segment.
    import solver.labelled_ring as labelled_ring

    data = json.loads((Path(__file__).parent / "cases" / "tipping_between_own_points.json").read_text())
    reg = compute_region(data)
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree, reg.crosscheck.to_dict()
    st, ring = reg.stance, reg.socp.ring
    own = {int(np.flatnonzero(row != 0)[0]): i for i, row in enumerate(ring.states) if np.count_nonzero(row) == 1}
    a, b = own[1], own[2]  # contacts 1 and 2's own points
    assert all(ring.edge_type[q % len(ring.points)] == 1 for q in range(a, b if b > a else b + len(ring.points)))
    e = np.array([0.0, 0.0, st.weight])
    for lam in (0.25, 0.5, 0.75):  # the tipping forces hold every COM between the two own points
        com = lam * ring.points[a] + (1 - lam) * ring.points[b]
        check_certificate(st, com, np.array([0 * e, lam * e, (1 - lam) * e]))
    monkeypatch.setattr(labelled_ring, "_tipping_runs", lambda *a: None)
    assert not compute_region(data).crosscheck.labels_agree


def test_a_straight_piece_stays_one_piece_across_a_short_edge_off_its_line_by_rounding():
    from solver.boundary_pieces import _collinear

    eps = 1e-7
    run = [(0.0, 0.0), (3e-5, 0.0)]  # a 30 um edge, then 7 mm on: the joint off the line by 1e-10
    assert _collinear(run, ((3e-5, 0.0), (7e-3, 7e-3 * 1e-10 / 3e-5)), eps)
    assert not _collinear(run, ((3e-5, 0.0), (7e-3, 1e-5)), eps)  # a corner between two faces
    assert _collinear([(0.0, 0.0), (1.0, 0.0)], ((1.0, 0.0), (2.0, 1e-7)), eps)


def _walk_polygon(p: np.ndarray, eps: float) -> np.ndarray:
    """ring_polygon as the plain stack walk over every point (the reference of its whole-array path)."""
    from solver import polygon_ring as polygon

    pts = p.tolist()
    seq = pts + pts[:2]
    ring, slack = polygon._walk(seq, eps)
    while ring and (ring[-1] is seq[-2] or ring[-1] is seq[-1]):  # the wrap-around's copies
        ring.pop()
        slack.pop()
    for i in range(1, len(ring)):
        if (ring[i][0] - ring[0][0]) ** 2 + (ring[i][1] - ring[0][1]) ** 2 <= eps * eps:
            ring, slack = ring[:i], slack[:i]
            break
    while len(ring) >= 3 and max(slack[0], slack[1]) + polygon._drop(ring[-1], ring[0], ring[1], eps) <= eps:
        ring, slack = ring[1:], slack[1:]
    return polygon.start_lexicographic(np.array(ring), eps) if len(ring) >= 3 else polygon.canonical_polygon(p)


def test_ring_polygon_does_not_fold_where_the_first_point_repeats_the_last_corner() -> None:
    # Found on a random 6-contact stance: support points at one corner from two directions a
    # quarter turn apart, 2e-7 apart (interior-point noise along a nearly straight face), the
    # first of them within eps of the segment from the last corner to the second point. The
    # wrap-around's copy of the first point was popped, the ring was not cut, and the copy of the
    # second point came back after the last corner: the polygon folded back on itself.
    from solver.polygon_ring import ring_polygon

    first = [1 + 5e-8, 2e-7]  # the corner (1, 0) again, seen from direction 0
    square = ring_polygon(np.array([first, [1, 0.5], [1, 1], [0, 1], [0, 0], [1, 0]]), 1e-7)
    assert square.tolist() == [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
    rng = np.random.default_rng(3)
    for _ in range(300):  # random convex rings, the first point a noisy repeat of the last
        k = int(rng.integers(3, 12))
        z = np.exp(1j * np.sort(rng.uniform(0, 2 * np.pi, k)))
        mid = z[0] + rng.uniform(0.2, 0.8) * (z[1] - z[0])  # a point on the first edge
        eps = 10 ** rng.uniform(-9, -6)
        noisy = z[0] + eps * rng.uniform(1.0, 2.0) * np.exp(1j * rng.uniform(0, 2 * np.pi))
        ring = np.concatenate(([noisy, mid], z[1:], z[:1]))
        got = ring_polygon(np.stack([ring.real, ring.imag], axis=1), eps)
        e = np.diff(np.concatenate((got, got[:1])), axis=0)
        turn = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
        longer = np.maximum(np.hypot(e[:, 0], e[:, 1]), np.roll(np.hypot(e[:, 0], e[:, 1]), -1))
        assert np.all(turn >= -4 * eps * longer), (ring.tolist(), eps)  # no fold, only noise within eps


def test_ring_polygon_lies_within_eps_of_every_point_it_drops() -> None:
    # The bound adds eps for the points the polygon drops. A chain of drops, each within eps of the
    # segment from the last corner to the next point, carried earlier points up to 2.5 eps away on
    # random SOCP rings (a corner seen from several directions, its points spread by noise);
    # here dense noisy rings, whose chains are long.
    from solver.polygon_ring import ring_polygon

    rng = np.random.default_rng(13)
    worst = 0.0
    for _ in range(200):
        k = int(rng.integers(3, 8))
        v = np.exp(1j * np.sort(rng.uniform(0, 2 * np.pi, k)))
        eps = 10 ** rng.uniform(-9, -6)
        z = []
        for i in range(k):  # many points along each edge and at each corner, each within eps of its place
            a, b = v[i], v[(i + 1) % k]
            z += list(a + np.sort(rng.uniform(0, 1, int(rng.integers(0, 30)))) * (b - a))
            z += [b] * int(rng.integers(1, 6))
        z = np.array(z) + eps * rng.uniform(0, 1, len(z)) * np.exp(2j * np.pi * rng.uniform(size=len(z)))
        poly = Polygon(ring_polygon(np.stack((z.real, z.imag), axis=1), eps))
        worst = max(worst, max(poly.distance(Point(p.real, p.imag)) for p in z) / eps)
    assert worst <= 1.0 + 1e-6, worst


def test_ring_polygon_keeps_the_corners_of_the_stack_walk(monkeypatch: pytest.MonkeyPatch) -> None:
    # Convex rings with points on the edges (runs of them), exact and near repeats and rounding
    # noise near eps: the whole-array path (here for rings of any length) must give the walk's
    # corners to the last bit.
    from solver import polygon_ring as polygon
    from solver.polygon_ring import ring_polygon

    monkeypatch.setattr(polygon, "_WHOLE", 3)

    rng = np.random.default_rng(8)
    for _ in range(400):
        k = int(rng.integers(3, 10))
        v = np.exp(1j * np.sort(rng.uniform(0, 2 * np.pi, k)))
        pts = []
        for i in range(k):
            a, b = v[i], v[(i + 1) % k]
            for s in np.sort(rng.uniform(0, 1, int(rng.integers(0, 4)))):
                pts.append(a + s * (b - a) + complex(*rng.normal(size=2)) * 10 ** rng.uniform(-14, -8))
            pts += [b] * int(rng.integers(1, 3))
            if rng.uniform() < 0.3:
                pts.append(b + complex(*rng.normal(size=2)) * 10 ** rng.uniform(-14, -8))
        z = np.roll(np.array(pts), int(rng.integers(len(pts))))
        p = np.stack([z.real, z.imag], axis=1)
        eps = 10 ** rng.uniform(-12, -9)
        got, want = ring_polygon(p, eps), _walk_polygon(p, eps)
        assert got.shape == want.shape and np.array_equal(got, want), (p.tolist(), eps)


def test_the_outer_polygon_is_convex_and_inside_the_halfplanes(monkeypatch: pytest.MonkeyPatch) -> None:
    # tests/cases/folded_outer.json (5 contacts): one supporting line, moved by solver noise past
    # its neighbours' crossing, reversed its edge of the ring of crossings, which folded inwards
    # by 4.7e-6 m. far_crossing.json (6 contacts): two lines 4e-6 rad apart crossed 2 mm beyond the
    # others (bound 9e-5 m). The half-planes' own intersection replaces such a ring.
    import solver.certified as certified
    from solver.polygon import support, support_difference

    def convex_within(poly: np.ndarray, eps: float) -> bool:  # left turns, up to points eps off their neighbours' edge
        e = np.diff(np.vstack((poly, poly[:1])), axis=0)
        f = np.roll(e, -1, axis=0)
        longer = np.maximum(np.hypot(*e.T), np.hypot(*f.T))
        return bool(np.all(e[:, 0] * f[:, 1] - e[:, 1] * f[:, 0] >= -eps * longer))

    def check(reg: Any) -> bool:
        r = reg.socp
        eps = 1e-7 * r.scale
        o, n, h = r.outer_polygon, r.ring.normals, r.ring.values
        assert float((o @ n.T - h).max()) <= 1e-7 * r.scale  # inside every half-plane
        u = np.exp(1j * np.linspace(0, 2 * np.pi, 720, endpoint=False))
        u = np.stack((u.real, u.imag), axis=1)
        assert np.all(support(o, u) >= support(r.polygon, u) - eps)  # around the inner polygon
        assert support_difference(o, r.polygon)[0] <= r.hausdorff_bound  # and within the bound of it
        return convex_within(o, eps)

    folded, far = (json.loads((Path(__file__).parent / "cases" / f"{name}.json").read_text())
                   for name in ("folded_outer", "far_crossing"))
    assert check(compute_region(folded, method="socp")) and check(compute_region(far, method="socp"))
    rng = np.random.default_rng(21)
    for _ in range(30):
        assert check(compute_region(random_stance(rng, k=int(rng.integers(3, 7))), method="socp"))
    monkeypatch.setattr(certified, "_intersect", lambda region, crossings, eps: None)  # the planted error: keep the crossings
    for data in (folded, far):
        try:
            ok = check(compute_region(data, method="socp"))
        except AssertionError:
            ok = False
        assert not ok
