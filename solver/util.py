"""Small shared helpers: fixed float formatting for deterministic JSON and SVG."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["round_sig"]


def _r(v: float) -> float:
    """Fixed float formatting for JSON: 12 significant digits."""
    return float(f"{v:.12g}")


def round_sig(values: Any) -> Any:
    """Round an array to 12 significant digits, vectorised, and return nested lists.

    Examples
    --------
    >>> round_sig(np.array([[1 / 3, 2e-20], [123456.7890123456, 0.0]]))
    [[0.333333333333, 2e-20], [123456.789012, 0.0]]
    """
    a = np.asarray(values, dtype=np.float64)
    flat = [float(f"{v:.12g}") for v in a.ravel().tolist()]
    result: Any = np.array(flat, dtype=np.float64).reshape(a.shape).tolist()
    return result
