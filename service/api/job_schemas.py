"""The job endpoints' response bodies (the request body is /allocate's own)."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import BaseModel, Field

from .schemas import AllocateResponse, ProblemDetails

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
