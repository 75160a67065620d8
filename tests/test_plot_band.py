"""Pictures of the mu band (Fig. 3(c): lower dashed, upper solid) and of ray queries."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from solver import compute_region, mu_band, ray_queries  # noqa: E402
from solver.plot import BAND_COLOUR, TYPE_COLOURS, region_png, region_svg  # noqa: E402
from tests.stances import PAPER  # noqa: E402

SVG = "{http://www.w3.org/2000/svg}"
XLINK = "{http://www.w3.org/1999/xlink}"
SIGMA = 0.132


@pytest.fixture(scope="module")
def region() -> dict:
    d = compute_region(PAPER, method="socp").to_dict()
    d["band"] = mu_band(PAPER, SIGMA).to_dict()
    return d


@pytest.fixture(scope="module")
def rays() -> dict:
    return ray_queries(PAPER, step=15, mu_band=SIGMA).to_dict()


def _groups(svg: str) -> dict[str, ET.Element]:
    return {g.get("id"): g for g in ET.fromstring(svg).iter(f"{SVG}g") if g.get("id")}


def _vertices(path: ET.Element) -> np.ndarray:
    nums = [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?", path.get("d", ""))]
    return np.array(nums).reshape(-1, 2)


def test_band_lines_dashed_lower_solid_upper(region: dict) -> None:
    groups = _groups(region_svg(region, PAPER))
    for name, dashed in (("lower", True), ("upper", False)):
        path = groups[f"band-{name}"].find(f"{SVG}path")
        assert path is not None
        style = path.get("style", "")
        assert f"stroke: {BAND_COLOUR}" in style
        assert ("stroke-dasharray" in style) is dashed, (name, style)
        # closed polyline through every vertex of that region's polygon
        assert len(_vertices(path)) == len(region["band"][name]["polygon"]) + 1


def test_critical_points_are_drawn_where_the_rays_end(region: dict, rays: dict) -> None:
    svg = region_svg(region, PAPER, rays=rays)
    groups = _groups(svg)
    # the data -> pixel map is affine: fit it on the upper band line, then place each marker
    data = np.asarray(region["band"]["upper"]["polygon"], dtype=float)
    pix = _vertices(groups["band-upper"].find(f"{SVG}path"))[:-1]  # type: ignore[arg-type]
    design = np.column_stack([data, np.ones(len(data))])
    coef, *_ = np.linalg.lstsq(design, pix, rcond=None)
    assert np.max(np.abs(design @ coef - pix)) < 1e-3
    markers = [g for gid, g in groups.items() if gid.startswith("critical-")]
    assert len(markers) == len(rays["rays"]) == 24
    for i, r in enumerate(rays["rays"]):
        g = groups[f"critical-{i}-type-{r['type']}"]
        use = next(g.iter(f"{SVG}use"))
        want = np.array([*r["point"], 1.0]) @ coef
        got = np.array([float(use.get("x")), float(use.get("y"))])  # type: ignore[arg-type]
        assert np.allclose(got, want, atol=1e-3), (i, got, want)
        assert f"stroke: {TYPE_COLOURS[r['type']]}" in use.get("style", "")
        assert f"ray-{i}" in groups


def test_png_band_colour_only_with_a_band(region: dict) -> None:
    import io

    import matplotlib.image

    def count(d: dict) -> int:
        img = matplotlib.image.imread(io.BytesIO(region_png(d, PAPER)))
        rgb = np.round(img[:, :, :3] * 255).astype(int)
        want = [int(BAND_COLOUR[i : i + 2], 16) for i in (1, 3, 5)]
        return int(np.all(rgb == want, axis=2).sum())

    plain = {k: v for k, v in region.items() if k != "band"}
    assert count(region) > 200 and count(plain) == 0


def test_request_with_mu_band_draws_and_is_reproducible(region: dict, rays: dict) -> None:
    request = {**PAPER, "mu_band": SIGMA, "method": "socp"}
    a = region_svg(region, request, rays=rays)
    assert a == region_svg(region, request, rays=rays)
    assert 'id="contact-3"' in a and 'id="ray-origin"' in a
