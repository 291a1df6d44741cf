"""Seeded instance sets with what real fleets add: speeds, service times, a range limit, open
tours, chargers as route ends, skills (``service.core.constraints``).

Every instance starts as the paper's: one depot and ``n`` tasks uniform in the unit square,
drawn in that order from the instance's own child of ``SeedSequence(seed)`` (so instance ``k``
of a set depends only on the seed and ``k``); the same generator then draws what the kind adds:

* ``speeds``: robot speeds uniform in [0.5, 2] (distance units per time unit);
* ``service``: service times uniform in [0, 2 x the mean nearest-neighbour leg], the mean over
  the tasks of the distance to the nearest other task (about 0.05 at n = 100): per task the
  time of a typical leg between neighbours, so service is comparable to travel;
* ``range``: every robot's ``max_distance`` is 1.1 x the longest route of the instance's
  unconstrained reference answer, the deterministic fast path of the non-learned baseline
  (sweep + LKH with its fixed seed, no search): that answer is a feasible plan of the set's
  problem, so a plan serving every task exists, and the limit is tight;
* ``open``: every robot's route ends at its last task (no way back);
* ``start-end``: every robot starts at the depot and ends at its own charger, a point uniform
  in the unit square;
* ``skills``: two skills; a few robots (``max(2, m // 3)``) hold skills, skill ``s`` at
  least by skilled robot ``s mod k`` and each other pair with probability 0.3; a task needs
  one skill (uniform) with probability 0.2, else none.

Every set has a plan that serves every task within its rules: the kinds without limits serve
every task in any plan that respects the skills (every skill has a robot), and ``range`` has
its reference answer. The benchmark's target is therefore 0 unassigned tasks on every set.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..core import Problem, Solution
from ..core.constraints import Constraints

CONSTRAINED_KINDS = ("speeds", "service", "range", "open", "start-end", "skills")
CONSTRAINED_SIZES = ((100, 5), (200, 10))

SPEED_RANGE = (0.5, 2.0)
#: Service times are uniform in [0, SERVICE_FACTOR x the mean nearest-neighbour leg].
SERVICE_FACTOR = 2.0
#: ``range``: max_distance = RANGE_SLACK x the reference answer's longest route.
RANGE_SLACK = 1.1
SKILL_COUNT = 2
SKILLED_TASK_SHARE = 0.2
EXTRA_SKILL_PROBABILITY = 0.3

#: What a set of each kind adds, for the report (``BenchSet.describe``).
KIND_WORDS = {
    "speeds": "robot speeds uniform in [0.5, 2]",
    "service": "service times uniform in [0, 2 × the mean nearest-neighbour leg]",
    "range": "max_distance of every robot 1.1 × the longest route of the unconstrained "
    "reference answer (sweep + LKH fast path)",
    "open": "every robot on an open tour (the route ends at its last task)",
    "start-end": "every robot starts at the depot and ends at its own random charger",
    "skills": "2 skills held by a few robots (every skill by at least one), ~20 % of the "
    "tasks need one",
}

#: Why a plan serving every task exists on a set of each kind.
FEASIBLE_PLAN = {
    "speeds": "no limit or skill: every plan is feasible",
    "service": "no limit or skill: every plan is feasible",
    "range": "the unconstrained reference answer is within 1/1.1 of every limit",
    "open": "no limit or skill: every plan is feasible",
    "start-end": "no limit or skill: every plan is feasible",
    "skills": "every skill has a robot and no limit applies",
}


@dataclass(frozen=True, eq=False)
class ConstrainedInstance:
    problem: Problem
    #: A plan known to serve every task within the rules (``range``: the reference answer
    #: the limits were derived from); None where any plan respecting the skills is one.
    reference: Solution | None = None


def mean_nearest_neighbour_leg(points: np.ndarray) -> float:
    """Mean over the points of the distance to the nearest other point."""
    if len(points) < 2:
        return 0.0
    delta = points[:, None, :] - points[None, :, :]
    distances = np.hypot(delta[..., 0], delta[..., 1])
    np.fill_diagonal(distances, np.inf)
    return float(distances.min(axis=1).mean())


def reference_answer(problem: Problem) -> Solution:
    """The deterministic unconstrained answer the ``range`` limits are derived from: the
    non-learned baseline's fast path (sweep / nearest depot + LKH with its fixed seed)."""
    from ..factory import build_solver
    from ..solver import SolveOptions

    solver = build_solver("baseline", refine=False)
    return solver.solve(problem, SolveOptions(time_limit_ms=0)).solution


def _skills(rng: np.random.Generator, num_tasks: int, num_robots: int) -> Constraints:
    skilled = max(SKILL_COUNT, num_robots // 3)
    robots = rng.choice(num_robots, size=min(skilled, num_robots), replace=False)
    robot_skills = np.zeros((num_robots, SKILL_COUNT), dtype=bool)
    extra = rng.random((len(robots), SKILL_COUNT)) < EXTRA_SKILL_PROBABILITY
    for k, robot in enumerate(robots):
        robot_skills[robot] = extra[k]
    for skill in range(SKILL_COUNT):
        robot_skills[robots[skill % len(robots)], skill] = True
    needs = rng.random(num_tasks) < SKILLED_TASK_SHARE
    which = rng.integers(0, SKILL_COUNT, size=num_tasks)
    task_skills = np.zeros((num_tasks, SKILL_COUNT), dtype=bool)
    task_skills[np.flatnonzero(needs), which[needs]] = True
    return Constraints(num_robots, num_tasks, robot_skills=robot_skills, task_skills=task_skills)


def constrained_instance(
    kind: str, rng: np.random.Generator, num_tasks: int, num_robots: int
) -> ConstrainedInstance:
    """One instance of ``kind``: depot and tasks uniform, then what the kind adds."""
    if kind not in CONSTRAINED_KINDS:
        raise ValueError(f"unknown constrained kind {kind!r}; choose from {CONSTRAINED_KINDS}")
    n, m = num_tasks, num_robots
    depots = np.repeat(rng.random((1, 2)), m, axis=0)
    tasks = rng.random((n, 2))
    if kind == "speeds":
        speed = rng.uniform(*SPEED_RANGE, size=m)
        return ConstrainedInstance(
            Problem(depots, tasks, constraints=Constraints(m, n, speed=speed))
        )
    if kind == "service":
        high = SERVICE_FACTOR * mean_nearest_neighbour_leg(tasks)
        service = rng.uniform(0.0, high, size=n)
        rules = Constraints(m, n, service_time=service)
        return ConstrainedInstance(Problem(depots, tasks, constraints=rules))
    if kind == "range":
        base = Problem(depots, tasks)
        reference = reference_answer(base)
        limit = RANGE_SLACK * float(reference.lengths(base).max())
        rules = Constraints(m, n, max_distance=np.full(m, limit))
        return ConstrainedInstance(base.with_constraints(rules), reference)
    if kind == "open":
        return ConstrainedInstance(Problem(depots, tasks, open_tour=np.ones(m, dtype=bool)))
    if kind == "start-end":
        return ConstrainedInstance(Problem(depots, tasks, ends=rng.random((m, 2))))
    rules = _skills(rng, n, m)
    return ConstrainedInstance(Problem(depots, tasks, constraints=rules))


@lru_cache(maxsize=64)
def _instances(
    kind: str, num_tasks: int, num_robots: int, count: int, seed: int
) -> tuple[ConstrainedInstance, ...]:
    children = np.random.SeedSequence(seed).spawn(count)
    return tuple(
        constrained_instance(kind, np.random.default_rng(child), num_tasks, num_robots)
        for child in children
    )


def constrained_instances(
    kind: str, num_tasks: int, num_robots: int, count: int, seed: int
) -> list[ConstrainedInstance]:
    """``count`` seeded instances of ``kind``; instance ``k`` depends only on ``seed`` and
    ``k`` (cached: the ``range`` references cost one baseline solve each)."""
    return list(_instances(kind, num_tasks, num_robots, count, seed))
