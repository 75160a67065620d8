"""Batch throughput: `python bench/batch.py [--n 10000] [--jobs 2] [--chunk-size 32] [--rounds 4] [--method socp]`.

Writes ``--n`` seeded random stances (3 to 5 contacts, tests/stances.py) to temporary JSONL files,
then runs the batch engine (``app.batch.run``, what ``stance-region batch`` runs) on them with three
backends in this one process, side by side:

* ``single``: in this process (``--jobs 1``);
* ``pool``: a local process pool of ``--jobs`` spawned processes;
* ``cluster``: a Dask ``LocalCluster`` of ``--jobs`` worker processes (one thread each) on 127.0.0.1,
  no dashboard, through ``Client.get_executor()``.

The input is cut into ``--rounds`` slices; each round runs every backend on one slice, in a rotating
order, each backend started and stopped around its slice, so that load from other processes on
this shared machine falls on all three alike. For each backend it prints the mean start-up time
(pool or cluster up, workers imported), the run time summed over the rounds (first chunk submitted
to the last record written), stances per second over the run, and the CPU time per stance of this
process and all its descendants (pool processes, Dask workers; the scheduler and nannies run in
this process) during the run. Last, the ratio cluster / pool of the rates (target: >= 0.85) and of
the CPU per stance (the overhead, less sensitive to other load). The three outputs must be equal
line for line apart from compute times, or the benchmark stops with an error.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil  # installed with dask[distributed]

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from app.batch import Source, open_backend, plan, run  # noqa: E402
from tests.stances import random_stance  # noqa: E402

SECONDS = re.compile(rb'"seconds":[-+0-9.eE]+')


BACKENDS = ["single", "pool", "cluster"]


def write_inputs(tmp: Path, n: int, rounds: int, method: str, tolerance: float | None, seed: int) -> list[Path]:
    """The ``n`` seeded stances, cut into ``rounds`` consecutive slices (one file each)."""
    rng = np.random.default_rng(seed)
    lines = []
    for _ in range(n):
        s = {**random_stance(rng, k=int(rng.integers(3, 6))), "method": method}
        if tolerance is not None:
            s["tolerance"] = tolerance
        lines.append(json.dumps(s) + "\n")
    paths = []
    for r, part in enumerate(np.array_split(np.arange(n), rounds)):
        paths.append(tmp / f"in{r}.jsonl")
        paths[-1].write_text("".join(lines[i] for i in part))
    return paths


def cpu_seconds() -> float:
    """CPU time of this process and all its descendants alive now (pool processes, Dask workers)."""
    me = psutil.Process()
    total = 0.0
    for p in [me, *me.children(recursive=True)]:
        try:
            t = p.cpu_times()
            total += t.user + t.system
        except psutil.NoSuchProcess:
            pass
    return total


def one(src: Path, jobs: int, dask: str | None, chunk: int) -> tuple[float, float, float, int, bytes]:
    """Start-up s, run s, CPU s of the run, failed records and the output of one backend on one slice."""
    todo = plan(Source(path=src), None)
    sink = io.BytesIO()
    t0 = time.perf_counter()
    with open_backend(jobs, dask) as backend:
        t1, c1 = time.perf_counter(), cpu_seconds()
        failed = run(todo, backend, sink, chunk)
        t2, c2 = time.perf_counter(), cpu_seconds()
    return t1 - t0, t2 - t1, c2 - c1, failed, sink.getvalue()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000, help="stances (default 10 000)")
    ap.add_argument("--jobs", type=int, default=2, help="pool processes and cluster workers")
    ap.add_argument("--chunk-size", type=int, default=32)
    ap.add_argument("--rounds", type=int, default=4, help="slices of the input; each backend runs every slice")
    ap.add_argument("--method", default="socp", choices=["socp", "both", "analytic"])
    ap.add_argument("--tolerance", type=float, default=None, help="Hausdorff target in metres (default: the solver's)")
    ap.add_argument("--seed", type=int, default=12)
    args = ap.parse_args()

    print(f"{args.n} stances in {args.rounds} rounds, method={args.method}, tolerance={args.tolerance or 'default'}, "
          f"chunk size {args.chunk_size}, {args.jobs} jobs/workers, {os.cpu_count()} CPUs (shared)")
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    specs = {"single": (1, None), "pool": (args.jobs, None), "cluster": (args.jobs, "local")}
    start = dict.fromkeys(BACKENDS, 0.0)
    took, used = dict(start), dict(start)
    failed = dict.fromkeys(BACKENDS, 0)
    outputs: dict[str, list[bytes]] = {b: [] for b in BACKENDS}
    with tempfile.TemporaryDirectory() as tmp:
        for r, src in enumerate(write_inputs(Path(tmp), args.n, args.rounds, args.method, args.tolerance, args.seed)):
            for name in BACKENDS[r % 3:] + BACKENDS[: r % 3]:  # a new order each round: drift hits all alike
                s, t, c, f, out = one(src, *specs[name], args.chunk_size)
                start[name] += s / args.rounds
                took[name] += t
                used[name] += c
                failed[name] += f
                outputs[name].append(SECONDS.sub(b"", out))
            print(f"  round {r + 1}/{args.rounds} done, load average {os.getloadavg()[0]:.2f}", flush=True)
    print(f"{'backend':<8} {'start s':>8} {'run s':>8} {'stances/s':>10} {'CPU ms/stance':>14} {'failed':>7}")
    for name in BACKENDS:
        print(f"{name:<8} {start[name]:8.2f} {took[name]:8.2f} {args.n / took[name]:10.1f} "
              f"{1e3 * used[name] / args.n:14.2f} {failed[name]:7d}")
    if not outputs["single"] == outputs["pool"] == outputs["cluster"]:
        raise SystemExit("the three outputs differ")
    print("outputs equal line for line (compute times aside): yes")
    print(f"load average at end: {os.getloadavg()[0]:.2f} (other processes on this machine distort the rates)")
    print(f"pool / single: {took['single'] / took['pool']:.2f}x   cluster / pool: {took['pool'] / took['cluster']:.3f} "
          f"(target >= 0.85)   CPU per stance, cluster / pool: {used['cluster'] / used['pool']:.3f}")


if __name__ == "__main__":
    main()
