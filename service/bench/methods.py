"""The benchmark's rows: parsing ``--methods`` and running one method on one problem.

A method key names an allocator and what is done after it, e.g.::

    gnpn              gnPN greedy, LKH routing (the fast path)
    gnpn-best16       best of the greedy and 16 sampled allocations
    gnpn-plain        gnPN greedy without the decoder's arbiter: the sector cut alone (what
                      the arbiter adds)
    gnpn-refine       fast path + search within the set's budget (1 s / 5 s / 10 s, 2 s mTSPLib)
    gnpn-refine300    ... within 300 ms
    untrained         the same network with fresh random weights (what training bought)
    sweep, nearest-depot, baseline     non-learned allocators + the same LKH routing
    baseline-refine   the non-learned allocation + the same search (what the policy adds)
    ortools           OR-Tools within the set's budget; ortools-10x within 10x it;
    ortools1000       OR-Tools within 1000 ms
                      (``--ortools-solution-limit N``: every OR-Tools row stops after N
                      solutions instead, whatever the time: the same answer on any machine)
    gnpn-served       the fast path as the service runs it: on a travel-cost matrix the
                      sweep / nearest-depot allocation is routed too and the better one kept
    gnpn-mds, gnpn-mds-refine, ...   the same rows solved from the problem as a matrix-only
                      request (its cost matrix or Euclidean distances, MDS coordinates): what
                      the embedding costs against the true coordinates on the same instances

On a problem with a travel-cost matrix every row scores, searches and routes on the matrix;
OR-Tools gets the matrix too. On a problem with a real fleet's rules (the constrained sets:
speeds, service times, limits, open tours, other ends, skills) every row solves with those
rules: the allocator rows through the same ``Solver`` (with limits or skills each proposal is
repaired and an insertion construction competes, so ``baseline`` is a constraint-aware
non-learned row), OR-Tools with the same constraints in its model.

Methods that need the trained checkpoint or the search package are skipped, with the reason,
when those are not there, so the benchmark also runs on a bare checkout.
"""

from __future__ import annotations

import importlib
import re
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

from ..core import GnpnError, Problem, Solution
from .instances import BenchSet

if TYPE_CHECKING:
    from ..solver import Allocator, Solver

ALLOCATOR_FAMILIES = ("gnpn", "gnpn-plain", "untrained", "sweep", "nearest-depot", "baseline")
_ALLOCATOR_KEY = re.compile(
    r"^(?P<family>gnpn-plain|gnpn|untrained|sweep|nearest-depot|baseline)(?P<mds>-mds)?(?P<served>-served)?"
    r"(?:-best(?P<samples>\d+))?(?:-refine(?P<refine_ms>\d+)?(?P<refine>))?$"
)
_ORTOOLS_KEY = re.compile(r"^ortools(?:-(?P<factor>\d+)x|(?P<ms>\d+))?$")

_ALLOCATOR_LABELS = {
    "gnpn": "gnPN",
    "gnpn-plain": "gnPN",
    "untrained": "untrained gnPN (random weights)",
    "sweep": "sweep + LKH",
    "nearest-depot": "nearest depot + LKH",
    "baseline": "sweep / nearest depot + LKH",
}

DEFAULT_METHODS = (
    "gnpn",
    "gnpn-best16",
    "gnpn-refine100",
    "gnpn-refine",
    "untrained",
    "sweep",
    "nearest-depot",
    "baseline-refine",
    "ortools",
    "ortools-10x",
)

#: The rows of a run of the shipment sets alone (``--sets shipments`` without ``--methods``):
#: the fast path and refine at the set's budget T (1 s) as the service answers them (the
#: policy's allocation next to the sweep / nearest depot's, outside what the policy was
#: trained on), OR-Tools at T and at 10 T.
SHIPMENT_METHODS = ("gnpn-served", "gnpn-served-refine", "ortools", "ortools-10x")

#: OR-Tools is slow: by default it runs on the first instances of each set only.
DEFAULT_ORTOOLS_INSTANCES = 20

#: The untrained network's weights are drawn from this seed (fixed, so the row reproduces).
UNTRAINED_SEED = 0

#: The time limit of a solution-limited OR-Tools row: never reached by a run that works (20
#: solutions at n = 100 take ~0.1 s), it only stops one that hangs.
ORTOOLS_HANG_GUARD_MS = 600_000


@dataclass(frozen=True)
class MethodSpec:
    """A parsed method key; the time limit may depend on the set (its budget)."""

    key: str
    family: str  # an allocator family or "ortools"
    samples: int = 0
    refine: bool = False
    fixed_ms: int | None = None  # a fixed time limit; None: the set's budget (times factor)
    factor: int = 1
    mds: bool = False  # solve the matrix-only version of the problem (MDS coordinates)
    served: bool = False  # as the service solves it: off the policy's training, with the companion
    #: OR-Tools only: stop after this many solutions instead of at the time limit (None: the
    #: time limit, the benchmark's default)
    solution_limit: int | None = None

    @property
    def needs_model(self) -> bool:
        return self.family in ("gnpn", "gnpn-plain", "untrained")

    def time_limit_ms(self, bench_set: BenchSet) -> int:
        if self.family != "ortools" and not self.refine:
            return 0
        if self.solution_limit is not None:
            return 0  # no time limit: the row stops after its solutions
        return self.fixed_ms if self.fixed_ms is not None else bench_set.time_limit_ms * self.factor

    def label(self, time_limit_ms: int | None = None) -> str:
        """Human label; with ``time_limit_ms`` the actual limit, else the symbolic one (T)."""
        limit = (
            format_limit(time_limit_ms)
            if time_limit_ms is not None
            else (
                format_limit(self.fixed_ms)
                if self.fixed_ms is not None
                else ("T" if self.factor == 1 else f"{self.factor}×T")
            )
        )
        if self.family == "ortools":
            if self.solution_limit is not None:
                return f"OR-Tools ({self.solution_limit} solutions)"
            return f"OR-Tools ({limit})"
        text = _ALLOCATOR_LABELS[self.family]
        if self.needs_model and not self.samples and not self.refine:
            text += " greedy"
        if self.family == "gnpn-plain":
            text += ", sector cut alone (no arbiter)"
        if self.mds:
            text += ", matrix only (MDS coordinates)"
        if self.served:
            text += (
                " as served (better of it and sweep / nearest depot on matrices, other ends and"
                " fleet rules; both as starts of the search)"
            )
        if self.samples:
            text += f", best of greedy + {self.samples} samples"
        if self.refine:
            text += f" + refine ({limit})"
        return text


def format_limit(ms: int) -> str:
    """A time limit for a label: "100 ms", "1 s", "2.5 s"."""
    return f"{ms / 1000:g} s" if ms >= 1000 and ms % 100 == 0 else f"{ms} ms"


def parse_method(key: str) -> MethodSpec:
    key = key.strip()
    match = _ORTOOLS_KEY.match(key)
    if match:
        if match["ms"] is not None:
            return MethodSpec(key, "ortools", fixed_ms=int(match["ms"]))
        return MethodSpec(key, "ortools", factor=int(match["factor"] or 1))
    match = _ALLOCATOR_KEY.match(key)
    if not match:
        raise ValueError(
            f"unknown method {key!r}: use gnpn|gnpn-plain|untrained|sweep|nearest-depot|baseline"
            " with optional -mds, -served, -bestK and -refine[MS], or ortools, ortools-10x,"
            " ortoolsMS"
        )
    refine = match["refine"] is not None
    return MethodSpec(
        key,
        match["family"],
        samples=int(match["samples"] or 0),
        refine=refine,
        fixed_ms=int(match["refine_ms"]) if match["refine_ms"] else None,
        mds=match["mds"] is not None,
        served=match["served"] is not None,
    )


def parse_methods(text: str | None) -> list[MethodSpec]:
    keys = [k for k in (text.split(",") if text else DEFAULT_METHODS) if k.strip()]
    specs = [parse_method(k) for k in keys]
    return list({spec.key: spec for spec in specs}.values())


@dataclass(frozen=True)
class Run:
    """One method on one problem: the solution (None if the method found none in time)."""

    solution: Solution | None
    seconds: float
    timings_ms: dict[str, float] = field(default_factory=dict)
    reported_max_length: float | None = None  # what the method itself claims, cross-checked
    #: per route, what the method claims (checked by the independent validator)
    reported_lengths: tuple[float, ...] | None = None
    reported_durations: tuple[float, ...] | None = None
    reported_arrival_times: tuple[tuple[float, ...], ...] | None = None
    #: with windows or shifts: the claimed schedule (each route's start and end time, each
    #: stop's service start), checked by the validator from the raw windows
    reported_start_times: tuple[float, ...] | None = None
    reported_end_times: tuple[float, ...] | None = None
    reported_service_starts: tuple[tuple[float, ...], ...] | None = None


class Method:
    """A runnable row: a spec bound to its solver (built once, reused for every problem)."""

    def __init__(
        self, spec: MethodSpec, solver: Solver | None = None, max_instances: int | None = None
    ) -> None:
        self.spec = spec
        self.solver = solver  # a service.solver.Solver; None for OR-Tools
        self.max_instances = max_instances  # None: every instance of the set

    @property
    def key(self) -> str:
        return self.spec.key

    def time_limit_ms(self, bench_set: BenchSet) -> int:
        return self.spec.time_limit_ms(bench_set)

    def label(self, bench_set: BenchSet | None = None) -> str:
        return self.spec.label(None if bench_set is None else self.time_limit_ms(bench_set))

    def instances(self, bench_set: BenchSet) -> int:
        count = bench_set.count if bench_set.group != "mtsplib" else 1
        return count if self.max_instances is None else min(count, self.max_instances)

    def run(self, problem: Problem, bench_set: BenchSet) -> Run:
        limit_ms = self.time_limit_ms(bench_set)
        if self.spec.family == "ortools":
            from .ortools_mtsp import solve_ortools

            solutions = self.spec.solution_limit
            if solutions is not None:
                outcome = solve_ortools(problem, ORTOOLS_HANG_GUARD_MS, solutions)
            else:
                outcome = solve_ortools(problem, limit_ms)
            return Run(outcome.solution, outcome.seconds, {"total_ms": outcome.seconds * 1e3})
        from ..solver import SolveOptions

        if self.solver is None:
            raise ValueError(f"method {self.key} has no solver")
        options = SolveOptions(time_limit_ms=limit_ms, samples=self.spec.samples, seed=0)
        start = time.perf_counter()
        timings: dict[str, float] = {}
        if self.spec.mds:  # the embedding is part of answering a matrix-only request
            from .matrix_sets import matrix_only

            problem = matrix_only(problem)
            timings["embedding_ms"] = (time.perf_counter() - start) * 1e3
        result = self.solver.solve(problem, options)
        seconds = time.perf_counter() - start
        timings.update(result.timings_ms)
        timed = problem.constraints.timed
        return Run(
            result.solution,
            seconds,
            timings,
            result.makespan,
            reported_lengths=tuple(float(x) for x in result.lengths),
            reported_durations=tuple(float(x) for x in result.durations),
            reported_arrival_times=tuple(
                tuple(float(t) for t in times) for times in result.arrival_times
            ),
            reported_start_times=(tuple(float(x) for x in result.start_times) if timed else None),
            reported_end_times=tuple(float(x) for x in result.end_times) if timed else None,
            reported_service_starts=(
                tuple(tuple(float(t) for t in times) for times in result.service_starts)
                if timed
                else None
            ),
        )

    def warm_up(self, problem: Problem) -> None:
        """One untimed fast-path solve, so one-off costs (lazy init, caches) stay out of timings."""
        if self.solver is not None:
            from ..solver import SolveOptions

            if self.spec.mds:
                from .matrix_sets import matrix_only

                problem = matrix_only(problem)
            self.solver.solve(problem, SolveOptions(time_limit_ms=0, samples=self.spec.samples))


#: torch threads of the policy during benchmarks: one instance at a time on one core. On a
#: loaded 2-core machine a second intra-op thread makes the forward pass 100x slower, not 2x
#: faster (measured: 1.5 ms -> 300 ms at n = 100 while a training run holds the cores).
DEFAULT_TORCH_THREADS = 1


@dataclass
class MethodContext:
    model_path: Path | None
    ortools_instances: int | None = DEFAULT_ORTOOLS_INSTANCES
    torch_threads: int | None = DEFAULT_TORCH_THREADS
    refine_instances: int | None = None  # refine rows on the first N instances (None: all)
    search_workers: int = 0  # helper searches of a refine row on idle cores
    #: OR-Tools rows stop after this many solutions instead of at their time limit (None: at
    #: the time limit); for tests and tables that must not depend on the machine's speed
    ortools_solution_limit: int | None = None
    _policy: Allocator | None = None
    _policy_error: str | None = None

    def policy(self) -> Allocator:
        """The trained policy, loaded once; raises ``LookupError`` with the reason to skip."""
        if self._policy is None and self._policy_error is None:
            self._policy, self._policy_error = _load_policy(self.model_path, self.torch_threads)
        if self._policy is None:
            raise LookupError(self._policy_error)
        return self._policy


def _load_policy(
    model_path: Path | None, threads: int | None = DEFAULT_TORCH_THREADS
) -> tuple[Allocator | None, str | None]:
    """The checkpoint's policy and ``None``, or ``None`` and why it cannot be loaded."""
    from ..factory import DEFAULT_MODEL_PATH

    path = Path(model_path or DEFAULT_MODEL_PATH)
    try:
        checkpoint = importlib.import_module("service.policy.checkpoint")
    except ImportError as exc:
        return None, f"the policy package is not available ({exc})"
    if not path.exists() or (path.is_dir() and not any(path.iterdir())):
        return None, f"no checkpoint at {path} (train one with `gnpn train`)"
    try:
        return checkpoint.load_policy(path, threads=threads), None
    except (GnpnError, OSError, ValueError) as exc:
        return None, f"checkpoint at {path} could not be loaded: {exc}"


def _untrained(policy: Allocator) -> Allocator:
    checkpoint = importlib.import_module("service.policy.checkpoint")
    if not hasattr(checkpoint, "untrained_like"):
        raise LookupError("service.policy.checkpoint has no untrained_like(policy, seed)")
    untrained: Allocator = checkpoint.untrained_like(policy, UNTRAINED_SEED)
    return untrained


def _without_arbiter(policy: Allocator) -> Allocator:
    if not hasattr(policy, "without_arbiter"):
        raise LookupError("the served allocator has no arbiter to switch off")
    plain: Allocator = policy.without_arbiter()
    return plain


def _search_available() -> str | None:
    try:
        search = importlib.import_module("service.search")
    except ImportError as exc:
        return f"the search package is not available ({exc})"
    if not hasattr(search, "LocalSearchRefiner"):
        return "service.search has no LocalSearchRefiner"
    return None


def build_methods(
    specs: list[MethodSpec], context: MethodContext
) -> tuple[list[Method], list[tuple[str, str]]]:
    """The runnable methods and, for the others, (key, why it is skipped)."""
    from ..factory import build_solver

    methods: list[Method] = []
    skipped: list[tuple[str, str]] = []
    for spec in specs:
        if spec.family == "ortools":
            try:
                importlib.import_module("ortools")
            except ImportError as exc:
                skipped.append((spec.key, f"OR-Tools is not installed ({exc})"))
                continue
            if context.ortools_solution_limit is not None:
                spec = replace(spec, solution_limit=context.ortools_solution_limit)
            methods.append(Method(spec, None, context.ortools_instances))
            continue
        if spec.refine and (reason := _search_available()):
            skipped.append((spec.key, reason))
            continue
        allocator: str | Allocator
        try:
            if spec.family == "gnpn":
                allocator = context.policy()
            elif spec.family == "gnpn-plain":
                allocator = _without_arbiter(context.policy())
            elif spec.family == "untrained":
                allocator = _untrained(context.policy())
            else:
                allocator = spec.family
        except LookupError as exc:
            skipped.append((spec.key, str(exc.args[0]) if exc.args else "model unavailable"))
            continue
        # A row measures its allocator alone unless it is the "-served" pipeline.
        solver = build_solver(
            allocator,
            refine=spec.refine,
            companion=spec.served,
            search_workers=context.search_workers if spec.refine else 0,
        )
        solver.start()  # helper processes start before the clock runs, as in the service
        methods.append(Method(spec, solver, context.refine_instances if spec.refine else None))
    return methods, skipped
