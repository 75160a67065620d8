r"""A cheap outer polygon of a tame triplet's region, from planar twists (the equilibrium's horizontal part).

Let three contacts :math:`x_c` with cones :math:`\mathcal C_c` hold the weight (:math:`\sum_c f_c = e`,
:math:`\tau_z = 0`, forces in weights), :math:`n_o` the base plane's normal (:math:`n_{o,z} > 0`),
and :math:`\lambda_c = f_c\cdot n_o / n_{o,z}`.

**The COM is the barycentre** :math:`\tilde x = \sum_c \lambda_c \tilde x_c`, :math:`\sum_c \lambda_c = 1`.
The moment balance about the edge line :math:`x_i x_j` (direction :math:`a = x_j - x_i`) involves only
the third contact *m* and gravity: :math:`(\tilde a\times(\tilde x - \tilde x_i))_z = f_m\cdot(a\times(x_m -
x_i))`, and :math:`a\times(x_m - x_i) = N` is normal to the base plane, :math:`N = (N_z/n_{o,z})\, n_o`
with :math:`N_z = (\tilde a\times(\tilde x_m - \tilde x_i))_z`: the COM's signed distance from the
edge is :math:`\lambda_m` times the vertex's. And :math:`\sum_c \lambda_c = e\cdot n_o / n_{o,z} = 1`.
Tameness (:math:`f\cdot n_o > 0` on :math:`\mathcal C_c\setminus 0`) gives :math:`\lambda_c \ge 0`: Theorem 1.

**Every planar twist cuts it.** For a horizontal translation *p* and a rotation rate :math:`\omega`
about the vertical, the velocity of contact *c* is :math:`z_c = p + \omega\, e\times x_c` (horizontal),
and :math:`\sum_c f_c\cdot z_c = p\cdot\sum_c f_c + \omega\, e\cdot\sum_c x_c\times f_c = p\cdot e +
\omega\tau_z = 0`. With :math:`\psi_c(z) = \max\{f\cdot z : f\in\mathcal C_c,\ f\cdot n_o = 1\}`
(finite: the section is an ellipse, by tameness), :math:`f_c\cdot z_c \le (f_c\cdot n_o)\,\psi_c(z_c)`,
so every feasible COM satisfies

.. math:: \sum_c \lambda_c\, \psi_c(z_c) \ge 0,

a half-plane in barycentric coordinates, for every twist :math:`(p, \omega)`: the region lies in the
triangle cut by any number of them (by separation it is exactly the intersection of all of them).

**Closed form.** On the cone's boundary rays :math:`u(\phi) = \mu\cos\phi\, s + \mu\sin\phi\, t + n`,
:math:`\psi = \max_\phi (A\cos\phi + B\sin\phi + C)/(D\cos\phi + E\sin\phi + F)` with
:math:`A = \mu s\cdot z`, ..., :math:`F = n\cdot n_o > \sqrt{D^2 + E^2}`: :math:`\psi` is the larger root of
:math:`(F^2 - D^2 - E^2)\psi^2 - 2(CF - AD - BE)\psi + C^2 - A^2 - B^2 = 0`, and any :math:`\psi` with
:math:`g(\psi) = \|(A - \psi D, B - \psi E)\| + C - \psi F \le 0` bounds the ratio (numerator minus
:math:`\psi` times denominator is at most *g*). The root is raised until :math:`g \le 0` in floating
point (*g* falls with slope at most :math:`\sqrt{D^2+E^2} - F < 0`), plus a margin.

**Which twists.** Rotations about each contact (:math:`z_c = 0` there): their lines pass through the
vertex and carry the type-2 segments (eq. (6) is :math:`z_i` normal to the sliding force's tangent
plane), tight along them and where a type-3 arc leaves them. And, at each end of a type-1 segment (the
lifted contact's force zero, both others on their cones' boundaries), the twist for which each of
those forces maximises :math:`f\cdot z_c` on its section (KKT: :math:`z_c = \kappa_c \nu_c`,
:math:`\kappa_c \ge 0`, :math:`\nu_c` the horizontal vector :math:`g_c - (g_{c,z}/n_{o,z})\, n_o` of the
cone's outward normal :math:`g_c = \hat f_{c,t} - \mu_c n_c`): its line passes through the end and is
the tangent of the curve that leaves it. Between such tangent lines a convex arc lies in the triangle
they make with its chord, so the polygon is close to the region wherever the arcs turn little.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["TripletOuter", "clip_lines", "curve_lines", "many_twist_lines", "outer_polygon", "psi", "twist_lines"]

FloatArray = NDArray[np.float64]
#: Relative margin on each psi (of its scale |z| sqrt(1 + mu^2) / min u . n_o): rounding, outward.
_MARGIN = 1e-12
#: A force this close (relative) to its cone's boundary is on it.
_ON_CONE = 1e-7


@dataclass
class TripletOuter:
    """A full triplet of a *k* > 3 stance, for the bound over its region (:mod:`solver.analytic_reach`).

    Attributes
    ----------
    idx, curve
        The triplet's contacts and the index of its type-3 curve among the stance's curves.
    lines, polygon
        Its twists' half-planes (:func:`twist_lines`, barycentric rows) and its outer polygon
        (:func:`outer_polygon`), in the stance's normalised frame.
    phi, points
        Feasible points of its type-3 curve known so far (angles and COM), and whether the curve
        is still ``unsampled``.
    tips, segments
        The angles at its tipping segments' ends (NaN for the lifted contact) and every point of
        its straight pieces (normalised frame): points of its region too.
    """

    idx: tuple[int, int, int]
    curve: int
    lines: FloatArray
    polygon: FloatArray
    phi: FloatArray
    points: FloatArray
    unsampled: bool
    tips: FloatArray
    segments: FloatArray


def psi(z: FloatArray, n: FloatArray, s: FloatArray, t: FloatArray, mu: FloatArray, n_o: FloatArray) -> FloatArray:
    r""":math:`\psi_c(z_c) = \max\{f\cdot z_c : f\in\mathcal C_c,\ f\cdot n_o = 1\}`, rounded up, for horizontal ``z (m, 3, 2)``.

    ``n, s, t (3, 3)``, ``mu (3,)`` describe the three cones and ``n_o (3,)`` the base plane's
    normal, or each row's own (``(m, 3, 3)``, ``(m, 3)``, ``(m, 3)``); returns ``(m, 3)``. See the
    module's notes.

    Examples
    --------
    >>> n = np.array([[0.0, 0, 1]] * 3); s = np.array([[1.0, 0, 0]] * 3); t = np.array([[0.0, 1, 0]] * 3)
    >>> v = psi(np.array([[[1.0, 0], [0, 2], [0, 0]]]), n, s, t, np.full(3, 0.5), np.array([0.0, 0, 1]))
    >>> np.round(v, 9).tolist()  # mu |z| on a flat cone
    [[0.5, 1.0, 0.0]]
    """
    zx, zy = z[..., 0], z[..., 1]
    a = mu * (s[..., 0] * zx + s[..., 1] * zy)
    b = mu * (t[..., 0] * zx + t[..., 1] * zy)
    c = n[..., 0] * zx + n[..., 1] * zy
    no = n_o[..., None, :]
    d, e, f = mu * (s * no).sum(axis=-1), mu * (t * no).sum(axis=-1), (n * no).sum(axis=-1)
    alpha = f * f - d * d - e * e
    beta = c * f - a * d - b * e
    gamma = c * c - a * a - b * b
    sq = np.sqrt(np.maximum(beta * beta - alpha * gamma, 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        root = np.where(beta >= 0, (beta + sq) / alpha, gamma / (beta - sq))
    root = np.where(np.isfinite(root), root, (beta + sq) / alpha)
    low = f - np.hypot(d, e)  # min over the boundary rays of u . n_o (> 0: tame)
    g = np.hypot(a - root * d, b - root * e) + c - root * f
    root = root + np.maximum(g, 0.0) / low
    scale = np.hypot(zx, zy) * np.sqrt(1.0 + mu * mu) / low
    return np.asarray(root + _MARGIN * scale)


def _on_cone_normals(f: FloatArray, n: FloatArray, mu: FloatArray, n_o: FloatArray) -> FloatArray:
    r"""The horizontal :math:`\nu` ``(E, 2)`` of the cones' outward normals at forces ``f (E, 3)`` (NaN: inside or zero)."""
    fn = (f * n).sum(axis=1)
    ft = f - fn[:, None] * n
    size = np.sqrt((ft * ft).sum(axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        g = ft / size[:, None] - mu[:, None] * n
        nu = g[:, :2] - (g[:, 2] / n_o[:, 2])[:, None] * n_o[:, :2]
    on = (fn > 0) & (size >= (1 - _ON_CONE) * mu * fn)
    return np.where(on[:, None], nu, np.nan)


def twist_lines(x: FloatArray, n: FloatArray, s: FloatArray, t: FloatArray, mu: FloatArray, n_o: FloatArray,
                ends: list[tuple[int, int, FloatArray]]) -> FloatArray:
    r"""Half-planes :math:`\sum_c \lambda_c a_c \ge 0` of the twists of the module's notes, rows ``a (m, 3)``.

    ``x (3, 3)`` are the contacts (any frame: a translation of the origin changes the twist, not its
    line), ``ends`` the type-1 segments' ends as ``(i, j, forces (3, 3))``: the two contacts holding
    and the forces.
    """
    return many_twist_lines(x[None], n[None], s[None], t[None], mu[None], n_o[None], [ends])[0]


def many_twist_lines(x: FloatArray, n: FloatArray, s: FloatArray, t: FloatArray, mu: FloatArray, n_o: FloatArray,
                     ends: list[list[tuple[int, int, FloatArray]]]) -> list[FloatArray]:
    """:func:`twist_lines` of many triplets at once: ``x, n, s, t (T, 3, 3)``, ``mu, n_o (T, 3)``, each one's ends."""
    nt = len(x)
    # rotations about each contact, both senses: p = -omega e x x_c
    w = np.tile([1.0, -1.0], 3)
    c = np.repeat(np.arange(3), 2)
    piv = np.stack([w * x[:, c, 1], -w * x[:, c, 0], np.broadcast_to(w, (nt, 6))], axis=2).reshape(-1, 3)
    tri_piv = np.repeat(np.arange(nt), 6)
    flat = [(u, i, j, f) for u, e in enumerate(ends) for i, j, f in e]
    zeta, tri = piv, tri_piv
    if flat:
        tu = np.array([u for u, _, _, _ in flat])
        ti = np.array([i for _, i, _, _ in flat])
        tj = np.array([j for _, _, j, _ in flat])
        forces = np.stack([f for _, _, _, f in flat])
        at = np.arange(len(flat))
        nu_i = _on_cone_normals(forces[at, ti], n[tu, ti], mu[tu, ti], n_o[tu])
        nu_j = _on_cone_normals(forces[at, tj], n[tu, tj], mu[tu, tj], n_o[tu])
        xi, xj = x[tu, ti], x[tu, tj]
        # omega e x (x_j - x_i) + kappa_i nu_i - kappa_j nu_j = 0: the null vector of a 2 x 3 matrix
        r1 = np.stack([-(xj[:, 1] - xi[:, 1]), nu_i[:, 0], -nu_j[:, 0]], axis=1)
        r2 = np.stack([xj[:, 0] - xi[:, 0], nu_i[:, 1], -nu_j[:, 1]], axis=1)
        om = r1[:, 1] * r2[:, 2] - r1[:, 2] * r2[:, 1]
        ki = r1[:, 2] * r2[:, 0] - r1[:, 0] * r2[:, 2]
        kj = r1[:, 0] * r2[:, 1] - r1[:, 1] * r2[:, 0]
        flip = np.where((ki < 0) | ((ki == 0) & (kj < 0)), -1.0, 1.0)
        om, ki, kj = om * flip, ki * flip, kj * flip
        ok = (ki >= 0) & (kj >= 0) & (ki + kj > 0)  # NaN (an end inside a cone: a rotation, already there) fails
        end_z = np.stack([ki * nu_i[:, 0] + om * xi[:, 1], ki * nu_i[:, 1] - om * xi[:, 0], om], axis=1)[ok]
        zeta, tri = np.concatenate([piv, end_z]), np.concatenate([tri_piv, tu[ok]])
    xr = x[tri]
    z = np.empty((len(zeta), 3, 2))
    z[:, :, 0] = zeta[:, None, 0] - zeta[:, None, 2] * xr[:, :, 1]
    z[:, :, 1] = zeta[:, None, 1] + zeta[:, None, 2] * xr[:, :, 0]
    lines = psi(z, n[tri], s[tri], t[tri], mu[tri], n_o[tri])
    order = np.argsort(tri, kind="stable")
    return np.split(lines[order], np.searchsorted(tri[order], np.arange(1, nt)))


def outer_polygon(corners: FloatArray, lines: FloatArray) -> FloatArray:
    r"""Vertices ``(v, 2)`` of the triangle ``corners (3, 2)`` cut by the half-planes :math:`\sum_c \lambda_c a_c \ge 0`.

    Clipped in barycentric coordinates (a cut keeps :math:`\sum_c\lambda_c = 1`); empty ``(0, 2)``
    when nothing is left: the triplet holds no COM.

    Examples
    --------
    >>> tri = np.array([[0.0, 0], [1, 0], [0, 1]])
    >>> outer_polygon(tri, np.array([[1.0, -1, 0]])).tolist()  # lambda_0 >= lambda_1
    [[0.0, 0.0], [0.5, 0.0], [0.0, 1.0]]
    """
    poly = [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)]
    for a0, a1, a2 in lines.tolist():
        vals = [a0 * p0 + a1 * p1 + a2 * p2 for p0, p1, p2 in poly]
        if min(vals) >= 0:
            continue
        out = []
        for k, (p, vp) in enumerate(zip(poly, vals, strict=True)):
            q, vq = poly[k - 1], vals[k - 1]
            if (vp > 0 and vq < 0) or (vp < 0 and vq > 0):
                w = vq / (vq - vp)
                out.append((q[0] + w * (p[0] - q[0]), q[1] + w * (p[1] - q[1]), q[2] + w * (p[2] - q[2])))
            if vp >= 0:
                out.append(p)
        poly = out
        if not poly:
            return np.zeros((0, 2))
    return np.asarray(np.array(poly) @ corners)


def curve_lines(x: FloatArray, n: FloatArray, s: FloatArray, t: FloatArray, mu: FloatArray, n_o: FloatArray,
                phi: FloatArray) -> FloatArray:
    r"""Half-planes of the twists tight at type-3 curve points ``phi (N, 3)``: rows ``a (N, 3)``, each row its own triplet.

    ``x, n, s, t (N, 3, 3)``, ``mu, n_o (N, 3)`` are each row's triplet (any frame). At a point of
    the curve all three forces lie on their cones' boundaries, at the angles :math:`\phi_c` of (5),
    where the cones' outward normals are :math:`g_c = \cos\phi_c s_c + \sin\phi_c t_c - \mu_c n_c`.
    The twist that makes each force maximise :math:`f\cdot z_c` on its section is
    :math:`z_c = p + \omega\, e\times x_c = \kappa_c \nu_c` (the KKT condition of the module's
    notes, :math:`\kappa_c \ge 0`). Eliminating :math:`p` and then :math:`\kappa_1, \kappa_2` (a 2-D
    cross product with :math:`\nu_c`) leaves, for :math:`c = 1, 2`,

    .. math:: \omega\, (J d_c \times \nu_c) + \kappa_0\, (\nu_0 \times \nu_c) = 0,
              \qquad d_c = x_c - x_0,\ J d = e \times d,

    two homogeneous equations in :math:`(\omega, \kappa_0)` that are dependent on the curve: their
    least-squares null vector (unit rows: perpendicular to their aligned sum) gives the twist, with
    :math:`p = \kappa_0 \nu_0 - \omega J x_0`, oriented so that :math:`\sum_c \kappa_c \ge 0`.

    Every twist gives a valid half-plane (the module's notes), so rounding in the twist only
    loosens the line; where the point is a boundary point of the region with this twist's
    :math:`\kappa \ge 0`, the line is the region's supporting line there (its tangent on a smooth arc).
    """
    cs, sn = np.cos(phi)[..., None], np.sin(phi)[..., None]
    g = cs * s + sn * t - mu[..., None] * n  # (N, 3, 3) outward normals of the cones at the rays
    nu = g[..., :2] - (g[..., 2] / n_o[:, None, 2])[..., None] * n_o[:, None, :2]  # (N, 3, 2)
    d = x[:, 1:, :2] - x[:, :1, :2]  # (N, 2, 2): d_1, d_2
    jd = np.stack([-d[..., 1], d[..., 0]], axis=-1)
    nu0, nuc = nu[:, :1], nu[:, 1:]
    ra = jd[..., 0] * nuc[..., 1] - jd[..., 1] * nuc[..., 0]  # (N, 2): J d_c x nu_c
    rb = nu0[..., 0] * nuc[..., 1] - nu0[..., 1] * nuc[..., 0]  # nu_0 x nu_c
    size = np.hypot(ra, rb)
    with np.errstate(invalid="ignore", divide="ignore"):
        ra, rb = ra / size, rb / size
    sign = np.where(ra[:, 0] * ra[:, 1] + rb[:, 0] * rb[:, 1] >= 0, 1.0, -1.0)
    sa, sb = np.nan_to_num(ra[:, 0] + sign * ra[:, 1]), np.nan_to_num(rb[:, 0] + sign * rb[:, 1])
    omega, k0 = -sb, sa  # perpendicular to the rows' aligned sum: (omega, kappa_0) . (sa, sb) = 0
    # kappa_c nu_c = omega J d_c + kappa_0 nu_0, projected on nu_c: only the orientation needs them.
    zc = omega[:, None, None] * jd + k0[:, None, None] * nu0
    with np.errstate(invalid="ignore", divide="ignore"):
        kc = (zc * nuc).sum(axis=2) / (nuc * nuc).sum(axis=2)
    flip = np.where(k0 + np.nan_to_num(kc).sum(axis=1) < 0, -1.0, 1.0)
    omega, k0 = omega * flip, k0 * flip
    p = k0[:, None] * nu0[:, 0] - omega[:, None] * np.stack([-x[:, 0, 1], x[:, 0, 0]], axis=1)
    z = np.empty((len(phi), 3, 2))
    z[:, :, 0] = p[:, None, 0] - omega[:, None] * x[:, :, 1]
    z[:, :, 1] = p[:, None, 1] + omega[:, None] * x[:, :, 0]
    return psi(z, n, s, t, mu, n_o)


def clip_lines(corners: FloatArray, lines: FloatArray, inside: FloatArray
               ) -> tuple[FloatArray, NDArray[np.intp]] | None:
    r"""The triangle ``corners (3, 2)`` cut by half-planes ``lines (L, 3)``, with the two lines at each vertex.

    Lines ``0, 1, 2`` are the triangle's own (:math:`\lambda_c \ge 0`), line ``3 + i`` is
    ``lines[i]``. In the plane, :math:`\sum_c a_c\lambda_c \ge 0` is :math:`q\cdot(y - c) \le \delta`
    about the point ``inside`` *c*; with :math:`\delta > 0` (*c* strictly inside every half-plane)
    the intersection is the polar of the hull of the points :math:`q/\delta`: each hull edge
    :math:`(i, j)` is the vertex where lines *i* and *j* cross. Returns ``(vertices (V, 2), pairs (V, 2))``,
    or None when *c* is not strictly inside every half-plane or the hull is degenerate.

    Examples
    --------
    >>> tri = np.array([[0.0, 0], [1, 0], [0, 1]])
    >>> v, ids = clip_lines(tri, np.array([[1.0, -1, 0]]), np.array([0.2, 0.2]))
    >>> sorted(map(tuple, (np.round(v, 12) + 0.0).tolist()))
    [(0.0, 0.0), (0.0, 1.0), (0.5, 0.0)]
    """
    from scipy.spatial import ConvexHull, QhullError

    m = np.vstack([corners.T, np.ones(3)])
    try:
        rows = np.vstack([np.eye(3), lines]) @ np.linalg.inv(m)  # alpha x + beta y + gamma >= 0
    except np.linalg.LinAlgError:
        return None
    delta = rows[:, :2] @ inside + rows[:, 2]
    size = np.hypot(rows[:, 0], rows[:, 1])
    if not np.all(delta > 1e-13 * np.maximum(size, 1e-300)):
        return None
    q = -rows[:, :2] / delta[:, None]
    try:
        h = ConvexHull(q)
    except (QhullError, ValueError):
        return None
    eq = h.equations  # (n, q) + e <= 0 inside; the polar vertex is y = -n / e
    if not np.all(eq[:, 2] < 0):
        return None
    return inside - eq[:, :2] / eq[:, 2:], np.asarray(h.simplices, dtype=np.intp)
