"""Seeded random instances in the paper's set-up (section 5.2: unit square) and variants.

Each instance of a set is drawn from its own child of ``SeedSequence(seed)``, so instance ``k``
of a set is the same whatever the set's size.
"""

from __future__ import annotations

from enum import StrEnum

import numpy as np

from .errors import InvalidParameterError
from .problem import Problem


class Fleet(StrEnum):
    SINGLE = "single"  # all robots share one depot (SD-MRTA)
    MULTI = "multi"  # one depot per robot (MD-MRTA)
    MIXED = "mixed"  # more than half share one depot, the others have their own (MSMD-MRTA)


class TaskLayout(StrEnum):
    UNIFORM = "uniform"  # the paper's distribution
    CLUSTERED = "clustered"  # Gaussian clusters, where a learned allocator is weakest


def random_depots(rng: np.random.Generator, num_robots: int, fleet: Fleet) -> np.ndarray:
    fleet = Fleet(fleet)
    if fleet is Fleet.SINGLE or num_robots == 1:
        return np.repeat(rng.random((1, 2)), num_robots, axis=0)
    if fleet is Fleet.MULTI:
        return rng.random((num_robots, 2))
    shared = num_robots // 2 + 1  # "more than half of the robots share a common depot"
    depots = np.concatenate(
        [np.repeat(rng.random((1, 2)), shared, axis=0), rng.random((num_robots - shared, 2))]
    )
    return depots[rng.permutation(num_robots)]


def random_tasks(rng: np.random.Generator, num_tasks: int, layout: TaskLayout) -> np.ndarray:
    layout = TaskLayout(layout)
    if layout is TaskLayout.UNIFORM:
        return rng.random((num_tasks, 2))
    num_clusters = int(rng.integers(3, 7))
    centres = rng.uniform(0.1, 0.9, size=(num_clusters, 2))
    spread = rng.uniform(0.03, 0.1, size=num_clusters)
    members = rng.integers(0, num_clusters, size=num_tasks)
    points = centres[members] + rng.normal(size=(num_tasks, 2)) * spread[members, None]
    return np.clip(points, 0.0, 1.0)


def random_problem(
    rng: np.random.Generator,
    num_tasks: int,
    num_robots: int,
    fleet: Fleet | str = Fleet.SINGLE,
    layout: TaskLayout | str = TaskLayout.UNIFORM,
) -> Problem:
    if num_tasks < 0 or num_robots < 1:
        raise InvalidParameterError("need num_tasks >= 0 and num_robots >= 1")
    depots = random_depots(rng, num_robots, Fleet(fleet))
    return Problem(depots, random_tasks(rng, num_tasks, TaskLayout(layout)))


def instance_set(
    num_tasks: int,
    num_robots: int,
    count: int,
    seed: int,
    fleet: Fleet | str = Fleet.SINGLE,
    layout: TaskLayout | str = TaskLayout.UNIFORM,
) -> list[Problem]:
    """``count`` seeded instances; instance ``k`` depends only on ``seed`` and ``k``."""
    children = np.random.SeedSequence(seed).spawn(count)
    return [
        random_problem(np.random.default_rng(child), num_tasks, num_robots, fleet, layout)
        for child in children
    ]


def random_shipments(
    rng: np.random.Generator,
    num_shipments: int,
    num_robots: int,
    capacity: float = np.inf,
    *,
    layout: TaskLayout | str = TaskLayout.UNIFORM,
    fleet: Fleet | str = Fleet.SINGLE,
    window_width: float | None = None,
) -> Problem:
    """Shipments of amount 1 (one load dimension) on the unit square, each robot carrying
    ``capacity``; node ``2s`` is shipment ``s``'s pickup, ``2s + 1`` its delivery (the API's
    layout with no plain task). ``CLUSTERED``: pickups in one Gaussian cluster, drops in
    another (Li & Lim style). ``window_width``: each pickup gets a window of that width in
    ``[0, 2]``, its delivery the same window shifted by the direct travel time."""
    from .constraints import Constraints

    if num_shipments < 0 or num_robots < 1:
        raise InvalidParameterError("need num_shipments >= 0 and num_robots >= 1")
    depots = random_depots(rng, num_robots, Fleet(fleet))
    if TaskLayout(layout) is TaskLayout.UNIFORM:
        pickups, drops = rng.random((num_shipments, 2)), rng.random((num_shipments, 2))
    else:
        centres = rng.uniform(0.15, 0.85, size=(2, 2))
        spread = rng.normal(size=(2, num_shipments, 2)) * 0.08
        pickups = np.clip(centres[0] + spread[0], 0.0, 1.0)
        drops = np.clip(centres[1] + spread[1], 0.0, 1.0)
    n = 2 * num_shipments
    tasks = np.empty((n, 2))
    tasks[0::2], tasks[1::2] = pickups, drops
    pair = np.arange(n) ^ 1  # 0 <-> 1, 2 <-> 3, ...
    windows = None
    if window_width is not None:
        opens = rng.uniform(0.0, 2.0, size=num_shipments)
        direct = np.hypot(*(drops - pickups).T)
        windows = []
        for s in range(num_shipments):
            windows.append([[opens[s], opens[s] + window_width]])
            windows.append([[opens[s] + direct[s], opens[s] + direct[s] + window_width]])
    rules = Constraints(
        num_robots,
        n,
        capacity=np.full((num_robots, 1), capacity),
        amount=np.ones((n, 1)),
        pair=pair,
        time_windows=windows,
    )
    return Problem(depots, tasks, constraints=rules)
