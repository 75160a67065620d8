"""What a k > 3 stance's candidates share between triplets is what each triplet would build alone, to the bit.

:func:`~solver.analytic_pairs.type1_of` reuses each ordered pair's tipping segment across the
triplets holding it, :func:`~solver.analytic_pieces.segment_piece` (with ``shared``) its pieces'
arrays, and :func:`~solver.analytic_straight.type2_many` (with ``layout``) builds the type-2 pieces'
arrays for all rows at once; :class:`solver.analytic_many._Facets` shows a triplet full without
growing the hull. Each is held to the per-triplet code (or to the grown hull) it stands for.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from solver.analytic_curves import type1_candidates
from solver.analytic_many import _BEYOND, _Facets
from solver.analytic_pairs import PairSegment, type1_of
from solver.analytic_pieces import segment_piece, stance_piece
from solver.analytic_straight import type2_many
from tests.test_analytic import random_tame


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    """Equal to the bit (NaN where NaN), or both None."""
    if a is None or b is None:
        return a is None and b is None
    return a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("seed", range(4))
def test_shared_type1_pieces_are_each_triplets_own(seed: int) -> None:
    rng = np.random.default_rng(seed)
    st = random_tame(rng, int(rng.integers(5, 8)))
    x = (st.positions - st.centroid) / st.scale
    s, t = st.tangents
    memo: dict[tuple[int, int], PairSegment | None] = {}
    layouts: dict = {}
    shared: dict = {}
    count = 0
    for order, idx in enumerate(itertools.combinations(range(st.k), 3)):
        sel = list(idx)
        for angles in (True, False):
            want = type1_candidates(x[sel], st.normals[sel], st.mu[sel], 1000 * order,
                                    *((s[sel], t[sel]) if angles else ()))
            got = type1_of(x, st.normals, st.mu, s, t, idx, 1000 * order, memo, layouts, angles=angles)
            assert len(got) == len(want)
            for c, w in zip(got, want, strict=True):
                assert (c.kind, c.curve, c.states) == (w.kind, w.curve, w.states)
                assert _same(c.points, w.points) and _same(c.forces, w.forces) and _same(c.phi, w.phi)
                p, q = segment_piece(c, idx, st.k, order, shared), segment_piece(w, idx, st.k, order)
                assert _same(p.forces, q.forces) and _same(p.normals, q.normals) and _same(p.states, q.states)
                count += 1
    assert count > 0
    # the shared arrays are read-only: a piece that wrote into one would change its neighbours'
    seg = next(v for v in memo.values() if v is not None)
    with pytest.raises(ValueError):
        seg.points[0, 0] = 1.0


@pytest.mark.parametrize("seed", range(3))
def test_type2_layout_is_segment_piece(seed: int) -> None:
    rng = np.random.default_rng(10 + seed)
    st = random_tame(rng, 6)
    trips = np.array(list(itertools.combinations(range(st.k), 3)))
    x = (st.positions - st.centroid) / st.scale
    s, t = st.tangents
    sel = trips.reshape(-1, 3)
    dest: list[list[tuple[np.ndarray, np.ndarray]]] = [[] for _ in trips]
    cands = type2_many(x[sel], st.normals[sel], s[sel], t[sel], st.mu[sel], [0] * len(trips), (trips, st.k, dest))
    assert sum(len(c) for c in cands) > 0
    for idx, cs, arrays in zip(trips.tolist(), cands, dest, strict=True):
        assert len(cs) == len(arrays)
        for c, (forces, normals) in zip(cs, arrays, strict=True):
            p, q = stance_piece(c, tuple(idx), st.k, 0, forces, normals), segment_piece(c, tuple(idx), st.k, 0)
            assert _same(p.forces, q.forces) and _same(p.normals, q.normals) and _same(p.states, q.states)


def test_a_triplet_shown_full_is_beyond_the_grown_hull() -> None:
    # _Facets.beyond says a contact lies beyond the hull grown by the new points without growing it:
    # check it against the grown hull itself, on random clouds where both answers occur.
    rng = np.random.default_rng(5)
    said = {True: 0, False: 0}
    for _ in range(300):
        old = rng.normal(size=(int(rng.integers(3, 12)), 2))
        eq = ConvexHull(old).equations
        contacts = rng.normal(size=(6, 2)) * rng.uniform(0.5, 2.5)
        pending = [rng.normal(size=(int(rng.integers(1, 4)), 2)) * rng.uniform(0.2, 1.5) for _ in range(3)]
        facets = _Facets(contacts, eq)
        for idx in itertools.combinations(range(6), 3):
            shown = facets.beyond(idx, pending)
            said[shown] += 1
            if shown:
                grown = ConvexHull(np.concatenate([old, *pending])).equations
                depth = np.max(contacts[list(idx)] @ grown[:, :2].T + grown[:, 2], axis=1)
                assert depth.max() > _BEYOND - 1e-15
    assert said[True] > 100 and said[False] > 100
