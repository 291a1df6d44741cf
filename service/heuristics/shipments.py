"""The fast path with shipments: each pair allocated as one unit, routed with precedence, and
made feasible by capacity- and pair-aware cheapest insertion.

The allocators (the policy, sweep, nearest depot) see every node, a shipment's pickup and
delivery alike, and may give the two to different robots. ``pair_assignment`` decides the
pair's robot: the pickup's (``"pickup"``) or, of the two robots proposed, the one whose solo
tour start -> pickup -> delivery -> end is cheaper (``"cheaper"``); ``unit_points`` /
``unit_assignment`` let a non-learned allocator allocate each shipment as one unit at its
middle point instead. ``plan`` then routes each robot's nodes with precedence
(``routing.precedence``: cheapest insertion per robot, or LKH's order repaired), and puts every
unit
that did not fit back at the cheapest feasible place on any robot; what fits nowhere is left
out whole. ``construct`` is that cheapest insertion from empty routes, the candidate that
competes with the allocated ones.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np

from ..core.objective import Objective
from ..core.problem import Problem
from ..core.solution import Solution
from ..routing.precedence import Insertion, insertion_route, order_with_precedence
from ..routing.protocol import TourSolver, route_assignment

PairRule = Literal["pickup", "cheaper"]
RoutingMethod = Literal["lkh", "insertion"]


def pair_assignment(
    problem: Problem, assignment: np.ndarray, rule: PairRule = "pickup"
) -> np.ndarray:
    """``assignment`` with both nodes of every shipment on one robot (see the module
    docstring); plain tasks keep theirs."""
    rules = problem.constraints
    result = np.asarray(assignment, dtype=np.int64).copy()
    pickups = np.flatnonzero(rules.role == 1)
    drops = rules.pair[pickups]
    if rule == "pickup":
        result[drops] = result[pickups]
        return result
    n = problem.num_tasks
    costs = []
    for robot_of in (result[pickups], result[drops]):
        depot = n + robot_of
        solo = (
            problem.node_distances(depot, pickups)
            + problem.node_distances(pickups, drops)
            + problem.node_distances(drops, depot)
        )
        costs.append(solo * rules.inverse_speed[robot_of])
    chosen = np.where(costs[1] < costs[0], result[drops], result[pickups])
    result[pickups] = chosen
    result[drops] = chosen
    return result


def plan(
    problem: Problem,
    assignment: np.ndarray,
    tour_solver: TourSolver,
    objective: Objective,
    *,
    rule: PairRule = "pickup",
    routing: RoutingMethod | None = None,
) -> Solution:
    """A feasible plan from an allocation of the nodes (see the module docstring);
    ``routing`` None: cheapest insertion per robot (measured as good as LKH's order repaired
    at a third of its time, ``benchmarks/tools/precedence_routing.py``)."""
    method = routing or "insertion"
    together = pair_assignment(problem, assignment, rule)
    m = problem.num_robots
    book = Insertion(problem, [[] for _ in range(m)], objective)
    pool: list[int] = []
    if method == "lkh":
        tours = route_assignment(problem, together, tour_solver)
        for robot, order in enumerate(tours.routes):
            pool += order_with_precedence(book, robot, order)
    else:
        for robot in range(m):
            pool += insertion_route(book, robot, np.flatnonzero(together == robot).tolist())
    book.insert_all(pool)
    return Solution.from_lists(book.routes)


def construct(problem: Problem, objective: Objective) -> Solution:
    """Cheapest insertion of every unit from empty routes (highest priority, then the
    earliest-closing window, then the farthest first)."""
    book = Insertion(problem, [[] for _ in range(problem.num_robots)], objective)
    book.insert_all(book.units(range(problem.num_tasks)))
    return Solution.from_lists(book.routes)


def repaired(problem: Problem, routes: Sequence[Sequence[int]], objective: Objective) -> Solution:
    """Any routes (a plan being executed, a search's answer) made feasible: every route
    sheds what breaks a rule (a half or reversed shipment, excess load, limits, windows),
    then every unit not on a route goes in at its cheapest feasible place."""
    n = problem.num_tasks
    known = [[int(t) for t in route if 0 <= int(t) < n] for route in routes]
    book = Insertion(problem, known, objective)
    pool: list[int] = []
    for robot in range(problem.num_robots):
        pool += book.shed(robot)
    served = {t for route in book.routes for t in route}
    pool = book.units(sorted(set(range(n)) - served))
    book.insert_all(pool)
    return Solution.from_lists(book.routes)


def unit_points(problem: Problem) -> Problem:
    """The problem an allocator sees when it allocates shipments as units: one task per unit
    (a plain task where it is, a shipment at the middle of its pickup and its delivery), the
    same robots. Coordinates only: an explicit matrix has no middle points."""
    rules = problem.constraints
    units = np.flatnonzero(rules.role != 2)
    other = np.where(rules.pair[units] >= 0, rules.pair[units], units)
    middle = (problem.tasks[units] + problem.tasks[other]) / 2.0
    return Problem(problem.depots, middle, ends=problem.ends, open_tour=problem.open_tour)


def unit_assignment(problem: Problem, unit_robots: np.ndarray) -> np.ndarray:
    """Node assignment from a robot per unit of ``unit_points``: both nodes of a shipment
    on its unit's robot."""
    rules = problem.constraints
    units = np.flatnonzero(rules.role != 2)
    result = np.full(problem.num_tasks, -1, dtype=np.int64)
    result[units] = np.asarray(unit_robots, dtype=np.int64)
    drops = np.flatnonzero(rules.role == 2)
    result[drops] = result[rules.pair[drops]]
    return result
