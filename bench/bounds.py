"""Long run: are the certified bounds true? Every region against R~'s support function at dense directions.

Run: ``python bench/bounds.py [--seed S] [--count N] [--contacts K] [--relative-tolerance T]``.

For convex sets the Hausdorff distance is the largest difference of the support functions; R~'s
support function at a direction is one support query (no adaptive loop behind it). For each seeded
random bounded or degenerate stance (``tests.stances.random_stance``; a degenerate answer is a point or a
segment, its bound grown by its distance from the polygon) this checks, at ``--directions`` directions:
the SOCP polygon inside R~ and R~ within its bound of it; for 3 contacts the analytic polygon within
its bound of R~ both ways; for k > 3 the triplet hull inside R~ (it is an inner bound only, and how
far R~ reaches beyond it is printed: section VI's claim that it is R~ fails on some stances).
The reference queries are accurate to a few 1e-8 of the stance scale: a violation is counted only
past 1e-7 scales. ``tests/test_bounds.py`` runs the same check on nine stances.
"""

from __future__ import annotations

import argparse
import collections
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from solver import Stance, compute_region  # noqa: E402
from solver.polygon import support  # noqa: E402
from solver.socp import SupportSolver  # noqa: E402
from tests.stances import random_stance  # noqa: E402

REFERENCE = 1e-7


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--count", type=int, default=100, help="bounded or degenerate stances to check")
    ap.add_argument("--contacts", type=int, default=3)
    ap.add_argument("--relative-tolerance", type=float, default=None, help="tolerance / stance diameter")
    ap.add_argument("--directions", type=int, default=1440)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    ang = np.arange(args.directions) * 2 * math.pi / args.directions
    dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    n = tries = thin = 0
    bad: collections.Counter[str] = collections.Counter()
    worst: dict[str, float] = collections.defaultdict(float)
    examples: list[tuple[int, str]] = []
    while n < args.count and tries < 20 * args.count:
        tries += 1
        data = random_stance(rng, k=args.contacts, max_tilt_deg=float(rng.uniform(0, 40)), mu=(0.1, 1.0))
        st = Stance.from_dict(data)
        tol = None if args.relative_tolerance is None else args.relative_tolerance * st.diameter
        reg = compute_region(data, tolerance=tol)
        if reg.status not in ("bounded", "degenerate"):
            continue
        n += 1
        thin += reg.status == "degenerate"
        solver = SupportSolver(st)
        h = np.array([solver.query(d).value for d in dirs])
        # R~ of one point (or a segment) is where the reference queries are least accurate: an
        # interior-point method on a feasible set without interior, to ~3e-7 scales, not 1e-7.
        eps = (3 if reg.status == "degenerate" else 1) * REFERENCE * st.scale
        for name, r in (("socp", reg.socp), ("analytic", reg.analytic)):
            if r is None or r.status not in ("bounded", "degenerate") or not math.isfinite(r.hausdorff_bound):
                continue
            hp = support(r.polygon, dirs)
            beyond, short, b = float(np.max(hp - h)), float(np.max(h - hp)), r.hausdorff_bound
            inner_only = name == "analytic" and st.k > 3
            worst[f"{name} beyond R~ / tol"] = max(worst[f"{name} beyond R~ / tol"], beyond / r.tolerance)
            worst[f"{name} R~ beyond it / tol"] = max(worst[f"{name} R~ beyond it / tol"], short / r.tolerance)
            if beyond > b + eps:
                bad[f"{name} polygon outside R~ by more than its bound"] += 1
                examples.append((n, name))
            if short > b + eps and not inner_only:
                bad[f"R~ outside the {name} polygon by more than its bound"] += 1
                examples.append((n, name))
    tol_text = "default" if args.relative_tolerance is None else f"{args.relative_tolerance:g} x diameter"
    print(f"seed {args.seed}, {args.contacts} contacts, tolerance {tol_text}: {n} stances ({thin} degenerate), "
          f"violations: {dict(bad) or 'none'}{' ' + str(examples[:8]) if examples else ''}")
    print("  largest: " + ", ".join(f"{key} {v:.3g}" for key, v in sorted(worst.items())))


if __name__ == "__main__":
    main()
