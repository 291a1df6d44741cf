"""The search's iteration rate with time windows against the plain search, paired.

    .venv/bin/python benchmarks/tools/windows_search_rate.py [ITERATIONS] [K] [SETS]

For K instances (default 2) of each set (default ``uniform-100x5,warehouse-100x5``), the
plain instance and each window family of ``service.bench.window_sets`` are refined by the
non-learned baseline's search (sweep start, one process: ``search_workers=0``) for a fixed
number of ruin-and-recreate iterations (default 200; ``max_iterations``, so every run does
the same work whatever the load), back to back. The table gives, per set and family, the
iterations per second of process CPU time (``time.process_time``: less sensitive to other
work on a shared machine than the wall clock; the starts' descents included, as in
``SearchStats.seconds``), the plain rate of the same instances, their ratio, the wall-clock
rates, the mean makespan (latest end time) and the tasks left out. The rates depend on the
machine: read the ratios, and compare runs only when made back to back.
"""

from __future__ import annotations

import sys
import time


def main() -> int:
    from service.bench.instances import select_sets
    from service.bench.window_sets import FAMILIES, windowed
    from service.factory import build_solver
    from service.solver import SolveOptions

    iterations = int(sys.argv[1]) if len(sys.argv) > 1 else 200
    count = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    names = sys.argv[3] if len(sys.argv) > 3 else "uniform-100x5,warehouse-100x5"
    solver = build_solver("baseline", search_workers=0)
    options = SolveOptions(time_limit_ms=600_000, max_iterations=iterations, seed=0)
    print(f"{iterations} iterations per run, {count} instances per set (shared machine)")
    print(
        "| set | family | it/s cpu windows | it/s cpu plain | plain / windows (cpu) "
        "| it/s wall windows | it/s wall plain | makespan | left out |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for bench_set in select_sets(names, count):
        problems = bench_set.problems()[:count]
        solver.solve(problems[0], SolveOptions(time_limit_ms=0))  # lazy set-up out of the timing
        for family in FAMILIES:
            cpu = {"plain": 0.0, "windows": 0.0}
            wall = {"plain": 0.0, "windows": 0.0}
            done = {"plain": 0, "windows": 0}
            makespans, left = [], 0
            for index, plain in enumerate(problems):
                instance = windowed(plain, family, solver.tour_solver, index)
                for name, problem in (("plain", plain), ("windows", instance.problem)):
                    began, began_cpu = time.perf_counter(), time.process_time()
                    result = solver.solve(problem, options)
                    wall[name] += time.perf_counter() - began
                    cpu[name] += time.process_time() - began_cpu
                    assert result.search_stats is not None
                    done[name] += result.search_stats.iterations
                    if name == "windows":
                        makespans.append(result.makespan)
                        left += len(result.solution.unassigned(problem.num_tasks))
            rate = {k: done[k] / cpu[k] for k in cpu}
            rate_wall = {k: done[k] / wall[k] for k in wall}
            print(
                f"| {bench_set.name} | {family} | {rate['windows']:.1f} | {rate['plain']:.1f} "
                f"| {rate['plain'] / rate['windows']:.2f} | {rate_wall['windows']:.1f} "
                f"| {rate_wall['plain']:.1f} | {sum(makespans) / len(makespans):.4f} | {left} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
