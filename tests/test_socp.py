"""The hand-built Clarabel data against the cvxpy reference, the status map, the contact states."""

import math

import clarabel
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from solver import Stance
from solver.socp import ContactState, SupportSolver, SupportStatus, contact_states, map_status
from tests.stances import check_certificate, random_stance

cp = pytest.importorskip("cvxpy", reason="the cvxpy reference model is in the [reference] extra")
from solver.reference import support_reference  # noqa: E402


def test_every_clarabel_status_is_mapped_and_inaccurate_is_never_a_solution():
    names = [n for n in dir(clarabel.SolverStatus) if not n.startswith("_")]
    assert "Solved" in names and "AlmostSolved" in names
    from solver.socp import _STATUS_MAP

    assert set(names) <= set(_STATUS_MAP), f"unmapped Clarabel statuses: {set(names) - set(_STATUS_MAP)}"
    assert map_status("Solved") is SupportStatus.OPTIMAL
    assert map_status("PrimalInfeasible") is SupportStatus.INFEASIBLE
    assert map_status("DualInfeasible") is SupportStatus.UNBOUNDED
    for name in ("AlmostSolved", "MaxIterations", "NumericalError", "InsufficientProgress", "MaxTime"):
        assert map_status(name) is SupportStatus.RETRY
        assert map_status(name, retried=True) is SupportStatus.FAILED
    assert map_status("SomethingNew") is SupportStatus.FAILED


def test_hand_built_data_matches_cvxpy_on_120_random_stances():
    rng = np.random.default_rng(2024)
    compared = optimal = 0
    for trial in range(120):
        k = int(rng.integers(1, 7))
        data = random_stance(rng, k=k, max_tilt_deg=float(rng.choice([15, 40, 70, 100])), mu=(0.0, 1.2))
        if trial % 10 == 0:
            for c in data["contacts"]:
                c["mu"] = 0.0  # frictionless contacts use their own rows
        st = Stance.from_dict(data)
        solver = SupportSolver(st)
        th = rng.uniform(0, 2 * np.pi)
        d = np.array([math.cos(th), math.sin(th)])
        ours, ref = solver.query(d), support_reference(st, d)
        expected = {"optimal": SupportStatus.OPTIMAL, "infeasible": SupportStatus.INFEASIBLE,
                    "unbounded": SupportStatus.UNBOUNDED}.get(ref["status"])
        if expected is None:  # cvxpy could not decide (inaccurate): nothing to compare
            continue
        compared += 1
        assert ours.status is expected, f"trial {trial}: {ours.status} vs cvxpy {ref['status']}"
        if expected is SupportStatus.OPTIMAL:
            optimal += 1
            scale = max(1.0, abs(ref["value"]))
            assert ours.value == pytest.approx(ref["value"], rel=1e-7, abs=1e-7 * scale), f"trial {trial}"
            check_certificate(st, ours.point, ours.forces, tol=1e-6)
    assert compared >= 100 and optimal >= 40, (compared, optimal)


def test_a_precise_answer_balances_the_body_a_hundred_times_closer_than_a_default_one():
    # SupportSolver.precise_row: the same query on another solver of the same data, at Clarabel's
    # tolerances of PRECISE_TOL; its forces re-checked in numpy against equilibrium and the cones.
    from solver.socp import PRECISE_TOL

    rng = np.random.default_rng(77)
    worst_default = worst_precise = 0.0
    for _ in range(20):
        st = Stance.from_dict(random_stance(rng, k=3, max_tilt_deg=30.0, mu=(0.3, 1.0)))
        solver = SupportSolver(st)
        th = float(rng.uniform(0, 2 * np.pi))
        status, row, _ = solver.solve_angle(th)
        if status is not SupportStatus.OPTIMAL:
            continue
        before = solver.solves
        precise = solver.precise_row(th)
        assert precise is not None and solver.solves == before + 1  # a solve, and counted
        assert abs(precise[2] - row[2]) <= 1e-7 * st.scale  # the same support value
        k = st.k
        for r, worst in ((row, "default"), (precise, "precise")):
            forces = np.array(r[5 : 5 + 3 * k]).reshape(k, 3) * st.weight
            com = np.array(r[3:5])
            res = max(_residual(st, com, forces), 0.0)
            if worst == "default":
                worst_default = max(worst_default, res)
            else:
                worst_precise = max(worst_precise, res)
            check_certificate(st, com, forces, tol=1e-6 if worst == "default" else 100 * PRECISE_TOL)
    assert worst_precise * 100 <= worst_default, (worst_precise, worst_default)


def _residual(st, com, forces):
    """The largest equilibrium or cone residual of ``forces`` at ``com``, relative to the weight."""
    x, w = np.asarray(st.positions), st.weight
    moment = np.cross(x, forces).sum(axis=0) - w * np.array([com[1], -com[0], 0.0])
    fn = np.einsum("ij,ij->i", forces, st.normals)
    ft = np.linalg.norm(forces - fn[:, None] * st.normals, axis=1)
    return max(float(np.abs(forces.sum(axis=0) - [0, 0, w]).max()), float(np.abs(moment).max()) / st.scale,
               float(np.max(ft - st.mu * fn))) / w


def test_conic_data_rows_have_the_documented_shape():
    st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, [0.5, 0.0, 0.5])
    A, b, cones = SupportSolver(st).conic_data
    # 6 balance rows + 2 tangential rows (frictionless) | 1 normal row | 2 SOCs of size 3
    assert A.shape == (6 + 2 + 1 + 6, 11)
    assert b.tolist()[:3] == [0.0, 0.0, 1.0]
    assert len(cones) == 4


def test_unbounded_certificate_and_infeasible_status():
    chimney = Stance([[-0.5, -0.3, 0], [-0.5, 0.3, 0], [0.5, -0.3, 0.4], [0.5, 0.3, 0.4]],
                     [[1, 0, 0], [1, 0, 0], [-1, 0, 0], [-1, 0, 0]], 1.0)
    r = SupportSolver(chimney).query(np.array([1.0, 0.0]))
    assert r.status is SupportStatus.UNBOUNDED and r.value == math.inf
    assert r.ray is not None and r.ray @ np.array([1.0, 0.0]) > 0
    steep = Stance([[0, 0, 0]], [[1, 0, 0.2]], 0.3)
    r = SupportSolver(steep).query(np.array([0.0, 1.0]))
    assert r.status is SupportStatus.INFEASIBLE and math.isnan(r.value) and r.point is None and r.states == ()


def test_clip_box_bounds_the_queries():
    chimney = Stance([[-0.5, -0.3, 0], [-0.5, 0.3, 0], [0.5, -0.3, 0.4], [0.5, 0.3, 0.4]],
                     [[1, 0, 0], [1, 0, 0], [-1, 0, 0], [-1, 0, 0]], 1.0)
    r = SupportSolver(chimney, box=5.0).query(np.array([1.0, 0.0]))
    assert r.status is SupportStatus.OPTIMAL
    assert r.point[0] == pytest.approx(chimney.centroid[0] + 5.0, abs=1e-6)


def test_contact_state_tolerances():
    n = np.array([[0, 0, 1.0]] * 4)
    mu = np.array([0.5, 0.5, 0.5, 0.0])
    f = np.array([[0, 0, 1e-8], [0.5 - 1e-7, 0, 1.0], [0.4, 0, 1.0], [0, 0, 1.0]])
    assert contact_states(f, n, mu) == [ContactState.LIFTED, ContactState.SLIDING, ContactState.STICKING,
                                        ContactState.SLIDING]


@settings(max_examples=25, deadline=None)
@given(mu=hs.floats(0.05, 2.0), x=hs.floats(-100, 100), y=hs.floats(-100, 100), z=hs.floats(-10, 10))
def test_flat_triangle_support_is_its_vertex(mu, x, y, z):
    st = Stance([[x, y, z], [x + 1, y, z], [x, y + 1, z]], [[0, 0, 1]] * 3, mu)
    r = SupportSolver(st).query(np.array([1.0, 0.2]))
    assert r.status is SupportStatus.OPTIMAL
    np.testing.assert_allclose(r.point, [x + 1, y], atol=1e-6 * max(1, abs(x), abs(y)))
    assert r.states == (ContactState.LIFTED, ContactState.STICKING, ContactState.LIFTED)


def test_the_solver_gets_the_same_matrix_as_conic_data_and_scipy_still_works(monkeypatch):
    """The light CSC arrays handed to Clarabel are the matrix `conic_data` shows; a Clarabel that
    rejects them (a version wanting more of scipy) gets the scipy matrix and answers the same."""
    import solver.socp as socp
    from solver.support_problem import CscArrays

    st = Stance([[0, 0, 0], [1, 0, 0.1], [0, 1, 0], [0.3, 0.4, 0.2]], [[0, 0, 1], [0.2, 0, 1], [0, 0.1, 1], [0, 0, 1]],
                [0.5, 0.0, 0.4, 0.6])
    s = SupportSolver(st, box=3.0)
    a, _, _ = s.conic_data
    light = s._A
    assert isinstance(light, CscArrays)
    assert np.array_equal(light.to_scipy().toarray(), a.toarray()) and light.nnz == a.nnz
    assert light.has_canonical_format and a.has_sorted_indices
    before = s.query(np.array([0.6, 0.8]))

    real = clarabel.DefaultSolver

    def picky(P, q, A, *rest):
        if isinstance(A, CscArrays):
            raise AttributeError("'CscArrays' object has no attribute 'tocsc'")
        return real(P, q, A, *rest)

    monkeypatch.setattr(socp.clarabel, "DefaultSolver", picky)
    s2 = SupportSolver(st, box=3.0)
    after = s2.query(np.array([0.6, 0.8]))
    assert after.status is before.status is SupportStatus.OPTIMAL
    assert abs(after.value - before.value) <= 1e-9


def test_row_states_on_plain_floats_are_state_codes_to_the_bit():
    """The plain-float state codes of a round's rows equal numpy's, also at the thresholds (a summation order
    that differs from einsum's would flip some of these near-threshold rows)."""
    from solver.contact_state import LIFT_TOL, SLIDE_TOL, row_states, state_codes

    rng = np.random.default_rng(5)
    k, m = 4, 6000
    n = rng.normal(size=(k, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    mu = rng.uniform(0.2, 1.0, k)
    t = np.cross(n, [0.3, 0.5, 0.8])
    t /= np.linalg.norm(t, axis=1)[:, None]
    fn = rng.uniform(0, 1, (m, k))
    # tangential parts at mu fn (1 - SLIDE_TOL |f| / fn ...) give margins next to the sliding threshold
    eps = rng.choice([-1.0, 1.0], (m, k)) * 10.0 ** rng.uniform(-16, -3, (m, k))
    ft = mu * fn
    for _ in range(3):  # margin mu fn - |f_t| = SLIDE_TOL |f| (1 + eps): a fixed point, a few steps suffice
        ft = mu * fn - SLIDE_TOL * np.hypot(fn, ft) * (1 + eps)
    f = fn[..., None] * n + ft[..., None] * t
    f[rng.random((m, k)) < 0.1] *= LIFT_TOL  # some near the lift threshold
    duals = rng.uniform(0, 1e-4, (m, k))
    rows = np.concatenate((np.zeros((m, 1)), f.reshape(m, -1), duals), axis=1).tolist()
    for lo in range(0, m, 24):  # rounds of at most ROW_LOOP rows take the plain-float path
        chunk = rows[lo : lo + 24]
        a = np.array(chunk)
        want = [tuple(r) for r in state_codes(a[:, 1 : 1 + 3 * k].reshape(-1, k, 3), n, mu).tolist()]
        assert row_states(chunk, n, mu, 1) == want
        want = [tuple(r) for r in state_codes(a[:, 1 : 1 + 3 * k].reshape(-1, k, 3), n, mu, a[:, 1 + 3 * k :]).tolist()]
        assert row_states(chunk, n, mu, 1, duals=1 + 3 * k) == want


#: Found by bench/fuzz.py (seed 9): eight contacts, mu = 1e-3, a weight of 1e9 N.
LOW_FRICTION = {
    "contacts": [
        {"position": [23.643249400513433, 900.9273926518706, 0.0], "normal": [15.779262482722288, -116.17590633762474, 993.1033046275361]},
        {"position": [-711.6807745607325, 897.2988942744877, 0.0], "normal": [-297.07543846750167, -97.71667826945807, 949.8408470092896]},
        {"position": [-376.3370959790291, -153.3471020548487, 0.0], "normal": [3.237243255242397, -109.57674597063698, 993.9730665358056]},
        {"position": [655.4051876408835, -181.60172726167744, 0.0], "normal": [432.84580225069436, 336.7348573195845, 836.2141755195927]},
        {"position": [99.18737534611898, -944.8817735138632, 0.0], "normal": [-654.3135525913215, -455.89557153084456, 603.3514753059683]},
        {"position": [507.02621734961315, 76.28662643855644, 0.0], "normal": [-68.7696005631715, -166.1241541729848, 983.7039734791623]},
        {"position": [-340.5365670018157, 576.8574068568087, 0.0], "normal": [84.82926103292584, 86.29002134746962, 992.6520179239354]},
        {"position": [-393.61034141671, -93.00422103869698, 0.0], "normal": [612.0862161383694, -321.3901810420009, 722.5363766227989]},
    ],
    "mu": 0.001, "weight": 1e9,
}


@pytest.mark.parametrize("scaled", [True, False])
def test_a_low_friction_contact_does_not_pull_by_the_residual_over_mu(scaled, monkeypatch):
    # In the cone row mu n.f >= |f_t| the solver's residual eps lets n.f reach -eps / mu: at
    # mu = 1e-3, -1.1e-6 of the weight here. The scaled rows keep it within eps / SCALED_CONE_MU;
    # without them (the planted error) the pull must be seen.
    import solver.support_problem as sp
    from solver import compute_region
    from tests.contract import check_vertices

    if not scaled:
        monkeypatch.setattr(sp, "SCALED_CONE_MU", 0.0)
    reg = compute_region({**LOW_FRICTION, "method": "socp", "tolerance": 0.25, "directions": 40})
    d = reg.to_dict()
    assert d["status"] == "bounded"
    st = reg.stance
    f = np.array([v["forces"] for v in d["socp"]["vertices"]])  # (points, k, 3), N
    pull = -float(np.einsum("pkj,kj->pk", f, st.normals).min()) / st.weight
    if scaled:
        assert pull < 1e-7, pull
        check_vertices(st, d)
    else:
        assert pull > 1e-6, pull
