"""What sectors can give: the balanced sweep (sectors re-cut by LKH length per task, the sector
head's teacher) against the equal-count sweep, both + LKH, on the first K instances of sets.

    .venv/bin/python benchmarks/tools/balanced_sweep_bound.py SETS [K] [ROUNDS]

ROUNDS: comma-separated round counts (default 6,16). A policy that cuts a single depot's tasks
into angular sectors cannot do better than the best sectors; this is how far re-cutting by
measured tour lengths gets, i.e. the head's target, not a bound proven optimal.
"""

from __future__ import annotations

import sys
import time

import numpy as np


def main() -> int:
    from service.bench.instances import select_sets
    from service.heuristics.allocators import default_allocation
    from service.routing.lkh import LKHSolver
    from service.routing.protocol import route_assignment
    from service.search.starts import balanced_charges

    solver = LKHSolver()
    count = int(sys.argv[2]) if len(sys.argv) > 2 else 8
    rounds = [int(r) for r in (sys.argv[3] if len(sys.argv) > 3 else "6,16").split(",")]
    for name in sys.argv[1].split(","):
        problems = select_sets(name)[0].problems()[:count]
        sweep = np.mean(
            [route_assignment(p, default_allocation(p), solver).makespan(p) for p in problems]
        )
        line = f"{name:18s} sweep {sweep:.3f}"
        for r in rounds:
            found = [balanced_charges(p, solver, time.perf_counter() + 600, r) for p in problems]
            mean = float(np.mean([f[0].makespan(p) for f, p in zip(found, problems) if f]))
            line += f" | balanced, {r} rounds: {mean:.3f} ({mean / sweep:.3f}x)"
        print(line, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
