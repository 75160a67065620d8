"""Benchmark of the HTTP service: `python bench/service.py [--seconds 10] [--rounds 4] [--clients 4] [--workers 2] [--app-dir D]`.

Starts uvicorn (``--workers`` processes) on a free loopback port, then drives it with
``--clients`` closed-loop client processes (one keep-alive connection each) and prints, per
scenario, throughput, p50/p99 latency and errors. Beside each HTTP figure it prints the
in-process single-core rate of the same library work and the ratio to the trivial endpoint
``GET /healthz`` (the framework's own cost), then the two ratios of issue 11:

* computed ``socp`` regions over HTTP / in-process ``compute_region(method="socp")`` on one
  core (target >= 1.6x);
* equilibrium requests / ``/healthz`` requests (target >= 0.6x).

``--app-dir`` serves another checkout's ``app/`` (e.g. a worktree of main) with the same
clients, for before/after figures taken alternately in one session.

Scenarios:

* ``healthz``: ``GET /healthz`` (no body, no validation, no solver);
* ``regions (cache hit)``: the paper stance, identical every time (served from the LRU);
* ``regions (computed, both|socp)``: the paper stance with a distinct mu in [0.26, 0.30) per
  request, so every request is a cache miss and runs the full adaptive solve;
* ``equilibrium``: the paper stance at random COM positions (the region comes from the cache and
  decides most of them without a solve: inside its polygon by blending its corners' forces,
  farther outside than its bound by the bound; within the bound of the boundary, one conic solve;
  the share decided is printed).

In-process rates (this process, one core, the server idle meanwhile): ``compute_region`` from
the request dict, on the same mu distribution, without ``to_dict`` (the stricter basis of the
ratio; with ``to_dict`` is printed too), the equilibrium answer at random COM positions from the
cached region, else by ``SupportSolver.hold`` (what the service does per equilibrium request),
and ``SupportSolver.hold`` alone on one reused solver.

CPU columns (Linux ``/proc``): the server's CPU time per request (uvicorn's parent and worker
processes, user + system, over the measured slices) and the in-process CPU time per call
(``time.process_time``). Throughput on this shared machine moves with other processes' load;
CPU time per request moves much less, so it is the figure to read for where a request's cost
goes (server CPU per request minus the in-process CPU of the same library work is the service's
own cost: framework, validation, threads, JSON). ``client CPU`` is the client processes' CPU per
request (``http.client``; bodies are encoded before the slice or from a template, see
:func:`bodies`): they share the server's cores, so it bounds what any server could do here,
and it weighs most on the cheapest requests (``/healthz``). ``own CPU`` is the server's CPU per
request minus the in-process CPU of the same library work. ``server CPU by worker`` splits the
server's CPU of a scenario by process: two busy workers show that they run in parallel.

The machine is shared, so load changes during a run. Every measurement is therefore cut into
``--rounds`` slices, run round-robin (one slice of every in-process rate and every scenario per
round, after one 1 s warm-up per scenario), and the slices are summed: each ratio compares
figures taken over the same stretch of time. Each scenario runs ``--seconds`` in total and each
client also stops after ``--max-requests`` per slice, so the run is bounded in time and count.
Client and server share this machine's CPUs, so the HTTP numbers are a lower bound of what the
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
from collections.abc import Callable
from importlib.util import find_spec
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
PAPER = json.loads((ROOT / "examples" / "paper_stance.json").read_text())
SCENARIOS = ("healthz", "regions-hit", "regions-miss", "regions-miss-socp", "equilibrium")
NAMES = {"healthz": "healthz (GET, trivial)", "regions-hit": "regions (cache hit)",
         "regions-miss": "regions (computed, both)", "regions-miss-socp": "regions (computed, socp)",
         "equilibrium": "equilibrium"}
SLICE_INDEX = 1_000_000  # request indices of one client slice stay below this (so mu never repeats)


def perturbed_mu(index: int) -> float:
    """A distinct friction coefficient in [0.26, 0.30) for each index (a golden-ratio sequence)."""
    return 0.26 + 0.04 * ((index * 0.6180339887498949) % 1.0)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def bodies(scenario: str, seed: int, base: int) -> Callable[[int], bytes | None]:
    """The request body of index ``i`` (none for ``/healthz``); encoded up front where the bodies repeat.

    A client spends its CPU on the cores the server uses, so it does no more per request than
    a lean client would: equilibrium bodies are encoded before the slice, a region's distinct
    mu is written into a pre-encoded template.
    """
    if scenario == "healthz":
        return lambda i: None
    if scenario == "equilibrium":
        rng = np.random.default_rng(seed * 7919 + base)
        pool = [json.dumps({**PAPER, "com": [float(rng.uniform(-0.01, 0.175)), float(rng.uniform(-0.01, 0.15))]}).encode()
                for _ in range(2048)]
        return lambda i: pool[i % len(pool)]
    extra = {"method": "socp"} if scenario == "regions-miss-socp" else {}
    if scenario == "regions-hit":
        fixed = json.dumps({**PAPER, **extra}).encode()
        return lambda i: fixed
    head, tail = json.dumps({**PAPER, "mu": 0.5, **extra}).encode().split(b'"mu": 0.5', 1)
    return lambda i: head + b'"mu": ' + repr(perturbed_mu(base + i)).encode() + tail


def client(port: int, scenario: str, seconds: float, seed: int, base: int, out: mp.Queue, max_requests: int) -> None:
    body_of = bodies(scenario, seed, base)
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    headers = {"content-type": "application/json"}
    lat: list[float] = []
    errors = 0
    nbytes = 0
    i = 0
    cpu0 = time.process_time()
    start = time.perf_counter()
    end = start + seconds
    while time.perf_counter() < end and i < max_requests:
        data = body_of(i)
        method = "GET" if data is None else "POST"
        path = "/healthz" if data is None else "/v1/equilibrium" if scenario == "equilibrium" else "/v1/regions"
        t0 = time.perf_counter()
        try:
            conn.request(method, path, data, headers if data is not None else {})
            r = conn.getresponse()
            nbytes += len(r.read())
            ok = r.status == 200
        except (OSError, http.client.HTTPException):
            ok = False
            conn.close()
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
        lat.append(time.perf_counter() - t0)
        errors += not ok
        i += 1
    out.put((lat, errors, time.perf_counter() - start, time.process_time() - cpu0, nbytes))


def drive(
    port: int, scenario: str, seconds: float, clients: int, max_requests: int, base: int
) -> tuple[list[float], int, float, float, int]:
    """One slice: ``clients`` processes for ``seconds``.

    Returns latencies, errors, the slice's duration, the clients' CPU and the response bytes read.
    """
    q: mp.Queue = mp.Queue()
    procs = [mp.Process(target=client, args=(port, scenario, seconds, k + 1, base + k * SLICE_INDEX, q, max_requests))
             for k in range(clients)]
    for p in procs:
        p.start()
    results = [q.get() for _ in procs]
    for p in procs:
        p.join()
    lat = [x for r in results for x in r[0]]
    # Clients run side by side; the slice lasts as long as its longest client (< seconds only if
    # --max-requests stopped them).
    return lat, sum(r[1] for r in results), max(r[2] for r in results), sum(r[3] for r in results), sum(r[4] for r in results)


def tree_cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` and its children (``/proc``; NaN elsewhere)."""
    per = process_cpu_seconds(pid)
    return sum(per.values()) if per else float("nan")


def process_cpu_seconds(pid: int) -> dict[int, float]:
    """User + system CPU seconds of process ``pid`` and of each of its children, by pid (empty without ``/proc``)."""
    tick = os.sysconf("SC_CLK_TCK")
    try:
        entries = os.listdir("/proc")
    except OSError:
        return {}
    out: dict[int, float] = {}
    for e in entries:
        if not e.isdigit():
            continue
        try:
            with open(f"/proc/{e}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()  # after the command name, which may hold spaces
        except OSError:
            continue  # the process ended meanwhile
        if int(e) == pid or int(fields[1]) == pid:
            out[int(e)] = (int(fields[11]) + int(fields[12])) / tick  # utime, stime
    return out


def in_process_work() -> tuple[dict[str, Callable[[int], object]], float]:
    """The library work behind each scenario, as ``fn(index)`` (imports here: the server has its own).

    Also the share of the equilibrium COMs that the cached region decides without a solve.
    """
    from app.cache import RegionEntry
    from app.equilibrium import answer, decided
    from solver import Stance, compute_region
    from solver.corner_forces import CornerForces
    from solver.socp import SupportSolver

    st = Stance.from_dict(PAPER)
    solver = SupportSolver(st, com=np.array([0.08, 0.04]))
    coms = np.random.default_rng(0).uniform([-0.01, -0.01], [0.175, 0.15], size=(4096, 2))
    region = compute_region(st, method="socp")
    entry = RegionEntry.of(region.to_dict("summary"), CornerForces.of(region.socp, st))

    def equilibrium(n: int) -> object:  # what the service does per request once the region is cached
        com = coms[n % len(coms)]
        return decided(entry, com, st) or answer(entry, com, solver.hold(com))

    share = sum(decided(entry, c, st) is not None for c in coms) / len(coms)
    return {
        "regions-miss": lambda n: compute_region({**PAPER, "mu": perturbed_mu(n)}),
        "regions-miss-socp": lambda n: compute_region({**PAPER, "mu": perturbed_mu(n)}, method="socp"),
        "socp+to_dict": lambda n: compute_region({**PAPER, "mu": perturbed_mu(n)}, method="socp").to_dict(),
        "equilibrium": equilibrium,
        "hold": lambda n: solver.hold(coms[n % len(coms)]),
    }, share


def run_for(fn: Callable[[int], object], seconds: float, first: int) -> tuple[int, float, float]:
    n, t0, c0 = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < seconds:
        fn(first + n)
        n += 1
    return n, time.perf_counter() - t0, time.process_time() - c0


def wait_ready(port: int) -> bool:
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
    return ready >= 20


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="per scenario, in total over the rounds")
    ap.add_argument("--rounds", type=int, default=4, help="interleaved slices per measurement")
    ap.add_argument("--clients", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--max-requests", type=int, default=100_000, help="per client and slice (a hard bound)")
    ap.add_argument("--app-dir", type=Path, default=ROOT,
                    help="the tree whose app/ the server runs (default this one): the same clients against another "
                    "checkout, e.g. a worktree of main, for before/after figures")
    args = ap.parse_args()
    if not 1 <= args.max_requests < SLICE_INDEX or args.rounds < 1 or args.seconds <= 0:
        ap.error(f"need --seconds > 0, --rounds >= 1 and 1 <= --max-requests < {SLICE_INDEX}")

    port = free_port()
    env = {**os.environ, "STANCE_REGION_MAX_IN_FLIGHT": str(max(8, 2 * args.clients))}
    server = subprocess.Popen(
        [sys.executable, "-m", "uvicorn", "app.main:create_app", "--factory", "--host", "127.0.0.1",
         "--port", str(port), "--workers", str(args.workers), "--log-level", "warning", "--no-access-log"],
        env=env, cwd=args.app_dir,
    )
    try:
        if not wait_ready(port):
            print("server did not become ready", file=sys.stderr)
            return 1
        slice_s = args.seconds / args.rounds
        inproc_s = min(3.0, args.seconds) / args.rounds
        print(f"stance-region service benchmark of {args.app_dir}: {args.workers} uvicorn workers, "
              f"{args.clients} client processes, "
              f"{args.seconds:g} s per scenario in {args.rounds} interleaved rounds, {os.cpu_count()} CPUs shared "
              f"by server and clients")
        http_impl = "httptools" if find_spec("httptools") else "h11"
        loop_impl = "uvloop" if find_spec("uvloop") else "asyncio"
        print(f"uvicorn http={http_impl} loop={loop_impl} (its 'auto' choice); load average at start: {os.getloadavg()[0]:.2f} "
              f"(other processes on this machine distort the figures)")
        work, decided_share = in_process_work()
        print(f"equilibrium COMs decided by the cached region without a solve: {100 * decided_share:.1f}%")
        for fn in work.values():
            fn(0)  # warm-up
        for k, scenario in enumerate(SCENARIOS):
            drive(port, scenario, 1.0, args.clients, args.max_requests, base=(10 + k) * args.clients * SLICE_INDEX)
        inproc = {name: [0, 0.0, 0.0] for name in work}
        http_res: dict[str, dict[str, list[float]]] = {
            s: {"lat": [], "errors": [], "time": [], "cpu": [], "client": [], "bytes": []} for s in SCENARIOS
        }
        per_process: dict[str, dict[int, float]] = {s: {} for s in SCENARIOS}  # server CPU by process
        for rnd in range(args.rounds):
            for name, fn in work.items():
                n, t, c = run_for(fn, inproc_s, first=(rnd + 1) * SLICE_INDEX + int(inproc[name][0]))
                inproc[name][0] += n
                inproc[name][1] += t
                inproc[name][2] += c
            for scenario in SCENARIOS:
                base = (100 + rnd) * args.clients * SLICE_INDEX  # distinct mu in every slice: misses stay misses
                c0 = process_cpu_seconds(server.pid)
                lat, errors, t, client_cpu, nbytes = drive(port, scenario, slice_s, args.clients, args.max_requests, base)
                c1 = process_cpu_seconds(server.pid)
                http_res[scenario]["cpu"].append(sum(c1.values()) - sum(c0.values()) if c0 else float("nan"))
                for p, c in c1.items():
                    per_process[scenario][p] = per_process[scenario].get(p, 0.0) + c - c0.get(p, 0.0)
                http_res[scenario]["client"].append(client_cpu)
                http_res[scenario]["bytes"].append(nbytes)
                http_res[scenario]["lat"] += lat
                http_res[scenario]["errors"].append(errors)
                http_res[scenario]["time"].append(t)
        ip_rate = {name: n / t for name, (n, t, _) in inproc.items()}
        ip_cpu = {name: 1e3 * c / n for name, (n, _, c) in inproc.items()}
        rate = {s: len(r["lat"]) / sum(r["time"]) for s, r in http_res.items()}
        print(f"in-process, one core ({min(3.0, args.seconds):g} s each, same rounds):")
        for name, label, unit in (("regions-miss", "compute_region, method both", "regions/s"),
                                  ("regions-miss-socp", "compute_region, method socp", "regions/s"),
                                  ("socp+to_dict", "compute_region, method socp + to_dict", "regions/s"),
                                  ("equilibrium", "equilibrium answer (region, else solve)", "answers/s"),
                                  ("hold", "SupportSolver.hold (reused solver)", "solves/s ")):
            print(f"  {label:37s} {ip_rate[name]:9.1f} {unit}  CPU {ip_cpu[name]:7.3f} ms each")
        print(f"{'HTTP scenario':26s} {'req/s':>8s} {'p50 ms':>7s} {'p99 ms':>7s} {'errors':>15s} "
              f"{'CPU ms/req':>10s} {'own CPU':>8s} {'in-process/s':>12s} {'x in-proc':>9s} {'x healthz':>9s} "
              f"{'client CPU':>10s} {'KB/resp':>7s}")
        health = rate["healthz"]
        for scenario, r in http_res.items():
            lat = np.asarray(r["lat"])
            ip = ip_rate.get(scenario)
            ip_txt = f"{ip:12.1f} {rate[scenario] / ip:9.2f}" if ip else f"{'-':>12s} {'-':>9s}"
            cpu = 1e3 * sum(r["cpu"]) / len(lat)
            own = f"{cpu - ip_cpu[scenario]:8.3f}" if scenario in ip_cpu else f"{'-':>8s}"
            print(f"{NAMES[scenario]:26s} {rate[scenario]:8.1f} {1e3 * np.percentile(lat, 50):7.2f} "
                  f"{1e3 * np.percentile(lat, 99):7.2f} {int(sum(r['errors'])):>6d} of {len(lat):<6d} "
                  f"{cpu:10.3f} {own} {ip_txt} {rate[scenario] / health:9.2f} "
                  f"{1e3 * sum(r['client']) / len(lat):10.3f} {sum(r['bytes']) / len(lat) / 1e3:7.2f}")
        print("own CPU: the server's CPU per request minus the in-process CPU of the same library work")
        for scenario in ("regions-miss-socp", "equilibrium"):
            shares = sorted((c for p, c in per_process[scenario].items() if p != server.pid), reverse=True)
            total = sum(per_process[scenario].values())
            if total > 0:
                print(f"server CPU by worker, {NAMES[scenario]}: "
                      + " / ".join(f"{100 * c / total:.0f}%" for c in shares)
                      + f" (supervisor {100 * per_process[scenario].get(server.pid, 0.0) / total:.0f}%)")
        socp_ratio = rate["regions-miss-socp"] / ip_rate["regions-miss-socp"]
        eq_ratio = rate["equilibrium"] / health
        print(f"target: computed socp regions over HTTP ({args.workers} workers) / in-process socp on one core = "
              f"{socp_ratio:.2f}x -> {'meets' if socp_ratio >= 1.6 else 'misses'} the >= 1.6x target")
        print(f"target: equilibrium / healthz = {eq_ratio:.2f}x -> {'meets' if eq_ratio >= 0.6 else 'misses'} "
              f"the >= 0.6x target")
        print(f"errors in all scenarios: {int(sum(sum(r['errors']) for r in http_res.values()))}")
        print(f"load average at end: {os.getloadavg()[0]:.2f}")
    finally:
        server.terminate()
        server.wait(15)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
