"""The per-call overhead of crash isolation (run: python benchmarks/tools/isolation_overhead.py).

Times ``order_many`` on tiny tours (so the solver's own work is negligible) in process and
through ``IsolatedTourSolver``; the difference is the pipe round trip and the packing.
"""

from __future__ import annotations

import time

import numpy as np

from service.routing.isolated import IsolatedTourSolver
from service.routing.lkh import LKHSolver


def measure_overhead(calls: int = 2000, tours: int = 10, stops: int = 2) -> dict[str, float]:
    """Mean microseconds per ``order_many`` call, in process and isolated, on tiny tours."""
    rng = np.random.default_rng(0)
    batch = [(rng.random(2), rng.random((stops, 2))) for _ in range(tours)]
    inner = LKHSolver()
    results = {}
    with IsolatedTourSolver(inner, timeout_s=10.0) as isolated:
        isolated.warm_up()
        for name, solver in (("in_process_us", inner), ("isolated_us", isolated)):
            for _ in range(50):
                solver.order_many(batch)  # warm caches and the pipe
            start = time.perf_counter()
            for _ in range(calls):
                solver.order_many(batch)
            results[name] = (time.perf_counter() - start) / calls * 1e6
    results["overhead_us"] = results["isolated_us"] - results["in_process_us"]
    return results


if __name__ == "__main__":
    for tour_count, stop_count in ((1, 2), (10, 2), (10, 6)):
        figures = measure_overhead(tours=tour_count, stops=stop_count)
        print(
            f"{tour_count:>2} tours x {stop_count} stops: "
            + ", ".join(f"{k} {v:8.1f}" for k, v in figures.items())
        )
