"""``JobStore``: every state change of a job is one transaction in a real database.

Two implementations share the SQL here (``SqlJobStore``) and differ in connections, locking
and column types: ``SqliteJobStore`` (one file, one server or several processes of one
machine) and ``PostgresJobStore`` (several replicas). A job is claimed by one runner at a time
under a lease that its heartbeat renews; a runner that dies stops renewing it, and once the
lease has expired any runner may claim the job again (``attempts`` + 1). A job whose lease
expired ``max_attempts`` times (it killed its worker each time) is failed with ``job_crashed``
instead of being run again.
"""

from __future__ import annotations

import base64
import json
from collections.abc import Sequence
from contextlib import AbstractContextManager
from typing import Any, Protocol

from .model import (
    FINISHED,
    Heartbeat,
    IdempotencyConflictError,
    Job,
    JobStatus,
    NewJob,
    Progress,
    QueueFullError,
    new_job_id,
)

#: The problem+json body of a job that killed its worker ``max_attempts`` times.
CRASHED_ERROR = {
    "type": "about:blank",
    "title": "Internal Server Error",
    "status": 500,
    "code": "job_crashed",
}

_COLUMNS = (
    "id, status, created_at, started_at, finished_at, expires_at, attempts, cancel_requested, "
    "progress, request, result, error, request_hash, owner"
)


def first_schema(time_type: str) -> str:
    """Schema version 1 of both SQL stores: the same table and indexes, with the database's
    own type for timestamps (seconds since the epoch as floats)."""
    return _FIRST_SCHEMA.format(time=time_type)


_FIRST_SCHEMA = """
    CREATE TABLE gnpn_jobs (
        id TEXT PRIMARY KEY,
        status TEXT NOT NULL,
        created_at {time} NOT NULL,
        started_at {time},
        finished_at {time},
        expires_at {time},
        attempts INTEGER NOT NULL DEFAULT 0,
        cancel_requested INTEGER NOT NULL DEFAULT 0,
        owner TEXT,
        lease_expires_at {time},
        progress TEXT,
        request TEXT,
        request_hash TEXT NOT NULL,
        idempotency_key TEXT UNIQUE,
        result TEXT,
        error TEXT
    );
    CREATE INDEX gnpn_jobs_by_status ON gnpn_jobs (status, created_at);
    CREATE INDEX gnpn_jobs_by_creation ON gnpn_jobs (created_at, id);
    CREATE INDEX gnpn_jobs_by_expiry ON gnpn_jobs (expires_at);
    """


class JobStore(Protocol):
    """Each method is atomic: it happens whole or not at all (``StoreUnavailableError``)."""

    def migrate(self) -> None: ...

    def ping(self) -> None: ...

    def submit(self, job: NewJob, now: float, max_queued: int) -> tuple[Job, bool]: ...

    def get(self, job_id: str) -> Job | None: ...

    def list(
        self, status: JobStatus | None, limit: int, cursor: str | None
    ) -> tuple[list[Job], str | None]: ...

    def cancel(self, job_id: str, now: float, ttl_s: float) -> Job | None: ...

    def claim(
        self, owner: str, now: float, lease_s: float, max_attempts: int, ttl_s: float
    ) -> Job | None: ...

    def heartbeat(
        self, job_id: str, owner: str, now: float, lease_s: float, progress: Progress
    ) -> Heartbeat: ...

    def finish(
        self,
        job_id: str,
        owner: str,
        status: JobStatus,
        now: float,
        ttl_s: float,
        progress: Progress,
        result: str | None,
        error: str | None,
    ) -> bool: ...

    def release(self, job_id: str, owner: str) -> None: ...

    def counts(self) -> dict[JobStatus, int]: ...

    def purge(self, now: float, keep_tombstones_s: float) -> int: ...

    def close(self) -> None: ...


class Cursor(Protocol):
    def execute(self, sql: str, params: Sequence[Any] = ...) -> Any: ...

    def fetchone(self) -> Any: ...

    def fetchall(self) -> Any: ...


def encode_cursor(created_at: float, job_id: str) -> str:
    raw = json.dumps([created_at, job_id]).encode()
    return base64.urlsafe_b64encode(raw).decode().rstrip("=")


def decode_cursor(cursor: str) -> tuple[float, str]:
    """The position after which a page starts; ``ValueError`` for one we did not make."""
    try:
        padded = cursor + "=" * (-len(cursor) % 4)
        created_at, job_id = json.loads(base64.urlsafe_b64decode(padded.encode()))
        return float(created_at), str(job_id)
    except Exception as exc:
        raise ValueError(f"not a cursor of this service: {cursor!r}") from exc


class SqlJobStore:
    """The SQL both stores run; a subclass supplies ``_transaction`` (a cursor inside one
    transaction that takes the write lock when ``write``), the placeholder style, and the
    row-lock clause of the claim."""

    placeholder = "?"
    claim_lock = ""  # PostgreSQL: FOR UPDATE SKIP LOCKED

    def _transaction(self, write: bool) -> AbstractContextManager[Cursor]:
        raise NotImplementedError

    def _lock_submissions(self, cursor: Cursor) -> None:
        """Serialize submissions (the queue bound and the idempotency check)."""

    def _sql(self, sql: str) -> str:
        return sql if self.placeholder == "?" else sql.replace("?", self.placeholder)

    def _run(self, cursor: Cursor, sql: str, *params: Any) -> Any:
        return cursor.execute(self._sql(sql), params)

    @staticmethod
    def _job(row: Sequence[Any]) -> Job:
        return Job(
            id=row[0],
            status=JobStatus(row[1]),
            created_at=row[2],
            started_at=row[3],
            finished_at=row[4],
            expires_at=row[5],
            attempts=row[6],
            cancel_requested=bool(row[7]),
            progress=Progress.from_json(row[8]),
            request=row[9],
            result=row[10],
            error=row[11],
            request_hash=row[12],
            owner=row[13],
        )

    def _select(self, cursor: Cursor, job_id: str) -> Job | None:
        self._run(cursor, f"SELECT {_COLUMNS} FROM gnpn_jobs WHERE id = ?", job_id)
        row = cursor.fetchone()
        return None if row is None else self._job(row)

    # -- the API's operations -------------------------------------------------------------

    def submit(self, job: NewJob, now: float, max_queued: int) -> tuple[Job, bool]:
        """The stored job and True, or the job stored earlier under the same idempotency key
        and False; ``QueueFullError`` at ``max_queued`` queued jobs."""
        with self._transaction(write=True) as cursor:
            self._lock_submissions(cursor)
            if job.idempotency_key is not None:
                self._run(
                    cursor,
                    f"SELECT {_COLUMNS} FROM gnpn_jobs WHERE idempotency_key = ?",
                    job.idempotency_key,
                )
                row = cursor.fetchone()
                if row is not None:
                    existing = self._job(row)
                    if existing.request_hash != job.request_hash:
                        raise IdempotencyConflictError(existing.id)
                    return existing, False
            self._run(cursor, "SELECT COUNT(*) FROM gnpn_jobs WHERE status = 'queued'")
            queued = int(cursor.fetchone()[0])
            if queued >= max_queued:
                raise QueueFullError(queued, max_queued)
            job_id = new_job_id()
            self._run(
                cursor,
                "INSERT INTO gnpn_jobs (id, status, created_at, attempts, cancel_requested, "
                "request, request_hash, idempotency_key) VALUES (?, 'queued', ?, 0, 0, ?, ?, ?)",
                job_id,
                now,
                job.request,
                job.request_hash,
                job.idempotency_key,
            )
            stored = self._select(cursor, job_id)
        assert stored is not None
        return stored, True

    def get(self, job_id: str) -> Job | None:
        with self._transaction(write=False) as cursor:
            return self._select(cursor, job_id)

    def list(
        self, status: JobStatus | None, limit: int, cursor: str | None
    ) -> tuple[list[Job], str | None]:
        """Newest first; without request and result (a page stays small)."""
        where: list[str] = []
        params: list[Any] = []
        if status is not None:
            where.append("status = ?")
            params.append(status.value)
        if cursor is not None:
            created_at, job_id = decode_cursor(cursor)
            where.append("(created_at < ? OR (created_at = ? AND id < ?))")
            params += [created_at, created_at, job_id]
        clause = f"WHERE {' AND '.join(where)}" if where else ""
        light = _COLUMNS.replace("request, result, error", "NULL, NULL, NULL")
        with self._transaction(write=False) as db:
            self._run(
                db,
                f"SELECT {light} FROM gnpn_jobs {clause} ORDER BY created_at DESC, id DESC LIMIT ?",
                *params,
                limit + 1,
            )
            jobs = [self._job(row) for row in db.fetchall()]
        more = len(jobs) > limit
        jobs = jobs[:limit]
        return jobs, encode_cursor(jobs[-1].created_at, jobs[-1].id) if more else None

    def cancel(self, job_id: str, now: float, ttl_s: float) -> Job | None:
        """A queued job is cancelled now; a running one is asked to stop (its runner sees it
        at its next heartbeat); a finished one stays as it is."""
        with self._transaction(write=True) as cursor:
            self._run(
                cursor,
                "UPDATE gnpn_jobs SET status = 'cancelled', finished_at = ?, expires_at = ?, "
                "cancel_requested = 1 WHERE id = ? AND status = 'queued'",
                now,
                now + ttl_s,
                job_id,
            )
            self._run(
                cursor,
                "UPDATE gnpn_jobs SET cancel_requested = 1 WHERE id = ? AND status = 'running'",
                job_id,
            )
            return self._select(cursor, job_id)

    # -- the runner's operations ----------------------------------------------------------

    def claim(
        self, owner: str, now: float, lease_s: float, max_attempts: int, ttl_s: float
    ) -> Job | None:
        """The oldest queued job, or a running one whose lease expired, now running under
        ``owner``'s lease; None when there is none. Expired jobs that used up their attempts
        are failed with ``job_crashed`` on the way, and cancelled ones that lost their
        runner are cancelled."""
        while True:
            with self._transaction(write=True) as cursor:
                self._run(
                    cursor,
                    "SELECT id, status, attempts, cancel_requested FROM gnpn_jobs "
                    "WHERE status = 'queued' OR (status = 'running' AND lease_expires_at < ?) "
                    f"ORDER BY created_at, id LIMIT 1 {self.claim_lock}",
                    now,
                )
                row = cursor.fetchone()
                if row is None:
                    return None
                job_id, status, attempts, cancel_requested = row
                orphaned = status == JobStatus.RUNNING.value
                if orphaned and (cancel_requested or attempts >= max_attempts):
                    error = None
                    final = JobStatus.CANCELLED
                    if not cancel_requested:
                        final = JobStatus.FAILED
                        error = json.dumps(
                            {
                                **CRASHED_ERROR,
                                "detail": f"the job ended its worker process {attempts} times; "
                                "it is not run again",
                            }
                        )
                    self._run(
                        cursor,
                        "UPDATE gnpn_jobs SET status = ?, finished_at = ?, expires_at = ?, "
                        "owner = NULL, lease_expires_at = NULL, error = ? WHERE id = ?",
                        final.value,
                        now,
                        now + ttl_s,
                        error,
                        job_id,
                    )
                    continue
                self._run(
                    cursor,
                    "UPDATE gnpn_jobs SET status = 'running', owner = ?, lease_expires_at = ?, "
                    "attempts = attempts + 1, started_at = ?, progress = NULL WHERE id = ?",
                    owner,
                    now + lease_s,
                    now,
                    job_id,
                )
                return self._select(cursor, job_id)

    def heartbeat(
        self, job_id: str, owner: str, now: float, lease_s: float, progress: Progress
    ) -> Heartbeat:
        with self._transaction(write=True) as cursor:
            self._run(
                cursor,
                "UPDATE gnpn_jobs SET lease_expires_at = ?, progress = ? "
                "WHERE id = ? AND owner = ? AND status = 'running'",
                now + lease_s,
                progress.to_json(),
                job_id,
                owner,
            )
            job = self._select(cursor, job_id)
        owned = job is not None and job.owner == owner and job.status is JobStatus.RUNNING
        return Heartbeat(still_owned=owned, cancel_requested=bool(job and job.cancel_requested))

    def finish(
        self,
        job_id: str,
        owner: str,
        status: JobStatus,
        now: float,
        ttl_s: float,
        progress: Progress,
        result: str | None,
        error: str | None,
    ) -> bool:
        """Record the outcome if ``owner`` still holds the job; False if it lost it."""
        assert status in FINISHED
        with self._transaction(write=True) as cursor:
            self._run(
                cursor,
                "UPDATE gnpn_jobs SET status = ?, finished_at = ?, expires_at = ?, progress = ?, "
                "result = ?, error = ?, owner = NULL, lease_expires_at = NULL "
                "WHERE id = ? AND owner = ? AND status = 'running'",
                status.value,
                now,
                now + ttl_s,
                progress.to_json(),
                result,
                error,
                job_id,
                owner,
            )
            job = self._select(cursor, job_id)
        return job is not None and job.status is status and job.finished_at == now

    def release(self, job_id: str, owner: str) -> None:
        """Back to the queue, this attempt not counted (a graceful stop, not a crash)."""
        with self._transaction(write=True) as cursor:
            self._run(
                cursor,
                "UPDATE gnpn_jobs SET status = 'queued', owner = NULL, lease_expires_at = NULL, "
                "attempts = attempts - 1, progress = NULL WHERE id = ? AND owner = ? "
                "AND status = 'running'",
                job_id,
                owner,
            )

    def counts(self) -> dict[JobStatus, int]:
        with self._transaction(write=False) as cursor:
            self._run(
                cursor,
                "SELECT status, COUNT(*) FROM gnpn_jobs WHERE request IS NOT NULL GROUP BY status",
            )
            found = {JobStatus(status): int(count) for status, count in cursor.fetchall()}
        return {status: found.get(status, 0) for status in JobStatus}

    def purge(self, now: float, keep_tombstones_s: float) -> int:
        """Drop the bodies of expired jobs (a tombstone stays, so a GET says ``job_expired``
        rather than ``job_not_found``) and tombstones older than ``keep_tombstones_s``."""
        with self._transaction(write=True) as cursor:
            self._run(
                cursor,
                "UPDATE gnpn_jobs SET request = NULL, result = NULL, error = NULL, "
                "progress = NULL WHERE expires_at <= ? AND request IS NOT NULL",
                now,
            )
            purged: int = cursor.rowcount if hasattr(cursor, "rowcount") else 0
            self._run(
                cursor, "DELETE FROM gnpn_jobs WHERE expires_at <= ?", now - keep_tombstones_s
            )
        return purged


def open_store(url: str) -> JobStore:
    """``sqlite:///path/to/file`` (an absolute path: ``sqlite:///var/lib/gnpn/jobs.sqlite3`` and
    ``sqlite:////var/lib/gnpn/jobs.sqlite3`` name the same file) or
    ``postgresql://user:password@host:port/db``."""
    if url.startswith("sqlite:///"):
        from .sqlite_store import SqliteJobStore

        return SqliteJobStore("/" + url.removeprefix("sqlite:///").lstrip("/"))
    if url.startswith(("postgresql://", "postgres://")):
        from .postgres_store import PostgresJobStore

        return PostgresJobStore(url)
    raise ValueError(f"GNPN_JOB_STORE must be sqlite:///<path> or postgresql://..., got {url!r}")
