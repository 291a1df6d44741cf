"""ParallelRefiner and CoreBudget: helper searches only on idle cores, best answer kept, on time."""

import time
from concurrent.futures import wait

import numpy as np
import pytest

from service.core import Objective, Problem, instance_set
from service.heuristics.allocators import sweep_allocation
from service.routing import LKHSolver, route_assignment
from service.routing.faults import DEFAULT_TRIGGER, FaultyTourSolver
from service.search import LocalSearchRefiner, SearchParams, SearchResult
from service.search.parallel import CoreBudget, ParallelRefiner, SearchWorkers
from service.search.state import solution_rank

LKH = LKHSolver()
OBJECTIVE = Objective(0.9)
#: Waits that only catch a hang: a helper's answer, a core coming back. A loaded machine is
#: slower, and must still pass.
HANG_S = 120.0


class Unchanged:
    """An inner refiner that returns its best start as is: whatever improves came from a helper."""

    params = SearchParams()

    def refine(self, problem, starts, objective, deadline, seed, max_iterations):
        time.sleep(max(0.0, deadline - time.perf_counter() - 0.01))
        return SearchResult(starts[0])


class Recorded:
    """The pool, keeping every helper future it hands out (so a test can wait for them)."""

    def __init__(self, pool):
        self.pool, self.size, self.futures = pool, pool.size, []

    def submit(self, *arguments):
        future = self.pool.submit(*arguments)
        self.futures.append(future)
        return future

    def discard(self, pool_failed):
        self.pool.discard(pool_failed)


class AwaitsHelpers(Unchanged):
    """Returns its best start unchanged once every helper has answered: the helpers' answers
    are then all in when the refiner collects them, however slow the machine (their arrival
    by the deadline itself is timing, measured by `gnpn bench --search-workers 1`)."""

    def __init__(self, recorded):
        self.recorded = recorded

    def refine(self, problem, starts, objective, deadline, seed, max_iterations):
        assert not wait(self.recorded.futures, timeout=HANG_S).not_done
        return SearchResult(starts[0])


def _until(condition):
    """Polls ``condition`` until it holds (or a hang is caught)."""
    deadline = time.monotonic() + HANG_S
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.01)
    return condition()


@pytest.fixture(scope="module")
def workers():
    pool = SearchWorkers(1, LKH, SearchParams())
    pool.start()
    yield pool
    pool.close()


def problem_and_start(n=60, m=5, seed=5):
    problem = instance_set(n, m, 1, seed)[0]
    return problem, route_assignment(problem, sweep_allocation(problem), LKH)


def test_core_budget_lends_only_the_cores_no_solve_holds():
    cores = CoreBudget(3)
    with cores.solving():
        assert cores.borrow(5) == 2  # one core is the solve's own
        assert cores.borrow(1) == 0
        with cores.solving():  # a second solve arrives: admitted, it just finds nothing idle
            assert cores.in_use == 4
        cores.give_back(2)
        assert cores.in_use == 1
        assert cores.borrow(1) == 1
        cores.give_back(1)
    assert cores.in_use == 0


def test_a_helper_answer_that_is_better_wins(workers):
    """A helper's better answer replaces the request's own; its borrowed core comes back."""
    problem, _ = problem_and_start()
    # Every task on one robot: the helper's first descent move (or its own balanced-sweep
    # start) is far better, so how much it searches in its time limit is no question here.
    lopsided = np.zeros(problem.num_tasks, dtype=int)
    start = route_assignment(problem, lopsided, LKH)
    cores = CoreBudget(2)
    recorded = Recorded(workers)
    refiner = ParallelRefiner(AwaitsHelpers(recorded), recorded, cores)  # type: ignore[arg-type]
    with cores.solving():
        result = refiner.refine(problem, [start], OBJECTIVE, time.perf_counter() + 3.0, 1, None)
    result.solution.validate(problem)
    assert len(recorded.futures) == 1
    assert result.stats.helpers == 1 and result.stats.helper_won
    assert OBJECTIVE(result.solution.lengths(problem)) < OBJECTIVE(start.lengths(problem)) - 1e-3
    assert _until(lambda: cores.in_use == 0)  # the helper's core comes back


def test_no_idle_core_means_no_helper(workers):
    """Two solves in flight on two cores: nothing to borrow, so no helper runs."""
    problem, start = problem_and_start()
    cores = CoreBudget(2)
    refiner = ParallelRefiner(Unchanged(), workers, cores)  # type: ignore[arg-type]
    with cores.solving(), cores.solving():  # two solves in flight on two cores
        result = refiner.refine(problem, [start], OBJECTIVE, time.perf_counter() + 0.2, 1, None)
    assert result.stats.helpers == 0
    assert result.solution == start


def test_fixed_iterations_run_alone_and_match_the_serial_search(workers):
    """With max_iterations no helper runs: the answer is the serial search's, bit for bit."""
    problem, start = problem_and_start()
    serial = LocalSearchRefiner(tour_solver=LKH)
    refiner = ParallelRefiner(serial, workers, CoreBudget(2))
    deadline = time.perf_counter() + HANG_S  # never reached: 20 iterations stop both runs
    parallel = refiner.refine(problem, [start], OBJECTIVE, deadline, 3, 20)
    alone = serial.refine(problem, [start], OBJECTIVE, time.perf_counter() + HANG_S, 3, 20)
    assert parallel.stats.helpers == 0
    assert parallel.solution == alone.solution


def test_the_request_with_a_helper_ends_by_its_deadline(workers):
    """Real searches with a helper: each answer is valid and no worse than the start, and a
    helper's answer is taken only if it is in by the deadline (how many make it, and by how
    much a request overruns, is timing: `gnpn bench --search-workers 1` measures it)."""
    problem, start = problem_and_start(n=150, m=10)
    cores = CoreBudget(2)
    refiner = ParallelRefiner(LocalSearchRefiner(tour_solver=LKH), workers, cores)
    for seed in range(4):
        with cores.solving():
            result = refiner.refine(
                problem, [start], OBJECTIVE, time.perf_counter() + 0.3, seed, None
            )
        assert result.stats.helpers in (0, 1)
        assert not result.stats.helper_won or result.stats.helpers == 1
        result.solution.validate(problem)
        own_rank = solution_rank(problem, start, OBJECTIVE)
        assert solution_rank(problem, result.solution, OBJECTIVE) <= own_rank
        assert _until(lambda: cores.in_use == 0)  # a late helper still gives its core back


def test_a_helper_that_hangs_does_not_hold_the_request():
    """A helper stuck in its tour solver (it hangs on the request's depot) is not waited for:
    the request answers with its own search, by far sooner than the helper would."""
    problem, start = problem_and_start()
    hang_s = 60.0
    hanging = SearchWorkers(1, FaultyTourSolver("hang", hang_s=hang_s), SearchParams())
    shift = np.array(DEFAULT_TRIGGER) - problem.depots[0]
    moved = Problem(problem.depots + shift, problem.tasks + shift)
    moved_start = route_assignment(moved, sweep_allocation(moved), LKH)
    cores = CoreBudget(2)
    refiner = ParallelRefiner(LocalSearchRefiner(tour_solver=LKH), hanging, cores)
    try:
        hanging.start()
        with cores.solving():
            began = time.monotonic()
            result = refiner.refine(
                moved, [moved_start], OBJECTIVE, time.perf_counter() + 0.3, 0, None
            )
            waited = time.monotonic() - began
        result.solution.validate(moved)
        assert result.stats.helpers == 0 and not result.stats.helper_won
        assert waited < hang_s / 2  # generous: only waiting for the helper takes this long
    finally:
        _close_killing(hanging)


def _close_killing(pool):
    """Close a pool whose worker may be stuck, killing its processes (nothing lingers)."""
    executor = pool._pool
    processes = list(executor._processes.values()) if executor is not None else []
    pool.close()
    for process in processes:
        process.kill()
        process.join(HANG_S)


def test_a_crashed_helper_costs_only_its_answer_and_the_pool_comes_back():
    """A helper whose tour solver segfaults loses only its own answer (the request keeps its
    own), and the next request gets a fresh pool whose helper answers."""
    problem, start = problem_and_start()
    # the helper's tour solver segfaults on this depot; the request's own search does not use it
    crashing = SearchWorkers(1, FaultyTourSolver("segfault"), SearchParams())
    shift = np.array(DEFAULT_TRIGGER) - problem.depots[0]
    moved = Problem(problem.depots + shift, problem.tasks + shift)
    moved_start = route_assignment(moved, sweep_allocation(moved), LKH)
    cores = CoreBudget(2)
    recorded = Recorded(crashing)
    # the request's own search waits for its helper: whether the crash or the fresh pool's
    # start-up fits in the budget is then no question of the machine's speed
    refiner = ParallelRefiner(AwaitsHelpers(recorded), recorded, cores)  # type: ignore[arg-type]
    try:
        crashing.start()
        with cores.solving():
            result = refiner.refine(
                moved, [moved_start], OBJECTIVE, time.perf_counter() + 2.0, 0, None
            )
        assert result.solution == moved_start  # the request's own answer
        assert crashing.crashes == 1 and result.stats.helpers == 0
        with cores.solving():  # a fresh pool serves the next request
            again = refiner.refine(problem, [start], OBJECTIVE, time.perf_counter() + 1.0, 0, None)
        again.solution.validate(problem)
        assert len(recorded.futures) == 2 and again.stats.helpers == 1
    finally:
        crashing.close()
