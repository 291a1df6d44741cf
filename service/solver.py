"""The one composition root: problem in, result out, with per-stage computing times.

allocate (gnPN policy or a non-learned allocator)
  -> route (one TSP per robot, or a path from start to end)
  -> repair (with limits or skills: the proposal made feasible, ``search.repair``)
  -> refine (optional, time-boxed search when ``time_limit_ms > 0``)
  -> validate (every task at most once, no rule broken) and explain what was left out

With shipments or binding capacities (``constraints.loaded``) every allocator allocates each
shipment as one unit (a policy that reads loads, ``reads_loads_of``: on the nodes as they are,
a shipment's two on one robot), each proposal is routed with precedence and made feasible by
pair-aware cheapest insertion, and the construction competes (``heuristics.shipments``).

With committed tasks the whole pipeline runs on the problem without them
(``core.commitments``: each robot starts after its committed chain) and the chains are put
back in front; ``previous_routes`` (the plan being executed) is repaired into one more
candidate of the fast path and a start of the search.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from .core.commitments import Reduced, keep_on_board, reduce
from .core.errors import InfeasibleError, InvalidParameterError, InvalidSolutionError
from .core.feasibility import Unassigned, unassigned_reasons, violations
from .core.objective import DEFAULT_MAKESPAN_WEIGHT, Objective, makespan, mean_length
from .core.problem import Problem
from .core.solution import Solution
from .heuristics import shipments
from .routing.protocol import TourSolver, route_assignment
from .search.parallel import CoreBudget
from .search.progress import SearchWatch
from .search.repair import construct, repair
from .search.result import SearchResult, SearchStats
from .search.starts import TimedRouting
from .search.state import Geometry, solution_rank

#: A time-limited solve also routes the companion's allocation as a start for the search when
#: the time left is more than this many times what routing one proposal took (always with
#: ``max_iterations``, where the answer must not depend on timing).
COMPANION_START_FACTOR = 20.0
#: From this many units (plain tasks and shipments) an untimed shipment problem on
#: coordinates is answered on the fast path by the insertion alone: the allocators' plans
#: never beat it there (``benchmarks/tools/shipment_candidates.py``; docs/architecture.md).
INSERTION_ONLY_UNITS = 50


class Allocator(Protocol):
    """Proposes allocations: ``assignment[i]`` = robot of task ``i``.

    ``propose(problem, samples, seed)`` returns the deterministic (greedy) allocation first,
    followed by up to ``samples`` sampled ones.
    """

    @property
    def name(self) -> str: ...

    def propose(self, problem: Problem, samples: int, seed: int) -> list[np.ndarray]: ...


@dataclass(frozen=True)
class HeuristicAllocator:
    """Wraps a non-learned allocation function; it has no samples to offer."""

    name: str
    function: Callable[[Problem], np.ndarray]

    def propose(self, problem: Problem, samples: int, seed: int) -> list[np.ndarray]:
        return [self.function(problem)]


class Refiner(Protocol):
    """Improves solutions under the objective until ``deadline`` (a ``time.perf_counter``);
    returns the best solution with the run's statistics."""

    def refine(
        self,
        problem: Problem,
        starts: Sequence[Solution],
        objective: Objective,
        deadline: float,
        seed: int,
        max_iterations: int | None,
        watch: SearchWatch | None = None,
    ) -> SearchResult: ...


@dataclass(frozen=True)
class SolveOptions:
    time_limit_ms: int = 0  # 0: fast path (allocation + routing only)
    seed: int = 0
    makespan_weight: float = DEFAULT_MAKESPAN_WEIGHT
    samples: int = 0  # best-of-K sampled allocations on top of the greedy one
    max_iterations: int | None = None  # for reproducible refinement regardless of load
    #: False: a problem whose tasks cannot all be served raises ``InfeasibleError``.
    allow_unassigned: bool = True
    #: gets the search's progress and may stop it early (long-running jobs); never compared
    watch: SearchWatch | None = field(default=None, compare=False)
    #: per robot, the task indices already given to it, in order (they stay first)
    committed: tuple[tuple[int, ...], ...] = ()
    #: per robot, the plan the fleet is executing (task indices in order); () for none
    previous_routes: tuple[tuple[int, ...], ...] = ()

    def __post_init__(self) -> None:
        if self.time_limit_ms < 0:
            raise InvalidParameterError("time_limit_ms must be >= 0")
        if self.samples < 0:
            raise InvalidParameterError("samples must be >= 0")
        if self.max_iterations is not None and self.max_iterations < 0:
            raise InvalidParameterError("max_iterations must be >= 0")
        Objective(self.makespan_weight)  # validates the weight


@dataclass(frozen=True)
class SolveResult:
    solution: Solution
    lengths: np.ndarray  # travel per route, start to end
    objective: float  # eq. 10 on the durations
    allocator: str
    timings_ms: dict[str, float] = field(default_factory=dict)
    search_stats: SearchStats | None = None  # None on the fast path
    #: Which allocator's proposal the answer grew from (``allocator``, the companion,
    #: or ``insertion``: the constraint-aware construction).
    allocated_by: str = ""
    #: travel / speed + service per route (equal to ``lengths`` for the paper's problem)
    durations: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: per route, the time each task is reached (0: the route's start)
    arrival_times: tuple[np.ndarray, ...] = ()
    #: the tasks no route serves, each with its reason
    unassigned: tuple[Unassigned, ...] = ()
    #: per route: when it leaves its start and reaches its end, each task's service start
    #: and the time it waits in all (start 0, end = duration, no wait without windows/shifts)
    start_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    end_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    service_starts: tuple[np.ndarray, ...] = ()
    waiting: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: tasks that end on another robot than in ``previous_routes``
    reassigned: int = 0
    #: per route with load dimensions, ``(len(route) + 1, D)``: on board at its start and
    #: after each stop (``Solution.loads``); () for a problem without loads
    loads: tuple[np.ndarray, ...] = ()

    @property
    def makespan(self) -> float:
        """The latest route end (the longest duration without windows or shifts)."""
        return makespan(self.end_times if len(self.end_times) else self.durations)

    @property
    def total_length(self) -> float:
        return float(self.lengths.sum())

    @property
    def mean_length(self) -> float:
        return mean_length(self.lengths)


def _serves_all(problem: Problem, candidates: Sequence[Solution]) -> bool:
    """Some repaired proposal serves every task (inside its windows and shifts: the repair
    keeps them). With windows or shifts the window-aware construction is then skipped: it
    fills routes greedily in closing-time order and, measured on every window family
    (``benchmarks/tools/windows_fast_path.py``), never ranked above a repaired proposal that
    served every task, while it costs as much as both repairs together."""
    n = problem.num_tasks
    return any(len(candidate.unassigned(n)) == 0 for candidate in candidates)


def _insertion_only(problem: Problem, options: SolveOptions) -> bool:
    """The fast path of an untimed shipment problem on coordinates with at least
    ``INSERTION_ONLY_UNITS`` units: only the cheapest pair insertion from empty routes runs.
    Measured on every shipment family from 50 units on (uniform and clustered pairs,
    capacities 1, 2, 3 and unlimited, 50 to 200 shipments), no allocator's plan (the policy's,
    sweep's) ranked above it, while the policy's inference and the plans cost about half of
    the fast path; with windows, or on fewer units, the allocators' plans do win, so they run.
    Sampling (``samples``), a search, or routes to re-plan keep every candidate."""
    rules = problem.constraints
    if options.time_limit_ms > 0 or options.samples > 0 or any(options.previous_routes):
        return False
    if not rules.has_pairs or rules.timed or problem.costs is not None or problem.free_ends:
        return False
    units = int(np.count_nonzero(rules.role != 2))
    return units >= INSERTION_ONLY_UNITS


def reads_loads_of(allocator: Allocator) -> bool:
    """The allocator reads capacities, amounts and the pickup-delivery pairing (a policy
    with load inputs, ``policy.GnpnPolicy.reads_loads``): it is then given a shipment or
    capacity problem as it is, not as unit points, and its greedy proposal also competes
    where the insertion would answer alone. The non-learned allocators do not."""
    return bool(getattr(allocator, "reads_loads", False))


def outside_training(problem: Problem) -> bool:
    """The policy was trained on coordinates, closed tours and the paper's plain robots."""
    return problem.costs is not None or problem.free_ends or not problem.constraints.trivial


@dataclass
class Solver:
    """``companion``: on a problem outside what the policy was trained on (a travel-cost
    matrix, robots that end elsewhere than they start or have open tours, speeds, service
    times, limits or skills), this (non-learned) allocation is routed too and competes with
    the allocator's proposals. The policy reads coordinates and was trained on open maps of
    closed tours; on aisle graphs its allocations were measured 30-40 % longer than nearest
    depot's (``benchmarks/results/matrix``), and a fast path that returns such a plan when a
    better one costs one more routing would fail its user."""

    allocator: Allocator
    tour_solver: TourSolver
    refiner: Refiner | None = None
    companion: Allocator | None = None
    #: every solve holds one core while it runs; a time-limited search may borrow idle ones
    cores: CoreBudget | None = None
    #: with fleet rules, the constraint-aware insertion construction competes with the
    #: proposals; False: the allocator's proposals alone (repaired), to measure what it is worth
    construction: bool = True
    #: what a time limit is read against (``time.perf_counter``; a test injects its own, and
    #: gives the refiner the same)
    clock: Callable[[], float] = field(default=time.perf_counter, compare=False, repr=False)

    def solve(self, problem: Problem, options: SolveOptions | None = None) -> SolveResult:
        if self.cores is None:
            return self._solve(problem, options or SolveOptions())
        with self.cores.solving():
            return self._solve(problem, options or SolveOptions())

    def start(self) -> None:
        """Start the helper search processes, if any, so that the first request does not wait
        for them to import numpy and LKH."""
        workers = getattr(self.refiner, "workers", None)
        if workers is not None:
            workers.start()

    def close(self) -> None:
        """Stop the helper search processes, if any (the tour solver is closed apart)."""
        workers = getattr(self.refiner, "workers", None)
        if workers is not None:
            workers.close()

    def _solve(self, problem: Problem, options: SolveOptions) -> SolveResult:
        if any(options.committed):
            # a delivery pinned by a committed pickup that the plan cannot serve stays on
            # board (``keep_on_board``) and the rest is planned again around it
            current, given_up = problem, dict[int, Unassigned]()
            while True:
                reduced = reduce(current, options.committed, left_out=list(given_up))
                previous = tuple(tuple(reduced.to_reduced(r)) for r in options.previous_routes)
                # the inner solve reports every left-out task; the refusal names original ids
                inner = self._solve(
                    reduced.problem,
                    replace(options, committed=(), previous_routes=previous, allow_unassigned=True),
                )
                undone = [
                    Unassigned(int(reduced.kept[u.task]), u.code, u.detail)
                    for u in inner.unassigned
                    if int(reduced.kept[u.task]) in reduced.pinned
                ]
                if not undone:
                    break
                given_up.update((u.task, u) for u in undone)
                current = keep_on_board(problem, list(given_up))
            return self._expanded(current, reduced, inner, options, tuple(given_up.values()))
        return self._solve_plain(problem, options)

    def _expanded(
        self,
        problem: Problem,
        reduced: Reduced,
        inner: SolveResult,
        options: SolveOptions,
        given_up: tuple[Unassigned, ...] = (),
    ) -> SolveResult:
        """The reduced problem's result on the original problem: chains put back in front
        (``given_up``: pinned deliveries left on board, unassigned)."""
        best = reduced.expand(inner.solution)
        kept = reduced.kept
        unassigned = given_up + tuple(
            Unassigned(int(kept[u.task]), u.code, u.detail) for u in inner.unassigned
        )
        unassigned = tuple(sorted(unassigned, key=lambda u: u.task))
        return self._result(
            problem,
            best,
            Objective(options.makespan_weight),
            unassigned,
            allocator=inner.allocator,
            allocated_by=inner.allocated_by,
            timings_ms=dict(inner.timings_ms),
            search_stats=inner.search_stats,
            allow_unassigned=options.allow_unassigned,
        )

    def _solve_plain(self, problem: Problem, options: SolveOptions) -> SolveResult:
        start = self.clock()
        deadline = start + options.time_limit_ms / 1000.0
        objective = Objective(options.makespan_weight)

        insertion_only = _insertion_only(problem, options)
        reads_loads = problem.constraints.loaded and reads_loads_of(self.allocator)
        # each shipment as one point at its middle, for the allocators that do not read loads
        # (the companion is one of them), computed once
        units = (
            shipments.unit_points(problem)
            if problem.constraints.loaded and not insertion_only
            else None
        )
        if insertion_only and reads_loads:
            # the insertion answers alone for a blind allocator; one that reads the loads
            # and pairs gets its greedy proposal planned as the insertion's rival
            proposals = self.allocator.propose(problem, 0, options.seed)[:1]
        elif insertion_only:
            proposals = []
        elif reads_loads:
            # it sees both nodes of every shipment, their pairing and the capacities; its
            # proposals keep each shipment on one robot and the cheap load conditions
            # (``policy.loads``)
            proposals = self.allocator.propose(problem, options.samples, options.seed)
        elif problem.constraints.loaded:
            # every allocator allocates each shipment as one unit at its middle point
            # (``heuristics.shipments.unit_points``): measured well below allocating the nodes
            # one by one under a capacity (docs/architecture.md), at half the policy's nodes
            assert units is not None
            proposals = [
                shipments.unit_assignment(problem, a)
                for a in self.allocator.propose(units, options.samples, options.seed)
            ]
        else:
            proposals = self.allocator.propose(problem, options.samples, options.seed)
        names = [self.allocator.name] * len(proposals)
        if insertion_only:
            pass
        elif self.companion is not None and problem.constraints.loaded:
            assert units is not None
            companion = self.companion.propose(units, 0, options.seed)[0]
            proposals.append(shipments.unit_assignment(problem, companion))
            names.append(self.companion.name)
        elif self.companion is not None and outside_training(problem):
            proposals.append(self.companion.propose(problem, 0, options.seed)[0])
            names.append(self.companion.name)
        allocated = self.clock()

        geometry = None
        # a time limit plans the routing against it (a fast path routes every tour)
        timed = (
            TimedRouting(problem, self.tour_solver, self.clock) if options.time_limit_ms else None
        )
        if problem.constraints.loaded:
            # shipments and capacities: each pair allocated as one unit, routed with
            # precedence, made feasible by pair-aware insertion (``heuristics.shipments``)
            candidates = [
                shipments.plan(problem, a, self.tour_solver, objective) for a in proposals
            ]
            candidates.append(shipments.construct(problem, objective))
            names.append("insertion")
        elif timed is not None:
            # planned against the deadline: on a huge instance under load the LKH tours of
            # every proposal alone can outlast the budget (the search then has nothing left)
            candidates = [timed.route(a, deadline) for a in proposals]
        else:
            candidates = [route_assignment(problem, a, self.tour_solver) for a in proposals]
        if not problem.constraints.trivial and not problem.constraints.loaded:
            geometry = Geometry(problem)
            if problem.constraints.constrained:
                candidates = [
                    repair(problem, c, objective, geometry, self.tour_solver) for c in candidates
                ]
            if self.construction and not (
                problem.constraints.timed and _serves_all(problem, candidates)
            ):
                candidates.append(construct(problem, objective, geometry, self.tour_solver))
                names.append("insertion")
        refining = options.time_limit_ms > 0 and self.refiner is not None
        if any(options.previous_routes) and problem.constraints.loaded:
            previous_plan = shipments.repaired(problem, options.previous_routes, objective)
            candidates.append(previous_plan)
            names.append("previous_routes")
        elif any(options.previous_routes):
            # the plan being executed (tasks still in the request), repaired: new tasks in,
            # broken windows or limits out, as one more candidate and a start of the search
            geometry = geometry or Geometry(problem)
            previous = Solution.from_lists(options.previous_routes)
            candidates.append(repair(problem, previous, objective, geometry, self.tour_solver))
            names.append("previous_routes")
        if refining and self.companion is not None and self.companion.name not in names:
            # a second start for the search, where its routing is cheap against the budget:
            # min-max search from different starts ends in different optima
            spent = (self.clock() - allocated) / len(proposals)
            affordable = deadline - self.clock() > COMPANION_START_FACTOR * spent
            if options.max_iterations is not None or affordable:
                assert timed is not None  # (refining: a time limit)
                extra = timed.route(self.companion.propose(problem, 0, options.seed)[0], deadline)
                if problem.constraints.constrained:  # ``geometry`` was built for the repair
                    assert geometry is not None
                    extra = repair(problem, extra, objective, geometry, self.tour_solver)
                candidates.append(extra)
                names.append(self.companion.name)
        if problem.constraints.constrained or problem.constraints.has_reassignment:
            ranks = [solution_rank(problem, c, objective) for c in candidates]
        else:  # every task is served: the objective alone ranks (one length pass each)
            ranks = [((), objective(c.durations(problem))) for c in candidates]
        order = sorted(range(len(candidates)), key=lambda k: ranks[k])
        best = candidates[order[0]]
        routed = self.clock()

        search_stats = None
        if refining:
            assert self.refiner is not None
            starts = [candidates[k] for k in order]
            args = (problem, starts, objective, deadline, options.seed, options.max_iterations)
            if options.watch is None:  # a refiner that takes no watch keeps working
                refined = self.refiner.refine(*args)
            else:
                refined = self.refiner.refine(*args, watch=options.watch)
            best, search_stats = refined.solution, refined.stats
        finished = self.clock()

        unassigned: tuple[Unassigned, ...] = ()
        if problem.constraints.constrained:
            unassigned = tuple(unassigned_reasons(problem, best.unassigned(problem.num_tasks)))
        return self._result(
            problem,
            best,
            objective,
            unassigned,
            allocator=self.allocator.name,
            allocated_by=names[order[0]],
            timings_ms={
                "inference_ms": (allocated - start) * 1e3,
                "routing_ms": (routed - allocated) * 1e3,
                "search_ms": (finished - routed) * 1e3,
                "total_ms": (self.clock() - start) * 1e3,
            },
            search_stats=search_stats,
            allow_unassigned=options.allow_unassigned,
        )

    def _result(
        self,
        problem: Problem,
        best: Solution,
        objective: Objective,
        unassigned: tuple[Unassigned, ...],
        *,
        allocator: str,
        allocated_by: str,
        timings_ms: dict[str, float],
        search_stats: SearchStats | None,
        allow_unassigned: bool = True,
    ) -> SolveResult:
        """Validate the answer, explain what was left out, and measure it."""
        rules = problem.constraints
        best.validate(problem, allow_unassigned=rules.constrained)
        broken = violations(problem, best) if rules.constrained else []
        if broken:  # a bug, never the caller's fault: the repair and the search keep rules
            raise InvalidSolutionError("; ".join(broken[:5]))
        if unassigned and not allow_unassigned:
            raise InfeasibleError(
                f"{len(unassigned)} of {problem.num_tasks} tasks cannot be served", unassigned
            )
        lengths = best.lengths(problem)
        reassigned = rules.reassigned(best.assignment(problem.num_tasks))
        if rules.timed:
            schedules = best.schedules(problem)
            durations = np.array([s.duration for s in schedules], dtype=np.float64)
            end_times = np.array([s.end_time for s in schedules], dtype=np.float64)
            start_times = np.array([s.start_time for s in schedules], dtype=np.float64)
            arrival_times = tuple(s.arrivals for s in schedules)
            service_starts = tuple(s.service_starts for s in schedules)
            waiting = np.array([s.waiting for s in schedules], dtype=np.float64)
            value = objective(end_times)
        else:
            one_metric = rules.trivial and problem.distances is None
            durations = lengths if one_metric else best.durations(problem)
            end_times = durations
            start_times = np.zeros(problem.num_robots)
            arrival_times = tuple(best.arrival_times(problem))
            service_starts = arrival_times
            waiting = np.zeros(problem.num_robots)
            value = objective(durations)
        if rules.has_reassignment:
            value += rules.reassignment_cost * reassigned
        return SolveResult(
            solution=best,
            lengths=lengths,
            durations=durations,
            arrival_times=arrival_times,
            unassigned=unassigned,
            objective=value,
            allocator=allocator,
            allocated_by=allocated_by,
            timings_ms=timings_ms,
            search_stats=search_stats,
            start_times=start_times,
            end_times=end_times,
            service_starts=service_starts,
            waiting=waiting,
            reassigned=reassigned,
            loads=tuple(best.loads(problem)) if rules.num_dimensions else (),
        )
