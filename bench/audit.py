"""Long audits of the answers against independent references, on seeded random stances.

Run: ``python bench/audit.py CHECK [--seed S] [--count N] [...]``, CHECK one of:

* ``invariance``: each region (``socp`` and ``both``, 3-8 contacts) against its copy moved by a
  random translation, yaw and scale (1e-3 to 1e3): the same status, dimension and ``agree``, and
  the moved polygon within the two bounds of the other (exact support-function Hausdorff);
* ``agree``: the two methods on random tame 3-contact stances at ``--relative-tolerance`` of the
  diameter: every ``agree: false`` is printed with its first label mismatches;
* ``container``: for k > 3 (``--contacts LO HI``) the analytic outer polygon and half-planes
  against every tame triplet's own SOCP support function at 240 directions (they must hold the
  triplet hull), and the outer polygon within the bound of the inner one;
* ``equilibrium``: ``/v1/equilibrium`` answers of the service (in process: the cached region
  decides, else one solve) at random COMs against a direct solve, and their forces re-checked
  in numpy; a COM within the bound of the boundary may go either way.

The references are accurate to about 1e-7 stance scales (the SOCP's), which is the slack allowed.
Each prints one line per finding and a summary line; found faults become tests (see README,
"Fuzzing").
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from solver import Stance, compute_region  # noqa: E402
from solver.polygon import support_difference  # noqa: E402
from solver.socp import SupportSolver, SupportStatus  # noqa: E402
from tests.stances import check_certificate, random_stance  # noqa: E402
from tests.test_analytic import random_tame  # noqa: E402

REFERENCE = 1e-7


def _moved(d: dict[str, Any], rot: np.ndarray, shift: np.ndarray, scale: float) -> dict[str, Any]:
    return {"contacts": [{"position": (scale * (rot @ np.array(c["position"])) + shift).tolist(),
                          "normal": (rot @ np.array(c["normal"])).tolist(), "mu": c["mu"]} for c in d["contacts"]]}


def invariance(rng: np.random.Generator, count: int, _: argparse.Namespace) -> tuple[int, int]:
    bad = 0
    for i in range(count):
        k = int(rng.integers(3, 9))
        d = random_stance(rng, k, max_tilt_deg=float(rng.choice([20, 40, 70, 100])))
        a, scale = float(rng.uniform(0, 2 * np.pi)), float(10 ** rng.uniform(-3, 3))
        shift = rng.uniform(-1e3, 1e3, 3) * scale
        rot = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
        moved = _moved(d, rot, shift, scale)
        for method in ("socp", "both"):
            r1, r2 = compute_region(d, method=method), compute_region(moved, method=method)
            found = []
            if (r1.status, r1.dimension) != (r2.status, r2.dimension):
                found.append(f"status {r1.status}/{r1.dimension} vs {r2.status}/{r2.dimension}")
            for name in ("socp", "analytic"):
                b1, b2 = getattr(r1, name), getattr(r2, name)
                if b1 is None or b2 is None or b1.status != "bounded" or b2.status != "bounded":
                    continue
                p1 = (rot[:2, :2] @ b1.polygon.T).T * scale + shift[:2]
                hi, _, lo, _ = support_difference(p1, b2.polygon)
                allowed = scale * b1.hausdorff_bound + b2.hausdorff_bound + REFERENCE * b2.scale
                if max(hi, -lo) > allowed:
                    found.append(f"{name} polygons {max(hi, -lo) / allowed:.3g} x allowed apart")
            if r1.crosscheck is not None and r2.crosscheck is not None and r1.crosscheck.agree != r2.crosscheck.agree:
                found.append(f"agree {r1.crosscheck.agree} vs {r2.crosscheck.agree}")
            if found:
                bad += 1
                print(f"stance {i} k={k} {method} scale {scale:.3g}: " + "; ".join(found))
    return count, bad


def agree(rng: np.random.Generator, count: int, args: argparse.Namespace) -> tuple[int, int]:
    bad = 0
    for i in range(count):
        st = random_tame(rng, 3)
        r = compute_region(st, tolerance=args.relative_tolerance * st.diameter)
        c = r.crosscheck
        if c is None or not c.agree:
            bad += 1
            ratio = c.hausdorff / c.allowed if c is not None and math.isfinite(c.hausdorff) else math.nan
            print(f"stance {i}: agree false, hausdorff/allowed {ratio:.3g}, statuses {r.socp.status}/{r.analytic.status}"
                  f", first mismatches {[] if c is None else c.label_mismatches[:2]}")
    return count, bad


def container(rng: np.random.Generator, count: int, args: argparse.Namespace) -> tuple[int, int]:
    ang = np.arange(240) * 2 * math.pi / 240
    dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    from solver.analytic_many import tame_triplets

    n = bad = 0
    for i in range(count):
        st = random_tame(rng, int(rng.integers(args.contacts[0], args.contacts[1] + 1)))
        reg = compute_region(st, method="analytic").analytic
        if reg.status != "bounded":
            continue
        n += 1
        lines = np.array(reg.to_dict()["halfplanes"])
        h_outer = (dirs @ reg.outer_polygon.T).max(axis=1)
        trips = np.array(list(itertools.combinations(range(st.k), 3)), dtype=np.intp)
        past = -math.inf
        for t in trips[tame_triplets(st, trips)]:
            sub = SupportSolver(Stance(st.positions[t], st.normals[t], st.mu[t], weight=st.weight))
            h = np.array([sub.query(d).value for d in dirs])
            on_lines = np.array([sub.query(row[:2]).value for row in lines])
            if np.all(np.isfinite(h)):
                past = max(past, float((h - h_outer).max()), float((on_lines - lines[:, 2]).max()))
        beyond = support_difference(reg.outer_polygon, reg.polygon)[0]
        if past > REFERENCE * st.scale or beyond > reg.hausdorff_bound * (1 + 1e-9):
            bad += 1
            print(f"stance {i} k={st.k}: a triplet region {past / reg.tolerance:.3g} tolerances past the outer "
                  f"polygon or a half-plane; the outer polygon {beyond / reg.hausdorff_bound:.3g} bounds from the inner")
    return n, bad


def equilibrium(rng: np.random.Generator, count: int, _: argparse.Namespace) -> tuple[int, int]:
    from prometheus_client import CollectorRegistry

    from app.schemas import EquilibriumRequest
    from app.service import RegionService
    from app.settings import Settings

    svc = RegionService(Settings(warm=False), CollectorRegistry())
    n = bad = 0
    for i in range(count):
        d = random_stance(rng, int(rng.integers(3, 9)), max_tilt_deg=float(rng.choice([20, 40, 70])))
        st = Stance.from_dict(d)
        for _ in range(25):
            com = st.centroid[:2] + rng.normal(size=2) * st.diameter * float(rng.choice([0.05, 0.3, 1.0]))
            out = svc.equilibrium(EquilibriumRequest.model_validate({**d, "com": com.tolist()}).model_dump(exclude_none=True))
            n += 1
            holds = SupportSolver(st, com=com).hold().status is SupportStatus.OPTIMAL
            margin, bound = out.get("margin"), out.get("margin_bound") or 0.0
            near = margin is not None and abs(margin) <= bound + 1e-6 * st.scale
            found = [] if out["holds"] == holds or near else [f"holds {out['holds']}, the solve says {holds}"]
            if out["holds"]:
                try:
                    check_certificate(st, com, out["forces"])
                except AssertionError as exc:
                    found.append(f"forces: {exc}")
            if found:
                bad += 1
                print(f"stance {i} COM {com.round(6).tolist()}: " + "; ".join(found))
    return n, bad


CHECKS = {"invariance": invariance, "agree": agree, "container": container, "equilibrium": equilibrium}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("check", choices=list(CHECKS))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--count", type=int, default=50)
    ap.add_argument("--relative-tolerance", type=float, default=1e-4, help="agree: tolerance / stance diameter")
    ap.add_argument("--contacts", type=int, nargs=2, default=(4, 6), metavar=("LO", "HI"), help="container: k range")
    args = ap.parse_args()
    warnings.simplefilter("ignore", DeprecationWarning)
    n, bad = CHECKS[args.check](np.random.default_rng(args.seed), args.count, args)
    print(f"{args.check}, seed {args.seed}: {n} checked, {bad} with findings")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
