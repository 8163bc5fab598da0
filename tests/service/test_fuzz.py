"""The OpenAPI schema fuzzed with schemathesis: no 5xx, every refusal a 4xx with a message.

Thirty examples per operation (six operations, a few seconds in all): enough to hit every
field with a wrong type, a missing key, an out-of-range number and a hostile string,
which is what the checks are about; the planner's own robustness has its own suites.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings

schemathesis = pytest.importorskip("schemathesis")

from schemathesis.checks import not_a_server_error  # noqa: E402

from .conftest import TOKEN  # noqa: E402

AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture(scope="module")
def api_schema(client):
    # the app of the module's client: its workers are running
    return schemathesis.openapi.from_asgi("/v1/openapi.json", client.app, headers=AUTH)


OPERATIONS = [("GET", "/v1/health"), ("GET", "/v1/paths"), ("GET", "/v1/model"),
              ("POST", "/v1/plan"), ("POST", "/v1/plan/upload"), ("POST", "/v1/fos")]


def test_every_route_is_fuzzed(api_schema) -> None:
    listed = {(r.ok().method.upper(), r.ok().path) for r in api_schema.get_all_operations()}
    assert listed == set(OPERATIONS)


@pytest.mark.parametrize(("method", "path"), OPERATIONS)
def test_api_answers_bad_input_with_a_4xx_message(api_schema, method, path) -> None:
    operation = api_schema[path][method]

    # derandomized: the same examples every run, so a failure reproduces
    @settings(max_examples=30, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(case=operation.as_strategy())
    def check(case) -> None:
        response = case.call(headers=AUTH)
        case.validate_response(response, checks=[not_a_server_error])
        assert response.status_code < 500, response.text
        if response.status_code >= 400:
            doc = response.json()
            assert isinstance(doc.get("message"), str) and doc["message"], response.text

    check()
