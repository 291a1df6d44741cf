"""Jobs in the HTTP layer: the store opened and migrated at start-up, submissions checked like
/allocate, and the runner's executor, which solves a job through ``SolveService`` (the very
pipeline of /allocate, so a job's ``result`` is exactly an /allocate answer)."""

from __future__ import annotations

import asyncio
import hashlib
import json
import logging
import time
from dataclasses import replace

from ..core.errors import GnpnError, InfeasibleError
from ..jobs.model import Job, JobStatus, NewJob, StoreUnavailableError
from ..jobs.runner import JobRunner, Outcome, RunnerConfig
from ..jobs.store import JobStore, open_store
from ..search.progress import SearchControl
from .errors import ApiError, error_document, from_core_error, infeasible
from .mapping import check_limits, served_items, to_problem, unassigned_tasks
from .metrics import ApiMetrics
from .request_body import parse_allocate_request
from .schemas import AllocateRequest
from .settings import ApiSettings
from .solve_service import SolveService

logger = logging.getLogger("gnpn.api")


def canonical_request(body: AllocateRequest) -> tuple[str, str]:
    """The stored form of a validated request and its hash ("the same body")."""
    text = body.model_dump_json(exclude_unset=True)
    return text, hashlib.sha256(text.encode()).hexdigest()


class JobService:
    def __init__(
        self, settings: ApiSettings, solve_service: SolveService, metrics: ApiMetrics
    ) -> None:
        self.settings = settings
        # A job's time limit is capped by max_job_time_limit_ms, every other limit as /allocate.
        self.limits = replace(
            solve_service.limits, max_time_limit_ms=settings.max_job_time_limit_ms
        )
        self._solve_service = solve_service
        self._metrics = metrics
        self._store: JobStore = open_store(settings.job_store_url)  # connects on first use
        self._migrated = False
        self.config = RunnerConfig(
            workers=settings.job_workers,
            lease_s=settings.job_lease_s,
            heartbeat_s=settings.job_heartbeat_s,
            poll_s=settings.job_poll_s,
            ttl_s=settings.job_ttl_s,
        )
        self.runner: JobRunner | None = None

    # -- lifecycle ---------------------------------------------------------------------------

    async def start(self) -> None:
        """Migrate the store (a failure leaves the service up, not ready, and retried) and
        start the runner once the model is loaded (without it no job could run)."""
        try:
            await asyncio.to_thread(self.store)
        except StoreUnavailableError as exc:
            logger.error("job store unavailable at start-up: %s", exc)
        if self._solve_service.model is None:
            logger.error("no model: jobs are accepted but not run")
            return
        self.runner = JobRunner(
            self._store,
            self._execute,
            self.config,
            on_finished=self._observe_finished,
            on_counts=self._observe_counts,
        )
        self.runner.start()

    async def stop(self) -> None:
        if self.runner is not None:
            await asyncio.to_thread(self.runner.stop)
        self._store.close()

    def store(self) -> JobStore:
        """The store, migrated (at the first call that reaches it)."""
        if not self._migrated:
            self._store.migrate()
            self._migrated = True
        return self._store

    def readiness(self) -> str | None:
        try:
            self.store().ping()
        except StoreUnavailableError as exc:
            return f"job store unavailable: {exc}"
        return None

    # -- operations (blocking: the routes run them on worker threads) ------------------------

    def submit(self, canonical: tuple[str, str], idempotency_key: str | None) -> tuple[Job, bool]:
        """``canonical``: the request's ``canonical_request``, taken before ``to_problem``
        (which releases a matrix request's lists)."""
        text, digest = canonical
        job, created = self.store().submit(
            NewJob(text, digest, idempotency_key), time.time(), self.settings.max_queued_jobs
        )
        if created and self.runner is not None:
            self.runner.wake()
        return job, created

    def cancel(self, job_id: str, wait_s: float) -> Job | None:
        """Cancel, then wait up to ``wait_s`` for a running job to stop (its runner may be
        another replica: the request reaches it through the store)."""
        store = self.store()
        job = store.cancel(job_id, time.time(), self.settings.job_ttl_s)
        deadline = time.monotonic() + wait_s
        while job is not None and job.status is JobStatus.RUNNING and time.monotonic() < deadline:
            time.sleep(0.05)
            job = store.get(job_id)
        return job

    # -- the runner's executor ---------------------------------------------------------------

    def _execute(self, job: Job, control: SearchControl) -> Outcome:
        assert job.request is not None  # only finished jobs lose their request
        try:
            body = parse_allocate_request(job.request.encode())
            check_limits(body, self.limits)
            problem = to_problem(body)
            try:
                outcome = self._solve_service.solve_job(problem, body, control)
            except InfeasibleError as exc:
                raise infeasible(
                    served_items(body), unassigned_tasks(body, exc.unassigned)
                ) from exc
        except ApiError as error:
            return Outcome(JobStatus.FAILED, error=json.dumps(error_document(error)))
        except GnpnError as exc:
            mapped = from_core_error(exc)
            if mapped.status >= 500:
                logger.error("job solve failed: %s", exc, exc_info=exc)
            return Outcome(JobStatus.FAILED, error=json.dumps(error_document(mapped)))
        summary = json.loads(outcome.body)["summary"]
        return Outcome(
            JobStatus.SUCCEEDED,
            result=outcome.body.decode(),
            objective=float(summary["objective"]),
            makespan=float(summary["makespan"]),
        )

    def _observe_finished(self, status: JobStatus, seconds: float) -> None:
        self._metrics.job_run_seconds.labels(status.value).observe(seconds)

    def _observe_counts(self, counts: dict[JobStatus, int]) -> None:
        for status, count in counts.items():
            self._metrics.jobs.labels(status.value).set(count)
        self._metrics.job_queue_length.set(counts.get(JobStatus.QUEUED, 0))
