"""The compute side of the service: regions and equilibria from the cache or computed, with their metrics.

Computations run in worker threads, admitted and with a deadline (:class:`app.admission.Admission`,
which :class:`RegionService` extends). Work that costs less than the hop to a thread and back
(~0.1-0.3 ms of CPU) is answered on the event loop instead: a cached region, and an
equilibrium test whose region is cached (decided by the region, or one conic solve on stances of
at most :data:`~app.equilibrium.INLINE_CONTACTS` contacts). Such answers take no computation slot,
so they are never shed and cannot outlast a deadline. The service never imports cvxpy.

Layout: :mod:`app.admission` (slots, shedding, deadlines), :mod:`app.cache` (the region cache,
its entries, JSON), :mod:`app.equilibrium` (equilibrium solvers and answers), and this module,
which keys the cache and counts the work.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from prometheus_client import CollectorRegistry, Counter, Gauge
from pydantic import ValidationError

from app.admission import Admission
from app.cache import Lru, RegionCache, RegionEntry, dumps, signed_margin
from app.equilibrium import INLINE_CONTACTS, SolverPool, answer, decided
from app.problems import solver_problem, stance_problem, validation_problem
from app.schemas import PAPER_STANCE, StanceRequest
from app.settings import Settings
from solver.corner_forces import CornerForces
from solver.errors import SolverFailure, StanceError
from solver.region import Region, compute_region
from solver.socp import SupportResult, SupportStatus
from solver.stance import Stance

__all__ = [
    "INLINE_CONTACTS",
    "PlotMissing",
    "RegionEntry",
    "RegionService",
    "dumps",
    "region_dict",
    "signed_margin",
    "solver_request",
]


def region_dict(region: Region, detail: str = "full") -> dict[str, Any]:
    """The region's JSON at the requested ``detail`` (``"full"`` or ``"summary"``)."""
    return region.to_dict(detail=detail)


def solver_request(request: Mapping[str, Any]) -> dict[str, Any]:
    """The part of a validated request the library reads (the stance and its options)."""
    return {k: v for k, v in request.items() if k not in ("detail", "mu_band")}  # mu_band: passed as a keyword


class PlotMissing(Exception):
    """SVG output was asked for but the plot extra (matplotlib) is not installed."""


class RegionService(Admission):
    """Computes regions and equilibria for the routes; one per application."""

    def __init__(self, settings: Settings, registry: CollectorRegistry) -> None:
        super().__init__(settings, registry)
        self.cache = RegionCache(settings.cache_size, settings.cache_bytes)
        self._stances: Lru[Stance] = Lru(settings.cache_size)
        self._solvers = SolverPool(settings.cache_size)
        self.ready = False
        self.solves = Counter("stance_region_solves", "Conic solves (support queries and equilibrium tests).", registry=registry)
        self.failures = Counter("stance_region_solver_failures", "Solver failures answered as problems.", registry=registry)
        self.regions = Counter("stance_region_regions_computed", "Regions computed (cache misses).", registry=registry)
        self.cache_hits = Counter("stance_region_cache_hits", "Region cache hits.", registry=registry)
        self.decided = Counter(
            "stance_region_equilibria_decided", "Equilibrium tests decided by the cached region, without a solve.",
            registry=registry,
        )
        self.cache_gauge = Gauge(
            "stance_region_cache_bytes", "Bytes held by the region caches.", registry=registry, multiprocess_mode="livesum"
        )
        self.cache_entries = Gauge(
            "stance_region_cache_entries", "Regions in the caches.", registry=registry, multiprocess_mode="livesum"
        )

    # ------------------------------------------------------------------ regions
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
        # the corners' forces only for the entries equilibrium tests read (their key: socp, summary)
        corners = CornerForces.of(region.socp, stance) if region.socp is not None and key[-2:] == (
            "socp", "summary") else None
        entry = RegionEntry.of(d, corners)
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
        stance = self._stances.get(fields)
        if stance is None:
            stance = self._stances.put(fields, Stance.from_dict(solver_request(request)))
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

    # ------------------------------------------------------------------ equilibria
    def equilibrium(self, request: Mapping[str, Any], cancel: threading.Event | None = None) -> dict[str, Any]:
        """Whether the COM holds (decided by the stance's SOCP region, else one solve) and its margin."""
        self.check_limits(request)
        stance = self.stance_of(request)
        key = self._key(stance, request, "socp", "summary")
        entry = self._hit(key)
        if entry is None:
            entry = self.region_entry(request, method="socp", stance=stance, cancel=cancel, detail="summary")
        com = np.asarray(request["com"], dtype=np.float64)
        out = decided(entry, com, stance)
        if out is not None:
            self.decided.inc()
            return out
        lock, solver = self._solvers.get(stance, key, com)
        with lock:
            res = solver.hold(com)
        self._check(res)
        return answer(entry, com, res)

    def equilibrium_cached(self, request: Mapping[str, Any]) -> dict[str, Any] | None:
        """:meth:`equilibrium` for the event loop, or None when it should take a thread.

        None when the stance's region is not cached (computing it takes milliseconds), and, when
        the region does not decide the test, when the stance has more than
        :data:`~app.equilibrium.INLINE_CONTACTS` contacts or its solver is in use by a thread (the
        event loop never waits for a lock).
        """
        self.check_limits(request)
        stance = self.stance_of(request)
        key = self._key(stance, request, "socp", "summary")
        entry = self.cache.get(key)
        if entry is None:
            return None
        com = np.asarray(request["com"], dtype=np.float64)
        out = decided(entry, com, stance)
        if out is not None:
            self.cache_hits.inc()
            self.decided.inc()
            return out
        if stance.k > INLINE_CONTACTS:
            return None
        lock, solver = self._solvers.get(stance, key, com)
        if not lock.acquire(blocking=False):
            return None
        try:
            res = solver.hold(com)
        finally:
            lock.release()
        self.cache_hits.inc()  # counted here: a request handed to a thread is counted there
        self._check(res)
        return answer(entry, com, res)

    def _check(self, res: SupportResult) -> None:
        """Count the solve; :class:`SolverFailure` when it failed."""
        self.solves.inc()
        if res.status is SupportStatus.FAILED:
            self.failures.inc()
            raise SolverFailure("Clarabel could not decide whether this centre of mass balances (after a retry)")

    # ------------------------------------------------------------------ batches, rays, warm-up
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
