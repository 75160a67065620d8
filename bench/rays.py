"""Ray queries on the paper's stance: one reused solver vs a fresh solver per ray, and the band's cost.

Run: .venv/bin/python bench/rays.py  (medians of interleaved repeats; a few seconds in all)
"""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from solver import compute_region, ray_queries
from solver.rays import RaySolver, ray_angles
from solver.stance import Stance

ROOT = Path(__file__).resolve().parents[1]
PAPER = json.loads((ROOT / "examples" / "paper_stance.json").read_text())
REPEATS = 15


def fresh_per_ray(stance: Stance, angles: list[float]) -> None:
    origin = stance.positions[:, :2].mean(axis=0)
    for a in angles:
        RaySolver(stance).query(a, origin)


def main() -> None:
    st = Stance.from_dict(PAPER)
    a24 = ray_angles(step=15)
    cases: dict[str, Callable[[], object]] = {
        "24 rays, one reused solver": lambda: ray_queries(st, step=15),
        "24 rays, a fresh solver per ray": lambda: fresh_per_ray(st, a24),
        "24 rays + band (3 mu values)": lambda: ray_queries(st, step=15, mu_band=0.132),
        "720 rays + band (3 mu values)": lambda: ray_queries(st, step=0.5, mu_band=0.132),
        "region (socp), for scale": lambda: compute_region(st, method="socp"),
    }
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(REPEATS):  # interleaved, so that load on the machine hits every case alike
        for name, fn in cases.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    solves = {"24 rays + band (3 mu values)": ray_queries(st, step=15, mu_band=0.132).solves,
              "720 rays + band (3 mu values)": ray_queries(st, step=0.5, mu_band=0.132).solves}
    print(f"paper stance, k = 3, median of {REPEATS} interleaved runs")
    for name, ts in times.items():
        extra = f"  ({solves[name]} solves)" if name in solves else ""
        print(f"  {name:34s} {1e3 * statistics.median(ts):8.2f} ms{extra}")
    ratio = statistics.median(times["24 rays, a fresh solver per ray"]) / statistics.median(times["24 rays, one reused solver"])
    print(f"  fresh-per-ray / reused: {ratio:.2f}x")
    print(f"  numpy {np.__version__}")


if __name__ == "__main__":
    main()
