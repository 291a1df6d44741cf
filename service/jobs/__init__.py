"""Durable asynchronous jobs: a store (SQLite or PostgreSQL) and a runner that claims them.

Standard library, numpy and the database drivers only: the HTTP layer (``service.api``) hands
the runner a function that solves one job, so the solve pipeline lives in one place.
"""

from .model import (
    FINISHED,
    Job,
    JobStatus,
    NewJob,
    Progress,
    StoreUnavailableError,
)
from .store import JobStore, open_store

__all__ = [
    "FINISHED",
    "Job",
    "JobStatus",
    "JobStore",
    "NewJob",
    "Progress",
    "StoreUnavailableError",
    "open_store",
]
