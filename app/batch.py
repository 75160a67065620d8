"""Batch sweeps: JSONL in, one result record per stance out, on a process pool or a Dask cluster.

Input: one stance request (the body of ``POST /v1/regions``) per line; blank lines are skipped.
A line's *id* is its own ``"id"`` field (a string or an integer), else its line number
(counted from 1, blank lines included). The ``id`` field is removed before validation.

Output: one JSON record per non-blank input line, in input order, ``{"id": ..., ...}`` followed
by either the region (``compute_region(...).to_dict()``, the JSON of ``POST /v1/regions``) or
the problem object of a bad line (``type``, ``title``, ``status``, ``detail`` and ``errors``, as
the HTTP API answers; a region's ``status`` is a string, a problem's an integer).

Work goes out in chunks of lines, one task per chunk, on any :class:`concurrent.futures.Executor`:
in-process, a local :class:`~concurrent.futures.ProcessPoolExecutor`, or a Dask
``Client.get_executor()``. Finished chunks are written in input order and flushed, so an
interrupted output is always complete records plus at most one partly written last line. A rerun
with the same output skips the ids already written, drops a partly written last line and
computes the rest. A chunk whose worker is lost is computed again (Dask reschedules it; a broken
local pool is replaced), and only the driver writes, once per chunk, so every id is written
exactly once.
"""

from __future__ import annotations

import importlib
import io
import json
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, CancelledError, Executor, Future, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from app.executors import Backend, BatchError, open_backend

__all__ = [
    "Backend", "BatchError", "Plan", "Source", "line_id", "open_backend", "plan", "run", "scan_output", "solve_chunk",
]

LineId = str | int
#: Times a chunk is sent again after its task failed on the executor (not a stance error).
RETRIES = 2
_PREFIX = b'{"id":'
_PROBLEM = ',"type":"/problems/'

try:  # orjson is faster, and optional: the records hold the same values either way
    _orjson: Any = importlib.import_module("orjson")
except ImportError:
    _orjson = None


def _loads(raw: bytes) -> Any:
    return _orjson.loads(raw) if _orjson is not None else json.loads(raw)


def _record(ident: LineId, result: dict[str, Any]) -> bytes:
    if _orjson is not None:  # orjson writes non-finite floats as null, as app.service.dumps does
        out: bytes = _orjson.dumps({"id": ident, **result})
        return out + b"\n"
    from app.service import dumps

    return dumps({"id": ident, **result}) + b"\n"


def _is_id(value: Any) -> bool:
    if isinstance(value, int) and not isinstance(value, bool):
        return abs(value) < 2**63  # what every JSON library reads back exactly
    return isinstance(value, str) and value != ""


def line_id(lineno: int, raw: bytes) -> LineId:
    """The id of an input line: its ``id`` field when a non-empty string or a 64-bit integer, else ``lineno``.

    Examples
    --------
    >>> line_id(3, b'{"id": "left-7", "contacts": []}'), line_id(4, b'{"contacts": []}'), line_id(5, b"not json")
    ('left-7', 4, 5)
    """
    try:
        data = _loads(raw)
    except ValueError:
        return lineno
    if isinstance(data, dict) and _is_id(data.get("id")):
        ident: LineId = data["id"]
        return ident
    return lineno


def _solve(raw: bytes) -> tuple[bool, dict[str, Any]]:
    from pydantic import ValidationError

    from app.cli import solve_request
    from app.problems import problem, solver_problem, stance_problem, validation_problem
    from solver.errors import SolverFailure, StanceError

    try:
        data = _loads(raw)
    except ValueError as exc:  # UnicodeDecodeError is one too
        return False, problem(400, f"the line is not valid JSON: {exc}")
    if isinstance(data, dict) and "id" in data:
        data = dict(data)
        given = data.pop("id")
        if not _is_id(given):
            detail = f"id must be a non-empty string or a 64-bit integer, got {json.dumps(given)[:80]}"
            return False, problem(422, f"/id: {detail}", errors=[{"pointer": "/id", "detail": detail}])
    try:
        return True, solve_request(data)
    except ValidationError as exc:
        return False, validation_problem(exc.errors())
    except StanceError as exc:
        return False, stance_problem(exc)
    except SolverFailure as exc:
        return False, solver_problem(exc)
    except Exception as exc:  # a bug: the line still gets its record, as the HTTP API answers 500
        return False, problem(500, f"an internal error occurred ({type(exc).__name__}); this is a bug")


def solve_chunk(items: Sequence[tuple[LineId, bytes]]) -> list[bytes]:
    """The result records of a chunk of ``(id, line)`` pairs (the task run on a worker).

    Examples
    --------
    >>> solve_chunk([(7, b"not json")])[0][:68]
    b'{"id":7,"type":"/problems/malformed-request","title":"Malformed requ'
    """
    return [_record(ident, _solve(raw)[1]) for ident, raw in items]


def _failed(record: bytes) -> bool:
    if not record.startswith(_PREFIX):
        return False
    text = record.decode("utf-8", "replace")
    try:
        _, end = json.JSONDecoder().raw_decode(text, len(_PREFIX))
    except ValueError:
        return False
    return text.startswith(_PROBLEM, end)


@dataclass(frozen=True)
class Source:
    """JSONL input: a regular file (read twice: once for the ids, once for the work) or bytes already read."""

    path: Path | None = None
    data: bytes | None = None

    @classmethod
    def of(cls, name: str) -> Source:
        """``-`` for stdin; a pipe or other non-regular file is read into memory, since it can be read only once.

        Raises
        ------
        OSError
            The file cannot be read.
        """
        import sys

        if name == "-":
            return cls(data=sys.stdin.buffer.read())
        path = Path(name)
        return cls(path=path) if path.is_file() else cls(data=path.read_bytes())

    def lines(self) -> Iterator[tuple[int, bytes]]:
        r"""``(line number, line)`` of each non-blank line, without its end of line (lines end at ``\n`` only).

        Examples
        --------
        >>> list(Source(data=b'{"a": 1}\r\n\n  \n[2]').lines())
        [(1, b'{"a": 1}'), (4, b'[2]')]
        """
        with self.path.open("rb") if self.path is not None else io.BytesIO(self.data or b"") as f:
            for n, raw in enumerate(f, 1):
                line = raw.rstrip(b"\r\n")
                if line.strip():
                    yield n, line


def scan_output(path: Path) -> tuple[set[LineId], int, bool]:
    """What ``path`` holds: its ids, how many of its records are problems, and whether it had a partial line.

    A partly written last line (no end of line: a crash mid-write) is cut off, and its id is redone.

    Raises
    ------
    BatchError
        A complete line is not a result record of this command.
    """
    done: set[LineId] = set()
    failed = 0
    pos = 0
    partial = False
    with path.open("r+b") as f:
        for n, raw in enumerate(f, 1):
            if not raw.endswith(b"\n"):
                partial = True
                break
            pos += len(raw)
            try:
                text = raw.decode("utf-8")
                ident, end = json.JSONDecoder().raw_decode(text, len(_PREFIX)) if raw.startswith(_PREFIX) else (None, 0)
            except ValueError:
                ident = None
            if not _is_id(ident) or text[end] not in ",}":
                raise BatchError(f"{path} line {n} is not a result record of stance-region batch; "
                                 "choose another output file or remove it to start over")
            done.add(ident)  # type: ignore[arg-type]  # _is_id checked it
            failed += text.startswith(_PROBLEM, end)
        if partial:
            f.truncate(pos)
    return done, failed, partial


@dataclass
class Plan:
    """What a run has to do: every input id in order, which are still to compute, what the output had."""

    source: Source
    ids: list[LineId]
    todo: list[bool]
    skipped: int = 0
    skipped_failed: int = 0
    dropped_partial: bool = False
    stale: int = 0

    @property
    def pending(self) -> int:
        """Lines to compute in this run."""
        return len(self.ids) - self.skipped


def plan(source: Source, output: Path | None) -> Plan:
    """Read the ids of ``source`` and, when ``output`` exists, what it already holds.

    Raises
    ------
    BatchError
        Two lines share an id (a rerun could not tell them apart), or the output is not ours.
    """
    seen: dict[LineId, int] = {}
    for lineno, raw in source.lines():
        ident = line_id(lineno, raw)
        if ident in seen:
            raise BatchError(f"line {lineno}: id {json.dumps(ident)} is already the id of line {seen[ident]}; "
                             "ids must be unique so that a rerun can resume")
        seen[ident] = lineno
    ids = list(seen)
    out = Plan(source, ids, [True] * len(ids))
    if output is not None and output.exists():
        done, failed, out.dropped_partial = scan_output(output)
        out.todo = [i not in done for i in ids]
        out.skipped = len(ids) - sum(out.todo)
        out.skipped_failed = failed
        out.stale = len(done - seen.keys())
    return out


@dataclass
class _Chunk:
    items: list[tuple[LineId, bytes]]
    attempts: int = 0
    records: list[bytes] | None = None


def _lost(chunk: _Chunk, exc: BaseException) -> list[bytes]:
    from app.problems import problem

    detail = (f"the task computing this line failed {chunk.attempts} times on the executor "
              f"({type(exc).__name__}: {exc}); remove this record and rerun to compute it again")
    return [_record(i, problem(500, detail, slug="worker-lost", title="Worker lost")) for i, _ in chunk.items]


def _chunks(p: Plan, size: int) -> Iterator[_Chunk]:
    items: list[tuple[LineId, bytes]] = []
    seen = 0
    for k, (_, raw) in enumerate(p.source.lines()):
        if k >= len(p.ids):
            break
        seen += 1
        if p.todo[k]:
            items.append((p.ids[k], raw))
            if len(items) == size:
                yield _Chunk(items)
                items = []
    if seen != len(p.ids):  # never a missing line: a second read that differs from the first is an error
        raise BatchError(f"the input changed while the batch ran ({len(p.ids)} lines, then {seen}); rerun to resume")
    if items:
        yield _Chunk(items)


def run(p: Plan, backend: Backend, sink: BinaryIO, chunk_size: int = 32,
        progress: Callable[[int], None] | None = None) -> int:
    """Compute the plan's pending lines and append their records to ``sink`` in input order.

    At most ``backend.ahead`` chunks per executor slot are out at a time (running, queued or waiting
    to be written in order), which bounds memory whatever the input size. Returns how many records of
    this run are problems.

    Raises
    ------
    BatchError
        The executor went away (a cancelled task: Dask scheduler lost); what was written stays valid.
    """
    chunks = _chunks(p, chunk_size)
    executor = backend.executor
    out: dict[int, _Chunk] = {}
    inflight: dict[Future[list[bytes]], tuple[int, Executor]] = {}
    head = nxt = failed = 0
    slots, checked = backend.slots(), time.monotonic()
    exhausted = False
    try:
        while True:
            if time.monotonic() - checked > 5.0:  # a cluster may grow or shrink while it runs
                slots, checked = backend.slots(), time.monotonic()
            while not exhausted and nxt - head < backend.ahead * max(1, slots):
                chunk = next(chunks, None)
                if chunk is None:
                    exhausted = True
                    break
                out[nxt] = chunk
                inflight[executor.submit(solve_chunk, chunk.items)] = (nxt, executor)
                nxt += 1
            if not inflight:
                break
            done, _ = wait(inflight, return_when=FIRST_COMPLETED)
            gone: BatchError | None = None
            for fut in done:
                idx, ran_on = inflight.pop(fut)
                chunk = out[idx]
                try:
                    chunk.records = fut.result()
                except CancelledError as exc:  # write what is ready first: it stays valid
                    gone = BatchError("the executor cancelled a task (lost the Dask scheduler?); "
                                      "rerun the same command to resume")
                    gone.__cause__ = exc
                except Exception as exc:
                    chunk.attempts += 1
                    # a killed pool worker breaks the whole pool: replace it once, for all its failed tasks
                    if isinstance(exc, BrokenProcessPool) and backend.renew is not None and ran_on is executor:
                        executor = backend.executor = backend.renew()
                    if chunk.attempts > RETRIES:
                        chunk.records = _lost(chunk, exc)
                    else:
                        inflight[executor.submit(solve_chunk, chunk.items)] = (idx, executor)
            while head in out and (records := out[head].records) is not None:
                del out[head]
                sink.write(b"".join(records))
                sink.flush()
                failed += sum(map(_failed, records))
                head += 1
                if progress is not None:
                    progress(len(records))
            if gone is not None:
                raise gone
    finally:
        for fut in inflight:
            fut.cancel()
    return failed
