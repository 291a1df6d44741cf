"""The search on travel-cost matrices: exact gains on asymmetric costs, no reversal moves."""

import numpy as np
import pytest

from service.core import Objective, Problem, Solution, TravelCosts
from service.core.warehouse import WarehouseLayout, warehouse_problem
from service.search.local_search import LocalSearch
from service.search.moves import SEGMENT, apply_candidate, neighbourhood
from service.search.state import Geometry, SearchState
from service.search.tour import improve_route, route_length


def _asymmetric_problem(rng, n, m):
    locations = n + m
    matrix = rng.random((locations, locations)) * 10
    costs = TravelCosts(matrix, np.arange(locations))
    return Problem(rng.random((m, 2)), rng.random((n, 2)), costs)


@pytest.mark.parametrize("maker", ["random", "one-way warehouse"])
def test_predicted_lengths_equal_recomputed_matrix_lengths(maker):
    """Every candidate move's predicted route lengths equal the matrix lengths after it."""
    rng = np.random.default_rng(5)
    for _ in range(4):
        if maker == "random":
            problem = _asymmetric_problem(rng, 18, 3)
        else:
            layout = WarehouseLayout(aisles=5, slots=8, one_way_share=0.6)
            problem, _ = warehouse_problem(rng, 18, 3, layout)
        geometry = Geometry(problem)
        assert not geometry.symmetric
        n, m = problem.num_tasks, problem.num_robots
        state = SearchState(
            geometry, Objective(0.9), Solution.from_assignment_order(rng.integers(0, m, n), m)
        )
        search = LocalSearch(geometry, geometry.task_neighbours(6), rng)
        x, y = search.pairs.both(np.arange(n))
        moves = neighbourhood(state, x, y, np.arange(n), search.empty_routes(state))
        assert len(moves) > 0
        reversed_stretch = (moves.flag == 1) & (
            (moves.kind != SEGMENT) | (moves.first != moves.last)
        )
        assert not reversed_stretch.any()
        for i in range(len(moves)):
            route_a, seq_a, _, route_b, seq_b, _ = apply_candidate(state, moves, i)
            solution = [list(s) for s in state.sequences]
            solution[route_a], solution[route_b] = list(seq_a), list(seq_b)
            lengths = Solution.from_lists(solution).lengths(problem)
            assert lengths[route_a] == pytest.approx(moves.new_a[i], abs=1e-9)
            assert lengths[route_b] == pytest.approx(moves.new_b[i], abs=1e-9)


def test_intra_route_polish_never_lengthens_an_asymmetric_route():
    """2-opt is off and or-opt runs forward only: the matrix length only goes down."""
    rng = np.random.default_rng(9)
    for size in (6, 30, 90):
        problem = _asymmetric_problem(rng, size, 1)
        geometry = Geometry(problem)
        sequence = rng.permutation(size)
        improved = improve_route(geometry, size, sequence)
        assert sorted(improved.tolist()) == list(range(size))
        before = Solution(((*sequence.tolist(),),)).lengths(problem)[0]
        after = Solution(((*improved.tolist(),),)).lengths(problem)[0]
        assert after == pytest.approx(route_length(geometry, size, improved), abs=1e-9)
        assert after < before
