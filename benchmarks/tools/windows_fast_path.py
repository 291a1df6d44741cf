"""The fast path with time windows against the plain fast path, paired on the same instances.

    .venv/bin/python benchmarks/tools/windows_fast_path.py [N] [M] [K] [REPEATS]

K seeded (N, M) single-depot instances (default (100, 10), 8 instances); each gets every
window family of ``service.bench.window_sets`` (drawn around the sweep + LKH plan). For each
instance the served solver (gnpn + LKH, fast path: ``time_limit_ms = 0``) answers the plain
instance and each windowed one REPEATS times in alternation (default 5); the table gives the
median of the per-instance median times, the ratio windowed / plain (the target is <= 2),
the same ratio on the process's CPU time (``time.process_time``: less sensitive to other
work on a shared machine than the wall clock, all threads counted), the mean makespan of the
windowed answers, the makespan ratio windowed / plain, unassigned tasks, and the independent
validator's verdict on every answer (0 invalid is the target). Times depend on the machine's
load: they are the paired ratio's evidence, not absolute numbers of record.
"""

from __future__ import annotations

import statistics
import sys
import time


def main() -> int:
    import numpy as np

    from service.bench.validator import check
    from service.bench.window_sets import FAMILIES, windowed
    from service.core import random_problem
    from service.factory import build_solver
    from service.solver import SolveOptions

    args = [int(a) for a in sys.argv[1:]]
    n, m, count, repeats = (args + [100, 10, 8, 5][len(args) :])[:4] if args else (100, 10, 8, 5)
    solver = build_solver("gnpn", refine=False)
    options = SolveOptions(time_limit_ms=0)
    rows: dict[str, list[tuple[float, ...]]] = {f: [] for f in FAMILIES}
    for seed in range(count):
        plain = random_problem(np.random.default_rng(1000 + seed), n, m)
        variants = {f: windowed(plain, f, solver.tour_solver, seed) for f in FAMILIES}
        solver.solve(plain, options)  # warm caches
        for family, instance in variants.items():
            plain_times, window_times, plain_cpu, window_cpu = [], [], [], []
            for _ in range(repeats):
                began, began_cpu = time.perf_counter(), time.process_time()
                base = solver.solve(plain, options)
                plain_times.append(time.perf_counter() - began)
                plain_cpu.append(time.process_time() - began_cpu)
                began, began_cpu = time.perf_counter(), time.process_time()
                result = solver.solve(instance.problem, options)
                window_times.append(time.perf_counter() - began)
                window_cpu.append(time.process_time() - began_cpu)
            verdict = check(
                instance.problem,
                result.solution,
                lengths=result.lengths,
                durations=result.durations,
                arrival_times=result.arrival_times,
                start_times=result.start_times,
                end_times=result.end_times,
                service_starts=result.service_starts,
            )
            rows[family].append(
                (
                    statistics.median(plain_times),
                    statistics.median(window_times),
                    result.makespan / base.makespan,
                    len(result.unassigned),
                    0 if verdict.passed else 1,
                    statistics.median(plain_cpu),
                    statistics.median(window_cpu),
                    result.makespan,
                )
            )
    print(f"fast path, ({n}, {m}), {count} instances x {repeats} paired repeats (noisy machine)")
    print(
        "| family | plain ms | windowed ms | ratio | cpu ratio | makespan (mean) "
        "| makespan / plain | unassigned | invalid |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for family, values in rows.items():
        plain_ms = statistics.median(v[0] for v in values) * 1e3
        window_ms = statistics.median(v[1] for v in values) * 1e3
        ratio = statistics.median(v[1] / v[0] for v in values)
        cpu_ratio = statistics.median(v[6] / v[5] for v in values if v[5] > 0)
        makespan = statistics.mean(v[7] for v in values)
        spread = statistics.mean(v[2] for v in values)
        print(
            f"| {family} | {plain_ms:.1f} | {window_ms:.1f} | {ratio:.2f} | {cpu_ratio:.2f} | "
            f"{makespan:.4f} | {spread:.3f} | {sum(v[3] for v in values)} | "
            f"{sum(v[4] for v in values)} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
