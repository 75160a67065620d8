"""A type-1 piece is a tipping segment: it lies on the line through its two carrying contacts (both methods)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import solver.labelled_ring as labelled_module
from solver import Stance, compute_region
from tests.test_analytic import random_tame

ROOT = Path(__file__).parent
EXAMPLES = ROOT.parent / "examples"


def off_their_line(region, st: Stance) -> list[tuple[int, float]]:
    """Each type-1 piece farther than the tolerance from the line through its two non-lifted contacts: (piece, distance / tol).

    With one contact's force zero, the other two hold the body: their moment about the line through
    them is zero only for a COM whose ground projection lies on that line (Or & Rimon, type 1).
    """
    out = []
    for q, p in enumerate(region.boundary):
        if p.type != 1 or p.contact_states is None:
            continue
        on = [c for c, s in enumerate(p.contact_states) if s != "lifted"]
        if len(on) != 2:
            out.append((q, np.inf))
            continue
        a, b = st.positions[on[0], :2], st.positions[on[1], :2]
        e = (b - a) / np.linalg.norm(b - a)
        pts = np.asarray(p.points)
        d = float(np.max(np.abs(e[0] * (pts[:, 1] - a[1]) - e[1] * (pts[:, 0] - a[0]))))
        if d > region.tolerance:
            out.append((q, d / region.tolerance))
    return out


def _stances() -> list[Stance]:
    out = [Stance.from_dict(json.loads((EXAMPLES / f"{n}.json").read_text()))
           for n in ("paper_stance", "uneven4", "uneven6", "double_support")]
    rng = np.random.default_rng(83)
    return out + [random_tame(rng, 3) for _ in range(40)] + [random_tame(rng, 4) for _ in range(6)]


@pytest.mark.parametrize("i", range(50))
def test_every_type_1_piece_lies_on_its_contacts_line(i: int) -> None:
    st = _stances()[i]
    reg = compute_region(st)
    assert off_their_line(reg.socp, st) == []
    if reg.analytic.status == "bounded":
        assert off_their_line(reg.analytic, st) == []


def test_a_run_between_two_own_points_round_a_polygon_is_not_their_tipping_segment(monkeypatch) -> None:
    # Random tame stance (seed 246 number 742) at the default tolerance: R~ is a hexagon with the
    # points of contacts 0 and 1 as two vertices and every edge straight. The edge between them is
    # their tipping segment; the other way round the ring, the run from 0's point to 1's is the other
    # five edges, and four of them took the label "contacts 0 and 1 carry, 2 lifted", 1200-1700
    # tolerances off that line (the analytic method labelled them right; the cross-check disagreed).
    data = json.loads((ROOT / "cases" / "hexagon_tipping_runs.json").read_text())
    st = Stance.from_dict(data["stance"])
    reg = compute_region(st, tolerance=data["relative_tolerance"] * st.diameter)
    assert reg.socp.status == "bounded" and len(reg.socp.polygon) == 6
    assert off_their_line(reg.socp, st) == [] and off_their_line(reg.analytic, st) == []
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree
    monkeypatch.setattr(labelled_module, "_along", lambda *a: True)  # the planted fault: any run of exact edges
    blind = compute_region(st, tolerance=data["relative_tolerance"] * st.diameter)
    assert len(off_their_line(blind.socp, st)) >= 3
    assert not blind.crosscheck.labels_agree
