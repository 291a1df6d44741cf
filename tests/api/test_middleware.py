"""Request ids, the access log line, and the body limit as ASGI middleware."""

from __future__ import annotations

import asyncio
import json
import logging

from service.api.metrics import ApiMetrics
from service.api.middleware import BodySizeLimitMiddleware, RequestContextMiddleware

from .helpers import allocate_body


def test_a_client_request_id_is_honoured(client):
    """X-Request-ID from the client comes back in the header and in problem bodies."""
    response = client.post("/allocate", json={"robots": []}, headers={"X-Request-ID": "abc-123"})
    assert response.headers["x-request-id"] == "abc-123"
    assert response.json()["request_id"] == "abc-123"


def test_a_request_id_is_made_when_missing_or_unusable(client):
    """Without a usable X-Request-ID (absent, too long, spaces) the service makes a new one."""
    seen = set()
    for headers in ({}, {"X-Request-ID": "x" * 129}, {"X-Request-ID": "two words"}):
        request_id = client.get("/healthz", headers=headers).headers["x-request-id"]
        assert len(request_id) == 32 and int(request_id, 16) >= 0
        seen.add(request_id)
    assert len(seen) == 3


def test_one_structured_access_line_per_request(client, caplog):
    """Each request logs one JSON-ready line with its id, size, status and stage timings."""
    body = allocate_body(num_tasks=7, num_robots=2)
    with caplog.at_level(logging.INFO, logger="gnpn.api.access"):
        response = client.post("/allocate", json=body, headers={"X-Request-ID": "log-me"})
    lines = [r for r in caplog.records if r.name == "gnpn.api.access"]
    assert len(lines) == 1
    fields = lines[0].fields
    assert fields["request_id"] == "log-me" and fields["status"] == 200
    assert fields["method"] == "POST" and fields["path"] == "/allocate"
    assert fields["num_tasks"] == 7 and fields["num_robots"] == 2
    assert fields["request_bytes"] == len(json.dumps(body, separators=(",", ":")))
    assert fields["response_bytes"] == len(response.content)
    assert set(fields["timings_ms"]) == {
        "inference_ms",
        "routing_ms",
        "search_ms",
        "total_ms",
        "queue_ms",
    }
    assert fields["duration_ms"] > 0
    json.dumps(fields)  # serializable as it stands


def test_error_responses_log_their_code(client, caplog):
    """The access line of an error names its stable code."""
    with caplog.at_level(logging.INFO, logger="gnpn.api.access"):
        client.post("/allocate", json={"robots": []})
    (line,) = [r for r in caplog.records if r.name == "gnpn.api.access"]
    assert line.fields["status"] == 422 and line.fields["error_code"] == "invalid_input"


def _run_asgi(app, headers, chunks):
    """Drive an ASGI app with the given request chunks; returns (messages sent, bytes read)."""
    sent, read = [], {"bytes": 0, "calls": 0}
    queue = list(chunks)

    async def receive():
        read["calls"] += 1
        if not queue:
            await asyncio.sleep(3600)  # a client that never finishes its body
        chunk = queue.pop(0)
        read["bytes"] += len(chunk)
        return {"type": "http.request", "body": chunk, "more_body": bool(queue) or chunk != b""}

    async def send(message):
        sent.append(message)

    scope = {"type": "http", "method": "POST", "path": "/allocate", "headers": headers}
    asyncio.run(asyncio.wait_for(app(scope, receive, send), timeout=60))  # only catches a hang
    return sent, read


async def _must_not_run(scope, receive, send):
    raise AssertionError("the application must not see an oversized request")


def test_a_declared_oversized_body_is_refused_unread():
    """Content-Length above the limit: 413 at once, without reading one byte of the body."""
    app = BodySizeLimitMiddleware(_must_not_run, max_bytes=1000)
    sent, read = _run_asgi(app, [(b"content-length", b"1000000")], [b"x" * 1000] * 1000)
    assert sent[0]["status"] == 413 and read["bytes"] == 0
    body = json.loads(sent[1]["body"])
    assert body["code"] == "body_too_large" and body["limit"] == 1000


def test_a_chunked_oversized_body_is_read_only_up_to_the_limit():
    """Without Content-Length (chunked), reading stops at the first chunk beyond the limit."""
    app = BodySizeLimitMiddleware(_must_not_run, max_bytes=1000)
    sent, read = _run_asgi(app, [], [b"x" * 300] * 10_000)  # an endless stream
    assert sent[0]["status"] == 413
    assert read["bytes"] == 1200  # four chunks: the fourth crosses the limit


def test_a_body_within_the_limit_reaches_the_app_whole():
    """Small bodies pass through unchanged, chunks joined."""
    seen = {}

    async def echo(scope, receive, send):
        message = await receive()
        seen["body"], seen["more"] = message["body"], message["more_body"]
        await send({"type": "http.response.start", "status": 204, "headers": []})
        await send({"type": "http.response.body", "body": b""})

    app = BodySizeLimitMiddleware(echo, max_bytes=1000)
    sent, _ = _run_asgi(app, [], [b"ab", b"cd", b""])
    assert seen == {"body": b"abcd", "more": False} and sent[0]["status"] == 204


def test_an_unexpected_exception_becomes_a_problem_500():
    """Anything that escapes the app is a problem+json 500 with the request id, not a crash."""

    async def broken(scope, receive, send):
        raise ZeroDivisionError("a bug")

    metrics = ApiMetrics()
    app = RequestContextMiddleware(broken, metrics)
    sent, _ = _run_asgi(app, [(b"x-request-id", b"rid-1")], [b""])
    assert sent[0]["status"] == 500
    assert (b"content-type", b"application/problem+json") in sent[0]["headers"]
    assert (b"x-request-id", b"rid-1") in sent[0]["headers"]
    body = json.loads(sent[1]["body"])
    assert body["code"] == "internal_error" and body["request_id"] == "rid-1"
    assert "a bug" not in body["detail"]
    text = metrics.render()[0].decode()
    assert 'gnpn_errors_total{code="internal_error"} 1.0' in text
