"""Admission, deadlines and cancellation of the service's computations (worker threads).

The solver is CPU-bound and synchronous, so a computation runs in a worker thread
(``anyio.to_thread.run_sync`` behind a :class:`anyio.CapacityLimiter`); the event loop keeps
answering ``/healthz`` meanwhile.

A request is shed with 503 only when it could not finish within its deadline, i.e. when the
computations ahead of it in this process, at the recent compute time (an exponential
average), would outlast the deadline; ``max_in_flight`` is a hard bound on top (memory). Past
its deadline a request is answered with 504 and its computation is told to stop (a
:class:`threading.Event` checked between solves).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

import anyio
import anyio.to_thread
from prometheus_client import CollectorRegistry, Counter, Gauge

from app.problems import ProblemError
from app.settings import Settings
from solver.errors import Cancelled

__all__ = ["EWMA_WEIGHT", "FIRST_ESTIMATE", "Admission"]

T = TypeVar("T")

#: Weight of the newest computation in the recent compute time (an exponential average).
EWMA_WEIGHT = 0.1
#: Recent compute time assumed before anything was measured (s).
FIRST_ESTIMATE = 0.02


class Admission:
    """Computation slots of one process: who may start, who is shed, and the deadline of each."""

    def __init__(self, settings: Settings, registry: CollectorRegistry) -> None:
        self.settings = settings
        self._lock = threading.Lock()
        self.in_flight = 0
        self.units_in_flight = 0
        self.recent_seconds = FIRST_ESTIMATE  # wall time of one region's computation (exponential average)
        self.unit_interval = FIRST_ESTIMATE / settings.threads  # time between two regions done, while busy
        self._mark: float | None = None  # when the process became busy, then the last completion
        self._limiter: anyio.CapacityLimiter | None = None
        self.rejected = Counter(
            "stance_region_rejected",
            "Computations refused (saturated: 503), shed (overloaded: 503) or past their deadline (deadline: 504).",
            ["reason"],
            registry=registry,
        )
        self.cancelled = Counter(
            "stance_region_cancelled", "Computations stopped by their cancel flag after a 504.", registry=registry
        )
        self.inflight_gauge = Gauge(
            "stance_region_in_flight", "Computations running or queued.", registry=registry, multiprocess_mode="livesum"
        )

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
