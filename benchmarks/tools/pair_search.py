"""The search with shipments: the fast path against the refined answer, side by side.

    .venv/bin/python benchmarks/tools/pair_search.py [COUNT] [ITERATIONS] [SIZES]

On seeded shipment families (``core.generators.random_shipments``: uniform and clustered
pairs, capacities 1, 3 and unlimited, and uniform pairs with windows; SIZES ``50x5`` by
default, COUNT instances each, default 2), the served solver (``gnpn``) answers each instance
on its fast path and with the search (``max_iterations`` ITERATIONS, default 20, so the answer
does not depend on the machine's speed). One row per family: the mean objective of each,
the mean change, the left-out nodes of each, the invalid answers (``Solution.validate`` and
``violations``: pairs whole, pickup first, load within capacity), and the mean seconds the
search took (wall-clock on whatever else runs on the machine: comparable within one run only).
"""

from __future__ import annotations

import sys


def main() -> int:
    import numpy as np

    from service.core import InvalidSolutionError
    from service.core.feasibility import violations
    from service.core.generators import random_shipments
    from service.factory import build_solver
    from service.solver import SolveOptions

    count = int(sys.argv[1]) if len(sys.argv) > 1 else 2
    iterations = int(sys.argv[2]) if len(sys.argv) > 2 else 20
    sizes = [
        tuple(int(v) for v in size.split("x"))
        for size in (sys.argv[3] if len(sys.argv) > 3 else "50x5").split(",")
    ]
    families = [
        ("uniform", 1.0, None),
        ("uniform", 3.0, None),
        ("uniform", np.inf, None),
        ("clustered", 1.0, None),
        ("clustered", 3.0, None),
        ("uniform", 3.0, 1.5),
    ]
    solver = build_solver("gnpn")
    print(
        "| set | capacity | windows | fast objective | refined objective | change | "
        "left out fast / refined | invalid | search s |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for shipments, robots in sizes:
        for layout, capacity, width in families:
            fast_values, refined_values, left, invalid, seconds = [], [], [0, 0], 0, []
            for seed in range(count):
                rng = np.random.default_rng(1000 + seed)
                problem = random_shipments(
                    rng, shipments, robots, capacity, layout=layout, window_width=width
                )
                fast = solver.solve(problem, SolveOptions())
                refined = solver.solve(
                    problem, SolveOptions(time_limit_ms=600_000, max_iterations=iterations)
                )
                for k, result in enumerate((fast, refined)):
                    try:
                        result.solution.validate(problem, allow_unassigned=True)
                        invalid += bool(violations(problem, result.solution))
                    except InvalidSolutionError:
                        invalid += 1
                    left[k] += len(result.unassigned)
                fast_values.append(fast.objective)
                refined_values.append(refined.objective)
                stats = refined.search_stats
                seconds.append(stats.seconds if stats is not None else 0.0)
            fast_mean, refined_mean = float(np.mean(fast_values)), float(np.mean(refined_values))
            change = float(np.mean(np.array(refined_values) / np.array(fast_values) - 1.0))
            print(
                f"| {layout}-{shipments}x{robots} | {capacity:g} | "
                f"{'yes' if width else 'no'} | {fast_mean:.4f} | {refined_mean:.4f} | "
                f"{100 * change:+.1f} % | {left[0]} / {left[1]} | {invalid} | "
                f"{float(np.mean(seconds)):.2f} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
