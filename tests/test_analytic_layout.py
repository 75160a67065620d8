"""The type-3 kernels on component rows agree with the plain formulas they replace, to the bit where promised.

The evaluation kernels of :mod:`solver.analytic_type3` and :mod:`solver.analytic_roots` run on
"structure of arrays" layouts (points along the last axis) and write sums over 3 terms out in
numpy's order, so that the regions are bit-identical to the per-3-vector code they replaced. These
tests hold each kernel to an independent formula: ``numpy.cross`` for the cofactors, the COM as
:math:`(-\tau_y, \tau_x)` from ``numpy.cross``, the direct Fourier basis, Cramer's rule by
``numpy.linalg.solve``, the curve's tangent by finite differences, and many curves at once equal to
each alone.
"""

from __future__ import annotations

import numpy as np

from solver.analytic_batch import evaluate_many
from solver.analytic_pieces import curve_of
from solver.analytic_roots import _basis_rec, _fourier_basis
from solver.analytic_rows import _cofactors, _moments
from solver.analytic_type3 import _P9, _p9_product
from tests.test_analytic import random_tame


def test_cofactors_are_the_cross_products_of_the_shifted_rows() -> None:
    rng = np.random.default_rng(1)
    w = rng.normal(size=(2, 3, 3, 50))  # (matrix, row, component, point)
    rows = np.moveaxis(w, -1, 1)  # (matrix, point, row, component)
    want = np.cross(rows[:, :, [1, 2, 0]], rows[:, :, [2, 0, 1]])
    np.testing.assert_array_equal(np.moveaxis(_cofactors(w), -1, 1), want)  # same products: exact


def test_moments_are_the_com_and_the_vertical_moment() -> None:
    rng = np.random.default_rng(2)
    x, f = rng.normal(size=(3, 3)), rng.normal(size=(40, 3, 3))
    xf = x[:, [0, 1, 2, 2, 0, 1]].reshape(18, 1)
    pts, tau_z = _moments(xf, f.reshape(40, 9).T)
    tau = np.cross(x[None], f).sum(axis=1)
    np.testing.assert_allclose(pts.T, np.stack([-tau[:, 1], tau[:, 0]], axis=1), rtol=0, atol=1e-13)
    np.testing.assert_allclose(tau_z, tau[:, 2], rtol=0, atol=1e-13)


def test_basis_recurrence_is_the_fourier_basis_with_or_without_a_buffer() -> None:
    phi = np.random.default_rng(3).uniform(-7, 7, 300)
    rec = _basis_rec(phi)
    np.testing.assert_allclose(rec, _fourier_basis(phi).T, rtol=0, atol=1e-14)
    buf = np.empty((9, len(phi)))
    buf[0] = 1.0
    np.testing.assert_array_equal(_basis_rec(phi, buf), rec)


def _curves(seed: int, count: int):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        st = random_tame(rng, 3)
        cur = curve_of(st, (0, 1, 2))
        phi = cur.sample(16)
        if len(phi) >= 4:
            out.append((cur, phi))
    return out


def test_forces_solve_the_balance_and_tangents_follow_the_curve() -> None:
    for cur, phi in _curves(4, 5):
        pts, f, keep, tphi, dx = cur.evaluate(phi)
        u = np.einsum("ijk,nik->nij", cur.u_mat, np.stack([np.cos(phi), np.sin(phi), np.ones_like(phi)], 2))
        e = np.broadcast_to([0.0, 0.0, 1.0], (len(phi), 3))[..., None]
        c = np.linalg.solve(np.transpose(u, (0, 2, 1)), e)[..., 0]
        ok = np.all(c > 0, axis=1)
        assert np.all(keep <= ok)  # kept points have every c_i > 0 (and tau_z = 0 besides)
        np.testing.assert_allclose(f[keep], (c[:, :, None] * u)[keep], rtol=1e-9, atol=1e-12)
        # the tangent: moving the angles along t_phi keeps D = G = 0 to first order, and moves the COM by dx
        h = 1e-6
        step = tphi / np.linalg.norm(tphi, axis=1)[:, None]
        moved, conv = cur.project(phi[keep] + h * step[keep])
        near = conv & (np.linalg.norm(moved - phi[keep] - h * step[keep], axis=1) < 1e-9)
        if np.any(near):
            p1 = cur.evaluate(moved[near], tangents=False)[0]
            fd = (p1 - pts[keep][near]) / h
            want = dx[keep][near] / np.linalg.norm(tphi[keep][near], axis=1)[:, None]
            np.testing.assert_allclose(fd, want, rtol=1e-4, atol=1e-5)


def test_many_curves_at_once_are_each_curve_alone_to_the_bit() -> None:
    pairs = _curves(5, 4)
    curves, phis = [c for c, _ in pairs], [p for _, p in pairs]
    for tangents in (False, True):
        for (cur, phi), got in zip(pairs, evaluate_many(curves, phis, tangents), strict=True):
            for a, b in zip(got, cur.evaluate(phi, tangents), strict=True):
                np.testing.assert_array_equal(a, b)


def test_one_wide_product_is_the_per_row_product_to_the_bit() -> None:
    # _sample_rows evaluates A^T P_b for all rows by one (9, 3) x (3, 6N) product instead of N small
    # ones; the regions stay bit-identical only if BLAS computes each entry the same way in both.
    rng = np.random.default_rng(6)
    for n in (1, 7, 72, 1500, 3000):  # 3000 rows: several column blocks
        a = rng.normal(size=(n, 3, 3)) * 10.0 ** rng.uniform(-3, 3, (n, 3, 3))
        wide = _p9_product(a.transpose(1, 0, 2).reshape(3, -1)).reshape(9, n, 3).transpose(1, 0, 2)
        np.testing.assert_array_equal(wide, _P9 @ a)


def test_the_root_grid_wraps_by_a_mask() -> None:
    # all_roots finds a cell's next node by (c + 1) & (_GRID - 1): right only for a power of 2
    from solver.analytic_roots import _GRID

    assert _GRID > 0 and _GRID & (_GRID - 1) == 0
    cells = np.arange(_GRID)
    np.testing.assert_array_equal((cells + 1) & (_GRID - 1), np.roll(cells, -1))
