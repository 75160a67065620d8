r"""Top-view pictures of :math:`\tilde{\mathcal R}` (PNG and reproducible SVG) with matplotlib.

:func:`region_svg`, :func:`region_png` and :func:`save_plot` render the top view of
:func:`~solver.plot_view.plot_region` (what is drawn, after the paper's figures, is described
there). The same input gives the same SVG bytes: a fixed hash salt, text kept as text, no date.

matplotlib is imported lazily inside the functions, and never through ``pyplot``: every figure is
a :class:`matplotlib.figure.Figure` with its own canvas, so the module is safe in a server.

The pieces of a picture live beside their concepts and are re-exported here: the palette
(:mod:`solver.plot_style`), the projected cones and the COM margin (:mod:`solver.plot_geometry`),
the drawing on an Axes (:mod:`solver.plot_view`, :mod:`solver.plot_layers`).
"""

from __future__ import annotations

import io
import threading
from pathlib import Path
from typing import Any

from solver.plot_geometry import com_margin, projected_cone
from solver.plot_style import ANALYTIC_COLOUR as ANALYTIC_COLOUR
from solver.plot_style import BAND_COLOUR as BAND_COLOUR
from solver.plot_style import COM_COLOUR as COM_COLOUR
from solver.plot_style import CONE_COLOUR as CONE_COLOUR
from solver.plot_style import OUTER_COLOUR as OUTER_COLOUR
from solver.plot_style import RAY_COLOUR as RAY_COLOUR
from solver.plot_style import REGION_FILL as REGION_FILL
from solver.plot_style import SUPPORT_COLOUR as SUPPORT_COLOUR
from solver.plot_style import TYPE_COLOURS, TYPE_LABELS
from solver.plot_view import plot_region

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

_SVG_SALT = "stance-region"
#: rc_context changes matplotlib's global rcParams: renders in server threads take turns.
_RENDER_LOCK = threading.Lock()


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
