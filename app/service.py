"""The compute side of the service: region cache, bounded in-flight work, deadlines, metrics.

The solver is CPU-bound and synchronous, so every computation runs in a worker thread
(``anyio.to_thread.run_sync`` behind a :class:`anyio.CapacityLimiter`); the event loop keeps
answering ``/healthz`` meanwhile. At most ``max_in_flight`` computations per process are
running or queued; the next one is refused with 503. A computation that outlives its
deadline is answered with 504; its thread is abandoned but still counts as in flight until
it ends, so abandoned work cannot pile up beyond the bound. The service never imports cvxpy.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import anyio
import anyio.to_thread
import numpy as np
from prometheus_client import CollectorRegistry, Counter, Gauge
from pydantic import ValidationError

from app.problems import ProblemError, solver_problem, stance_problem, validation_problem
from app.schemas import PAPER_STANCE, StanceRequest
from app.settings import Settings
from solver.errors import SolverFailure, StanceError
from solver.region import compute_region
from solver.socp import SupportSolver, SupportStatus
from solver.stance import Stance
from solver.util import round12 as _r

__all__ = ["RegionEntry", "RegionService", "dumps", "signed_margin"]

T = TypeVar("T")


def _clean(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def dumps(obj: Any) -> bytes:
    """Compact JSON; a non-finite float (never expected) becomes null rather than invalid JSON."""
    try:
        return json.dumps(obj, allow_nan=False, separators=(",", ":")).encode()
    except ValueError:
        return json.dumps(_clean(obj), allow_nan=False, separators=(",", ":")).encode()


def signed_margin(polygon: Sequence[Sequence[float]], com: Sequence[float]) -> float:
    """Signed distance (m) from ``com`` to the boundary of a convex polygon, positive inside.

    A polygon of one or two points (no interior) gives minus the distance to it.

    Examples
    --------
    >>> signed_margin([[0, 0], [2, 0], [2, 2], [0, 2]], [0.5, 1.0])
    0.5
    >>> signed_margin([[0, 0], [2, 0], [2, 2], [0, 2]], [3.0, 1.0])
    -1.0
    >>> signed_margin([[0, 0], [2, 0]], [1.0, 1.0])
    -1.0
    """
    from shapely.geometry import LineString, Point, Polygon

    p = Point(float(com[0]), float(com[1]))
    pts = [(float(a), float(b)) for a, b in polygon]
    if len(pts) >= 3:
        poly = Polygon(pts)
        d = float(poly.exterior.distance(p))
        return d if poly.covers(p) else -d
    if len(pts) == 2:
        return -float(LineString(pts).distance(p))
    if len(pts) == 1:
        return -float(Point(pts[0]).distance(p))
    raise ValueError("empty polygon")


@dataclass
class RegionEntry:
    """A computed region: its JSON and serialised bytes."""

    region: dict[str, Any]
    body: bytes
    hit: bool = False
    svg: str | None = field(default=None, repr=False)
    _shape: list[Any] = field(default_factory=list, repr=False)  # shared by the cache's copies

    def margin(self, com: Any) -> float:
        """Signed distance (m) from ``com`` to the SOCP polygon's boundary, positive inside."""
        polygon = self.region["socp"]["polygon"]
        if len(polygon) < 3:
            return signed_margin(polygon, com)
        if not self._shape:
            from shapely import prepared
            from shapely.geometry import Polygon

            poly = Polygon(polygon)
            self._shape.append((poly.exterior, prepared.prep(poly)))
        from shapely.geometry import Point

        ring, prep = self._shape[0]
        p = Point(float(com[0]), float(com[1]))
        d = float(ring.distance(p))
        return d if prep.covers(p) else -d


class _LRU:
    def __init__(self, size: int) -> None:
        self.size = size
        self._d: OrderedDict[Any, RegionEntry] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: Any) -> RegionEntry | None:
        if self.size <= 0:
            return None
        with self._lock:
            e = self._d.get(key)
            if e is not None:
                self._d.move_to_end(key)
            return e

    def put(self, key: Any, entry: RegionEntry) -> None:
        if self.size <= 0:
            return
        with self._lock:
            self._d[key] = entry
            self._d.move_to_end(key)
            while len(self._d) > self.size:
                self._d.popitem(last=False)

    def __len__(self) -> int:
        return len(self._d)


class RegionService:
    """Computes regions and equilibria for the routes; one per application."""

    def __init__(self, settings: Settings, registry: CollectorRegistry) -> None:
        self.settings = settings
        self.cache = _LRU(settings.cache_size)
        self._lock = threading.Lock()
        self.in_flight = 0
        self._limiter: anyio.CapacityLimiter | None = None
        self._holders: OrderedDict[Any, tuple[threading.Lock, SupportSolver]] = OrderedDict()
        self.ready = False
        self.solves = Counter("stance_region_solves", "Conic solves (support queries and equilibrium tests).", registry=registry)
        self.failures = Counter("stance_region_solver_failures", "Solver failures answered as problems.", registry=registry)
        self.regions = Counter("stance_region_regions_computed", "Regions computed (cache misses).", registry=registry)
        self.cache_hits = Counter("stance_region_cache_hits", "Region cache hits.", registry=registry)
        self.rejected = Counter(
            "stance_region_rejected", "Computations refused (503) or timed out (504).", ["reason"], registry=registry
        )
        self.inflight_gauge = Gauge("stance_region_in_flight", "Computations running or queued.", registry=registry)

    # ------------------------------------------------------------------ gate and deadline
    @property
    def limiter(self) -> anyio.CapacityLimiter:
        """The per-process bound on solver threads (created inside the running event loop)."""
        if self._limiter is None:
            self._limiter = anyio.CapacityLimiter(self.settings.threads)
        return self._limiter

    def _enter(self) -> bool:
        with self._lock:
            if self.in_flight >= self.settings.max_in_flight:
                return False
            self.in_flight += 1
        self.inflight_gauge.inc()
        return True

    def _leave(self) -> None:
        with self._lock:
            self.in_flight -= 1
        self.inflight_gauge.dec()

    async def run(self, fn: Callable[..., T], *args: Any, deadline: float | None = None) -> T:
        """Run ``fn(*args, cancelled)`` in a worker thread, bounded and with a deadline.

        ``cancelled`` is a :class:`threading.Event` set when the deadline passes, for work
        that can stop early (batches).

        Raises
        ------
        ProblemError
            503 when saturated, 504 past the deadline.
        """
        s = self.settings
        if not self._enter():
            self.rejected.labels("saturated").inc()
            raise ProblemError(
                503,
                f"{s.max_in_flight} computations are already in progress in this process; retry later",
                headers={"Retry-After": str(s.retry_after_seconds)},
            )
        state = {"started": False, "cancelled": False}
        lock = threading.Lock()
        cancelled = threading.Event()

        def work() -> T:
            with lock:
                if state["cancelled"]:  # never started and the caller has left: do nothing
                    return None  # type: ignore[return-value]
                state["started"] = True
            try:
                return fn(*args, cancelled)
            finally:
                self._leave()

        limit = s.deadline_seconds if deadline is None else deadline
        try:
            with anyio.fail_after(limit):
                return await anyio.to_thread.run_sync(work, abandon_on_cancel=True, limiter=self.limiter)
        except TimeoutError:
            cancelled.set()
            self.rejected.labels("deadline").inc()
            raise ProblemError(
                504, f"the computation exceeded its deadline of {limit:g} s; try a coarser tolerance"
            ) from None
        finally:
            with lock:
                if not state["started"]:
                    state["cancelled"] = True
                    self._leave()

    # ------------------------------------------------------------------ computations (threads)
    def region_entry(
        self, request: Mapping[str, Any], method: str | None = None, stance: Stance | None = None
    ) -> RegionEntry:
        """The region of a validated request (dict), from the cache when possible."""
        if stance is None:
            stance = Stance.from_dict(request)
        key = self._key(stance, request, method)
        hit = self.cache.get(key)
        if hit is not None:
            self.cache_hits.inc()
            return RegionEntry(hit.region, hit.body, True, hit.svg, hit._shape)
        try:
            region = compute_region(
                stance, tolerance=request.get("tolerance"), directions=request.get("directions"), method=key[-1]
            )
        except SolverFailure:
            self.failures.inc()
            raise
        d = region.to_dict()
        if region.socp is not None:
            self.solves.inc(region.socp.solves)
        self.regions.inc()
        entry = RegionEntry(d, dumps(d))
        self.cache.put(key, entry)
        return entry

    @staticmethod
    def _key(stance: Stance, request: Mapping[str, Any], method: str | None) -> tuple[Any, ...]:
        """The canonical stance (normalised normals, per-contact mu) and the options that matter."""
        canon = stance.canonical_key()
        return (canon, request.get("tolerance"), request.get("directions"), method or request.get("method") or "both")

    def _holder(self, stance: Stance, key: tuple[Any, ...], com: Any) -> tuple[threading.Lock, SupportSolver]:
        """One equilibrium solver per cached stance: a new COM only changes ``b``."""
        with self._lock:
            holder = self._holders.get(key)
            if holder is not None:
                self._holders.move_to_end(key)
                return holder
        holder = (threading.Lock(), SupportSolver(stance, com=com))
        with self._lock:
            self._holders[key] = holder
            while len(self._holders) > max(self.settings.cache_size, 1):
                self._holders.popitem(last=False)
        return holder

    def region(self, request: Mapping[str, Any], cancelled: threading.Event | None = None) -> RegionEntry:
        """The region of a validated request (the signature :meth:`run` calls)."""
        return self.region_entry(request)

    def equilibrium(self, request: Mapping[str, Any], cancelled: threading.Event | None = None) -> dict[str, Any]:
        """Whether the COM holds (one solve) and its margin (from the cached SOCP region)."""
        stance = Stance.from_dict(request)
        com = np.asarray(request["com"], dtype=np.float64)
        lock, solver = self._holder(stance, self._key(stance, request, "socp"), com)
        with lock:  # a Clarabel solver is not shared between threads at once
            res = solver.hold(com)
        self.solves.inc()
        if res.status is SupportStatus.FAILED:
            self.failures.inc()
            raise SolverFailure("Clarabel could not decide whether this centre of mass balances (after a retry)")
        holds = res.status is SupportStatus.OPTIMAL
        entry = self.region_entry(request, method="socp", stance=stance)
        socp = entry.region["socp"]
        status = entry.region["status"]
        out: dict[str, Any] = {
            "holds": holds,
            "forces": [[_r(v) for v in row] for row in res.forces] if holds and res.forces is not None else None,
            "contact_states": [s.value for s in res.states] if holds else None,
            "margin": None,
            "margin_bound": socp.get("hausdorff_bound"),
            "margin_note": None,
            "region_status": status,
        }
        if status == "empty":
            out["margin_note"] = "the region is empty: no centre of mass balances this stance"
            return out
        out["margin"] = _r(entry.margin(com))
        if status == "unbounded":
            out["margin_note"] = (
                "the region is unbounded: the margin is relative to the region clipped to the box "
                f"{socp['clip_box']} (m), whose sides are not true boundary"
            )
        elif status == "degenerate":
            out["margin_note"] = "the region has no interior: the margin is minus the distance to it"
        if not socp.get("converged", True):
            note = "the region did not reach its tolerance; margin_bound is the bound it certified"
            out["margin_note"] = note if out["margin_note"] is None else out["margin_note"] + "; " + note
        return out

    def batch(self, stances: Sequence[Any], cancelled: threading.Event | None = None) -> bytes:
        """``{"results": [...]}`` as bytes: a region or a problem object per stance, in order."""
        parts: list[bytes] = []
        for i, item in enumerate(stances):
            if cancelled is not None and cancelled.is_set():
                break
            parts.append(self.batch_item(item, ("stances", i)))
        return b'{"results":[' + b",".join(parts) + b"]}"

    def batch_item(self, item: Any, prefix: Sequence[Any]) -> bytes:
        """One batch result as JSON bytes (the region, or a problem object)."""
        try:
            req = StanceRequest.model_validate(item).model_dump(exclude_none=True)
            return self.region_entry(req).body
        except ValidationError as exc:
            return dumps(validation_problem(exc.errors(), prefix=prefix))
        except StanceError as exc:
            return dumps(stance_problem(exc, prefix="".join(f"/{p}" for p in prefix)))
        except SolverFailure as exc:
            return dumps(solver_problem(exc))

    def warm(self, cancelled: threading.Event | None = None) -> float:
        """Compute the paper example once (imports, solver set-up, cache); returns seconds."""
        t0 = time.perf_counter()
        self.region_entry(StanceRequest.model_validate(PAPER_STANCE).model_dump(exclude_none=True))
        return time.perf_counter() - t0
