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

from typing import Any, NamedTuple

import clarabel
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from solver.stance import Stance

__all__ = ["FRICTIONLESS_MU", "SCALED_CONE_MU", "SupportProblem"]

FloatArray = NDArray[np.float64]

#: Friction coefficients below this are treated as frictionless (the cone is the normal ray).
FRICTIONLESS_MU = 1e-9
#: Below this friction coefficient a contact's cone rows are scaled by ``SCALED_CONE_MU / mu``, so that
#: the solver's residual lets the contact pull by at most ``1 / SCALED_CONE_MU`` times that residual.
SCALED_CONE_MU = 0.1


class CscArrays(NamedTuple):
    """A CSC matrix as the attributes Clarabel's Python API reads from its inputs.

    Clarabel copies ``data``, ``indices``, ``indptr``, ``nnz`` and ``shape`` into its own matrix
    (after checking ``has_canonical_format``),
    so a tuple of arrays serves; building a :class:`scipy.sparse.csc_matrix` validates its input
    and costs more than a solve on a small stance (:attr:`SupportSolver.conic_data` builds one).
    """

    data: FloatArray
    indices: NDArray[np.int64]
    indptr: NDArray[np.int64]
    nnz: int
    shape: tuple[int, int]
    has_canonical_format: bool = True  # sorted row indices, no duplicates: as built below

    def to_scipy(self) -> Any:
        """The same matrix as a :class:`scipy.sparse.csc_matrix`."""
        return sp.csc_matrix((self.data, self.indices, self.indptr), shape=self.shape)


def _dense_to_csc(dense: FloatArray) -> CscArrays:
    """CSC arrays of a small dense matrix, column by column, explicit zeros dropped."""
    nz = dense.T != 0
    indptr = np.zeros(dense.shape[1] + 1, dtype=np.int64)
    np.cumsum(nz.sum(axis=1), out=indptr[1:])
    data = dense.T[nz]
    return CscArrays(data, np.nonzero(nz)[1].astype(np.int64), indptr, len(data), (dense.shape[0], dense.shape[1]))


def _zero_csc(n: int) -> CscArrays:
    """The empty ``n x n`` objective matrix (the support query is linear)."""
    return CscArrays(np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros(n + 1, dtype=np.int64), 0, (n, n))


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
    :math:`c_i\,(\mu\, n_i\cdot f_i,\ s_i\cdot f_i,\ t_i\cdot f_i)` per frictional contact,
    :math:`c_i = \max(1, \mu_0/\mu_i)` (:data:`SCALED_CONE_MU`). The factor leaves the cone as it
    is but not what the solver's residual :math:`\epsilon` allows: in :math:`\mu\, n\cdot f \ge
    \|f_t\|` a contact may pull with :math:`\epsilon/\mu` (1e-6 of the weight at
    :math:`\mu = 10^{-3}`), scaled with at most :math:`\epsilon/\mu_0`. Above :math:`\mu_0` the
    rows stay as they are, which keeps the solver's iterations (scaling every contact's by
    :math:`1/\min(\mu_i, 1)` costs 1-7% more iterations on the examples). The cone's dual scales
    by :math:`1/c_i`: :attr:`dual_scale` brings the multipliers back to the unscaled cone.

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
    def _conic_data(self) -> tuple[CscArrays, CscArrays, FloatArray, list[Any]]:
        # One dense array filled by index, then CSC: a few dozen small numpy calls in all, since
        # on a small stance building the data costs as much as several solves.
        st = self.stance
        k, nv = st.k, self.n_vars
        x = st.normalised()
        n = st.normals
        s, t = st.tangents
        frictional = st.mu > FRICTIONLESS_MU
        fl = np.flatnonzero(~frictional)
        fr = np.flatnonzero(frictional)
        nfl, nfr, pin = len(fl), len(fr), 2 if self.com is not None else 0
        n_zero = 6 + 2 * nfl + pin
        n_nonneg = nfl + (4 if self.box is not None else 0)
        dense = np.zeros((n_zero + n_nonneg + 3 * nfr, nv))
        b = np.zeros(len(dense))
        cols = np.arange(3 * k)
        # Force balance: sum f_i = (0, 0, 1) in weights.
        dense[cols % 3, cols] = 1.0
        b[2] = 1.0
        # Moment balance: sum [x_i x] f_i - (Y, -X, 0) = 0.
        moment = dense[3:6, : 3 * k].reshape(3, k, 3)
        moment[0, :, 1], moment[0, :, 2] = -x[:, 2], x[:, 1]
        moment[1, :, 0], moment[1, :, 2] = x[:, 2], -x[:, 0]
        moment[2, :, 0], moment[2, :, 1] = -x[:, 1], x[:, 0]
        dense[3, -1], dense[4, -2] = -1.0, 1.0
        xyz = np.arange(3)
        if nfl:  # frictionless: s.f = t.f = 0 (zero cone), then -n.f + slack = 0, slack >= 0
            rows = np.arange(nfl)[:, None]
            fcols = 3 * fl[:, None] + xyz
            dense[6 + rows, fcols] = s[fl]
            dense[6 + nfl + rows, fcols] = t[fl]
            dense[n_zero + rows, fcols] = -n[fl]
        if self.com is not None:
            self._pin_rows = 6 + 2 * nfl
            dense[self._pin_rows, -2] = dense[self._pin_rows + 1, -1] = 1.0
            b[self._pin_rows : self._pin_rows + 2] = (np.asarray(self.com, dtype=np.float64) - self.origin) / self.scale
        if self.box is not None:  # |X|, |Y| <= H
            r0 = n_zero + nfl
            dense[r0 : r0 + 4, -2:] = [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]
            b[r0 : r0 + 4] = self.box / self.scale
        cones: list[Any] = [clarabel.ZeroConeT(n_zero)]
        if n_nonneg:
            cones.append(clarabel.NonnegativeConeT(n_nonneg))
        if nfr:  # one cone (mu n.f, s.f, t.f) per frictional contact
            rows = n_zero + n_nonneg + 3 * np.arange(nfr)[:, None, None] + xyz[:, None]
            c = np.maximum(1.0, SCALED_CONE_MU / st.mu[fr])
            block = np.stack(((-st.mu[fr] * c)[:, None] * n[fr], -c[:, None] * s[fr], -c[:, None] * t[fr]), axis=1)
            dense[rows, 3 * fr[:, None, None] + xyz] = block
            cones += [clarabel.SecondOrderConeT(3) for _ in range(nfr)]
        # Where each contact's cone starts in Clarabel's dual z (-1: frictionless, no cone), and
        # the factor that turns its first entry into the unscaled cone's multiplier.
        self._dual_rows = [-1] * k
        self.dual_scale = [1.0] * k
        for j, i in enumerate(fr.tolist()):
            self._dual_rows[i] = n_zero + n_nonneg + 3 * j
            self.dual_scale[i] = float(c[j])
        self._dual_pairs = list(zip(self._dual_rows, self.dual_scale, strict=True))
        return _zero_csc(nv), _dense_to_csc(dense), b, cones

    @property
    def conic_data(self) -> tuple[Any, FloatArray, list[Any]]:
        """``(A, b, cones)`` of the normalised problem, for inspection and tests (``A`` as scipy CSC)."""
        a = self._A
        return (a if sp.issparse(a) else a.to_scipy()), self._b, self._cones

    def objective(self, direction: FloatArray) -> FloatArray:
        """The linear objective ``q`` of the query (minimise ``-d . (X, Y)``)."""
        q = np.zeros(self.n_vars)
        q[-2:] = -np.asarray(direction, dtype=np.float64)
        return q
