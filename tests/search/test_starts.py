"""Routing a proposal against the deadline: LKH longest first while predicted to fit, a quick
order for the rest, the same routes as ``route_assignment`` when everything fits."""

import numpy as np
import pytest

from service.core import random_problem
from service.heuristics.allocators import sweep_allocation
from service.routing import closed_form_order, route_assignment
from service.search.rerouting import INITIAL_RATE
from service.search.starts import TimedRouting, quick_order


class FakeClock:
    """A clock that moves only when the fake tour solver works (or a test moves it)."""

    def __init__(self, now=100.0):
        self.now = now

    def __call__(self):
        return self.now


class SlowSolver:
    """Keeps the given order and advances the fake clock by ``rate * stops^2`` per tour: the
    time model the routing plans with, at a speed the test chooses."""

    name = "slow"

    def __init__(self, clock, rate):
        self.clock, self.rate = clock, rate
        self.tours = []

    def order(self, depot, stops):
        self.tours.append(len(stops))
        self.clock.now += self.rate * len(stops) ** 2
        tiny = closed_form_order(depot, stops)
        return tiny if tiny is not None else np.arange(len(stops))

    def order_many(self, tours):
        return [self.order(depot, stops) for depot, stops in tours]


def problem_and_allocation():
    problem = random_problem(np.random.default_rng(5), 600, 4)
    return problem, sweep_allocation(problem)


def tour_sizes(problem, allocation):
    return np.bincount(allocation, minlength=problem.num_robots)


def test_with_time_to_spare_the_routes_are_route_assignments_in_one_call():
    """A generous deadline: one solver call for every tour, the same plan as without one."""
    problem, allocation = problem_and_allocation()
    clock = FakeClock()
    solver = SlowSolver(clock, INITIAL_RATE)
    timed = TimedRouting(problem, solver, clock)
    plan = timed.route(allocation, clock() + 1000.0)
    reference = route_assignment(problem, allocation, SlowSolver(FakeClock(), INITIAL_RATE))
    assert plan.routes == reference.routes
    assert timed.solver_calls == 1 and timed.quick_tours == 0


def test_a_deadline_already_past_calls_no_solver_and_gives_a_valid_plan():
    """No time left: no tour goes to the solver; every route keeps its quick order."""
    problem, allocation = problem_and_allocation()
    clock = FakeClock()
    solver = SlowSolver(clock, INITIAL_RATE)
    timed = TimedRouting(problem, solver, clock)
    plan = timed.route(allocation, clock() - 1.0)
    assert solver.tours == [] and timed.quick_tours == problem.num_robots
    plan.validate(problem)
    for robot, route in enumerate(plan.routes):
        tasks = np.flatnonzero(allocation == robot)
        assert list(route) == tasks[quick_order(problem, robot, tasks)].tolist()


@pytest.mark.parametrize("slowdown", [1.0, 1.8])
def test_tight_deadline_routes_the_longest_tours_and_answers_in_time(slowdown):
    """Time for about two of four tours: the longest go to the solver, in chunks planned from
    the speed measured so far; the clock never passes the deadline (the solver runs up to
    ``slowdown`` times slower than first assumed, within the safety factor)."""
    problem, allocation = problem_and_allocation()
    sizes = tour_sizes(problem, allocation)
    clock = FakeClock()
    solver = SlowSolver(clock, slowdown * INITIAL_RATE)
    timed = TimedRouting(problem, solver, clock)
    per_tour = 2.0 * INITIAL_RATE * float(np.mean(sizes)) ** 2  # the safety factor 2 included
    stop = clock() + 2.5 * per_tour
    plan = timed.route(allocation, stop)
    plan.validate(problem)
    assert clock() <= stop
    routed = len(solver.tours)
    assert 1 <= routed < problem.num_robots
    assert sorted(solver.tours, reverse=True) == sorted(sizes.tolist(), reverse=True)[:routed]
    assert timed.quick_tours == problem.num_robots - routed


def test_quick_order_is_a_permutation_starting_near_the_depot():
    """The quick order visits every task once and starts at the task nearest the start."""
    problem = random_problem(np.random.default_rng(2), 50, 2)
    tasks = np.arange(0, 50, 2)
    order = quick_order(problem, 1, tasks)
    assert sorted(order.tolist()) == list(range(len(tasks)))
    distances = np.hypot(*(problem.tasks[tasks] - problem.depots[1]).T)
    assert order[0] == int(np.argmin(distances))
