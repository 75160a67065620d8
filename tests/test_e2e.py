"""End to end: real uvicorn servers on 127.0.0.1, driven over HTTP with httpx."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any

import httpx
import numpy as np
import pytest

from tests.test_service import check_forces

pytestmark = pytest.mark.e2e


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Server:
    def __init__(self, env: dict[str, str]) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "uvicorn", "app.main:create_app", "--factory",
             "--host", "127.0.0.1", "--port", str(self.port), "--log-level", "warning"],
            env={**os.environ, **env},
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
        )

    def wait(self, timeout: float = 30.0) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited: {self.proc.stdout.read().decode() if self.proc.stdout else ''}")
            try:
                if httpx.get(self.url + "/readyz", timeout=1).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.05)
        raise RuntimeError("server did not become ready")

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()


@pytest.fixture(scope="module")
def servers() -> Iterator[dict[str, Server]]:
    started = {
        "default": Server({}),
        "strict": Server({"STANCE_REGION_DEADLINE_SECONDS": "0.001"}),
    }
    try:
        for s in started.values():
            s.wait()
        yield started
    finally:
        for s in started.values():
            s.stop()


@pytest.fixture(scope="module")
def http(servers: dict[str, Server]) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=servers["default"].url, timeout=30) as c:
        yield c


def problem(r: httpx.Response, status: int, pointer: str | None = None) -> dict[str, Any]:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    assert {"type", "title", "status", "detail", "instance"} <= set(body) and body["status"] == status
    if pointer is not None:
        assert pointer in [e["pointer"] for e in body["errors"]]
    return body


def test_paper_region_over_http(http, paper_stance):
    r = http.post("/v1/regions", json=paper_stance)
    assert r.status_code == 200
    body = r.json()
    assert body["status"] == "bounded" and body["dimension"] == 2
    socp = body["socp"]
    assert socp["converged"] and 0 < socp["hausdorff_bound"] <= socp["tolerance"]
    assert len(socp["polygon"]) >= 10 and socp["area"] > 0
    # the region lies inside the support triangle
    assert all(-1e-9 <= y <= 0.1429 for _, y in socp["polygon"])


def test_batch_over_http(http, paper_stance):
    bad = json.loads(json.dumps(paper_stance))
    bad["contacts"][1]["mu"] = -1
    r = http.post("/v1/regions/batch", json={"stances": [paper_stance, bad, paper_stance]})
    assert r.status_code == 200
    res = r.json()["results"]
    assert [x["status"] for x in res] == ["bounded", 422, "bounded"]
    assert res[1]["errors"][0]["pointer"] == "/stances/1/contacts/1/mu"


def test_equilibrium_over_http(http, paper_stance):
    region = http.post("/v1/regions", json={**paper_stance, "method": "socp"}).json()["socp"]
    inside = np.mean(region["polygon"], axis=0).tolist()
    e = http.post("/v1/equilibrium", json={**paper_stance, "com": inside}).json()
    assert e["holds"] and e["margin"] > e["margin_bound"]
    check_forces(paper_stance, inside, e["forces"])
    e = http.post("/v1/equilibrium", json={**paper_stance, "com": [0.2, 0.2]}).json()
    assert not e["holds"] and e["margin"] < -e["margin_bound"]
    vertex = region["vertices"][len(region["vertices"]) // 2]["point"]
    e = http.post("/v1/equilibrium", json={**paper_stance, "com": vertex}).json()
    assert abs(e["margin"]) <= e["margin_bound"] + 1e-9  # on the boundary: either answer, both consistent
    if e["holds"]:
        check_forces(paper_stance, vertex, e["forces"], tol=1e-5)


def test_error_statuses_over_http(http, paper_stance):
    def raw(text: str) -> httpx.Response:
        return http.post("/v1/regions", content=text, headers={"content-type": "application/json"})

    problem(raw('{"contacts": [{"position": [0, 0, 0], "normal": [0, 0, NaN]}]}'), 422, "/contacts/0/normal/2")
    zero = json.loads(json.dumps(paper_stance))
    zero["contacts"][2]["normal"] = [0, 0, 0]
    problem(http.post("/v1/regions", json=zero), 422, "/contacts/2/normal")
    problem(http.post("/v1/regions", json={**paper_stance, "mu": -0.5}), 422, "/mu")
    many = {"contacts": [{"position": [i * 0.01, 0, 0], "normal": [0, 0, 1]} for i in range(65)]}
    problem(http.post("/v1/regions", json=many), 422, "/contacts")
    problem(http.post("/v1/regions", json={**paper_stance, "weight": 1e300}), 422, "/weight")
    problem(raw('{"contacts": [}'), 400)
    problem(raw(json.dumps({**paper_stance, "pad": "y" * (1 << 20)})), 413)


def test_healthz_answers_while_a_slow_solve_runs(http, paper_stance):
    result: dict[str, Any] = {}

    def slow() -> None:
        t0 = time.perf_counter()
        result["r"] = http.post("/v1/regions", json={**paper_stance, "tolerance": 1e-9, "method": "socp"})
        result["t"] = time.perf_counter() - t0

    th = threading.Thread(target=slow)
    th.start()
    time.sleep(0.1)
    t0 = time.perf_counter()
    assert http.get("/healthz").status_code == 200
    health = time.perf_counter() - t0
    th.join()
    # ~0.5 s of solves (capped at the solve limit); on a loaded machine it may hit the 2 s deadline
    assert result["r"].status_code in (200, 504), result["r"].text
    if result["r"].status_code == 200:
        assert result["r"].json()["socp"]["solves"] > 200  # it really was a long computation
    assert health < result["t"] / 2, (health, result["t"])


def test_deadline_504(servers, paper_stance):
    """Past its deadline: 504, and the server answers at once (503 under a flood: tests/test_faults.py)."""
    with httpx.Client(base_url=servers["strict"].url, timeout=30) as c:
        slow = {**paper_stance, "tolerance": 1e-9, "method": "socp"}  # ~0.5 s of solves, deadline 1 ms
        body = problem(c.post("/v1/regions", json=slow), 504)
        assert "deadline" in body["detail"]
        assert c.get("/healthz").status_code == 200


def test_metrics_over_http(http):
    text = http.get("/metrics").text
    assert "stance_region_solves_total" in text and "http_requests_total" in text
