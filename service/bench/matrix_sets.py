"""Instances given as travel-cost matrices: seeded warehouses and Euclidean matrices.

* ``warehouse``: parallel two-way aisles with cross-aisles at the bottom, middle and top
  (``service.core.warehouse``); costs are shortest paths on the aisle graph (symmetric), the
  coordinates are the nodes' real positions in the building;
* ``warehouse-oneway``: the same building with half of the aisles one-way (alternating up and
  down), so the costs are asymmetric;
* ``euclid-matrix``: the paper's uniform instances given only as their Euclidean distance
  matrix, with coordinates from classical MDS of that matrix (what the service does for a
  matrix-only request).

``matrix_only`` turns any problem into the request a client with only a matrix would send
(the matrix over the locations the problem uses, MDS coordinates): the ``-mds`` rows solve
that, so a table shows what the embedding costs against the true coordinates on the same
instances. Instance ``k`` of a set depends only on the set's seed and ``k``.
"""

from __future__ import annotations

import numpy as np

from ..core import Problem, instance_set
from ..core.embedding import matrix_problem
from ..core.warehouse import WarehouseLayout, WarehouseMap, warehouse_problem

#: Share of one-way aisles in the ``warehouse-oneway`` sets.
ONE_WAY_SHARE = 0.5

#: The building of each warehouse size: 10 aisles x 20 slots (190 pick positions) for 100
#: tasks, 16 aisles x 30 slots (464 pick positions) for 200; one dock per robot.
_LAYOUTS = {
    (100, 5): WarehouseLayout(aisles=10, slots=20, docks=5),
    (200, 10): WarehouseLayout(aisles=16, slots=30, docks=10),
}

MATRIX_LAYOUTS = ("warehouse", "warehouse-oneway", "euclid-matrix")


def warehouse_layout(num_tasks: int, num_robots: int, one_way: bool) -> WarehouseLayout:
    """The building of a warehouse set (one dock per robot unless a size is listed above)."""
    base = _LAYOUTS.get((num_tasks, num_robots), WarehouseLayout(docks=num_robots))
    return WarehouseLayout(
        aisles=base.aisles,
        slots=base.slots,
        aisle_spacing=base.aisle_spacing,
        slot_spacing=base.slot_spacing,
        docks=base.docks,
        one_way_share=ONE_WAY_SHARE if one_way else 0.0,
    )


def warehouse_instances(
    num_tasks: int, num_robots: int, count: int, seed: int, one_way: bool
) -> list[tuple[Problem, WarehouseMap]]:
    """``count`` seeded warehouse problems with their maps (which aisles are one-way is drawn
    per instance); instance ``k`` depends only on ``seed`` and ``k``."""
    layout = warehouse_layout(num_tasks, num_robots, one_way)
    children = np.random.SeedSequence(seed).spawn(count)
    return [
        warehouse_problem(np.random.default_rng(child), num_tasks, num_robots, layout)
        for child in children
    ]


def euclidean_matrix(points: np.ndarray) -> np.ndarray:
    """Pairwise Euclidean distances of ``points`` (L, 2)."""
    delta = points[:, None, :] - points[None, :, :]
    return np.asarray(np.hypot(delta[..., 0], delta[..., 1]))


def _used_locations(problem: Problem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(matrix over the distinct locations the nodes use, task locations, depot locations)."""
    n = problem.num_tasks
    if problem.costs is not None:
        used, inverse = np.unique(problem.costs.locations, return_inverse=True)
        matrix = problem.costs.matrix[np.ix_(used, used)]
    else:
        points, inverse = np.unique(problem.points, axis=0, return_inverse=True)
        matrix = euclidean_matrix(points)
    inverse = inverse.reshape(-1).astype(np.int64)
    return matrix, inverse[:n], inverse[n:]


def matrix_only(problem: Problem) -> Problem:
    """The same problem as a client with only a cost matrix would send it: the matrix over
    the distinct locations the problem uses (its own costs, or the Euclidean distances of its
    coordinates) and coordinates from classical MDS. Node numbering, hence routes and lengths,
    are unchanged."""
    matrix, tasks, depots = _used_locations(problem)
    return matrix_problem(matrix, tasks, depots, coordinates=None)


def euclid_matrix_instances(
    num_tasks: int, num_robots: int, count: int, seed: int
) -> list[Problem]:
    """The uniform single-depot instances of ``seed`` (the same as the coordinate set's),
    given only as their Euclidean distance matrix."""
    return [matrix_only(p) for p in instance_set(num_tasks, num_robots, count, seed)]
