"""The limits of a region request's options, in one place for the library and the service.

:func:`check_options` validates the options of :func:`solver.compute_region` (and of the ray
and mu-band queries) before anything is allocated; the HTTP schemas import the same
constants, so a request the service accepts is one the library accepts and vice versa.

=============  ===============================================================
option         accepted values
=============  ===============================================================
``tolerance``  a finite number of metres ``> 0`` (tiny values are allowed: the
               solver answers them with ``converged: false`` and a warning)
``directions`` an integer from :data:`MIN_DIRECTIONS` to :data:`MAX_DIRECTIONS`
``method``     one of :data:`METHODS`
``detail``     one of :data:`DETAILS`
``mu_band``    a finite number ``s`` with ``0 <= s < 1``
=============  ===============================================================

``None`` means "the default" for every option.
"""

from __future__ import annotations

import math
from numbers import Integral, Real
from typing import Any, Literal, get_args

from solver.errors import StanceError

__all__ = [
    "DETAILS",
    "MAX_DIRECTIONS",
    "METHODS",
    "MIN_DIRECTIONS",
    "MU_BAND_MAX",
    "Detail",
    "Method",
    "check_options",
]

#: How a region is computed: both methods and their cross-check, or one of them.
Method = Literal["both", "socp", "analytic"]
METHODS: tuple[str, ...] = get_args(Method)
#: How much of a region goes into its JSON: everything, or no per-vertex forces.
Detail = Literal["full", "summary"]
DETAILS: tuple[str, ...] = get_args(Detail)
#: Fewest uniform directions that can enclose a region (a triangle of supporting lines).
MIN_DIRECTIONS = 3
#: Most uniform directions one request may ask for (one conic solve each).
MAX_DIRECTIONS = 4000
#: The mu band's relative half-width ``s`` is in ``[0, MU_BAND_MAX)``: mu (1 - s) stays > 0.
MU_BAND_MAX = 1.0


def _shown(value: Any) -> str:
    """A short repr: a huge integer is not turned into thousands of digits."""
    if isinstance(value, Integral) and not isinstance(value, bool) and abs(int(value)) > 10**15:
        return f"an integer of {int(value).bit_length()} bits"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _number(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise StanceError(f"{name} must be a number, got {_shown(value)}", f"/{name}")
    try:
        x = float(value)
    except OverflowError:  # an int too large for a float
        x = math.inf
    if not math.isfinite(x):
        raise StanceError(f"{name} must be finite, got {_shown(value)}", f"/{name}")
    return x


def check_options(
    tolerance: Any = None,
    directions: Any = None,
    method: Any = None,
    detail: Any = None,
    *,
    mu_band: Any = None,
) -> None:
    """Raise :class:`~solver.errors.StanceError` naming the first invalid option.

    Cheap and allocation-free, so it is called before any work: ``directions=10**9`` is
    refused at once instead of allocating a billion directions.

    Parameters
    ----------
    tolerance
        Target certified Hausdorff bound in metres, finite and ``> 0``, or ``None``.
    directions
        Number of uniform directions, an integer in ``[MIN_DIRECTIONS, MAX_DIRECTIONS]``, or ``None``.
    method
        One of :data:`METHODS`, or ``None``.
    detail
        One of :data:`DETAILS`, or ``None``.
    mu_band
        Relative half-width ``s`` of a friction band, finite with ``0 <= s < MU_BAND_MAX``, or ``None``.

    Raises
    ------
    StanceError
        With ``.field`` the JSON pointer of the option, e.g. ``"/directions"``.

    Examples
    --------
    >>> check_options(tolerance=1e-4, directions=64, method="socp", detail="summary")
    >>> check_options(directions=10**9)
    Traceback (most recent call last):
    ...
    solver.errors.StanceError: directions must be an integer from 3 to 4000, got 1000000000
    >>> try:
    ...     check_options(tolerance=float("nan"))
    ... except StanceError as exc:
    ...     print(exc.field, exc)
    /tolerance tolerance must be finite, got nan
    """
    if tolerance is not None:
        tol = _number(tolerance, "tolerance")
        if not tol > 0:
            raise StanceError(f"tolerance must be a positive number of metres, got {_shown(tolerance)}", "/tolerance")
    if directions is not None:
        ok = isinstance(directions, Integral) and not isinstance(directions, bool)
        if not ok or not MIN_DIRECTIONS <= int(directions) <= MAX_DIRECTIONS:
            raise StanceError(
                f"directions must be an integer from {MIN_DIRECTIONS} to {MAX_DIRECTIONS}, got {_shown(directions)}",
                "/directions",
            )
    if method is not None and (not isinstance(method, str) or method not in METHODS):
        raise StanceError(f"method must be one of {list(METHODS)}, got {_shown(method)}", "/method")
    if detail is not None and (not isinstance(detail, str) or detail not in DETAILS):
        raise StanceError(f"detail must be one of {list(DETAILS)}, got {_shown(detail)}", "/detail")
    if mu_band is not None:
        s = _number(mu_band, "mu_band")
        if not 0.0 <= s < MU_BAND_MAX:
            raise StanceError(f"mu_band must be in [0, {MU_BAND_MAX:g}), got {_shown(mu_band)}", "/mu_band")
