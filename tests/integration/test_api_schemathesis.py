"""Property-based fuzzing of the API from its OpenAPI schema (schemathesis): no input gives a 5xx.

The schemathesis pytest plugin does not run under pytest 9, so each operation's hypothesis
strategy is driven directly.
"""

from __future__ import annotations

import os

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.checks import not_a_server_error

from services.api import create_app
from services.api.settings import ApiSettings
from tests.integration.test_api_support import register_lite

MAX_EXAMPLES = int(os.environ.get("DEPTHGRASP_FUZZ_EXAMPLES", "50"))  # raise for a deeper run by hand


@pytest.fixture(scope="module")
def api_schema(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzz_registry")
    register_lite(root)
    app = create_app(ApiSettings(registry_root=str(root), max_upload_bytes=2 * 1024 * 1024))
    return schemathesis.openapi.from_asgi("/openapi.json", app)


def _operations(schema):
    ops = []
    for result in schema.get_all_operations():
        ops.append(result.ok())
    return ops


def _fuzz(op, examples: int, statuses: set[int]) -> None:
    @settings(max_examples=examples, deadline=None, suppress_health_check=list(HealthCheck),
              database=None)
    @given(case=op.as_strategy())
    def run(case):
        response = case.call_and_validate(checks=[not_a_server_error])
        assert response.status_code < 500, f"{case.path}: {response.status_code} {response.text}"
        statuses.add(response.status_code)

    run()


@pytest.mark.slow
def test_no_server_errors(api_schema):
    ops = _operations(api_schema)
    assert {op.path for op in ops} >= {"/grasp", "/healthz", "/readyz", "/metrics"}
    seen: dict[str, set[int]] = {}
    for op in ops:
        examples = MAX_EXAMPLES if op.path == "/grasp" else 10
        _fuzz(op, examples, seen.setdefault(op.path, set()))
    print("statuses seen:", seen)
    assert seen["/grasp"], seen  # the fuzzer did reach the route
