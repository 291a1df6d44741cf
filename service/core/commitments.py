"""Committed work: tasks already given to a robot, first on its route in their order.

A robot driving to task ``c1`` with ``c2`` promised next must do ``c1, c2`` before anything
else. Instead of teaching every move to leave such a prefix alone, the planner solves the
*rest* of the problem: each robot with committed tasks starts, in the reduced problem, where
its last committed task is, at the earliest time it can leave it (its shift start plus the
committed chain, timed through the windows), with its range and duration limit reduced by
what the chain uses. The reduced problem's plans are exactly the original's plans that begin
with the chains (lengths, durations, windows and shifts add up the same way: a robot that
leaves each stop as early as it can is never later anywhere), so nothing downstream can
remove or reorder a committed task, and ``expand`` puts the chains back in front.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .constraints import within
from .errors import InvalidProblemError
from .problem import Problem
from .segments import forward_pass
from .solution import Solution
from .travel import TravelCosts


@dataclass(frozen=True)
class Reduced:
    """The problem without the committed tasks; ``kept[i]``: original index of task ``i``."""

    problem: Problem
    kept: np.ndarray
    chains: tuple[tuple[int, ...], ...]

    def expand(self, solution: Solution) -> Solution:
        """The original plan: each robot's chain, then its planned route (original indices)."""
        kept = self.kept.tolist()
        return Solution(
            tuple(
                chain + tuple(kept[t] for t in route)
                for chain, route in zip(self.chains, solution.routes, strict=True)
            )
        )

    def to_reduced(self, tasks: Sequence[int]) -> list[int]:
        """Original task indices among the kept ones, as reduced indices (others dropped)."""
        index = {int(t): k for k, t in enumerate(self.kept.tolist())}
        return [index[int(t)] for t in tasks if int(t) in index]


def check_chains(problem: Problem, chains: Sequence[Sequence[int]]) -> None:
    """A task committed twice, an unknown index, or a robot without the skills: an error at
    ``/committed/robot/position``."""
    n = problem.num_tasks
    rules = problem.constraints
    if rules.loaded and any(chains):
        # the reduced problem would start robots with loads on board and half shipments
        raise InvalidProblemError(
            "committed tasks are not supported together with shipments or capacities",
            field="/committed",
        )
    if len(chains) != problem.num_robots:
        raise InvalidProblemError(
            f"committed must have one list per robot ({problem.num_robots})", field="/committed"
        )
    owner: dict[int, tuple[int, int]] = {}
    for robot, chain in enumerate(chains):
        for position, task in enumerate(chain):
            pointer = f"/committed/{robot}/{position}"
            if not (0 <= int(task) < n):
                raise InvalidProblemError(f"committed task {task} is unknown", field=pointer)
            if int(task) in owner:
                first = owner[int(task)]
                raise InvalidProblemError(
                    f"task {task} is already committed at /committed/{first[0]}/{first[1]}",
                    field=pointer,
                )
            owner[int(task)] = (robot, position)
            if not rules.allowed[int(task), robot]:
                raise InvalidProblemError(
                    f"robot {robot} lacks a skill committed task {task} needs", field=pointer
                )


def reduce(problem: Problem, chains: Sequence[Sequence[int]]) -> Reduced:
    """See the module docstring; the chains must pass ``check_chains``. A chain that misses a
    window or breaks its robot's shift or limits is an error at its pointer."""
    check_chains(problem, chains)
    n, m = problem.num_tasks, problem.num_robots
    rules = problem.constraints
    fixed = tuple(tuple(int(t) for t in chain) for chain in chains)
    committed = np.zeros(n, dtype=bool)
    for chain in fixed:
        committed[list(chain)] = True
    kept = np.flatnonzero(~committed)
    starts = problem.depots.copy()
    start_nodes = n + np.arange(m)  # node whose location each robot leaves from
    shift = rules.shift.copy()
    max_distance = rules.max_distance.copy()
    max_duration = rules.max_duration.copy()
    for robot, chain in enumerate(fixed):
        if not chain:
            continue
        path = np.array([n + robot, *chain], dtype=np.int64)
        legs = problem.node_distances(path[:-1], path[1:])
        lengths = (
            legs if problem.distances is None else problem.distances.between(path[:-1], path[1:])
        )
        times = np.concatenate([legs * rules.inverse_speed[robot], [0.0]])
        tasks = np.asarray(chain, dtype=np.int64)
        _, _, leave, missed = forward_pass(
            times, rules.service_time[tasks], rules.time_windows, tasks, float(shift[robot, 0])
        )
        if missed:
            raise InvalidProblemError(
                f"robot {robot} cannot start committed task {chain[missed[0]]} inside one of "
                "its windows",
                field=f"/committed/{robot}/{missed[0]}",
            )
        used_time = leave - float(shift[robot, 0])
        used_length = float(lengths.sum())
        if not within(leave, shift[robot, 1]) or not within(used_time, max_duration[robot]):
            raise InvalidProblemError(
                f"robot {robot}'s committed tasks alone end its shift or duration limit",
                field=f"/committed/{robot}",
            )
        if not within(used_length, max_distance[robot]):
            raise InvalidProblemError(
                f"robot {robot}'s committed tasks alone exceed its max_distance",
                field=f"/committed/{robot}",
            )
        last = chain[-1]
        starts[robot] = problem.tasks[last]
        start_nodes[robot] = last
        shift[robot, 0] = leave
        # what is left of the limits (a hair above 0 when the chain used them up exactly)
        tiny = np.finfo(np.float64).tiny
        max_distance[robot] = max(max_distance[robot] - used_length, tiny)
        max_duration[robot] = max(max_duration[robot] - used_time, tiny)
    every_window = rules.window_lists()
    window_rows = [every_window[task] for task in kept.tolist()]
    reduced_rules = type(rules)(
        m,
        len(kept),
        speed=rules.speed,
        max_distance=max_distance,
        max_duration=max_duration,
        robot_skills=rules.robot_skills,
        service_time=rules.service_time[kept],
        task_skills=rules.task_skills[kept],
        priority=rules.priority[kept],
        time_windows=window_rows if rules.has_windows else None,
        shift=shift,
        previous_robot=rules.previous_robot[kept],
        reassignment_cost=rules.reassignment_cost,
    )
    nodes = np.concatenate([kept, start_nodes])

    def moved(costs: TravelCosts | None) -> TravelCosts | None:
        if costs is None:
            return None
        arrivals = np.concatenate([costs.arrivals[kept], costs.arrivals[n:]])
        return TravelCosts(costs.matrix, costs.locations[nodes], arrivals)

    reduced = Problem(
        starts,
        problem.tasks[kept],
        moved(problem.costs),
        ends=problem.ends,
        open_tour=problem.open_tour,
        constraints=reduced_rules,
        distances=moved(problem.distances),
    )
    return Reduced(reduced, kept, fixed)
