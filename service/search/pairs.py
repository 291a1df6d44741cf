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
from dataclasses import dataclass, fields
from typing import cast

import numpy as np

from ..core.objective import Objective
from ..core.problem import Problem
from ..core.segments import (
    DurationSegment,
    earliest_service_start,
    forward_pass,
    late,
)
from ..core.solution import Solution
from ..routing.precedence import Insertion as PrecedenceInsertion
from ..routing.precedence import order_with_precedence
from ..routing.protocol import TourSolver
from .local_search import DIRTY_TASKS, MOVES_PER_PASS, LocalSearch
from .moves import Candidates
from .rerouting import Rerouter
from .state import Geometry, SearchState
from .tour import improve_route

#: Loads are sums of the request's amounts: compared with this slack (relative to the
#: capacity) so that a sum in another order is not refused for its last bits.
LOAD_TOLERANCE = 1e-9
#: Timed candidates of one insertion timed forward per batch (in lower-bound order).
TIMED_BATCH = 256
#: Exchange partners of a unit: the units of its nodes' this many nearest tasks.
EXCHANGE_NEIGHBOURS = 3
#: Routes whose insertion arrays are kept at most (the current routes and a few variants).
BASE_CACHE = 1024
#: Rounds of intra-route unit relocation per polish at most.
INTRA_ROUNDS = 2
#: Best insertions (and routes without a unit) remembered at most: a unit's best place in a
#: route object is asked again and again while that route stays as it is (the focus step of
#: every descent pass, exchanges, the polish); the memo is emptied when full.
MEMO_SIZE = 50_000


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
        # room the start load must leave free (a committed chain's peak above its end load,
        # ``Constraints.start_reserve``): only the start point of a route carries it
        self.reserve = np.asarray(rules.start_reserve, dtype=np.float64).reshape(m, -1)
        self.partner = np.concatenate([np.asarray(rules.pair, dtype=np.int64), np.full(m, -1)])
        role = np.concatenate([np.asarray(rules.role, dtype=np.int64), np.zeros(m, np.int64)])
        self.role = role
        zeros = np.zeros((m, self.dimensions))
        delivery = np.concatenate([np.asarray(rules.delivery, np.float64).reshape(n, -1), zeros])
        pickup = np.concatenate([np.asarray(rules.pickup, np.float64).reshape(n, -1), zeros])
        amount = np.concatenate([np.asarray(rules.amount, np.float64).reshape(n, -1), zeros])
        self.delivery, self.pickup, self.amount = delivery, pickup, amount
        # the core's load rule (``core.segments.LoadSegment.stops``) per node, once: what a
        # node puts on board at the start (a plain task's delivery) and its change on the way
        kind = role[:, None]
        handed = np.where(kind == 1, amount, np.where(kind == 2, -amount, pickup))
        self.start_load = np.where(kind == 0, delivery, np.zeros_like(amount))
        self.change = handed - self.start_load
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
        """``(k + 1, D)``: the load leaving the start, then after each stop: the core's
        ``load_profile`` (the one load rule) from the per-node rows kept once."""
        sequence = np.asarray(sequence, dtype=np.int64)
        start = self.start_load[sequence].sum(axis=0)
        loads = np.empty((len(sequence) + 1, self.dimensions))
        loads[0] = start
        np.cumsum(self.change[sequence], axis=0, out=loads[1:])
        loads[1:] += start
        return loads

    def loads_fit(self, robot: int, sequence: np.ndarray) -> bool:
        if not self.has_loads:
            return True
        loads = self.profile(sequence)
        reserved = loads[0] + self.reserve[robot]
        return bool(
            (loads <= self.limit[robot]).all()
            and (reserved <= self.limit[robot]).all()
            and (loads >= -LOAD_TOLERANCE).all()
        )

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


class Insertion:
    """A new route: ``duration`` as scored (exact up to rounding), and on demand the route
    itself and its value evaluated from scratch (``exact``: None when that breaks a limit,
    which only rounding at a limit's edge can do)."""

    def __init__(
        self,
        moves: PairMoves,
        robot: int,
        duration: float,
        build: tuple[np.ndarray, list[int], int, int] | None = None,
        sequence: np.ndarray | None = None,
        value: RouteValue | None = None,
    ) -> None:
        self.moves, self.robot, self.duration = moves, robot, duration
        self._build, self._sequence, self._value = build, sequence, value
        self._checked = value is not None

    @property
    def sequence(self) -> np.ndarray:
        if self._sequence is None:
            assert self._build is not None
            self._sequence = _inserted(*self._build)
        return self._sequence

    def exact(self) -> RouteValue | None:
        if not self._checked:
            value = route_value(self.moves.geometry, self.robot, self.sequence)
            self._value = value if self.moves.fits(self.robot, value) else None
            self._checked = True
        return self._value


@dataclass
class _Places:
    """Every place of a unit in some routes, one entry per place (flat arrays, the routes'
    places one after the other): the pickup (or the plain task) goes after position
    ``first`` of the route, the delivery after position ``second >= first`` (the same as
    ``first`` for a plain task). Position ``a`` lies between ``before[a]`` and ``after[a]``.
    Load fields: the running maxima the capacity check reads (module docstring); timing
    fields: the earliest departure before the place and the duration segments of the route's
    stretches between and after the unit's nodes (one window per task)."""

    robot: np.ndarray
    first: np.ndarray
    second: np.ndarray
    size: np.ndarray  # the route's task count
    before_first: np.ndarray
    after_first: np.ndarray
    edge_first: np.ndarray
    before_second: np.ndarray
    after_second: np.ndarray
    edge_second: np.ndarray
    travel: np.ndarray
    service: np.ndarray
    length: np.ndarray
    length_first: np.ndarray
    length_second: np.ndarray
    up_to: np.ndarray | None = None  # max load up to ``first`` (a plain task's delivery)
    from_here: np.ndarray | None = None  # max load from ``first`` on (its pickup)
    running: np.ndarray | None = None  # max load from ``first`` to ``second`` (a pair)
    depart: np.ndarray | None = None
    timely: np.ndarray | None = None  # no window missed before the place
    middle: DurationSegment | None = None  # the stretch from ``first`` to ``second``
    tail: DurationSegment | None = None  # the stretch after ``second``
    last_leg: np.ndarray | None = None  # the route's last task to its end, in time

    @staticmethod
    def concatenate(parts: list[_Places]) -> _Places:
        if len(parts) == 1:
            return parts[0]
        values: dict[str, object] = {}
        for item in fields(_Places):
            pieces = [getattr(p, item.name) for p in parts]
            if pieces[0] is None:
                values[item.name] = None
            elif isinstance(pieces[0], DurationSegment):
                values[item.name] = DurationSegment(
                    *(
                        np.concatenate([getattr(s, f.name) for s in pieces])
                        for f in fields(DurationSegment)
                    )
                )
            else:
                values[item.name] = np.concatenate(pieces)
        return _Places(**values)  # type: ignore[arg-type]


@dataclass
class _Base:
    """One route's arrays that insertions into it read (cached per route object)."""

    sequence: np.ndarray
    singles: _Places | None = None
    pairs: _Places | None = None


class PairMoves:
    """Best insertions of units, and the validity of routes (see the module docstring)."""

    def __init__(self, geometry: Geometry) -> None:
        self.geometry = geometry
        self.rules = PairRules(geometry)
        self._bases: dict[tuple[int, int], _Base] = {}
        self._layouts: dict[tuple[bool, tuple[tuple[int, int], ...]], tuple[list, _Places]] = {}
        self._triangles: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        # (head, robot, id(route)) -> (the route, its best insertion); the route is kept so
        # that its id stays its own while remembered (routes are never changed in place)
        self._memo: dict[tuple[int, int, int], tuple[np.ndarray, Insertion | None]] = {}
        # (head, id(route)) -> (the route, the route without the unit)
        self._left: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        rules = geometry.problem.constraints
        # one window per task: O(1) timed insertions from duration segments
        self.segmented = geometry.timed and not rules.multi_window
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

    # -- the places of a route ---------------------------------------------------------------

    def _places_of(self, robot: int, base: np.ndarray, pair: bool) -> _Places:
        """Every place of a plain task (``pair`` False) or of a pair in ``base`` (cached:
        the same route takes the insertions of many units)."""
        key = (robot, id(base))
        entry = self._bases.get(key)
        if entry is None or entry.sequence is not base:
            if len(self._bases) >= BASE_CACHE:
                self._bases.clear()
            entry = _Base(base)
            self._bases[key] = entry
        places = entry.pairs if pair else entry.singles
        if places is None:
            places = self._build(robot, base, pair)
            if pair:
                entry.pairs = places
            else:
                entry.singles = places
        return places

    def _pair_places(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Every (pickup after ``a``, delivery after ``b >= a``) of a route of ``k`` tasks."""
        places = self._triangles.get(k)
        if places is None:
            places = np.triu_indices(k + 1)
            self._triangles[k] = places
        return places

    def _build(self, robot: int, base: np.ndarray, pair: bool) -> _Places:
        geometry, rules = self.geometry, self.rules
        k = len(base)
        depot = geometry.num_tasks + robot
        closed = np.concatenate([[depot], base, [depot]])
        before, after = closed[:-1], closed[1:]
        edges = geometry.distance(before, after)
        lengths = geometry.length(before, after) if geometry.lengths_apart else edges
        if pair:
            first, second = self._pair_places(k)
        else:
            first = second = np.arange(k + 1)
        count = len(first)
        places = _Places(
            robot=np.full(count, robot),
            first=first,
            second=second,
            size=np.full(count, k),
            before_first=before[first],
            after_first=after[first],
            edge_first=edges[first],
            before_second=before[second],
            after_second=after[second],
            edge_second=edges[second],
            travel=np.full(count, float(edges.sum())),
            service=np.full(count, float(geometry.service[base].sum())),
            length=np.full(count, float(lengths.sum())),
            length_first=lengths[first],
            length_second=lengths[second],
        )
        if rules.has_loads:
            loads = rules.profile(base)
            if pair:
                size = len(loads)
                stretch = np.where(
                    (np.arange(size)[None, :] >= np.arange(size)[:, None])[:, :, None],
                    loads[None, :, :],
                    -np.inf,
                )
                running = np.maximum.accumulate(stretch, axis=1)  # [a, b] = max L[a..b]
                places.running = running[first, second]
            else:
                # a plain task's delivery raises every load up to its place, the start's
                # reserved load too: max(L[0..a], L[0] + reserve) + delivery <= limit
                places.up_to = np.maximum(
                    np.maximum.accumulate(loads, axis=0), loads[0] + rules.reserve[robot]
                )
                places.from_here = np.maximum.accumulate(loads[::-1], axis=0)[::-1]
        if self.segmented:
            self._time_places(robot, base, edges, places)
        return places

    def _time_places(
        self, robot: int, base: np.ndarray, edges: np.ndarray, places: _Places
    ) -> None:
        """The timing fields of ``places``: the route's earliest departures, and the duration
        segment of every stretch ``base[a..b-1]`` grown one stop at a time (Vidal et al.)."""
        geometry = self.geometry
        k = len(base)
        inverse = geometry.inverse_speed[robot]
        legs = edges * inverse
        service = geometry.service[base]
        depart = np.empty(k + 1)
        depart[0] = geometry.shift_start[robot]
        missed: tuple[int, ...] = ()
        if k:
            _, begins, _, missed = forward_pass(
                legs, service, geometry.windows, base, float(depart[0])
            )
            depart[1:] = begins + service
        # a place after a missed window is late whatever comes next (a route without a unit
        # can miss one on a matrix without the triangle inequality)
        timely = np.arange(k + 1) <= (missed[0] if missed else k)
        opens, closes = self.first_window[base, 0], self.first_window[base, 1]
        shape = (k + 1, k + 1)  # [a, b]: base[a..b-1] for a < b (nan elsewhere)
        duration, warp = np.full(shape, np.nan), np.full(shape, np.nan)
        earliest, latest = np.full(shape, np.nan), np.full(shape, np.nan)
        for stop in range(k):
            if stop:
                starts = np.arange(stop)
                grown = DurationSegment(
                    duration[starts, stop],
                    warp[starts, stop],
                    earliest[starts, stop],
                    latest[starts, stop],
                ).merge(legs[stop], DurationSegment.stop(service[stop], opens[stop], closes[stop]))
                duration[starts, stop + 1] = grown.duration
                warp[starts, stop + 1] = grown.time_warp
                earliest[starts, stop + 1] = grown.earliest_start
                latest[starts, stop + 1] = grown.latest_start
            duration[stop, stop + 1] = service[stop]
            warp[stop, stop + 1] = 0.0
            earliest[stop, stop + 1] = opens[stop]
            latest[stop, stop + 1] = closes[stop]
        first, second = places.first, places.second
        places.depart = depart[first]
        places.timely = timely[first]
        places.middle = DurationSegment(
            duration[first, second],
            warp[first, second],
            earliest[first, second],
            latest[first, second],
        )
        places.tail = DurationSegment(
            duration[second, k], warp[second, k], earliest[second, k], latest[second, k]
        )
        places.last_leg = np.full(len(first), legs[-1])

    def _layout(
        self, routes: list[tuple[int, np.ndarray]], pair: bool
    ) -> tuple[_Places, np.ndarray]:
        """The places of all ``routes`` and where each route's begin (cached for the current
        routes, which many units are tried in)."""
        key = (pair, tuple((robot, id(base)) for robot, base in routes))
        entry = self._layouts.get(key)
        if entry is not None and all(a is b for (_, a), b in zip(routes, entry[0])):
            places = entry[1]
        else:
            if len(self._layouts) >= BASE_CACHE:
                self._layouts.clear()
            places = _Places.concatenate([self._places_of(r, b, pair) for r, b in routes])
            self._layouts[key] = ([base for _, base in routes], places)
        sizes = np.array([len(base) for _, base in routes])
        counts = (sizes + 1) * (sizes + 2) // 2 if pair else sizes + 1
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        return places, starts

    # -- insertions ----------------------------------------------------------------------------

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
        return self.insertions([(robot, base)], head, rng, blink)[0]

    def without(self, sequence: np.ndarray, head: int) -> np.ndarray:
        """``sequence`` without ``head``'s unit, the same array object while remembered (so
        that insertions into it are remembered too)."""
        key = (head, id(sequence))
        entry = self._left.get(key)
        if entry is not None and entry[0] is sequence:
            return entry[1]
        if len(self._left) >= MEMO_SIZE:
            self._left.clear()
        left = self.rules.without(sequence, head)
        self._left[key] = (sequence, left)
        return left

    def insertions(
        self,
        routes: list[tuple[int, np.ndarray]],
        head: int | list[int],
        rng: np.random.Generator | None = None,
        blink: float = 0.0,
    ) -> list[Insertion | None]:
        """``best_insertion`` into each of ``routes`` (robot, valid route without the unit),
        all places of all routes scored at once. ``head``: one unit for every route, or one
        per route (all of them pairs, or all plain tasks: one layout of places). Without
        ``blink`` the answers are remembered per unit and route object (the same numbers as
        scoring again: each route's places are scored on their own)."""
        if not routes:
            return []
        heads = [head] * len(routes) if isinstance(head, int) else [int(h) for h in head]
        if rng is not None and blink > 0:
            return self._insertions(routes, heads, rng, blink)
        memo = self._memo
        keys = [(h, robot, id(base)) for (robot, base), h in zip(routes, heads)]
        result: list[Insertion | None] = [None] * len(routes)
        missing = []
        for index, key in enumerate(keys):
            entry = memo.get(key)
            if entry is not None and entry[0] is routes[index][1]:
                result[index] = entry[1]
            else:
                missing.append(index)
        if missing:
            found = self._insertions(
                [routes[i] for i in missing], [heads[i] for i in missing], None, 0.0
            )
            if len(memo) + len(missing) > MEMO_SIZE:
                memo.clear()
            for index, insertion in zip(missing, found):
                result[index] = insertion
                memo[keys[index]] = (routes[index][1], insertion)
        return result

    def _insertions(
        self,
        routes: list[tuple[int, np.ndarray]],
        heads: list[int],
        rng: np.random.Generator | None,
        blink: float,
    ) -> list[Insertion | None]:
        """``insertions`` scored (one unit per route)."""
        geometry, rules = self.geometry, self.rules
        partners = rules.partner[heads]
        pair = bool(partners[0] >= 0)
        assert bool(((partners >= 0) == pair).all()), "pairs and plain tasks in one call"
        places, starts = self._layout(routes, pair)
        counts = np.diff(np.append(starts, len(places.first)))
        one = len(set(heads)) == 1
        # the unit's nodes per place (a scalar when every route takes the same unit)
        unit: int | np.ndarray = heads[0] if one else np.repeat(np.asarray(heads), counts)
        partner: int | np.ndarray = (
            int(partners[0]) if one else np.repeat(np.asarray(partners), counts)
        )
        d = geometry.distance
        into_first = d(places.before_first, unit)
        out_first = d(unit, places.after_first)
        together = places.first == places.second
        if pair:
            into_second = d(places.before_second, partner)
            out_second = d(partner, places.after_second)
            direct = d(unit, partner) if not one else float(d(unit, partner))
            added = np.where(
                together,
                into_first + direct + out_second - places.edge_first,
                into_first
                + out_first
                - places.edge_first
                + into_second
                + out_second
                - places.edge_second,
            )
        else:
            added = into_first + out_first - places.edge_first
        ok = geometry.allowed[unit, places.robot]
        if rules.has_loads:
            limit = rules.limit[places.robot]
            if pair:
                assert places.running is not None
                fit = places.running + rules.amount[unit] <= limit
            else:
                assert places.up_to is not None and places.from_here is not None
                fit = (places.up_to + rules.delivery[unit] <= limit) & (
                    places.from_here + rules.pickup[unit] <= limit
                )
            ok = ok & fit.all(axis=1)
        if rng is not None and blink > 0 and len(ok) > 1:
            thinned = ok & (rng.random(len(ok)) >= blink)
            if thinned.any():
                ok = thinned
        travel = places.travel + added
        inverse = geometry.inverse_speed[places.robot]
        if geometry.trivial:
            duration = travel
        else:
            service = geometry.service
            served = service[unit] + service[partner] if pair else service[unit]
            if one:
                served = float(np.sum(service[rules.nodes(heads[0])]))
            duration = travel * inverse + (places.service + served)
        if geometry.lengths_apart:
            length = geometry.length
            into = length(places.before_first, unit)
            if pair:
                out_p = length(unit, places.after_first)
                into_d = length(places.before_second, partner)
                out_d = length(partner, places.after_second)
                joined = length(unit, partner) if not one else float(length(unit, partner))
                extra = np.where(
                    together,
                    into + joined + out_d - places.length_first,
                    into + out_p - places.length_first + into_d + out_d - places.length_second,
                )
            else:
                extra = into + length(unit, places.after_first) - places.length_first
            lengths = places.length + extra
        else:
            lengths = travel
        if geometry.timed:
            if self.segmented:
                duration = self._segment_ends(
                    places,
                    unit,
                    partner,
                    pair,
                    into_first,
                    out_first,
                    into_second if pair else None,
                    out_second if pair else None,
                    direct if pair else 0.0,
                )
            else:
                duration = self._forward_ends(routes, starts, places, heads, duration, lengths, ok)
        if geometry.timed or geometry.has_limits:
            ok = ok & np.isfinite(duration) & geometry.fits(places.robot, lengths, duration)
        scored = np.where(ok, duration, np.inf)
        # every route's best place at once: the first minimum of each route's stretch
        bounds = np.append(starts, len(scored))
        lows = np.minimum.reduceat(scored, starts) if len(scored) else scored
        result: list[Insertion | None] = []
        for index, (robot, base) in enumerate(routes):
            if not np.isfinite(lows[index]):
                result.append(None)
                continue
            low, high = int(bounds[index]), int(bounds[index + 1])
            best = low + int(np.argmin(scored[low:high]))
            build = (
                base,
                rules.nodes(heads[index]),
                int(places.first[best]),
                int(places.second[best]),
            )
            result.append(Insertion(self, robot, float(scored[best]), build))
        return result

    def _segment_ends(
        self,
        places: _Places,
        head: int | np.ndarray,
        partner: int | np.ndarray,
        pair: bool,
        into_first: np.ndarray,
        out_first: np.ndarray,
        into_second: np.ndarray | None,
        out_second: np.ndarray | None,
        direct: float | np.ndarray,
    ) -> np.ndarray:
        """End times of the places from the segments: the route left at its earliest
        departure before the place, the unit's stops timed, the stretches between and after
        them in O(1) (inf where a window or the shift breaks). ``head`` / ``partner``: the
        unit's nodes, one for all places or one per place."""
        geometry = self.geometry
        assert places.depart is not None and places.middle is not None
        assert places.tail is not None and places.last_leg is not None
        inverse = geometry.inverse_speed[places.robot]
        window = self.first_window
        service = geometry.service

        def serve(
            node: int | np.ndarray, clock: np.ndarray, ok: np.ndarray
        ) -> tuple[np.ndarray, np.ndarray]:
            begin = np.maximum(clock, window[node, 0])
            return begin + service[node], ok & ~late(begin, window[node, 1])

        assert places.timely is not None
        clock, ok = serve(head, places.depart + into_first * inverse, places.timely)
        if pair:
            assert into_second is not None and out_second is not None
            between = places.first < places.second
            inner = places.middle.end_after(clock + out_first * inverse)
            clock = np.where(between, inner + into_second * inverse, clock + direct * inverse)
            clock, ok = serve(partner, clock, ok)
            out = out_second
            tail = places.second < places.size
        else:
            out = out_first
            tail = places.first < places.size
        rest = places.tail.end_after(clock + out * inverse) + places.last_leg
        end = np.where(tail, rest, clock + out * inverse)
        with np.errstate(invalid="ignore"):
            ok &= np.isfinite(end) & ~late(end, geometry.shift_end[places.robot])
        return np.asarray(np.where(ok, end, np.inf))

    def _forward_ends(
        self,
        routes: list[tuple[int, np.ndarray]],
        starts: np.ndarray,
        places: _Places,
        heads: list[int],
        estimate: np.ndarray,
        lengths: np.ndarray,
        ok: np.ndarray,
    ) -> np.ndarray:
        """End times of the places timed forward (several windows per task), per route only
        the allowed places whose lower bound (no waiting) can still beat the best end within
        the limits (``heads``: the unit inserted into each route)."""
        geometry = self.geometry
        result = np.full(len(estimate), np.inf)
        for index, (robot, base) in enumerate(routes):
            units = self.rules.nodes(heads[index])
            low = int(starts[index])
            high = int(starts[index + 1]) if index + 1 < len(routes) else len(estimate)
            candidates = low + np.flatnonzero(ok[low:high])
            bound = float(geometry.shift_start[robot]) + estimate[candidates]
            order = candidates[np.argsort(bound, kind="stable")]
            bound = float(geometry.shift_start[robot]) + estimate[order]
            best = np.inf
            for start in range(0, len(order), TIMED_BATCH):
                if bound[start] > best:
                    break
                batch = order[start : start + TIMED_BATCH]
                rows = _inserted_rows(base, units, places.first[batch], places.second[batch])
                ends = _time_rows(geometry, robot, rows)
                result[batch] = ends
                usable = geometry.fits(np.full(len(batch), robot), lengths[batch], ends)
                if usable.any():
                    best = min(best, float(ends[usable].min()))
        return result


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


class PairRerouter(Rerouter):
    """LKH re-routing that keeps pairs and loads: the tour's order repaired with precedence
    (``routing.precedence.order_with_precedence``: out-of-order shipments and overloading
    units put back at their cheapest feasible place); a repair that leaves a unit out
    proposes nothing."""

    def __init__(self, problem: Problem, tour_solver: TourSolver, objective: Objective) -> None:
        super().__init__(problem, tour_solver)
        self.objective = objective
        self._book: PrecedenceInsertion | None = None

    def arrange(self, robot: int, sequence: np.ndarray, order: np.ndarray) -> np.ndarray:
        if self._book is None:  # (built on the first call: it holds the cost matrix)
            empty: list[list[int]] = [[] for _ in range(self.problem.num_robots)]
            self._book = PrecedenceInsertion(self.problem, empty, self.objective)
        left = order_with_precedence(self._book, robot, sequence[order].tolist())
        if left:
            return sequence
        return np.asarray(self._book.routes[robot], dtype=np.int64)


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
    sides: list[tuple[Insertion, Insertion]]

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
            [self.sides[i] for i in index.tolist()],
        )


class _Collector:
    def __init__(self) -> None:
        self.rows: list[tuple[int, int, float, float, int, Insertion, Insertion]] = []

    def add(self, a: int, b: int, new_a: Insertion, new_b: Insertion, moved: int) -> None:
        self.rows.append((a, b, new_a.duration, new_b.duration, moved, new_a, new_b))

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
        # (head, robot, id(route)) -> (the route, the route without the unit, evaluated)
        self._withouts: dict[tuple[int, int, int], tuple[np.ndarray, Insertion | None]] = {}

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
            start = loads[0] + rules.reserve[robot]
            excess += float(np.maximum(start - rules.capacity[robot], 0.0).sum())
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
        routes = list(enumerate(state.sequences))
        found = self.pair_moves.insertions(routes, head, self.rng, blink)
        robots = np.array([r for r, insertion in enumerate(found) if insertion is not None])
        if len(robots):
            durations = np.array([i.duration for i in found if i is not None])
            moved = None
            if self.geometry.has_reassignment:
                moved = np.array([self._moved_change(head, int(r), -1) for r in robots])
            values = state.values_after(robots, durations, moved)
            for index in np.argsort(values, kind="stable").tolist():
                robot = int(robots[index])
                insertion = found[robot]
                assert insertion is not None
                if insertion.exact() is not None:
                    state.set_route(robot, insertion.sequence)
                    return robot
        state.unroute(np.array(self.rules.nodes(head)))
        return -1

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
            units = self.rules.units(sequence).tolist()
            # each unit's best place in the route as it is when its turn comes: those of the
            # units still to come scored together, again after each change
            found: dict[int, Insertion | None] = {}
            for index, head in enumerate(units):
                if head not in found:
                    found = self._intra(robot, sequence, units[index:])
                insertion = found[head]
                if insertion is None or insertion.duration >= current.duration - tolerance:
                    continue
                exact = insertion.exact()
                if exact is not None and exact.duration < current.duration - tolerance:
                    sequence, current = insertion.sequence, exact
                    improved = True
                    found = {}
            if not improved:
                break
        state.set_route(robot, sequence)

    def _intra(
        self, robot: int, sequence: np.ndarray, heads: list[int]
    ) -> dict[int, Insertion | None]:
        """Each of ``heads``' best place in ``sequence`` without it (one pass per kind)."""
        rules, moves = self.rules, self.pair_moves
        found: dict[int, Insertion | None] = {}
        for paired in (False, True):
            group = [h for h in heads if (rules.partner[h] >= 0) == paired]
            if group:
                routes = [(robot, moves.without(sequence, h)) for h in group]
                found.update(zip(group, moves.insertions(routes, group)))
        return found

    def polish_touched(
        self, state: SearchState, touched: np.ndarray, spots: np.ndarray, deadline: float
    ) -> None:
        for robot in np.flatnonzero(touched).tolist():
            self.polish(state, robot, state.sequences[robot], deadline)

    # -- moves between routes ----------------------------------------------------------------

    def unit_moves(self, state: SearchState, heads: np.ndarray, anywhere: bool) -> PairCandidates:
        """Relocations of each unit in ``heads`` (routed) into other routes (every other
        route when ``anywhere``, else the routes of its nodes' neighbours and one empty
        route per group), and exchanges with the units near it in other routes. All of them
        are scored in a few passes (one per kind of unit and side), then listed unit by unit:
        its relocations, then its exchanges."""
        rules, moves = self.rules, self.pair_moves
        m = state.num_robots
        empty = self.empty_routes(state)
        # each unit's route without it (a unit may be in several exchanges), remembered per
        # route object
        withouts = self._withouts

        def without(head: int) -> Insertion | None:
            home = int(state.route_of[head])
            sequence = state.sequences[home]
            key = (head, home, id(sequence))
            entry = withouts.get(key)
            if entry is not None and entry[0] is sequence:
                return entry[1]
            if len(withouts) >= MEMO_SIZE:
                withouts.clear()
            left = moves.without(sequence, head)
            value = route_value(self.geometry, home, left)
            # (only a matrix without the triangle inequality can make a shorter route late)
            fits = moves.fits(home, value)
            rest = (
                Insertion(moves, home, value.duration, sequence=left, value=value) if fits else None
            )
            withouts[key] = (sequence, rest)
            return rest

        # the jobs, unit by unit: (home, rest, relocation targets, exchange partners)
        jobs: list[tuple[int, int, Insertion, list[int], list[tuple[int, Insertion]]]] = []
        done: set[tuple[int, int]] = set()
        for head in heads.tolist():
            home = int(state.route_of[head])
            if home < 0:
                continue
            rest = without(head)
            if rest is None:
                continue
            nodes = rules.nodes(head)
            if anywhere:
                targets = [r for r in range(m) if r != home]
            else:
                near = self.neighbours[nodes].reshape(-1)
                nearby = set(state.route_of[near].tolist()) | set(empty.tolist())
                targets = sorted(nearby - {home, -1})
            partners: list[tuple[int, Insertion]] = []
            if anywhere:  # exchanges only in the focus step (ruin and recreate does the rest)
                close = self.neighbours[nodes, :EXCHANGE_NEIGHBOURS].reshape(-1)
                close = close[(state.route_of[close] >= 0) & (state.route_of[close] != home)]
                for other in self.heads(close).tolist():
                    if (other, head) in done:
                        continue
                    done.add((head, other))
                    other_rest = without(other)
                    if other_rest is not None:
                        partners.append((other, other_rest))
            jobs.append((head, home, rest, targets, partners))
        relocations = self._batch(
            [(head, (r, state.sequences[r])) for head, _, _, targets, _ in jobs for r in targets]
        )
        # exchanges: the partner into the unit's route without the unit (kept only when that
        # route gets shorter than it is now: the focus step shortens the longest route), then
        # the unit into the partner's route without the partner
        pairs = [
            (head, home, rest, o, o_rest) for head, home, rest, _, ps in jobs for o, o_rest in ps
        ]
        into_a = self._batch([(o, (home, rest.sequence)) for _, home, rest, o, _ in pairs])
        kept = []
        for k, (_, home, _, _, _) in enumerate(pairs):
            side_a = into_a[k]
            if side_a is not None and side_a.duration < float(state.durations[home]):
                kept.append(k)
        found_b = self._batch(
            [(pairs[k][0], (int(state.route_of[pairs[k][3]]), pairs[k][4].sequence)) for k in kept]
        )
        into_b: list[Insertion | None] = [None] * len(pairs)
        for k, insertion in zip(kept, found_b):
            into_b[k] = insertion
        collector = _Collector()
        at, pair_at = 0, 0
        for head, home, rest, targets, partners in jobs:
            for robot in targets:
                insertion = relocations[at]
                at += 1
                if insertion is not None:
                    collector.add(
                        home, robot, rest, insertion, self._moved_change(head, robot, home)
                    )
            for other, _ in partners:
                side_a, side_b = into_a[pair_at], into_b[pair_at]
                pair_at += 1
                if side_a is None or side_b is None:
                    continue
                b = int(state.route_of[other])
                moved = self._moved_change(head, b, home) + self._moved_change(other, home, b)
                collector.add(home, b, side_a, side_b, moved)
        return collector.candidates(self.geometry.has_reassignment)

    def _batch(self, jobs: list[tuple[int, tuple[int, np.ndarray]]]) -> list[Insertion | None]:
        """The best insertion of each job's unit into its route (robot, route), in one pass
        per kind of unit (pairs, plain tasks)."""
        result: list[Insertion | None] = [None] * len(jobs)
        partner = self.rules.partner
        for paired in (False, True):
            group = [k for k, (head, _) in enumerate(jobs) if (partner[head] >= 0) == paired]
            if group:
                found = self.pair_moves.insertions(
                    [jobs[k][1] for k in group], [jobs[k][0] for k in group]
                )
                for k, insertion in zip(group, found):
                    result[k] = insertion
        return result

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
            for index in np.argsort(values, kind="stable").tolist():
                if self.confirm(state, moves, index):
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
            if not self.confirm(state, moves, index):
                continue
            self._apply(state, moves, index, deadline)
            touched[a] = touched[b] = True
            dirty[a] = dirty[b] = True
            applied += 1
            if applied >= MOVES_PER_PASS or time.perf_counter() > deadline:
                break
        self._learn_step("dirty", len(sources), began)
        return True

    def confirm(self, state: SearchState, moves: PairCandidates, index: int) -> bool:
        """Evaluate candidate ``index``'s two routes from scratch (its claimed durations
        become the exact ones) and whether it still improves the state as it is now."""
        side_a, side_b = moves.sides[index]
        exact_a, exact_b = side_a.exact(), side_b.exact()
        if exact_a is None or exact_b is None:
            return False
        moves.new_a[index], moves.new_b[index] = exact_a.duration, exact_b.duration
        return bool(len(self._improving(state, moves.take([index]))))

    def _apply(
        self, state: SearchState, moves: PairCandidates, index: int, deadline: float
    ) -> None:
        a, b = int(moves.route_a[index]), int(moves.route_b[index])
        seq_a, seq_b = (side.sequence for side in moves.sides[index])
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
