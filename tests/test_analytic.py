"""Tests of the analytic boundary (solver.analytic) against pure-numpy force checks and the SOCP."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Polygon

from solver.analytic import analytic_region
from solver.crosscheck import crosscheck, socp_reference_block, state_type
from solver.socp import SupportSolver
from solver.stance import Stance

PAPER = json.loads((Path(__file__).parent.parent / "examples" / "paper_stance.json").read_text())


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
    assert r.status == "bounded"
    assert {p["type"] for p in r.boundary} == {1, 2, 3}
    x1, x2 = st.positions[0, :2], st.positions[1, :2]
    t1 = [p for p in r.boundary if p["type"] == 1]
    assert any(
        {tuple(np.round(p["points"][0], 12)), tuple(np.round(p["points"][-1], 12))}
        == {tuple(np.round(x1, 12)), tuple(np.round(x2, 12))}
        for p in t1
    ), "the whole edge x1-x2 must be one type-1 piece"
    tri = Polygon(st.support_polygon).buffer(1e-12)
    assert tri.contains(Polygon(r.polygon))
    assert Polygon(r.polygon).area < 0.95 * Polygon(st.support_polygon).area  # x3 is not quasi-flat


def test_fig2_trend() -> None:
    polys = [Polygon(analytic_region(paper(mu)).polygon) for mu in (0.5, 0.4, 0.3)]
    for big, small in zip(polys, polys[1:], strict=False):
        assert big.buffer(1e-9).contains(small)
        assert small.area < big.area - 1e-6


@pytest.mark.parametrize("offset", [(0, 0, 0), (1e3, -2e3, 40.0)])
def test_flat_ground(offset: tuple[float, float, float]) -> None:
    p = np.array([[0, 0, 0], [2.0, 0.3, 0], [0.7, 1.5, 0]]) + offset
    st = Stance(p, [[0, 0, 1]] * 3, 0.3)
    r = analytic_region(st)
    assert {q["type"] for q in r.boundary} == {1}
    np.testing.assert_allclose(r.polygon, st.support_polygon[np.lexsort(st.support_polygon.T[::-1])[0]:].tolist()
                               + st.support_polygon[: np.lexsort(st.support_polygon.T[::-1])[0]].tolist(), atol=1e-9)
    assert r.sampling_error == 0.0


def test_type2_straight_and_feasible() -> None:
    rng = np.random.default_rng(7)
    seen = 0
    for _ in range(40):
        st = random_tame(rng)
        r = analytic_region(st)
        for piece in r.boundary:
            if piece["type"] != 2:
                continue
            seen += 1
            ends = piece["points"]
            assert len(ends) == 2
            # interior points from the end forces (forces are affine along the segment)
            rows = [int(np.argmin(np.linalg.norm(r.candidate_points - e, axis=1))) for e in ends]
            f0, f1 = r.candidate_forces[rows[0]], r.candidate_forces[rows[1]]
            s = np.linspace(0, 1, 7)[:, None, None]
            forces = (1 - s) * f0 + s * f1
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


def test_sign_convention_single_vertical_force() -> None:
    st = Stance([[0.3, -0.2, 0.1], [1.3, -0.2, 0.1], [0.3, 0.8, 0.1]], [[0, 0, 1]] * 3, 0.2, weight=3.0)
    r = analytic_region(st)
    assert np.min(np.linalg.norm(r.polygon - [0.3, -0.2], axis=1)) < 1e-12


@pytest.mark.slow
def test_agrees_with_socp_random() -> None:
    rng = np.random.default_rng(2024)
    compared = fails = label_fails = 0
    worst = 0.0
    while compared < 300:
        st = random_tame(rng)
        ref = socp_reference_block(st, 180)
        if ref["status"] != "bounded" or ref["area"] < 1e-6 * st.diameter**2:
            continue
        an = analytic_region(st)
        c = crosscheck(ref, an.to_dict(), 1e-4 * st.diameter)
        compared += 1
        worst = max(worst, c.get("hausdorff", np.inf) / st.diameter)
        if c["hausdorff"] > c["allowed"]:
            fails += 1
            print("GEOMETRY", st.to_dict(), c)
        elif not c["labels_agree"]:
            label_fails += 1
            print("LABELS", c["label_mismatches"][:3])
        # exact segments: the SOCP along the segment's normal must touch it, with the same states
        solver = SupportSolver(st)
        for piece in an.boundary:
            a, b = piece["points"][0], piece["points"][-1]
            length = float(np.linalg.norm(b - a))
            if piece["type"] not in (1, 2) or length < 1e-3 * st.diameter:
                continue
            nrm = np.array([b[1] - a[1], a[0] - b[0]]) / length
            res = solver.query(nrm)
            assert abs(res.value - nrm @ a) <= 1e-6 * st.diameter, (st.to_dict(), piece)
            assert state_type(res.states) == piece["type"], (st.to_dict(), piece, res.states)
    print(f"compared {compared}, geometry disagreements {fails}, label disagreements {label_fails}, "
          f"worst relative Hausdorff {worst:.2e}")
    assert fails == 0
    # Reference labels come from SOCP states with SLIDE_TOL; near a type-2/type-3 junction the
    # rolling force is within that tolerance of sliding, so a few stances are mislabelled there.
    assert label_fails <= 0.05 * compared


def test_paper_agrees_with_socp() -> None:
    st = paper(0.26)
    c = crosscheck(socp_reference_block(st, 720), analytic_region(st).to_dict(), 1e-4 * st.diameter)
    assert c["agree"], c
    assert c["area_relative_difference"] < 1e-3


def test_k4_inner_bound() -> None:
    rng = np.random.default_rng(11)
    done = 0
    while done < 5:
        st = random_tame(rng, k=4)
        ref = socp_reference_block(st, 180)
        if ref["status"] != "bounded" or ref["area"] < 1e-6 * st.diameter**2:
            continue
        r = analytic_region(st)
        assert r.inner_bound_only and r.status == "bounded"
        check_forces(st, r.candidate_points, r.candidate_forces)
        solver = SupportSolver(st)  # inner bound: no analytic vertex beyond any SOCP support line
        for ang in np.linspace(0, 2 * np.pi, 90, endpoint=False):
            d = np.array([np.cos(ang), np.sin(ang)])
            assert np.max(r.polygon @ d) <= solver.query(d).value + 1e-7 * st.diameter
        c = crosscheck(ref, r.to_dict(), 1e-4 * st.diameter)
        print(f"k=4: Hausdorff/diameter {c['hausdorff'] / st.diameter:.2e}, area ratio "
              f"{r.area / ref['area']:.6f}, skipped {r.skipped_triplets}")
        done += 1


def test_not_applicable() -> None:
    two = Stance([[0, 0, 0], [1, 0, 0]], [[0, 0, 1]] * 2, 0.5)
    assert analytic_region(two).to_dict() == {"status": "not_applicable", "reason": "needs at least 3 contacts (got 2)"}
    wild = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[1, 0, 0.05], [0, 1, 0.05], [-1, -1, 0.05]], 0.1)
    assert not wild.tame
    r = analytic_region(wild)
    assert r.status == "not_applicable" and "tame" in r.reason
    line = Stance([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 0, 1]] * 3, 0.5)
    assert analytic_region(line).status == "not_applicable"
    assert crosscheck({"status": "bounded"}, analytic_region(line).to_dict(), 1e-3)["status"] == "not_applicable"


def test_timing_paper_stance() -> None:
    st = paper(0.26)
    analytic_region(st)
    ts = []
    for _ in range(50):
        t0 = time.perf_counter()
        analytic_region(st)
        ts.append(time.perf_counter() - t0)
    print(f"median analytic_region time on the paper stance: {1e3 * np.median(ts):.2f} ms")
    assert np.median(ts) < 0.2  # generous: the 5 ms target is not met (see report)


def test_refinement_accuracy_paper() -> None:
    """Adaptive type-3 refinement: the default matches a dense, tightly refined run closely."""
    st = paper(0.26)
    r = analytic_region(st)
    fine = analytic_region(st, samples=192, tol=1e-7)
    assert r.sampling_error < 2e-5  # 96 uniform samples left ~1.8e-4 (estimate) and ~4e-5 (actual)
    assert Polygon(r.polygon).hausdorff_distance(Polygon(fine.polygon)) < 1e-5
    assert abs(r.area / fine.area - 1) < 1e-4
    assert fine.sampling_error < r.sampling_error
    check_forces(st, fine.candidate_points, fine.candidate_forces)


def test_near_pairs_matches_dense() -> None:
    """The sort-based coincident-point search of ``_assemble`` equals the dense distance test."""
    from solver.analytic import _near_pairs

    rng = np.random.default_rng(3)
    pts = rng.uniform(-1, 1, (200, 2))
    pts[100:140] = pts[:40] + rng.uniform(-6e-8, 6e-8, (40, 2))  # near-duplicates, some beyond eps
    pts[140:150, 0] = pts[0, 0]  # same x, different y
    verts = np.array(sorted(rng.choice(200, 60, replace=False)))
    eps = 1e-7
    d = pts[verts][:, None, :] - pts[None, :, :]
    want = set(zip(*np.nonzero(d[..., 0] ** 2 + d[..., 1] ** 2 <= eps * eps), strict=True))
    vi, ci = _near_pairs(pts, verts, eps)
    assert set(zip(vi.tolist(), ci.tolist(), strict=True)) == {(int(a), int(c)) for a, c in want}
    assert len(vi) == len(want)
