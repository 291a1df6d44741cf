"""OR-Tools with pickup and delivery: a shipment's two stops on one route, pickup first, the
load within each robot's capacity (plain tasks' deliveries on board from the start), windows
on the stops; its plans pass the independent validator on seeded families."""

import numpy as np
import pytest

from service.bench.shipment_sets import shipment_request
from service.bench.validator import check, check_shipments, request_steps
from service.core import Problem
from service.core.constraints import Constraints

ortools_mtsp = pytest.importorskip("service.bench.ortools_mtsp")

#: OR-Tools stops after this many solutions: the plans are the same on a loaded machine.
SOLUTIONS = 50
#: The time limit: never reached; it only stops a search that hangs.
HANG_GUARD_MS = 120_000


def solve(problem):
    """OR-Tools limited by solutions, not by time (the verdicts must not depend on speed)."""
    return ortools_mtsp.solve_ortools(problem, HANG_GUARD_MS, solution_limit=SOLUTIONS)


def _line(points, capacity, amounts=None, pair=None, delivery=None, open_tour=False):
    """One robot at x = 0 and tasks at ``points`` on the x axis."""
    n = len(points)
    rules = Constraints(
        1,
        n,
        capacity=capacity,
        amount=amounts,
        pair=pair,
        delivery=delivery,
    )
    return Problem(
        [[0.0, 0.0]],
        [[float(x), 0.0] for x in points],
        open_tour=np.array([open_tour]) if open_tour else None,
        constraints=rules,
    )


def test_capacity_one_serves_each_shipment_before_the_next():
    """a: 1 -> 3, b: 2 -> 4. Unlimited: up a, up b, down a, down b (length 8); capacity 1:
    a's round first (0-1-3-2-4-0, length 10)."""
    points = [1.0, 3.0, 2.0, 4.0]
    pair = [1, 0, 3, 2]
    amounts = [[1], [1], [1], [1]]
    unlimited = _line(points, [[np.inf]], amounts, pair)
    one = _line(points, [[1.0]], amounts, pair)
    assert solve(unlimited).solution.routes == ((0, 2, 1, 3),)
    solution = solve(one).solution
    assert solution.routes == ((0, 1, 2, 3),)
    assert check(one, solution).measured.lengths == pytest.approx((10.0,))


def test_the_pickup_comes_first_even_where_the_drop_is_nearer():
    """An open tour from 0, pickup at 2 and drop at 1: 0 -> 2 -> 1 (3), not 0 -> 1 -> 2."""
    problem = _line([2.0, 1.0], None, None, [1, 0], open_tour=True)
    solution = solve(problem).solution
    assert solution.routes == ((0, 1),)
    assert check(problem, solution).measured.lengths == pytest.approx((3.0,))


def test_a_plain_tasks_delivery_is_on_board_from_the_start():
    """Task t at 3 drops the tote the robot leaves with; a (1 -> 2) fits only once t is
    served: 0 -> 3 -> 1 -> 2 -> 0 (8) instead of 0 -> 1 -> 2 -> 3 -> 0 (6)."""
    problem = _line(
        [3.0, 1.0, 2.0],
        [[1.0]],
        amounts=[[0], [1], [1]],
        pair=[-1, 2, 1],
        delivery=[[1], [0], [0]],
    )
    solution = solve(problem).solution
    assert solution.routes == ((0, 1, 2),)
    assert check(problem, solution).measured.lengths == pytest.approx((8.0,))


def _problem_of(request):
    """The request's problem by the API's node layout (tasks, then pickup and drop of each
    shipment), built by hand from its coordinates and windows."""
    shipments = request["shipments"]
    robots = request["robots"]
    points, windows, pair, amount = [], [], [], []
    for s, shipment in enumerate(shipments):
        for k, stop in enumerate((shipment["pickup"], shipment["delivery"])):
            points.append(stop["location"])
            windows.append(stop.get("time_windows"))
            pair.append(2 * s + 1 - k)
            amount.append(shipment.get("amount", [0]))
    capacity = [r.get("capacity", [np.inf]) for r in robots]
    timed = any(w is not None for w in windows)
    rules = Constraints(
        len(robots),
        len(points),
        capacity=capacity,
        amount=amount,
        pair=pair,
        time_windows=windows if timed else None,
    )
    return Problem([r["depot"] for r in robots], points, constraints=rules)


@pytest.mark.parametrize(
    ("family", "capacity"), [("uniform", 1), ("clustered", 3), ("uniform", None), ("windows", 3)]
)
def test_plans_on_seeded_families_pass_both_validators(family, capacity):
    """12 shipments, 3 robots: every shipment served, the routes and loads pass the core-data
    validator and the raw-request one."""
    request = shipment_request(family, np.random.default_rng(2), 12, 3, capacity)
    problem = _problem_of(request)
    outcome = solve(problem)
    assert outcome.solution is not None
    verdict = check(problem, outcome.solution, require_all=True)
    assert verdict.passed, verdict.violations
    steps = request_steps(request, outcome.solution.routes)
    shipments = check_shipments(request, steps)
    assert shipments.passed, shipments.violations
    if capacity == 1:  # one tote at a time: every pickup is followed by its own drop
        for route in steps:
            assert all(
                a["type"] == "pickup" and b == {"type": "delivery", "id": a["id"]}
                for a, b in zip(route[::2], route[1::2])
            )


def test_the_pairs_are_spread_over_the_fleet():
    """20 uniform shipments, 4 unlimited robots: every robot gets shipments (an insertion
    priced by arc costs alone would put all 20 pairs on one vehicle and keep them there)."""
    request = shipment_request("uniform", np.random.default_rng(3), 20, 4, None)
    solution = solve(_problem_of(request)).solution
    assert all(solution.routes)
    assert check_shipments(request, request_steps(request, solution.routes)).passed
