r"""Candidate boundary curves of :math:`\tilde{\mathcal R}` for three contacts (Or & Rimon, section IV).

Everything here works in a normalised frame: positions are ``(x_i - o) / L`` for an origin
*o* and a length *L* chosen by the caller, and forces are fractions of the weight (w = 1).
With :math:`\tau = \sum_i x_i \times f_i` the COM is :math:`\tilde x = J E^T \tau = (-\tau_y,
\tau_x)` (the sign is derived in :mod:`solver.socp`; the paper prints :math:`J^T`).

Each generator returns a list of :class:`Candidate` objects: a feasible COM with the three
forces that hold it, the curve type (1, 2 or 3) and a curve id (type-1 and type-2 segments
are exact and carry their own id; all type-3 samples share id ``-1``).

No conic solver is used: every step is closed form (trigonometric equations
:math:`a\cos\phi + b\sin\phi = c`, quadratics) except the root finding along the type-3
zero set, which is a vectorised bisection.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Candidate", "com_of", "in_cone", "type1_candidates", "type2_candidates", "type3_candidates"]

FloatArray = NDArray[np.float64]
E_Z = np.array([0.0, 0.0, 1.0])
#: Relative tolerance of the cone-membership test on candidate forces.
CONE_TOL = 1e-9


@dataclass(frozen=True)
class Candidate:
    """Candidate COM points (normalised frame) on one curve, with their forces.

    ``points`` is ``(n, 2)``, ``forces`` ``(n, 3, 3)`` (contact, xyz) in weights.
    ``states`` names each contact's state along the curve.
    """

    kind: int
    curve: int
    points: FloatArray
    forces: FloatArray
    states: tuple[str, str, str]


def com_of(x: FloatArray, forces: FloatArray) -> FloatArray:
    r"""COM :math:`\tilde x = (-\tau_y, \tau_x)` of forces ``(..., 3, 3)`` at points ``x (3, 3)``."""
    tau = np.cross(x, forces).sum(axis=-2)
    return np.stack([-tau[..., 1], tau[..., 0]], axis=-1)


def in_cone(f: FloatArray, n: FloatArray, mu: float, tol: float = CONE_TOL) -> bool:
    r""":math:`\mu f\cdot n - \|f - (f\cdot n) n\| \ge -\text{tol}\,\|f\|` (zero force included)."""
    fn = float(f @ n)
    ft = float(np.linalg.norm(f - fn * n))
    return mu * fn - ft >= -tol * max(float(np.linalg.norm(f)), 1e-300)


def _wedge_angles(n: FloatArray, mu: float, h: FloatArray) -> tuple[float, float] | None:
    r"""Extreme rays of :math:`\mathcal C \cap \mathrm{span}(h, e)` as angles in the (h, e) plane.

    A direction :math:`u = \cos\theta\, h + \sin\theta\, e` is in the cone iff
    :math:`u\cdot n \ge 1/\sqrt{1+\mu^2}`; with :math:`n_\Pi = (n\cdot h, n_z) = \ell(\cos\theta_n,
    \sin\theta_n)` this is :math:`|\theta - \theta_n| \le \arccos(1/(\ell\sqrt{1+\mu^2}))`.
    ``None`` when the plane meets the cone only at 0.
    """
    a, b = float(n @ h), float(n[2])
    ell = math.hypot(a, b)
    cos_alpha = 1.0 / math.sqrt(1.0 + mu * mu)
    if ell < cos_alpha * (1.0 - 1e-12):
        return None
    delta = math.acos(min(1.0, cos_alpha / ell))
    theta = math.atan2(b, a)
    return theta - delta, theta + delta


def type1_candidates(x: FloatArray, n: FloatArray, mu: FloatArray, curve0: int = 0) -> list[Candidate]:
    r"""Type-1 (tipping) segments: one force zero, Lemma IV.1.2 and Corollary IV.3.1.

    For the pair (i, j) with the third contact lifted, :math:`f_i + f_j = e` and
    :math:`\tau_z = e\cdot((x_j - x_i)\times f_j) = 0` put both forces in the vertical plane
    through the contacts, spanned by :math:`h = \tilde r/\rho` (:math:`r = x_j - x_i`,
    :math:`\rho = |\tilde r|`) and *e*. Writing :math:`f_j = p\,h + q\,e`,

    .. math:: \tilde x = \tilde x_i + \sigma\,\tilde r, \qquad \sigma = (\rho q - r_z p)/\rho,

    linear in :math:`f_j`. The feasible :math:`f_j` form the polygon
    :math:`W_j \cap (e - W_i)` of two planar wedges (:func:`_wedge_angles`), whose vertices are
    among 0, *e* and the crossings of their extreme rays; the extreme :math:`\sigma` are the
    segment's exact end points.
    """
    out: list[Candidate] = []
    for curve, (i, j) in enumerate(((0, 1), (1, 2), (2, 0)), start=curve0):
        lifted = 3 - i - j
        r = x[j] - x[i]
        rho = math.hypot(r[0], r[1])
        if rho <= 1e-12:
            continue
        h = np.array([r[0] / rho, r[1] / rho, 0.0])
        wi = _wedge_angles(n[i], float(mu[i]), h)
        wj = _wedge_angles(n[j], float(mu[j]), h)
        if wi is None or wj is None:
            continue
        cands = [np.zeros(2), np.array([0.0, 1.0])]
        for ta in wj:
            a = np.array([math.cos(ta), math.sin(ta)])
            for tb in wi:
                b = np.array([math.cos(tb), math.sin(tb)])
                # s a = (0, 1) - t b  ->  [a, b] (s, t) = (0, 1)
                m = np.array([[a[0], b[0]], [a[1], b[1]]])
                det = m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]
                if abs(det) < 1e-14:
                    continue
                s = (0.0 * m[1, 1] - m[0, 1] * 1.0) / det
                t = (m[0, 0] * 1.0 - m[1, 0] * 0.0) / det
                if s >= -1e-12 and t >= -1e-12:
                    cands.append(max(s, 0.0) * a)
        feas = []
        for pq in cands:
            fj = pq[0] * h + pq[1] * E_Z
            fi = E_Z - fj
            if in_cone(fj, n[j], float(mu[j])) and in_cone(fi, n[i], float(mu[i])):
                sigma = (rho * pq[1] - r[2] * pq[0]) / rho
                feas.append((sigma, fi, fj))
        if not feas:
            continue
        feas.sort(key=lambda v: v[0])
        ends = [feas[0], feas[-1]]
        forces = np.zeros((2, 3, 3))
        for row, (_, fi, fj) in enumerate(ends):
            forces[row, i], forces[row, j] = fi, fj
        states = ["sticking"] * 3
        states[lifted] = "lifted"
        out.append(Candidate(1, curve, com_of(x, forces), forces, (states[0], states[1], states[2])))
    return out


def _boundary_dirs(s: FloatArray, t: FloatArray, n: FloatArray, mu: float, phi: FloatArray) -> FloatArray:
    r"""Equation (5): :math:`u(\phi) = \mu\cos\phi\, s + \mu\sin\phi\, t + n`, shape ``(..., 3)``."""
    c, sn = np.cos(phi)[..., None], np.sin(phi)[..., None]
    return mu * c * s + mu * sn * t + n


def _solve_trig(a: float, b: float, c: float) -> list[float]:
    r"""All :math:`\phi` with :math:`a\cos\phi + b\sin\phi = c`."""
    r = math.hypot(a, b)
    if r <= 1e-15 or abs(c) > r:
        return []
    base, d = math.atan2(b, a), math.acos(max(-1.0, min(1.0, c / r)))
    return [base - d] if d < 1e-12 else [base - d, base + d]


def _ray_in_cone(v: FloatArray, n: FloatArray, mu: float) -> tuple[float, float] | None:
    r"""The interval of :math:`t \ge 0` with :math:`e - t v \in \mathcal C` (None if empty or unbounded).

    :math:`g(t) = e - t v` is in the cone iff :math:`g\cdot n \ge 0` and
    :math:`Q(t) = (1+\mu^2)(g\cdot n)^2 - |g|^2 \ge 0`, a quadratic in *t*; the set is an
    interval whose end points are among 0 and the roots.
    """
    a0, a1 = float(n[2]), float(v @ n)
    k = 1.0 + mu * mu
    q2 = k * a1 * a1 - float(v @ v)
    q1 = -2.0 * k * a0 * a1 + 2.0 * float(v[2])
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
    ok = [p for p in pts if in_cone(E_Z - p * v, n, mu)]
    if not ok:
        return None
    lo, hi = ok[0], ok[-1]
    if in_cone(E_Z - (hi + 1.0 + hi) * v, n, mu):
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
    """
    out: list[Candidate] = []
    curve = curve0
    for r in range(3):
        i, j = [m for m in range(3) if m != r]
        sols = []
        for m in (i, j):
            q = x[r] - x[m]
            phis = _solve_trig(float(s[m] @ q), float(t[m] @ q), float(mu[m] * (n[m] @ q)))
            sols.append([_boundary_dirs(s[m], t[m], n[m], float(mu[m]), np.asarray(p)) for p in phis])
        for ui in sols[0]:
            for uj in sols[1]:
                curve += 1
                al_i = float(np.cross(x[i] - x[r], ui)[2])
                al_j = float(np.cross(x[j] - x[r], uj)[2])
                if not al_i * al_j < 0:
                    continue
                ci, cj = abs(al_j), abs(al_i)
                norm = ci + cj
                ci, cj = ci / norm, cj / norm
                v = ci * ui + cj * uj
                rng = _ray_in_cone(v, n[r], float(mu[r]))
                if rng is None:
                    continue
                forces = np.zeros((2, 3, 3))
                for row, tt in enumerate(rng):
                    forces[row, r] = E_Z - tt * v
                    forces[row, i] = tt * ci * ui
                    forces[row, j] = tt * cj * uj
                states = ["sliding"] * 3
                states[r] = "sticking"
                out.append(Candidate(2, curve, com_of(x, forces), forces, (states[0], states[1], states[2])))
    return out


def _h_col(x: FloatArray, u: FloatArray) -> FloatArray:
    r"""Equation (3): :math:`H_i u = (u_x, u_y, e\cdot(x_i\times u))`."""
    return np.stack([u[..., 0], u[..., 1], x[0] * u[..., 1] - x[1] * u[..., 0]], axis=-1)


def _e_col(x: FloatArray, frame: tuple[FloatArray, FloatArray, FloatArray], m: FloatArray) -> FloatArray:
    r"""Equation (7): :math:`E_i l_i` with :math:`l_i = R_{90} E_o M_i u_i = n_o \times m_i`."""
    so, to, no = frame
    ell = np.cross(no, m)
    return np.stack([ell @ so, ell @ to, np.cross(x, ell) @ no], axis=-1)


def _lin_cols(x: FloatArray, s: FloatArray, t: FloatArray, n: FloatArray, mu: float,
              frame: tuple[FloatArray, FloatArray, FloatArray]) -> tuple[FloatArray, FloatArray]:
    r"""Matrices K, L with :math:`H_i u_i(\phi) = K P` and :math:`E_i l_i(\phi)/\mu_i = L P`,
    :math:`P = (\cos\phi, \sin\phi, 1)` (both columns are linear in *P*)."""
    k = np.stack([_h_col(x, mu * s), _h_col(x, mu * t), _h_col(x, n)], axis=1)
    l_ = np.stack([_e_col(x, frame, s), _e_col(x, frame, t), _e_col(x, frame, -mu * n)], axis=1)
    return k, l_


def _trig_vec(phi: FloatArray) -> FloatArray:
    return np.stack([np.cos(phi), np.sin(phi), np.ones_like(phi)], axis=-1)


def _curve_by(param: int, x: FloatArray, n: FloatArray, s: FloatArray, t: FloatArray, mu: FloatArray,
              frame: tuple[FloatArray, FloatArray, FloatArray], samples: int) -> FloatArray:
    r"""Points :math:`(\phi_1, \phi_2, \phi_3)` of (3) and (7), parametrised by :math:`\phi_{param}`.

    With :math:`\phi_a` fixed, both determinants are bilinear: :math:`D = P_b^T A P_c`,
    :math:`G = P_b^T B P_c`. Hence :math:`P_c \propto q = (A^T P_b) \times (B^T P_b)`, which is of
    the form :math:`(\cos, \sin, 1)` iff :math:`F(\phi_b) = q_1^2 + q_2^2 - q_3^2 = 0`, a
    trigonometric polynomial of degree 4: its coefficients come from 9 samples by FFT, its
    roots from the eigenvalues of an 8 x 8 companion matrix (:math:`z = e^{i\phi_b}`).
    Finally :math:`\phi_c` is re-solved from (3) in closed form (so :math:`\tau_z = 0` to rounding).
    """
    a = param
    b, c = (a + 1) % 3, (a + 2) % 3
    ka, la = _lin_cols(x[a], s[a], t[a], n[a], float(mu[a]), frame)
    kb, lb = _lin_cols(x[b], s[b], t[b], n[b], float(mu[b]), frame)
    kc, lc = _lin_cols(x[c], s[c], t[c], n[c], float(mu[c]), frame)
    phi_a = np.linspace(0.0, 2 * np.pi, samples, endpoint=False)
    pa = _trig_vec(phi_a)
    wa, va = pa @ ka.T, pa @ la.T  # (N, 3): H_a u_a and E_a l_a / mu_a
    # A[n, j, k] = det[wa, K_b[:, j], K_c[:, k]]
    A = np.einsum("ni,jki->njk", wa, np.cross(kb.T[:, None, :], kc.T[None, :, :]))
    B = np.einsum("ni,jki->njk", va, np.cross(lb.T[:, None, :], lc.T[None, :, :]))
    th = 2 * np.pi * np.arange(9) / 9
    pb = _trig_vec(th)  # (9, 3)
    qa = np.einsum("mj,njk->nmk", pb, A)
    qb = np.einsum("mj,njk->nmk", pb, B)
    q = np.cross(qa, qb)
    f = q[..., 0] ** 2 + q[..., 1] ** 2 - q[..., 2] ** 2  # (N, 9)
    ck = np.fft.fft(f, axis=1) / 9  # F(th) = sum_k ck[k] e^{i k th}, k = -4..4 (aliased)
    coef = np.concatenate([ck[:, 5:], ck[:, :5]], axis=1)  # k = -4..4 -> z^0..z^8
    lead = coef[:, 8]
    scale = np.max(np.abs(coef), axis=1)
    good = np.abs(lead) > 1e-10 * scale
    comp = np.zeros((samples, 8, 8), complex)
    comp[:, 1:, :-1] = np.eye(7)
    with np.errstate(invalid="ignore", divide="ignore"):
        comp[:, :, -1] = -coef[:, :8] / np.where(good, lead, 1.0)[:, None]
    z = np.linalg.eigvals(comp[good])
    on = np.abs(np.abs(z) - 1.0) < 1e-5
    rows = np.nonzero(on)[0]
    phi_b = np.angle(z[on])
    phi_a = phi_a[good][rows]
    pbv = _trig_vec(phi_b)
    gb = np.einsum("nj,njk->nk", pbv, B[good][rows])  # G = gb . P_c
    # Re-solve (3) for phi_c in closed form (alpha cos + beta sin + gamma = 0) and keep the
    # solutions that also satisfy (7); this also covers q = 0, where (3) and (7) coincide.
    wab = np.cross(wa[good][rows], pbv @ kb.T)
    al, be, ga = wab @ kc[:, 0], wab @ kc[:, 1], wab @ kc[:, 2]
    r = np.hypot(al, be)
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.arccos(-ga / r)
    base = np.arctan2(be, al)
    cand = np.stack([base - d, base + d], axis=1)  # (n, 2)
    gval = np.einsum("nk,nmk->nm", gb, _trig_vec(cand))
    ok2 = np.isfinite(cand) & (np.abs(gval) <= 1e-6 * np.linalg.norm(gb, axis=1)[:, None])
    ok2[:, 1] &= d > 1e-9  # a double root once
    ii, jj = np.nonzero(ok2)
    phi_a, phi_b, phi_c = phi_a[ii], phi_b[ii], cand[ii, jj]
    ok = np.ones(len(ii), bool)
    out = np.zeros((int(ok.sum()), 3))
    out[:, a], out[:, b], out[:, c] = phi_a[ok], phi_b[ok], phi_c[ok]
    return out


def type3_candidates(
    x: FloatArray, n: FloatArray, s: FloatArray, t: FloatArray, mu: FloatArray,
    frame: tuple[FloatArray, FloatArray, FloatArray], samples: int = 96,
) -> Candidate | None:
    r"""Samples of the type-3 curves: all three forces on their cone boundaries (Corollary IV.3.3).

    :math:`f_i = c_i u_i(\phi_i)` with (3) :math:`\det[H_1u_1\ H_2u_2\ H_3u_3] = 0` (zero vertical
    moment) and (7) :math:`\det[E_1l_1\ E_2l_2\ E_3l_3] = 0` (the lines :math:`l_{i0}` concurrent).
    The 1-D solution set is sampled three times, parametrised by each :math:`\phi_i` in turn
    (``samples`` values each, :func:`_curve_by`), so that no branch is sampled only where it is
    steep in its parameter. The :math:`c_i` come from :math:`\sum c_i u_i = e` (Cramer's rule);
    only :math:`c_i > 0` is kept.
    """
    phi = np.concatenate([_curve_by(p, x, n, s, t, mu, frame, samples) for p in range(3)])
    if phi.size == 0:
        return None
    u = np.stack([_boundary_dirs(s[m], t[m], n[m], float(mu[m]), phi[:, m]) for m in range(3)], axis=1)
    # Cramer's rule for sum_i c_i u_i = e, rows of u are the u_i.
    det = np.einsum("nk,nk->n", np.cross(u[:, 0], u[:, 1]), u[:, 2])
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.stack([np.cross(u[:, 1], u[:, 2])[:, 2], np.cross(u[:, 2], u[:, 0])[:, 2],
                      np.cross(u[:, 0], u[:, 1])[:, 2]], axis=1) / det[:, None]
    keep = np.all(c > 0, axis=1) & np.all(np.isfinite(c), axis=1)
    if not np.any(keep):
        return None
    forces = c[keep, :, None] * u[keep]
    return Candidate(3, -1, com_of(x, forces), forces, ("sliding", "sliding", "sliding"))
