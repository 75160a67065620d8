"""Schema-valid but physically hostile stances (hypothesis), and the checks of one answer.

Shared by tests/test_fuzz.py (a bounded example count in ``make test``) and bench/fuzz.py
(a long run). A stance here is always valid against the request schema, so whatever the
library or the service answers must be a region or a 4xx problem, never a crash or a 5xx.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import strategies as st

from solver.options import MAX_DIRECTIONS, METHODS
from solver.stance import MAX_CONTACTS, MAX_COORDINATE, MAX_MU

SIZES = (1e-6, 1e-3, 1.0, 1e3)  # the stance's spread, metres
MUS = (0.0, 1e-3, 0.1, 0.26, 0.26, 0.5, 0.5, 1.0, 1.0, 10.0, MAX_MU)
WEIGHTS = (1.0, 1e-3, 700.0, 1e9)
TOLERANCES = (1e-300, 1e-12, 1e-9, 1e-6, 1e-4, 1e-2, 1.0, 1e3)
# "legs" and "tilted" (a robot standing on uneven ground) come up most, so that many answers are
# bounded and their forces get checked; the rest is degenerate geometry.
LAYOUTS = ("legs", "legs", "legs", "random", "coincident", "collinear", "flat", "two_points")
NORMALS = ("tilted", "tilted", "tilted", "up", "parallel", "any", "horizontal")


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-9, v / np.maximum(n, 1e-300), np.array([0.0, 0.0, 1.0]))


@st.composite
def hostile_requests(draw: st.DrawFn, cheap: bool = True) -> dict[str, Any]:
    """A region request (JSON object) with odd geometry and extreme numbers.

    With ``cheap`` the costly option combinations (a tolerance far below the stance's size,
    or thousands of directions: up to 4000 solves each) come with at most 4 contacts, so
    that a bounded test run stays short; bench/fuzz.py draws without that restriction.
    """
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    size = draw(st.sampled_from(SIZES))
    far = draw(st.sampled_from((0.0, 1.0, 1e3, MAX_COORDINATE - 10 * size - 1.0)))
    tolerance = draw(st.one_of(st.none(), st.sampled_from(TOLERANCES), st.floats(1e-300, 1e3)))
    directions = draw(st.one_of(st.none(), st.none(), st.integers(3, 64), st.just(MAX_DIRECTIONS)))
    costly = (tolerance is not None and tolerance < 1e-6 * size) or (directions is not None and directions > 256)
    top = 4 if cheap and costly else MAX_CONTACTS
    k = draw(st.one_of(st.integers(1, min(6, top)), st.sampled_from([n for n in (8, 16, MAX_CONTACTS) if n <= top] or [top])))
    layout = draw(st.sampled_from(LAYOUTS))
    if layout == "coincident":  # a few distinct points, repeated
        base = rng.uniform(-1, 1, size=(max(1, k // 3), 3))
        pts = base[rng.integers(0, len(base), size=k)]
    elif layout == "collinear":
        t = rng.uniform(-1, 1, size=(k, 1))
        pts = t * _unit(rng.normal(size=3)) + rng.uniform(-0.1, 0.1, size=3)
    elif layout == "flat":
        pts = np.column_stack([rng.uniform(-1, 1, size=(k, 2)), np.zeros(k)])
    elif layout == "legs":  # around a circle, at uneven heights
        ang = np.sort(rng.uniform(0, 2 * np.pi, size=k))
        r = rng.uniform(0.3, 1.0, size=k)
        pts = np.column_stack([r * np.cos(ang), r * np.sin(ang), rng.uniform(-0.3, 0.3, size=k)])
    elif layout == "two_points":
        pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])[np.arange(k) % 2]
    else:
        pts = rng.uniform(-1, 1, size=(k, 3))
    positions = np.clip(far + size * pts, -MAX_COORDINATE, MAX_COORDINATE)
    kind = draw(st.sampled_from(NORMALS))
    if kind == "up":
        normals = np.tile([0.0, 0.0, 1.0], (k, 1))
    elif kind == "parallel":
        normals = np.tile(_unit(rng.normal(size=3)), (k, 1))
    elif kind == "tilted":
        normals = _unit(np.column_stack([rng.normal(scale=0.4, size=(k, 2)), np.ones(k)]))
    elif kind == "horizontal":
        normals = _unit(np.column_stack([rng.normal(size=(k, 2)), np.zeros(k)]))
    else:
        normals = _unit(rng.normal(size=(k, 3)))
    normals = normals * draw(st.sampled_from((1.0, 1e-3, 1e3)))  # any non-zero length is accepted
    mu = draw(st.sampled_from(MUS))
    per_contact = draw(st.booleans())
    contacts = []
    for i in range(k):
        c: dict[str, Any] = {"position": positions[i].tolist(), "normal": normals[i].tolist()}
        if per_contact:
            c["mu"] = float(rng.choice(MUS))
        contacts.append(c)
    req: dict[str, Any] = {
        "contacts": contacts,
        "mu": mu,
        "weight": draw(st.sampled_from(WEIGHTS)),
        "method": draw(st.sampled_from(METHODS)),
    }
    if tolerance is not None:
        req["tolerance"] = tolerance
    if directions is not None:
        req["directions"] = directions
    return req


def _stance(req: dict[str, Any]) -> Any:
    from solver.stance import Stance

    return Stance.from_dict({k: req[k] for k in ("contacts", "mu", "weight") if k in req})


def check_library(req: dict[str, Any]) -> str:
    """compute_region on one request: a region valid against the spec whose forces re-check, or a StanceRegionError."""
    from solver.errors import SolverFailure, StanceError
    from solver.region import compute_region
    from tests.contract import check_vertices, validate_region

    try:
        region = compute_region(req)
    except StanceError as exc:
        assert str(exc) and exc.field.startswith("/"), (exc, exc.field)
        return "StanceError"
    except SolverFailure as exc:
        assert str(exc)
        return "SolverFailure"
    d = region.to_dict()
    validate_region(d)
    if d["status"] == "bounded":
        check_vertices(_stance(req), d)
    return str(d["status"])


def check_http(client: Any, req: dict[str, Any]) -> list[int]:
    """POST the request to /v1/regions and, with a COM at the contacts' centroid, to /v1/equilibrium.

    Every answer must be declared by the committed spec and validate against it; no 5xx; a
    bounded region's forces and a holding equilibrium's forces re-check in numpy.
    """
    from tests.contract import check_response, check_vertices
    from tests.stances import check_certificate

    statuses = []
    r = client.post("/v1/regions", json=req)
    statuses.append(r.status_code)
    assert r.status_code < 500, (r.status_code, r.text[:500])
    data = check_response("/v1/regions", "post", r.status_code, r.headers["content-type"], r.content)
    if r.status_code == 200 and data["status"] == "bounded":
        check_vertices(_stance(req), data)
    stance = _stance(req) if r.status_code == 200 else None
    if stance is not None:
        com = [float(x) for x in stance.centroid[:2]]
        e = client.post("/v1/equilibrium", json={**req, "com": com})
        statuses.append(e.status_code)
        assert e.status_code < 500, (e.status_code, e.text[:500])
        eq = check_response("/v1/equilibrium", "post", e.status_code, e.headers["content-type"], e.content)
        if e.status_code == 200 and eq["holds"]:
            scale = max(1.0, float(np.abs(stance.positions).max()))
            check_certificate(stance, com, eq["forces"], tol=1e-6 * max(1.0, 1.0 / scale))
    return statuses
