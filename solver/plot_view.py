r"""The top view of :math:`\tilde{\mathcal R}` drawn on a matplotlib Axes, as in Or & Rimon's figures.

The picture follows the figures of Or & Rimon: the horizontal plane seen from above, the
projected contacts :math:`\tilde x_i` (numbered from 1 as in the paper), each contact's projected
normal and projected friction cone :math:`\tilde{\mathcal C}_i` (the whole plane for a quasi-flat
contact, else a planar sector), the support polygon :math:`\tilde\Pi` (dashed), the region
shaded and its boundary coloured by the paper's boundary types. The layers over the region
(contacts, COM, friction band, rays) are :mod:`solver.plot_layers`.

matplotlib is imported inside :func:`plot_region`, and a new figure is a
:class:`matplotlib.figure.Figure`, never one of ``pyplot``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from solver.plot_layers import draw_band, draw_com, draw_contacts, draw_rays
from solver.plot_style import ANALYTIC_COLOUR, OUTER_COLOUR, REGION_FILL, SUPPORT_COLOUR, TYPE_COLOURS, TYPE_LABELS, TYPE_ORDER

__all__ = ["plot_region"]


def _stance_arrays(stance: Any) -> dict[str, Any] | None:
    """Positions, normals, mu and quasi-flatness from a Stance, a request dict or None."""
    if stance is None:
        return None
    from solver.stance import Stance

    if not isinstance(stance, Stance):
        if isinstance(stance, Mapping) and "contacts" not in stance and isinstance(stance.get("stance"), Mapping):
            stance = stance["stance"]  # a ray request
        # only the stance itself: request options (mu_band, detail, ...) are not the picture's business
        stance = Stance.from_dict({k: stance[k] for k in ("contacts", "mu", "weight") if k in stance})
    return {
        "positions": np.asarray(stance.positions),
        "normals": np.asarray(stance.normals),
        "mu": np.asarray(stance.mu),
        "quasi_flat": [bool(v) for v in stance.quasi_flat_contacts],
        "support_polygon": np.asarray(stance.support_polygon),
        "diameter": float(stance.diameter),
    }


def _as_dict(region: Any) -> dict[str, Any]:
    if hasattr(region, "to_dict"):
        region = region.to_dict()
    if not isinstance(region, Mapping):
        raise TypeError(f"region must be Region.to_dict() output, got {type(region).__name__}")
    return dict(region)


def _block(region: Mapping[str, Any]) -> tuple[str | None, dict[str, Any] | None]:
    """The block to draw: SOCP if present, else an analytic block with a polygon."""
    socp = region.get("socp")
    if isinstance(socp, Mapping) and "polygon" in socp:
        return "socp", dict(socp)
    ana = region.get("analytic")
    if isinstance(ana, Mapping) and "polygon" in ana:
        return "analytic", dict(ana)
    return None, None


def plot_region(
    region: Any,
    stance: Any = None,
    ax: Any = None,
    com: Any = None,
    *,
    title: str | None = None,
    rays: Any = None,
) -> dict[str, Any]:
    r"""Draw the top view of :math:`\tilde{\mathcal R}` on a matplotlib Axes.

    Parameters
    ----------
    region
        :meth:`solver.region.Region.to_dict` output (or a ``Region``).
    stance
        Optional :class:`~solver.stance.Stance` or request dict: draws the contacts (numbered from
        1), their projected normals and projected friction cones. Without it only the support
        polygon of the region's classification is drawn.
    ax
        Axes to draw on; ``None`` creates a new :class:`matplotlib.figure.Figure` (no pyplot).
    com
        Optional COM ``[x, y]`` (or ``{"com": [x, y], "margin": m, "holds": b}``): drawn as a point
        with a circle of radius ``|margin|`` (the signed distance to the drawn boundary when no
        margin is given).
    title
        Title; default from the status and area.
    rays
        Optional :meth:`solver.rays.RayQueries.to_dict` output (or the object): each ray from
        its origin, and its critical point as an ``x`` in the colour of its boundary type.

    Notes
    -----
    A region with a ``band`` (request option ``mu_band``) also gets the boundaries for
    :math:`\mu (1 - \sigma)` dashed and :math:`\mu (1 + \sigma)` solid, as in Fig. 3(c).

    Returns
    -------
    dict
        The artists: ``figure``, ``ax``, ``region`` (the filled polygon or None), ``boundary``
        (list of ``(type, Line2D)``), ``support``, ``outer``, ``analytic``, ``contacts``,
        ``normals``, ``cones``, ``com``, ``legend``, ``types`` (the boundary types drawn),
        ``band`` (the lower and upper lines) and ``rays`` (lines and markers).
    """
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Polygon

    reg = _as_dict(region)
    st = _stance_arrays(stance)
    standalone = ax is None
    if ax is None:
        fig = Figure(figsize=(8.0, 5.6), layout="constrained")
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    out: dict[str, Any] = {
        "figure": fig,
        "ax": ax,
        "region": None,
        "boundary": [],
        "support": None,
        "outer": None,
        "analytic": None,
        "contacts": [],
        "normals": [],
        "cones": [],
        "com": [],
        "legend": None,
        "types": [],
        "band": [],
        "rays": [],
    }
    status = reg.get("status")
    name, block = _block(reg)
    handles: list[Any] = []
    xs: list[np.ndarray] = []  # points that define the view

    # support polygon
    classification = reg.get("stance") or {}
    sp = st["support_polygon"] if st is not None else np.asarray(classification.get("support_polygon", []), dtype=float)
    sp = sp.reshape(-1, 2)
    if len(sp):
        xs.append(sp)
        closed = np.vstack([sp, sp[:1]])
        (line,) = ax.plot(
            closed[:, 0], closed[:, 1], ls="--", lw=1.0, color=SUPPORT_COLOUR, zorder=2, label="support polygon"
        )
        line.set_gid("support-polygon")
        out["support"] = line
        handles.append(line)
    diameter = st["diameter"] if st is not None else float(classification.get("diameter") or 0.0)
    if not diameter > 0:
        diameter = float(np.max(np.ptp(sp, axis=0))) if len(sp) > 1 else 1.0
        diameter = diameter if diameter > 0 else 1.0

    unbounded = status == "unbounded"
    if block is not None:
        poly = np.asarray(block.get("polygon", []), dtype=float).reshape(-1, 2)
        outer = np.asarray(block.get("outer_polygon", []), dtype=float).reshape(-1, 2)
        if len(outer) >= 3:
            patch = Polygon(outer, closed=True, fill=False, ec=OUTER_COLOUR, lw=0.8, zorder=1, label="outer polygon")
            patch.set_gid("outer-polygon")
            ax.add_patch(patch)
            out["outer"] = patch
            handles.append(patch)
        if len(poly) >= 3:
            patch = Polygon(poly, closed=True, fc=REGION_FILL, ec="none", alpha=0.8, zorder=1.5,
                            label=f"R~ ({name})")
            patch.set_gid("region")
            ax.add_patch(patch)
            out["region"] = patch
            handles.append(patch)
        elif len(poly):
            (line,) = ax.plot(poly[:, 0], poly[:, 1], "-o", color=REGION_FILL, lw=4, ms=6, zorder=1.5,
                              label=f"R~ ({name}, degenerate)")
            line.set_gid("region")
            out["region"] = line
            handles.append(line)
        if len(poly) and not unbounded:
            xs.append(poly)
        seen: list[Any] = []
        for i, piece in enumerate(block.get("boundary") or []):
            t = piece.get("type")
            pts = np.asarray(piece.get("points", []), dtype=float).reshape(-1, 2)
            if len(pts) < 2:
                continue
            colour = TYPE_COLOURS.get(t, TYPE_COLOURS[None])
            lw = 1.2 if t in ("clip", None) else 3.0
            (line,) = ax.plot(pts[:, 0], pts[:, 1], color=colour, lw=lw, solid_capstyle="butt", zorder=3)
            line.set_gid(f"boundary-{i}-type-{t}")
            out["boundary"].append((t, line))
            if t not in seen:
                seen.append(t)
        for t in TYPE_ORDER:
            if t in seen:
                handles.append(Line2D([], [], color=TYPE_COLOURS[t], lw=1.2 if t in ("clip", None) else 3.0,
                                      label=TYPE_LABELS[t]))
        out["types"] = [t for t in TYPE_ORDER if t in seen]

    # the analytic boundary, overlaid when the SOCP block is the main one
    ana = reg.get("analytic")
    if name == "socp" and isinstance(ana, Mapping) and "polygon" in ana:
        ap = np.asarray(ana["polygon"], dtype=float).reshape(-1, 2)
        if len(ap) >= 2:
            closed = np.vstack([ap, ap[:1]])
            (line,) = ax.plot(closed[:, 0], closed[:, 1], ls=(0, (4, 2)), lw=1.0, color=ANALYTIC_COLOUR, zorder=4,
                              label="analytic boundary")
            line.set_gid("analytic")
            out["analytic"] = line
            handles.append(line)

    draw_band(ax, reg.get("band"), st, out, handles, xs, unbounded)
    draw_rays(ax, rays, diameter, out, handles, xs)

    draw_contacts(ax, st, diameter, out, handles, xs)

    draw_com(ax, com, block, out, handles, xs)

    # view, labels, title
    ax.set_aspect("equal", adjustable="box")
    if xs:
        allp = np.vstack(xs)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        if unbounded:
            lo, hi = lo - diameter, hi + diameter
        pad = 0.15 * max(float(np.max(hi - lo)), diameter * 0.5, 1e-6)
        ax.set_xlim(float(lo[0] - pad), float(hi[0] + pad))
        ax.set_ylim(float(lo[1] - pad), float(hi[1] + pad))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, lw=0.3, color="#dddddd")
    if title is None:
        if status == "empty":
            title = "empty: no COM balances"
        else:
            area = block.get("area") if block is not None else None
            title = f"R~: {status}"
            if unbounded:
                title += " (drawn clipped)"
            elif area is not None:
                title += f", area {float(area):.5g} m²"
            cc = reg.get("crosscheck")
            if isinstance(cc, Mapping) and "agree" in cc:
                title += f"; cross-check {'agrees' if cc['agree'] else 'DISAGREES'}"
    ax.set_title(title, fontsize=11)
    if status == "empty":
        ax.text(0.5, 0.5, "empty: no COM balances", transform=ax.transAxes, ha="center", va="center",
                fontsize=14, color="#aa0000", zorder=7)
    if handles:
        if standalone:
            leg = fig.legend(handles=handles, loc="outside right upper", fontsize=8, frameon=False)
        else:
            leg = ax.legend(handles=handles, loc="best", fontsize=8)
        leg.set_gid("legend")
        out["legend"] = leg
    return out
