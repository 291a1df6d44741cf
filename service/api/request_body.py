"""Reading the /allocate body: JSON parsing and validation, off the event loop when large.

FastAPI would parse and validate a declared body on the event loop: ~20 ms for a 4 MiB body,
and ~0.3 s for a body with 50,000 invalid fields, during which every other request waits. The
route reads the raw bytes instead and parses them here, in a worker thread for bodies of more
than ``OFFLOAD_BYTES``. Every outcome is the one FastAPI gave (same statuses, codes, details
and pointers; ``tests/api/test_errors.py``), except that a 422 lists at most
``errors.MAX_LISTED_ERRORS`` fields.
"""

from __future__ import annotations

import json
from typing import Any

import anyio.to_thread
from pydantic import ValidationError
from starlette.requests import Request

from .errors import (
    field_errors,
    is_json_media_type,
    malformed_json,
    unparseable_body,
    unsupported_media_type,
)
from .schemas import AllocateRequest

#: Bodies larger than this are parsed and validated in a worker thread.
OFFLOAD_BYTES = 64 * 1024


def parse_allocate_request(raw: bytes) -> AllocateRequest:
    """JSON bytes (declared as JSON) -> the validated request, or the ``ApiError`` to send."""
    if not raw:
        raise field_errors([{"type": "missing", "loc": (), "msg": "Field required"}])
    try:
        # pydantic's own JSON parser builds the model without the intermediate dict: about
        # half the time of json.loads + validation (6.5 against 11.5 ms for a 4 MiB body),
        # all of it holding the GIL. A body it refuses takes the path below, which produces
        # exactly the errors FastAPI gave.
        return AllocateRequest.model_validate_json(raw)
    except ValidationError:
        pass
    try:
        data: Any = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise malformed_json(exc.msg, exc.pos) from exc
    except Exception as exc:  # noqa: BLE001 - nesting too deep, not UTF-8, huge integers
        raise unparseable_body(exc) from exc
    try:
        # from_attributes: the same validation (and messages) as FastAPI's body parameter.
        return AllocateRequest.model_validate(data, from_attributes=True)
    except ValidationError as exc:
        raise field_errors(exc.errors(include_url=False, include_input=False)) from exc


async def read_allocate_request(request: Request) -> AllocateRequest:
    content_type = request.headers.get("content-type")
    raw = await request.body()
    if not is_json_media_type(content_type) and raw:
        raise unsupported_media_type(content_type)
    if len(raw) > OFFLOAD_BYTES:
        return await anyio.to_thread.run_sync(parse_allocate_request, raw)
    return parse_allocate_request(raw)
