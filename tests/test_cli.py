"""The stance-region command line (run as a real subprocess)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.test_service import strip_seconds

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "paper_stance.json"


def cli(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "app.cli", *args], input=stdin, capture_output=True, text=True, timeout=120, cwd=ROOT
    )


def test_region_prints_the_endpoint_json(client, paper_stance):
    p = cli("region", str(EXAMPLE), "--method", "socp")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    served = client.post("/v1/regions", json={**paper_stance, "method": "socp"}).json()
    assert strip_seconds(out) == strip_seconds(served)


def test_region_from_stdin_with_plot(tmp_path):
    pytest.importorskip("solver.plot")
    svg = tmp_path / "r.svg"
    p = cli("region", "-", "--tolerance", "1e-4", "--plot", str(svg), stdin=EXAMPLE.read_text())
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["socp"]["tolerance"] == 1e-4
    assert "<svg" in svg.read_text()


@pytest.mark.parametrize(
    ("args", "stdin", "needle"),
    [
        (("region", "/no/such/file.json"), None, "cannot read"),
        (("region", "-"), "{not json", "not valid JSON"),
        (("region", "-"), '{"contacts": [{"position": [0, 0, 0], "normal": [0, 0, 0]}]}', "/contacts/0/normal"),
        (("region", "-", "--method", "magic"), EXAMPLE.read_text(), "/method"),
        (("region", str(EXAMPLE), "--plot", "out.gif"), None, ".png or .svg"),
    ],
)
def test_errors_exit_2_without_traceback(args, stdin, needle):
    p = cli(*args, stdin=stdin)
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert needle in p.stderr
    assert "Traceback" not in p.stderr + p.stdout


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_batch_with_a_bad_line(tmp_path, paper_stance, jobs):
    lines = [json.dumps(paper_stance), '{"contacts": [{"position": [0, 0, 0], "normal": [0, 0, 1], "mu": -1}]}',
             "not json", json.dumps({**paper_stance, "mu": 0.5})]
    src = tmp_path / "in.jsonl"
    src.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out.jsonl"
    p = cli("batch", str(src), "-o", str(out), "--jobs", jobs)
    assert p.returncode == 1, p.stderr
    assert "2 of 4 lines failed" in p.stderr
    res = [json.loads(x) for x in out.read_text().splitlines()]
    assert [r["id"] for r in res] == [1, 2, 3, 4]  # no id field: the line number
    assert res[0]["status"] == "bounded" and res[3]["status"] == "bounded"
    assert res[1]["status"] == 422 and res[1]["errors"][0]["pointer"] == "/contacts/0/mu"
    assert res[2]["status"] == 400
    assert res[0]["socp"]["area"] < res[3]["socp"]["area"]  # more friction, larger region


def test_batch_all_good_exits_0_to_stdout(paper_stance):
    p = cli("batch", "-", stdin=json.dumps(paper_stance) + "\n")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["status"] == "bounded" and json.loads(p.stdout)["id"] == 1


def test_help_lists_commands():
    p = cli("--help")
    assert p.returncode == 0
    assert all(c in p.stdout for c in ("serve", "region", "batch"))
