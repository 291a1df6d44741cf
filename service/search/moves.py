"""Moves between two routes: compute gain (vectorised over candidates), check, apply.

Candidates come from granular neighbour lists: a move is only tried when it creates an edge
between a task ``x`` and one of its ``K`` nearest tasks ``y`` (in another route), which is
where improving moves almost always are. Three families:

* ``SEGMENT``: move a string of 1-3 consecutive tasks starting or ending at ``x`` next to
  ``y`` (relocate when it is one task), either orientation; also into empty routes;
* ``SWAP``: exchange ``x`` and ``y`` in place;
* ``TAILS`` (2-opt*): cut both routes and reconnect the four pieces so that ``x - y`` becomes
  an edge, in the two ways a symmetric problem allows (prefix+suffix, or prefix+reversed
  prefix), with each route still closing at its own depot.

``anywhere_relocations`` adds the non-granular relocations the min-max objective needs: each
task of the longest route into the cheapest position of every other route.

``longest_exchanges`` (``EXCHANGE``, opt-in) are NCE's exchanges (Kim et al. 2023) between the
longest route and the others: a task ``i`` of the longest route and one of its nearest tasks
``j`` on another route change routes, each at its cheapest position in the other's route
(which may be the other's old place).

Every candidate carries the exact new durations of both routes as they will be right after
``apply`` (before any intra-route clean-up, which can only shorten them), so the objective
change is exact, not an estimate. Travel costs are computed first (every cost in the
direction of travel); durations add the robot's speed and the service times moved with the
tasks (prefix sums along each route). A candidate that would break a limit or give a task to
a robot without its skills is never generated (``_feasible``): the search only visits
feasible plans.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .state import Metric, SearchState

SEGMENT, SWAP, TAILS, EXCHANGE = 0, 1, 2, 3
MAX_SEGMENT = 3


@dataclass
class Candidates:
    """Parallel arrays, one entry per candidate move.

    SEGMENT: ``first``..``last`` of x's route (by position) go after node ``anchor``
    (a task or a depot node) in the other route, reversed if ``flag``.
    SWAP: ``first`` and ``anchor`` change places.
    TAILS: cut after ``first`` (node of route a, possibly its depot) and after ``anchor``
    (route b); ``flag`` 0 joins prefix a + suffix b, 1 joins prefix a + reversed prefix b.
    EXCHANGE: ``first`` (route a) and ``anchor`` (route b) change routes: ``anchor`` goes
    after node ``last`` of route a (``first`` taken out), ``first`` after node ``flag`` of
    route b (``anchor`` taken out); a node's own predecessor means in its place.
    """

    kind: np.ndarray
    route_a: np.ndarray
    route_b: np.ndarray
    new_a: np.ndarray
    new_b: np.ndarray
    first: np.ndarray
    last: np.ndarray
    anchor: np.ndarray
    flag: np.ndarray
    #: with a reassignment cost: how many more tasks end off their previous robot
    moved: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.kind)

    @staticmethod
    def concatenate(parts: list[Candidates]) -> Candidates:
        parts = [p for p in parts if len(p)]
        if not parts:
            empty_i = np.zeros(0, dtype=np.int64)
            empty_f = np.zeros(0, dtype=np.float64)
            return Candidates(
                empty_i, empty_i, empty_i, empty_f, empty_f, empty_i, empty_i, empty_i, empty_i
            )
        joined = Candidates(
            *(np.concatenate([getattr(p, name) for p in parts]) for name in _FIELDS)
        )
        if any(p.moved is not None for p in parts):
            joined.moved = np.concatenate(
                [p.moved if p.moved is not None else np.zeros(len(p), np.int64) for p in parts]
            )
        return joined

    def take(self, index) -> Candidates:
        taken = Candidates(*(getattr(self, name)[index] for name in _FIELDS))
        if self.moved is not None:
            taken.moved = self.moved[index]
        return taken


_FIELDS = ("kind", "route_a", "route_b", "new_a", "new_b", "first", "last", "anchor", "flag")


def _walk(state: SearchState, nodes: np.ndarray, steps: int, forward: bool) -> np.ndarray:
    step = state.successor if forward else state.predecessor
    for _ in range(steps):
        nodes = step[nodes]
    return nodes


#: A new route as ``SearchState.timed_ends`` reads it: (prefix node, middle rows, suffix task).
NewRoute = tuple[np.ndarray, np.ndarray, np.ndarray]


def _no_middle(count: int) -> np.ndarray:
    return np.full((count, 1), -1, dtype=np.int64)


def _tail_from(state: SearchState, node: np.ndarray) -> np.ndarray:
    """The stretch that starts at ``node`` (-1 where it is a depot node: nothing follows)."""
    return np.asarray(np.where(node >= state.num_tasks, -1, node))


def _feasible(
    state: SearchState,
    candidates: Candidates,
    travel: Callable[[Metric], tuple[np.ndarray, np.ndarray]],
    forbidden_a: np.ndarray | None,
    forbidden_b: np.ndarray | None,
    timed: Callable[[], tuple[NewRoute, NewRoute]] | None = None,
) -> Candidates:
    """The candidates whose two new routes stay within their robots' limits and skills;
    ``travel(metric)``: the two new routes' costs on a metric (the route lengths the distance
    limit applies to are on the distances metric when it is kept apart);
    ``forbidden_x``: tasks route x would receive that its robot may not take;
    ``timed()``: the two new routes as ``SearchState.timed_ends`` reads them: with windows
    or shifts their exact end times replace ``new_a`` / ``new_b`` (inf: infeasible), and with
    a reassignment cost they give each move's change in tasks off their previous robot."""
    geometry = state.geometry
    if len(candidates) == 0:
        return candidates
    if geometry.timed or geometry.has_reassignment:
        assert timed is not None
        routes = timed()
        (prefix_a, middle_a, suffix_a), (prefix_b, middle_b, suffix_b) = routes
        if geometry.timed:
            candidates.new_a, candidates.new_b = state.timed_pair_ends(
                candidates.route_a, routes[0], candidates.route_b, routes[1]
            )
        if geometry.has_reassignment:
            a, b = candidates.route_a, candidates.route_b
            candidates.moved = (
                state.moved_after(a, prefix_a, middle_a, suffix_a)
                + state.moved_after(b, prefix_b, middle_b, suffix_b)
                - state.moved[a]
                - state.moved[b]
            )
    if not geometry.constrained:
        return candidates
    length_a, length_b = travel(state.length_metric())
    keep = geometry.fits(candidates.route_a, length_a, candidates.new_a) & geometry.fits(
        candidates.route_b, length_b, candidates.new_b
    )
    if forbidden_a is not None:
        keep &= forbidden_a == 0
    if forbidden_b is not None:
        keep &= forbidden_b == 0
    if keep.all():
        return candidates
    return candidates.take(np.flatnonzero(keep))


def _durations(state: SearchState, route, travel, service) -> np.ndarray:
    geometry = state.geometry
    if geometry.trivial:
        return np.asarray(travel)
    return np.asarray(travel * geometry.inverse_speed[route] + service)


def _forbidden_range(state: SearchState, first, last, route) -> np.ndarray | None:
    """Tasks ``first..last`` of one route the robot of ``route`` may not take."""
    if not state.geometry.has_skills:
        return None
    cls = state.geometry.robot_class[route]
    prefix = state.forbidden_prefix
    return np.asarray(prefix[last, cls] - prefix[first, cls] + state.geometry.forbidden[first, cls])


def segment_candidates(
    state: SearchState,
    first: np.ndarray,
    last: np.ndarray,
    anchor: np.ndarray,
    reverse: np.ndarray,
) -> Candidates:
    """Move tasks ``first..last`` (same route, ``position[first] <= position[last]``) to just
    after ``anchor`` in another route, reversed where ``reverse``."""
    route_a = state.route_of[first]
    route_b = state.route_of[anchor]
    before = state.predecessor[first]
    after = state.successor[last]
    follower = state.successor[anchor]

    def travel(metric: Metric) -> tuple[np.ndarray, np.ndarray]:
        d, prefix, totals = metric
        inner = prefix[last] - prefix[first]
        cost_a = totals[route_a] - d(before, first) - d(last, after) - inner + d(before, after)
        join = np.where(
            reverse,
            d(anchor, last) + d(first, follower),
            d(anchor, first) + d(last, follower),
        )
        return cost_a, totals[route_b] - d(anchor, follower) + inner + join

    travel_a, travel_b = travel(state.travel_metric())
    moved = state.service_prefix[last] - state.service_prefix[first] + state.geometry.service[first]
    new_a = _durations(state, route_a, travel_a, state.service_total[route_a] - moved)
    new_b = _durations(state, route_b, travel_b, state.service_total[route_b] + moved)
    kind = np.full(len(first), SEGMENT, dtype=np.int64)
    candidates = Candidates(
        kind, route_a, route_b, new_a, new_b, first, last, anchor, reverse.astype(np.int64)
    )
    forbidden_b = _forbidden_range(state, first, last, route_b)

    def timed() -> tuple[NewRoute, NewRoute]:
        span = state.position[last] - state.position[first] + 1
        forward = np.full((len(first), MAX_SEGMENT), -1, dtype=np.int64)
        node = first
        for step in range(MAX_SEGMENT):
            forward[:, step] = np.where(step < span, node, -1)
            node = state.successor[node]
        rows = np.arange(len(first))
        backward = np.full_like(forward, -1)
        for step in range(MAX_SEGMENT):
            source = np.clip(span - 1 - step, 0, MAX_SEGMENT - 1)
            backward[:, step] = np.where(step < span, forward[rows, source], -1)
        middle = np.where(reverse[:, None], backward, forward)
        new_a = (before, _no_middle(len(first)), _tail_from(state, after))
        return new_a, (anchor, middle, _tail_from(state, follower))

    return _feasible(state, candidates, travel, None, forbidden_b, timed)


def swap_candidates(state: SearchState, x: np.ndarray, y: np.ndarray) -> Candidates:
    """``x`` and ``y`` (different routes) exchange places."""
    route_a, route_b = state.route_of[x], state.route_of[y]
    px, sx = state.predecessor[x], state.successor[x]
    py, sy = state.predecessor[y], state.successor[y]

    def travel(metric: Metric) -> tuple[np.ndarray, np.ndarray]:
        d, _, totals = metric
        cost_a = totals[route_a] - d(px, x) - d(x, sx) + d(px, y) + d(y, sx)
        return cost_a, totals[route_b] - d(py, y) - d(y, sy) + d(py, x) + d(x, sy)

    travel_a, travel_b = travel(state.travel_metric())
    service = state.geometry.service
    change = service[y] - service[x]
    new_a = _durations(state, route_a, travel_a, state.service_total[route_a] + change)
    new_b = _durations(state, route_b, travel_b, state.service_total[route_b] - change)
    kind = np.full(len(x), SWAP, dtype=np.int64)
    candidates = Candidates(
        kind, route_a, route_b, new_a, new_b, x, x, y, np.zeros(len(x), np.int64)
    )
    forbidden_a = forbidden_b = None
    if state.geometry.has_skills:
        forbidden_a = ~state.geometry.allowed[y, route_a]
        forbidden_b = ~state.geometry.allowed[x, route_b]

    def timed() -> tuple[NewRoute, NewRoute]:
        new_a = (px, y[:, None], _tail_from(state, sx))
        return new_a, (py, x[:, None], _tail_from(state, sy))

    return _feasible(state, candidates, travel, forbidden_a, forbidden_b, timed)


def tails_candidates(
    state: SearchState, cut_a: np.ndarray, cut_b: np.ndarray, reverse: np.ndarray
) -> Candidates:
    """2-opt* after node ``cut_a`` of route a and after node ``cut_b`` of route b.

    ``reverse`` False: a' = prefix a + suffix b, b' = prefix b + suffix a.
    ``reverse`` True:  a' = prefix a + reversed prefix b, b' = reversed suffix a + suffix b.
    Nodes may be depots (an empty prefix); the depot nodes are each route's own (its start
    when left, its end when entered).
    """
    n = state.num_tasks
    if (state.geometry.timed or state.geometry.has_reassignment) and reverse.any():
        # a reversed prefix has no stored schedule (nor stored counts of previous robots):
        # with windows or a reassignment cost only the plain join is evaluated (the
        # reversed one is left out, as with asymmetric costs)
        keep = np.flatnonzero(~reverse)
        cut_a, cut_b, reverse = cut_a[keep], cut_b[keep], reverse[keep]
    route_a, route_b = state.route_of[cut_a], state.route_of[cut_b]
    depot_a, depot_b = n + route_a, n + route_b
    next_a, next_b = state.successor[cut_a], state.successor[cut_b]
    last_a, last_b = state.predecessor[depot_a], state.predecessor[depot_b]
    first_b = state.successor[depot_b]
    a_suffix = next_a < n  # is the suffix of a (after cut_a) non-empty?
    b_suffix = next_b < n
    b_prefix = cut_b < n

    def travel(metric: Metric) -> tuple[np.ndarray, np.ndarray]:
        d, prefix, totals = metric
        pre_a, pre_b = prefix[cut_a], prefix[cut_b]  # depots have prefix 0
        # travel along the path from next_x to the last task, inclusive (0 when empty)
        inner_a = np.where(a_suffix, prefix[last_a] - prefix[next_a], 0.0)
        inner_b = np.where(b_suffix, prefix[last_b] - prefix[next_b], 0.0)
        # prefix a + suffix b, closing at depot a
        plain_a = pre_a + np.where(
            b_suffix, d(cut_a, next_b) + inner_b + d(last_b, depot_a), d(cut_a, depot_a)
        )
        plain_b = pre_b + np.where(
            a_suffix, d(cut_b, next_a) + inner_a + d(last_a, depot_b), d(cut_b, depot_b)
        )
        # prefix a + reversed prefix b (back to depot a); reversed suffix a + suffix b (depot b)
        crossed_a = pre_a + np.where(
            b_prefix,
            d(cut_a, cut_b) + pre_b - prefix[first_b] + d(first_b, depot_a),
            d(cut_a, depot_a),
        )
        # b' = start b -> last a .. next a (reversed) -> next b .. -> end b
        tail_b = np.where(b_suffix, totals[route_b] - prefix[next_b], 0.0)
        crossed_b = tail_b + np.where(
            a_suffix, d(depot_b, last_a) + inner_a + d(next_a, next_b), d(depot_b, next_b)
        )
        return np.where(reverse, crossed_a, plain_a), np.where(reverse, crossed_b, plain_b)

    travel_a, travel_b = travel(state.travel_metric())
    # service: s_x = up to the cut (inclusive; a depot node's prefix is 0), rest_x = after it
    s_a = state.service_prefix[cut_a]
    s_b = state.service_prefix[cut_b]
    rest_a = state.service_total[route_a] - s_a
    rest_b = state.service_total[route_b] - s_b
    new_a = _durations(state, route_a, travel_a, s_a + np.where(reverse, s_b, rest_b))
    new_b = _durations(state, route_b, travel_b, rest_a + np.where(reverse, rest_b, s_b))
    kind = np.full(len(cut_a), TAILS, dtype=np.int64)
    candidates = Candidates(
        kind, route_a, route_b, new_a, new_b, cut_a, cut_a, cut_b, reverse.astype(np.int64)
    )
    forbidden_a = forbidden_b = None
    if state.geometry.has_skills:
        # a receives b's prefix (crossed) or b's suffix (plain); b receives a's suffix
        # (a depot node's prefix counts are 0: an empty prefix gives nothing)
        cls_a = state.geometry.robot_class[route_a]
        cls_b = state.geometry.robot_class[route_b]
        upto_b = state.forbidden_prefix[cut_b, cls_a]
        after_b = state.forbidden_total[route_b, cls_a] - upto_b
        forbidden_a = np.where(reverse, upto_b, after_b)
        forbidden_b = state.forbidden_total[route_a, cls_b] - state.forbidden_prefix[cut_a, cls_b]

    def timed() -> tuple[NewRoute, NewRoute]:
        count = len(cut_a)
        new_a = (cut_a, _no_middle(count), _tail_from(state, next_b))
        return new_a, (cut_b, _no_middle(count), _tail_from(state, next_a))

    return _feasible(state, candidates, travel, forbidden_a, forbidden_b, timed)


class NeighbourPairs:
    """Granular pairs ``(x, y)``: ``y`` among the ``K`` nearest tasks of ``x``, and the reverse
    lists, so that the moves touching a set of routes can be found from their tasks alone."""

    def __init__(self, neighbours: np.ndarray) -> None:
        self.neighbours = neighbours
        n, k = neighbours.shape
        owners = np.repeat(np.arange(n), k)
        order = np.argsort(neighbours.reshape(-1), kind="stable")
        self.reverse_owner = owners[order]  # x for each (x, y) sorted by y
        counts = np.bincount(neighbours.reshape(-1), minlength=n)
        self.reverse_start = np.concatenate([[0], np.cumsum(counts)])

    def forward(self, sources: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = self.neighbours.shape[1]
        return np.repeat(sources, k), self.neighbours[sources].reshape(-1)

    def both(self, sources: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pairs with ``x`` a source, and pairs whose neighbour ``y`` is a source."""
        x, y = self.forward(sources)
        starts, stops = self.reverse_start[sources], self.reverse_start[sources + 1]
        counts = stops - starts
        total = int(counts.sum())
        if total == 0:
            return x, y
        # ragged gather: for each source s, the owners x with s in KNN(x)
        offsets = np.repeat(starts - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
        owners = self.reverse_owner[np.arange(total) + offsets]
        return np.concatenate([x, owners]), np.concatenate([y, np.repeat(sources, counts)])


def neighbourhood(
    state: SearchState,
    x: np.ndarray,
    y: np.ndarray,
    sources: np.ndarray,
    empty_routes: np.ndarray,
) -> Candidates:
    """All candidates that make an edge of each pair ``(x[i], y[i])`` (tasks; pairs in one
    route are skipped), plus moving each of ``sources`` into each of ``empty_routes``.

    Index arrays of each family are built first and scored in one call per family: with
    small routes the cost is numpy's per-call overhead, not the arithmetic.
    """
    n = state.num_tasks
    # left-out tasks (route -1) are neither moved nor moved next to: ``insert_pool`` places them
    sources = sources[state.route_of[sources] >= 0]
    route_x, route_y = state.route_of[x], state.route_of[y]
    keep = (route_x >= 0) & (route_y >= 0) & (route_y != route_x)
    x, y = x[keep], y[keep]
    if len(x) == 0 and not (len(empty_routes) and len(sources)):
        return Candidates.concatenate([])
    position, size = state.position[x], state.sizes[state.route_of[x]]
    before_y = state.predecessor[y]
    firsts, lasts, anchors, reverses = [], [], [], []

    def add(first, last, anchor, reverse: bool) -> None:
        firsts.append(first)
        lasts.append(last)
        anchors.append(anchor)
        reverses.append(np.full(len(first), reverse))

    for span in range(1, MAX_SEGMENT + 1):
        # string starting at x, running forward; x lands next to y on either side of y
        ok = np.flatnonzero(position + span - 1 <= size)
        if len(ok):
            end = _walk(state, x[ok], span - 1, forward=True)
            add(x[ok], end, y[ok], False)
            add(x[ok], end, before_y[ok], True)
        if span == 1:
            continue
        # string ending at x, running backward
        ok = np.flatnonzero(position - span + 1 >= 1)
        if len(ok):
            start = _walk(state, x[ok], span - 1, forward=False)
            add(start, x[ok], y[ok], True)
            add(start, x[ok], before_y[ok], False)
    if len(empty_routes) and len(sources):
        xs = np.repeat(sources, len(empty_routes))
        add(xs, xs, np.tile(n + empty_routes, len(sources)), False)
    parts = [
        segment_candidates(
            state,
            np.concatenate(firsts),
            np.concatenate(lasts),
            np.concatenate(anchors),
            np.concatenate(reverses),
        )
    ]
    parts.append(swap_candidates(state, x, y))
    before_x = state.predecessor[x]
    # a[..x] + b[y..];  b[..y] + a[x..];  a[..x] + rev b[..y];  rev a[x..] + b[y..]
    cut_a = np.concatenate([x, before_x, x, before_x])
    cut_b = np.concatenate([before_y, y, y, before_y])
    reverse = np.repeat(np.array([False, False, True, True]), len(x))
    parts.append(tails_candidates(state, cut_a, cut_b, reverse))
    candidates = Candidates.concatenate(parts)
    if not state.geometry.symmetric:
        candidates = without_reversals(candidates)
    return candidates


def without_reversals(candidates: Candidates) -> Candidates:
    """Only the moves that keep every stretch of route in its direction of travel: with
    asymmetric costs a reversed stretch costs something else, and the gains above assume
    it does not (a reversed single task is no reversal)."""
    reversed_stretch = (candidates.flag == 1) & (
        (candidates.kind != SEGMENT) | (candidates.first != candidates.last)
    )
    if not reversed_stretch.any():
        return candidates
    return candidates.take(np.flatnonzero(~reversed_stretch))


#: Cap on (task x insertion position) pairs scored at once by ``anywhere_relocations``.
ANYWHERE_CELLS = 400_000


def anywhere_relocations(state: SearchState, sources: np.ndarray) -> Candidates:
    """Each source task's cheapest insertion into every other route, wherever it is.

    Granular lists only see routes next door; under a min-max objective the route with room
    to spare is often farther away, and a detour that relieves the longest route still pays.
    Returns one candidate per (source task, other route).
    """
    d = state.geometry.distance
    m = state.num_robots
    routed = np.flatnonzero(state.route_of >= 0)
    owner = state.route_of[routed]
    order = np.argsort(owner, kind="stable")
    nodes, owner = routed[order], owner[order]
    bounds = np.searchsorted(owner, np.arange(m + 1))
    after = state.successor[nodes]
    base = d(nodes, after)
    if len(sources) * len(nodes) > ANYWHERE_CELLS:  # keep memory and time bounded
        sources = sources[: max(1, ANYWHERE_CELLS // len(nodes))]
    rows = state.geometry.rows(sources)
    if rows is not None:  # the same costs, gathered from each source's row
        cost = rows.take(nodes, axis=1) + rows.take(after, axis=1) - base
    else:
        cost = d(nodes[None, :], sources[:, None]) + d(sources[:, None], after[None, :]) - base
    source_route = state.route_of[sources]
    allowed = state.geometry.allowed
    firsts, anchors = [], []
    for robot in range(m):
        low, high = bounds[robot], bounds[robot + 1]
        if low == high:
            continue
        best = low + np.argmin(cost[:, low:high], axis=1)
        # the cheapest position is the only one worth checking against the limits: every
        # other adds more travel for the same service time
        other = (source_route != robot) & allowed[sources, robot]
        firsts.append(sources[other])
        anchors.append(nodes[best[other]])
    if not firsts:
        return Candidates.concatenate([])
    first = np.concatenate(firsts)
    return segment_candidates(
        state, first, first, np.concatenate(anchors), np.zeros(len(first), dtype=bool)
    )


#: Cheapest positions kept per (task, route): two of a route's edges vanish with the task
#: taken out of it, so the cheapest remaining one is among the three cheapest.
_KEPT = 3


def _cheapest_edges(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row: the ``_KEPT`` smallest costs and their columns (inf and column 0 as padding
    where a row is shorter)."""
    rows, width = cost.shape
    if width <= _KEPT:
        columns = np.argsort(cost, axis=1, kind="stable")
        pad = _KEPT - width
        columns = np.pad(columns, ((0, 0), (0, pad)))
        values = np.pad(
            np.take_along_axis(cost, columns[:, :width], axis=1),
            ((0, 0), (0, pad)),
            constant_values=np.inf,
        )
        return values, columns
    columns = np.argpartition(cost, _KEPT - 1, axis=1)[:, :_KEPT]
    return np.take_along_axis(cost, columns, axis=1), columns


def _best_insertion(
    kept_cost: np.ndarray,
    kept_node: np.ndarray,
    gone_before: np.ndarray,
    gone: np.ndarray,
    in_place: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Cheapest insertion into a route with task ``gone`` taken out: the kept edges (named by
    their first node) that do not touch ``gone``, or ``gone``'s old place (after
    ``gone_before``, at cost ``in_place``). Returns (cost, node to insert after)."""
    touches = (kept_node == gone_before[:, None]) | (kept_node == gone[:, None])
    costs = np.where(touches, np.inf, kept_cost)
    pick = np.argmin(costs, axis=1)
    rows = np.arange(len(pick))
    best, node = costs[rows, pick], kept_node[rows, pick]
    own = in_place <= best
    return np.where(own, in_place, best), np.where(own, gone_before, node)


def longest_exchanges(state: SearchState, route: int, neighbours: np.ndarray) -> Candidates:
    """NCE's exchanges between ``route`` (the longest) and the others: each task ``i`` of it
    with each of its granular neighbours ``j`` on another route, ``j`` inserted where it is
    cheapest in ``route`` without ``i`` and ``i`` where it is cheapest in ``j``'s route
    without ``j`` (either may take the other's old place). One candidate per (i, j).

    Only routes of two tasks or more take part (one-task routes would leave a depot-to-depot
    leg whose cost the gains do not need). Not for windows or reassignment costs: the end
    times of an insertion anywhere are not scored here."""
    geometry = state.geometry
    n = state.num_tasks
    d = geometry.distance
    sequence = state.sequences[route]
    if len(sequence) < 2:
        return Candidates.concatenate([])
    k = neighbours.shape[1]
    i = np.repeat(sequence, k)
    j = neighbours[sequence].reshape(-1)
    other = state.route_of[j]
    keep = (other >= 0) & (other != route)
    keep &= state.sizes[np.maximum(other, 0)] >= 2
    i, j, other = i[keep], j[keep], other[keep]
    if len(i) == 0:
        return Candidates.concatenate([])
    before_i, after_i = state.predecessor[i], state.successor[i]
    before_j, after_j = state.predecessor[j], state.successor[j]

    # j into the longest route: its edges, named by their first node (the depot, then the
    # tasks in order: an edge's index is its first node's position)
    edge_from = np.concatenate([[n + route], sequence])
    edge_to = state.successor[edge_from]
    edge_cost = d(edge_from, edge_to)
    incoming, inverse = np.unique(j, return_inverse=True)
    rows = geometry.rows(incoming)
    if rows is not None:
        cost = rows.take(edge_from, axis=1) + rows.take(edge_to, axis=1) - edge_cost
    else:
        cost = (
            d(edge_from[None, :], incoming[:, None])
            + d(incoming[:, None], edge_to[None, :])
            - edge_cost
        )
    kept_cost, kept_column = _cheapest_edges(cost)
    kept_cost, kept_node = kept_cost[inverse], edge_from[kept_column[inverse]]
    into_place_a = d(before_i, j) + d(j, after_i) - d(before_i, after_i)
    _, after_a = _best_insertion(kept_cost, kept_node, before_i, i, into_place_a)

    # i into every other route: the cheapest edges of each (source task, route)
    m = state.num_robots
    routed = np.flatnonzero(state.route_of >= 0)
    owner = state.route_of[routed]
    receiving = np.zeros(m, dtype=bool)
    receiving[other] = True
    routed = routed[receiving[owner]]  # only the routes next door take part
    owner = owner[receiving[owner]]
    order = np.argsort(owner, kind="stable")
    nodes, owner = routed[order], owner[order]
    bounds = np.searchsorted(owner, np.arange(m + 1))
    following = state.successor[nodes]
    base = d(nodes, following)
    rows = geometry.rows(sequence)
    if rows is not None:
        cost = rows.take(nodes, axis=1) + rows.take(following, axis=1) - base
    else:
        cost = (
            d(nodes[None, :], sequence[:, None]) + d(sequence[:, None], following[None, :]) - base
        )
    best_cost = np.full((m, len(sequence), _KEPT), np.inf)
    best_node = np.zeros((m, len(sequence), _KEPT), dtype=np.int64)
    for robot in np.unique(other).tolist():
        low, high = bounds[robot], bounds[robot + 1]
        values, columns = _cheapest_edges(cost[:, low:high])
        best_cost[robot], best_node[robot] = values, nodes[low + columns]
    source = state.position[i] - 1  # i's row: its index in the longest route
    into_place_b = d(before_j, i) + d(i, after_j) - d(before_j, after_j)
    _, after_b = _best_insertion(
        best_cost[other, source], best_node[other, source], before_j, j, into_place_b
    )
    # what follows each chosen node once the task that leaves is out
    next_a = np.where(after_a == before_i, after_i, state.successor[after_a])
    next_b = np.where(after_b == before_j, after_j, state.successor[after_b])
    route_a = np.full(len(i), route, dtype=np.int64)

    def travel(metric: Metric) -> tuple[np.ndarray, np.ndarray]:
        dm, _, totals = metric
        cost_a = (
            totals[route_a]
            - dm(before_i, i)
            - dm(i, after_i)
            + dm(before_i, after_i)
            - dm(after_a, next_a)
            + dm(after_a, j)
            + dm(j, next_a)
        )
        cost_b = (
            totals[other]
            - dm(before_j, j)
            - dm(j, after_j)
            + dm(before_j, after_j)
            - dm(after_b, next_b)
            + dm(after_b, i)
            + dm(i, next_b)
        )
        return cost_a, cost_b

    travel_a, travel_b = travel(state.travel_metric())
    service = geometry.service
    change = service[j] - service[i]
    new_a = _durations(state, route_a, travel_a, state.service_total[route_a] + change)
    new_b = _durations(state, other, travel_b, state.service_total[other] - change)
    kind = np.full(len(i), EXCHANGE, dtype=np.int64)
    candidates = Candidates(kind, route_a, other, new_a, new_b, i, after_a, j, after_b)
    forbidden_a = forbidden_b = None
    if geometry.has_skills:
        forbidden_a = ~geometry.allowed[j, route_a]
        forbidden_b = ~geometry.allowed[i, other]
    return _feasible(state, candidates, travel, forbidden_a, forbidden_b)


def _exchanged(state: SearchState, sequence: np.ndarray, leaving: int, arriving: int, after: int):
    """``sequence`` with ``leaving`` out and ``arriving`` after node ``after`` (a node of the
    route other than ``leaving``), and the 1-based positions next to the new edges."""
    out = int(state.position[leaving])
    cut = int(state.position[after])  # 0 for the depot node
    if cut > out:
        cut -= 1
    rest = np.delete(sequence, out - 1)
    new = np.insert(rest, cut, arriving)
    closed = out - 1 + int(out - 2 >= cut)  # where the node before ``leaving`` ended up
    return new, [closed, cut, cut + 2]


def apply_move(state: SearchState, kind: int, first: int, last: int, anchor: int, flag: int):
    """New task sequences of the two routes a move changes and where they changed:
    ``(route_a, seq_a, spots_a, route_b, seq_b, spots_b)`` (spots: 1-based positions next to
    the new edges); the state itself is not modified."""
    route_a, route_b = int(state.route_of[first]), int(state.route_of[anchor])
    seq_a, seq_b = state.sequences[route_a], state.sequences[route_b]
    if kind == SEGMENT:
        i0, i1 = state.position[first] - 1, state.position[last]
        segment = seq_a[i0:i1]
        if flag:
            segment = segment[::-1]
        cut = state.position[anchor]  # 0 for a depot node
        new_a = np.concatenate([seq_a[:i0], seq_a[i1:]])
        new_b = np.concatenate([seq_b[:cut], segment, seq_b[cut:]])
        spots_a, spots_b = [i0], [cut, cut + len(segment) + 1]
    elif kind == SWAP:
        new_a, new_b = seq_a.copy(), seq_b.copy()
        new_a[state.position[first] - 1] = anchor
        new_b[state.position[anchor] - 1] = first
        spots_a, spots_b = [int(state.position[first])], [int(state.position[anchor])]
    elif kind == EXCHANGE:
        new_a, spots_a = _exchanged(state, seq_a, first, anchor, last)
        new_b, spots_b = _exchanged(state, seq_b, anchor, first, flag)
    else:
        i, j = int(state.position[first]), int(state.position[anchor])
        if flag:
            new_a = np.concatenate([seq_a[:i], seq_b[:j][::-1]])
            new_b = np.concatenate([seq_a[i:][::-1], seq_b[j:]])
            spots_a, spots_b = [i], [len(seq_a) - i]
        else:
            new_a = np.concatenate([seq_a[:i], seq_b[j:]])
            new_b = np.concatenate([seq_b[:j], seq_a[i:]])
            spots_a, spots_b = [i], [j]
    return route_a, new_a, spots_a, route_b, new_b, spots_b


def apply_candidate(state: SearchState, moves: Candidates, index: int):
    """``apply_move`` of candidate ``index`` of ``moves``: the same six values."""
    return apply_move(
        state,
        int(moves.kind[index]),
        int(moves.first[index]),
        int(moves.last[index]),
        int(moves.anchor[index]),
        int(moves.flag[index]),
    )
