"""OR-Tools as the benchmark's heuristic peer: the only module that imports ortools.

The model follows the usual min-max recipe for OR-Tools' routing solver:

* nodes are the tasks ``0..n-1`` and one node per robot at its depot (``n + j``); vehicle ``j``
  starts and ends at its own node, so single, multiple and mixed depots are one model;
* arc costs are Euclidean distances scaled to integers (OR-Tools only knows integers), held in
  a transit matrix so the solver evaluates them in C++ rather than calling back into Python;
  when the problem has a travel-cost matrix (``problem.costs``), the arc costs are that
  matrix's node costs instead, scaled the same way and kept asymmetric (``matrix[a][b]`` is
  the cost from ``a`` to ``b``: OR-Tools reads the transit matrix as from-row, to-column);
* a "distance" dimension accumulates route length and carries a global span cost, which
  penalises the longest route (the min-max objective) on top of the sum of arc costs;
* first solution by PATH_CHEAPEST_ARC, then guided local search until the time limit.

OR-Tools routes its own tours (no LKH afterwards): the row measures OR-Tools as a whole.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from ortools.constraint_solver import pywrapcp, routing_enums_pb2

from ..core import Problem, Solution

#: Distances are scaled so that the map's extent (with a cost matrix: its largest node cost)
#: is this many integer units: 1e-5 relative resolution, while sums over 1000-node routes stay
#: far from int64 limits.
INTEGER_EXTENT = 100_000

#: Weight of the longest route against the sum of all routes: large, so makespan comes first
#: (Google's min-max example uses 100 as well).
GLOBAL_SPAN_COST_COEFFICIENT = 100


@dataclass(frozen=True)
class ORToolsOutcome:
    solution: Solution | None  # None: no first solution within the time limit
    seconds: float


def _integer_distances(problem: Problem) -> np.ndarray:
    """Arc costs between nodes (tasks, then one node per robot), as integers."""
    if problem.costs is not None:
        costs = problem.costs.node_block(np.arange(problem.num_tasks + problem.num_robots))
        largest = float(costs.max()) or 1.0
        return np.asarray(np.rint(costs * (INTEGER_EXTENT / largest)), dtype=np.int64)
    points = np.concatenate([problem.tasks, problem.depots])
    extent = float((points.max(axis=0) - points.min(axis=0)).max()) or 1.0
    scaled = points * (INTEGER_EXTENT / extent)
    distances = np.hypot(
        scaled[:, None, 0] - scaled[None, :, 0], scaled[:, None, 1] - scaled[None, :, 1]
    )
    return np.rint(distances).astype(np.int64)


def solve_ortools(problem: Problem, time_limit_ms: int) -> ORToolsOutcome:
    """The best min-max solution OR-Tools finds within ``time_limit_ms`` (model building included
    in ``seconds``)."""
    start = time.perf_counter()
    n, m = problem.num_tasks, problem.num_robots
    if n == 0:
        return ORToolsOutcome(Solution(tuple(() for _ in range(m))), time.perf_counter() - start)
    distances = _integer_distances(problem)
    depot_nodes = [n + j for j in range(m)]
    manager = pywrapcp.RoutingIndexManager(n + m, m, depot_nodes, depot_nodes)
    routing = pywrapcp.RoutingModel(manager)
    transit = routing.RegisterTransitMatrix(distances.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    # Capacity: no route can be longer than visiting every node from the farthest pair.
    capacity = int(distances.max()) * (n + m + 1)
    routing.AddDimension(transit, 0, capacity, True, "distance")
    routing.GetDimensionOrDie("distance").SetGlobalSpanCostCoefficient(GLOBAL_SPAN_COST_COEFFICIENT)

    parameters = pywrapcp.DefaultRoutingSearchParameters()
    parameters.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    parameters.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    )
    # The limit counts from here; model building above is part of the reported time.
    remaining_ms = max(1, int(time_limit_ms - (time.perf_counter() - start) * 1e3))
    parameters.time_limit.FromMilliseconds(remaining_ms)
    assignment = routing.SolveWithParameters(parameters)
    if assignment is None:
        return ORToolsOutcome(None, time.perf_counter() - start)

    routes = []
    for vehicle in range(m):
        index = routing.Start(vehicle)
        stops = []
        while not routing.IsEnd(index):
            node = manager.IndexToNode(index)
            if node < n:
                stops.append(node)
            index = assignment.Value(routing.NextVar(index))
        routes.append(stops)
    return ORToolsOutcome(Solution.from_lists(routes), time.perf_counter() - start)
