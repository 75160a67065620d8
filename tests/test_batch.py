"""Batch sweeps on a real Dask LocalCluster (2 worker processes on 127.0.0.1, no dashboard) and the local pool.

The command runs as a real subprocess; the cluster runs in this process and the command connects to it
by address. Outputs are compared byte for byte, compute times (``seconds``) aside.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections import Counter
from concurrent.futures import CancelledError, Executor, Future
from pathlib import Path
from typing import Any

import numpy as np
import pytest

distributed = pytest.importorskip("distributed", reason="the cluster extra (dask[distributed]) is not installed")

from app.batch import Plan, Source, plan, run  # noqa: E402
from app.executors import Backend, BatchError, Inline  # noqa: E402
from tests.stances import random_stance  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
N = 500
SECONDS = re.compile(rb'"seconds":[-+0-9.eE]+')


def cli(*args: str, stdin: bytes | None = None) -> subprocess.CompletedProcess[bytes]:
    return subprocess.run([sys.executable, "-m", "app.cli", "batch", *args], input=stdin, capture_output=True,
                          timeout=120, cwd=ROOT)


#: ``python -m app.cli`` with Ctrl-C's usual handler: a test run started in the background (``make
#: test &``) ignores SIGINT, the CLI inherits that, and an interrupted run would then go on to the end.
_CLI_WITH_SIGINT = ("import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
                    "sys.argv[0] = 'app.cli'; runpy.run_module('app.cli', run_name='__main__', alter_sys=True)")


def popen(*args: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-c", _CLI_WITH_SIGINT, "batch", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=ROOT)


def records(path: Path) -> list[bytes]:
    """The output's lines with compute times blanked: everything else must match exactly."""
    return [SECONDS.sub(b'"seconds":0', line) for line in path.read_bytes().splitlines()]


def ids_of(path: Path) -> list[Any]:
    return [json.loads(line)["id"] for line in path.read_bytes().splitlines()]


def wait_for_lines(path: Path, proc: subprocess.Popen[bytes], n: int) -> int:
    """Poll until ``path`` has at least ``n`` complete lines; the run must still be going."""
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        have = path.read_bytes().count(b"\n") if path.exists() else 0
        assert proc.poll() is None, f"the run ended before {n} lines: {proc.communicate()}"
        if have >= n:
            return have
        time.sleep(0.005)
    raise AssertionError(f"fewer than {n} lines after 60 s")


@pytest.fixture(scope="module")
def cluster() -> Any:
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}
                                  ) as c, distributed.Client(c) as client:
        yield c, client


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("batch")


@pytest.fixture(scope="module")
def inputs(workdir: Path) -> tuple[Path, list[Any]]:
    """500 seeded stances (SOCP, coarse tolerance); every 10th carries its own id, the others use their line number."""
    rng = np.random.default_rng(20240612)
    lines, ids = [], []
    for n in range(1, N + 1):
        s = {**random_stance(rng, k=int(rng.integers(3, 6))), "method": "socp", "tolerance": 1e-2}
        if n % 10 == 0:
            s = {"id": f"stance-{n}", **s}
        ids.append(s.get("id", n))
        lines.append(json.dumps(s))
    path = workdir / "in.jsonl"
    path.write_text("\n".join(lines) + "\n")
    return path, ids


@pytest.fixture(scope="module")
def reference(workdir: Path, inputs: tuple[Path, list[Any]]) -> Path:
    """The local process pool's output (2 jobs)."""
    out = workdir / "pool.jsonl"
    p = cli(str(inputs[0]), "-o", str(out), "--jobs", "2")
    assert p.returncode == 0, p.stderr.decode()
    assert ids_of(out) == inputs[1]
    return out


def worker_pids(client: Any) -> dict[str, int]:
    client.wait_for_workers(2, timeout=60)
    return dict(client.run(os.getpid))


def test_cluster_output_equals_the_pool_line_for_line(cluster, inputs, reference, tmp_path):
    out = tmp_path / "dask.jsonl"
    p = cli(str(inputs[0]), "-o", str(out), "--dask", cluster[0].scheduler_address, "--chunk-size", "16")
    assert p.returncode == 0, p.stderr.decode()
    assert records(out) == records(reference)
    statuses = Counter(json.loads(line)["status"] for line in out.read_bytes().splitlines())
    assert statuses["bounded"] > 0.9 * N  # real regions, not a shared failure


def test_a_worker_killed_mid_run_and_every_id_written_once(cluster, inputs, reference, tmp_path):
    c, client = cluster
    before = worker_pids(client)
    out = tmp_path / "killed.jsonl"
    proc = popen(str(inputs[0]), "-o", str(out), "--dask", c.scheduler_address, "--chunk-size", "10")
    try:
        at_kill = wait_for_lines(out, proc, 20)
        busy = [w for w, keys in client.processing().items() if keys]
        assert busy, "no worker holds a task mid-run"
        os.kill(before[busy[0]], signal.SIGKILL)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 0, err.decode()
    assert at_kill < N
    assert before[busy[0]] not in worker_pids(client).values()  # the nanny replaced the killed process
    assert Counter(ids_of(out)) == Counter(inputs[1])  # every id exactly once
    assert records(out) == records(reference)


def test_a_pool_worker_killed_mid_run_is_replaced(inputs, reference, tmp_path):
    psutil = pytest.importorskip("psutil")
    out = tmp_path / "pool-killed.jsonl"
    proc = popen(str(inputs[0]), "-o", str(out), "--jobs", "2", "--chunk-size", "10")
    try:
        wait_for_lines(out, proc, 20)
        workers = [ch for ch in psutil.Process(proc.pid).children()
                   if "spawn_main" in " ".join(ch.cmdline())]
        assert len(workers) == 2, [ch.cmdline() for ch in workers]
        workers[0].send_signal(signal.SIGKILL)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 0, err.decode()
    assert records(out) == records(reference)


def test_interrupted_then_resumed_on_another_backend(cluster, inputs, reference, tmp_path):
    out = tmp_path / "resumed.jsonl"
    proc = popen(str(inputs[0]), "-o", str(out), "--jobs", "2", "--chunk-size", "10")
    try:
        wait_for_lines(out, proc, 50)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err.decode()
    assert b"interrupted; rerun the same command to resume" in err and b"Traceback" not in err
    written = records(out)
    assert 50 <= len(written) < N
    assert written == records(reference)[: len(written)]  # complete records, in input order
    p = cli(str(inputs[0]), "-o", str(out), "--dask", cluster[0].scheduler_address)
    assert p.returncode == 0, p.stderr.decode()
    assert f"{len(written)} of {N} ids already written".encode() in p.stderr
    assert records(out) == records(reference)


def test_a_partly_written_last_line_is_redone(inputs, reference, tmp_path):
    out = tmp_path / "cut.jsonl"
    full = reference.read_bytes()
    keep = full.splitlines(keepends=True)[:480]
    out.write_bytes(b"".join(keep) + full.splitlines()[480][:333])  # a crash in the middle of line 481
    p = cli(str(inputs[0]), "-o", str(out))
    assert p.returncode == 0, p.stderr.decode()
    assert b"480 of 500 ids already written; its partly written last line was dropped" in p.stderr
    assert records(out) == records(reference)


def test_bad_lines_on_a_local_cluster_exit_1_with_the_http_problems(client, inputs, reference, tmp_path):
    good = inputs[0].read_text().splitlines()[:6]
    bad = {"contacts": [{"position": [0, 0, 0], "normal": [0, 0, 1], "mu": -1}]}
    src = tmp_path / "in.jsonl"
    src.write_text("\n".join([*good, "not json", "", json.dumps({"id": "bad", **bad}), '{"id": 1.5, "contacts": []}'])
                   + "\n")
    out = tmp_path / "out.jsonl"
    p = cli(str(src), "-o", str(out), "--dask", "local", "--jobs", "1")
    assert p.returncode == 1, p.stderr.decode()
    assert b"3 of 9 lines failed" in p.stderr
    assert records(out)[:6] == records(reference)[:6]
    res = [json.loads(line) for line in out.read_bytes().splitlines()]
    assert [r["id"] for r in res[6:]] == [7, "bad", 10]  # line numbers count the blank line
    served = client.post("/v1/regions", json=bad).json()
    assert {k: v for k, v in res[7].items() if k != "id"} == {k: v for k, v in served.items() if k != "instance"}
    assert res[6]["status"] == 400 and res[6]["type"] == "/problems/malformed-request"
    assert res[8]["status"] == 422 and res[8]["errors"][0]["pointer"] == "/id"


@pytest.mark.parametrize(
    ("lines", "existing", "needle"),
    [
        (['{"id": "a"}', '{"id": "a"}'], None, b'id "a" is already the id of line 1'),
        (["{}", '{"id": 1}'], None, b"id 1 is already the id of line 1"),
        (["{}"], b"hello\n", b"line 1 is not a result record"),
    ],
)
def test_unusable_ids_or_output_exit_2_before_any_work(tmp_path, lines, existing, needle):
    src, out = tmp_path / "in.jsonl", tmp_path / "out.jsonl"
    src.write_text("\n".join(lines) + "\n")
    if existing is not None:
        out.write_bytes(existing)
    p = cli(str(src), "-o", str(out))
    assert p.returncode == 2 and needle in p.stderr, p.stderr.decode()
    assert (out.read_bytes() if out.exists() else None) == existing
    assert b"Traceback" not in p.stderr


def test_a_pipe_is_read_once_and_every_line_answered():
    p = cli("/dev/stdin", stdin=b'not json\n\n{"id": "x"}\n{"contacts": "no"}\n')  # a pipe cannot be read twice
    assert p.returncode == 1, p.stderr.decode()
    assert [(r["id"], r["status"]) for r in map(json.loads, p.stdout.splitlines())] == [(1, 400), ("x", 422), (4, 422)]


class Flaky(Executor):
    """Fails the first ``fails`` submissions of chunks holding ``poison`` with ``exc``, runs the rest inline."""

    def __init__(self, poison: Any, fails: int, exc: BaseException) -> None:
        self.poison, self.fails, self.exc, self.inline = poison, fails, exc, Inline()

    def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> Future[Any]:
        if any(i == self.poison for i, _ in args[0]) and self.fails > 0:
            self.fails -= 1
            fut: Future[Any] = Future()
            fut.set_exception(self.exc)
            return fut
        return self.inline.submit(fn, *args, **kwargs)


def small_plan(tmp_path: Path) -> Plan:
    src = tmp_path / "in.jsonl"
    src.write_text("".join(f'{{"id": {i}, "contacts": "no"}}\n' for i in range(12)))  # cheap: fails validation
    return plan(Source(path=src), None)


@pytest.mark.parametrize(("fails", "lost"), [(2, 0), (3, 4)])
def test_a_failing_task_is_retried_then_recorded(tmp_path, fails, lost):
    import io

    sink = io.BytesIO()
    backend = Backend(Flaky(5, fails, RuntimeError("worker died")), lambda: 2)
    failed = run(small_plan(tmp_path), backend, sink, chunk_size=4)
    res = [json.loads(line) for line in sink.getvalue().splitlines()]
    assert [r["id"] for r in res] == list(range(12)) and failed == 12
    worker_lost = [r["id"] for r in res if r["type"] == "/problems/worker-lost"]
    assert worker_lost == ([4, 5, 6, 7] if lost else [])
    if lost:
        assert res[5]["status"] == 500 and "failed 3 times" in res[5]["detail"]


def test_a_cancelled_task_stops_the_run(tmp_path):
    import io

    backend = Backend(Flaky(5, 1, CancelledError()), lambda: 1)
    sink = io.BytesIO()
    with pytest.raises(BatchError, match="rerun the same command to resume"):
        run(small_plan(tmp_path), backend, sink, chunk_size=4)
    assert [json.loads(line)["id"] for line in sink.getvalue().splitlines()] == [0, 1, 2, 3]
