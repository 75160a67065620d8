"""The analytic method's contact states follow the documented state rule, as the SOCP's do.

A candidate's states come from its construction (the pair a type-1 segment tips about, the two
contacts a type-2 face slides on); the rule reads ``lifted`` when a force is at most 1e-5 of the
weight (README, "Contact states"). Where the two differ, the reported states are the rule's.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import solver.analytic as analytic_module
from solver import Stance, compute_region
from solver.contact_state import LIFT_TOL, STATE_NAMES, point_type
from tests.test_analytic import random_tame

EXAMPLES = Path(__file__).parent.parent / "examples"

#: Random tame 3-contact stance (seed 25, draw 56 of ``bench/audit.py agree``): a type-2 face along
#: which contact 1 slides with at most 3.6e-6 of the weight, 0.82 stance diameters long.
FAINT_FACE = {
    "contacts": [
        {"position": [2.048650894784919, 1.4516001593480798, 4.258095782632531],
         "normal": [-0.47975502814411364, 0.05909050483575819, 0.8754104324308091], "mu": 0.5439506379895356},
        {"position": [0.5825206065253161, 0.48944246630488286, 3.2525857644181295],
         "normal": [0.43963409536255965, 0.08751099340235416, 0.8939036235682665], "mu": 0.6121645043218418},
        {"position": [2.099612762155071, -0.3019943668121099, 3.6291036028958463],
         "normal": [-0.16367783958943768, 0.13803049986921584, 0.9768096774362899], "mu": 0.6719298863691722},
    ],
    "weight": 7.490226196669853,
}


def _stances() -> list[dict]:
    out = [json.loads((EXAMPLES / f"{n}.json").read_text())
           for n in ("paper_stance", "uneven4", "uneven6", "double_support")]
    rng = np.random.default_rng(41)
    out += [random_tame(rng, int(rng.integers(3, 6))).to_dict() for _ in range(12)]
    return out + [FAINT_FACE]


def _rule_breaks(data: dict) -> list[tuple]:
    """Analytic vertices whose states or type are not what the rule reads from their forces (lifted part)."""
    reg = compute_region(data, method="analytic")
    d = reg.to_dict()["analytic"]
    w = Stance.from_dict(data).weight
    bad = []
    for v in d.get("vertices", []):
        norms = np.linalg.norm(np.array(v["forces"]), axis=1)
        for c, s in enumerate(v["contact_states"]):
            if (s == "lifted") != bool(norms[c] <= LIFT_TOL * w * (1 + 1e-9)):
                bad.append((v["point"], c, s, float(norms[c] / w)))
        codes = tuple(STATE_NAMES.index(s) for s in v["contact_states"])
        if v["type"] != (point_type(codes) or None):
            bad.append((v["point"], "type", v["type"]))
    return bad


def test_analytic_vertex_states_follow_the_lift_rule():
    # Before the rule was applied the four examples had 18 such contacts at their vertices (205 on
    # 109 dumped stances): a contact's own point at a tipping segment's end reported its partner
    # "sticking" with no force at all.
    for data in _stances():
        assert _rule_breaks(data) == [], data


def test_a_face_whose_sliding_contact_carries_almost_nothing_is_a_tipping_segment():
    reg = compute_region(FAINT_FACE)
    w = reg.stance.weight
    corner = FAINT_FACE["contacts"][2]["position"][:2]  # the face runs from contact 2's own point
    faces = [p for p in reg.analytic.boundary if p.exact and np.allclose(p.points[0], corner, atol=1e-9)]
    assert len(faces) == 1
    face = faces[0]
    # The face is what the module says: contact 1 carries under 1e-5 w but not nothing at its far end.
    ring = reg.analytic.ring
    at = [i for i in range(len(ring)) if np.allclose(ring.points[i], face.points[-1], atol=1e-9)]
    f1 = max(float(np.linalg.norm(ring.forces[i, 1])) for i in at)
    assert 1e-7 * w < f1 <= LIFT_TOL * w
    assert face.type == 1 and face.contact_states == ("sliding", "lifted", "sticking")
    socp = [p for p in reg.socp.boundary if p.exact and np.allclose(p.points[0], face.points[0], atol=1e-6)]
    assert [(p.type, p.contact_states) for p in socp] == [(1, ("sliding", "lifted", "sticking"))]
    assert reg.crosscheck.agree and reg.crosscheck.labels_agree


def test_without_the_lift_rule_the_faint_face_is_a_disagreement(monkeypatch):
    # The planted fault: the construction's states reported as they are.
    monkeypatch.setattr(analytic_module, "lift_rule", lambda ring, weight, shortest=0.0: (ring, np.zeros(0, np.intp)))
    reg = compute_region(FAINT_FACE)
    assert not reg.crosscheck.labels_agree
    assert any(m["type"] == 2 and m["other"] == 1 for m in reg.crosscheck.label_mismatches)
    assert _rule_breaks(json.loads((EXAMPLES / "paper_stance.json").read_text()))


@pytest.mark.parametrize("name", ["paper_stance", "uneven6"])
def test_the_lift_rule_changes_only_stretches_shorter_than_the_margin_on_the_examples(name, monkeypatch):
    # On uneven6 two faces run from a contact's own point, where their third contact's force grows
    # from zero: the rule reads it lifted for 1.1 and 2.4 tolerances there (solver.face_lift), as
    # the SOCP reads the same stretches. Nothing else changes.
    data = json.loads((EXAMPLES / f"{name}.json").read_text())
    region = compute_region(data, method="analytic").analytic
    tol = region.tolerance

    def long(pieces):
        return [(p.type, p.contact_states) for p in pieces
                if np.sum(np.hypot(*np.diff(np.asarray(p.points), axis=0).T)) > 3 * tol]

    ruled = region.boundary
    monkeypatch.setattr(analytic_module, "lift_rule", lambda ring, weight, shortest=0.0: (ring, np.zeros(0, np.intp)))
    raw = compute_region(data, method="analytic").analytic.boundary
    assert long(ruled) == long(raw)
    assert len(ruled) - len(raw) == (2 if name == "uneven6" else 0)
