"""Service settings, read from the environment (prefix ``STANCE_REGION_``).

Every limit the service enforces on a request is here (the library's own hard limits, in
:mod:`solver.options` and :mod:`solver.stance`, are the ceilings these may lower).
"""

from __future__ import annotations

from functools import lru_cache

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from solver.options import MAX_DIRECTIONS, MIN_DIRECTIONS
from solver.stance import MAX_CONTACTS

__all__ = ["Settings", "get_settings"]


class Settings(BaseSettings):
    """Limits and knobs of the HTTP service.

    Every field can be set by an environment variable named ``STANCE_REGION_`` plus the field
    name in upper case, e.g. ``STANCE_REGION_DEADLINE_SECONDS=0.5``.
    """

    model_config = SettingsConfigDict(env_prefix="STANCE_REGION_", extra="ignore", frozen=True)

    # ---- what one request may hold
    max_body_bytes: int = Field(1 << 20, ge=1, description="Largest request body accepted (bytes); larger is 413.")
    max_drain_bytes: int = Field(
        16 << 20,
        ge=0,
        description="An over-size body up to this many bytes is read and discarded before the 413, so the client "
        "reads the answer instead of a connection reset; a larger one is answered 413 and the connection closed.",
    )
    max_json_depth: int = Field(32, ge=2, description="Deepest nesting of JSON arrays and objects in a body; deeper is 400.")
    max_contacts: int = Field(
        MAX_CONTACTS, ge=1, le=MAX_CONTACTS, description="Most contacts in one stance (at most the library's limit); 422."
    )
    max_directions: int = Field(
        MAX_DIRECTIONS,
        ge=MIN_DIRECTIONS,
        le=MAX_DIRECTIONS,
        description="Largest 'directions' option (at most the library's limit); 422.",
    )
    max_batch: int = Field(1000, ge=1, description="Most stances in one POST /v1/regions/batch.")
    # ---- time and load
    deadline_seconds: float = Field(
        2.0, gt=0, allow_inf_nan=False, description="Compute deadline of one region or equilibrium request (s); 504."
    )
    batch_deadline_seconds: float = Field(
        60.0, gt=0, allow_inf_nan=False, description="Compute deadline of one batch request (s); 504."
    )
    max_in_flight: int = Field(
        64,
        ge=0,
        description="Hard bound on computations per process running or queued at once; beyond it 503. Below it a "
        "request is shed (503) only when the work queued ahead of it, at the recent compute time, would outlast "
        "its deadline.",
    )
    threads: int = Field(2, ge=1, description="Worker threads per process that run the solver.")
    retry_after_seconds: int = Field(1, ge=0, description="Retry-After sent with 503 (s).")
    # ---- memory
    cache_size: int = Field(128, ge=0, description="Regions kept per process in the LRU cache (0: no cache).")
    cache_bytes: int = Field(
        16 << 20, ge=0, description="Bytes of region JSON (and pictures) kept per process in the cache, at most."
    )
    warm: bool = Field(True, description="Compute the paper example once at start-up before /readyz says ready.")


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process's settings (cached; tests override it or pass settings to ``create_app``)."""
    return Settings()
