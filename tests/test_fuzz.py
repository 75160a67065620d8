"""Fuzzing: whatever a client sends, never a 500 or a crash, always the spec's shapes, always checked forces.

Two kinds: contract fuzzing of every endpoint with schemathesis (mostly malformed input), and
hypothesis stances that are schema-valid but physically hostile (coincident and collinear
contacts, parallel normals, 1e-6 m and 1e6 m coordinates, mu up to 1e3, 64 contacts,
tolerances from 1e-300 to 1e3, up to 4000 directions, every method), which reach the solver,
through ``compute_region`` and through the HTTP service. Bounded, derandomized example counts
here; ``python bench/fuzz.py`` runs the long version.
"""

import warnings

import pytest

schemathesis = pytest.importorskip("schemathesis", reason="schemathesis is in the [test] extra")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from schemathesis.specs.openapi.checks import negative_data_rejection, positive_data_acceptance  # noqa: E402

from app.main import create_app  # noqa: E402
from app.settings import Settings  # noqa: E402
from tests.hostile import check_http, check_library, hostile_requests  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from fastapi.testclient import TestClient

app = create_app(Settings(warm=False, deadline_seconds=5.0))
schema = schemathesis.openapi.from_asgi("/openapi.json", app)
#: Examples per hypothesis test in `make test` (each is one region, up to ~1 s for the costly ones).
EXAMPLES = 25
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
)


@schema.parametrize()
@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_server_errors_and_responses_match_the_spec(case):
    response = case.call()
    # 504 is the declared answer to a request that costs more than its deadline (4000 directions on 64
    # contacts on a busy machine); every other 5xx is a bug
    assert response.status_code < 500 or response.status_code == 504, (response.status_code, response.text[:500])
    # A schema-valid stance can still be invalid physics (a zero normal): its 422 is by design.
    excluded = [positive_data_acceptance]
    if case.operation.path == "/v1/regions/batch":
        # A bad stance in a batch gets its own problem entry in a 200 answer (issue 4): the batch
        # accepts items that violate the stance schema, so that check does not apply there.
        excluded.append(negative_data_rejection)
    case.validate_response(response, excluded_checks=excluded)


@given(hostile_requests())
@FUZZ
def test_library_answers_hostile_stances(req):
    check_library(req)


@pytest.fixture(scope="module")
def fuzz_client():
    # a generous deadline: a costly example must be answered, not 504'd, for its forces to be checked
    with TestClient(create_app(Settings(warm=False, deadline_seconds=60.0, max_in_flight=1000))) as c:
        yield c


@given(req=hostile_requests())
@FUZZ
def test_service_answers_hostile_stances(fuzz_client, req):
    check_http(fuzz_client, req)
