"""The job runner: a few threads in the server process that claim jobs and solve them.

* ``workers`` threads each claim the oldest queued job (or one whose runner died: its lease
  expired) and run it through the executor the HTTP layer gives (the same solve path as
  /allocate). A submission on this replica wakes them at once; otherwise they poll.
* One heartbeat thread renews the lease of every job this process runs, writes its progress
  (every ``heartbeat_s``), and reads back whether a cancel was asked for on any replica: a
  cancel reaches the search within ``heartbeat_s`` plus one search step, and the search stops
  with its best plan, which becomes the result (status ``cancelled``). It also purges expired
  jobs and reports the store's counts for the metrics.
* After a crash (``kill -9``, a lost node) the lease is not renewed; once it expired any
  runner claims the job again and *reruns* it from its request (``attempts`` + 1): a rerun
  with ``max_iterations`` gives the same answer, which a resumed search would not. A job that
  killed its worker ``max_attempts`` times is failed with ``job_crashed`` (``store.claim``).
* A graceful stop (SIGTERM) stops the searches and puts their jobs back in the queue, this
  attempt not counted, so another replica (or the next start) runs them at once.
"""

from __future__ import annotations

import json
import logging
import os
import secrets
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from ..search.progress import SearchControl
from .model import Job, JobStatus, Progress, StoreUnavailableError
from .store import JobStore

logger = logging.getLogger("gnpn.jobs")

#: A finish that the store refused (unreachable) is retried this often until the lease ends.
FINISH_RETRY_S = 0.5


@dataclass(frozen=True)
class RunnerConfig:
    workers: int = 1  # jobs solved at once by this process
    lease_s: float = 15.0  # a runner that misses its heartbeats this long loses its jobs
    heartbeat_s: float = 0.5  # lease renewal, progress write and cancel check
    poll_s: float = 1.0  # idle workers look for jobs (of other replicas) this often
    ttl_s: float = 86_400.0  # finished jobs are kept this long
    max_attempts: int = 2  # attempts that may end in a crash before the job fails
    purge_every_s: float = 5.0  # expired jobs purged, counts for the metrics refreshed

    def __post_init__(self) -> None:
        if self.workers < 0:
            raise ValueError(f"job workers must be >= 0, got {self.workers}")
        if not 0 < self.heartbeat_s <= self.lease_s / 3:
            raise ValueError(
                f"the heartbeat ({self.heartbeat_s} s) must be positive and at most a third of "
                f"the lease ({self.lease_s} s), or a busy moment loses the lease"
            )
        if self.poll_s <= 0 or self.ttl_s <= 0 or self.purge_every_s <= 0:
            raise ValueError("poll_s, ttl_s and purge_every_s must be positive")
        if self.max_attempts < 1:
            raise ValueError(f"max_attempts must be >= 1, got {self.max_attempts}")


@dataclass(frozen=True)
class Outcome:
    """What solving one job gave: an /allocate answer, or the problem+json it failed with."""

    status: JobStatus  # SUCCEEDED or FAILED
    result: str | None = None
    error: str | None = None
    objective: float | None = None  # of the result
    makespan: float | None = None


#: Solves one job; a stop asked of the control ends its search early with the best plan so far.
JobExecutor = Callable[[Job, SearchControl], Outcome]


@dataclass
class _Running:
    job: Job
    control: SearchControl
    began: float = field(default_factory=time.monotonic)
    stop_reason: str | None = None  # cancel | lost | shutdown

    def stop(self, reason: str) -> None:
        if self.stop_reason is None:
            self.stop_reason = reason
        self.control.request_stop()

    def progress(self) -> Progress:
        latest = self.control.latest
        elapsed_ms = (time.monotonic() - self.began) * 1e3
        if latest is None:
            return Progress(elapsed_ms=round(elapsed_ms, 1))
        return Progress(
            elapsed_ms=round(elapsed_ms, 1),
            best_objective=latest.best_objective,
            best_makespan=latest.best_makespan,
            improvements=latest.improvements,
        )


def _internal_error(detail: str) -> str:
    return json.dumps(
        {
            "type": "about:blank",
            "title": "Internal Server Error",
            "status": 500,
            "detail": detail,
            "code": "internal_error",
        }
    )


class JobRunner:
    def __init__(
        self,
        store: JobStore,
        execute: JobExecutor,
        config: RunnerConfig,
        *,
        on_finished: Callable[[JobStatus, float], None] | None = None,
        on_counts: Callable[[dict[JobStatus, int]], None] | None = None,
    ) -> None:
        self.store = store
        self.config = config
        self.owner = f"{socket.gethostname()}:{os.getpid()}:{secrets.token_hex(4)}"
        self._execute = execute
        self._on_finished = on_finished
        self._on_counts = on_counts
        self._lock = threading.Lock()
        self._running: dict[str, _Running] = {}
        self._stopping = threading.Event()
        self._wake = threading.Event()
        self._threads: list[threading.Thread] = []

    def start(self) -> None:
        for index in range(self.config.workers):
            self._threads.append(
                threading.Thread(target=self._work, name=f"gnpn-job-{index}", daemon=True)
            )
        self._threads.append(
            threading.Thread(target=self._heartbeat, name="gnpn-job-heartbeat", daemon=True)
        )
        for thread in self._threads:
            thread.start()

    def wake(self) -> None:
        """A job was submitted here: an idle worker claims it now rather than at its poll."""
        self._wake.set()

    def stop(self, timeout_s: float = 30.0) -> None:
        self._stopping.set()
        self._wake.set()
        with self._lock:
            for running in self._running.values():
                running.stop("shutdown")
        deadline = time.monotonic() + timeout_s
        for thread in self._threads:
            thread.join(max(0.0, deadline - time.monotonic()))
        self._threads.clear()

    @property
    def running_ids(self) -> list[str]:
        with self._lock:
            return list(self._running)

    # -- workers ----------------------------------------------------------------------------

    def _work(self) -> None:
        config = self.config
        while not self._stopping.is_set():
            self._wake.clear()
            try:
                job = self.store.claim(
                    self.owner, time.time(), config.lease_s, config.max_attempts, config.ttl_s
                )
            except StoreUnavailableError as exc:
                logger.warning("cannot claim jobs: %s", exc)
                job = None
            except Exception:
                logger.exception("claiming a job failed")
                job = None
            if job is None:
                self._wake.wait(config.poll_s)
                continue
            self._run(job)

    def _run(self, job: Job) -> None:
        running = _Running(job, SearchControl())
        with self._lock:
            self._running[job.id] = running
            if self._stopping.is_set():
                running.stop("shutdown")
        logger.info("job started", extra={"fields": {"job_id": job.id, "attempt": job.attempts}})
        try:
            outcome = self._execute(job, running.control)
        except Exception as exc:  # the executor maps solver errors; anything else is ours
            logger.exception("job failed unexpectedly", extra={"fields": {"job_id": job.id}})
            outcome = Outcome(JobStatus.FAILED, error=_internal_error(type(exc).__name__))
        finally:
            with self._lock:
                self._running.pop(job.id, None)
        progress = running.progress()
        seconds = progress.elapsed_ms / 1e3
        if running.stop_reason == "shutdown":
            self._quietly(self.store.release, job.id, self.owner)
            return
        if running.stop_reason == "lost":
            logger.warning(
                "job lost its lease; another runner has it", extra={"fields": {"job_id": job.id}}
            )
            return
        status = outcome.status
        if running.stop_reason == "cancel" and status is JobStatus.SUCCEEDED:
            status = JobStatus.CANCELLED
        if outcome.objective is not None:
            progress = Progress(
                elapsed_ms=progress.elapsed_ms,
                best_objective=outcome.objective,
                best_makespan=outcome.makespan,
                improvements=progress.improvements,
            )
        self._record(job, status, progress, outcome)
        if self._on_finished is not None:
            self._on_finished(status, seconds)
        logger.info(
            "job finished",
            extra={"fields": {"job_id": job.id, "status": status.value, "seconds": seconds}},
        )

    def _record(self, job: Job, status: JobStatus, progress: Progress, outcome: Outcome) -> None:
        """Store the outcome, retrying while the store is away and the lease lasts."""
        give_up = time.monotonic() + self.config.lease_s
        while True:
            try:
                self.store.finish(
                    job.id,
                    self.owner,
                    status,
                    time.time(),
                    self.config.ttl_s,
                    progress,
                    outcome.result,
                    outcome.error,
                )
                return
            except StoreUnavailableError as exc:
                if time.monotonic() > give_up or self._stopping.is_set():
                    logger.error(
                        "job outcome not stored; the job will run again: %s",
                        exc,
                        extra={"fields": {"job_id": job.id}},
                    )
                    return
                time.sleep(FINISH_RETRY_S)

    def _quietly(self, operation: Callable[..., object], *args: object) -> None:
        try:
            operation(*args)
        except StoreUnavailableError as exc:
            logger.warning("job store unavailable: %s", exc)

    # -- heartbeat ----------------------------------------------------------------------------

    def _heartbeat(self) -> None:
        config = self.config
        next_purge = time.monotonic()
        while not self._stopping.wait(config.heartbeat_s):
            with self._lock:
                running = list(self._running.values())
            for entry in running:
                try:
                    beat = self.store.heartbeat(
                        entry.job.id, self.owner, time.time(), config.lease_s, entry.progress()
                    )
                except StoreUnavailableError as exc:
                    logger.warning("heartbeat failed: %s", exc)
                    continue
                if not beat.still_owned:
                    entry.stop("lost")
                elif beat.cancel_requested:
                    entry.stop("cancel")
            if time.monotonic() >= next_purge:
                next_purge = time.monotonic() + config.purge_every_s
                self._housekeeping()

    def _housekeeping(self) -> None:
        try:
            self.store.purge(time.time(), keep_tombstones_s=self.config.ttl_s)
            counts = self.store.counts()
        except StoreUnavailableError as exc:
            logger.warning("job store unavailable: %s", exc)
            return
        if self._on_counts is not None:
            self._on_counts(counts)
