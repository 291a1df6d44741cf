"""Large request bodies: gzip, base64 matrices, and the parse process give the plain answer."""

from __future__ import annotations

import base64
import gzip
import json
import pickle

import numpy as np
import pytest

from service.api import request_body
from service.api.errors import ApiError
from service.api.parse_process import ParseProcesses
from service.api.schemas import BASE64_PATTERN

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
