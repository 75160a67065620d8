"""The ``stance-region`` command: ``serve``, ``region``, ``batch`` and ``rays``.

Errors print one clear line on stderr and exit with code 2 (never a traceback); ``batch``
exits with 1 when some line failed (that line's result is its problem object).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any, NoReturn

import typer

__all__ = ["app", "main", "solve_request"]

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
    from app.service import region_dict, solver_request
    from solver.region import compute_region

    if isinstance(data, dict):
        data = dict(data)
        if method is not None:
            data["method"] = method
        if tolerance is not None:
            data["tolerance"] = tolerance
    req = StanceRequest.model_validate(data).model_dump(exclude_none=True)
    out = region_dict(compute_region(solver_request(req)), req["detail"])
    if req.get("mu_band") is not None and "band" not in out:  # the friction band (issue 10)
        from solver.band import mu_band

        out["band"] = mu_band(solver_request(req), req["mu_band"], req.get("tolerance"), req.get("directions")).to_dict()
    return out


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
    workers: Annotated[int, typer.Option(help="Worker processes.", min=1, envvar="WEB_CONCURRENCY")] = 1,
    metrics_dir: Annotated[
        Path | None,
        typer.Option(help="Directory of the workers' metric files (emptied at start; default: a new temporary one)."),
    ] = None,
    graceful_timeout: Annotated[
        int, typer.Option(help="On SIGTERM, seconds to let requests in flight finish.", min=0)
    ] = 30,
    log_level: Annotated[str, typer.Option(help="uvicorn log level.")] = "info",
) -> None:
    """Run the HTTP service (uvicorn, app.main:create_app --factory).

    uvicorn's supervisor replaces a worker that dies; SIGTERM or Ctrl-C stops accepting and lets
    the requests in flight finish. ``/metrics`` sums every worker (prometheus_client
    multiprocess mode, in a per-run directory emptied at start).
    """
    import os
    import shutil
    import tempfile

    import uvicorn

    made = metrics_dir is None
    path = Path(tempfile.mkdtemp(prefix="stance-region-metrics-")) if metrics_dir is None else metrics_dir
    try:
        path.mkdir(parents=True, exist_ok=True)
        for old in path.glob("*.db"):  # a previous run's counters must not leak into this one
            old.unlink()
    except OSError as exc:
        _fail(f"cannot use metrics directory {path}: {exc.strerror or exc}")
    os.environ["PROMETHEUS_MULTIPROC_DIR"] = str(path)  # the workers inherit it before importing prometheus_client
    try:
        uvicorn.run(
            "app.main:create_app",
            factory=True,
            host=host,
            port=port,
            workers=workers,
            timeout_graceful_shutdown=graceful_timeout,
            server_header=False,
            log_level=log_level,
        )
    finally:
        if made:
            shutil.rmtree(path, ignore_errors=True)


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


def _rate_column() -> Any:
    from rich.progress import ProgressColumn
    from rich.text import Text

    class Rate(ProgressColumn):
        def render(self, task: Any) -> Text:
            # the mean since the start: chunks land in bursts, so a short window's rate jumps about
            speed = task.completed / task.elapsed if task.elapsed else 0.0
            return Text(f"{speed:.1f}/s" if speed else "-/s", style="progress.data.speed")

    return Rate()


@app.command()
def batch(
    source: Annotated[str, typer.Argument(help="JSONL: one stance per line, or - for stdin.", metavar="IN.jsonl|-")],
    output: Annotated[
        Path | None,
        typer.Option("-o", "--output", help="Append records here (default stdout); ids already in it are skipped."),
    ] = None,
    jobs: Annotated[int, typer.Option(help="Worker processes (the local pool, or --dask local).", min=1)] = 1,
    dask: Annotated[
        str | None,
        typer.Option(help="Run on Dask: a scheduler address (tcp://host:8786), or local for a LocalCluster of --jobs.",
                     metavar="ADDRESS|local"),
    ] = None,
    chunk_size: Annotated[int, typer.Option(help="Stances per task.", min=1)] = 32,
) -> None:
    """One record {"id": ..., region or problem} per input line, in order; exit 1 if a line failed."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from app.batch import BatchError, Source, open_backend, plan, run

    try:
        todo = plan(Source.of(source), output)
        sink = sys.stdout.buffer if output is None else output.open("ab")
    except OSError as exc:
        _fail(f"cannot use {exc.filename or source}: {exc.strerror or exc}")
    except BatchError as exc:
        _fail(str(exc))
    if todo.skipped or todo.dropped_partial:
        partial = "; its partly written last line was dropped and is redone" if todo.dropped_partial else ""
        typer.echo(f"stance-region: resuming {output}: {todo.skipped} of {len(todo.ids)} ids already written{partial}",
                   err=True)
    if todo.stale:
        typer.echo(f"stance-region: warning: {todo.stale} records in {output} have ids that are not in {source}", err=True)
    progress = Progress(
        TextColumn("regions"), BarColumn(), MofNCompleteColumn(), _rate_column(), TimeRemainingColumn(),
        console=Console(stderr=True),
    )
    try:
        with open_backend(jobs, dask) as backend, progress:
            task = progress.add_task("regions", total=todo.pending)
            failed = todo.skipped_failed + run(todo, backend, sink, chunk_size, lambda n: progress.advance(task, n))
    except BatchError as exc:
        _fail(str(exc))
    except KeyboardInterrupt:  # Typer would exit 130 without a word
        typer.echo("stance-region: interrupted; rerun the same command to resume", err=True)
        raise typer.Exit(130) from None
    finally:
        if output is not None:
            sink.close()
    if failed:
        typer.echo(f"stance-region: {failed} of {len(todo.ids)} lines failed (their records are problem objects)",
                   err=True)
        raise typer.Exit(1)


@app.command()
def rays(
    source: Annotated[str, typer.Argument(help="A stance or a POST /v1/rays body (JSON file), or - for stdin.",
                                          metavar="FILE|-")],
    step: Annotated[float | None, typer.Option(help="Angle step in degrees (default 15).")] = None,
    origin: Annotated[str | None, typer.Option(help="Ray origin in metres (default: mean of the contacts).",
                                               metavar="X,Y")] = None,
    mu_band: Annotated[float | None, typer.Option("--mu-band", help="Relative band sigma: also mu (1 -/+ sigma).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the JSON of POST /v1/rays, not a table.")] = False,
    plot: Annotated[Path | None, typer.Option(help="Also draw region, band and rays to this .png or .svg.")] = None,
) -> None:
    """How far the centre of mass can move along rays from a point before the stance breaks (paper, section V)."""
    from pydantic import ValidationError

    from app.problems import validation_problem
    from app.rays import compute_rays, rays_request, rays_table
    from app.schemas import RaysRequest
    from solver.errors import SolverFailure, StanceError

    try:
        data = json.loads(_read(source))
        xy = None if origin is None else [float(v) for v in origin.split(",")]
    except ValueError as exc:
        _fail(f"{source} is not valid JSON or --origin is not X,Y: {exc}")
    if plot is not None and plot.suffix.lower() not in (".png", ".svg"):
        _fail(f"--plot must end in .png or .svg, got {plot.name}")
    try:
        req = RaysRequest.model_validate(rays_request(data, step, xy, mu_band)).model_dump(exclude_none=True)
        out = compute_rays(req).to_dict()
        if plot is not None:
            from app.rays import save_rays_plot

            save_rays_plot(req, out, plot)
    except ValidationError as exc:
        lines = "; ".join(f"{e['pointer'] or '/'}: {e['detail']}" for e in validation_problem(exc.errors()).get("errors", []))
        _fail(f"invalid request: {lines}")
    except StanceError as exc:
        _fail(f"invalid request at {exc.field or '/'}: {exc}")
    except SolverFailure as exc:
        _fail(f"solver failure: {exc}")
    except ImportError as exc:
        _fail(f"--plot needs the plot extra (pip install 'stance-region[plot]'): {exc}")
    except OSError as exc:
        _fail(f"cannot write {plot}: {exc.strerror or exc}")
    if as_json:
        typer.echo(json.dumps(out, indent=2))
        return
    from rich.console import Console

    console = Console(width=100)
    console.print(rays_table(out))
    if out["note"]:
        console.print(out["note"])


def main() -> None:
    """Entry point of the ``stance-region`` script."""
    try:
        app()
    except KeyboardInterrupt:
        typer.echo("stance-region: interrupted", err=True)
        raise SystemExit(130) from None


if __name__ == "__main__":
    main()
