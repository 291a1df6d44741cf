"""Starts for the search that cost routing time: routing a proposal against the deadline, and
the balanced sweep.

``TimedRouting`` routes an allocation as ``route_assignment`` does (one LKH tour per robot)
when the predicted time of all its tours fits before the deadline, and otherwise in chunks,
longest tours first, each only when its predicted time still fits (the rerouter's model,
``rate * stops^2``, learnt from the calls made); the tours that no longer fit keep a cheap
order instead (``quick_order``: the nearest-neighbour tour from the robot's start; a 37 %
longer makespan than LKH's on a (2000, 20) sweep allocation), which the search's 2-opt /
or-opt then improves where its moves change them. On a huge instance under load the LKH tours
of every proposal alone can outlast the budget.

The equal-count sweep gives every robot n/m tasks, so a sector far from the depot gets a tour
much longer than one next to it: on 500 and 1000 uniform tasks (10 robots) its longest tour
is 15-20 % above the mean. The balanced sweep keeps the angular order but moves the sector
boundaries: each round routes the sectors (LKH), charges every task its sector's length per
task, and cuts the order again into sectors of equal total charge (half the old charge, half
the new, against oscillation). Four to six rounds bring the longest tour within a few percent
of the mean; the best round is kept. It costs one routing per round, so it is built only where
the time allows (``search.parallel`` gives it to a helper as its own start).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from ..core.problem import Problem
from ..core.solution import Solution
from ..heuristics.allocators import charged_sectors
from ..routing.matrix import nearest_neighbour_order
from ..routing.protocol import TourSolver, order_tasks, route_assignment
from .rerouting import CALL_OVERHEAD_S, INITIAL_RATE, SAFETY, Rerouter

#: On a travel-cost matrix the cheap order is a nearest-neighbour tour on the tour's cost
#: block up to this many tasks (8 bytes * k^2); beyond it the tasks keep their index order.
QUICK_ORDER_MATRIX_TASKS = 1500
#: One solver call of ``TimedRouting`` is planned to take at most this share of the time left
#: (so that the speed it measures replans the rest before the deadline is at risk).
CHUNK_SHARE = 0.5

#: Rounds of re-cutting at most.
BALANCE_ROUNDS = 6
#: Weight of the newest per-task charge (the rest is the previous charge).
BALANCE_STEP = 0.5


def sweep_applies(problem: Problem) -> bool:
    """One depot for every robot, closed tours, coordinates, no fleet rules: the sweep's case."""
    return (
        problem.costs is None
        and not problem.free_ends
        and problem.constraints.trivial
        and problem.num_tasks > problem.num_robots > 1
        and bool((problem.depots == problem.depots[0]).all())
    )


def balanced_sweep(
    problem: Problem,
    tour_solver: TourSolver,
    deadline: float,
    rounds: int = BALANCE_ROUNDS,
    clock: Callable[[], float] = time.perf_counter,
) -> Solution | None:
    """The balanced sweep's best round, or None where the sweep does not apply or not even one
    round fits before ``deadline`` (a ``clock`` value)."""
    found = balanced_charges(problem, tour_solver, deadline, rounds, clock)
    return None if found is None else found[0]


def balanced_round_seconds(problem: Problem) -> float:
    """``SAFETY`` times the predicted seconds of one balanced-sweep round (LKH on ``m`` tours
    of ``n / m`` stops, at the rerouter's first rate): what must fit before its first round."""
    n, m = problem.num_tasks, problem.num_robots
    per_tour = (n / max(m, 1)) ** 2 * INITIAL_RATE + CALL_OVERHEAD_S
    return SAFETY * m * per_tour


def balanced_charges(
    problem: Problem,
    tour_solver: TourSolver,
    deadline: float,
    rounds: int = BALANCE_ROUNDS,
    clock: Callable[[], float] = time.perf_counter,
) -> tuple[Solution, np.ndarray] | None:
    """The balanced sweep's best round and the per-task charge (mean 1) that cut its sectors
    (``charged_sectors``); None as for ``balanced_sweep``. The charges are what the policy's
    sector head learns to predict (training.teacher)."""
    if not sweep_applies(problem):
        return None
    n, m = problem.num_tasks, problem.num_robots
    charge = np.ones(n)
    best: tuple[Solution, np.ndarray] | None = None
    best_makespan = np.inf
    round_seconds = 0.0
    for _ in range(rounds):
        if clock() + 1.5 * round_seconds > deadline:
            break
        began = clock()
        assignment = charged_sectors(problem.depots[0], problem.tasks, m, charge)
        solution = route_assignment(problem, assignment, tour_solver)
        lengths = solution.lengths(problem)
        if lengths.max() < best_makespan:
            best, best_makespan = (solution, charge / charge.mean()), float(lengths.max())
        counts = np.bincount(assignment, minlength=m)
        per_task = lengths / np.maximum(counts, 1)
        new_charge = per_task[assignment] / max(float(per_task.mean()), 1e-12)
        # A task of a zero-length sector (all at the depot) keeps a small positive charge.
        new_charge = np.maximum(new_charge, 1e-6)
        charge = (1.0 - BALANCE_STEP) * charge + BALANCE_STEP * new_charge
        round_seconds = clock() - began
    return best


class TimedRouting:
    """Routes allocations against a deadline, learning LKH's speed from its own calls (one
    instance per solve, so the second proposal is planned with what the first taught)."""

    def __init__(
        self,
        problem: Problem,
        tour_solver: TourSolver,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        # the problem, tour solver and clock it routes with, its stop count and rate model
        self.timer = Rerouter(problem, tour_solver, clock)
        self.solver_calls = 0
        self.quick_tours = 0

    def route(self, assignment: np.ndarray, stop: float) -> Solution:
        """``route_assignment`` planned against ``stop`` (a ``clock`` value): the tours, longest
        first, go to the solver in chunks of at most ``CHUNK_SHARE`` of the time left (by
        ``SAFETY`` times their predicted time; every tour in one call when all fit, so with
        time to spare the routes are ``route_assignment``'s); a tour whose own prediction no
        longer fits keeps ``quick_order``."""
        timer = self.timer
        problem, clock = timer.problem, timer.clock
        assignment = np.asarray(assignment, dtype=np.int64)
        m = problem.num_robots
        members = [np.flatnonzero(assignment == robot) for robot in range(m)]
        stops = [timer.stops(tasks) for tasks in members]
        # longest first: under the min-max objective the longest tours matter most
        pending = sorted(range(m), key=lambda r: -stops[r])
        orders: list[np.ndarray | None] = [None] * m
        while pending:
            left = stop - clock()
            chunk: list[int] = []
            need = 0.0
            for robot in pending:
                cost = SAFETY * timer.predict(stops[robot])
                if need + cost > max(CHUNK_SHARE * left, cost if not chunk else 0.0):
                    break
                chunk.append(robot)
                need += cost
            if not chunk or need > left:
                break
            pending = pending[len(chunk) :]
            chunk.sort()  # in robot order: with time to spare, route_assignment's one call
            began = clock()
            found = order_tasks(problem, timer.tour_solver, [(r, members[r]) for r in chunk])
            self.solver_calls += 1
            squares = sum(stops[r] * stops[r] for r in chunk)
            timer.learn_chunk(clock() - began, squares, len(chunk))
            for robot, order in zip(chunk, found, strict=True):
                orders[robot] = order  # a permutation (``order_tasks`` checks it)
        routes = []
        for robot, tasks in enumerate(members):
            found_order = orders[robot]
            if found_order is None:
                found_order = quick_order(problem, robot, tasks)
                self.quick_tours += 1
            routes.append(tuple(int(t) for t in tasks[found_order]))
        return Solution(tuple(routes))


def quick_order(problem: Problem, robot: int, tasks: np.ndarray) -> np.ndarray:
    """A cheap order of ``tasks`` for ``robot`` (a permutation of their positions), for a tour
    LKH has no time for: the nearest-neighbour tour from the robot's start (on coordinates one
    vectorised step per task, O(k^2) arithmetic in O(k) memory: about a millisecond at 100
    tasks; on a travel-cost matrix on the tour's cost block)."""
    k = len(tasks)
    if k < 3:
        return np.arange(k)
    if problem.costs is not None:
        if k > QUICK_ORDER_MATRIX_TASKS:
            return np.arange(k)
        nodes = np.concatenate([[problem.num_tasks + robot], tasks])
        block = problem.node_distances(nodes[:, None], nodes[None, :])
        return nearest_neighbour_order(np.asarray(block))
    x = problem.tasks[tasks, 0].astype(np.float64)
    y = problem.tasks[tasks, 1].astype(np.float64)
    left = np.arange(k)  # positions not visited yet
    order = np.empty(k, dtype=np.int64)
    here_x, here_y = float(problem.depots[robot, 0]), float(problem.depots[robot, 1])
    for step in range(k):
        gap = (x[left] - here_x) ** 2 + (y[left] - here_y) ** 2
        nearest = int(np.argmin(gap))
        chosen = int(left[nearest])
        order[step] = chosen
        here_x, here_y = float(x[chosen]), float(y[chosen])
        left = np.delete(left, nearest)
    return order
