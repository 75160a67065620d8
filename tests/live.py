"""A live server for tests and benchmarks: ``stance-region serve`` on 127.0.0.1 with N workers.

Started as a subprocess (uvicorn's own supervisor runs the workers), found through /proc:
the workers are the parent's children that run ``multiprocessing.spawn``.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
_TICK = os.sysconf("SC_CLK_TCK")
_PAGE = os.sysconf("SC_PAGE_SIZE")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(x) for x in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process (s)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _TICK


def rss_mb(pid: int) -> float:
    """Resident memory of a process (MB)."""
    return int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * _PAGE / 1e6


class LiveServer:
    """``python -m app.cli serve`` on a free loopback port."""

    def __init__(self, workers: int = 2, env: dict[str, str] | None = None, metrics_dir: Path | None = None) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.workers_wanted = workers
        self.log = tempfile.TemporaryFile()
        cmd = [sys.executable, "-m", "app.cli", "serve", "--host", "127.0.0.1", "--port", str(self.port),
               "--workers", str(workers), "--log-level", "warning"]
        if metrics_dir is not None:
            cmd += ["--metrics-dir", str(metrics_dir)]
        self.proc = subprocess.Popen(cmd, env={**os.environ, **(env or {})}, cwd=ROOT, stdout=self.log,
                                     stderr=subprocess.STDOUT)

    def output(self) -> str:
        self.log.seek(0)
        return self.log.read().decode(errors="replace")

    def workers(self) -> list[int]:
        """The worker processes' pids (not the resource tracker)."""
        return sorted(p for p in _children(self.proc.pid) if "spawn_main" in _cmdline(p))

    def wait_ready(self, timeout: float = 60.0) -> None:
        """Until every worker has warmed up (each answers /readyz on its own connection)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}: {self.output()[-3000:]}")
            if len(self.workers()) >= self.workers_wanted and self.all_ready():
                return
            time.sleep(0.1)
        raise RuntimeError(f"server not ready in {timeout} s: {self.output()[-3000:]}")

    def all_ready(self) -> bool:
        # readiness of a worker is its own: poll on fresh connections until every one says ready
        ok = 0
        for _ in range(4 * self.workers_wanted):
            try:
                ok += httpx.get(self.url + "/readyz", timeout=2, headers={"connection": "close"}).status_code == 200
            except httpx.TransportError:
                return False
        return ok == 4 * self.workers_wanted

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 30.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        return self.proc.returncode

    def __enter__(self) -> LiveServer:
        self.wait_ready()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
        self.log.close()
