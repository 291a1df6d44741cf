"""Repair: any routed allocation made feasible, and a construction that is feasible from the start.

The policy and the non-learned allocators propose allocations from geometry alone: they know
nothing of skills or limits. ``repair`` turns such a proposal into a plan that breaks no rule,
changing as little as it can:

1. every task on a robot without its skills is taken out;
2. every route over its robot's distance or duration limit gives up tasks until it fits:
   lowest priority first, and within a priority the task whose removal saves the most time
   (so that as few tasks as possible leave);
3. the tasks taken out, highest priority first, go back in at the feasible position where the
   objective grows least (any robot); what fits nowhere is left out;
4. the routes that changed are polished with 2-opt / or-opt and, given a tour solver, routed
   again with it (each new order kept only when shorter, so the plan stays feasible).

``construct`` is step 3 alone from empty routes (cheapest insertion, far tasks first), then
step 4 for every route: the constraint-aware start that competes with the repaired proposals.
"""

from __future__ import annotations

import numpy as np

from ..core.constraints import within
from ..core.objective import Objective
from ..core.problem import Problem
from ..core.segments import forward_pass
from ..core.solution import Solution
from ..routing.protocol import TourSolver
from .local_search import LocalSearch
from .rerouting import Rerouter
from .state import Geometry, SearchState

#: Rounds of "shorten the changed tours, insert the left-out tasks again" at most.
FILL_ROUNDS = 4


def _search(geometry: Geometry) -> LocalSearch:
    # insertion and polishing need no neighbour lists
    empty = np.zeros((geometry.num_tasks, 0), dtype=np.int64)
    return LocalSearch(geometry, empty, np.random.default_rng(0))


def repair(
    problem: Problem,
    solution: Solution,
    objective: Objective,
    geometry: Geometry | None = None,
    tour_solver: TourSolver | None = None,
) -> Solution:
    """The feasible plan closest to ``solution`` (see the module docstring)."""
    geometry = geometry or Geometry(problem)
    state = SearchState(geometry, objective, solution)
    changed = np.zeros(problem.num_robots, dtype=bool)
    if geometry.has_skills:
        for robot in range(problem.num_robots):
            sequence = state.sequences[robot]
            keep = geometry.allowed[sequence, robot]
            if not keep.all():
                state.unroute(sequence[~keep])
                state.set_route(robot, sequence[keep])
                changed[robot] = True
    if geometry.timed:
        for robot in range(problem.num_robots):
            changed[robot] |= _time_order(state, robot)
    if geometry.has_limits or geometry.timed:
        for robot in range(problem.num_robots):
            changed[robot] |= _shed(state, robot)
    search = _search(geometry)
    if not geometry.constrained:
        # a partial plan (the previous routes without the new tasks): every task fits
        # somewhere, at the cheapest place, highest priority and farthest first
        for task in _insertion_order(geometry, state.pool()).tolist():
            changed[search.insert_cheapest(state, task, blink=0.0)] = True
    search.insert_pool(state, changed, deadline=np.inf)
    _finish(problem, state, search, np.flatnonzero(changed).tolist(), tour_solver)
    return state.to_solution()


def _insertion_order(geometry: Geometry, tasks: np.ndarray) -> np.ndarray:
    """Highest priority first, then the farthest from every depot."""
    if len(tasks) == 0:
        return tasks
    n, m = geometry.num_tasks, geometry.num_robots
    far = geometry.distance(n + np.arange(m)[None, :], tasks[:, None]).min(axis=1)
    return tasks[np.lexsort((-far, geometry.priority_rank[tasks]))]


def _finish(
    problem: Problem,
    state: SearchState,
    search: LocalSearch,
    robots: list[int],
    tour_solver: TourSolver | None,
) -> None:
    """Polish and re-route the changed tours; the room that frees may take left-out tasks, so
    insert again while any goes in (then polish those routes in turn)."""
    # LKH orders a plain TSP: with windows its tour is rarely feasible and ends no earlier,
    # so timed routes keep their order and are polished by the filtered 2-opt / or-opt only
    timed = problem.constraints.timed
    rerouter = Rerouter(problem, tour_solver) if tour_solver is not None and not timed else None
    for _ in range(FILL_ROUNDS):
        for robot in robots:
            search.polish(state, robot, state.sequences[robot], deadline=np.inf)
        if rerouter is not None and robots:
            rerouter.reroute(state, robots, stop=np.inf)
        if len(state.pool()) == 0:
            return
        grown = np.zeros(problem.num_robots, dtype=bool)
        if not search.insert_pool(state, grown, deadline=np.inf):
            return
        robots = np.flatnonzero(grown).tolist()


def construct(
    problem: Problem,
    objective: Objective,
    geometry: Geometry | None = None,
    tour_solver: TourSolver | None = None,
) -> Solution:
    """Cheapest insertion from empty routes, highest priority and farthest tasks first."""
    geometry = geometry or Geometry(problem)
    empty = Solution(tuple(() for _ in range(problem.num_robots)))
    state = SearchState(geometry, objective, empty)
    n, m = problem.num_tasks, problem.num_robots
    tasks = np.arange(n)
    far = geometry.distance(n + np.arange(m)[None, :], tasks[:, None]).min(axis=1)
    if geometry.timed:
        # with windows, in the order they close (a late window can still be met after an
        # early one is placed; the reverse is what leaves tasks out)
        order = np.lexsort((-far, geometry.windows[:, 0, 1], geometry.priority_rank))
    else:
        order = np.lexsort((-far, geometry.priority_rank))
    search = _search(geometry)
    for task in tasks[order].tolist():
        search.insert_cheapest(state, task, blink=0.0)
    _finish(problem, state, search, list(range(m)), tour_solver)
    return state.to_solution()


def _time_order(state: SearchState, robot: int) -> bool:
    """A route that breaks windows in its tour order (LKH's, which knows no time) is tried in
    the order of its windows' opening times instead; the order that misses fewer windows
    (then ends earlier) is kept. True if the route changed."""
    if np.isfinite(state.durations[robot]) or state.sizes[robot] < 2:
        return False
    sequence = state.sequences[robot]
    windows = state.geometry.windows[sequence, 0]
    by_time = sequence[np.lexsort((windows[:, 1], windows[:, 0]))]
    if state.sequence_timing(robot, by_time) < state.sequence_timing(robot, sequence):
        state.set_route(robot, by_time)
        return True
    return False


def _shed_timed(
    state: SearchState, robot: int, sequence: np.ndarray, before: np.ndarray, after: np.ndarray
) -> None:
    """Take one task out of a timed route that breaks a window, its shift or its duration
    limit: the lowest priority whose removal makes the route feasible, ending earliest; when
    no single removal does, the first task whose window is missed (else the last task)."""
    geometry = state.geometry
    n = state.num_tasks
    k = len(sequence)
    follower = np.where(after >= n, -1, after)
    ends = state.timed_ends(
        np.full(k, robot), before, np.full((k, 1), -1, dtype=np.int64), follower
    )
    fits = geometry.fits(np.full(k, robot), np.zeros(k), ends)
    if fits.any():
        rank = np.where(fits, geometry.priority_rank[sequence], -1)
        pick = int(np.lexsort((np.where(fits, ends, np.inf), -rank))[0])
    else:
        legs = geometry.distance(before, sequence) * geometry.inverse_speed[robot]
        legs = np.concatenate([legs, [0.0]])  # the way to the end decides no window
        missed = forward_pass(
            legs,
            geometry.service[sequence],
            geometry.windows,
            sequence,
            float(geometry.shift_start[robot]),
        )[3]
        pick = missed[0] if missed else k - 1
    state.unroute(sequence[pick : pick + 1])
    state.set_route(robot, np.delete(sequence, pick))


def _shed(state: SearchState, robot: int) -> bool:
    """Take tasks out of ``robot``'s route until it is within its limits; True if any left."""
    geometry = state.geometry
    depot = state.num_tasks + robot
    one = np.array([robot])
    shed = False
    while (
        state.sizes[robot]
        and not geometry.fits(one, state.route_lengths()[one], state.durations[one])[0]
    ):
        sequence = state.sequences[robot]
        before = np.concatenate([[depot], sequence[:-1]])
        after = np.concatenate([sequence[1:], [depot]])
        if geometry.timed and not within(
            state.route_lengths()[robot], geometry.max_distance[robot]
        ):
            pass  # a distance limit is broken: shed for it below, as without windows
        elif geometry.timed:
            _shed_timed(state, robot, sequence, before, after)
            shed = True
            continue
        # the saving on the limit that is broken: length (its own metric when the distances
        # are kept apart from the travel times), else duration
        too_long = not within(state.route_lengths()[robot], geometry.max_distance[robot])
        d = state.length_metric()[0] if too_long else geometry.distance
        saving = d(before, sequence) + d(sequence, after) - d(before, after)
        if not too_long:
            saving = saving * geometry.inverse_speed[robot] + geometry.service[sequence]
        # lowest priority first (highest rank), then the biggest saving
        pick = int(np.lexsort((-saving, -geometry.priority_rank[sequence]))[0])
        state.unroute(sequence[pick : pick + 1])
        state.set_route(robot, np.delete(sequence, pick))
        shed = True
    return shed
