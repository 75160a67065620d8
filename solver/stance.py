r"""The stance: frictional point contacts under gravity, validated once, and its classification.

A stance is :math:`k \ge 1` point contacts :math:`x_i \in \mathbb{R}^3` with outward unit
normals :math:`n_i` and friction coefficients :math:`\mu_i \ge 0`. The reaction force at
contact *i* lies in the Coulomb cone (Or & Rimon, section II, eq. (2))

.. math::

    \mathcal{C}_i = \{ f : \| f - (f \cdot n_i) n_i \| \le \mu_i \, f \cdot n_i \}.

Gravity is :math:`f_g = (0, 0, -w)` with the body weight *w* (default 1, so that forces come
out as fractions of the weight).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from solver.errors import StanceError

__all__ = [
    "MAX_CONTACTS",
    "MAX_COORDINATE",
    "MAX_MU",
    "MAX_WEIGHT",
    "Stance",
    "tangent_frames",
]

FloatArray = NDArray[np.float64]

#: Largest number of contacts a stance may have.
MAX_CONTACTS = 64
#: Largest coordinate magnitude (m); beyond it double precision cannot resolve millimetres.
MAX_COORDINATE = 1.0e6
#: Largest friction coefficient; beyond it the cone is numerically a half-space.
MAX_MU = 1.0e3
#: Largest body weight (N).
MAX_WEIGHT = 1.0e9
#: Relative tolerance for geometric classification (collinearity, cone/plane tests).
GEOMETRY_TOL = 1e-9

_REQUEST_KEYS = {"contacts", "mu", "weight", "method", "tolerance", "directions", "com", "mu_band", "detail"}
_CONTACT_KEYS = {"position", "normal", "mu"}


def _finite_vector(value: Any, where: str, what: str) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise StanceError(f"{where}: {what} must be 3 numbers, got {value!r}", where) from exc
    if arr.shape != (3,):
        raise StanceError(f"{where}: {what} must be 3 numbers [x, y, z], got shape {arr.shape}", where)
    if not np.all(np.isfinite(arr)):
        raise StanceError(f"{where}: {what} must be finite, got {arr.tolist()}", where)
    return arr


def _finite_scalar(value: Any, where: str, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise StanceError(f"{where}: {what} must be a number, got {value!r}", where)
    v = float(value)
    if not math.isfinite(v):
        raise StanceError(f"{where}: {what} must be finite, got {v}", where)
    return v


def _raise_first_invalid(pos: FloatArray, nrm: FloatArray, mu: FloatArray) -> None:
    for i in range(pos.shape[0]):
        where = f"/contacts/{i}"
        if not np.all(np.isfinite(pos[i])):
            raise StanceError(f"contact {i}: position must be finite, got {pos[i].tolist()}", where + "/position")
        if np.max(np.abs(pos[i])) > MAX_COORDINATE:
            raise StanceError(
                f"contact {i}: position {pos[i].tolist()} exceeds {MAX_COORDINATE:g} m; use a local frame",
                where + "/position",
            )
        if not np.all(np.isfinite(nrm[i])):
            raise StanceError(f"contact {i}: normal must be finite, got {nrm[i].tolist()}", where + "/normal")
        length = float(np.linalg.norm(nrm[i]))
        if not length > 1e-12 * max(1.0, float(np.max(np.abs(nrm[i])))) or length < 1e-300:
            raise StanceError(f"contact {i}: normal {nrm[i].tolist()} has zero length", where + "/normal")
        m = float(mu[i])
        if not math.isfinite(m):
            raise StanceError(f"contact {i}: mu must be finite, got {m}", where + "/mu")
        if m < 0:
            raise StanceError(f"contact {i}: mu must be >= 0, got {m}", where + "/mu")
        if m > MAX_MU:
            raise StanceError(f"contact {i}: mu {m:g} exceeds {MAX_MU:g}", where + "/mu")
    raise StanceError("invalid stance", "/contacts")  # unreachable: the vector check failed somewhere


def tangent_frames(normals: FloatArray) -> tuple[FloatArray, FloatArray]:
    r"""Unit tangents :math:`s_i, t_i` such that :math:`(s_i, t_i, n_i)` is right-handed.

    Parameters
    ----------
    normals
        Unit normals, shape ``(k, 3)``.

    Returns
    -------
    tuple of numpy.ndarray
        ``(s, t)``, each of shape ``(k, 3)``; the choice is deterministic.

    Examples
    --------
    >>> s, t = tangent_frames(np.array([[0.0, 0.0, 1.0]]))
    >>> np.cross(s, t).round(12).tolist()
    [[0.0, 0.0, 1.0]]
    """
    n = np.asarray(normals, dtype=np.float64)
    ref = np.where((np.abs(n[:, 0]) < 0.9)[:, None], [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    s = ref - np.sum(ref * n, axis=1, keepdims=True) * n
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    t = np.cross(n, s)
    return s, t


@dataclass(frozen=True, eq=False, init=False)
class Stance:
    r"""A validated stance of *k* frictional point contacts.

    Parameters
    ----------
    positions
        Contact points :math:`x_i` in metres, shape ``(k, 3)``.
    normals
        Outward contact normals, shape ``(k, 3)``; any non-zero length, stored normalised.
    mu
        Friction coefficients, shape ``(k,)`` or one number for all contacts.
    weight
        Body weight *w* > 0 (default 1: forces are fractions of the weight).

    Raises
    ------
    StanceError
        On non-finite numbers, zero normals, negative or huge mu, too many contacts, bad
        shapes; the message names the contact and field.

    Examples
    --------
    >>> st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, 0.5)
    >>> st.k, st.quasi_flat, st.tame
    (3, True, True)
    """

    positions: FloatArray
    normals: FloatArray
    mu: FloatArray
    weight: float = 1.0
    _cache: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def __init__(self, positions: Any, normals: Any, mu: Any = 0.5, weight: float = 1.0) -> None:
        try:
            pos = np.array(positions, dtype=np.float64)
            nrm = np.array(normals, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise StanceError(f"positions and normals must be arrays of numbers: {exc}", "/contacts") from exc
        if pos.ndim != 2 or pos.shape[1] != 3 or pos.shape[0] < 1:
            raise StanceError(f"positions must have shape (k, 3) with k >= 1, got {pos.shape}", "/contacts")
        k = pos.shape[0]
        if k > MAX_CONTACTS:
            raise StanceError(f"a stance has at most {MAX_CONTACTS} contacts, got {k}; split it", "/contacts")
        if nrm.shape != pos.shape:
            raise StanceError(f"normals must have shape {pos.shape}, got {nrm.shape}", "/contacts")
        lengths = np.linalg.norm(nrm, axis=1)
        mu_arr = np.array(np.broadcast_to(np.asarray(mu, dtype=np.float64), (k,)))
        ok = (
            np.isfinite(pos).all()
            and np.abs(pos).max() <= MAX_COORDINATE
            and np.isfinite(nrm).all()
            and (lengths > 1e-12 * np.maximum(1.0, np.abs(nrm).max(axis=1))).all()
            and (lengths > 1e-300).all()
            and np.isfinite(mu_arr).all()
            and (mu_arr >= 0).all()
            and (mu_arr <= MAX_MU).all()
        )
        if not ok:  # find the first offending contact and say what is wrong with it
            _raise_first_invalid(pos, nrm, mu_arr)
        nrm /= lengths[:, None]
        w = _finite_scalar(weight, "/weight", "weight")
        if not 0 < w <= MAX_WEIGHT:
            raise StanceError(f"weight must be in (0, {MAX_WEIGHT:g}] N, got {w}", "/weight")
        for arr in (pos, nrm, mu_arr):
            arr.setflags(write=False)
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "normals", nrm)
        object.__setattr__(self, "mu", mu_arr)
        object.__setattr__(self, "weight", w)
        object.__setattr__(self, "_cache", {})

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Stance:
        """Build a stance from the request's JSON object.

        Parameters
        ----------
        data
            ``{"contacts": [{"position": [x, y, z], "normal": [nx, ny, nz], "mu": m}, ...],
            "mu": default, "weight": w}``; request options (``method``, ``tolerance``,
            ``directions``, ``com``) are allowed and ignored here.

        Returns
        -------
        Stance

        Raises
        ------
        StanceError
            On unknown keys, missing fields or invalid values.

        Examples
        --------
        >>> Stance.from_dict({"contacts": [{"position": [0, 0, 0], "normal": [0, 0, 2]}]}).normals.tolist()
        [[0.0, 0.0, 1.0]]
        """
        if not isinstance(data, Mapping):
            raise StanceError(f"a stance must be a JSON object, got {type(data).__name__}", "")
        unknown = set(data) - _REQUEST_KEYS
        if unknown:
            raise StanceError(
                f"unknown field(s) {sorted(unknown)}; allowed: {sorted(_REQUEST_KEYS)}", f"/{sorted(unknown)[0]}"
            )
        contacts = data.get("contacts")
        if not isinstance(contacts, list) or not contacts:
            raise StanceError("'contacts' must be a non-empty list of contacts", "/contacts")
        if len(contacts) > MAX_CONTACTS:
            raise StanceError(f"a stance has at most {MAX_CONTACTS} contacts, got {len(contacts)}", "/contacts")
        default_mu = _finite_scalar(data.get("mu", 0.5), "/mu", "mu")
        if default_mu < 0:
            raise StanceError(f"mu must be >= 0, got {default_mu}", "/mu")
        pos: list[Any]
        nrm: list[Any]
        mus: list[float]
        pos, nrm, mus = [], [], []
        try:  # fast path for well-formed input; anything odd falls through to the careful one
            if all(isinstance(c, Mapping) and c.keys() <= _CONTACT_KEYS for c in contacts):
                pos = [[float(v) for v in c["position"]] for c in contacts]
                nrm = [[float(v) for v in c["normal"]] for c in contacts]
                mus = [default_mu if c.get("mu") is None else _finite_scalar(c["mu"], "", "mu") for c in contacts]
                if all(len(p) == 3 for p in pos) and all(len(n) == 3 for n in nrm):
                    return cls(pos, nrm, mus, data.get("weight", 1.0) if data.get("weight") is not None else 1.0)
        except (KeyError, TypeError, ValueError, StanceError):
            pass
        pos, nrm, mus = [], [], []
        for i, c in enumerate(contacts):
            where = f"/contacts/{i}"
            if not isinstance(c, Mapping):
                raise StanceError(f"contact {i} must be an object with position and normal", where)
            extra = set(c) - _CONTACT_KEYS
            if extra:
                raise StanceError(f"contact {i}: unknown field(s) {sorted(extra)}", f"{where}/{sorted(extra)[0]}")
            for key in ("position", "normal"):
                if key not in c:
                    raise StanceError(f"contact {i}: missing '{key}'", f"{where}/{key}")
            pos.append(_finite_vector(c["position"], f"{where}/position", f"contact {i}: position"))
            nrm.append(_finite_vector(c["normal"], f"{where}/normal", f"contact {i}: normal"))
            given = c.get("mu")
            mus.append(default_mu if given is None else _finite_scalar(given, f"{where}/mu", f"contact {i}: mu"))
        return cls(pos, nrm, mus, data.get("weight", 1.0) if data.get("weight") is not None else 1.0)

    def canonical_key(self) -> str:
        """A string equal for equal stances (normalised normals, per-contact mu): a cache key."""
        if "key" not in self._cache:
            self._cache["key"] = repr((self.positions.tolist(), self.normals.tolist(), self.mu.tolist(), self.weight))
        result: str = self._cache["key"]
        return result

    def to_dict(self) -> dict[str, Any]:
        """The stance as the request's JSON object (round-trips through :meth:`from_dict`)."""
        return {
            "contacts": [
                {"position": p.tolist(), "normal": n.tolist(), "mu": float(m)}
                for p, n, m in zip(self.positions, self.normals, self.mu, strict=True)
            ],
            "weight": self.weight,
        }

    # ------------------------------------------------------------------ geometry
    @property
    def k(self) -> int:
        """Number of contacts."""
        return int(self.positions.shape[0])

    @property
    def tangents(self) -> tuple[FloatArray, FloatArray]:
        """Unit tangents ``(s, t)`` of each contact, see :func:`tangent_frames`."""
        if "tangents" not in self._cache:
            self._cache["tangents"] = tangent_frames(self.normals)
        result: tuple[FloatArray, FloatArray] = self._cache["tangents"]
        return result

    @property
    def centroid(self) -> FloatArray:
        """Mean of the contact points (m)."""
        if "centroid" not in self._cache:
            c = self.positions.mean(axis=0)
            c.setflags(write=False)
            self._cache["centroid"] = c
        result: FloatArray = self._cache["centroid"]
        return result

    @property
    def scale(self) -> float:
        """Spread of the contacts: the largest distance from the centroid (1 if all coincide)."""
        if "scale" not in self._cache:
            r = float(np.max(np.linalg.norm(self.positions - self.centroid, axis=1)))
            self._cache["scale"] = r if r > 1e-9 * max(1.0, float(np.max(np.abs(self.positions)))) else 1.0
        result: float = self._cache["scale"]
        return result

    @property
    def diameter(self) -> float:
        """Largest horizontal distance between two contacts, or :attr:`scale` when that is 0."""
        if "diameter" not in self._cache:
            p = self.positions[:, :2]
            d = float(np.max(np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)))
            self._cache["diameter"] = d if d > 0 else self.scale
        result: float = self._cache["diameter"]
        return result

    def normalised(self) -> FloatArray:
        r"""Contact points in the solver frame :math:`(x_i - \bar x) / L` (centroid, :attr:`scale`)."""
        return np.asarray((self.positions - self.centroid) / self.scale)

    # ------------------------------------------------------------------ classification
    @property
    def quasi_flat_contacts(self) -> NDArray[np.bool_]:
        r"""Per contact: quasi-flat, i.e. :math:`e = (0,0,1) \in \mathcal{C}_i` (section III).

        Equivalently :math:`n_{i,z} \ge 1/\sqrt{1+\mu_i^2}`.
        """
        return np.asarray(self.normals[:, 2] >= 1.0 / np.sqrt(1.0 + self.mu**2) - GEOMETRY_TOL)

    @property
    def quasi_flat(self) -> bool:
        """All contacts quasi-flat (section III)."""
        return bool(np.all(self.quasi_flat_contacts))

    @property
    def base_plane(self) -> tuple[FloatArray, FloatArray] | None:
        r"""The base plane ``(point, n_o)`` of a 3-contact stance (section III).

        The plane through the contacts, with :math:`e \cdot n_o \ge 0`; ``None`` if the
        contacts are collinear or k != 3.
        """
        if self.k != 3:
            return None
        x = self.positions
        n = np.cross(x[1] - x[0], x[2] - x[0])
        length = float(np.linalg.norm(n))
        if length <= GEOMETRY_TOL * self.scale**2:
            return None
        n = n / length
        if n[2] < 0:
            n = -n
        return self.centroid, n

    @property
    def tame(self) -> bool:
        r"""Tameness (section III for *k* = 3, its generalisation of section VI for *k* > 3).

        For every edge :math:`\tilde x_i - \tilde x_j` of the support polygon, every contact off
        the line :math:`x_i x_j` must produce torques about that line of one sign only, the sign of
        an upward force inside the polygon. For *k* = 3 this is the paper's condition
        :math:`e \cdot n_o > 0` and :math:`f \cdot n_o > 0` for all :math:`f \in \mathcal{C}_i`.
        Stances whose support polygon has no interior are not tame.

        Notes
        -----
        The torque of :math:`f` about the edge's axis *a* through :math:`x_i` is
        :math:`f \cdot w` with :math:`w = a \times (x_m - x_i)`, and every non-zero force of a cone
        gives :math:`f \cdot \sigma w > 0` iff :math:`n_m \cdot \hat w > \mu_m/\sqrt{1+\mu_m^2}`:
        one closed form for all edges and contacts at once.
        """
        if "tame" not in self._cache:
            self._cache["tame"] = self._compute_tame()
        result: bool = self._cache["tame"]
        return result

    def _compute_tame(self) -> bool:
        hull = self._hull_indices()
        if hull is None:
            return False
        x = self.positions
        a, b = x[hull], x[np.concatenate((hull[1:], hull[:1]))]
        axis = b - a
        inside = x[hull, :2].mean(axis=0)
        # Sign of the torque of an upward force inside the polygon about each edge.
        sigma = np.sign(axis[:, 0] * (inside[1] - a[:, 1]) - axis[:, 1] * (inside[0] - a[:, 0]))
        if np.any(sigma == 0):
            return False
        r = x[None, :, :] - a[:, None, :]  # (edges, contacts, 3)
        ax = axis[:, None, :]
        w = np.stack((ax[..., 1] * r[..., 2] - ax[..., 2] * r[..., 1],
                      ax[..., 2] * r[..., 0] - ax[..., 0] * r[..., 2],
                      ax[..., 0] * r[..., 1] - ax[..., 1] * r[..., 0]), axis=-1)
        length = np.sqrt((w * w).sum(axis=-1))
        on_line = length <= GEOMETRY_TOL * self.scale**2  # no torque about the edge's own line
        with np.errstate(invalid="ignore", divide="ignore"):
            cos = sigma[:, None] * (w * self.normals[None]).sum(axis=-1) / length
        bound = self.mu / np.sqrt(1.0 + self.mu**2) + GEOMETRY_TOL
        return bool(np.all(on_line | (cos > bound[None, :])))

    def _hull_indices(self) -> NDArray[np.intp] | None:
        """Indices of the support polygon's vertices, counter-clockwise; None if it has no interior."""
        if "hull" not in self._cache:
            self._cache["hull"] = self._compute_hull()
        result: NDArray[np.intp] | None = self._cache["hull"]
        return result

    def _compute_hull(self) -> NDArray[np.intp] | None:
        if self.k < 3:
            return None
        p = ((self.positions[:, :2] - self.centroid[:2]) / self.scale).tolist()
        order = sorted(range(self.k), key=lambda i: (p[i][0], p[i][1]))

        def turn(o: int, a: int, b: int) -> float:
            return float((p[a][0] - p[o][0]) * (p[b][1] - p[o][1]) - (p[a][1] - p[o][1]) * (p[b][0] - p[o][0]))

        lower: list[int] = []
        upper: list[int] = []
        for i in order:  # Andrew's monotone chain: small k, plain floats beat Qhull's set-up
            while len(lower) >= 2 and turn(lower[-2], lower[-1], i) <= 1e-15:
                lower.pop()
            lower.append(i)
        for i in reversed(order):
            while len(upper) >= 2 and turn(upper[-2], upper[-1], i) <= 1e-15:
                upper.pop()
            upper.append(i)
        ring = lower[:-1] + upper[:-1]
        if len(ring) < 3:
            return None
        area = 0.5 * sum(p[ring[m - 1]][0] * p[ring[m]][1] - p[ring[m]][0] * p[ring[m - 1]][1] for m in range(len(ring)))
        if area <= GEOMETRY_TOL:
            return None
        return np.array(ring, dtype=np.intp)

    @property
    def support_polygon(self) -> FloatArray:
        r"""The support polygon :math:`\tilde\Pi`: hull of the projected contacts, CCW, shape ``(m, 2)``.

        With fewer than three non-collinear projections it is the extreme points (a point or
        a segment's two end points).
        """
        idx = self._hull_indices()
        p = self.positions[:, :2]
        if idx is not None:
            return np.asarray(p[idx])
        d = p - p.mean(axis=0)
        if np.max(np.abs(d)) <= 1e-12 * max(1.0, float(np.max(np.abs(p)))):
            return np.asarray(p[:1])
        u = np.linalg.svd(d, full_matrices=False)[2][0]
        proj = d @ u
        return np.asarray(p[[int(np.argmin(proj)), int(np.argmax(proj))]])

    def classification(self) -> dict[str, Any]:
        """The stance's classification as JSON (the ``stance`` field of a region)."""
        if "classification" not in self._cache:
            self._cache["classification"] = self._classification()
        return dict(self._cache["classification"])

    def _classification(self) -> dict[str, Any]:
        plane = self.base_plane
        return {
            "contacts": self.k,
            "weight": self.weight,
            "quasi_flat": self.quasi_flat,
            "quasi_flat_contacts": [bool(v) for v in self.quasi_flat_contacts],
            "tame": self.tame,
            "base_plane": None
            if plane is None
            else {"point": [float(v) for v in plane[0]], "normal": [float(v) for v in plane[1]]},
            "support_polygon": [[float(a), float(b)] for a, b in self.support_polygon],
            "diameter": self.diameter,
        }
