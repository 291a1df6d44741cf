"""The routing protocol: order one robot's tasks into a closed tour from its depot."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from functools import lru_cache
from typing import Protocol, runtime_checkable

import numpy as np

from ..core.errors import RoutingError
from ..core.problem import Problem
from ..core.solution import Solution


@runtime_checkable
class TourSolver(Protocol):
    """Orders the stops of one robot; ``order(depot, stops)`` is a permutation of ``range(k)``.

    The tour is depot -> stops[order[0]] -> ... -> stops[order[-1]] -> depot.
    """

    name: str

    def order(self, depot: np.ndarray, stops: np.ndarray) -> np.ndarray: ...

    def order_many(
        self, tours: Sequence[tuple[np.ndarray, np.ndarray]]
    ) -> list[np.ndarray]: ...


#: Tours of up to this many stops are solved exactly by enumeration (6 stops: 360 tours, about
#: 30 us, several times cheaper than one LKH call, and exact).
EXACT_MAX_STOPS = 6


@lru_cache(maxsize=EXACT_MAX_STOPS + 1)
def _closed_tours(num_stops: int) -> np.ndarray:
    """Every distinct closed tour depot -> stops -> depot as node rows ``[0, ..., 0]``.

    A tour and its reverse have the same length, so only permutations whose first stop has a
    lower index than the last are kept (half of them).
    """
    rows = [
        (0, *(stop + 1 for stop in perm), 0)
        for perm in itertools.permutations(range(num_stops))
        if perm[0] <= perm[-1]
    ]
    tours = np.array(rows, dtype=np.int64)
    tours.setflags(write=False)
    return tours


def closed_form_order(depot: np.ndarray, stops: np.ndarray) -> np.ndarray | None:
    """The optimal order of tiny tours (at most ``EXACT_MAX_STOPS``), or None when larger.

    With 0, 1 or 2 stops every order has the same length; up to ``EXACT_MAX_STOPS`` stops all
    distinct tours are compared exactly (ties go to the lexicographically first order).
    """
    k = len(stops)
    if k <= 2:
        return np.arange(k)
    if k > EXACT_MAX_STOPS:
        return None
    nodes = np.concatenate([np.asarray(depot, dtype=np.float64)[None], stops])
    delta = nodes[:, None, :] - nodes[None, :, :]
    distances = np.hypot(delta[..., 0], delta[..., 1])
    tours = _closed_tours(k)
    lengths = distances[tours[:, :-1], tours[:, 1:]].sum(axis=1)
    return tours[int(np.argmin(lengths)), 1:-1] - 1


def as_tour_arrays(depot, stops) -> tuple[np.ndarray, np.ndarray]:
    """The depot as ``(2,)`` and the stops as ``(k, 2)`` float arrays."""
    return (
        np.asarray(depot, dtype=np.float64),
        np.asarray(stops, dtype=np.float64).reshape(-1, 2),
    )


def unit_frame(depot: np.ndarray, stops: np.ndarray) -> np.ndarray | None:
    """Depot then stops, shifted and scaled into the unit box; None when all coincide.

    The same frame for every unit, so metres, kilometres and the unit square give the same
    tour. Dividing by the extent (rather than multiplying by its inverse) keeps subnormal
    extents finite.
    """
    nodes = np.concatenate([depot[None], stops])
    low = nodes.min(axis=0)
    extent = float((nodes.max(axis=0) - low).max())
    if extent == 0.0:
        return None
    return (nodes - low) / extent


class OrderEachTour:
    """``order_many`` for solvers that order one tour at a time in this process."""

    def order_many(self, tours) -> list[np.ndarray]:
        return [self.order(depot, stops) for depot, stops in tours]


def route_assignment(problem: Problem, assignment: np.ndarray, solver: TourSolver) -> Solution:
    """One TSP per robot: ``assignment[i]`` is the robot of task ``i``."""
    assignment = np.asarray(assignment, dtype=np.int64)
    members = [np.flatnonzero(assignment == robot) for robot in range(problem.num_robots)]
    # One call for all tours, so an out-of-process solver pays one round trip per allocation.
    orders = solver.order_many(
        [(problem.depots[robot], problem.tasks[tasks]) for robot, tasks in enumerate(members)]
    )
    if len(orders) != len(members):
        raise RoutingError(f"{solver.name} returned {len(orders)} tours for {len(members)} robots")
    routes = []
    for tasks, order in zip(members, orders, strict=True):
        order = np.asarray(order, dtype=np.int64)
        if len(order) != len(tasks) or not np.array_equal(np.sort(order), np.arange(len(tasks))):
            raise RoutingError(f"{solver.name} returned an order that is not a permutation")
        routes.append(tuple(int(t) for t in tasks[order]))
    return Solution(tuple(routes))
