"""Routing on explicit cost matrices: exact tiny tours, LKH on (A)TSP blocks, isolation."""

import itertools

import numpy as np
import pytest

from service.core import Problem, TravelCosts
from service.routing import LKHSolver, TwoOptSolver, route_assignment
from service.routing.isolated import IsolatedTourSolver, pack_matrices, unpack_matrices
from service.routing.matrix import matrix_closed_form_order, tour_cost


def _block(rng, stops, symmetric=False):
    block = rng.random((stops + 1, stops + 1)) * 10
    if symmetric:
        block = block + block.T
    np.fill_diagonal(block, 0.0)
    return block


def _optimum(block):
    k = len(block) - 1
    return min(tour_cost(block, np.array(p)) for p in itertools.permutations(range(k)))


@pytest.mark.parametrize("stops", range(0, 7))
def test_closed_form_is_exact_on_asymmetric_blocks(stops):
    """Up to 6 stops every order is compared: the answer is the brute-force optimum."""
    rng = np.random.default_rng(stops)
    for _ in range(5):
        block = _block(rng, stops)
        order = matrix_closed_form_order(block)
        assert sorted(order.tolist()) == list(range(stops))
        if stops:
            assert tour_cost(block, order) == pytest.approx(_optimum(block))


@pytest.mark.parametrize("solver", [LKHSolver(), TwoOptSolver()], ids=["lkh", "two-opt"])
def test_solvers_order_asymmetric_blocks_near_the_optimum(solver):
    """8-stop ATSP blocks: LKH within 1 % of the optimum on average; the numpy fallback (forward
    or-opt only on asymmetric costs) within 10 %."""
    rng = np.random.default_rng(3)
    ratios = []
    for _ in range(6):
        block = _block(rng, 8)
        order = solver.order_matrix(block)
        assert sorted(order.tolist()) == list(range(8))
        ratios.append(tour_cost(block, order) / _optimum(block))
    assert min(ratios) >= 1 - 1e-9
    assert np.mean(ratios) <= (1.01 if solver.name == "lkh" else 1.10)


def test_direction_matters_on_one_way_costs():
    """A ring that is cheap one way round and dear the other: LKH takes the cheap direction."""
    size = 12
    block = np.full((size, size), 100.0)
    for i in range(size):
        block[i, (i + 1) % size] = 1.0  # cheap clockwise
    np.fill_diagonal(block, 0.0)
    order = LKHSolver().order_matrix(block)
    assert tour_cost(block, order) == pytest.approx(size * 1.0)
    assert tour_cost(block, order[::-1]) == pytest.approx(size * 100.0)


def test_route_assignment_prices_tours_on_the_matrix_and_merges_shared_locations():
    """Tasks at one location are visited in a row; lengths are matrix lengths."""
    rng = np.random.default_rng(8)
    matrix = _block(rng, 9)  # 10 locations
    tasks = [1, 2, 2, 2, 3, 4, 5, 5, 6, 7, 8, 9]
    costs = TravelCosts(matrix, [*tasks, 0])
    problem = Problem([[0.0, 0.0]], np.zeros((len(tasks), 2)), costs)
    solution = route_assignment(problem, np.zeros(len(tasks), dtype=np.int64), LKHSolver())
    route = list(solution.routes[0])
    visited = [tasks[t] for t in route]
    assert sorted(route) == list(range(len(tasks)))
    runs = [location for i, location in enumerate(visited) if i == 0 or visited[i - 1] != location]
    assert len(runs) == len(set(tasks))  # each location's tasks consecutively
    path = [0, *visited, 0]
    expected = sum(matrix[a, b] for a, b in zip(path[:-1], path[1:]))
    assert solution.lengths(problem)[0] == pytest.approx(expected)


def test_isolated_solver_orders_matrices_like_the_solver_in_process():
    """Cost blocks cross the pipe intact and come back with the in-process answer."""
    rng = np.random.default_rng(4)
    blocks = [_block(rng, k) for k in (0, 1, 5, 9, 20)]
    for block, again in zip(blocks, unpack_matrices(pack_matrices(blocks)), strict=True):
        np.testing.assert_array_equal(block, again)
    with IsolatedTourSolver(LKHSolver(), timeout_s=30.0) as isolated:
        got = isolated.order_many_matrices(blocks)
    want = LKHSolver().order_many_matrices(blocks)
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)


def test_asymmetric_blocks_get_at_least_the_atsp_trials():
    """LKH's ATSP transform gets MAX_TRIALS >= atsp_min_trials; symmetric tours keep the tuned 5."""
    solver = LKHSolver()
    assert "MAX_TRIALS = 5\n" in solver.parameters
    assert "MAX_TRIALS = 20\n" in solver.atsp_parameters
    assert "MAX_TRIALS = 30\n" in LKHSolver(max_trials=30).atsp_parameters
