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

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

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


def dual_support(x: FloatArray, normals: FloatArray, mu: FloatArray, forces: FloatArray, n: FloatArray) -> float:
    r"""The support value :math:`\lambda_z` of a dual certificate for direction ``n`` at forces ``forces``, or NaN.

    Parameters
    ----------
    x, normals, mu
        The contacts *S*: normalised positions and unit normals ``(c, 3)``, friction ``(c,)``.
    forces
        ``(c, 3)`` forces (weights) of a candidate point: complementarity is taken from them.
    n
        ``(2,)`` unit direction.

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
    w = np.stack([-nx * x[:, 2], -ny * x[:, 2], nx * x[:, 0] + ny * x[:, 1]], axis=1)
    a = np.stack([-x[:, 1], x[:, 0], np.zeros(len(x))], axis=1)
    mag = np.sqrt((forces * forces).sum(axis=1))
    fn = (forces * normals).sum(axis=1)
    ft = forces - fn[:, None] * normals
    ftn = np.sqrt((ft * ft).sum(axis=1))
    lifted = mag <= _LIFTED
    sliding = ~lifted & (mu * fn - ftn <= _SLIDING * mag) & (ftn > 0)
    loaded = np.flatnonzero(~lifted).tolist()
    slide = np.flatnonzero(sliding).tolist()
    if not loaded:
        return math.nan
    # Unknowns (lambda, nu, s_j for each sliding j): lambda + nu a_k - s_k m_k = w_k for each loaded k.
    cols = 4 + len(slide)
    mat = np.zeros((3 * len(loaded), cols))
    rhs = np.zeros(3 * len(loaded))
    for row, k in enumerate(loaded):
        block = slice(3 * row, 3 * row + 3)
        mat[block, :3] = np.eye(3)
        mat[block, 3] = a[k]
        if k in slide:
            m_k = mu[k] * normals[k] - ft[k] / ftn[k]
            mat[block, 4 + slide.index(k)] = -m_k
        rhs[block] = w[k]
    u, sv, vt = np.linalg.svd(mat)
    scale = max(float(sv[0]), 1.0)
    rank = int(np.count_nonzero(sv > _RANK * scale))
    z0 = vt[:rank].T @ ((u[:, :rank].T @ rhs) / sv[:rank])
    if float(np.abs(mat @ z0 - rhs).max()) > 1e-9 * max(1.0, float(np.abs(rhs).max())):
        return math.nan  # the equations have no solution: the direction is not in the cone
    null = vt[rank:]
    if len(null) > 1:
        return math.nan  # more than one free parameter: not a case the analytic pieces produce
    z1 = null[0] if len(null) else np.zeros(cols)
    # Each inequality g(z0 + t z1) >= 0 as a function of t: linear for s_j, a cone for lifted contacts.
    size = max(1.0, float(np.abs(w).max()))

    def margins(t: float) -> float:
        # Every contact's residual in its dual cone, recomputed from (lambda, nu) alone: the
        # certificate's validity does not rest on how the equations were solved.
        z = z0 + t * z1
        y = z[:3] + z[3] * a - w
        yn = (y * normals).sum(axis=1)
        yt = y - yn[:, None] * normals
        return float(np.min(yn - mu * np.sqrt((yt * yt).sum(axis=1))))

    if not len(null):
        return float(z0[2]) if margins(0.0) >= -_INSIDE * size else math.nan
    # One free parameter: the feasible t form an interval (a convex set on a line); its ends are
    # among the roots of s_j(t) = 0, y_n(t) = 0 and y_n^2 = mu^2 |y_t|^2. Try the midpoints.
    breaks: list[float] = []
    for j in range(len(slide)):
        if abs(z1[4 + j]) > 1e-15:
            breaks.append(-float(z0[4 + j]) / float(z1[4 + j]))
    for k in np.flatnonzero(lifted).tolist():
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
    at_vertex
        For each vertex, the candidate rows that coincide with it and their oriented normals.
    triplets
        The contacts of each triplet's curve (``flat["triplet"]`` indexes it).
    eps
        Coincidence of points (stance scales); the proved lines' offsets from *v* are returned.
    """

    #: How far (stance scales) from a hull vertex the rows that may prove its normals are looked for.
    RADIUS = 1e-6

    def __init__(self, st: Stance, flat: dict[str, Any], vp: FloatArray,
                 at_vertex: list[list[tuple[int, FloatArray]]], triplets: list[tuple[int, ...]], eps: float) -> None:
        from solver.analytic_hull import near_pairs  # the hull module imports this one

        self.x = (st.positions - st.centroid) / st.scale
        self.normals, self.mu, self.k = st.normals, st.mu, st.k
        self.flat, self.vp, self.at_vertex, self.triplets, self.eps = flat, vp, at_vertex, triplets, eps
        corner_rows = np.flatnonzero(flat["kind"] <= 2)
        m = len(vp)
        both = np.concatenate([vp, flat["points"][corner_rows]])
        vi, ci = near_pairs(both, np.arange(m), self.RADIUS)
        self.near: list[list[int]] = [[] for _ in range(m)]
        for a, c in zip(vi.tolist(), ci.tolist(), strict=True):
            if c >= m:
                self.near[a].append(int(corner_rows[c - m]))
        self._cache: dict[tuple[int, float, float], float] = {}

    def corner(self, a: int) -> bool:
        """Whether vertex ``a`` has a straight piece's end or a contact's point within :data:`RADIUS`."""
        return bool(self.near[a])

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
            h = dual_support(x, nrm, mu, f, n)
            off = h - float(n @ v)
            if off <= self.eps and (below or off >= -self.eps):  # one below v cannot support a piece through v
                return max(off, 0.0)
        return math.nan

    def _prove(self, a: int, n: FloatArray) -> float:
        v = self.vp[a]
        rows = self.near[a]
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
        for r, _ in self.at_vertex[a]:
            t = int(trip[r])
            if t >= 0:
                if t in done:
                    continue
                done.add(t)
                if any(int(trip[q]) == t and math.isfinite(float(nq[0])) and float(nq @ n) >= 1 - 1e-12
                       for q, nq in self.at_vertex[a]):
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
