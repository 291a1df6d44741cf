"""The search with pickups and deliveries: moves on *units* that keep every plan valid.

A shipment is two task nodes (its pickup and its delivery) that one robot serves, pickup
first, with the amount on board in between; a plain task may also bring a load from the start
(``delivery``) or take one to the end (``pickup``). The granular moves of ``moves`` move
single tasks and stretches and would split pairs or overload robots, so a problem with pairs
or loads is searched here instead, on *units*: a plain task is a unit of one node, a shipment
a unit of two (named by its pickup node, the *head*). Every move removes whole units and
inserts whole units, a pair always with its pickup before its delivery:

* *relocate*: a unit out of its route into another one, each node at its best feasible
  position (all position pairs ``a <= b`` are scored at once);
* *exchange*: two units of different routes (near each other) trade routes, each inserted at
  its best position in the other route without the unit it leaves;
* *ruin and recreate*: whole units near a seed are taken out (strings cut from the routes that
  pass by, or the seed's nearest units), and put back one unit at a time where the objective
  grows least;
* *intra-route*: each unit of a changed route out and back in at its best position of the same
  route; the plain 2-opt / or-opt polish is kept only when its order is still valid.

**Capacity and precedence per candidate.** A route's *load profile* ``L[0..k]`` is the load
after each stop (``L[0]``: leaving the start, with every plain task's delivery on board). A
plain task ``t`` after position ``a`` raises the loads up to ``a`` by its delivery and those
from ``a`` on by its pickup: it fits iff ``max L[0..a] + delivery_t`` and ``max L[a..k] +
pickup_t`` are within the capacity (prefix and suffix maxima). A pair of amount ``q`` with its
pickup after ``a`` and its delivery after ``b >= a`` raises exactly ``L[a..b]`` by ``q``: it
fits iff ``max L[a..b] + q`` is (the maxima of every stretch, one running maximum per start
``a``). Both are the load segments of ``core.segments`` read at the stretches a candidate
creates, so every candidate is checked exactly in O(1) after O(k^2) work per route.

**Durations per candidate.** Without windows or shifts the new duration is the route's travel
plus the inserted legs (O(1) per position); with them every candidate order is timed forward
(all candidates of a route at once), in order of a lower bound (travel and service with no
waiting) so that only the few that may beat the best are timed. The chosen candidate's route
is then evaluated from scratch exactly as ``SearchState.set_route`` does, so the objective
change a move claims is the one applying it gives.

Committed tasks never reach the search: the planner removes them beforehand
(``core.commitments``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import cast

import numpy as np

from ..core.objective import Objective
from ..core.problem import Problem
from ..core.segments import DurationSegment, earliest_service_start, forward_pass, late
from ..core.solution import Solution
from .local_search import DIRTY_TASKS, MOVES_PER_PASS, LocalSearch
from .moves import Candidates
from .state import Geometry, SearchState
from .tour import improve_route

#: Loads are sums of the request's amounts: compared with this slack (relative to the
#: capacity) so that a sum in another order is not refused for its last bits.
LOAD_TOLERANCE = 1e-9
#: Timed candidates of one insertion timed forward per batch (in lower-bound order).
TIMED_BATCH = 256
#: Exchange partners of a unit: the units of its nodes' this many nearest tasks.
EXCHANGE_NEIGHBOURS = 4
#: Routes whose insertion arrays are kept at most (the current routes and a few variants).
BASE_CACHE = 256
#: Rounds of intra-route unit relocation per polish at most.
INTRA_ROUNDS = 8


def needs_pair_search(problem: Problem) -> bool:
    """Pairs or loads: the plain search's moves would break them."""
    rules = problem.constraints
    return bool(rules.has_pairs or rules.has_loads)


class PairRules:
    """The load and pair data of every geometry node (tasks, then one depot node per robot)."""

    def __init__(self, geometry: Geometry) -> None:
        rules = geometry.problem.constraints
        n, m = geometry.num_tasks, geometry.num_robots
        self.num_tasks = n
        capacity = np.asarray(rules.capacity, dtype=np.float64).reshape(m, -1)
        self.dimensions = capacity.shape[1]
        self.capacity = capacity
        # a finite capacity somewhere is what makes loads matter (else precedence alone)
        self.has_loads = bool(rules.has_loads)
        self.limit = capacity + LOAD_TOLERANCE * (
            1.0 + np.where(np.isfinite(capacity), capacity, 0)
        )
        self.partner = np.concatenate([np.asarray(rules.pair, dtype=np.int64), np.full(m, -1)])
        role = np.concatenate([np.asarray(rules.role, dtype=np.int64), np.zeros(m, np.int64)])
        self.role = role
        zeros = np.zeros((m, self.dimensions))
        delivery = np.concatenate([np.asarray(rules.delivery, np.float64).reshape(n, -1), zeros])
        pickup = np.concatenate([np.asarray(rules.pickup, np.float64).reshape(n, -1), zeros])
        amount = np.concatenate([np.asarray(rules.amount, np.float64).reshape(n, -1), zeros])
        #: what a node puts on board at the start (a plain task's delivery)
        self.on_start = delivery
        #: the load change at the node (after serving it)
        sign = np.where(role == 1, 1.0, np.where(role == 2, -1.0, 0.0))[:, None]
        self.change = pickup - delivery + sign * amount
        self.delivery, self.pickup, self.amount = delivery, pickup, amount
        #: the unit a node belongs to (its head: the node itself, or its pickup node)
        self.head = np.where(role == 2, self.partner, np.arange(n + m))

    def nodes(self, head: int) -> list[int]:
        """The unit's nodes in route order (pickup first)."""
        partner = int(self.partner[head])
        return [head] if partner < 0 else [head, partner]

    def units(self, sequence: np.ndarray) -> np.ndarray:
        """The heads of the units on a route (in route order of their first node)."""
        return np.asarray(sequence[self.role[sequence] != 2])

    def without(self, sequence: np.ndarray, head: int) -> np.ndarray:
        partner = int(self.partner[head])
        return np.asarray(sequence[(sequence != head) & (sequence != partner)])

    def profile(self, sequence: np.ndarray) -> np.ndarray:
        """``(k + 1, D)``: the load leaving the start, then after each stop."""
        sequence = np.asarray(sequence, dtype=np.int64)
        start = self.on_start[sequence].sum(axis=0)
        loads = np.empty((len(sequence) + 1, self.dimensions))
        loads[0] = start
        if len(sequence):
            loads[1:] = start + np.cumsum(self.change[sequence], axis=0)
        return loads

    def loads_fit(self, robot: int, sequence: np.ndarray) -> bool:
        if not self.has_loads:
            return True
        loads = self.profile(sequence)
        return bool((loads <= self.limit[robot]).all() and (loads >= -LOAD_TOLERANCE).all())

    def precedence_holds(self, sequence: np.ndarray) -> bool:
        """Every pair on the route whole, its pickup before its delivery."""
        sequence = np.asarray(sequence, dtype=np.int64)
        partner = self.partner[sequence]
        paired = np.flatnonzero(partner >= 0)
        if len(paired) == 0:
            return True
        where = np.full(len(self.partner), -1, dtype=np.int64)
        where[sequence] = np.arange(len(sequence))
        other = where[partner[paired]]
        if (other < 0).any():
            return False
        pickups = self.role[sequence[paired]] == 1
        return bool(np.all(np.where(pickups, paired < other, paired > other)))

    def valid(self, robot: int, sequence: np.ndarray) -> bool:
        return self.precedence_holds(sequence) and self.loads_fit(robot, sequence)


@dataclass(frozen=True)
class RouteValue:
    """A route evaluated from scratch as ``SearchState.set_route`` does: its duration (its end
    time with windows or shifts, inf when one is broken) and its length on the limit's metric."""

    duration: float
    length: float


def route_value(geometry: Geometry, robot: int, sequence: np.ndarray) -> RouteValue:
    """The same arithmetic as ``SearchState.set_route`` (hence the same numbers)."""
    sequence = np.asarray(sequence, dtype=np.int64)
    depot = geometry.num_tasks + robot
    inverse = geometry.inverse_speed[robot]
    if len(sequence) == 0:
        travel = float(geometry.distance(depot, depot))
        duration = travel * inverse
        if geometry.timed:
            end = geometry.shift_start[robot] + duration
            duration = np.inf if late(end, geometry.shift_end[robot]) else end
        length = float(geometry.length(depot, depot)) if geometry.lengths_apart else travel
        return RouteValue(float(duration), length)
    closed = np.concatenate([[depot], sequence, [depot]])
    edges = geometry.distance(closed[:-1], closed[1:])
    along = np.cumsum(edges)
    if geometry.trivial:
        duration = float(along[-1])
    else:
        served = np.cumsum(geometry.service[sequence])
        duration = float(along[-1] * inverse + served[-1])
    if geometry.timed:
        legs = edges * inverse
        _, _, leave, missed = forward_pass(
            legs,
            geometry.service[sequence],
            geometry.windows,
            sequence,
            float(geometry.shift_start[robot]),
        )
        end = leave + float(legs[-1])
        broken = bool(missed) or bool(late(end, geometry.shift_end[robot]))
        duration = float(np.inf) if broken else end
    if geometry.lengths_apart:
        length = float(np.cumsum(geometry.length(closed[:-1], closed[1:]))[-1])
    else:
        length = float(along[-1])
    return RouteValue(duration, length)


def _time_rows(geometry: Geometry, robot: int, rows: np.ndarray) -> np.ndarray:
    """End times of ``robot`` driving each row of ``rows`` (task nodes, every row as long):
    the forward pass of ``core.segments`` on all rows at once (inf: a window or the shift)."""
    depot = geometry.num_tasks + robot
    inverse = geometry.inverse_speed[robot]
    count = len(rows)
    clock = np.full(count, float(geometry.shift_start[robot]))
    previous = np.full(count, depot, dtype=np.int64)
    ok = np.ones(count, dtype=bool)
    for column in range(rows.shape[1]):
        node = rows[:, column]
        arrival = clock + geometry.distance(previous, node) * inverse
        begin = earliest_service_start(geometry.windows, node, arrival)
        ok &= np.isfinite(begin)
        begin = np.where(np.isfinite(begin), begin, arrival)
        clock = begin + geometry.service[node]
        previous = node
    end = clock + geometry.distance(previous, depot) * inverse
    ok &= ~late(end, geometry.shift_end[robot])
    return np.asarray(np.where(ok, end, np.inf))


@dataclass(frozen=True)
class Insertion:
    """The best feasible place of a unit in a route: the new route and its value."""

    sequence: np.ndarray
    value: RouteValue


@dataclass
class _Base:
    """A route as insertions into it read it: position ``a`` lies between ``before[a]`` and
    ``after[a]`` (depot nodes at both ends)."""

    sequence: np.ndarray
    before: np.ndarray
    after: np.ndarray
    edges: np.ndarray
    travel: float
    service: float
    length_edges: np.ndarray
    loads: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    up_to: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    from_here: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    running: np.ndarray | None = None
    timing: _Timing | None = None


@dataclass(frozen=True)
class _Timing:
    """A route's schedule pieces for O(1) timed insertions (``PairMoves._segments``)."""

    depart: np.ndarray
    duration: np.ndarray
    warp: np.ndarray
    earliest: np.ndarray
    latest: np.ndarray


class PairMoves:
    """Best insertions of units, and the validity of routes (see the module docstring)."""

    def __init__(self, geometry: Geometry) -> None:
        self.geometry = geometry
        self.rules = PairRules(geometry)
        self._bases: dict[tuple[int, int], _Base] = {}
        self._pair_places: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        rules = geometry.problem.constraints
        # one window per task: O(1) timed insertions from duration segments
        self.multi_window = bool(rules.multi_window)
        self.first_window = geometry.windows[:, 0, :]

    def allowed(self, head: int, robot: int) -> bool:
        return bool(self.geometry.allowed[head, robot])

    def fits(self, robot: int, value: RouteValue) -> bool:
        geometry = self.geometry
        if not np.isfinite(value.duration):
            return False
        one = np.array([robot])
        return bool(geometry.fits(one, np.array([value.length]), np.array([value.duration]))[0])

    def route_ok(self, robot: int, sequence: np.ndarray) -> bool:
        """A valid route for ``robot``: skills, pairs, loads, windows, shift and limits."""
        sequence = np.asarray(sequence, dtype=np.int64)
        if len(sequence) and not self.geometry.allowed[sequence, robot].all():
            return False
        if not self.rules.valid(robot, sequence):
            return False
        return self.fits(robot, route_value(self.geometry, robot, sequence))

    def _base(self, robot: int, base: np.ndarray) -> _Base:
        """The arrays of ``base`` that every insertion into it reads (cached: the same route
        takes the insertions of many units)."""
        key = (robot, id(base))
        entry = self._bases.get(key)
        if entry is not None and entry.sequence is base:
            return entry
        if len(self._bases) >= BASE_CACHE:
            self._bases.clear()
        geometry, rules = self.geometry, self.rules
        depot = geometry.num_tasks + robot
        closed = np.concatenate([[depot], base, [depot]])
        before, after = closed[:-1], closed[1:]
        edges = geometry.distance(before, after)
        data = _Base(
            sequence=base,
            before=before,
            after=after,
            edges=edges,
            travel=float(edges.sum()),
            service=float(geometry.service[base].sum()),
            length_edges=geometry.length(before, after) if geometry.lengths_apart else edges,
        )
        if rules.has_loads:
            loads = rules.profile(base)
            data.loads = loads
            data.up_to = np.maximum.accumulate(loads, axis=0)  # max L[0..a]
            data.from_here = np.maximum.accumulate(loads[::-1], axis=0)[::-1]  # max L[a..k]
        self._bases[key] = data
        return data

    def _places(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Every (pickup after ``a``, delivery after ``b >= a``) of a route of ``k`` tasks."""
        places = self._pair_places.get(k)
        if places is None:
            first, second = np.triu_indices(k + 1)
            places = (first, second)
            self._pair_places[k] = places
        return places

    def best_insertion(
        self,
        robot: int,
        base: np.ndarray,
        head: int,
        rng: np.random.Generator | None = None,
        blink: float = 0.0,
    ) -> Insertion | None:
        """``head``'s unit at its best feasible place in ``base`` (a valid route of ``robot``
        without it), the place that gives the shortest duration; None when it fits nowhere.
        With ``blink`` each place is skipped with that probability (as long as one is left)."""
        geometry, rules = self.geometry, self.rules
        if not self.allowed(head, robot):
            return None
        data = self._base(robot, base)
        k = len(base)
        before, after, edges = data.before, data.after, data.edges
        d = geometry.distance
        partner = int(rules.partner[head])
        into_p = d(before, head) + d(head, after) - edges
        if partner < 0:
            first = second = np.arange(k + 1)
            added = into_p
        else:
            first, second = self._places(k)
            into_d = d(before, partner) + d(partner, after) - edges
            together = d(before, head) + d(head, partner) + d(partner, after) - edges
            added = np.where(first == second, together[first], into_p[first] + into_d[second])
        keep = self._loads_allow(robot, data, head, first, second)
        if rng is not None and blink > 0 and len(added) > 1:
            skip = rng.random(len(added)) < blink
            thinned = keep & ~skip if keep is not None else ~skip
            if thinned.any():
                keep = thinned
        places = np.flatnonzero(keep) if keep is not None else None
        if places is not None:
            if len(places) == 0:
                return None
            added, first, second = added[places], first[places], second[places]
        travel = data.travel + added
        units = rules.nodes(head)
        service = data.service + float(geometry.service[units].sum())
        inverse = geometry.inverse_speed[robot]
        estimate = travel if geometry.trivial else travel * inverse + service
        if geometry.lengths_apart:
            length, bare = geometry.length, data.length_edges
            into = length(before, head) + length(head, after) - bare
            if partner < 0:
                extra = into[first]
            else:
                into_d = length(before, partner) + length(partner, after) - bare
                pair = length(before, head) + length(head, partner) + length(partner, after) - bare
                extra = np.where(first == second, pair[first], into[first] + into_d[second])
            lengths = float(bare.sum()) + extra
        else:
            lengths = travel
        if geometry.timed:
            duration = self._timed(robot, data, head, first, second, estimate, lengths)
        else:
            duration = estimate
        if geometry.has_limits or geometry.timed:
            robots = np.full(len(duration), robot)
            fit = np.flatnonzero(np.isfinite(duration) & geometry.fits(robots, lengths, duration))
            if len(fit) == 0:
                return None
            best = int(fit[np.argmin(duration[fit])])
        else:
            best = int(np.argmin(duration))
        sequence = _inserted(base, units, int(first[best]), int(second[best]))
        value = route_value(geometry, robot, sequence)
        if not self.fits(robot, value):  # rounding at a limit's edge: refuse, never break it
            return None
        return Insertion(sequence, value)

    def _loads_allow(
        self, robot: int, data: _Base, head: int, first: np.ndarray, second: np.ndarray
    ) -> np.ndarray | None:
        """Which places (pickup after position ``first``, delivery after ``second``) keep the
        loads within the capacity (None: every one): prefix / suffix maxima for a plain
        task, the running maxima of every stretch ``first..second`` for a pair."""
        rules = self.rules
        if not rules.has_loads:
            return None
        limit = rules.limit[robot]
        if rules.partner[head] < 0:
            ok = (data.up_to + rules.delivery[head] <= limit) & (
                data.from_here + rules.pickup[head] <= limit
            )
            return np.asarray(ok.all(axis=1)[first])
        if data.running is None:
            loads = data.loads
            size = len(loads)
            stretch = np.where(
                (np.arange(size)[None, :] >= np.arange(size)[:, None])[:, :, None],
                loads[None, :, :],
                -np.inf,
            )
            data.running = np.maximum.accumulate(stretch, axis=1)  # [a, b] = max L[a..b]
        ok = data.running[first, second] + rules.amount[head] <= limit
        return np.asarray(ok.all(axis=1))

    def _timed(
        self,
        robot: int,
        data: _Base,
        head: int,
        first: np.ndarray,
        second: np.ndarray,
        estimate: np.ndarray,
        lengths: np.ndarray,
    ) -> np.ndarray:
        """Exact end times of the places (inf where a window or the shift breaks): in O(1)
        each from duration segments with one window per task, else timed forward, only the
        places whose lower bound (no waiting) can still beat the best end within limits."""
        geometry = self.geometry
        if not self.multi_window:
            return self._segment_ends(robot, data, head, first, second)
        bound = float(geometry.shift_start[robot]) + estimate
        order = np.argsort(bound, kind="stable")
        result = np.full(len(first), np.inf)
        best = np.inf
        units = self.rules.nodes(head)
        for start in range(0, len(order), TIMED_BATCH):
            batch = order[start : start + TIMED_BATCH]
            if bound[batch[0]] > best:
                break
            rows = _inserted_rows(data.sequence, units, first[batch], second[batch])
            ends = _time_rows(geometry, robot, rows)
            result[batch] = ends
            usable = geometry.fits(np.full(len(batch), robot), lengths[batch], ends)
            if usable.any():
                best = min(best, float(ends[usable].min()))
        return result

    def _segments(self, robot: int, data: _Base) -> _Timing:
        """``data``'s schedule pieces: the earliest departure after each position and the
        duration segment of every stretch ``base[a..b-1]`` (one window per task)."""
        if data.timing is not None:
            return data.timing
        geometry = self.geometry
        base = data.sequence
        k = len(base)
        inverse = geometry.inverse_speed[robot]
        legs = data.edges * inverse
        service = geometry.service[base]
        depart = np.empty(k + 1)
        depart[0] = geometry.shift_start[robot]
        if k:
            _, begins, _, _ = forward_pass(legs, service, geometry.windows, base, float(depart[0]))
            depart[1:] = begins + service
        opens, closes = self.first_window[base, 0], self.first_window[base, 1]
        # stretch[a, b]: base[a..b-1] for a < b (nan elsewhere), grown one stop at a time
        shape = (k + 1, k + 1)
        duration, warp = np.full(shape, np.nan), np.full(shape, np.nan)
        earliest, latest = np.full(shape, np.nan), np.full(shape, np.nan)
        for stop in range(k):
            single = DurationSegment.stop(service[stop], opens[stop], closes[stop])
            if stop:
                starts = np.arange(stop)
                grown = DurationSegment(
                    duration[starts, stop],
                    warp[starts, stop],
                    earliest[starts, stop],
                    latest[starts, stop],
                ).merge(legs[stop], single)
                duration[starts, stop + 1] = grown.duration
                warp[starts, stop + 1] = grown.time_warp
                earliest[starts, stop + 1] = grown.earliest_start
                latest[starts, stop + 1] = grown.latest_start
            duration[stop, stop + 1] = service[stop]
            warp[stop, stop + 1] = 0.0
            earliest[stop, stop + 1] = opens[stop]
            latest[stop, stop + 1] = closes[stop]
        data.timing = _Timing(depart, duration, warp, earliest, latest)
        return data.timing

    def _segment_ends(
        self, robot: int, data: _Base, head: int, first: np.ndarray, second: np.ndarray
    ) -> np.ndarray:
        """End times of the places from the segments: the prefix left at its earliest
        departure, the unit's stops timed, the stretches between and after in O(1)."""
        geometry, rules = self.geometry, self.rules
        timing = self._segments(robot, data)
        base = data.sequence
        k = len(base)
        d = geometry.distance
        inverse = geometry.inverse_speed[robot]
        depot = geometry.num_tasks + robot
        padded = np.concatenate([base, [depot]])  # padded[k]: the end
        window = self.first_window
        service = geometry.service

        def serve(node: int, clock: np.ndarray, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            begin = np.maximum(clock, window[node, 0])
            ok = ok & ~late(begin, window[node, 1])
            return begin + service[node], ok

        def stretch(a: np.ndarray, b: np.ndarray, arrival: np.ndarray) -> np.ndarray:
            index = (a, b)
            segment = DurationSegment(
                timing.duration[index],
                timing.warp[index],
                timing.earliest[index],
                timing.latest[index],
            )
            return segment.end_after(arrival)

        ok = np.ones(len(first), dtype=bool)
        clock = timing.depart[first] + d(data.before[first], head) * inverse
        clock, ok = serve(head, clock, ok)
        last = np.full(len(first), head, dtype=np.int64)
        partner = int(rules.partner[head])
        if partner >= 0:
            between = first < second
            if between.any():
                arrival = clock + d(head, padded[first]) * inverse
                inner = stretch(np.where(between, first, 0), np.where(between, second, 1), arrival)
                clock = np.where(between, inner, clock)
                last = np.where(between, padded[np.maximum(second - 1, 0)], last)
            clock = clock + d(last, partner) * inverse
            clock, ok = serve(partner, clock, ok)
            last = np.full(len(first), partner, dtype=np.int64)
        tail = second < k
        if tail.any():
            arrival = clock + d(last, padded[second]) * inverse
            rest = stretch(np.where(tail, second, 0), np.where(tail, k, 1), arrival)
            clock = np.where(tail, rest, clock)
            last = np.where(tail, padded[max(k - 1, 0)], last)
        end = clock + d(last, depot) * inverse
        ok &= np.isfinite(end) & ~late(end, geometry.shift_end[robot])
        return np.asarray(np.where(ok, end, np.inf))


def _inserted(base: np.ndarray, units: list[int], first: int, second: int) -> np.ndarray:
    """``base`` with ``units[0]`` after position ``first`` and ``units[1]`` (if any) after
    position ``second >= first`` of ``base`` (right after the pickup when equal)."""
    if len(units) == 1:
        return np.concatenate([base[:first], units, base[first:]]).astype(np.int64)
    return np.concatenate(
        [base[:first], units[:1], base[first:second], units[1:], base[second:]]
    ).astype(np.int64)


def _inserted_rows(
    base: np.ndarray, units: list[int], first: np.ndarray, second: np.ndarray
) -> np.ndarray:
    """``_inserted`` for many places at once: one row per place."""
    k = len(base)
    width = k + len(units)
    column = np.arange(width)[None, :]
    a, b = first[:, None], second[:, None]
    padded = np.concatenate([base, [0, 0]]).astype(np.int64)
    if len(units) == 1:
        source = np.where(column < a, column, column - 1)
        rows = np.where(column == a, units[0], padded[np.clip(source, 0, k)])
        return np.asarray(rows)
    # columns: base[:a], pickup, base[a:b], delivery, base[b:]
    source = np.where(column < a, column, np.where(column <= b, column - 1, column - 2))
    rows = padded[np.clip(source, 0, k)]
    rows = np.where(column == a, units[0], rows)
    rows = np.where(column == b + 1, units[1], rows)
    return np.asarray(rows)


class PairState(SearchState):
    """A search state whose ``route_fits`` (asked by the polish and the LKH re-routing of an
    order of the same tasks) also keeps pairs and loads."""

    def __init__(self, geometry: Geometry, objective: Objective, solution: Solution) -> None:
        super().__init__(geometry, objective, solution)
        self.pair_moves = PairMoves(geometry)

    def copy(self) -> PairState:
        twin = super().copy()
        twin.__class__ = PairState
        return twin  # type: ignore[return-value]

    def route_fits(self, robot: int, sequence: np.ndarray) -> bool:
        if not self.pair_moves.rules.valid(robot, np.asarray(sequence, dtype=np.int64)):
            return False
        return super().route_fits(robot, sequence)


@dataclass
class PairCandidates:
    """Moves between two routes, one entry per candidate (the attributes
    ``LocalSearch.improving`` reads), with the two new routes of each."""

    route_a: np.ndarray
    route_b: np.ndarray
    new_a: np.ndarray
    new_b: np.ndarray
    moved: np.ndarray | None
    sequences: list[tuple[np.ndarray, np.ndarray]]

    def __len__(self) -> int:
        return len(self.route_a)

    def take(self, index: np.ndarray | list[int]) -> PairCandidates:
        index = np.asarray(index, dtype=np.int64)
        return PairCandidates(
            self.route_a[index],
            self.route_b[index],
            self.new_a[index],
            self.new_b[index],
            None if self.moved is None else self.moved[index],
            [self.sequences[i] for i in index.tolist()],
        )


class _Collector:
    def __init__(self) -> None:
        self.rows: list[tuple[int, int, float, float, int, np.ndarray, np.ndarray]] = []

    def add(self, a: int, b: int, new_a: RouteValue, new_b: RouteValue, moved: int, seq_a, seq_b):
        self.rows.append((a, b, new_a.duration, new_b.duration, moved, seq_a, seq_b))

    def candidates(self, with_moved: bool) -> PairCandidates:
        rows = self.rows
        return PairCandidates(
            np.array([r[0] for r in rows], dtype=np.int64),
            np.array([r[1] for r in rows], dtype=np.int64),
            np.array([r[2] for r in rows], dtype=np.float64),
            np.array([r[3] for r in rows], dtype=np.float64),
            np.array([r[4] for r in rows], dtype=np.int64) if with_moved else None,
            [(r[5], r[6]) for r in rows],
        )


class PairSearch(LocalSearch):
    """``LocalSearch`` on units (see the module docstring): the same descent, ruin and
    recreate schedule, with moves that keep pairs whole and loads within capacity."""

    def __init__(self, geometry: Geometry, neighbours: np.ndarray, rng: np.random.Generator):
        super().__init__(geometry, neighbours, rng)
        self.pair_moves = PairMoves(geometry)
        self.rules = self.pair_moves.rules

    # -- states ----------------------------------------------------------------------------

    def new_state(self, objective: Objective, solution: Solution) -> PairState:
        """A state of ``solution`` with every route made valid (units that break a pair, the
        capacity or a window taken out: the descent puts them back where they fit)."""
        state = PairState(self.geometry, objective, solution)
        for robot in range(state.num_robots):
            self._make_valid(state, robot)
        return state

    def _make_valid(self, state: SearchState, robot: int) -> None:
        rules, moves = self.rules, self.pair_moves
        sequence = state.sequences[robot]
        if moves.route_ok(robot, sequence):
            return
        # half pairs and pairs in the wrong order go out whole
        where = np.full(len(rules.partner), -1, dtype=np.int64)
        where[sequence] = np.arange(len(sequence))
        partner = rules.partner[sequence]
        broken = (partner >= 0) & (
            (where[np.maximum(partner, 0)] < 0)
            | ((rules.role[sequence] == 1) & (where[np.maximum(partner, 0)] < where[sequence]))
        )
        drop = set(rules.head[sequence[broken]].tolist())
        drop |= {int(v) for v in sequence if not self.geometry.allowed[v, robot]}
        for head in drop:
            sequence = rules.without(sequence, head)
            state.unroute(np.array(rules.nodes(head)))
        # then the unit whose removal helps most until the route is valid
        while len(sequence) and not moves.route_ok(robot, sequence):
            heads = rules.units(sequence)
            scores = [self._violation(robot, rules.without(sequence, h)) for h in heads]
            head = int(heads[min(range(len(heads)), key=scores.__getitem__)])
            sequence = rules.without(sequence, head)
            state.unroute(np.array(rules.nodes(head)))
        state.set_route(robot, sequence)

    def _violation(self, robot: int, sequence: np.ndarray) -> tuple[float, bool, float]:
        """How far a route is from valid: its load excess, whether a window, the shift or a
        limit is broken, then its duration."""
        rules = self.rules
        excess = 0.0
        if rules.has_loads:
            loads = rules.profile(sequence)
            excess = float(np.maximum(loads - rules.capacity[robot], 0.0).sum())
        value = route_value(self.geometry, robot, sequence)
        broken = not self.pair_moves.fits(robot, value)
        return excess, broken, value.duration if np.isfinite(value.duration) else 0.0

    # -- insertion ---------------------------------------------------------------------------

    def heads(self, tasks: np.ndarray) -> np.ndarray:
        """The units of ``tasks``, each once, in the order of their first node in ``tasks``."""
        heads = self.rules.head[np.asarray(tasks, dtype=np.int64)]
        _, first = np.unique(heads, return_index=True)
        return np.asarray(heads[np.sort(first)])

    def _moved_change(self, head: int, new_robot: int, old_robot: int) -> int:
        """With a reassignment cost: the change in tasks off their previous robot."""
        if not self.geometry.has_reassignment:
            return 0
        previous = self.geometry.previous[self.rules.nodes(head)]
        off_new = (previous >= 0) & (previous != new_robot)
        off_old = (previous >= 0) & (previous != old_robot) if old_robot >= 0 else False
        return int(np.sum(off_new) - np.sum(off_old))

    def insert_cheapest(self, state: SearchState, task: int, blink: float) -> int:
        """Insert ``task``'s unit where the objective grows least (its robot, -1: nowhere)."""
        head = int(self.rules.head[task])
        best_value, best_robot, best_insertion = np.inf, -1, None
        for robot in range(state.num_robots):
            insertion = self.pair_moves.best_insertion(
                robot, state.sequences[robot], head, self.rng, blink
            )
            if insertion is None:
                continue
            moved = (
                np.array([self._moved_change(head, robot, -1)])
                if self.geometry.has_reassignment
                else None
            )
            value = float(
                state.values_after(np.array([robot]), np.array([insertion.value.duration]), moved)[
                    0
                ]
            )
            if value < best_value:
                best_value, best_robot, best_insertion = value, robot, insertion
        if best_insertion is None:
            state.unroute(np.array(self.rules.nodes(head)))
            return -1
        state.set_route(best_robot, best_insertion.sequence)
        return best_robot

    def insert_pool(self, state: SearchState, dirty: np.ndarray, deadline: float) -> bool:
        pool = state.pool()
        if len(pool) == 0:
            return False
        inserted = False
        for head in self.heads(pool).tolist():
            if time.perf_counter() > deadline:
                break
            robot = self.insert_cheapest(state, head, blink=0.0)
            if robot >= 0:
                dirty[robot] = True
                inserted = True
        return inserted

    # -- polishing -----------------------------------------------------------------------------

    def polish(
        self, state: SearchState, robot: int, sequence: np.ndarray, deadline: float, focus=None
    ) -> None:
        """Set the route to ``sequence`` improved within the route: the plain 2-opt / or-opt
        order when it is still valid and no longer, then unit relocations in the route."""
        geometry, moves = self.geometry, self.pair_moves
        sequence = np.asarray(sequence, dtype=np.int64)
        current = route_value(geometry, robot, sequence)
        tour = improve_route(geometry, state.num_tasks + robot, sequence, deadline, focus)
        if not np.array_equal(tour, sequence) and moves.route_ok(robot, tour):
            value = route_value(geometry, robot, tour)
            if value.duration <= current.duration:
                sequence, current = tour, value
        tolerance = self._tolerance(state)
        for _ in range(INTRA_ROUNDS):
            if time.perf_counter() > deadline:
                break
            improved = False
            for head in self.rules.units(sequence).tolist():
                base = self.rules.without(sequence, head)
                insertion = moves.best_insertion(robot, base, head)
                if (
                    insertion is not None
                    and insertion.value.duration < current.duration - tolerance
                ):
                    sequence, current = insertion.sequence, insertion.value
                    improved = True
            if not improved:
                break
        state.set_route(robot, sequence)

    def polish_touched(
        self, state: SearchState, touched: np.ndarray, spots: np.ndarray, deadline: float
    ) -> None:
        for robot in np.flatnonzero(touched).tolist():
            self.polish(state, robot, state.sequences[robot], deadline)

    # -- moves between routes ----------------------------------------------------------------

    def unit_moves(self, state: SearchState, heads: np.ndarray, anywhere: bool) -> PairCandidates:
        """Relocations of each unit in ``heads`` (routed) into other routes (every other
        route when ``anywhere``, else the routes of its nodes' neighbours and one empty
        route per group), and exchanges with the units near it in other routes."""
        rules, moves = self.rules, self.pair_moves
        collector = _Collector()
        m = state.num_robots
        empty = self.empty_routes(state)
        # each unit's route without it (a unit may be in several exchanges)
        withouts: dict[int, tuple[np.ndarray, RouteValue] | None] = {}

        def without(head: int) -> tuple[np.ndarray, RouteValue] | None:
            if head not in withouts:
                home = int(state.route_of[head])
                left = rules.without(state.sequences[home], head)
                value = route_value(self.geometry, home, left)
                # (only a matrix without the triangle inequality can make a shorter route late)
                withouts[head] = (left, value) if moves.fits(home, value) else None
            return withouts[head]

        done: set[tuple[int, int]] = set()
        for head in heads.tolist():
            home = int(state.route_of[head])
            if home < 0:
                continue
            rest = without(head)
            if rest is None:
                continue
            left, left_value = rest
            nodes = rules.nodes(head)
            if anywhere:
                targets = [r for r in range(m) if r != home]
            else:
                near = self.neighbours[nodes].reshape(-1)
                nearby = set(state.route_of[near].tolist()) | set(empty.tolist())
                targets = sorted(nearby - {home, -1})
            for robot in targets:
                insertion = moves.best_insertion(robot, state.sequences[robot], head)
                if insertion is None:
                    continue
                moved = self._moved_change(head, robot, home)
                collector.add(
                    home, robot, left_value, insertion.value, moved, left, insertion.sequence
                )
            close = self.neighbours[nodes, :EXCHANGE_NEIGHBOURS].reshape(-1)
            close = close[(state.route_of[close] >= 0) & (state.route_of[close] != home)]
            for other in self.heads(close).tolist():
                if (other, head) in done:
                    continue
                done.add((head, other))
                other_rest = without(other)
                if other_rest is not None:
                    self._exchange(state, head, other, left, other_rest[0], collector)
        return collector.candidates(self.geometry.has_reassignment)

    def _exchange(
        self,
        state: SearchState,
        head: int,
        other: int,
        left_a: np.ndarray,
        left_b: np.ndarray,
        collector: _Collector,
    ) -> None:
        """``head``'s unit and ``other``'s trade routes, each at its best place in the other's
        route without the other (``left_b``, ``left_a``)."""
        moves = self.pair_moves
        a, b = int(state.route_of[head]), int(state.route_of[other])
        into_a = moves.best_insertion(a, left_a, other)
        if into_a is None:
            return
        into_b = moves.best_insertion(b, left_b, head)
        if into_b is None:
            return
        moved = self._moved_change(head, b, a) + self._moved_change(other, a, b)
        collector.add(a, b, into_a.value, into_b.value, moved, into_a.sequence, into_b.sequence)

    def _improving(self, state: SearchState, moves: PairCandidates) -> np.ndarray:
        """Indices of the improving candidates (``LocalSearch.improving``: it reads only the
        routes, their new durations and the moved counts)."""
        if len(moves) == 0:
            return np.zeros(0, dtype=np.int64)
        return np.flatnonzero(self.improving(state, cast(Candidates, moves)))

    def _descent_pass(self, state: SearchState, dirty: np.ndarray, deadline: float) -> bool:
        """The focus step (every relocation and the near exchanges of the longest route's
        units), else the granular moves of the dirty routes' units on disjoint route pairs."""
        m = state.num_robots
        longest = int(np.argmax(state.durations))
        units = self.rules.units(state.sequences[longest])
        if not self._fits("focus", len(units), deadline):
            return False
        began = time.perf_counter()
        moves = self.unit_moves(state, units, anywhere=True)
        good = self._improving(state, moves)
        self._learn_step("focus", len(units), began)
        if len(good):
            moves = moves.take(good)
            values = state.pair_values(
                moves.route_a, moves.route_b, moves.new_a, moves.new_b, moves.moved
            )
            index = int(np.argmin(values))
            self._apply(state, moves, index, deadline)
            dirty[moves.route_a[index]] = dirty[moves.route_b[index]] = True
            return True
        dirty[longest] = False
        if not dirty.any():
            return False
        robots = np.flatnonzero(dirty)
        sizes = np.cumsum(state.sizes[robots])
        robots = robots[: max(1, int(np.searchsorted(sizes, DIRTY_TASKS)))]
        sources = np.concatenate([self.rules.units(state.sequences[r]) for r in robots.tolist()])
        if not self._fits("dirty", len(sources), deadline):
            return False
        began = time.perf_counter()
        moves = self.unit_moves(state, sources, anywhere=False)
        dirty[robots] = False
        good = self._improving(state, moves)
        if len(good) == 0:
            self._learn_step("dirty", len(sources), began)
            return bool(dirty.any())
        moves = moves.take(good)
        values = state.pair_values(
            moves.route_a, moves.route_b, moves.new_a, moves.new_b, moves.moved
        )
        touched = np.zeros(m, dtype=bool)
        applied = 0
        for index in np.argsort(values, kind="stable").tolist():
            a, b = int(moves.route_a[index]), int(moves.route_b[index])
            if touched[a] or touched[b]:
                continue
            if applied and not len(self._improving(state, moves.take([index]))):
                continue
            self._apply(state, moves, index, deadline)
            touched[a] = touched[b] = True
            dirty[a] = dirty[b] = True
            applied += 1
            if applied >= MOVES_PER_PASS or time.perf_counter() > deadline:
                break
        self._learn_step("dirty", len(sources), began)
        return True

    def _apply(
        self, state: SearchState, moves: PairCandidates, index: int, deadline: float
    ) -> None:
        a, b = int(moves.route_a[index]), int(moves.route_b[index])
        seq_a, seq_b = moves.sequences[index]
        state.set_route(a, seq_a)
        state.set_route(b, seq_b)
        self.polish(state, a, seq_a, deadline)
        self.polish(state, b, seq_b, deadline)
        self.moves_applied += 1

    # -- ruin and recreate -------------------------------------------------------------------

    def ruin(
        self, state: SearchState, count: int, max_string: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Whole units near a seed node, about ``count`` nodes: strings of the routes that
        pass by (each node's partner goes with it), or the seed's nearest units."""
        n, m = state.num_tasks, state.num_robots
        rules, rng = self.rules, self.rng
        longest = int(np.argmax(state.durations))
        if rng.random() < 0.5 and state.sizes[longest] > 0:
            seed = int(rng.choice(state.sequences[longest]))
        else:
            seed = int(rng.integers(n))
        distance = self.geometry.distance(np.full(n, seed), np.arange(n))
        reach = min(n, max(4 * count, 32))
        nearest = np.argpartition(distance, reach - 1)[:reach] if reach < n else np.arange(n)
        nearest = nearest[np.argsort(distance[nearest], kind="stable")]
        nearest = nearest[state.route_of[nearest] >= 0]
        touched = np.zeros(m, dtype=bool)
        chosen: list[int] = []
        taken: set[int] = set()
        if rng.random() < 0.5:
            cut = np.zeros(m, dtype=bool)
            for task in nearest.tolist():
                if len(chosen) >= count:
                    break
                robot = int(state.route_of[task])
                if cut[robot]:
                    continue
                sequence = state.sequences[robot]
                size = len(sequence)
                length = int(rng.integers(1, min(max_string, size, count) + 1))
                where = int(state.position[task]) - 1
                low, high = max(0, where - length + 1), min(where, size - length)
                start = int(rng.integers(low, high + 1))
                for head in self.heads(sequence[start : start + length]).tolist():
                    if head not in taken:
                        taken.add(head)
                        chosen.append(head)
                cut[robot] = True
        else:
            for head in self.heads(nearest).tolist():
                if sum(len(rules.nodes(h)) for h in chosen) >= count:
                    break
                chosen.append(head)
        removed = (
            np.concatenate([rules.nodes(h) for h in chosen]).astype(np.int64)
            if chosen
            else np.zeros(0, dtype=np.int64)
        )
        self.spots = []
        owners = np.unique(state.route_of[removed]) if len(removed) else np.zeros(0, np.int64)
        keep = np.ones(n + m, dtype=bool)
        keep[removed] = False
        for robot in owners.tolist():
            sequence = state.sequences[robot]
            state.set_route(robot, sequence[keep[sequence]])
            touched[robot] = True
        state.unroute(removed)
        return removed, touched

    def recreate(
        self, state: SearchState, tasks: np.ndarray, touched: np.ndarray, blink: float
    ) -> np.ndarray:
        for head in self.heads(tasks).tolist():
            robot = self.insert_cheapest(state, head, blink)
            if robot >= 0:
                touched[robot] = True
        return np.asarray(tasks, dtype=np.int64)

    def order_for_insertion(self, state: SearchState, tasks: np.ndarray) -> np.ndarray:
        """The removed units and the left-out ones, in SISR's orders (random, far first,
        near first) of their pickup node, higher priorities first."""
        pool = state.pool()
        heads = self.heads(np.concatenate([np.asarray(tasks, dtype=np.int64), pool]))
        choice = self.rng.random()
        if choice < 0.4:
            heads = self.rng.permutation(heads)
        else:
            depots = state.num_tasks + np.arange(state.num_robots)
            far = self.geometry.distance(depots[None, :], heads[:, None]).min(axis=1)
            heads = heads[np.argsort(-far if choice < 0.8 else far, kind="stable")]
        if self.geometry.num_levels > 1:
            heads = heads[np.argsort(self.geometry.priority_rank[heads], kind="stable")]
        return np.asarray(heads)
