"""Benchmark of the HTTP service: `python bench/service.py [--seconds 10] [--clients 4] [--workers 2]`.

Starts uvicorn (``--workers`` processes) on a free loopback port, then drives it with
``--clients`` closed-loop client processes (one keep-alive connection each) for a fixed time
per scenario, and prints throughput, p50/p99 latency and errors, beside the in-process
``compute_region`` rate measured in the same run. Scenarios:

* ``regions (cache hit)``: the paper stance, identical every time (served from the LRU);
* ``regions (computed)``: the paper stance with mu perturbed per request, so every request
  is a cache miss and runs the full adaptive solve;
* ``equilibrium``: the paper stance at random COM positions (one conic solve each; the
  margin's region comes from the cache).

Client and server share this machine's CPUs, so the numbers are a lower bound of what the
server alone could do.
"""

from __future__ import annotations

import argparse
import http.client
import json
import multiprocessing as mp
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
PAPER = json.loads((ROOT / "examples" / "paper_stance.json").read_text())


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def client(port: int, scenario: str, seconds: float, seed: int, out: mp.Queue) -> None:
    rng = np.random.default_rng(seed)
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    headers = {"content-type": "application/json"}
    lat: list[float] = []
    errors = 0
    i = 0
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        if scenario == "regions-hit":
            path, body = "/v1/regions", PAPER
        elif scenario == "regions-miss":
            path, body = "/v1/regions", {**PAPER, "mu": 0.26 + 1e-7 * (seed * 1_000_000 + i)}
        elif scenario == "regions-miss-socp":
            path, body = "/v1/regions", {**PAPER, "mu": 0.26 + 1e-7 * (seed * 1_000_000 + i), "method": "socp"}
        else:
            path, body = "/v1/equilibrium", {**PAPER, "com": [float(rng.uniform(-0.01, 0.175)), float(rng.uniform(-0.01, 0.15))]}
        data = json.dumps(body).encode()
        t0 = time.perf_counter()
        try:
            conn.request("POST", path, data, headers)
            r = conn.getresponse()
            r.read()
            ok = r.status == 200
        except (OSError, http.client.HTTPException):
            ok = False
            conn.close()
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
        lat.append(time.perf_counter() - t0)
        errors += not ok
        i += 1
    out.put((lat, errors))


def drive(port: int, scenario: str, seconds: float, clients: int) -> dict[str, float]:
    q: mp.Queue = mp.Queue()
    procs = [mp.Process(target=client, args=(port, scenario, seconds, k + 1, q)) for k in range(clients)]
    t0 = time.perf_counter()
    for p in procs:
        p.start()
    results = [q.get() for _ in procs]
    for p in procs:
        p.join()
    wall = time.perf_counter() - t0
    lat = np.concatenate([np.asarray(r[0]) for r in results])
    errors = sum(r[1] for r in results)
    return {
        "requests": float(len(lat)),
        "rate": len(lat) / seconds,
        "p50_ms": float(np.percentile(lat, 50) * 1e3),
        "p99_ms": float(np.percentile(lat, 99) * 1e3),
        "errors": float(errors),
        "wall": wall,
    }


def in_process_rate(seconds: float) -> tuple[float, float]:
    from solver.region import compute_region

    compute_region(PAPER)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        compute_region({**PAPER, "mu": 0.26 + 1e-7 * n})
        n += 1
    rate = n / (time.perf_counter() - t0)
    from solver.socp import SupportSolver
    from solver.stance import Stance

    st = Stance.from_dict(PAPER)
    m, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        SupportSolver(st, com=np.array([0.08, 0.04])).hold()
        m += 1
    return rate, m / (time.perf_counter() - t0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--clients", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()

    port = free_port()
    env = {**os.environ, "STANCE_REGION_MAX_IN_FLIGHT": str(max(8, 2 * args.clients))}
    server = subprocess.Popen(
        [sys.executable, "-m", "uvicorn", "app.main:create_app", "--factory", "--host", "127.0.0.1",
         "--port", str(port), "--workers", str(args.workers), "--log-level", "warning", "--no-access-log"],
        env=env, cwd=ROOT,
    )
    try:
        deadline = time.monotonic() + 60
        ready = 0
        while ready < 20 and time.monotonic() < deadline:  # several /readyz in a row: every worker is up
            try:
                c = http.client.HTTPConnection("127.0.0.1", port, timeout=2)
                c.request("GET", "/readyz")
                ready = ready + 1 if c.getresponse().status == 200 else 0
                c.close()
            except OSError:
                ready = 0
            time.sleep(0.05)
        if ready < 20:
            print("server did not become ready", file=sys.stderr)
            return 1
        cpus = os.cpu_count()
        print(f"stance-region service benchmark: {args.workers} uvicorn workers, {args.clients} client processes, "
              f"{args.seconds:g} s per scenario, {cpus} CPUs shared by server and clients")
        print(f"load average at start: {os.getloadavg()[0]:.2f} (other processes on this machine distort the figures)")
        rate, hold_rate = in_process_rate(min(3.0, args.seconds))
        print(f"in-process compute_region (paper stance, method both, cache-free): {rate:8.1f} regions/s per core")
        print(f"in-process equilibrium solve (SupportSolver.hold):              {hold_rate:8.1f} solves/s per core")
        targets = {"regions-hit": 200, "regions-miss": 200, "regions-miss-socp": 200, "equilibrium": 1000}
        names = {"regions-hit": "regions (cache hit)", "regions-miss": "regions (computed, both)",
                 "regions-miss-socp": "regions (computed, socp)", "equilibrium": "equilibrium"}
        for scenario in ("regions-hit", "regions-miss", "regions-miss-socp", "equilibrium"):
            drive(port, scenario, 1.0, args.clients)  # warm-up
            r = drive(port, scenario, args.seconds, args.clients)
            verdict = "meets" if r["rate"] >= targets[scenario] and r["errors"] == 0 else "misses"
            p99_note = ""
            if scenario.startswith("regions"):
                p99_note = " (p99 target 25 ms: " + ("met" if r["p99_ms"] <= 25 else "missed") + ")"
            print(f"{names[scenario]:26s} {r['rate']:8.1f} req/s  p50 {r['p50_ms']:6.2f} ms  p99 {r['p99_ms']:6.2f} ms  "
                  f"errors {int(r['errors'])} of {int(r['requests'])}  -> {verdict} the {targets[scenario]} req/s target"
                  f"{p99_note}")
        print(f"load average at end: {os.getloadavg()[0]:.2f}")
    finally:
        server.terminate()
        server.wait(15)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
