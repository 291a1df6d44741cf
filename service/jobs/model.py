"""What a job is: its states, its progress and the store's errors (no I/O here)."""

from __future__ import annotations

import json
import secrets
from dataclasses import asdict, dataclass
from enum import StrEnum
from typing import Any


class JobStatus(StrEnum):
    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"


#: States a job never leaves.
FINISHED = frozenset({JobStatus.SUCCEEDED, JobStatus.FAILED, JobStatus.CANCELLED})

#: Bytes of randomness in a job id (``secrets.token_urlsafe``): ids are unguessable, never
#: sequential, so knowing one job's id tells nothing about another's.
ID_BYTES = 18


def new_job_id() -> str:
    return secrets.token_urlsafe(ID_BYTES)


class StoreUnavailableError(Exception):
    """The store could not be reached or failed mid-operation; the operation left nothing
    half written (each one is a single transaction)."""


class QueueFullError(Exception):
    def __init__(self, queued: int, limit: int) -> None:
        super().__init__(f"{queued} jobs are queued (limit {limit})")
        self.queued = queued
        self.limit = limit


class IdempotencyConflictError(Exception):
    def __init__(self, job_id: str) -> None:
        super().__init__(f"the Idempotency-Key was used for job {job_id} with another body")
        self.job_id = job_id


@dataclass(frozen=True)
class Progress:
    elapsed_ms: float = 0.0  # since the job's current attempt started
    best_objective: float | None = None  # None until a first plan exists
    best_makespan: float | None = None
    improvements: int = 0

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str | None) -> Progress:
        if not text:
            return cls()
        values: dict[str, Any] = json.loads(text)
        return cls(**values)


@dataclass(frozen=True)
class NewJob:
    request: str  # the validated /allocate body, canonical JSON
    request_hash: str  # sha256 of ``request``: "the same body" for the Idempotency-Key
    idempotency_key: str | None = None


@dataclass(frozen=True)
class Job:
    id: str
    status: JobStatus
    created_at: float  # Unix seconds
    started_at: float | None
    finished_at: float | None
    expires_at: float | None  # set when it finishes: finished_at + the TTL
    attempts: int
    cancel_requested: bool
    progress: Progress
    request: str | None  # None once expired
    result: str | None  # an /allocate answer (JSON text)
    error: str | None  # a problem+json body (JSON text)
    request_hash: str = ""
    owner: str | None = None

    @property
    def finished(self) -> bool:
        return self.status in FINISHED

    def expired(self, now: float) -> bool:
        return self.expires_at is not None and self.expires_at <= now


@dataclass(frozen=True)
class Heartbeat:
    """The store's answer to a running job's heartbeat."""

    still_owned: bool  # False: the lease was lost (another replica runs it, or it finished)
    cancel_requested: bool
