"""The Dockerfile, linted with hadolint (no Docker engine here) and checked for its required parts."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCKERFILE = ROOT / "Dockerfile"


def hadolint() -> str | None:
    cand = Path(sys.executable).parent / "hadolint"
    return str(cand) if cand.exists() else shutil.which("hadolint")


def instructions() -> list[tuple[str, str]]:
    text = DOCKERFILE.read_text().replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), rest.strip()))
    return out


def test_hadolint_passes():
    exe = hadolint()
    if exe is None:
        pytest.skip("hadolint is not installed")
    ver = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=30)
    if ver.returncode != 0:
        pytest.skip(f"hadolint does not run here: {ver.stderr}")
    p = subprocess.run([exe, "--format", "json", str(DOCKERFILE)], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, json.loads(p.stdout or "[]")


def test_multi_stage_slim_non_root_healthcheck_uvicorn():
    ins = instructions()
    froms = [rest for word, rest in ins if word == "FROM"]
    assert len(froms) == 2 and all(re.match(r"python:3\.11-slim\b", f) for f in froms)
    runs = " ".join(rest for word, rest in ins if word == "RUN")
    assert "build --wheel" in runs and "stance-region[plot]" in runs
    assert any(word == "COPY" and rest.startswith("--from=build") for word, rest in ins)
    users = [rest for word, rest in ins if word == "USER"]
    assert users and users[-1] not in ("root", "0")
    health = [rest for word, rest in ins if word == "HEALTHCHECK"]
    assert health and "/healthz" in health[0] and "urllib" in health[0] and "curl" not in health[0]
    cmd = [rest for word, rest in ins if word in ("CMD", "ENTRYPOINT")][-1]
    assert "uvicorn app.main:create_app --factory" in cmd and "--workers" not in cmd
    env = " ".join(rest for word, rest in ins if word == "ENV")
    assert "WEB_CONCURRENCY=" in env  # uvicorn's default for --workers


def test_dockerignore_keeps_the_context_small():
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert {".git", ".venv", "tests"} <= set(ignored)


def test_wheel_carries_the_service_data():
    text = (ROOT / "pyproject.toml").read_text()
    assert '"examples/*.json"' in text and '"app.routers"' in text
    assert (ROOT / "app" / "examples" / "paper_stance.json").is_file()
