"""Benchmark: time per region at the default tolerance, against baselines measured in the same run.

Run: ``python bench/region.py [--repeat N]``. Prints medians (ms) and ratios; the machine is shared
and noisy, so read the ratios, not the absolute times. Baselines over the *same* directions as the
adaptive run: the bare Clarabel loop (build the solver once, ``update(q)`` + ``solve()`` per
direction: the floor) and cvxpy with a direction ``Parameter`` (re-solved per direction).
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from solver import Stance, compute_region, support_region  # noqa: E402
from solver.socp import SupportSolver  # noqa: E402


def median_ms(fn, repeat):
    fn()  # warm-up
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def bare_loop(stance, dirs):
    solver = SupportSolver(stance)
    P, A, b, cones = solver._P, solver._A, solver._b, solver._cones
    import clarabel

    from solver.socp import _settings

    q = solver.objective(dirs[0])
    s = clarabel.DefaultSolver(P, q, A, b, cones, _settings(False))
    for d in dirs:
        q[-2:] = -d
        s.update(q=q)
        s.solve()


def cvxpy_param_model(stance):
    import cvxpy as cp

    k, w = stance.k, stance.weight
    f = cp.Variable((k, 3))
    com = cp.Variable(2)
    d = cp.Parameter(2)
    x, n, mu = stance.positions, stance.normals, stance.mu
    cons = [cp.sum(f, axis=0) == np.array([0.0, 0.0, w])]
    moment = sum(cp.hstack([x[i, 1] * f[i, 2] - x[i, 2] * f[i, 1], x[i, 2] * f[i, 0] - x[i, 0] * f[i, 2],
                            x[i, 0] * f[i, 1] - x[i, 1] * f[i, 0]]) for i in range(k))
    cons.append(moment == cp.hstack([w * com[1], -w * com[0], 0.0]))
    for i in range(k):
        fn = f[i] @ n[i]
        cons.append(cp.norm(f[i] - fn * n[i]) <= mu[i] * fn)
    return cp.Problem(cp.Maximize(d @ com), cons), d


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=40)
    args = ap.parse_args()
    cases = {
        "paper (3 contacts)": json.loads((ROOT / "examples" / "paper_stance.json").read_text()),
        "uneven (6 contacts)": json.loads((ROOT / "examples" / "uneven6.json").read_text()),
    }
    print(f"{'stance':22s} {'solves':>6s} {'region ms':>10s} {'floor ms':>9s} {'ratio':>6s} "
          f"{'cvxpy-param ms':>15s} {'x region':>9s} {'us/solve':>9s} {'to_dict ms':>10s}")
    for name, data in cases.items():
        row(name, data, args.repeat)
    print()
    print("method='both' on the paper stance (3 contacts):")
    st = Stance.from_dict(cases["paper (3 contacts)"])
    from solver.analytic import analytic_region
    from solver.crosscheck import crosscheck

    t_socp = median_ms(lambda: compute_region(st, method="socp").to_dict(), args.repeat)
    t_an = median_ms(lambda: analytic_region(st), args.repeat)
    socp_json = compute_region(st, method="socp").to_dict()["socp"]
    an_json = analytic_region(st).to_dict()
    t_cc = median_ms(lambda: crosscheck(socp_json, an_json, 1e-4 * st.diameter), args.repeat)
    t_both = median_ms(lambda: compute_region(st, method="both").to_dict(), args.repeat)
    print(f"  socp region + JSON {t_socp:8.3f} ms")
    print(f"  analytic region    {t_an:8.3f} ms  ({t_an / t_socp:.2f} x socp)")
    print(f"  cross-check        {t_cc:8.3f} ms")
    print(f"  both + JSON        {t_both:8.3f} ms  ({t_both / t_socp:.2f} x socp)")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS of this process: {peak:.0f} MB (includes cvxpy for the baseline)")


def row(name, data, repeat):
    st = Stance.from_dict(data)
    reg = support_region(st)
    dirs = [r.direction.copy() for r in reg.results]
    # The adaptive run's own solve count includes its first pass; use the same directions.
    t_region = median_ms(lambda: support_region(st), repeat)
    t_floor = median_ms(lambda: bare_loop(st, dirs), repeat)
    full = compute_region(st, method="socp")

    def fresh_json():
        full.socp._json = None  # the JSON is memoised; time building it
        full.to_dict()

    t_dict = median_ms(fresh_json, repeat)
    prob, d = cvxpy_param_model(st)

    def cvx():
        for dd in dirs:
            d.value = dd
            prob.solve(solver="CLARABEL")

    t_cvx = median_ms(cvx, max(3, repeat // 10))
    print(f"{name:22s} {reg.solves:6d} {t_region:10.3f} {t_floor:9.3f} {t_region / t_floor:6.2f} "
          f"{t_cvx:15.1f} {t_cvx / t_region:9.1f} {1e3 * t_floor / len(dirs):9.1f} {t_dict:10.3f}")


if __name__ == "__main__":
    main()
