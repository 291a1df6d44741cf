"""Bad input gets a clear problem+json 4xx (never a 5xx), and the next request is served."""

from __future__ import annotations

import copy
import json
import time

import pytest

from service.api.errors import from_core_error, json_pointer
from service.core.errors import InfeasibleError, InvalidSolutionError, ModelError, RoutingError

from .helpers import TestClient, allocate_body, assert_problem, assert_valid_answer

VALID = allocate_body(num_tasks=5, num_robots=2, seed=1)
#: A refusal is never slow, but a loaded machine may take its time: this only catches a hang.
HANG_S = 60.0


@pytest.fixture(scope="module")
def small_limits_client(model_dir):
    """One app for the whole matrix: it must keep serving after each bad request."""
    from service.api import create_app
    from service.api.settings import ApiSettings

    settings = ApiSettings(
        model_path=model_dir,
        isolate_routing=False,
        max_tasks=50,
        max_robots=4,
        max_body_bytes=64 * 1024,
        max_time_limit_ms=2000,
        max_samples=8,
    )
    with TestClient(create_app(settings), raise_server_exceptions=False) as client:
        yield client


def with_(path: str, value):
    """VALID with the field at ``path`` (slash-separated) replaced; ``...`` deletes it."""
    body = copy.deepcopy(VALID)
    *parents, last = [int(p) if p.isdigit() else p for p in path.strip("/").split("/")]
    target = body
    for part in parents:
        target = target.setdefault(part, {}) if isinstance(part, str) else target[part]
    if value is ...:
        del target[last]
    else:
        target[last] = value
    return body


# (request body, pointer of the first error, pydantic/our error code)
INVALID_FIELDS = {
    "string coordinate": (
        with_("tasks/1/location", [0.5, "0.5"]),
        "/tasks/1/location/1",
        "float_type",
    ),
    "boolean coordinate": (
        with_("tasks/0/location", [True, 0.5]),
        "/tasks/0/location/0",
        "float_type",
    ),
    "null coordinate": (with_("robots/1/depot", [None, 0.5]), "/robots/1/depot/0", "float_type"),
    "nested coordinate": (
        with_("tasks/2/location", [[0.1], 0.5]),
        "/tasks/2/location/0",
        "float_type",
    ),
    "one coordinate": (with_("tasks/3/location", [0.5]), "/tasks/3/location", "too_short"),
    "three coordinates": (
        with_("tasks/3/location", [0.5, 0.5, 0.5]),
        "/tasks/3/location",
        "too_long",
    ),
    "location not a list": (with_("tasks/3/location", "0.5,0.5"), "/tasks/3/location", "list_type"),
    "coordinate beyond 1e15": (
        with_("tasks/4/location", [2e15, 0]),
        "/tasks/4/location/0",
        "less_than_equal",
    ),
    "missing robots": (with_("robots", ...), "/robots", "missing"),
    "missing tasks": (with_("tasks", ...), "/tasks", "missing"),
    "missing location": (with_("tasks/0/location", ...), "/tasks/0/location", "missing"),
    "missing id": (with_("robots/0/id", ...), "/robots/0/id", "missing"),
    "no robots": (with_("robots", []), "/robots", "too_short"),
    "empty id": (with_("tasks/2/id", ""), "/tasks/2/id", "string_too_short"),
    "id of 257 characters": (with_("tasks/2/id", "x" * 257), "/tasks/2/id", "string_too_long"),
    "numeric id": (with_("robots/0/id", 7), "/robots/0/id", "string_type"),
    "lone surrogate id": (with_("tasks/0/id", "\ud800"), "/tasks/0/id", "string_unicode"),
    "duplicate task id": (with_("tasks/4/id", "t1"), "/tasks/4/id", "duplicate_id"),
    "duplicate robot id": (with_("robots/1/id", "r0"), "/robots/1/id", "duplicate_id"),
    "unknown field": (with_("options/time_limit", 5), "/options/time_limit", "extra_forbidden"),
    "negative time limit": (
        with_("options/time_limit_ms", -1),
        "/options/time_limit_ms",
        "greater_than_equal",
    ),
    "fractional time limit": (
        with_("options/time_limit_ms", 1.5),
        "/options/time_limit_ms",
        "int_type",
    ),
    "absurd time limit": (
        with_("options/time_limit_ms", 10**30),
        "/options/time_limit_ms",
        "less_than_equal",
    ),
    "time limit above the cap": (
        with_("options/time_limit_ms", 2001),
        "/options/time_limit_ms",
        "above_cap",
    ),
    "samples above the cap": (with_("options/samples", 9), "/options/samples", "above_cap"),
    "negative seed": (with_("options/seed", -3), "/options/seed", "greater_than_equal"),
    "huge seed": (with_("options/seed", 2**64), "/options/seed", "less_than_equal"),
    "string seed": (with_("options/seed", "7"), "/options/seed", "int_type"),
    "negative max_iterations": (
        with_("options/max_iterations", -1),
        "/options/max_iterations",
        "greater_than_equal",
    ),
    "weight above 1": (
        with_("objective/makespan_weight", 1.5),
        "/objective/makespan_weight",
        "less_than_equal",
    ),
    "weight below 0": (
        with_("objective/makespan_weight", -0.1),
        "/objective/makespan_weight",
        "greater_than_equal",
    ),
    "options not an object": (with_("options", "fast"), "/options", "model_attributes_type"),
    "body is a list": ([VALID], "", "model_attributes_type"),
    "body is a number": (3, "", "model_attributes_type"),
}


@pytest.mark.parametrize("case", INVALID_FIELDS.values(), ids=INVALID_FIELDS.keys())
def test_invalid_fields_are_422_with_a_pointer(small_limits_client, case):
    """Each invalid field is named by a JSON pointer and a code; the detail names it too."""
    body, pointer, code = case
    started = time.perf_counter()
    response = small_limits_client.post(  # json.dumps escapes a lone surrogate as \ud800
        "/allocate", content=json.dumps(body).encode(), headers={"content-type": "application/json"}
    )
    elapsed = time.perf_counter() - started
    problem = assert_problem(response, 422, "invalid_input")
    assert {"pointer": pointer, "code": code} in [
        {"pointer": e["pointer"], "code": e["code"]} for e in problem["errors"]
    ], problem
    assert problem["detail"].startswith(f"{problem['errors'][0]['pointer'] or 'the request body'}:")
    assert problem["request_id"] == response.headers["x-request-id"]
    assert elapsed < HANG_S
    follow_up = small_limits_client.post("/allocate", json=VALID)
    assert follow_up.status_code == 200
    assert_valid_answer(VALID, follow_up.json())


def test_the_cap_is_named(small_limits_client):
    """A time limit above the server's cap is rejected with the cap in the message."""
    response = small_limits_client.post("/allocate", json=with_("options/time_limit_ms", 60_000))
    problem = assert_problem(response, 422, "invalid_input")
    assert "cap of 2000 ms" in problem["errors"][0]["detail"]


def test_every_invalid_field_is_listed(small_limits_client):
    """Several invalid fields give several errors, in document order."""
    body = with_("tasks/0/location", [0.1, float("nan")])
    body["tasks"][3]["id"] = ""
    response = small_limits_client.post(
        "/allocate",
        content=json.dumps(body).encode(),  # json.dumps writes NaN as the token NaN
        headers={"content-type": "application/json"},
    )
    problem = assert_problem(response, 422, "invalid_input")
    assert [e["pointer"] for e in problem["errors"]] == ["/tasks/0/location/1", "/tasks/3/id"]
    assert "and 1 more" in problem["detail"]


NON_FINITE_TOKENS = {
    "NaN": b"NaN",
    "Infinity": b"Infinity",
    "-Infinity": b"-Infinity",
    "overflowing 1e400": b"1e400",
}


@pytest.mark.parametrize("token", NON_FINITE_TOKENS.values(), ids=NON_FINITE_TOKENS.keys())
def test_non_finite_numbers_are_422(small_limits_client, token):
    """Python's JSON parser accepts NaN/Infinity tokens and 1e400; they are still rejected."""
    placeholder = with_("tasks/0/location", ["PLACEHOLDER", 0.5])
    text = json.dumps(placeholder).replace('"PLACEHOLDER"', token.decode())
    response = small_limits_client.post(
        "/allocate", content=text.encode(), headers={"content-type": "application/json"}
    )
    problem = assert_problem(response, 422, "invalid_input")
    assert problem["errors"][0]["pointer"] == "/tasks/0/location/0"
    assert problem["errors"][0]["code"] == "finite_number"


RAW_BODIES = {
    "truncated JSON": (b'{"robots": [', "application/json", 400, "malformed_json"),
    "trailing garbage": (
        json.dumps(VALID).encode() + b"}",
        "application/json",
        400,
        "malformed_json",
    ),
    "not UTF-8": (b'{"robots": "\xff\xfe"}', "application/json", 400, "malformed_body"),
    "deeply nested": (b"[" * 20_000 + b"]" * 20_000, "application/json", 400, "malformed_body"),
    "nested within the limit": (
        b'{"robots": ' + b"[" * 500 + b"]" * 500 + b', "tasks": []}',
        "application/json",
        422,
        "invalid_input",
    ),
    "huge integer": (
        b'{"robots": [], "tasks": [], "options": {"seed": 1' + b"0" * 5000 + b"}}",
        "application/json",
        400,
        "malformed_body",
    ),
    "empty body": (b"", "application/json", 422, "invalid_input"),
    "text/plain": (json.dumps(VALID).encode(), "text/plain", 415, "unsupported_media_type"),
    "form data": (b"robots=1", "application/x-www-form-urlencoded", 415, "unsupported_media_type"),
    "no content type": (json.dumps(VALID).encode(), None, 415, "unsupported_media_type"),
}


@pytest.mark.parametrize("case", RAW_BODIES.values(), ids=RAW_BODIES.keys())
def test_unparseable_bodies_are_4xx(small_limits_client, case):
    """Malformed JSON is 400, a non-JSON content type 415, and the next request is served."""
    content, content_type, status, code = case
    headers = {"content-type": content_type} if content_type else {}
    response = small_limits_client.post("/allocate", content=content, headers=headers)
    assert_problem(response, status, code)
    assert small_limits_client.post("/allocate", json=VALID).status_code == 200


def test_json_with_charset_is_accepted(small_limits_client):
    """``application/json; charset=utf-8`` is JSON."""
    response = small_limits_client.post(
        "/allocate",
        content=json.dumps(VALID).encode(),
        headers={"content-type": "application/json; charset=utf-8"},
    )
    assert response.status_code == 200


def test_too_many_tasks_is_413_before_solving(small_limits_client):
    """More tasks than the server's limit: 413 with the limit, in the message and as a field."""
    body = allocate_body(num_tasks=51, num_robots=2)
    response = small_limits_client.post("/allocate", json=body)
    problem = assert_problem(response, 413, "too_many_tasks")
    assert problem["limit"] == 50 and "limit of 50" in problem["detail"]
    metrics = small_limits_client.get("/metrics").text
    assert 'gnpn_errors_total{code="too_many_tasks"} 1.0' in metrics


def test_too_many_robots_is_413(small_limits_client):
    """More robots than the server's limit: 413 naming the limit."""
    body = allocate_body(num_tasks=3, num_robots=5)
    response = small_limits_client.post("/allocate", json=body)
    problem = assert_problem(response, 413, "too_many_robots")
    assert problem["limit"] == 4 and "limit of 4" in problem["detail"]


def test_oversized_body_is_413(small_limits_client):
    """A body above max_body_bytes is 413 with the limit, whatever its content."""
    content = b'{"robots": [], "tasks": [' + b" " * (64 * 1024) + b"]}"
    response = small_limits_client.post(
        "/allocate", content=content, headers={"content-type": "application/json"}
    )
    problem = assert_problem(response, 413, "body_too_large")
    assert problem["limit"] == 64 * 1024 and "65536 bytes" in problem["detail"]
    assert small_limits_client.post("/allocate", json=VALID).status_code == 200


def test_core_errors_map_to_stable_statuses():
    """Routing failures are 500 routing_failed, a missing model 503, a bad solution 500."""
    routing = from_core_error(RoutingError("LKH child died with SIGSEGV"))
    assert (routing.status, routing.code) == (500, "routing_failed")
    assert "SIGSEGV" not in routing.detail  # internals stay in the log
    model = from_core_error(ModelError("no model card at /x"))
    assert (model.status, model.code) == (503, "model_unavailable")
    solution = from_core_error(InvalidSolutionError("task 3 visited twice"))
    assert (solution.status, solution.code) == (500, "invalid_solution")
    infeasible = from_core_error(InfeasibleError("2 of 5 tasks cannot be served", ()))
    assert (infeasible.status, infeasible.code) == (422, "infeasible")


def test_json_pointer_escapes_per_rfc_6901():
    """``~`` and ``/`` in keys are escaped as ~0 and ~1."""
    assert json_pointer(["tasks", 3, "location"]) == "/tasks/3/location"
    assert json_pointer(["a/b", "c~d"]) == "/a~1b/c~0d"
    assert json_pointer([]) == ""


def test_a_422_lists_at_most_100_errors_and_counts_the_rest(client):
    """50,000 malformed tasks: 100 listed errors, errors_truncated counts the other 49,900, and
    the body stays small (it was 7 MB)."""
    body = (
        b'{"robots": [{"id": "r", "depot": [0, 0]}], "tasks": ['
        + b",".join([b'{"id": "t", "location": 1}'] * 50_000)
        + b"]}"
    )
    response = client.post("/allocate", content=body, headers={"content-type": "application/json"})
    problem = assert_problem(response, 422, "invalid_input")
    assert len(problem["errors"]) == 100
    assert problem["errors_truncated"] == 49_900
    assert problem["errors"][0] == {
        "pointer": "/tasks/0/location",
        "detail": "Input should be a valid list",
        "code": "list_type",
    }
    assert problem["detail"].endswith("(and 49999 more)")
    assert len(response.content) < 20_000


def test_a_short_error_list_has_no_truncation_field(small_limits_client):
    """Up to 100 errors every one is listed and errors_truncated is absent."""
    body = with_("tasks/0/location", "x")
    problem = assert_problem(small_limits_client.post("/allocate", json=body), 422, "invalid_input")
    assert len(problem["errors"]) == 1 and "errors_truncated" not in problem


def test_large_bodies_are_parsed_and_validated_off_the_event_loop(client, monkeypatch):
    """A body above OFFLOAD_BYTES is parsed and validated on a worker thread, a small one inline;
    both give the same answer."""
    import threading

    from service.api import request_body

    threads = []
    parse = request_body.parse_allocate_request

    def recording(raw):
        threads.append(threading.current_thread().name)
        return parse(raw)

    monkeypatch.setattr(request_body, "parse_allocate_request", recording)
    small = allocate_body(num_tasks=5, num_robots=2)
    large = json.loads(json.dumps(small))
    large["tasks"][0]["id"] = "t" * 200
    padded = json.dumps(large, indent=request_body.OFFLOAD_BYTES // 50).encode()
    assert len(padded) > request_body.OFFLOAD_BYTES
    for content in (json.dumps(small).encode(), padded):
        response = client.post(
            "/allocate", content=content, headers={"content-type": "application/json"}
        )
        assert response.status_code == 200
    inline, offloaded = threads
    assert "AnyIO worker thread" not in inline  # the event loop's own thread
    assert offloaded.startswith("AnyIO worker thread")
