r"""The stance: frictional point contacts under gravity, as one validated, immutable value.

A stance is :math:`k \ge 1` point contacts :math:`x_i \in \mathbb{R}^3` with outward unit
normals :math:`n_i` and friction coefficients :math:`\mu_i \ge 0`. The reaction force at
contact *i* lies in the Coulomb cone (Or & Rimon, section II, eq. (2))

.. math::

    \mathcal{C}_i = \{ f : \| f - (f \cdot n_i) n_i \| \le \mu_i \, f \cdot n_i \}.

Gravity is :math:`f_g = (0, 0, -w)` with the body weight *w* (default 1, so that forces come
out as fractions of the weight).

:class:`Stance` holds the contacts in the caller's frame, the solver frame (centroid and spread)
and the contacts' tangent frames. Its input is checked once, at construction, by
:mod:`solver.stance_input` (whose limits are re-exported here), and its classification (quasi-flat
contacts, base plane, support polygon, tameness) is computed once on demand by
:mod:`solver.classification`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from solver.classification import GEOMETRY_TOL as GEOMETRY_TOL
from solver.classification import base_plane_of, is_tame, quasi_flat_mask, support_hull, support_polygon_of
from solver.stance_input import MAX_CONTACTS, MAX_COORDINATE, MAX_MU, MAX_WEIGHT, checked_contacts, stance_from_json

__all__ = [
    "MAX_CONTACTS",
    "MAX_COORDINATE",
    "MAX_MU",
    "MAX_WEIGHT",
    "Stance",
    "tangent_frames",
]

FloatArray = NDArray[np.float64]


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
    s = ref - (ref * n).sum(axis=1, keepdims=True) * n
    s /= np.sqrt((s * s).sum(axis=1, keepdims=True))
    t = np.empty_like(s)  # n x s by components: np.cross costs more than the rest together
    t[:, 0] = n[:, 1] * s[:, 2] - n[:, 2] * s[:, 1]
    t[:, 1] = n[:, 2] * s[:, 0] - n[:, 0] * s[:, 2]
    t[:, 2] = n[:, 0] * s[:, 1] - n[:, 1] * s[:, 0]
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
        pos, nrm, mu_arr, w = checked_contacts(positions, normals, mu, weight)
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
        return stance_from_json(data, cls)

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
        return quasi_flat_mask(self.normals, self.mu)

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
        return base_plane_of(self.positions, self.centroid, self.scale)

    @property
    def tame(self) -> bool:
        r"""Tameness (section III for *k* = 3, its generalisation of section VI for *k* > 3).

        For every edge :math:`\tilde x_i - \tilde x_j` of the support polygon, every contact off
        the line :math:`x_i x_j` must produce torques about that line of one sign only, the sign of
        an upward force inside the polygon. For *k* = 3 this is the paper's condition
        :math:`e \cdot n_o > 0` and :math:`f \cdot n_o > 0` for all :math:`f \in \mathcal{C}_i`.
        Stances whose support polygon has no interior are not tame. The closed form is
        :func:`solver.classification.is_tame`.
        """
        if "tame" not in self._cache:
            self._cache["tame"] = is_tame(self.positions, self.normals, self.mu, self.scale, self._hull_indices())
        result: bool = self._cache["tame"]
        return result

    def _hull_indices(self) -> NDArray[np.intp] | None:
        """Indices of the support polygon's vertices, counter-clockwise; None if it has no interior."""
        if "hull" not in self._cache:
            self._cache["hull"] = support_hull(self.positions, self.centroid, self.scale)
        result: NDArray[np.intp] | None = self._cache["hull"]
        return result

    @property
    def support_polygon(self) -> FloatArray:
        r"""The support polygon :math:`\tilde\Pi`: hull of the projected contacts, CCW, shape ``(m, 2)``.

        With fewer than three non-collinear projections it is the extreme points (a point or
        a segment's two end points).
        """
        return support_polygon_of(self.positions, self._hull_indices())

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
