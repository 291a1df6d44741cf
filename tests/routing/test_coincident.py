"""Coincident stops are one stop for the tour solver and are visited consecutively."""

from __future__ import annotations

import numpy as np
import pytest

from service.core import Problem
from service.core.solution import tour_length
from service.routing.coincident import distinct_stop_count, group_coincident
from service.routing.isolated import IsolatedTourSolver
from service.routing.lkh import LKHSolver
from service.routing.protocol import OrderEachTour, route_assignment
from service.search.rerouting import Rerouter

from .exact import held_karp_length


class Recording(OrderEachTour):
    """Orders by index and records how many stops each call was given."""

    name = "recording"

    def __init__(self):
        self.sizes = []

    def order(self, depot, stops):
        self.sizes.append(len(stops))
        return np.arange(len(stops))


def _on_points(num_tasks, num_points, seed=0):
    rng = np.random.default_rng(seed)
    return rng.random((num_points, 2))[rng.integers(0, num_points, num_tasks)]


def _consecutive(stops, order):
    """Every location's stops form one run in the visiting order."""
    visited = [tuple(p) for p in stops[order]]
    runs = [p for i, p in enumerate(visited) if i == 0 or visited[i - 1] != p]
    return len(runs) == len(set(visited))


def test_groups_and_expansion():
    """Groups are numbered by first occurrence; expand keeps each group's stops together, in
    index order, where the distinct order puts the group."""
    stops = np.array([[0, 0], [1, 1], [0, 0], [2, 2], [1, 1]], dtype=float)
    groups = group_coincident(stops)
    assert groups is not None
    assert groups.representatives.tolist() == [0, 1, 3]
    assert groups.group.tolist() == [0, 1, 0, 2, 1]
    assert groups.expand(np.array([2, 0, 1])).tolist() == [3, 0, 2, 1, 4]
    assert group_coincident(np.array([[0.0, 0.0], [1.0, 0.0]])) is None
    assert distinct_stop_count(stops) == 3


def test_the_solver_sees_only_distinct_locations():
    """order_many hands the solver one stop per location (3000 tasks on 3 points: 3 stops)."""
    solver = Recording()
    stops = _on_points(3000, 3)
    [order] = solver.order_many([(np.zeros(2), stops)])
    assert solver.sizes == [3]
    assert sorted(order.tolist()) == list(range(3000)) and _consecutive(stops, order)


def test_isolated_solver_sends_distinct_locations_only():
    """The isolated solver merges before the pipe: its worker gets 3 stops for 2000 tasks."""
    stops = _on_points(2000, 3, seed=1)
    with IsolatedTourSolver(LKHSolver(), timeout_s=10.0) as solver:
        sent = []
        inner = solver._order_many
        solver._order_many = lambda tours: sent.append([len(s) for _, s in tours]) or inner(tours)
        order, _ = solver.order_many([(np.zeros(2), stops), (np.ones(2), stops[:5])])
    assert sent == [[3, distinct_stop_count(stops[:5])]]
    assert sorted(order.tolist()) == list(range(2000)) and _consecutive(stops, order)


@pytest.mark.parametrize(("tasks", "points"), [(5000, 3), (5000, 9), (2000, 12)])
def test_lkh_routes_many_coincident_tasks_optimally(tasks, points):
    """Thousands of tasks on a few points: a permutation, each location's tasks consecutive,
    and the length of the optimal tour over the distinct points (Held-Karp)."""
    depot = np.array([0.5, 0.5])
    stops = _on_points(tasks, points, seed=tasks + points)
    problem = Problem(depot[None], stops)
    solution = route_assignment(problem, np.zeros(tasks, dtype=np.int64), LKHSolver())
    order = np.array(solution.routes[0])
    assert sorted(order.tolist()) == list(range(tasks)) and _consecutive(stops, order)
    optimum = held_karp_length(depot, np.unique(stops, axis=0))
    assert tour_length(depot, stops[order]) == pytest.approx(optimum, rel=1e-9)


def test_lkh_merges_stops_its_integer_grid_cannot_tell_apart():
    """Stops 1e-9 apart (one cell of LKH's integer grid) are one node for LKH as well."""
    stops = _on_points(3000, 3, seed=2)
    stops = stops + np.random.default_rng(3).random(stops.shape) * 1e-9
    order = LKHSolver().order(np.array([0.5, 0.5]), stops)
    assert sorted(order.tolist()) == list(range(3000))
    clusters = np.round(stops[order], 6)
    changes = int((np.any(np.diff(clusters, axis=0) != 0, axis=1)).sum())
    assert changes == 2  # three clusters, each visited in one run


def test_the_rerouters_time_model_counts_distinct_locations():
    """Rerouter.predict of a route with 400 tasks on 4 points costs what 4 stops cost."""
    stops = _on_points(400, 4)
    rerouter = Rerouter(Problem(np.zeros((2, 2)), stops), LKHSolver())
    sequence = np.arange(400)
    assert rerouter.stops(sequence) == 4
    assert rerouter.predict(sequence) == rerouter.predict(4)
    assert rerouter.predict(sequence) < rerouter.predict(400) / 1000
