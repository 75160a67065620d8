"""Contract fuzzing with schemathesis: whatever a client sends, never a 500, always the spec's shapes."""

import pytest

schemathesis = pytest.importorskip("schemathesis", reason="schemathesis is in the [test] extra")
from hypothesis import HealthCheck, settings  # noqa: E402
from schemathesis.specs.openapi.checks import negative_data_rejection, positive_data_acceptance  # noqa: E402

from app.main import create_app  # noqa: E402
from app.settings import Settings  # noqa: E402

app = create_app(Settings(warm=False, deadline_seconds=5.0))
schema = schemathesis.openapi.from_asgi("/openapi.json", app)


@schema.parametrize()
@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_server_errors_and_responses_match_the_spec(case):
    response = case.call()
    assert response.status_code < 500, (response.status_code, response.text[:500])
    # A schema-valid stance can still be invalid physics (a zero normal): its 422 is by design.
    excluded = [positive_data_acceptance]
    if case.operation.path == "/v1/regions/batch":
        # A bad stance in a batch gets its own problem entry in a 200 answer (issue 4): the batch
        # accepts items that violate the stance schema, so that check does not apply there.
        excluded.append(negative_data_rejection)
    case.validate_response(response, excluded_checks=excluded)
