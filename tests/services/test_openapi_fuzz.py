"""A bounded schemathesis run against the live OpenAPI schema of a running server: requests generated from
the schema (and, for refusals, against it) never get a 5xx, and every answer matches the schema: its status
code is documented and its body has the documented shape."""

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    negative_data_rejection,
    response_schema_conformance,
    status_code_conformance,
)

pytestmark = [pytest.mark.service, pytest.mark.timeout(300)]

CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance, response_schema_conformance]
EXAMPLES = settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))


@pytest.mark.parametrize("mode", [GenerationMode.POSITIVE, GenerationMode.NEGATIVE])
def test_the_live_openapi_schema_holds_for_what_it_generates(hostile_server, mode):
    schema = schemathesis.openapi.from_url(f"{hostile_server.url}/openapi.json")
    checks = CHECKS + ([negative_data_rejection] if mode is GenerationMode.NEGATIVE else [])
    failures = []
    for result in schema.get_all_operations():
        operation = result.ok()

        @EXAMPLES
        @given(case=operation.as_strategy(generation_mode=mode))
        def call(case):
            response = case.call(base_url=hostile_server.url, timeout=30)
            case.validate_response(response, checks=checks)

        try:
            call()
        except Unsatisfiable:  # nothing against its schema to send: no body and free-text parameters
            assert mode is GenerationMode.NEGATIVE, operation.label
        except Exception as exc:  # noqa: BLE001 - every operation is tried; the failures are listed together
            failures.append(f"{operation.label}: {str(exc).strip().splitlines()[0][:300]}")
    assert failures == [], "\n".join(failures)
