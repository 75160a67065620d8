r"""Type-3 candidate curves of :math:`\tilde{\mathcal R}` (Or & Rimon, Corollary IV.3.3): all three contacts sliding.

:math:`f_i = c_i u_i(\phi_i)` on the cone boundaries (5), with (3) :math:`D = \det[H_1u_1\ H_2u_2\
H_3u_3] = 0` (zero vertical moment) and (7) :math:`G = \det[E_1l_1\ E_2l_2\ E_3l_3] = 0` (the lines
:math:`l_{i0}` concurrent): a one-dimensional set in :math:`(\phi_1, \phi_2, \phi_3)`. It is sampled
by fixing one angle and solving a degree-4 trigonometric polynomial for the next (grid brackets and
safeguarded Newton, all at once), projected onto by minimum-norm Newton, and its tangent is carried to
the COM in closed form. Normalised frame and forces in weights, as in :mod:`solver.analytic_curves`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from solver.analytic_curves import _C1, _C2, Candidate, _cross
from solver.analytic_roots import FIT, all_roots, rows_matmul
from solver.analytic_rows import _XB, _cofactors, _evaluate

__all__ = ["Evaluated", "Type3Curve", "type3_candidates"]

FloatArray = NDArray[np.float64]
#: What :meth:`Type3Curve.evaluate` returns: COM points, forces, feasibility, tangents in angle space and of the COM.
Evaluated = tuple[FloatArray, FloatArray, NDArray[np.bool_], FloatArray, FloatArray]


def _trig_vec(phi: FloatArray) -> FloatArray:
    r""":math:`P = (\cos\phi, \sin\phi, 1)`, shape ``(..., 3)``."""
    out = np.ones((*phi.shape, 3))
    out[..., 0] = np.cos(phi)
    out[..., 1] = np.sin(phi)
    return out


#: The trigonometric vectors at the 9 sample angles of a degree-4 polynomial's coefficients.
_P9 = _trig_vec(2 * np.pi * np.arange(9) / 9)


#: Columns per matrix product in :func:`_p9_product`: 9 x 8000 x 3 stays below OpenBLAS's
#: multithreading threshold (see :data:`solver.analytic_roots._ROWS`).
_COLS = 8000


def _p9_product(cols: FloatArray) -> FloatArray:
    """``_P9 @ cols`` for ``cols (3, m)``, in blocks of :data:`_COLS` columns.

    Each entry is the same 3-term product of the BLAS kernel as in the per-row stacked product
    ``_P9 @ a`` (``a (N, 3, 3)``), which it replaces (one call instead of one per row).
    """
    if cols.shape[1] <= _COLS:
        return np.asarray(_P9 @ cols)
    return np.concatenate([_P9 @ cols[:, i:i + _COLS] for i in range(0, cols.shape[1], _COLS)], axis=1)


def _sample_rows(stack: tuple[FloatArray, ...], tri: NDArray[np.intp], axis: NDArray[np.intp], phi_a: FloatArray
                 ) -> tuple[FloatArray, NDArray[np.intp]]:
    r"""Curve points with :math:`\phi_a` fixed, for rows of curves ``tri`` and axes ``axis`` (:meth:`Type3Curve.sample`).

    ``stack`` holds each curve's :math:`K_i`, :math:`K_b`, :math:`K_c`, :math:`L_i` ``(T, 3, 3, 3)``
    and the cross products of :math:`K_b`, :math:`K_c` (and of the *L*) columns ``(T, 3, 9, 3)``,
    so that many curves are sampled in one pass. Returns the points and the curve of each.
    """
    if len(phi_a) == 0:
        return np.zeros((0, 3)), np.zeros(0, np.intp)
    k_mat, kb, kc, l_mat, ck, cl = stack
    which = tri * 3 + axis
    kar, lar = k_mat.reshape(-1, 9)[which].T, l_mat.reshape(-1, 9)[which].T  # component rows (9, N): row 3 i + d
    pc_, ps_ = np.cos(phi_a), np.sin(phi_a)
    wa = (kar[0::3] * pc_ + kar[1::3] * ps_ + kar[2::3]).T.copy()  # (N, 3): H_a u_a = K_a P_a
    va = (lar[0::3] * pc_ + lar[1::3] * ps_ + lar[2::3]).T.copy()  # L_a P_a
    # A[n, j, k] = det[wa, K_b[:, j], K_c[:, k]] (and B likewise)
    amat = np.einsum("nk,njk->nj", wa, ck[tri, axis]).reshape(-1, 3, 3)
    bmat = np.einsum("nk,njk->nj", va, cl[tri, axis]).reshape(-1, 3, 3)
    # A^T P_b and B^T P_b at the 9 sample angles, for every row at once: one matrix product (9, 3) x (3, 6N)
    n = len(amat)
    pab = _p9_product(np.concatenate([amat, bmat]).transpose(1, 0, 2).reshape(3, -1)).reshape(9, 2, n, 3)
    pa, pb = pab[:, 0], pab[:, 1]  # (9, N, 3)
    q0 = pa[..., 1] * pb[..., 2] - pa[..., 2] * pb[..., 1]  # q = (A^T P_b) x (B^T P_b)
    q1 = pa[..., 2] * pb[..., 0] - pa[..., 0] * pb[..., 2]
    q2 = pa[..., 0] * pb[..., 1] - pa[..., 1] * pb[..., 0]
    f = (q0 ** 2 + q1 ** 2 - q2 ** 2).T.copy()  # (N, 9), C-ordered for the product below
    rows, phi_b = all_roots(rows_matmul(f, FIT))
    ar, tr = axis[rows], tri[rows]
    # Per root, component rows (9, R) of its curve's K_b, K_c and B (row-major 3 x 3).
    which = which[rows]
    kbr, kcr = kb.reshape(-1, 9)[which].T, kc.reshape(-1, 9)[which].T
    br = bmat.reshape(-1, 9)[rows].T
    pc_, ps_ = np.cos(phi_b), np.sin(phi_b)
    gb = pc_ * br[0:3] + ps_ * br[3:6] + br[6:9]  # G = gb . P_c
    # (3) in closed form: alpha cos + beta sin + gamma = 0; keep the solutions of (7).
    kbp = kbr[0::3] * pc_ + kbr[1::3] * ps_ + kbr[2::3]  # K_b P_b
    war = wa[rows].T
    cr = war[_C1] * kbp[_C2] - war[_C2] * kbp[_C1]  # K_a P_a x K_b P_b
    al, be, ga = cr[0] * kcr[0:3] + cr[1] * kcr[3:6] + cr[2] * kcr[6:9]
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.arccos(-ga / np.hypot(al, be))
    base = np.arctan2(be, al)
    cand = np.stack([base - d, base + d])  # (2, R)
    gval = gb[0] * np.cos(cand) + gb[1] * np.sin(cand) + gb[2]
    ok2 = np.isfinite(cand) & (np.abs(gval) <= 1e-6 * np.sqrt(gb[0] * gb[0] + gb[1] * gb[1] + gb[2] * gb[2]))
    ok2[1] &= d > 1e-9  # a double root once
    ii, jj = np.nonzero(ok2.T)  # root by root, as the points come
    a_i = ar[ii]
    out = np.empty((len(ii), 3))
    at = np.arange(len(ii))
    out[at, a_i] = phi_a[rows[ii]]
    out[at, (a_i + 1) % 3] = phi_b[ii]
    out[at, (a_i + 2) % 3] = cand[jj, ii]
    return out, tr[ii]


#: Gradient pairs (D, D), (D, G), (G, G) of the 2 x 2 normal matrix in :meth:`Type3Curve.project`.
_GI, _GJ = np.array([0, 0, 1]), np.array([0, 1, 1])


class Type3Curve:
    r"""Equations (3) and (7) of one triplet: sampling, projection onto the curve, forces.

    With :math:`P_i = (\cos\phi_i, \sin\phi_i, 1)` everything is linear in :math:`P_i`:
    :math:`u_i = U_i P_i` (5), :math:`H_i u_i = K_i P_i` (3) and :math:`E_i l_i/\mu_i = L_i P_i`
    (7), so :math:`D = \det[K_1P_1\ K_2P_2\ K_3P_3]` and :math:`G = \det[L_1P_1\ L_2P_2\ L_3P_3]`.

    Parameters
    ----------
    x, n, s, t, mu
        Normalised positions, normals, tangents (3, 3) and friction coefficients (3,).
    frame
        :math:`(s_o, t_o, n_o)` of the base plane.
    """

    def __init__(self, x: FloatArray, n: FloatArray, s: FloatArray, t: FloatArray, mu: FloatArray,
                 frame: tuple[FloatArray, FloatArray, FloatArray]) -> None:
        so, to, no = frame
        mu3 = np.asarray(mu, float)[:, None]
        # U[i] columns (mu s, mu t, n); M[i] columns (s, t, -mu n): the tangent-plane normal.
        self.x = np.asarray(x, float)
        self.u_mat = np.stack([mu3 * s, mu3 * t, n], axis=2)
        # the columns of u_mat as component rows (9, 1), for _evaluate
        u9 = self.u_mat.reshape(9, 3)
        self._u_rows = (u9[:, 0:1], u9[:, 1:2], u9[:, 2:3])
        h = np.zeros((3, 3, 3))
        h[:, 0, 0] = h[:, 1, 1] = 1.0
        h[:, 2, 0], h[:, 2, 1] = -self.x[:, 1], self.x[:, 0]
        self.k_mat = h @ self.u_mat
        # E_i l = (l . s_o, l . t_o, l . (n_o x x_i)) and l = n_o x m.
        e = np.empty((3, 3, 3))
        e[:, 0], e[:, 1], e[:, 2] = so, to, _cross(no, self.x)
        ell = _cross(no, np.stack([s, t, -mu3 * n], axis=1))  # (contact, column, xyz)
        self.l_mat = e @ ell.transpose(0, 2, 1)
        # columns j of K_i and L_i as component rows (18, 1), D's then G's, for :meth:`project` and _evaluate
        kl = np.concatenate([self.k_mat.reshape(9, 3), self.l_mat.reshape(9, 3)])
        self._kl_rows = (kl[:, 0:1], kl[:, 1:2], kl[:, 2:3])
        self._xf = self.x[:, _XB].reshape(18, 1)  # the positions _moments reads
        # For sampling (_sample_rows): K_a, K_b, K_c and the cross products of the columns of K_b, K_c.
        nb, nc = [1, 2, 0], [2, 0, 1]
        kb, kc, lb, lc = self.k_mat[nb], self.k_mat[nc], self.l_mat[nb], self.l_mat[nc]
        ck = _cross(kb.transpose(0, 2, 1)[:, :, None, :], kc.transpose(0, 2, 1)[:, None, :, :]).reshape(3, 9, 3)
        cl = _cross(lb.transpose(0, 2, 1)[:, :, None, :], lc.transpose(0, 2, 1)[:, None, :, :]).reshape(3, 9, 3)
        self._stack = (self.k_mat[None], kb[None], kc[None], self.l_mat[None], ck[None], cl[None])

    def sample(self, samples: int) -> FloatArray:
        r"""Points :math:`(\phi_1, \phi_2, \phi_3)` of (3) and (7), shape ``(n, 3)``.

        The curve is sampled three times, with each :math:`\phi_a` in turn fixed at
        ``samples`` values (all three at once). With :math:`\phi_a` fixed (and *b*, *c* the
        other two, cyclically), both determinants are bilinear: :math:`D = P_b^T A P_c`,
        :math:`G = P_b^T B P_c`. Hence :math:`P_c \propto q = (A^T P_b) \times (B^T P_b)`, which
        is of the form :math:`(\cos, \sin, 1)` iff :math:`F(\phi_b) = q_1^2 + q_2^2 - q_3^2 = 0`,
        a trigonometric polynomial of degree 4: its coefficients come from 9 samples, its
        roots from sign changes of :math:`F` and (double roots) of :math:`F'` on a grid,
        refined by Newton (:func:`~solver.analytic_roots.all_roots`). Finally :math:`\phi_c` is re-solved from (3)
        in closed form (so :math:`\tau_z = 0` to rounding) and kept where (7) holds.
        """
        phi_a = np.linspace(0.0, 2 * np.pi, samples, endpoint=False)
        return self.sample_at([phi_a, phi_a, phi_a])

    def sample_at(self, values: list[FloatArray]) -> FloatArray:
        r"""All curve points with :math:`\phi_a` at the given values, for each axis ``a`` (see :meth:`sample`)."""
        axis = np.concatenate([np.full(len(v), a, np.intp) for a, v in enumerate(values)])
        phi_a = np.concatenate([np.asarray(v, float) for v in values])
        return _sample_rows(self._stack, np.zeros(len(axis), np.intp), axis, phi_a)[0]

    def project(self, phi: FloatArray, iterations: int = 3) -> tuple[FloatArray, NDArray[np.bool_]]:
        r"""Nearest curve points to guesses ``phi (n, 3)``: minimum-norm Newton on (D, G) = 0.

        Each step solves :math:`J\delta = -(D, G)` with :math:`\delta = J^T (J J^T)^{-1}(\dots)`
        (2 x 2 by hand), until every step is below 1e-9 (quadratic convergence: the next one would
        be ~1e-18; at most ``iterations`` steps). A point converged where its residuals
        :math:`(D, G)`, evaluated at the point returned (after the last step), are at rounding level.
        Returns the points and a mask of those that converged.
        """
        phi = np.array(phi, float)
        m0, m1, m2 = (col.reshape(2, 3, 3, 1) for col in self._kl_rows)
        with np.errstate(invalid="ignore", divide="ignore"):
            last = iterations <= 0
            while True:
                cw, sw = np.cos(phi).T[None, :, None, :], np.sin(phi).T[None, :, None, :]
                w = m0 * cw + m1 * sw + m2  # (2, 3, 3, n): K_i P_i and L_i P_i (layout of _evaluate)
                xs = _cofactors(w)  # w_{i+1} x w_{i+2}
                r0 = w[:, 0] * xs[:, 0]
                res = r0[:, 0] + r0[:, 1] + r0[:, 2]  # (D, G) at phi
                if last:
                    break  # the residuals judged are those of the points returned
                dw = m1 * cw - m0 * sw
                p = dw * xs
                grad = p[:, :, 0] + p[:, :, 1] + p[:, :, 2]  # (2, 3, n)
                gd, gg = grad[0], grad[1]
                mm = grad[_GI] * grad[_GJ]
                m11, m12, m22 = mm[:, 0] + mm[:, 1] + mm[:, 2]  # gd.gd, gd.gg, gg.gg
                det = m11 * m22 - m12 * m12
                y1 = (res[1] * m12 - res[0] * m22) / det
                y2 = (res[0] * m12 - res[1] * m11) / det
                step = (y1 * gd + y2 * gg).T
                phi = phi + step
                iterations -= 1
                # Every step below 1e-9 (NaN rows stop too: they fail the test below), or the steps
                # spent: the residuals at the new points, then stop.
                last = iterations <= 0 or not (np.abs(step) > 1e-9).any()
            ww = w * w
            nrm = np.sqrt(ww[:, :, 0] + ww[:, :, 1] + ww[:, :, 2])  # (2, 3, n)
            scale = nrm[:, 0] * nrm[:, 1] * nrm[:, 2]
            ok = ((np.abs(res[0]) <= 1e-12 * scale[0]) & (np.abs(res[1]) <= 1e-9 * scale[1])
                  & np.isfinite(phi).all(axis=1))
        phi = np.ascontiguousarray(phi)
        return phi, ok

    def forces(self, phi: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        r"""COM points ``(n, 2)``, forces ``(n, 3, 3)`` and feasibility ``c_i > 0`` of curve points.

        :math:`f_i = c_i u_i(\phi_i)` with :math:`\sum c_i u_i = e` (Cramer's rule); feasible
        also needs :math:`|\tau_z| \le` :data:`TAU_TOL` (degenerate solutions of (3) with all
        :math:`u_{i,x} = 0`, say, have :math:`D = 0` but :math:`\tau_z \ne 0`).
        """
        pts, f, keep, _, _ = self.evaluate(phi, tangents=False)
        return pts, f, keep

    def tangents(self, phi: FloatArray) -> tuple[FloatArray, FloatArray]:
        r"""Tangents of the curve at points ``phi (n, 3)``: in angle space ``(n, 3)`` and of the COM ``(n, 2)``.

        See :meth:`evaluate`.
        """
        _, _, _, tphi, dx = self.evaluate(phi)
        return tphi, dx

    def evaluate(self, phi: FloatArray, tangents: bool = True
                 ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], FloatArray, FloatArray]:
        r"""COM points, forces, feasibility and (optionally) tangents of curve points ``phi (n, 3)``, at once.

        Forces: :math:`f_i = c_i u_i` with :math:`\sum c_i u_i = e`, by Cramer's rule on the
        cofactors :math:`X_i = u_{i+1} \times u_{i+2}`: :math:`c_i = e\cdot X_i / \det U`;
        feasible iff every :math:`c_i > 0` and :math:`|\tau_z| \le` :data:`TAU_TOL` (degenerate
        solutions of (3) with all :math:`u_{i,x} = 0`, say, have :math:`D = 0` but :math:`\tau_z
        \ne 0`). Tangent in angle space: :math:`t_\phi = \nabla D \times \nabla G`. Along it
        :math:`f_i = c_i u_i` moves by :math:`df_i = dc_i\, u_i + c_i t_i u_i'` with
        :math:`U\, dc = -\sum_i t_i c_i u_i'` (differentiating :math:`U c = e`; the same
        cofactors), and the COM by the linear map :func:`~solver.analytic_curves.com_of` of :math:`df`: closed form, no
        finite differences. Forces are zero on infeasible rows; tangents are NaN when not asked.
        """
        return _evaluate(self._xf, self._u_rows, self._kl_rows, phi, tangents)

    def lifted_angles(self, phi: FloatArray, lifted: int) -> FloatArray:
        r"""The angles :math:`\phi_l` at which the curve passes through a tipping segment's end ``phi`` (3,).

        At the end the two other contacts' forces :math:`c_iu_i + c_ju_j = e` (on their cone
        boundaries, :math:`\tau_z = 0`) solve the balance with :math:`c_l = 0`: the columns
        :math:`K_iP_i`, :math:`K_jP_j` are dependent, so :math:`D = 0` for *every*
        :math:`\phi_l`. :math:`G = \det[L_1P_1\ L_2P_2\ L_3P_3] = g\cdot P_l` is linear in
        :math:`P_l`: the curve meets the end at the (at most two) roots of
        :math:`g_1\cos\phi_l + g_2\sin\phi_l + g_3 = 0`, in closed form. Returns them (possibly none).
        """
        end = np.array(phi, float)
        end[lifted] = np.nan
        return np.asarray(self.tip_ends(end[None])[:, lifted])

    def tip_ends(self, tips: FloatArray) -> FloatArray:
        r"""The curve's points at tipping segments' ends ``tips (m, 3)`` (NaN: the lifted contact), all at once.

        :meth:`lifted_angles` of every row in one pass: the curve passes where
        :math:`G = g\cdot P_l = 0`, :math:`g = L_l^T (L_iP_i \times L_jP_j)`, i.e. at
        :math:`\phi_l = \operatorname{atan2}(g_2, g_1) \mp \arccos(-g_3/\|(g_1, g_2)\|)` where
        :math:`\|(g_1, g_2)\| > |g_3|`. Rows with other than one NaN have no such points; each row's
        two roots come in turn.
        """
        tips = tips[np.isnan(tips).sum(axis=1) == 1]
        if not len(tips):
            return np.zeros((0, 3))
        lost = np.argmax(np.isnan(tips), axis=1)
        i, j = (lost + 1) % 3, (lost + 2) % 3
        at = np.arange(len(tips))

        def column(c: NDArray[np.intp]) -> FloatArray:
            ang = tips[at, c]
            vec = np.stack([np.cos(ang), np.sin(ang), np.ones(len(ang))], axis=1)
            return np.asarray((self.l_mat[c] @ vec[:, :, None])[:, :, 0])

        g = (self.l_mat[lost].transpose(0, 2, 1) @ _cross(column(i), column(j))[:, :, None])[:, :, 0]
        r = np.hypot(g[:, 0], g[:, 1])
        has = np.flatnonzero(r > np.abs(g[:, 2]))
        base, d = np.arctan2(g[has, 1], g[has, 0]), np.arccos(-g[has, 2] / r[has])
        out = np.repeat(tips[has], 2, axis=0)
        out[np.arange(len(out)), np.repeat(lost[has], 2)] = np.stack([base - d, base + d], axis=1).ravel()
        return out

    def candidate(self, phi: FloatArray) -> Candidate | None:
        """The feasible curve points of ``phi`` as a type-3 :class:`Candidate` (None if none)."""
        pts, f, keep = self.forces(phi)
        if not np.any(keep):
            return None
        return Candidate(3, -1, pts[keep], f[keep], ("sliding", "sliding", "sliding"), phi[keep])


def type3_candidates(
    x: FloatArray, n: FloatArray, s: FloatArray, t: FloatArray, mu: FloatArray,
    frame: tuple[FloatArray, FloatArray, FloatArray], samples: int = 64,
) -> Candidate | None:
    r"""Samples of the type-3 curves: all three forces on their cone boundaries (Corollary IV.3.3).

    :math:`f_i = c_i u_i(\phi_i)` with (3) :math:`\det[H_1u_1\ H_2u_2\ H_3u_3] = 0` (zero vertical
    moment) and (7) :math:`\det[E_1l_1\ E_2l_2\ E_3l_3] = 0` (the lines :math:`l_{i0}` concurrent).
    The 1-D solution set is sampled three times, parametrised by each :math:`\phi_i` in turn
    (``samples`` values each, :meth:`Type3Curve.sample_by`), so that no branch is sampled only
    where it is steep in its parameter. The :math:`c_i` come from :math:`\sum c_i u_i = e`
    (Cramer's rule); only :math:`c_i > 0` is kept. The candidate carries the angles ``phi``
    so that callers can refine it (:meth:`Type3Curve.project`).

    Examples
    --------
    >>> x = np.array([[-0.5, -0.3, 0.0], [0.5, -0.3, 0.0], [0.0, 0.6, 0.0]])
    >>> n = np.array([[0.2, 0.0, 1.0], [-0.2, 0.0, 1.0], [0.0, -0.3, 1.0]])
    >>> n /= np.linalg.norm(n, axis=1)[:, None]
    >>> s = np.array([[n[i, 2], 0.0, -n[i, 0]] for i in range(3)])
    >>> s /= np.linalg.norm(s, axis=1)[:, None]
    >>> t = np.cross(n, s)
    >>> frame = (np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]))
    >>> c = type3_candidates(x, n, s, t, np.full(3, 0.5), frame)
    >>> c is not None and bool(np.allclose(c.forces.sum(axis=1), [0, 0, 1]))
    True
    """
    cur = Type3Curve(x, n, s, t, mu, frame)
    phi = cur.sample(samples)
    return cur.candidate(phi) if phi.size else None
