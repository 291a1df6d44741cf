"""Routing with pickups and deliveries: precedence and capacity on top of a plain tour order.

LKH orders a plain TSP: it knows neither that a shipment's pickup must come before its
delivery on the same route nor what a robot can carry. This module keeps both, with the core's
rules (``core.segments``: ``LoadSegment``, the window schedule; ``Solution.load_violations``):

* ``Insertion`` holds routes under construction and inserts a *unit* (a plain task, or a
  shipment's two nodes together) at its cheapest feasible place. A pair's candidates are every
  pickup edge ``i`` and delivery edge ``j >= i`` of a route, evaluated at once with numpy: the
  travel delta as a ``(k + 1, k + 1)`` table, the load as the range maxima of the route's load
  profile (the amount is on board from ``i`` to ``j``: ``max(load[i..j]) + amount <=
  capacity``; a plain task needs the prefix maximum up to its edge plus its delivery and the
  suffix maximum plus its pickup), the distance and duration limits from the route's totals.
  With windows or shifts, the cheapest candidates that pass those checks are timed exactly
  (``route_schedule``, any number of windows) and the earliest end wins.
* ``order_with_precedence`` turns a tour order (LKH's) into a feasible route: both directions
  of the tour are tried, every shipment whose delivery comes before its pickup is taken out and
  put back as a pair at its cheapest feasible place, and while the load exceeds the capacity
  somewhere the unit carrying most there is taken out (and put back where it fits).
* ``insertion_route``: cheapest insertion of a robot's units from an empty route.

``benchmarks/tools/precedence_routing.py`` measures the two against each other
(``docs/architecture.md``, "Routing with pickups and deliveries").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..core.constraints import within
from ..core.objective import Objective
from ..core.problem import Problem
from ..core.segments import forward_pass, late, route_schedule, window_start

#: Up to this many nodes (tasks and depots) the travel costs are looked up in one matrix built
#: once (a float64 matrix of this size is 32 MB); beyond, from the problem on each candidate.
MATRIX_MAX_NODES = 2000
#: With windows or shifts, this many of a route's cheapest candidates (by travel) that pass
#: the load and limit checks are timed exactly; the earliest end among the feasible wins.
TIMED_CHECKS = 8


@dataclass(frozen=True)
class RouteValue:
    """One route evaluated exactly: whether it keeps every rule, its value (the duration, or
    the end time with windows or shifts) and its length (the distance metric)."""

    feasible: bool
    value: float
    length: float
    travel: float


@dataclass
class _Route:
    """One route and the arrays cheapest insertion reads (rebuilt when the route changes)."""

    nodes: list[int]
    starts: np.ndarray  # each edge's tail (the start node first)
    ends: np.ndarray  # each edge's head (the end node last)
    edges: np.ndarray  # travel cost of each edge
    lengths: np.ndarray  # distance-metric length of each edge
    profile: np.ndarray  # (k + 1, D): on board at the start and after each stop
    evaluated: RouteValue
    leaves: list[float]  # timed: when each stop is left on the earliest schedule
    #: (k + 1, k + 1, D): the most on board over points i..j (built on first use)
    span_most: np.ndarray | None = None


class Insertion:
    """Routes under construction (``routes[j]``: robot ``j``'s node order) with cheapest
    feasible insertion of units; every route it builds keeps every rule of the problem."""

    def __init__(
        self, problem: Problem, routes: Sequence[Sequence[int]], objective: Objective
    ) -> None:
        self.problem = problem
        self.rules = problem.constraints
        self.objective = objective
        self.n = problem.num_tasks
        nodes = np.arange(self.n + problem.num_robots)
        self._matrix = (
            problem.node_distances(nodes[:, None], nodes[None, :])
            if len(nodes) <= MATRIX_MAX_NODES
            else None
        )
        self._windows = self.rules.time_windows.tolist() if self.rules.timed else []
        # the core's load rule (``core.segments.LoadSegment.stops``) per node, once: what a
        # node puts on board at the start (a plain task's delivery) and its change on the way
        rules = self.rules
        kind = rules.role[:, None]
        zero = np.zeros_like(rules.amount)
        handed = np.where(kind == 1, rules.amount, np.where(kind == 2, -rules.amount, rules.pickup))
        self._start_load = np.where(kind == 0, rules.delivery, zero)
        self._change = handed - self._start_load
        # room a robot's start load must leave free (``Constraints.start_reserve``, a committed
        # chain's peak): it binds the start point only, so it is checked apart from the profile
        self._reserved = bool(rules.num_dimensions and rules.start_reserve.any())
        self._stack: _Padded | None = None
        self._routes = [self._build(robot, list(route)) for robot, route in enumerate(routes)]

    # --- exact evaluation -------------------------------------------------------------
    def evaluate(self, robot: int, nodes: Sequence[int]) -> RouteValue:
        """``robot`` serving ``nodes`` in this order: every rule checked exactly (skills,
        shipments and loads, distance and duration limits, windows and shift)."""
        problem, n = self.problem, self.n
        tasks = np.asarray(nodes, dtype=np.int64)
        path = np.concatenate([[n + robot], tasks, [n + robot]])
        legs = problem.node_distances(path[:-1], path[1:])
        lengths = legs
        if problem.distances is not None:
            lengths = problem.distances.between(path[:-1], path[1:])
        return self._evaluated(robot, tasks, legs, lengths, None)

    def _evaluated(
        self,
        robot: int,
        tasks: np.ndarray,
        legs: np.ndarray,
        lengths: np.ndarray,
        profile: np.ndarray | None,
    ) -> RouteValue:
        """``evaluate`` from the route's legs, their lengths and (if known) its profile."""
        rules = self.rules
        travel = float(legs.sum())
        length = travel if lengths is legs else float(lengths.sum())
        feasible = bool(rules.allowed[tasks, robot].all()) and self._carries(robot, tasks, profile)
        if rules.timed:
            schedule = route_schedule(
                legs * rules.inverse_speed[robot],
                rules.service_time[tasks],
                rules.time_windows,
                tasks,
                float(rules.shift[robot, 0]),
                float(rules.shift[robot, 1]),
            )
            duration, value = schedule.duration, schedule.end_time
            feasible = feasible and schedule.feasible
        else:
            duration = travel * float(rules.inverse_speed[robot])
            duration += float(rules.service_time[tasks].sum())
            value = duration
        feasible = (
            feasible
            and bool(within(length, rules.max_distance[robot]))
            and bool(within(duration, rules.max_duration[robot]))
        )
        return RouteValue(feasible, float(value), length, travel)

    def _carries(self, robot: int, tasks: np.ndarray, profile: np.ndarray | None = None) -> bool:
        """Both nodes of every shipment on the route, pickup first, and the load within the
        robot's capacity everywhere (``profile``: the route's, when known)."""
        rules = self.rules
        if rules.has_pairs and len(tasks):
            partner = rules.pair[tasks]
            paired = np.flatnonzero(partner >= 0)
            if len(paired):
                position = np.full(self.n, -1, dtype=np.int64)
                position[tasks] = np.arange(len(tasks))
                other = position[partner[paired]]
                pickup = rules.role[tasks[paired]] == 1
                # a partner off the route, or on the wrong side of its node
                if (other < 0).any() or ((other < paired) == pickup).any():
                    return False
        if rules.num_dimensions and len(tasks):
            if profile is None:
                profile = self._profile(tasks)
            capacity = rules.capacity[robot]
            if late(profile, capacity).any() or late(0.0, profile).any():
                return False
        if self._reserved and len(tasks):
            assert profile is not None
            if late(profile[0] + rules.start_reserve[robot], rules.capacity[robot]).any():
                return False
        return True

    def _profile(self, tasks: np.ndarray) -> np.ndarray:
        # ``core.segments.load_profile`` from the per-node rows kept once (the same numbers)
        start = self._start_load[tasks].sum(axis=0)
        loads = np.empty((len(tasks) + 1, self.rules.num_dimensions))
        loads[0] = start
        np.cumsum(self._change[tasks], axis=0, out=loads[1:])
        loads[1:] += start
        return loads

    def _build(self, robot: int, nodes: list[int]) -> _Route:
        n = self.n
        path = np.array([n + robot, *nodes, n + robot], dtype=np.int64)
        edges = self.problem.node_distances(path[:-1], path[1:])
        if self.problem.distances is not None:
            lengths = self.problem.distances.between(path[:-1], path[1:])
        else:
            lengths = edges
        tasks = np.asarray(nodes, dtype=np.int64)
        if self.rules.num_dimensions:
            profile = self._profile(tasks)
        else:
            profile = np.zeros((len(nodes) + 1, 0))
        leaves: list[float] = []
        if self.rules.timed and nodes:
            rules = self.rules
            times = edges * rules.inverse_speed[robot]
            _, starts, _, _ = forward_pass(
                times, rules.service_time[tasks], rules.time_windows, tasks, rules.shift[robot, 0]
            )
            leaves = (starts + rules.service_time[tasks]).tolist()
        evaluated = self._evaluated(robot, tasks, edges, lengths, profile)
        return _Route(nodes, path[:-1], path[1:], edges, lengths, profile, evaluated, leaves)

    def _timed_end(self, robot: int, route: _Route, nodes: list[int], edge: int) -> float:
        """When ``robot`` ends ``nodes`` on its earliest schedule (inf: a window or its shift
        broken), timed from ``edge`` on: the stops before it are ``route``'s, unchanged."""
        rules, n = self.rules, self.n
        inverse = float(rules.inverse_speed[robot])
        time = route.leaves[edge - 1] if edge > 0 else float(rules.shift[robot, 0])
        previous = nodes[edge - 1] if edge > 0 else n + robot
        service = rules.service_time
        for task in nodes[edge:]:
            time += float(self._distance(previous, task)) * inverse
            begin = window_start(time, self._windows[task])
            if begin == np.inf:
                return np.inf
            time = begin + float(service[task])
            previous = task
        time += float(self._distance(previous, n + robot)) * inverse
        return np.inf if late(time, rules.shift[robot, 1]) else time

    # --- the plan ---------------------------------------------------------------------
    @property
    def routes(self) -> list[list[int]]:
        return [list(route.nodes) for route in self._routes]

    def values(self) -> np.ndarray:
        return np.array([route.evaluated.value for route in self._routes], dtype=np.float64)

    def feasible(self, robot: int) -> bool:
        return self._routes[robot].evaluated.feasible

    def set_route(self, robot: int, nodes: Sequence[int]) -> None:
        self._routes[robot] = self._build(robot, [int(t) for t in nodes])
        self._stack = None

    def remove(self, robot: int, units: Sequence[int]) -> None:
        """Take tasks (both nodes of each shipment named) off ``robot``'s route."""
        gone = set(self.unit_nodes(units))
        self.set_route(robot, [t for t in self._routes[robot].nodes if t not in gone])

    def unit_nodes(self, units: Sequence[int]) -> list[int]:
        """The nodes of the units ``units`` (a shipment named by either node: both)."""
        pair = self.rules.pair
        nodes: list[int] = []
        for task in units:
            nodes.append(int(task))
            if pair[task] >= 0:
                nodes.append(int(pair[task]))
        return nodes

    # --- cheapest insertion -----------------------------------------------------------
    def best_place(self, robot: int, unit: int) -> tuple[float, list[int]] | None:
        """The cheapest feasible route of ``robot`` with ``unit`` (a plain task or a
        shipment's pickup node) inserted: ``(new value, new node order)``, None if nowhere."""
        rules, route = self.rules, self._routes[robot]
        if not route.evaluated.feasible:
            return None
        second = int(rules.pair[unit]) if rules.pair[unit] >= 0 else -1
        if not rules.allowed[unit, robot]:
            return None
        distance = self._distance
        k = len(route.nodes)
        a, b, edge = route.starts, route.ends, route.edges
        into = distance(a, unit) + distance(unit, b)
        delta_one = into - edge
        if second < 0:
            delta = delta_one[None, :]
            ok = self._fits_single(robot, unit)[None, :]
        else:
            delta_two = distance(a, second) + distance(second, b) - edge
            delta = delta_one[:, None] + delta_two[None, :]
            adjacent = distance(a, unit) + distance(unit, second) + distance(second, b) - edge
            np.fill_diagonal(delta, adjacent)
            ok = _upper(k + 1) & self._fits_pair(robot, unit)
        ok = ok & self._within_limits(robot, unit, second, delta, route)
        if not ok.any():
            return None
        speed = float(rules.inverse_speed[robot])
        service = float(rules.service_time[unit]) + (
            float(rules.service_time[second]) if second >= 0 else 0.0
        )
        if not rules.timed:
            flat = np.where(ok, delta, np.inf).ravel()
            cell = int(np.argmin(flat))
            value = route.evaluated.value + float(flat[cell]) * speed + service
            return value, self._placed(route.nodes, unit, second, cell, delta.shape[1])
        cells = np.flatnonzero(ok.ravel())
        cells = cells[np.argsort(delta.ravel()[cells], kind="stable")][:TIMED_CHECKS]
        best: tuple[float, list[int]] | None = None
        exact = np.isfinite(rules.max_duration[robot])  # the duration needs the full schedule
        for cell in cells.tolist():
            nodes = self._placed(route.nodes, unit, second, cell, delta.shape[1])
            if exact:
                checked = self.evaluate(robot, nodes)
                value = checked.value if checked.feasible else np.inf
            else:
                first, last = divmod(cell, delta.shape[1])
                value = self._timed_end(robot, route, nodes, first if second >= 0 else last)
            if np.isfinite(value) and (best is None or value < best[0]):
                best = (value, nodes)
        return best

    def _distance(self, a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
        if self._matrix is None:
            return self.problem.node_distances(a, b)
        return np.asarray(self._matrix[a, b])

    @staticmethod
    def _placed(nodes: list[int], unit: int, second: int, cell: int, width: int) -> list[int]:
        i, j = divmod(cell, width)
        if second < 0:
            return nodes[:j] + [unit] + nodes[j:]
        return nodes[:i] + [unit] + nodes[i:j] + [second] + nodes[j:]

    def _fits_single(self, robot: int, task: int) -> np.ndarray:
        """Per edge: a plain task inserted there keeps the load within the capacity (its
        delivery is on board up to it, its pickup after it)."""
        rules, profile = self.rules, self._routes[robot].profile
        if not rules.num_dimensions:
            return np.ones(len(profile), dtype=bool)
        capacity = rules.capacity[robot]
        before = np.maximum.accumulate(profile, axis=0) + rules.delivery[task]
        after = np.maximum.accumulate(profile[::-1], axis=0)[::-1] + rules.pickup[task]
        bad = late(before, capacity) | late(after, capacity)
        if self._reserved:  # its delivery is on board at the start, beside the reserve
            start = profile[0] + rules.start_reserve[robot] + rules.delivery[task]
            bad |= late(start, capacity)[None, :]
        return np.asarray(~bad.any(axis=1))

    def _fits_pair(self, robot: int, pickup: int) -> np.ndarray:
        """``(k + 1, k + 1)``: the shipment picked up at edge ``i`` and dropped at edge ``j``
        keeps the load within capacity (its amount is on board over ``load[i..j]``)."""
        rules, route = self.rules, self._routes[robot]
        profile = route.profile
        size = len(profile)
        if not rules.num_dimensions:
            return np.ones((size, size), dtype=bool)
        if route.span_most is None:  # the route's range maxima, whatever the shipment
            span = np.where(_upper(size)[:, :, None], profile[None, :, :], -np.inf)
            route.span_most = np.maximum.accumulate(span, axis=1)
        most = route.span_most + rules.amount[pickup]
        return np.asarray(~late(most, rules.capacity[robot]).any(axis=2))

    def _within_limits(
        self, robot: int, unit: int, second: int, delta: np.ndarray, route: _Route
    ) -> np.ndarray:
        """Candidates that keep the distance and (untimed) duration limits."""
        rules = self.rules
        ok = np.ones(delta.shape, dtype=bool)
        limit = float(rules.max_distance[robot])
        if np.isfinite(limit):
            if self.problem.distances is None:
                grown = delta
            else:
                metric = self.problem.distances.between
                a, b = route.starts, route.ends
                one = metric(a, unit) + metric(unit, b) - route.lengths
                if second < 0:
                    grown = one[None, :]
                else:
                    two = metric(a, second) + metric(second, b) - route.lengths
                    grown = one[:, None] + two[None, :]
                    adjacent = (
                        metric(a, unit) + metric(unit, second) + metric(second, b) - route.lengths
                    )
                    np.fill_diagonal(grown, adjacent)
            ok &= within(route.evaluated.length + grown, limit)
        duration_limit = float(rules.max_duration[robot])
        if np.isfinite(duration_limit) and not rules.timed:
            service = float(rules.service_time[unit])
            service += float(rules.service_time[second]) if second >= 0 else 0.0
            grown_time = delta * float(rules.inverse_speed[robot]) + service
            ok &= within(route.evaluated.value + grown_time, duration_limit)
        return ok

    def _batched(self) -> bool:
        """Every robot's candidates can be weighed in one numpy pass: untimed (the timed check
        walks each candidate's schedule) and one metric for the length limit."""
        return (
            self._matrix is not None
            and not self.rules.timed
            and (self.problem.distances is None or not np.isfinite(self.rules.max_distance).any())
        )

    def _padded(self) -> _Padded:
        """The routes' insertion arrays stacked, one row per robot (rebuilt when they change)."""
        if self._stack is None:
            self._stack = _Padded.of(self, self._routes)
        return self._stack

    def best_places(self, unit: int) -> tuple[np.ndarray, np.ndarray]:
        """``best_place`` for every robot at once (untimed, ``_batched``): per robot the new
        value (inf: nowhere) and the cell of its cheapest feasible candidate."""
        rules, stack = self.rules, self._padded()
        d = self._matrix
        assert d is not None
        second = int(rules.pair[unit]) if rules.pair[unit] >= 0 else -1
        size = stack.size
        tails, heads, edges = stack.tails, stack.heads, stack.edges
        valid = stack.valid
        one = d[tails, unit] + d[unit, heads] - edges
        capacity = rules.capacity[:, None, None, :]
        if second < 0:
            delta = np.where(valid, one, np.inf)[:, None, :]
            if rules.num_dimensions:
                bad = late(stack.before + rules.delivery[unit], capacity[:, 0]) | late(
                    stack.after + rules.pickup[unit], capacity[:, 0]
                )
                if self._reserved:  # the start point keeps its reserve (``_fits_single``)
                    start = stack.before[:, :1] + rules.start_reserve[:, None, :]
                    bad = bad | late(start + rules.delivery[unit], capacity[:, 0])
                delta = np.where(bad.any(axis=2)[:, None, :], np.inf, delta)
        else:
            two = d[tails, second] + d[second, heads] - edges
            delta = one[:, :, None] + two[:, None, :]
            adjacent = d[tails, unit] + d[unit, second] + d[second, heads] - edges
            diagonal = np.arange(size)
            delta[:, diagonal, diagonal] = adjacent
            ok = _upper(size)[None] & valid[:, :, None] & valid[:, None, :]
            if rules.num_dimensions:
                ok &= ~late(stack.span + rules.amount[unit], capacity).any(axis=3)
            delta = np.where(ok, delta, np.inf)
        speed = rules.inverse_speed[:, None, None]
        service = float(rules.service_time[unit])
        service += float(rules.service_time[second]) if second >= 0 else 0.0
        values = stack.values[:, None, None]
        limited = ~within(stack.lengths[:, None, None] + delta, rules.max_distance[:, None, None])
        limited |= ~within(values + (delta * speed + service), rules.max_duration[:, None, None])
        delta = np.where(limited, np.inf, delta)
        flat = delta.reshape(len(delta), -1)
        cells = np.argmin(flat, axis=1)
        best = flat[np.arange(len(flat)), cells]
        new_values = stack.values + best * rules.inverse_speed + service
        usable = np.isfinite(best) & rules.allowed[unit] & stack.feasible
        return np.where(usable, new_values, np.inf), cells

    def insert(self, unit: int, robots: Sequence[int] | None = None) -> int:
        """Insert ``unit`` where the objective grows least (over ``robots``, default all);
        returns the robot, or -1 when it fits nowhere (then nothing changes)."""
        if robots is None and self._batched():
            return self._insert_batched(unit)
        values = self.values()
        candidates = range(len(self._routes)) if robots is None else robots
        best_robot, best_score, best_nodes = -1, np.inf, None
        for robot in candidates:
            placed = self.best_place(robot, unit)
            if placed is None:
                continue
            trial = values.copy()
            trial[robot] = placed[0]
            score = self.objective(trial)
            if score < best_score:
                best_robot, best_score, best_nodes = robot, score, placed[1]
        if best_nodes is not None:
            self.set_route(best_robot, best_nodes)
        return best_robot

    def _insert_batched(self, unit: int) -> int:
        new_values, cells = self.best_places(unit)
        usable = np.flatnonzero(np.isfinite(new_values))
        if len(usable) == 0:
            return -1
        values = self.values()
        trials = np.repeat(values[None, :], len(usable), axis=0)
        trials[np.arange(len(usable)), usable] = new_values[usable]
        # the objective of each trial in one pass (ties: lowest robot)
        scores = self.objective.batch(trials)
        robot = int(usable[int(np.argmin(scores))])
        second = int(self.rules.pair[unit]) if self.rules.pair[unit] >= 0 else -1
        size = self._padded().size
        nodes = self._placed(self._routes[robot].nodes, unit, second, int(cells[robot]), size)
        self.set_route(robot, nodes)
        return robot

    def units(self, nodes: Sequence[int]) -> list[int]:
        """The units among ``nodes``: plain tasks and each shipment once, by its pickup."""
        rules = self.rules
        seen: set[int] = set()
        result = []
        for task in nodes:
            unit = int(task) if rules.role[task] != 2 else int(rules.pair[task])
            if unit not in seen:
                seen.add(unit)
                result.append(unit)
        return result

    def insertion_order(self, units: Sequence[int]) -> list[int]:
        """Highest priority first; with windows, the earliest-closing first (a late window
        can still be met after an early one is placed); then the farthest from every depot."""
        if not units:
            return []
        problem, rules, n = self.problem, self.rules, self.n
        array = np.asarray(units, dtype=np.int64)
        depots = n + np.arange(problem.num_robots)
        far = problem.node_distances(depots[None, :], array[:, None]).min(axis=1)
        partner = np.where(rules.pair[array] >= 0, rules.pair[array], array)
        far = np.maximum(far, problem.node_distances(depots[None, :], partner[:, None]).min(axis=1))
        keys: list[np.ndarray] = [-far]
        if rules.timed:
            closing = np.minimum(rules.time_windows[array, 0, 1], rules.time_windows[partner, 0, 1])
            keys.append(closing)
        keys.append(-rules.priority[array])
        return [int(u) for u in array[np.lexsort(tuple(keys))]]

    def insert_all(self, units: Sequence[int], robots: Sequence[int] | None = None) -> list[int]:
        """Insert ``units`` in ``insertion_order``; returns those that fit nowhere."""
        return [unit for unit in self.insertion_order(units) if self.insert(unit, robots) < 0]

    # --- making a route feasible ------------------------------------------------------
    def shed(self, robot: int) -> list[int]:
        """Take units off ``robot``'s route until it keeps every rule; returns them. A unit
        on a robot without its skills goes first, then shipments out of order, then, while the
        load exceeds the capacity somewhere, the unit carrying most there; then (limits,
        windows) the lowest-priority unit whose removal makes the route feasible with the
        least value, else the lowest-priority unit whose removal saves the most value."""
        rules = self.rules
        nodes = self._routes[robot].nodes
        out = [u for u in self.units(nodes) if not rules.allowed[u, robot]]
        position = {t: k for k, t in enumerate(nodes)}
        for task in nodes:
            other = int(rules.pair[task])
            if other < 0:
                continue
            unit = task if rules.role[task] == 1 else other
            broken = other not in position or (position[other] < position[task]) == (
                rules.role[task] == 1
            )
            if broken and unit not in out:
                out.append(unit)
        if out:
            self.remove(robot, out)
        while rules.num_dimensions and not self._route_fits_load(robot):
            unit = self._heaviest(robot)
            self.remove(robot, [unit])
            out.append(unit)
        while not self.feasible(robot) and self._routes[robot].nodes:
            unit = self._cheapest_to_drop(robot)
            self.remove(robot, [unit])
            out.append(unit)
        return out

    def _route_fits_load(self, robot: int) -> bool:
        return not self._over(robot).any()

    def _over(self, robot: int) -> np.ndarray:
        """``(k + 1, D)``: where the route's load exceeds the capacity, the start's reserve
        counted at its start point."""
        rules, profile = self.rules, self._routes[robot].profile
        over = late(profile, rules.capacity[robot])
        if self._reserved and len(profile) > 1:
            over[0] |= late(profile[0] + rules.start_reserve[robot], rules.capacity[robot])
        return np.asarray(over)

    def _heaviest(self, robot: int) -> int:
        """The unit on board that carries most in the dimension and at the point where the
        load first exceeds the capacity."""
        rules, route = self.rules, self._routes[robot]
        over = self._over(robot)
        point, dim = (int(v) for v in np.argwhere(over)[0])
        nodes = route.nodes
        position = {t: k for k, t in enumerate(nodes)}
        best, most = -1, -1.0
        for unit in self.units(nodes):
            k = position[unit]  # after stop k the profile is at point k + 1
            if rules.pair[unit] >= 0:
                on_board = k < point <= position[int(rules.pair[unit])]
                carried = float(rules.amount[unit, dim]) if on_board else 0.0
            else:
                carried = float(
                    rules.delivery[unit, dim] if point <= k else rules.pickup[unit, dim]
                )
            if carried > most:
                best, most = unit, carried
        return best

    def _cheapest_to_drop(self, robot: int) -> int:
        rules, nodes = self.rules, self._routes[robot].nodes
        units = self.units(nodes)
        lowest = min(int(rules.priority[u]) for u in units)
        options = [u for u in units if int(rules.priority[u]) == lowest]
        best_unit, best_key = options[-1], (True, np.inf)
        for unit in options:
            gone = set(self.unit_nodes([unit]))
            checked = self.evaluate(robot, [t for t in nodes if t not in gone])
            key = (not checked.feasible, checked.value)
            if key < best_key:
                best_unit, best_key = unit, key
        return best_unit


@dataclass
class _Padded:
    """Every route's insertion arrays in one block, padded to the longest route's ``size``
    edges (a padded edge is never a candidate)."""

    size: int
    tails: np.ndarray  # (m, size)
    heads: np.ndarray
    edges: np.ndarray
    valid: np.ndarray  # (m, size) bool: a real edge
    span: np.ndarray  # (m, size, size, D): most on board over points i..j
    before: np.ndarray  # (m, size, D): most on board up to point i
    after: np.ndarray  # (m, size, D): most on board from point i on
    values: np.ndarray  # (m,)
    lengths: np.ndarray
    feasible: np.ndarray

    @staticmethod
    def of(book: Insertion, routes: list[_Route]) -> _Padded:
        m, dims = len(routes), book.rules.num_dimensions
        size = max(len(route.nodes) for route in routes) + 1
        tails = np.zeros((m, size), dtype=np.int64)
        heads = np.zeros((m, size), dtype=np.int64)
        edges = np.zeros((m, size))
        valid = np.zeros((m, size), dtype=bool)
        span = np.full((m, size, size, dims), np.inf)
        before = np.full((m, size, dims), np.inf)
        after = np.full((m, size, dims), np.inf)
        for robot, route in enumerate(routes):
            k = len(route.nodes) + 1
            tails[robot, :k], heads[robot, :k] = route.starts, route.ends
            edges[robot, :k] = route.edges
            valid[robot, :k] = True
            if dims:
                profile = route.profile
                if route.span_most is None:
                    cut = np.where(_upper(k)[:, :, None], profile[None, :, :], -np.inf)
                    route.span_most = np.maximum.accumulate(cut, axis=1)
                span[robot, :k, :k] = route.span_most
                before[robot, :k] = np.maximum.accumulate(profile, axis=0)
                after[robot, :k] = np.maximum.accumulate(profile[::-1], axis=0)[::-1]
        return _Padded(
            size,
            tails,
            heads,
            edges,
            valid,
            span,
            before,
            after,
            np.array([route.evaluated.value for route in routes]),
            np.array([route.evaluated.length for route in routes]),
            np.array([route.evaluated.feasible for route in routes]),
        )


_UPPER: dict[int, np.ndarray] = {}


def _upper(size: int) -> np.ndarray:
    """``(size, size)`` bool, True on and above the diagonal (cached: asked per candidate)."""
    table = _UPPER.get(size)
    if table is None:
        table = np.triu(np.ones((size, size), dtype=bool))
        table.setflags(write=False)
        _UPPER[size] = table
    return table


def order_with_precedence(book: Insertion, robot: int, order: Sequence[int]) -> list[int]:
    """``robot``'s route from a tour order (LKH's) that may break precedence or capacity: of
    the order and its reverse, the one that is cheaper after the repair; shipments out of
    order are taken out and put back as pairs at their cheapest feasible place (on this
    route), then units over the capacity; returns the units that fit back nowhere on it."""
    best: tuple[float, list[int], list[int]] | None = None
    for nodes in (list(order), list(order)[::-1]):
        book.set_route(robot, nodes)
        out = book.shed(robot)
        left = book.insert_all(out, robots=[robot])
        value = book.values()[robot]
        key = (len(left), value)
        if best is None or key < (len(best[2]), best[0]):
            best = (value, book.routes[robot], left)
    assert best is not None
    book.set_route(robot, best[1])
    return best[2]


def insertion_route(book: Insertion, robot: int, nodes: Sequence[int]) -> list[int]:
    """``robot``'s route by cheapest insertion of the units among ``nodes`` from an empty
    route; returns the units that fit nowhere on it."""
    book.set_route(robot, [])
    return book.insert_all(book.units(nodes), robots=[robot])
