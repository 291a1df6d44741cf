"""Training instances of every family a fleet sends (the benchmark's families, own seeds).

``plain`` is the paper's problem (single, multi-depot or mixed fleets); the others put one of
the fleet's rules on a uniform single-depot map, as the benchmark's constrained, window and
matrix sets do (``service.bench``), with the same kinds of values but drawn per instance
from the trainer's own generator (the benchmark's seeds are never drawn here):

speeds      robot speeds uniform in [0.5, 2]
service     service times uniform in [0, 2 x the mean nearest-neighbour leg]
range       every robot's max_distance 1.1 x the longest tour of the sweep's allocation
open        every robot on an open tour
start-end   every robot ends at its own random charger
skills      two skills held by a few robots, ~20 % of the tasks need one
windows     one window per task around the sweep's service start (width 0.1-0.4 x horizon)
warehouse   an aisle map (two-way), costs = shortest paths, one dock per robot
one-way     the same with half of the aisles one-way (asymmetric costs)
multi-depot one depot per robot (the paper's MD-MRTA)
shipments   the benchmark's shipment families (``bench.shipment_sets``): one tote per
            shipment, pickups and drops uniform or in two clusters (Li & Lim style), robots
            carrying 1 or 3 totes or unlimited (``core.generators.random_shipments``); a
            quarter of them plain deliveries instead, of 1-3 totes each, with capacities
            that a fair share fills to 60-95 % (so the capacity binds and every plan fits)

Range and windows need a reference plan: the sweep's allocation routed by nearest neighbour
+ 2-opt in numpy (cheap; the limits only need a plan that exists, not the best one).
"""

from __future__ import annotations

import numpy as np

from ..core.constraints import Constraints
from ..core.generators import Fleet, TaskLayout, random_problem, random_shipments
from ..core.problem import Problem
from ..core.warehouse import WarehouseLayout, warehouse_problem

FAMILIES = (
    "plain",
    "speeds",
    "service",
    "range",
    "open",
    "start-end",
    "skills",
    "windows",
    "warehouse",
    "one-way",
    "multi-depot",
    "shipments",
)

SPEED_RANGE = (0.5, 2.0)
SERVICE_FACTOR = 2.0
RANGE_SLACK = 1.1
SKILL_COUNT = 2
SKILLED_TASK_SHARE = 0.2
WINDOW_WIDTHS = (0.1, 0.4)
#: shipments: the benchmark's capacities in totes (inf: unlimited), and the share of
#: instances that are plain deliveries under a capacity instead of shipments
SHIPMENT_CAPACITIES = (1.0, 3.0, np.inf)
DELIVERY_SHARE = 0.25
DELIVERY_TOTES = (1, 3)
DELIVERY_FILL = (0.6, 0.95)


def _nearest_leg(points: np.ndarray) -> float:
    if len(points) < 2:
        return 0.0
    sample = points[: min(len(points), 500)]
    delta = sample[:, None, :] - points[None, :, :]
    distance = np.hypot(delta[..., 0], delta[..., 1])
    distance[distance == 0] = np.inf
    return float(np.where(np.isfinite(distance.min(axis=1)), distance.min(axis=1), 0.0).mean())


def _reference_plan(problem: Problem):
    """The sweep's allocation routed by the numpy nearest neighbour + 2-opt."""
    from ..heuristics.allocators import sweep_allocation
    from ..routing.numpy_tsp import TwoOptSolver
    from ..routing.protocol import route_assignment

    return route_assignment(problem, sweep_allocation(problem), TwoOptSolver())


def _skills(rng: np.random.Generator, n: int, m: int) -> Constraints:
    robot_skills = np.zeros((m, SKILL_COUNT), dtype=bool)
    skilled = rng.choice(m, size=min(m, max(SKILL_COUNT, m // 3)), replace=False)
    robot_skills[skilled] = rng.random((len(skilled), SKILL_COUNT)) < 0.3
    for skill in range(SKILL_COUNT):
        robot_skills[skilled[skill % len(skilled)], skill] = True
    task_skills = np.zeros((n, SKILL_COUNT), dtype=bool)
    needs = np.flatnonzero(rng.random(n) < SKILLED_TASK_SHARE)
    task_skills[needs, rng.integers(0, SKILL_COUNT, size=len(needs))] = True
    return Constraints(m, n, robot_skills=robot_skills, task_skills=task_skills)


def _warehouse(rng: np.random.Generator, n: int, m: int, one_way: bool) -> Problem:
    aisles = int(np.clip(round(np.sqrt(n) * 1.1), 6, 30))
    slots = int(np.clip(round(2 * n / aisles), 10, 60))
    layout = WarehouseLayout(
        aisles=aisles, slots=slots, docks=m, one_way_share=0.5 if one_way else 0.0
    )
    return warehouse_problem(rng, n, m, layout)[0]


def _shipments(rng: np.random.Generator, n: int, m: int) -> Problem:
    """``n`` stops: n // 2 shipments (an odd n adds one plain task), or n plain deliveries."""
    if rng.random() < DELIVERY_SHARE or n < 2:
        depots = np.repeat(rng.random((1, 2)), m, axis=0)
        totes = rng.integers(DELIVERY_TOTES[0], DELIVERY_TOTES[1] + 1, size=(n, 1))
        fill = rng.uniform(*DELIVERY_FILL)
        capacity = np.full((m, 1), max(float(np.ceil(totes.sum() / m / fill)), 3.0))
        rules = Constraints(m, n, capacity=capacity, delivery=totes.astype(np.float64))
        return Problem(depots, rng.random((n, 2)), constraints=rules)
    carries = SHIPMENT_CAPACITIES[int(rng.integers(len(SHIPMENT_CAPACITIES)))]
    layout = TaskLayout.CLUSTERED if rng.random() < 0.5 else TaskLayout.UNIFORM
    problem = random_shipments(rng, n // 2, m, carries, layout=layout)
    if n % 2 == 0:
        return problem
    # an odd size: one plain task (nothing carried) after the shipments
    rules = problem.constraints
    tasks = np.vstack([problem.tasks, rng.random((1, 2))])
    extended = Constraints(
        m,
        n,
        capacity=rules.capacity,
        amount=np.vstack([rules.amount, np.zeros((1, rules.num_dimensions))]),
        pair=np.append(rules.pair, -1),
    )
    return Problem(problem.depots, tasks, constraints=extended)


def family_problem(rng: np.random.Generator, family: str, n: int, m: int) -> Problem:
    """One instance of ``family`` with ``n`` tasks and ``m`` robots."""
    if family not in FAMILIES:
        raise ValueError(f"unknown family {family!r}; choose from {FAMILIES}")
    if family == "plain":
        fleet = (Fleet.SINGLE, Fleet.MULTI, Fleet.MIXED)[int(rng.choice(3, p=[0.6, 0.2, 0.2]))]
        layout = TaskLayout.CLUSTERED if rng.random() < 0.125 else TaskLayout.UNIFORM
        return random_problem(rng, n, m, fleet, layout)
    if family == "multi-depot":
        return random_problem(rng, n, m, Fleet.MULTI)
    if family in ("warehouse", "one-way"):
        return _warehouse(rng, n, m, family == "one-way")
    if family == "shipments":
        return _shipments(rng, n, m)
    depots = np.repeat(rng.random((1, 2)), m, axis=0)
    tasks = rng.random((n, 2))
    base = Problem(depots, tasks)
    if family == "speeds":
        return base.with_constraints(Constraints(m, n, speed=rng.uniform(*SPEED_RANGE, m)))
    if family == "service":
        high = SERVICE_FACTOR * _nearest_leg(tasks)
        return base.with_constraints(Constraints(m, n, service_time=rng.uniform(0, high, n)))
    if family == "open":
        return Problem(depots, tasks, open_tour=np.ones(m, dtype=bool))
    if family == "start-end":
        return Problem(depots, tasks, ends=rng.random((m, 2)))
    if family == "skills":
        return base.with_constraints(_skills(rng, n, m))
    reference = _reference_plan(base)
    if family == "range":
        limit = RANGE_SLACK * float(reference.lengths(base).max(initial=0.0))
        limit = max(limit, 1e-6)
        return base.with_constraints(Constraints(m, n, max_distance=np.full(m, limit)))
    # windows: one window per task around the reference plan's service start
    horizon = max(float(reference.durations(base).max(initial=0.0)), 1e-9)
    starts = np.zeros(n)
    for robot, schedule in enumerate(reference.schedules(base)):
        starts[list(reference.routes[robot])] = schedule.service_starts
    width = rng.uniform(*WINDOW_WIDTHS) * horizon
    low = np.maximum(0.0, starts - rng.uniform(0.0, width, n))
    windows = [[[float(a), float(a + width)]] for a in low]
    return base.with_constraints(Constraints(m, n, time_windows=windows))
