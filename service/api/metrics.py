"""Prometheus metrics: HTTP requests, per-stage solve times, problem sizes, the solve queue.

Each app has its own registry (tests build many apps in one process). With several uvicorn
workers, ``gnpn serve`` points ``PROMETHEUS_MULTIPROC_DIR`` at a shared directory before the
workers start; prometheus-client then keeps every value in a per-process file there and a
scrape of any worker aggregates all of them (``MultiProcessCollector``).
"""

from __future__ import annotations

import os

from prometheus_client import (
    CONTENT_TYPE_LATEST,
    CollectorRegistry,
    Counter,
    Gauge,
    Histogram,
    generate_latest,
)
from prometheus_client.multiprocess import MultiProcessCollector, mark_process_dead

MULTIPROCESS_ENV = "PROMETHEUS_MULTIPROC_DIR"

_LATENCY_BUCKETS = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60)
_SIZE_BUCKETS = (0, 1, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000)
_JOB_BUCKETS = (0.1, 0.5, 1, 2.5, 5, 10, 30, 60, 120, 300, 600, 1200)
STAGES = ("inference", "routing", "search", "total", "queue")


def multiprocess_mode() -> bool:
    return bool(os.environ.get(MULTIPROCESS_ENV))


class ApiMetrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        registry = self.registry
        self.requests = Counter(
            "gnpn_http_requests",
            "HTTP requests by route template, method and status",
            ["method", "route", "status"],
            registry=registry,
        )
        self.request_seconds = Histogram(
            "gnpn_http_request_duration_seconds",
            "HTTP request latency, from the first byte read to the last byte written",
            ["method", "route"],
            buckets=_LATENCY_BUCKETS,
            registry=registry,
        )
        self.errors = Counter(
            "gnpn_errors", "Error responses by stable error code", ["code"], registry=registry
        )
        self.search_routing_failures = Counter(
            "gnpn_search_routing_failures",
            "Tour-solver failures inside the search; the request still got its best valid answer",
            registry=registry,
        )
        self.search_helper_answers = Counter(
            "gnpn_search_helper_answers",
            "Answers of helper searches on idle cores, by whether the request kept it",
            ["kept"],
            registry=registry,
        )
        self.stage_seconds = Histogram(
            "gnpn_solve_stage_seconds",
            "Solve time per stage (inference, routing, search, total) and time queued",
            ["stage"],
            buckets=_LATENCY_BUCKETS,
            registry=registry,
        )
        self.problem_tasks = Histogram(
            "gnpn_problem_tasks",
            "Tasks per solved request",
            buckets=_SIZE_BUCKETS,
            registry=registry,
        )
        self.problem_robots = Histogram(
            "gnpn_problem_robots",
            "Robots per solved request",
            buckets=_SIZE_BUCKETS,
            registry=registry,
        )
        self.solves_in_progress = Gauge(
            "gnpn_solves_admitted",
            "Solves running or waiting for a free solver",
            registry=registry,
            multiprocess_mode="livesum",
        )
        self.model_info = Gauge(
            "gnpn_model_info",
            "The served checkpoint (value 1)",
            ["name", "version", "sha256"],
            registry=registry,
            multiprocess_mode="max",
        )
        self.ready = Gauge(
            "gnpn_ready",
            "1 when the model is loaded and the readiness probe passed",
            registry=registry,
            multiprocess_mode="min",
        )

        self.jobs = Gauge(
            "gnpn_jobs",
            "Jobs in the store by status (refreshed every few seconds)",
            ["status"],
            registry=registry,
            multiprocess_mode="max",
        )
        self.job_queue_length = Gauge(
            "gnpn_job_queue_length",
            "Jobs waiting for a runner",
            registry=registry,
            multiprocess_mode="max",
        )
        self.job_run_seconds = Histogram(
            "gnpn_job_run_seconds",
            "Run time of the jobs this process ran, by how they ended",
            ["status"],
            buckets=_JOB_BUCKETS,
            registry=registry,
        )

    def observe_request(self, method: str, route: str, status: int, seconds: float) -> None:
        self.requests.labels(method, route, str(status)).inc()
        self.request_seconds.labels(method, route).observe(seconds)

    def observe_solve(self, timings_ms: dict[str, float], num_tasks: int, num_robots: int) -> None:
        for stage in STAGES:
            key = f"{stage}_ms"
            if key in timings_ms:
                self.stage_seconds.labels(stage).observe(timings_ms[key] / 1e3)
        self.problem_tasks.observe(num_tasks)
        self.problem_robots.observe(num_robots)

    def close(self) -> None:
        if multiprocess_mode():
            # Drops this worker's live gauges (solves in progress) from the aggregate.
            # prometheus_client's multiprocess helpers carry no annotations.
            mark_process_dead(os.getpid())  # type: ignore[no-untyped-call]

    def render(self) -> tuple[bytes, str]:
        if multiprocess_mode():
            registry = CollectorRegistry()
            MultiProcessCollector(registry)  # type: ignore[no-untyped-call]
            return generate_latest(registry), CONTENT_TYPE_LATEST
        return generate_latest(self.registry), CONTENT_TYPE_LATEST
