"""Large request bodies: gzip, base64 matrices, and the parse process give the plain answer."""

from __future__ import annotations

import base64
import gzip
import json
import pickle
import time

import numpy as np
import pytest

from service.api import request_body
from service.api.errors import ApiError
from service.api.mapping import Limits, to_problem
from service.api.parse_process import ParseProcesses
from service.api.request_body import parse_allocate_request
from service.api.schemas import BASE64_PATTERN
from tests.api.helpers import heuristic_loader

JSON = {"content-type": "application/json"}
GZIP_JSON = {**JSON, "content-encoding": "gzip"}


def _matrix(size: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    points = rng.random((size, 2)) * 100.0
    delta = points[:, None, :] - points[None, :, :]
    return np.round(np.hypot(delta[..., 0], delta[..., 1]), 2)


def _body(matrix: np.ndarray, tasks: int = 12, robots: int = 3) -> dict:
    return {
        "robots": [{"id": f"r{j}", "depot_index": 0} for j in range(robots)],
        "tasks": [
            {"id": f"t{i}", "location_index": 1 + i % (len(matrix) - 1)} for i in range(tasks)
        ],
        "matrices": {"distances": matrix.tolist()},
        "options": {"seed": 0},
    }


def _b64(matrix: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(matrix, dtype="<f8").tobytes()).decode()


def _as_base64(body: dict, name: str = "distances") -> dict:
    encoded = json.loads(json.dumps(body))
    rows = encoded["matrices"].pop(name)
    encoded["matrices"][f"{name}_base64"] = _b64(np.array(rows))
    return encoded


def _errors(response) -> set[tuple[str, str]]:
    assert response.status_code == 422, response.text
    assert response.headers["content-type"] == "application/problem+json"
    return {(e["pointer"], e["code"]) for e in response.json()["errors"]}


def _answer(response) -> dict:
    """The answer without its timings (the only part that differs between two solves)."""
    assert response.status_code == 200, response.text
    return {k: v for k, v in response.json().items() if k != "computing_times"}


def _plan(response) -> dict:
    """The answer without its timings and search statistics (which hold timings too)."""
    return {k: v for k, v in _answer(response).items() if k != "search_stats"}


def _problem(response) -> dict:
    """A problem+json body without its request id."""
    assert response.status_code >= 400, response.text
    return {k: v for k, v in response.json().items() if k != "request_id"}


def _routes(response) -> list:
    assert response.status_code == 200, response.text
    return response.json()["routes"]


def test_a_gzip_body_gets_the_plain_bodys_answer(client):
    """Content-Encoding: gzip (also x-gzip, and two gzip members) is inflated and answered as
    the same body sent plain."""
    raw = json.dumps(_body(_matrix(30))).encode()
    plain = _routes(client.post("/allocate", content=raw, headers=JSON))
    assert _routes(client.post("/allocate", content=gzip.compress(raw), headers=GZIP_JSON)) == plain
    x_gzip = {**JSON, "content-encoding": "x-gzip"}
    assert _routes(client.post("/allocate", content=gzip.compress(raw), headers=x_gzip)) == plain
    members = gzip.compress(raw[:100]) + gzip.compress(raw[100:])
    assert _routes(client.post("/allocate", content=members, headers=GZIP_JSON)) == plain
    identity = {**JSON, "content-encoding": "identity"}
    assert _routes(client.post("/allocate", content=raw, headers=identity)) == plain


def test_a_gzip_bomb_is_refused_with_413_before_it_inflates(make_client):
    """The decompressed size counts against the body limit: 1 KiB that inflates to 16 MiB is a
    413 body_too_large naming the limit, and inflation stops at the limit."""
    bomb = gzip.compress(b" " * (16 * 1024 * 1024))
    assert len(bomb) < 64 * 1024
    with make_client(max_body_bytes=1024 * 1024) as client:
        response = client.post("/allocate", content=bomb, headers=GZIP_JSON)
    assert response.status_code == 413, response.text
    assert response.headers["content-type"] == "application/problem+json"
    assert response.json()["code"] == "body_too_large"
    assert response.json()["limit"] == 1024 * 1024


def test_gunzip_stops_at_the_limit():
    """gunzip never returns (or builds) more than the limit: exactly the limit passes."""
    assert request_body.gunzip(gzip.compress(b"x" * 1000), 1000) == b"x" * 1000
    with pytest.raises(ApiError) as refused:
        request_body.gunzip(gzip.compress(b"x" * 1001), 1000)
    assert refused.value.status == 413


@pytest.mark.parametrize(
    ("content", "encoding", "status", "code"),
    [
        (b'{"robots": []}', "gzip", 400, "malformed_body"),  # not gzip at all
        (gzip.compress(b'{"robots": []}')[:-6], "gzip", 400, "malformed_body"),  # truncated
        (b"{}", "br", 415, "unsupported_content_encoding"),
        (b"{}", "gzip, br", 415, "unsupported_content_encoding"),
        (gzip.compress(b'{"robots": ['), "gzip", 400, "malformed_json"),  # inflates to bad JSON
    ],
)
def test_bad_content_encodings_are_problem_json(client, content, encoding, status, code):
    """Bytes that are not gzip, a truncated stream and an unknown coding are 4xx problem+json
    with their code (415 says what is accepted)."""
    response = client.post(
        "/allocate", content=content, headers={**JSON, "content-encoding": encoding}
    )
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == "application/problem+json"
    assert response.json()["code"] == code
    if status == 415:
        assert response.headers["accept-encoding"] == "gzip"


def test_a_base64_matrix_gets_the_rows_answer(client):
    """distances_base64 and durations_base64 (little-endian float64, row-major) answer exactly
    as the same matrices in JSON rows; an asymmetric matrix shows the order is row-major."""
    distances = _matrix(25)
    distances[3, 7] += 40.0  # asymmetric: a transposed decoding would give other lengths
    durations = distances * 1.5 + 1.0
    body = _body(distances)
    body["matrices"]["durations"] = durations.tolist()
    plain = client.post("/allocate", json=body)
    encoded = _as_base64(_as_base64(body, "distances"), "durations")
    assert _answer(client.post("/allocate", json=encoded)) == _answer(plain)
    mixed = _as_base64(body, "durations")  # one matrix in each form
    assert _routes(client.post("/allocate", json=mixed)) == _routes(plain)


@pytest.mark.parametrize(
    ("data", "code"),
    [
        ("AAAA AAAA AAA=", "invalid_base64"),  # whitespace
        ("AAAAAAAAAAA", "invalid_base64"),  # unpadded
        ("AAAAAAAAAA-_", "invalid_base64"),  # the URL-safe alphabet
        (base64.b64encode(b"\0" * 12).decode(), "invalid_matrix_length"),  # 1.5 entries
        (base64.b64encode(b"\0" * 8 * 3).decode(), "invalid_matrix_length"),  # 3: not L * L
    ],
)
def test_malformed_base64_matrices_point_at_the_field(client, data, code):
    """Text that is not standard padded base64, or bytes that are not L * L float64 entries,
    is a 422 pointing at /matrices/distances_base64."""
    body = {
        "robots": [{"id": "r", "depot_index": 0}],
        "tasks": [{"id": "t", "location_index": 0}],
        "matrices": {"distances_base64": data},
    }
    assert ("/matrices/distances_base64", code) in _errors(client.post("/allocate", json=body))


def test_base64_entries_and_sizes_are_checked_like_rows(client):
    """A negative or NaN entry points at its row and column; a size mismatch with the other
    matrix and both forms of one matrix are 422s with pointers."""
    matrix = _matrix(5)
    matrix[1, 3] = -1.0
    matrix[4, 2] = np.nan
    body = _as_base64(_body(matrix, tasks=3, robots=1))
    errors = _errors(client.post("/allocate", json=body))
    assert {
        ("/matrices/distances/1/3", "invalid_cost"),
        ("/matrices/distances/4/2", "invalid_cost"),
    } <= errors
    body = _body(_matrix(5), tasks=3, robots=1)
    body["matrices"]["durations_base64"] = _b64(_matrix(6))
    assert ("/matrices/durations", "size_mismatch") in _errors(client.post("/allocate", json=body))
    body = _body(_matrix(5), tasks=3, robots=1)
    body["matrices"]["distances_base64"] = _b64(_matrix(5))
    assert ("/matrices/distances_base64", "conflicting_fields") in _errors(
        client.post("/allocate", json=body)
    )
    body = _as_base64(_body(_matrix(5), tasks=3, robots=1))
    body["tasks"][0]["location_index"] = 5
    assert ("/tasks/0/location_index", "out_of_range") in _errors(
        client.post("/allocate", json=body)
    )


def test_a_base64_matrix_over_the_location_cap_is_413(make_client):
    """The location cap counts a base64 matrix's locations too."""
    with make_client(max_locations=4) as client:
        response = client.post("/allocate", json=_as_base64(_body(_matrix(5), tasks=3)))
    assert response.status_code == 413, response.text
    assert response.json()["code"] == "too_many_locations"


def test_empty_matrices_and_rows_are_refused_by_the_schema(client):
    """The schema's minItems (matrix and row) is what the server enforces: an empty matrix or
    an empty row is a 422 too_short at its pointer."""
    body = {
        "robots": [{"id": "r", "depot_index": 0}],
        "tasks": [],
        "matrices": {"distances": []},
    }
    assert ("/matrices/distances", "too_short") in _errors(client.post("/allocate", json=body))
    body["matrices"] = {"distances": [[]]}
    assert ("/matrices/distances/0", "too_short") in _errors(client.post("/allocate", json=body))


def test_the_spec_states_the_matrix_forms_and_bounds(client):
    """The spec gives rows minItems/maxItems and the base64 fields their pattern and minimum
    length, so a generated client never sends what the server refuses for these reasons."""
    matrices = client.get("/openapi.json").json()["components"]["schemas"]["Matrices"]
    rows = matrices["properties"]["distances"]["anyOf"][0]
    assert (rows["minItems"], rows["maxItems"]) == (1, 20_000)
    assert (rows["items"]["minItems"], rows["items"]["maxItems"]) == (1, 20_000)
    text = matrices["properties"]["distances_base64"]["anyOf"][0]
    assert text["minLength"] == 12
    assert text["contentEncoding"] == "base64"
    assert text["pattern"] == BASE64_PATTERN


def test_large_bodies_are_parsed_in_the_parse_process(make_client, monkeypatch):
    """Above PROCESS_BYTES a body is parsed by the parse process: the same answers (rows,
    gzip, base64) and the same errors as in-process parsing."""
    monkeypatch.setattr(request_body, "PROCESS_BYTES", 1024)
    body = _body(_matrix(40), tasks=30)
    raw = json.dumps(body).encode()
    assert len(raw) > 1024
    with make_client(parse_processes=0) as client:
        expected = _answer(client.post("/allocate", content=raw, headers=JSON))
        bad = json.loads(raw)
        bad["matrices"]["distances"][2][5] = -3.0
        bad["tasks"][1]["location_index"] = 99
        expected_errors = _problem(client.post("/allocate", json=bad))
        unvalidated = json.loads(raw)
        unvalidated["options"]["seed"] = -1  # refused by pydantic, in the parse process
        expected_seed_errors = _problem(client.post("/allocate", json=unvalidated))
    with make_client(parse_processes=1) as client:
        processes = client.app.state.parse_processes
        assert processes is not None and not processes._children
        assert _answer(client.post("/allocate", content=raw, headers=JSON)) == expected
        assert len(processes._children) == 1  # started by the large body
        child = next(iter(processes._children))
        assert child.process.poll() is None
        gzipped = client.post("/allocate", content=gzip.compress(raw), headers=GZIP_JSON)
        assert _answer(gzipped) == expected
        assert _answer(client.post("/allocate", json=_as_base64(body))) == expected
        assert _problem(client.post("/allocate", json=bad)) == expected_errors
        assert _problem(client.post("/allocate", json=unvalidated)) == expected_seed_errors
        malformed = client.post("/allocate", content=raw[:-1], headers=JSON)
        assert malformed.status_code == 400 and malformed.json()["code"] == "malformed_json"
    assert child.process.poll() == 0  # the lifespan's end closed it


def test_a_dead_parse_process_is_replaced():
    """A parse process that died costs its body (an error) and is replaced for the next."""
    raw = json.dumps(_body(_matrix(10))).encode()
    processes = ParseProcesses(1)
    try:
        first = processes.parse(raw)
        assert first.matrices is not None and first.matrices.decoded["distances"].size == 10
        (child,) = processes._children
        child.process.kill()
        child.process.wait()
        with pytest.raises(ApiError) as failed:
            processes.parse(raw)
        assert (failed.value.status, failed.value.code) == (500, "parse_failed")
        again = processes.parse(raw)
        assert again.model_dump() == first.model_dump()
        assert child not in processes._children and len(processes._children) == 1
    finally:
        processes.close()


def test_a_body_whose_parse_process_died_is_a_500_and_the_next_is_served(make_client, monkeypatch):
    """The body in flight when its parse process dies gets 500 parse_failed (problem+json);
    the next large body starts a new process and is answered."""
    monkeypatch.setattr(request_body, "PROCESS_BYTES", 1024)
    raw = json.dumps(_body(_matrix(40), tasks=30)).encode()
    with make_client() as client:
        assert client.post("/allocate", content=raw, headers=JSON).status_code == 200
        (child,) = client.app.state.parse_processes._children
        child.process.kill()
        child.process.wait()
        failed = client.post("/allocate", content=raw, headers=JSON)
        assert failed.status_code == 500, failed.text
        assert failed.headers["content-type"] == "application/problem+json"
        assert failed.json()["code"] == "parse_failed"
        assert client.post("/allocate", content=raw, headers=JSON).status_code == 200


def test_api_errors_survive_pickling():
    """An ApiError crosses the process boundary with every field."""
    error = ApiError(
        422, "invalid_input", "x", errors=[{"pointer": "/a", "detail": "d", "code": "c"}], limit=3
    )
    copy = pickle.loads(pickle.dumps(error))
    assert (copy.status, copy.code, copy.detail, copy.errors, copy.limit) == (
        422,
        "invalid_input",
        "x",
        error.errors,
        3,
    )


def _assert_same(built: object, sent: object, where: str = "problem") -> None:
    """Field by field (the core's types compare by identity): arrays equal with their dtype and
    read-only flag, everything else by its fields or ==."""
    assert type(built) is type(sent), where
    if isinstance(built, np.ndarray):
        assert isinstance(sent, np.ndarray)
        assert built.dtype == sent.dtype and built.shape == sent.shape, where
        assert np.array_equal(built, sent, equal_nan=built.dtype.kind == "f"), where
        assert built.flags.writeable == sent.flags.writeable, where
    elif hasattr(built, "__dict__") and not isinstance(built, type):
        assert vars(built).keys() == vars(sent).keys(), where
        for name, value in vars(built).items():
            _assert_same(value, vars(sent)[name], f"{where}.{name}")
    elif isinstance(built, (list, tuple)):
        assert isinstance(sent, (list, tuple)) and len(built) == len(sent), where
        for i, (a, b) in enumerate(zip(built, sent, strict=True)):
            _assert_same(a, b, f"{where}[{i}]")
    else:
        assert built == sent, where


LIMITS = Limits(max_tasks=1000, max_robots=100, max_time_limit_ms=60_000, max_samples=64)


def test_the_parse_process_builds_the_problem_the_server_would():
    """For a matrix-only body within the limits the parse process sends back the Problem (MDS
    embedding, constraints) equal field by field to the in-process to_problem, and the request
    as the server keeps it; over a limit it sends no problem (the server answers the 413)."""
    body = _body(_matrix(30), tasks=20)
    body["robots"][1].update(speed=2.0, max_distance=1000.0)
    body["tasks"][3].update(service_time=5.0, priority=2)
    raw = json.dumps(body).encode()
    request = parse_allocate_request(raw)
    expected = to_problem(request)
    processes = ParseProcesses(1)
    try:
        prepared = processes.prepare(raw, LIMITS)
        assert prepared.problem is not None and prepared.problem_error is None
        _assert_same(expected, prepared.problem)
        assert prepared.request.model_dump() == request.model_dump()
        over = processes.prepare(raw, Limits(**{**vars(LIMITS), "max_locations": 10}))
        assert over.problem is None and over.problem_error is None
        assert over.request.matrices is not None and over.request.matrices.decoded
    finally:
        processes.close()


def test_a_matrix_only_body_gets_the_same_answers_and_422s_in_the_parse_process(
    make_client, monkeypatch
):
    """A matrix-only body above PROCESS_BYTES, whose problem the parse process builds, gets the
    answer and every to_problem 422 (duplicate ids, bad entries, indices out of range, a range
    that cannot reach the end) that parse_processes=0 gives, and limits still come first."""
    monkeypatch.setattr(request_body, "PROCESS_BYTES", 1024)
    body = _body(_matrix(40), tasks=30)
    body["options"].update(max_iterations=5, time_limit_ms=20_000)  # iterations end it
    duplicate = json.loads(json.dumps(body))
    duplicate["tasks"][4]["id"] = duplicate["tasks"][2]["id"]
    entries = json.loads(json.dumps(body))
    entries["matrices"]["distances"][2][5] = -3.0
    entries["matrices"]["distances"][7] = entries["matrices"]["distances"][7][:-1]
    index = json.loads(json.dumps(body))
    index["tasks"][1]["location_index"] = 99
    index["robots"][0]["depot_index"] = -1
    no_range = json.loads(json.dumps(body))
    no_range["robots"][2].update(end_index=39, max_distance=0.001)
    conflicting = _as_base64(body)
    conflicting["matrices"]["distances"] = body["matrices"]["distances"]
    bodies = [body, _as_base64(body), duplicate, entries, index, no_range, conflicting]
    for sent in bodies:
        assert len(json.dumps(sent)) > 1024
    with make_client(parse_processes=0) as client:
        expected = [client.post("/allocate", json=b) for b in bodies]
        over_cap = client.post("/allocate", json={**duplicate, "options": {"samples": 10**6}})
        assert over_cap.json()["errors"][0]["pointer"] == "/options/samples", over_cap.text
    assert _plan(expected[0]) == _plan(expected[1])
    assert all(r.status_code == 422 for r in expected[2:]), [r.text for r in expected]
    with make_client(parse_processes=1) as client:
        answers = [client.post("/allocate", json=b) for b in bodies]
        assert len(client.app.state.parse_processes._children) == 1
        assert _plan(answers[0]) == _plan(expected[0])
        assert _plan(answers[1]) == _plan(expected[1])
        for got, want in zip(answers[2:], expected[2:], strict=True):
            assert _problem(got) == _problem(want)
            assert got.headers["content-type"] == "application/problem+json"
        # an option above its cap is answered before the duplicate ids, as in-process
        capped = client.post("/allocate", json={**duplicate, "options": {"samples": 10**6}})
        assert _problem(capped) == _problem(over_cap)
    with make_client(parse_processes=1, max_locations=20) as client:
        response = client.post("/allocate", json=duplicate)
        assert response.status_code == 413 and response.json()["code"] == "too_many_locations"


def test_a_large_matrix_job_is_stored_and_checked_as_before(make_client, monkeypatch):
    """/jobs parses a large body in the parse process and stores it: a matrix-only job is
    accepted and succeeds, its 422s are those of /allocate."""
    monkeypatch.setattr(request_body, "PROCESS_BYTES", 1024)
    body = _body(_matrix(40), tasks=30)
    body["options"].update(max_iterations=5, time_limit_ms=20_000)
    bad = json.loads(json.dumps(body))
    bad["matrices"]["distances"][2][5] = -3.0
    with make_client(
        solver_loader=heuristic_loader(), job_heartbeat_s=0.1, job_poll_s=0.2
    ) as client:
        created = client.post("/jobs", json=body)
        assert created.status_code == 202, created.text
        refused = client.post("/jobs", json=bad)
        assert _problem(refused) == _problem(client.post("/allocate", json=bad))
        job = {"status": "queued"}
        for _ in range(600):  # a hang guard only: the job needs a few polls
            job = client.get(f"/jobs/{created.json()['id']}").json()
            if job["status"] not in ("queued", "running"):
                break
            time.sleep(0.1)
        assert job["status"] == "succeeded", job["error"]
        assert job["result"]["routes"] == _routes(client.post("/allocate", json=body))
        assert len(client.app.state.parse_processes._children) == 1
