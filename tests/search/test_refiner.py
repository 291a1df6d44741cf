"""LocalSearchRefiner: valid, never worse than its starts, reproducible, on time."""

import time

import numpy as np
import pytest

from service.core import Objective, Problem, Solution, instance_set, random_problem
from service.heuristics.allocators import default_allocation, sweep_allocation
from service.routing import LKHSolver, closed_form_order, route_assignment
from service.search import LocalSearchRefiner, SearchParams

LKH = LKHSolver()
OBJECTIVE = Objective(0.9)
#: How far past its deadline a time-limited run may return here: generous, so only a run that
#: ignores its deadline fails (the overrun itself is timing: `gnpn bench` reports its p99).
DEADLINE_GRACE_S = 10.0


class CountingSolver:
    """A tour solver that keeps the given order (sorted indices) and counts its calls."""

    name = "counting"

    def __init__(self):
        self.calls = 0

    def order(self, depot, stops):
        self.calls += 1
        tiny = closed_form_order(depot, stops)
        return tiny if tiny is not None else np.arange(len(stops))

    def order_many(self, tours):
        return [self.order(depot, stops) for depot, stops in tours]


def start_for(problem):
    return route_assignment(problem, default_allocation(problem), LKH)


def refine(problem, starts, max_iterations=30, seed=0, budget_s=300.0, **options):
    refiner = LocalSearchRefiner(tour_solver=LKH, params=SearchParams(**options))
    deadline = time.perf_counter() + budget_s
    return refiner.refine(problem, starts, OBJECTIVE, deadline, seed, max_iterations).solution


@pytest.mark.parametrize("fleet", ["single", "multi", "mixed"])
def test_refined_solution_is_valid_and_better_than_the_start(fleet):
    """Every task exactly once, and a clearly better objective than the heuristic start."""
    problem = instance_set(60, 5, 1, 4242, fleet=fleet)[0]
    start = start_for(problem)
    result = refine(problem, [start], max_iterations=40)
    result.validate(problem)
    before = OBJECTIVE(start.lengths(problem))
    after = OBJECTIVE(result.lengths(problem))
    assert after < before * 0.99


def test_several_starts_the_answer_beats_the_best_start_by_5_percent():
    """With a good and a bad start, in either order, 5 iterations beat the good one by more
    than 5 % (measured: 7 %); returning a start unchanged would fail."""
    problem = instance_set(40, 4, 1, 99)[0]
    good = route_assignment(problem, sweep_allocation(problem), LKH)
    bad = route_assignment(problem, np.arange(40) % 4, LKH)
    best_start = min(OBJECTIVE(s.lengths(problem)) for s in (good, bad))
    for starts in ([bad, good], [good, bad]):
        result = refine(problem, starts, max_iterations=5)
        result.validate(problem)
        assert OBJECTIVE(result.lengths(problem)) < 0.95 * best_start


def test_zero_iterations_still_descends():
    """max_iterations=0 skips ruin-and-recreate but keeps the descent: more than 5 % better
    than the heuristic start (measured: 10.5 %)."""
    problem = instance_set(30, 3, 1, 7)[0]
    start = start_for(problem)
    result = refine(problem, [start], max_iterations=0)
    result.validate(problem)
    assert OBJECTIVE(result.lengths(problem)) < 0.95 * OBJECTIVE(start.lengths(problem))


@pytest.mark.parametrize("seed", range(3))
def test_a_random_allocation_is_nearly_halved(seed):
    """From a random allocation (a deliberately bad start) 30 iterations cut the objective by
    more than 40 % (measured: 46-53 %) and end no worse than 2 % above the heuristic start's
    objective, which the search never saw."""
    problem = instance_set(80, 5, 1, 1000 + seed)[0]
    rng = np.random.default_rng(seed)
    start = route_assignment(problem, rng.integers(0, 5, 80), LKH)
    result = refine(problem, [start], max_iterations=30)
    result.validate(problem)
    value = OBJECTIVE(result.lengths(problem))
    assert value < 0.6 * OBJECTIVE(start.lengths(problem))
    assert value < 1.02 * OBJECTIVE(start_for(problem).lengths(problem))


def test_same_seed_and_iterations_give_the_same_solution():
    """Deterministic for a fixed seed and max_iterations; another seed explores differently."""
    problem = instance_set(50, 5, 1, 31)[0]
    start = start_for(problem)
    first = refine(problem, [start], max_iterations=25, seed=3)
    second = refine(problem, [start], max_iterations=25, seed=3)
    assert first.routes == second.routes
    values = {refine(problem, [start], max_iterations=25, seed=s).routes for s in range(4)}
    assert len(values) >= 2


@pytest.mark.parametrize(
    "depots, tasks",
    [
        ([[0.5, 0.5]] * 3, np.zeros((0, 2))),  # no task
        ([[0.5, 0.5]] * 4, [[0.1, 0.2]]),  # one task, many robots
        ([[0.0, 0.0], [1.0, 1.0], [0.0, 1.0]], [[0.9, 0.9], [0.1, 0.1]]),  # n < m, multi depot
        ([[0.3, 0.3]], np.random.default_rng(1).random((25, 2))),  # one robot
        ([[0.5, 0.5]] * 3, [[0.5, 0.5]] * 8),  # every task on the depot
        ([[0.2, 0.2]] * 2, [[0.7, 0.7]] * 5 + [[0.1, 0.9]] * 5),  # coincident tasks
    ],
)
def test_edge_cases_do_not_fail(depots, tasks):
    """Empty, tiny, single-robot and coincident instances give valid, no-worse answers."""
    problem = Problem(depots, tasks)
    start = start_for(problem)
    result = refine(problem, [start], max_iterations=10)
    result.validate(problem)
    assert OBJECTIVE(result.lengths(problem)) <= OBJECTIVE(start.lengths(problem)) + 1e-12


def test_multi_depot_task_moves_to_the_robot_next_door():
    """One task far from its robot's depot is handed to the robot whose depot it sits on."""
    problem = Problem([[0.0, 0.0], [1.0, 1.0]], [[0.95, 0.95]])
    start = Solution.from_lists([[0], []])
    result = refine(problem, [start], max_iterations=0)
    assert result.routes == ((), (0,))


def test_deadline_in_the_past_returns_the_best_start_at_once():
    """No time left: the best start comes back untouched, without one iteration or one call
    of the tour solver."""
    problem = instance_set(80, 8, 1, 5)[0]
    start = start_for(problem)
    solver = CountingSolver()
    refiner = LocalSearchRefiner(tour_solver=solver)
    result = refiner.refine(problem, [start], OBJECTIVE, time.perf_counter() - 1.0, 0, None)
    assert result.solution is start
    assert result.stats.iterations == 0 and solver.calls == 0


@pytest.mark.parametrize("n, m, budget_s", [(200, 10, 0.3), (600, 4, 0.5)])
def test_time_limited_run_returns_by_the_deadline(n, m, budget_s):
    """Without max_iterations the run stops at the deadline (a generous grace: only a run
    that ignores it fails)."""
    problem = instance_set(n, m, 1, 17)[0]
    start = start_for(problem)
    refiner = LocalSearchRefiner(tour_solver=LKH)
    deadline = time.perf_counter() + budget_s
    result = refiner.refine(problem, [start], OBJECTIVE, deadline, 0, None).solution
    assert time.perf_counter() < deadline + DEADLINE_GRACE_S
    result.validate(problem)
    assert OBJECTIVE(result.lengths(problem)) <= OBJECTIVE(start.lengths(problem))


def test_only_the_protocol_methods_of_the_tour_solver_are_used():
    """Any TourSolver works (here one without LKH); its calls are counted, not required."""
    problem = instance_set(30, 3, 1, 12)[0]
    solver = CountingSolver()
    start = route_assignment(problem, sweep_allocation(problem), solver)
    refiner = LocalSearchRefiner(tour_solver=solver)
    result = refiner.refine(problem, [start], OBJECTIVE, time.perf_counter() + 300, 0, 10).solution
    result.validate(problem)
    assert solver.calls > 3  # the starts' routing plus re-routing during the search
    assert OBJECTIVE(result.lengths(problem)) < OBJECTIVE(start.lengths(problem))


def test_pure_makespan_and_pure_total_weights_are_supported():
    """w = 1 (makespan only) and w = 0 (total only) refine without failing or worsening."""
    problem = random_problem(np.random.default_rng(3), 40, 4)
    start = start_for(problem)
    for weight in (1.0, 0.0):
        objective = Objective(weight)
        refiner = LocalSearchRefiner(tour_solver=LKH)
        result = refiner.refine(
            problem, [start], objective, time.perf_counter() + 300, 0, 10
        ).solution
        result.validate(problem)
        assert objective(result.lengths(problem)) <= objective(start.lengths(problem)) + 1e-12


def test_large_instance_with_a_short_budget_returns_on_time():
    """n = 3000 with 0.15 s: the run either improves or returns the start, by the deadline."""
    problem = random_problem(np.random.default_rng(8), 3000, 20)
    start = route_assignment(problem, sweep_allocation(problem), CountingSolver())
    refiner = LocalSearchRefiner(tour_solver=CountingSolver())
    deadline = time.perf_counter() + 0.15
    result = refiner.refine(problem, [start], OBJECTIVE, deadline, 0, None).solution
    assert time.perf_counter() < deadline + DEADLINE_GRACE_S
    assert OBJECTIVE(result.lengths(problem)) <= OBJECTIVE(start.lengths(problem))


def test_statistics_come_back_with_each_result():
    """Each refine returns its own statistics: iterations run, start and final objective."""
    problem = random_problem(np.random.default_rng(21), 40, 4)
    start = start_for(problem)
    refiner = LocalSearchRefiner(tour_solver=LKH)
    deadline = time.perf_counter() + 300  # never reached: the iterations stop both runs
    first = refiner.refine(problem, [start], OBJECTIVE, deadline, 0, 12)
    second = refiner.refine(problem, [start], OBJECTIVE, deadline, 0, 3)
    assert first.stats.iterations == 12 and second.stats.iterations == 3
    start_value = OBJECTIVE(start.lengths(problem))
    assert first.stats.start_value == pytest.approx(start_value)
    assert first.stats.final_value == pytest.approx(OBJECTIVE(first.solution.lengths(problem)))
    assert first.stats.final_value <= start_value


class TickingClock:
    """A clock read instead of ``time.perf_counter``: every reading advances it by ``tick``,
    and the fake tour solver advances it by what its tours would cost."""

    def __init__(self, tick):
        self.now, self.tick = 1000.0, tick

    def __call__(self):
        self.now += self.tick
        return self.now


class SlowTourSolver(CountingSolver):
    """Keeps the given order; each tour costs ``rate * stops^2`` seconds of the fake clock."""

    def __init__(self, clock, rate):
        super().__init__()
        self.clock, self.rate = clock, rate

    def order(self, depot, stops):
        self.clock.now += self.rate * len(stops) ** 2
        return super().order(depot, stops)


@pytest.mark.parametrize("budget_s", [0.5, 3.0])
def test_an_injected_clock_run_answers_by_its_deadline(budget_s):
    """Against a clock that advances per reading and per tour solved (tours twice as slow as
    first predicted), a run without max_iterations plans every LKH call and descent step and
    returns by its deadline (plus its safety margin), with a valid answer no worse than its
    start."""
    from service.search.rerouting import INITIAL_RATE

    problem = random_problem(np.random.default_rng(4), 300, 3)
    start = route_assignment(problem, sweep_allocation(problem), CountingSolver())
    clock = TickingClock(0.002)
    solver = SlowTourSolver(clock, 2.0 * INITIAL_RATE)
    refiner = LocalSearchRefiner(tour_solver=solver, clock=clock)
    deadline = clock.now + budget_s
    result = refiner.refine(problem, [start], OBJECTIVE, deadline, 0, None)
    # (the readings after the last check cost ticks too: within the run's safety margin)
    assert clock.now <= deadline + SearchParams().safety_s
    result.solution.validate(problem)
    assert result.stats.final_value <= result.stats.start_value
    assert result.stats.iterations > 0 or budget_s < 1.0


def test_an_injected_clock_already_past_returns_the_start_without_work():
    """The injected clock reads past the deadline on entry: the start comes back as it is."""
    problem = random_problem(np.random.default_rng(4), 300, 3)
    start = route_assignment(problem, sweep_allocation(problem), CountingSolver())
    clock = TickingClock(0.001)
    solver = SlowTourSolver(clock, 1e-5)
    refiner = LocalSearchRefiner(tour_solver=solver, clock=clock)
    result = refiner.refine(problem, [start], OBJECTIVE, clock.now - 1.0, 0, None)
    assert result.solution is start and result.stats.iterations == 0 and solver.calls == 0


def test_the_balanced_start_is_built_only_at_scale_and_where_a_round_fits():
    """``balanced_start``: from 500 tasks on one depot the balanced sweep joins the starts when
    its first round is predicted to fit in a fifth of the time (an injected clock); not on
    smaller or multi-depot problems, nor with too little time, nor with max_iterations."""
    from service.search.refiner import BALANCED_MIN_TASKS

    clock = TickingClock(0.0)
    refiner = LocalSearchRefiner(
        tour_solver=CountingSolver(), params=SearchParams(balanced_start=True), clock=clock
    )
    big = random_problem(np.random.default_rng(6), BALANCED_MIN_TASKS, 5)
    found = refiner.balanced(big, clock.now + 100.0)
    assert len(found) == 1
    found[0].validate(big)
    assert refiner.balanced(big, clock.now + 0.01) == []  # a round of 5 x 100 stops: ~0.8 s
    small = random_problem(np.random.default_rng(6), BALANCED_MIN_TASKS - 1, 5)
    assert refiner.balanced(small, clock.now + 100.0) == []
    multi = random_problem(np.random.default_rng(6), BALANCED_MIN_TASKS, 5, "multi")
    assert refiner.balanced(multi, clock.now + 100.0) == []
    # with max_iterations the starts stay the given ones: the answer equals the plain run's
    start = route_assignment(big, sweep_allocation(big), CountingSolver())
    balanced = LocalSearchRefiner(
        tour_solver=CountingSolver(), params=SearchParams(balanced_start=True)
    )
    plain = LocalSearchRefiner(tour_solver=CountingSolver())
    with_start = balanced.refine(big, [start], OBJECTIVE, time.perf_counter() + 300, 0, 5)
    without = plain.refine(big, [start], OBJECTIVE, time.perf_counter() + 300, 0, 5)
    assert with_start.solution.routes == without.solution.routes


def test_longest_exchanges_keep_answers_valid_and_reproducible():
    """``longest_exchanges``: a valid answer, the same for a fixed seed and iteration count."""
    problem = instance_set(80, 5, 1, 77, fleet="multi")[0]
    start = start_for(problem)
    first = refine(problem, [start], max_iterations=20, seed=2, longest_exchanges=True)
    second = refine(problem, [start], max_iterations=20, seed=2, longest_exchanges=True)
    first.validate(problem)
    assert first.routes == second.routes
    assert OBJECTIVE(first.lengths(problem)) < OBJECTIVE(start.lengths(problem))
