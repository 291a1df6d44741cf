"""Reading the /allocate body: gzip, JSON parsing and validation, off the event loop when large.

FastAPI would parse and validate a declared body on the event loop: ~20 ms for a 4 MiB body,
and ~0.3 s for a body with 50,000 invalid fields, during which every other request waits. The
route reads the raw bytes instead and parses them here, in a worker thread for bodies of more
than ``OFFLOAD_BYTES`` and in a parse process (``parse_process``) above ``PROCESS_BYTES``: a
thread does not help there, since the parse holds the GIL; for /allocate the parse process also
builds the ``core.Problem`` (``PreparedRequest``). Every outcome is the one FastAPI
gave (same statuses, codes, details and pointers; ``tests/api/test_errors.py``), except that a
422 lists at most ``errors.MAX_LISTED_ERRORS`` fields.
"""

from __future__ import annotations

import base64
import json
import zlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import anyio.to_thread
import numpy as np
from pydantic import ValidationError
from starlette.requests import Request

from .errors import (
    ApiError,
    field_errors,
    is_json_media_type,
    malformed_json,
    unparseable_body,
    unsupported_content_encoding,
    unsupported_media_type,
)
from .matrices import MATRIX_NAMES
from .schemas import AllocateRequest

if TYPE_CHECKING:
    from ..core.problem import Problem
    from .mapping import Limits
    from .parse_process import ParseProcesses

#: Bodies larger than this are parsed and validated in a worker thread.
OFFLOAD_BYTES = 64 * 1024
#: Bodies larger than this go to a parse process: pydantic holds the GIL while it parses (~15 ms
#: per MiB of matrix JSON), so on a thread a big body still stalls every other request.
PROCESS_BYTES = 1024 * 1024
#: Whether the parse process of an /allocate body also builds its problem (``PreparedRequest``);
#: off, the server runs ``to_problem`` on a worker thread (the benchmark's comparison row).
PROBLEM_IN_PARSE_PROCESS = True


@dataclass
class PreparedRequest:
    """A validated /allocate body and, where the parse process got that far, its ``Problem``
    or the 422 that ``mapping.to_problem`` raised on it (to be raised only after the checks that
    come first: the model, the limits). Neither: the server runs ``to_problem`` itself."""

    request: AllocateRequest
    problem: Problem | None = None
    problem_error: ApiError | None = None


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


def with_matrices_restored(request: AllocateRequest) -> AllocateRequest:
    """The request (in place) with each matrix that a parse process decoded given back as its
    ``{name}_base64`` text (the exact float64 entries): ``decode_matrices`` dropped the rows or
    text the matrix came in, and a stored job's body must hold its matrices to be parsed again.
    A matrix that failed to decode is left as is (``to_problem`` refuses it)."""
    matrices = request.matrices
    if matrices is None:
        return request
    for name in MATRIX_NAMES:
        decoded = matrices.decoded.get(name)
        text_field = f"{name}_base64"
        if decoded is None or decoded.array is None or getattr(matrices, text_field) is not None:
            continue
        if getattr(matrices, name) is not None:
            continue
        little_endian = np.ascontiguousarray(decoded.array, dtype="<f8")
        setattr(matrices, text_field, base64.b64encode(little_endian.tobytes()).decode())
    return request


def _codings(content_encoding: str) -> list[str]:
    """The content codings applied, in order (``identity`` means none)."""
    codings = [c.strip().lower() for c in content_encoding.split(",")]
    return [c for c in codings if c and c != "identity"]


def gunzip(raw: bytes, max_bytes: int) -> bytes:
    """A gzip body (RFC 1952; several members are concatenated), never inflated past
    ``max_bytes``: the decompressed size counts against the body limit (413), so a few KiB that
    inflate to gigabytes cost nothing. zlib releases the GIL while it inflates."""
    parts: list[bytes] = []
    size = 0
    data = raw
    while True:
        inflater = zlib.decompressobj(16 + zlib.MAX_WBITS)
        try:
            part = inflater.decompress(data, max_bytes + 1 - size)
        except zlib.error as exc:
            raise ApiError(400, "malformed_body", f"the body is not valid gzip ({exc})") from exc
        size += len(part)
        if size > max_bytes:
            raise ApiError(
                413,
                "body_too_large",
                f"the decompressed request body exceeds this server's limit of {max_bytes} bytes",
                limit=max_bytes,
            )
        parts.append(part)
        if not inflater.eof:
            raise ApiError(400, "malformed_body", "the gzip body is truncated")
        data = inflater.unused_data
        if not data:
            return b"".join(parts)


async def read_allocate_request(request: Request) -> AllocateRequest:
    """The validated request from the raw body: declared as JSON, optionally gzip-encoded;
    parsed on the loop when small, on a worker thread when larger, and in a parse process
    (when the server has them) above ``PROCESS_BYTES``."""
    return (await _read(request, None)).request


async def prepare_allocate_request(request: Request, limits: Limits) -> PreparedRequest:
    """``read_allocate_request``, and where a parse process parsed the body and the request is
    within ``limits``, its problem (or its 422) built there too."""
    return await _read(request, limits if PROBLEM_IN_PARSE_PROCESS else None)


async def _read(request: Request, limits: Limits | None) -> PreparedRequest:
    content_type = request.headers.get("content-type")
    content_encoding = request.headers.get("content-encoding")
    raw = await request.body()
    if not is_json_media_type(content_type) and raw:
        raise unsupported_media_type(content_type)
    if content_encoding is not None:
        codings = _codings(content_encoding)
        if codings and codings not in (["gzip"], ["x-gzip"]):
            raise unsupported_content_encoding(content_encoding)
        if codings:
            max_bytes = request.app.state.settings.max_body_bytes
            raw = await anyio.to_thread.run_sync(gunzip, raw, max_bytes)
    # None where the server runs none (parse_processes 0)
    processes: ParseProcesses | None = getattr(request.app.state, "parse_processes", None)
    if len(raw) > PROCESS_BYTES and processes is not None:
        if limits is not None:
            return await anyio.to_thread.run_sync(processes.prepare, raw, limits)
        return PreparedRequest(await anyio.to_thread.run_sync(processes.parse, raw))
    if len(raw) > OFFLOAD_BYTES:
        return PreparedRequest(await anyio.to_thread.run_sync(parse_allocate_request, raw))
    return PreparedRequest(parse_allocate_request(raw))
