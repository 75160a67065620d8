"""Shared fixtures (keep small)."""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def paper_stance() -> dict[str, Any]:
    """The paper's experiment (examples/paper_stance.json)."""
    data: dict[str, Any] = json.loads((ROOT / "examples" / "paper_stance.json").read_text())
    return data


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    """An in-process TestClient of the service with default settings (lifespan run)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from fastapi.testclient import TestClient

    from app.main import create_app
    from app.settings import Settings

    with TestClient(create_app(Settings())) as c:
        yield c
