"""``LocalSearchRefiner``: the time-boxed search behind ``time_limit_ms > 0``.

One run, in three phases, all against one deadline (a value of the refiner's ``clock``,
``time.perf_counter`` unless a test injects its own, that already includes the policy's and
the routing's time):

1. descent from each of the first ``max_starts`` starts (the policy's greedy allocation and its
   best samples, best first), within a quarter of the time; the best local optimum goes on;
2. iterated ruin-and-recreate + descent (an LNS with a cooling threshold acceptance); every
   new best is re-routed with the tour solver (LKH) where its task sets are new, while LKH
   has used less than ``lkh_share`` of the time;
3. a final LKH pass over the best's routes that LKH has not seen, longest first, planned so
   that it ends before the deadline (time for it is kept back during phase 2); whatever the
   safety margin leaves over goes back to ruin-and-recreate.

With ``max_iterations`` the run does exactly that many ruin-and-recreate iterations (every
start gets its full descent) and consults the clock only so as not to run past the deadline
(a descent step or an LKH call whose predicted time does not fit is skipped), so with a
generous deadline the answer is reproducible for a given seed. Without it the answer depends
on how fast the machine is at that moment.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..core.errors import InvalidParameterError
from ..core.objective import Objective
from ..core.problem import Problem
from ..core.solution import Solution
from ..routing.protocol import TourSolver
from .local_search import LocalSearch
from .pairs import PairRerouter, PairSearch, needs_pair_search
from .params import SearchParams
from .progress import REPORT_INTERVAL_S, SearchProgress, SearchWatch
from .rerouting import SAFETY, Rerouter
from .result import SearchResult, SearchStats
from .split import split_start, split_wanted
from .starts import balanced_round_seconds, balanced_sweep, sweep_applies
from .state import SETUP_SECONDS_PER_PAIR, Geometry, SearchState, solution_rank

#: From this many tasks the balanced sweep may be a start (``SearchParams.balanced_start``):
#: where the search is far from the bound; the small sets keep their starts.
BALANCED_MIN_TASKS = 500
#: Share of the time left the balanced sweep's rounds may take at most.
BALANCED_SHARE = 0.2


@dataclass(frozen=True)
class LocalSearchRefiner:
    """Inter-route local search + ruin-and-recreate under the objective of eq. 10.

    Stateless between calls: one instance serves concurrent requests, each ``refine`` builds
    its own run state and returns its statistics with the solution.
    """

    tour_solver: TourSolver
    params: SearchParams = field(default_factory=SearchParams)
    #: what ``deadline`` is read against; a test injects a clock it advances itself
    clock: Callable[[], float] = field(default=time.perf_counter, compare=False, repr=False)

    def refine(
        self,
        problem: Problem,
        starts: Sequence[Solution],
        objective: Objective,
        deadline: float,
        seed: int,
        max_iterations: int | None,
        watch: SearchWatch | None = None,
    ) -> SearchResult:
        """``watch``: gets progress reports while the run lasts and may stop it early (the
        best plan so far is the answer)."""
        if not starts:
            raise InvalidParameterError("refine needs at least one start solution")
        left = deadline - self.clock()
        # (a split of one giant tour knows no pairs)
        wanted = self.params.split_start and not needs_pair_search(problem)
        if wanted and split_wanted(problem, left, max_iterations is not None):
            starts = [*starts, split_start(problem, self.tour_solver)]
        if self.params.balanced_start and max_iterations is None:
            starts = [*starts, *self.balanced(problem, deadline)]
        ranks = [solution_rank(problem, s, objective) for s in starts]
        order = sorted(range(len(starts)), key=lambda k: ranks[k])
        best_start, best_rank = starts[order[0]], ranks[order[0]]
        start_value = best_rank[1]
        unchanged = SearchResult(
            best_start, SearchStats(start_value=start_value, final_value=start_value)
        )
        if problem.num_tasks == 0 or (problem.num_robots == 1 and not best_rank[0]):
            return unchanged  # nothing to move between routes; starts are routed already
        nodes = problem.num_tasks + problem.num_robots
        setup = SETUP_SECONDS_PER_PAIR * nodes * nodes
        if self.clock() + setup >= deadline - self.params.safety_s:
            return unchanged  # not even the neighbour lists would be ready in time
        run = _Run(
            self.params,
            self.tour_solver,
            problem,
            objective,
            deadline,
            seed,
            max_iterations,
            self.clock,
        )
        run.watch = watch
        solution = run.solve([starts[k] for k in order])
        rank = solution_rank(problem, solution, objective)
        stats = run.stats
        stats.start_value = start_value
        if rank > best_rank:  # cannot happen (the search only keeps improvements); cheap
            stats.final_value = start_value
            return SearchResult(best_start, stats)
        stats.final_value = rank[1]
        return SearchResult(solution, stats)

    def balanced(self, problem: Problem, deadline: float) -> list[Solution]:
        """The balanced sweep as one more start, from ``BALANCED_MIN_TASKS`` tasks where the
        sweep applies and its first round is predicted to fit in ``BALANCED_SHARE`` of the
        time left (later rounds are planned from the first's time); [] otherwise."""
        if problem.num_tasks < BALANCED_MIN_TASKS or not sweep_applies(problem):
            return []
        now = self.clock()
        until = now + BALANCED_SHARE * (deadline - now)
        if now + balanced_round_seconds(problem) > until:
            return []
        found = balanced_sweep(problem, self.tour_solver, until, clock=self.clock)
        return [] if found is None else [found]


class _Run:
    def __init__(
        self,
        options: SearchParams,
        tour_solver: TourSolver,
        problem: Problem,
        objective: Objective,
        deadline: float,
        seed: int,
        max_iterations: int | None,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.options = options
        self.problem = problem
        self.objective = objective
        self.clock = clock
        self.began = clock()
        self.stop = deadline - options.safety_s
        self.max_iterations = max_iterations
        self.rng = np.random.default_rng(seed)
        self.geometry = Geometry(problem)
        # pickups and deliveries, or loads: the moves on whole units that keep them
        search = PairSearch if needs_pair_search(problem) else LocalSearch
        self.local_search = search(
            self.geometry, self.geometry.task_neighbours(options.neighbours), self.rng
        )
        self.rerouter = (
            PairRerouter(problem, tour_solver, objective)
            if isinstance(self.local_search, PairSearch)
            else Rerouter(problem, tour_solver)
        )
        self.local_search.clock = self.rerouter.clock = clock
        self.stats = SearchStats()
        self.local_search.lexicographic = options.lexicographic
        # the exchanges score plain routes only: pickups, deliveries and loads keep their own
        self.local_search.exchanges = options.longest_exchanges and not isinstance(
            self.local_search, PairSearch
        )
        self.watch: SearchWatch | None = None
        self._reported_at = -float("inf")

    def watched_stop(self, best: SearchState, improved: bool = False) -> bool:
        """Report to the watch (on a new best, else at most every ``REPORT_INTERVAL_S``) and
        whether it asks to stop; a stop ends every phase at once (``stop`` becomes now)."""
        watch = self.watch
        if watch is None:
            return False
        now = self.now()
        if improved or now - self._reported_at >= REPORT_INTERVAL_S:
            self._reported_at = now
            watch.report(
                SearchProgress(
                    elapsed_s=now - self.began,
                    best_objective=best.value(),
                    best_makespan=float(best.durations.max(initial=0.0)),
                    improvements=self.stats.improvements,
                    iterations=self.stats.iterations,
                )
            )
        if watch.stop_requested():
            self.stop = min(self.stop, now)
            return True
        return False

    # -- time ------------------------------------------------------------------------------

    def now(self) -> float:
        return self.clock()

    def final_reserve(self, best: SearchState) -> float:
        """Time to keep for the final LKH pass over the best's routes LKH has not seen: the
        longest-first prefix of them that fits in ``final_share`` of the time (the pass
        plans the same way, so time kept for a route it would skip is not wasted)."""
        cap = self.options.final_share * (self.stop - self.began)
        need = 0.0
        for robot in np.argsort(-best.durations, kind="stable").tolist():
            sequence = best.sequences[robot]
            if self.rerouter.known(robot, sequence):
                continue
            cost = SAFETY * self.rerouter.predict(sequence)
            if need + cost > cap:
                break
            need += cost
        return need

    # -- phases ----------------------------------------------------------------------------

    def solve(self, starts: list[Solution]) -> Solution:
        options = self.options
        search = self.local_search
        phase_one_end = self.began + options.start_share * (self.stop - self.began)
        states: list[SearchState] = []
        for start in starts[: options.max_starts]:
            state = self.new_state(start)
            # the starts are LKH-routed already: remember their tours
            for robot, seq in enumerate(state.sequences):
                self.rerouter.cache.setdefault(self.rerouter.key(robot, seq), seq)
            limit = self.stop if not states else min(self.stop, phase_one_end)
            if self.max_iterations is not None:
                limit = self.stop
            search.descend(state, None, limit)
            states.append(state)
            if self.max_iterations is None and self.now() >= phase_one_end:
                break
        best = min(states, key=SearchState.key)
        self.watched_stop(best, improved=True)
        best = self.lkh_improve(best, self.stop)
        current = best.copy()
        best, current = self.iterate(best, current, tail=False)
        best = self.finish(best)
        if self.max_iterations is None and self.now() < self.stop:
            # the final LKH pass was planned with a safety margin: spend what it left over
            best, current = self.iterate(best, best.copy(), tail=True)
        self.stats.lkh_calls = self.rerouter.calls
        self.stats.lkh_seconds = self.rerouter.seconds
        self.stats.routing_failures = getattr(self.rerouter, "failures", 0)
        self.stats.seconds = self.now() - self.began
        return best.to_solution()

    def new_state(self, start: Solution) -> SearchState:
        search = self.local_search
        if isinstance(search, PairSearch):  # every route made valid for pairs and loads
            return search.new_state(self.objective, start)
        return SearchState(self.geometry, self.objective, start)

    def lkh_improve(self, state: SearchState, stop: float) -> SearchState:
        """Re-route the state's unseen routes with LKH (longest first); descend if shorter."""
        robots = np.argsort(-state.durations, kind="stable").tolist()
        robots = [r for r in robots if not self.rerouter.known(r, state.sequences[r])]
        if not robots:
            return state
        improved = state.copy()
        changed = self.rerouter.reroute(improved, robots, stop)
        if not changed:
            return state
        dirty = np.zeros(state.num_robots, dtype=bool)
        dirty[changed] = True
        self.local_search.descend(improved, dirty, stop)
        return improved if improved.key() < state.key() else state

    def iterate(self, best: SearchState, current: SearchState, tail: bool):
        """Ruin-and-recreate + descent from ``current``; ``tail``: the time after the final
        LKH pass (no LKH, no reserve)."""
        options, search, rng = self.options, self.local_search, self.rng
        n = self.problem.num_tasks
        high = max(options.min_removed, min(options.max_removed, int(options.removed_fraction * n)))
        low = min(options.min_removed, n)
        high = min(high, n)
        reserve = 0.0 if tail else self.final_reserve(best)
        span = max(self.stop - self.began, 1e-9)
        iteration = self.stats.iterations
        while True:
            self.stats.iterations = iteration
            if self.watched_stop(best):
                break
            if self.max_iterations is not None:
                if iteration >= self.max_iterations or self.now() >= self.stop:
                    break
                progress = iteration / max(self.max_iterations, 1)
            else:
                now = self.now()
                if now >= self.stop - reserve:
                    break
                progress = (now - self.began) / span
            iteration += 1
            candidate = current.copy()
            removed, touched = search.ruin(
                candidate, int(rng.integers(low, high + 1)), options.max_string
            )
            spots = search.recreate(
                candidate, search.order_for_insertion(candidate, removed), touched, options.blink
            )
            search.polish_touched(candidate, touched, spots, self.stop)
            search.descend(candidate, touched, self.stop)
            if candidate.key() < best.key():
                self.stats.improvements += 1
                best = candidate
                if not tail and self.lkh_allowed():
                    best = self.lkh_improve(best, self.stop - reserve)
                    candidate = best
                self.watched_stop(best, improved=True)
                if not tail:
                    reserve = self.final_reserve(best)
            temperature = options.start_temperature * (1.0 - progress) * current.value()
            left_out, before = candidate.left_out(), current.left_out()
            if left_out < before or (
                left_out == before
                and candidate.value() < current.value() + temperature * rng.random()
            ):
                current = candidate
        self.stats.iterations = iteration
        return best, current

    def lkh_allowed(self) -> bool:
        if self.max_iterations is not None:
            return True
        spent = self.now() - self.began
        return self.rerouter.seconds <= self.options.lkh_share * spent

    def finish(self, best: SearchState) -> SearchState:
        best = self.lkh_improve(best, self.stop)
        if self.now() < self.stop:
            polished = best.copy()
            self.local_search.descend(polished, None, self.stop)
            if polished.key() < best.key():
                best = polished
        return best
