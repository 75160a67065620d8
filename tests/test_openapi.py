"""The committed OpenAPI document: no drift, valid, and it declares what the service does."""

from __future__ import annotations

import json
from pathlib import Path

from openapi_spec_validator import validate

from app.openapi_dump import render

SPEC = Path(__file__).resolve().parent.parent / "openapi" / "openapi.json"


def test_committed_spec_has_no_drift():
    assert SPEC.read_text(encoding="utf-8") == render(), "run `make openapi` and commit openapi/openapi.json"


def test_render_is_deterministic():
    assert render() == render()


def test_spec_is_valid_and_declares_problems_and_svg():
    spec = json.loads(SPEC.read_text())
    validate(spec)
    paths = spec["paths"]
    assert {"/v1/regions", "/v1/regions/batch", "/v1/equilibrium", "/healthz", "/readyz", "/metrics"} <= set(paths)
    for path in ("/v1/regions", "/v1/regions/batch", "/v1/equilibrium"):
        responses = paths[path]["post"]["responses"]
        for code in ("400", "413", "415", "422", "503", "504"):
            assert list(responses[code]["content"]) == ["application/problem+json"], (path, code)
        assert "Retry-After" in responses["503"]["headers"]
    assert "HTTPValidationError" not in spec["components"]["schemas"]
    region = paths["/v1/regions"]["post"]
    assert "image/svg+xml" in region["responses"]["200"]["content"]
    examples = region["requestBody"]["content"]["application/json"]["examples"]
    paper = json.loads((SPEC.parent.parent / "examples" / "paper_stance.json").read_text())
    assert examples["paper"]["value"] == paper


def test_every_field_is_described():
    spec = json.loads(SPEC.read_text())
    missing = [
        f"{name}.{field}"
        for name, schema in spec["components"]["schemas"].items()
        for field, prop in schema.get("properties", {}).items()
        if not prop.get("description")
    ]
    assert not missing, missing


def test_app_example_is_the_repo_example():
    root = SPEC.parent.parent
    assert json.loads((root / "app" / "examples" / "paper_stance.json").read_text()) == json.loads(
        (root / "examples" / "paper_stance.json").read_text()
    )
