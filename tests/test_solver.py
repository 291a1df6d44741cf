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
