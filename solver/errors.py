"""The exception hierarchy of :mod:`solver`.

Every error raised on purpose by the package derives from :class:`StanceRegionError`,
so a caller can catch one type; third-party errors are wrapped with ``raise ... from``.
"""

from __future__ import annotations

__all__ = ["StanceRegionError", "StanceError", "SolverFailure", "Cancelled"]


class StanceRegionError(Exception):
    """Base class of every error this package raises on purpose."""


class StanceError(StanceRegionError, ValueError):
    """The stance is invalid: the message names the contact, the field and the value.

    Parameters
    ----------
    message
        What is wrong and what to do about it.
    field
        A JSON-pointer-like path to the offending field, e.g. ``"/contacts/2/normal"``,
        so that the HTTP layer can point at it.
    """

    def __init__(self, message: str, field: str = "") -> None:
        super().__init__(message)
        self.field = field


class SolverFailure(StanceRegionError, RuntimeError):
    """The conic solver could not produce a trustworthy answer (after one retry)."""


class Cancelled(StanceRegionError):
    """The caller cancelled the computation (its ``cancel`` event was set between two solves)."""
