r"""Supporting lines at the analytic boundary's corners, proved by Lagrangian duality.

For contacts :math:`k \in S` (normalised positions :math:`x_k`, weight :math:`w = 1`) the region
is the image :math:`T = L(F)` of the convex set :math:`F` of force systems with
:math:`f_k \in \mathcal C_k`, :math:`\sum_k f_k = e` and zero vertical moment
:math:`\sum_k a_k\cdot f_k = 0`, :math:`a_k = (-y_k, x_k, 0)`; the COM is linear in the forces,
:math:`n\cdot L(f) = \sum_k w_k(n)\cdot f_k` with :math:`w_k(n) = (-n_x z_k, -n_y z_k, n_x x_k + n_y y_k)`
(:func:`~solver.analytic_curves.com_of`). For any :math:`\lambda \in \mathbb R^3`, :math:`\nu` with

.. math:: y_k = \lambda + \nu a_k - w_k(n) \in \mathcal C_k^* = \{y : \mu_k \|y_t\| \le y\cdot n_k\}
   \quad (k \in S),

every feasible force system has :math:`\sum_k w_k\cdot f_k = \lambda_z - \sum_k y_k\cdot f_k \le \lambda_z`
(weak duality): the line :math:`n\cdot x = \lambda_z` supports :math:`T`, however the multipliers
were found. At a candidate with forces :math:`f^*`, complementarity :math:`y_k\cdot f^*_k = 0` puts the
line through the candidate: a lifted contact's :math:`y_k` is anywhere in :math:`\mathcal C_k^*`, a
sticking one's is zero and a sliding one's is :math:`s_k m_k`, :math:`s_k \ge 0`, on the ray
:math:`m_k = \mu_k n_k - \hat t_k` of :math:`\partial\mathcal C_k^*` orthogonal to :math:`f^*_k`. These
equations are linear in :math:`(\lambda, \nu, s)`: at a tipping segment's end (two contacts sliding,
the third lifted) they fix the multipliers, at a contact that holds the body alone they leave one free
parameter, and the inequalities left (:math:`s_k \ge 0`, the lifted contacts' cones) cut it to an
interval. Where they have a solution, the direction is in the region's normal cone at that point: the
exact cone, by strong duality (the force system there is unique); no curve needs sampling.

Where the candidate's forces belong to all *k* contacts (*S* the whole stance) the line supports
:math:`\tilde{\mathcal R}` itself, hence the analytic region inside it; for *k* > 3 a triplet's
forces prove a line for that triplet's region only (:mod:`solver.analytic_hull` checks the others).
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from solver.analytic_near import near_pairs
from solver.stance import Stance

__all__ = ["CornerProver", "dual_support"]

FloatArray = NDArray[np.float64]
#: Force (weights) below which a contact is lifted, and the relative cone margin below which it slides.
_LIFTED = 1e-12
_SLIDING = 1e-8
#: Relative rank cut of the complementarity equations and residual of their solution.
_RANK = 1e-10
#: A dual residual this far outside its cone (relative to the direction's weights) still counts as inside: rounding.
_INSIDE = 1e-12


def dual_support(x: FloatArray, normals: FloatArray, mu: FloatArray, forces: FloatArray, n: FloatArray,
                 memo: dict[tuple[tuple[float, ...], ...], tuple[Any, ...]] | None = None) -> float:
    r"""The support value :math:`\lambda_z` of a dual certificate for direction ``n`` at forces ``forces``, or NaN.

    Parameters
    ----------
    x, normals, mu
        The contacts *S*: normalised positions and unit normals ``(c, 3)``, friction ``(c,)``.
    forces
        ``(c, 3)`` forces (weights) of a candidate point: complementarity is taken from them.
    n
        ``(2,)`` unit direction.
    memo
        Optional cache of the equations' SVDs: the matrix depends on the loaded contacts' forces
        only (the direction enters the right-hand side), so the same row tried along several
        directions, or with the whole stance and then its triplet, factors once.

    Returns
    -------
    float
        :math:`\lambda_z` such that :math:`n\cdot x \le \lambda_z` on the region of *S*, proved
        by weak duality (see the module); at the candidate :math:`n\cdot x = \lambda_z` up to
        rounding. NaN where the complementarity equations have no solution with the
        inequalities (the direction is outside the normal cone there, or more than one free
        parameter is left).

    Examples
    --------
    Three flat contacts, the body held by the first alone: its point is a corner of the
    triangle, whose outward directions there are exactly the certified ones.

    >>> x = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    >>> nz = np.array([[0.0, 0, 1]] * 3)
    >>> f = np.array([[0.0, 0, 1], [0, 0, 0], [0, 0, 0]])
    >>> d = np.array([-1.0, -1.0]) / np.sqrt(2)
    >>> float(dual_support(x, nz, np.full(3, 0.5), f, d))
    0.0
    >>> bool(np.isnan(dual_support(x, nz, np.full(3, 0.5), f, np.array([1.0, 0.0]))))
    True
    """
    nx, ny = float(n[0]), float(n[1])
    # Few contacts (3 to 8): the per-contact terms in Python floats, each the same IEEE operations
    # as the whole-array form (sums of three left to right, as numpy's), so the same bits.
    xs, ns, mus = x.tolist(), normals.tolist(), mu.tolist()
    w_l = [[-nx * xk[2], -ny * xk[2], nx * xk[0] + ny * xk[1]] for xk in xs]
    mat_l: list[list[float]] = []
    rhs_l: list[float] = []
    slide_cols: list[tuple[int, list[float]]] = []  # (first equation row, -m_k) of each sliding contact
    lifted: list[int] = []
    for k, (f, nk) in enumerate(zip(forces.tolist(), ns, strict=True)):
        mag = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
        if mag <= _LIFTED:
            lifted.append(k)
            continue
        fn = f[0] * nk[0] + f[1] * nk[1] + f[2] * nk[2]
        ft = [f[0] - fn * nk[0], f[1] - fn * nk[1], f[2] - fn * nk[2]]
        ftn = math.sqrt(ft[0] * ft[0] + ft[1] * ft[1] + ft[2] * ft[2])
        if mus[k] * fn - ftn <= _SLIDING * mag and ftn > 0:
            slide_cols.append((len(mat_l), [-(mus[k] * nk[i] - ft[i] / ftn) for i in range(3)]))
        ak = (-xs[k][1], xs[k][0], 0.0)
        mat_l += [[1.0, 0.0, 0.0, ak[0]], [0.0, 1.0, 0.0, ak[1]], [0.0, 0.0, 1.0, ak[2]]]
        rhs_l += w_l[k]
    if not mat_l:
        return math.nan
    # Unknowns (lambda, nu, s_j for each sliding j): lambda + nu a_k - s_k m_k = w_k for each loaded k.
    n_slide = len(slide_cols)
    for row in mat_l:
        row += [0.0] * n_slide
    for j, (r, m_k) in enumerate(slide_cols):
        for i in range(3):
            mat_l[r + i][4 + j] = m_k[i]
    key = tuple(tuple(row) for row in mat_l)
    known = None if memo is None else memo.get(key)
    if known is None:
        mat = np.array(mat_l)
        u, sv, vt = np.linalg.svd(mat)
        scale = max(float(sv[0]), 1.0)
        known = (mat, u, sv, vt, int(np.count_nonzero(sv > _RANK * scale)))
        if memo is not None:
            memo[key] = known
    mat, u, sv, vt, rank = known
    rhs = np.array(rhs_l)
    z0 = vt[:rank].T @ ((u[:, :rank].T @ rhs) / sv[:rank])
    if float(np.abs(mat @ z0 - rhs).max()) > 1e-9 * max(1.0, max(map(abs, rhs_l))):
        return math.nan  # the equations have no solution: the direction is not in the cone
    null = vt[rank:]
    if len(null) > 1:
        return math.nan  # more than one free parameter: not a case the analytic pieces produce
    # Each inequality g(z0 + t z1) >= 0 as a function of t: linear for s_j, a cone for lifted contacts.
    size = max(1.0, max(map(abs, itertools.chain.from_iterable(w_l))))
    if not len(null):
        # Every contact's residual in its dual cone, recomputed from (lambda, nu) alone: the
        # certificate's validity does not rest on how the equations were solved.
        z = z0.tolist()
        worst = math.inf
        for xk, wk, nk, mk in zip(xs, w_l, ns, mus, strict=True):
            y = [(z[0] + z[3] * -xk[1]) - wk[0], (z[1] + z[3] * xk[0]) - wk[1], (z[2] + z[3] * 0.0) - wk[2]]
            yn = y[0] * nk[0] + y[1] * nk[1] + y[2] * nk[2]
            yt = [y[0] - yn * nk[0], y[1] - yn * nk[1], y[2] - yn * nk[2]]
            worst = min(worst, yn - mk * math.sqrt(yt[0] * yt[0] + yt[1] * yt[1] + yt[2] * yt[2]))
        return float(z0[2]) if worst >= -_INSIDE * size else math.nan
    z1 = null[0]
    w = np.array(w_l)
    a = np.zeros((len(xs), 3))
    a[:, 0] = -x[:, 1]
    a[:, 1] = x[:, 0]

    def margins(t: float) -> float:
        z = z0 + t * z1
        y = z[:3] + z[3] * a - w
        yn = (y * normals).sum(axis=1)
        yt = y - yn[:, None] * normals
        return float(np.min(yn - mu * np.sqrt((yt * yt).sum(axis=1))))

    # One free parameter: the feasible t form an interval (a convex set on a line); its ends are
    # among the roots of s_j(t) = 0, y_n(t) = 0 and y_n^2 = mu^2 |y_t|^2. Try the midpoints.
    breaks: list[float] = []
    for j in range(n_slide):
        if abs(z1[4 + j]) > 1e-15:
            breaks.append(-float(z0[4 + j]) / float(z1[4 + j]))
    for k in lifted:
        b = z0[:3] + z0[3] * a[k] - w[k]
        d = z1[:3] + z1[3] * a[k]
        bn, dn = float(b @ normals[k]), float(d @ normals[k])
        bt, dt = b - bn * normals[k], d - dn * normals[k]
        m2 = float(mu[k]) ** 2
        qa, qb, qc = dn * dn - m2 * float(dt @ dt), 2 * (bn * dn - m2 * float(bt @ dt)), bn * bn - m2 * float(bt @ bt)
        if abs(dn) > 1e-15:
            breaks.append(-bn / dn)
        if abs(qa) > 1e-15:
            disc = qb * qb - 4 * qa * qc
            if disc >= 0:
                breaks += [(-qb - math.sqrt(disc)) / (2 * qa), (-qb + math.sqrt(disc)) / (2 * qa)]
        elif abs(qb) > 1e-15:
            breaks.append(-qc / qb)
    pts = sorted(set(breaks)) or [0.0]
    trial = [pts[0] - 1.0, pts[-1] + 1.0, *pts, *[(p + q) / 2 for p, q in zip(pts[:-1], pts[1:], strict=True)]]
    best = max(trial, key=margins)
    if margins(best) < -_INSIDE * size:
        return math.nan
    return float((z0 + best * z1)[2])


class CornerProver:
    r"""Which hull edges' own normals are proved at the hull's corners (:func:`dual_support`).

    A hull vertex is a *corner* when a straight piece's end or a contact's own point (rows of
    kind 0, 1 or 2) lies within :data:`RADIUS` of it. A direction *n* at a corner *v* is proved
    when one of those rows has a dual certificate for the whole stance whose line passes
    within ``eps`` of *v* (it supports :math:`\tilde{\mathcal R}`, hence every piece), or, for
    *k* > 3, when every piece with a row at *v* is supported along *n* and the line clears the
    hull: a triplet's region by a dual certificate of the triplet (or a row's own normal, as
    everywhere on the ring), a lone two-contact segment (a pair in no sampled triplet) along
    every *n* with :math:`n\cdot(v - q) \ge 0`, *q* its other end, a contact's own point
    along every *n*.

    Parameters
    ----------
    st, flat
        The stance and the candidates (:func:`solver.analytic_hull.flatten`).
    vp
        ``(m, 2)`` the hull's vertices.
    pairs
        The candidate rows that coincide with each vertex: ``(vertex, row, oriented normal)`` as
        arrays ``(p,)``, ``(p,)``, ``(p, 2)``, sorted by vertex then row.
    triplets
        The contacts of each triplet's curve (``flat["triplet"]`` indexes it).
    eps
        Coincidence of points (stance scales); the proved lines' offsets from *v* are returned.
    """

    #: How far (stance scales) from a hull vertex the rows that may prove its normals are looked for.
    RADIUS = 1e-6

    def __init__(self, st: Stance, flat: dict[str, Any], vp: FloatArray,
                 pairs: tuple[NDArray[np.intp], NDArray[np.intp], FloatArray], triplets: list[tuple[int, ...]],
                 eps: float) -> None:
        self.x = (st.positions - st.centroid) / st.scale
        self.normals, self.mu, self.k = st.normals, st.mu, st.k
        self.flat, self.vp, self.triplets, self.eps = flat, vp, triplets, eps
        m = len(vp)
        self._pairs = pairs
        self._at = np.searchsorted(pairs[0], np.arange(m + 1))  # vertex a's pairs: _at[a]:_at[a + 1]
        corner_rows = np.flatnonzero(flat["kind"] <= 2)
        both = np.concatenate([vp, flat["points"][corner_rows]])
        vi, ci = near_pairs(both, np.arange(m), self.RADIUS)
        sel = ci >= m
        self._near_rows = corner_rows[ci[sel] - m]
        self._near_at = np.searchsorted(vi[sel], np.arange(m + 1))
        #: Whether each vertex is a corner (see :meth:`corner`).
        self.corners = np.diff(self._near_at) > 0
        self._cache: dict[tuple[int, float, float], float] = {}
        self._svd: dict[tuple[tuple[float, ...], ...], tuple[Any, ...]] = {}

    def corner(self, a: int) -> bool:
        """Whether vertex ``a`` has a straight piece's end or a contact's point within :data:`RADIUS`."""
        return bool(self.corners[a])

    def near(self, a: int) -> list[int]:
        """The rows of kind 0, 1 or 2 within :data:`RADIUS` of vertex ``a``, ascending."""
        return self._near_rows[self._near_at[a]:self._near_at[a + 1]].tolist()  # type: ignore[no-any-return]

    def at_vertex(self, a: int) -> list[tuple[int, FloatArray]]:
        """The candidate rows that coincide with vertex ``a`` and their oriented normals."""
        lo, hi = int(self._at[a]), int(self._at[a + 1])
        nrm = self._pairs[2]
        return [(c, nrm[r]) for r, c in zip(range(lo, hi), self._pairs[1][lo:hi].tolist(), strict=True)]

    def slack(self, a: int, n: FloatArray) -> float:
        """How far the proved line along unit ``n`` lies past vertex ``a`` (within ``eps``), NaN when not proved."""
        key = (a, round(float(n[0]), 12), round(float(n[1]), 12))
        if key not in self._cache:
            self._cache[key] = self._prove(a, n)
        return self._cache[key]

    def _line(self, rows: list[int], contacts: list[int] | None, v: FloatArray, n: FloatArray,
              below: bool = False) -> float:
        """The offset past ``v`` of a dual line from one of ``rows`` (NaN: none within eps).

        ``below``: for a region that need not reach ``v``, any line at most ``eps`` past it.
        """
        forces, seen = self.flat["forces"], set()
        sel = slice(None) if contacts is None else contacts
        x, nrm, mu = self.x[sel], self.normals[sel], self.mu[sel]
        for r in rows:
            f = forces[r][sel]
            key = f.round(12).tobytes()
            if key in seen:
                continue
            seen.add(key)
            h = dual_support(x, nrm, mu, f, n, self._svd)
            off = h - float(n @ v)
            if off <= self.eps and (below or off >= -self.eps):  # one below v cannot support a piece through v
                return max(off, 0.0)
        return math.nan

    def _prove(self, a: int, n: FloatArray) -> float:
        v = self.vp[a]
        rows = self.near(a)
        if not rows:
            return math.nan
        full = self._line(rows, None, v, n)
        if not math.isnan(full) or self.k == 3:
            return full
        # k > 3: every piece through v separately, and the line must clear the hull.
        clear = float(np.max(self.vp @ n)) - float(n @ v)
        if clear > self.eps:
            return math.nan
        worst = max(clear, 0.0)
        kind, trip, curve, pts = self.flat["kind"], self.flat["triplet"], self.flat["curve"], self.flat["points"]
        done: set[int] = set()
        here = self.at_vertex(a)
        for r, _ in here:
            t = int(trip[r])
            if t >= 0:
                if t in done:
                    continue
                done.add(t)
                if any(int(trip[q]) == t and math.isfinite(float(nq[0])) and float(nq @ n) >= 1 - 1e-12
                       for q, nq in here):
                    continue  # the triplet's own normal at v: trusted as everywhere on the ring
                off = self._line([q for q in rows if int(trip[q]) == t], list(self.triplets[t]), v, n)
                if math.isnan(off):
                    return math.nan
                worst = max(worst, off)
            elif kind[r] == 1:  # a lone segment: its normal cone at an end is a half-plane
                ends = np.flatnonzero((curve == curve[r]) & (kind == 1) & (trip == -1))
                q = pts[ends[np.argmax(np.hypot(*(pts[ends] - pts[r]).T))]]
                if float(n @ (pts[r] - q)) < -self.eps:
                    return math.nan
                worst = max(worst, abs(float(n @ (pts[r] - v))))
            # kind 0, a contact's own point: supported along every direction
        # A triplet with a corner near v but no row at v: its region must stay below the line too,
        # which its samples alone (the hull) do not show so close to v.
        for t in sorted({int(trip[q]) for q in rows} - done - {-1}):
            off = self._line([q for q in rows if int(trip[q]) == t], list(self.triplets[t]), v, n, below=True)
            if math.isnan(off):
                return math.nan
            worst = max(worst, off)
        return worst
