r"""Candidate boundary curves of :math:`\tilde{\mathcal R}` for three contacts (Or & Rimon, section IV).

Everything here works in a normalised frame: positions are ``(x_i - o) / L`` for an origin
*o* and a length *L* chosen by the caller, and forces are fractions of the weight (w = 1).
With :math:`\tau = \sum_i x_i \times f_i` the COM is :math:`\tilde x = J E^T \tau = (-\tau_y,
\tau_x)` (the sign is derived in :mod:`solver.socp`; the paper prints :math:`J^T`).

Each generator returns a list of :class:`Candidate` objects: a feasible COM with the three
forces that hold it, the curve type (1, 2 or 3) and a curve id (type-1 and type-2 segments
are exact and carry their own id; all type-3 samples share id ``-1``).

Type-1 and type-2 segments are closed forms (trigonometric equations
:math:`a\cos\phi + b\sin\phi = c`, quadratics); the type-3 curves are in
:mod:`solver.analytic_type3`. No conic solver is used. Small cross products are written out
(:func:`_cross`): :func:`numpy.cross` costs more than the algebra.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Candidate", "PairEnds", "com_of", "in_cone", "type1_candidates", "type2_candidates"]

FloatArray = NDArray[np.float64]
#: The forces ``(f_i, f_j)`` at the two ends of a pair's tipping segment (empty: no segment).
PairEnds = list[tuple[list[float], list[float]]]
#: Relative tolerance of the cone-membership test on candidate forces.
CONE_TOL = 1e-9
#: Largest vertical moment (normalised frame, w = 1) of a kept type-3 candidate.
TAU_TOL = 1e-11


@dataclass(frozen=True)
class Candidate:
    """Candidate COM points (normalised frame) on one curve, with their forces.

    ``points`` is ``(n, 2)``, ``forces`` ``(n, 3, 3)`` (contact, xyz) in weights.
    ``states`` names each contact's state along the curve. ``phi`` ``(n, 3)`` holds the
    boundary angles of (5) for type-3 samples (None otherwise).
    """

    kind: int
    curve: int
    points: FloatArray
    forces: FloatArray
    states: tuple[str, str, str]
    phi: FloatArray | None = None


def com_of(x: FloatArray, forces: FloatArray) -> FloatArray:
    r"""COM :math:`\tilde x = (-\tau_y, \tau_x)` of forces ``(..., 3, 3)`` at points ``x (3, 3)``."""
    fx, fy, fz = forces[..., 0], forces[..., 1], forces[..., 2]
    out = np.empty((*forces.shape[:-2], 2))
    out[..., 0] = (fz * x[:, 0]).sum(axis=-1) - (fx * x[:, 2]).sum(axis=-1)  # -tau_y
    out[..., 1] = (fz * x[:, 1]).sum(axis=-1) - (fy * x[:, 2]).sum(axis=-1)  # tau_x
    return out


def in_cone(f: FloatArray, n: FloatArray, mu: float, tol: float = CONE_TOL) -> bool:
    r""":math:`\mu f\cdot n - \|f - (f\cdot n) n\| \ge -\text{tol}\,\|f\|` (zero force included)."""
    fn = float(f @ n)
    ft = float(np.linalg.norm(f - fn * n))
    return mu * fn - ft >= -tol * max(float(np.linalg.norm(f)), 1e-300)


def _wedge_angles(n: list[float], mu: float, h: list[float]) -> tuple[float, float] | None:
    r"""Extreme rays of :math:`\mathcal C \cap \mathrm{span}(h, e)` as angles in the (h, e) plane.

    A direction :math:`u = \cos\theta\, h + \sin\theta\, e` is in the cone iff
    :math:`u\cdot n \ge 1/\sqrt{1+\mu^2}`; with :math:`n_\Pi = (n\cdot h, n_z) = \ell(\cos\theta_n,
    \sin\theta_n)` this is :math:`|\theta - \theta_n| \le \arccos(1/(\ell\sqrt{1+\mu^2}))`.
    ``None`` when the plane meets the cone only at 0.
    """
    a, b = n[0] * h[0] + n[1] * h[1] + n[2] * h[2], n[2]
    ell = math.hypot(a, b)
    cos_alpha = 1.0 / math.sqrt(1.0 + mu * mu)
    if ell < cos_alpha * (1.0 - 1e-12):
        return None
    delta = math.acos(min(1.0, cos_alpha / ell))
    theta = math.atan2(b, a)
    return theta - delta, theta + delta


def type1_candidates(x: FloatArray, n: FloatArray, mu: FloatArray, curve0: int = 0,
                     s: FloatArray | None = None, t: FloatArray | None = None,
                     only: tuple[int, ...] = (0, 1, 2)) -> list[Candidate]:
    r"""Type-1 (tipping) segments: one force zero, Lemma IV.1.2 and Corollary IV.3.1.

    For the pair (i, j) with the third contact lifted, :math:`f_i + f_j = e` and
    :math:`\tau_z = e\cdot((x_j - x_i)\times f_j) = 0` put both forces in the vertical plane
    through the contacts, spanned by :math:`h = \tilde r/\rho` (:math:`r = x_j - x_i`,
    :math:`\rho = |\tilde r|`) and *e*. Writing :math:`f_j = p\,h + q\,e`,

    .. math:: \tilde x = \tilde x_i + \sigma\,\tilde r, \qquad \sigma = (\rho q - r_z p)/\rho,

    linear in :math:`f_j`. The feasible :math:`f_j` form the polygon
    :math:`W_j \cap (e - W_i)` of two planar wedges (:func:`_wedge_angles`), whose vertices are
    among 0, *e* and the crossings of their extreme rays; the extreme :math:`\sigma` are the
    segment's exact end points. With tangents ``s``, ``t`` the candidates carry the force
    angles ``phi`` (NaN for the lifted contact), starting points for type-3 refinement.
    ``only`` lists the pairs wanted, as positions in ((0, 1), (1, 2), (2, 0)); pair *p* gets
    curve id ``curve0 + p``. For the triplets of a larger stance, :func:`type1_of` computes each
    ordered pair's segment once.
    """
    xl, nl, mul = x.tolist(), n.tolist(), [float(m) for m in mu]
    sl = s.tolist() if s is not None else None
    tl = t.tolist() if t is not None else None
    out: list[Candidate] = []
    for curve, (i, j) in enumerate(((0, 1), (1, 2), (2, 0)), start=curve0):
        if curve - curve0 not in only:
            continue
        lifted = 3 - i - j
        ends = _pair_ends(xl[i], xl[j], nl[i], nl[j], mul[i], mul[j])
        if not ends:
            continue
        fl: list[list[list[float]]] = []
        phl: list[list[float]] = []
        for fi, fj in ends:
            row = [[0.0, 0.0, 0.0] for _ in range(3)]
            row[i], row[j] = fi, fj
            fl.append(row)
            ph = [math.nan] * 3
            if sl is not None and tl is not None:
                ph[i] = _angle(fi, sl[i], tl[i])
                ph[j] = _angle(fj, sl[j], tl[j])
            phl.append(ph)
        states = ["sticking"] * 3
        states[lifted] = "lifted"
        out.append(Candidate(1, curve, _com_rows(xl, fl), np.array(fl), (states[0], states[1], states[2]),
                             np.array(phl) if s is not None else None))
    return out


def _pair_ends(xi: list[float], xj: list[float], ni: list[float], nj: list[float], mui: float, muj: float
               ) -> PairEnds:
    """The forces ``(f_i, f_j)`` at the two ends of the tipping segment of the pair (i, j); [] if it has none."""
    r = [xj[d] - xi[d] for d in range(3)]
    rho = math.hypot(r[0], r[1])
    if rho <= 1e-12:
        return []
    h = [r[0] / rho, r[1] / rho, 0.0]
    wi = _wedge_angles(ni, mui, h)
    wj = _wedge_angles(nj, muj, h)
    if wi is None or wj is None:
        return []
    cands = [(0.0, 0.0), (0.0, 1.0)]
    for ta in wj:
        a0, a1 = math.cos(ta), math.sin(ta)
        for tb in wi:
            b0, b1 = math.cos(tb), math.sin(tb)
            # s a = (0, 1) - t b  ->  [a, b] (s, t) = (0, 1)
            det = a0 * b1 - b0 * a1
            if abs(det) < 1e-14:
                continue
            sa, tb_ = -b0 / det, a0 / det
            if sa >= -1e-12 and tb_ >= -1e-12:
                cands.append((max(sa, 0.0) * a0, max(sa, 0.0) * a1))
    feas = []
    for p, q in cands:
        fj = [p * h[0], p * h[1], q]
        fi = [-fj[0], -fj[1], 1.0 - q]
        if _in_cone_l(fj, nj, muj) and _in_cone_l(fi, ni, mui):
            sigma = (rho * q - r[2] * p) / rho
            feas.append((sigma, fi, fj))
    if not feas:
        return []
    feas.sort(key=lambda v: v[0])
    return [(feas[0][1], feas[0][2]), (feas[-1][1], feas[-1][2])]


def _com_rows(xl: list[list[float]], fl: list[list[list[float]]]) -> FloatArray:
    """:func:`com_of` on plain lists: ``fl[row][contact]`` forces at the points ``xl``."""
    (x0, y0, z0), (x1, y1, z1), (x2, y2, z2) = xl
    # 0.0 + ... in order: the float sum() of the three terms, to the bit (signed zeros included)
    return np.array([[0.0 + (f0[2] * x0 - f0[0] * z0) + (f1[2] * x1 - f1[0] * z1) + (f2[2] * x2 - f2[0] * z2),
                      0.0 + (f0[2] * y0 - f0[1] * z0) + (f1[2] * y1 - f1[1] * z1) + (f2[2] * y2 - f2[1] * z2)]
                     for f0, f1, f2 in fl])


def _solve_trig(a: float, b: float, c: float) -> list[float]:
    r"""All :math:`\phi` with :math:`a\cos\phi + b\sin\phi = c`."""
    r = math.hypot(a, b)
    if r <= 1e-15 or abs(c) > r:
        return []
    base, d = math.atan2(b, a), math.acos(max(-1.0, min(1.0, c / r)))
    return [base - d] if d < 1e-12 else [base - d, base + d]


def _dot(a: list[float], b: list[float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _in_cone_l(f: list[float], n: list[float], mu: float, tol: float = CONE_TOL) -> bool:
    """:func:`in_cone` on plain lists (no numpy overhead)."""
    fn = f[0] * n[0] + f[1] * n[1] + f[2] * n[2]  # _dot written out: this runs per candidate force
    ff = f[0] * f[0] + f[1] * f[1] + f[2] * f[2]
    return mu * fn - math.sqrt(max(ff - fn * fn, 0.0)) >= -tol * max(math.sqrt(ff), 1e-300)


def _angle(f: list[float], s: list[float], t: list[float]) -> float:
    """Angle of the tangential part of *f* in the (s, t) basis (NaN for a zero force)."""
    if abs(f[0]) + abs(f[1]) + abs(f[2]) <= 1e-12:
        return math.nan
    return math.atan2(_dot(f, t), _dot(f, s))


def _ray_in_cone(v: list[float], n: list[float], mu: float) -> tuple[float, float] | None:
    r"""The interval of :math:`t \ge 0` with :math:`e - t v \in \mathcal C` (None if empty or unbounded).

    :math:`g(t) = e - t v` is in the cone iff :math:`g\cdot n \ge 0` and
    :math:`Q(t) = (1+\mu^2)(g\cdot n)^2 - |g|^2 \ge 0`, a quadratic in *t*; the set is an
    interval whose end points are among 0 and the roots.
    """
    a0, a1 = n[2], _dot(v, n)
    k = 1.0 + mu * mu
    q2 = k * a1 * a1 - _dot(v, v)
    q1 = -2.0 * k * a0 * a1 + 2.0 * v[2]
    q0 = k * a0 * a0 - 1.0
    pts = [0.0]
    if abs(q2) > 1e-14:
        disc = q1 * q1 - 4 * q2 * q0
        if disc >= 0:
            sq = math.sqrt(disc)
            pts += [(-q1 - sq) / (2 * q2), (-q1 + sq) / (2 * q2)]
    elif abs(q1) > 1e-14:
        pts.append(-q0 / q1)
    if abs(a1) > 1e-14:
        pts.append(a0 / a1)
    pts = sorted(p for p in pts if p >= 0.0)
    v0, v1, v2 = v
    ok = [p for p in pts if _in_cone_l([-p * v0, -p * v1, 1.0 - p * v2], n, mu)]  # g(p) = e - p v
    if not ok:
        return None
    lo, hi = ok[0], ok[-1]
    far = hi + 1.0 + hi
    if _in_cone_l([-far * v0, -far * v1, 1.0 - far * v2], n, mu):
        return None  # unbounded: not a tame stance
    return lo, hi


def type2_candidates(
    x: FloatArray, n: FloatArray, s: FloatArray, t: FloatArray, mu: FloatArray, curve0: int = 100
) -> list[Candidate]:
    r"""Type-2 segments: sliding at two contacts, rolling about the third (Corollary IV.3.2).

    For the rolling contact *r* the sliding contact *i* has a fixed direction
    :math:`u_i(\phi_i^*)` whose tangent plane (normal :math:`m_i = M_i u_i`) contains
    :math:`x_r`: equation (6) is :math:`m_i\cdot(x_r - x_i) = 0`, i.e.
    :math:`\cos\phi\, s_i\cdot q + \sin\phi\, t_i\cdot q = \mu_i\, n_i\cdot q` with
    :math:`q = x_r - x_i`. Then :math:`\tau_z = \sum_{i\ne r} c_i \alpha_i = 0` with
    :math:`\alpha_i = e\cdot((x_i - x_r)\times u_i)` fixes the ratio
    :math:`(c_i, c_j) \propto (|\alpha_j|, |\alpha_i|)` (needs opposite signs), so
    :math:`f_r = e - t\,v`, :math:`v = c_i u_i + c_j u_j`, and :math:`\tilde x` is affine in
    *t*: a straight segment, clipped to :math:`f_r \in \mathcal C_r` (:func:`_ray_in_cone`).
    The candidates carry the angles of (5) of their forces (``phi``, NaN for a zero force).
    Plain floats throughout: the problem is tiny.
    """
    xl, nl, sl, tl, mul = x.tolist(), n.tolist(), s.tolist(), t.tolist(), [float(m) for m in mu]
    out: list[Candidate] = []
    curve = curve0
    for r in range(3):
        i, j = [m for m in range(3) if m != r]
        sols: list[list[tuple[float, list[float]]]] = []
        for m in (i, j):
            q = [xl[r][0] - xl[m][0], xl[r][1] - xl[m][1], xl[r][2] - xl[m][2]]
            phis = _solve_trig(_dot(sl[m], q), _dot(tl[m], q), mul[m] * _dot(nl[m], q))
            sm, tm, nm, mu_m = sl[m], tl[m], nl[m], mul[m]
            sol = []
            for p in phis:
                mc, ms = mu_m * math.cos(p), mu_m * math.sin(p)  # u = mu cos s + mu sin t + n, as (mu cos) s
                sol.append((p, [mc * sm[0] + ms * tm[0] + nm[0], mc * sm[1] + ms * tm[1] + nm[1],
                                mc * sm[2] + ms * tm[2] + nm[2]]))
            sols.append(sol)
        for pi, ui in sols[0]:
            for pj, uj in sols[1]:
                curve += 1
                al_i = (xl[i][0] - xl[r][0]) * ui[1] - (xl[i][1] - xl[r][1]) * ui[0]
                al_j = (xl[j][0] - xl[r][0]) * uj[1] - (xl[j][1] - xl[r][1]) * uj[0]
                if not al_i * al_j < 0:
                    continue
                ci, cj = abs(al_j), abs(al_i)
                norm = ci + cj
                ci, cj = ci / norm, cj / norm
                v = [ci * ui[d] + cj * uj[d] for d in range(3)]
                rng = _ray_in_cone(v, nl[r], mul[r])
                if rng is None:
                    continue
                fl: list[list[list[float]]] = []
                phl: list[list[float]] = []
                for tt in rng:
                    fr = [-tt * v[0], -tt * v[1], 1.0 - tt * v[2]]
                    row = [fr, fr, fr]
                    row[i] = [tt * ci * c for c in ui]
                    row[j] = [tt * cj * c for c in uj]
                    fl.append(row)
                    ph = [0.0] * 3
                    ph[r] = _angle(fr, sl[r], tl[r])
                    ph[i], ph[j] = (pi, pj) if tt > 1e-12 else (math.nan, math.nan)
                    phl.append(ph)
                states = ["sliding"] * 3
                states[r] = "sticking"
                out.append(Candidate(2, curve, _com_rows(xl, fl), np.array(fl), (states[0], states[1], states[2]),
                                     np.array(phl)))
    return out


#: Components (1, 2, 0) and (2, 0, 1) of a 3-vector: ``a x b = a[_C1] b[_C2] - a[_C2] b[_C1]``.
_C1, _C2 = np.array([1, 2, 0]), np.array([2, 0, 1])


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    r"""``a x b`` over the last axis (broadcasting): :math:`(a_1b_2 - a_2b_1,\ a_2b_0 - a_0b_2,\ a_0b_1 - a_1b_0)`.

    Seven array operations whatever the shapes (:func:`numpy.cross` costs more than the algebra),
    each component the same two products and difference as written out. ``take`` rather than
    fancy indexing: its result is C-ordered, and so the product, as the matrix products and
    ``einsum`` calls downstream expect (a layout change would change their rounding).
    """
    return np.asarray(a.take(_C1, axis=-1) * b.take(_C2, axis=-1) - a.take(_C2, axis=-1) * b.take(_C1, axis=-1))
