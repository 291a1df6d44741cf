"""Rewards: the objective of eq. 10 on allocations routed by the same LKH routing as serving.

Routing dominates the cost of a training step (one TSP per robot per sampled allocation), so
the instances of a batch are routed in a pool of worker processes, one per core.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Sequence

import numpy as np

from ..core.objective import Objective
from ..core.problem import Problem
from ..routing.lkh import LKHSolver
from ..routing.protocol import route_assignment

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


def _route_job(job: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
    depots, tasks, assignments = job
    assert _worker_solver is not None, "the pool initializer sets the worker's solver"
    return route_lengths(depots, tasks, assignments, _worker_solver)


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
        jobs = [(p.depots, p.tasks, np.atleast_2d(a)) for p, a in zip(problems, assignments)]
        if self._pool is not None:
            lengths = self._pool.map(_route_job, jobs, chunksize=1)
        else:
            lengths = [route_lengths(*job, self._solver) for job in jobs]
        return [self.objective.batch(block) for block in lengths]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.terminate()
            self._pool = None
