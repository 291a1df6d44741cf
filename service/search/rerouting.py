"""Re-routing tours with the tour solver (LKH), planned against the deadline.

LKH is far better than 2-opt / or-opt on long tours but costs ~0.5 ms at 10 stops, ~60 ms at
100 and seconds at 500 (roughly quadratic), so it is called only on routes whose task set it
has not seen yet, longest first, and only when its predicted time fits before the deadline.
The prediction is ``rate * stops^2`` with ``rate`` learnt from the calls made so far (the
larger of a slow running average and the last observation, so a loaded machine is noticed
at once). Results are cached by (depot location, task set): ruin-and-recreate rebuilds the
same routes again and again. Tasks that share a location are one stop for the tour solver
(``routing.coincident``), so the time model counts distinct locations.

A routing failure (the isolated solver's worker crashed or hung: ``RoutingError``) costs only
the re-routing: the route keeps its current order, the failure is counted in ``failures`` (the
run's statistics carry it; the service exports it as ``gnpn_search_routing_failures_total``) and
this run makes no further solver calls, so the search still returns its best valid solution.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from ..core.errors import RoutingError
from ..core.problem import Problem
from ..routing.protocol import TourSolver, order_tasks
from .state import SearchState, tour_groups
from .tour import route_length

#: Seconds per stop^2 before anything was measured (LKH through elkai, one core).
INITIAL_RATE = 8e-6
#: Fixed cost per call (process round trip of an isolated solver, parsing).
CALL_OVERHEAD_S = 0.0005
#: A call is made only if ``SAFETY`` times its predicted duration fits before the deadline.
SAFETY = 2.0
#: Only calls on tours at least this long teach the rate.
LEARN_MIN_STOPS = 16
#: The rate never drops below this (a floor against a run of lucky timings).
MIN_RATE = 2e-6
#: Tours of at most 3 stops are ordered in closed form; no need to ask the solver.
TRIVIAL_STOPS = 3


class Rerouter:
    def __init__(
        self,
        problem: Problem,
        tour_solver: TourSolver,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.problem = problem
        self.tour_solver = tour_solver
        self.clock = clock  # what the deadlines are read against (a test injects its own)
        # robots with the same start and end have the same tours (speed does not matter)
        self.depot_group = tour_groups(problem)
        if problem.costs is not None:  # locations are the matrix's own indices
            n = problem.num_tasks
            self.task_location = np.asarray(problem.costs.locations[:n])
        else:
            # The location of every task: coincident tasks are one stop for the tour solver.
            _, location = np.unique(problem.tasks.reshape(-1, 2), axis=0, return_inverse=True)
            self.task_location = np.asarray(location).reshape(-1)
        self.cache: dict[tuple[int, frozenset[int]], np.ndarray] = {}
        self.rate = INITIAL_RATE
        self.seconds = 0.0
        self.calls = 0
        self.failures = 0  # RoutingErrors contained; after one, no more solver calls
        self.last_failure: str | None = None

    def key(self, robot: int, sequence: np.ndarray) -> tuple[int, frozenset[int]]:
        return int(self.depot_group[robot]), frozenset(sequence.tolist())

    def stops(self, sequence: np.ndarray) -> int:
        """Distinct locations among the tasks of ``sequence``: what the tour solver orders."""
        if len(sequence) < 2:
            return len(sequence)
        return len(np.unique(self.task_location[np.asarray(sequence, dtype=np.int64)]))

    def predict(self, stops: int | np.ndarray) -> float:
        """Predicted seconds of one call: ``stops`` is a count or a route's task sequence."""
        count = stops if isinstance(stops, int) else self.stops(stops)
        return self.rate * count * count + CALL_OVERHEAD_S

    def known(self, robot: int, sequence: np.ndarray) -> bool:
        return len(sequence) <= TRIVIAL_STOPS or self.key(robot, sequence) in self.cache

    def reroute(
        self, state: SearchState, robots: list[int], stop: float, budget: float | None = None
    ) -> list[int]:
        """LKH the given routes of ``state`` (in this order of priority) as far as time allows;
        keep each new order when it is shorter. Returns the robots whose route changed."""
        geometry = state.geometry
        changed: list[int] = []
        wanted = []
        for robot in robots:
            sequence = state.sequences[robot]
            if len(sequence) <= TRIVIAL_STOPS:
                continue
            cached = self.cache.get(self.key(robot, sequence))
            if cached is not None:
                if not np.array_equal(cached, sequence):
                    depot = state.num_tasks + robot
                    shorter = route_length(geometry, depot, cached) < state.travel[robot] - 1e-12
                    if shorter and state.route_fits(robot, cached):
                        state.set_route(robot, cached)
                        changed.append(robot)
                continue
            wanted.append(robot)
        # one call per route, each planned with the latest rate: a batch planned as a whole
        # would overrun by all of its calls at once when the machine slows down
        spent = 0.0
        for robot in wanted:
            if self.failures:
                break  # the solver failed in this run: keep the orders we have
            sequence = state.sequences[robot]
            stops = self.stops(sequence)
            cost = self.predict(stops)
            if self.clock() + SAFETY * cost > stop:
                break
            if budget is not None and spent + cost > budget:
                break
            began = self.clock()
            try:
                order = order_tasks(self.problem, self.tour_solver, [(robot, sequence)])[0]
            except RoutingError as exc:
                self.failures += 1
                self.last_failure = str(exc)
                self.seconds += self.clock() - began
                break
            elapsed = self.clock() - began
            spent += elapsed
            self.learn(elapsed, stops)
            candidate = self.arrange(robot, sequence, np.asarray(order, dtype=np.int64))
            depot = state.num_tasks + robot
            better = route_length(geometry, depot, candidate) < state.travel[robot] - 1e-12
            better = better and state.route_fits(robot, candidate)
            self.cache[self.key(robot, sequence)] = candidate if better else sequence
            if better:
                state.set_route(robot, candidate)
                changed.append(robot)
        return changed

    def arrange(self, robot: int, sequence: np.ndarray, order: np.ndarray) -> np.ndarray:
        """The route the tour solver's ``order`` of ``sequence`` proposes (kept only when
        shorter and within the rules)."""
        return sequence[order]

    def learn(self, elapsed: float, stops: int) -> None:
        """Count one call of ``elapsed`` seconds on ``stops`` stops and update the rate."""
        self.seconds += elapsed
        self.calls += 1
        if stops < LEARN_MIN_STOPS:  # tiny tours time the call overhead, not the quadratic
            return
        self._update(max(elapsed - CALL_OVERHEAD_S, 0.0) / (stops * stops))

    def learn_chunk(self, elapsed: float, squares: int, tours: int) -> None:
        """The same for one call on ``tours`` tours whose stop counts squared sum to
        ``squares``."""
        self.seconds += elapsed
        self.calls += 1
        if squares < LEARN_MIN_STOPS * LEARN_MIN_STOPS:
            return
        self._update(max(elapsed - CALL_OVERHEAD_S * tours, 0.0) / squares)

    def _update(self, observed: float) -> None:
        # the larger of a slow average and the last observation: a slowdown counts at once
        average = 0.7 * self.rate + 0.3 * observed
        self.rate = max(average, observed, MIN_RATE)
