"""The job endpoints' bodies: the request (/allocate's, declared apart for its cap), answers."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, Field

from .mapping import Limits, spec_with_limits
from .schemas import (
    AllocateOptions,
    AllocateRequest,
    AllocateResponse,
    ProblemDetails,
)


class JobOptions(AllocateOptions):
    """/allocate's options; a job's ``time_limit_ms`` may go up to the job cap
    (``GNPN_MAX_JOB_TIME_LIMIT_MS``), which the served spec states."""


class JobRequest(AllocateRequest):
    """The body of POST /jobs: exactly /allocate's, declared apart so that the spec states
    the job cap on ``options.time_limit_ms`` (the served route parses it as /allocate's)."""

    options: JobOptions = Field(default_factory=lambda: JobOptions.model_validate({}))


def spec_with_job_limits(spec: dict[str, Any], limits: Limits) -> dict[str, Any]:
    """The job caps in the spec (in place): sizes as /allocate's, ``time_limit_ms`` up to the
    job cap that ``limits`` carries."""
    return spec_with_limits(spec, limits, request_schema="JobRequest", options_schema="JobOptions")


JobStatusName = Literal["queued", "running", "succeeded", "failed", "cancelled"]


class JobCreated(BaseModel):
    id: str = Field(description="random and unguessable; the job's URL is /jobs/{id}")
    status: JobStatusName
    created_at: datetime


class JobProgress(BaseModel):
    elapsed_ms: float = Field(description="since the current attempt started")
    best_objective: float | None = Field(
        None, description="objective of the best plan so far (none before the first)"
    )
    best_makespan: float | None = Field(None, description="its longest route duration")
    improvements: int = Field(0, description="new best plans the search found so far")


class JobSummary(BaseModel):
    id: str
    status: JobStatusName
    created_at: datetime
    started_at: datetime | None = Field(None, description="of the current (last) attempt")
    finished_at: datetime | None = None
    attempts: int = Field(description="runs started: more than 1 after a server crashed")
    progress: JobProgress


class Job(JobSummary):
    result: AllocateResponse | None = Field(
        None,
        description=(
            "exactly the /allocate answer; when cancelled while running, the best plan found "
            "until then"
        ),
    )
    error: ProblemDetails | None = Field(
        None, description="why it failed: the problem+json /allocate would have answered"
    )


class JobPage(BaseModel):
    jobs: list[JobSummary] = Field(description="newest first, without results")
    next_cursor: str | None = Field(
        None, description="pass as `cursor` for the next page; none on the last"
    )
