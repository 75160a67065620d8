"""The layers drawn over the region on the top view: contacts and cones, the COM, band and rays.

Each function draws one layer on a matplotlib Axes and records what it drew in the caller's
artists ``out``, its legend ``handles`` and the points ``xs`` that frame the view; a layer with
nothing to draw returns at once. matplotlib is imported inside the functions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from solver.plot_geometry import com_margin, projected_cone
from solver.plot_style import BAND_COLOUR, COM_COLOUR, CONE_COLOUR, RAY_COLOUR, TYPE_COLOURS

__all__ = ["draw_band", "draw_com", "draw_contacts", "draw_rays"]


def draw_contacts(ax: Any, st: dict[str, Any] | None, diameter: float, out: dict[str, Any], handles: list[Any],
                  xs: list[np.ndarray]) -> None:
    """The contacts (numbered from 1 as in the paper), their projected normals and projected cones."""
    if st is None:
        return
    from matplotlib.patches import Circle, Patch, Wedge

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


def draw_com(ax: Any, com: Any, block: dict[str, Any] | None, out: dict[str, Any], handles: list[Any],
             xs: list[np.ndarray]) -> None:
    """The COM as a star (coloured when it holds) and a circle of radius ``|margin|``.

    Without a given margin it is the signed distance to the drawn region's polygon.
    """
    parts = _com_parts(com)
    if parts is None:
        return
    from matplotlib.patches import Circle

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


def draw_band(ax: Any, band: Any, st: dict[str, Any] | None, out: dict[str, Any], handles: list[Any],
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


def draw_rays(ax: Any, rays: Any, diameter: float, out: dict[str, Any], handles: list[Any],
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
