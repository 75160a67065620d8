"""Shared pieces of the routers: declared error responses and content negotiation."""

from __future__ import annotations

from typing import Any

from app.problems import TITLES
from app.schemas import Problem

__all__ = ["problem_responses", "negotiate"]

_DESCRIPTIONS = {
    400: "Malformed JSON or a missing body.",
    406: "The Accept header asks for a representation the service cannot produce.",
    413: "The body is larger than the configured limit (default 1 MiB).",
    415: "The body is not application/json.",
    422: "Invalid stance: errors[] holds a JSON pointer per invalid field; also solver failures.",
    503: "Too many computations in progress in this process; retry after Retry-After seconds.",
    504: "The computation exceeded its deadline (default 2 s).",
}


def problem_responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """``responses=`` entries for error codes, as problem details (media type fixed in the spec)."""
    out: dict[int | str, dict[str, Any]] = {}
    for code in codes:
        entry: dict[str, Any] = {"model": Problem, "description": _DESCRIPTIONS.get(code, TITLES.get(code, "Error"))}
        if code == 503:
            entry["headers"] = {
                "Retry-After": {"description": "Seconds to wait before retrying.", "schema": {"type": "integer"}}
            }
        out[code] = entry
    return out


def _ranges(accept: str) -> list[tuple[str, float]]:
    out = []
    for part in accept.split(","):
        fields = [f.strip() for f in part.split(";")]
        media = fields[0].lower()
        if not media:
            continue
        q = 1.0
        for f in fields[1:]:
            if f.lower().startswith("q="):
                try:
                    q = float(f[2:])
                except ValueError:
                    q = 0.0
        if not 0.0 <= q <= 1.0:
            q = 0.0
        out.append((media, q))
    return out


def _quality(ranges: list[tuple[str, float]], media: str) -> tuple[float, int]:
    """(q, specificity) of the most specific range matching ``media``; (0, -1) if none."""
    kind = media.split("/")[0]
    best: tuple[float, int] = (0.0, -1)
    for r, q in ranges:
        spec = 2 if r == media else 1 if r == f"{kind}/*" else 0 if r == "*/*" else -1
        if spec > best[1]:
            best = (q, spec)
    return best


def negotiate(accept: str | None) -> str | None:
    """``"json"``, ``"svg"`` or ``None`` (nothing acceptable) for an Accept header.

    Examples
    --------
    >>> negotiate(None), negotiate("*/*"), negotiate("image/svg+xml"), negotiate("text/html")
    ('json', 'json', 'svg', None)
    >>> negotiate("application/json;q=0.5, image/svg+xml"), negotiate("image/svg+xml, */*")
    ('svg', 'svg')
    >>> negotiate("image/svg+xml;q=0.2, application/json")
    'json'
    """
    if accept is None or not accept.strip():
        return "json"
    ranges = _ranges(accept)
    qj, sj = _quality(ranges, "application/json")
    qs, ss = _quality(ranges, "image/svg+xml")
    if qj <= 0 and qs <= 0:
        return None
    if qs > qj or (qs == qj and ss > sj):
        return "svg"
    return "json"
