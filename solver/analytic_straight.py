r"""Type-2 segments of many triplets at once (:func:`~solver.analytic_curves.type2_candidates`, vectorised).

The same closed forms as the per-triplet code, for every triplet, rolling contact and pair of
solutions of (6) in one pass of array operations: a *k* > 3 stance has up to
:math:`\binom{k}{3}` triplets, and per triplet the work is a few dozen scalar operations, which in
plain Python cost more in the interpreter than in arithmetic. The candidates come out in the same
order, with the same curve ids, as triplet by triplet.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from solver.analytic_curves import CONE_TOL, Candidate

__all__ = ["type2_many"]

FloatArray = NDArray[np.float64]
#: (rolling contact, its two sliding contacts), in type2_candidates' order.
_ROLES = ((0, 1, 2), (1, 0, 2), (2, 0, 1))
_STATES: dict[int, tuple[str, str, str]] = {0: ("sticking", "sliding", "sliding"), 1: ("sliding", "sticking", "sliding"),
                                             2: ("sliding", "sliding", "sticking")}


def _in_cone(g: FloatArray, n: FloatArray, mu: FloatArray) -> NDArray[np.bool_]:
    r"""``_in_cone_l`` of rows ``g (..., 3)``: :math:`\mu g\cdot n - \|g_t\| \ge -\text{tol}\,\|g\|`."""
    gn = (g * n).sum(axis=-1)
    gg = (g * g).sum(axis=-1)
    ft = np.sqrt(np.maximum(gg - gn * gn, 0.0))
    return np.asarray(mu * gn - ft >= -CONE_TOL * np.maximum(np.sqrt(gg), 1e-300))


def _ray_in_cone(v: FloatArray, n: FloatArray, mu: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    r"""``_ray_in_cone`` of rows ``v (R, 3)``: the *t* interval with :math:`e - t v \in \mathcal C`, whether any and bounded."""
    a0, a1 = n[:, 2], (v * n).sum(axis=1)
    k = 1.0 + mu * mu
    q2 = k * a1 * a1 - (v * v).sum(axis=1)
    q1 = -2.0 * k * a0 * a1 + 2.0 * v[:, 2]
    q0 = k * a0 * a0 - 1.0
    pts = np.full((len(v), 4), np.nan)
    pts[:, 0] = 0.0
    quad = np.abs(q2) > 1e-14
    disc = q1 * q1 - 4 * q2 * q0
    two = quad & (disc >= 0)
    sq = np.sqrt(np.where(two, disc, 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        pts[:, 1] = np.where(two, (-q1 - sq) / (2 * q2), np.where(~quad & (np.abs(q1) > 1e-14), -q0 / q1, np.nan))
        pts[:, 2] = np.where(two, (-q1 + sq) / (2 * q2), np.nan)
        pts[:, 3] = np.where(np.abs(a1) > 1e-14, a0 / a1, np.nan)

    def g(tt: FloatArray) -> FloatArray:
        out = -tt[..., None] * v[:, None, :] if tt.ndim == 2 else -tt[:, None] * v
        out[..., 2] += 1.0
        return np.asarray(out)

    ok = (pts >= 0.0) & _in_cone(g(np.nan_to_num(pts)), n[:, None, :], mu[:, None])
    lo = np.min(np.where(ok, pts, np.inf), axis=1)
    hi = np.max(np.where(ok, pts, -np.inf), axis=1)
    found = np.any(ok, axis=1)
    hi_safe = np.where(found, hi, 0.0)
    bounded = ~_in_cone(g(hi_safe + 1.0 + hi_safe), n, mu)
    return lo, hi, found & bounded


def type2_many(x: FloatArray, n: FloatArray, s: FloatArray, t: FloatArray, mu: FloatArray,
               curve0: list[int], layout: tuple[NDArray[np.intp], int, list[list[tuple[FloatArray, FloatArray]]]]
               | None = None) -> list[list[Candidate]]:
    r"""Type-2 candidates of triplets ``x, n, s, t (T, 3, 3)``, ``mu (T, 3)``: :func:`type2_candidates` of each.

    See :func:`~solver.analytic_curves.type2_candidates` for the maths; triplet *u*'s curve ids
    start after ``curve0[u]``. Every (rolling contact, solution for *i*, solution for *j*) of
    every triplet is one row of the arrays below. With ``layout = (contacts (T, 3), k, out)`` each
    candidate's forces in the stance's layout ``(2, k, 3)`` and its piece's normals ``(2, 2)``
    (those of :func:`~solver.analytic_pieces.segment_piece`) are appended to ``out``, per triplet
    as the candidates: all rows in a few array operations, read-only views.
    """
    nt = len(x)
    roles = np.array(_ROLES)  # (3, 3): r, i, j
    # Equation (6) for each sliding contact m of each role: cos phi s.q + sin phi t.q = mu n.q, q = x_r - x_m.
    rr = roles[:, [0, 0]]  # (3, 2)
    mm = roles[:, 1:]
    q = x[:, rr] - x[:, mm]  # (T, 3, 2, 3)
    a = (s[:, mm] * q).sum(axis=3)
    b = (t[:, mm] * q).sum(axis=3)
    c = mu[:, mm] * (n[:, mm] * q).sum(axis=3)
    rad = np.hypot(a, b)
    has = ~((rad <= 1e-15) | (np.abs(c) > rad))
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.arccos(np.clip(c / rad, -1.0, 1.0))
    base = np.arctan2(b, a)
    phis = np.stack([base - d, base + d], axis=3)  # (T, 3 roles, 2 contacts, 2 solutions)
    valid = np.stack([has, has & ~(d < 1e-12)], axis=3)
    mc, ms = mu[:, mm, None] * np.cos(phis), mu[:, mm, None] * np.sin(phis)
    u = mc[..., None] * s[:, mm, None] + ms[..., None] * t[:, mm, None] + n[:, mm, None]  # (T, 3, 2, 2, 3)
    # Rows: (triplet, role, solution a for i, solution b for j), in type2_candidates' order.
    ok = valid[:, :, 0, :, None] & valid[:, :, 1, None, :]  # (T, 3, 2, 2)
    curve = np.asarray(curve0)[:, None] + np.cumsum(ok.reshape(nt, -1), axis=1)  # each valid pair takes an id
    tri, role, sa, sb = (g.ravel() for g in np.meshgrid(np.arange(nt), np.arange(3), np.arange(2), np.arange(2),
                                                       indexing="ij"))
    curve = curve.ravel()
    r, i, j = roles[role, 0], roles[role, 1], roles[role, 2]
    ui, uj = u[tri, role, 0, sa], u[tri, role, 1, sb]
    pi, pj = phis[tri, role, 0, sa], phis[tri, role, 1, sb]
    xr, xi, xj = x[tri, r], x[tri, i], x[tri, j]
    al_i = (xi[:, 0] - xr[:, 0]) * ui[:, 1] - (xi[:, 1] - xr[:, 1]) * ui[:, 0]
    al_j = (xj[:, 0] - xr[:, 0]) * uj[:, 1] - (xj[:, 1] - xr[:, 1]) * uj[:, 0]
    keep = np.flatnonzero(ok.ravel() & (al_i * al_j < 0))
    ci, cj = np.abs(al_j[keep]), np.abs(al_i[keep])
    norm = ci + cj
    ci, cj = ci / norm, cj / norm
    tri, r, i, j, ui, uj, pi, pj, curve = (a_[keep] for a_ in (tri, r, i, j, ui, uj, pi, pj, curve))
    v = ci[:, None] * ui + cj[:, None] * uj
    lo, hi, good = _ray_in_cone(v, n[tri, r], mu[tri, r])
    w = np.flatnonzero(good)
    tri, r, i, j, ui, uj, pi, pj, curve, v, ci, cj = (
        a_[w] for a_ in (tri, r, i, j, ui, uj, pi, pj, curve, v, ci, cj))
    tt = np.stack([lo[w], hi[w]], axis=1)  # (R, 2): both ends of each segment
    rows = np.arange(len(w))[:, None]
    f = np.empty((len(w), 2, 3, 3))
    fr = -tt[:, :, None] * v[:, None, :]
    fr[:, :, 2] += 1.0
    f[rows, :, r[:, None]] = fr[:, None]
    f[rows, :, i[:, None]] = ((tt * ci[:, None])[:, :, None] * ui[:, None, :])[:, None]
    f[rows, :, j[:, None]] = ((tt * cj[:, None])[:, :, None] * uj[:, None, :])[:, None]
    ph = np.zeros((len(w), 2, 3))
    sr, tr_ = s[tri, r], t[tri, r]
    with np.errstate(invalid="ignore"):
        ang = np.where(np.abs(fr).sum(axis=2) <= 1e-12, np.nan,
                       np.arctan2((fr * tr_[:, None]).sum(axis=2), (fr * sr[:, None]).sum(axis=2)))
    moving = tt > 1e-12
    ph[rows, :, r[:, None]] = ang[:, None]
    ph[rows, :, i[:, None]] = np.where(moving, pi[:, None], np.nan)[:, None]
    ph[rows, :, j[:, None]] = np.where(moving, pj[:, None], np.nan)[:, None]
    xs = x[tri][:, None]  # (R, 1, 3, 3)
    pts = np.stack([(f[..., 2] * xs[..., 0] - f[..., 0] * xs[..., 2]).sum(axis=2),
                    (f[..., 2] * xs[..., 1] - f[..., 1] * xs[..., 2]).sum(axis=2)], axis=2)
    out: list[list[Candidate]] = [[] for _ in range(nt)]
    tri_l = tri.tolist()
    # list(a): the rows as views in one call (the same as a[k] row by row)
    for u_, cv, rk, p_, f_, h_ in zip(tri_l, curve.tolist(), r.tolist(), list(pts), list(f), list(ph), strict=True):
        out[u_].append(Candidate(2, cv, p_, f_, _STATES[rk], h_))
    if layout is not None:
        _stance_layout(f, pts, tri, tri_l, layout)
    return out


def _stance_layout(f: FloatArray, pts: FloatArray, tri: NDArray[np.intp], tri_l: list[int],
                   layout: tuple[NDArray[np.intp], int, list[list[tuple[FloatArray, FloatArray]]]]) -> None:
    """The rows' forces ``f (R, 2, 3, 3)`` in the stance's layout and their normals, appended per triplet to ``layout[2]``.

    The same copies as :func:`~solver.analytic_pieces.segment_piece` (contact *c* of triplet *u*
    to column ``contacts[u, c]``, zeros elsewhere), and its normal :math:`(dy, -dx)/|d|` from the
    two ends by :func:`math.hypot` (NaN for a point), row by row.
    """
    contacts, k, dest = layout
    g = contacts[tri]  # (R, 3): each row's global contacts
    rows = np.arange(len(tri))
    fg = np.zeros((len(tri), 2, k, 3))
    for c in range(3):
        fg[rows, :, g[:, c]] = f[:, :, c]
    nl = []
    for (x0, y0), (x1, y1) in pts.tolist():
        length = math.hypot(x1 - x0, y1 - y0)
        row = [math.nan, math.nan] if length == 0 else [(y1 - y0) / length, -(x1 - x0) / length]
        nl.append([row, row])
    normals = np.array(nl).reshape(-1, 2, 2)
    fg.flags.writeable = normals.flags.writeable = False
    for u_, f_, n_ in zip(tri_l, list(fg), list(normals), strict=True):
        dest[u_].append((f_, n_))
