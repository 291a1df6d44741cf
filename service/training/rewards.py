"""Rewards: the objective of eq. 10 on allocations routed by the same LKH routing as serving,
on the problem's own metric (durations, ends, matrices; ``route_values``).

Routing dominates the cost of a training step (one TSP per robot per sampled allocation), so
the instances of a batch are routed in a pool of worker processes, one per core.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Sequence

import numpy as np

from ..core.objective import Objective
from ..core.problem import Problem
from ..heuristics import shipments
from ..routing.lkh import LKHSolver
from ..routing.protocol import route_assignment

#: What the shipment plan's insertion minimises (the served default).
_PLAN_OBJECTIVE = Objective()

_worker_solver: LKHSolver | None = None


def reward_solver(max_trials: int | None) -> LKHSolver:
    """The serving LKH settings, or the same with another MAX_TRIALS."""
    return LKHSolver() if max_trials is None else LKHSolver(max_trials=max_trials)


def _init_worker(max_trials: int | None) -> None:
    global _worker_solver
    _worker_solver = reward_solver(max_trials)


def route_lengths(
    depots: np.ndarray, tasks: np.ndarray, assignments: np.ndarray, solver: LKHSolver
) -> np.ndarray:
    """(K, m) tour lengths of K allocations of one instance."""
    problem = Problem(depots, tasks)
    return np.stack([route_assignment(problem, a, solver).lengths(problem) for a in assignments])


def route_values(
    problem: Problem, assignments: np.ndarray, solver: LKHSolver
) -> tuple[np.ndarray, np.ndarray]:
    """(K, m) what eq. 10 is taken over for each of K allocations (tour lengths for the
    paper's problem; durations, start to end, with speeds, service times, ends or a matrix;
    end times with windows or shifts) and (K,) a penalty for the rules the plain routing
    breaks, which the served repair would fix by moving or dropping tasks: every unit of
    distance or duration beyond a robot's limit, and per missed window or late shift end the
    longest route's value over the number of tasks. Cheap on purpose: no repair, no search;
    shipments and capacities are planned as the fast path plans them (the same penalty per
    task left out), since a plain tour would break their precedence and loads."""
    rules = problem.constraints
    values, penalties = [], []
    for assignment in assignments:
        penalty = 0.0
        if rules.loaded:
            # shipments and capacities: planned as served (``heuristics.shipments.plan``: a
            # shipment on its pickup's robot, precedence, what breaks a capacity re-inserted
            # where it fits); every task left out costs the longest route's value over n
            solution = shipments.plan(problem, assignment, solver, _PLAN_OBJECTIVE)
            left_out = len(solution.unassigned(problem.num_tasks))
        else:
            solution = route_assignment(problem, assignment, solver)
            left_out = 0
        if rules.timed:
            schedules = solution.schedules(problem)
            value = np.array([s.end_time for s in schedules])
            broken = sum(len(s.missed) + int(s.overtime) for s in schedules)
            penalty += float(value.max(initial=0.0)) * broken / max(problem.num_tasks, 1)
        elif rules.trivial and problem.distances is None:
            value = solution.lengths(problem)
        else:
            value = solution.durations(problem)
        if left_out:
            penalty += float(value.max(initial=0.0)) * left_out / max(problem.num_tasks, 1)
        if rules.has_limits:
            lengths = solution.lengths(problem)
            durations = solution.durations(problem)
            for used, limit in ((lengths, rules.max_distance), (durations, rules.max_duration)):
                finite = np.isfinite(limit)
                penalty += float(np.maximum(used[finite] - limit[finite], 0.0).sum())
        values.append(value)
        penalties.append(penalty)
    return np.stack(values), np.asarray(penalties)


def _route_job(job: tuple[Problem, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    problem, assignments = job
    assert _worker_solver is not None, "the pool initializer sets the worker's solver"
    return route_values(problem, assignments, _worker_solver)


class RewardComputer:
    """Objective values of allocations; ``workers = 0`` routes in this process."""

    def __init__(self, objective: Objective, workers: int = 0, max_trials: int | None = None):
        self.objective = objective
        self.max_trials = max_trials
        self._pool = None
        self._solver = reward_solver(max_trials)
        if workers > 0:
            context = multiprocessing.get_context("spawn")  # no fork after torch threads
            self._pool = context.Pool(workers, initializer=_init_worker, initargs=(max_trials,))

    def costs(
        self, problems: Sequence[Problem], assignments: Sequence[np.ndarray]
    ) -> list[np.ndarray]:
        """For each problem, the objective of each of its allocations (array of shape (K,))."""
        jobs = [(p, np.atleast_2d(a)) for p, a in zip(problems, assignments)]
        if self._pool is not None:
            routed = self._pool.map(_route_job, jobs, chunksize=1)
        else:
            routed = [route_values(*job, self._solver) for job in jobs]
        return [self.objective.batch(values) + penalty for values, penalty in routed]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.terminate()
            self._pool = None
