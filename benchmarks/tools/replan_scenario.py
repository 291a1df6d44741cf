"""Re-planning a running fleet: solve, advance every robot along its plan, add tasks, re-solve.

    .venv/bin/python benchmarks/tools/replan_scenario.py [K] [T_MS] [COST]

K seeded uniform (100, 5) instances with wide windows (``service.bench.window_sets``).
Each is solved (refinement at T ms, default 1000); then every robot advances DELTA = 25 % of
that plan's makespan along its own plan: the tasks whose service began before DELTA are done
(the one begun is finished first), the robot stands at the last of them (or still at its
depot) and may leave when that service ends, the next task on its plan becomes committed,
and time 0 moves to DELTA (windows and shifts shift with it). 10 % new tasks appear
(uniform locations, one window each of 40 % of the horizon at a random time). The new request
is solved three ways at the same budget: from scratch (committed tasks only), with
``previous_routes`` = the remaining plan and reassignment cost 0, and with it and a positive
cost (default 0.05 of the first makespan per task). Printed: makespans (latest end time, in
the re-plan's time) and tasks moved off their previous robot, and the validator's verdicts.
Targets: the positive-cost re-plan moves <= 10 % of the tasks and stays within 2 % of the
from-scratch makespan.
"""

from __future__ import annotations

import statistics
import sys


def main() -> int:
    import numpy as np

    from service.bench.validator import check
    from service.bench.window_sets import windowed
    from service.core import Problem, random_problem
    from service.core.constraints import Constraints
    from service.factory import build_solver
    from service.solver import SolveOptions

    args = sys.argv[1:]
    count = int(args[0]) if args else 4
    limit_ms = int(args[1]) if len(args) > 1 else 1000
    cost_share = float(args[2]) if len(args) > 2 else 0.05
    solver = build_solver("gnpn")
    rows = []
    for seed in range(count):
        rng = np.random.default_rng(seed)
        plain = random_problem(np.random.default_rng(500 + seed), 100, 5)
        problem = windowed(plain, "wide", solver.tour_solver, seed).problem
        first = solver.solve(problem, SolveOptions(time_limit_ms=limit_ms, seed=seed))
        delta = 0.25 * first.makespan
        rules = problem.constraints
        n, m = problem.num_tasks, problem.num_robots
        done = np.zeros(n, dtype=bool)
        starts = problem.depots.copy()
        leave = np.zeros(m)
        committed: list[tuple[int, ...]] = []
        remaining: list[list[int]] = []
        for robot, route in enumerate(first.solution.routes):
            begins = first.service_starts[robot]
            began = [k for k, t in enumerate(begins) if t < delta]
            for k in began:
                done[route[k]] = True
            if began:
                last = route[began[-1]]
                starts[robot] = problem.tasks[last]
                leave[robot] = begins[began[-1]] + rules.service_time[last] - delta
            else:
                leave[robot] = max(first.start_times[robot] - delta, 0.0)
            rest = list(route[len(began) :])
            committed.append(tuple(rest[:1]))
            remaining.append(rest)
        kept = np.flatnonzero(~done)
        index = {int(t): k for k, t in enumerate(kept)}
        extra = max(1, int(0.1 * n))
        horizon = first.makespan - delta
        locations = np.concatenate([problem.tasks[kept], rng.random((extra, 2))])
        windows = []
        for task in kept.tolist():
            row = [
                [max(a - delta, 0.0), b - delta]
                for a, b in rules.window_lists()[task]
                if b - delta >= 0.0
            ]
            windows.append(row)
        for _ in range(extra):
            low = float(rng.uniform(0.0, 0.6 * horizon))
            windows.append([[low, low + 0.4 * horizon]])
        size = len(kept) + extra
        shift = np.column_stack([np.maximum(leave, 0.0), np.full(m, np.inf)])
        previous_robot = np.full(size, -1, dtype=np.int64)
        previous = []
        for robot, rest in enumerate(remaining):
            previous.append(tuple(index[t] for t in rest))
            previous_robot[[index[t] for t in rest]] = robot
        chains = tuple(tuple(index[t] for t in chain) for chain in committed)
        service = np.concatenate([rules.service_time[kept], np.zeros(extra)])

        cost = cost_share * first.makespan
        runs = []
        for reassignment_cost, use_previous in ((0.0, False), (0.0, True), (cost, True)):
            new_rules = Constraints(
                m,
                size,
                speed=rules.speed,
                time_windows=windows,
                shift=shift,
                service_time=service,
                previous_robot=previous_robot,
                reassignment_cost=reassignment_cost,
            )
            again = Problem(starts, locations, ends=problem.depots, constraints=new_rules)
            options = SolveOptions(
                time_limit_ms=limit_ms,
                seed=seed,
                committed=chains,
                previous_routes=tuple(previous) if use_previous else (),
            )
            result = solver.solve(again, options)
            verdict = check(
                again,
                result.solution,
                start_times=result.start_times,
                end_times=result.end_times,
                service_starts=result.service_starts,
            )
            moved = new_rules.reassigned(result.solution.assignment(size))
            runs.append((result.makespan, moved, len(result.unassigned), verdict.passed))
        rows.append((runs[0], runs[1], runs[2], int((previous_robot >= 0).sum())))
    print(f"re-planning, uniform (100, 5) wide windows, {count} instances, T = {limit_ms} ms")
    print(
        "| run | makespan (mean) | vs scratch | moved (mean) | moved share | left out | invalid |"
    )
    print("|---|---|---|---|---|---|---|")
    names = ["from scratch", "previous_routes, cost 0", f"previous_routes, cost {cost_share:g}*M"]
    for column, name in enumerate(names):
        makespan = statistics.mean(r[column][0] for r in rows)
        ratio = statistics.mean(r[column][0] / r[0][0] for r in rows)
        moved = statistics.mean(r[column][1] for r in rows)
        share = statistics.mean(r[column][1] / max(r[3], 1) for r in rows)
        out = sum(r[column][2] for r in rows)
        invalid = sum(0 if r[column][3] else 1 for r in rows)
        print(
            f"| {name} | {makespan:.3f} | {ratio:.3f} | {moved:.1f} | {share:.1%} | {out} | "
            f"{invalid} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
