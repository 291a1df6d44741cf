"""Routing with precedence: LKH's order repaired and cheapest pair insertion keep every
shipment whole, pickup first, and the load within capacity."""

import numpy as np
import pytest

from service.core import Objective
from service.core.generators import random_shipments
from service.routing.precedence import Insertion, insertion_route, order_with_precedence


@pytest.mark.parametrize("capacity", [1.0, 2.0, np.inf])
def test_a_reversed_tour_is_repaired_into_a_feasible_route(capacity):
    """Every delivery first (the worst order): the repaired route is feasible and complete."""
    problem = random_shipments(np.random.default_rng(1), 8, 1, capacity)
    book = Insertion(problem, [[]], Objective())
    order = list(range(15, -1, -1))  # delivery 2s + 1 before pickup 2s, every pair
    left = order_with_precedence(book, 0, order)
    assert left == []
    route = book.routes[0]
    assert sorted(route) == list(range(16))
    assert book.evaluate(0, route).feasible


def test_pair_insertion_matches_the_exact_best_place():
    """The vectorised candidate table finds the cheapest feasible place an exhaustive search
    over every pickup and delivery position finds."""
    problem = random_shipments(np.random.default_rng(2), 6, 1, 2.0)
    book = Insertion(problem, [[]], Objective())
    insertion_route(book, 0, list(range(10)))  # shipments 0..4 in
    route = book.routes[0]
    best = np.inf
    for i in range(len(route) + 1):
        for j in range(i, len(route) + 1):
            nodes = route[:i] + [10] + route[i:j] + [11] + route[j:]
            checked = book.evaluate(0, nodes)
            if checked.feasible:
                best = min(best, checked.value)
    placed = book.best_place(0, 10)
    assert placed is not None and placed[0] == pytest.approx(best)
    assert book.evaluate(0, placed[1]).feasible


def test_a_unit_that_fits_nowhere_is_left_out_whole():
    """Capacity 0: no shipment of amount 1 fits; nothing is inserted."""
    problem = random_shipments(np.random.default_rng(3), 3, 2, 0.0)
    book = Insertion(problem, [[], []], Objective())
    assert sorted(book.insert_all(book.units(range(6)))) == [0, 2, 4]
    assert book.routes == [[], []]


def test_shed_takes_out_a_half_pair_and_the_excess():
    """A route with a delivery before its pickup and too much on board sheds just enough."""
    problem = random_shipments(np.random.default_rng(4), 3, 1, 1.0)
    book = Insertion(problem, [[1, 0, 2, 4, 3, 5]], Objective())
    out = book.shed(0)
    assert book.feasible(0)
    assert set(out) <= {0, 2, 4} and 0 in out


@pytest.mark.parametrize("capacity", [1.0, 3.0, np.inf])
def test_batched_insertion_chooses_exactly_as_the_robot_by_robot_loop(capacity):
    """Weighing every robot's candidates in one numpy pass builds the same routes as asking
    each robot's cheapest place in turn (with speeds and a distance limit too)."""
    problem = random_shipments(np.random.default_rng(5), 25, 4, capacity)
    rules = problem.constraints.replaced(max_distance=np.full(4, 5.0), speed=[1.0, 1.5, 2, 1])
    problem = problem.with_constraints(rules)
    routes = []
    for robots in (None, [0, 1, 2, 3]):
        book = Insertion(problem, [[], [], [], []], Objective())
        for unit in book.insertion_order(book.units(range(50))):
            book.insert(unit, robots)
        routes.append(book.routes)
        assert all(book.evaluate(r, route).feasible for r, route in enumerate(book.routes))
    assert routes[0] == routes[1]
