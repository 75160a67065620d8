"""The compute side of the service: region cache, admission, deadlines, cancellation, metrics.

The solver is CPU-bound and synchronous, so a computation runs in a worker thread
(``anyio.to_thread.run_sync`` behind a :class:`anyio.CapacityLimiter`); the event loop keeps
answering ``/healthz`` meanwhile. Work that costs less than the hop to a thread and back
(~0.1-0.3 ms of CPU) is answered on the event loop instead: a cached region, and an
equilibrium test whose region is cached (one conic solve, on stances of at most
:data:`INLINE_CONTACTS` contacts). Such answers take no computation slot, so they are never
shed and cannot outlast a deadline.

Admission: a request is shed with 503 only when it could not finish within its deadline,
i.e. when the computations ahead of it in this process, at the recent compute time (an
exponential average), would outlast the deadline; ``max_in_flight`` is a hard bound on top
(memory). Past its deadline a request is answered with 504 and its computation is told to
stop (a :class:`threading.Event` checked between solves). The service never imports cvxpy.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

import anyio
import anyio.to_thread
import numpy as np
from prometheus_client import CollectorRegistry, Counter, Gauge
from pydantic import ValidationError

from app.cache import RegionCache, RegionEntry, dumps, signed_margin
from app.problems import ProblemError, solver_problem, stance_problem, validation_problem
from app.schemas import PAPER_STANCE, StanceRequest
from app.settings import Settings
from solver.errors import Cancelled, SolverFailure, StanceError
from solver.region import Region, compute_region
from solver.socp import SupportResult, SupportSolver, SupportStatus
from solver.stance import Stance
from solver.util import round12 as _r

__all__ = ["PlotMissing", "RegionEntry", "RegionService", "dumps", "region_dict", "signed_margin", "solver_request"]

T = TypeVar("T")

#: Weight of the newest computation in the recent compute time (an exponential average).
EWMA_WEIGHT = 0.1
#: Recent compute time assumed before anything was measured (s).
FIRST_ESTIMATE = 0.02
#: Most contacts of a stance whose equilibrium test runs on the event loop when its region is
#: cached: one solve takes ~0.1 ms at 3 contacts and ~0.2 ms at 16 (0.7 ms at 64), the order of
#: the thread hop it saves; a larger one takes a thread and keeps its deadline.
INLINE_CONTACTS = 16


def region_dict(region: Region, detail: str = "full") -> dict[str, Any]:
    """The region's JSON at the requested ``detail`` (``"full"`` or ``"summary"``)."""
    return region.to_dict(detail=detail)


def solver_request(request: Mapping[str, Any]) -> dict[str, Any]:
    """The part of a validated request the library reads (the stance and its options)."""
    return {k: v for k, v in request.items() if k not in ("detail", "mu_band")}  # mu_band: passed as a keyword


class PlotMissing(Exception):
    """SVG output was asked for but the plot extra (matplotlib) is not installed."""


class RegionService:
    """Computes regions and equilibria for the routes; one per application."""

    def __init__(self, settings: Settings, registry: CollectorRegistry) -> None:
        self.settings = settings
        self.cache = RegionCache(settings.cache_size, settings.cache_bytes)
        self._lock = threading.Lock()
        self.in_flight = 0
        self.units_in_flight = 0
        self.recent_seconds = FIRST_ESTIMATE  # wall time of one region's computation (exponential average)
        self.unit_interval = FIRST_ESTIMATE / settings.threads  # time between two regions done, while busy
        self._mark: float | None = None  # when the process became busy, then the last completion
        self._limiter: anyio.CapacityLimiter | None = None
        self._holders: OrderedDict[Any, tuple[threading.Lock, SupportSolver]] = OrderedDict()
        self._stances: OrderedDict[bytes, Stance] = OrderedDict()
        self.ready = False
        self.solves = Counter("stance_region_solves", "Conic solves (support queries and equilibrium tests).", registry=registry)
        self.failures = Counter("stance_region_solver_failures", "Solver failures answered as problems.", registry=registry)
        self.regions = Counter("stance_region_regions_computed", "Regions computed (cache misses).", registry=registry)
        self.cache_hits = Counter("stance_region_cache_hits", "Region cache hits.", registry=registry)
        self.rejected = Counter(
            "stance_region_rejected",
            "Computations refused (saturated: 503), shed (overloaded: 503) or past their deadline (deadline: 504).",
            ["reason"],
            registry=registry,
        )
        self.cancelled = Counter(
            "stance_region_cancelled", "Computations stopped by their cancel flag after a 504.", registry=registry
        )
        self.cache_gauge = Gauge(
            "stance_region_cache_bytes", "Bytes held by the region caches.", registry=registry, multiprocess_mode="livesum"
        )
        self.cache_entries = Gauge(
            "stance_region_cache_entries", "Regions in the caches.", registry=registry, multiprocess_mode="livesum"
        )
        self.inflight_gauge = Gauge(
            "stance_region_in_flight", "Computations running or queued.", registry=registry, multiprocess_mode="livesum"
        )

    # ------------------------------------------------------------------ admission and deadline
    @property
    def limiter(self) -> anyio.CapacityLimiter:
        """The per-process bound on solver threads (created inside the running event loop)."""
        if self._limiter is None:
            self._limiter = anyio.CapacityLimiter(self.settings.threads)
        return self._limiter

    def _admit(self, deadline: float, units: int) -> str | None:
        """Take a slot, or say why not: ``"saturated"`` (hard bound) or ``"overloaded"`` (would miss its deadline).

        ``units`` is the request's work in regions (a batch's length). Its finishing time is
        estimated twice, and the larger counts: from the recent compute time (the work ahead
        shared by the threads), and from the recent interval between two completions while
        busy, which also holds everything else the process does (the event loop's parsing
        and answers, other processes on the machine). A request that would start at once
        (fewer requests than threads in flight) is never shed, so the estimates always get
        new measurements.
        """
        s = self.settings
        with self._lock:
            if self.in_flight >= s.max_in_flight:
                return "saturated"
            ahead = self.units_in_flight
            finish = max(
                (ahead / s.threads + units) * self.recent_seconds, (ahead + units) * self.unit_interval
            )
            if self.in_flight >= s.threads and finish > deadline:
                return "overloaded"
            if self.in_flight == 0:
                self._mark = time.monotonic()
            self.in_flight += 1
            self.units_in_flight += units
        self.inflight_gauge.inc()
        return None

    def _leave(self, units: int, seconds: float | None) -> None:
        """Give the slot back; ``seconds`` (None if it never ran) updates the recent compute time per unit."""
        with self._lock:
            self.in_flight -= 1
            self.units_in_flight -= units
            if seconds is not None:
                self.recent_seconds += EWMA_WEIGHT * (seconds / units - self.recent_seconds)
                now = time.monotonic()
                if self._mark is not None:
                    self.unit_interval += EWMA_WEIGHT * ((now - self._mark) / units - self.unit_interval)
                self._mark = now
            if self.in_flight == 0:
                self._mark = None
        self.inflight_gauge.dec()

    def _refuse(self, reason: str, deadline: float) -> ProblemError:
        s = self.settings
        self.rejected.labels(reason).inc()
        with self._lock:
            ahead, recent = self.in_flight, max(self.recent_seconds / s.threads, self.unit_interval)
        if reason == "saturated":
            detail = f"{s.max_in_flight} computations are already running or queued in this process; retry later"
        else:
            detail = (
                f"{ahead} computations are ahead of this one, one done every {recent * 1e3:.0f} ms: it would not "
                f"finish within its deadline of {deadline:g} s; retry later"
            )
        return ProblemError(503, detail, headers={"Retry-After": str(s.retry_after_seconds)})

    async def run(self, fn: Callable[..., T], *args: Any, deadline: float | None = None, units: int = 1) -> T:
        """Run ``fn(*args, cancel)`` in a worker thread, admitted, bounded and with a deadline.

        ``cancel`` is a :class:`threading.Event` set when the deadline passes; the region
        computation checks it between solves and stops.

        Raises
        ------
        ProblemError
            503 when saturated or when the request could not meet its deadline, 504 past the deadline.
        """
        limit = self.settings.deadline_seconds if deadline is None else deadline
        units = max(1, units)
        refused = self._admit(limit, units)
        if refused is not None:
            raise self._refuse(refused, limit)
        state = {"started": False, "abandoned": False}
        lock = threading.Lock()
        cancel = threading.Event()

        def work() -> T:
            with lock:
                if state["abandoned"]:  # never started and the caller has left: do nothing
                    return None  # type: ignore[return-value]
                state["started"] = True
            t0 = time.perf_counter()
            try:
                return fn(*args, cancel)
            except BaseException as exc:
                if isinstance(exc, Cancelled):
                    self.cancelled.inc()
                raise
            finally:
                self._leave(units, time.perf_counter() - t0)

        try:
            with anyio.fail_after(limit):
                return await anyio.to_thread.run_sync(work, abandon_on_cancel=True, limiter=self.limiter)
        except TimeoutError:
            cancel.set()
            self.rejected.labels("deadline").inc()
            raise ProblemError(
                504, f"the computation exceeded its deadline of {limit:g} s; try a coarser tolerance"
            ) from None
        finally:
            with lock:
                if not state["started"]:
                    state["abandoned"] = True
                    self._leave(units, None)

    # ------------------------------------------------------------------ computations (threads)
    def check_limits(self, request: Mapping[str, Any]) -> None:
        """The service's own limits (settings may lower the library's); :class:`StanceError` names the field."""
        s = self.settings
        n = len(request.get("contacts") or ())
        if n > s.max_contacts:
            raise StanceError(f"this service takes at most {s.max_contacts} contacts, got {n}; split it", "/contacts")
        d = request.get("directions")
        if d is not None and d > s.max_directions:
            raise StanceError(f"this service takes at most {s.max_directions} directions, got {d}", "/directions")

    def region_entry(
        self,
        request: Mapping[str, Any],
        method: str | None = None,
        stance: Stance | None = None,
        cancel: threading.Event | None = None,
        detail: str | None = None,
    ) -> RegionEntry:
        """The region of a validated request (dict), from the cache when possible."""
        self.check_limits(request)
        if stance is None:
            stance = self.stance_of(request)
        key = self._key(stance, request, method, detail)
        hit = self._hit(key)
        if hit is not None:
            return hit
        try:
            region = compute_region(
                stance,
                tolerance=request.get("tolerance"),
                directions=request.get("directions"),
                method=key[-2],
                mu_band=request.get("mu_band"),
                cancel=cancel,
            )
        except SolverFailure:
            self.failures.inc()
            raise
        d = region_dict(region, key[-1])
        if region.socp is not None:
            self.solves.inc(region.socp.solves)
        self.regions.inc()
        entry = RegionEntry.of(d)
        self._keep(key, entry)
        return entry

    def cached(self, request: Mapping[str, Any]) -> RegionEntry | None:
        """The region of a validated request if it is cached (no solve: for the event loop), else None.

        Raises
        ------
        StanceError
            As :meth:`region_entry` would, for a stance over the service's limits or invalid.
        """
        self.check_limits(request)
        return self._hit(self._key(self.stance_of(request), request, None, None))

    def stance_of(self, request: Mapping[str, Any]) -> Stance:
        """The request's :class:`Stance`, kept per stance fields (LRU, as many as the region cache).

        Building one validates and normalises its arrays (~40-100 us); an equilibrium request
        repeats the stance of the last with another COM, and a kept stance also keeps the
        geometry its region and solver set-up derive from it (its ``_cache``).
        """
        fields = dumps((request.get("contacts"), request.get("mu"), request.get("weight")))
        with self._lock:
            stance = self._stances.get(fields)
            if stance is not None:
                self._stances.move_to_end(fields)
                return stance
        stance = Stance.from_dict(solver_request(request))
        with self._lock:
            self._stances[fields] = stance
            while len(self._stances) > max(self.settings.cache_size, 1):
                self._stances.popitem(last=False)
        return stance

    def _hit(self, key: Any) -> RegionEntry | None:
        hit = self.cache.get(key)
        if hit is None:
            return None
        self.cache_hits.inc()
        return hit.copy(True)

    def _keep(self, key: Any, entry: RegionEntry) -> None:
        self.cache.put(key, entry)
        self.cache_gauge.set(self.cache.nbytes)
        self.cache_entries.set(len(self.cache))

    @staticmethod
    def _key(stance: Stance, request: Mapping[str, Any], method: str | None, detail: str | None) -> tuple[Any, ...]:
        """The canonical stance (normalised normals, per-contact mu) and the options that matter."""
        return (
            stance.canonical_key(),
            request.get("tolerance"),
            request.get("directions"),
            request.get("mu_band"),
            method or request.get("method") or "both",
            detail or request.get("detail") or "full",
        )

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

    def region(self, request: Mapping[str, Any], cancel: threading.Event | None = None) -> RegionEntry:
        """The region of a validated request (the signature :meth:`run` calls)."""
        return self.region_entry(request, cancel=cancel)

    def svg(self, request: Mapping[str, Any], cancel: threading.Event | None = None) -> str:
        """The region drawn as SVG (kept with the cached entry); :class:`PlotMissing` without the plot extra."""
        try:
            from solver.plot import region_svg
        except ImportError as exc:
            raise PlotMissing(str(exc)) from exc

        entry = self.region_entry(request, cancel=cancel)
        if entry.svg is None:
            stance = self.stance_of(request)
            # the request draws contacts, normals and cones
            entry.svg = region_svg(entry.region, solver_request(request))
            self._keep(self._key(stance, request, None, None), entry)  # re-measured with its picture
        return entry.svg

    def equilibrium(self, request: Mapping[str, Any], cancel: threading.Event | None = None) -> dict[str, Any]:
        """Whether the COM holds (one solve) and its margin (from the cached SOCP region)."""
        self.check_limits(request)
        stance = self.stance_of(request)
        key = self._key(stance, request, "socp", "summary")
        entry = self._hit(key)
        com = np.asarray(request["com"], dtype=np.float64)
        lock, solver = self._holder(stance, key, com)
        with lock:  # a Clarabel solver is not shared between threads at once
            res = solver.hold(com)
        self._check(res)
        if entry is None:
            entry = self.region_entry(request, method="socp", stance=stance, cancel=cancel, detail="summary")
        return self._answer(entry, com, res)

    def equilibrium_cached(self, request: Mapping[str, Any]) -> dict[str, Any] | None:
        """:meth:`equilibrium` for the event loop, or None when it should take a thread.

        None when the stance's region is not cached (computing it takes milliseconds), when the
        stance has more than :data:`INLINE_CONTACTS` contacts, or when its solver is in use by
        a thread (the event loop never waits for a lock).
        """
        self.check_limits(request)
        stance = self.stance_of(request)
        if stance.k > INLINE_CONTACTS:
            return None
        key = self._key(stance, request, "socp", "summary")
        entry = self.cache.get(key)
        if entry is None:
            return None
        com = np.asarray(request["com"], dtype=np.float64)
        lock, solver = self._holder(stance, key, com)
        if not lock.acquire(blocking=False):
            return None
        try:
            res = solver.hold(com)
        finally:
            lock.release()
        self.cache_hits.inc()  # counted here: a request handed to a thread is counted there
        self._check(res)
        return self._answer(entry, com, res)

    def _check(self, res: SupportResult) -> None:
        """Count the solve; :class:`SolverFailure` when it failed."""
        self.solves.inc()
        if res.status is SupportStatus.FAILED:
            self.failures.inc()
            raise SolverFailure("Clarabel could not decide whether this centre of mass balances (after a retry)")

    def _answer(self, entry: RegionEntry, com: Any, res: SupportResult) -> dict[str, Any]:
        """The equilibrium answer from the test's result and the region's cached entry."""
        holds = res.status is SupportStatus.OPTIMAL
        socp, status = entry.socp, entry.status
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

    def batch(self, stances: Sequence[Any], cancel: threading.Event | None = None) -> bytes:
        """``{"results": [...]}`` as bytes: a region or a problem object per stance, in order."""
        parts: list[bytes] = []
        for i, item in enumerate(stances):
            if cancel is not None and cancel.is_set():
                break
            parts.append(self.batch_item(item, ("stances", i), cancel))
        return b'{"results":[' + b",".join(parts) + b"]}"

    def batch_item(self, item: Any, prefix: Sequence[Any], cancel: threading.Event | None = None) -> bytes:
        """One batch result as JSON bytes (the region, or a problem object)."""
        try:
            req = StanceRequest.model_validate(item).model_dump(exclude_none=True)
            return self.region_entry(req, cancel=cancel).body
        except ValidationError as exc:
            return dumps(validation_problem(exc.errors(), prefix=prefix))
        except StanceError as exc:
            return dumps(stance_problem(exc, prefix="".join(f"/{p}" for p in prefix)))
        except SolverFailure as exc:
            return dumps(solver_problem(exc))

    def rays(self, request: Mapping[str, Any], cancel: threading.Event | None = None) -> dict[str, Any]:
        """Ray queries of a validated ``RaysRequest`` (dict): one conic solve per ray and per band side."""
        from app.rays import compute_rays

        try:
            res = compute_rays(request)
        except SolverFailure:
            self.failures.inc()
            raise
        self.solves.inc(res.solves)
        return res.to_dict()

    def warm(self, cancel: threading.Event | None = None) -> float:
        """Compute the paper example once (imports, solver set-up, cache); returns seconds."""
        t0 = time.perf_counter()
        self.region_entry(StanceRequest.model_validate(PAPER_STANCE).model_dump(exclude_none=True))
        return time.perf_counter() - t0
