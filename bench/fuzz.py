"""Long fuzzing run: hostile stances through compute_region and through the HTTP service.

The same strategy and checks as tests/test_fuzz.py (tests/hostile.py), without the "cheap"
restriction (64 contacts with a 1e-300 m tolerance may be drawn), for a bounded number of
examples or seconds, whichever comes first. Prints the outcomes and every failure found.

    python bench/fuzz.py --examples 300 --seconds 600 --seed 1
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
import traceback
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hypothesis import HealthCheck, given, seed, settings  # noqa: E402
from hypothesis.errors import HypothesisException  # noqa: E402

from app.main import create_app  # noqa: E402
from app.settings import Settings  # noqa: E402
from tests.hostile import check_http, check_library, hostile_requests  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from fastapi.testclient import TestClient


class Budget(Exception):
    pass


def run(target: str, examples: int, seconds: float, rng_seed: int, cheap: bool, save: list[dict] | None = None) -> int:
    outcomes: collections.Counter[str] = collections.Counter()
    failures: list[str] = []
    end = time.monotonic() + seconds
    client = None
    if target == "http":
        client = TestClient(create_app(Settings(warm=False, deadline_seconds=60.0, max_in_flight=1000)))
        client.__enter__()

    @seed(rng_seed)
    @settings(max_examples=examples, deadline=None, database=None, suppress_health_check=list(HealthCheck),
              report_multiple_bugs=False, phases=["generate"])
    @given(hostile_requests(cheap=cheap))
    def one(req):
        if time.monotonic() > end:
            raise Budget
        k = len(req["contacts"])
        try:
            if target == "library":
                outcomes[check_library(req)] += 1
            else:
                for status in check_http(client, req):
                    outcomes[str(status)] += 1
        except Exception as exc:  # record and go on: the run reports every failure, not only the first
            outcomes["FAILED"] += 1
            opts = {key: req.get(key) for key in ("method", "tolerance", "directions", "mu", "weight")}
            failures.append(f"{type(exc).__name__}: {str(exc)[:300]}\n  k={k} {opts}\n  request: {str(req)[:400]}"
                            + "\n  " + traceback.format_exc().strip().splitlines()[-3])
            if save is not None:
                save.append({"target": target, "error": f"{type(exc).__name__}: {exc}", "request": req})

    t0 = time.monotonic()
    try:
        one()
    except (Budget, HypothesisException):
        pass
    finally:
        if client is not None:
            client.__exit__(None, None, None)
    n = sum(outcomes.values())
    print(f"{target}: {n} outcomes in {time.monotonic() - t0:.0f} s (seed {rng_seed}, cheap={cheap}): "
          + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())))
    for f in failures:
        print("  FAILURE " + f)
    return len(failures)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--examples", type=int, default=300, help="examples per target")
    ap.add_argument("--seconds", type=float, default=600.0, help="time budget per target")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--target", choices=["library", "http", "both"], default="both")
    ap.add_argument("--cheap", action="store_true", help="the restriction of make test (costly options: <= 4 contacts)")
    ap.add_argument("--save", type=Path, default=None, help="write each failing request here (JSON), to replay it")
    args = ap.parse_args()
    targets = ["library", "http"] if args.target == "both" else [args.target]
    print(f"python bench/fuzz.py --examples {args.examples} --seconds {args.seconds:g} --seed {args.seed}"
          f" --target {args.target}{' --cheap' if args.cheap else ''}")
    saved: list[dict] = []
    failed = sum(run(t, args.examples, args.seconds, args.seed, args.cheap, saved) for t in targets)
    print(f"failures: {failed}")
    if args.save is not None and saved:
        args.save.write_text(json.dumps(saved, indent=1))
        print(f"failing requests: {args.save}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
