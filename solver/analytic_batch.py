r"""Many triplets' type-3 curves at once: sampling and evaluation in one vectorised pass.

A *k* > 3 stance has up to :math:`\binom{k}{3}` triplets, each with its own curves (3) and (7);
the work per triplet is a few dozen small array operations, so doing them one triplet at a time
costs mostly interpreter overhead. Here each row carries its curve's index and the per-curve
matrices are gathered by row (:func:`solver.analytic_type3._sample_rows`, :func:`solver.analytic_rows._evaluate`): the
same arithmetic, one pass for all.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from solver.analytic_rows import _evaluate
from solver.analytic_type3 import Evaluated, Type3Curve, _sample_rows

__all__ = ["evaluate_many", "sample_many"]

FloatArray = NDArray[np.float64]


def sample_many(curves: list[Type3Curve], samples: int) -> list[FloatArray]:
    """:meth:`Type3Curve.sample` of many curves in one vectorised pass: the points of each curve."""
    if not curves:
        return []
    stack = tuple(np.concatenate(parts) for parts in zip(*(c._stack for c in curves), strict=True))
    phi_a = np.linspace(0.0, 2 * np.pi, samples, endpoint=False)
    tri = np.repeat(np.arange(len(curves)), 3 * samples)
    axis = np.tile(np.repeat(np.arange(3), samples), len(curves))
    out, which = _sample_rows(stack, tri, axis, np.tile(phi_a, 3 * len(curves)))
    order = np.argsort(which, kind="stable")
    return np.split(out[order], np.searchsorted(which[order], np.arange(1, len(curves))))


def evaluate_many(curves: list[Type3Curve], phis: list[FloatArray], tangents: bool = True) -> list[Evaluated]:
    """:meth:`Type3Curve.evaluate` of points ``phis[i]`` on ``curves[i]``, in one pass."""
    if not curves:
        return []
    if len(curves) == 1:  # one curve (three contacts): its own matrices broadcast, nothing to gather or split
        c = curves[0]
        return [_evaluate(c._xf, c._u_rows, c._kl_rows, phis[0], tangents)]
    counts = [len(p) for p in phis]
    tri = np.repeat(np.arange(len(curves)), counts)

    def rows(parts: list[FloatArray]) -> FloatArray:
        """Each point's curve's column ``(m, 1)`` gathered: ``(m, n)``."""
        return np.asarray(np.stack([p[:, 0] for p in parts])[tri].T)

    x = rows([c._xf for c in curves])
    u_rows = tuple(rows([c._u_rows[j] for c in curves]) for j in range(3))
    kl_rows = tuple(rows([c._kl_rows[j] for c in curves]) for j in range(3)) if tangents else ()
    out = _evaluate(x, u_rows, kl_rows, np.concatenate(phis), tangents)
    cuts = np.cumsum(counts)[:-1]
    parts = [np.split(a, cuts) for a in out]
    return [(p, f, k, t, d) for p, f, k, t, d in zip(*parts, strict=True)]
