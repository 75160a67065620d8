"""The fixed palette of the pictures: boundary types, region, cones, COM, band and rays.

The boundary types keep their colours everywhere they are drawn (the SVG and PNG pictures, and the
web page of the service), so that a type reads the same in every picture.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "ANALYTIC_COLOUR",
    "BAND_COLOUR",
    "COM_COLOUR",
    "CONE_COLOUR",
    "OUTER_COLOUR",
    "RAY_COLOUR",
    "REGION_FILL",
    "SUPPORT_COLOUR",
    "TYPE_COLOURS",
    "TYPE_LABELS",
    "TYPE_ORDER",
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
#: The order of the boundary types in a legend.
TYPE_ORDER: list[Any] = [1, 2, 3, "clip", None]
