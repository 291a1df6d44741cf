"""The serving engine: loads the model once, proves it works, and runs solves off the event loop
with bounded concurrency.

* Loading and every solve run in a ``ThreadPoolExecutor`` of ``solve_concurrency`` threads, so
  the event loop keeps answering /healthz, /metrics and new connections while solves run, and a
  burst waits in the executor's queue instead of running hundreds of solves at once. Beyond
  ``max_queued_requests`` waiting solves, a request is refused at once with 503 ``overloaded``
  (queued work costs memory, and by the time it ran its client would have given up).
* A request's time budget counts from its admission: time spent waiting for a solver is taken
  out of ``time_limit_ms``, so a refined answer arrives within its time limit plus the fast
  path even under load.
* Readiness means "the model is loaded and a tiny real allocation (policy + LKH) works"; the
  check runs at start-up and again at most every ``readiness_ttl_s`` when /readyz is asked. The
  re-check runs on its own thread in the background: /readyz waits for it at most
  ``READINESS_WAIT_S`` and otherwise answers with the last known state, so a probe queued
  behind long solves (it shares their LKH workers) never makes /readyz slow.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..core.errors import GnpnError
from ..core.problem import Problem
from ..routing.lkh import LKHSolver
from ..routing.protocol import TourSolver
from ..search.progress import SearchWatch
from ..solve_params import SolveParams
from ..solver import SolveOptions, Solver
from .errors import ApiError
from .mapping import Limits, to_response, to_solve_options
from .metrics import ApiMetrics
from .schemas import AllocateRequest, ModelInfo
from .settings import ApiSettings

logger = logging.getLogger("gnpn.api")

SolverLoader = Callable[[ApiSettings], Solver]

# One robot and six tasks: more than the three stops that routing solves in closed form, so
# the probe really goes through the policy and the native LKH solver.
# One robot and 8 tasks: tours of up to 6 stops are solved by enumeration, so the probe needs
# more stops than that to exercise the native LKH solver itself.
_PROBE_PROBLEM = Problem(
    [[0.0, 0.0]],
    [
        [1.0, 0.0],
        [2.0, 1.0],
        [1.0, 2.0],
        [-1.0, 2.0],
        [-2.0, 1.0],
        [-1.0, 0.0],
        [0.5, 3.0],
        [-0.5, 3.0],
    ],
)


@dataclass(frozen=True)
class LoadedModel:
    name: str
    version: str
    sha256: str
    card: dict[str, Any]

    @property
    def info(self) -> ModelInfo:
        return ModelInfo(name=self.name, version=self.version, sha256=self.sha256)


#: Longest /readyz waits for a probe it started before answering with the last known state.
READINESS_WAIT_S = 0.5


@dataclass(frozen=True)
class SolveOutcome:
    body: bytes  # the serialized AllocateResponse, built on the worker thread
    timings_ms: dict[str, float] = field(default_factory=dict)
    search_routing_failures: int = 0  # tour-solver failures the search contained
    search_helpers: int = 0  # helper searches that answered in time
    search_helper_won: bool = False  # the answer is a helper's


def loaded_model_of(solver: Solver) -> LoadedModel:
    allocator = solver.allocator
    return LoadedModel(
        name=str(allocator.name),
        version=str(getattr(allocator, "version", "unknown")),
        sha256=str(getattr(allocator, "sha256", "")),
        card=dict(getattr(allocator, "card", {}) or {}),
    )


class SolveService:
    def __init__(self, settings: ApiSettings, loader: SolverLoader, metrics: ApiMetrics) -> None:
        self.settings = settings
        self.limits = Limits(
            max_tasks=settings.max_tasks,
            max_robots=settings.max_robots,
            max_time_limit_ms=settings.max_time_limit_ms,
            max_samples=settings.max_samples,
            max_locations=settings.max_locations,
        )
        self._loader = loader
        self._metrics = metrics
        self._executor = ThreadPoolExecutor(
            max_workers=settings.solve_concurrency, thread_name_prefix="gnpn-solve"
        )
        self._solver: Solver | None = None
        self.model: LoadedModel | None = None
        self._not_ready_reason = "the model is loading"
        self._probed_at = -float("inf")
        # The probe's own thread: it never waits behind solves for an executor slot.
        self._probe_executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="gnpn-probe")
        self._probe_task: asyncio.Task[None] | None = None
        self._admitted = 0
        self._max_admitted = settings.solve_concurrency + settings.max_queued_requests

    # -- lifecycle -----------------------------------------------------------------------

    async def start(self) -> None:
        """Load the model and run the probe; a failure leaves the service up but not ready."""
        loop = asyncio.get_running_loop()
        try:
            self._solver = await loop.run_in_executor(self._executor, self._loader, self.settings)
        except Exception as exc:  # whatever the loader raises, the reason goes to /readyz
            self._not_ready_reason = f"model not loaded: {exc}"
            logger.error(
                "model not loaded; the service stays up but not ready",
                exc_info=not isinstance(exc, GnpnError),
                extra={"fields": {"reason": str(exc), "model_path": str(self.settings.model_path)}},
            )
            self._metrics.ready.set(0)
            return
        self.model = loaded_model_of(self._solver)
        model = self.model
        self._metrics.model_info.labels(model.name, model.version, model.sha256).set(1)
        logger.info(
            "model loaded",
            extra={"fields": {**model.info.model_dump(), "path": str(self.settings.model_path)}},
        )
        await self.readiness(force=True)

    async def stop(self) -> None:
        # uvicorn has already waited for in-flight requests; nothing is queued any more.
        await asyncio.get_running_loop().run_in_executor(None, self._executor.shutdown, True)
        if self._probe_task is not None and not self._probe_task.done():
            self._probe_task.cancel()
        self._probe_executor.shutdown(wait=False)
        close = getattr(self._solver.tour_solver if self._solver else None, "close", None)
        if callable(close):
            close()
        if self._solver is not None:
            self._solver.close()

    # -- readiness -----------------------------------------------------------------------

    def _probe(self) -> None:
        assert self._solver is not None  # only called once loaded
        result = self._solver.solve(_PROBE_PROBLEM, SolveOptions())
        if not (np.isfinite(result.lengths).all() and result.makespan > 0):
            raise RuntimeError(f"implausible probe result {result.lengths.tolist()}")

    async def _run_probe(self) -> None:
        try:
            await asyncio.get_running_loop().run_in_executor(self._probe_executor, self._probe)
        except Exception as exc:
            self._not_ready_reason = f"readiness probe failed: {type(exc).__name__}: {exc}"
            logger.error("readiness probe failed", exc_info=exc)
        else:
            self._not_ready_reason = ""
        self._probed_at = time.monotonic()
        self._metrics.ready.set(0 if self._not_ready_reason else 1)

    async def readiness(self, force: bool = False) -> str | None:
        """None when ready, else the reason. ``force`` (start-up) waits for a fresh probe;
        otherwise a stale state starts one in the background and waits for it at most
        ``READINESS_WAIT_S``, then answers with the last known state."""
        if self._solver is None:
            return self._not_ready_reason
        task = self._probe_task
        running = task is not None and not task.done()
        stale = time.monotonic() - self._probed_at >= self.settings.readiness_ttl_s
        if not running and (force or stale):
            task = self._probe_task = asyncio.create_task(self._run_probe())
            running = True
        if running and task is not None:
            await asyncio.wait({task}, timeout=None if force else READINESS_WAIT_S)
        return self._not_ready_reason or None

    def require_model(self) -> LoadedModel:
        if self.model is None:
            raise ApiError(503, "model_unavailable", f"not ready: {self._not_ready_reason}")
        return self.model

    # -- solving -------------------------------------------------------------------------

    def _solve(
        self,
        problem: Problem,
        request: AllocateRequest,
        admitted_at: float,
        watch: SearchWatch | None = None,
    ) -> SolveOutcome:
        assert self._solver is not None and self.model is not None  # checked before admission
        queue_ms = (time.perf_counter() - admitted_at) * 1e3
        time_limit_ms = request.options.time_limit_ms
        if time_limit_ms > 0:
            # The budget counts from admission; at least 1 ms keeps "refine" from becoming
            # the fast path (0) for a request that waited its whole budget.
            time_limit_ms = max(1, int(time_limit_ms - queue_ms))
        options = to_solve_options(request, time_limit_ms)
        if watch is not None:
            options = replace(options, watch=watch)
        result = self._solver.solve(problem, options)
        response = to_response(request, result, self.model.info, queue_ms)
        stats = result.search_stats
        return SolveOutcome(
            body=response.model_dump_json(exclude_unset=True).encode(),  # see live_fleet
            timings_ms={**result.timings_ms, "queue_ms": queue_ms},
            search_routing_failures=stats.routing_failures if stats is not None else 0,
            search_helpers=stats.helpers if stats is not None else 0,
            search_helper_won=stats.helper_won if stats is not None else False,
        )

    async def solve(self, problem: Problem, request: AllocateRequest) -> SolveOutcome:
        self.require_model()
        if self._admitted >= self._max_admitted:
            raise ApiError(
                503,
                "overloaded",
                f"{self._admitted} solves are running or queued (limit {self._max_admitted}); "
                "retry later",
                headers={"retry-after": "1"},
            )
        self._admitted += 1  # the event loop is single-threaded: no lock needed
        self._metrics.solves_in_progress.inc()
        try:
            outcome = await asyncio.get_running_loop().run_in_executor(
                self._executor, self._solve, problem, request, time.perf_counter()
            )
        finally:
            self._admitted -= 1
            self._metrics.solves_in_progress.dec()
        self._metrics.observe_solve(outcome.timings_ms, problem.num_tasks, problem.num_robots)
        if outcome.search_routing_failures:
            self._metrics.search_routing_failures.inc(outcome.search_routing_failures)
        if outcome.search_helpers:
            kept = int(outcome.search_helper_won)
            self._metrics.search_helper_answers.labels("true").inc(kept)
            self._metrics.search_helper_answers.labels("false").inc(outcome.search_helpers - kept)
        return outcome

    def solve_job(
        self, problem: Problem, request: AllocateRequest, watch: SearchWatch
    ) -> SolveOutcome:
        """A job's solve, on the calling (job runner) thread: the /allocate pipeline, its time
        limit counted from now, ``watch`` reporting progress and stopping it early."""
        self.require_model()
        outcome = self._solve(problem, request, time.perf_counter(), watch)
        self._metrics.observe_solve(outcome.timings_ms, problem.num_tasks, problem.num_robots)
        return outcome


def load_default_solver(settings: ApiSettings) -> Solver:
    """The shipped pipeline: the checkpoint at ``settings.model_path``, LKH (isolated in child
    processes unless configured otherwise) and the search for ``time_limit_ms > 0``."""
    from ..factory import build_solver
    from ..policy.checkpoint import load_policy  # torch is imported here, in the loader thread

    params = load_solve_params(settings)
    policy = load_policy(
        settings.model_path,
        threads=settings.torch_threads,
        arbiter=settings.policy_arbiter,
        arbiter_phases=settings.policy_arbiter_phases,
    )
    tour_solver = build_tour_solver(settings, params.lkh)
    solver = build_solver(
        policy,
        tour_solver=tour_solver,
        refine=True,
        params=params,
        search_workers=search_workers(settings),
        cores=settings.solve_concurrency,
        companion=settings.companion,
        construction=settings.companion,
    )
    solver.start()
    return solver


def search_workers(settings: ApiSettings) -> int:
    """Helper searches per request: by default one per core the solve pool leaves idle when
    only this request runs (``solve_concurrency`` is the deployment's core count)."""
    if settings.search_workers is not None:
        return settings.search_workers
    return settings.solve_concurrency - 1


def load_solve_params(settings: ApiSettings) -> SolveParams:
    """The search and LKH parameters: ``settings.solve_params`` (a TOML file) or the defaults."""
    if settings.solve_params is None:
        return SolveParams()
    return SolveParams.from_toml(settings.solve_params)


def build_tour_solver(settings: ApiSettings, lkh: LKHSolver | None = None) -> TourSolver:
    """LKH keeps global C state and can crash or hang on input it does not expect; isolated,
    such a failure costs one request (a RoutingError) instead of the process."""
    lkh = lkh or LKHSolver()
    if not settings.isolate_routing:
        return lkh
    from ..routing.isolated import IsolatedTourSolver

    solver = IsolatedTourSolver(
        lkh,
        timeout_s=settings.routing_timeout_s,
        max_calls=settings.routing_worker_max_calls,
        max_rss_mib=settings.routing_worker_max_rss_mib,
        # One child per concurrent solve: solves route in parallel instead of queueing on LKH.
        workers=settings.solve_concurrency,
    )
    solver.warm_up()  # start-up cost paid before readiness, not by the first requests
    return solver
