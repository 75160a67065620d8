r"""A readable cvxpy model of the support query, the reference for the hand-built Clarabel data.

It states the problem in the caller's frame exactly as the paper writes it (eq. (1) and (2)),
with the cone written on the force itself, :math:`\|f - (f\cdot n)n\| \le \mu\, f\cdot n`,
so that it shares neither the tangent frames nor the normalisation of :mod:`solver.socp`.
cvxpy is imported here only: the service never pays for it (and it is not thread-safe).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from solver.stance import Stance

__all__ = ["support_reference"]


def support_reference(stance: Stance, direction: NDArray[np.float64]) -> dict[str, Any]:
    r"""Solve :math:`\max d\cdot\tilde x` with cvxpy (Clarabel behind it).

    Parameters
    ----------
    stance
        The stance.
    direction
        Horizontal direction ``(dx, dy)``.

    Returns
    -------
    dict
        ``{"status": cvxpy status string, "value": float | None, "point": ndarray | None,
        "forces": ndarray | None}``.

    Examples
    --------
    >>> st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1]] * 3, 0.5)
    >>> round(support_reference(st, np.array([1.0, 0.0]))["value"], 6)
    1.0
    """
    import cvxpy as cp

    k, w = stance.k, stance.weight
    f = cp.Variable((k, 3))
    com = cp.Variable(2)
    x, n, mu = stance.positions, stance.normals, stance.mu
    cons = [cp.sum(f, axis=0) == np.array([0.0, 0.0, w])]
    moment = sum(cp.hstack([
        x[i, 1] * f[i, 2] - x[i, 2] * f[i, 1],
        x[i, 2] * f[i, 0] - x[i, 0] * f[i, 2],
        x[i, 0] * f[i, 1] - x[i, 1] * f[i, 0],
    ]) for i in range(k))
    cons.append(moment == cp.hstack([w * com[1], -w * com[0], 0.0]))
    for i in range(k):
        fn = f[i] @ n[i]
        tangential = f[i] - fn * n[i]
        if mu[i] > 0:
            cons.append(cp.norm(tangential) <= mu[i] * fn)
        else:
            cons += [tangential == 0, fn >= 0]
    d = np.asarray(direction, dtype=np.float64)
    prob = cp.Problem(cp.Maximize(d @ com), cons)
    prob.solve(solver=cp.CLARABEL)
    ok = prob.status == cp.OPTIMAL
    return {
        "status": prob.status,
        "value": float(prob.value) if ok else None,
        "point": np.asarray(com.value) if ok else None,
        "forces": np.asarray(f.value) if ok else None,
    }
