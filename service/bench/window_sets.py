"""Seeded time-window families, drawn around a feasible reference schedule.

A family starts from a plain instance (``core.generators`` or a warehouse map) and a
reference plan of it (the sweep allocation routed by the given tour solver): every window is
placed so that the reference plan's own service start lies inside it, so every instance has
a plan that serves every task (no family is infeasible by construction), and how hard it is
comes from the window widths:

* ``narrow``: each window is 10 % of the reference horizon (its latest end) wide;
* ``wide``: 40 %;
* ``shifts``: robots start between 0 and 10 % of the horizon and must be back by their
  reference end plus 10 % of the horizon; the tasks get wide windows;
* ``mixed``: service times (0-2 % of the horizon's scale) and speeds (0.7-1.4) drawn first,
  then shifts and, for half of the tasks, two windows (one around the reference start, one
  elsewhere in the horizon), narrow.

The windows are placed uniformly at random around the reference start (seeded), not centred
on it, so the reference start is no special point of its window.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.constraints import Constraints
from ..core.problem import Problem
from ..core.solution import Solution
from ..heuristics.allocators import sweep_allocation
from ..routing.protocol import TourSolver, route_assignment

FAMILIES = ("narrow", "wide", "shifts", "mixed")
WIDTH = {"narrow": 0.10, "wide": 0.40, "shifts": 0.40, "mixed": 0.10}


@dataclass(frozen=True)
class WindowedInstance:
    family: str
    problem: Problem
    #: the plan every window was drawn around (it keeps every window and shift)
    reference: Solution


def _with_rules(problem: Problem, rules: Constraints) -> Problem:
    return problem.with_constraints(rules)


def windowed(problem: Problem, family: str, tour_solver: TourSolver, seed: int) -> WindowedInstance:
    """The ``family`` version of ``problem`` (see the module docstring)."""
    if family not in FAMILIES:
        raise ValueError(f"unknown window family {family!r}; choose from {FAMILIES}")
    rng = np.random.default_rng(seed)
    n, m = problem.num_tasks, problem.num_robots
    base = problem.constraints
    if family == "mixed":
        reference = route_assignment(problem, sweep_allocation(problem), tour_solver)
        scale = float(reference.lengths(problem).max(initial=1.0))
        base = base.replaced(
            service_time=rng.uniform(0.0, 0.02 * scale, n), speed=rng.uniform(0.7, 1.4, m)
        )
        problem = _with_rules(problem, base)
    reference = route_assignment(problem, sweep_allocation(problem), tour_solver)
    horizon = max(float(reference.durations(problem).max(initial=0.0)), 1e-9)
    shift = np.zeros((m, 2))
    shift[:, 1] = np.inf
    if family in ("shifts", "mixed"):
        shift[:, 0] = rng.uniform(0.0, 0.1 * horizon, m)
        timed = _with_rules(problem, base.replaced(shift=shift))
        ends = np.array([s.end_time for s in reference.schedules(timed)])
        shift[:, 1] = ends + 0.1 * horizon
    timed = _with_rules(problem, base.replaced(shift=shift))
    starts = np.zeros(n)
    for robot, schedule in enumerate(reference.schedules(timed)):
        starts[list(reference.routes[robot])] = schedule.service_starts
    width = WIDTH[family] * horizon
    windows: list[list[list[float]]] = []
    for task in range(n):
        low = max(0.0, starts[task] - rng.uniform(0.0, width))
        row = [[low, low + width]]
        if family == "mixed" and rng.random() < 0.5:
            other = rng.uniform(0.0, 1.5 * horizon)
            if other > low + 2 * width:
                row.append([other, other + width])
            elif other + width < low:
                row.insert(0, [other, other + width])
        windows.append(row)
    rules = base.replaced(time_windows=windows, shift=shift)
    result = _with_rules(problem, rules)
    return WindowedInstance(family, result, reference)
