"""The HTTP service in-process (FastAPI TestClient): responses, errors, equilibrium, limits."""

from __future__ import annotations

import json
import sys
import warnings
from typing import Any

import numpy as np
import pytest

from app.main import create_app
from app.schemas import BatchResponse, EquilibriumRequest, EquilibriumResponse, Problem, RegionResponse, StanceRequest
from app.service import INLINE_CONTACTS
from app.settings import Settings
from solver.region import compute_region
from solver.stance import Stance

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from fastapi.testclient import TestClient

WALLS = {  # four vertical walls, mu 1.5: the body can be held anywhere above: unbounded
    "contacts": [
        {"position": [0, 0, 0], "normal": [1, 0, 0]},
        {"position": [1, 0, 0], "normal": [-1, 0, 0]},
        {"position": [0.5, 1, 0], "normal": [0, -1, 0]},
        {"position": [0.5, -1, 0], "normal": [0, 1, 0]},
    ],
    "mu": 1.5,
    "method": "socp",
}
EMPTY = {"contacts": [{"position": [0, 0, 0], "normal": [1, 0, 0]}], "mu": 0.0}


def strip_seconds(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: strip_seconds(v) for k, v in d.items() if k != "seconds"}
    if isinstance(d, list):
        return [strip_seconds(v) for v in d]
    return d


def assert_problem(r: Any, status: int, pointer: str | None = None) -> dict[str, Any]:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    Problem.model_validate(body)
    assert body["status"] == status
    assert body["detail"]
    if pointer is not None:
        assert pointer in [e["pointer"] for e in body["errors"]], body
    return body


def raw(client: Any, text: str, path: str = "/v1/regions") -> Any:
    return client.post(path, content=text.encode(), headers={"content-type": "application/json"})


@pytest.fixture(scope="module")
def client() -> Any:
    """The service with default settings but a long deadline: these tests check answers, not a busy machine's 504."""
    with TestClient(create_app(Settings(deadline_seconds=60.0))) as c:
        yield c


# ------------------------------------------------------------------ regions
def test_paper_region_matches_the_library(client, paper_stance):
    r = client.post("/v1/regions", json={**paper_stance, "method": "socp", "tolerance": 2e-5})
    assert r.status_code == 200
    assert r.headers["content-type"] == "application/json"
    body = r.json()
    RegionResponse.model_validate(body)  # the documented schema describes the real output
    assert body["status"] == "bounded" and body["dimension"] == 2
    lib = compute_region(paper_stance, tolerance=2e-5, method="socp").to_dict()
    assert strip_seconds(body) == strip_seconds(lib)


def test_default_method_and_cache(client, paper_stance):
    a = client.post("/v1/regions", json={**paper_stance, "tolerance": 3e-5})
    b = client.post("/v1/regions", json={**paper_stance, "tolerance": 3e-5})
    assert (a.headers["x-cache"], b.headers["x-cache"]) == ("miss", "hit")
    assert a.content == b.content
    RegionResponse.model_validate(a.json())
    # the cache key is the normalised stance: scaling a normal gives the same entry
    scaled = json.loads(json.dumps(paper_stance))
    scaled["contacts"][0]["normal"] = [0.0, 0.0, 2.0]
    c = client.post("/v1/regions", json={**scaled, "tolerance": 3e-5})
    assert c.headers["x-cache"] == "hit"


def test_unbounded_and_empty_regions(client):
    r = client.post("/v1/regions", json=WALLS)
    assert r.status_code == 200 and r.json()["status"] == "unbounded"
    RegionResponse.model_validate(r.json())
    r = client.post("/v1/regions", json=EMPTY)
    assert r.status_code == 200 and r.json()["status"] == "empty"
    RegionResponse.model_validate(r.json())


def test_an_unbounded_region_that_misses_its_clip_box_is_answered(monkeypatch):
    # No polygon to measure a margin from: a null margin and a note, not a 500 (signed_margin raised).
    import solver.refine as refine
    from tests.stances import FAR_WALLS, missing_box_solver

    monkeypatch.setattr(refine, "SupportSolver", missing_box_solver())  # the box never meets R~
    with TestClient(create_app(Settings(warm=False, deadline_seconds=60.0))) as c:
        r = c.post("/v1/regions", json={**FAR_WALLS, "method": "socp"})
        assert r.status_code == 200
        body = RegionResponse.model_validate(r.json())
        assert body.status == "unbounded" and body.dimension is None and r.json()["socp"]["polygon"] == []
        e = c.post("/v1/equilibrium", json={**FAR_WALLS, "com": [0.0, 0.0]})
        assert e.status_code == 200
        eq = EquilibriumResponse.model_validate(e.json())
        assert eq.margin is None and "clip box" in (eq.margin_note or "") and eq.holds is False


def test_svg_by_content_negotiation(client, paper_stance):
    pytest.importorskip("solver.plot")
    r = client.post("/v1/regions", json=paper_stance, headers={"accept": "image/svg+xml"})
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("image/svg+xml")
    assert "<svg" in r.text
    r = client.post("/v1/regions", json=paper_stance, headers={"accept": "image/svg+xml;q=0.1, application/json"})
    assert r.headers["content-type"] == "application/json"


def test_svg_without_plot_extra_is_406(paper_stance, monkeypatch):
    monkeypatch.setitem(sys.modules, "solver.plot", None)  # import raises ImportError
    with TestClient(create_app(Settings(warm=False))) as c:
        r = c.post("/v1/regions", json=paper_stance, headers={"accept": "image/svg+xml"})
    body = assert_problem(r, 406)
    assert "plot extra" in body["detail"]


def test_unacceptable_accept_is_406(client, paper_stance):
    assert_problem(client.post("/v1/regions", json=paper_stance, headers={"accept": "text/html"}), 406)


# ------------------------------------------------------------------ errors
@pytest.mark.parametrize(
    ("text", "pointer"),
    [
        ('{"contacts": [{"position": [NaN, 0, 0], "normal": [0, 0, 1]}]}', "/contacts/0/position/0"),
        ('{"contacts": [{"position": [0, 0, 0], "normal": [0, 0, Infinity]}]}', "/contacts/0/normal/2"),
        ('{"contacts": [{"position": [0, 0, 0], "normal": [0, 0, 1]}], "weight": NaN}', "/weight"),
    ],
)
def test_non_finite_numbers_are_422(client, text, pointer):
    assert_problem(raw(client, text), 422, pointer)


def test_invalid_stances_are_422_with_pointers(client, paper_stance):
    def post(d: dict[str, Any]) -> Any:
        return client.post("/v1/regions", json=d)

    zero = json.loads(json.dumps(paper_stance))
    zero["contacts"][1]["normal"] = [0.0, 0.0, 0.0]
    body = assert_problem(post(zero), 422, "/contacts/1/normal")  # from the core's StanceError
    assert "zero" in body["detail"]
    neg = json.loads(json.dumps(paper_stance))
    neg["contacts"][2]["mu"] = -0.1
    assert_problem(post(neg), 422, "/contacts/2/mu")
    assert_problem(post({**paper_stance, "mu": -1}), 422, "/mu")
    many = {"contacts": [{"position": [i, 0, 0], "normal": [0, 0, 1]} for i in range(65)]}
    assert_problem(post(many), 422, "/contacts")
    assert_problem(post({**paper_stance, "weight": 1e12}), 422, "/weight")
    assert_problem(post({**paper_stance, "weight": 0}), 422, "/weight")
    assert_problem(post({**paper_stance, "colour": "red"}), 422, "/colour")
    assert_problem(post({**paper_stance, "method": "magic"}), 422, "/method")
    assert_problem(post({**paper_stance, "tolerance": -1}), 422, "/tolerance")
    assert_problem(post({**paper_stance, "mu": "0.5"}), 422, "/mu")
    assert_problem(post({"contacts": [{"position": [0, 0], "normal": [0, 0, 1]}]}), 422, "/contacts/0/position")
    assert_problem(post({"contacts": [{"position": [2e6, 0, 0], "normal": [0, 0, 1]}]}), 422, "/contacts/0/position/0")
    assert_problem(post({"contacts": []}), 422, "/contacts")


def test_malformed_json_and_bodies(client):
    body = assert_problem(raw(client, '{"contacts": ['), 400)
    assert "JSON" in body["detail"]
    assert_problem(client.post("/v1/regions"), 400)
    assert_problem(client.post("/v1/regions", content=b"{}", headers={"content-type": "text/plain"}), 415)
    assert_problem(raw(client, "[1, 2]"), 422)


def test_body_too_large_is_413(client, paper_stance):
    big = json.dumps({**paper_stance, "pad": "x" * (1 << 20)})
    assert_problem(raw(client, big), 413)

    def chunks():  # streamed without Content-Length
        yield b'{"contacts": ['
        for _ in range(2000):
            yield b" " * 1024
        yield b"]}"

    r = client.post("/v1/regions", content=chunks(), headers={"content-type": "application/json"})
    assert_problem(r, 413)
    with TestClient(create_app(Settings(max_body_bytes=100, warm=False))) as small:
        assert_problem(small.post("/v1/regions", json=paper_stance), 413)


def test_saturated_is_503_with_retry_after(paper_stance):
    with TestClient(create_app(Settings(max_in_flight=0, retry_after_seconds=7, warm=False))) as c:
        r = c.post("/v1/regions", json=paper_stance)
        assert_problem(r, 503)
        assert r.headers["retry-after"] == "7"
        assert c.get("/healthz").status_code == 200  # health is not gated


def test_deadline_is_504(paper_stance):
    with TestClient(create_app(Settings(deadline_seconds=1e-3, warm=False))) as c:
        r = c.post("/v1/regions", json={**paper_stance, "tolerance": 1e-9})
        assert_problem(r, 504)


def test_bug_is_a_500_problem(paper_stance):
    app = create_app(Settings(warm=False))

    def boom(*args: Any) -> Any:
        raise RuntimeError("injected")

    app.state.service.region = boom
    with TestClient(app, raise_server_exceptions=False) as c:
        body = assert_problem(c.post("/v1/regions", json=paper_stance), 500)
        assert "RuntimeError" in body["detail"]


# ------------------------------------------------------------------ batch
def test_batch_keeps_order_and_isolates_bad_stances(client, paper_stance):
    bad = json.loads(json.dumps(paper_stance))
    bad["contacts"][0]["normal"] = [0, 0, 0]
    stances = [paper_stance, {"contacts": [{"position": [0, 0, 0]}]}, WALLS, bad, EMPTY]
    r = client.post("/v1/regions/batch", json={"stances": stances})
    assert r.status_code == 200
    body = r.json()
    BatchResponse.model_validate(body)
    res = body["results"]
    assert len(res) == 5
    assert res[0]["status"] == "bounded" and res[2]["status"] == "unbounded" and res[4]["status"] == "empty"
    assert res[1]["status"] == 422 and "/stances/1/contacts/0/normal" in [e["pointer"] for e in res[1]["errors"]]
    assert res[3]["status"] == 422 and res[3]["errors"][0]["pointer"] == "/stances/3/contacts/0/normal"
    single = client.post("/v1/regions", json=paper_stance).json()
    assert strip_seconds(res[0]) == strip_seconds(single)


def test_batch_limits(paper_stance):
    with TestClient(create_app(Settings(max_batch=2, warm=False))) as c:
        r = c.post("/v1/regions/batch", json={"stances": [paper_stance] * 3})
        assert_problem(r, 422, "/stances")
        assert_problem(c.post("/v1/regions/batch", json={"stances": []}), 422, "/stances")
        assert_problem(c.post("/v1/regions/batch", json={"stances": "x"}), 422, "/stances")


# ------------------------------------------------------------------ equilibrium
def check_forces(stance: dict[str, Any], com: list[float], forces: list[list[float]], tol: float = 1e-6) -> None:
    """Equilibrium and friction cones re-checked in plain numpy."""
    st = Stance.from_dict(stance)
    x, f, w = st.positions, np.asarray(forces), st.weight
    np.testing.assert_allclose(f.sum(axis=0), [0, 0, w], atol=tol * w)
    np.testing.assert_allclose(np.cross(x, f).sum(axis=0), w * np.array([com[1], -com[0], 0.0]), atol=tol * w)
    fn = np.einsum("ij,ij->i", f, st.normals)
    ft = np.linalg.norm(f - fn[:, None] * st.normals, axis=1)
    assert np.all(fn >= -tol * w)
    assert np.all(ft <= st.mu * fn + tol * w)


def test_equilibrium_inside_outside_and_vertex(client, paper_stance):
    region = client.post("/v1/regions", json={**paper_stance, "method": "socp"}).json()
    poly = np.array(region["socp"]["polygon"])
    centre = poly.mean(axis=0).tolist()
    weighted = {**paper_stance, "weight": 700.0}

    r = client.post("/v1/equilibrium", json={**weighted, "com": centre})
    assert r.status_code == 200
    e = r.json()
    EquilibriumResponse.model_validate(e)
    assert e["holds"] and e["margin"] > e["margin_bound"] > 0
    assert len(e["forces"]) == 3 and len(e["contact_states"]) == 3
    check_forces(weighted, centre, e["forces"])

    e = client.post("/v1/equilibrium", json={**paper_stance, "com": [0.3, 0.3]}).json()
    assert not e["holds"] and e["forces"] is None and e["contact_states"] is None
    assert e["margin"] < -e["margin_bound"]

    for vertex in region["socp"]["vertices"][::7]:  # support points lie on the true boundary
        e = client.post("/v1/equilibrium", json={**paper_stance, "com": vertex["point"]}).json()
        assert abs(e["margin"]) <= e["margin_bound"] + 1e-9
        if e["holds"]:
            check_forces(paper_stance, vertex["point"], e["forces"], tol=1e-5)


def test_equilibrium_agrees_with_the_margin_on_a_grid(client, paper_stance):
    region = client.post("/v1/regions", json={**paper_stance, "method": "socp"}).json()
    bound = region["socp"]["hausdorff_bound"]
    xs = np.linspace(-0.02, 0.185, 17)
    ys = np.linspace(-0.02, 0.165, 15)
    checked = inside = 0
    for x in xs:
        for y in ys:
            e = client.post("/v1/equilibrium", json={**paper_stance, "com": [float(x), float(y)]}).json()
            m = e["margin"]
            if abs(m) <= bound + 1e-7:
                continue  # too close to the boundary to decide
            checked += 1
            assert e["holds"] == (m > 0), (x, y, e)
            inside += m > 0
            if e["holds"]:
                check_forces(paper_stance, [float(x), float(y)], e["forces"])
    assert checked > 200 and inside > 20


def test_equilibrium_is_decided_by_the_region_and_agrees_with_the_solve(paper_stance):
    """Inside the polygon and far outside it the cached region answers without a solve; within its bound, one
    solve. Either way ``holds`` is the conic solve's answer (re-solved here), and the forces balance."""
    from solver.socp import SupportSolver, SupportStatus

    with TestClient(create_app(Settings(warm=False, deadline_seconds=60.0))) as c:
        service = c.app.state.service
        first = c.post("/v1/equilibrium", json={**paper_stance, "com": [0.08, 0.04]}).json()
        bound = first["margin_bound"]
        st = Stance.from_dict(paper_stance)
        check = SupportSolver(st, com=np.array([0.08, 0.04]))
        corner = c.post("/v1/regions", json={**paper_stance, "method": "socp"}).json()["socp"]["polygon"][0]
        decided0, solves0 = service.decided._value.get(), service.solves._value.get()
        band = 0
        for x in np.linspace(-0.02, 0.185, 12):
            for y in np.linspace(-0.02, 0.165, 11):
                com = [float(x), float(y)]
                e = c.post("/v1/equilibrium", json={**paper_stance, "com": com}).json()
                assert e["holds"] == (check.hold(np.array(com)).status is SupportStatus.OPTIMAL), (com, e)
                band += abs(e["margin"]) <= bound + 1e-9 * st.scale
                if e["holds"]:
                    check_forces(paper_stance, com, e["forces"])
        e = c.post("/v1/equilibrium", json={**paper_stance, "com": corner}).json()
        assert abs(e["margin"]) <= bound  # a corner: within the bound of the boundary, so solved
        decided, solved = service.decided._value.get() - decided0, service.solves._value.get() - solves0
        assert decided + solved == 12 * 11 + 1 and solved == band + 1 and decided > 100


def test_equilibrium_on_empty_and_unbounded(client):
    e = client.post("/v1/equilibrium", json={**EMPTY, "com": [0, 0]}).json()
    assert e == {**e, "holds": False, "margin": None, "region_status": "empty"}
    assert "empty" in e["margin_note"]
    e = client.post("/v1/equilibrium", json={**WALLS, "com": [0.5, 0.0]}).json()
    assert e["holds"] and e["region_status"] == "unbounded" and e["margin"] > 0
    assert "clip" in e["margin_note"]
    check_forces(WALLS, [0.5, 0.0], e["forces"])


def test_equilibrium_validation(client, paper_stance):
    assert_problem(client.post("/v1/equilibrium", json=paper_stance), 422, "/com")
    assert_problem(client.post("/v1/equilibrium", json={**paper_stance, "com": [0, 0, 0]}), 422, "/com")
    assert_problem(raw(client, json.dumps(paper_stance)[:-1] + ', "com": [NaN, 0]}', "/v1/equilibrium"), 422, "/com/0")


def test_equilibrium_on_the_event_loop_is_the_threads_answer(paper_stance):
    """With its region cached an equilibrium test runs inline, and answers exactly as the worker thread does."""
    with TestClient(create_app(Settings(warm=False, deadline_seconds=60.0))) as c:
        service = c.app.state.service
        body = {**paper_stance, "com": [0.08, 0.04], "weight": 9.0}
        req = EquilibriumRequest.model_validate(body).model_dump(exclude_none=True)
        assert service.equilibrium_cached(req) is None  # no region yet: a thread computes it
        threaded = c.post("/v1/equilibrium", json=body).json()
        assert service.equilibrium_cached(req) == threaded == c.post("/v1/equilibrium", json=body).json()
        outside = {**req, "com": [0.3, 0.3]}
        assert service.equilibrium_cached(outside) == service.equilibrium(outside)
        many = {
            "contacts": [{"position": [np.cos(a), np.sin(a), 0.0], "normal": [0, 0, 1]} for a in np.linspace(0, 6, 17)],
            "com": [0.0, 0.0],
        }
        assert len(many["contacts"]) > INLINE_CONTACTS
        assert service.equilibrium_cached(EquilibriumRequest.model_validate(many).model_dump(exclude_none=True)) is None


def test_a_cache_hit_takes_no_computation_slot(paper_stance):
    """A cached region is answered even when no computation may start (it needs none)."""
    with TestClient(create_app(Settings(max_in_flight=0, warm=False))) as c:
        assert_problem(c.post("/v1/regions", json=paper_stance), 503)
        service = c.app.state.service
        service.region_entry(StanceRequest.model_validate(paper_stance).model_dump(exclude_none=True))
        r = c.post("/v1/regions", json=paper_stance)
        assert r.status_code == 200 and r.headers["x-cache"] == "hit"
        assert strip_seconds(r.json()) == strip_seconds(compute_region(paper_stance).to_dict())


def test_stances_are_kept_per_fields(paper_stance):
    with TestClient(create_app(Settings(warm=False, cache_size=2))) as c:
        service = c.app.state.service
        a = StanceRequest.model_validate(paper_stance).model_dump(exclude_none=True)
        assert service.stance_of(a) is service.stance_of({**a, "method": "socp", "com": [0, 0]})
        other = service.stance_of({**a, "mu": 0.3})
        assert other is not service.stance_of(a) and other.mu.tolist() == [0.3] * 3
        service.stance_of({**a, "mu": 0.4})
        service.stance_of({**a, "mu": 0.5})
        assert len(service._stances) == 2  # bounded as the region cache


# ------------------------------------------------------------------ health and metrics
def test_health_ready_metrics(client, paper_stance):
    assert client.get("/healthz").json() == {"status": "ok"}
    assert client.get("/readyz").json() == {"status": "ready"}
    client.post("/v1/regions", json={**paper_stance, "tolerance": 4e-5})
    client.post("/v1/regions", json={"contacts": []})
    text = client.get("/metrics").text
    solves = [ln for ln in text.splitlines() if ln.startswith("stance_region_solves_total ")]
    assert solves and float(solves[0].split()[1]) > 0
    assert "stance_region_solver_failures_total" in text
    assert 'http_requests_total{handler="/v1/regions",method="POST",status="4xx"}' in text
    assert 'http_request_duration_seconds_bucket{handler="/v1/regions"' in text
    client.get("/nope")
    text = client.get("/metrics").text
    assert 'http_requests_total{handler="none",method="GET",status="4xx"}' in text  # unmatched paths share one label
    assert 'handler="/metrics"' not in text
    assert 'http_request_duration_highr_seconds_bucket{le="60.0"}' in text
    assert 'http_response_size_bytes_count{handler="/healthz"}' in text


def test_not_ready_before_warm_up():
    app = create_app(Settings())
    c = TestClient(app)  # no context manager: the lifespan has not run
    r = c.get("/readyz")
    assert r.status_code == 503 and r.json() == {"status": "starting"}


def test_index_page_and_unknown_paths(client):
    r = client.get("/")
    from app.routers.health import STATIC

    if (STATIC / "index.html").is_file():
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    else:
        assert_problem(r, 404)
    assert_problem(client.get("/nope"), 404)
    assert_problem(client.get("/v1/regions"), 405)


# ------------------------------------------------------------------ the JSON body route (validation from the bytes)
_BODIES = [
    ("/v1/regions", '{"contacts": [{"position": [0, 0, 0], "normal": [0, 0, 1]}], "mu": 0.5, "method": "socp"}'),
    ("/v1/regions", '{"contacts": [{"position": [NaN, 0, 0], "normal": [0, 0, 1]}]}'),
    ("/v1/regions", '{"contacts": [{"position": [0, 0, 0], "normal": [0, 0, 1]}], "directions": 12.0}'),
    ("/v1/regions", '{"contacts": [{"position": [0, 0, 0], "normal": [0, 0, 1]}], "mu": "0.5", "colour": 1}'),
    ("/v1/regions", '{"contacts": [{"position": [0, 0, 0], "normal": [0, 0, 0]}]}'),
    ("/v1/regions", "[1, 2]"),
    ("/v1/regions", '{"contacts": ['),
    ("/v1/regions", ""),
    ("/v1/equilibrium", '{"contacts": [{"position": [0, 0, 0], "normal": [0, 0, 1]}], "com": [0, 0]}'),
    ("/v1/equilibrium", '{"contacts": [{"position": [0, 0, 0], "normal": [0, 0, 1]}], "com": [0, 0], "mu_band": 0.1}'),
    ("/v1/equilibrium", '{"contacts": [{"position": [0, 0, 0], "normal": [0, 0, 1]}], "com": [0, Infinity]}'),
    ("/v1/rays", '{"stance": {"contacts": [{"position": [0, 0, 0], "normal": [0, 0, 1]}]}, "angles": [0], "step": 10}'),
    ("/v1/regions/batch", '{"stances": [{"contacts": []}]}'),
]


@pytest.mark.parametrize("content_type", ["application/json", "application/problem+json; charset=utf-8", None])
def test_json_body_route_answers_as_fastapi_does(content_type):
    """Validated from the bytes or by FastAPI (the path it takes under ``dependency_overrides``): the same answers."""
    headers = {} if content_type is None else {"content-type": content_type}
    fast_app, slow_app = create_app(Settings(warm=False)), create_app(Settings(warm=False))
    slow_app.dependency_overrides[strip_seconds] = strip_seconds  # any entry: every request takes FastAPI's path
    with TestClient(fast_app) as fast, TestClient(slow_app) as slow:
        for path, text in _BODIES:
            a, b = (c.post(path, content=text.encode(), headers=headers) for c in (fast, slow))
            assert a.status_code == b.status_code, (path, text, a.text, b.text)
            assert a.status_code < 500
            assert a.headers["content-type"] == b.headers["content-type"]
            assert strip_seconds(a.json()) == strip_seconds(b.json()), (path, text)


def test_json_body_route_skips_fastapi_parsing(client, paper_stance, monkeypatch):
    """A valid JSON body is validated by pydantic from the bytes: Starlette's ``Request.json`` is never called."""
    from starlette.requests import Request

    def refuse(self: Any) -> Any:
        raise AssertionError("parsed by FastAPI")

    monkeypatch.setattr(Request, "json", refuse)
    r = client.post("/v1/equilibrium", json={**paper_stance, "com": [0.08, 0.04]})
    assert r.status_code == 200, r.text
    EquilibriumResponse.model_validate(r.json())
