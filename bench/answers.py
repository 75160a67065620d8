"""Dump the regions' answers of a fixed list of stances, and compare two dumps (base tree vs a branch).

Run from a tree (its ``solver`` is imported from the working directory)::

    python bench/answers.py dump OUT.json [--method both]
    python bench/answers.py compare BASE.json NEW.json

The stances: ``examples/*.json``, the paper stance at mu 0.26/0.3/0.4/0.5, 100 seeded random tame
3-contact stances and 30 seeded random tame 4-6 contact stances (``tests.test_analytic.random_tame``),
plus 12 random 4-contact stances of ``tests.stances.random_stance`` (tame or not). ``compare`` reports
the answers that are not bit-identical (timings left out) and, for the *k* > 3 ones, the analytic
bound, the cross-check's flags and distance, base vs new.
"""

from __future__ import annotations

import glob
import json
import os
import sys
from typing import Any

sys.path.insert(0, os.getcwd())


def _cases() -> list[tuple[str, Any]]:
    import numpy as np

    from tests.stances import PAPER, random_stance
    from tests.test_analytic import random_tame

    out: list[tuple[str, Any]] = []
    for path in sorted(glob.glob("examples/*.json")):
        data = json.load(open(path))
        out.append((os.path.basename(path), data.get("stance", data)))  # paper_experiment wraps its stance
    for mu in (0.26, 0.3, 0.4, 0.5):
        out.append((f"paper_mu{mu}", {**PAPER, "contacts": [{**c, "mu": mu} for c in PAPER["contacts"]]}))
    rng = np.random.default_rng(2026)
    out += [(f"tame3_{i}", random_tame(rng, 3)) for i in range(100)]
    rng = np.random.default_rng(2027)
    out += [(f"tame{k}_{i}", random_tame(rng, k)) for i in range(30) for k in [4 + i % 3]]
    rng = np.random.default_rng(2028)
    out += [(f"rand4_{i}", random_stance(rng, k=4, max_tilt_deg=35)) for i in range(12)]
    return out


def _strip(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _strip(v) for k, v in x.items() if k not in ("seconds", "solve_time_s")}
    if isinstance(x, list):
        return [_strip(v) for v in x]
    return x


def dump(path: str, method: str) -> None:
    """Every case's ``compute_region(..., method).to_dict()``, timings left out, to ``path``."""
    from solver import compute_region

    res = {}
    for name, st in _cases():
        res[name] = _strip(compute_region(st, method=method).to_dict())
    with open(path, "w") as f:
        json.dump(res, f)


def _get(d: dict[str, Any], *keys: str) -> Any:
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def compare(base_path: str, new_path: str) -> None:
    """Print the differences between two dumps, the k > 3 cases' key figures side by side."""
    base, new = json.load(open(base_path)), json.load(open(new_path))
    same = diff = 0
    keys = ("status", "analytic.status", "analytic.converged", "analytic.inner_bound_only", "crosscheck.agree",
            "crosscheck.labels_agree", "crosscheck.status", "socp.status")
    flags_changed = 0
    for name in base:
        a, b = base[name], new[name]
        if a == b:
            same += 1
            continue
        diff += 1
        fa = {k: _get(a, *k.split(".")) for k in keys}
        fb = {k: _get(b, *k.split(".")) for k in keys}
        parts = [k for k in a if a.get(k) != b.get(k)]
        print(f"{name}: differs in {parts}")
        if fa != fb:
            flags_changed += 1
            print(f"  FLAGS CHANGED: base {fa}\n                 new  {fb}")
        for k in ("analytic.hausdorff_bound", "analytic.tolerance", "crosscheck.hausdorff", "crosscheck.allowed",
                  "crosscheck.analytic_excess", "analytic.area", "socp.area"):
            va, vb = _get(a, *k.split(".")), _get(b, *k.split("."))
            if va != vb:
                print(f"  {k}: {va} -> {vb}")
        bound_a, bound_b = _get(a, "analytic", "hausdorff_bound"), _get(b, "analytic", "hausdorff_bound")
        tol = _get(b, "analytic", "tolerance")
        if _get(b, "analytic", "converged") and bound_b is not None and tol is not None and bound_b > tol:
            print(f"  BOUND ABOVE TOLERANCE: {bound_b} > {tol}")
        va, vb = _get(a, "analytic", "polygon"), _get(b, "analytic", "polygon")
        if va is not None and vb is not None and len(va) > 2 and len(vb) > 2 and va != vb:
            import numpy as np

            from solver.polygon import support_difference

            pa, pb = np.array(va), np.array(vb)
            dist = max(support_difference(pa, pb)[0], support_difference(pb, pa)[0])
            print(f"  analytic polygons base vs new: hausdorff {dist:.3g} (bounds {bound_a:.3g} + {bound_b:.3g}), "
                  f"vertices {len(va)} -> {len(vb)}")
    print(f"{same} identical, {diff} different, {flags_changed} with changed flags")


if __name__ == "__main__":
    if sys.argv[1] == "dump":
        dump(sys.argv[2], sys.argv[4] if len(sys.argv) > 4 and sys.argv[3] == "--method" else "both")
    else:
        compare(sys.argv[2], sys.argv[3])
