"""Batch throughput: `python bench/batch.py [--n 10000] [--jobs 2] [--chunk-size 32] [--method socp]`.

Writes ``--n`` seeded random stances (3 to 5 contacts, tests/stances.py) to a temporary JSONL file,
then runs the batch engine (``app.batch.run``, what ``stance-region batch`` runs) on it three times in
this one process, side by side:

* ``single``: in this process (``--jobs 1``);
* ``pool``: a local process pool of ``--jobs`` spawned processes;
* ``cluster``: a Dask ``LocalCluster`` of ``--jobs`` worker processes (one thread each) on 127.0.0.1,
  no dashboard, through ``Client.get_executor()``.

For each it prints the start-up time (pool or cluster up), the run time (first chunk submitted to the
last record written), stances per second over the run and over start-up plus run, and finally the
ratio cluster / pool of the run rates (target: >= 0.85). The three outputs must be equal line for
line apart from compute times, or the benchmark stops with an error.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from app.batch import Source, open_backend, plan, run  # noqa: E402
from tests.stances import random_stance  # noqa: E402

SECONDS = re.compile(rb'"seconds":[-+0-9.eE]+')


def write_input(path: Path, n: int, method: str, tolerance: float | None, seed: int) -> None:
    rng = np.random.default_rng(seed)
    with path.open("w") as f:
        for _ in range(n):
            s = {**random_stance(rng, k=int(rng.integers(3, 6))), "method": method}
            if tolerance is not None:
                s["tolerance"] = tolerance
            f.write(json.dumps(s) + "\n")


def one(name: str, src: Path, out: Path, jobs: int, dask: str | None, chunk: int) -> tuple[float, float, int]:
    todo = plan(Source(path=src), None)
    t0 = time.perf_counter()
    with open_backend(jobs, dask) as backend:
        t1 = time.perf_counter()
        with out.open("wb") as sink:
            failed = run(todo, backend, sink, chunk)
        t2 = time.perf_counter()
    return t1 - t0, t2 - t1, failed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000, help="stances (default 10 000)")
    ap.add_argument("--jobs", type=int, default=2, help="pool processes and cluster workers")
    ap.add_argument("--chunk-size", type=int, default=32)
    ap.add_argument("--method", default="socp", choices=["socp", "both", "analytic"])
    ap.add_argument("--tolerance", type=float, default=None, help="Hausdorff target in metres (default: the solver's)")
    ap.add_argument("--seed", type=int, default=12)
    args = ap.parse_args()

    print(f"{args.n} stances, method={args.method}, tolerance={args.tolerance or 'default'}, "
          f"chunk size {args.chunk_size}, {args.jobs} jobs/workers, {os.cpu_count()} CPUs (shared)")
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "in.jsonl"
        write_input(src, args.n, args.method, args.tolerance, args.seed)
        rates: dict[str, float] = {}
        outputs: dict[str, list[bytes]] = {}
        print(f"{'backend':<8} {'start s':>8} {'run s':>8} {'stances/s':>10} {'incl. start':>12} {'failed':>7}")
        for name, jobs, dask in [("single", 1, None), ("pool", args.jobs, None), ("cluster", args.jobs, "local")]:
            out = Path(tmp) / f"{name}.jsonl"
            start, took, failed = one(name, src, out, jobs, dask, args.chunk_size)
            rates[name] = args.n / took
            print(f"{name:<8} {start:8.2f} {took:8.2f} {rates[name]:10.1f} {args.n / (start + took):12.1f} {failed:7d}",
                  flush=True)
            outputs[name] = [SECONDS.sub(b"", line) for line in out.read_bytes().splitlines()]
            out.unlink()
        if not outputs["single"] == outputs["pool"] == outputs["cluster"]:
            raise SystemExit("the three outputs differ")
        print("outputs equal line for line (compute times aside): yes")
        print(f"pool / single: {rates['pool'] / rates['single']:.2f}x   "
              f"cluster / pool: {rates['cluster'] / rates['pool']:.3f} (target >= 0.85)")


if __name__ == "__main__":
    main()
