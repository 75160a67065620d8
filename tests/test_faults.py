"""Load and faults on live servers (``stance-region serve``, 2 workers, 127.0.0.1 only).

A flood gets 503 with Retry-After while /healthz answers; an over-size body gets 413 under
load as when idle; a SIGKILLed worker costs its request and is replaced; SIGTERM lets the
requests in flight finish; /metrics counts every worker. Every loop here is bounded.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.live import LiveServer, cpu_seconds
from tests.test_service import strip_seconds

pytestmark = pytest.mark.e2e

ROOT = Path(__file__).resolve().parents[1]
PAPER = json.loads((ROOT / "examples" / "paper_stance.json").read_text())
UNEVEN6 = json.loads((ROOT / "examples" / "uneven6.json").read_text())
SLOW = {**UNEVEN6, "tolerance": 1e-300, "method": "socp"}  # 4000 solves: about a second


def miss(i: int, method: str = "socp") -> dict[str, Any]:
    """A request that is a cache miss (its own tolerance): a few ms by the SOCP method, tens of ms by both."""
    return {**PAPER, "method": method, "tolerance": 1e-4 * (1 + i * 1e-6)}


async def _post_many(url: str, bodies: list[bytes], concurrency: int, timeout: float = 60.0) -> list[Any]:
    """POST every body with ``concurrency`` clients at once; a transport error is returned, not raised."""
    # idle connections expire before the server's 5 s keep-alive timeout, so none is reused as it closes
    limits = httpx.Limits(max_connections=concurrency, max_keepalive_connections=concurrency, keepalive_expiry=1.0)
    sem = asyncio.Semaphore(concurrency)
    async with httpx.AsyncClient(base_url=url, timeout=timeout, limits=limits) as c:

        async def one(body: bytes) -> Any:
            async with sem:
                try:
                    return await c.post("/v1/regions", content=body, headers={"content-type": "application/json"})
                except httpx.TransportError as exc:
                    return exc

        return await asyncio.gather(*(one(b) for b in bodies))


def _health_poller(url: str, stop: threading.Event, out: list[Any]) -> None:
    with httpx.Client(base_url=url, timeout=10) as c:
        while not stop.is_set():
            try:
                out.append(c.get("/healthz").status_code)
            except httpx.TransportError as exc:
                out.append(exc)
            stop.wait(0.05)


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory) -> Any:
    metrics = tmp_path_factory.mktemp("metrics")
    (metrics / "counter_1.db").write_bytes(b"a previous run's file")  # must be removed at start
    # a long deadline: the slow requests of the fault tests must finish, not 504, on a busy machine
    with LiveServer(workers=2, metrics_dir=metrics, env={"STANCE_REGION_DEADLINE_SECONDS": "30"}) as server:
        server.metrics_dir = metrics  # type: ignore[attr-defined]
        yield server


def test_metrics_count_every_worker(pair):
    assert not (pair.metrics_dir / "counter_1.db").exists()
    before = _regions_2xx(httpx.get(pair.url + "/metrics").text)
    n = 40
    for _ in range(n):  # a new connection each: the kernel spreads them over both workers
        r = httpx.post(pair.url + "/v1/regions", json=PAPER, headers={"connection": "close"})
        assert r.status_code == 200
    text = httpx.get(pair.url + "/metrics").text
    assert _regions_2xx(text) - before == n
    pids = {p.stem.rsplit("_", 1)[1] for p in pair.metrics_dir.glob("counter_*.db")}
    assert len(pids) >= 2, pids  # both workers wrote counters


def wait_in_flight(url: str, n: int, timeout: float = 30.0) -> None:
    """Until the server's computations in flight (summed over the workers) reach ``n``."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        text = httpx.get(url + "/metrics", timeout=10).text
        values = [float(ln.split()[1]) for ln in text.splitlines() if ln.startswith("stance_region_in_flight ")]
        if values and values[0] >= n:
            return
        time.sleep(0.05)
    raise AssertionError(f"fewer than {n} computations in flight after {timeout} s")


def _regions_2xx(text: str) -> float:
    key = 'http_requests_total{handler="/v1/regions",method="POST",status="2xx"}'
    return sum(float(ln.split()[-1]) for ln in text.splitlines() if ln.startswith(key))


def test_flood_gets_quick_503_and_health_answers(pair):
    stop = threading.Event()
    health: list[Any] = []
    poller = threading.Thread(target=_health_poller, args=(pair.url, stop, health))
    poller.start()
    try:
        # method both (tens of ms each), so that even a fast machine has more in flight than it may hold
        bodies = [json.dumps(miss(10_000 + i, "both")).encode() for i in range(300)]
        results = asyncio.run(_post_many(pair.url, bodies, concurrency=200))
    finally:
        stop.set()
        poller.join()
    statuses = [r.status_code if isinstance(r, httpx.Response) else type(r).__name__ for r in results]
    assert set(statuses) <= {200, 503, 504}, sorted(set(map(str, statuses)))
    shed = [r for r in results if isinstance(r, httpx.Response) and r.status_code == 503]
    assert shed, "a flood of 200 concurrent clients was never refused"
    for r in shed:
        assert r.headers["retry-after"] == "1" and r.headers["content-type"] == "application/problem+json"
    assert statuses.count(200) > 0
    assert health and all(h == 200 for h in health), health  # the event loop answered throughout


def test_oversize_body_gets_413_under_load(pair):
    big = json.dumps({**PAPER, "pad": "x" * 1_300_000}).encode()  # 1.3 MB, over the 1 MiB limit
    bodies = []
    for i in range(96):
        bodies.append(big if i % 8 == 0 else json.dumps(miss(20_000 + i)).encode())
    results = asyncio.run(_post_many(pair.url, bodies, concurrency=32))
    for body, r in zip(bodies, results, strict=True):
        assert isinstance(r, httpx.Response), f"transport error instead of an answer: {r!r}"
        if body is big:
            assert r.status_code == 413 and r.headers["content-type"] == "application/problem+json", r.text[:300]
        else:
            assert r.status_code in (200, 503), r.text[:300]

    def chunks():  # streamed, no Content-Length
        yield b'{"contacts": ['
        for _ in range(1400):
            yield b" " * 1024
        yield b"]}"

    r = httpx.post(pair.url + "/v1/regions", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413


def test_killed_worker_costs_its_request_and_is_replaced(pair):
    server = pair
    workers = server.workers()
    assert len(workers) == 2
    result: dict[str, Any] = {}

    def slow() -> None:
        try:
            result["r"] = httpx.post(server.url + "/v1/regions", json=SLOW, timeout=60)
        except httpx.TransportError as exc:
            result["r"] = exc

    cpu0 = {p: cpu_seconds(p) for p in workers}
    th = threading.Thread(target=slow)
    th.start()
    wait_in_flight(server.url, 1)
    end = time.monotonic() + 20
    while time.monotonic() < end:  # the worker computing is the one whose CPU time runs
        busy = max(workers, key=lambda p: cpu_seconds(p) - cpu0[p])
        if cpu_seconds(busy) - cpu0[busy] > 0.15:
            break
        time.sleep(0.05)
    assert th.is_alive(), "the slow request ended before the kill"
    os.kill(busy, signal.SIGKILL)
    th.join(60)
    assert isinstance(result["r"], httpx.TransportError), result["r"]  # that request is lost, not hung
    with httpx.Client(base_url=server.url, timeout=30) as c:  # the other worker keeps serving meanwhile
        for _ in range(10):
            assert c.post("/v1/regions", json=PAPER, headers={"connection": "close"}).status_code == 200
    end = time.monotonic() + 60
    while time.monotonic() < end and (busy in server.workers() or len(server.workers()) < 2):
        time.sleep(0.2)
    now = server.workers()
    assert busy not in now and len(now) == 2, (workers, now)  # replaced by uvicorn's supervisor
    server.wait_ready()
    r = httpx.post(server.url + "/v1/regions", json=PAPER)
    assert r.status_code == 200 and strip_seconds(r.json())["status"] == "bounded"


def test_sigterm_lets_requests_in_flight_finish(pair):
    """The last test of the module: it stops the shared server."""
    server = pair
    results: list[Any] = []

    def slow() -> None:
        try:
            results.append(httpx.post(server.url + "/v1/regions", json=SLOW, timeout=60))
        except httpx.TransportError as exc:
            results.append(exc)

    threads = [threading.Thread(target=slow) for _ in range(2)]
    for th in threads:
        th.start()
    wait_in_flight(server.url, 2)  # both are being computed
    server.proc.send_signal(signal.SIGTERM)
    for th in threads:
        th.join(60)
    rc = server.proc.wait(60)
    assert [getattr(r, "status_code", r) for r in results] == [200, 200]
    assert all(r.json()["socp"]["solves"] > 1000 for r in results)  # they really were long computations
    assert rc == 0, server.output()[-2000:]
