"""Ray queries and the friction band, checked against the paper's experiment (section V, Fig. 3(c)).

Every check is independent of the code under test where it can be: support functions and ray
exits of the certified polygons in plain numpy, force certificates in plain numpy
(tests/stances.py), far points tested by a separate equilibrium solve.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from solver import Stance, SupportSolver, SupportStatus, compute_region, mu_band, ray_queries
from solver.errors import StanceError
from solver.rays import MAX_RAYS, RaySolver, ray_angles
from tests.stances import CHIMNEY, PAPER, check_certificate

SIGMA = 0.132
#: Accuracy of a ray distance, in stance scales. Measured: type-1 rays agree across the three
#: friction values to 3e-9 m on the paper stance (scale 0.095 m), i.e. ~3e-8 scales.
ACC = 1e-6

SLOT = {  # two facing walls at one height: R~ is the line through the contacts (unbounded, no interior)
    "contacts": [{"position": [-0.5, 0.0, 0.0], "normal": [1, 0, 0]}, {"position": [0.5, 0.0, 0.0], "normal": [-1, 0, 0]}],
    "mu": 1.0,
}


@pytest.fixture(scope="module")
def stance() -> Stance:
    return Stance.from_dict(PAPER)


@pytest.fixture(scope="module")
def regions(stance: Stance) -> dict[str, dict]:
    band = mu_band(stance, SIGMA).to_dict()
    nominal = compute_region(stance, method="socp").to_dict()["socp"]
    return {"lower": band["lower"], "nominal": nominal, "upper": band["upper"], "mu_scale": band["mu_scale"]}


@pytest.fixture(scope="module")
def rays(stance: Stance):  # type: ignore[no-untyped-def]
    return ray_queries(stance, mu_band=SIGMA, step=7.5)


def _stances(stance: Stance) -> dict[str, Stance]:
    return {
        "lower": Stance(stance.positions, stance.normals, stance.mu * (1 - SIGMA), stance.weight),
        "nominal": stance,
        "upper": Stance(stance.positions, stance.normals, stance.mu * (1 + SIGMA), stance.weight),
    }


def _of(ray, name):  # type: ignore[no-untyped-def]
    return ray if name == "nominal" else getattr(ray, name)


def _support(points: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    return np.max(dirs @ np.asarray(points, dtype=float).T, axis=1)


def _exit_inner(polygon: list, o: np.ndarray, u: np.ndarray) -> float:
    """Distance from o along u to the boundary of a CCW convex polygon containing o."""
    p = np.asarray(polygon, dtype=float)
    e = np.roll(p, -1, axis=0) - p
    n = np.column_stack([e[:, 1], -e[:, 0]])
    keep = np.hypot(e[:, 0], e[:, 1]) > 0
    n, p = n[keep], p[keep]
    nu = n @ u
    c = np.einsum("ij,ij->i", n, p) - n @ o
    return float(np.min(c[nu > 1e-15] / nu[nu > 1e-15]))


def _exit_outer(halfplanes: list, o: np.ndarray, u: np.ndarray) -> float:
    """Distance from o along u to the boundary of the intersection of a x + b y <= c."""
    h = np.asarray(halfplanes, dtype=float)
    nu = h[:, :2] @ u
    c = h[:, 2] - h[:, :2] @ o
    return float(np.min(c[nu > 1e-12] / nu[nu > 1e-12]))


# ---------------------------------------------------------------------- the band
def test_band_blocks_are_the_regions_of_the_scaled_stance(stance: Stance, regions: dict) -> None:
    assert regions["mu_scale"] == [0.868, 1.132]
    for name, factor in (("lower", 1 - SIGMA), ("upper", 1 + SIGMA)):
        block = regions[name]
        assert block["status"] == "bounded" and block["converged"]
        direct = compute_region(Stance(stance.positions, stance.normals, stance.mu * factor), method="socp")
        assert block["polygon"] == direct.to_dict()["socp"]["polygon"]


def test_three_regions_are_nested_within_their_bounds(regions: dict) -> None:
    a = np.linspace(0, 2 * np.pi, 1440, endpoint=False)
    dirs = np.column_stack([np.cos(a), np.sin(a)])
    h = {k: _support(regions[k]["polygon"], dirs) for k in ("lower", "nominal", "upper")}
    b = {k: regions[k]["hausdorff_bound"] for k in ("lower", "nominal", "upper")}
    eps = 1e-9
    assert np.all(h["lower"] <= h["nominal"] + b["nominal"] + eps)
    assert np.all(h["nominal"] <= h["upper"] + b["upper"] + eps)
    # and the band is not trivially thin: mu moves parts of the boundary by millimetres
    assert np.max(h["upper"] - h["lower"]) > 1e-3
    assert regions["lower"]["area"] < regions["nominal"]["area"] < regions["upper"]["area"]


def test_band_takes_the_region_options(client) -> None:  # type: ignore[no-untyped-def]
    """The band regions are computed like the nominal one: a fixed direction count stays fixed."""
    band = mu_band(PAPER, SIGMA, directions=8).to_dict()
    assert band["lower"]["solves"] == band["upper"]["solves"] == 8
    r = client.post("/v1/regions", json={**PAPER, "method": "socp", "directions": 3, "tolerance": 5e-324, "mu_band": 0.0})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["socp"]["solves"] == body["band"]["lower"]["solves"] == body["band"]["upper"]["solves"] == 3


def test_band_sigma_zero_and_invalid(stance: Stance) -> None:
    zero = mu_band(stance, 0.0).to_dict()
    assert zero["mu_scale"] == [1.0, 1.0] and zero["lower"]["polygon"] == zero["upper"]["polygon"]
    for bad in (-0.1, 1.0, math.nan, math.inf, "0.1", True):
        with pytest.raises(StanceError) as err:
            mu_band(stance, bad)
        assert err.value.field == "/mu_band"


# ---------------------------------------------------------------------- rays against the paper
def test_type1_rays_do_not_move_with_mu(stance: Stance, rays) -> None:  # type: ignore[no-untyped-def]
    same = [r for r in rays.rays if r.type == 1 and r.lower.type == 1 and r.upper.type == 1]
    assert len(same) >= 10, [(r.angle, r.lower.type, r.type, r.upper.type) for r in rays.rays]
    for r in same:
        assert abs(r.lower.distance - r.distance) <= ACC * stance.scale, r.angle
        assert abs(r.upper.distance - r.distance) <= ACC * stance.scale, r.angle
        # a type-1 critical point lies over the line through the two loaded contacts
        loaded = [i for i, s in enumerate(r.states) if s.value != "lifted"]
        a, b = stance.positions[loaded, :2]
        e, q = b - a, r.point - a
        assert abs(e[0] * q[1] - e[1] * q[0]) / np.linalg.norm(e) <= ACC * stance.scale


def test_type2_and_type3_rays_move_with_mu(regions: dict, rays) -> None:  # type: ignore[no-untyped-def]
    moving = [r for r in rays.rays if r.type in (2, 3)]
    assert {r.type for r in moving} == {2, 3}, "the paper stance has type-2 and type-3 pieces"
    gap = 10 * max(regions[k]["hausdorff_bound"] for k in ("lower", "nominal", "upper"))
    for r in moving:
        assert r.lower.distance < r.distance - gap and r.distance < r.upper.distance - gap, r.angle


def test_every_ray_is_nested_in_the_band(stance: Stance, rays) -> None:  # type: ignore[no-untyped-def]
    eps = ACC * stance.scale
    assert rays.band_holds == (True, True)
    for r in rays.rays:
        assert r.lower.distance <= r.distance + eps <= r.upper.distance + 2 * eps, r.angle


@pytest.mark.parametrize("name", ["lower", "nominal", "upper"])
def test_ray_distance_matches_the_certified_polygon(stance: Stance, regions: dict, rays, name: str) -> None:  # type: ignore[no-untyped-def]
    """Inner polygon <= R~ <= outer polygon along every ray, and the point is within the bound of the inner one."""
    from shapely.geometry import Point, Polygon

    block = regions[name]
    eps = ACC * stance.scale
    inner = Polygon(block["polygon"])
    o = rays.origin
    for ray in rays.rays:
        r = _of(ray, name)
        assert r.status == "bounded"
        t_in = _exit_inner(block["polygon"], o, r.direction)
        t_out = _exit_outer(block["halfplanes"], o, r.direction)
        assert t_in - eps <= r.distance <= t_out + eps, (ray.angle, t_in, r.distance, t_out)
        assert inner.exterior.distance(Point(*r.point)) <= block["hausdorff_bound"] + eps, ray.angle


@pytest.mark.parametrize("name", ["lower", "nominal", "upper"])
def test_forces_at_every_critical_point_balance_inside_the_cones(stance: Stance, rays, name: str) -> None:  # type: ignore[no-untyped-def]
    st = _stances(stance)[name]
    for ray in rays.rays:
        r = _of(ray, name)
        np.testing.assert_allclose(r.point, rays.origin + r.distance * r.direction, atol=ACC * stance.scale)
        check_certificate(st, r.point, r.forces)


def test_off_centre_origin(stance: Stance, regions: dict) -> None:
    """An origin away from the contacts' centroid (the solver's frame origin) still lands on the polygon."""
    block = regions["nominal"]
    o = stance.positions[:, :2].mean(axis=0) + np.array([0.012, -0.02])
    out = ray_queries(stance, origin=o.tolist(), step=30)
    assert out.origin_holds
    eps = ACC * stance.scale
    for r in out.rays:
        t_in, t_out = _exit_inner(block["polygon"], o, r.direction), _exit_outer(block["halfplanes"], o, r.direction)
        assert t_in - eps <= r.distance <= t_out + eps, (r.angle, t_in, r.distance, t_out)
        np.testing.assert_allclose(r.point, o + r.distance * r.direction, atol=eps)
        check_certificate(stance, r.point, r.forces)


def test_in_place_updates_match_a_fresh_solver_per_ray(stance: Stance) -> None:
    origin = stance.positions[:, :2].mean(axis=0)
    shared = RaySolver(stance)
    for angle in (0.0, 90.0, 137.0, 180.0, 301.5):
        fresh = RaySolver(stance).query(angle, origin)
        again = shared.query(angle, origin)
        assert again.distance == pytest.approx(fresh.distance, abs=ACC * stance.scale)
        assert again.states == fresh.states
    assert shared.solves >= 5


class _FakeSolver:
    """Stands in for clarabel.DefaultSolver: replays statuses, records the updates it gets."""

    def __init__(self, statuses: list[str], x: list[float]) -> None:
        self.statuses, self.x, self.updates = list(statuses), x, 0

    def update(self, **kwargs) -> None:  # type: ignore[no-untyped-def]
        self.updates += 1

    def solve(self):  # type: ignore[no-untyped-def]
        from types import SimpleNamespace

        return SimpleNamespace(status=self.statuses.pop(0), x=self.x, iterations=1)


@pytest.mark.parametrize(
    ("first", "second", "outcome"),
    [
        (["Solved"], [], "bounded"),
        (["DualInfeasible"], [], "unbounded"),
        (["AlmostSolved"], ["Solved"], "bounded"),  # inaccurate: one retry with the stricter solver
        (["MaxIterations"], ["NumericalError"], "failure"),  # still inaccurate after the retry: never a solution
        (["InsufficientProgress"], ["DualInfeasible"], "unbounded"),
        (["PrimalInfeasible"], [], "origin"),
        (["Unsolved"], [], "failure"),
    ],
)
def test_ray_status_mapping_without_solving(stance: Stance, first: list[str], second: list[str], outcome: str) -> None:
    from solver.errors import SolverFailure
    from solver.rays import _OriginFails

    x = [0.0] * (3 * stance.k) + [0.1, 0.0]  # the normalised COM of a fake optimum
    rs = RaySolver(stance)
    rs._solvers = {False: _FakeSolver(first, x), True: _FakeSolver(second, x)}
    origin = stance.centroid[:2]
    if outcome == "failure":
        with pytest.raises(SolverFailure):
            rs.query(0.0, origin)
    elif outcome == "origin":
        with pytest.raises(_OriginFails):
            rs.query(0.0, origin)
    else:
        r = rs.query(0.0, origin)
        assert r.status == outcome
        if outcome == "bounded":
            assert r.distance == pytest.approx(0.1 * stance.scale)
    assert rs.solves == len(first) + len(second)
    assert rs._solvers[False].updates == rs._solvers[True].updates == 1  # both solvers follow the angle


def test_paper_experiment_example_file(stance: Stance) -> None:
    from tests.stances import ROOT

    req = json.loads((ROOT / "examples" / "paper_experiment.json").read_text())
    assert req["stance"] == PAPER and req["step"] == 15 and req["mu_band"] == SIGMA
    out = ray_queries(req["stance"], step=req["step"], mu_band=req["mu_band"]).to_dict()
    assert out["origin_holds"] and len(out["rays"]) == 24
    assert {r["type"] for r in out["rays"]} >= {1, 2, 3}
    json.dumps(out, allow_nan=False)


# ---------------------------------------------------------------------- other stances
def test_origin_outside_gives_no_distances(stance: Stance) -> None:
    far = [0.3, 0.3]
    assert SupportSolver(stance, com=np.array(far)).hold().status is SupportStatus.INFEASIBLE
    out = ray_queries(stance, origin=far, mu_band=SIGMA)
    assert not out.origin_holds and out.rays == [] and out.band_holds == (False, False)
    d = out.to_dict()
    assert d["origin_holds"] is False and d["rays"] == [] and "does not balance" in d["note"]


def test_chimney_rays_are_unbounded() -> None:
    out = ray_queries(CHIMNEY, step=45)
    assert out.origin_holds and len(out.rays) == 8
    st = Stance.from_dict(CHIMNEY)
    for r in out.rays:
        assert r.status == "unbounded" and r.distance is None and r.type is None
        far = out.origin + 100 * st.diameter * r.direction  # independently: a far point on the ray holds
        assert SupportSolver(st, com=far).hold().status is SupportStatus.OPTIMAL
    d = out.to_dict()["rays"][0]
    assert d["status"] == "unbounded" and d["distance"] is None and d["point"] is None and d["forces"] is None


def test_slot_is_unbounded_along_the_walls_and_zero_across() -> None:
    assert compute_region(SLOT, method="socp").status == "unbounded"
    out = ray_queries(SLOT, angles=[0, 30, 90, 180, 270])
    status = {r.angle: r.status for r in out.rays}
    assert status == {0.0: "unbounded", 30.0: "bounded", 90.0: "bounded", 180.0: "unbounded", 270.0: "bounded"}
    for r in out.rays:
        if r.status == "bounded":
            assert r.distance == pytest.approx(0.0, abs=1e-7)


def test_degenerate_regions() -> None:
    # one flat contact: R~ is the point above it; two: the segment between them
    one = ray_queries(Stance([[0.3, 0.2, 0.0]], [[0, 0, 1]], 0.5), step=90)
    assert one.origin_holds and all(r.status == "bounded" and r.distance == pytest.approx(0, abs=1e-8) for r in one.rays)
    two = ray_queries(Stance([[0, 0, 0], [1, 0, 0]], [[0, 0, 1]] * 2, 0.5), step=45)
    dist = {r.angle: r.distance for r in two.rays}
    for angle, want in dist.items():
        assert want == pytest.approx(0.5 if angle in (0.0, 180.0) else 0.0, abs=1e-7), angle


def test_bad_input_names_the_field(stance: Stance) -> None:
    cases = [
        ({"angles": [0, math.nan]}, "/angles/1"),
        ({"angles": [math.inf]}, "/angles/0"),
        ({"angles": list(range(MAX_RAYS + 1))}, "/angles"),
        ({"angles": []}, "/angles"),
        ({"step": 0}, "/step"),
        ({"step": 0.4}, "/step"),
        ({"origin": [math.nan, 0]}, "/origin"),
        ({"origin": [0, 0, 0]}, "/origin"),
        ({"mu_band": 1.5}, "/mu_band"),
    ]
    for kwargs, field in cases:
        with pytest.raises(StanceError) as err:
            ray_queries(stance, **kwargs)
        assert err.value.field == field, kwargs
    assert len(ray_angles(step=0.5)) == MAX_RAYS


# ---------------------------------------------------------------------- HTTP
def _post_raw(client, body: str):  # type: ignore[no-untyped-def]
    return client.post("/v1/rays", content=body, headers={"Content-Type": "application/json"})


def test_http_rays_match_the_library(client) -> None:  # type: ignore[no-untyped-def]
    from app.schemas import RaysResponse
    from tests.stances import ROOT

    req = json.loads((ROOT / "examples" / "paper_experiment.json").read_text())
    r = client.post("/v1/rays", json=req)
    assert r.status_code == 200, r.text
    body = r.json()
    RaysResponse.model_validate(body)
    want = ray_queries(req["stance"], step=req["step"], mu_band=req["mu_band"]).to_dict()
    assert body["rays"] == want["rays"] and body["band"] == {"mu_scale": [0.868, 1.132], "origin_holds": [True, True]}
    assert len(body["rays"]) == 24 and body["origin_holds"] is True


def test_http_origin_outside_and_chimney(client) -> None:  # type: ignore[no-untyped-def]
    r = client.post("/v1/rays", json={"stance": PAPER, "origin": [0.3, 0.3], "angles": [0, 90]})
    assert r.status_code == 200 and r.json()["origin_holds"] is False and r.json()["rays"] == []
    r = client.post("/v1/rays", json={"stance": CHIMNEY, "step": 90})
    assert r.status_code == 200 and [x["status"] for x in r.json()["rays"]] == ["unbounded"] * 4


@pytest.mark.parametrize(
    ("body", "pointer"),
    [
        ('{"stance": %s, "angles": [0, NaN]}', "/angles/1"),
        ('{"stance": %s, "angles": [Infinity]}', "/angles/0"),
        ('{"stance": %s, "angles": [' + ", ".join(["1"] * (MAX_RAYS + 1)) + "]}", "/angles"),
        ('{"stance": %s, "origin": [NaN, 0.0]}', "/origin/0"),
        ('{"stance": %s, "origin": [1e400, 0.0]}', "/origin/0"),
        ('{"stance": %s, "origin": [0.0, 0.0, 0.0]}', "/origin"),
        ('{"stance": %s, "step": 0}', "/step"),
        ('{"stance": %s, "step": 0.25}', "/step"),
        ('{"stance": %s, "mu_band": 1.0}', "/mu_band"),
        ('{"stance": %s, "mu_band": -0.1}', "/mu_band"),
        ('{"stance": %s, "colour": "red"}', "/colour"),
        ('{"stance": %s, "angles": [0], "step": 15}', ""),
    ],
)
def test_http_bad_input_is_a_problem_with_a_pointer(client, body: str, pointer: str) -> None:  # type: ignore[no-untyped-def]
    r = _post_raw(client, body % json.dumps(PAPER))
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    problem = r.json()
    assert problem["status"] == 422 and pointer in [e["pointer"] for e in problem["errors"]], problem


def test_http_invalid_stance_points_into_the_stance(client) -> None:  # type: ignore[no-untyped-def]
    stance = json.loads(json.dumps(PAPER))
    stance["contacts"][1]["normal"] = [0, 0, 0]
    r = client.post("/v1/rays", json={"stance": stance})
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/stance/contacts/1/normal"


def test_http_equilibrium_rejects_a_band(client) -> None:  # type: ignore[no-untyped-def]
    r = client.post("/v1/equilibrium", json={**PAPER, "com": [0.08, 0.04], "mu_band": 0.1})
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/mu_band"


def test_http_region_band(client) -> None:  # type: ignore[no-untyped-def]
    from app.schemas import RegionResponse

    r = client.post("/v1/regions", json={**PAPER, "method": "socp", "mu_band": SIGMA})
    assert r.status_code == 200, r.text
    body = r.json()
    RegionResponse.model_validate(body)
    want = mu_band(PAPER, SIGMA).to_dict()
    assert body["band"]["mu_scale"] == want["mu_scale"]
    assert body["band"]["lower"]["polygon"] == want["lower"]["polygon"]
    assert body["band"]["upper"]["polygon"] == want["upper"]["polygon"]
    plain = client.post("/v1/regions", json={**PAPER, "method": "socp"}).json()
    assert "band" not in plain or plain["band"] is None  # the cache keeps the two apart
    svg = client.post("/v1/regions", json={**PAPER, "method": "socp", "mu_band": SIGMA}, headers={"Accept": "image/svg+xml"})
    assert svg.status_code == 200 and 'id="band-lower"' in svg.text and 'id="band-upper"' in svg.text


def test_cli_region_band(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from typer.testing import CliRunner

    from app.cli import app

    path = tmp_path / "stance.json"
    path.write_text(json.dumps({**PAPER, "method": "socp", "mu_band": SIGMA}))
    res = CliRunner().invoke(app, ["region", str(path)])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["band"]["upper"]["polygon"] == mu_band(PAPER, SIGMA).to_dict()["upper"]["polygon"]


def test_committed_spec_declares_rays_and_band() -> None:
    from tests.stances import ROOT

    spec = json.loads((ROOT / "openapi" / "openapi.json").read_text())
    op = spec["paths"]["/v1/rays"]["post"]
    assert list(op["responses"]["422"]["content"]) == ["application/problem+json"]
    schemas = spec["components"]["schemas"]
    angles = schemas["RaysRequest"]["properties"]["angles"]["anyOf"][0]
    assert angles["maxItems"] == MAX_RAYS
    assert "mu_band" in schemas["StanceRequest"]["properties"] and "band" in schemas["RegionResponse"]["properties"]
    assert "mu_band" not in schemas["EquilibriumRequest"]["properties"]
    example = op["requestBody"]["content"]["application/json"]["examples"]["paper"]["value"]
    assert example == json.loads((ROOT / "examples" / "paper_experiment.json").read_text())


# ---------------------------------------------------------------------- CLI
def _cli(*args: str):  # type: ignore[no-untyped-def]
    from typer.testing import CliRunner

    from app.cli import app

    return CliRunner().invoke(app, ["rays", *args])


def test_cli_table_and_json_match_the_library(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from tests.stances import ROOT

    exp = str(ROOT / "examples" / "paper_experiment.json")
    table = _cli(exp)
    assert table.exit_code == 0, table.output
    want = ray_queries(PAPER, step=15, mu_band=SIGMA).to_dict()["rays"]
    for r in want:  # one row per ray, with its distances as printed to the micrometre
        row = next(line for line in table.output.splitlines() if line.split("│")[1:2] == [f" {r['angle']:g} ".rjust(13)])
        assert f"{r['distance']:.6f}" in row and f"{r['distance_lower']:.6f}" in row and f"{r['distance_upper']:.6f}" in row
    # a stance file with the same options gives the same rays as the experiment file
    out = _cli(str(ROOT / "examples" / "paper_stance.json"), "--step", "15", "--mu-band", "0.132", "--json")
    assert out.exit_code == 0 and json.loads(out.output)["rays"] == want
    svg = tmp_path / "rays.svg"
    drawn = _cli(exp, "--origin", "0.08,0.04", "--step", "90", "--plot", str(svg), "--json")
    assert drawn.exit_code == 0, drawn.output
    assert json.loads(drawn.output)["origin"] == [0.08, 0.04] and 'id="critical-3-type-' in svg.read_text()


def test_cli_errors_are_one_line(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from tests.stances import ROOT

    exp = str(ROOT / "examples" / "paper_experiment.json")
    for args, text in [
        ((exp, "--step", "0"), "/step"),
        ((exp, "--origin", "nan,0"), "/origin/0"),
        ((exp, "--origin", "1;2"), "--origin is not X,Y"),
        ((exp, "--mu-band", "1.5"), "/mu_band"),
        ((exp, "--plot", str(tmp_path / "x.gif")), "--plot must end in .png or .svg"),
    ]:
        res = _cli(*args)
        assert res.exit_code == 2 and text in res.output and "Traceback" not in res.output, (args, res.output)
