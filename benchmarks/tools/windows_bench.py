"""Window families against OR-Tools with a time dimension, every answer validated.

    .venv/bin/python benchmarks/tools/windows_bench.py [K] [T_MS]

K instances (default 2) per set: uniform (100, 5), uniform (200, 10) and warehouse
(100, 5) (aisle-graph matrix), each in every family of ``service.bench.window_sets``. Rows:
the served solver's fast path (gnpn + LKH, ``time_limit_ms = 0``), its refinement at T
(default 1000 ms), and OR-Tools with a time dimension (waiting as slack, windows as cumul
ranges, shifts on start and end cumuls, the global span cost, cheapest-insertion start) at T
and 10 T. Per cell: the mean makespan (latest end time) over the instances that row served
completely (how many in brackets: a plan that leaves tasks out has no comparable makespan),
the tasks it left out, the plans the independent validator refused (target: 0), and the
instances with no answer at all (OR-Tools found no first solution within its limit). Times
are on a shared, loaded machine: the limits are wall time, so these rows are what each
method found in that time here, not a table of record.
"""

from __future__ import annotations

import statistics
import sys


def main() -> int:
    from service.bench.instances import matrix_set, random_set
    from service.bench.ortools_mtsp import solve_ortools
    from service.bench.validator import check
    from service.bench.window_sets import FAMILIES, windowed
    from service.factory import build_solver
    from service.solver import SolveOptions

    args = [int(a) for a in sys.argv[1:]]
    count = args[0] if args else 2
    limit_ms = args[1] if len(args) > 1 else 1000
    solver = build_solver("gnpn")
    sets = [
        random_set(100, 5, "single", "uniform", count=count),
        random_set(200, 10, "single", "uniform", count=count),
        matrix_set(100, 5, "warehouse", count=count),
    ]
    methods = [
        "fast path",
        f"refine {limit_ms} ms",
        f"OR-Tools {limit_ms} ms",
        f"OR-Tools {10 * limit_ms} ms",
    ]
    print(f"{count} instances per set; T = {limit_ms} ms (shared machine)")
    print("| set | family | " + " | ".join(methods) + " |")
    print("|---|---|" + "---|" * len(methods))
    for bench_set in sets:
        for family in FAMILIES:
            makespans: dict[str, list[float]] = {name: [] for name in methods}
            left: dict[str, int] = dict.fromkeys(methods, 0)
            invalid: dict[str, int] = dict.fromkeys(methods, 0)
            unanswered: dict[str, int] = dict.fromkeys(methods, 0)
            for index, plain in enumerate(bench_set.problems()):
                instance = windowed(plain, family, solver.tour_solver, index)
                problem = instance.problem
                answers = {
                    methods[0]: solver.solve(problem, SolveOptions()).solution,
                    methods[1]: solver.solve(
                        problem, SolveOptions(time_limit_ms=limit_ms)
                    ).solution,
                }
                for name, ms in ((methods[2], limit_ms), (methods[3], 10 * limit_ms)):
                    outcome = solve_ortools(problem, ms)
                    answers[name] = outcome.solution
                for name, solution in answers.items():
                    if solution is None:  # no first solution within the limit
                        unanswered[name] += 1
                        continue
                    verdict = check(problem, solution)
                    invalid[name] += 0 if verdict.passed else 1
                    missing = len(solution.unassigned(problem.num_tasks))
                    left[name] += missing
                    if missing == 0 and verdict.passed:
                        makespans[name].append(solution.makespan(problem))
            cells = []
            for name in methods:
                mean = statistics.mean(makespans[name]) if makespans[name] else float("nan")
                cells.append(
                    f"{mean:.3f} [{len(makespans[name])}] out {left[name]}, invalid "
                    f"{invalid[name]}, none {unanswered[name]}"
                )
            print(f"| {bench_set.name} | {family} | " + " | ".join(cells) + " |")
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
