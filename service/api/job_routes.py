"""The job endpoints: submit, poll, cancel and list long-running allocations.

A submission goes through the checks of /allocate (400, 413, 415, 422) before anything is
stored; only then is the job written, in one transaction, and answered with 202. Store
operations block, so they run on worker threads; a store that fails mid-request is a 503
``store_unavailable`` (``errors.py``) and leaves nothing half written.
"""

from __future__ import annotations

import json
import time
from datetime import UTC, datetime
from typing import Annotated, Any

import anyio.to_thread
from fastapi import APIRouter, Body, Depends, Header, Query, Request
from fastapi.responses import Response

from ..jobs.model import IdempotencyConflictError, Job, JobStatus, QueueFullError
from .errors import ApiError
from .job_schemas import Job as JobBody
from .job_schemas import JobCreated, JobPage, JobRequest, JobStatusName
from .job_service import JobService, canonical_request
from .mapping import check_limits, to_problem
from .request_body import read_allocate_request, with_matrices_restored
from .schemas import EXAMPLE_REQUEST, ProblemDetails
from .security import require_api_key

#: DELETE of a running job waits this long for it to stop before answering (it stops within
#: a heartbeat and a search step; a client that got ``running`` polls until ``cancelled``).
CANCEL_WAIT_S = 2.0
MAX_PAGE = 200
MAX_IDEMPOTENCY_KEY = 256

_STATUS_MEANING = {
    400: "The body is not parseable JSON (code malformed_json or malformed_body).",
    401: "An API key is configured and the request did not carry it (code unauthorized).",
    404: "No such job (code job_not_found), or its result has expired (code job_expired).",
    409: "The Idempotency-Key was used with another body (code idempotency_conflict).",
    413: "Too large for this server, as for /allocate; `limit` holds the limit.",
    415: "The body is not declared as application/json (code unsupported_media_type).",
    422: (
        "Invalid input, exactly as /allocate answers it (code invalid_input with `errors` "
        "pointers); options.time_limit_ms may go up to the server's job cap "
        "(GNPN_MAX_JOB_TIME_LIMIT_MS, not /allocate's). Or an invalid parameter: cursor, "
        "status filter, limit."
    ),
    503: (
        "Too many queued jobs (code overloaded, with Retry-After) or the job store cannot be "
        "reached (code store_unavailable, with Retry-After)."
    ),
}


def _problems(*statuses: int) -> dict[int | str, dict[str, Any]]:
    return {s: {"model": ProblemDetails, "description": _STATUS_MEANING[s]} for s in statuses}


def get_job_service(request: Request) -> JobService:
    service: JobService = request.app.state.job_service
    return service


JobServiceDependency = Annotated[JobService, Depends(get_job_service)]

router = APIRouter(dependencies=[Depends(require_api_key)], tags=["jobs"])
#: Declares POST /jobs in the spec (the served route reads its body raw, as /allocate does).
contract_router = APIRouter(dependencies=[Depends(require_api_key)], tags=["jobs"])


def _time(seconds: float | None) -> str | None:
    if seconds is None:
        return None
    return datetime.fromtimestamp(seconds, UTC).isoformat().replace("+00:00", "Z")


def _summary(job: Job) -> dict[str, Any]:
    progress = job.progress
    return {
        "id": job.id,
        "status": job.status.value,
        "created_at": _time(job.created_at),
        "started_at": _time(job.started_at),
        "finished_at": _time(job.finished_at),
        "attempts": job.attempts,
        "progress": {
            "elapsed_ms": progress.elapsed_ms,
            "best_objective": progress.best_objective,
            "best_makespan": progress.best_makespan,
            "improvements": progress.improvements,
        },
    }


def _job_response(job: Job) -> Response:
    body = {
        **_summary(job),
        # The stored answer is /allocate's JSON: embedded as it is, not rebuilt.
        "result": json.loads(job.result) if job.result is not None else None,
        "error": json.loads(job.error) if job.error is not None else None,
    }
    return Response(json.dumps(body, allow_nan=False), media_type="application/json")


def _created_response(job: Job, created: bool) -> Response:
    body = {"id": job.id, "status": job.status.value, "created_at": _time(job.created_at)}
    return Response(
        json.dumps(body),
        status_code=202 if created else 200,
        media_type="application/json",
        headers={"location": f"/jobs/{job.id}"},
    )


def _found(job: Job | None, job_id: str) -> Job:
    if job is None:
        raise ApiError(404, "job_not_found", f"no job {job_id!r}")
    if job.expired(time.time()):
        raise ApiError(404, "job_expired", f"job {job_id!r} finished and its result expired")
    return job


_SUBMIT_OPERATION: dict[str, Any] = {
    "operation_id": "submitJob",
    "summary": "Submit an allocation as a job (long searches; survives restarts)",
    "status_code": 202,
    "response_model": JobCreated,
    "responses": {
        200: {"model": JobCreated, "description": "The job submitted earlier with this key"},
        **_problems(400, 401, 409, 413, 415, 422, 503),
    },
}


@contract_router.post("/jobs", **_SUBMIT_OPERATION)
async def submit_job_contract(
    body: Annotated[JobRequest, Body(openapi_examples={"a job": {"value": EXAMPLE_REQUEST}})],
    idempotency_key: Annotated[
        str | None,
        Header(
            max_length=MAX_IDEMPOTENCY_KEY,
            description="the same key with the same body returns the job stored first (200)",
        ),
    ] = None,
) -> Response:
    """The body of /allocate. Answered once the job is durably stored, with its `Location`;
    poll `GET /jobs/{id}` for progress and the result."""
    raise NotImplementedError("spec only; the served route is submit_job")


@router.post("/jobs", include_in_schema=False, **_SUBMIT_OPERATION)
async def submit_job(request: Request, jobs: JobServiceDependency) -> Response:
    body = await read_allocate_request(request)
    check_limits(body, jobs.limits)
    # before to_problem, which frees the matrices' lists; a parse process sent them decoded
    canonical = canonical_request(with_matrices_restored(body))
    if body.matrices is not None:
        await anyio.to_thread.run_sync(to_problem, body)
    else:
        to_problem(body)  # every 422 /allocate would give, before anything is stored
    key = request.headers.get("idempotency-key")
    if key is not None and not 0 < len(key) <= MAX_IDEMPOTENCY_KEY:
        raise ApiError(
            422, "invalid_input", f"Idempotency-Key must be 1-{MAX_IDEMPOTENCY_KEY} characters"
        )
    try:
        job, created = await anyio.to_thread.run_sync(jobs.submit, canonical, key)
    except QueueFullError as exc:
        raise ApiError(
            503,
            "overloaded",
            f"{exc.queued} jobs are queued (limit {exc.limit}); retry later",
            headers={"retry-after": "5"},
        ) from exc
    except IdempotencyConflictError as exc:
        raise ApiError(
            409,
            "idempotency_conflict",
            f"this Idempotency-Key was used for job {exc.job_id} with another body",
        ) from exc
    return _created_response(job, created)


@router.get(
    "/jobs/{job_id}",
    operation_id="getJob",
    summary="A job's status, progress and, once finished, its result or error",
    response_model=JobBody,
    responses=_problems(401, 404, 422, 503),
)
async def get_job(job_id: str, jobs: JobServiceDependency) -> Response:
    job = await anyio.to_thread.run_sync(lambda: jobs.store().get(job_id))
    return _job_response(_found(job, job_id))


@router.delete(
    "/jobs/{job_id}",
    operation_id="cancelJob",
    summary="Cancel a job: a running one stops within a second and keeps its best plan",
    response_model=JobBody,
    responses=_problems(401, 404, 422, 503),
)
async def cancel_job(job_id: str, jobs: JobServiceDependency) -> Response:
    """Idempotent: a finished job is returned as it is."""
    job = await anyio.to_thread.run_sync(jobs.cancel, job_id, CANCEL_WAIT_S)
    return _job_response(_found(job, job_id))


@router.get(
    "/jobs",
    operation_id="listJobs",
    summary="A page of jobs, newest first, without their results",
    response_model=JobPage,
    responses=_problems(401, 422, 503),
)
async def list_jobs(
    jobs: JobServiceDependency,
    status: JobStatusName | None = None,
    limit: Annotated[int, Query(ge=1, le=MAX_PAGE)] = 50,
    cursor: str | None = None,
) -> Response:
    wanted = JobStatus(status) if status is not None else None

    def page() -> tuple[list[Job], str | None]:
        return jobs.store().list(wanted, limit, cursor)

    try:
        found, next_cursor = await anyio.to_thread.run_sync(page)
    except ValueError as exc:
        raise ApiError(422, "invalid_input", str(exc)) from exc
    body = {"jobs": [_summary(job) for job in found], "next_cursor": next_cursor}
    return Response(json.dumps(body, allow_nan=False), media_type="application/json")
