"""Shortcuts of the k > 3 certification that must give what the long way gives, to the bit.

* :func:`solver.analytic_corner.dual_support` with a shared SVD cache (a row tried along several
  directions, or for the stance and then for its triplet) is the uncached solve.
* :func:`solver.analytic_reach._beyond_bound` measures every triplet's first outer polygon in one
  pass, each alone only near the bound: its choice is the per-polygon test's, bounds placed exactly
  at a polygon's own distance included.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from solver.analytic_corner import dual_support
from solver.analytic_reach import _beyond_bound, _distance, _edges


def _contacts(rng: np.random.Generator, c: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Random contacts and forces: each contact lifted, sliding (on its cone) or sticking (inside)."""
    x = rng.standard_normal((c, 3)) * [1.0, 1.0, 0.2]
    nrm = rng.standard_normal((c, 3)) * [0.3, 0.3, 1.0]
    nrm[:, 2] = np.abs(nrm[:, 2]) + 0.5
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    mu = rng.uniform(0.2, 1.0, c)
    f = np.zeros((c, 3))
    for k in range(c):
        state = int(rng.integers(0, 3))
        if state == 0:
            continue
        t = np.cross(nrm[k], rng.standard_normal(3))
        t /= np.linalg.norm(t)
        f[k] = rng.uniform(0.1, 1.0) * (nrm[k] + (mu[k] if state == 1 else rng.uniform(0.0, mu[k])) * t)
    return x, nrm, mu, f


def test_dual_support_with_a_shared_svd_cache_is_the_plain_solve() -> None:
    rng = np.random.default_rng(7)
    memo: dict = {}
    calls = proved = 0
    for _ in range(400):
        x, nrm, mu, f = _contacts(rng, int(rng.integers(1, 6)))
        for theta in rng.uniform(0.0, 2 * np.pi, 3):  # one force system along several directions
            n = np.array([np.cos(theta), np.sin(theta)])
            plain = dual_support(x, nrm, mu, f, n)
            cached = dual_support(x, nrm, mu, f, n, memo)
            assert (np.isnan(plain) and np.isnan(cached)) or plain == cached
            calls += 1
            proved += int(np.isfinite(plain))
    assert proved > 20  # directions in the normal cone arise, not only refusals
    assert len(memo) < calls  # and the cache was used: one factorisation per force system


def test_first_outer_polygons_are_chosen_as_each_alone() -> None:
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(60):
        ang = np.sort(rng.uniform(0.0, 2 * np.pi, int(rng.integers(5, 40))))
        poly = np.stack([np.cos(ang), np.sin(ang)], axis=1) * rng.uniform(0.5, 1.5)
        edges = _edges(poly)
        recs = []
        for _ in range(int(rng.integers(1, 12))):
            centre = rng.uniform(-1.0, 1.0, 2)
            recs.append(SimpleNamespace(polygon=centre + 0.3 * rng.standard_normal((int(rng.integers(0, 7)), 2))))
        alone = [float(np.max(_distance(r.polygon, edges))) for r in recs if len(r.polygon)]
        # Bounds at each polygon's own reach (the test's edge: one pass may round it either way).
        for bound in [*alone, 0.0, 1e-3, 0.25]:
            want = [r for r in recs if len(r.polygon) and float(np.max(_distance(r.polygon, edges))) > bound]
            got = _beyond_bound(recs, edges, bound)
            assert [id(r) for r in got] == [id(r) for r in want]
            checked += 1
    assert checked > 200
