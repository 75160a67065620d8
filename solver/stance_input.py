"""A stance's input, validated once: the limits, the checks, and the request's JSON object.

Every check names the contact and the field it rejects (a JSON pointer such as
``/contacts/2/normal`` in :attr:`solver.errors.StanceError.field`) and says what was wrong with the
value; :class:`solver.stance.Stance` runs them at construction, so that the core never sees a
non-finite number, a zero normal, a negative or huge friction coefficient or a bad shape. The
limits are shared with the HTTP schemas (``app/schemas.py``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from solver.errors import StanceError

__all__ = ["MAX_CONTACTS", "MAX_COORDINATE", "MAX_MU", "MAX_WEIGHT", "checked_contacts", "stance_from_json"]

FloatArray = NDArray[np.float64]
T = TypeVar("T")

#: Largest number of contacts a stance may have.
MAX_CONTACTS = 64
#: Largest coordinate magnitude (m); beyond it double precision cannot resolve millimetres.
MAX_COORDINATE = 1.0e6
#: Largest friction coefficient; beyond it the cone is numerically a half-space.
MAX_MU = 1.0e3
#: Largest body weight (N).
MAX_WEIGHT = 1.0e9

# The request's keys: the stance's own and the options that travel with it (read elsewhere).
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


def checked_contacts(positions: Any, normals: Any, mu: Any, weight: Any) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """Positions, unit normals, per-contact mu and the weight of a stance, checked.

    Parameters
    ----------
    positions, normals, mu, weight
        As :class:`solver.stance.Stance` takes them: ``(k, 3)`` arrays, mu one number or ``(k,)``.

    Returns
    -------
    tuple
        ``(positions, normals, mu, weight)``: new float arrays (normals scaled to unit length) and
        a float.

    Raises
    ------
    StanceError
        On non-finite numbers, zero normals, negative or huge mu, too many contacts, bad shapes;
        the message names the first offending contact and field.

    Examples
    --------
    >>> pos, nrm, mu, w = checked_contacts([[0, 0, 0]], [[0, 0, 2]], 0.5, 1)
    >>> nrm.tolist(), mu.tolist(), w
    ([[0.0, 0.0, 1.0]], [0.5], 1.0)
    >>> checked_contacts([[0, 0, 0]], [[0, 0, 0]], 0.5, 1)
    Traceback (most recent call last):
    ...
    solver.errors.StanceError: contact 0: normal [0.0, 0.0, 0.0] has zero length
    """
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
    return pos, nrm, mu_arr, w


def stance_from_json(data: Mapping[str, Any], build: Callable[[Any, Any, Any, Any], T]) -> T:
    """Read a stance from the request's JSON object (see :meth:`solver.stance.Stance.from_dict`).

    Parameters
    ----------
    data
        ``{"contacts": [{"position": [x, y, z], "normal": [nx, ny, nz], "mu": m}, ...],
        "mu": default, "weight": w}``; request options are allowed and ignored.
    build
        Called as ``build(positions, normals, mu, weight)`` (the stance's class): well-formed
        input goes straight to it, and anything it rejects is read again field by field, so
        that the error names the field.

    Returns
    -------
    object
        What ``build`` returns.

    Raises
    ------
    StanceError
        On unknown keys, missing fields or invalid values.

    Examples
    --------
    >>> stance_from_json({"contacts": [{"position": [0, 0, 0], "normal": [0, 0, 1]}]}, lambda *a: a)
    ([[0.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]], [0.5], 1.0)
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
                return build(pos, nrm, mus, data.get("weight", 1.0) if data.get("weight") is not None else 1.0)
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
    return build(pos, nrm, mus, data.get("weight", 1.0) if data.get("weight") is not None else 1.0)
