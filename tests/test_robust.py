"""Hostile options and input limits: the library validates its options, the service its limits (issue 9).

In-process (FastAPI TestClient) and pure-library tests; the live-server load and fault tests
are in tests/test_faults.py.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import solver
from app.cache import RegionCache, RegionEntry
from app.main import create_app
from app.middleware import json_depth
from app.service import RegionService
from app.settings import Settings
from solver.errors import StanceError, StanceRegionError
from solver.options import DETAILS, MAX_DIRECTIONS, METHODS, MIN_DIRECTIONS, check_options
from tests.contract import check_response, check_vertices, validate_region
from tests.test_service import assert_problem

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from fastapi.testclient import TestClient

ROOT = Path(__file__).resolve().parents[1]
UNEVEN6 = json.loads((ROOT / "examples" / "uneven6.json").read_text())


@pytest.fixture(scope="module")
def client() -> Any:
    """The service with default settings but a long deadline: these tests check answers, not a busy machine's 504."""
    with TestClient(create_app(Settings(deadline_seconds=60.0))) as c:
        yield c


# ------------------------------------------------------------------ the library's option limits
BAD_OPTIONS = [
    ({"tolerance": 0.0}, "/tolerance"),
    ({"tolerance": -1e-3}, "/tolerance"),
    ({"tolerance": float("nan")}, "/tolerance"),
    ({"tolerance": float("inf")}, "/tolerance"),
    ({"tolerance": 10**400}, "/tolerance"),
    ({"tolerance": "1e-3"}, "/tolerance"),
    ({"tolerance": True}, "/tolerance"),
    ({"directions": MIN_DIRECTIONS - 1}, "/directions"),
    ({"directions": MAX_DIRECTIONS + 1}, "/directions"),
    ({"directions": 10**9}, "/directions"),
    ({"directions": 10**5000}, "/directions"),
    ({"directions": 8.0}, "/directions"),
    ({"directions": True}, "/directions"),
    ({"directions": "8"}, "/directions"),
    ({"method": "magic"}, "/method"),
    ({"method": ["socp"]}, "/method"),
    ({"detail": "everything"}, "/detail"),
    ({"mu_band": 1.0}, "/mu_band"),
    ({"mu_band": -0.1}, "/mu_band"),
    ({"mu_band": float("nan")}, "/mu_band"),
]


@pytest.mark.parametrize(("options", "field"), BAD_OPTIONS)
def test_check_options_names_the_field(options, field):
    with pytest.raises(StanceError) as info:
        check_options(**options)
    assert info.value.field == field
    assert len(str(info.value)) < 200  # a huge integer is described, not printed in full


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"tolerance": 1e-300, "directions": MIN_DIRECTIONS, "method": "socp", "detail": "summary", "mu_band": 0.0},
        {"tolerance": 1e3, "directions": MAX_DIRECTIONS, "method": "both", "detail": "full", "mu_band": 0.999},
        {"tolerance": 1, "directions": np.int64(64), "method": "analytic"},
        {"tolerance": np.float32(1e-4)},
    ],
)
def test_check_options_accepts_the_limits(options):
    check_options(**options)


def test_schemas_use_the_library_limits():
    from app.schemas import StanceRequest

    props = StanceRequest.model_json_schema()["properties"]
    directions = props["directions"]["anyOf"][0]
    assert (directions["minimum"], directions["maximum"]) == (MIN_DIRECTIONS, MAX_DIRECTIONS)
    assert tuple(props["method"]["enum"]) == METHODS
    assert tuple(props["detail"]["enum"]) == DETAILS and props["detail"]["default"] == "full"


LIBRARY_BAD = [
    ({"directions": 2}, "/directions"),
    ({"directions": 4001}, "/directions"),
    ({"directions": 2.5}, "/directions"),
    ({"tolerance": float("nan")}, "/tolerance"),
    ({"tolerance": float("inf")}, "/tolerance"),
    ({"tolerance": -1.0}, "/tolerance"),
    ({"method": "magic"}, "/method"),
]


@pytest.mark.parametrize(("options", "field"), LIBRARY_BAD)
def test_compute_region_refuses_bad_options(paper_stance, options, field):
    with pytest.raises(StanceError) as info:
        solver.compute_region(paper_stance, **options)
    assert info.value.field == field


def test_compute_region_refuses_a_billion_directions_without_allocating(tmp_path):
    """directions=10**9 must be a StanceError before any allocation: run with 1.5 GB of address space."""
    script = tmp_path / "huge.py"
    script.write_text(
        "import json, resource, sys\n"
        "resource.setrlimit(resource.RLIMIT_AS, (1536 << 20, 1536 << 20))\n"
        "import solver\n"
        f"st = json.loads({json.dumps(json.dumps(UNEVEN6))})\n"
        "for n in (10**9, 10**18):\n"
        "    try:\n"
        "        solver.compute_region(st, directions=n)\n"
        "    except solver.StanceError as exc:\n"
        "        assert exc.field == '/directions', exc.field\n"
        "    else:\n"
        "        sys.exit('no error')\n"
        "print('ok')\n"
    )
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-2000:]


@pytest.mark.parametrize(("stance", "tolerance"), [("uneven6", 1e-9), ("uneven6", 1e-300), ("paper", 1e-12)])
def test_tiny_tolerances_are_answered_not_crashed(paper_stance, stance, tolerance):
    """Below what can be certified: a region (possibly converged false), never an exception."""
    data = UNEVEN6 if stance == "uneven6" else paper_stance
    region = solver.compute_region(data, tolerance=tolerance, method="both")
    d = region.to_dict()
    validate_region(d)
    socp = d["socp"]
    assert socp["hausdorff_bound"] > 0
    if socp["converged"]:  # a certificate claimed at this tolerance must hold
        assert socp["hausdorff_bound"] <= tolerance
    assert check_vertices(solver.Stance.from_dict(data), d) > 0


# ------------------------------------------------------------------ the service's limits (in process)
@pytest.fixture(scope="module")
def small() -> Any:
    settings = Settings(warm=False, max_contacts=4, max_directions=100, max_json_depth=8, deadline_seconds=30.0)
    with TestClient(create_app(settings)) as c:
        yield c


def test_tiny_tolerances_over_http_are_never_5xx():
    # a long deadline: the answer (not a 504) is what is checked, on however busy a machine
    with TestClient(create_app(Settings(warm=False, deadline_seconds=120.0))) as patient:
        for tolerance in (1e-9, 1e-12, 1e-300):
            _tiny_over_http(patient, tolerance)


def _tiny_over_http(client: Any, tolerance: float) -> None:
    r = client.post("/v1/regions", json={**UNEVEN6, "tolerance": tolerance})
    assert r.status_code < 500, r.text[:500]
    data = check_response("/v1/regions", "post", r.status_code, r.headers["content-type"], r.content)
    if r.status_code == 200:
        assert data["socp"]["hausdorff_bound"] > 0
        check_vertices(solver.Stance.from_dict(UNEVEN6), data)


def test_settings_cap_contacts_directions_and_depth(small, paper_stance):
    five = {"contacts": [{"position": [i, i * i % 3, 0], "normal": [0, 0, 1]} for i in range(5)]}
    assert_problem(small.post("/v1/regions", json=five), 422, "/contacts")
    assert_problem(small.post("/v1/regions", json={**paper_stance, "directions": 101}), 422, "/directions")
    assert small.post("/v1/regions", json={**paper_stance, "directions": 100, "method": "socp"}).status_code == 200
    r = small.post("/v1/regions/batch", json={"stances": [paper_stance, five]})
    assert r.status_code == 200
    results = r.json()["results"]
    assert results[0]["status"] == "bounded" and results[1]["errors"][0]["pointer"] == "/stances/1/contacts"
    assert_problem(small.post("/v1/equilibrium", json={**five, "com": [0, 0]}), 422, "/contacts")
    deep = '{"contacts": [{"position": [0, 0, 0], "normal": [0, 0, 1], "mu": ' + "[" * 9 + "]" * 9 + "}]}"
    body = assert_problem(small.post("/v1/regions", content=deep, headers={"content-type": "application/json"}), 400)
    assert "nests 12 levels" in body["detail"]


def test_a_depth_bomb_is_refused_before_parsing(client):
    bomb = b"[" * 500_000 + b"]" * 500_000  # 1 MB, nested half a million deep
    r = client.post("/v1/regions", content=bomb, headers={"content-type": "application/json"})
    assert_problem(r, 400)
    assert json_depth(bomb) == 500_000


@pytest.mark.parametrize(
    ("text", "depth"),
    [(b"[]", 1), (b'{"a": "[[[[", "b": [{}]}', 3), (rb'["\"[[", "\\", [[]]]', 3), (rb'"\\\"[[["', 0), (b"", 0)],
)
def test_json_depth_ignores_brackets_in_strings(text, depth):
    assert json_depth(text) == depth


def test_nothing_in_a_request_is_evaluated(client, paper_stance):
    """Strings where numbers go, Python-looking names and paths are data to refuse, never code to run."""
    for evil in ("__import__('os').system('true')", "os.system", "1e3", "lambda: 1"):
        assert_problem(client.post("/v1/regions", json={**paper_stance, "mu": evil}), 422, "/mu")
        assert_problem(client.post("/v1/regions", json={**paper_stance, "method": evil}), 422, "/method")
    assert_problem(client.post("/v1/regions", json={**paper_stance, "__class__": "x"}), 422, "/__class__")
    r = client.post("/v1/regions/batch", json={"stances": [{"contacts": "__import__('os')"}]})
    assert r.status_code == 200 and r.json()["results"][0]["status"] == 422


# ------------------------------------------------------------------ detail: full | summary
def test_summary_detail_is_small_and_cached_apart(client, paper_stance):
    full = client.post("/v1/regions", json={**paper_stance, "method": "socp", "tolerance": 7e-5})
    summary = client.post("/v1/regions", json={**paper_stance, "method": "socp", "tolerance": 7e-5, "detail": "summary"})
    again = client.post("/v1/regions", json={**paper_stance, "method": "socp", "tolerance": 7e-5, "detail": "summary"})
    assert (full.headers["x-cache"], summary.headers["x-cache"], again.headers["x-cache"]) == ("miss", "miss", "hit")
    for r in (full, summary):
        check_response("/v1/regions", "post", 200, r.headers["content-type"], r.content)
    f, s = full.json(), summary.json()
    assert s["socp"]["polygon"] == f["socp"]["polygon"] and s["socp"]["hausdorff_bound"] == f["socp"]["hausdorff_bound"]
    assert_problem(client.post("/v1/regions", json={**paper_stance, "detail": "all"}), 422, "/detail")
    assert "vertices" not in s["socp"] and len(summary.content) <= 6000 < len(full.content)
    assert s["socp"]["boundary"] and s["socp"]["halfplanes"]


# ------------------------------------------------------------------ cache bounded by bytes
def _entry(nbytes: int) -> RegionEntry:
    return RegionEntry(b"x" * nbytes, "bounded", {"polygon": []})


def test_cache_is_bounded_by_bytes_and_entries():
    cache = RegionCache(size=100, max_bytes=10_000)
    for i in range(50):
        cache.put(i, _entry(1000))
    assert cache.nbytes <= 10_000 and len(cache) == cache.nbytes // _entry(1000).nbytes
    assert cache.get(49) is not None and cache.get(0) is None  # the oldest went first
    cache.put("huge", _entry(20_000))  # larger than the whole budget: not kept, nothing evicted for it
    assert cache.get("huge") is None and cache.get(49) is not None
    few = RegionCache(size=3, max_bytes=10**9)
    for i in range(5):
        few.put(i, _entry(10))
    assert len(few) == 3 and few.get(1) is None


def test_region_cache_holds_only_bytes(client, paper_stance):
    service: RegionService = client.app.state.service
    client.post("/v1/regions", json={**paper_stance, "tolerance": 8e-5})
    entry = next(iter(service.cache._d.values()))[0]
    assert isinstance(entry.body, bytes) and "vertices" not in entry.socp
    assert entry.region == json.loads(entry.body)


# ------------------------------------------------------------------ admission: shed only what would miss its deadline
def _service(**kw: Any) -> RegionService:
    from prometheus_client import CollectorRegistry

    return RegionService(Settings(warm=False, **kw), CollectorRegistry())


def test_admission_sheds_only_what_would_miss_the_deadline():
    s = _service(threads=2, max_in_flight=64, deadline_seconds=2.0)
    s.recent_seconds = 0.030  # 30 ms a region: 16 queued is 0.27 s of work, far inside 2 s
    for _ in range(16):
        assert s._admit(2.0, 1) is None
    s.recent_seconds = 0.300  # 300 ms a region: 16 ahead on 2 threads is 2.4 s > 2 s
    assert s._admit(2.0, 1) == "overloaded"
    s.recent_seconds = 10.0  # even a very slow recent past never refuses a request that would start at once
    idle = _service(threads=2)
    idle.recent_seconds = 10.0
    assert idle._admit(2.0, 1) is None and idle._admit(2.0, 1) is None
    assert idle._admit(2.0, 1) == "overloaded"
    slow_loop = _service(threads=2)  # fast computations, but one finishes only every 200 ms (a busy machine)
    slow_loop.recent_seconds, slow_loop.unit_interval = 0.001, 0.2
    assert [slow_loop._admit(2.0, 1) for _ in range(11)][-2:] == [None, "overloaded"]  # 10 ahead: 2.2 s
    capped = _service(threads=2, max_in_flight=3)
    capped.recent_seconds = 1e-6
    assert [capped._admit(2.0, 1) for _ in range(4)] == [None, None, None, "saturated"]


def test_a_batch_counts_as_its_regions():
    s = _service(threads=2)
    s.recent_seconds = 0.05
    assert s._admit(60.0, 1000) is None  # 50 s of work within the batch deadline of 60 s
    assert s._admit(60.0, 1000) is None  # two batches run side by side on 2 threads
    assert s._admit(60.0, 1000) == "overloaded"  # a third would wait 50 s and then take 50 s


def test_deadline_504_stops_the_computation(paper_stance):
    """Past its deadline a request gets 504 and its computation is told to stop (cancel flag)."""
    app = create_app(Settings(warm=False, deadline_seconds=0.05))
    service: RegionService = app.state.service
    seen: list[threading.Event] = []
    done = threading.Event()
    real = service.region_entry

    def spy(request: Any, method: Any = None, stance: Any = None, cancel: Any = None, detail: Any = None) -> Any:
        seen.append(cancel)
        try:
            return real(request, method, stance, cancel, detail)
        finally:
            done.set()

    service.region_entry = spy  # type: ignore[method-assign]
    slow = {**UNEVEN6, "tolerance": 1e-300, "method": "socp"}  # 4000 solves, ~1 s: far past 50 ms
    with TestClient(app) as c:
        assert_problem(c.post("/v1/regions", json=slow), 504)
        assert done.wait(60)
        assert seen and seen[0] is not None and seen[0].is_set()  # the flag was raised at the deadline
        assert c.get("/healthz").status_code == 200
        text = c.get("/metrics").text
        assert "stance_region_cancelled_total 1.0" in text, [ln for ln in text.splitlines() if "cancel" in ln]
        assert service.in_flight == 0


def test_cancelled_is_a_library_error():
    assert issubclass(solver.errors.Cancelled, StanceRegionError)
