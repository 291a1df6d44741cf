"""The search engine: descent with inter-route moves, and ruin-and-recreate to leave optima.

``descend`` alternates two steps until neither finds an improving move:

* *focus*: the moves out of the longest route, the only ones that can lower the makespan:
  the granular neighbourhood of its tasks (see ``moves``) plus each task's cheapest insertion
  into every other route, wherever it is (the route with room to spare is often not next
  door). The best one is applied. Where none improves, optionally (``exchanges``) NCE's
  exchanges of its tasks with their nearest tasks on other routes.
* *dirty routes*: the granular moves touching routes changed since they were last checked
  (about ``DIRTY_TASKS`` tasks per step), for the mean part of the objective and to make
  room; the improving ones are applied on disjoint route pairs, best first, each re-checked
  against the durations of the moment.

Improving means a lower objective, or an equal one with a shorter longer-of-the-two routes
(the lexicographic order on sorted durations, for the plateaus of a pure makespan objective).
The two routes a move changed are polished with 2-opt / or-opt (around the change only, on
long routes). Steps are planned against the deadline from the time recent steps took.

``ruin`` removes a cluster of tasks around a seed task (half the time one on the longest
route), either as strings cut from the routes that pass by (as in SISR, Christiaens and
Vanden Berghe 2020) or as the seed's nearest tasks; ``recreate`` puts them back one by one
(random, far-first or near-first order) where the objective grows least, sometimes skipping
a position ("blinks") so that repeated ruins do not rebuild the same routes.

With limits or skills, a task that fits nowhere stays out (the state's pool of unassigned
tasks). Every descent first tries to insert the pool, highest priority first, at the
feasible position where the objective grows least (any insertion beats any objective gain:
``SearchState.key``), and recreate offers the pool again after every ruin, so a ruin that
frees room lets a left-out task in, and a low-priority task may make way for a higher one.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from .moves import (
    Candidates,
    NeighbourPairs,
    anywhere_relocations,
    apply_candidate,
    longest_exchanges,
    neighbourhood,
)
from .state import Geometry, SearchState
from .tour import improve_route

#: Improving moves applied per neighbourhood evaluation at most (on disjoint route pairs).
MOVES_PER_PASS = 64
#: Tasks whose moves one descent pass scores at most (whole routes, at least one route).
DIRTY_TASKS = 600


class LocalSearch:
    def __init__(self, geometry: Geometry, neighbours: np.ndarray, rng: np.random.Generator):
        self.geometry = geometry
        self.neighbours = neighbours
        self.pairs = NeighbourPairs(neighbours)
        self.rng = rng
        self.moves_applied = 0
        self.spots: list[np.ndarray] = []
        # seconds per source task of recent descent steps, to plan them against deadlines
        self.step_rate = {"focus": 0.0, "dirty": 0.0}
        self.lexicographic = False
        #: NCE's exchanges between the longest route and the others in the focus step
        #: (``SearchParams.longest_exchanges``; never with windows or reassignment costs)
        self.exchanges = False
        #: what the deadlines are read against (``time.perf_counter``; a test injects its own)
        self.clock: Callable[[], float] = time.perf_counter

    # -- helpers ---------------------------------------------------------------------------

    def _tolerance(self, state: SearchState) -> float:
        return 1e-10 * (1.0 + float(state.durations.max(initial=0.0)))

    def empty_routes(self, state: SearchState) -> np.ndarray:
        """One empty route per group of interchangeable robots (same start, end, speed,
        limits and skills)."""
        empty = np.flatnonzero(state.sizes == 0)
        if len(empty) <= 1:
            return empty
        _, first = np.unique(self.geometry.robot_group[empty], return_index=True)
        return empty[np.sort(first)]

    def polish(
        self, state: SearchState, robot: int, sequence: np.ndarray, deadline: float, focus=None
    ) -> None:
        """Set robot's route to ``sequence`` after 2-opt / or-opt (around ``focus`` only, for
        long routes, when given)."""
        improved = improve_route(self.geometry, state.num_tasks + robot, sequence, deadline, focus)
        # with distances kept apart, a faster tour may be a longer one: keep it only if it fits
        state.set_route(robot, improved if state.route_fits(robot, improved) else sequence)

    # -- descent ---------------------------------------------------------------------------

    def improving(self, state: SearchState, moves: Candidates) -> np.ndarray:
        """Mask of the candidates that improve the state (objective, then lexicographic)."""
        values = state.pair_values(
            moves.route_a, moves.route_b, moves.new_a, moves.new_b, moves.moved
        )
        current = state.value()
        tol = self._tolerance(state)
        old_pair = np.maximum(state.durations[moves.route_a], state.durations[moves.route_b])
        new_pair = np.maximum(moves.new_a, moves.new_b)
        if self.lexicographic:
            old_low = np.minimum(state.durations[moves.route_a], state.durations[moves.route_b])
            new_low = np.minimum(moves.new_a, moves.new_b)
            return (new_pair < old_pair - tol) | (
                (new_pair <= old_pair + tol) & (new_low < old_low - tol)
            )
        return (values < current - tol) | ((values <= current + tol) & (new_pair < old_pair - tol))

    def descend(
        self,
        state: SearchState,
        dirty: np.ndarray | None,
        deadline: float,
        max_passes: int = 1_000_000,
    ) -> None:
        """Apply improving moves until none is left (or the deadline).

        Each pass first tries the moves out of the longest route (the only ones that can
        lower the makespan; cheap to score) and applies the best. When there is none, it
        scores the moves touching the ``dirty`` routes (changed since they were last
        checked; None: all) and applies the improving ones on disjoint route pairs, best
        first, each re-checked against the durations of the moment.
        """
        n, m = state.num_tasks, state.num_robots
        if n == 0:
            return
        dirty = np.ones(m, dtype=bool) if dirty is None else dirty.copy()
        self.insert_pool(state, dirty, deadline)
        if m == 1:
            return
        for _ in range(max_passes):
            if self.clock() > deadline:
                return
            if not self._descent_pass(state, dirty, deadline):
                # a local optimum: the moves may have made room for a left-out task
                if not self.insert_pool(state, dirty, deadline):
                    return

    def insert_pool(self, state: SearchState, dirty: np.ndarray, deadline: float) -> bool:
        """Insert left-out tasks (highest priority first) where they fit; True if any did."""
        if not self.geometry.constrained:
            return False
        pool = state.pool()
        if len(pool) == 0:
            return False
        inserted = False
        for task in pool.tolist():
            if self.clock() > deadline:
                break
            robot = self.insert_cheapest(state, task, blink=0.0)
            if robot >= 0:
                dirty[robot] = True
                inserted = True
        return inserted

    def insertion_costs(self, state: SearchState, task: int):
        """Every position ``task`` could be inserted at: (nodes it would follow, their robots,
        the objective after each insertion; inf where a limit or a skill forbids it)."""
        geometry = self.geometry
        nodes = np.flatnonzero(state.route_of >= 0)  # routed tasks and every depot
        after = state.successor[nodes]

        # added travel d(v, task) + d(task, next) - d(v, next) with fewer lookups (bit for
        # bit: the edges are the ones set_route summed, and a mirrored cost is the same
        # number), which on maps too large for a full matrix (hypot per lookup) is most of an
        # insertion's time
        into = geometry.distance(nodes, task)
        if geometry.symmetric:  # costs between tasks mirror
            every = np.empty(len(state.route_of))
            every[nodes] = into
            out = every[after]  # every successor is itself a routed task or a depot
            if geometry.free_ends:  # into a depot node is into its end: looked up apart
                ends = np.flatnonzero(after >= state.num_tasks)
                out[ends] = geometry.distance(task, after[ends])
        else:
            out = geometry.distance(task, after)
        added = into + out - state.edge_out[nodes]
        robots = state.route_of[nodes]
        if geometry.timed:  # the exact end time after the insertion (inf: a window broken)
            follower = np.where(after >= state.num_tasks, -1, after)
            middle = np.full((len(nodes), 1), task, dtype=np.int64)
            new_duration = state.timed_ends(robots, nodes, middle, follower)
        elif geometry.trivial:
            new_duration = state.durations[robots] + added
        else:
            new_duration = (
                state.durations[robots]
                + added * geometry.inverse_speed[robots]
                + geometry.service[task]
            )
        moved_change = None
        if geometry.has_reassignment:
            before = geometry.previous[task]
            moved_change = ((before >= 0) & (robots != before)).astype(np.int64)
        values = state.values_after(robots, new_duration, moved_change)
        if geometry.constrained:
            lengths = state.route_lengths()[robots] + added
            if geometry.lengths_apart:  # the distances matrix, looked up in full
                d = geometry.length
                lengths = state.length_total[robots] + (
                    d(nodes, task) + d(task, after) - d(nodes, after)
                )
            ok = geometry.allowed[task, robots] & geometry.fits(robots, lengths, new_duration)
            values = np.where(ok, values, np.inf)
        return nodes, robots, values

    def insert_cheapest(self, state: SearchState, task: int, blink: float) -> int:
        """Insert ``task`` where the objective grows least (skipping each position with
        probability ``blink``); returns its robot, or -1 when it fits nowhere (left out)."""
        nodes, robots, values = self.insertion_costs(state, task)
        if blink > 0 and len(values) > 1:
            skip = self.rng.random(len(values)) < blink
            blinked = np.where(skip, np.inf, values)
            if np.isfinite(blinked).any():
                values = blinked
        best = int(np.argmin(values)) if len(values) else -1
        if best < 0 or not np.isfinite(values[best]):
            state.unroute(np.array([task]))
            return -1
        node, robot = int(nodes[best]), int(robots[best])
        sequence = state.sequences[robot]
        cut = int(state.position[node])
        state.set_route(robot, np.concatenate([sequence[:cut], [task], sequence[cut:]]))
        return robot

    def _exchanging(self) -> bool:
        return self.exchanges and not (self.geometry.timed or self.geometry.has_reassignment)

    def _fits(self, kind: str, sources: int, deadline: float) -> bool:
        """Will scoring (and applying) the moves of ``sources`` tasks end by the deadline?
        A step is not interrupted, so it is planned from the seconds per source task that
        steps of this kind took lately (the larger of a decaying memory and the last)."""
        return self.clock() + 1.5 * self.step_rate[kind] * sources <= deadline

    def _learn_step(self, kind: str, sources: int, began: float) -> None:
        observed = (self.clock() - began) / max(sources, 1)
        self.step_rate[kind] = max(0.9 * self.step_rate[kind], observed)

    def _descent_pass(self, state: SearchState, dirty: np.ndarray, deadline: float) -> bool:
        """One pass of ``descend``; False when the state is a local optimum (or the next
        step would not end before the deadline)."""
        n, m = state.num_tasks, state.num_robots
        longest = int(np.argmax(state.durations))
        sources = state.sequences[longest]
        if not self._fits("focus", len(sources), deadline):
            return False
        began = self.clock()
        x, y = self.pairs.forward(sources)
        moves = neighbourhood(state, x, y, sources, self.empty_routes(state))
        moves = Candidates.concatenate([moves, anywhere_relocations(state, sources)])
        good = np.flatnonzero(self.improving(state, moves)) if len(moves) else np.zeros(0, np.int64)
        if not len(good) and self._exchanging():
            # only where no relocation, string, swap or 2-opt* helps: scoring them costs
            # about as much as the rest of the step, and most steps end on a cheaper move
            moves = longest_exchanges(state, longest, self.neighbours)
            good = np.flatnonzero(self.improving(state, moves)) if len(moves) else good
        if len(good):
            moves = moves.take(good)
            values = state.pair_values(
                moves.route_a, moves.route_b, moves.new_a, moves.new_b, moves.moved
            )
            index = int(np.argmin(values))
            self.apply(state, moves, index, deadline)
            dirty[moves.route_a[index]] = dirty[moves.route_b[index]] = True
            self._learn_step("focus", len(sources), began)
            return True
        self._learn_step("focus", len(sources), began)
        dirty[longest] = False
        if not dirty.any():
            return False
        # the dirty routes in turn, about DIRTY_TASKS tasks per pass, so that one pass stays
        # short on huge instances (and the deadline can be planned pass by pass)
        robots = np.flatnonzero(dirty)
        sizes = np.cumsum(state.sizes[robots])
        robots = robots[: max(1, int(np.searchsorted(sizes, DIRTY_TASKS)))]
        checked = np.zeros(m, dtype=bool)
        checked[robots] = True
        task_routes = state.route_of[:n]
        sources = np.flatnonzero((task_routes >= 0) & checked[np.maximum(task_routes, 0)])
        if not self._fits("dirty", len(sources), deadline):
            return False
        began = self.clock()
        x, y = self.pairs.both(sources)
        moves = neighbourhood(state, x, y, sources, self.empty_routes(state))
        good = np.flatnonzero(self.improving(state, moves)) if len(moves) else np.zeros(0, np.int64)
        dirty[robots] = False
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
            if applied and not self.improving(state, moves.take([index]))[0]:
                continue
            self.apply(state, moves, index, deadline)
            touched[a] = touched[b] = True
            dirty[a] = dirty[b] = True
            applied += 1
            if applied >= MOVES_PER_PASS or self.clock() > deadline:
                break
        self._learn_step("dirty", len(sources), began)
        return True

    def apply(self, state: SearchState, moves: Candidates, index: int, deadline: float) -> None:
        route_a, seq_a, spots_a, route_b, seq_b, spots_b = apply_candidate(state, moves, index)
        self.polish(state, route_a, seq_a, deadline, spots_a)
        self.polish(state, route_b, seq_b, deadline, spots_b)
        self.moves_applied += 1

    # -- ruin and recreate -------------------------------------------------------------------

    def ruin(
        self, state: SearchState, count: int, max_string: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Remove about ``count`` tasks near a seed; returns (removed tasks, touched mask)."""
        n, m = state.num_tasks, state.num_robots
        rng = self.rng
        longest = int(np.argmax(state.durations))
        if rng.random() < 0.5 and state.sizes[longest] > 0:
            seed = int(rng.choice(state.sequences[longest]))
        else:
            seed = int(rng.integers(n))
        distance = self.geometry.distance(np.full(n, seed), np.arange(n))
        reach = min(n, max(4 * count, 32))
        nearest = np.argpartition(distance, reach - 1)[:reach] if reach < n else np.arange(n)
        nearest = nearest[np.argsort(distance[nearest], kind="stable")]
        touched = np.zeros(m, dtype=bool)
        removed: list[np.ndarray] = []
        self.spots = []
        total = 0
        if rng.random() < 0.5:
            # strings: one per route that passes near the seed
            for task in nearest.tolist():
                if total >= count:
                    break
                robot = int(state.route_of[task])
                if robot < 0 or touched[robot]:
                    continue
                sequence = state.sequences[robot]
                size = len(sequence)
                length = int(rng.integers(1, min(max_string, size, count - total) + 1))
                where = int(state.position[task]) - 1
                low, high = max(0, where - length + 1), min(where, size - length)
                start = int(rng.integers(low, high + 1))
                removed.append(sequence[start : start + length])
                self.spots.append(sequence[max(start - 1, 0) : start + length + 1])
                state.set_route(
                    robot, np.concatenate([sequence[:start], sequence[start + length :]])
                )
                touched[robot] = True
                total += length
        else:
            chosen = nearest[:count]
            chosen = chosen[state.route_of[chosen] >= 0]
            removed.append(chosen)
            self.spots.append(state.predecessor[chosen])
            self.spots.append(state.successor[chosen])
            robots = np.unique(state.route_of[chosen])
            keep = np.ones(n + m, dtype=bool)
            keep[chosen] = False
            for robot in robots.tolist():
                sequence = state.sequences[robot]
                state.set_route(robot, sequence[keep[sequence]])
                touched[robot] = True
        tasks = np.concatenate(removed) if removed else np.zeros(0, dtype=np.int64)
        state.unroute(tasks)
        return tasks, touched

    def polish_touched(
        self, state: SearchState, touched: np.ndarray, spots: np.ndarray, deadline: float
    ) -> None:
        """2-opt / or-opt of the touched routes; long ones only around ``spots`` (tasks next
        to which something was removed or inserted)."""
        n = state.num_tasks
        spots = spots[(spots < n)]
        spots = spots[state.route_of[spots] >= 0]
        owner = state.route_of[spots]
        for robot in np.flatnonzero(touched).tolist():
            focus = state.position[spots[owner == robot]]
            self.polish(
                state, robot, state.sequences[robot], deadline, focus if len(focus) else None
            )

    def recreate(
        self, state: SearchState, tasks: np.ndarray, touched: np.ndarray, blink: float
    ) -> np.ndarray:
        """Insert ``tasks`` one by one where the objective grows least (those that fit nowhere
        stay out); returns the tasks next to which something changed (for
        ``polish_touched``)."""
        for task in tasks.tolist():
            robot = self.insert_cheapest(state, task, blink)
            if robot >= 0:
                touched[robot] = True
        return np.concatenate(self.spots + [tasks]) if self.spots else tasks

    def order_for_insertion(self, state: SearchState, tasks: np.ndarray) -> np.ndarray:
        """Random, farthest-from-depot first, or nearest first (SISR's sort orders); with
        left-out tasks, they join the removed ones and higher priorities go first."""
        if self.geometry.constrained:
            pool = state.pool()
            tasks = np.concatenate([tasks, pool[~np.isin(pool, tasks)]])
        choice = self.rng.random()
        if choice < 0.4:
            tasks = self.rng.permutation(tasks)
        else:
            depots = state.num_tasks + np.arange(state.num_robots)
            # distance to the nearest depot (the one that could serve it most cheaply)
            far = self.geometry.distance(depots[None, :], tasks[:, None]).min(axis=1)
            order = np.argsort(-far if choice < 0.8 else far, kind="stable")
            tasks = tasks[order]
        if self.geometry.constrained and self.geometry.num_levels > 1:
            tasks = tasks[np.argsort(self.geometry.priority_rank[tasks], kind="stable")]
        return tasks
