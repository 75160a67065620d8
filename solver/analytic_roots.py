r"""Real roots of degree-4 trigonometric polynomials, many at once (the type-3 curves' sampling).

:math:`F(\phi) = c_0 + \sum_{k=1}^4 (c_{2k-1}\cos k\phi + c_{2k}\sin k\phi)` for a batch of
coefficient rows: brackets from sign changes on a fixed grid (of *F* for simple roots, of *F'* for
double roots, and either side of an extremum past zero for two roots in one cell), then safeguarded
Newton on every bracket at once. Used by :mod:`solver.analytic_type3`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["FIT", "all_roots", "rows_matmul"]

FloatArray = NDArray[np.float64]


def _fourier_basis(phi: FloatArray) -> FloatArray:
    r"""Rows :math:`(1, \cos\phi, \sin\phi, \dots, \cos 4\phi, \sin 4\phi)`, shape ``(n, 9)``."""
    kp = phi[:, None] * np.arange(1, 5)[None, :]
    out = np.ones((len(phi), 9))
    out[:, 1::2], out[:, 2::2] = np.cos(kp), np.sin(kp)
    return out


#: Grid of :math:`\phi_b` on which sign changes bracket the roots.
_GRID = 64
_PHI_GRID = 2 * np.pi * np.arange(_GRID) / _GRID
_BASIS_GRID_T = _fourier_basis(_PHI_GRID).T
#: 9 samples -> real Fourier coefficients: f = C @ basis(th).T, so C = f @ FIT.
FIT: FloatArray = np.linalg.inv(_fourier_basis(2 * np.pi * np.arange(9) / 9).T).astype(np.float64)
_K14 = np.arange(1.0, 5.0)
#: Relative size of :math:`F` at a local extremum accepted as a double root.
_DOUBLE_ROOT_TOL = 1e-9


#: Safeguarded Newton steps after the secant start in a grid cell: 6 bring every root of 30000
#: random rows, half of them with a root on a grid node, to a residual below 2e-13 (4 left 2e-5).
_NEWTON_STEPS = 6
#: A Newton step that moves a bracket's point by at most this (radians) settles it. Zero: a step
#: that does not move the point leaves the whole bracket's state fixed (the same *F*, the same
#: end updates, the same step), so stopping there changes no bit of the result.
_SETTLED = 0.0
#: Safeguarded Newton steps in each half of a cell that holds two roots, from the quadratic model's
#: roots about the extremum (:func:`_bracketed`): 6 bring all 650 such roots of 60 000 random rows
#: to a relative residual below 1e-13 (4 left 3 above 1e-12; from the halves' middles, 12 steps
#: still moved by 4e-7 rad on the curves of ``examples/uneven6.json``).
_SPLIT_STEPS = 6
#: ... and the residual, relative to the row's largest coefficient, under which such a root is kept.
_SPLIT_TOL = 1e-12
#: Up to this many rows the plain loop is cheaper than the bookkeeping that trims it (same roots).
_FEW = 120


def _basis_rec(phi: FloatArray, out: FloatArray | None = None) -> FloatArray:
    r""":func:`_fourier_basis` transposed, ``(9, n)``, by the angle-addition recurrence (written in place).

    :math:`\cos 3\phi = \cos 2\phi\cos\phi - \sin 2\phi\sin\phi` and
    :math:`\cos 4\phi = \cos 2\phi\cos 2\phi - \sin 2\phi\sin 2\phi` in one pass (rows 1, 3 and
    2, 4 times those of order 2). ``out``: a ``(9, n)`` buffer whose row 0 is already 1.
    """
    if out is None:
        out = np.empty((9, len(phi)))
        out[0] = 1.0
    c1, s1, c2, s2 = np.cos(phi, out=out[1]), np.sin(phi, out=out[2]), out[3], out[4]
    np.subtract(c1 * c1, s1 * s1, out=c2)
    np.multiply(2.0 * s1, c1, out=s2)
    np.subtract(c2 * out[1:4:2], s2 * out[2:5:2], out=out[5:8:2])  # cos 3phi, cos 4phi
    np.add(s2 * c1, c2 * s1, out=out[6])
    np.multiply(2.0 * s2, c2, out=out[8])
    return out


def _derivative(coef: FloatArray) -> FloatArray:
    """Fourier coefficients ``(9, n)`` of the derivative (layout of :func:`_basis_rec`)."""
    out = np.zeros_like(coef)
    out[1::2] = coef[2::2] * _K14[:, None]
    out[2::2] = -coef[1::2] * _K14[:, None]
    return out


#: Rows per matrix product in :func:`rows_matmul`: 400 x 9 x 64 stays below OpenBLAS's
#: multithreading threshold (m n k < 262144), past which, on a loaded machine, the product waits
#: for threads and takes milliseconds instead of microseconds.
_ROWS = 400


def rows_matmul(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a @ b`` for ``a (N, 9)``, in blocks of :data:`_ROWS` rows (single-threaded BLAS each).

    Examples
    --------
    >>> a = np.arange(9000.0).reshape(1000, 9)
    >>> bool(np.allclose(rows_matmul(a, FIT), a @ FIT, rtol=1e-14, atol=0))
    True
    """
    if len(a) <= _ROWS:
        return np.asarray(a @ b)
    return np.concatenate([a[i:i + _ROWS] @ b for i in range(0, len(a), _ROWS)])


def _brackets(values: FloatArray) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Row and grid cell of every sign change of ``values (N, grid)`` (cyclic)."""
    pos = values > 0
    change = np.empty_like(pos)
    np.not_equal(pos[:, :-1], pos[:, 1:], out=change[:, :-1])
    np.not_equal(pos[:, -1], pos[:, 0], out=change[:, -1])
    rows, cols = np.nonzero(change)
    return rows, cols


def all_roots(coef: FloatArray) -> tuple[NDArray[np.intp], FloatArray]:
    r"""Roots of :math:`F(\phi) = c_0 + \sum_{k=1}^4 (c_{2k-1}\cos k\phi + c_{2k}\sin k\phi)`.

    ``coef`` is ``(N, 9)``. Simple roots: grid cells of :data:`_PHI_GRID` where *F* changes
    sign. Double roots: cells where *F'* changes sign and *F* is small at both ends (by
    :math:`|F''| \le B = \sum_k k^2 |c_k|`, a double root :math:`\phi^*` puts
    :math:`|F| \le \epsilon + B d^2/2` at both cell ends, *d* their distances to
    :math:`\phi^*`, which add up to the cell's width), kept when :math:`|F| \le \epsilon =` ``_DOUBLE_ROOT_TOL``
    :math:`\max|c|` at the extremum; where it lies farther past zero than that and both cell ends
    on the other side, the cell holds two simple roots, one either side of it (:func:`_bracketed`).
    Every bracket is refined by safeguarded Newton (bisection when a step leaves the bracket), all
    at once. Returns the row of each root and the root.

    Notes
    -----
    Like the brackets themselves, the double-root test assumes one critical point per cell (*F'*
    changes sign once): *F* is then unimodal on the cell, so at a maximum
    :math:`F(\phi^*) \ge \max(F(a), F(b))` and at a minimum :math:`F(\phi^*) \le \min(F(a), F(b))`.
    A maximum with an end above :math:`\epsilon` (a minimum with one below :math:`-\epsilon`) has
    :math:`|F(\phi^*)| > \epsilon` and is dropped before Newton, as it would be after. Newton
    stops on a bracket once a step leaves its point where it was (:data:`_SETTLED`), so that the
    last steps run on the brackets still moving; the roots are those of every step on all. Both
    trims only pay past :data:`_FEW` rows.

    Examples
    --------
    >>> coef = np.array([[0.2, 1.0, 0.3, 0, 0, 0, 0, 0, 0]])  # 0.2 + cos + 0.3 sin
    >>> rows, phi = all_roots(coef)
    >>> rows.tolist(), np.round(phi, 6).tolist()
    ([0, 0], [2.05501, 4.811089])
    >>> bool(np.all(np.abs(0.2 + np.cos(phi) + 0.3 * np.sin(phi)) < 1e-9))
    True
    """
    dcoef = _derivative(coef.T).T
    vals, dvals = rows_matmul(coef, _BASIS_GRID_T), rows_matmul(dcoef, _BASIS_GRID_T)
    r1, c1 = _brackets(vals)
    r2, c2 = _brackets(dvals)
    h = 2 * np.pi / _GRID
    nxt = (c2 + 1) & (_GRID - 1)  # the next grid node, cyclically (_GRID is a power of 2)
    fa, fb = vals[r2, c2], vals[r2, nxt]
    # A double root phi* in a cell [a, a + h] puts |F| <= tol + B d^2 / 2 at both ends, d their
    # distances to phi* (d_a + d_b = h) and B = sum k^2 |c_k| >= |F''|: cells where that cannot
    # hold need no Newton, nor do maxima above tol and minima below -tol (see the notes).
    bound = (np.hypot(coef[:, 1::2], coef[:, 2::2]) @ (_K14 * _K14))[r2]
    tol = _DOUBLE_ROOT_TOL * np.abs(coef).max(axis=1)[r2]
    with np.errstate(invalid="ignore", divide="ignore"):
        da = np.sqrt(2.0 * np.maximum(np.abs(fa) - tol, 0.0) / bound)
        db = np.sqrt(2.0 * np.maximum(np.abs(fb) - tol, 0.0) / bound)
    near = ~(da + db > h)  # NaN (a zero polynomial) is kept
    big = len(coef) > _FEW
    if big:
        is_max = dvals[r2, c2] > 0
        near &= ~np.where(is_max, np.maximum(fa, fb) > tol, np.minimum(fa, fb) < -tol)
    r2, c2, tol2 = r2[near], c2[near], tol[near]
    n1 = len(r1)
    rows, cols = np.concatenate([r1, r2]), np.concatenate([c1, c2])
    # The function whose root we want and its derivative, (2, 9, R): written row by row into one
    # C-ordered buffer (stacking two transposed (9, R) views copied it across strides, a tenth of
    # the whole on many rows); the same products as _derivative, so the same bits.
    fd = np.empty((2, 9, len(rows)))
    fd[0] = np.concatenate([coef[r1], dcoef[r2]]).T
    fd[1, 0] = 0.0
    fd[1, 1::2] = fd[0, 2::2] * _K14[:, None]
    fd[1, 2::2] = -fd[0, 1::2] * _K14[:, None]
    lo = _PHI_GRID[cols]
    hi = lo + h
    nxt = (cols + 1) & (_GRID - 1)
    flo = np.concatenate([vals[r1, c1], dvals[r2, c2]])
    fhi = np.concatenate([vals[r1, nxt[:n1]], dvals[r2, nxt[n1:]]])
    with np.errstate(invalid="ignore", divide="ignore"):
        phi = lo - flo * h / (fhi - flo)
    phi = np.where((phi >= lo) & (phi <= hi), phi, lo + 0.5 * h)
    slack = 1e-9 * h  # a root on a grid node: Newton may land an ulp outside its cell
    # The sign of F at the low end never changes: an end moves only to a point of F's sign there.
    plo = flo > 0
    out = phi.copy() if big else phi
    act = np.arange(len(phi))  # the brackets still moving
    basis = np.empty((9, len(phi)))
    basis[0] = 1.0
    with np.errstate(invalid="ignore", divide="ignore"):
        for it in range(_NEWTON_STEPS):
            if basis.shape[1] != len(phi):  # the brackets were trimmed: a contiguous buffer, as einsum had
                basis = np.empty((9, len(phi)))
                basis[0] = 1.0
            f, df = np.einsum("kir,ir->kr", fd, _basis_rec(phi, basis))
            same = (f > 0) == plo
            lo, hi = np.where(same, phi, lo), np.where(same, hi, phi)
            step = phi - f / df
            # A closed bracket: once Newton has converged the step lands on its own end (f = 0 there, or
            # the end just moved to it), and an open one would throw the root away for a bisection.
            new = np.where((step >= lo - slack) & (step <= hi + slack), step, 0.5 * (lo + hi))
            if not big:  # every bracket runs every step: the last one's points are the roots
                phi = new
                continue
            out[act] = new
            if it == _NEWTON_STEPS - 1:
                break
            moving = ~(np.abs(new - phi) <= _SETTLED)  # NaN keeps moving, as before
            phi = new
            if np.count_nonzero(moving) < 0.7 * len(moving):
                act, phi, lo, hi, plo, fd = act[moving], phi[moving], lo[moving], hi[moving], plo[moving], fd[:, :, moving]
                if len(act) == 0:
                    break
    if not big:
        out = phi
    val = np.einsum("ri,ir->r", coef[r2], _basis_rec(out[n1:]))
    keep = np.concatenate([np.ones(n1, bool), np.abs(val) <= tol2])
    rows, roots = rows[keep], out[keep]
    # An extremum past zero in a cell whose ends have one sign: two simple roots closer than the
    # grid cell, one either side of it: F changes sign between each end and the extremum. The ends
    # must be clear of zero (a root on a grid node is the simple roots' bracket's).
    fa, fb = vals[r2, c2], vals[r2, (c2 + 1) & (_GRID - 1)]
    sign = np.sign(val)
    split = (np.abs(val) > tol2) & (np.minimum(-sign * fa, -sign * fb) > tol2)
    if split.any():
        start, mid, rs = _PHI_GRID[c2[split]], out[n1:][split], r2[split]
        # Newton starts at the quadratic model's roots about the extremum, F(mid) + F''(mid) d^2 / 2 = 0
        curv = np.einsum("ri,ir->r", _derivative(dcoef[rs].T).T, _basis_rec(mid))
        with np.errstate(invalid="ignore", divide="ignore"):
            d = np.sqrt(-2.0 * val[split] / curv)
        pair = np.concatenate([rs, rs])
        found, residual = _bracketed(coef[pair], np.concatenate([start, mid]), np.concatenate([mid, start + h]),
                                     np.concatenate([mid - d, mid + d]))
        good = residual <= _SPLIT_TOL * np.abs(coef[pair]).max(axis=1)
        rows, roots = np.concatenate([rows, pair[good]]), np.concatenate([roots, found[good]])
    return rows, roots


def _bracketed(coef: FloatArray, lo: FloatArray, hi: FloatArray, guess: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The root of each row ``coef (R, 9)`` in ``[lo, hi]``, where *F* changes sign, and ``|F|`` there.

    Safeguarded Newton from ``guess`` (the bracket's middle where it lies outside; bisection when a
    step leaves the bracket).
    """
    fd = np.stack([coef.T, _derivative(coef.T)])  # (2, 9, R)
    plo = np.einsum("ir,ir->r", fd[0], _basis_rec(lo)) > 0
    phi = np.where((guess > lo) & (guess < hi), guess, 0.5 * (lo + hi))  # (NaN: the middle)
    with np.errstate(invalid="ignore", divide="ignore"):
        for _ in range(_SPLIT_STEPS):
            f, df = np.einsum("kir,ir->kr", fd, _basis_rec(phi))
            same = (f > 0) == plo
            lo, hi = np.where(same, phi, lo), np.where(same, hi, phi)
            step = phi - f / df
            phi = np.where((step >= lo) & (step <= hi), step, 0.5 * (lo + hi))
    return phi, np.abs(np.einsum("ir,ir->r", fd[0], _basis_rec(phi)))
