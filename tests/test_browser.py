"""The viewer page (app/static) in a real headless Chromium against a real uvicorn server.

The server is ``python -m uvicorn app.main:create_app --factory`` when ``app.main`` exists;
until then a small stand-in app (written to a temporary directory) serves the same static files
and answers ``POST /v1/regions`` / ``POST /v1/equilibrium`` from the solver, with RFC 9457
problems for invalid stances.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import socket
import subprocess
import sys
import textwrap
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest

pytestmark = [pytest.mark.browser, pytest.mark.e2e]

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "test-artifacts"
CHROMIUM = os.environ.get("CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]
TYPE_COLOURS = {"1": "#1f77b4", "2": "#ff7f0e", "3": "#2ca02c"}

STAND_IN_APP = '''
from pathlib import Path
import numpy as np
from fastapi import FastAPI, Request
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from solver.errors import StanceError
from solver.plot import com_margin
from solver.region import compute_region
from solver.socp import SupportSolver, SupportStatus
from solver.stance import Stance

STATIC = Path({static!r})


def problem(exc):
    return JSONResponse({{"type": "/problems/invalid-stance", "title": "Invalid stance", "status": 422,
                         "detail": str(exc), "errors": [{{"pointer": exc.field, "detail": str(exc)}}]}},
                        status_code=422, media_type="application/problem+json")


def create_app():
    app = FastAPI()

    @app.get("/")
    def index():
        return FileResponse(STATIC / "index.html")

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.post("/v1/regions")
    async def regions(request: Request):
        body = await request.json()
        try:
            return compute_region(body).to_dict()
        except StanceError as exc:
            return problem(exc)

    @app.post("/v1/equilibrium")
    async def equilibrium(request: Request):
        body = await request.json()
        try:
            com = np.asarray(body.pop("com"), dtype=float)
            stance = Stance.from_dict(body)
        except StanceError as exc:
            return problem(exc)
        r = SupportSolver(stance, com=com).hold()
        region = compute_region(stance, method="socp").to_dict()
        margin = com_margin(region["socp"]["polygon"], com) if "polygon" in region.get("socp", {{}}) else None
        holds = r.status is SupportStatus.OPTIMAL
        return {{"holds": holds, "forces": r.forces.tolist() if holds else None,
                "contact_states": [s.value for s in r.states] if holds else None,
                "margin": margin, "margin_bound": region["socp"].get("hausdorff_bound")}}
'''


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _real_app_available() -> bool:
    return (ROOT / "app" / "main.py").exists()


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    port = _free_port()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    if _real_app_available():
        target, app_dir = "app.main:create_app", str(ROOT)
    else:
        d = tmp_path_factory.mktemp("standin")
        (d / "standin_app.py").write_text(textwrap.dedent(STAND_IN_APP.format(static=str(ROOT / "app" / "static"))))
        target, app_dir = "standin_app:create_app", str(d)
        env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    log = open(tmp_path_factory.mktemp("log") / "uvicorn.log", "w+b")  # noqa: SIM115
    proc = subprocess.Popen(
        [sys.executable, "-m", "uvicorn", target, "--factory", "--app-dir", app_dir,
         "--host", "127.0.0.1", "--port", str(port), "--log-level", "warning"],
        cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                with urllib.request.urlopen(base + "/", timeout=1) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if proc.poll() is not None or time.monotonic() > deadline:
                log.seek(0)
                pytest.fail(f"uvicorn did not start ({target}): {log.read().decode(errors='replace')[-3000:]}")
            time.sleep(0.1)
        yield base
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    if not (Path(CHROMIUM).exists() or shutil.which(CHROMIUM)):
        pytest.skip(f"no Chromium at {CHROMIUM} (run `make chromium`)")
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture()
def page(browser, server):  # type: ignore[no-untyped-def]
    ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
    pg = ctx.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.on("console", lambda m: errors.append(m.text) if m.type == "error" and "422" not in m.text else None)
    pg.goto(server + "/")
    yield pg
    ctx.close()
    assert not errors, f"JavaScript errors on the page: {errors}"


def _wait_ready(pg) -> None:  # type: ignore[no-untyped-def]
    pg.wait_for_function("['ready', 'error'].includes(document.body.dataset.state)")


def _area(pg) -> float:  # type: ignore[no-untyped-def]
    return float(pg.locator("#area").inner_text())


def _expected(mu: float) -> dict:
    from solver.region import compute_region

    data = json.loads((ROOT / "examples" / "paper_stance.json").read_text())
    data["mu"] = mu
    return compute_region(data, method="socp").to_dict()


def test_paper_example_region_types_and_slider(page, server) -> None:  # type: ignore[no-untyped-def]
    ARTIFACTS.mkdir(exist_ok=True)
    page.select_option("#examples", "paper")
    _wait_ready(page)
    expected = _expected(0.26)
    assert page.locator("#status").inner_text().startswith("bounded")
    d = page.locator("#region-path").get_attribute("d")
    assert d and d.startswith("M") and d.endswith("Z") and d.count("L") >= 10
    assert math.isclose(_area(page), expected["socp"]["area"], rel_tol=1e-4)

    # the boundary types the solver reports are exactly the ones in the legend and the drawing
    want = sorted({str(p["type"]) for p in expected["socp"]["boundary"] if p["type"] in (1, 2, 3)})
    assert want, "the paper stance should have typed boundary pieces"
    legend = sorted(page.locator("#legend li[data-type]").evaluate_all(
        "els => els.map(e => e.dataset.type).filter(t => ['1','2','3'].includes(t))"))
    assert legend == want
    for t in want:
        strokes = page.locator(f"#boundary path.boundary[data-type='{t}']").evaluate_all(
            "els => els.map(e => e.getAttribute('stroke'))")
        assert strokes and set(strokes) == {TYPE_COLOURS[t]}
        colour = page.locator(f"#legend li[data-type='{t}'] .swatch").evaluate(
            "e => getComputedStyle(e).borderTopColor")
        r, g, b = (int(TYPE_COLOURS[t][i:i + 2], 16) for i in (1, 3, 5))
        assert colour == f"rgb({r}, {g}, {b})"
    absent = {"1", "2", "3"} - set(want)
    for t in absent:
        assert page.locator(f"#legend li[data-type='{t}']").count() == 0
    assert page.locator("#verdict").inner_text().strip() not in ("", "\u2013")

    # hovering a typed piece shows its type, contact states and forces at the nearest vertex
    t = want[-1]
    hit = page.locator(f"#boundary-hits path[data-type='{t}']").first
    box = hit.bounding_box()
    assert box is not None
    pt = page.evaluate(
        f"""() => {{ const p = document.querySelector("#boundary-hits path[data-type='{t}']");
        const q = p.getPointAtLength(p.getTotalLength() / 2); const r = document.getElementById('plot').getBoundingClientRect();
        return [r.left + q.x * r.width / 640, r.top + q.y * r.height / 520]; }}"""
    )
    page.mouse.move(pt[0], pt[1])
    tip = page.locator("#tooltip")
    tip.wait_for(state="visible")
    text = tip.inner_text()
    assert tip.get_attribute("data-type") == t and f"type {t}" in text
    assert "contact states" in text and "f1 = (" in text and "sliding" in text
    page.screenshot(path=str(ARTIFACTS / "browser-paper.png"), full_page=True)
    page.mouse.move(5, 5)

    # moving the mu slider down shrinks the area shown
    before = _area(page)
    page.locator("#mu-slider").fill("0.2")
    page.wait_for_function(f"parseFloat(document.getElementById('area').textContent) < {before}")
    _wait_ready(page)
    after = _area(page)
    assert after < before
    assert math.isclose(after, _expected(0.2)["socp"]["area"], rel_tol=1e-4)
    assert json.loads(page.locator("#stance-json").input_value())["mu"] == 0.2
    page.screenshot(path=str(ARTIFACTS / "browser-mu-0.2.png"), full_page=True)


def test_zero_normal_error_is_shown_at_that_field(page) -> None:  # type: ignore[no-untyped-def]
    _wait_ready(page)
    cell = page.locator("#contacts-table td[data-pointer='/contacts/0/normal']")
    cell.locator("input").fill("0, 0, 0")
    cell.locator("input").press("Tab")
    err = cell.locator(".field-error")
    err.wait_for(state="visible")
    assert "zero" in err.inner_text().lower()
    assert "invalid" in (cell.get_attribute("class") or "")
    # no other cell is blamed
    assert page.locator("#contacts-table td.invalid").count() == 1
    assert page.locator("#status").inner_text() == "error"
    # the JSON text area carries the edit (table and JSON are in sync)
    assert json.loads(page.locator("#stance-json").input_value())["contacts"][0]["normal"] == [0, 0, 0]
    page.screenshot(path=str(ARTIFACTS / "browser-zero-normal.png"), full_page=True)
    # fixing it clears the error
    cell.locator("input").fill("0, 0, 1")
    cell.locator("input").press("Tab")
    page.wait_for_function("document.body.dataset.state === 'ready'")
    assert page.locator("#contacts-table td.invalid").count() == 0


def test_click_inside_and_outside(page) -> None:  # type: ignore[no-untyped-def]
    _wait_ready(page)
    region = _expected(0.26)["socp"]
    from shapely.geometry import Polygon

    centroid = Polygon(region["polygon"]).centroid
    cx, cy = centroid.x, centroid.y
    verdicts = {}
    # inside: the region's centroid; outside: beyond the support polygon, below edge x1-x2
    for name, (x, y) in {"inside": (cx, cy), "outside": (0.08, -0.03)}.items():
        px, py = page.evaluate(f"window.stanceRegion.toPage({x}, {y})")
        page.mouse.click(px, py)
        page.wait_for_function("['true', 'false'].includes(document.getElementById('eq-result').dataset.holds)")
        verdicts[name] = (page.locator("#eq-result").get_attribute("data-holds"), page.locator("#eq-result").inner_text())
        if name == "inside":
            page.screenshot(path=str(ARTIFACTS / "browser-click-inside.png"), full_page=True)
    assert verdicts["inside"][0] == "true" and "holds" in verdicts["inside"][1] and "margin" in verdicts["inside"][1]
    assert verdicts["outside"][0] == "false" and "does not hold" in verdicts["outside"][1]
    assert page.locator("#com-marker").get_attribute("data-holds") == "false"


def test_examples_statuses(page) -> None:  # type: ignore[no-untyped-def]
    _wait_ready(page)
    for key, status in [("flat", "bounded"), ("chimney", "unbounded"), ("empty", "empty"), ("paper-high", "bounded")]:
        page.select_option("#examples", key)  # sets data-state "pending" synchronously
        _wait_ready(page)
        assert page.locator("#status").inner_text().startswith(status), key
        if status == "empty":
            assert page.locator("#region-path").count() == 0
            assert page.locator("#empty-note").text_content() == "empty: no COM balances"
            assert _area(page) == 0
        else:
            assert page.locator("#region-path").count() == 1
    page.select_option("#examples", "flat")
    _wait_ready(page)
    assert page.locator("#status").inner_text().startswith("bounded")
    assert math.isclose(_area(page), 0.12, rel_tol=1e-6)


def test_analytic_overlay_and_verdict(page) -> None:  # type: ignore[no-untyped-def]
    """The analytic boundary and the cross-check verdict: the real one, then a disagreement.

    The service's own answer for the paper stance agrees; a response altered in flight (the
    analytic polygon shrunk by 2%) must show as a disagreement.
    """
    _wait_ready(page)
    page.wait_for_function("document.getElementById('verdict').dataset.agree !== undefined")
    assert page.locator("#verdict").get_attribute("data-agree") == "true"
    real = page.locator("#analytic-path").get_attribute("d")
    assert real and real.endswith("Z")

    def augment(route):  # type: ignore[no-untyped-def]
        resp = route.fetch()
        body = resp.json()
        poly = body["socp"]["polygon"]
        cx = sum(p[0] for p in poly) / len(poly)
        cy = sum(p[1] for p in poly) / len(poly)
        body["analytic"] = {"status": "bounded", "polygon": [[cx + 0.98 * (x - cx), cy + 0.98 * (y - cy)] for x, y in poly],
                            "area": body["socp"]["area"] * 0.98**2, "boundary": []}
        body["crosscheck"] = {"hausdorff": 0.0012, "area_relative_difference": 0.0396, "labels_agree": True, "agree": False}
        route.fulfill(response=resp, body=json.dumps(body), headers={**resp.headers, "content-type": "application/json"})

    page.route("**/v1/regions", augment)
    page.locator("#compute").click()
    page.wait_for_function("document.getElementById('verdict').dataset.agree === 'false'")
    assert page.locator("#verdict").get_attribute("data-agree") == "false"
    assert "DISAGREE" in page.locator("#verdict").inner_text()
    d = page.locator("#analytic-path").get_attribute("d")
    assert d and d.endswith("Z")
    assert page.locator("#legend li", has_text="analytic boundary").count() == 1
    page.unroute("**/v1/regions")


def _paper() -> dict:
    return json.loads((ROOT / "examples" / "paper_stance.json").read_text())


def test_band_lines_and_rays_mode(page) -> None:  # type: ignore[no-untyped-def]
    """The mu band (Fig. 3(c)): lower dashed, upper solid; then rays with their critical points by type."""
    from solver.band import mu_band
    from solver.rays import ray_queries

    ARTIFACTS.mkdir(exist_ok=True)
    _wait_ready(page)
    page.locator("#band-enable").check()
    page.wait_for_function("document.getElementById('band-upper') !== null")
    _wait_ready(page)
    band = mu_band(_paper(), 0.132).to_dict()
    for name, dashed in (("lower", True), ("upper", False)):
        path = page.locator(f"#band-{name}")
        d = path.get_attribute("d") or ""
        poly = band[name]["polygon"]
        assert d.count("L") + 1 == len(poly) and d.endswith("Z"), name
        assert (path.get_attribute("stroke-dasharray") is not None) is dashed, name
        first = [float(v) for v in d[1:].split("L")[0].split(",")]
        want = page.evaluate(f"[window.stanceRegion.state.view.sx({poly[0][0]}), window.stanceRegion.state.view.sy({poly[0][1]})]")
        assert math.dist(first, want) < 0.01, (name, first, want)
        assert page.locator(f"#legend li[data-type='band-{name}']").count() == 1

    # rays mode: 24 rays from the centre of the contacts, each critical point in its type's colour
    page.select_option("#mode", "rays")
    page.wait_for_function("document.getElementById('rays-result').dataset.state === 'ready'")
    want = ray_queries(_paper(), step=15, mu_band=0.132).to_dict()["rays"]
    marks = page.locator("#rays-layer path.critical")
    assert marks.count() == 24
    got = marks.evaluate_all("els => els.map(e => [e.dataset.type, e.getAttribute('stroke'), +e.dataset.distance])")
    for (t, stroke, dist), r in zip(got, want, strict=True):
        assert t == json.dumps(r["type"]) and math.isclose(dist, r["distance"], abs_tol=1e-12)
        if t in TYPE_COLOURS:
            assert stroke == TYPE_COLOURS[t]
    assert {t for t, _, _ in got} >= {"1", "2", "3"}
    rows = page.locator("#rays-table tbody tr")
    assert rows.count() == 24
    cells = [c.strip() for c in rows.nth(0).locator("td").all_inner_texts()]
    assert cells == ["0", f"{want[0]['distance']:.6f}", str(want[0]["type"]),
                     f"{want[0]['distance_lower']:.6f}", f"{want[0]['distance_upper']:.6f}"]
    page.screenshot(path=str(ARTIFACTS / "browser-band-rays.png"), full_page=True)

    # a click moves the origin; the page's rays are the library's from that origin
    px, py = page.evaluate("window.stanceRegion.toPage(0.07, 0.035)")
    page.mouse.click(px, py)
    page.wait_for_function("document.getElementById('rays-result').dataset.state === 'ready' && "
                           "window.stanceRegion.state.rays.origin[0] !== 0.0825")
    origin = page.evaluate("window.stanceRegion.state.rays.origin")
    assert math.dist(origin, (0.07, 0.035)) < 1e-3
    again = ray_queries(_paper(), origin=origin, step=15, mu_band=0.132).to_dict()["rays"]
    dists = marks.evaluate_all("els => els.map(e => +e.dataset.distance)")
    assert len(dists) == 24 and all(math.isclose(a, r["distance"], abs_tol=1e-9) for a, r in zip(dists, again, strict=True))

    # an origin that does not balance: said so, no critical points
    px, py = page.evaluate("window.stanceRegion.toPage(0.08, -0.03)")
    page.mouse.click(px, py)
    page.wait_for_function("document.getElementById('rays-result').dataset.holds === 'false'")
    assert "does not balance" in page.locator("#rays-result").inner_text()
    assert marks.count() == 0 and page.locator("#ray-origin").get_attribute("data-holds") == "false"


def test_band_error_is_shown_at_the_band_control(page) -> None:  # type: ignore[no-untyped-def]
    _wait_ready(page)
    page.locator("#band-enable").check()
    page.locator("#band-sigma").fill("1.5")
    page.locator("#band-sigma").press("Tab")
    err = page.locator("#band-error")
    err.wait_for(state="visible")
    assert "mu_band" in err.inner_text()
    assert page.locator("#status").inner_text() == "error"
    page.locator("#band-sigma").fill("0.1")
    page.locator("#band-sigma").press("Tab")
    page.wait_for_function("document.body.dataset.state === 'ready' && document.getElementById('band-upper') !== null")
    assert page.locator("#band-error").is_hidden()
