"""Schemathesis against the committed spec and a real server: no 5xx, every response conforms.

Both valid and invalid requests are generated (schemathesis' positive and negative modes); the
number of examples is bounded so CI stays fast.
"""

from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    negative_data_rejection,
    response_headers_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from .helpers import REPO, running_server

MAX_EXAMPLES = 40

schema = schemathesis.openapi.from_path(REPO / "openapi" / "openapi.json")
schema.config.generation.update(max_examples=MAX_EXAMPLES)

CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
    response_headers_conformance,
    negative_data_rejection,
]


@pytest.fixture(scope="module")
def fuzz_server(model_dir, tmp_path_factory):
    """Small caps, so generated time limits and sizes stay cheap (and 413/422 caps are hit)."""
    with running_server(
        model_dir,
        tmp_path_factory.mktemp("fuzz-logs"),
        max_time_limit_ms=20,
        max_tasks=200,
        max_robots=50,
        max_body_bytes=256 * 1024,
        max_samples=4,
    ) as server:
        yield server


@schema.parametrize()
@settings(
    max_examples=MAX_EXAMPLES,
    deadline=None,
    derandomize=True,  # the same examples on every CI run: a failure reproduces
    suppress_health_check=[
        HealthCheck.too_slow,
        HealthCheck.filter_too_much,
        HealthCheck.function_scoped_fixture,
    ],
)
def test_no_server_errors_and_conforming_responses(case, fuzz_server):
    """Generated requests never get a 5xx; status, content type, headers and body match the
    spec; invalid requests are rejected."""
    case.call_and_validate(base_url=fuzz_server.url, checks=CHECKS, timeout=30)
