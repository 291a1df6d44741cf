"""Both cores for one request: independent search workers on the cores no other solve uses.

A time-limited request runs its own search on the solve's thread. When cores are idle at that
moment, ``ParallelRefiner`` also hands the same problem and starts to up to ``workers`` search
processes, each running the same search with a seed of its own, and keeps the best answer
(``solution_rank``; on a tie the request's own). A helper adds a start of its own where it
applies (the balanced sweep, ``search.starts``). Min-max ruin-and-recreate runs from different
seeds end in different local optima, so the best of two is better than one run given twice
the time only when the run stalls; the table in ``docs/benchmarks.md`` shows what it buys.

Cores are accounted for by ``CoreBudget``: every solve in flight (fast path or refine) holds
one core for its whole duration (``Solver.solve`` registers it), and a refine borrows helper
cores only from the remainder, for as long as its workers run. So with two solves in flight on
a 2-core machine nobody borrows, and a refine that borrowed a core does not stop a request that
arrives later: that request is admitted as usual and the next refine finds no idle core.

Each worker process runs its own in-process tour solver (LKH): the worker is the isolation. If
it crashes, only that worker's answer is lost (the request keeps its own) and the pool is
rebuilt for the next request. Workers stop ``RESULT_MARGIN_S`` before the deadline so their
answers arrive in time; an answer that comes later is ignored.

With ``max_iterations`` (reproducible runs) no worker is used: the answer must not depend on
how busy the machine is.
"""

from __future__ import annotations

import logging
import multiprocessing
import signal
import threading
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass

from ..core.errors import InvalidParameterError
from ..core.objective import Objective
from ..core.problem import Problem
from ..core.solution import Solution
from ..routing.protocol import TourSolver
from .params import SearchParams
from .progress import SearchWatch
from .refiner import LocalSearchRefiner
from .result import SearchResult
from .starts import balanced_sweep
from .state import solution_rank

logger = logging.getLogger("gnpn.search")

#: Workers stop this long before the request's deadline: time to send the answer back.
RESULT_MARGIN_S = 0.012
#: A budget shorter than this is not worth a worker (sending the problem costs ~1 ms).
MIN_WORKER_BUDGET_S = 0.05
#: A helper spends at most this share of its time building the balanced sweep (its own start).
BALANCED_START_SHARE = 0.2
#: Seeds of worker k: the request's seed + (k + 1) * this (disjoint streams).
SEED_STRIDE = 1_000_003


class CoreBudget:
    """How many cores this process's solves use: one per solve in flight, plus borrowed ones.

    Thread-safe; ``solving()`` never blocks (admission control is the solve pool's job), and
    ``borrow`` takes only what is idle at that moment.
    """

    def __init__(self, cores: int) -> None:
        if cores < 1:
            raise InvalidParameterError(f"cores must be >= 1, got {cores}")
        self.cores = cores
        self._lock = threading.Lock()
        self._solving = 0
        self._borrowed = 0

    @contextmanager
    def solving(self) -> Iterator[None]:
        with self._lock:
            self._solving += 1
        try:
            yield
        finally:
            with self._lock:
                self._solving -= 1

    def borrow(self, most: int) -> int:
        """Take up to ``most`` idle cores now; returns how many were taken."""
        with self._lock:
            idle = self.cores - self._solving - self._borrowed
            taken = max(0, min(most, idle))
            self._borrowed += taken
            return taken

    def give_back(self, count: int) -> None:
        with self._lock:
            self._borrowed -= count

    @property
    def in_use(self) -> int:
        with self._lock:
            return self._solving + self._borrowed


# -- the worker process ------------------------------------------------------------------------

_WORKER: LocalSearchRefiner | None = None


def _initialise(tour_solver: TourSolver, params: SearchParams) -> None:
    global _WORKER
    # Ctrl-C in a terminal signals the whole process group: the parent shuts the pool down;
    # without this each worker would print a KeyboardInterrupt traceback on the way.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER = LocalSearchRefiner(tour_solver=tour_solver, params=params)


def _ready() -> bool:
    return _WORKER is not None


def _search(
    problem: Problem,
    starts: Sequence[Solution],
    makespan_weight: float,
    deadline_monotonic: float,
    seed: int,
) -> SearchResult:
    assert _WORKER is not None  # set by the pool's initializer
    # time.monotonic is one clock for every process of the machine; perf_counter is the
    # refiner's clock, so the deadline is carried over as "seconds from now"
    began = time.perf_counter()
    deadline = began + (deadline_monotonic - time.monotonic())
    # a start of its own, for diversity, where it costs at most a fifth of the time (unless
    # the refiner builds that start itself)
    extra = None
    if not _WORKER.params.balanced_start:
        extra = balanced_sweep(
            problem, _WORKER.tour_solver, began + BALANCED_START_SHARE * (deadline - began)
        )
    starts = list(starts) + ([extra] if extra is not None else [])
    return _WORKER.refine(problem, starts, Objective(makespan_weight), deadline, seed, None)


class SearchWorkers:
    """``size`` search processes ("spawn": the parent holds threads), started by ``start()`` or
    on first use, rebuilt after a crash. ``tour_solver`` is the in-process solver each worker
    builds (it must pickle: ``LKHSolver``)."""

    def __init__(self, size: int, tour_solver: TourSolver, params: SearchParams) -> None:
        if size < 1:
            raise InvalidParameterError(f"search workers must be >= 1, got {size}")
        self.size = size
        self.tour_solver = tour_solver
        self.params = params
        self._lock = threading.Lock()
        self._pool: ProcessPoolExecutor | None = None
        self.crashes = 0

    def start(self) -> None:
        """Start the processes and wait until each has built its solver."""
        pool = self._executor()
        for future in [pool.submit(_ready) for _ in range(self.size)]:
            future.result()

    def _executor(self) -> ProcessPoolExecutor:
        with self._lock:
            if self._pool is None:
                self._pool = ProcessPoolExecutor(
                    max_workers=self.size,
                    mp_context=multiprocessing.get_context("spawn"),
                    initializer=_initialise,
                    initargs=(self.tour_solver, self.params),
                )
            return self._pool

    def submit(
        self,
        problem: Problem,
        starts: Sequence[Solution],
        objective: Objective,
        deadline_monotonic: float,
        seed: int,
    ) -> Future[SearchResult]:
        return self._executor().submit(
            _search, problem, list(starts), objective.makespan_weight, deadline_monotonic, seed
        )

    def discard(self, pool_failed: bool) -> None:
        """Forget a broken pool (a worker died); the next request starts a fresh one."""
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            self.crashes += int(pool_failed)
            pool.shutdown(wait=False, cancel_futures=True)

    def close(self) -> None:
        self.discard(pool_failed=False)


@dataclass(frozen=True)
class ParallelRefiner:
    """The request's own search plus helper workers on idle cores; the best answer wins (its
    statistics say how many helpers answered and whether one of them won)."""

    inner: LocalSearchRefiner
    workers: SearchWorkers
    cores: CoreBudget

    def refine(
        self,
        problem: Problem,
        starts: Sequence[Solution],
        objective: Objective,
        deadline: float,
        seed: int,
        max_iterations: int | None,
        watch: SearchWatch | None = None,
    ) -> SearchResult:
        budget = deadline - time.perf_counter()
        # A watched run (a long job) may be stopped at any moment: helpers could not be, and
        # would hold their cores until the deadline, so it searches alone.
        useful = (
            watch is None
            and max_iterations is None
            and budget >= MIN_WORKER_BUDGET_S
            and problem.num_tasks > 0
            and len(starts) > 0
        )
        borrowed = self.cores.borrow(self.workers.size) if useful else 0
        futures = self._submit(problem, starts, objective, deadline, seed, borrowed)
        args = (problem, starts, objective, deadline, seed, max_iterations)
        own = self.inner.refine(*args) if watch is None else self.inner.refine(*args, watch=watch)
        if not futures:
            return own
        # the helpers stop RESULT_MARGIN_S before the deadline; wait for them until it
        done, _ = wait(futures, timeout=max(0.0, deadline - time.perf_counter()))
        best, best_rank = own, solution_rank(problem, own.solution, objective)
        answers = 0
        for future in futures:
            if future not in done:
                continue
            try:
                result = future.result()
            except Exception as exc:  # a worker died (LKH crash) or failed: keep the others
                logger.warning("a search worker failed: %r", exc)
                self.workers.discard(pool_failed=True)
                continue
            answers += 1
            rank = solution_rank(problem, result.solution, objective)
            if rank < best_rank:
                best, best_rank = result, rank
        best.stats.helpers = answers
        best.stats.helper_won = best is not own
        return best

    def _submit(
        self,
        problem: Problem,
        starts: Sequence[Solution],
        objective: Objective,
        deadline: float,
        seed: int,
        count: int,
    ) -> list[Future[SearchResult]]:
        if count == 0:
            return []
        deadline_monotonic = time.monotonic() + (deadline - time.perf_counter()) - RESULT_MARGIN_S
        futures: list[Future[SearchResult]] = []
        try:
            for k in range(count):
                futures.append(
                    self.workers.submit(
                        problem, starts, objective, deadline_monotonic, seed + SEED_STRIDE * (k + 1)
                    )
                )
        except Exception as exc:  # a pool broken earlier: rebuild next time, search alone now
            logger.warning("search workers unavailable: %r", exc)
            self.workers.discard(pool_failed=True)
        # a core is given back when its worker is done, not when the request stops waiting
        unused = count - len(futures)
        if unused:
            self.cores.give_back(unused)
        for future in futures:
            future.add_done_callback(lambda _: self.cores.give_back(1))
        return futures
