"""The search's working copy of a solution: routes as arrays plus node-indexed views of them.

Nodes are numbered like the paper: tasks ``0..n-1``, then robot ``r``'s depot as node ``n + r``
(robots that share a depot location still get a node each). Every route is kept twice:

* ``sequences[r]``: the ordered tasks of robot ``r`` (an immutable-by-convention array, so a
  copy of the state only copies the list), used by intra-route optimisation and by ``apply``;
* node-indexed arrays (``route_of``, ``position``, ``successor``, ``predecessor``, ``prefix``),
  so that thousands of candidate moves can be scored with a handful of numpy gathers instead
  of a Python loop per move.

A depot node's successor is the route's first task and its predecessor the last task (itself
when the route is empty), so "insert after the depot" and "insert into an empty route" need no
special case. ``prefix[v]`` is the travel cost from the route's start to ``v``.

A depot node stands for its robot's start when a route leaves it and for its end when a route
enters it (``Problem.node_distances``), so every cost below is written in the direction of
travel; an empty route costs its start -> end leg. The objective is on *durations*
(``travel / speed + service``, equal to the travel cost for the paper's problem); travel costs
are kept beside them for the distance limits and the tour solver. Tasks outside every route
(``route_of == -1`` after the search) are the unassigned ones: ``key`` ranks a state by them
first (fewer high-priority tasks left out), then by the objective.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..core.constraints import within
from ..core.objective import Objective
from ..core.problem import Problem
from ..core.segments import (
    INFINITY,
    TIME_TOLERANCE,
    forward_lists,
    late,
    latest_starts,
    pieces_end_after,
    service_starts,
    tail_pieces,
    window_start,
    with_tolerance,
)
from ..core.solution import Solution

# A full distance matrix up to this many nodes (8 bytes * N^2: 18 MB at 1500, built in tens of
# ms); above it, distances are computed from coordinates on demand as sqrt(dx^2 + dy^2), no
# slower per lookup than a matrix's ``take`` at that size: ``np.hypot``, which built the
# matrix, is about five times slower and was 39 % of a search's time at (2000, 20)
# (benchmarks/tools/scale_probes.py). The two agree to the last bit or one unit in it;
# coordinates are at most 1e15 in size (``core.problem``), so no square overflows.
FULL_MATRIX_NODES = 1500
#: Seconds per (node count)^2 that building the geometry and neighbour lists may take, at most
#: (measured 10-25 ns on one loaded core), used to decide whether a search can start at all.
SETUP_SECONDS_PER_PAIR = 4e-8
#: Candidates still being timed forward at most for ``SearchState._time_rest`` to finish them
#: one by one in plain floats (a numpy step over all candidates costs about as much as timing
#: this many one by one).
SCALAR_REST = 16
#: Pieces a route tail's piecewise end function may have at most (``core.segments.tail_pieces``;
#: at most the windows of the tail, a few dozen on long multi-window routes); a longer one is
#: timed forward instead, so the cap bounds memory and changes no value.
MAX_TAIL_PIECES = 48
#: Node rows (nodes x distinct speeds) of tail pieces kept at most: about 55 MB at the cap of
#: pieces; beyond it a tail is read from its pieces only at its own robot's speed.
MAX_PIECE_ROWS = 50_000
# Nodes per chunk when neighbour lists are built without a full matrix.
_NEIGHBOUR_CHUNK = 512

#: A cost metric as the moves use it: (node-to-node cost, per-node prefix along its route,
#: per-route total).
Metric = tuple[Callable[..., np.ndarray], np.ndarray, np.ndarray]


class Geometry:
    """Coordinates of all nodes, the travel costs between them (unrounded) and the fleet's
    rules in the arrays the moves need.

    Costs are the problem's matrix when it has one (``symmetric`` False when some cost
    differs from its reverse: the moves that reverse a stretch of a route are then left
    out, since their gains would not be exact), else Euclidean distances (depot legs to
    another end or an open end are directional, which the moves respect: only stretches of
    tasks are ever reversed).
    """

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self.num_tasks = n = problem.num_tasks
        self.num_robots = m = problem.num_robots
        points = np.concatenate([problem.tasks, problem.depots], axis=0)
        self.x = np.ascontiguousarray(points[:, 0])
        self.y = np.ascontiguousarray(points[:, 1])
        self.count = count = len(points)
        self.costs = problem.costs
        self.free_ends = problem.free_ends
        self.symmetric = self.costs is None or self.costs.symmetric
        # a distances matrix apart from the travel times matters only for a distance limit
        rules = problem.constraints
        self.distances = problem.distances
        self.lengths_apart = self.distances is not None and bool(
            np.isfinite(rules.max_distance).any()
        )
        self.length_matrix: np.ndarray | None = None
        if self.lengths_apart:
            assert self.distances is not None
            self.symmetric = self.symmetric and self.distances.symmetric
            if count <= FULL_MATRIX_NODES:
                self.length_matrix = self.distances.node_block(np.arange(count))
        self.matrix: np.ndarray | None = None
        if count <= FULL_MATRIX_NODES:
            if self.costs is not None:
                self.matrix = self.costs.node_block(np.arange(count))
            elif self.free_ends:
                nodes = np.arange(count)
                self.matrix = problem.node_distances(nodes[:, None], nodes[None, :])
            else:
                self.matrix = np.hypot(
                    self.x[:, None] - self.x[None, :], self.y[:, None] - self.y[None, :]
                )
            self._flat = self.matrix.ravel()
        self.trivial = rules.trivial
        self.inverse_speed = np.asarray(rules.inverse_speed, dtype=np.float64)
        self.service = np.concatenate([rules.service_time, np.zeros(m)])
        self.max_distance = np.asarray(rules.max_distance)
        self.max_duration = np.asarray(rules.max_duration)
        self.has_limits = rules.has_limits
        self.has_skills = rules.has_skills
        self.allowed = np.concatenate([rules.allowed, np.ones((m, m), dtype=bool)])
        # robots with the same skills are one class: the per-route counts of tasks a class may
        # not take are kept per class (few), not per robot
        classes, self.robot_class = np.unique(rules.robot_skills, axis=0, return_inverse=True)
        self.robot_class = np.asarray(self.robot_class, dtype=np.int64).reshape(-1)
        forbidden = np.zeros((count, len(classes)), dtype=np.int64)
        if self.has_skills:
            first_of = [int(np.flatnonzero(self.robot_class == c)[0]) for c in range(len(classes))]
            forbidden[:n] = ~rules.allowed[:, first_of]
        self.forbidden = forbidden
        # priorities: rank 0 is the highest level present, so a lexicographic comparison of
        # the per-rank counts of left-out tasks puts high priorities first
        levels, rank = np.unique(-rules.priority, return_inverse=True)
        self.priority_rank = np.asarray(rank, dtype=np.int64).reshape(-1)
        self.num_levels = len(levels)
        self.constrained = rules.constrained
        # robots that are interchangeable (same start, end, speed, limits, skills), and those
        # whose tours are interchangeable (same start and end: LKH's cache)
        self.tour_group = tour_groups(problem)
        signature = np.concatenate(
            [
                _start_signature(problem),
                _end_signature(problem),
                rules.speed[:, None],
                rules.max_distance[:, None],
                rules.max_duration[:, None],
                self.robot_class[:, None].astype(np.float64),
            ],
            axis=1,
        )
        self.robot_group = _groups(signature)
        # windows and shifts: a route's value is its end time (``SearchState.durations``)
        self.timed = rules.timed
        self.windows = rules.time_windows
        # the same as nested lists, for timing a few stops in plain floats
        self.window_lists: list[list[list[float]]] = self.windows.tolist() if self.timed else []
        self.shift_start = np.asarray(rules.shift[:, 0])
        self.shift_end = np.asarray(rules.shift[:, 1])
        # the same bounds with their tolerance added (``core.segments.late``), once
        self.shift_limit = with_tolerance(self.shift_end)
        self.window_open = np.ascontiguousarray(self.windows[..., 0])
        self.window_limit = with_tolerance(self.windows[..., 1])
        # O(1) suffix segments are exact for one window per task; a stretch timed for one
        # robot is reused by another only when they drive at the same speed
        self.segmented = bool(
            self.timed and not rules.multi_window and (rules.speed == rules.speed[0]).all()
        )
        # without segments, route tails' piecewise end functions (``SearchState.piece_table``)
        # are kept per distinct speed, so that a tail timed at one robot's speed serves every
        # robot of that speed (2-opt* hands a tail to another robot), when that stays small;
        # else only at the route's own robot's speed (one slot)
        speeds, self.speed_class = np.unique(self.inverse_speed, return_inverse=True)
        self.speed_class = np.asarray(self.speed_class, dtype=np.int64).reshape(-1)
        self.speed_of_class = np.asarray(speeds, dtype=np.float64)
        self.piecewise = bool(self.timed and not self.segmented)
        self.piece_slots = 1
        if self.piecewise and len(speeds) > 1 and len(speeds) * count <= MAX_PIECE_ROWS:
            self.piece_slots = len(speeds)
        # re-planning: each task's previous robot (-1: none), and what moving it costs
        self.has_reassignment = rules.has_reassignment
        self.reassignment_cost = rules.reassignment_cost
        self.previous = np.concatenate([rules.previous_robot, np.full(m, -1)])
        # the padded route matrix serves timed evaluation and reassignment counts
        self.keeps_rows = self.timed or self.has_reassignment

    def distance(self, a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
        """Costs from node index arrays ``a`` to ``b`` (broadcast together)."""
        if self.matrix is not None:
            # a flat ``take`` is several times faster than 2-d fancy indexing
            return np.asarray(self._flat.take(np.asarray(a) * self.count + b))
        if self.costs is not None or self.free_ends:  # large problems: looked up on demand
            return self.problem.node_distances(a, b)
        return _euclidean(self.x[a] - self.x[b], self.y[a] - self.y[b])

    def rows(self, sources: np.ndarray) -> np.ndarray | None:
        """``(len(sources), count)``: the costs between each source and every node, where one
        row serves both directions (symmetric costs, every route closed at its start); None
        otherwise. Gathering a move's costs from these rows is several times faster than
        looking each pair up, and the values are the same to the bit (the matrix is exactly
        symmetric; on demand a difference and its negation square alike)."""
        if not self.symmetric or self.free_ends:
            return None
        if self.matrix is not None:
            return np.asarray(self.matrix.take(sources, axis=0))
        if self.costs is not None:
            return None
        x, y = self.x, self.y
        return _euclidean(x[sources][:, None] - x[None, :], y[sources][:, None] - y[None, :])

    def length(self, a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
        """Route-length costs from ``a`` to ``b`` on the distances matrix kept apart."""
        if self.length_matrix is not None:
            return np.asarray(self.length_matrix.ravel().take(np.asarray(a) * self.count + b))
        assert self.distances is not None
        return self.distances.between(a, b)

    def block(self, nodes: np.ndarray) -> np.ndarray:
        """The ``len(nodes) x len(nodes)`` cost matrix among ``nodes`` (row = from)."""
        if self.matrix is not None:
            return np.asarray(self.matrix[np.ix_(nodes, nodes)])
        if self.costs is not None:
            return self.costs.node_block(nodes)
        if self.free_ends:
            return self.problem.node_distances(nodes[:, None], nodes[None, :])
        x, y = self.x[nodes], self.y[nodes]
        return _euclidean(x[:, None] - x[None, :], y[:, None] - y[None, :])

    def fits(self, robots: np.ndarray, length: np.ndarray, duration: np.ndarray) -> np.ndarray:
        """Mask: routes of ``robots`` with these lengths and durations are within limits.
        With windows or shifts ``duration`` is the route's end time (inf: a window or the
        shift is broken) and the duration limit counts from the start of the shift."""
        if self.timed:
            duration = np.asarray(duration)
            timely = np.isfinite(duration)
            if not self.has_limits:
                return np.asarray(timely)
            on_shift = duration - self.shift_start[robots]
            return np.asarray(
                timely
                & within(length, self.max_distance[robots])
                & within(np.where(timely, on_shift, 0.0), self.max_duration[robots])
            )
        if not self.has_limits:
            return np.ones(np.shape(length), dtype=bool)
        return within(length, self.max_distance[robots]) & within(
            duration, self.max_duration[robots]
        )

    def task_neighbours(self, count: int) -> np.ndarray:
        """``(n, count)``: for each task, the ``count`` nearest other tasks, nearest first.

        Depots are left out on purpose: with hundreds of robots on one depot they would crowd
        out every task; insertions next to a depot are reached through the route's first and
        last tasks, and empty routes are handled separately.
        """
        n = self.num_tasks
        count = min(count, n - 1)
        if count <= 0:
            return np.zeros((n, 0), dtype=np.int64)
        result = np.empty((n, count), dtype=np.int64)
        for start in range(0, n, _NEIGHBOUR_CHUNK):
            rows = np.arange(start, min(n, start + _NEIGHBOUR_CHUNK))
            block = self.distance(rows[:, None], np.arange(n)[None, :]).copy()
            if not self.symmetric:  # near in either direction
                block += self.distance(np.arange(n)[None, :], rows[:, None])
            block[np.arange(len(rows)), rows] = np.inf  # not its own neighbour
            nearest = np.argpartition(block, count - 1, axis=1)[:, :count]
            order = np.argsort(np.take_along_axis(block, nearest, axis=1), axis=1, kind="stable")
            result[rows] = np.take_along_axis(nearest, order, axis=1)
        return result


def _euclidean(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """Lengths of the vectors ``(dx, dy)``: ``sqrt(dx^2 + dy^2)`` (within one unit in the last
    place of ``np.hypot``, about five times faster)."""
    squared = dx * dx + dy * dy
    if isinstance(squared, np.ndarray):
        return np.sqrt(squared, out=squared)
    return np.asarray(np.sqrt(squared))


def _start_signature(problem: Problem) -> np.ndarray:
    n = problem.num_tasks
    if problem.costs is not None:
        return problem.costs.locations[n:, None].astype(np.float64)
    return np.asarray(problem.depots, dtype=np.float64)


def _end_signature(problem: Problem) -> np.ndarray:
    n = problem.num_tasks
    if problem.costs is not None:
        return problem.costs.arrivals[n:, None].astype(np.float64)
    # an open tour ends nowhere: a value no coordinate takes
    return np.where(problem.open_tour[:, None], np.inf, problem.ends)


def tour_groups(problem: Problem) -> np.ndarray:
    """Group of each robot such that robots of one group have the same tours: the same start
    and the same end (speeds and limits do not change the best order of a task set)."""
    return _groups(np.concatenate([_start_signature(problem), _end_signature(problem)], axis=1))


def _groups(signature: np.ndarray) -> np.ndarray:
    """Group index of each row (equal rows, equal group)."""
    _, index = np.unique(signature, axis=0, return_inverse=True)
    return np.asarray(index, dtype=np.int64).reshape(-1)


class SearchState:
    """Routes of one solution with cached per-node values; see the module docstring."""

    def __init__(self, geometry: Geometry, objective: Objective, solution: Solution) -> None:
        self.geometry = geometry
        self.objective = objective
        n, m = geometry.num_tasks, geometry.num_robots
        self.num_tasks, self.num_robots = n, m
        size = n + m
        self.route_of = np.full(size, -1, dtype=np.int64)
        self.route_of[n:] = np.arange(m)
        self.position = np.zeros(size, dtype=np.int64)
        self.successor = np.arange(size, dtype=np.int64)
        self.predecessor = np.arange(size, dtype=np.int64)
        self.prefix = np.zeros(size, dtype=np.float64)
        # edge_out[v]: the travel cost from v to its successor (a depot: to its first task)
        self.edge_out = np.zeros(size, dtype=np.float64)
        self.travel = np.zeros(m, dtype=np.float64)
        self.durations = np.zeros(m, dtype=np.float64)
        # service times along each route (inclusive of the node) and per route
        self.service_prefix = np.zeros(size, dtype=np.float64)
        self.service_total = np.zeros(m, dtype=np.float64)
        # per route and robot class: tasks the class may not take, up to each node / in all
        classes = geometry.forbidden.shape[1]
        self.forbidden_prefix = np.zeros((size, classes), dtype=np.int64)
        self.forbidden_total = np.zeros((m, classes), dtype=np.int64)
        # route lengths on the distances matrix, when kept apart from the travel times
        self.length_prefix = np.zeros(size if geometry.lengths_apart else 0, dtype=np.float64)
        self.length_total = np.zeros(m if geometry.lengths_apart else 0, dtype=np.float64)
        self.sizes = np.zeros(m, dtype=np.int64)
        self.sequences: list[np.ndarray] = [np.zeros(0, dtype=np.int64)] * m
        # windows and shifts: the earliest departure from every node along its route (a
        # depot node: its robot's shift start), each route's tasks in a padded matrix (for
        # exact forward evaluation of the rest of a route), and with one window per task the
        # duration segment of every stretch "this task .. the route's last task"
        timed = geometry.timed
        self.depart = np.zeros(size if timed else 0, dtype=np.float64)
        if timed:
            self.depart[n:] = geometry.shift_start
        self.rows = np.full((m if geometry.keeps_rows else 0, 1), -1, dtype=np.int64)
        # per route, its tasks that had another robot before; per node, those up to it
        self.moved = np.zeros(m if geometry.has_reassignment else 0, dtype=np.int64)
        self.moved_prefix = np.zeros(size if geometry.has_reassignment else 0, dtype=np.int64)
        # without segments (several windows per task, or speeds that differ): per node the
        # service start of the stored schedule and the latest start that still leaves the
        # route's last task when it does now, and per route that time (``timed_ends`` stops
        # timing a candidate forward once it starts a stop of the rest inside that range)
        count = size if timed and not geometry.segmented else 0
        self.begin = np.zeros(count, dtype=np.float64)
        self.latest_begin = np.full(count, -np.inf, dtype=np.float64)
        self.leave_last = np.zeros(m if count else 0, dtype=np.float64)
        # without segments: per speed slot and node the piecewise end function of the
        # stretch "this task .. the route's last task" (``core.segments.tail_pieces``: exact
        # for any number of windows), as ``(slots, size, P)`` arrays padded with -inf bounds;
        # a slot is a distinct speed (``Geometry.piece_slots`` > 1) or the route's own
        # robot's speed (one slot). Built when first read after a route changed
        # (``piece_fresh[route, slot]``); ``piece_known`` is False where a tail had more
        # than ``MAX_TAIL_PIECES`` pieces (it is timed forward instead)
        slots = geometry.piece_slots if count else 0
        # ``piece_table[slot, node, piece]``: (bound with its tolerance, earliest, length)
        self.piece_table = np.zeros((slots, count, 1, 3), dtype=np.float64)
        self.piece_table[..., 0] = -np.inf
        self.piece_known = np.zeros((slots, count), dtype=bool)
        self.piece_fresh = np.zeros((m if count else 0, slots), dtype=bool)
        count = size if geometry.segmented else 0
        self.tail_duration = np.zeros(count, dtype=np.float64)
        self.tail_warp = np.zeros(count, dtype=np.float64)
        self.tail_earliest = np.zeros(count, dtype=np.float64)
        self.tail_latest = np.zeros(count, dtype=np.float64)
        self.tail_limit = np.zeros(count, dtype=np.float64)
        for robot, route in enumerate(solution.routes):
            self.set_route(robot, np.asarray(route, dtype=np.int64))

    # -- copying ---------------------------------------------------------------------------

    def copy(self) -> SearchState:
        twin = object.__new__(SearchState)
        twin.__dict__.update(self.__dict__)
        for name in (
            "route_of",
            "position",
            "successor",
            "predecessor",
            "prefix",
            "edge_out",
            "travel",
            "durations",
            "service_prefix",
            "service_total",
            "forbidden_prefix",
            "forbidden_total",
            "length_prefix",
            "length_total",
            "sizes",
            "depart",
            "rows",
            "moved",
            "moved_prefix",
            "begin",
            "latest_begin",
            "leave_last",
            "piece_table",
            "piece_known",
            "piece_fresh",
            "tail_duration",
            "tail_warp",
            "tail_earliest",
            "tail_latest",
            "tail_limit",
        ):
            setattr(twin, name, getattr(self, name).copy())
        twin.sequences = list(self.sequences)
        return twin

    def to_solution(self) -> Solution:
        return Solution(tuple(tuple(int(t) for t in seq) for seq in self.sequences))

    # -- updates ---------------------------------------------------------------------------

    def set_route(self, robot: int, sequence: np.ndarray) -> None:
        """Replace robot's route; the tasks it no longer visits must be re-homed by the caller
        (or marked unrouted with ``unroute``)."""
        sequence = np.asarray(sequence, dtype=np.int64)
        geometry = self.geometry
        depot = self.num_tasks + robot
        self.sequences[robot] = sequence
        k = len(sequence)
        self.sizes[robot] = k
        if k == 0:
            self.successor[depot] = self.predecessor[depot] = depot
            # the start -> end leg (0 when they coincide or the tour is open)
            self.travel[robot] = float(geometry.distance(depot, depot))
            self.edge_out[depot] = self.travel[robot]
            self.service_total[robot] = 0.0
            self.forbidden_total[robot] = 0
            self.durations[robot] = self.travel[robot] * geometry.inverse_speed[robot]
            if geometry.lengths_apart:
                self.length_total[robot] = float(geometry.length(depot, depot))
            if geometry.keeps_rows:
                self.rows[robot] = -1
            if geometry.has_reassignment:
                self.moved[robot] = 0
            if geometry.timed:
                end = geometry.shift_start[robot] + self.durations[robot]
                self.durations[robot] = np.inf if late(end, geometry.shift_end[robot]) else end
            return
        closed = np.empty(k + 2, dtype=np.int64)
        closed[0] = closed[-1] = depot
        closed[1:-1] = sequence
        edges = self.geometry.distance(closed[:-1], closed[1:])
        self.edge_out[closed[:-1]] = edges
        along = np.cumsum(edges)
        self.route_of[sequence] = robot
        self.position[sequence] = np.arange(1, k + 1)
        self.prefix[sequence] = along[:-1]
        self.successor[sequence] = closed[2:]
        self.predecessor[sequence] = closed[:-2]
        self.successor[depot] = sequence[0]
        self.predecessor[depot] = sequence[-1]
        self.travel[robot] = along[-1]
        if geometry.trivial:
            self.durations[robot] = along[-1]
        else:
            served = np.cumsum(geometry.service[sequence])
            self.service_prefix[sequence] = served
            self.service_total[robot] = served[-1]
            self.durations[robot] = along[-1] * geometry.inverse_speed[robot] + served[-1]
        if geometry.lengths_apart:
            along = np.cumsum(geometry.length(closed[:-1], closed[1:]))
            self.length_prefix[sequence] = along[:-1]
            self.length_total[robot] = along[-1]
        if geometry.has_skills:
            counts = np.cumsum(geometry.forbidden[sequence], axis=0)
            self.forbidden_prefix[sequence] = counts
            self.forbidden_total[robot] = counts[-1]
        if geometry.keeps_rows:
            if self.rows.shape[1] < k:
                grown = np.full((self.num_robots, max(k, 2 * self.rows.shape[1])), -1, np.int64)
                grown[:, : self.rows.shape[1]] = self.rows
                self.rows = grown
            self.rows[robot] = -1
            self.rows[robot, :k] = sequence
        if geometry.has_reassignment:
            previous = geometry.previous[sequence]
            counts = np.cumsum((previous >= 0) & (previous != robot))
            self.moved_prefix[sequence] = counts
            self.moved[robot] = counts[-1]
        if geometry.timed:
            self._time_route(robot, sequence, edges * geometry.inverse_speed[robot])

    def moved_after(
        self, robots: np.ndarray, prefix: np.ndarray, middle: np.ndarray, suffix: np.ndarray
    ) -> np.ndarray:
        """Tasks on new routes (described as for ``timed_ends``) that had another robot in
        the previous plan."""
        geometry = self.geometry
        n = self.num_tasks
        robots = np.asarray(robots, dtype=np.int64)
        count = np.where(prefix < n, self.moved_prefix[prefix], 0)
        previous = geometry.previous
        for column in range(middle.shape[1]):
            node = middle[:, column]
            before = previous[np.where(node >= 0, node, n)]
            count = count + ((node >= 0) & (before >= 0) & (before != robots))
        has = suffix >= 0
        if has.any():
            first = np.where(has, suffix, 0)
            owner = self.route_of[first]
            begin = np.where(has, self.position[first] - 1, self.rows.shape[1])
            rows = self.rows[owner]
            columns = np.arange(rows.shape[1])[None, :]
            inside = (columns >= begin[:, None]) & (rows >= 0)
            before = previous[np.where(rows >= 0, rows, n)]
            hits = inside & (before >= 0) & (before != robots[:, None])
            count = count + hits.sum(axis=1)
        return np.asarray(count)

    def _time_route(self, robot: int, sequence: np.ndarray, legs: np.ndarray) -> None:
        """Earliest departures along the route, its end time (inf: a window or the shift is
        broken) and, with one window per task, the segments of its tails."""
        geometry = self.geometry
        k = len(sequence)
        service = geometry.service[sequence]
        start = float(geometry.shift_start[robot])
        # plain lists: one route, so nothing to vectorise, and no array per stop
        window_lists = geometry.window_lists
        rows = [window_lists[t] for t in sequence.tolist()]
        times = service.tolist()
        leg_list = legs.tolist()
        _, starts, leave, missed = forward_lists(rows, times, leg_list, start)
        begins = np.array(starts)
        self.depart[sequence] = begins + service
        end = leave + leg_list[-1]
        broken = bool(missed) or bool(late(end, geometry.shift_end[robot]))
        self.durations[robot] = np.inf if broken else end
        if not geometry.segmented:
            self.begin[sequence] = begins
            self.leave_last[robot] = leave
            self.latest_begin[sequence] = (
                latest_starts(rows, times, leg_list, leave)
                if not missed
                else -np.inf  # a broken window: the rest is always timed forward
            )
            self.piece_fresh[robot] = False
        else:
            # Vidal's concatenation (``DurationSegment.merge``) on plain floats, backwards
            first = [row[0] for row in rows]
            duration, warp = times[-1], 0.0
            earliest, latest = first[-1]
            tails = [(duration, warp, earliest, latest)]
            for position in range(k - 2, -1, -1):
                delta = times[position] + leg_list[position + 1]  # head: duration s, no warp
                head_e, head_l = first[position]
                wait = max(earliest - delta - head_l, 0.0)
                late_by = max(head_e + delta - latest, 0.0)
                duration = times[position] + duration + leg_list[position + 1] + wait
                warp = warp + late_by
                earliest = max(earliest - delta, head_e) - wait
                latest = min(latest - delta, head_l) + late_by
                tails.append((duration, warp, earliest, latest))
            tails.reverse()
            values = np.array(tails)
            self.tail_duration[sequence] = values[:, 0]
            self.tail_warp[sequence] = values[:, 1]
            self.tail_earliest[sequence] = values[:, 2]
            self.tail_latest[sequence] = values[:, 3]
            # what ``DurationSegment.end_after`` compares an arrival with: the latest start
            # with its tolerance, -inf for a stretch that breaks a window itself (``warped``)
            latest = values[:, 3]
            warped = values[:, 1] > TIME_TOLERANCE * (1.0 + np.abs(latest))  # as ``warped``
            self.tail_limit[sequence] = np.where(warped, -np.inf, with_tolerance(latest))

    def _build_pieces(self, robot: int, slot: int) -> None:
        """The piecewise end functions of ``robot``'s route tails in speed slot ``slot``
        (see ``piece_table``), from the stored edges (the legs ``_time_route`` timed)."""
        geometry = self.geometry
        self.piece_fresh[robot, slot] = True
        sequence = self.sequences[robot]
        if len(sequence) == 0:
            return
        if geometry.piece_slots > 1:
            inverse = float(geometry.speed_of_class[slot])
        else:
            inverse = float(geometry.inverse_speed[robot])
        tasks = sequence.tolist()
        windows = geometry.window_lists
        # legs[i]: into stop i (legs[0], from the start, is not read)
        legs = (self.edge_out[sequence] * inverse).tolist()
        legs.insert(0, 0.0)
        pieces = tail_pieces(
            [windows[t] for t in tasks],
            geometry.service[sequence].tolist(),
            legs,
            MAX_TAIL_PIECES,
        )
        width = max((len(p) for p in pieces if p is not None), default=0)
        table = self.piece_table
        if width > table.shape[2]:
            grown = np.zeros(table.shape[:2] + (width, 3), dtype=np.float64)
            grown[..., 0] = -np.inf
            grown[:, :, : table.shape[2]] = table
            self.piece_table = table = grown
        rows: list[int] = []
        columns: list[int] = []
        values: list[tuple[float, float, float]] = []
        for row, stop in zip(tasks, pieces):
            if stop:
                rows.extend([row] * len(stop))
                columns.extend(range(len(stop)))
                values.extend(stop)
        table[slot, sequence, :, 0] = -np.inf
        self.piece_known[slot, sequence] = [stop is not None for stop in pieces]
        if values:
            entries = np.array(values)
            # the tolerance of ``window_start`` added once here, not per candidate
            entries[:, 0] = with_tolerance(entries[:, 0])
            table[slot, rows, columns] = entries

    def _read_pieces(self, first, has, owner, clock, previous, robots, inverse):
        """``timed_ends``' stretches from ``first`` read from their tails' piecewise end
        functions where there is one at the candidate's speed (where ``has``; inf: a window
        broken); returns the updated ``clock, previous`` and the mask of the candidates
        still to be timed."""
        geometry = self.geometry
        if geometry.piece_slots > 1:
            slot = geometry.speed_class[robots]
            usable = has
        else:
            slot = np.zeros(len(robots), dtype=np.int64)
            usable = has & (inverse == geometry.inverse_speed[owner])
        if not usable.any():
            return clock, previous, has
        stale = usable & ~self.piece_fresh[owner, slot]
        if stale.any():
            slots = self.piece_fresh.shape[1]
            wanted = np.unique(owner[stale] * slots + slot[stale]).tolist()
            for key in wanted:
                self._build_pieces(key // slots, key % slots)
        pieced = usable & self.piece_known[slot, first]
        if not pieced.any():
            return clock, previous, has
        arrival = clock + geometry.distance(previous, first) * inverse
        table = self.piece_table[slot, first]
        leave = pieces_end_after(table[..., 0], table[..., 1], table[..., 2], arrival)
        clock = np.where(pieced, leave, clock)
        previous = np.where(pieced, self.predecessor[self.num_tasks + owner], previous)
        return clock, previous, has & ~pieced

    def timed_ends(
        self, robots: np.ndarray, prefix: np.ndarray, middle: np.ndarray, suffix: np.ndarray
    ) -> np.ndarray:
        """End times of new routes (inf: a window or the shift broken), one per candidate:
        robot ``robots[c]`` drives its current route up to node ``prefix[c]`` (a task of
        its own route, or its depot: nothing before), then the tasks ``middle[c]`` (a row
        padded with -1), then the stretch from task ``suffix[c]`` to the last task of
        ``suffix[c]``'s route (-1: none), then to its own end.

        Exact: the prefix's earliest departure is stored, the middle is timed forward, and
        the stretch in O(1) from its duration segment (one window per task, equal speeds)
        or else timed forward stop by stop (any number of windows)."""
        geometry = self.geometry
        n = self.num_tasks
        robots = np.asarray(robots, dtype=np.int64)
        inverse = geometry.inverse_speed[robots]
        # a broken window makes the clock inf (inf stays inf), so no flag is carried along
        clock = self.depart[prefix]
        previous = np.asarray(prefix, dtype=np.int64)
        for column in range(middle.shape[1]):
            clock, previous = self._visit(middle[:, column], clock, previous, inverse)
        has = (suffix >= 0) & (clock < np.inf)
        if has.any():
            first = np.where(has, suffix, 0)
            owner = self.route_of[first]
            last = self.predecessor[n + owner]
            if geometry.segmented:
                # ``DurationSegment.end_after`` of the stored tail segment
                arrival = clock + geometry.distance(previous, first) * inverse
                leave = np.maximum(arrival, self.tail_earliest[first]) + self.tail_duration[first]
                leave = np.where(arrival <= self.tail_limit[first], leave, np.inf)
                clock = np.where(has, leave, clock)
                previous = np.where(has, last, previous)
            else:
                # the stretch's piecewise end function where there is one at this speed,
                # else timed forward stop by stop
                clock, previous, rest = self._read_pieces(
                    first, has, owner, clock, previous, robots, inverse
                )
                if rest.any():
                    ok = np.ones(len(robots), dtype=bool)
                    clock, previous, ok = self._time_rest(
                        first, rest, owner, clock, previous, ok, inverse
                    )
                    clock = np.where(ok, clock, np.inf)
        end = clock + geometry.distance(previous, n + robots) * inverse
        return np.asarray(np.where(end <= geometry.shift_limit[robots], end, np.inf))

    def timed_pair_ends(
        self,
        robots_a: np.ndarray,
        route_a: tuple[np.ndarray, np.ndarray, np.ndarray],
        robots_b: np.ndarray,
        route_b: tuple[np.ndarray, np.ndarray, np.ndarray],
    ) -> tuple[np.ndarray, np.ndarray]:
        """``timed_ends`` of the two new routes of each candidate move (``(prefix, middle,
        suffix)`` each), in one call: the same values, half the numpy steps."""
        count = len(robots_a)
        (prefix_a, middle_a, suffix_a), (prefix_b, middle_b, suffix_b) = route_a, route_b
        width = max(middle_a.shape[1], middle_b.shape[1])
        middle = np.full((2 * count, width), -1, dtype=np.int64)
        middle[:count, : middle_a.shape[1]] = middle_a
        middle[count:, : middle_b.shape[1]] = middle_b
        ends = self.timed_ends(
            np.concatenate([robots_a, robots_b]),
            np.concatenate([prefix_a, prefix_b]),
            middle,
            np.concatenate([suffix_a, suffix_b]),
        )
        return ends[:count], ends[count:]

    def _time_rest(self, first, has, owner, clock, previous, ok, inverse):
        """``timed_ends``' stretch from ``first`` to its route's last task, timed forward
        stop by stop (where ``has``). A candidate that starts a stop of the stretch no
        earlier than the stored schedule does and no later than ``latest_begin`` leaves the
        last task exactly when the stored schedule does (arrival is monotone in the start
        and waiting is allowed), so it is done: only the others are timed on. That holds at
        the speed the stretch was timed at (its own robot's)."""
        geometry = self.geometry
        n = self.num_tasks
        position = self.position[first] - 1  # 0-based column in ``rows``
        remaining = np.where(has, self.sizes[owner] - position, 0)
        same_speed = inverse == geometry.inverse_speed[owner]
        last = self.predecessor[n + owner]
        width = self.rows.shape[1] - 1
        for step in range(int(remaining.max())):
            active = remaining > step
            if not active.any():
                break
            at = np.minimum(position + step, width)
            safe = np.where(active, self.rows[owner, at], 0)
            arrival = clock + geometry.distance(previous, safe) * inverse
            begin = service_starts(geometry.window_open, geometry.window_limit, safe, arrival)
            ok = ok & (~active | np.isfinite(begin))
            begin = np.where(np.isfinite(begin), begin, arrival)
            clock = np.where(active, begin + geometry.service[safe], clock)
            previous = np.where(active, safe, previous)
            done = (
                active
                & same_speed
                & (begin >= self.begin[safe])
                & (begin <= self.latest_begin[safe])
            )
            if done.any():
                clock = np.where(done, self.leave_last[owner], clock)
                previous = np.where(done, last, previous)
                remaining = np.where(done, 0, remaining)
            left = np.flatnonzero(remaining > step + 1)
            if len(left) <= SCALAR_REST:
                # few candidates are still being timed: a numpy step costs as much for one
                # candidate as for all, so finish them one by one in plain floats
                clock, previous, ok = clock.copy(), previous.copy(), ok.copy()
                for c in left.tolist():
                    start = int(position[c]) + step + 1
                    stop = start + int(remaining[c]) - step - 1
                    clock[c], previous[c], ok[c] = self._time_stops(
                        int(owner[c]),
                        start,
                        stop,
                        float(clock[c]),
                        int(previous[c]),
                        bool(ok[c]),
                        float(inverse[c]),
                        bool(same_speed[c]),
                    )
                break
        return clock, previous, ok

    def _time_stops(self, owner, start, stop, clock, previous, ok, inverse, same_speed):
        """``_time_rest`` for one candidate from column ``start`` to ``stop`` of ``owner``'s
        route, in plain floats (the same operations as the numpy steps, so the same values):
        ``(leave, last node, ok)``."""
        geometry = self.geometry
        windows = geometry.window_lists
        matrix = geometry.matrix
        service = geometry.service
        sequence = self.sequences[owner].tolist()
        for column in range(start, stop):
            node = sequence[column]
            if matrix is not None:
                leg = matrix.item(previous, node)
            else:
                leg = float(geometry.distance(previous, node))
            arrival = clock + leg * inverse
            begin = window_start(arrival, windows[node])
            if begin == INFINITY:
                ok = False
                begin = arrival
            clock = begin + service.item(node)
            previous = node
            if same_speed and self.begin.item(node) <= begin <= self.latest_begin.item(node):
                last = self.predecessor.item(self.num_tasks + owner)
                return self.leave_last.item(owner), last, ok
        return clock, previous, ok

    def _visit(self, node, clock, previous, inverse):
        """One forward step of ``timed_ends`` where ``node >= 0``: drive to ``node``, wait
        for its window, serve it (inf: its windows closed before the arrival)."""
        geometry = self.geometry
        active = node >= 0
        if active.all():
            arrival = clock + geometry.distance(previous, node) * inverse
            begin = service_starts(geometry.window_open, geometry.window_limit, node, arrival)
            return begin + geometry.service[node], node
        if not active.any():
            return clock, previous
        safe = np.where(active, node, 0)
        arrival = clock + geometry.distance(previous, safe) * inverse
        begin = service_starts(geometry.window_open, geometry.window_limit, safe, arrival)
        clock = np.where(active, begin + geometry.service[safe], clock)
        return clock, np.where(active, safe, previous)

    def sequence_timing(self, robot: int, sequence: np.ndarray) -> tuple[int, float]:
        """``(windows missed, end time)`` of ``robot`` driving ``sequence`` from its shift
        start: one forward pass in plain floats (one route, so no vectorising to gain)."""
        geometry = self.geometry
        sequence = np.asarray(sequence, dtype=np.int64)
        depot = self.num_tasks + robot
        path = np.concatenate([[depot], sequence, [depot]])
        legs = (geometry.distance(path[:-1], path[1:]) * geometry.inverse_speed[robot]).tolist()
        window_lists = geometry.window_lists
        _, _, leave, missed = forward_lists(
            [window_lists[t] for t in sequence.tolist()],
            geometry.service[sequence].tolist(),
            legs,
            float(geometry.shift_start[robot]),
        )
        return len(missed), leave + legs[-1]

    def sequence_end(self, robot: int, sequence: np.ndarray) -> float:
        """End time of ``robot`` driving ``sequence`` (inf: a window or the shift broken)."""
        missed, end = self.sequence_timing(robot, sequence)
        if missed or late(end, self.geometry.shift_end[robot]):
            return float(np.inf)
        return end

    def unroute(self, tasks: np.ndarray) -> None:
        self.route_of[tasks] = -1

    def travel_metric(self) -> Metric:
        return self.geometry.distance, self.prefix, self.travel

    def length_metric(self) -> Metric:
        """The metric the distance limit applies to (the travel costs unless kept apart)."""
        if self.geometry.lengths_apart:
            return self.geometry.length, self.length_prefix, self.length_total
        return self.travel_metric()

    def route_lengths(self) -> np.ndarray:
        """Per-route lengths as the distance limit measures them."""
        return self.length_total if self.geometry.lengths_apart else self.travel

    def route_fits(self, robot: int, sequence: np.ndarray) -> bool:
        """Would ``sequence`` (same tasks as robot's route, other order) keep its limits? Only
        a separate distance metric can say no: a shorter tour is never a longer duration."""
        geometry = self.geometry
        if geometry.timed:
            # with windows a shorter tour may end later, or miss a window: keep it only if
            # it ends no later (and within the duration limit, counted from the shift)
            end = self.sequence_end(robot, sequence)
            tolerance = 1e-12 * (1.0 + abs(end)) if np.isfinite(end) else 0.0
            if not end <= self.durations[robot] + tolerance:
                return False
            on_shift = end - geometry.shift_start[robot]
            if not within(on_shift, geometry.max_duration[robot]):
                return False
        if not (geometry.lengths_apart and geometry.has_limits):
            return True
        depot = self.num_tasks + robot
        path = np.concatenate([[depot], np.asarray(sequence, dtype=np.int64), [depot]])
        length = float(geometry.length(path[:-1], path[1:]).sum())
        return bool(within(length, geometry.max_distance[robot]))

    def pool(self) -> np.ndarray:
        """The tasks no route visits (unassigned), highest priority first."""
        tasks = np.flatnonzero(self.route_of[: self.num_tasks] < 0)
        if len(tasks) > 1:
            tasks = tasks[np.argsort(self.geometry.priority_rank[tasks], kind="stable")]
        return tasks

    # -- objective -------------------------------------------------------------------------

    def value(self) -> float:
        value = self.objective(self.durations)
        if self.geometry.has_reassignment:
            value += self.geometry.reassignment_cost * float(self.moved.sum())
        return value

    def left_out(self) -> tuple[int, ...]:
        """Unassigned tasks per priority level, highest level first (() when none is)."""
        tasks = np.flatnonzero(self.route_of[: self.num_tasks] < 0)
        if len(tasks) == 0:
            return ()
        counts = np.bincount(self.geometry.priority_rank[tasks], minlength=self.geometry.num_levels)
        return tuple(int(c) for c in counts)

    def key(self) -> tuple[tuple[int, ...], float, tuple[float, ...]]:
        """Lexicographic rank: the tasks left out (high priorities first; none beats any),
        the objective, then the durations longest first (plateaus)."""
        return self.left_out(), self.value(), tuple(np.sort(self.durations)[::-1].tolist())

    def top_three(self) -> tuple[np.ndarray, np.ndarray]:
        """Indices and lengths of the three longest routes (padded with -1 and 0)."""
        m = self.num_robots
        count = min(3, m)
        order = np.argsort(-self.durations, kind="stable")[:count]
        indices = np.full(3, -1, dtype=np.int64)
        values = np.zeros(3, dtype=np.float64)
        indices[:count] = order
        values[:count] = self.durations[order]
        return indices, values

    def values_after(self, route, new_length, moved_change=None) -> np.ndarray:
        """Objective after one route takes a new duration (arrays: one entry per candidate);
        ``moved_change``: how many more tasks end off their previous robot."""
        lengths = self.durations
        w = self.objective.makespan_weight
        total = lengths.sum() - lengths[route] + new_length
        others = np.where(np.argmax(lengths) == route, _second(lengths), lengths.max())
        value = w * np.maximum(others, new_length) + (1.0 - w) * total / self.num_robots
        return self._with_moves(value, moved_change)

    def _with_moves(self, value: np.ndarray, moved_change) -> np.ndarray:
        geometry = self.geometry
        if not geometry.has_reassignment:
            return value
        moved = float(self.moved.sum())
        if moved_change is not None:
            moved = moved + moved_change
        return np.asarray(value + geometry.reassignment_cost * moved)

    def pair_values(self, route_a, route_b, new_a, new_b, moved_change=None) -> np.ndarray:
        """Objective after routes ``route_a`` and ``route_b`` (distinct) take durations ``new_a``
        and ``new_b``; every argument may be an array (one entry per candidate move);
        ``moved_change``: how many more tasks end off their previous robot."""
        indices, values = self.top_three()
        first_ok = (indices[0] != route_a) & (indices[0] != route_b)
        second_ok = (indices[1] != route_a) & (indices[1] != route_b)
        others = np.where(first_ok, values[0], np.where(second_ok, values[1], values[2]))
        new_max = np.maximum(np.maximum(new_a, new_b), others)
        durations = self.durations
        total = durations.sum() - durations[route_a] - durations[route_b] + new_a + new_b
        w = self.objective.makespan_weight
        return self._with_moves(w * new_max + (1.0 - w) * total / self.num_robots, moved_change)


def _second(lengths: np.ndarray) -> float:
    """The second largest entry (0 with a single entry)."""
    if len(lengths) < 2:
        return 0.0
    return float(np.partition(lengths, len(lengths) - 2)[len(lengths) - 2])


def left_out_counts(problem: Problem, tasks: np.ndarray) -> tuple[int, ...]:
    """``tasks`` (left out) counted per priority level present, highest first; () for none
    (the first part of ``SearchState.key``, for solutions outside a search)."""
    if len(tasks) == 0:
        return ()
    levels, rank = np.unique(-problem.constraints.priority, return_inverse=True)
    counts = np.bincount(np.asarray(rank).reshape(-1)[tasks], minlength=len(levels))
    return tuple(int(c) for c in counts)


def solution_rank(
    problem: Problem, solution: Solution, objective: Objective
) -> tuple[tuple[int, ...], float]:
    """How good a solution is: its left-out tasks first, then the objective on durations."""
    left_out = left_out_counts(problem, solution.unassigned(problem.num_tasks))
    value = objective(solution.values(problem))
    rules = problem.constraints
    if rules.has_reassignment:
        value += rules.reassignment_cost * rules.reassigned(solution.assignment(problem.num_tasks))
    return left_out, value
