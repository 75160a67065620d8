"""Peer benchmark: pypoman's Bretl projection beside this project's SOCP region, at pypoman's accuracy.

Run: ``python bench/peers.py [--repeat 30]``. Needs pypoman (LGPL; used here only as a benchmark
comparator, imported nowhere else in the project and not a project dependency)::

    apt-get install -y libcdd-dev libgmp-dev   # pycddlib, which pypoman needs, builds against them
    pip install pypoman

Without pypoman the script prints these instructions and exits 0.

What is compared, on ``examples/paper_stance.json`` and ``examples/uneven6.json``:

1. pypoman's ``project_polytope(..., method="bretl")`` (Bretl & Lall's incremental projection,
   one GLPK LP per direction through cvxopt) of the static-equilibrium polytope with the
   Coulomb cones replaced by 4- and 16-edge pyramids, inner and outer;
2. its actual error: the Hausdorff distance to a tight SOCP region (``tolerance = 1e-7 x
   diameter``), computed through support functions (:func:`hausdorff`);
3. this project's ``compute_region(stance, tolerance=<that error>, method="socp")``, whose
   certified bound is then at most pypoman's measured error;
4. medians of interleaved runs (every contender once per round, rounds repeated), and the ratio
   pypoman time / ours at the matching tolerance (issue 11's target: >= 2 for pypoman-16);
5. ``peer/floor``: pypoman's time over what no implementation of our region avoids at that
   tolerance, the request parsed and Clarabel's solves at the directions our region queries
   (conic data and solver built, no bookkeeping, certificate, labels or JSON): the most any
   implementation of this region could gain on the peer.

Conventions of the pypoman model built here (pypoman itself is a generic polytope projector:
the stance model, gravity and pyramids are ours):

* Variables are the contact forces :math:`x = (f_1, \\dots, f_k) \\in \\mathbb{R}^{3k}` in
  newtons, world frame, z up. Gravity is :math:`(0, 0, -w)` (*w* = the stance's ``weight``),
  acting at the COM *c*; only its horizontal position matters, as for R~.
* Equalities :math:`C x = d`: :math:`\\sum f_i = (0, 0, w)` and the vertical moment
  :math:`\\sum (x_i \\times f_i)_z = 0`.
* Projection :math:`c = E x` from the horizontal moments (the same balance this project uses):
  :math:`c_x = -\\frac{1}{w}\\sum (x_i \\times f_i)_y`, :math:`c_y = \\frac{1}{w}\\sum (x_i \\times f_i)_x`.
* Pyramids :math:`A x \\le 0`, *m* faces per contact, edges at angles :math:`2\\pi j/m` in the
  contact's tangent frame (``t1`` = the normalised component of the world axis least aligned with
  the normal). *Inner*: edges on the cone (:math:`\\mu' = \\mu`), so the polygon is inside R~.
  *Outer*: faces tangent to the cone (:math:`\\mu' = \\mu / \\cos(\\pi/m)`), so it contains R~
  (before pypoman's own trimming, below).
* pypoman's Bretl loop has absolute, metre-valued thresholds: an edge stops expanding when
  the cross product of the new point with the edge is below 1e-4 m^2, and consecutive output
  vertices closer than 1 cm are dropped (``export_vertices(min_dist=1e-2)``); the measured error
  includes both. Its first direction is random unless ``init_angle`` is given: we pass 0 and seed
  numpy, so runs are repeatable.

Timing: both sides start from the request's JSON dict (pypoman's side builds its matrices with
numpy from it; ours parses it with ``Stance.from_dict`` inside ``compute_region``); ours is timed
without and with ``to_dict()`` (the JSON the service returns). Each call is timed twice, by the
wall clock and by this process's CPU time (``time.process_time``; both sides are single-threaded):
on a shared, overloaded machine preemption makes wall-clock medians of millisecond calls swing by
2-3x, while CPU time measures the work itself, so the verdict uses the CPU-time ratio and the
wall-clock one is printed beside it.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import ConvexHull

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from solver import Stance, compute_region  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from region import parts, queried_angles  # noqa: E402

INSTALL = """pypoman is not importable, so the peer benchmark cannot run. To install it (Debian):
    apt-get update && apt-get install -y libcdd-dev libgmp-dev   # pycddlib builds against them
    .venv/bin/pip install pypoman
pypoman is LGPL: it is a benchmark comparator only, not a dependency of stance-region."""


# --- Hausdorff distance of convex polygons through support functions --------------------------


def ccw_hull(points: np.ndarray) -> np.ndarray:
    """Vertices of the convex hull of 2-D points, counter-clockwise (scipy returns 2-D hulls CCW)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return pts[ConvexHull(pts).vertices]


def _normal_angles(poly: np.ndarray) -> np.ndarray:
    e = np.roll(poly, -1, axis=0) - poly
    return np.mod(np.arctan2(-e[:, 0], e[:, 1]), 2 * np.pi)  # outward normal (e_y, -e_x) of a CCW ring


def hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    r"""Hausdorff distance of two convex polygons, :math:`\max_{\|d\|=1} |h_A(d) - h_B(d)|`, exactly.

    Between consecutive edge normals of *both* polygons (the merged normal angles), each polygon's
    support point is one fixed vertex, *a* and *b*, so :math:`h_A - h_B = (a - b) \cdot d` there: its
    modulus is largest at the arc's ends (the merged normals) or, if :math:`\pm(a - b)` points
    into the arc, equal to :math:`\|a - b\|` there. Both candidates are checked on every arc, so
    the result is exact, not a sampled lower bound. Inputs: vertex arrays of 2-D convex polygons
    (any order; each is replaced by its hull).
    """
    pa, pb = ccw_hull(a), ccw_hull(b)
    phi = np.unique(np.concatenate([_normal_angles(pa), _normal_angles(pb)]))
    start, width = phi, np.diff(np.append(phi, phi[0] + 2 * np.pi))
    ends = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    best = float(np.max(np.abs(np.max(ends @ pa.T, axis=1) - np.max(ends @ pb.T, axis=1))))
    mid = start + width / 2
    dm = np.stack([np.cos(mid), np.sin(mid)], axis=1)
    diff = pa[np.argmax(dm @ pa.T, axis=1)] - pb[np.argmax(dm @ pb.T, axis=1)]
    norm = np.hypot(diff[:, 0], diff[:, 1])
    psi = np.arctan2(diff[:, 1], diff[:, 0])
    for sign in (0.0, np.pi):  # the stationary direction +(a - b) or -(a - b)
        inside = np.mod(psi + sign - start, 2 * np.pi) <= width
        if np.any(inside):
            best = max(best, float(np.max(norm[inside])))
    return best


# --- pypoman's side: the equilibrium polytope with linearised cones ----------------------------


def _frame(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    axis = np.eye(3)[int(np.argmin(np.abs(n)))]
    t1 = axis - (axis @ n) * n
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def pyramid_polytope(data: dict[str, Any], edges: int, outer: bool) -> tuple[tuple[Any, Any], tuple[Any, Any], tuple[Any, Any]]:
    """``(E, f), (A, b), (C, d)`` of the static-equilibrium polytope in the forces (module docstring)."""
    contacts = data["contacts"]
    k, w = len(contacts), float(data.get("weight", 1.0))
    theta = 2 * np.pi * np.arange(edges) / edges
    A = np.zeros((k * edges, 3 * k))
    C = np.zeros((4, 3 * k))
    E = np.zeros((2, 3 * k))
    for i, c in enumerate(contacts):
        x = np.asarray(c["position"], dtype=np.float64)
        n = np.asarray(c["normal"], dtype=np.float64)
        n /= np.linalg.norm(n)
        mu = float(c.get("mu", data.get("mu")))
        t1, t2 = _frame(n)
        mu_e = mu / np.cos(np.pi / edges) if outer else mu
        g = n + mu_e * (np.cos(theta)[:, None] * t1 + np.sin(theta)[:, None] * t2)  # pyramid edges
        faces = np.cross(np.roll(g, -1, axis=0), g)  # normal of the face between edges j and j+1
        faces *= -np.sign(faces @ n)[:, None]  # oriented so that the normal n is inside: a . f <= 0
        A[i * edges:(i + 1) * edges, 3 * i:3 * i + 3] = faces
        C[:3, 3 * i:3 * i + 3] = np.eye(3)
        # Moment x_i x f_i = [x]_x f_i: rows of the cross-product matrix of x_i.
        cross = np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])
        C[3, 3 * i:3 * i + 3] = cross[2]
        E[0, 3 * i:3 * i + 3] = -cross[1] / w
        E[1, 3 * i:3 * i + 3] = cross[0] / w
    d = np.array([0.0, 0.0, w, 0.0])
    return (E, np.zeros(2)), (A, np.zeros(k * edges)), (C, d)


def pypoman_region(data: dict[str, Any], edges: int, outer: bool) -> np.ndarray:
    from pypoman import project_polytope

    proj, ineq, eq = pyramid_polytope(data, edges, outer)
    return np.asarray(project_polytope(proj, ineq, eq, method="bretl", init_angle=0.0), dtype=np.float64)


# --- the run -----------------------------------------------------------------------------------


def interleaved_medians(fns: dict[str, Callable[[], object]], repeat: int) -> tuple[dict[str, float], dict[str, float]]:
    """Median wall and CPU ms of each function, timed in rounds that call every function once (after a warm-up)."""
    wall: dict[str, list[float]] = {name: [] for name in fns}
    cpu: dict[str, list[float]] = {name: [] for name in fns}
    for fn in fns.values():
        fn()
    for _ in range(repeat):
        for name, fn in fns.items():
            t, c = time.perf_counter(), time.process_time()
            fn()
            cpu[name].append(time.process_time() - c)
            wall[name].append(time.perf_counter() - t)
    return ({name: 1e3 * statistics.median(ts) for name, ts in wall.items()},
            {name: 1e3 * statistics.median(ts) for name, ts in cpu.items()})


def run_case(name: str, data: dict[str, Any], repeat: int) -> list[float]:
    st = Stance.from_dict(data)
    tight = compute_region(st, tolerance=1e-7 * st.diameter, method="socp")
    ref = tight.polygon
    print(f"\n{name}: diameter {st.diameter:.4f} m; reference: SOCP region at tolerance 1e-7 x diameter "
          f"({tight.socp.solves} solves, certified bound {tight.socp.hausdorff_bound:.2e} m, {len(ref)} vertices)")
    peers = {f"pypoman-{m} {'outer' if outer else 'inner'}": (m, outer) for outer in (False, True) for m in (4, 16)}
    errors, ours_tol, fns = {}, {}, {}
    for label, (m, outer) in peers.items():
        poly = pypoman_region(data, m, outer)
        errors[label] = hausdorff(poly, ref)
        ours_tol[label] = errors[label]
        fns[label] = lambda m=m, outer=outer: pypoman_region(data, m, outer)
        fns["ours@" + label] = lambda tol=errors[label]: compute_region(data, tolerance=tol, method="socp")
        fns["ours+json@" + label] = lambda tol=errors[label]: compute_region(data, tolerance=tol, method="socp").to_dict()
        angles = queried_angles(data, errors[label])
        fns["floor@" + label] = lambda a=angles: parts(data, a)  # parse and solves; ours is timed without JSON
    wall, cpu = interleaved_medians(fns, repeat)
    print("times: median CPU ms (median wall ms)")
    print(f"{'peer':18s} {'vertices':>8s} {'error mm':>8s} {'peer ms':>14s} | {'solves':>6s} {'bound mm':>8s} "
          f"{'error mm':>8s} {'ours ms':>14s} {'+JSON ms':>14s} | {'peer/ours':>14s} {'peer/floor':>10s}")
    ratios = []
    for label, (m, outer) in peers.items():
        mine = compute_region(data, tolerance=ours_tol[label], method="socp")
        ours, js = "ours@" + label, "ours+json@" + label
        ratio, ratio_wall = cpu[label] / cpu[ours], wall[label] / wall[ours]
        if m == 16:
            ratios.append(ratio)
        print(f"{label:18s} {len(pypoman_region(data, m, outer)):8d} {1e3 * errors[label]:8.3f} "
              f"{cpu[label]:6.3f} ({wall[label]:6.3f}) | {mine.socp.solves:6d} {1e3 * mine.socp.hausdorff_bound:8.4f} "
              f"{1e3 * hausdorff(mine.polygon, ref):8.4f} {cpu[ours]:6.3f} ({wall[ours]:6.3f}) "
              f"{cpu[js]:6.3f} ({wall[js]:6.3f}) | {ratio:6.2f} ({ratio_wall:5.2f}) {cpu[label] / cpu['floor@' + label]:10.2f}")
    return ratios


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=30, help="timing rounds (each runs every contender once)")
    args = ap.parse_args()
    try:
        import cvxopt
        import pypoman
    except ImportError:
        print(INSTALL)
        return 0
    try:
        import cvxopt.glpk  # noqa: F401

        backend = "GLPK (cvxopt.glpk)"
    except ImportError:
        backend = "cvxopt's own LP solver (GLPK not found: pypoman is slower than it can be)"
    np.random.seed(0)  # pypoman draws its restart steps from numpy's global generator
    print(f"peer benchmark: pypoman {pypoman.__version__} (Bretl, LP backend {backend}, cvxopt {cvxopt.__version__}) "
          f"beside compute_region(method='socp'); medians of {args.repeat} interleaved rounds, ms")
    print("error = Hausdorff distance to the tight SOCP region (support functions, exact for polygons); "
          "ours runs at tolerance = the peer's error")
    ratios = []
    for name, file in (("paper stance (3 contacts)", "paper_stance.json"), ("uneven6 (6 contacts)", "uneven6.json")):
        ratios += run_case(name, json.loads((ROOT / "examples" / file).read_text()), args.repeat)
    verdict = "meets" if min(ratios) >= 2 else "misses"
    print(f"\npypoman-16 CPU time / ours at pypoman-16's accuracy: {', '.join(f'{r:.2f}x' for r in ratios)} "
          f"(inner, outer; paper, uneven6) -> {verdict} the >= 2x target")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
