r"""The type-3 curve's closed forms on component rows: forces, COM and tangents of many points at once.

:meth:`solver.analytic_type3.Type3Curve.evaluate` and :func:`solver.analytic_batch.evaluate_many`
run here. For angles :math:`\phi` of the three sliding contacts, :math:`u_i(\phi_i)` are the cone
boundary rays (5), the magnitudes :math:`c_i` the cofactors of :math:`[u_1\ u_2\ u_3]` over its
determinant (force balance), the COM the moments of the forces; the tangent of the curve in angle
space is the cross product of the gradients of (3) and (7), carried to the COM by differentiating
the same closed forms. Normalised frame and forces in weights, as in :mod:`solver.analytic_curves`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from solver.analytic_curves import _C1, _C2, TAU_TOL

__all__: list[str] = []  # kernels of solver.analytic_type3 and solver.analytic_batch

FloatArray = NDArray[np.float64]

#: Arrays of points are laid out "structure of arrays": ``(3, 3, n)`` is row *i* (a contact's
#: vector), component *d*, point; two matrices (D's and G's) stack to ``(2, 3, 3, n)``. Every
#: operation then runs along the points (a long inner loop) rather than over 3-vectors.
#: Force components *a* and the positions :math:`x_{i,b}` they multiply in :func:`_moments` (contact-major rows).
_FA, _XB = np.array([2, 2, 0, 1, 1, 0]), np.array([0, 1, 2, 2, 0, 1])
_FROWS = (3 * np.arange(3)[:, None] + _FA).ravel()


def _cofactor_index(blocks: int) -> tuple[NDArray[np.intp], ...]:
    r"""Row indices for :func:`_cofactors` into flattened rows ``(9 blocks, n)``.

    Of row *i*, component *c* of :math:`w_{i+1}\times w_{i+2}`, in each block of 9 rows (one 3 x 3
    matrix per block).
    """
    i, c = np.divmod(np.arange(9), 3)
    i1, i2, c1, c2 = (i + 1) % 3, (i + 2) % 3, (c + 1) % 3, (c + 2) % 3
    off = 9 * np.repeat(np.arange(blocks), 9)
    return tuple(np.tile(v, blocks) + off for v in (i1 * 3 + c1, i2 * 3 + c2, i1 * 3 + c2, i2 * 3 + c1))


_COF = {9: _cofactor_index(1), 18: _cofactor_index(2)}


def _cofactors(w: FloatArray) -> FloatArray:
    r"""Rows :math:`w_{i+1}\times w_{i+2}` (the cofactors of 3 x 3 matrices' rows), ``(3, 3, n)`` or ``(2, 3, 3, n)``.

    The same products and difference as :func:`~solver.analytic_curves._cross` of the cyclically
    shifted rows, from four gathers of whole rows (along the first axis, where a gather is cheapest).
    """
    flat = w.reshape(math.prod(w.shape[:-1]), w.shape[-1])
    i1, i2, i3, i4 = _COF[len(flat)]
    return np.asarray(flat[i1] * flat[i2] - flat[i3] * flat[i4]).reshape(w.shape)


def _sum3(a: FloatArray) -> FloatArray:
    """Sum over axis 0 of length 3 in order, ``(a0 + a1) + a2``: numpy's order for a reduction of 3 terms."""
    return np.asarray(a[0] + a[1] + a[2])


def _moments(xf: FloatArray, forces: FloatArray) -> tuple[FloatArray, FloatArray]:
    r"""COM :math:`(-\tau_y, \tau_x)` ``(2, n)`` and :math:`\tau_z` ``(n,)`` of forces (component rows ``(9, n)``).

    :math:`-\tau_y = \sum_i (f_{iz}x_{ix} - f_{ix}x_{iz})`, :math:`\tau_x = \sum_i (f_{iz}x_{iy} - f_{iy}x_{iz})`,
    :math:`\tau_z = \sum_i (x_{ix}f_{iy} - x_{iy}f_{ix})`: the six sums over the contacts from one product.
    ``xf`` holds the positions :math:`x_{i,b}` the rows :data:`_FROWS` meet, ``(18, 1 or n)``.
    """
    m = _sum3((forces[_FROWS] * xf).reshape(3, 6, -1))
    return m[:2] - m[2:4], m[4] - m[5]


def _evaluate(x: FloatArray, u_cols: tuple[FloatArray, ...], kl_cols: tuple[FloatArray, ...], phi: FloatArray,
              tangents: bool) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], FloatArray, FloatArray]:
    """:meth:`Type3Curve.evaluate` on one curve's matrices, or on each row's own (many curves at once).

    ``x`` is ``(18, 1 or n)`` (the positions :func:`_moments` reads), the columns of :math:`U_i`
    ``(9, 1 or n)`` (row ``3 i + d``: contact *i*, component *d*), those of :math:`K_i, L_i`
    ``(18, 1 or n)`` (D's, then G's): every product below broadcasts along the points.

    Arrays of points are laid out "structure of arrays": ``(3, 3, n)`` is row *i* (a contact's
    vector), component *d*, point; two matrices (D's and G's) stack to ``(2, 3, 3, n)``. Every
    operation then runs along the points (a long inner loop) rather than over 3-vectors, and the
    sums over three terms are written out in numpy's order, ``(a0 + a1) + a2``, so that the
    results are those of the per-point formulas to the bit.
    """
    n = len(phi)
    cs, sn = np.cos(phi), np.sin(phi)
    cb, sb = cs.T[:, None, :], sn.T[:, None, :]  # (contact, 1, n)
    u0, u1, u2 = (col.reshape(3, 3, -1) for col in u_cols)
    u = cb * u0 + sb * u1 + u2  # (3, 3, n): u_i(phi_i)
    xs = _cofactors(u)  # cofactor rows X_i
    det = u[0, 0] * xs[0, 0] + u[0, 1] * xs[0, 1] + u[0, 2] * xs[0, 2]
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        c = xs[:, 2] / det  # (3, n)
        pos = (c > 0) & (c < np.inf)  # every c_i > 0 and finite
        keep = pos[0] & pos[1] & pos[2]
        f = (np.where(keep, c, 0.0)[:, None, :] * u).reshape(9, n)
        # D = 0 implies tau_z = 0 only if the rows (u_x), (u_y) are independent: check it.
        pts, tau_z = _moments(x, f)
        keep &= np.abs(tau_z) <= TAU_TOL
        forces = np.ascontiguousarray(f.T).reshape(n, 3, 3)
        if not tangents:
            return pts.T.copy(), forces, keep, np.full((n, 3), np.nan), np.full((n, 2), np.nan)
        m0, m1, m2 = (col.reshape(2, 3, 3, -1) for col in kl_cols)
        cw, sw = cb[None], sb[None]
        w = m0 * cw + m1 * sw + m2  # (2, 3, 3, n): K_i P_i and L_i P_i
        dw = m1 * cw - m0 * sw
        p = dw * _cofactors(w)
        gd, gg = p[:, :, 0] + p[:, :, 1] + p[:, :, 2]  # (3, n) each: dD/dphi_i and dG/dphi_i
        tphi = gd[_C1] * gg[_C2] - gd[_C2] * gg[_C1]  # (3, n)
        du = cb * u1 - sb * u0
        ctp = (tphi * c)[:, None, :]
        q = ctp * du
        rhs = q[0] + q[1] + q[2]  # (3, n)
        r = xs * rhs
        dc = -(r[:, 0] + r[:, 1] + r[:, 2]) / det
        df = dc[:, None, :] * u + ctp * du
    return pts.T.copy(), forces, keep, tphi.T.copy(), _moments(x, df.reshape(9, n))[0].T.copy()
