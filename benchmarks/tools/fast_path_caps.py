"""Fast-path wall time of requests at the caps (5000 tasks, up to 500 robots), through the
service's own pipeline: the shipped model, LKH in an isolated worker (default settings).

    .venv/bin/python benchmarks/tools/fast_path_caps.py   # writes fast-path-caps.md

The last two cases carry real-fleet rules (each robot ends at its own charger, so every tour is
a path ordered as an asymmetric TSP; speeds, service times, skills; then a range limit that
leaves hundreds of tasks out, which repair and construction keep trying to place).

Each case is solved twice (the second time is reported; the first pays the worker's start)."""

from __future__ import annotations

import sys
import time

import numpy as np
from provenance import header, write

from service.api.settings import ApiSettings
from service.api.solve_service import load_default_solver
from service.core.constraints import Constraints
from service.core.problem import Problem
from service.routing.coincident import distinct_stop_count
from service.routing.lkh import COORDINATE_RANGE, LKHSolver
from service.routing.unit_frame import unit_frame
from service.solver import SolveOptions

TASKS = 5000


def case(name: str, points: int | None, robots: int, seed: int = 0) -> tuple[str, Problem]:
    rng = np.random.default_rng(seed)
    if points is None:
        tasks = rng.random((TASKS, 2))
    else:
        tasks = rng.random((points, 2))[rng.integers(0, points, TASKS)]
    return name, Problem(np.full((robots, 2), 0.5), tasks)


def fleet_case(name: str, robots: int, *, limits: bool, seed: int = 0) -> tuple[str, Problem]:
    """Real-fleet rules at the caps: chargers as ends, speeds, service times, skills and (with
    ``limits``) a range tight enough that hundreds of tasks are left out and retried."""
    rng = np.random.default_rng(seed)
    rules = Constraints(
        robots,
        TASKS,
        speed=rng.uniform(0.5, 2.0, robots),
        service_time=rng.uniform(0.0, 0.01, TASKS),
        robot_skills=rng.random((robots, 3)) < 0.5,
        task_skills=rng.random((TASKS, 3)) < 0.2,
        max_distance=np.full(robots, 0.3) if limits else None,
    )
    depots = rng.random((robots, 2))
    chargers = depots + rng.uniform(-0.05, 0.05, (robots, 2))  # near the start: within range
    return name, Problem(depots, rng.random((TASKS, 2)), ends=chargers, constraints=rules)


CASES = [
    case("5000 tasks on 3 points, 1 robot", 3, 1),
    case("5000 tasks on 50 points, 5 robots", 50, 5),
    case("5000 uniform tasks, 500 robots", None, 500),
    case("5000 uniform tasks, 50 robots", None, 50),
    case("5000 uniform tasks, 1 robot", None, 1),
    fleet_case("5000 tasks, 500 robots: chargers, speeds, service, skills", 500, limits=False),
    fleet_case("the same with a 0.3 range (hundreds left out)", 500, limits=True),
]


def unmerged_lkh_seconds(num_tasks: int) -> float:
    """What LKH alone took before merging: coincident stops passed to it as they are."""
    rng = np.random.default_rng(0)
    depot = np.array([0.5, 0.5])
    stops = rng.random((3, 2))[rng.integers(0, 3, num_tasks)]
    unit = unit_frame(depot, stops)
    assert unit is not None
    began = time.perf_counter()
    LKHSolver()._solve_scaled(unit * COORDINATE_RANGE)
    return time.perf_counter() - began


def main() -> int:
    solver = load_default_solver(ApiSettings(solve_concurrency=1))
    rows = [
        "| request | distinct locations | inference s | routing s | total s |",
        "|---|---:|---:|---:|---:|",
    ]
    worst = 0.0
    for name, problem in CASES:
        for _ in range(2):
            result = solver.solve(problem, SolveOptions())
        result.solution.validate(problem, allow_unassigned=problem.constraints.constrained)
        t = result.timings_ms
        worst = max(worst, t["total_ms"] / 1e3)
        rows.append(
            f"| {name} | {distinct_stop_count(problem.tasks)} | {t['inference_ms'] / 1e3:.2f} | "
            f"{t['routing_ms'] / 1e3:.2f} | {t['total_ms'] / 1e3:.2f} |"
        )
        print(rows[-1], flush=True)
    close = getattr(solver.tour_solver, "close", None)
    if callable(close):
        close()
    before = unmerged_lkh_seconds(1500)
    lines = header("Fast path at the caps", "benchmarks/tools/fast_path_caps.py") + rows
    lines += [
        "",
        f"Slowest: {worst:.2f} s (target <= 10 s). For comparison, LKH alone on 1500 tasks on 3 "
        f"points without merging coincident stops: {before:.2f} s (it grows to ~17 s at 2500).",
    ]
    print(write("fast-path-caps.md", lines).read_text())
    return 0 if worst <= 10.0 else 1


if __name__ == "__main__":
    sys.exit(main())
