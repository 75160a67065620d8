"""Answers checked against the committed OpenAPI document (openapi/openapi.json) with jsonschema.

Independent of the pydantic models that generated the document: a response is valid when the
committed spec declares its path, method, status and media type and its body validates
against the declared JSON Schema (OpenAPI 3.1 schemas are JSON Schema 2020-12).
"""

from __future__ import annotations

import json
import math
from functools import cache, lru_cache
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from jsonschema import Draft202012Validator

from tests.stances import check_certificate

SPEC_PATH = Path(__file__).resolve().parent.parent / "openapi" / "openapi.json"


@lru_cache(maxsize=1)
def spec() -> dict[str, Any]:
    return json.loads(SPEC_PATH.read_text(encoding="utf-8"))


@cache
def _validator(pointer: tuple[str, ...]) -> Draft202012Validator:
    node: Any = spec()
    for part in pointer:
        node = node[part]
    # the components travel with the schema so that "#/components/schemas/..." resolves
    return Draft202012Validator({**node, "components": spec()["components"]})


def schema_validator(name: str) -> Draft202012Validator:
    """The validator of ``#/components/schemas/<name>``."""
    return _validator(("components", "schemas", name))


def check_response(path: str, method: str, status: int, content_type: str, body: bytes) -> Any:
    """Assert that the spec declares this answer and that its body validates; return the parsed body."""
    op = spec()["paths"][path][method.lower()]
    responses = op["responses"]
    assert str(status) in responses, f"{method} {path}: status {status} is not in the spec ({sorted(responses)})"
    media = content_type.split(";")[0].strip()
    content = responses[str(status)].get("content", {})
    assert media in content, f"{method} {path} {status}: media type {media} not declared ({sorted(content)})"
    if not media.endswith("json"):
        return body
    data = json.loads(body, parse_constant=_no_constant)  # NaN / Infinity are not JSON
    schema = content[media].get("schema")
    if schema is not None:
        v = _validator(("paths", path, method.lower(), "responses", str(status), "content", media, "schema"))
        errors = sorted(v.iter_errors(data), key=lambda e: list(e.absolute_path))
        assert not errors, f"{method} {path} {status}: {errors[0].message} at {list(errors[0].absolute_path)}"
    return data


def _no_constant(name: str) -> Any:
    raise AssertionError(f"the answer holds the non-JSON constant {name}")


def validate_region(d: dict[str, Any]) -> None:
    """A region's JSON (from the library) against the spec's RegionResponse."""
    errors = list(schema_validator("RegionResponse").iter_errors(json.loads(json.dumps(d, allow_nan=False))))
    assert not errors, errors[0].message


def check_vertices(stance: Any, region: dict[str, Any], tol: float = 1e-6) -> int:
    """Re-check every support point's forces in numpy (equilibrium at the point, cones); returns how many.

    The check runs in the stance's own frame (centroid origin, length unit the stance scale),
    so that a tiny or far-away stance is checked as strictly as a metre-sized one.
    """
    socp = region.get("socp") or {}
    c = np.asarray(stance.centroid, dtype=float)
    scale = float(stance.scale)
    frame = SimpleNamespace(
        positions=(np.asarray(stance.positions) - c) / scale,
        normals=np.asarray(stance.normals),
        mu=np.asarray(stance.mu),
        weight=float(stance.weight),
    )
    n = 0
    for v in socp.get("vertices") or []:
        com = (np.asarray(v["point"], dtype=float) - c[:2]) / scale
        assert all(math.isfinite(x) for row in v["forces"] for x in row)
        check_certificate(frame, com, v["forces"], tol=tol)
        n += 1
    return n
