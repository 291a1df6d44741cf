"""Runs methods over instance sets, validates every answer, and reduces them to table cells.

Scoring never trusts a method's own numbers: every solution is validated against its problem
(each task exactly once, every robot on a closed tour from its own depot) and its lengths are
recomputed from the coordinates, or from the travel-cost matrix when the problem has one. An
invalid solution, or a method whose reported makespan disagrees with the recomputed one, stops
the run with ``BenchmarkFailure``.

Every answer of every row also goes through the independent validator (``validator.check``:
lengths, durations and arrival times recomputed in plain Python from the raw data, limits,
skills, each task at most once, the method's claimed numbers), and the scored makespan is
checked against its recomputation. What it finds is recorded with the answer
(``InstanceRecord.violations``) and flagged in the report. On the constrained and window sets
an answer may leave tasks out where the rules allow it (limits, skills, windows, shifts:
counted as ``unassigned``), and an answer that breaks a rule is flagged rather than stopping
the run. With windows or shifts the validator re-times every route from the raw windows (from
the claimed start times where the method states them, else from the shifts' starts) and the
makespan is the latest end time.

On the shipment sets the answer is also checked against the raw request body it came from
(``validator.check_shipments``: loads recomputed at every stop from the body's capacities and
amounts, both stops of a shipment on one route, the pickup first, no half shipment), and
``unassigned`` counts the shipments (and tasks) the answer leaves out, not their stops.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core import InvalidSolutionError, Objective, Problem
from . import validator
from .bounds import BoundCache
from .instances import BenchSet
from .methods import Method, Run
from .progress import progress_bar

#: Relative tolerance for a method's reported makespan against the recomputed one.
_REPORT_TOLERANCE = 1e-6


class BenchmarkFailure(RuntimeError):
    """A method returned an invalid or misreported solution: the benchmark result is void."""


@dataclass
class InstanceRecord:
    """Every number measured for one method on one problem (the JSON's per-instance rows)."""

    set: str
    method: str
    instance: int
    solved: bool
    seconds: float
    time_limit_ms: int
    max_length: float | None = None
    total_length: float | None = None
    objective: float | None = None
    lengths: list[float] | None = None
    timings_ms: dict[str, float] = field(default_factory=dict)
    routes: list[list[int]] | None = None  # kept for mTSPLib, the matrix and constrained sets
    #: the longest route duration (travel / speed + service; the max length on the paper's
    #: problem), what the gaps are computed on
    makespan: float | None = None
    durations: list[float] | None = None
    unassigned: int | None = None  # tasks no route serves
    #: what the independent validator found (empty: passed); None: no answer to check
    violations: list[str] | None = None
    #: the instance's certified lower bound on the makespan (``bounds.py``); None: none claimed
    lower_bound: float | None = None


@dataclass
class CellSummary:
    """One table cell: a method on a set, averaged over the instances it ran."""

    set: str
    method: str
    label: str
    time_limit_ms: int
    attempted: int
    solved: int
    mean_max_length: float | None
    mean_total_length: float | None
    mean_seconds: float
    gap: float | None  # to the best answer any method found on the same instances
    gap_best_known: float | None = None  # mTSPLib only
    median_stage_ms: dict[str, float] = field(default_factory=dict)
    p99_overrun_ms: float | None = None  # time-limited methods: p99 of (wall - limit)
    mean_makespan: float | None = None  # mean longest route duration
    unassigned: int = 0  # tasks left out, summed over the answers
    incomplete: int = 0  # answers that leave some task out
    checked: int = 0  # answers the independent validator checked
    failed: int = 0  # ... of which it found a broken rule
    #: mean certified lower bound on the instances of ``gap``, and the mean makespan's gap to it
    mean_bound: float | None = None
    gap_bound: float | None = None


def score(
    problem: Problem,
    method: Method,
    bench_set: BenchSet,
    index: int,
    keep_routes: bool,
    run: Run,
    request: dict[str, Any] | None = None,
) -> InstanceRecord:
    """Validate ``run`` and turn it into a record; raises ``BenchmarkFailure`` if invalid.
    ``request``: the body the problem was parsed from (shipment sets), checked as well."""
    record = InstanceRecord(
        set=bench_set.name,
        method=method.key,
        instance=index,
        solved=run.solution is not None,
        seconds=run.seconds,
        time_limit_ms=method.time_limit_ms(bench_set),
        timings_ms={k: float(v) for k, v in run.timings_ms.items()},
    )
    if run.solution is None:
        return record
    where = f"{method.key} on {bench_set.name} instance {index}"
    constrained_set = bench_set.rules_may_leave_tasks
    verdict = validator.check(
        problem,
        run.solution,
        lengths=run.reported_lengths,
        durations=run.reported_durations,
        arrival_times=run.reported_arrival_times,
        start_times=run.reported_start_times,
        end_times=run.reported_end_times,
        service_starts=run.reported_service_starts,
        # on the shipment sets a left-out shipment is counted, not a broken rule
        require_all=False if request is not None else None,
    )
    record.violations = list(verdict.violations)
    if request is not None and verdict.measured is not None:
        steps = validator.request_steps(request, run.solution.routes)
        shipments = validator.check_shipments(request, steps, require_all=False)
        record.violations += list(shipments.violations)
    if verdict.measured is None:  # malformed routes: nothing to measure
        if not constrained_set:
            raise BenchmarkFailure(f"invalid solution from {where}: {verdict.violations[0]}")
        return record
    if not constrained_set:
        try:
            run.solution.validate(problem, allow_unassigned=problem.constraints.constrained)
        except InvalidSolutionError as exc:
            raise BenchmarkFailure(f"invalid solution from {where}: {exc}") from exc
    lengths = run.solution.lengths(problem)
    durations = run.solution.durations(problem)
    max_length = float(lengths.max()) if len(lengths) else 0.0
    # with windows or shifts: the latest end time (robots leave at different times and wait)
    makespan = run.solution.makespan(problem) if len(durations) else 0.0
    reported = run.reported_max_length
    if reported is not None and abs(reported - makespan) > _REPORT_TOLERANCE * max(1.0, makespan):
        message = f"{where} reports makespan {reported} but its routes measure {makespan}"
        if not constrained_set:
            raise BenchmarkFailure(message)
        record.violations.append(message)
    independent = verdict.measured.makespan
    if abs(independent - makespan) > validator.TOLERANCE * max(1.0, makespan):
        record.violations.append(
            f"scored makespan {makespan} differs from its independent recomputation {independent}"
        )
    record.max_length = max_length
    record.makespan = makespan
    record.total_length = float(lengths.sum())
    # eq. 10 at the service's default weight, on the route values (end times when timed)
    record.objective = float(Objective()(run.solution.values(problem)))
    record.lengths = [float(x) for x in lengths]
    record.durations = [float(x) for x in durations]
    record.unassigned = len(verdict.measured.unassigned)
    if request is not None:
        record.unassigned = _unserved(request, run.solution.routes)
    if keep_routes:
        record.routes = [list(route) for route in run.solution.routes]
    return record


def _unserved(request: dict[str, Any], routes: tuple[tuple[int, ...], ...]) -> int:
    """Tasks and shipments of the body that no route serves (a shipment counts once)."""
    served = {
        (step["type"] == "task", step["id"])
        for route in validator.request_steps(request, routes)
        for step in route
    }
    tasks = sum(1 for t in request.get("tasks", []) if (True, str(t["id"])) not in served)
    return tasks + sum(
        1 for s in request.get("shipments", []) if (False, str(s["id"])) not in served
    )


def run_benchmark(
    sets: list[BenchSet],
    methods: list[Method],
    *,
    progress: bool = True,
    bounds: BoundCache | None = None,
) -> list[InstanceRecord]:
    """Every method on every set (OR-Tools on its first instances only), validated; with
    ``bounds``, every record carries its instance's certified lower bound."""
    total = sum(method.instances(s) for s in sets for method in methods)
    records: list[InstanceRecord] = []
    with progress_bar(total, "solve", enabled=progress) as bar:
        for bench_set in sets:
            problems = bench_set.problems()
            bodies = bench_set.shipment_bodies() if bench_set.group == "shipments" else None
            lower: dict[int, float] = {}
            # Routes are kept where they are drawn (mTSPLib, warehouses) and on every matrix
            # and constrained set, so its answers can be checked again from the JSON alone.
            keep_routes = bench_set.group in (
                "mtsplib",
                "matrix",
                "constrained",
                "windows",
                "shipments",
            )
            for method in methods:
                bar.set_description(f"{bench_set.name} {method.key}")
                count = min(method.instances(bench_set), len(problems))
                if count:
                    method.warm_up(problems[0])
                for index in range(count):
                    run = method.run(problems[index], bench_set)
                    body = None if bodies is None else bodies[index]
                    record = score(
                        problems[index], method, bench_set, index, keep_routes, run, body
                    )
                    if bounds is not None:
                        if index not in lower:  # once per instance, outside any timed solve
                            bound = bounds.get(problems[index])
                            lower[index] = np.nan if bound is None else bound.makespan
                        value = lower[index]
                        record.lower_bound = None if np.isnan(value) else float(value)
                        _check_bound(record)
                    records.append(record)
                    bar.update(1)
    if bounds is not None:
        bounds.save()
    return records


def _check_bound(record: InstanceRecord) -> None:
    """An answer shorter than its instance's certified lower bound voids the bound."""
    bound, makespan = record.lower_bound, record.makespan
    if bound is not None and makespan is not None and bound > makespan * (1.0 + 1e-9):
        raise BenchmarkFailure(
            f"{record.method} on {record.set} instance {record.instance}: makespan {makespan} "
            f"below the certified lower bound {bound} (a bug in service/bench/bounds.py)"
        )


def _complete(record: InstanceRecord) -> bool:
    """A scored answer that serves every task and breaks no rule: what gaps compare."""
    return record.makespan is not None and not record.unassigned and not record.violations


def summarize(
    sets: list[BenchSet], methods: list[Method], records: list[InstanceRecord]
) -> list[CellSummary]:
    """One cell per (set, method) with the gap to the best answer found on each instance.

    Gaps are on the makespan (the longest route duration: the max tour length on the paper's
    problem) of the answers that serve every task and pass the validator, against the best
    such answer any row found on the same instance; where every such instance has a certified
    lower bound, also the gap of their mean makespan to the mean bound."""
    best: dict[tuple[str, int], float] = {}
    for r in records:
        if r.solved and _complete(r):
            assert r.makespan is not None
            key = (r.set, r.instance)
            best[key] = min(best.get(key, np.inf), r.makespan)
    cells = []
    for bench_set in sets:
        for method in methods:
            rows = [r for r in records if r.set == bench_set.name and r.method == method.key]
            if not rows:
                continue
            solved = [r for r in rows if r.solved and r.max_length is not None]
            mean_max = float(np.mean([r.max_length for r in solved])) if solved else None
            makespans = [r.makespan for r in solved if r.makespan is not None]
            complete = [r for r in solved if _complete(r)]
            gap = mean_bound = gap_bound = None
            if complete:
                mean_complete = float(np.mean([r.makespan for r in complete]))
                reference = float(np.mean([best[(r.set, r.instance)] for r in complete]))
                gap = mean_complete / reference - 1.0 if reference > 0 else 0.0
                bounded = [r for r in complete if r.lower_bound is not None]
                if bounded and len(bounded) == len(complete):
                    mean_bound = float(np.mean([r.lower_bound for r in bounded]))
                    gap_bound = mean_complete / mean_bound - 1.0 if mean_bound > 0 else None
            limit = method.time_limit_ms(bench_set)
            stages = {}
            for stage in ("inference_ms", "routing_ms", "search_ms", "total_ms"):
                values = [r.timings_ms[stage] for r in rows if stage in r.timings_ms]
                if values:
                    stages[stage] = float(np.median(values))
            checked = [r for r in rows if r.violations is not None]
            cells.append(
                CellSummary(
                    set=bench_set.name,
                    method=method.key,
                    label=method.label(bench_set),
                    time_limit_ms=limit,
                    attempted=len(rows),
                    solved=len(solved),
                    mean_max_length=mean_max,
                    mean_total_length=(
                        float(np.mean([r.total_length for r in solved])) if solved else None
                    ),
                    mean_seconds=float(np.mean([r.seconds for r in rows])),
                    gap=gap,
                    gap_best_known=(
                        mean_max / bench_set.best_known - 1.0
                        if bench_set.best_known and mean_max is not None
                        else None
                    ),
                    median_stage_ms=stages,
                    p99_overrun_ms=(
                        float(np.percentile([r.seconds * 1e3 - limit for r in rows], 99))
                        if limit > 0
                        else None
                    ),
                    mean_makespan=float(np.mean(makespans)) if makespans else None,
                    unassigned=sum(r.unassigned or 0 for r in solved),
                    incomplete=sum(1 for r in solved if r.unassigned),
                    checked=len(checked),
                    failed=sum(1 for r in checked if r.violations),
                    mean_bound=mean_bound,
                    gap_bound=gap_bound,
                )
            )
    return cells
