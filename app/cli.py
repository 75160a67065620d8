"""The ``stance-region`` command: ``serve``, ``region`` and ``batch``.

Errors print one clear line on stderr and exit with code 2 (never a traceback); ``batch``
exits with 1 when some line failed (that line's result is its problem object).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Annotated, Any, NoReturn

import typer

__all__ = ["app", "main", "solve_line", "solve_request"]

app = typer.Typer(
    name="stance-region",
    help="The feasible centre-of-mass region of a frictional multi-contact stance (Or & Rimon).",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)


def _fail(message: str) -> NoReturn:
    typer.echo(f"stance-region: error: {message}", err=True)
    raise typer.Exit(2)


def solve_request(data: Any, method: str | None = None, tolerance: float | None = None) -> dict[str, Any]:
    """Validate a request like the HTTP service does and compute its region's JSON.

    Raises
    ------
    pydantic.ValidationError, solver.errors.StanceError, solver.errors.SolverFailure
    """
    from app.schemas import StanceRequest
    from solver.region import compute_region

    if isinstance(data, dict):
        data = dict(data)
        if method is not None:
            data["method"] = method
        if tolerance is not None:
            data["tolerance"] = tolerance
    req = StanceRequest.model_validate(data).model_dump(exclude_none=True)
    return compute_region(req).to_dict()


def solve_line(line: str) -> tuple[bool, str]:
    """One JSONL line to ``(ok, result line)``; the result is a region or a problem object."""
    from pydantic import ValidationError

    from app.problems import problem, solver_problem, stance_problem, validation_problem
    from app.service import dumps
    from solver.errors import SolverFailure, StanceError

    try:
        data = json.loads(line)
    except ValueError as exc:
        return False, dumps(problem(400, f"the line is not valid JSON: {exc}")).decode()
    try:
        return True, dumps(solve_request(data)).decode()
    except ValidationError as exc:
        return False, dumps(validation_problem(exc.errors())).decode()
    except StanceError as exc:
        return False, dumps(stance_problem(exc)).decode()
    except SolverFailure as exc:
        return False, dumps(solver_problem(exc)).decode()


def _read(source: str) -> str:
    try:
        if source == "-":
            return sys.stdin.read()
        return Path(source).read_text(encoding="utf-8")
    except OSError as exc:
        _fail(f"cannot read {source}: {exc.strerror or exc}")
    except UnicodeDecodeError as exc:
        _fail(f"{source} is not UTF-8 text: {exc}")


@app.command()
def serve(
    host: Annotated[str, typer.Option(help="Interface to listen on.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port.", min=0, max=65535)] = 8000,
    workers: Annotated[int, typer.Option(help="Worker processes.", min=1)] = 1,
) -> None:
    """Run the HTTP service (uvicorn, app.main:create_app --factory)."""
    import uvicorn

    uvicorn.run("app.main:create_app", factory=True, host=host, port=port, workers=workers)


@app.command()
def region(
    source: Annotated[str, typer.Argument(help="A stance JSON file, or - for stdin.", metavar="FILE|-")],
    method: Annotated[str | None, typer.Option(help="both, socp or analytic.")] = None,
    tolerance: Annotated[float | None, typer.Option(help="Target Hausdorff bound in metres.")] = None,
    plot: Annotated[Path | None, typer.Option(help="Also draw the region to this .png or .svg file.")] = None,
) -> None:
    """Print the region of one stance as JSON (the same JSON as POST /v1/regions)."""
    from pydantic import ValidationError

    from app.problems import validation_problem
    from solver.errors import SolverFailure, StanceError

    text = _read(source)
    try:
        data = json.loads(text)
    except ValueError as exc:
        _fail(f"{source} is not valid JSON: {exc}")
    if plot is not None and plot.suffix.lower() not in (".png", ".svg"):
        _fail(f"--plot must end in .png or .svg, got {plot.name}")
    try:
        out = solve_request(data, method, tolerance)
    except ValidationError as exc:
        prob = validation_problem(exc.errors())
        lines = "; ".join(f"{e['pointer'] or '/'}: {e['detail']}" for e in prob.get("errors", []))
        _fail(f"invalid stance: {lines}")
    except StanceError as exc:
        _fail(f"invalid stance at {exc.field or '/'}: {exc}")
    except SolverFailure as exc:
        _fail(f"solver failure: {exc}")
    if plot is not None:
        try:
            from solver.plot import save_plot
        except ImportError as exc:
            _fail(f"--plot needs the plot extra (pip install 'stance-region[plot]'): {exc}")
        try:
            save_plot(out, plot, stance=data)
        except OSError as exc:
            _fail(f"cannot write {plot}: {exc.strerror or exc}")
    typer.echo(json.dumps(out, indent=2))


def _lines(text: str) -> list[str]:
    return text.splitlines()


@app.command()
def batch(
    source: Annotated[str, typer.Argument(help="JSONL: one stance per line, or - for stdin.", metavar="IN.jsonl|-")],
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Write results here (default stdout).")] = None,
    jobs: Annotated[int, typer.Option(help="Worker processes.", min=1)] = 1,
) -> None:
    """One result per input line, same order; a bad line's result is its problem object (exit 1)."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    lines = _lines(_read(source))
    try:
        sink = sys.stdout if output is None else output.open("w", encoding="utf-8")
    except OSError as exc:
        _fail(f"cannot write {output}: {exc.strerror or exc}")
    failed = 0
    progress = Progress(
        TextColumn("regions"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=False,
    )
    try:
        with progress:
            task = progress.add_task("regions", total=len(lines))
            results: Iterator[tuple[bool, str]]
            if jobs == 1:
                results = map(solve_line, lines)
                for ok, out in results:
                    failed += not ok
                    sink.write(out + "\n")
                    progress.advance(task)
            else:
                with ProcessPoolExecutor(max_workers=jobs) as pool:
                    for ok, out in pool.map(solve_line, lines, chunksize=max(1, min(32, len(lines) // (4 * jobs) or 1))):
                        failed += not ok
                        sink.write(out + "\n")
                        progress.advance(task)
    finally:
        if output is not None:
            sink.close()
    if failed:
        typer.echo(f"stance-region: {failed} of {len(lines)} lines failed (their results are problem objects)", err=True)
        raise typer.Exit(1)


def main() -> None:
    """Entry point of the ``stance-region`` script."""
    try:
        app()
    except KeyboardInterrupt:
        typer.echo("stance-region: interrupted", err=True)
        raise SystemExit(130) from None


if __name__ == "__main__":
    main()
