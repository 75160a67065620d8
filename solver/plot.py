r"""Top-view pictures of :math:`\tilde{\mathcal R}` (PNG and reproducible SVG) with matplotlib.

The picture follows the figures of Or & Rimon: the horizontal plane seen from above, the
projected contacts :math:`\tilde x_i` (numbered from 1 as in the paper), each contact's projected
normal and projected friction cone :math:`\tilde{\mathcal C}_i` (the whole plane for a quasi-flat
contact, else a planar sector), the support polygon :math:`\tilde\Pi` (dashed), the region
shaded and its boundary coloured by the paper's boundary types.

matplotlib is imported lazily inside the functions, and never through ``pyplot``: every figure is
a :class:`matplotlib.figure.Figure` with its own canvas, so the module is safe in a server.
"""

from __future__ import annotations

import io
import math
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "TYPE_COLOURS",
    "TYPE_LABELS",
    "projected_cone",
    "com_margin",
    "plot_region",
    "region_svg",
    "region_png",
    "save_plot",
]

#: Fixed colours of the boundary types (also used by the web page).
TYPE_COLOURS: dict[Any, str] = {
    1: "#1f77b4",
    2: "#ff7f0e",
    3: "#2ca02c",
    "clip": "#7f7f7f",
    None: "#444444",
}
#: Legend text of the boundary types.
TYPE_LABELS: dict[Any, str] = {
    1: "type 1: tipping (one force zero)",
    2: "type 2: slide at two, roll at one",
    3: "type 3: slide at all three",
    "clip": "clip box (unbounded region)",
    None: "untyped (corner / transition)",
}
REGION_FILL = "#9ecae1"
OUTER_COLOUR = "#bbbbbb"
SUPPORT_COLOUR = "#000000"
ANALYTIC_COLOUR = "#d62728"
CONE_COLOUR = "#9467bd"
COM_COLOUR = "#e377c2"
BAND_COLOUR = "#8c564b"
RAY_COLOUR = "#999999"
_TYPE_ORDER: list[Any] = [1, 2, 3, "clip", None]
_SVG_SALT = "stance-region"
#: rc_context changes matplotlib's global rcParams: renders in server threads take turns.
_RENDER_LOCK = threading.Lock()


# ---------------------------------------------------------------------- geometry helpers
def projected_cone(normal: Sequence[float], mu: float) -> tuple[float, float] | None:
    r"""The horizontal projection of the friction cone :math:`\{f : \|f_t\| \le \mu\, f\cdot n\}`.

    A cone of half-angle :math:`\alpha = \arctan\mu` about a unit axis at angle :math:`\gamma`
    from the vertical projects onto the whole plane when it contains :math:`\pm e`
    (:math:`\alpha \ge \gamma` or :math:`\alpha \ge \pi - \gamma`); otherwise onto the sector about
    the projected normal whose half-angle :math:`\beta` comes from the vertical planes tangent to
    the cone: :math:`\sin\beta = \sin\alpha / \sin\gamma`.

    Parameters
    ----------
    normal
        Contact normal (any non-zero length).
    mu
        Friction coefficient.

    Returns
    -------
    tuple of float or None
        ``(centre, half_angle)`` in radians, or ``None`` when the projection is the whole plane.

    Examples
    --------
    >>> projected_cone([0, 0, 1], 0.5) is None
    True
    >>> c, b = projected_cone([1, 0, 0], 1.0)   # vertical wall, mu = 1: a 90-degree sector
    >>> round(math.degrees(c), 6), round(math.degrees(b), 6)
    (0.0, 45.0)
    """
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    alpha = math.atan(float(mu))
    gamma = math.acos(max(-1.0, min(1.0, float(n[2]))))
    horiz = math.hypot(float(n[0]), float(n[1]))
    if alpha >= gamma - 1e-12 or alpha >= math.pi - gamma - 1e-12 or horiz <= 1e-12:
        return None
    beta = math.asin(min(1.0, math.sin(alpha) / math.sin(gamma)))
    return math.atan2(float(n[1]), float(n[0])), beta


def com_margin(polygon: Any, com: Any) -> float:
    """Signed distance (m) from a COM to the boundary of a convex polygon: positive inside.

    Examples
    --------
    >>> square = [[0, 0], [1, 0], [1, 1], [0, 1]]
    >>> com_margin(square, [0.25, 0.5]), com_margin(square, [2, 0.5])
    (0.25, -1.0)
    """
    from shapely.geometry import Point, Polygon

    p = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
    pt = Point(float(com[0]), float(com[1]))
    if len(p) < 3:
        return -float(min(math.hypot(*(q - np.asarray(com[:2], dtype=float))) for q in p)) if len(p) else -math.inf
    poly = Polygon(p)
    d = float(poly.exterior.distance(pt))
    return d if poly.contains(pt) else -d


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


def _com_parts(com: Any) -> tuple[np.ndarray, float | None, bool | None] | None:
    """A COM as ``[x, y]`` or a mapping with ``com``/``point`` and optional ``margin``, ``holds``."""
    if com is None:
        return None
    margin = holds = None
    if isinstance(com, Mapping):
        margin = com.get("margin")
        holds = com.get("holds")
        com = com.get("com", com.get("point"))
    c = np.asarray(com, dtype=np.float64).reshape(-1)[:2]
    return c, (None if margin is None else float(margin)), holds


# ---------------------------------------------------------------------- drawing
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
    from matplotlib.patches import Circle, Patch, Polygon, Wedge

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
        for t in _TYPE_ORDER:
            if t in seen:
                handles.append(Line2D([], [], color=TYPE_COLOURS[t], lw=1.2 if t in ("clip", None) else 3.0,
                                      label=TYPE_LABELS[t]))
        out["types"] = [t for t in _TYPE_ORDER if t in seen]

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

    _draw_band(ax, reg.get("band"), st, out, handles, xs, unbounded)
    _draw_rays(ax, rays, diameter, out, handles, xs)

    # contacts, projected normals and cones
    if st is not None:
        pos = st["positions"]
        xs.append(pos[:, :2])
        r = 0.3 * diameter
        plane_noted = False
        for i in range(len(pos)):
            x, y = float(pos[i, 0]), float(pos[i, 1])
            cone = projected_cone(st["normals"][i], float(st["mu"][i]))
            art: Any
            if cone is None:
                art = Circle((x, y), r, fill=False, ec=CONE_COLOUR, lw=0.6, ls=":", zorder=0.5,
                             label=None if plane_noted else "projected cone = whole plane (quasi-flat)")
                if not plane_noted:
                    handles.append(art)
                plane_noted = True
            else:
                centre, half = cone
                degs = math.degrees(centre - half), math.degrees(centre + half)
                art = Wedge((x, y), r, *degs, fc=CONE_COLOUR, ec=CONE_COLOUR, alpha=0.18, lw=0.6, zorder=0.5)
            art.set_gid(f"cone-{i + 1}")
            ax.add_patch(art)
            out["cones"].append(art)
            nh = st["normals"][i, :2]
            if math.hypot(float(nh[0]), float(nh[1])) > 1e-9:
                ann = ax.annotate("", xy=(x + r * float(nh[0]), y + r * float(nh[1])), xytext=(x, y),
                                  arrowprops={"arrowstyle": "->", "color": CONE_COLOUR, "lw": 1.2}, zorder=4)
                if ann.arrow_patch is not None:
                    ann.arrow_patch.set_gid(f"normal-{i + 1}")
                out["normals"].append(ann)
            (dot,) = ax.plot([x], [y], "o", color="#000000", ms=5, zorder=5)
            dot.set_gid(f"contact-{i + 1}")
            label = ax.annotate(f"x{i + 1}", (x, y), xytext=(5, 5), textcoords="offset points", fontsize=9, zorder=5)
            out["contacts"].append((dot, label))
        if any(projected_cone(st["normals"][i], float(st["mu"][i])) is not None for i in range(len(pos))):
            handles.append(Patch(fc=CONE_COLOUR, alpha=0.18, label="projected friction cone"))

    # the COM
    parts = _com_parts(com)
    if parts is not None:
        c, margin, holds = parts
        if margin is None and block is not None and len(block.get("polygon", [])) >= 3:
            margin = com_margin(block["polygon"], c)
        inside = holds if holds is not None else (margin is not None and margin >= 0)
        (dot,) = ax.plot([c[0]], [c[1]], marker="*", ms=12, color=COM_COLOUR if inside else "#000000", ls="none",
                         zorder=6, label=f"COM ({'holds' if inside else 'falls'}"
                         + (f", margin {margin:.4g} m)" if margin is not None else ")"))
        dot.set_gid("com")
        out["com"].append(dot)
        handles.append(dot)
        if margin is not None and math.isfinite(margin) and margin != 0:
            ring = Circle((float(c[0]), float(c[1])), abs(margin), fill=False, ec=COM_COLOUR, lw=0.8, ls="--", zorder=6)
            ring.set_gid("com-margin")
            ax.add_patch(ring)
            out["com"].append(ring)
        xs.append(c.reshape(1, 2))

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


def _draw_band(ax: Any, band: Any, st: dict[str, Any] | None, out: dict[str, Any], handles: list[Any],
               xs: list[np.ndarray], unbounded: bool) -> None:
    """The band's lower boundary dashed and its upper one solid (Fig. 3(c) of the paper)."""
    if not isinstance(band, Mapping):
        return
    scales = list(band.get("mu_scale") or [math.nan, math.nan])
    mus = np.unique(st["mu"]) if st is not None else np.array([])
    for name, ls, scale in (("lower", (0, (5, 3)), scales[0]), ("upper", "-", scales[1])):
        poly = np.asarray((band.get(name) or {}).get("polygon", []), dtype=float).reshape(-1, 2)
        if len(poly) < 2:
            continue
        mu = f"{float(mus[0]) * scale:.4g}" if len(mus) == 1 else f"\u03bc \u00d7 {scale:.4g}"
        closed = np.vstack([poly, poly[:1]]) if len(poly) >= 3 else poly
        sign = "-" if name == "lower" else "+"
        (line,) = ax.plot(closed[:, 0], closed[:, 1], ls=ls, lw=1.4, color=BAND_COLOUR, zorder=3.5,
                          label=f"R~ for \u03bc = {mu} (\u03bc {sign} \u03c3)")
        line.set_gid(f"band-{name}")
        out["band"].append(line)
        handles.append(line)
        if not unbounded:
            xs.append(poly)


def _draw_rays(ax: Any, rays: Any, diameter: float, out: dict[str, Any], handles: list[Any],
               xs: list[np.ndarray]) -> None:
    """Rays from their origin and their critical points, marked by boundary type."""
    if rays is None:
        return
    from matplotlib.lines import Line2D

    rq = rays.to_dict() if hasattr(rays, "to_dict") else rays
    o = np.asarray(rq.get("origin", [0.0, 0.0]), dtype=float)
    (mark,) = ax.plot([o[0]], [o[1]], marker="+", ms=10, color="#000000", ls="none", zorder=6,
                      label="ray origin" + ("" if rq.get("origin_holds") else " (does not hold)"))
    mark.set_gid("ray-origin")
    out["rays"].append(mark)
    handles.append(mark)
    xs.append(o.reshape(1, 2))
    seen: set[Any] = set()
    for i, r in enumerate(rq.get("rays") or []):
        u = np.asarray(r["direction"], dtype=float)
        end = np.asarray(r["point"], dtype=float) if r.get("point") is not None else o + 100 * diameter * u
        (line,) = ax.plot([o[0], end[0]], [o[1], end[1]], color=RAY_COLOUR, lw=0.6,
                          ls="-" if r.get("point") is not None else ":", zorder=2.5)
        line.set_gid(f"ray-{i}")
        out["rays"].append(line)
        if r.get("point") is None:
            continue
        t = r.get("type")
        (x,) = ax.plot([end[0]], [end[1]], marker="x", ms=7, mew=1.6, ls="none", zorder=6,
                       color=TYPE_COLOURS.get(t, TYPE_COLOURS[None]))
        x.set_gid(f"critical-{i}-type-{t}")
        out["rays"].append(x)
        seen.add(t)
    if seen:
        handles.append(Line2D([], [], marker="x", ls="none", color="#000000", label="ray critical points (by type)"))


def _render(region: Any, fmt: str, stance: Any = None, com: Any = None, dpi: int = 100, rays: Any = None) -> bytes:
    import matplotlib

    rc: Any = {"svg.hashsalt": _SVG_SALT, "svg.fonttype": "none", "path.simplify": False}
    with _RENDER_LOCK, matplotlib.rc_context(rc):
        artists = plot_region(region, stance=stance, com=com, rays=rays)
        fig = artists["figure"]
        buf = io.BytesIO()
        if fmt == "svg":
            from matplotlib.backends.backend_svg import FigureCanvasSVG

            FigureCanvasSVG(fig)
            fig.savefig(buf, format="svg", metadata={"Date": None})
        elif fmt == "png":
            from matplotlib.backends.backend_agg import FigureCanvasAgg

            FigureCanvasAgg(fig)
            fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
        else:
            raise ValueError(f"unsupported plot format {fmt!r}: use .png or .svg")
    return buf.getvalue()


def region_svg(region: Any, stance: Any = None, com: Any = None, rays: Any = None) -> str:
    """The top view as a reproducible SVG document (same input, same bytes).

    Examples
    --------
    >>> empty = {"status": "empty", "dimension": None, "stance": {"support_polygon": [[0, 0], [1, 0], [0, 1]]}}
    >>> svg = region_svg(empty)
    >>> svg.startswith("<?xml") and "empty: no COM balances" in svg
    True
    """
    return _render(region, "svg", stance, com, rays=rays).decode("utf-8")


def region_png(region: Any, stance: Any = None, com: Any = None, dpi: int = 100, rays: Any = None) -> bytes:
    """The top view as PNG bytes (800 x 560 pixels at the default dpi)."""
    return _render(region, "png", stance, com, dpi, rays)


def save_plot(region: Any, path: str | Path, stance: Any = None, com: Any = None, rays: Any = None) -> None:
    """Write the top view to ``path``; the format comes from the suffix (``.png`` or ``.svg``).

    Raises
    ------
    ValueError
        For any other suffix.
    """
    p = Path(path)
    suffix = p.suffix.lower().lstrip(".")
    if suffix not in ("png", "svg"):
        raise ValueError(f"unsupported plot format {p.suffix!r} for {str(p)!r}: use .png or .svg")
    p.write_bytes(_render(region, suffix, stance, com, rays=rays))
