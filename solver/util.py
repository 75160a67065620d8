"""Small shared helpers: fixed float formatting for deterministic JSON and SVG."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["round12", "round_fixed"]

#: Significant digits kept relative to a quantity's natural unit (stance scale, weight).
DIGITS = 12


def round12(v: float) -> float:
    """One number to 12 significant digits (for JSON that does not drift in its last digits)."""
    return float(f"{v:.12g}")


_r = round12


def round_fixed(values: Any, unit: float = 1.0) -> Any:
    """Round to ``DIGITS`` decimals below ``unit`` and return nested lists, vectorised.

    Rounding at a fixed absolute resolution (picometres for a stance of metres) drops the
    solver's noise digits so the JSON is the same across runs and BLAS builds; powers of ten
    up to 1e22 are exact in binary, so the results print as short decimals.

    Examples
    --------
    >>> round_fixed(np.array([[1 / 3, 2e-20], [123456.7890123456, 0.1]]))
    [[0.333333333333, 0.0], [123456.7890123456, 0.1]]
    >>> round_fixed([1234.5678], unit=1e3)
    [1234.5678]
    """
    a = np.asarray(values, dtype=np.float64)
    result: Any = a.round(_decimals(unit)).tolist()
    return result


def _decimals(unit: float) -> int:
    """Decimals kept for a quantity of natural unit ``unit`` (plain floats: called for every array)."""
    d = DIGITS - math.floor(math.log10(unit)) if unit > 0 else DIGITS
    return max(-22, min(22, d))
