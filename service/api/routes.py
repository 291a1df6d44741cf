"""The endpoints. Handlers stay thin: limits and mapping (cheap, on the loop), then the solve
service (the solve, on a worker thread)."""

from __future__ import annotations

from typing import Annotated, Any

import anyio.to_thread
from fastapi import APIRouter, Body, Depends, Request
from fastapi.responses import PlainTextResponse, Response

from ..core.errors import InfeasibleError
from .errors import ApiError, infeasible
from .mapping import check_limits, served_items, to_problem, unassigned_tasks
from .request_body import prepare_allocate_request
from .schemas import (
    EXAMPLE_REQUEST,
    FLEET_EXAMPLE_REQUEST,
    AllocateRequest,
    AllocateResponse,
    Health,
    ModelsResponse,
    ProblemDetails,
    Readiness,
    ServedModel,
)
from .security import require_api_key
from .solve_service import SolveService

_STATUS_MEANING = {
    400: (
        "The body is not parseable JSON (code malformed_json or malformed_body), or not valid "
        "gzip under Content-Encoding: gzip (malformed_body)."
    ),
    401: "An API key is configured and the request did not carry it (code unauthorized).",
    413: (
        "Too large for this server: body bytes, also once gunzipped (body_too_large), tasks "
        "(too_many_tasks), robots (too_many_robots) or matrix locations (too_many_locations); "
        "`limit` holds the limit."
    ),
    415: (
        "The body is not declared as application/json (code unsupported_media_type), or its "
        "Content-Encoding is neither gzip nor identity (unsupported_content_encoding)."
    ),
    422: (
        "Invalid input (code invalid_input): `errors` lists each offending field as a JSON "
        "pointer, e.g. /tasks/3/location; an option above the server's cap names the cap. "
        "Or, with options.allow_unassigned false, some task cannot be served (code "
        "infeasible): `unassigned` lists each such task with its reason."
    ),
    500: (
        "The solver failed on this request (code routing_failed when the native TSP solver "
        "crashed or hung), or the process parsing a large body died (parse_failed); the "
        "service itself keeps serving."
    ),
    503: (
        "Not ready (code model_unavailable: model missing, truncated or tampered) or "
        "overloaded (code overloaded, with Retry-After)."
    ),
}


def _problems(*statuses: int) -> dict[int | str, dict[str, Any]]:
    # Declared with the ProblemDetails model; app.openapi() files them under
    # application/problem+json, the media type they are sent with.
    return {s: {"model": ProblemDetails, "description": _STATUS_MEANING[s]} for s in statuses}


def get_solve_service(request: Request) -> SolveService:
    service: SolveService = request.app.state.solve_service
    return service


SolveServiceDependency = Annotated[SolveService, Depends(get_solve_service)]

_ALLOCATE_EXAMPLES = {
    "two robots, one depot": {
        "summary": "the contract's example",
        "value": EXAMPLE_REQUEST,
    },
    "a real fleet": {
        "summary": "start, charger as end, open tour, speed, range, service times, skills",
        "value": FLEET_EXAMPLE_REQUEST,
    },
}


router = APIRouter()
#: Routes that only describe the contract in the spec (never served): see ``allocate``.
contract_router = APIRouter()

_ALLOCATE_OPERATION: dict[str, Any] = {
    "operation_id": "allocate",
    "summary": "Allocate tasks to robots and route each robot",
    "response_model": AllocateResponse,
    "responses": _problems(400, 401, 413, 415, 422, 500, 503),
    "dependencies": [Depends(require_api_key)],
    "tags": ["allocation"],
}


@contract_router.post("/allocate", **_ALLOCATE_OPERATION)
async def allocate_contract(
    body: Annotated[AllocateRequest, Body(openapi_examples=_ALLOCATE_EXAMPLES)],
) -> Response:
    """Every robot gets a route (in request order) that runs from its start through its
    `task_ids` in order to its end (start and end: its depot unless the robot gives `start`,
    `end` or `open_tour`). Every task is in at most one route: a task that no robot can serve
    within its skills and limits is listed in `unassigned` with its reason (a 422 `infeasible`
    instead when `options.allow_unassigned` is false).

    The body may be sent with `Content-Encoding: gzip` (its decompressed size counts against
    the body limit); large matrices may be sent as base64 (`matrices.distances_base64`)."""
    raise NotImplementedError("spec only; the served route is allocate")


@router.post("/allocate", include_in_schema=False, **_ALLOCATE_OPERATION)
async def allocate(request: Request, solve_service: SolveServiceDependency) -> Response:
    """The served /allocate: the body is read raw and parsed by ``request_body`` (off the event
    loop when large); its declaration for the spec is ``allocate_contract``."""
    prepared = await prepare_allocate_request(request, solve_service.limits)
    body = prepared.request
    solve_service.require_model()
    check_limits(body, solve_service.limits)
    if prepared.problem_error is not None:  # to_problem's 422, raised in the parse process
        raise prepared.problem_error
    if prepared.problem is not None:  # built in the parse process: only unpickled here
        problem = prepared.problem
    elif body.matrices is not None:
        # numpy validation of up to millions of entries, and the MDS embedding of a matrix-only
        # request (hundreds of ms at 2,000 locations): not on the event loop.
        problem = await anyio.to_thread.run_sync(to_problem, body)
    else:
        problem = to_problem(body)
    state = request.state
    state.num_tasks, state.num_robots = problem.num_tasks, problem.num_robots
    state.time_limit_ms = body.options.time_limit_ms
    try:
        outcome = await solve_service.solve(problem, body)
    except InfeasibleError as exc:
        raise infeasible(served_items(body), unassigned_tasks(body, exc.unassigned)) from exc
    state.timings_ms = {k: round(v, 3) for k, v in outcome.timings_ms.items()}
    # Serialized on the worker thread already: returned as is, not validated a second time.
    return Response(outcome.body, media_type="application/json")


@router.get(
    "/healthz",
    operation_id="health",
    summary="The process is up",
    response_model=Health,
    tags=["operations"],
)
async def healthz() -> Health:
    return Health()


@router.get(
    "/readyz",
    operation_id="readiness",
    summary="The model is loaded, a tiny real allocation works and the job store answers",
    response_model=Readiness,
    responses=_problems(503),
    tags=["operations"],
)
async def readyz(request: Request, solve_service: SolveServiceDependency) -> Readiness:
    reason = await solve_service.readiness()
    if reason is not None or solve_service.model is None:
        raise ApiError(503, "not_ready", reason or "not ready")
    store_reason = await anyio.to_thread.run_sync(request.app.state.job_service.readiness)
    if store_reason is not None:
        raise ApiError(503, "not_ready", store_reason)
    return Readiness(model=solve_service.model.info)


@router.get(
    "/models",
    operation_id="listModels",
    summary="The served checkpoint and its model card",
    response_model=ModelsResponse,
    responses=_problems(401, 503),
    dependencies=[Depends(require_api_key)],
    tags=["operations"],
)
async def models(solve_service: SolveServiceDependency) -> ModelsResponse:
    model = solve_service.require_model()
    served = ServedModel(
        name=model.name, version=model.version, sha256=model.sha256, card=model.card
    )
    return ModelsResponse(models=[served])


@router.get(
    "/metrics",
    operation_id="metrics",
    summary="Prometheus metrics",
    response_class=PlainTextResponse,
    responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}}}},
    tags=["operations"],
)
async def metrics(request: Request) -> Response:
    content, content_type = request.app.state.metrics.render()
    return Response(content, media_type=content_type)
