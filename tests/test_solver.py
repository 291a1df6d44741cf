"""The composition root: on travel-cost matrices the baseline allocation competes with the
allocator's; on coordinate maps only the allocator's proposals are routed."""

import numpy as np

from service.core import Objective, random_problem
from service.core.warehouse import WarehouseLayout, warehouse_problem
from service.factory import build_solver
from service.heuristics.allocators import default_allocation
from service.routing import LKHSolver, route_assignment
from service.solver import SolveOptions

OBJECTIVE = Objective()


def test_matrix_fast_path_is_never_worse_than_the_baseline_or_the_policy():
    """With a matrix the answer is the better of the policy's and the baseline's routed
    allocation, and ``allocated_by`` names the one it came from."""
    served, alone = build_solver("gnpn"), build_solver("gnpn", companion=False)
    winners = set()
    for i in range(6):
        layout = WarehouseLayout(one_way_share=0.5 if i % 2 else 0.0)
        problem, _ = warehouse_problem(np.random.default_rng([9, i]), 60, 6, layout)
        result = served.solve(problem, SolveOptions())
        baseline = route_assignment(problem, default_allocation(problem), LKHSolver())
        policy = alone.solve(problem, SolveOptions())
        assert result.objective <= OBJECTIVE(baseline.lengths(problem)) + 1e-9
        assert result.objective <= policy.objective + 1e-9
        expected = "gnpn" if result.objective == policy.objective else "baseline"
        assert result.allocated_by == expected
        winners.add(result.allocated_by)
    assert winners == {"gnpn", "baseline"}  # on these instances each wins some


def test_coordinate_problems_route_only_the_allocators_proposals():
    """On the paper's problem the companion is not consulted: the served answer is the policy's."""
    served, alone = build_solver("gnpn"), build_solver("gnpn", companion=False)
    problem = random_problem(np.random.default_rng(3), 80, 6, "multi")
    a, b = served.solve(problem, SolveOptions()), alone.solve(problem, SolveOptions())
    assert a.allocated_by == "gnpn" and a.solution == b.solution


def test_fleets_outside_the_policys_training_also_route_the_companion():
    """Open tours, chargers as ends or fleet rules: the sweep competes; the plain problem: not."""
    from service.core import Problem
    from service.core.constraints import Constraints
    from service.solver import outside_training

    served, alone = build_solver("gnpn"), build_solver("gnpn", companion=False)
    rng = np.random.default_rng(8)
    depots, tasks = np.repeat(rng.random((1, 2)), 8, axis=0), rng.random((150, 2))
    plain = Problem(depots, tasks)
    variants = [
        Problem(depots, tasks, open_tour=np.ones(8, dtype=bool)),
        Problem(depots, tasks, ends=rng.random((8, 2))),
        Problem(depots, tasks, constraints=Constraints(8, 150, service_time=np.full(150, 0.01))),
    ]
    assert not outside_training(plain)
    for problem in variants:
        assert outside_training(problem)
        a, b = served.solve(problem, SolveOptions()), alone.solve(problem, SolveOptions())
        assert a.objective <= b.objective + 1e-12
        baseline = route_assignment(problem, default_allocation(problem), LKHSolver())
        assert a.objective <= OBJECTIVE(baseline.durations(problem)) + 1e-9


class RecordingRefiner:
    """A refiner that returns the best start unchanged and keeps the starts it was given."""

    def __init__(self):
        self.starts = []

    def refine(self, problem, starts, objective, deadline, seed, max_iterations):
        from service.search import SearchResult

        self.starts = list(starts)
        return SearchResult(starts[0])


def test_a_time_limited_solve_also_starts_the_search_from_the_companion():
    """On the paper's problem the search gets the sweep's routed allocation as a second start
    (the fast path does not route it); the starts are ranked, best first."""
    solver = build_solver("gnpn")
    recorder = RecordingRefiner()
    solver.refiner = recorder
    problem = random_problem(np.random.default_rng(5), 120, 6, "single")
    solver.solve(problem, SolveOptions(time_limit_ms=5000, max_iterations=1))
    sweep = route_assignment(problem, default_allocation(problem), LKHSolver())
    assert len(recorder.starts) == 2 and sweep in recorder.starts
    values = [OBJECTIVE(s.lengths(problem)) for s in recorder.starts]
    assert values == sorted(values)
    recorder.starts = []
    solver.solve(problem, SolveOptions())
    assert recorder.starts == []


def test_time_limited_solve_plans_its_routing_and_search_against_an_injected_clock():
    """Tours whose LKH time (on a fake clock, twice the first prediction) would outlast the
    budget: the solve routes the longest ones, orders the rest quickly and answers by its
    deadline plus the search's safety margin, with a valid plan."""
    from service.core import random_problem
    from service.heuristics.allocators import sweep_allocation
    from service.routing import closed_form_order
    from service.search import LocalSearchRefiner, SearchParams
    from service.search.rerouting import INITIAL_RATE
    from service.solver import HeuristicAllocator, SolveOptions, Solver

    class Clock:
        def __init__(self):
            self.now = 50.0

        def __call__(self):
            self.now += 0.001
            return self.now

    class SlowSolver:
        name = "slow"

        def __init__(self, clock):
            self.clock, self.tours = clock, 0

        def order(self, depot, stops):
            self.tours += 1
            self.clock.now += 2.0 * INITIAL_RATE * len(stops) ** 2
            tiny = closed_form_order(depot, stops)
            return tiny if tiny is not None else np.arange(len(stops))

        def order_many(self, tours):
            return [self.order(depot, stops) for depot, stops in tours]

    problem = random_problem(np.random.default_rng(9), 800, 4)
    clock = Clock()
    routing = SlowSolver(clock)
    solver = Solver(
        HeuristicAllocator("sweep", sweep_allocation),
        routing,
        refiner=LocalSearchRefiner(tour_solver=routing, clock=clock),
        clock=clock,
    )
    began = clock.now
    result = solver.solve(problem, SolveOptions(time_limit_ms=1000))
    assert clock.now <= began + 1.0 + SearchParams().safety_s + 0.005
    result.solution.validate(problem)
    assert routing.tours < problem.num_robots  # every tour to LKH would take ~2.6 s
