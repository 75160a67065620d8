"""Ray queries at the edges: a ``POST /v1/rays`` body to :func:`solver.ray_queries`, and its table for the CLI.

The HTTP service and the ``stance-region rays`` command share these, so that both validate the
same way and point at the same fields.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from solver.errors import StanceError
from solver.rays import DEFAULT_STEP, RayQueries, ray_queries
from solver.stance import Stance

__all__ = ["STATE_LETTERS", "compute_rays", "rays_request", "rays_table"]

#: One letter per contact state in the table: lifted, sliding, sticking.
STATE_LETTERS = {"lifted": "L", "sliding": "S", "sticking": "T"}
#: Keys of a stance file that a ray query reads (region options such as method are not its business).
_STANCE_KEYS = ("contacts", "mu", "weight")


def compute_rays(request: Mapping[str, Any]) -> RayQueries:
    """The ray queries of a validated ``RaysRequest`` (as a dict).

    Raises
    ------
    StanceError
        With the field as a pointer into the request (``/stance/contacts/0/normal``, ``/origin``).
    SolverFailure
        Clarabel could not answer some ray after a retry.
    """
    try:
        stance = Stance.from_dict(request["stance"])
    except StanceError as exc:  # the stance is nested in the request
        raise StanceError(str(exc), "/stance" + exc.field) from exc
    return ray_queries(
        stance, request.get("origin"), request.get("angles"), request.get("step", DEFAULT_STEP), request.get("mu_band")
    )


def rays_request(
    data: Any, step: float | None = None, origin: list[float] | None = None, mu_band: float | None = None
) -> dict[str, Any]:
    """A ``POST /v1/rays`` body from a file's JSON and command-line options (which win).

    The file is either such a body (with ``stance``) or a stance (with ``contacts``); a stance
    file's ``mu_band`` is kept, its region options (``method``, ``tolerance``, ...) are not.

    Examples
    --------
    >>> rays_request({"contacts": [], "mu": 0.3, "method": "socp"}, step=30)
    {'stance': {'contacts': [], 'mu': 0.3}, 'step': 30}
    """
    if isinstance(data, Mapping) and "stance" not in data and "contacts" in data:
        req: dict[str, Any] = {"stance": {k: data[k] for k in _STANCE_KEYS if k in data}}
        if data.get("mu_band") is not None:
            req["mu_band"] = data["mu_band"]
    elif isinstance(data, Mapping):
        req = dict(data)
    else:
        return {"stance": data}  # let validation say what is wrong
    if step is not None:
        req.pop("angles", None)
        req["step"] = step
    if origin is not None:
        req["origin"] = origin
    if mu_band is not None:
        req["mu_band"] = mu_band
    return req


def _m(v: float | None) -> str:
    return "-" if v is None else f"{v:.6f}"


def rays_table(out: Mapping[str, Any]) -> Any:
    """A :class:`rich.table.Table` of :meth:`solver.rays.RayQueries.to_dict` output."""
    from rich.table import Table

    band = out.get("band")
    o = out["origin"]
    title = f"rays from ({o[0]:.6g}, {o[1]:.6g}) m"
    if band is not None:
        lo, hi = band["mu_scale"]
        title += f", mu band x {lo:g} .. x {hi:g}"
    caption = "states: L lifted, S sliding, T sticking; type -: a corner (one force) or unbounded"
    table = Table(title=title, caption=caption)
    table.add_column("angle (deg)", justify="right")
    table.add_column("distance (m)", justify="right")
    table.add_column("type", justify="center")
    table.add_column("states", justify="center")
    if band is not None:
        table.add_column("distance_lower (m)", justify="right")
        table.add_column("distance_upper (m)", justify="right")
    for r in out["rays"]:
        states = "".join(STATE_LETTERS[s] for s in r["contact_states"]) if r["contact_states"] else "-"
        row = [f"{r['angle']:g}", _m(r["distance"]) if r["status"] == "bounded" else "unbounded",
               "-" if r["type"] is None else str(r["type"]), states]
        if band is not None:
            row += [_m(r.get("distance_lower")), _m(r.get("distance_upper"))]
        table.add_row(*row)
    return table


def save_rays_plot(request: Mapping[str, Any], out: Mapping[str, Any], path: Any) -> None:
    """Draw the region (SOCP), the band if asked for, the rays and their critical points to ``path``.

    Raises
    ------
    ImportError
        Without the plot extra.
    """
    from solver.band import mu_band
    from solver.plot import save_plot
    from solver.region import compute_region

    stance = Stance.from_dict(request["stance"])
    region = compute_region(stance, method="socp").to_dict()
    if request.get("mu_band") is not None:
        region["band"] = mu_band(stance, request["mu_band"]).to_dict()
    save_plot(region, path, stance=stance, rays=out)
