"""Pictures of the region: PNG pixels, SVG structure, reproducibility, projected cones."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from solver.plot import TYPE_COLOURS, com_margin, projected_cone, region_png, region_svg, save_plot  # noqa: E402
from solver.region import compute_region  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SVG = "{http://www.w3.org/2000/svg}"


@pytest.fixture(scope="module")
def paper() -> dict:
    return json.loads((ROOT / "examples" / "paper_stance.json").read_text())


@pytest.fixture(scope="module")
def paper_region(paper: dict) -> dict:
    return compute_region(paper, method="socp").to_dict()


def _types(region: dict) -> set[int]:
    return {p["type"] for p in region["socp"]["boundary"] if p["type"] in (1, 2, 3)}


def _rgb(hex_colour: str) -> np.ndarray:
    return np.array([int(hex_colour[i : i + 2], 16) for i in (1, 3, 5)], dtype=np.uint8)


def test_paper_region_has_typed_boundary(paper_region: dict) -> None:
    # The tests below check the colours of whatever types the solver reports; make sure that is
    # more than one type, or they would prove little.
    assert len(_types(paper_region)) >= 2, paper_region["socp"]["boundary"]


def test_png_size_and_type_colours(tmp_path: Path, paper: dict, paper_region: dict) -> None:
    import matplotlib.image

    out = tmp_path / "paper.png"
    save_plot(paper_region, out, stance=paper)
    img = matplotlib.image.imread(out)
    assert img.shape[:2] == (560, 800)
    rgb = np.round(img[:, :, :3] * 255).astype(np.uint8)
    present = _types(paper_region)
    for t in (1, 2, 3):
        count = int(np.all(rgb == _rgb(TYPE_COLOURS[t]), axis=2).sum())
        if t in present:
            assert count > 50, f"type {t} colour {TYPE_COLOURS[t]} not drawn ({count} pixels)"
        else:
            assert count == 0, f"type {t} is not in the boundary but its colour is drawn"
    # the region fill is there too
    assert int(np.all(np.abs(rgb.astype(int) - [177, 212, 231]) <= 3, axis=2).sum()) > 1000


def test_png_bytes_match_save_plot(tmp_path: Path, paper_region: dict) -> None:
    out = tmp_path / "x.png"
    save_plot(paper_region, out)  # positional form used by the CLI
    data = region_png(paper_region)
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and out.read_bytes() == data


def _groups(svg: str) -> dict[str, ET.Element]:
    root = ET.fromstring(svg)
    return {g.get("id"): g for g in root.iter(f"{SVG}g") if g.get("id")}


def test_svg_structure_and_colours(paper: dict, paper_region: dict) -> None:
    svg = region_svg(paper_region, paper)
    groups = _groups(svg)
    assert "region" in groups and groups["region"].find(f"{SVG}path") is not None
    assert "support-polygon" in groups and "outer-polygon" in groups and "legend" in groups
    for i in (1, 2, 3):
        assert f"contact-{i}" in groups and f"cone-{i}" in groups
    assert "normal-3" in groups and "normal-1" not in groups  # x1, x2 are flat: no projected normal
    boundary = paper_region["socp"]["boundary"]
    drawn = [k for k in groups if k.startswith("boundary-")]
    assert len(drawn) == len([p for p in boundary if len(p["points"]) >= 2])
    for i, piece in enumerate(boundary):
        g = groups[f"boundary-{i}-type-{piece['type']}"]
        style = g.find(f"{SVG}path").get("style")
        colour = TYPE_COLOURS[piece["type"]] if piece["type"] in TYPE_COLOURS else TYPE_COLOURS[None]
        assert f"stroke: {colour}" in style
    for t in (1, 2, 3):
        in_svg = TYPE_COLOURS[t] in svg
        assert in_svg == (t in _types(paper_region)), t
    assert "type 1: tipping" in svg and "x3" in svg  # svg.fonttype none: text stays text


def test_svg_is_reproducible(paper: dict, paper_region: dict) -> None:
    a = region_svg(paper_region, paper, com=[0.08, 0.05])
    b = region_svg(json.loads(json.dumps(paper_region)), dict(paper), com=[0.08, 0.05])
    assert a == b
    assert "<dc:date>" not in a
    c = region_svg(paper_region, paper, com=[0.08, 0.06])
    assert c != a  # the COM is really drawn
    assert 'id="com"' in a and 'id="com-margin"' in a


def test_svg_region_dict_only() -> None:
    flat = {"contacts": [{"position": [x, y, 0.0], "normal": [0, 0, 1]} for x, y in [(0, 0), (1, 0), (1, 1), (0, 1)]]}
    region = compute_region(flat, method="socp").to_dict()
    svg = region_svg(region)  # positional form used by the service
    groups = _groups(svg)
    assert "region" in groups and "support-polygon" in groups and "contact-1" not in groups
    assert TYPE_COLOURS[1] in svg


def test_empty_region_picture(tmp_path: Path) -> None:
    n = [math.sin(math.radians(55)), 0.0, math.cos(math.radians(55))]
    stance = {"contacts": [{"position": p, "normal": n} for p in ([0, 0, 0], [0.3, 0, 0], [0.15, 0.25, 0])], "mu": 0.1}
    region = compute_region(stance, method="socp").to_dict()
    assert region["status"] == "empty"
    svg = region_svg(region, stance)
    assert svg.count("empty: no COM balances") >= 2  # title and note
    assert "region" not in _groups(svg)
    save_plot(region, tmp_path / "empty.png", stance)
    assert (tmp_path / "empty.png").stat().st_size > 1000


def test_unbounded_region_picture() -> None:
    from tests.stances import CHIMNEY as chimney
    region = compute_region(chimney, method="socp").to_dict()
    assert region["status"] == "unbounded"
    svg = region_svg(region, chimney)
    assert "unbounded (drawn clipped)" in svg and "region" in _groups(svg)


def test_save_plot_rejects_other_formats(tmp_path: Path, paper_region: dict) -> None:
    with pytest.raises(ValueError, match="png or .svg"):
        save_plot(paper_region, tmp_path / "x.pdf")
    assert not (tmp_path / "x.pdf").exists()


@pytest.mark.parametrize(
    ("normal", "mu"),
    [([0.3, -0.2, 0.6], 0.26), ([1, 0, 0], 1.0), ([-0.17101, -0.46985, 0.86603], 0.2), ([0.2, 0.5, -0.4], 0.3)],
)
def test_projected_cone_matches_sampled_cone(normal: list[float], mu: float) -> None:
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    s = np.cross(n, [0.0, 0.0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0.0, 0.0])
    s /= np.linalg.norm(s)
    t = np.cross(n, s)
    phi = np.linspace(0, 2 * np.pi, 200001)
    d = n[None, :] + mu * (np.cos(phi)[:, None] * s + np.sin(phi)[:, None] * t)
    cone = projected_cone(normal, mu)
    assert cone is not None
    centre, half = cone
    ang = np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - centre)))
    assert abs(np.max(np.abs(ang)) - half) < 1e-6
    assert abs(ang.max() + ang.min()) < 1e-6  # symmetric about the projected normal


def test_projected_cone_whole_plane() -> None:
    assert projected_cone([0, 0, 1], 0.0) is None
    assert projected_cone([0.1, 0, 1], 0.2) is None  # e inside the cone: quasi-flat
    assert projected_cone([0.1, 0, -1], 0.2) is None  # -e inside: every horizontal direction too
    assert projected_cone([0.3, 0, 1], 0.2) is not None


def test_com_margin_sign() -> None:
    square = [[0, 0], [1, 0], [1, 1], [0, 1]]
    assert com_margin(square, [0.5, 0.4]) == pytest.approx(0.4)
    assert com_margin(square, [1.5, 0.5]) == pytest.approx(-0.5)


def test_no_pyplot(tmp_path: Path) -> None:
    code = (
        "import sys; from solver.plot import region_svg, save_plot\n"
        "r = {'status': 'empty', 'dimension': None, 'stance': {'support_polygon': [[0, 0], [1, 0], [0, 1]]}}\n"
        f"region_svg(r); save_plot(r, {str(tmp_path / 'e.png')!r})\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot was imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
