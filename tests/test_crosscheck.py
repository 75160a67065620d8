"""compute_region(method="both"): two independent certified regions and their comparison by support functions."""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Point, Polygon

import solver.crosscheck as xc
import solver.query_plan as query_plan
import solver.support_ring as support_ring
from solver import Stance, compute_region
from solver.certified import LIFTED, STATE_NAMES, BoundaryPiece
from solver.crosscheck import crosscheck
from solver.nearest import nearest_on_boundaries, nearest_on_segments
from solver.polygon import area, canonical_polygon, hausdorff, support_difference
from solver.support_ring import SupportRing
from tests.stances import PAPER, random_stance

EXAMPLES = Path(__file__).parent.parent / "examples"


def example(name: str) -> dict:
    return json.loads((EXAMPLES / f"{name}.json").read_text())


def test_the_two_methods_agree_on_300_random_tame_stances():
    rng = np.random.default_rng(33)
    compared, worst, labels = 0, 0.0, 0
    while compared < 300:
        data = random_stance(rng, k=3, max_tilt_deg=float(rng.uniform(0, 40)), mu=(0.1, 1.0))
        if not Stance.from_dict(data).tame:
            continue
        reg = compute_region(data)
        if reg.status != "bounded":
            assert reg.analytic.status in ("empty", "degenerate", "bounded")
            continue
        compared += 1
        a, s, c = reg.analytic, reg.socp, reg.crosscheck
        assert a.converged and a.hausdorff_bound <= a.tolerance, (data, a.hausdorff_bound, a.tolerance)
        assert s.converged and s.hausdorff_bound <= s.tolerance
        assert c.hausdorff <= c.allowed, (data, c.to_dict())
        assert c.agree, (data, c.to_dict())
        worst = max(worst, c.hausdorff / c.allowed)
        labels += c.labels_compared
    print(f"compared {compared}; worst hausdorff/allowed {worst:.2f}; {labels} label samples compared")
    assert labels > 300 * 50  # the labels were compared, not skipped


@pytest.mark.parametrize("mu", [0.26, 0.3, 0.4, 0.5])
def test_paper_stance_both_methods_at_the_request_tolerance(mu):
    reg = compute_region({**PAPER, "mu": mu})
    a, s, c = reg.analytic, reg.socp, reg.crosscheck
    assert a.tolerance == s.tolerance == pytest.approx(1e-4 * reg.stance.diameter)
    assert a.converged and a.hausdorff_bound <= a.tolerance
    assert c.agree and c.hausdorff <= a.hausdorff_bound + s.hausdorff_bound + 5e-9 * reg.stance.scale
    assert {p.type for p in a.boundary} >= {1, 3} and {p.type for p in s.boundary} >= {1, 3}


@pytest.mark.parametrize("name", ["uneven4", "uneven6", "double_support"])
def test_many_contacts_the_triplet_hull_is_inside(name):
    reg = compute_region(example(name))
    a, c = reg.analytic, reg.crosscheck
    assert a.inner_bound_only and c.inner_bound_only
    assert a.converged and a.hausdorff_bound <= a.tolerance
    # Section VI: the hull of the triplet regions lies in R~ ...
    assert c.analytic_excess <= c.allowed
    # ... and "agree" says exactly whether it is R~ within the two bounds.
    assert c.agree == (c.hausdorff <= c.allowed and c.labels_agree)


def test_random_four_contact_stances_inside_and_agree_exactly_when_within_bounds():
    rng = np.random.default_rng(8)
    done = short = 0
    while done < 12:
        data = random_stance(rng, k=4, max_tilt_deg=35)
        if not Stance.from_dict(data).tame:
            continue
        reg = compute_region(data)
        if reg.status != "bounded":
            continue
        c = reg.crosscheck
        assert c.analytic_excess <= c.allowed, (data, c.to_dict())
        assert c.agree == (c.hausdorff <= c.allowed and c.labels_agree)
        short += c.hausdorff > c.allowed
        done += 1
    print(f"4 contacts: the triplet hull fell short of R~ by more than the bounds on {short} of {done}")


def _moved_outward(region, amount):
    """The region with one polygon vertex moved outward (away from the centroid) by ``amount``."""
    p = region.polygon.copy()
    c = p.mean(axis=0)
    i = int(np.argmax(np.linalg.norm(p - c, axis=1)))
    p[i] += amount * (p[i] - c) / np.linalg.norm(p[i] - c)
    return dataclasses.replace(region, polygon=p)


def test_a_planted_geometry_error_is_caught():
    reg = compute_region(PAPER)
    assert reg.crosscheck.agree
    tol = reg.socp.tolerance
    bad = crosscheck(reg.socp, _moved_outward(reg.analytic, 3 * tol))
    assert not bad.agree and bad.hausdorff > bad.allowed
    fine = crosscheck(reg.socp, _moved_outward(reg.analytic, 0.0))
    assert fine.agree


def test_a_swapped_label_is_caught():
    reg = compute_region(PAPER)
    pieces = list(reg.analytic.boundary)
    i = next(j for j, p in enumerate(pieces) if p.type == 2)
    pieces[i] = BoundaryPiece(3, pieces[i].contact_states, pieces[i].exact, pieces[i].points)
    swapped = dataclasses.replace(reg.analytic, _pieces=pieces)
    c = crosscheck(reg.socp, swapped)
    assert not c.agree and not c.labels_agree
    assert any(m["type"] == 3 and m["other"] == 2 for m in c.label_mismatches)


def test_support_function_hausdorff_matches_shapely_on_random_convex_polygons():
    rng = np.random.default_rng(4)
    for _ in range(200):
        a = canonical_polygon(rng.normal(size=(int(rng.integers(1, 12)), 2)) * rng.uniform(0.1, 3))
        b = canonical_polygon(rng.normal(size=(int(rng.integers(1, 12)), 2)) + rng.normal(size=2))
        geo = [Polygon(q) if len(q) >= 3 else shapely.LineString(q) if len(q) == 2 else Point(q[0]) for q in (a, b)]
        # For convex sets the Hausdorff distance is attained at a vertex: the farthest vertex from the other set.
        want = max(max(geo[1].distance(Point(v)) for v in a), max(geo[0].distance(Point(v)) for v in b))
        got, u = hausdorff(a, b)
        assert got == pytest.approx(want, abs=1e-12, rel=1e-12)
        hi, _, lo, _ = support_difference(a, b)
        assert abs(np.max(a @ u) - np.max(b @ u)) == pytest.approx(got, abs=1e-12)
        assert max(hi, -lo) == pytest.approx(got, abs=1e-12)


def test_the_methods_are_independent():
    # The analytic method never steers the SOCP: the same queries with or without it.
    for data in (PAPER, example("uneven6")):
        both, alone = compute_region(data), compute_region(data, method="socp")
        assert both.socp.solves == alone.socp.solves
        np.testing.assert_array_equal(both.socp.polygon, alone.socp.polygon)
        assert both.to_dict()["socp"]["boundary"] == alone.to_dict()["socp"]["boundary"]


@pytest.mark.parametrize("tolerance", [1e-9, 1e-12, 1e-300])
def test_a_tolerance_below_the_solver_floor_is_answered(tolerance):
    reg = compute_region(example("uneven6"), tolerance=tolerance)
    out = reg.to_dict()
    socp = out["socp"]  # the SOCP cannot certify below ~2e-7 stance scales: it says so
    assert socp["converged"] is False and "below what this method can certify" in socp["warnings"][0]
    assert 0 < socp["hausdorff_bound"] < 1e-6
    ana = out["analytic"]  # closed forms go further: either it gets there, or it says why not
    if ana["converged"]:
        assert ana["hausdorff_bound"] <= tolerance
    else:
        assert ana["warnings"] and 0 < ana["hausdorff_bound"] < 1e-6
    assert "agree" in out["crosscheck"]


@pytest.fixture(scope="module")
def patient_client():
    """The service with a deadline that a loaded CI machine cannot miss: the answer is what is tested."""
    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.settings import Settings

    with TestClient(create_app(Settings(deadline_seconds=120, warm=False))) as c:
        yield c


@pytest.mark.parametrize("tolerance", [1e-9, 1e-12, 1e-300])
def test_a_tiny_tolerance_over_http_is_a_200(patient_client, tolerance):
    r = patient_client.post("/v1/regions", json={**example("uneven6"), "tolerance": tolerance})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["socp"]["converged"] is False and body["socp"]["warnings"]
    assert body["analytic"]["hausdorff_bound"] < 1e-6 and "agree" in body["crosscheck"]


def test_paper_experiment_both_methods():
    out = compute_region(PAPER).to_dict()
    assert out["crosscheck"]["agree"], out["crosscheck"]
    assert {p["type"] for p in out["analytic"]["boundary"]} >= {1, 2, 3}
    assert {p["type"] for p in out["socp"]["boundary"]} >= {1, 2, 3}
    assert out["analytic"]["hausdorff_bound"] <= out["analytic"]["tolerance"]


@pytest.mark.parametrize("data, reason", [
    ({"contacts": [{"position": [0, 0, 0], "normal": [0, 0, 1]}]}, "3 contacts"),
    ({"contacts": [{"position": [-0.5, -0.3, 0.0], "normal": [1, 0, 0]}, {"position": [-0.5, 0.3, 0.0], "normal": [1, 0, 0]},
                   {"position": [0.5, 0.0, 0.4], "normal": [-1, 0, 0]}], "mu": 1.0}, "tame"),
])
def test_not_applicable_is_explicit(data, reason):
    out = compute_region(data).to_dict()
    assert out["analytic"]["status"] == "not_applicable" and reason in out["analytic"]["reason"]
    assert out["crosscheck"]["status"] == "not_applicable"
    assert "socp" in out  # the SOCP answer is still there


def test_analytic_only_method():
    out = compute_region(PAPER, method="analytic").to_dict()
    assert "socp" not in out and out["status"] == "bounded" and out["dimension"] == 2


def test_many_contacts_skip_the_analytic_triplet_hull():
    ang = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    data = {"contacts": [{"position": [float(np.cos(a)), float(np.sin(a)), 0.0], "normal": [0, 0, 1]} for a in ang],
            "mu": 0.5}
    out = compute_region(data).to_dict()
    assert out["status"] == "bounded"
    assert out["analytic"]["status"] == "not_applicable" and "limited to 8 contacts" in out["analytic"]["reason"]
    assert out["crosscheck"]["status"] == "not_applicable"
    with pytest.raises(Exception, match="limited to 8"):
        compute_region(data, method="analytic")


def _random_ring(rng, k):
    """A convex CCW ring of ``k`` points (an ellipse sampled unevenly, or a hull), or a flat out-and-back one."""
    if rng.random() < 0.1:
        return np.array([[0, 0], [1, 0.3], [2, 0.6], [1, 0.3]]) * rng.uniform(0.1, 2)
    if rng.random() < 0.5:
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        return np.c_[rng.uniform(0.2, 1.5) * np.cos(ang), rng.uniform(0.2, 1.5) * np.sin(ang)]
    return canonical_polygon(rng.normal(size=(k, 2)))


def test_windowed_projection_matches_all_segments_within_reach():
    # The sector search is exact within reach, and beyond reach never reports a point as near.
    rng = np.random.default_rng(12)
    near = 0
    for _ in range(400):
        rings = [_random_ring(rng, int(rng.integers(3, 80))) + 0.01 * rng.normal(size=2) for _ in range(2)]
        starts = np.concatenate(rings)
        ends = np.concatenate([np.roll(q, -1, axis=0) for q in rings])
        first = np.array([0, len(rings[0]), len(starts)])
        reach = float(rng.choice([1e-5, 1e-3, 0.05, 0.3]))
        pts, which = [], []
        for r, q in enumerate(rings):
            i, t = rng.integers(0, len(q), 40), rng.random((40, 1))
            pts.append(q[i] + t * (np.roll(q, -1, axis=0)[i] - q[i]) + rng.normal(size=(40, 2)) * reach * rng.uniform(0, 1.5))
            which.append(np.full(40, 1 - r))
        p, w = np.concatenate(pts), np.concatenate(which)
        centre = rings[0].mean(axis=0) if rng.random() < 0.8 else rng.normal(size=2)
        z = lambda a: a[:, 0] + 1j * a[:, 1]  # noqa: E731
        seg, dist, t = nearest_on_boundaries(z(p), w, z(starts), z(ends), first, complex(*centre), reach)
        for r in (0, 1):
            rows = w == r
            lo, hi = first[r], first[r + 1]
            s2, d2, t2 = nearest_on_segments(p[rows], starts[lo:hi], ends[lo:hi])
            inside = d2 <= reach
            near += int(inside.sum())
            np.testing.assert_allclose(dist[rows][inside], d2[inside], rtol=0, atol=1e-12)
            assert np.all(dist[rows][~inside] > reach)
            feet = starts[lo:hi][s2] + t2[:, None] * _unit(ends[lo:hi] - starts[lo:hi])[s2]
            ours = starts[seg[rows]] + t[rows, None] * _unit(ends - starts)[seg[rows]]
            np.testing.assert_allclose(ours[inside], feet[inside], rtol=0, atol=1e-9)
    assert near > 1500


def test_windowed_projection_with_corners_that_turn_back_a_little(monkeypatch):
    # Several support points at one corner come back up to a few 1e-7 apart, in slightly the wrong
    # order: a segment turns back round the centre by ~1e-5 rad. The sector search still applies
    # (on the starts' running maximum) and stays exact within reach.
    import solver.nearest as nearest

    widths = []
    real = nearest._nearest_complex
    monkeypatch.setattr(nearest, "_nearest_complex", lambda zp, cand, za, ze: widths.append(cand.shape[1]) or
                        real(zp, cand, za, ze))
    rng = np.random.default_rng(21)
    near = 0
    for _ in range(200):
        ang = np.sort(rng.uniform(0, 2 * np.pi, int(rng.integers(8, 60))))
        ring = np.c_[np.cos(ang), rng.uniform(0.3, 1.5) * np.sin(ang)]
        at = int(rng.integers(1, len(ring) - 1))
        corner = ring[at] + rng.normal(size=(3, 2)) * 1e-6  # a cluster of noisy points at one vertex
        ring = np.concatenate([ring[: at + 1], corner, ring[at + 1 :]])
        starts, ends = ring, np.roll(ring, -1, axis=0)
        first = np.array([0, len(ring)])
        reach = float(rng.choice([1e-4, 1e-3, 0.05]))
        i, t = rng.integers(0, len(ring), 60), rng.random((60, 1))
        p = starts[i] + t * (ends[i] - starts[i]) + rng.normal(size=(60, 2)) * reach * rng.uniform(0, 1.5)
        z = lambda a: a[:, 0] + 1j * a[:, 1]  # noqa: E731
        seg, dist, _ = nearest_on_boundaries(z(p), np.zeros(60, np.intp), z(starts), z(ends), first, 0j, reach)
        _, d2, _ = nearest_on_segments(p, starts, ends)
        inside = d2 <= reach
        near += int(inside.sum())
        np.testing.assert_allclose(dist[inside], d2[inside], rtol=0, atol=1e-12)
        assert np.all(dist[~inside] > reach)
    assert near > 3000
    assert sum(w < 8 for w in widths) > 100  # the sector search ran, not only the dense fallback


def _unit(e):
    return e / np.maximum(np.hypot(e[:, 0], e[:, 1]), 1e-300)[:, None]


def test_crosscheck_labels_match_a_projection_on_every_segment():
    # The windowed projection changes no judgement: the same samples read against every segment.
    rng = np.random.default_rng(21)
    done = 0
    while done < 25:
        data = random_stance(rng, k=3, max_tilt_deg=float(rng.uniform(0, 40)), mu=(0.1, 1.0))
        if not Stance.from_dict(data).tame:
            continue
        reg = compute_region(data)
        if reg.status != "bounded":
            continue
        done += 1
        s, a, c = reg.socp, reg.analytic, reg.crosscheck
        lay = xc._layout((a, s))
        m = xc.margin(s, a)
        x, y = s.polygon[:, 0], s.polygon[:, 1]
        step = max(max(np.ptp(x), np.ptp(y)) / 60, s.tolerance)
        reach = c.hausdorff + c.allowed + 3 * s.tolerance
        pts, owner = xc._samples(lay, m, step)
        src = lay.region[owner]
        judged = 0
        for r in (0, 1):
            rows = src == 1 - r
            lo, hi = lay.first[r], lay.first[r + 1]
            ab = lambda v: np.c_[v.real, v.imag]  # noqa: E731
            sg, dist, t = nearest_on_segments(ab(pts[rows]), ab(lay.starts[lo:hi]), ab(lay.ends[lo:hi]))
            dst = lay.piece[sg + lo]
            at = lay.cum[sg + lo] + t - lay.piece_start[dst]
            other = lay.types[dst]
            ok = (dist <= reach) & (at >= m) & (at <= lay.piece_len[dst] - m) & (other > 0)
            judged += int(ok.sum())
            assert np.all(other[ok] == lay.types[owner[rows]][ok])
        assert judged == c.labels_compared and c.labels_agree


def test_fast_support_difference_on_large_and_nearly_equal_polygons():
    # The merged-breakpoint evaluation against shapely, on the sizes and the closeness the regions have.
    rng = np.random.default_rng(6)
    for _ in range(150):
        n = int(rng.integers(3, 120))
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        a = canonical_polygon(np.c_[np.cos(ang), 0.6 * np.sin(ang)] * rng.uniform(0.05, 2))
        b = canonical_polygon(a + rng.normal(size=a.shape) * 10.0 ** rng.uniform(-9, -2))
        want = max(max(Polygon(b).distance(Point(v)) for v in a), max(Polygon(a).distance(Point(v)) for v in b))
        got, u = hausdorff(a, b)
        assert got == pytest.approx(want, abs=1e-12, rel=1e-9)
        assert abs(np.max(a @ u) - np.max(b @ u)) == pytest.approx(got, abs=1e-15)


def test_area_from_a_vertex_matches_the_shoelace():
    rng = np.random.default_rng(3)
    for _ in range(200):
        p = canonical_polygon(rng.normal(size=(int(rng.integers(1, 30)), 2)) + rng.normal(size=2))
        assert xc._area(p) == pytest.approx(area(p), rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("bound", [0.0, 1.0, np.inf, np.nan])
def test_the_crosscheck_never_raises_on_odd_bounds(bound):
    reg = compute_region(PAPER)
    for s, a in ((dataclasses.replace(reg.socp, hausdorff_bound=bound), reg.analytic),
                 (reg.socp, dataclasses.replace(reg.analytic, hausdorff_bound=bound))):
        c = crosscheck(s, a)
        assert c.status == "compared" and isinstance(c.agree, bool) and c.to_dict()["status"] == "compared"
        json.dumps(c.to_dict(), allow_nan=False)  # JSON has no infinity: an infinite bound is a null


def test_a_degenerate_socp_region_beside_an_analytic_area_is_valid_json():
    # Found by bench/fuzz.py (seed 8): a stance 1e-6 m across whose three uniform queries make a
    # degenerate SOCP region (no area) while the analytic region has one. The area's relative
    # difference is then undefined, and the JSON said Infinity, which is not JSON.
    req = {"contacts": [
        {"position": [1.0000002216279662, 1.000000715751668, 1.000000062030405],
         "normal": [9.932329901644005e-05, 2.952818677638459e-05, 0.000994616995862322]},
        {"position": [0.9999998291456708, 0.9999994807551028, 1.0000001866470107],
         "normal": [0.00016551149495297286, 6.0703185779547173e-05, 0.0009843378831857715]},
        {"position": [1.0000001703263885, 0.9999995987139886, 0.9999999807694226],
         "normal": [0.0006489500822844893, -1.0235316907681662e-05, 0.0007607621369329272]}],
        "mu": 1.0, "weight": 700.0, "method": "both", "tolerance": 1e-06, "directions": 3}
    reg = compute_region(req)
    # Both methods now answer that stance degenerate (the analytic one applies the SOCP's rule,
    # solver/degenerate.py), and its JSON is valid.
    assert reg.socp.status == reg.analytic.status == "degenerate"
    json.loads(json.dumps(reg.to_dict(), allow_nan=False))
    # The undefined ratio itself, on regions made by hand: a segment beside a triangle.
    from solver.certified import CertifiedRegion

    seg = CertifiedRegion("degenerate", 1.0, 1.0, polygon=np.array([[0.0, 0.0], [1.0, 0.0]]), hausdorff_bound=1e-9,
                          tolerance=1e-3)
    tri = CertifiedRegion("bounded", 1.0, 1.0, polygon=np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
                          hausdorff_bound=1e-9, tolerance=1e-3)
    out = json.loads(json.dumps(crosscheck(seg, tri).to_dict(), allow_nan=False))
    assert out["area_relative_difference"] is None
    assert out["agree"] is False  # a point or a segment is not a region with an area


def test_a_region_as_wide_as_the_tolerance_may_be_degenerate_in_one_method_and_bounded_in_the_other():
    # A random tame stance (random_tame, seed 147 number 875) at 5e-2 of the diameter: the SOCP's
    # polygon is no wider than the tolerance (degenerate: a segment stands for it), the analytic one
    # 1.01 tolerances wide (bounded). Their Hausdorff distance is 0.54 of the allowed one, and the
    # cross-check said they disagree for their statuses alone.
    from solver.polygon import narrowest_strip

    data = json.loads((Path(__file__).parent / "cases" / "thin_at_the_tolerance.json").read_text())
    st = Stance.from_dict(data["stance"])
    reg = compute_region(data["stance"], tolerance=data["relative_tolerance"] * st.diameter)
    c = reg.crosscheck
    assert (c.socp_status, c.analytic_status) == ("degenerate", "bounded")
    assert c.agree and c.hausdorff <= c.allowed
    poly = canonical_polygon(reg.analytic.polygon)
    width, _, u = narrowest_strip(poly)
    assert reg.socp.tolerance < width <= 2 * c.allowed  # a polygon lies w/2 from any segment
    # The same analytic polygon stretched across its narrowest strip to three times the allowed
    # distance: the segment cannot stand for it, and the statuses no longer pass.
    n = np.array([-u[1], u[0]])
    mid = poly.mean(axis=0)
    stretched = poly + np.outer((poly - mid) @ n, n) * (3 * c.allowed / width - 1)
    wide = dataclasses.replace(reg.analytic, polygon=stretched)
    bad = crosscheck(reg.socp, wide)
    assert narrowest_strip(canonical_polygon(stretched))[0] > 2.9 * c.allowed
    assert not bad.agree and bad.hausdorff > bad.allowed


@pytest.mark.parametrize("name", ["flat_curve_a", "flat_curve_b"])
def test_cone_multipliers_tell_sliding_on_a_nearly_straight_curve(name, monkeypatch):
    # Random tame stances (seeds 101 and 202 of random_stance) with a nearly straight stretch of a
    # type-3 curve: there the support query is ill-conditioned and Clarabel stops with a sliding
    # contact's margin above SLIDE_TOL, so by its margin alone the SOCP read it as sticking (type 2)
    # over a stretch of boundary; the cone multiplier says the cone binds.
    import solver.support_ring as ring

    data = json.loads((Path(__file__).parent / "cases" / f"{name}.json").read_text())
    reg = compute_region(data)
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree, reg.crosscheck.to_dict()
    real = ring.row_states
    monkeypatch.setattr(ring, "row_states", lambda rows, n, mu, start, duals=None: real(rows, n, mu, start))
    blind = compute_region(data)
    if name == "flat_curve_a":
        # By margins alone a stretch 9.6 tolerances long reads as a face whose sticking contact gets
        # only 1.3e-4 of its force from sliding: a label at the state rule's resolution, which the
        # cross-check leaves out (crosscheck.RESOLVED); judged, it is a disagreement.
        assert blind.crosscheck.unresolved_faces == 1
        monkeypatch.setattr(xc, "RESOLVED", 0.0)
        blind = compute_region(data)
    assert not blind.crosscheck.labels_agree  # the check sees the margins-only labels
    assert {m["method"] for m in blind.crosscheck.to_dict()["label_mismatches"]} >= {"socp"}


def test_a_straight_face_between_two_points_of_one_state_is_found(monkeypatch):
    # A random tame stance (seed 202 of random_stance) where a type-2 face 0.13 m long lies between
    # two all-sliding support points: their chord's supporting lines cross near one end of it
    # (query_plan._skewed), so settling asks along the chord's normal and lands on the face. The
    # sticking contact's slip direction turns across that chord too (SupportRing.slip_turns): either
    # test alone finds the face.

    data = json.loads((Path(__file__).parent / "cases" / "hidden_face.json").read_text())
    reg = compute_region(data)
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree, reg.crosscheck.to_dict()
    assert 2 in {p.type for p in reg.socp.boundary if len(p.points) and np.ptp(p.points[:, 0]) > 0.1}
    monkeypatch.setattr(query_plan, "SKEW", math.inf)  # never skewed and no slip test: the face stays hidden
    monkeypatch.setattr(SupportRing, "slip_turns", lambda *a: False)
    blind = compute_region(data)
    assert not blind.crosscheck.labels_agree


@pytest.mark.parametrize("case", range(3))
def test_a_face_hidden_where_a_slip_direction_turns_is_hunted_down(monkeypatch, case):
    # Three random tame stances (random_tame, seed 24: numbers 7, 17 and 29) at 1e-2 of the
    # diameter: a type-2 face 16-29 tolerances long lies between two all-sliding support points
    # whose normals differ by 3 degrees, while the sticking contact's slip direction turns by
    # 150 (SupportRing.slip_turns). Each query along a chord's normal lands beside the face, so
    # finding it takes the rounds after settling (refine.HUNT_ROUNDS).
    import solver.refine as refine

    data = json.loads((Path(__file__).parent / "cases" / "hidden_faces_coarse.json").read_text())[case]
    tol = 1e-2 * Stance.from_dict(data).diameter

    def face_found(reg) -> bool:  # every analytic type-2 face over 10 tolerances long, by the SOCP
        faces = [p for p in reg.analytic.boundary if p.type == 2 and np.linalg.norm(p.points[-1] - p.points[0]) > 10 * tol]
        assert faces
        return all(any(p.type == 2 and p.contact_states == want.contact_states and
                       np.linalg.norm(p.points[0] - want.points[0]) < 3 * tol and
                       np.linalg.norm(p.points[-1] - want.points[-1]) < 3 * tol for p in reg.socp.boundary)
                   for want in faces)

    reg = compute_region(data, tolerance=tol)
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree, reg.crosscheck.to_dict()
    assert face_found(reg)
    monkeypatch.setattr(refine, "HUNT_ROUNDS", 0)  # settling alone runs out of rounds before the face
    blind = compute_region(data, tolerance=tol)
    # ... and leaves the chord whose slip still turns unlabelled, not type 3 (labelled_ring's doubtful chords)
    assert blind.crosscheck.labels_agree and not face_found(blind)
    import solver.labelled_ring as labelled_ring

    real = labelled_ring.certified_ring
    monkeypatch.setattr(refine, "certified_ring", lambda *a, **kw: real(*a[:4], **kw))
    blind = compute_region(data, tolerance=tol)
    assert not blind.crosscheck.labels_agree and not face_found(blind)
    # With neither the slip test nor the skew test the face stays hidden (two of the three chords are
    # also skewed, with query_plan.SKEW's middle of 0.7: either test finds those faces).
    monkeypatch.setattr(refine, "HUNT_ROUNDS", 4)
    monkeypatch.setattr(query_plan, "SKEW", math.inf)
    monkeypatch.setattr(SupportRing, "slip_turns", lambda *a: False)
    blind = compute_region(data, tolerance=tol)
    assert not blind.crosscheck.labels_agree and not face_found(blind)


def _found(reg, kind: int, longer: float) -> bool:
    """Whether every analytic piece of ``kind`` longer than ``longer`` (m) has an SOCP support point with its states on it.

    On it: within the two bounds of the piece's segment.
    """
    pieces = [p for p in reg.analytic.boundary if p.type == kind and np.linalg.norm(p.points[-1] - p.points[0]) > longer]
    assert pieces
    ring, near = reg.socp.ring, reg.socp.hausdorff_bound + reg.analytic.hausdorff_bound
    names = [tuple(STATE_NAMES[c] for c in row) for row in ring.states.tolist()]
    return all(any(d <= near and names[i] == p.contact_states for i, d in enumerate(
        nearest_on_segments(ring.points, p.points[:1], p.points[-1:])[1].tolist())) for p in pieces)


@pytest.mark.parametrize("case", range(4))
def test_a_face_hidden_in_a_short_chord_is_found(monkeypatch, case):
    # Four random tame stances (random_tame: seed 43 number 26 and seed 42 number 124 at 1e-2 of
    # the diameter, seed 31 numbers 4 and 62 at 3e-2) where a type-2 face 6-9 tolerances long lies
    # inside a chord of 7-10 tolerances between two all-sliding support points. The sticking
    # contact's slip turns by 30-80 degrees across it, under the slip test's right angle, and the
    # chord is shorter than the 10 tolerances from which settling also asks flat and skewed chords:
    # it stayed hidden. Those two tests now ask such short chords too (query_plan.settle).

    data = json.loads((Path(__file__).parent / "cases" / "hidden_faces_short.json").read_text())[case]
    tol = data["relative_tolerance"] * Stance.from_dict(data["stance"]).diameter

    def faces_found(reg) -> bool:  # every analytic type-2 face over 5 tolerances long
        return _found(reg, 2, 5 * tol)

    reg = compute_region(data["stance"], tolerance=tol)
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree, reg.crosscheck.to_dict()
    assert faces_found(reg)
    monkeypatch.setattr(query_plan, "_flatter", lambda *a: False)  # no flat and no skew test: the face stays hidden
    monkeypatch.setattr(query_plan, "_skewed", lambda *a: False)
    monkeypatch.setattr(support_ring, "_SLIP_COS2", 0.0)  # ... with the slip test's right angle of then
    blind = compute_region(data["stance"], tolerance=tol)
    assert not blind.crosscheck.labels_agree and not faces_found(blind)


def test_a_face_hidden_in_a_long_chord_of_a_flat_curve_is_found(monkeypatch):
    # A random tame stance (random_tame seed 242 number 210) at the default tolerance: a type-2 face
    # 1225 tolerances (0.12 diameters) long lies in an all-sliding chord of 2000 between two points
    # of a nearly straight type-3 curve; the chord turns 0.67 times as fast as its flatter
    # neighbour (the flat test asks under 0.5) and the sticking contact's slip by 24.9 degrees across
    # it (the slip test asks from 25). Such a long chord is asked along its normal however it turns
    # (query_plan.LONG_CHORD, LONG_SHARE): the face is found. (Its junctions land 7 tolerances from the
    # analytic ones, past the labels' margin of 3: the cross-check still says the labels disagree
    # there, at both ends, not along the whole face.)

    data = json.loads((Path(__file__).parent / "cases" / "face_in_a_long_chord.json").read_text())
    tol = data["relative_tolerance"] * Stance.from_dict(data["stance"]).diameter
    reg = compute_region(data["stance"], tolerance=tol)
    assert _found(reg, 2, 1000 * tol)
    inside = [m for m in reg.crosscheck.label_mismatches if m["method"] == "analytic"]
    monkeypatch.setattr(query_plan, "LONG_CHORD", math.inf)
    blind = compute_region(data["stance"], tolerance=tol)
    assert not _found(blind, 2, 1000 * tol)
    # blind, every analytic sample along the face reads the SOCP's curve
    assert len([m for m in blind.crosscheck.label_mismatches if m["method"] == "analytic"]) > len(inside)


@pytest.mark.parametrize("case", range(4))
def test_a_face_whose_sticking_contact_s_slip_turns_by_less_than_a_right_angle_is_found(monkeypatch, case):
    # Random tame stances (random_tame: seed 64 number 203 at the default tolerance, seed 69 numbers
    # 28 and 91 at 1e-3 of the diameter, seed 54 number 107 at the default), none of them tuned on
    # before: a type-2 face 18-220 tolerances long lies in an all-sliding chord of 31-378 tolerances
    # that turns no slower than its neighbours and whose lines cross at 0.16-0.30 of it (not
    # skewed). Across it the sticking contact's slip turns by 29-89 degrees, under the right angle
    # the slip test asked for; SLIP_TURN (25 degrees) asks the chord's normal. In the first and
    # third the face is then labelled. In the second a hunting round closes in on the face's two
    # junctions, and no face point labels the exact edge between them (asking such edges in the
    # hunt labels it, at 21% more solves at 3e-7: not done). In the last the sticking contact's
    # force stays within the state rule's tolerance of its cone along the whole face: every point
    # found on it reads all-sliding. Both leave the face unlabelled (a transition, not judged)
    # instead of calling it type 3; blind, the SOCP calls it type 3, and that face's label is one the
    # cross-check leaves out (its margin peaks at 2.8e-4 of the force, under crosscheck.RESOLVED).
    data = json.loads((Path(__file__).parent / "cases" / "hidden_faces_slip.json").read_text())[case]
    tol = data["relative_tolerance"] * Stance.from_dict(data["stance"]).diameter
    labelled = case in (0, 2)

    def found(reg) -> bool:  # the SOCP piece through each analytic face's middle: the face's label, or none
        near = reg.socp.hausdorff_bound + reg.analytic.hausdorff_bound
        for p in (p for p in reg.analytic.boundary if p.type == 2):
            mid = 0.5 * (p.points[:1] + p.points[-1:])
            dist = [nearest_on_segments(mid, q.points[:-1], q.points[1:])[1][0] for q in reg.socp.boundary]
            q = reg.socp.boundary[int(np.argmin(dist))]
            assert min(dist) <= near
            if (q.type, q.contact_states) != (2, p.contact_states) and (labelled or q.type in (1, 2, 3)):
                return False
        return True

    reg = compute_region(data["stance"], tolerance=tol)
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree, reg.crosscheck.to_dict()
    assert found(reg)
    monkeypatch.setattr(support_ring, "_SLIP_COS2", 0.0)  # the right angle
    if case == 3:  # that face's label is at the state rule's resolution: the cross-check leaves it out
        assert sum(p.type == 2 and p.margin < xc.RESOLVED for p in reg.analytic.boundary) == 1 == reg.crosscheck.unresolved_faces
        monkeypatch.setattr(xc, "RESOLVED", 0.0)
    blind = compute_region(data["stance"], tolerance=tol)
    assert not blind.crosscheck.labels_agree and not found(blind)


def test_a_chord_whose_slip_still_turns_after_the_hunt_is_left_unlabelled(monkeypatch):
    # A random tame stance (random_tame, seed 82 number 159) at 3e-3 of the diameter: a type-2 face
    # 16.5 tolerances long fills an all-sliding chord of 17.2 tolerances across which the sticking
    # contact's slip turns by 79 degrees. Its ends' normals differ by 3e-5 rad, the face's lies
    # between, and the hunt for the face ends with the chord still there. It is now left
    # unlabelled (a transition, which the cross-check does not judge) instead of type 3.
    import solver.labelled_ring as labelled_ring
    import solver.refine as refine

    data = json.loads((Path(__file__).parent / "cases" / "unresolved_slip_chord.json").read_text())
    tol = data["relative_tolerance"] * Stance.from_dict(data["stance"]).diameter
    reg = compute_region(data["stance"], tolerance=tol)
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree, reg.crosscheck.to_dict()
    (face,) = [p for p in reg.analytic.boundary if p.type == 2 and p.contact_states[2] == "sticking"]
    mid = 0.5 * (face.points[:1] + face.points[-1:])
    dist = [nearest_on_segments(mid, q.points[:-1], q.points[1:])[1][0] for q in reg.socp.boundary]
    assert reg.socp.boundary[int(np.argmin(dist))].type is None  # the SOCP's piece there: unlabelled
    real = labelled_ring.certified_ring
    monkeypatch.setattr(refine, "certified_ring", lambda *a, **kw: real(*a[:4], **kw))  # no doubtful chords
    blind = compute_region(data["stance"], tolerance=tol)
    assert not blind.crosscheck.labels_agree


def test_a_face_point_at_the_face_s_end_does_not_lift_a_force_the_face_carries(monkeypatch):
    # A random tame stance (random_tame, seed 79 number 68) at the default tolerance: a type-2 face
    # 0.066 m long runs from a curve's end to contact 1's own point, contact 2 sliding with a force
    # that falls from 0.7% of the weight to 0 there. The SOCP's one face point on it lies 4e-5 m
    # from that end, where contact 2 carries 4e-6 of the weight and reads lifted: the face's exact
    # edge read type 1. The mean of the edge's ends' forces holds its middle, where contact 2
    # slides (labelled_ring._carried).
    import solver.labelled_ring as labelled_ring

    data = json.loads((Path(__file__).parent / "cases" / "face_point_at_an_end.json").read_text())
    tol = data["relative_tolerance"] * Stance.from_dict(data["stance"]).diameter
    reg = compute_region(data["stance"], tolerance=tol)
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree, reg.crosscheck.to_dict()
    want = ("sliding", "sticking", "sliding")
    (face,) = [p for p in reg.analytic.boundary if p.type == 2]
    assert face.contact_states == want
    assert any(p.type == 2 and p.contact_states == want and np.linalg.norm(p.points[-1] - p.points[0]) > 0.06
               for p in reg.socp.boundary)
    monkeypatch.setattr(labelled_ring, "_carried", lambda *a: None)
    blind = compute_region(data["stance"], tolerance=tol)
    assert not blind.crosscheck.labels_agree


def test_a_tipping_segment_hidden_between_two_points_of_one_curve_is_found(monkeypatch):
    # A random tame stance (random_tame, seed 50 number 82) at 1e-2 of the diameter: a type-1
    # segment 13 tolerances long, contact 0 lifted, lies inside a chord of 15 tolerances between two
    # all-sliding support points where contact 0 carries 0.2% and 0.4% of the weight, against 8%
    # and 2% at the points beyond. No chord there is flat or skewed, and no slip turned by a right
    # angle; the dip of that force (SupportRing.dips) asks the chord's normal, which lands on the segment. The SOCP's
    # support point there reads the other two contacts as sliding (it lies near the segment's
    # end, where their forces reach their cones), so the edges beside it are transitions, unjudged.
    data = json.loads((Path(__file__).parent / "cases" / "hidden_tipping_segment.json").read_text())
    tol = data["relative_tolerance"] * Stance.from_dict(data["stance"]).diameter
    def found(reg) -> bool:  # an SOCP support point with contact 0 lifted on the analytic segment that lifts it
        seg = [p for p in reg.analytic.boundary if p.type == 1 and p.contact_states[0] == "lifted"]
        assert len(seg) == 1
        near = reg.socp.hausdorff_bound + reg.analytic.hausdorff_bound
        dist = nearest_on_segments(reg.socp.ring.points, seg[0].points[:1], seg[0].points[-1:])[1]
        return bool(np.any((dist <= near) & (reg.socp.ring.states[:, 0] == LIFTED)))

    reg = compute_region(data["stance"], tolerance=tol)
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree, reg.crosscheck.to_dict()
    assert found(reg)
    monkeypatch.setattr(SupportRing, "dips", lambda *a: False)
    # across that chord the other two contacts' slips turn by 56 and 64 degrees (they stick on the
    # segment), which the slip test sees since its angle is SLIP_TURN; it was a right angle then
    monkeypatch.setattr(support_ring, "_SLIP_COS2", 0.0)
    blind = compute_region(data["stance"], tolerance=tol)
    assert not blind.crosscheck.labels_agree and not found(blind)


def test_a_force_dip_is_seen_and_a_fall_to_one_junction_is_not():
    # SupportRing.dips on hand-made rows: contact 0's force 0.3 -> 0.004 -> 0.003 -> 0.2 dips; 0.3 -> 0.1 ->
    # 0.004 -> 0.003 (falling towards a junction) does not, nor does a dip above FADE.
    from solver.support_ring import FADE

    st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, 0.5)
    ring = SupportRing(st, 1e-7, 1e-7)

    def row(j: int, f0: float) -> list[float]:  # direction j of 7 round the circle, contact 0 carrying f0
        a = 2 * np.pi * j / 7
        d, p = [np.cos(a), np.sin(a)], [0.3 + 0.2 * np.cos(a), 0.3 + 0.2 * np.sin(a)]
        forces = [0.0, 0.0, f0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.5 - f0]
        return [*d, d[0] * p[0] + d[1] * p[1], *p, *forces, *p, 0.0, 0.0, 0.0]

    ring.add([row(j, v) for j, v in enumerate((0.3, 0.004, 0.003, 0.2, 0.1, 2 * FADE, 1.5 * FADE))])
    assert ring.dips(0, 1, 2, 3)
    assert not ring.dips(0, 4, 1, 2)  # 0.3, 0.1, 0.004, 0.003: no rise after
    assert not ring.dips(0, 5, 6, 3)  # both ends above FADE


def test_supporting_lines_of_a_circle_cross_mid_chord():
    from solver.support_ring import chord_gaps

    def crossing(rows):
        return chord_gaps([rows[0]], [rows[1]], 0.0)[3][0]

    rng = np.random.default_rng(5)
    for _ in range(200):
        a, w = rng.uniform(0, 2 * np.pi), rng.uniform(1e-4, 2.5)
        c, r = rng.normal(size=2), 10 ** rng.uniform(-3, 3)
        rows = []
        for t in (a, a + w):
            d = np.array([np.cos(t), np.sin(t)])
            p = c + r * d
            rows.append([d[0], d[1], float(d @ p), p[0], p[1]])
        assert not query_plan._skewed(crossing(rows))
    # counter-clockwise, a straight stretch then a bend: the lines cross near the bend's end (u = 0.95)
    d0, d1 = np.array([0.0, -1.0]), np.array([np.sin(0.2), -np.cos(0.2)])
    p0, p1 = np.array([0.0, 0.0]), np.array([1.0, 0.01])
    assert query_plan._skewed(crossing([[*d0, d0 @ p0, *p0], [*d1, d1 @ p1, *p1]]))
    # an arc whose curvature varies linearly along it, by any ratio, turning by up to 1 rad: the lines
    # cross between 0.3 and 0.7 of the chord, inside query_plan.SKEW's middle
    s = np.linspace(0.0, 1.0, 4001)
    for _ in range(300):
        k0 = 10 ** rng.uniform(-4, 0)
        k1 = k0 * 10 ** rng.uniform(-3, 3)
        if (k0 + k1) / 2 > 1.0:
            continue
        th = k0 * s + (k1 - k0) * s**2 / 2
        x = np.concatenate([[0.0], np.cumsum(np.cos(th[:-1]) * np.diff(s))])
        y = np.concatenate([[0.0], np.cumsum(np.sin(th[:-1]) * np.diff(s))])
        rows = []
        for i in (0, -1):
            d, p = np.array([np.sin(th[i]), -np.cos(th[i])]), np.array([x[i], y[i]])
            rows.append([d[0], d[1], float(d @ p), p[0], p[1]])
        u = crossing(rows)
        assert 0.3 < u < 0.7 and not query_plan._skewed(u)


def test_a_face_beside_a_bend_is_found_where_the_lines_cross_near_one_end(monkeypatch):
    # A random tame stance (random_tame, seed 62 number 60) at the default tolerance: a type-2 face
    # 53 tolerances long, its sticking contact's slip turning by 31 degrees, lies in an all-sliding
    # chord of 660 tolerances whose ends' lines cross at 0.104 of it: the curve bends at one end and
    # runs straight to the other. query_plan.SKEW's middle of 0.7 asks it (0.8 did not).

    data = json.loads((Path(__file__).parent / "cases" / "face_beside_a_bend.json").read_text())["stance"]
    reg = compute_region(data)
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree, reg.crosscheck.to_dict()
    assert _found(reg, 2, 10 * reg.socp.tolerance)
    monkeypatch.setattr(query_plan, "SKEW", 0.8)
    monkeypatch.setattr(support_ring, "_SLIP_COS2", 0.0)  # the slip test's right angle of then: 31 degrees pass
    blind = compute_region(data)
    assert not blind.crosscheck.labels_agree and not _found(blind, 2, 10 * blind.socp.tolerance)


@pytest.mark.parametrize("seed, index, relative", [(24, 51, 3e-7), (22, 34, 1e-6)])
def test_a_junction_point_does_not_label_the_curve_beside_it(seed, index, relative, monkeypatch):
    # Random tame stances at tight tolerances: the curve's points next to a junction with a tipping
    # segment lie within the exactness tolerance of each other's lines, and the junction point
    # (one force lifted, both others sliding) passed for a face point: it labelled 0.3-0.7 mm of
    # the curve as the tipping segment, and the analytic method said type 3 there.
    from solver.support_ring import SupportRing
    from tests.test_analytic import random_tame

    rng = np.random.default_rng(seed)
    for _ in range(index + 1):
        st = random_tame(rng, 3)
    reg = compute_region(st, tolerance=relative * st.diameter)
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree, reg.crosscheck.label_mismatches[:2]
    # the rule before: a junction point's line carrying both neighbours made it a face point
    # (labelled_ring._carried, which reads the edge's middle, would overrule its lifted reading)
    import solver.labelled_ring as labelled_ring

    monkeypatch.setattr(SupportRing, "junction", lambda self, s: False)
    monkeypatch.setattr(labelled_ring, "_carried", lambda *a: None)
    blind = compute_region(st, tolerance=relative * st.diameter)
    assert not blind.crosscheck.labels_agree
    assert {m["method"] for m in blind.crosscheck.label_mismatches} == {"socp"}


def test_the_slip_test_sees_a_turning_slip_and_not_rounding():
    # SupportRing.slip_turns: a frictional contact whose tangential force turns by more than a right
    # angle between two rows; not a frictionless contact's rounding-sized tangential force, nor a
    # lifting contact's (with such noise every curved chord was asked, and a stance with one
    # frictionless contact took 5x the solves at the default tolerance).
    st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, [0.5, 0.0, 0.5])
    ring = SupportRing(st, 1e-9, 1e-9)

    def row(f):
        return [0.0] * 5 + [float(v) for v in np.ravel(f)] + [0.0] * 5

    base = [[0.1, 0.0, 0.4], [1e-9, 0.0, 0.3], [0.0, 0.1, 0.3]]
    turned = [[-0.1, 0.02, 0.4], [-1e-9, 0.0, 0.3], [0.0, 0.1, 0.3]]  # contact 0's slip: 169 degrees
    noise = [[0.1, 0.0, 0.4], [-1e-9, 1e-9, 0.3], [0.0, 0.1, 0.3]]  # only the frictionless one's "turns"
    tiny = [[0.1, 0.0, 0.4], [1e-9, 0.0, 0.3], [0.0, -1e-5, 1e-5]]  # contact 2 nearly lifted
    ring.rows = [row(base), row(turned), row(noise), row(tiny)]
    assert ring.slip_turns(0, 1)
    assert not ring.slip_turns(0, 2)
    assert not ring.slip_turns(0, 3)
    assert ring.slip_turns(1, 0)  # and either way round
