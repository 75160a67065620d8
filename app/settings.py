"""Service settings, read from the environment (prefix ``STANCE_REGION_``)."""

from __future__ import annotations

from functools import lru_cache

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

__all__ = ["Settings", "get_settings"]


class Settings(BaseSettings):
    """Limits and knobs of the HTTP service.

    Every field can be set by an environment variable named ``STANCE_REGION_`` plus the field
    name in upper case, e.g. ``STANCE_REGION_DEADLINE_SECONDS=0.5``.
    """

    model_config = SettingsConfigDict(env_prefix="STANCE_REGION_", extra="ignore", frozen=True)

    max_body_bytes: int = Field(1 << 20, ge=1, description="Largest request body accepted (bytes); larger is 413.")
    max_batch: int = Field(1000, ge=1, description="Most stances in one POST /v1/regions/batch.")
    deadline_seconds: float = Field(
        2.0, gt=0, allow_inf_nan=False, description="Compute deadline of one region or equilibrium request (s); 504."
    )
    batch_deadline_seconds: float = Field(
        60.0, gt=0, allow_inf_nan=False, description="Compute deadline of one batch request (s); 504."
    )
    max_in_flight: int = Field(
        8, ge=0, description="Computations per process running or queued at once; beyond it 503 with Retry-After."
    )
    threads: int = Field(2, ge=1, description="Worker threads per process that run the solver.")
    retry_after_seconds: int = Field(1, ge=0, description="Retry-After sent with 503 (s).")
    cache_size: int = Field(256, ge=0, description="Regions kept per process in the LRU cache (0: no cache).")
    warm: bool = Field(True, description="Compute the paper example once at start-up before /readyz says ready.")


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process's settings (cached; tests override it or pass settings to ``create_app``)."""
    return Settings()
