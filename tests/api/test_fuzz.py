"""Schemathesis against a real server with small caps, from the spec that server serves (its
/openapi.json states those caps): no 5xx, every response conforms.

Both valid and invalid requests are generated (schemathesis' positive and negative modes); the
number of examples is bounded so CI stays fast. The committed spec differs from the served one
only in the caps (checked below), so it is fuzzed too.
"""

from __future__ import annotations

import json
from dataclasses import replace

import httpx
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

from service.api.job_schemas import spec_with_job_limits
from service.api.mapping import Limits, spec_with_limits

from .helpers import REPO, running_server

MAX_EXAMPLES = 100
SMALL_CAPS = {"max_time_limit_ms": 20, "max_tasks": 200, "max_robots": 50, "max_samples": 4}
#: A job may search longer than /allocate, but not for long here.
JOB_TIME_LIMIT_MS = 50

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
        max_body_bytes=256 * 1024,
        max_job_time_limit_ms=JOB_TIME_LIMIT_MS,
        **SMALL_CAPS,
    ) as server:
        yield server


def _committed_spec_with_small_caps() -> dict:
    spec = json.loads((REPO / "openapi" / "openapi.json").read_text())
    caps = SMALL_CAPS
    limits = Limits(
        caps["max_tasks"], caps["max_robots"], caps["max_time_limit_ms"], caps["max_samples"]
    )
    spec_with_job_limits(spec, replace(limits, max_time_limit_ms=JOB_TIME_LIMIT_MS))
    return spec_with_limits(spec, limits)


# What the fuzz server serves (the next test checks it against the running server).
schema = schemathesis.openapi.from_dict(_committed_spec_with_small_caps())
schema.config.generation.update(max_examples=MAX_EXAMPLES)
# A list over a served cap (the spec's maxItems: tasks, shipments, robots) is refused with the
# 413 the spec declares for it; schemathesis' default rejection statuses leave 413 out.
_rejection = schema.config.checks.negative_data_rejection
_rejection.expected_statuses = [*_rejection.expected_statuses, "413"]


def test_the_served_spec_is_the_committed_one_with_the_servers_caps(fuzz_server):
    """The fuzzed spec is what the server serves: the committed spec with the server's caps."""
    # httpx's default 5 s timeout is a speed verdict: the first /openapi.json builds the spec,
    # which took longer than that under load. This bound only catches a hang.
    served = httpx.get(fuzz_server.url + "/openapi.json", timeout=300).json()
    schemas = served["components"]["schemas"]
    assert schemas["AllocateRequest"]["properties"]["tasks"]["maxItems"] == 200
    assert schemas["AllocateRequest"]["properties"]["robots"]["maxItems"] == 50
    assert schemas["AllocateOptions"]["properties"]["time_limit_ms"]["maximum"] == 20
    assert schemas["AllocateOptions"]["properties"]["samples"]["maximum"] == 4
    assert served == _committed_spec_with_small_caps()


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
    case.call_and_validate(base_url=fuzz_server.url, checks=CHECKS, timeout=300)
