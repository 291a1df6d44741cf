"""Pure ASGI middleware: request context (id, access log, HTTP metrics, last-resort 500) and the
body size limit (413 before the body is read)."""

from __future__ import annotations

import logging
import re
import time
import uuid
from typing import Any

from starlette.responses import Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .errors import problem_response, unexpected_error_response
from .metrics import ApiMetrics

REQUEST_ID_HEADER = "x-request-id"
# Honoured only when it is short visible ASCII: it is echoed in a header and in the logs.
_VALID_REQUEST_ID = re.compile(r"^[\x21-\x7e]{1,128}$")

access_logger = logging.getLogger("gnpn.api.access")
logger = logging.getLogger("gnpn.api")


def _header(scope: Scope, name: bytes) -> bytes | None:
    for key, value in scope.get("headers", ()):
        if key.lower() == name:
            return bytes(value)
    return None


def _incoming_request_id(scope: Scope) -> str | None:
    raw = _header(scope, REQUEST_ID_HEADER.encode())
    if raw is None:
        return None
    value = raw.decode("latin-1")
    return value if _VALID_REQUEST_ID.match(value) else None


class RequestContextMiddleware:
    """Outermost layer: gives every request an id (the client's ``X-Request-ID`` when valid),
    echoes it, records HTTP metrics, writes one JSON access log line, and turns an exception
    that escaped everything else into a problem+json 500 (the traceback goes to the log)."""

    def __init__(self, app: ASGIApp, metrics: ApiMetrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = time.perf_counter()
        request_id = _incoming_request_id(scope) or uuid.uuid4().hex
        state: dict[str, Any] = scope.setdefault("state", {})
        state["request_id"] = request_id
        outcome = {"status": 500, "response_bytes": 0, "started": False}
        request_bytes = {"count": 0}

        async def counting_receive() -> Message:
            message = await receive()
            if message["type"] == "http.request":
                request_bytes["count"] += len(message.get("body", b""))
            return message

        async def send_with_id(message: Message) -> None:
            if message["type"] == "http.response.start":
                outcome["status"] = message["status"]
                outcome["started"] = True
                headers = [
                    (k, v) for k, v in message.get("headers", []) if k.lower() != b"x-request-id"
                ]
                headers.append((REQUEST_ID_HEADER.encode(), request_id.encode()))
                message = {**message, "headers": headers}
            elif message["type"] == "http.response.body":
                outcome["response_bytes"] += len(message.get("body", b""))
            await send(message)

        try:
            await self.app(scope, counting_receive, send_with_id)
        except Exception as exc:
            logger.error(
                "unhandled error",
                exc_info=exc,
                extra={"fields": {"request_id": request_id, "path": scope.get("path")}},
            )
            state["error_code"] = "internal_error"
            if outcome["started"]:
                raise  # headers are out: the server can only drop the connection
            await unexpected_error_response(request_id)(scope, counting_receive, send_with_id)
        finally:
            self._record(scope, state, outcome, request_bytes["count"], started)

    def _record(
        self,
        scope: Scope,
        state: dict[str, Any],
        outcome: dict[str, Any],
        request_bytes: int,
        started: float,
    ) -> None:
        seconds = time.perf_counter() - started
        route = scope.get("route")
        # Route templates, not raw paths, as labels: a scanner's random URLs must not create
        # unbounded label values.
        route_label = getattr(route, "path", None) or "unmatched"
        status = int(outcome["status"])
        self.metrics.observe_request(scope.get("method", ""), route_label, status, seconds)
        if state.get("error_code"):
            self.metrics.errors.labels(state["error_code"]).inc()
        fields: dict[str, Any] = {
            "event": "request",
            "request_id": state.get("request_id"),
            "method": scope.get("method"),
            "path": scope.get("path"),
            "status": status,
            "duration_ms": round(seconds * 1e3, 3),
            "request_bytes": request_bytes,
            "response_bytes": outcome["response_bytes"],
        }
        client = scope.get("client")
        if client:
            fields["client"] = client[0]
        for key in ("error_code", "num_tasks", "num_robots", "time_limit_ms", "timings_ms"):
            if key in state:
                fields[key] = state[key]
        access_logger.info("request", extra={"fields": fields})


class BodySizeLimitMiddleware:
    """413 for a body larger than ``max_bytes``, decided before the application parses it.

    A ``Content-Length`` above the limit is refused without reading a byte; otherwise (also for
    chunked bodies) the body is read at most up to the limit and then handed on, so no request
    makes the process hold more than ``max_bytes`` of body.
    """

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    def _too_large(self, scope: Scope) -> Response:
        state = scope.setdefault("state", {})
        state["error_code"] = "body_too_large"
        return problem_response(
            413,
            "body_too_large",
            f"the request body exceeds this server's limit of {self.max_bytes} bytes",
            request_id=state.get("request_id"),
            limit=self.max_bytes,
            headers={"connection": "close"},
        )

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = _header(scope, b"content-length")
        if declared is not None:
            try:
                declared_length = int(declared)
            except ValueError:
                declared_length = -1
            if declared_length < 0:
                await problem_response(
                    400, "malformed_body", "Content-Length is not a non-negative integer"
                )(scope, receive, send)
                return
            if declared_length > self.max_bytes:
                await self._too_large(scope)(scope, receive, send)
                return
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                await self._too_large(scope)(scope, receive, send)
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()  # after the body: wait for http.disconnect as usual

        await self.app(scope, replay, send)
