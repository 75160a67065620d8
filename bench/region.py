"""Benchmark: a region's cost against baselines measured side by side in the same run.

Run: ``python bench/region.py [--repeat N] [--cvxpy]``. The machine is shared and noisy: every figure
is a median of interleaved runs (each round runs every variant once), and only the ratios mean much.

* ``socp`` is ``compute_region(..., method="socp").to_dict()``; ``floor`` is the bare Clarabel loop
  over the same number of directions on the project's own conic data (solver built inside the loop,
  ``update(q)`` + ``solve()``), as ``../shared/tools/ratios.py`` measures it (issue 11: 1.3x), at
  uniform directions; ``x dirs`` divides by the same loop at the directions the region asked
  (face normals and junctions take the interior-point method more iterations than uniform ones);
  the line under each row gives the mean iterations at both sets of directions and what the
  region's irreducible parts cost against ``floor``: parsing the request, the loop at the region's
  own directions and the JSON of the computed region, with no bookkeeping, certificate or labels
  (what issue 11's 1.3x leaves for those is the difference);
* ``analytic``, ``both``: the other method and both with their cross-check, with JSON (issue 8:
  analytic 0.3x and both 1.5x socp on the paper stance, both 3x socp up to 8 contacts), and the
  cross-check alone on the two computed regions (0.05x);
* ``--cvxpy`` adds cvxpy re-solving one model with a direction ``Parameter`` (slow).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from solver import Region, Stance, compute_region  # noqa: E402
from solver.crosscheck import crosscheck  # noqa: E402
from solver.socp import SupportSolver, _settings  # noqa: E402

CASES = ["paper_stance", "uneven4", "uneven6", "double_support"]


def bare_loop(stance: Stance, m: int) -> None:
    import clarabel
    import scipy.sparse as sp

    A, b, cones = SupportSolver(stance).conic_data
    n = A.shape[1]
    q = np.zeros(n)
    q[-2] = -1.0
    s = clarabel.DefaultSolver(sp.csc_matrix((n, n)), q, A, b, cones, _settings(False))
    for j in range(m):
        a = 2 * math.pi * j / m
        q[-2], q[-1] = -math.cos(a), -math.sin(a)
        s.update(q=q)
        s.solve()


def queried_angles(data: dict, tolerance: float | None = None) -> list[float]:
    """The angles the SOCP region of ``data`` (at ``tolerance``) queries, in order (recorded from one run)."""
    seen: list[float] = []
    original = SupportSolver.solve_angle

    def record(self: SupportSolver, theta: float) -> object:
        seen.append(theta)
        return original(self, theta)

    SupportSolver.solve_angle = record  # type: ignore[method-assign, assignment]
    try:
        compute_region(data, tolerance=tolerance, method="socp")
    finally:
        SupportSolver.solve_angle = original  # type: ignore[method-assign]
    return seen


def bare_loop_at(stance: Stance, angles: list[float], count: bool = False) -> int:
    """:func:`bare_loop` at the given angles (those the region queried) instead of uniform ones.

    With ``count``, the interior-point iterations of all the solves (0 without: not read while timed).
    """
    import clarabel
    import scipy.sparse as sp

    A, b, cones = SupportSolver(stance).conic_data
    n = A.shape[1]
    q = np.zeros(n)
    q[-2] = -1.0
    s = clarabel.DefaultSolver(sp.csc_matrix((n, n)), q, A, b, cones, _settings(False))
    total = 0
    for a in angles:
        q[-2], q[-1] = -math.cos(a), -math.sin(a)
        s.update(q=q)
        if count:
            total += s.solve().iterations
        else:
            s.solve()
    return total


def mean_iterations(stance: Stance, angles: list[float]) -> float:
    """Clarabel's mean interior-point iterations over the support queries at ``angles``."""
    return bare_loop_at(stance, angles, count=True) / max(len(angles), 1)


def parts(data: dict, angles: list[float], region: Region | None = None) -> None:
    """What no implementation of the SOCP region avoids: parse, the solves at its directions, and its JSON if given."""
    bare_loop_at(Stance.from_dict(data), angles)
    if region is not None:
        replace(region, _json={}).to_dict()  # the dict of the typed region, built again (to_dict keeps it)


def interleaved(fns: dict, repeat: int) -> dict:
    for f in fns.values():
        f()
    t: dict = {k: [] for k in fns}
    for _ in range(repeat):
        for k, f in fns.items():
            a = time.perf_counter()
            f()
            t[k].append(time.perf_counter() - a)
    return {k: 1e3 * statistics.median(v) for k, v in t.items()}


def cvxpy_ms(stance: Stance, m: int) -> float:
    import cvxpy as cp

    k, w = stance.k, stance.weight
    f = cp.Variable((k, 3))
    com = cp.Variable(2)
    d = cp.Parameter(2)
    x, n, mu = stance.positions, stance.normals, stance.mu
    cons = [cp.sum(f, axis=0) == np.array([0.0, 0.0, w])]
    cons.append(sum(cp.hstack([x[i, 1] * f[i, 2] - x[i, 2] * f[i, 1], x[i, 2] * f[i, 0] - x[i, 0] * f[i, 2],
                               x[i, 0] * f[i, 1] - x[i, 1] * f[i, 0]]) for i in range(k))
                == cp.hstack([w * com[1], -w * com[0], 0.0]))
    cons += [cp.norm(f[i] - (f[i] @ n[i]) * n[i]) <= mu[i] * (f[i] @ n[i]) for i in range(k)]
    prob = cp.Problem(cp.Maximize(d @ com), cons)

    def run() -> None:
        for j in range(m):
            d.value = [math.cos(2 * math.pi * j / m), math.sin(2 * math.pi * j / m)]
            prob.solve(solver="CLARABEL")

    return interleaved({"cvx": run}, 3)["cvx"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--cvxpy", action="store_true", help="also time cvxpy with a direction Parameter")
    args = ap.parse_args()
    print(f"{'stance':15s} {'k':>2s} {'solves':>6s} {'socp ms':>8s} {'floor ms':>8s} {'x floor':>7s} {'x dirs':>6s} "
          f"{'2mm solves':>10s} {'x floor':>7s} {'analytic':>8s} {'xcheck':>7s} {'both':>6s}  "
          f"{'bounds (socp, analytic) / tol':>29s}  {'JSON full/summary KB':>20s}")
    for name in CASES:
        row(name, args.repeat, args.cvxpy)
    print("ratios: socp and analytic/both/xcheck against socp + JSON; x floor against the bare Clarabel loop "
          "(uniform directions), x dirs against the same loop at the directions the region queried")


def row(name: str, repeat: int, with_cvxpy: bool) -> None:
    data = json.loads((ROOT / "examples" / f"{name}.json").read_text())
    st = Stance.from_dict(data)
    reg = compute_region(st)
    coarse = compute_region(st, tolerance=2e-3, method="socp")
    n1, n2 = reg.socp.solves, coarse.socp.solves
    angles = queried_angles(data)
    socp = compute_region(data, method="socp")
    fns = {
        "socp": lambda: compute_region(data, method="socp").to_dict(),
        "floor": lambda: bare_loop(st, n1),
        "floor dirs": lambda: bare_loop_at(st, angles),
        "socp 2mm": lambda: compute_region(data, tolerance=2e-3, method="socp").to_dict(),
        "floor 2mm": lambda: bare_loop(st, n2),
        "analytic": lambda: compute_region(data, method="analytic").to_dict(),
        "crosscheck": lambda: crosscheck(reg.socp, reg.analytic),
        "both": lambda: compute_region(data).to_dict(),
        "parts": lambda: parts(data, angles, socp),
    }
    ms = interleaved(fns, repeat)
    full = len(json.dumps(reg.to_dict("full"))) / 1024
    summary = len(json.dumps(reg.to_dict("summary"))) / 1024
    tol = reg.socp.tolerance
    s = ms["socp"]
    print(f"{name:15s} {st.k:2d} {n1:6d} {s:8.2f} {ms['floor']:8.2f} {s / ms['floor']:7.2f} "
          f"{s / ms['floor dirs']:6.2f} "
          f"{n2:10d} {ms['socp 2mm'] / ms['floor 2mm']:7.2f} {ms['analytic'] / s:7.2f}x "
          f"{ms['crosscheck'] / s:6.3f}x {ms['both'] / s:5.2f}x  "
          f"{reg.socp.hausdorff_bound / tol:14.2f} {reg.analytic.hausdorff_bound / tol:14.2f}  "
          f"{full:9.1f} / {summary:8.1f}")
    uniform = [2 * math.pi * j / n1 for j in range(n1)]
    print(f"{'':15s} iterations a solve: {mean_iterations(st, angles):.2f} at the region's directions, "
          f"{mean_iterations(st, uniform):.2f} at uniform ones; parse + those solves + JSON: "
          f"{ms['parts'] / ms['floor']:.2f}x floor")
    if with_cvxpy:
        t = cvxpy_ms(st, n1)
        print(f"{'':15s} cvxpy with a direction Parameter, {n1} solves: {t:.1f} ms = {t / s:.1f} x socp")


if __name__ == "__main__":
    main()
