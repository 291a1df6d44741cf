"""The one place where errors become RFC 9457 ``application/problem+json`` responses.

Every response with status >= 400 is built by ``problem_response``: the exception handlers
installed here (the service's own ``ApiError``, the core's ``GnpnError`` taxonomy, FastAPI's
validation errors, Starlette's 404/405) and the ASGI middleware (413 before the body is read,
500 for anything unexpected) all call it, so every error has the same shape and a stable
``code``.
"""

from __future__ import annotations

import email.message
import http
import json
import logging
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.responses import Response

from ..core.errors import (
    GnpnError,
    InfeasibleError,
    InvalidParameterError,
    InvalidProblemError,
    InvalidSolutionError,
    ModelError,
    RoutingError,
)
from ..jobs.model import StoreUnavailableError

PROBLEM_MEDIA_TYPE = "application/problem+json"

#: A 422 lists at most this many field errors; ``errors_truncated`` counts the rest.
MAX_LISTED_ERRORS = 100

logger = logging.getLogger("gnpn.api")

# The core's taxonomy -> HTTP. Input errors are the caller's; a routing failure (the native
# solver crashed or hung) and an invalid solution (a bug) are ours.
_STATUS_OF_CORE_ERROR: tuple[tuple[type[GnpnError], int], ...] = (
    (InvalidProblemError, 422),
    (InvalidParameterError, 422),
    (InfeasibleError, 422),
    (ModelError, 503),
    (RoutingError, 500),
    (InvalidSolutionError, 500),
)

_CODE_OF_HTTP_STATUS = {
    400: "malformed_body",
    404: "not_found",
    405: "method_not_allowed",
    413: "body_too_large",
    415: "unsupported_media_type",
}


class ApiError(Exception):
    """An error with its HTTP status and stable code, raised by the service's own code."""

    def __init__(
        self,
        status: int,
        code: str,
        detail: str,
        *,
        errors: Sequence[dict[str, str]] | None = None,
        errors_truncated: int | None = None,
        limit: int | None = None,
        headers: dict[str, str] | None = None,
        unassigned: Sequence[dict[str, str]] | None = None,
    ) -> None:
        super().__init__(detail)
        self.status = status
        self.code = code
        self.detail = detail
        self.errors = list(errors) if errors is not None else None
        self.errors_truncated = errors_truncated
        self.limit = limit
        self.headers = headers or {}
        self.unassigned = list(unassigned) if unassigned is not None else None

    def __reduce__(self) -> tuple[Any, ...]:
        # Picklable with its keyword fields (a body's parse process sends errors back).
        fields = {
            "errors": self.errors,
            "errors_truncated": self.errors_truncated,
            "limit": self.limit,
            "headers": self.headers,
            "unassigned": self.unassigned,
        }
        return (_rebuild_api_error, (self.status, self.code, self.detail, fields))


def _rebuild_api_error(status: int, code: str, detail: str, fields: dict[str, Any]) -> ApiError:
    return ApiError(status, code, detail, **fields)


def field_error(pointer: str, detail: str, code: str) -> dict[str, str]:
    return {"pointer": pointer, "detail": detail, "code": code}


def invalid_input(errors: Sequence[dict[str, str]], total: int | None = None) -> ApiError:
    """422 listing the offending fields (at most ``MAX_LISTED_ERRORS``, the rest counted in
    ``errors_truncated``); the detail names the first one. ``total``: how many there were, when
    ``errors`` holds only the first of them."""
    total = len(errors) if total is None else total
    first = errors[0]
    more = f" (and {total - 1} more)" if total > 1 else ""
    where = first["pointer"] or "the request body"
    listed = list(errors[:MAX_LISTED_ERRORS])
    return ApiError(
        422,
        "invalid_input",
        f"{where}: {first['detail']}{more}",
        errors=listed,
        errors_truncated=total - len(listed) if total > len(listed) else None,
    )


#: An infeasible answer's detail names at most this many tasks (``unassigned`` lists them all).
_NAMED_INFEASIBLE_TASKS = 5


def infeasible(num_tasks: int, unassigned: Sequence[dict[str, str]]) -> ApiError:
    """422 ``infeasible``: ``options.allow_unassigned`` is false and these of ``num_tasks``
    tasks and shipments (``task_id``, ``code``, ``detail`` each) cannot be served."""
    named = ", ".join(
        f"{entry['task_id']} ({entry['code']})" for entry in unassigned[:_NAMED_INFEASIBLE_TASKS]
    )
    more = (
        f" and {len(unassigned) - _NAMED_INFEASIBLE_TASKS} more"
        if len(unassigned) > _NAMED_INFEASIBLE_TASKS
        else ""
    )
    return ApiError(
        422,
        InfeasibleError.code,
        f"{len(unassigned)} of {num_tasks} tasks cannot be served and options.allow_unassigned "
        f"is false: {named}{more}; `unassigned` gives each one's reason",
        unassigned=unassigned,
    )


def unsupported_media_type(content_type: str | None) -> ApiError:
    return ApiError(
        415,
        "unsupported_media_type",
        f"the body must be application/json, got {content_type!r}",
    )


def unsupported_content_encoding(content_encoding: str) -> ApiError:
    return ApiError(
        415,
        "unsupported_content_encoding",
        f"the body's Content-Encoding must be gzip or identity, got {content_encoding!r}",
        headers={"accept-encoding": "gzip"},
    )


def malformed_json(reason: str, position: object) -> ApiError:
    return ApiError(
        400, "malformed_json", f"the body is not valid JSON: {reason} at byte {position}"
    )


def unparseable_body(exc: BaseException) -> ApiError:
    """A body the JSON parser failed on in another way (nesting too deep, not UTF-8, ...)."""
    return ApiError(400, "malformed_body", f"the body could not be parsed ({type(exc).__name__})")


def field_errors(failures: Sequence[Mapping[str, Any]], total: int | None = None) -> ApiError:
    """422 from pydantic's error dicts (locations without the leading "body")."""
    errors = []
    for failure in failures[:MAX_LISTED_ERRORS]:
        location = list(failure.get("loc", ()))
        pointer = json_pointer(location)
        detail = str(failure.get("msg", "invalid value"))
        if failure.get("type") == "missing" and not location:
            detail = "a JSON request body is required"
        errors.append(field_error(pointer, detail, str(failure.get("type", "invalid"))))
    return invalid_input(errors, total=len(failures) if total is None else total)


def json_pointer(parts: Iterable[str | int]) -> str:
    """RFC 6901: ``("tasks", 3, "location")`` -> ``/tasks/3/location``."""
    return "".join("/" + str(p).replace("~", "~0").replace("/", "~1") for p in parts)


def problem_document(
    status: int,
    code: str,
    detail: str,
    *,
    request_id: str | None = None,
    errors: Sequence[dict[str, str]] | None = None,
    errors_truncated: int | None = None,
    limit: int | None = None,
    unassigned: Sequence[dict[str, str]] | None = None,
) -> dict[str, Any]:
    """The problem+json body (also a failed job's ``error``)."""
    body: dict[str, Any] = {
        "type": "about:blank",
        "title": http.HTTPStatus(status).phrase,
        "status": status,
        "detail": detail,
        "code": code,
    }
    if request_id is not None:
        body["request_id"] = request_id
    if errors is not None:
        body["errors"] = list(errors)
    if errors_truncated:
        body["errors_truncated"] = errors_truncated
    if limit is not None:
        body["limit"] = limit
    if unassigned is not None:
        body["unassigned"] = list(unassigned)
    return body


def error_document(error: ApiError, request_id: str | None = None) -> dict[str, Any]:
    return problem_document(
        error.status,
        error.code,
        error.detail,
        request_id=request_id,
        errors=error.errors,
        errors_truncated=error.errors_truncated,
        limit=error.limit,
        unassigned=error.unassigned,
    )


def problem_response(
    status: int,
    code: str,
    detail: str,
    *,
    request_id: str | None = None,
    errors: Sequence[dict[str, str]] | None = None,
    errors_truncated: int | None = None,
    limit: int | None = None,
    headers: dict[str, str] | None = None,
    unassigned: Sequence[dict[str, str]] | None = None,
) -> Response:
    body = problem_document(
        status,
        code,
        detail,
        request_id=request_id,
        errors=errors,
        errors_truncated=errors_truncated,
        limit=limit,
        unassigned=unassigned,
    )
    # ensure_ascii: a detail can quote client text; escaped, it is always valid UTF-8.
    content = json.dumps(body, ensure_ascii=True, allow_nan=False).encode()
    return Response(content, status_code=status, headers=headers, media_type=PROBLEM_MEDIA_TYPE)


def unexpected_error_response(request_id: str | None) -> Response:
    return problem_response(
        500, "internal_error", "unexpected server error; it was logged", request_id=request_id
    )


def _request_id(request: Request) -> str | None:
    return getattr(request.state, "request_id", None)


def _respond(request: Request, error: ApiError) -> Response:
    # The access log line reports the code of every error response.
    request.state.error_code = error.code
    return problem_response(
        error.status,
        error.code,
        error.detail,
        request_id=_request_id(request),
        errors=error.errors,
        errors_truncated=error.errors_truncated,
        limit=error.limit,
        headers=error.headers,
        unassigned=error.unassigned,
    )


def is_json_media_type(content_type: str | None) -> bool:
    if not content_type:
        return False
    message = email.message.Message()
    message["content-type"] = content_type
    subtype = message.get_content_subtype()
    return message.get_content_maintype() == "application" and (
        subtype == "json" or subtype.endswith("+json")
    )


def from_validation_error(request: Request, exc: RequestValidationError) -> ApiError:
    failures = list(exc.errors())
    body_failures = [f for f in failures if f.get("loc", ())[:1] == ("body",)]
    # FastAPI leaves a body that is not declared as JSON unparsed and then fails to validate
    # the raw bytes: that is a wrong content type, not a wrong field.
    raw_body = any(len(f["loc"]) == 1 and f.get("type") != "missing" for f in body_failures)
    if raw_body and not is_json_media_type(request.headers.get("content-type")):
        return unsupported_media_type(request.headers.get("content-type"))
    for failure in failures:
        if failure.get("type") == "json_invalid":
            position = failure["loc"][1] if len(failure["loc"]) > 1 else "?"
            reason = (failure.get("ctx") or {}).get("error", "invalid JSON")
            return malformed_json(reason, position)
    unprefixed = [
        {**failure, "loc": tuple(failure.get("loc", ()))[1:]}
        if tuple(failure.get("loc", ()))[:1] == ("body",)
        else failure
        for failure in failures
    ]
    return field_errors(unprefixed)


def from_core_error(exc: GnpnError) -> ApiError:
    status = next((s for kind, s in _STATUS_OF_CORE_ERROR if isinstance(exc, kind)), 500)
    if isinstance(exc, InvalidProblemError):
        return invalid_input([field_error(exc.field, str(exc), exc.code)])
    if status >= 500 and not isinstance(exc, ModelError):
        # The solver failed on input we accepted: the details are for the log, not the client.
        return ApiError(status, exc.code, f"the solver failed on this request ({exc.code})")
    return ApiError(status, exc.code, str(exc))


#: A client told the job store is unavailable tries again after this many seconds.
STORE_RETRY_AFTER_S = 2


def store_unavailable(exc: StoreUnavailableError) -> ApiError:
    return ApiError(
        503,
        "store_unavailable",
        "the job store cannot be reached; nothing was changed, retry later",
        headers={"retry-after": str(STORE_RETRY_AFTER_S)},
    )


def install_error_handlers(app: FastAPI) -> None:
    # Starlette types every handler as taking an Exception; each is registered for one class.
    async def on_api_error(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, ApiError)
        return _respond(request, exc)

    async def on_validation_error(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, RequestValidationError)
        return _respond(request, from_validation_error(request, exc))

    async def on_core_error(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, GnpnError)
        error = from_core_error(exc)
        if error.status >= 500:
            logger.error(
                "solve failed: %s",
                exc,
                exc_info=exc,
                extra={"fields": {"request_id": _request_id(request), "code": error.code}},
            )
        return _respond(request, error)

    async def on_http_error(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, StarletteHTTPException)
        code = _CODE_OF_HTTP_STATUS.get(exc.status_code, "http_error")
        phrase = http.HTTPStatus(exc.status_code).phrase
        detail = exc.detail if isinstance(exc.detail, str) else phrase
        if exc.status_code == 400 and exc.__cause__ is not None:
            # FastAPI's "error parsing the body": e.g. JSON nested deeper than the parser allows.
            detail = f"the body could not be parsed ({type(exc.__cause__).__name__})"
        headers = dict(exc.headers) if exc.headers else None
        return _respond(request, ApiError(exc.status_code, code, detail, headers=headers))

    async def on_store_error(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, StoreUnavailableError)
        logger.error("job store unavailable: %s", exc)
        return _respond(request, store_unavailable(exc))

    app.add_exception_handler(ApiError, on_api_error)
    app.add_exception_handler(StoreUnavailableError, on_store_error)
    app.add_exception_handler(RequestValidationError, on_validation_error)
    app.add_exception_handler(GnpnError, on_core_error)
    app.add_exception_handler(StarletteHTTPException, on_http_error)
