r"""The conic data of a stance's support query: the second-order cone program, built once.

For a horizontal direction *d* the support query is

.. math::

    h(d) = \max_{f_1..f_k,\ \tilde x} \; d \cdot \tilde x
    \quad\text{s.t.}\quad \sum_i f_i = -f_g = (0, 0, w),\;
    \sum_i x_i \times f_i = -\,x \times f_g,\; f_i \in \mathcal C_i,

the equilibrium condition (1) of Or & Rimon with the exact cones (2). With
:math:`f_g = (0, 0, -w)` the moment equation reads
:math:`\sum_i x_i \times f_i = w\,(\tilde x_y, -\tilde x_x, 0)`, so
:math:`\tilde x = J E^T \tau / w` with :math:`\tau = \sum_i x_i \times f_i` and
:math:`J = \begin{pmatrix}0 & -1\\ 1 & 0\end{pmatrix}`. The paper prints :math:`J^T` (section
IV-C); a single upward force under the contact shows that :math:`J` is the right sign.

The conic data are built once per stance with numpy in a normalised frame (centroid at the
origin, coordinates divided by the contacts' spread, forces divided by the weight); only the
objective ``q`` depends on the direction. The solver that answers the queries is
:class:`solver.socp.SupportSolver`.
"""

from __future__ import annotations

from typing import Any

import clarabel
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from solver.stance import Stance

__all__ = ["FRICTIONLESS_MU", "SupportProblem"]

FloatArray = NDArray[np.float64]

#: Friction coefficients below this are treated as frictionless (the cone is the normal ray).
FRICTIONLESS_MU = 1e-9


def _dense_to_csc(dense: FloatArray) -> Any:
    """CSC of a small dense matrix, built directly (scipy's dense path costs more than the solve)."""
    nz = dense.T != 0
    indptr = np.zeros(dense.shape[1] + 1, dtype=np.int64)
    np.cumsum(nz.sum(axis=1), out=indptr[1:])
    return sp.csc_matrix((dense.T[nz], np.nonzero(nz)[1], indptr), shape=dense.shape)


def _zero_csc(n: int) -> Any:
    """The empty ``n x n`` objective matrix (the support query is linear)."""
    return sp.csc_matrix((np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros(n + 1, dtype=np.int64)), shape=(n, n))


class SupportProblem:
    r"""The support query of one stance as Clarabel's conic data ``(P, A, b, cones)``.

    Parameters
    ----------
    stance
        The stance.
    box
        Optional half-width (m) of a square clip box centred at the contacts' centroid; the
        queries then answer for :math:`\tilde{\mathcal R} \cap \text{box}` (always bounded).
    com
        Optional fixed COM :math:`\tilde x` (m): the problem becomes the feasibility of that
        point.

    Notes
    -----
    Variables ``z = (f_1, ..., f_k, X, Y)`` in the normalised frame. Rows: the force balance
    and the moment balance (zero cone), the tangential rows of frictionless contacts (zero
    cone), their normal rows and the clip box (non-negative cone), and one second-order cone
    :math:`(\mu\, n_i\cdot f_i,\ s_i\cdot f_i,\ t_i\cdot f_i)` per frictional contact.

    Examples
    --------
    >>> st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, 0.5)
    >>> A, b, cones = SupportProblem(st).conic_data
    >>> A.shape, b.tolist()[:3]
    ((15, 11), [0.0, 0.0, 1.0])
    """

    def __init__(self, stance: Stance, box: float | None = None, com: FloatArray | None = None) -> None:
        self.stance = stance
        self.box = box
        self.com = com
        self.origin = stance.centroid[:2].copy()
        self._ox, self._oy = float(self.origin[0]), float(self.origin[1])
        self.scale = stance.scale
        self.n_vars = 3 * stance.k + 2
        self._P, self._A, self._b, self._cones = self._conic_data()

    # ------------------------------------------------------------------ conic data
    def _conic_data(self) -> tuple[Any, Any, FloatArray, list[Any]]:
        st = self.stance
        k, nv = st.k, self.n_vars
        x = st.normalised()
        n = st.normals
        s, t = st.tangents
        frictional = st.mu > FRICTIONLESS_MU
        fl = np.flatnonzero(~frictional)
        fr = np.flatnonzero(frictional)

        # Force balance: sum f_i = (0, 0, 1) in weights.
        force = np.hstack([np.tile(np.eye(3), (1, k)), np.zeros((3, 2))])
        # Moment balance: sum [x_i x] f_i - (Y, -X, 0) = 0.
        cross = np.zeros((k, 3, 3))
        cross[:, 0, 1], cross[:, 0, 2] = -x[:, 2], x[:, 1]
        cross[:, 1, 0], cross[:, 1, 2] = x[:, 2], -x[:, 0]
        cross[:, 2, 0], cross[:, 2, 1] = -x[:, 1], x[:, 0]
        moment = np.hstack([cross.transpose(1, 0, 2).reshape(3, 3 * k), np.zeros((3, 2))])
        moment[0, -1] = -1.0
        moment[1, -2] = 1.0
        zero_rows = [force, moment]
        b_zero = [np.array([0.0, 0.0, 1.0]), np.zeros(3)]

        def per_contact(vectors: FloatArray, idx: NDArray[np.intp]) -> FloatArray:
            rows = np.zeros((len(idx), nv))
            for r, i in enumerate(idx):
                rows[r, 3 * i : 3 * i + 3] = vectors[i]
            return rows

        if len(fl):
            zero_rows += [per_contact(s, fl), per_contact(t, fl)]
            b_zero += [np.zeros(len(fl)), np.zeros(len(fl))]
        if self.com is not None:
            self._pin_rows = sum(len(r) for r in zero_rows[:2]) + 2 * len(fl)
            pin = np.zeros((2, nv))
            pin[0, -2] = pin[1, -1] = 1.0
            zero_rows.append(pin)
            b_zero.append((np.asarray(self.com, dtype=np.float64) - self.origin) / self.scale)
        blocks = [np.vstack(zero_rows)]
        b_parts = [np.concatenate(b_zero)]
        cones: list[Any] = [clarabel.ZeroConeT(blocks[0].shape[0])]

        nonneg = []
        b_nonneg = []
        if len(fl):  # -n.f + s = 0, s >= 0
            nonneg.append(-per_contact(n, fl))
            b_nonneg.append(np.zeros(len(fl)))
        if self.box is not None:  # |X|, |Y| <= H
            box = np.zeros((4, nv))
            box[0, -2], box[1, -2], box[2, -1], box[3, -1] = 1.0, -1.0, 1.0, -1.0
            nonneg.append(box)
            b_nonneg.append(np.full(4, self.box / self.scale))
        if nonneg:
            blocks.append(np.vstack(nonneg))
            b_parts.append(np.concatenate(b_nonneg))
            cones.append(clarabel.NonnegativeConeT(blocks[-1].shape[0]))

        if len(fr):
            soc = np.zeros((3 * len(fr), nv))
            for r, i in enumerate(fr):
                soc[3 * r, 3 * i : 3 * i + 3] = -st.mu[i] * n[i]
                soc[3 * r + 1, 3 * i : 3 * i + 3] = -s[i]
                soc[3 * r + 2, 3 * i : 3 * i + 3] = -t[i]
            blocks.append(soc)
            b_parts.append(np.zeros(3 * len(fr)))
            cones += [clarabel.SecondOrderConeT(3) for _ in fr]

        return _zero_csc(nv), _dense_to_csc(np.vstack(blocks)), np.concatenate(b_parts), cones

    @property
    def conic_data(self) -> tuple[Any, FloatArray, list[Any]]:
        """``(A, b, cones)`` of the normalised problem, for inspection and tests."""
        return self._A, self._b, self._cones

    def objective(self, direction: FloatArray) -> FloatArray:
        """The linear objective ``q`` of the query (minimise ``-d . (X, Y)``)."""
        q = np.zeros(self.n_vars)
        q[-2:] = -np.asarray(direction, dtype=np.float64)
        return q
