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
* first solution by PATH_CHEAPEST_ARC, then guided local search until the time limit (or,
  with ``solution_limit``, until that many solutions: a run whose answer does not depend on
  how fast the machine is, for tests and reproducible tables; the time limit stays a bound).

A problem with a real fleet's rules (speeds, service times, limits, skills, other ends, open
tours; anything but the paper's problem) gets the same constraints in OR-Tools
(``_solve_constrained``):

* nodes are the tasks ``0..n-1``, one start node per robot (``n + j``) and one end node per
  robot (``n + m + j``): the manager's starts and ends lists. Into an end node a route pays
  the leg to that robot's end (its depot, its charger, or 0 for an open tour, whose end node
  is reachable at cost 0 from everything); the costs come from ``Problem.node_distances``,
  so a travel-cost matrix works the same way;
* a per-vehicle transit matrix of *time*, ``distance / speed + service time at the from
  node``, is each vehicle's arc cost and feeds a "time" dimension whose per-vehicle capacity
  is ``max_duration`` (a bound no route reaches when there is none) and which carries the
  global span cost: the min-max objective on durations, as the service's;
* with distance limits, a "distance" dimension with per-vehicle capacity ``max_distance``;
* skills: each task's vehicle variable is restricted to the robots with its skills (and -1,
  left out), none at all for a task nobody can serve;
* with limits or skills, every task is a disjunction with a large penalty (times 1 +
  priority), so OR-Tools may leave tasks out when the rules force it, lower priorities first.

Shipments and loads (``_pickups_and_deliveries``, ``_load_dimensions``) in the same model:

* every shipment is ``AddPickupAndDelivery(pickup, delivery)`` with the vehicle variables of
  its two nodes equal and their active variables equal (both served or both left out), and
  the pickup strictly before the delivery on a "stops" dimension (one per arc): strict even
  where the two stops share a location and no time passes between them;
* one capacity dimension per load dimension that some robot limits: the unary transit of a
  node is what serving it changes on board (``pickup - delivery`` of a plain task, ``+amount``
  at a pickup, ``-amount`` at a delivery), the vehicle capacity the robot's (unlimited: a
  bound no route reaches), so OR-Tools keeps ``0 <= load <= capacity`` at the start and after
  every stop. Plain tasks' deliveries are on board from the start: there the start cumul is
  free and tied to the route's sum of deliveries (a second dimension accumulating them);
* the first solution by LOCAL_CHEAPEST_COST_INSERTION (each pair inserted where the model's
  whole cost, the makespan's span cost included, grows least: the arc-cost insertions put
  every pair on one vehicle, which guided local search never spreads again), then guided
  local search, the makespan as the global span cost as above.

Amounts are integers (the contract's), so the capacity dimensions are exact.

The limits are kept exactly despite the integer scaling: in the dimensions each arc is rounded
up and each capacity down, so an integer-feasible route is feasible in real numbers.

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


def solve_ortools(
    problem: Problem, time_limit_ms: int, solution_limit: int | None = None
) -> ORToolsOutcome:
    """The best min-max solution OR-Tools finds within ``time_limit_ms`` (model building included
    in ``seconds``); with a real fleet's rules, the constrained model (module docstring).

    ``solution_limit``: stop after that many solutions (the first one included) or at the time
    limit, whichever comes first; with a time limit that is never reached, the answer is the
    same on every machine (OR-Tools' search is deterministic but for its clock)."""
    if solution_limit is not None and solution_limit < 1:
        raise ValueError(f"solution_limit must be >= 1, got {solution_limit}")
    start = time.perf_counter()
    n, m = problem.num_tasks, problem.num_robots
    if n == 0:
        return ORToolsOutcome(Solution(tuple(() for _ in range(m))), time.perf_counter() - start)
    if not problem.constraints.trivial or problem.free_ends:
        return _solve_constrained(problem, time_limit_ms, start, solution_limit)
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

    return _search(manager, routing, n, m, time_limit_ms, start, solution_limit)


def _search(
    manager: pywrapcp.RoutingIndexManager,
    routing: pywrapcp.RoutingModel,
    n: int,
    m: int,
    time_limit_ms: int,
    start: float,
    solution_limit: int | None = None,
    insertion_start: bool = False,
    cost_insertion_start: bool = False,
) -> ORToolsOutcome:
    """Guided local search from PATH_CHEAPEST_ARC (with windows: PARALLEL_CHEAPEST_INSERTION,
    OR-Tools' advice for time windows, whose arc-by-arc start drops most tasks; with
    shipments: LOCAL_CHEAPEST_COST_INSERTION, see ``_solve_constrained``) until the time limit
    (or the solution limit); the routes' tasks."""
    parameters = pywrapcp.DefaultRoutingSearchParameters()
    strategies = routing_enums_pb2.FirstSolutionStrategy
    parameters.first_solution_strategy = (
        strategies.LOCAL_CHEAPEST_COST_INSERTION
        if cost_insertion_start
        else (
            strategies.PARALLEL_CHEAPEST_INSERTION
            if insertion_start
            else strategies.PATH_CHEAPEST_ARC
        )
    )
    parameters.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    )
    # The limit counts from here; model building above is part of the reported time.
    remaining_ms = max(1, int(time_limit_ms - (time.perf_counter() - start) * 1e3))
    parameters.time_limit.FromMilliseconds(remaining_ms)
    if solution_limit is not None:
        parameters.solution_limit = solution_limit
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


def _constrained_costs(problem: Problem) -> tuple[np.ndarray, float]:
    """Real arc costs between the constrained model's nodes (tasks, starts, ends) and the
    integer scale: rows are left nodes (tasks, starts), columns entered ones (tasks, ends);
    the other entries are arcs no route takes (0)."""
    n, m = problem.num_tasks, problem.num_robots
    left = np.arange(n + m)  # node n + j as the robot's start
    entered = np.arange(n + m)  # node n + j as the robot's end (0 into an open end)
    block = problem.node_distances(left[:, None], entered[None, :])
    costs = np.zeros((n + 2 * m, n + 2 * m))
    costs[: n + m, :n] = block[:, :n]
    costs[: n + m, n + m :] = block[:, n:]
    if problem.costs is not None:
        extent = float(costs.max()) or 1.0
    else:
        points = np.concatenate([problem.tasks, problem.depots, problem.ends])
        extent = float((points.max(axis=0) - points.min(axis=0)).max()) or 1.0
    return costs, INTEGER_EXTENT / extent


def _rounded_up(values: np.ndarray) -> np.ndarray:
    return np.asarray(np.ceil(values), dtype=np.int64)


def _capacity(limit: float, scale: float, bound: int) -> int:
    """A limit in integer units, rounded down; ``bound`` (unreachable) when there is none."""
    if not np.isfinite(limit):
        return bound
    return int(min(bound, np.floor(limit * scale)))


def _time_dimension(manager, routing, problem: Problem, transits, scale: float, bound: int) -> None:
    """Windows and shifts: a "time" dimension of absolute times (waiting allowed as slack),
    each task's cumul (its service start) inside its windows, each start node's cumul not
    before the shift and each end node's not after it; a duration limit bounds the span.

    Integer times stay safe: arcs are rounded up and every window and shift end down (its
    start up), so an integer-feasible schedule is feasible in real numbers."""
    n, m = problem.num_tasks, problem.num_robots
    rules = problem.constraints
    finite = [v for v in rules.time_windows[..., 1].ravel().tolist() if np.isfinite(v)]
    finite += [v for v in rules.shift[:, 1].tolist() if np.isfinite(v)]
    horizon = int(np.ceil(max(finite + [0.0]) * scale)) + bound + 1
    routing.AddDimensionWithVehicleTransitAndCapacity(
        transits, horizon, [horizon] * m, False, "time"
    )
    dimension = routing.GetDimensionOrDie("time")
    for task in range(n):
        rows = rules.time_windows[task]
        rows = rows[np.isfinite(rows[:, 0])]
        low = [int(np.ceil(a * scale)) for a in rows[:, 0]]
        high = [horizon if not np.isfinite(b) else int(np.floor(b * scale)) for b in rows[:, 1]]
        variable = dimension.CumulVar(manager.NodeToIndex(task))
        variable.SetRange(low[0], max(low[0], high[-1]))
        for k in range(len(low) - 1):
            if high[k] + 1 <= low[k + 1] - 1:
                variable.RemoveInterval(high[k] + 1, low[k + 1] - 1)
    for vehicle in range(m):
        earliest, latest = rules.shift[vehicle]
        dimension.CumulVar(routing.Start(vehicle)).SetMin(int(np.ceil(earliest * scale)))
        if np.isfinite(latest):
            dimension.CumulVar(routing.End(vehicle)).SetMax(int(np.floor(latest * scale)))
        if np.isfinite(rules.max_duration[vehicle]):
            dimension.SetSpanUpperBoundForVehicle(
                int(np.floor(rules.max_duration[vehicle] * scale)), vehicle
            )


def _solve_constrained(
    problem: Problem, time_limit_ms: int, start: float, solution_limit: int | None
) -> ORToolsOutcome:
    n, m = problem.num_tasks, problem.num_robots
    rules = problem.constraints
    costs, scale = _constrained_costs(problem)
    service = np.zeros(n + 2 * m)
    service[:n] = rules.service_time
    starts = [n + j for j in range(m)]
    ends = [n + m + j for j in range(m)]
    manager = pywrapcp.RoutingIndexManager(n + 2 * m, m, starts, ends)
    routing = pywrapcp.RoutingModel(manager)

    # time of an arc for vehicle j: travel / speed + service at the from node
    times = [_rounded_up((costs / rules.speed[j] + service[:, None]) * scale) for j in range(m)]
    time_transits = [routing.RegisterTransitMatrix(t.tolist()) for t in times]
    for vehicle, transit in enumerate(time_transits):
        routing.SetArcCostEvaluatorOfVehicle(transit, vehicle)
    longest = max(int(t.max()) for t in times) or 1
    bound = longest * (n + 2)  # no route of n tasks needs more
    if rules.timed:
        _time_dimension(manager, routing, problem, time_transits, scale, bound)
    else:
        routing.AddDimensionWithVehicleTransitAndCapacity(
            time_transits,
            0,
            [_capacity(limit, scale, bound) for limit in rules.max_duration],
            True,
            "time",
        )
    routing.GetDimensionOrDie("time").SetGlobalSpanCostCoefficient(GLOBAL_SPAN_COST_COEFFICIENT)
    if np.isfinite(rules.max_distance).any():
        distances = _rounded_up(costs * scale)
        transit = routing.RegisterTransitMatrix(distances.tolist())
        reach = int(distances.max() or 1) * (n + 2)
        routing.AddDimensionWithVehicleCapacity(
            transit,
            0,
            [_capacity(limit, scale, reach) for limit in rules.max_distance],
            True,
            "distance",
        )

    if rules.has_pairs:
        _pickups_and_deliveries(manager, routing, problem)
    if rules.has_loads:
        _load_dimensions(manager, routing, problem)

    if rules.has_skills:
        # The vehicle a task may ride with, -1 meaning "left out" (a disjunction below). This
        # is what SetAllowedVehiclesForIndex does, whose Python binding takes no list here.
        allowed = rules.allowed
        for task in range(n):
            vehicles = [int(v) for v in np.flatnonzero(allowed[task])]
            if len(vehicles) < m:
                routing.VehicleVar(manager.NodeToIndex(task)).SetValues([-1, *vehicles])
    if rules.constrained:
        # Serving a task costs at most two arcs of arc cost and of span: leaving one out must
        # always cost more, and more for a higher priority.
        penalty = 4 * (GLOBAL_SPAN_COST_COEFFICIENT + 1) * longest
        for task in range(n):
            weight = penalty * (1 + int(rules.priority[task]))
            routing.AddDisjunction([manager.NodeToIndex(task)], weight)
    # With shipments, the insertion heuristics that price an insertion by arc costs alone put
    # every pair on one vehicle, and guided local search does not open the empty routes again
    # (measured: one route of makespan 12.2 where a balanced plan has 4.1 on a uniform 50 x 5
    # set); pricing each insertion by the model's whole cost, the makespan's span cost
    # included, spreads the pairs from the first solution on.
    return _search(
        manager,
        routing,
        n,
        m,
        time_limit_ms,
        start,
        solution_limit,
        insertion_start=rules.timed,
        cost_insertion_start=rules.has_pairs,
    )


def _pickups_and_deliveries(
    manager: pywrapcp.RoutingIndexManager, routing: pywrapcp.RoutingModel, problem: Problem
) -> None:
    """Each shipment's two nodes on one vehicle, both or neither served, the pickup strictly
    before the delivery (module docstring)."""
    rules = problem.constraints
    solver = routing.solver()
    routing.AddConstantDimension(1, problem.num_tasks + 2, True, "stops")
    stops = routing.GetDimensionOrDie("stops")
    for pickup in (int(v) for v in np.flatnonzero(rules.role == 1)):
        first = manager.NodeToIndex(pickup)
        second = manager.NodeToIndex(int(rules.pair[pickup]))
        routing.AddPickupAndDelivery(first, second)
        solver.Add(routing.VehicleVar(first) == routing.VehicleVar(second))
        solver.Add(routing.ActiveVar(first) == routing.ActiveVar(second))
        solver.Add(stops.CumulVar(first) < stops.CumulVar(second))


def _integer_amounts(values: np.ndarray, name: str) -> list[int]:
    rounded = np.rint(values)
    if not np.array_equal(rounded, values):
        raise ValueError(f"OR-Tools' capacity dimensions need integer amounts; {name} has others")
    return [int(v) for v in rounded]


def _load_dimensions(
    manager: pywrapcp.RoutingIndexManager, routing: pywrapcp.RoutingModel, problem: Problem
) -> None:
    """One capacity dimension per load dimension that some robot limits (module docstring)."""
    rules = problem.constraints
    m = problem.num_robots
    role = rules.role
    solver = routing.solver()
    for dim in range(rules.num_dimensions):
        capacity = rules.capacity[:, dim]
        if not np.isfinite(capacity).any():
            continue
        signed = np.where(role == 1, 1.0, np.where(role == 2, -1.0, 0.0))
        change = rules.pickup[:, dim] - rules.delivery[:, dim] + signed * rules.amount[:, dim]
        on_board_first = rules.delivery[:, dim]
        # node space: the tasks, then start and end nodes (nothing changes there)
        transits = _integer_amounts(np.concatenate([change, np.zeros(2 * m)]), "a load")
        delivered = _integer_amounts(np.concatenate([on_board_first, np.zeros(2 * m)]), "delivery")
        # no route ever carries more than everything there is
        bound = int(sum(abs(v) for v in transits) + sum(delivered)) + 1
        limits = [bound if not np.isfinite(c) else min(bound, int(np.floor(c))) for c in capacity]
        name = f"load{dim}"
        free_start = any(delivered)
        routing.AddDimensionWithVehicleCapacity(
            routing.RegisterUnaryTransitVector(transits), 0, limits, not free_start, name
        )
        if not free_start:
            continue
        # the start load is the route's sum of plain-task deliveries, counted on a second
        # dimension that starts at 0
        routing.AddDimension(
            routing.RegisterUnaryTransitVector(delivered), 0, bound, True, f"delivered{dim}"
        )
        load = routing.GetDimensionOrDie(name)
        counted = routing.GetDimensionOrDie(f"delivered{dim}")
        for vehicle in range(m):
            solver.Add(
                load.CumulVar(routing.Start(vehicle)) == counted.CumulVar(routing.End(vehicle))
            )
