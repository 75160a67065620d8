"""Load on a live server: ``stance-region serve`` with 2 workers on 127.0.0.1, concurrent clients, bounded time.

Mixed endpoints (computed and cached regions, summaries, equilibria, small batches, health),
a share of bad requests (malformed JSON, invalid stances, over-size and too-deep bodies,
wrong media type) that must get their 4xx; then, with --flood, a burst of many more clients.
Prints throughput, p50/p99, status counts, unexpected statuses, shed share, and each
worker's resident memory after warm-up and at the end. Stops by itself.

    python bench/load.py                          # 60 s at 32 concurrent, 5 % bad, after >= 30 s warm-up
    python bench/load.py --seconds 24 --concurrency 16
    python bench/load.py --seconds 10 --flood 200 --flood-seconds 5
"""

from __future__ import annotations

import argparse
import asyncio
import collections
import json
import os
import random
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app.settings import Settings  # noqa: E402
from tests.live import LiveServer, cpu_seconds, rss_mb  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PAPER = json.loads((ROOT / "examples" / "paper_stance.json").read_text())
UNEVEN6 = json.loads((ROOT / "examples" / "uneven6.json").read_text())
JSON = {"content-type": "application/json"}


def random_stance(rng: random.Random) -> dict[str, Any]:
    """A fresh tame-ish stance (a cache miss): 3 to 6 contacts around a circle, tilted normals."""
    k = rng.randint(3, 6)
    angles = sorted(rng.uniform(0, 2 * np.pi) for _ in range(k))
    contacts = []
    for a in angles:
        r = rng.uniform(0.3, 1.0)
        n = np.array([rng.gauss(0, 0.3), rng.gauss(0, 0.3), 1.0])
        contacts.append({"position": [r * np.cos(a), r * np.sin(a), rng.uniform(-0.2, 0.2)],
                         "normal": (n / np.linalg.norm(n)).tolist()})
    return {"contacts": contacts, "mu": rng.uniform(0.3, 1.0), "method": "socp"}


def make_request(rng: random.Random, bad_share: float) -> tuple[str, str, bytes | None, dict[str, str], set[int]]:
    """(kind, path, body, headers, expected statuses) of one request."""
    if rng.random() < bad_share:
        kind = rng.choice(["bad-json", "bad-stance", "too-large", "too-deep", "bad-type"])
        if kind == "bad-json":
            return kind, "/v1/regions", b'{"contacts": [', JSON, {400}
        if kind == "bad-stance":
            return kind, "/v1/regions", json.dumps({**PAPER, "mu": -1}).encode(), JSON, {422}
        if kind == "too-large":
            return kind, "/v1/regions", json.dumps({**PAPER, "pad": "x" * 1_300_000}).encode(), JSON, {413}
        if kind == "too-deep":
            return kind, "/v1/regions", b"[" * 5000 + b"]" * 5000, JSON, {400}
        return kind, "/v1/regions", b"{}", {"content-type": "text/plain"}, {415}
    u = rng.random()
    if u < 0.35:
        return "region-new", "/v1/regions", json.dumps(random_stance(rng)).encode(), JSON, {200}
    if u < 0.50:
        body = {**PAPER, "method": "socp", "tolerance": 1e-4 * (1 + rng.randint(0, 30) * 1e-3)}  # mostly cached
        return "region-cached", "/v1/regions", json.dumps(body).encode(), JSON, {200}
    if u < 0.60:
        body = {**random_stance(rng), "detail": "summary"}
        return "region-summary", "/v1/regions", json.dumps(body).encode(), JSON, {200}
    if u < 0.65:
        return "region-both", "/v1/regions", json.dumps({**random_stance(rng), "method": "both"}).encode(), JSON, {200}
    if u < 0.85:
        com = [rng.uniform(-0.02, 0.18), rng.uniform(-0.02, 0.16)]
        base = PAPER if rng.random() < 0.5 else UNEVEN6
        return "equilibrium", "/v1/equilibrium", json.dumps({**base, "com": com}).encode(), JSON, {200}
    if u < 0.90:
        body = {"stances": [random_stance(rng) for _ in range(4)]}
        return "batch-4", "/v1/regions/batch", json.dumps(body).encode(), JSON, {200}
    return "healthz", "/healthz", None, {}, {200}


class Stats:
    def __init__(self) -> None:
        self.latency: dict[str, list[float]] = collections.defaultdict(list)
        self.status: collections.Counter[str] = collections.Counter()
        self.unexpected: collections.Counter[str] = collections.Counter()
        self.shed = 0
        self.good = 0
        self.n = 0

    def merge(self, other: Stats) -> None:
        for k, v in other.latency.items():
            self.latency[k] += v
        self.status.update(other.status)
        self.unexpected.update(other.unexpected)
        self.shed += other.shed
        self.good += other.good
        self.n += other.n

    def add(self, kind: str, expected: set[int], status: int | str, seconds: float) -> None:
        self.n += 1
        self.status[str(status)] += 1
        self.latency[kind].append(seconds)
        self.latency["all"].append(seconds)
        self.latency[f"status {status}"].append(seconds)
        if 200 in expected:
            self.good += 1
            self.shed += status == 503
        if status not in expected and not (200 in expected and status in (503, 504)):
            self.unexpected[f"{kind}:{status}"] += 1


class Conn:
    """A minimal HTTP/1.1 keep-alive client over asyncio streams: cheap enough that clients do not starve the server."""

    def __init__(self, host: str, port: int) -> None:
        self.host, self.port = host, port
        self.reader: asyncio.StreamReader | None = None
        self.writer: asyncio.StreamWriter | None = None

    async def request(self, method: str, path: str, body: bytes | None, headers: dict[str, str]) -> tuple[int, dict[str, str]]:
        if self.writer is None:
            self.reader, self.writer = await asyncio.open_connection(self.host, self.port)
        assert self.reader is not None
        head = f"{method} {path} HTTP/1.1\r\nhost: {self.host}\r\n"
        for k, v in headers.items():
            head += f"{k}: {v}\r\n"
        if body is not None:
            head += f"content-length: {len(body)}\r\n"
        self.writer.write(head.encode() + b"\r\n" + (body or b""))
        try:
            await self.writer.drain()
            status_line = await self.reader.readline()
            if not status_line:
                raise ConnectionResetError("connection closed before the answer")
            status = int(status_line.split()[1])
            got: dict[str, str] = {}
            while (line := await self.reader.readline()) not in (b"\r\n", b""):
                k, _, v = line.decode("latin-1").partition(":")
                got[k.strip().lower()] = v.strip()
            await self.reader.readexactly(int(got.get("content-length", "0")))
        except (OSError, asyncio.IncompleteReadError, ValueError, IndexError):
            self.close()
            raise
        if got.get("connection", "").lower() == "close":
            self.close()
        return status, got

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
        self.reader = self.writer = None


async def client_loop(host: str, port: int, rng: random.Random, end: float, bad: float, stats: Stats) -> None:
    conn = Conn(host, port)
    while time.monotonic() < end:
        kind, path, body, headers, expected = make_request(rng, bad)
        t0 = time.perf_counter()
        try:
            status: int | str
            status, got = await conn.request("GET" if body is None else "POST", path, body, headers)
            if status == 503 and "retry-after" not in got:
                status = "503-without-Retry-After"
        except (OSError, asyncio.IncompleteReadError, ValueError, IndexError) as exc:
            status = type(exc).__name__
        stats.add(kind, expected, status, time.perf_counter() - t0)
    conn.close()


def _phase_process(port: int, seconds: float, concurrency: int, bad: float, seed: int) -> Stats:
    async def run() -> Stats:
        stats = Stats()
        end = time.monotonic() + seconds
        await asyncio.gather(*(client_loop("127.0.0.1", port, random.Random(seed * 1000 + i), end, bad, stats)
                               for i in range(concurrency)))
        return stats

    return asyncio.run(run())


def phase(port: int, seconds: float, concurrency: int, bad: float, seed: int, procs: int) -> tuple[Stats, float]:
    """``concurrency`` clients spread over ``procs`` client processes, for ``seconds``."""
    shares = [concurrency // procs + (i < concurrency % procs) for i in range(procs)]
    t0 = time.monotonic()
    with ProcessPoolExecutor(procs) as pool:
        parts = list(pool.map(_phase_process, [port] * procs, [seconds] * procs, shares, [bad] * procs,
                              [seed * 100 + i for i in range(procs)]))
    stats = Stats()
    for part in parts:
        stats.merge(part)
    return stats, time.monotonic() - t0


def pct(xs: list[float], q: float) -> float:
    return float(np.percentile(xs, q)) * 1e3 if xs else float("nan")


def report(title: str, stats: Stats, wall: float) -> None:
    print(f"{title}: {stats.n} requests in {wall:.1f} s = {stats.n / wall:.1f} req/s, "
          f"p50 {pct(stats.latency['all'], 50):.1f} ms, p99 {pct(stats.latency['all'], 99):.1f} ms")
    print("  statuses: " + ", ".join(f"{k} {v}" for k, v in sorted(stats.status.items())))
    share = stats.shed / stats.good * 100 if stats.good else 0.0
    print(f"  shed (503) {stats.shed} of {stats.good} good requests = {share:.2f} %; "
          f"unexpected: {sum(stats.unexpected.values())} {dict(stats.unexpected) or ''}")
    for kind in sorted(k for k in stats.latency if k != "all"):
        xs = stats.latency[kind]
        print(f"  {kind:15s} {len(xs):6d}  p50 {pct(xs, 50):7.1f} ms  p99 {pct(xs, 99):7.1f} ms")


def cache_fill(url: str) -> tuple[float, float]:
    """(regions, bytes) in all workers' caches, from /metrics."""
    text = httpx.get(url + "/metrics", timeout=30).text
    values = {ln.split()[0]: float(ln.split()[1]) for ln in text.splitlines() if ln.startswith("stance_region_cache_")}
    return values.get("stance_region_cache_entries", 0.0), values.get("stance_region_cache_bytes", 0.0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0, help="measured time after warm-up")
    ap.add_argument("--warmup", type=float, default=30.0, help="seconds of load before the memory baseline, at least "
                    "(and until the workers' caches are full, at most 3 times this)")
    ap.add_argument("--concurrency", type=int, default=32)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--bad", type=float, default=0.05, help="share of bad requests")
    ap.add_argument("--flood", type=int, default=0, help="then this many concurrent clients ...")
    ap.add_argument("--flood-seconds", type=float, default=5.0, help="... for this long")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--client-processes", type=int, default=2, help="processes the clients are spread over")
    args = ap.parse_args()
    print("python bench/load.py " + " ".join(sys.argv[1:]))
    print(f"load average at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs (shared by server, clients "
          "and anything else running)")
    with LiveServer(workers=args.workers) as server:
        workers = server.workers()
        procs = args.client_processes
        # warm-up: until every worker's region cache is full (its memory is then bounded), at most --warmup s
        settings = Settings()
        t_warm = time.monotonic()
        least, most, rounds = t_warm + args.warmup, t_warm + 3 * args.warmup, 0
        while True:
            phase(server.port, min(5.0, args.warmup), args.concurrency, args.bad, args.seed + 7 + rounds, procs)
            rounds += 1
            entries, nbytes = cache_fill(server.url)
            full = entries >= 0.95 * args.workers * settings.cache_size or nbytes >= 0.9 * args.workers * settings.cache_bytes
            now = time.monotonic()
            if (full and now >= least) or now >= most:
                break
        print(f"warm-up: {time.monotonic() - t_warm:.0f} s, caches {'full' if full else 'NOT full'}: "
              f"{entries:.0f} regions, {nbytes / 1e6:.1f} MB in {args.workers} workers")
        rss0 = {p: rss_mb(p) for p in workers}
        cpu0 = {p: cpu_seconds(p) for p in workers}
        samples: list[tuple[float, list[float]]] = []
        done = threading.Event()

        def sample() -> None:  # each worker's RSS every tenth of the run, to tell a plateau from a leak
            t0 = time.monotonic()
            while not done.wait(args.seconds / 10):
                samples.append((time.monotonic() - t0, [rss_mb(p) if p in server.workers() else 0.0 for p in workers]))

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        stats, wall = phase(server.port, args.seconds, args.concurrency, args.bad, args.seed, procs)
        done.set()
        sampler.join()
        alive = [p for p in workers if p in server.workers()]
        rss1 = {p: rss_mb(p) for p in alive}
        print(f"{args.workers} workers, {args.concurrency} concurrent clients over {procs} client processes, "
              f"{args.seconds:g} s, {args.bad * 100:g} % bad requests")
        report("load", stats, wall)
        for p in workers:
            if p in rss1:
                growth = (rss1[p] / rss0[p] - 1) * 100
                print(f"  worker {p}: RSS {rss0[p]:.1f} MB after warm-up -> {rss1[p]:.1f} MB at the end "
                      f"({growth:+.1f} %), CPU {cpu_seconds(p) - cpu0[p]:.1f} s")
            else:
                print(f"  worker {p}: died during the run")
        print("  RSS (MB) during the run: " + "; ".join(
            f"{t:.0f} s " + "/".join(f"{m:.1f}" for m in ms) for t, ms in samples))
        metrics = httpx.get(server.url + "/metrics").text
        for line in metrics.splitlines():
            if line.startswith(("stance_region_rejected_total", "stance_region_cache_", "stance_region_cancelled_total",
                                "stance_region_regions_computed_total", "stance_region_cache_hits_total")):
                print("  " + line)
        failed = sum(stats.unexpected.values())
        if args.flood:
            fstats, fwall = phase(server.port, args.flood_seconds, args.flood, 0.0, args.seed + 1, procs)
            report(f"flood ({args.flood} concurrent)", fstats, fwall)
            t0 = time.perf_counter()
            h = httpx.get(server.url + "/healthz", timeout=10)
            print(f"  /healthz right after the flood: {h.status_code} in {(time.perf_counter() - t0) * 1e3:.1f} ms")
            failed += sum(fstats.unexpected.values())
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
