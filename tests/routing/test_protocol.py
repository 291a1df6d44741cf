"""The routing protocol: exact tiny tours and one order_many call per allocation."""

import numpy as np
import pytest

from service.core import Problem, RoutingError
from service.core.solution import tour_length
from service.routing import LKHSolver, TourSolver
from service.routing.exact import EXACT_MAX_STOPS, closed_form_order
from service.routing.isolated import IsolatedTourSolver
from service.routing.numpy_tsp import TwoOptSolver
from service.routing.protocol import route_assignment

from .exact import held_karp_length


@pytest.mark.parametrize("k", range(0, EXACT_MAX_STOPS + 1))
def test_closed_form_is_exact_up_to_its_limit(k):
    """Up to EXACT_MAX_STOPS stops the closed form equals Held-Karp (to 1e-12 relative)."""
    rng = np.random.default_rng(k)
    for _ in range(10):
        depot, stops = rng.random(2), rng.random((k, 2))
        order = closed_form_order(depot, stops)
        assert sorted(order.tolist()) == list(range(k))
        assert tour_length(depot, stops[order]) == pytest.approx(
            held_karp_length(depot, stops), rel=1e-12, abs=1e-15
        )


def test_closed_form_declines_larger_tours():
    """Beyond EXACT_MAX_STOPS the closed form returns None (the solver takes over)."""
    assert closed_form_order(np.zeros(2), np.ones((EXACT_MAX_STOPS + 1, 2))) is None


def test_closed_form_hand_example():
    """Square corners around a depot at (0, 0): the optimal order goes round, not across."""
    stops = np.array([[1.0, 1.0], [0.0, 1.0], [1.0, 0.0]])
    order = closed_form_order(np.zeros(2), stops)
    assert tour_length(np.zeros(2), stops[order]) == pytest.approx(4.0)
    assert order.tolist() in ([2, 0, 1], [1, 0, 2])


class CountingSolver:
    """Records calls; orders each tour by reversing it."""

    name = "counting"

    def __init__(self):
        self.calls = []

    def order(self, depot, stops):
        return np.arange(len(stops))[::-1]

    def order_many(self, tours):
        self.calls.append(len(tours))
        return [self.order(d, s) for d, s in tours]


def test_route_assignment_makes_one_call_for_all_robots():
    """All tours of one allocation go to the solver in a single order_many call."""
    problem = Problem([[0, 0], [5, 5], [9, 9]], [[1, 0], [2, 0], [5, 6], [3, 0]])
    solver = CountingSolver()
    solution = route_assignment(problem, np.array([0, 0, 1, 0]), solver)
    assert solver.calls == [3]
    # The solver's order is applied to each robot's tasks (in task-index order): reversed.
    assert solution.routes == ((3, 1, 0), (2,), ())
    solution.validate(problem)


class BrokenSolver(CountingSolver):
    def __init__(self, result):
        super().__init__()
        self.result = result

    def order_many(self, tours):
        return self.result(tours)


@pytest.mark.parametrize(
    "result",
    [
        lambda tours: [np.array([0, 0])] + [np.arange(len(s)) for _, s in tours[1:]],
        lambda tours: [np.arange(len(s) + 1) for _, s in tours],
        lambda tours: [np.arange(len(s)) for _, s in tours[:-1]],
    ],
    ids=["repeated-stop", "extra-stop", "missing-tour"],
)
def test_malformed_orders_are_routing_errors(result):
    """A solver answering with a non-permutation or too few tours raises RoutingError."""
    problem = Problem([[0, 0], [1, 1]], [[1, 0], [2, 0], [5, 6]])
    with pytest.raises(RoutingError):
        route_assignment(problem, np.array([0, 0, 1]), BrokenSolver(result))


def test_every_solver_satisfies_the_protocol():
    """LKH, the numpy fallback and the isolated wrapper are all TourSolvers."""
    assert isinstance(LKHSolver(), TourSolver)
    assert isinstance(TwoOptSolver(), TourSolver)
    assert isinstance(IsolatedTourSolver(LKHSolver, timeout_s=1.0), TourSolver)


def test_paths_to_another_end_or_an_open_end_are_ordered_optimally():
    """With a charger as end or an open tour, LKH's order is the shortest path (brute force)."""
    import itertools

    rng = np.random.default_rng(4)
    solver = LKHSolver()
    k = 7
    orders = np.array(list(itertools.permutations(range(k))))
    for trial in range(4):
        problem = Problem(
            [[0.5, 0.5], [0.5, 0.5], [0.5, 0.5]],
            rng.random((3 * k, 2)),
            ends=[[0.0, 0.0], [0.5, 0.5], [1.0, 1.0]],
            open_tour=np.array([False, False, trial % 2 == 0]),
        )
        solution = route_assignment(problem, np.repeat(np.arange(3), k), solver)
        lengths = solution.lengths(problem)
        n = problem.num_tasks
        for robot in range(3):
            nodes = np.concatenate([[n + robot], np.arange(robot * k, (robot + 1) * k)])
            block = problem.node_distances(nodes[:, None], nodes[None, :])
            paths = np.concatenate(
                [np.zeros((len(orders), 1), int), orders + 1, np.zeros((len(orders), 1), int)],
                axis=1,
            )
            best = block[paths[:, :-1], paths[:, 1:]].sum(axis=1).min()
            assert lengths[robot] == pytest.approx(best, rel=1e-6)
